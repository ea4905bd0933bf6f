//! `cargo xtask sweep`: every combination of scenario × backend × observer ×
//! horizon through the closed loop, in parallel (rayon), deterministic
//! whatever the thread count; `sweep-merge` joins shard outputs. A shard is
//! `--shard K/N` or, inside a Slurm job array, the array task
//! ([`crate::batch::shard_from_env`]).

use crate::batch::{self, effective_shard, parse_shard, Shard};
use crate::walk_cmd::{load_scenario, parse_horizon, Backend, Horizon, OnOff};
use crate::CmdError;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use walker_sim::{RunOptions, Simulation};

#[derive(clap::Args)]
pub struct Args {
    /// Scenario files: comma-separated paths or glob patterns (`*` in the file name).
    #[arg(long, value_delimiter = ',', default_value = "scenarios/paper.ron")]
    scenarios: Vec<String>,
    /// Backends (comma-separated).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "sqp,riccati,riccati-rti,slsqp"
    )]
    backends: Vec<Backend>,
    /// Observer feedback (comma-separated).
    #[arg(long, value_enum, value_delimiter = ',', default_value = "on,off")]
    ndo: Vec<OnOff>,
    /// Horizons NPxNC (comma-separated) [default: 10x5,20x10,40x20; with
    /// --quick 10x5,20x10].
    #[arg(long, value_name = "NPxNC", value_delimiter = ',', value_parser = parse_horizon)]
    horizons: Option<Vec<Horizon>>,
    /// Smoke-test size: 1 step per run, horizons 10x5 and 20x10 (under two minutes).
    #[arg(long)]
    quick: bool,
    /// Run only the K-th of N deterministic slices of the combinations (`K/N`,
    /// 1-based); inside a Slurm job array the slice comes from
    /// SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT.
    #[arg(long, value_name = "K/N", value_parser = parse_shard)]
    shard: Option<Shard>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Output folder.
    #[arg(long, default_value = "out/sweep")]
    out: PathBuf,
}

#[derive(clap::Args)]
pub struct MergeArgs {
    /// Shard output folders (each with a sweep.json).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Output folder of the merged sweep.
    #[arg(long, default_value = "out/sweep")]
    out: PathBuf,
}

/// One combination.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Combo {
    /// Position in the full (unsharded) list.
    pub index: usize,
    /// Scenario file.
    pub scenario: String,
    /// Backend.
    pub backend: Backend,
    /// Observer feedback.
    pub ndo: bool,
    /// Np.
    pub np: usize,
    /// Nc.
    pub nc: usize,
}

/// One row of the sweep table.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Row {
    #[serde(flatten)]
    pub combo: Combo,
    pub status: String,
    pub steps: usize,
    #[serde(deserialize_with = "de_f64")]
    pub rms_deg: f64,
    #[serde(deserialize_with = "de_f64")]
    pub max_deg: f64,
    #[serde(deserialize_with = "de_f64")]
    pub peak_torque_nm: f64,
    pub saturation_count: usize,
    #[serde(deserialize_with = "de_f64")]
    pub solve_p50_ms: f64,
    #[serde(deserialize_with = "de_f64")]
    pub solve_p95_ms: f64,
    #[serde(deserialize_with = "de_f64")]
    pub solve_max_ms: f64,
    #[serde(deserialize_with = "de_f64")]
    pub prep_p50_ms: f64,
    #[serde(deserialize_with = "de_f64")]
    pub tick_p50_ms: f64,
    #[serde(deserialize_with = "de_f64")]
    pub tick_p95_ms: f64,
    pub solver_failures: usize,
    #[serde(deserialize_with = "de_f64")]
    pub real_time_factor: f64,
    pub ndo_rms_error_nm: Option<f64>,
    pub contact_violations: usize,
    #[serde(deserialize_with = "de_f64")]
    pub mean_iterations: f64,
    #[serde(deserialize_with = "de_f64")]
    pub wall_s: f64,
    pub note: String,
}

/// JSON has no NaN: serde_json writes `null`; read it back as NaN.
fn de_f64<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct SweepFile {
    schema: String,
    meta: serde_json::Value,
    shard: Option<String>,
    total_combinations: usize,
    rows: Vec<Row>,
}

