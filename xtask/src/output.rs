//! Files a run writes: summary.json, log.csv, events.csv, run.json.

use std::io::Write;
use std::path::Path;
use walker_sim::{RunResult, Summary};

/// Metadata of a run (for run.json).
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunMeta {
    pub git_revision: String,
    pub rustc: String,
    pub crate_version: &'static str,
    pub cpu_model: String,
    pub cores: usize,
    pub wall_time_s: f64,
    pub command: Vec<String>,
    pub started_unix_s: u64,
}

impl RunMeta {
    pub fn collect(wall_time_s: f64) -> Self {
        let git = std::process::Command::new("git")
            .args(["rev-parse", "HEAD"])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_else(|| "unknown".into());
        let dirty = std::process::Command::new("git")
            .args(["status", "--porcelain", "--untracked-files=no"])
            .output()
            .ok()
            .map(|o| !o.stdout.is_empty())
            .unwrap_or(false);
        let rustc = std::process::Command::new("rustc")
            .arg("--version")
            .output()
            .ok()
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_else(|| "unknown".into());
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("model name"))
                    .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        Self {
            git_revision: if dirty { format!("{git}+dirty") } else { git },
            rustc,
            crate_version: env!("CARGO_PKG_VERSION"),
            cpu_model: cpu,
            cores: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
            wall_time_s,
            command: std::env::args().collect(),
            started_unix_s: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0),
        }
    }
}

fn csv_f(v: f64) -> String {
    // shortest round-trip representation: the CSV is bit-exact
    format!("{v:?}")
}

/// Scalar columns of log.csv after the vector blocks, with their values.
const SCALAR_COLUMNS: [&str; 12] = [
    "hip_x",
    "hip_y",
    "tip_x",
    "tip_y",
    "stance_foot_x",
    "solve_ms",
    "prep_ms",
    "linearize_ms",
    "qp_ms",
    "line_search_ms",
    "observer_ms",
    "max_slack",
];

fn scalar_values(row: &walker_sim::LogRow) -> [f64; 12] {
    [
        row.hip[0],
        row.hip[1],
        row.tip[0],
        row.tip[1],
        row.stance_foot_x,
        row.solve_ms,
        row.prep_ms,
        row.linearize_ms,
        row.qp_ms,
        row.line_search_ms,
        row.observer_ms,
        row.max_slack,
    ]
}

const VECTOR_COLUMNS: [&str; 7] = [
    "theta",
    "thetadot",
    "theta_ref",
    "tau",
    "tau_nmpc",
    "td_true",
    "td_hat",
];
const TRAILING_COLUMNS: [&str; 4] = ["status", "iterations", "warm", "fallback"];

/// The header of log.csv (one tidy table: time first, SI units, radians).
pub fn log_header() -> Vec<String> {
    let mut h = vec!["t".to_string(), "phase".into(), "step".into()];
    for name in VECTOR_COLUMNS {
        for k in 1..=5 {
            h.push(format!("{name}{k}"));
        }
    }
    h.extend(SCALAR_COLUMNS.map(String::from));
    h.extend(TRAILING_COLUMNS.map(String::from));
    h
}

/// The cells of one log.csv row, in the order of [`log_header`].
pub fn log_cells(row: &walker_sim::LogRow) -> Vec<String> {
    let mut c = vec![csv_f(row.t), row.phase.to_string(), row.step.to_string()];
    for a in [
        &row.theta,
        &row.thetadot,
        &row.theta_ref,
        &row.tau,
        &row.tau_nmpc,
        &row.td_true,
        &row.td_hat,
    ] {
        c.extend(a.iter().map(|v| csv_f(*v)));
    }
    c.extend(scalar_values(row).map(csv_f));
    c.push(row.status.to_string());
    c.push(row.iterations.to_string());
    c.push(row.warm.to_string());
    c.push(row.fallback.to_string());
    c
}

/// Write log.csv.
pub fn write_log(path: &Path, r: &RunResult) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(f, "{}", log_header().join(","))?;
    for row in &r.rows {
        writeln!(f, "{}", log_cells(row).join(","))?;
    }
    f.flush()
}

/// Write events.csv.
pub fn write_events(path: &Path, r: &RunResult) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(f, "t,step,kind,detail")?;
    for e in &r.events {
        writeln!(
            f,
            "{},{},{},\"{}\"",
            csv_f(e.t),
            e.step,
            e.kind,
            e.detail.replace('"', "'")
        )?;
    }
    f.flush()
}

/// Write every output of a run.
pub fn write_run(dir: &Path, r: &RunResult, meta: &RunMeta) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&r.summary)? + "\n",
    )?;
    write_log(&dir.join("log.csv"), r)?;
    write_events(&dir.join("events.csv"), r)?;
    let run = serde_json::json!({
        "schema": "biped-nmpc/run/1",
        "scenario_name": r.scenario.name,
        "seed": r.scenario.seed,
        "backend": r.summary.backend,
        "ndo": r.summary.ndo,
        "meta": meta,
        "scenario": r.scenario,
        "scenario_ron": r.scenario.to_ron(),
    });
    std::fs::write(
        dir.join("run.json"),
        serde_json::to_string_pretty(&run)? + "\n",
    )?;
    // failed ticks: their exact problems, replayable with `cargo xtask solve --ocp`
    let fdir = dir.join("failures");
    if fdir.exists() {
        std::fs::remove_dir_all(&fdir)?;
    }
    if !r.failures.is_empty() {
        std::fs::create_dir_all(&fdir)?;
        for (k, f) in r.failures.iter().enumerate() {
            let name = format!("tick_{k:03}_t{:.3}_{}.json", f.t, f.status);
            std::fs::write(
                fdir.join(name),
                serde_json::to_string_pretty(&f.instance)? + "\n",
            )?;
        }
    }
    Ok(())
}

