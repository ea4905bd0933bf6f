//! Atlas specs (`atlas/NAME.ron`): a base scenario, fixed overrides, axes
//! (scenario field paths with listed values, linear or log ranges, the
//! ranges of a sampled design, or RON literals for a non-numeric field) and
//! the comparison dimensions (observer, backend, horizon); resolved into the
//! numbered list of runs, every one checked against the scenario before
//! anything runs. A categorical (`Ron`) axis's design coordinate is the
//! index of its literal in the list.

use super::design;
use super::fields::{self, FieldSet, SetValue};
use super::table;
use crate::walk_cmd::{load_scenario, parse_horizon, Backend, Horizon};
use clap::ValueEnum;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;
use walker_sim::Scenario;

/// Most runs an atlas may have without `--force`.
pub const MAX_RUNS: usize = 5000;

/// An atlas spec as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Atlas", deny_unknown_fields)]
pub struct Spec {
    /// Short name (the title of atlas.html).
    pub name: String,
    /// What the atlas shows.
    #[serde(default)]
    pub description: String,
    /// Base scenario file (relative to the working folder).
    pub scenario: String,
    /// Overrides applied to every run before the axes (e.g. `gait.steps`).
    #[serde(default)]
    pub fixed: Vec<Fixed>,
    /// The axes.
    pub axes: Vec<Axis>,
    /// How the axes are combined (default: the full grid).
    #[serde(default)]
    pub design: Design,
    /// Observer feedback values compared (default on and off).
    #[serde(default = "both")]
    pub ndo: Vec<bool>,
    /// Backends compared, by their `--backend` names (default riccati-rti).
    #[serde(default = "rti")]
    pub backends: Vec<String>,
    /// Horizons `NPxNC` compared (default: the scenario's).
    #[serde(default)]
    pub horizons: Vec<String>,
    /// Wall-clock limit of one run [s]: past it the run is a row with status
    /// `error` (default 120).
    #[serde(default = "limit")]
    pub time_limit_s: f64,
}

fn both() -> Vec<bool> {
    vec![true, false]
}
fn rti() -> Vec<String> {
    vec!["riccati-rti".into()]
}
fn limit() -> f64 {
    120.0
}

/// A fixed override.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fixed {
    pub path: String,
    pub value: FixedValue,
}

/// The value of a fixed override: a number (`value: 6`), or a RON literal
/// in a string for a field that is not a number (`value: "Periodic"`,
/// `value: "TrunkTop"`), set as `walk --set` sets it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum FixedValue {
    /// A number.
    Number(f64),
    /// A RON literal.
    Ron(String),
}

impl Fixed {
    /// The override this fixes.
    pub fn set(&self) -> FieldSet {
        match &self.value {
            FixedValue::Number(v) => FieldSet::number(&self.path, *v),
            FixedValue::Ron(t) => FieldSet {
                path: self.path.clone(),
                value: SetValue::Ron(t.clone()),
            },
        }
    }
}

/// One axis: a scenario field and its values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    /// Dotted field path (`plant.pushes[0].force[0]`).
    pub path: String,
    /// Its values.
    pub values: Values,
    /// The values are fractions of step k of the nominal schedule (from its
    /// start, the touchdown that began it, to its planned touchdown): the
    /// field gets `start_k + value · (touchdown_k − start_k)` [s]. For push
    /// onsets (`plant.pushes[i].start`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub of_step: Option<usize>,
}

/// The values of an axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Values {
    /// These values (grid).
    List(Vec<f64>),
    /// `count` values evenly from `from` to `to` (grid).
    Linear { from: f64, to: f64, count: usize },
    /// `count` values evenly in log from `from` to `to` (> 0) (grid).
    Log { from: f64, to: f64, count: usize },
    /// Uniform between the bounds (sampled designs).
    Range { from: f64, to: f64 },
    /// Uniform in log between the bounds (> 0) (sampled designs).
    LogRange { from: f64, to: f64 },
    /// These RON literals, for a field that is not a number (an enum, a
    /// bool): `Ron(["Hip", "TrunkTop"])` (grid only: categorical).
    Ron(Vec<String>),
}

