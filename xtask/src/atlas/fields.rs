//! Setting one scenario field by its dotted path
//! (`plant.pushes[0].force[0]`, `plant.mismatch.trunk_mass`, `gait.steps`,
//! `plant.pushes[0].point`), the way `walk --set` and every atlas axis do
//! it: the scenario is taken to its serde data model (JSON), the value at
//! the path is replaced (a number by a number; anything else by a RON
//! literal, [`super::literal`]), and the result is read back and validated
//! by [`Scenario::validate`], so a value the scenario refuses is refused
//! here with the scenario's own field name.

use serde_json::Value;
use walker_sim::Scenario;

/// The value of an override.
#[derive(Debug, Clone, PartialEq)]
pub enum SetValue {
    /// A number (for a numeric field).
    Number(f64),
    /// A RON literal (`TrunkTop`, `true`, `Flat(heel: 0.05, toe: 0.15)`).
    Ron(String),
}

impl std::fmt::Display for SetValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Number(v) => write!(f, "{v}"),
            Self::Ron(t) => f.write_str(t),
        }
    }
}

/// One `path=value` override.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldSet {
    /// Dotted path with `[i]` indices.
    pub path: String,
    /// What to put there.
    pub value: SetValue,
}

impl FieldSet {
    /// A numeric override.
    pub fn number(path: impl Into<String>, value: f64) -> Self {
        Self {
            path: path.into(),
            value: SetValue::Number(value),
        }
    }
}

/// Parse `PATH=VALUE` (the `walk --set` form): a number, or else a RON
/// literal.
pub fn parse_set(s: &str) -> Result<FieldSet, String> {
    let (p, v) = s.split_once('=').ok_or_else(|| {
        format!("expected FIELD=VALUE (e.g. plant.mismatch.trunk_mass=1.2), got `{s}`")
    })?;
    let (p, v) = (p.trim(), v.trim());
    if v.is_empty() {
        return Err(format!("`{p}`: no value after `=`"));
    }
    let value = match v.parse::<f64>() {
        Ok(x) => SetValue::Number(x),
        Err(_) => SetValue::Ron(v.to_string()),
    };
    Ok(FieldSet {
        path: p.to_string(),
        value,
    })
}

/// One step of a path: a key, then any number of indices.
fn segments(path: &str) -> Result<Vec<(String, Vec<usize>)>, String> {
    let mut out = Vec::new();
    for seg in path.split('.') {
        let (key, rest) = seg.split_once('[').map_or((seg, ""), |(k, r)| (k, r));
        if key.is_empty() || !key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(format!("field path `{path}`: bad segment `{seg}`"));
        }
        let mut idx = Vec::new();
        if !rest.is_empty() {
            for part in format!("[{rest}").split('[').skip(1) {
                let n = part
                    .strip_suffix(']')
                    .and_then(|n| n.parse::<usize>().ok())
                    .ok_or_else(|| format!("field path `{path}`: bad index in `{seg}`"))?;
                idx.push(n);
            }
        }
        out.push((key.to_string(), idx));
    }
    Ok(out)
}

/// The number slot at `path` in `root`, or why there is none.
fn slot<'a>(root: &'a mut Value, path: &str) -> Result<&'a mut Value, String> {
    let mut cur = root;
    let mut at = String::new();
    for (key, idx) in segments(path)? {
        let here = if at.is_empty() {
            "the scenario".to_string()
        } else {
            format!("`{at}`")
        };
        let obj = match cur {
            Value::Object(m) => m,
            Value::Null => {
                return Err(format!(
                    "unknown field `{path}`: {here} is not set in the base scenario (add it there first)"
                ))
            }
            _ => return Err(format!("unknown field `{path}`: {here} has no fields")),
        };
        if !obj.contains_key(&key) {
            let known: Vec<&str> = obj.keys().map(String::as_str).collect();
            return Err(format!(
                "unknown field `{path}`: {here} has no `{key}` (it has: {}; an optional section \
                 such as `sensors` is not set in the base scenario until it is written there)",
                known.join(", ")
            ));
        }
        cur = obj.get_mut(&key).expect("checked above");
        at = if at.is_empty() {
            key
        } else {
            format!("{at}.{key}")
        };
        for i in idx {
            let len = match cur {
                Value::Array(a) => a.len(),
                _ => return Err(format!("field `{path}`: `{at}` is not a list")),
            };
            if i >= len {
                return Err(format!(
                    "field `{path}`: `{at}` has {len} entries, no [{i}]"
                ));
            }
            cur = &mut cur[i];
            at = format!("{at}[{i}]");
        }
    }
    if matches!(cur, Value::Null) {
        return Err(format!(
            "field `{path}` is not set in the base scenario (add it there first)"
        ));
    }
    Ok(cur)
}

