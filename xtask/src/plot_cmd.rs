//! `cargo xtask plot`: the figures and report of `walk`, drawn from a run's
//! files (DIR/log.csv, events.csv, summary.json, run.json) instead of from
//! the run in memory. Both commands draw through [`RunData`]: `walk` fills
//! it from its [`RunResult`], `plot` from the files, so there is one
//! plotting code path.
//!
//! Logs of other simulators (examples/mujoco_walk.py) are read too: cells may
//! be `NaN` or empty, and only the columns the figures need are required;
//! the others (thetadot, theta_ref_nominal, tau_nmpc, td_true, td_hat, the
//! times, max_slack; status and counters, which no figure draws) are NaN
//! (or a neutral value) when absent.

use crate::CmdError;
use biped_model::Phase;
use nmpc_core::SolveStatus;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use walker_sim::{LogRow, RunResult, Scenario};

#[derive(clap::Args)]
pub struct Args {
    /// Folder of a run (`walk --out`, or examples/mujoco_walk.py's
    /// `--out`/ndo): reads log.csv, and events.csv, summary.json, run.json
    /// where present; DIR/compare/ is the companion when there is one.
    #[arg(long)]
    pub run: PathBuf,
    /// A second run to draw beside it (default: DIR/compare/ if present).
    #[arg(long)]
    pub compare: Option<PathBuf>,
    /// Output folder of plots/*.svg and report.html (default: the run's folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Scenario of a run without run.json (its limits, model and control
    /// period are drawn).
    #[arg(long, default_value = "scenarios/paper.ron")]
    pub scenario: PathBuf,
}

/// One event row (events.csv).
#[derive(Debug, Clone)]
pub struct EventRow {
    pub t: f64,
    pub step: usize,
    pub kind: String,
    pub detail: String,
}

/// What the figures and the report draw of one run.
#[derive(Debug, Clone)]
pub struct RunData {
    /// One row per control tick.
    pub rows: Vec<LogRow>,
    /// The run's events.
    pub events: Vec<EventRow>,
    /// summary.json as written (`walk`'s [`walker_sim::Summary`], or another
    /// simulator's subset of it); missing fields are shown as missing.
    pub summary: serde_json::Value,
    /// The scenario (run.json's, else the one given).
    pub scenario: Scenario,
}

impl RunData {
    /// The data of a run in memory (exactly what its files hold).
    pub fn from_run(r: &RunResult) -> Self {
        Self {
            rows: r.rows.clone(),
            events: r
                .events
                .iter()
                .map(|e| EventRow {
                    t: e.t,
                    step: e.step,
                    kind: e.kind.as_str().to_string(),
                    detail: e.detail.clone(),
                })
                .collect(),
            summary: serde_json::to_value(&r.summary).unwrap_or(serde_json::Value::Null),
            scenario: r.scenario.clone(),
        }
    }

    /// A summary field by its dotted path (`solve_time_ms.p50`).
    pub fn field(&self, path: &str) -> Option<&serde_json::Value> {
        path.split('.')
            .try_fold(&self.summary, |v, k| v.get(k))
            .filter(|v| !v.is_null())
    }

    /// A numeric summary field.
    pub fn num(&self, path: &str) -> Option<f64> {
        self.field(path).and_then(serde_json::Value::as_f64)
    }

    /// Whether the observer was fed back (summary `ndo`; false if unknown).
    pub fn ndo(&self) -> bool {
        self.field("ndo")
            .and_then(serde_json::Value::as_bool)
            .unwrap_or(false)
    }

    /// RMS of θ − θ_ref per joint [deg]: the summary's, else from the log.
    pub fn rms_deg(&self) -> [f64; 5] {
        let from_summary: Option<Vec<f64>> = self
            .field("rms_tracking_error_deg")
            .and_then(|v| v.as_array())
            .and_then(|a| a.iter().map(serde_json::Value::as_f64).collect());
        if let Some(v) = from_summary.filter(|v| v.len() == 5) {
            return std::array::from_fn(|k| v[k]);
        }
        std::array::from_fn(|k| rms(self.rows.iter().map(|r| r.theta[k] - r.theta_ref[k])))
    }

