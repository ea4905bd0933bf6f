//! `cargo xtask atlas --spec atlas/NAME.ron`: a robustness atlas, the closed
//! loop over a grid or a sampled design of scenario fields, with and without
//! the observer, per backend and horizon; `atlas-merge` joins shards (from
//! `--shard K/N` or a Slurm job array).
//!
//! Outputs in the out folder: `atlas.csv` (one row per run, appended as each
//! run ends, rewritten in index order at the end), `atlas.json` (the spec,
//! the base scenario, the design points and the metadata), `atlas.html` and
//! its maps as SVG files in `maps/` (docs/atlas.md). A run that panics or exceeds the spec's wall-clock limit
//! is a row with status `error`; `--resume` skips the runs already in the CSV.

mod design;
pub mod fields;
mod html;
mod literal;
mod maps;
mod spec;
mod table;

use crate::batch::{self, effective_shard, parse_shard, Shard};
use crate::CmdError;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use spec::{Resolved, Run};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use table::Row;
use walker_sim::{RunOptions, Simulation};

#[derive(clap::Args)]
pub struct Args {
    /// Atlas spec (RON), e.g. atlas/paper-push.ron.
    #[arg(long)]
    spec: PathBuf,
    /// Output folder [default: out/atlas/NAME].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Skip the runs already in OUT/atlas.csv (after a kill or a time-out).
    #[arg(long)]
    resume: bool,
    /// Run only the K-th of N slices of the runs (`K/N`, 1-based); inside a
    /// Slurm job array the slice comes from SLURM_ARRAY_TASK_ID / _COUNT.
    #[arg(long, value_name = "K/N", value_parser = parse_shard)]
    shard: Option<Shard>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Allow more than the maximum number of runs (spec::MAX_RUNS).
    #[arg(long)]
    force: bool,
    /// Only check the spec and print the number of runs.
    #[arg(long)]
    dry_run: bool,
    /// No progress bar and no line per run.
    #[arg(long)]
    quiet: bool,
}

#[derive(clap::Args)]
pub struct MergeArgs {
    /// Shard output folders (each with atlas.json and atlas.csv).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Output folder of the merged atlas.
    #[arg(long)]
    out: PathBuf,
}

/// atlas.json.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct AtlasFile {
    schema: String,
    spec: spec::Spec,
    spec_digest: String,
    /// The base scenario as loaded (RON).
    base_scenario_ron: String,
    /// Values of each design point, one per axis.
    points: Vec<Vec<f64>>,
    total_runs: usize,
    shard: Option<String>,
    rows: usize,
    meta: serde_json::Value,
}

const SCHEMA: &str = "biped-nmpc/atlas/1";

/// Unwinds a run past its wall-clock limit (`resume_unwind`: no panic message).
struct TimeLimit(f64);

fn blank_row(res: &Resolved, run: &Run) -> Row {
    Row {
        index: run.index,
        point: run.point,
        values: res.points[run.point].clone(),
        backend: run.backend.to_string(),
        ndo: run.ndo,
        np: run.horizon.np,
        nc: run.horizon.nc,
        status: "error".into(),
        fall_cause: String::new(),
        steps: 0,
        rms_deg: f64::NAN,
        max_deg: f64::NAN,
        peak_torque_nm: f64::NAN,
        contact_violations: 0,
        tick_p50_ms: f64::NAN,
        tick_max_ms: f64::NAN,
        wall_s: 0.0,
        note: String::new(),
    }
}

/// The closed loop of one run, as `walk` would run it.
fn simulate(
    res: &Resolved,
    run: &Run,
    t0: std::time::Instant,
) -> Result<walker_sim::Summary, String> {
    let sc = res.scenario(run.point, run.horizon)?;
    // as `walk --backend`: the scenario's settings when it already uses that one
    let same = sc.controller.solver.name() == run.backend.name();
    let opts = RunOptions {
        backend: if same {
            None
        } else {
            Some(run.backend.settings())
        },
        ndo: Some(run.ndo),
        horizon: None,
    };
    let sim = Simulation::new(&sc, &opts).map_err(|e| e.to_string())?;
    let limit = res.spec.time_limit_s;
    let r = sim.run(|t, _| {
        if t0.elapsed().as_secs_f64() > limit {
            std::panic::resume_unwind(Box::new(TimeLimit(t)));
        }
    });
    Ok(r.summary)
}