/// Put the number `value` at `path` in the JSON form of a scenario. An
/// integer field takes only whole values; only numbers are replaced.
pub fn set_json(root: &mut Value, path: &str, value: f64) -> Result<(), String> {
    let cur = slot(root, path)?;
    let Value::Number(old) = cur else {
        return Err(format!(
            "field `{path}` is not a number (it is {cur}): give it as a RON literal"
        ));
    };
    let new = if old.is_u64() || old.is_i64() {
        if value.fract() != 0.0 || !value.is_finite() || (old.is_u64() && value < 0.0) {
            return Err(format!(
                "field `{path}`: needs a whole number{}, got {value}",
                if old.is_u64() { " >= 0" } else { "" }
            ));
        }
        if old.is_u64() {
            Value::from(value as u64)
        } else {
            Value::from(value as i64)
        }
    } else {
        serde_json::Number::from_f64(value)
            .map(Value::Number)
            .ok_or_else(|| format!("field `{path}`: {value} is not a finite number"))?
    };
    *cur = new;
    Ok(())
}

/// Put the RON literal `text` at `path` (a field that is not a number).
fn set_literal(root: &mut Value, path: &str, text: &str) -> Result<(), String> {
    let cur = slot(root, path)?;
    if cur.is_number() {
        return Err(format!(
            "field `{path}` is a number: `{text}` is not a number"
        ));
    }
    *cur = super::literal::to_json(text, cur).map_err(|e| format!("field `{path}`: {e}"))?;
    Ok(())
}

/// The scenario with every override applied, validated. `origin` names the
/// source in the scenario's own errors; a literal of the wrong type or an
/// unknown variant names its field.
pub fn apply(base: &Scenario, sets: &[FieldSet], origin: &str) -> Result<Scenario, String> {
    if sets.is_empty() {
        return Ok(base.clone());
    }
    let mut v = serde_json::to_value(base).map_err(|e| format!("{origin}: {e}"))?;
    for s in sets {
        match &s.value {
            SetValue::Number(x) => set_json(&mut v, &s.path, *x)?,
            SetValue::Ron(t) => set_literal(&mut v, &s.path, t)?,
        }
    }
    let sc: Scenario = serde_json::from_value(v).map_err(|e| {
        // numbers keep their field's type: a type error is a literal's
        let lits: Vec<String> = sets
            .iter()
            .filter(|s| matches!(s.value, SetValue::Ron(_)))
            .map(|s| format!("`{}` = `{}`", s.path, s.value))
            .collect();
        if lits.is_empty() {
            // a field resolved on load (`initial_state: Periodic` after a gait change)
            format!("{origin}: {e}")
        } else {
            format!("{origin}: {}: {e}", lits.join(", "))
        }
    })?;
    sc.validate(origin).map_err(|e| e.to_string())?;
    Ok(sc)
}