    /// RMS of θ − θ_ref over all joints [deg]: the summary's, else from the log.
    pub fn rms_all_deg(&self) -> f64 {
        self.num("rms_tracking_error_deg_all").unwrap_or_else(|| {
            rms(self
                .rows
                .iter()
                .flat_map(|r| (0..5).map(|k| r.theta[k] - r.theta_ref[k])))
        })
    }

    /// Solve time p50, p95, max [ms]: the summary's, else from the log.
    pub fn solve_ms(&self) -> [f64; 3] {
        let s = ["p50", "p95", "max"].map(|q| self.num(&format!("solve_time_ms.{q}")));
        if let [Some(a), Some(b), Some(c)] = s {
            return [a, b, c];
        }
        let v: Vec<f64> = self
            .rows
            .iter()
            .map(|r| r.solve_ms)
            .filter(|x| x.is_finite())
            .collect();
        let d = walker_sim::Distribution::of(&v);
        [d.p50, d.p95, d.max]
    }
}

/// RMS in degrees of angles in radians (finite values only; NaN if none).
fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut sq, mut n) = (0.0, 0usize);
    for e in v.filter(|e| e.is_finite()) {
        sq += e.to_degrees() * e.to_degrees();
        n += 1;
    }
    if n == 0 {
        f64::NAN
    } else {
        (sq / n as f64).sqrt()
    }
}

/// Vector blocks of log.csv (columns NAME1…NAME5) every log must have.
pub const REQUIRED_VECTORS: [&str; 3] = ["theta", "theta_ref", "tau"];
/// Scalar columns every log must have.
pub const REQUIRED_SCALARS: [&str; 5] = ["hip_x", "hip_y", "tip_x", "tip_y", "stance_foot_x"];
/// Columns of a log.csv by name, and the file for messages.
struct Columns<'a> {
    file: &'a Path,
    index: HashMap<String, usize>,
}

impl Columns<'_> {
    fn err(&self, line: usize, col: &str, what: &str) -> CmdError {
        CmdError::usage(format!(
            "{}: line {line}, column `{col}`: {what}",
            self.file.display()
        ))
    }
    fn cell<'r>(&self, rec: &'r csv::StringRecord, col: &str) -> Option<&'r str> {
        self.index.get(col).and_then(|&i| rec.get(i)).map(str::trim)
    }
    /// A float cell (`NaN` or empty: NaN; absent optional column: NaN).
    fn f(&self, rec: &csv::StringRecord, line: usize, col: &str) -> Result<f64, CmdError> {
        match self.cell(rec, col) {
            None | Some("") => Ok(f64::NAN),
            Some(s) => s
                .parse()
                .map_err(|_| self.err(line, col, &format!("`{s}` is not a number"))),
        }
    }
    fn v5(&self, rec: &csv::StringRecord, line: usize, name: &str) -> Result<[f64; 5], CmdError> {
        let mut v = [0.0; 5];
        for (k, x) in v.iter_mut().enumerate() {
            *x = self.f(rec, line, &format!("{name}{}", k + 1))?;
        }
        Ok(v)
    }
    fn flag(&self, rec: &csv::StringRecord, line: usize, col: &str) -> Result<bool, CmdError> {
        match self.cell(rec, col) {
            None | Some("") | Some("false") | Some("False") | Some("0") => Ok(false),
            Some("true") | Some("True") | Some("1") => Ok(true),
            Some(s) => Err(self.err(line, col, &format!("`{s}` is not true/false"))),
        }
    }
    fn int(&self, rec: &csv::StringRecord, line: usize, col: &str) -> Result<usize, CmdError> {
        match self.cell(rec, col) {
            None | Some("") => Ok(0),
            Some(s) => s
                .parse()
                .map_err(|_| self.err(line, col, &format!("`{s}` is not a step count"))),
        }
    }
}

