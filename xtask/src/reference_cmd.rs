//! `cargo xtask reference`: sample the reference gait of a scenario.
//!
//! ```text
//! cargo xtask reference --scenario FILE [--dt S] [--csv] [--out FILE]
//! ```
//!
//! Reads the top-level fields `model` (optional, `biped_model::ModelParams`,
//! default spec Section 2), `gait` (`traj_gen::GaitParams`) and
//! `initial_state` (`traj_gen::InitialState`, or `Periodic`: the gait's own
//! periodic start, as in walker-sim's scenarios) of a RON file: a gait-only
//! file or a partial scenario (other fields are skipped), or a complete
//! scenario, which is loaded and validated by walker-sim's scenario loader
//! as `walk` loads it. It builds the
//! reference and samples it every `--dt` seconds from 0 to the last
//! touchdown. `--csv` writes the samples to stdout, `--out FILE` to a file;
//! without `--csv` a short summary is printed (schedule, largest joint rate,
//! smallest knee angle). CSV columns (world frame, metres, radians):
//!
//! ```text
//! t,phase,step,theta1..theta5,thetadot1..thetadot5,thetaddot1..thetaddot5,hip_x,hip_y,tip_x,tip_y
//! ```

use crate::CmdError;
use biped_model::{relative_angles, BipedModel, ModelParams};
use serde::de::{self, Error as _, Visitor};
use serde::{Deserialize, Deserializer};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use traj_gen::{GaitParams, InitialState, RefSample, Reference};
use walker_sim::InitialStateSpec;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (RON) with the fields `gait`, `initial_state` and optionally `model`.
    #[arg(long, value_name = "FILE")]
    scenario: PathBuf,
    /// Sampling interval [s].
    #[arg(
        long,
        value_name = "S",
        default_value_t = 0.01,
        allow_hyphen_values = true
    )]
    dt: f64,
    /// Write the sampled reference as CSV to stdout (instead of the summary).
    #[arg(long)]
    csv: bool,
    /// Also write the CSV to this file.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

/// CSV header of the sampled reference.
pub fn csv_header() -> Vec<String> {
    let mut cols = vec!["t".to_string(), "phase".into(), "step".into()];
    for name in ["theta", "thetadot", "thetaddot"] {
        cols.extend((1..=5).map(|k| format!("{name}{k}")));
    }
    cols.extend(["hip_x", "hip_y", "tip_x", "tip_y"].map(String::from));
    cols
}

/// The fields of a scenario file the reference needs.
struct Inputs {
    model: ModelParams,
    gait: GaitParams,
    init: InitialState,
}

/// The reader of a gait-only file (scenarios/gait-*.ron, paper-gait.ron) or
/// of a partial scenario: `model` (optional, bare or `Some(…)`), `gait` and
/// `initial_state` (walker-sim's file form: explicit or `Periodic`); any
/// other field is skipped, except that the sections only a complete
/// scenario has are noted (such a file is read by walker-sim's loader).
#[derive(serde::Deserialize)]
#[serde(rename = "Scenario")]
struct GaitFile {
    #[serde(default, deserialize_with = "de_model")]
    model: Option<ModelParams>,
    #[serde(deserialize_with = "de_gait")]
    gait: GaitParams,
    #[serde(deserialize_with = "de_initial_state")]
    initial_state: InitialStateSpec,
    #[serde(default, deserialize_with = "present")]
    plant: bool,
    #[serde(default, deserialize_with = "present")]
    controller: bool,
    #[serde(default, deserialize_with = "present")]
    observer: bool,
    #[serde(default, deserialize_with = "present")]
    simulation: bool,
}

/// A field's value read as `T`, its error naming the field.
fn named<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D, name: &str) -> Result<T, D::Error> {
    T::deserialize(d).map_err(|e| D::Error::custom(format!("field `{name}`: {e}")))
}

fn de_gait<'de, D: Deserializer<'de>>(d: D) -> Result<GaitParams, D::Error> {
    named(d, "gait")
}