fn expand_scenarios(spec: &[String]) -> Result<Vec<String>, CmdError> {
    let mut out = Vec::new();
    for part in spec.iter().map(|s| s.trim()).filter(|s| !s.is_empty()) {
        if part.contains('*') {
            let p = Path::new(part);
            let dir = p
                .parent()
                .filter(|d| !d.as_os_str().is_empty())
                .unwrap_or(Path::new("."));
            let pat = p.file_name().and_then(|f| f.to_str()).unwrap_or("");
            let (pre, post) = pat.split_once('*').unwrap_or((pat, ""));
            let mut found: Vec<String> = std::fs::read_dir(dir)
                .map_err(|e| {
                    CmdError::usage(format!("--scenarios: cannot read {}: {e}", dir.display()))
                })?
                .filter_map(|e| e.ok())
                .filter_map(|e| e.file_name().to_str().map(String::from))
                .filter(|n| {
                    n.starts_with(pre) && n.ends_with(post) && n.len() >= pre.len() + post.len()
                })
                .map(|n| dir.join(n).display().to_string())
                .collect();
            found.sort();
            if found.is_empty() {
                return Err(CmdError::usage(format!(
                    "--scenarios: `{part}` matches no file"
                )));
            }
            out.extend(found);
        } else {
            out.push(part.to_string());
        }
    }
    if out.is_empty() {
        return Err(CmdError::usage("--scenarios: no scenario given"));
    }
    Ok(out)
}

impl Row {
    /// The row of a combination that has not run (yet): status `error`, no figures.
    fn not_run(c: &Combo) -> Self {
        Self {
            combo: c.clone(),
            status: "error".into(),
            steps: 0,
            rms_deg: f64::NAN,
            max_deg: f64::NAN,
            peak_torque_nm: f64::NAN,
            saturation_count: 0,
            solve_p50_ms: f64::NAN,
            solve_p95_ms: f64::NAN,
            solve_max_ms: f64::NAN,
            prep_p50_ms: f64::NAN,
            tick_p50_ms: f64::NAN,
            tick_p95_ms: f64::NAN,
            solver_failures: 0,
            real_time_factor: f64::NAN,
            ndo_rms_error_nm: None,
            contact_violations: 0,
            mean_iterations: f64::NAN,
            wall_s: 0.0,
            note: String::new(),
        }
    }
}

fn run_combo(c: &Combo, quick: bool) -> Row {
    let t0 = std::time::Instant::now();
    let mut row = Row::not_run(c);
    let mut scenario = match load_scenario(Path::new(&c.scenario)) {
        Ok(s) => s,
        Err(e) => {
            row.note = e.msg;
            return row;
        }
    };
    if quick {
        scenario.gait.steps = scenario.gait.steps.min(1);
    }
    let backend = c.backend.settings();
    // keep the scenario's solver settings when it already uses that backend family
    let same = scenario.controller.solver.name() == backend.name()
        && !matches!(c.backend, Backend::SqpRti | Backend::RiccatiRti);
    let opts = RunOptions {
        backend: if same { None } else { Some(backend) },
        ndo: Some(c.ndo),
        horizon: Some((c.np, c.nc)),
    };
    let sim = match Simulation::new(&scenario, &opts) {
        Ok(s) => s,
        Err(e) => {
            let msg = e.to_string();
            row.status = if msg.contains("is not built") {
                "not_built".into()
            } else {
                "error".into()
            };
            row.note = msg;
            return row;
        }
    };
    let r = sim.run(|_, _| {});
    let s = &r.summary;
    row.status = s.status.to_string();
    row.steps = s.steps_completed;
    row.rms_deg = s.rms_tracking_error_deg_all;
    row.max_deg = s.max_tracking_error_deg;
    row.peak_torque_nm = s.peak_torque_nm.iter().copied().fold(0.0, f64::max);
    row.saturation_count = s.torque_saturation_count;
    row.solve_p50_ms = s.solve_time_ms.p50;
    row.solve_p95_ms = s.solve_time_ms.p95;
    row.solve_max_ms = s.solve_time_ms.max;
    row.prep_p50_ms = s.preparation_time_ms.p50;
    row.tick_p50_ms = s.tick_time_ms.p50;
    row.tick_p95_ms = s.tick_time_ms.p95;
    row.solver_failures = s.solver_failures;
    row.real_time_factor = s.real_time_factor;
    row.ndo_rms_error_nm = s.disturbance_estimate_rms_error_nm;
    row.contact_violations = s.contact_violations;
    row.mean_iterations = s.mean_iterations;
    row.note = s.cause.clone().unwrap_or_default();
    row.wall_s = t0.elapsed().as_secs_f64();
    row
}