fn run_one(res: &Resolved, run: &Run) -> Row {
    let t0 = std::time::Instant::now();
    let mut row = blank_row(res, run);
    let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| simulate(res, run, t0)));
    match out {
        Ok(Ok(s)) => {
            row.status = s.status.to_string();
            row.fall_cause = s
                .fall_reason
                .clone()
                .or(s.cause.clone())
                .unwrap_or_default();
            row.steps = s.steps_completed;
            row.rms_deg = s.rms_tracking_error_deg_all;
            row.max_deg = s.max_tracking_error_deg;
            row.peak_torque_nm = s.peak_torque_nm.iter().copied().fold(0.0, f64::max);
            row.contact_violations = s.contact_violations;
            row.tick_p50_ms = s.tick_time_ms.p50;
            row.tick_max_ms = s.tick_time_ms.max;
        }
        Ok(Err(msg)) => row.note = msg,
        Err(p) => {
            row.note = if let Some(TimeLimit(t)) = p.downcast_ref::<TimeLimit>() {
                format!(
                    "time limit of {} s exceeded at t = {t:.3} s",
                    res.spec.time_limit_s
                )
            } else if let Some(s) = p.downcast_ref::<&str>() {
                format!("panic: {s}")
            } else if let Some(s) = p.downcast_ref::<String>() {
                format!("panic: {s}")
            } else {
                "panic".into()
            }
        }
    }
    row.wall_s = t0.elapsed().as_secs_f64();
    row
}

fn atlas_file(
    res: &Resolved,
    shard: Option<Shard>,
    rows: usize,
    meta: serde_json::Value,
) -> AtlasFile {
    AtlasFile {
        schema: SCHEMA.into(),
        spec: res.spec.clone(),
        spec_digest: spec::digest(&res.spec),
        base_scenario_ron: res.base.to_ron(),
        points: res.points.clone(),
        total_runs: res.runs.len(),
        shard: shard.map(|s| s.to_string()),
        rows,
        meta,
    }
}

fn write_json(dir: &Path, f: &AtlasFile) -> std::io::Result<()> {
    batch::write_json(&dir.join("atlas.json"), f)
}

/// atlas.csv (sorted), atlas.json and atlas.html.
fn write_outputs(dir: &Path, res: &Resolved, rows: &[Row], f: &AtlasFile) -> Result<(), CmdError> {
    let io = |e: std::io::Error| CmdError::failed(format!("writing {}: {e}", dir.display()));
    table::write_all(&dir.join("atlas.csv"), &res.columns(), rows).map_err(io)?;
    write_json(dir, f).map_err(io)?;
    std::fs::write(dir.join("atlas.html"), html::page(res, rows)).map_err(io)?;
    maps::write_all(dir, res, rows).map_err(io)?;
    Ok(())
}

/// `--resume` into a folder of another spec would mix two atlases.
fn check_same_atlas(out: &Path, res: &Resolved) -> Result<(), CmdError> {
    let p = out.join("atlas.json");
    let Ok(text) = std::fs::read_to_string(&p) else {
        return Ok(());
    };
    let old: AtlasFile = batch::parse_json(&p, &text, "an atlas.json")?;
    if old.spec_digest != spec::digest(&res.spec) || old.points != res.points {
        return Err(CmdError::usage(format!(
            "--resume: {} holds another atlas (its spec `{}` differs from this one): \
             use another --out, or run without --resume to start over",
            out.display(),
            old.spec.name
        )));
    }
    Ok(())
}

/// Run `todo` on `pool`, appending each row to the CSV at `csv_path` as it
/// ends (flushed: a kill loses no finished row).
fn execute(
    res: &Resolved,
    todo: &[&Run],
    csv_path: &Path,
    pool: &rayon::ThreadPool,
    quiet: bool,
) -> Result<Vec<Row>, CmdError> {
    let axes = res.columns();
    let writer = Mutex::new(
        table::open_append(csv_path, &axes)
            .map_err(|e| CmdError::failed(format!("{}: {e}", csv_path.display())))?,
    );
    let bar = batch::progress(todo.len(), quiet);
    let rows = pool.install(|| {
        todo.par_iter()
            .map(|run| {
                let row = run_one(res, run);
                if let Ok(mut w) = writer.lock() {
                    if let Err(e) = table::append(&mut w, &axes, &row) {
                        bar.println(format!("warning: {}: {e}", csv_path.display()));
                    }
                }
                bar.inc(1);
                row
            })
            .collect()
    });
    bar.finish_and_clear();
    Ok(rows)
}

/// The 0-based shard of `run` among `n`: `(point + setting) mod n`, where
/// `setting` is the run's place among its point's runs (observer, backend,
/// horizon). Consecutive points rotate the settings over the shards, so
/// every shard gets about `1/n` of the runs of each setting (a plain `index
/// mod n` with two observer settings and an even `n` gave each shard only
/// one of them, NDO-off shards ending early); the merged table is the same.
fn shard_of(res: &Resolved, run: &Run, n: usize) -> usize {
    let per_point = res.runs.len() / res.points.len().max(1);
    rotated_shard(run.index, run.point, per_point, n)
}

fn rotated_shard(index: usize, point: usize, per_point: usize, n: usize) -> usize {
    (point + index % per_point.max(1)) % n.max(1)
}

