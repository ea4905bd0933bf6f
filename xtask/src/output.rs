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

/// Write log.csv.
pub fn write_log(path: &Path, r: &RunResult) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut h = vec!["t".to_string(), "phase".into(), "step".into()];
    for name in [
        "theta",
        "thetadot",
        "theta_ref",
        "tau",
        "tau_nmpc",
        "td_true",
        "td_hat",
    ] {
        for k in 1..=5 {
            h.push(format!("{name}{k}"));
        }
    }
    h.extend(
        [
            "hip_x",
            "hip_y",
            "tip_x",
            "tip_y",
            "solve_ms",
            "status",
            "iterations",
            "warm",
            "fallback",
        ]
        .map(String::from),
    );
    writeln!(f, "{}", h.join(","))?;
    for row in &r.rows {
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
        c.extend([row.hip[0], row.hip[1], row.tip[0], row.tip[1], row.stance_foot_x, row.solve_ms, row.prep_ms].map(csv_f));
        c.push(row.status.to_string());
        c.push(row.iterations.to_string());
        c.push(row.warm.to_string());
        c.push(row.fallback.to_string());
        writeln!(f, "{}", c.join(","))?;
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
        "  solve [ms]        p50 {:.2}  p95 {:.2}  max {:.2}   failures {}  fallbacks {}  mean iterations {:.2}",
        s.solve_time_ms.p50, s.solve_time_ms.p95, s.solve_time_ms.max, s.solver_failures, s.fallbacks, s.mean_iterations
    );
    if s.preparation_time_ms.max > 0.0 {
        println!(
            "  RTI split [ms]    preparation p50 {:.3} p95 {:.3}   feedback p50 {:.3} p95 {:.3}",
            s.preparation_time_ms.p50, s.preparation_time_ms.p95, s.solve_time_ms.p50, s.solve_time_ms.p95
        );
    }
    if let Some(e) = s.disturbance_estimate_rms_error_nm {
        println!("  NDO estimate RMS error (SSP) {e:.3} N m");
    }
    println!(
        "  contact violations {}  joint-limit violations {}  initial |Δθ̇| {:.4} rad/s  max CoP {:.3} m  real-time factor {:.2}",
        s.contact_violations, s.joint_limit_violations, s.initial_velocity_correction, s.max_cop_offset_m, s.real_time_factor
    );
}