/// Columns of sweep.csv.
const CSV_HEADER: [&str; 25] = [
    "index",
    "scenario",
    "backend",
    "ndo",
    "np",
    "nc",
    "status",
    "steps",
    "rms_deg",
    "max_deg",
    "peak_torque_nm",
    "saturation_count",
    "solve_p50_ms",
    "solve_p95_ms",
    "solve_max_ms",
    "prep_p50_ms",
    "tick_p50_ms",
    "tick_p95_ms",
    "solver_failures",
    "real_time_factor",
    "ndo_rms_error_nm",
    "contact_violations",
    "mean_iterations",
    "wall_s",
    "note",
];

/// A sweep.csv number: 6 decimals, empty when not finite.
fn f(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.6}")
    } else {
        String::new()
    }
}

/// The cells of one sweep.csv row, in the order of [`CSV_HEADER`].
fn csv_cells(r: &Row) -> [String; 25] {
    let c = &r.combo;
    [
        c.index.to_string(),
        c.scenario.clone(),
        c.backend.to_string(),
        c.ndo.to_string(),
        c.np.to_string(),
        c.nc.to_string(),
        r.status.clone(),
        r.steps.to_string(),
        f(r.rms_deg),
        f(r.max_deg),
        f(r.peak_torque_nm),
        r.saturation_count.to_string(),
        f(r.solve_p50_ms),
        f(r.solve_p95_ms),
        f(r.solve_max_ms),
        f(r.prep_p50_ms),
        f(r.tick_p50_ms),
        f(r.tick_p95_ms),
        r.solver_failures.to_string(),
        f(r.real_time_factor),
        r.ndo_rms_error_nm.map(f).unwrap_or_default(),
        r.contact_violations.to_string(),
        f(r.mean_iterations),
        f(r.wall_s),
        r.note.clone(),
    ]
}

/// Write the rows of sweep.csv to `w`.
fn write_csv_to<W: std::io::Write>(w: W, rows: &[Row]) -> csv::Result<()> {
    batch::write_csv(w, CSV_HEADER, rows.iter().map(csv_cells))
}

fn write_outputs(dir: &Path, file: &SweepFile) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    batch::write_json(&dir.join("sweep.json"), file)?;
    write_csv_to(std::fs::File::create(dir.join("sweep.csv"))?, &file.rows)?;
    std::fs::write(dir.join("sweep.md"), markdown(file))?;
    crate::sweep_plot::sweep_plot(&dir.join("sweep_time_vs_error.svg"), &file.rows)
        .map_err(|e| std::io::Error::other(e.to_string()))?;
    Ok(())
}

fn markdown(file: &SweepFile) -> String {
    let mut s = String::new();
    s.push_str("| scenario | backend | ndo | Np×Nc | status | steps | RMS [deg] | max [deg] | peak τ [N m] | sat. | solve p50 / p95 / max [ms] | prep p50 [ms] | tick p50 / p95 [ms] | fail | RTF |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in &file.rows {
        let c = &r.combo;
        let name = Path::new(&c.scenario)
            .file_stem()
            .and_then(|x| x.to_str())
            .unwrap_or(&c.scenario);
        s.push_str(&format!(
            "| {name} | {} | {} | {}×{} | {} | {} | {:.3} | {:.3} | {:.1} | {} | {:.3} / {:.3} / {:.3} | {:.3} | {:.3} / {:.3} | {} | {:.1} |\n",
            c.backend,
            if c.ndo { "on" } else { "off" },
            c.np,
            c.nc,
            r.status,
            r.steps,
            r.rms_deg,
            r.max_deg,
            r.peak_torque_nm,
            r.saturation_count,
            r.solve_p50_ms,
            r.solve_p95_ms,
            r.solve_max_ms,
            r.prep_p50_ms,
            r.tick_p50_ms,
            r.tick_p95_ms,
            r.solver_failures,
            r.real_time_factor
        ));
    }
    // speed ratio of the fastest backend over slsqp at equal settings
    let mut ratios = String::new();
    for r in file
        .rows
        .iter()
        .filter(|r| r.combo.backend == Backend::Slsqp && r.tick_p50_ms.is_finite())
    {
        let same = |o: &&Row| {
            o.combo.scenario == r.combo.scenario
                && o.combo.ndo == r.combo.ndo
                && o.combo.np == r.combo.np
                && o.combo.nc == r.combo.nc
                && o.combo.backend != Backend::Slsqp
                && o.tick_p50_ms.is_finite()
        };
        if let Some(best) = file
            .rows
            .iter()
            .filter(same)
            .min_by(|a, b| a.tick_p50_ms.total_cmp(&b.tick_p50_ms))
        {
            ratios.push_str(&format!(
                "| {} | {} | {}×{} | {} | {:.3} ms | {:.3} ms | **{:.0}×** | {:.3} vs {:.3} |\n",
                Path::new(&r.combo.scenario)
                    .file_stem()
                    .and_then(|x| x.to_str())
                    .unwrap_or(""),
                if r.combo.ndo { "on" } else { "off" },
                r.combo.np,
                r.combo.nc,
                best.combo.backend,
                best.tick_p50_ms,
                r.tick_p50_ms,
                r.tick_p50_ms / best.tick_p50_ms,
                best.rms_deg,
                r.rms_deg
            ));
        }
    }
    if !ratios.is_empty() {
        s.push_str("\nSpeed of the fastest backend over `slsqp` (median compute time per tick, preparation + feedback, same run):\n\n");
        s.push_str("| scenario | ndo | Np×Nc | fastest | its p50 | slsqp p50 | ratio | RMS [deg] fastest vs slsqp |\n|---|---|---|---|---|---|---|---|\n");
        s.push_str(&ratios);
    }
    s
}