/// Print the summary table.
pub fn print_summary(s: &Summary) {
    println!(
        "scenario {}  backend {}  ndo {}",
        s.scenario,
        s.backend,
        if s.ndo { "on" } else { "off" }
    );
    println!(
        "  status            {}{}",
        s.status,
        s.fall_reason
            .as_ref()
            .map(|r| format!(" ({r})"))
            .unwrap_or_default()
    );
    println!(
        "  steps             {}/{}   sim time {:.2} s",
        s.steps_completed, s.steps_planned, s.sim_time_s
    );
    println!(
        "  RMS error [deg]   {:.3} (per joint {:.3} {:.3} {:.3} {:.3} {:.3}), max {:.3}",
        s.rms_tracking_error_deg_all,
        s.rms_tracking_error_deg[0],
        s.rms_tracking_error_deg[1],
        s.rms_tracking_error_deg[2],
        s.rms_tracking_error_deg[3],
        s.rms_tracking_error_deg[4],
        s.max_tracking_error_deg
    );
    println!(
        "  peak |tau| [N m]  {:.1} {:.1} {:.1} {:.1} {:.1}   saturated steps {}",
        s.peak_torque_nm[0],
        s.peak_torque_nm[1],
        s.peak_torque_nm[2],
        s.peak_torque_nm[3],
        s.peak_torque_nm[4],
        s.torque_saturation_count
    );
    println!(
        "  solve [ms]        p50 {:.2}  p95 {:.2}  max {:.2}   failures {}  not converged {}  fallbacks {}  mean iterations {:.2}",
        s.solve_time_ms.p50, s.solve_time_ms.p95, s.solve_time_ms.max, s.solver_failures, s.solver_not_converged, s.fallbacks, s.mean_iterations
    );
    let t = &s.timing_ms;
    println!(
        "  per tick [ms]     linearize p50 {:.3}  QP p50 {:.3}  line search p50 {:.3}  observer p50 {:.3}",
        t.linearize.p50, t.qp.p50, t.line_search.p50, t.observer.p50
    );
    if s.preparation_time_ms.max > 0.0 {
        println!(
            "  RTI split [ms]    preparation p50 {:.3} p95 {:.3}   feedback p50 {:.3} p95 {:.3}",
            s.preparation_time_ms.p50,
            s.preparation_time_ms.p95,
            s.solve_time_ms.p50,
            s.solve_time_ms.p95
        );
    }
    if let Some(e) = s.disturbance_estimate_rms_error_nm {
        println!("  NDO estimate RMS error (SSP) {e:.3} N m");
    }
    if s.soft_limit_ticks > 0 {
        println!(
            "  soft limits       relaxed in {} ticks, largest slack {:.4} rad (events.csv: soft_limit_relaxed)",
            s.soft_limit_ticks, s.max_slack_rad
        );
    }
    println!(
        "  contact violations {}  joint-limit violations {}  initial |Δθ̇| {:.4} rad/s  max CoP {:.3} m  real-time factor {:.2}",
        s.contact_violations, s.joint_limit_violations, s.initial_velocity_correction, s.max_cop_offset_m, s.real_time_factor
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_header_and_rows_have_the_same_columns() {
        let row = walker_sim::LogRow {
            t: 0.5,
            phase: biped_model::Phase::Ssp,
            step: 1,
            theta: [0.1; 5],
            thetadot: [0.2; 5],
            theta_ref: [0.3; 5],
            tau: [1.0; 5],
            tau_nmpc: [2.0; 5],
            td_true: [3.0; 5],
            td_hat: [4.0; 5],
            hip: [0.1, 0.58],
            tip: [0.2, 0.0],
            stance_foot_x: 0.36,
            solve_ms: 1.5,
            prep_ms: 0.1,
            linearize_ms: 0.5,
            qp_ms: 0.7,
            line_search_ms: 0.2,
            observer_ms: 0.01,
            max_slack: 0.25,
            status: nmpc_core::SolveStatus::Converged,
            iterations: 2,
            warm: true,
            fallback: false,
        };
        let h = log_header();
        let c = log_cells(&row);
        assert_eq!(h.len(), c.len());
        let at = |name: &str| c[h.iter().position(|x| x == name).unwrap()].clone();
        assert_eq!(at("stance_foot_x"), "0.36");
        assert_eq!(at("prep_ms"), "0.1");
        assert_eq!(at("observer_ms"), "0.01");
        assert_eq!(at("max_slack"), "0.25");
        assert_eq!(at("status"), "converged");
        assert_eq!(at("theta_ref5"), "0.3");
        for required in [
            "t",
            "phase",
            "step",
            "theta1",
            "thetadot5",
            "theta_ref1",
            "tau1",
            "td_true1",
            "td_hat5",
            "hip_x",
            "hip_y",
            "tip_x",
            "tip_y",
            "solve_ms",
            "status",
        ] {
            assert!(h.iter().any(|x| x == required), "{required}");
        }
    }
}
