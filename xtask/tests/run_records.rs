//! Run records: a walk repeated from its run.json is identical, and a failed
//! tick's dumped problem replays to the same result with `xtask solve`.

use std::path::{Path, PathBuf};

mod common;
use common::{read_json, root, run_ok, xtask_at_root as xtask};

fn tmp(name: &str) -> PathBuf {
    common::scratch(&format!("biped-{name}"))
}

/// log.csv without the wall-clock columns.
fn log_without_timing(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| !header[i].ends_with("_ms"))
        .collect();
    std::iter::once(keep.iter().map(|&i| header[i].to_string()).collect())
        .chain(lines.map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            keep.iter().map(|&i| c[i].to_string()).collect()
        }))
        .collect()
}

/// `xtask walk` quietly, without the companion run and the report; must succeed.
fn walk(scenario: &Path, out: &Path) {
    run_ok(
        xtask()
            .args([
                "walk",
                "--quiet",
                "--no-compare",
                "--no-report",
                "--scenario",
            ])
            .arg(scenario)
            .arg("--out")
            .arg(out),
    );
}

fn short_paper(dir: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(root().join("scenarios/paper.ron")).unwrap();
    let text = edit(
        text.replace("steps: 10,", "steps: 1,")
            .replace("np: 20, nc: 10", "np: 10, nc: 5"),
    );
    let p = dir.join("short.ron");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn a_run_repeated_from_its_run_json_is_identical() {
    let d = tmp("runjson");
    let sc = short_paper(&d, |s| s);
    let a = d.join("a");
    walk(&sc, &a);
    let b = d.join("b");
    walk(&a.join("run.json"), &b);
    let la = log_without_timing(&a.join("log.csv"));
    let lb = log_without_timing(&b.join("log.csv"));
    assert!(la.len() > 50);
    assert_eq!(la, lb, "the repeated run differs");
    let ra = read_json(&a.join("run.json"));
    let rb = read_json(&b.join("run.json"));
    assert_eq!(ra["scenario"], rb["scenario"]);
    for key in ["git_revision", "rustc", "cpu_model", "cores"] {
        assert!(!ra["meta"][key].is_null(), "run.json lacks meta.{key}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_failed_tick_is_dumped_and_replays_to_the_same_result() {
    let d = tmp("failures");
    // zero-width joint ranges at the initial posture: the validation accepts
    // them (the initial state is inside [q0, q0]) but no torque keeps a moving
    // robot there, so every QP is infeasible
    let d2 = std::f64::consts::PI / 180.0;
    let th = [1.18 * d2, -31.29 * d2, 0.0, -10.19 * d2, -28.14 * d2];
    let q0 = [
        th[0],
        th[0] - th[1],
        th[1] - th[2],
        th[2] + th[3],
        th[3] - th[4],
    ];
    let tuple = format!(
        "({:?}, {:?}, {:?}, {:?}, {:?})",
        q0[0], q0[1], q0[2], q0[3], q0[4]
    );
    let sc = short_paper(&d, |s| {
        s.replace(
            "q_min: (-0.8, 0.05, -1.2, -1.2, 0.05)",
            &format!("q_min: {tuple}"),
        )
        .replace(
            "q_max: (0.8, 2.0, 1.2, 1.2, 2.0)",
            &format!("q_max: {tuple}"),
        )
    });
    assert!(std::fs::read_to_string(&sc).unwrap().contains(&tuple));
    let out_dir = d.join("w");
    walk(&sc, &out_dir);
    let fdir = out_dir.join("failures");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&fdir)
        .expect("failures/ written")
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert!(!files.is_empty());
    let events = std::fs::read_to_string(out_dir.join("events.csv")).unwrap();
    assert!(events.contains("solver_failure"));
    // the first dump replays to the status it failed with
    let f = &files[0];
    let logged = f
        .file_name()
        .unwrap()
        .to_str()
        .unwrap()
        .rsplit('_')
        .next()
        .unwrap()
        .trim_end_matches(".json")
        .to_string();
    let out = xtask()
        .args(["solve", "--json", "--ocp"])
        .arg(f)
        .output()
        .unwrap();
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null);
    assert_eq!(
        v["status"].as_str(),
        Some(logged.as_str()),
        "replay of {}: {}",
        f.display(),
        String::from_utf8_lossy(&out.stdout)
    );
    let _ = std::fs::remove_dir_all(&d);
}
