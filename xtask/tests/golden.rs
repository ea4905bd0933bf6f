//! Golden outputs: the closed-loop logs of three scenarios and the solves of
//! four exported OCP instances, recorded before the restructuring of issue
//! #13, must come out of the current code exactly (timing columns and keys
//! excluded). A restructuring that changes one bit of a torque fails here.
//!
//! Re-record (only in a commit that says why the results changed):
//! `BIPED_RECORD_GOLDEN=1 cargo test -p xtask --test golden`.

use std::path::{Path, PathBuf};

mod common;
use common::{root, xtask_at_root as xtask};

/// Log columns that are wall-clock times.
fn is_timing_column(name: &str) -> bool {
    name.ends_with("_ms")
}

/// Summary / solve-report keys that are wall-clock times.
const TIMING_KEYS: &[&str] = &[
    "solve_time_ms",
    "tick_time_ms",
    "preparation_time_ms",
    "real_time_factor",
    "timing_ms",
    "wall_time_s",
    "times_ms",
];

fn golden_dir() -> PathBuf {
    root().join("xtask/tests/golden")
}

fn recording() -> bool {
    std::env::var_os("BIPED_RECORD_GOLDEN").is_some()
}

fn tmp(name: &str) -> PathBuf {
    common::scratch(&format!("biped-golden-{name}"))
}

/// A CSV file as records of strings, without the timing columns.
fn csv_without_timing(path: &Path) -> Vec<Vec<String>> {
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_path(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let rows: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
    let keep: Vec<usize> = (0..rows[0].len())
        .filter(|&i| !is_timing_column(&rows[0][i]))
        .collect();
    rows.iter()
        .map(|row| keep.iter().map(|&i| row[i].to_string()).collect())
        .collect()
}

fn write_csv(path: &Path, rows: &[Vec<String>]) {
    let mut w = csv::Writer::from_path(path).unwrap();
    for r in rows {
        w.write_record(r).unwrap();
    }
    w.flush().unwrap();
}

fn json_without_timing(text: &str) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(text).unwrap();
    if let Some(o) = v.as_object_mut() {
        for k in TIMING_KEYS {
            o.remove(*k);
        }
    }
    v
}

/// Compare (or, when recording, store) one CSV output.
fn check_csv(actual: &Path, golden: &Path) {
    let a = csv_without_timing(actual);
    if recording() {
        write_csv(golden, &a);
        return;
    }
    let g = csv_without_timing(golden);
    assert_eq!(a[0], g[0], "{}: header", golden.display());
    assert_eq!(a.len(), g.len(), "{}: row count", golden.display());
    for (i, (ra, rg)) in a.iter().zip(&g).enumerate() {
        if ra != rg {
            let col = (0..ra.len()).find(|&k| ra.get(k) != rg.get(k)).unwrap_or(0);
            panic!(
                "{}: row {i} differs first in column {} ({:?} now, {:?} recorded)",
                golden.display(),
                g[0].get(col).map(String::as_str).unwrap_or("?"),
                ra.get(col),
                rg.get(col)
            );
        }
    }
}

/// Compare (or store) one JSON output.
fn check_json(actual: &str, golden: &Path) {
    let a = json_without_timing(actual);
    if recording() {
        std::fs::write(golden, serde_json::to_string_pretty(&a).unwrap() + "\n").unwrap();
        return;
    }
    let g = json_without_timing(&std::fs::read_to_string(golden).unwrap());
    if a != g {
        let (ao, go) = (a.as_object().unwrap(), g.as_object().unwrap());
        let diff: Vec<&String> = go
            .keys()
            .chain(ao.keys())
            .filter(|k| ao.get(*k) != go.get(*k))
            .collect();
        panic!("{}: keys differ: {diff:?}", golden.display());
    }
}

/// A copy of a scenario file whose solver wall-time budget cannot run out
/// on a loaded machine (a solve that hits it ends `time_limit` instead of
/// `converged` and changes the log): 0.5 s becomes 60 s. The budget is never
/// reached on an idle machine (solves take about a millisecond), so the
/// results are those of the scenario as it stands.
fn unhurried(scenario: &str, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(root().join("scenarios").join(scenario)).unwrap();
    assert!(
        text.contains("time_limit: 0.5"),
        "{scenario}: budget not found"
    );
    let p = dir.join(scenario);
    std::fs::write(&p, text.replace("time_limit: 0.5", "time_limit: 60.0")).unwrap();
    p
}

fn walk_case(name: &str, scenario: &str, backend: Option<&str>) {
    let out = tmp(name);
    let mut cmd = xtask();
    cmd.args([
        "walk",
        "--quiet",
        "--no-compare",
        "--no-report",
        "--scenario",
    ])
    .arg(unhurried(scenario, &out))
    .arg("--out")
    .arg(&out);
    if let Some(b) = backend {
        cmd.args(["--backend", b]);
    }
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let g = golden_dir().join(name);
    std::fs::create_dir_all(&g).unwrap();
    check_csv(&out.join("log.csv"), &g.join("log.csv"));
    check_csv(&out.join("events.csv"), &g.join("events.csv"));
    check_json(
        &std::fs::read_to_string(out.join("summary.json")).unwrap(),
        &g.join("summary.json"),
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn paper_walk_is_unchanged() {
    walk_case("paper", "paper.ron", None);
}

#[test]
fn paper_without_observer_walk_is_unchanged() {
    walk_case("paper-no-ndo", "paper-no-ndo.ron", None);
}

#[test]
fn paper_push_riccati_rti_walk_is_unchanged() {
    walk_case(
        "paper-push-riccati-rti",
        "paper-push.ron",
        Some("riccati-rti"),
    );
}

#[test]
fn exported_ocp_solves_are_unchanged() {
    let fixtures = root().join("crates/nmpc-core/tests/fixtures");
    let g = golden_dir().join("solve");
    std::fs::create_dir_all(&g).unwrap();
    for (instance, backend) in [
        ("tick_0500_ssp_mid", "sqp"),
        ("tick_0500_tau_limit", "sqp"),
        ("tick_0900_touchdown_in_horizon", "riccati"),
        ("tick_0050_knee_limit", "riccati-rti"),
        ("tick_1108_dsp_liftoff_in_horizon", "sqp-rti"),
        ("tick_1018_after_impact", "riccati"),
    ] {
        let o = xtask()
            .args(["solve", "--json", "--backend", backend, "--ocp"])
            .arg(fixtures.join(format!("{instance}.json")))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        check_json(
            &String::from_utf8_lossy(&o.stdout),
            &g.join(format!("{instance}-{backend}.json")),
        );
    }
}