pub fn run(args: Args) -> Result<(), CmdError> {
    let spec = spec::read(&args.spec)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("out/atlas").join(&spec.name));
    let res = Resolved::new(spec, args.force)?;
    let shard = effective_shard(args.shard)?;
    let mine: Vec<&Run> = res
        .runs
        .iter()
        .filter(|r| shard.is_none_or(|s| shard_of(&res, r, s.n) == s.k - 1))
        .collect();
    if args.dry_run {
        println!(
            "atlas `{}`: {} design points, {} runs{}; spec checked",
            res.spec.name,
            res.points.len(),
            res.runs.len(),
            shard.map_or(String::new(), |s| format!(", {} in shard {s}", mine.len()))
        );
        return Ok(());
    }
    std::fs::create_dir_all(&out)
        .map_err(|e| CmdError::failed(format!("cannot create {}: {e}", out.display())))?;
    let csv_path = out.join("atlas.csv");
    let axes = res.columns();
    let mut done: Vec<Row> = Vec::new();
    if args.resume {
        check_same_atlas(&out, &res)?;
        done = table::read(&csv_path, &axes).map_err(CmdError::usage)?;
        done.retain(|r| mine.iter().any(|m| m.index == r.index));
    } else {
        let _ = std::fs::remove_file(&csv_path);
    }
    let todo: Vec<&Run> = mine
        .iter()
        .copied()
        .filter(|r| done.binary_search_by_key(&r.index, |d| d.index).is_err())
        .collect();
    write_json(&out, &atlas_file(&res, shard, done.len(), batch::meta()))
        .map_err(|e| CmdError::failed(format!("writing {}: {e}", out.display())))?;
    let pool = batch::pool(args.threads)?;
    eprintln!(
        "atlas `{}`: {} runs to do ({} of {} in this {}, {} already in {}) on {} threads",
        res.spec.name,
        todo.len(),
        mine.len(),
        res.runs.len(),
        shard.map_or("atlas".to_string(), |s| format!("shard {s}")),
        done.len(),
        csv_path.display(),
        pool.current_num_threads()
    );
    let new = execute(&res, &todo, &csv_path, &pool, args.quiet)?;
    let mut rows = done;
    rows.extend(new);
    rows.sort_by_key(|r| r.index);
    let file = atlas_file(&res, shard, rows.len(), batch::meta());
    write_outputs(&out, &res, &rows, &file)?;
    print!("{}", html::text_summary(&res, &rows));
    println!("outputs: {}", out.display());
    Ok(())
}

pub fn merge(args: MergeArgs) -> Result<(), CmdError> {
    let mut rows: Vec<Row> = Vec::new();
    let mut first: Option<AtlasFile> = None;
    for d in &args.dirs {
        let p = d.join("atlas.json");
        let f: AtlasFile = batch::read_json(&p, "an atlas.json")?;
        if let Some(a) = &first {
            if a.spec_digest != f.spec_digest {
                return Err(CmdError::usage(format!(
                    "{}: a shard of another atlas (spec digest {} vs {})",
                    p.display(),
                    f.spec_digest,
                    a.spec_digest
                )));
            }
        }
        let axes = spec::columns(&f.spec.axes);
        rows.extend(table::read(&d.join("atlas.csv"), &axes).map_err(CmdError::usage)?);
        first.get_or_insert(f);
    }
    let first = first.ok_or_else(|| CmdError::usage("no shard folder given"))?;
    batch::by_index(&mut rows, |r| r.index);
    let res = Resolved::new(first.spec.clone(), true)?;
    if res.points != first.points {
        return Err(CmdError::usage(format!(
            "the spec's scenario {} resolves to other design points than the shards'",
            res.spec.scenario
        )));
    }
    std::fs::create_dir_all(&args.out)
        .map_err(|e| CmdError::failed(format!("cannot create {}: {e}", args.out.display())))?;
    let file = atlas_file(&res, None, rows.len(), first.meta.clone());
    write_outputs(&args.out, &res, &rows, &file)?;
    let missing = res.runs.len() - rows.len();
    println!(
        "merged {} rows of {} runs into {}",
        rows.len(),
        res.runs.len(),
        args.out.display()
    );
    if missing > 0 {
        return Err(CmdError::failed(format!(
            "{missing} runs are missing: run their shards again with --resume, then merge"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::rotated_shard;

    #[test]
    fn shards_mix_the_observer_settings_and_split_the_runs_evenly() {
        // 500 points x (NDO on, off): run 2p + s is point p, setting s
        for n in [2, 3, 4, 10] {
            let mut count = vec![[0usize; 2]; n];
            for i in 0..1000 {
                count[rotated_shard(i, i / 2, 2, n)][i % 2] += 1;
            }
            for c in &count {
                // every shard has both settings, each within one run of 500/n
                for s in c {
                    assert!(s.abs_diff(500 / n) <= 1, "n = {n}: {count:?}");
                }
            }
        }
        // one setting per point: plain round robin
        assert_eq!(
            (0..6)
                .map(|i| rotated_shard(i, i, 1, 3))
                .collect::<Vec<_>>(),
            [0, 1, 2, 0, 1, 2]
        );
    }
}