fn de_initial_state<'de, D: Deserializer<'de>>(d: D) -> Result<InitialStateSpec, D::Error> {
    named(d, "initial_state")
}

/// `model: (…)`, `model: Some((…))` or `model: None`.
fn de_model<'de, D: Deserializer<'de>>(d: D) -> Result<Option<ModelParams>, D::Error> {
    struct Model;
    impl<'de> Visitor<'de> for Model {
        type Value = Option<ModelParams>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("the model's parameters, `Some(…)` of them or `None`")
        }
        fn visit_none<E: de::Error>(self) -> Result<Self::Value, E> {
            Ok(None)
        }
        fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
            ModelParams::deserialize(d).map(Some)
        }
        fn visit_map<A: de::MapAccess<'de>>(self, map: A) -> Result<Self::Value, A::Error> {
            ModelParams::deserialize(de::value::MapAccessDeserializer::new(map)).map(Some)
        }
    }
    d.deserialize_any(Model)
        .map_err(|e| D::Error::custom(format!("field `model`: {e}")))
}

/// Whether the field is there (its value is skipped).
fn present<'de, D: Deserializer<'de>>(d: D) -> Result<bool, D::Error> {
    de::IgnoredAny::deserialize(d).map(|_| true)
}

/// Read the scenario file; errors name the file and the field. A complete
/// scenario (with `plant`, `controller`, `observer` and `simulation`) is
/// loaded and validated by walker-sim, as `walk` loads it; a gait-only file
/// or a partial scenario by [`GaitFile`].
fn load(path: &Path) -> Result<Inputs, CmdError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| CmdError::usage(format!("--scenario: cannot read `{shown}`: {e}")))?;
    let file: GaitFile = ron::Options::default()
        .from_str(&text)
        .map_err(|e| CmdError::usage(format!("--scenario `{shown}`: {e}")))?;
    if file.plant && file.controller && file.observer && file.simulation {
        let sc = walker_sim::Scenario::from_ron(&text, &format!("`{shown}`"))
            .map_err(|e| CmdError::usage(format!("--scenario {e}")))?;
        return Ok(Inputs {
            model: sc.model,
            gait: sc.gait,
            init: sc.initial_state,
        });
    }
    let model = file.model.unwrap_or_default();
    let init = file
        .initial_state
        .resolve(&model, &file.gait)
        .map_err(|(field, e)| {
            CmdError::usage(format!("--scenario `{shown}`: field `{field}`: {e}"))
        })?;
    Ok(Inputs {
        model,
        gait: file.gait,
        init,
    })
}

/// The cells of one CSV row, in the order of [`csv_header`]: time to 6
/// decimals, angles, rates, accelerations and points to 12.
fn csv_cells(s: &RefSample) -> Vec<String> {
    let mut c = vec![
        format!("{:.6}", s.t),
        s.phase.as_str().to_string(),
        s.step.to_string(),
    ];
    for v in [&s.theta, &s.thetadot, &s.thetaddot] {
        c.extend(v.iter().map(|x| format!("{x:.12}")));
    }
    c.extend([s.hip.x, s.hip.y, s.tip.x, s.tip.y].map(|x| format!("{x:.12}")));
    c
}

/// The samples as CSV text (header first).
fn csv_text(samples: &[RefSample]) -> Result<String, CmdError> {
    let fail = |e: &dyn std::fmt::Display| CmdError::failed(format!("writing the CSV: {e}"));
    let mut w = crate::output::csv_writer(Vec::new());
    w.write_record(csv_header()).map_err(|e| fail(&e))?;
    for s in samples {
        w.write_record(csv_cells(s)).map_err(|e| fail(&e))?;
    }
    let bytes = w.into_inner().map_err(|e| fail(&e))?;
    String::from_utf8(bytes).map_err(|e| fail(&e))
}