pub fn run(args: Args) -> Result<(), CmdError> {
    let scenarios = expand_scenarios(&args.scenarios)?;
    let ndos: Vec<bool> = args.ndo.iter().map(|v| v.is_on()).collect();
    let horizons = match &args.horizons {
        Some(h) => h.clone(),
        None if args.quick => vec![Horizon { np: 10, nc: 5 }, Horizon { np: 20, nc: 10 }],
        None => vec![
            Horizon { np: 10, nc: 5 },
            Horizon { np: 20, nc: 10 },
            Horizon { np: 40, nc: 20 },
        ],
    };
    let mut combos = Vec::new();
    for sc in &scenarios {
        for &b in &args.backends {
            for &n in &ndos {
                for &Horizon { np, nc } in &horizons {
                    combos.push(Combo {
                        index: combos.len(),
                        scenario: sc.clone(),
                        backend: b,
                        ndo: n,
                        np,
                        nc,
                    });
                }
            }
        }
    }
    let total = combos.len();
    let shard = effective_shard(args.shard)?;
    if let Some(Shard { k, n }) = shard {
        combos.retain(|c| c.index % n == k - 1);
    }
    let pool = batch::pool(args.threads)?;
    let done = AtomicUsize::new(0);
    let n = combos.len();
    eprintln!(
        "sweep: {n} runs (of {total} combinations) on {} threads",
        pool.current_num_threads()
    );
    let bar = batch::progress(n, false);
    let quick = args.quick;
    let rows: Vec<Row> = pool.install(|| {
        combos
            .par_iter()
            .map(|c| {
                let r = run_combo(c, quick);
                let k = done.fetch_add(1, Ordering::SeqCst) + 1;
                bar.inc(1);
                bar.println(format!(
                    "[{k:>3}/{n}] {} {} ndo={} {}x{}: {} (RMS {:.3} deg, p50 {:.3} ms)",
                    c.scenario, c.backend, c.ndo, c.np, c.nc, r.status, r.rms_deg, r.solve_p50_ms
                ));
                r
            })
            .collect()
    });
    bar.finish_and_clear();
    let file = SweepFile {
        schema: "biped-nmpc/sweep/1".into(),
        meta: batch::meta(),
        shard: shard.map(|s| s.to_string()),
        total_combinations: total,
        rows,
    };
    write_outputs(&args.out, &file)
        .map_err(|e| CmdError::failed(format!("writing {}: {e}", args.out.display())))?;
    print!("{}", markdown(&file));
    println!("outputs: {}", args.out.display());
    Ok(())
}

