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

const VECTOR_COLUMNS: [&str; 8] = [
    "theta",
    "thetadot",
    "theta_ref",
    "theta_ref_nominal",
    "tau",
    "tau_nmpc",
    "td_true",
    "td_hat",
];
const TRAILING_COLUMNS: [&str; 4] = ["status", "iterations", "warm", "fallback"];

/// Columns after every other one, only in the log of a run with a
/// `sensors` section: what the law saw (`theta`/`thetadot` are the truth).
const MEASURED_COLUMNS: [&str; 2] = ["theta_meas", "thetadot_meas"];

/// The header of log.csv (one tidy table: time first, SI units, radians);
/// `measured`: with the measured-state columns.
pub fn log_header_with(measured: bool) -> Vec<String> {
    let mut h = vec!["t".to_string(), "phase".into(), "step".into()];
    for name in VECTOR_COLUMNS {
        for k in 1..=5 {
            h.push(format!("{name}{k}"));
        }
    }
    h.extend(SCALAR_COLUMNS.map(String::from));
    h.extend(TRAILING_COLUMNS.map(String::from));
    if measured {
        for name in MEASURED_COLUMNS {
            for k in 1..=5 {
                h.push(format!("{name}{k}"));
            }
        }
    }
    h
}

/// Whether a log has the measured-state columns.
fn has_measured(rows: &[walker_sim::LogRow]) -> bool {
    rows.first().is_some_and(|r| r.theta_meas.is_some())
}

/// The cells of one log.csv row, in the order of [`log_header_with`]
/// (the measured columns when the row has them).
pub fn log_cells(row: &walker_sim::LogRow) -> Vec<String> {
    let mut c = vec![csv_f(row.t), label(&row.phase), row.step.to_string()];
    for a in [
        &row.theta,
        &row.thetadot,
        &row.theta_ref,
        &row.theta_ref_nominal,
        &row.tau,
        &row.tau_nmpc,
        &row.td_true,
        &row.td_hat,
    ] {
        c.extend(a.iter().map(|v| csv_f(*v)));
    }
    c.extend(scalar_values(row).map(csv_f));
    c.push(label(&row.status));
    c.push(row.iterations.to_string());
    c.push(row.warm.to_string());
    c.push(row.fallback.to_string());
    for a in [&row.theta_meas, &row.thetadot_meas].into_iter().flatten() {
        c.extend(a.iter().map(|v| csv_f(*v)));
    }
    c
}

/// A CSV writer over `w` (RFC 4180: fields quoted only when they need it,
/// quotes doubled, `\n` line ends). Every record is given as string fields,
/// so each value is written exactly as formatted here.
pub fn csv_writer<W: Write>(w: W) -> csv::Writer<W> {
    csv::WriterBuilder::new().from_writer(w)
}

/// The text of a label of the simulation (`LogRow::phase`, `LogRow::status`,
/// `Event::kind`) through `Display`, whatever the label's type.
pub fn label(v: &impl std::fmt::Display) -> String {
    v.to_string()
}

/// Whether a log row is in double support.
pub fn is_dsp(row: &walker_sim::LogRow) -> bool {
    row.phase == biped_model::Phase::Dsp
}

/// Write the rows of log.csv to `w`.
pub fn write_log_to<W: Write>(w: W, rows: &[walker_sim::LogRow]) -> csv::Result<()> {
    let mut c = csv_writer(w);
    c.write_record(log_header_with(has_measured(rows)))?;
    for row in rows {
        c.write_record(log_cells(row))?;
    }
    c.flush()?;
    Ok(())
}

/// Write log.csv.
pub fn write_log(path: &Path, r: &RunResult) -> std::io::Result<()> {
    write_log_to(std::fs::File::create(path)?, &r.rows).map_err(std::io::Error::from)
}

/// The header of events.csv.
pub const EVENTS_HEADER: [&str; 4] = ["t", "step", "kind", "detail"];

/// The cells of one events.csv row, in the order of [`EVENTS_HEADER`].
pub fn event_cells(e: &walker_sim::Event) -> [String; 4] {
    [
        csv_f(e.t),
        e.step.to_string(),
        label(&e.kind),
        e.detail.clone(),
    ]
}

/// Write the events of a run as events.csv to `w`.
pub fn write_events_to<W: Write>(w: W, events: &[walker_sim::Event]) -> csv::Result<()> {
    let mut c = csv_writer(w);
    c.write_record(EVENTS_HEADER)?;
    for e in events {
        c.write_record(event_cells(e))?;
    }
    c.flush()?;
    Ok(())
}