fn summary(r: &Reference, samples: &[RefSample], shown: &str) -> String {
    let g = r.gait();
    let mut o = String::new();
    let _ = writeln!(o, "reference of `{shown}`");
    let _ = writeln!(
        o,
        "gait: {} steps of {} m in {} s ({:.3} m/s), double support {:.0} %, hip {} m ({:+} m at double support), clearance {} m, trunk {} rad",
        g.steps,
        g.step_length,
        g.step_period,
        g.speed(),
        100.0 * g.dsp_fraction,
        g.hip_height,
        g.hip_offset,
        g.clearance,
        g.trunk_angle
    );
    let c = r.initial_velocity_correction();
    let _ = writeln!(
        o,
        "initial rates projected onto the rear-foot constraint: correction |Δθ̇|max = {:.4} rad/s",
        c.amax()
    );
    let _ = writeln!(
        o,
        "{:>4} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "step", "start", "liftoff", "touchdown", "stance_x", "rear_x", "next_x"
    );
    for s in r.steps() {
        let _ = writeln!(
            o,
            "{:>4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4}",
            s.index, s.start, s.liftoff, s.touchdown, s.stance_foot_x, s.rear_foot_x, s.next_foot_x
        );
    }
    let mut rate = (0.0f64, 0usize, 0.0f64);
    let mut knee = (f64::INFINITY, "", 0.0f64);
    for s in samples {
        for k in 0..5 {
            if s.thetadot[k].abs() > rate.0 {
                rate = (s.thetadot[k].abs(), k + 1, s.t);
            }
        }
        let q = relative_angles(&s.theta);
        for (i, name) in [(1, "stance knee q1"), (4, "swing knee q4")] {
            if q[i] < knee.0 {
                knee = (q[i], name, s.t);
            }
        }
    }
    let _ = writeln!(
        o,
        "samples: {} (t = 0 .. {:.4} s)",
        samples.len(),
        r.end_time()
    );
    let _ = writeln!(
        o,
        "max |θ̇_d| = {:.3} rad/s (θ̇{} at t = {:.3} s)",
        rate.0, rate.1, rate.2
    );
    let _ = writeln!(
        o,
        "min knee angle = {:.4} rad ({} at t = {:.3} s)",
        knee.0, knee.1, knee.2
    );
    o
}

pub fn run(args: Args) -> Result<(), CmdError> {
    if !(args.dt.is_finite() && args.dt > 0.0) {
        return Err(CmdError::usage(format!(
            "--dt must be a finite number > 0, got {}",
            args.dt
        )));
    }
    let shown = args.scenario.display().to_string();
    let inputs = load(&args.scenario)?;
    let model = BipedModel::new(inputs.model)
        .map_err(|e| CmdError::usage(format!("--scenario `{shown}`: field `model`: {e}")))?;
    let reference = Reference::new(&model, &inputs.gait, &inputs.init)
        .map_err(|e| CmdError::usage(format!("--scenario `{shown}`: {e}")))?;
    let end = reference.end_time();
    let n = (end / args.dt + 1e-9).floor() as usize;
    if n > 10_000_000 {
        return Err(CmdError::usage(format!(
            "--dt {} gives {} samples; use a larger interval",
            args.dt, n
        )));
    }
    let samples: Vec<RefSample> = (0..=n)
        .map(|i| reference.sample(i as f64 * args.dt))
        .collect();
    let need_csv = args.csv || args.out.is_some();
    let csv = if need_csv {
        csv_text(&samples)?
    } else {
        String::new()
    };
    if let Some(path) = &args.out {
        std::fs::write(path, &csv).map_err(|e| {
            CmdError::failed(format!("--out: cannot write `{}`: {e}", path.display()))
        })?;
    }
    let mut text = if args.csv {
        csv
    } else {
        summary(&reference, &samples, &shown)
    };
    if let (false, Some(path)) = (args.csv, &args.out) {
        let _ = writeln!(text, "CSV written to `{}`", path.display());
    }
    write_stdout(&text)
}

/// Write to stdout; a closed pipe (`| head`) is not an error.
fn write_stdout(text: &str) -> Result<(), CmdError> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(CmdError::failed(format!("cannot write to stdout: {e}")))
        }
        _ => Ok(()),
    }
}