/// How the axes are combined.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub enum Design {
    /// Every combination of the listed values.
    #[default]
    Grid,
    /// `samples` points of a Latin hypercube with this seed.
    LatinHypercube { samples: usize, seed: u64 },
    /// The first `samples` points of a Sobol sequence, digitally shifted by
    /// this seed (0: unshifted).
    Sobol { samples: usize, seed: u64 },
}

/// One run of the atlas.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// Position in the full (unsharded) list.
    pub index: usize,
    /// Design point.
    pub point: usize,
    pub backend: Backend,
    pub horizon: Horizon,
    pub ndo: bool,
}

/// A spec with its runs, checked.
#[derive(Debug, Clone)]
pub struct Resolved {
    pub spec: Spec,
    /// The base scenario as loaded.
    pub base: Scenario,
    /// The values of each design point, one per axis.
    pub points: Vec<Vec<f64>>,
    pub horizons: Vec<Horizon>,
    /// Every run, in index order.
    pub runs: Vec<Run>,
}

fn usage(msg: String) -> crate::CmdError {
    crate::CmdError::usage(msg)
}

fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    if n == 1 {
        return vec![a];
    }
    (0..n)
        .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
        .collect()
}

impl Axis {
    /// The literals of a categorical axis.
    pub fn literals(&self) -> Option<&[String]> {
        match &self.values {
            Values::Ron(l) => Some(l),
            _ => None,
        }
    }

    /// A design coordinate as written in atlas.csv and the `walk` command:
    /// the literal of a categorical axis, else the number.
    pub fn text(&self, v: f64) -> String {
        match self.literals() {
            Some(l) => l.get(v as usize).cloned().unwrap_or_default(),
            None => format!("{v}"),
        }
    }

    /// The override of a plain (not `of_step`) axis at coordinate `v`.
    fn set(&self, v: f64) -> FieldSet {
        FieldSet {
            path: self.path.clone(),
            value: match self.literals() {
                Some(_) => SetValue::Ron(self.text(v)),
                None => SetValue::Number(v),
            },
        }
    }

    /// The values of a grid axis.
    fn grid_values(&self) -> Result<Vec<f64>, String> {
        let p = &self.path;
        let v = match &self.values {
            Values::List(v) => v.clone(),
            Values::Ron(l) => {
                if let Some((i, t)) = l.iter().enumerate().find(|(i, t)| l[..*i].contains(t)) {
                    return Err(format!("axis `{p}`: literal `{t}` appears twice (entry {i})"));
                }
                if self.of_step.is_some() {
                    return Err(format!(
                        "axis `{p}`: of_step takes numbers (fractions), not Ron literals"
                    ));
                }
                (0..l.len()).map(|i| i as f64).collect()
            }
            &Values::Linear { from, to, count } => linspace(from, to, count),
            &Values::Log { from, to, count } => {
                if !(from > 0.0 && to > 0.0) {
                    return Err(format!("axis `{p}`: Log needs from and to > 0"));
                }
                linspace(from.ln(), to.ln(), count)
                    .into_iter()
                    .map(f64::exp)
                    .collect()
            }
            Values::Range { .. } | Values::LogRange { .. } => {
                return Err(format!(
                    "axis `{p}`: Range/LogRange are for sampled designs; a Grid needs List, Linear or Log"
                ))
            }
        };
        if v.is_empty() {
            return Err(format!("axis `{p}`: empty (no values)"));
        }
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            return Err(format!("axis `{p}`: value {x} is not finite"));
        }
        Ok(v)
    }

    /// Map a unit coordinate onto a sampled axis.
    fn sample(&self, u: f64) -> Result<f64, String> {
        let p = &self.path;
        match self.values {
            Values::Range { from, to } if from.is_finite() && to.is_finite() => {
                Ok(from + (to - from) * u)
            }
            Values::LogRange { from, to } if from > 0.0 && to > 0.0 && to.is_finite() => {
                Ok((from.ln() + (to.ln() - from.ln()) * u).exp())
            }
            Values::Range { .. } | Values::LogRange { .. } => Err(format!(
                "axis `{p}`: bounds must be finite (and > 0 for LogRange)"
            )),
            Values::Ron(_) => Err(format!(
                "axis `{p}`: a categorical axis (Ron literals) cannot be sampled;                  LatinHypercube and Sobol take numeric Range/LogRange axes only (use a Grid)"
            )),
            _ => Err(format!(
                "axis `{p}`: a sampled design needs Range or LogRange values"
            )),
        }
    }
}