fn phase(s: &str) -> Option<Phase> {
    [Phase::Ssp, Phase::Dsp]
        .into_iter()
        .find(|p| p.as_str() == s)
}

/// Read a log.csv (see the module docs for the columns).
///
/// # Errors
/// The file cannot be read, a required column is missing, a cell is not a
/// number (or phase, status, flag): the message names the file, line and column.
pub fn read_log(file: &Path) -> Result<Vec<LogRow>, CmdError> {
    let mut rd = csv::ReaderBuilder::new()
        .from_path(file)
        .map_err(|e| CmdError::usage(format!("cannot read {}: {e}", file.display())))?;
    let header = rd
        .headers()
        .map_err(|e| CmdError::usage(format!("{}: bad header: {e}", file.display())))?;
    let index: HashMap<String, usize> = header
        .iter()
        .enumerate()
        .map(|(i, h)| (h.trim().to_string(), i))
        .collect();
    let cols = Columns { file, index };
    let required = ["t", "phase", "step"]
        .into_iter()
        .map(String::from)
        .chain(
            REQUIRED_VECTORS
                .iter()
                .flat_map(|n| (1..=5).map(move |k| format!("{n}{k}"))),
        )
        .chain(REQUIRED_SCALARS.map(String::from));
    for c in required {
        if !cols.index.contains_key(&c) {
            return Err(CmdError::usage(format!(
                "{}: missing column `{c}`",
                file.display()
            )));
        }
    }
    let measured = cols.index.contains_key("theta_meas1");
    let mut rows = Vec::new();
    for (i, rec) in rd.records().enumerate() {
        let line = i + 2;
        let rec =
            rec.map_err(|e| CmdError::usage(format!("{}: line {line}: {e}", file.display())))?;
        rows.push(read_row(&cols, &rec, line, measured)?);
    }
    if rows.is_empty() {
        return Err(CmdError::usage(format!("{}: no rows", file.display())));
    }
    Ok(rows)
}

fn read_row(
    c: &Columns,
    rec: &csv::StringRecord,
    line: usize,
    measured: bool,
) -> Result<LogRow, CmdError> {
    let t = c.f(rec, line, "t")?;
    if !t.is_finite() {
        return Err(c.err(line, "t", "the time is not a finite number"));
    }
    let ph = c.cell(rec, "phase").unwrap_or("");
    let phase =
        phase(ph).ok_or_else(|| c.err(line, "phase", &format!("`{ph}` is not ssp or dsp")))?;
    let st = c.cell(rec, "status").unwrap_or("");
    let status = match st {
        "" => SolveStatus::Converged, // not drawn: a log without it plots
        s => SolveStatus::from_name(s)
            .ok_or_else(|| c.err(line, "status", &format!("unknown status `{s}`")))?,
    };
    let s = |col: &str| c.f(rec, line, col);
    Ok(LogRow {
        t,
        phase,
        step: c.int(rec, line, "step")?,
        theta: c.v5(rec, line, "theta")?,
        thetadot: c.v5(rec, line, "thetadot")?,
        theta_ref: c.v5(rec, line, "theta_ref")?,
        theta_ref_nominal: c.v5(rec, line, "theta_ref_nominal")?,
        tau: c.v5(rec, line, "tau")?,
        tau_nmpc: c.v5(rec, line, "tau_nmpc")?,
        td_true: c.v5(rec, line, "td_true")?,
        td_hat: c.v5(rec, line, "td_hat")?,
        hip: [s("hip_x")?, s("hip_y")?],
        tip: [s("tip_x")?, s("tip_y")?],
        stance_foot_x: s("stance_foot_x")?,
        solve_ms: s("solve_ms")?,
        prep_ms: s("prep_ms")?,
        linearize_ms: s("linearize_ms")?,
        qp_ms: s("qp_ms")?,
        line_search_ms: s("line_search_ms")?,
        observer_ms: s("observer_ms")?,
        max_slack: s("max_slack")?,
        status,
        iterations: c.int(rec, line, "iterations")?,
        warm: c.flag(rec, line, "warm")?,
        fallback: c.flag(rec, line, "fallback")?,
        theta_meas: if measured {
            Some(c.v5(rec, line, "theta_meas")?)
        } else {
            None
        },
        thetadot_meas: if measured {
            Some(c.v5(rec, line, "thetadot_meas")?)
        } else {
            None
        },
    })
}

