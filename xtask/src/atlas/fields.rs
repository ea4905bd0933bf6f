//! Setting one numeric scenario field by its dotted path
//! (`plant.pushes[0].force[0]`, `plant.mismatch.trunk_mass`, `gait.steps`),
//! the way `walk --set` and every atlas axis do it: the scenario is taken to
//! its serde data model (JSON), the number at the path is replaced, and the
//! result is read back and validated by [`Scenario::validate`], so a value the
//! scenario refuses is refused here with the scenario's own field name.

use serde_json::Value;
use walker_sim::Scenario;

/// One `path=value` override.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldSet {
    /// Dotted path with `[i]` indices.
    pub path: String,
    /// The number to put there.
    pub value: f64,
}

/// Parse `PATH=VALUE` (the `walk --set` form).
pub fn parse_set(s: &str) -> Result<FieldSet, String> {
    let (p, v) = s.split_once('=').ok_or_else(|| {
        format!("expected FIELD=VALUE (e.g. plant.mismatch.trunk_mass=1.2), got `{s}`")
    })?;
    let value: f64 = v
        .trim()
        .parse()
        .map_err(|_| format!("`{}`: `{}` is not a number", p.trim(), v.trim()))?;
    Ok(FieldSet {
        path: p.trim().to_string(),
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

/// Put `value` at `path` in the JSON form of a scenario. An integer field
/// takes only whole values; only numbers are replaced.
pub fn set_json(root: &mut Value, path: &str, value: f64) -> Result<(), String> {
    let cur = slot(root, path)?;
    let Value::Number(old) = cur else {
        return Err(format!("field `{path}` is not a number (it is {cur})"));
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

/// The scenario with every override applied, validated. `origin` names the
/// source in the scenario's own errors.
pub fn apply(base: &Scenario, sets: &[FieldSet], origin: &str) -> Result<Scenario, String> {
    if sets.is_empty() {
        return Ok(base.clone());
    }
    let mut v = serde_json::to_value(base).map_err(|e| format!("{origin}: {e}"))?;
    for s in sets {
        set_json(&mut v, &s.path, s.value)?;
    }
    let sc: Scenario = serde_json::from_value(v).map_err(|e| format!("{origin}: {e}"))?;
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
        let err = |p: &str, v: f64| {
            apply(
                &base,
                &[FieldSet {
                    path: p.into(),
                    value: v,
                }],
                "t",
            )
            .unwrap_err()
        };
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
        assert!(parse_set("gait.steps=x")
            .unwrap_err()
            .contains("not a number"));
        assert!(segments("a..b").is_err() && segments("a[x]").is_err());
    }
}