/// Read a spec file.
pub fn read(path: &Path) -> Result<Spec, crate::CmdError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| usage(format!("cannot read atlas spec {}: {e}", path.display())))?;
    ron::from_str(&text).map_err(|e| usage(format!("{}: {e}", path.display())))
}

fn design_points(spec: &Spec) -> Result<Vec<Vec<f64>>, String> {
    let d = spec.axes.len();
    let unit = match spec.design {
        Design::Grid => {
            let vals = spec
                .axes
                .iter()
                .map(Axis::grid_values)
                .collect::<Result<Vec<_>, _>>()?;
            return Ok(design::grid(&vals));
        }
        Design::LatinHypercube { samples, seed } => {
            if samples == 0 {
                return Err("design: LatinHypercube needs samples >= 1".into());
            }
            design::latin_hypercube(samples, d, seed)
        }
        Design::Sobol { samples, seed } => {
            if samples == 0 {
                return Err("design: Sobol needs samples >= 1".into());
            }
            if d > design::SOBOL_MAX_DIM {
                return Err(format!(
                    "design: Sobol has direction numbers for at most {} axes, the spec has {d}",
                    design::SOBOL_MAX_DIM
                ));
            }
            design::sobol(samples, d, seed)
        }
    };
    unit.iter()
        .map(|u| spec.axes.iter().zip(u).map(|(a, &x)| a.sample(x)).collect())
        .collect()
}