pub fn merge(args: MergeArgs) -> Result<(), CmdError> {
    let mut rows: Vec<Row> = Vec::new();
    let mut total = 0;
    let mut meta = serde_json::Value::Null;
    for d in &args.dirs {
        let p = d.join("sweep.json");
        let f: SweepFile = batch::read_json(&p, "a sweep.json")?;
        if total != 0 && f.total_combinations != total {
            return Err(CmdError::usage(format!(
                "{}: shards of different sweeps ({} vs {total} combinations)",
                p.display(),
                f.total_combinations
            )));
        }
        total = f.total_combinations;
        meta = f.meta;
        rows.extend(f.rows);
    }
    batch::by_index(&mut rows, |r| r.combo.index);
    let file = SweepFile {
        schema: "biped-nmpc/sweep/1".into(),
        meta,
        shard: None,
        total_combinations: total,
        rows,
    };
    write_outputs(&args.out, &file)
        .map_err(|e| CmdError::failed(format!("writing {}: {e}", args.out.display())))?;
    println!(
        "merged {} rows of {total} combinations into {}",
        file.rows.len(),
        args.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    /// The arguments of `sweep ARGS`, as the runner parses them.
    fn sweep_args(args: &[&str]) -> Result<Args, clap::Error> {
        let cli = crate::Cli::try_parse_from(["xtask", "sweep"].iter().chain(args))?;
        match cli.cmd {
            crate::Cmd::Sweep(a) => Ok(a),
            _ => unreachable!("parsed `sweep` as another subcommand"),
        }
    }

    #[test]
    fn sweep_lists_are_split_at_commas_and_parsed() {
        let a = sweep_args(&[]).unwrap();
        assert_eq!(a.scenarios, ["scenarios/paper.ron"]);
        assert_eq!(
            a.backends,
            [
                Backend::Sqp,
                Backend::Riccati,
                Backend::RiccatiRti,
                Backend::Slsqp
            ]
        );
        assert_eq!(a.ndo, [OnOff::On, OnOff::Off]);
        assert_eq!(a.horizons, None);
        assert_eq!(a.shard, None);
        let a = sweep_args(&[
            "--scenarios",
            "a.ron,b/*.ron",
            "--backends",
            "sqp-rti,riccati",
            "--ndo",
            "off",
            "--horizons",
            "10x5,12x6",
            "--shard",
            "2/3",
        ])
        .unwrap();
        assert_eq!(a.scenarios, ["a.ron", "b/*.ron"]);
        assert_eq!(a.backends, [Backend::SqpRti, Backend::Riccati]);
        assert_eq!(a.ndo, [OnOff::Off]);
        assert_eq!(
            a.horizons,
            Some(vec![Horizon { np: 10, nc: 5 }, Horizon { np: 12, nc: 6 }])
        );
        assert_eq!(a.shard, Some(Shard { k: 2, n: 3 }));
        assert_eq!(a.shard.unwrap().to_string(), "2/3");
    }

    #[test]
    fn bad_sweep_values_are_usage_errors_naming_the_flag() {
        for (args, flag, needle) in [
            (["--backends", "sqp,ipopt"], "--backends", "riccati-rti"),
            (["--ndo", "on,maybe"], "--ndo", "off"),
            (["--horizons", "10x5,5x10"], "--horizons", "NP >= NC"),
            (["--shard", "3/2"], "--shard", "1 <= K <= N"),
            (["--shard", "0/2"], "--shard", "1 <= K <= N"),
            (["--shard", "2"], "--shard", "K/N"),
            (["--shard", "a/2"], "--shard", "bad K"),
        ] {
            let e = sweep_args(&args).err().expect("must fail");
            let text = e.to_string();
            assert!(e.use_stderr(), "{text}");
            assert_eq!(e.exit_code(), 2, "{text}");
            assert!(
                text.contains(flag) && text.contains(needle),
                "{args:?}: {text}"
            );
        }
    }

    #[test]
    fn sweep_csv_quotes_paths_and_notes_and_keeps_the_number_format() {
        let combo = Combo {
            index: 3,
            scenario: "runs/a,b \"x\".ron".into(),
            backend: Backend::RiccatiRti,
            ndo: false,
            np: 20,
            nc: 10,
        };
        let mut row = Row::not_run(&combo);
        row.status = "fell".into();
        row.rms_deg = 0.1 + 0.2;
        row.ndo_rms_error_nm = Some(1.0 / 3.0);
        row.note = "hip below 0.4 m, \"early\"\nsecond line".into();
        let mut buf = Vec::new();
        write_csv_to(&mut buf, std::slice::from_ref(&row)).unwrap();
        let mut r = csv::Reader::from_reader(buf.as_slice());
        assert_eq!(r.headers().unwrap(), CSV_HEADER.as_slice());
        let recs: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
        assert_eq!(recs.len(), 1);
        let at =
            |name: &str| recs[0][CSV_HEADER.iter().position(|h| *h == name).unwrap()].to_string();
        assert_eq!(at("index"), "3");
        assert_eq!(at("scenario"), combo.scenario);
        assert_eq!(at("backend"), "riccati-rti");
        assert_eq!(at("ndo"), "false");
        assert_eq!(at("status"), "fell");
        assert_eq!(at("rms_deg"), "0.300000");
        assert_eq!(at("ndo_rms_error_nm"), "0.333333");
        // not finite: empty
        assert_eq!(at("max_deg"), "");
        assert_eq!(at("wall_s"), "0.000000");
        assert_eq!(at("note"), row.note);
    }
}