/// Write events.csv.
pub fn write_events(path: &Path, r: &RunResult) -> std::io::Result<()> {
    write_events_to(std::fs::File::create(path)?, &r.events).map_err(std::io::Error::from)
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
    // a run that is not `completed` is shown in red (ANSI) with its cause
    let (on, off) = if s.status == walker_sim::RunStatus::Completed {
        ("\x1b[32m", "\x1b[0m")
    } else {
        ("\x1b[31m", "\x1b[0m")
    };
    let color = std::io::IsTerminal::is_terminal(&std::io::stdout());
    let (on, off) = if color { (on, off) } else { ("", "") };
    println!(
        "  status            {on}{}{}{off}",
        s.status,
        s.cause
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
        "  vs nominal [deg]  RMS {:.3}, max {:.3} (the schedule before any re-phasing)",
        s.rms_tracking_error_nominal_deg_all, s.max_tracking_error_nominal_deg
    );
    println!(
        "  touchdowns        |Δt| mean {:.1} ms max {:.1} ms   |Δx| mean {:.4} m max {:.4} m   re-phasing failures {}",
        s.touchdown_timing_error_ms.mean_abs,
        s.touchdown_timing_error_ms.max_abs,
        s.step_length_error_m.mean_abs,
        s.step_length_error_m.max_abs,
        s.rephase_failures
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
        "  contact violations {} ({:.1} ms in total)  joint-limit violations {}  initial |Δθ̇| {:.4} rad/s  max CoP {:.3} m  real-time factor {:.2}",
        s.contact_violations, s.contact_violation_time_s * 1e3, s.joint_limit_violations, s.initial_velocity_correction, s.max_cop_offset_m, s.real_time_factor
    );
    if s.bad_measurements > 0 {
        println!(
            "  bad measurements  {} (events.csv: bad_measurement)",
            s.bad_measurements
        );
    }
    if let Some(x) = &s.sensing {
        println!(
            "  sensing           angle error RMS {:.2e} rad, rate error RMS {:.3} rad/s (max {:.3}), delay {} steps, torque chatter RMS Δτ {:.3} N m",
            x.angle_error_rms_rad, x.rate_error_rms_rad_s, x.rate_error_max_rad_s, x.delay_steps, x.torque_chatter_rms_nm_all
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_header_and_rows_have_the_same_columns() {
        let mut row = crate::report::tests::one_step_runs().0.rows[0].clone();
        // distinct values, so that a column written in the wrong place shows
        row.t = 0.5;
        row.theta_ref = [0.3; 5];
        row.stance_foot_x = 0.36;
        row.prep_ms = 0.1;
        row.observer_ms = 0.01;
        row.max_slack = 0.25;
        row.tip = [0.2, 0.1 + 0.2];
        let h = log_header_with(false);
        let c = log_cells(&row);
        assert_eq!(h.len(), c.len());
        let at = |name: &str| c[h.iter().position(|x| x == name).unwrap()].clone();
        assert_eq!(at("t"), "0.5");
        assert_eq!(at("stance_foot_x"), "0.36");
        assert_eq!(at("prep_ms"), "0.1");
        assert_eq!(at("observer_ms"), "0.01");
        assert_eq!(at("max_slack"), "0.25");
        assert_eq!(at("status"), row.status.to_string());
        assert_eq!(at("phase"), row.phase.to_string());
        assert_eq!(at("theta_ref5"), "0.3");
        assert_eq!(at("tip_x"), "0.2");
        // shortest round-trip form: the CSV is bit-exact
        assert_eq!(at("tip_y"), "0.30000000000000004");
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
        // through the writer: the same cells, one header, one record
        let mut buf = Vec::new();
        write_log_to(&mut buf, std::slice::from_ref(&row)).unwrap();
        let mut r = csv::Reader::from_reader(buf.as_slice());
        let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
        assert_eq!(header, h);
        let records: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
        assert_eq!(records.len(), 1);
        assert_eq!(records[0].iter().collect::<Vec<_>>(), c);
    }

    #[test]
    fn measured_columns_come_last_and_only_with_a_sensors_section() {
        let plain = crate::report::tests::one_step_runs().0.rows[0].clone();
        assert!(plain.theta_meas.is_none());
        let mut buf = Vec::new();
        write_log_to(&mut buf, std::slice::from_ref(&plain)).unwrap();
        let header = String::from_utf8(buf).unwrap();
        assert!(!header.contains("_meas"), "{header}");
        let mut row = plain.clone();
        row.theta_meas = Some([0.125, 0.25, 0.5, 1.0, 2.0]);
        row.thetadot_meas = Some([-0.125, -0.25, -0.5, -1.0, -2.0]);
        let h = log_header_with(true);
        let c = log_cells(&row);
        assert_eq!(h.len(), c.len());
        // the columns of a log without sensors, unchanged and in order, first
        assert_eq!(h[..h.len() - 10], log_header_with(false)[..]);
        assert_eq!(c[..c.len() - 10], log_cells(&plain)[..]);
        let at = |name: &str| c[h.iter().position(|x| x == name).unwrap()].clone();
        assert_eq!(at("theta_meas1"), "0.125");
        assert_eq!(at("theta_meas5"), "2.0");
        assert_eq!(at("thetadot_meas1"), "-0.125");
        assert_eq!(at("thetadot_meas5"), "-2.0");
        let mut buf = Vec::new();
        write_log_to(&mut buf, std::slice::from_ref(&row)).unwrap();
        let mut r = csv::Reader::from_reader(buf.as_slice());
        let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
        assert_eq!(header, h);
    }

    #[test]
    fn event_details_with_commas_quotes_and_newlines_round_trip() {
        let mut events = crate::report::tests::one_step_runs().0.events.clone();
        assert!(events.len() > 1, "a one-step walk logs events");
        let detail = "worst: q2 lower, stage 11 \"soft\" limit\nsecond line, \"quoted, twice\"";
        events[0].detail = detail.to_string();
        let mut buf = Vec::new();
        write_events_to(&mut buf, &events).unwrap();
        let text = String::from_utf8(buf.clone()).unwrap();
        assert!(text.starts_with("t,step,kind,detail\n"), "{text}");
        let mut r = csv::Reader::from_reader(buf.as_slice());
        assert_eq!(r.headers().unwrap(), EVENTS_HEADER.as_slice());
        let records: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
        assert_eq!(records.len(), events.len());
        for (rec, e) in records.iter().zip(&events) {
            assert_eq!(rec.len(), 4);
            assert_eq!(&rec[0], format!("{:?}", e.t));
            assert_eq!(&rec[1], e.step.to_string());
            assert_eq!(&rec[2], e.kind.to_string());
            assert_eq!(&rec[3], e.detail);
        }
        assert_eq!(&records[0][3], detail);
    }
}