/// Read the number at `path`.
#[cfg(test)]
pub fn get(base: &Scenario, path: &str) -> Result<f64, String> {
    let mut v = serde_json::to_value(base).map_err(|e| e.to_string())?;
    let cur = slot(&mut v, path)?;
    cur.as_f64()
        .ok_or_else(|| format!("field `{path}` is not a number (it is {cur})"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> Scenario {
        let p = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/paper-push.ron");
        Scenario::from_ron(&std::fs::read_to_string(p).unwrap(), "paper-push.ron").unwrap()
    }

    #[test]
    fn a_set_changes_exactly_that_field_and_nothing_else() {
        let base = paper();
        let sets = [
            parse_set("plant.pushes[0].force[0]=123.5").unwrap(),
            parse_set("plant.mismatch.trunk_mass = 1.25").unwrap(),
            parse_set("gait.steps=3").unwrap(),
        ];
        let sc = apply(&base, &sets, "t").unwrap();
        assert_eq!(sc.plant.pushes[0].force, [123.5, 0.0]);
        assert_eq!(sc.plant.mismatch.trunk_mass, 1.25);
        assert_eq!(sc.gait.steps, 3);
        let mut back = sc.clone();
        back.plant.pushes[0].force[0] = base.plant.pushes[0].force[0];
        back.plant.mismatch.trunk_mass = base.plant.mismatch.trunk_mass;
        back.gait.steps = base.gait.steps;
        assert_eq!(back, base);
        assert_eq!(get(&sc, "plant.pushes[0].force[0]").unwrap(), 123.5);
    }

    #[test]
    fn unknown_paths_and_refused_values_name_the_field() {
        let base = paper();
        let err = |p: &str, v: f64| apply(&base, &[FieldSet::number(p, v)], "t").unwrap_err();
        let e = err("plant.mismatch.trunk_mas", 1.0);
        assert!(
            e.contains("plant.mismatch.trunk_mas") && e.contains("trunk_mass"),
            "{e}"
        );
        let e = err("plant.pushes[3].start", 1.0);
        assert!(e.contains("has 1 entries"), "{e}");
        let e = err("sensors.angle_noise", 0.1);
        assert!(e.contains("sensors") && e.contains("not set"), "{e}");
        let e = err("name", 1.0);
        assert!(e.contains("not a number"), "{e}");
        let e = err("gait.steps", 2.5);
        assert!(e.contains("whole number"), "{e}");
        // the scenario's own validation names its field
        let e = err("plant.mismatch.trunk_mass", -1.0);
        assert!(e.contains("`plant.mismatch.trunk_mass`"), "{e}");
        let e = err("plant.ground_friction", 0.0);
        assert!(e.contains("`plant.ground_friction`"), "{e}");
        assert!(parse_set("gait.steps").unwrap_err().contains("FIELD=VALUE"));
        let e = apply(&base, &[parse_set("gait.steps=x").unwrap()], "t").unwrap_err();
        assert!(e.contains("`gait.steps` is a number"), "{e}");
        assert!(parse_set("gait.steps=").unwrap_err().contains("no value"));
        assert!(segments("a..b").is_err() && segments("a[x]").is_err());
    }

    #[test]
    fn a_literal_sets_an_enum_or_bool_field_and_a_bad_one_names_it() {
        let base = paper();
        let sets = [
            parse_set("plant.pushes[0].point=TrunkTop").unwrap(),
            parse_set("observer.enabled = false").unwrap(),
            parse_set("plant.foot=Flat(heel: 0.05, toe: 0.15)").unwrap(),
        ];
        assert_eq!(sets[0].value, SetValue::Ron("TrunkTop".into()));
        let sc = apply(&base, &sets, "t").unwrap();
        assert_eq!(sc.plant.pushes[0].point, walker_sim::PushPoint::TrunkTop);
        assert!(!sc.observer.enabled);
        assert_eq!(
            sc.plant.foot,
            walker_sim::FootModel::Flat {
                heel: 0.05,
                toe: 0.15
            }
        );
        let mut back = sc.clone();
        back.plant.pushes[0].point = base.plant.pushes[0].point;
        back.observer.enabled = base.observer.enabled;
        back.plant.foot = base.plant.foot;
        assert_eq!(back, base);
        let e = apply(
            &base,
            &[parse_set("plant.pushes[0].point=Knee").unwrap()],
            "t",
        )
        .unwrap_err();
        assert!(
            e.contains("`plant.pushes[0].point` = `Knee`") && e.contains("Knee"),
            "{e}"
        );
        let e = apply(
            &base,
            &[parse_set("plant.pushes[0].point=Hip(").unwrap()],
            "t",
        )
        .unwrap_err();
        assert!(e.contains("plant.pushes[0].point"), "{e}");
        // a refused value of a literal field: the scenario's own check
        let e = apply(
            &base,
            &[parse_set("plant.foot=Flat(heel: -1.0, toe: 0.1)").unwrap()],
            "t",
        )
        .unwrap_err();
        assert!(e.contains("plant.foot"), "{e}");
    }

    #[test]
    fn a_periodic_start_is_set_by_its_literal_and_follows_the_gait() {
        let base = paper();
        let periodic = |sc: &Scenario| {
            let m = biped_model::BipedModel::new(sc.model).unwrap();
            traj_gen::InitialState::periodic(&m, &sc.gait).unwrap()
        };
        let sc = apply(&base, &[parse_set("initial_state=Periodic").unwrap()], "t").unwrap();
        assert_eq!(sc.initial_state, periodic(&sc));
        assert_ne!(sc.initial_state, base.initial_state);
        // a later override of the gait (an atlas axis on the Periodic base)
        // re-resolves the start
        let faster = apply(&sc, &[FieldSet::number("gait.step_period", 0.8)], "t").unwrap();
        assert_eq!(faster.gait.step_period, 0.8);
        assert_eq!(faster.initial_state, periodic(&faster));
        assert_ne!(faster.initial_state, sc.initial_state);
        // the same in one go, in either order
        let both = [
            FieldSet::number("gait.step_period", 0.8),
            parse_set("initial_state=Periodic").unwrap(),
        ];
        assert_eq!(apply(&base, &both, "t").unwrap(), faster);
        // and back to an explicit state
        let back = apply(
            &sc,
            &[parse_set(
                "initial_state=(theta_deg: (1.18, -31.29, 0.0, -10.19, -28.14), \
                 thetadot: (1.03, -0.16, 0.0, -1.09, 0.1))",
            )
            .unwrap()],
            "t",
        )
        .unwrap();
        assert_eq!(back.initial_state, base.initial_state);
        // a gait without a periodic start: the error names initial_state
        let e = apply(&sc, &[FieldSet::number("gait.step_length", 1.5)], "t").unwrap_err();
        assert!(
            e.starts_with("t: `initial_state`: `Periodic`") && e.contains("step_length"),
            "{e}"
        );
        let e = apply(&base, &[parse_set("initial_state=Periodik").unwrap()], "t").unwrap_err();
        assert!(
            e.contains("`initial_state` = `Periodik`") && e.contains("`Periodic` or"),
            "{e}"
        );
    }
}