impl Resolved {
    /// Check a spec and list its runs. Errors name the axis or field.
    pub fn new(spec: Spec, force: bool) -> Result<Self, crate::CmdError> {
        let base = load_scenario(Path::new(&spec.scenario))
            .map_err(|e| usage(format!("spec `scenario`: {}", e.msg)))?;
        if spec.axes.is_empty() {
            return Err(usage("spec `axes`: no axis".into()));
        }
        for (i, a) in spec.axes.iter().enumerate() {
            if spec.axes[..i].iter().any(|b| b.path == a.path) {
                return Err(usage(format!("spec `axes`: `{}` appears twice", a.path)));
            }
            if let Some(f) = spec.fixed.iter().find(|f| f.path == a.path) {
                return Err(usage(format!("`{}` is both an axis and fixed", f.path)));
            }
        }
        if spec.ndo.is_empty() || spec.backends.is_empty() {
            return Err(usage(
                "spec `ndo` and `backends` need at least one value".into(),
            ));
        }
        if !(spec.time_limit_s.is_finite() && spec.time_limit_s > 0.0) {
            return Err(usage("spec `time_limit_s` must be > 0".into()));
        }
        let backends = spec
            .backends
            .iter()
            .map(|b| {
                Backend::from_str(b, false).map_err(|_| {
                    usage(format!(
                        "spec `backends`: unknown backend `{b}` (sqp, sqp-rti, riccati, riccati-rti, slsqp)"
                    ))
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut horizons = spec
            .horizons
            .iter()
            .map(|h| parse_horizon(h).map_err(|e| usage(format!("spec `horizons`: `{h}`: {e}"))))
            .collect::<Result<Vec<_>, _>>()?;
        if horizons.is_empty() {
            let h = base.controller.horizon;
            horizons.push(Horizon { np: h.np, nc: h.nc });
        }
        let points = design_points(&spec).map_err(usage)?;
        let per_point = backends.len() * horizons.len() * spec.ndo.len();
        let total = points.len() * per_point;
        if total > MAX_RUNS && !force {
            return Err(usage(format!(
                "the atlas has {total} runs, more than {MAX_RUNS}: pass --force to run it"
            )));
        }
        let mut runs = Vec::with_capacity(total);
        for p in 0..points.len() {
            for &backend in &backends {
                for &horizon in &horizons {
                    for &ndo in &spec.ndo {
                        runs.push(Run {
                            index: runs.len(),
                            point: p,
                            backend,
                            horizon,
                            ndo,
                        });
                    }
                }
            }
        }
        let r = Self {
            spec,
            base,
            points,
            horizons,
            runs,
        };
        r.check_all()?;
        Ok(r)
    }

    /// Every (point, horizon) against the scenario, before any run.
    fn check_all(&self) -> Result<(), crate::CmdError> {
        let pairs: Vec<(usize, Horizon)> = (0..self.points.len())
            .flat_map(|p| self.horizons.iter().map(move |&h| (p, h)))
            .collect();
        pairs
            .par_iter()
            .try_for_each(|&(p, h)| self.scenario(p, h).map(|_| ()))
            .map_err(usage)
    }

    /// The overrides of a run: fixed, axes (step fractions resolved), horizon.
    pub fn sets(&self, point: usize, h: Horizon) -> Result<Vec<FieldSet>, String> {
        let mut sets: Vec<FieldSet> = self.spec.fixed.iter().map(Fixed::set).collect();
        sets.push(FieldSet::number("controller.horizon.np", h.np as f64));
        sets.push(FieldSet::number("controller.horizon.nc", h.nc as f64));
        let vals = &self.points[point];
        let plain = self
            .spec
            .axes
            .iter()
            .zip(vals)
            .filter(|(a, _)| a.of_step.is_none());
        sets.extend(plain.map(|(a, &v)| a.set(v)));
        let phased: Vec<(&Axis, f64)> = self
            .spec
            .axes
            .iter()
            .zip(vals.iter().copied())
            .filter(|(a, _)| a.of_step.is_some())
            .collect();
        if !phased.is_empty() {
            let sc = fields::apply(&self.base, &sets, &self.spec.scenario)?;
            let model = biped_model::BipedModel::new(sc.model).map_err(|e| e.to_string())?;
            let reference = traj_gen::Reference::new(&model, &sc.gait, &sc.initial_state)
                .map_err(|e| e.to_string())?;
            for (a, v) in phased {
                let k = a.of_step.unwrap_or(0);
                let st = reference.steps().get(k).ok_or_else(|| {
                    format!(
                        "axis `{}`: of_step {k}, but the gait has {} steps",
                        a.path,
                        reference.steps().len()
                    )
                })?;
                sets.push(FieldSet::number(
                    &a.path,
                    st.start + v * (st.touchdown - st.start),
                ));
            }
        }
        Ok(sets)
    }

    /// The scenario of a design point at a horizon, validated; the error names
    /// the point and the field.
    pub fn scenario(&self, point: usize, h: Horizon) -> Result<Scenario, String> {
        let at = || {
            let vals: Vec<String> = self
                .spec
                .axes
                .iter()
                .zip(&self.points[point])
                .map(|(a, &v)| format!("{} = {}", a.path, a.text(v)))
                .collect();
            format!(
                "design point {point} ({}, {}x{})",
                vals.join(", "),
                h.np,
                h.nc
            )
        };
        self.sets(point, h)
            .and_then(|s| fields::apply(&self.base, &s, &self.spec.scenario))
            .map_err(|e| format!("{}: {e}", at()))
    }

    /// The `cargo xtask walk` command that repeats a run.
    pub fn walk_command(&self, run: &Run) -> String {
        let mut s = format!(
            "cargo xtask walk --scenario {} --backend {} --ndo {}",
            shell_word(&self.spec.scenario),
            run.backend,
            if run.ndo { "on" } else { "off" }
        );
        if let Ok(sets) = self.sets(run.point, run.horizon) {
            for f in sets {
                s.push_str(" --set ");
                s.push_str(&shell_word(&format!("{}={}", f.path, f.value)));
            }
        }
        s.push_str(&format!(" --out out/atlas-run-{}", run.index));
        s
    }

    /// Column names of the axes in atlas.csv (the field paths).
    pub fn axis_names(&self) -> Vec<String> {
        self.spec.axes.iter().map(|a| a.path.clone()).collect()
    }

    /// The axis columns of atlas.csv (names, and literals of categorical axes).
    pub fn columns(&self) -> Vec<table::Col> {
        columns(&self.spec.axes)
    }
}

/// The axis columns of atlas.csv for these axes.
pub fn columns(axes: &[Axis]) -> Vec<table::Col> {
    axes.iter()
        .map(|a| table::Col {
            name: a.path.clone(),
            literals: a.literals().map(<[String]>::to_vec),
        })
        .collect()
}

impl Resolved {
    /// Whether axis `i` is categorical.
    pub fn categorical(&self, i: usize) -> Option<&[String]> {
        self.spec.axes.get(i).and_then(Axis::literals)
    }
}

/// A word for a POSIX shell: quoted when it has characters the shell reads.
pub fn shell_word(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// FNV-1a 64 of the spec's canonical JSON: shards of one atlas agree on it.
pub fn digest(spec: &Spec) -> String {
    let text = serde_json::to_string(spec).unwrap_or_default();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ron_axis_parses_and_maps_its_coordinates_to_literals() {
        let text = r#"Atlas(name: "t", scenario: "s.ron", axes: [
            (path: "plant.pushes[0].point", values: Ron(["Hip", "TrunkTop"])),
            (path: "plant.mismatch.trunk_mass", values: List([1.0, 1.2])),
        ])"#;
        let spec: Spec = ron::from_str(text).unwrap();
        let a = &spec.axes[0];
        assert_eq!(a.values, Values::Ron(vec!["Hip".into(), "TrunkTop".into()]));
        assert_eq!(a.grid_values().unwrap(), [0.0, 1.0]);
        assert_eq!(
            (a.text(0.0), a.text(1.0)),
            ("Hip".into(), "TrunkTop".into())
        );
        assert_eq!(a.set(1.0).value, SetValue::Ron("TrunkTop".into()));
        assert_eq!(spec.axes[1].set(1.2).value, SetValue::Number(1.2));
        assert_eq!(spec.axes[1].text(1.2), "1.2");
        let cols = columns(&spec.axes);
        assert_eq!(
            cols[0].literals.as_deref(),
            Some(&["Hip".to_string(), "TrunkTop".to_string()][..])
        );
        assert_eq!(cols[1].literals, None);
        // a Grid of the two axes: 4 points, the literal index fastest-last
        assert_eq!(
            design_points(&spec).unwrap(),
            [[0.0, 1.0], [0.0, 1.2], [1.0, 1.0], [1.0, 1.2]]
        );
        assert!(a.sample(0.5).unwrap_err().contains("categorical"));
    }

    #[test]
    fn every_point_of_the_speed_atlas_starts_from_its_own_periodic_start() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
        let text = std::fs::read_to_string(format!("{root}/atlas/speed.ron")).unwrap();
        let mut spec: Spec = ron::from_str(&text).unwrap();
        spec.scenario = format!("{root}/{}", spec.scenario);
        let res = Resolved::new(spec, false).unwrap_or_else(|e| panic!("{}", e.msg));
        let h = res.horizons[0];
        let mut starts = Vec::new();
        for p in 0..res.points.len() {
            let sc = res.scenario(p, h).unwrap();
            let model = biped_model::BipedModel::new(sc.model).unwrap();
            let own = traj_gen::InitialState::periodic(&model, &sc.gait).unwrap();
            assert_eq!(sc.initial_state, own, "point {p}");
            assert_eq!(
                (sc.gait.step_length, sc.gait.step_period),
                (res.points[p][0], res.points[p][1])
            );
            starts.push(sc.initial_state);
        }
        // each gait its own start, none the base's
        for (i, a) in starts.iter().enumerate() {
            assert!(starts[..i].iter().all(|b| b != a), "point {i}");
            assert_ne!(*a, res.base.initial_state);
        }
    }

    #[test]
    fn a_fixed_value_is_a_number_or_a_ron_literal() {
        let text = r#"Atlas(name: "t", scenario: "s.ron", fixed: [
            (path: "gait.steps", value: 6),
            (path: "initial_state", value: "Periodic"),
        ], axes: [(path: "gait.step_period", values: List([1.0]))])"#;
        let spec: Spec = ron::from_str(text).unwrap();
        assert_eq!(spec.fixed[0].set(), FieldSet::number("gait.steps", 6.0));
        assert_eq!(spec.fixed[1].set().value, SetValue::Ron("Periodic".into()));
        // a number is written as before (the digest of an old spec stays)
        assert_eq!(
            serde_json::to_value(&spec.fixed[0]).unwrap(),
            serde_json::json!({"path": "gait.steps", "value": 6.0})
        );
    }
}