/// Read events.csv (absent: no events).
fn read_events(file: &Path) -> Result<Vec<EventRow>, CmdError> {
    if !file.exists() {
        return Ok(Vec::new());
    }
    let bad = |e: &dyn std::fmt::Display| CmdError::usage(format!("{}: {e}", file.display()));
    let mut rd = csv::Reader::from_path(file).map_err(|e| bad(&e))?;
    let mut out = Vec::new();
    for (i, rec) in rd.records().enumerate() {
        let rec = rec.map_err(|e| bad(&e))?;
        let line = i + 2;
        let get = |k: usize| rec.get(k).unwrap_or("").to_string();
        out.push(EventRow {
            t: get(0)
                .parse()
                .map_err(|_| bad(&format!("line {line}, column `t`: not a number")))?,
            step: get(1)
                .parse()
                .map_err(|_| bad(&format!("line {line}, column `step`: not a step index")))?,
            kind: get(2),
            detail: get(3),
        });
    }
    Ok(out)
}

/// Read a run's folder. `fallback`: the scenario of a run without run.json.
///
/// # Errors
/// log.csv is missing or malformed, summary.json or run.json is not JSON.
pub fn read_run(
    dir: &Path,
    fallback: &dyn Fn() -> Result<Scenario, CmdError>,
) -> Result<RunData, CmdError> {
    let rows = read_log(&dir.join("log.csv"))?;
    let events = read_events(&dir.join("events.csv"))?;
    let json = |name: &str| -> Result<Option<serde_json::Value>, CmdError> {
        let p = dir.join(name);
        match std::fs::read_to_string(&p) {
            Err(_) => Ok(None),
            Ok(text) => serde_json::from_str(&text)
                .map(Some)
                .map_err(|e| CmdError::usage(format!("{}: not valid JSON: {e}", p.display()))),
        }
    };
    let summary = json("summary.json")?.unwrap_or(serde_json::Value::Null);
    let scenario = match json("run.json")? {
        Some(_) => crate::walk_cmd::load_scenario(&dir.join("run.json"))?,
        None => fallback()?,
    };
    Ok(RunData {
        rows,
        events,
        summary,
        scenario,
    })
}

pub fn run(args: Args) -> Result<(), CmdError> {
    let given = || crate::walk_cmd::load_scenario(&args.scenario);
    let primary = read_run(&args.run, &given)?;
    let same = || Ok(primary.scenario.clone());
    let compare = args.compare.clone().or_else(|| {
        let d = args.run.join("compare");
        d.join("log.csv").exists().then_some(d)
    });
    let companion = match &compare {
        Some(d) => Some(read_run(d, &same)?),
        None => None,
    };
    let out = args.out.clone().unwrap_or_else(|| args.run.clone());
    if let Some(line) = crate::report::comparison_of(&primary, companion.as_ref()) {
        println!("compare: {line}");
    }
    let page = crate::report::write_report_of(&out, &primary, companion.as_ref())
        .map_err(|e| CmdError::failed(format!("writing the report to {}: {e}", out.display())))?;
    println!("report: {}", page.display());
    println!("plots: {}", out.join("plots").display());
    Ok(())
}
