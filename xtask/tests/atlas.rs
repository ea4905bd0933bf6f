//! `cargo xtask atlas`: bad specs are refused before any run, naming the
//! field; a killed atlas resumes without losing or duplicating a row; shards
//! merge into the one-machine atlas; a run past its time limit is an `error`
//! row; a cell's `walk` command repeats its run exactly.

use std::process::{Command, Output};

mod atlas_util;
use atlas_util::*;

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn bad_specs_are_refused_before_any_run_naming_the_field() {
    let d = tmp("bad");
    let paper = root().join("scenarios/paper.ron").display().to_string();
    let axis = |a: &str| {
        format!(r#"Atlas(name: "b", scenario: "{paper}", axes: [{a}], horizons: ["10x5"])"#)
    };
    let cases = [
        (axis(r#"(path: "plant.mismatch.trunk_mas", values: List([1.0]))"#), "plant.mismatch.trunk_mas"),
        (axis(r#"(path: "plant.mismatch.trunk_mass", values: List([1.0, -2.0]))"#), "`plant.mismatch.trunk_mass`"),
        (axis(r#"(path: "plant.ground_friction", values: Linear(from: 0.0, to: 1.0, count: 3))"#), "`plant.ground_friction`"),
        (axis(r#"(path: "plant.friction.coulomb", values: List([]))"#), "empty"),
        (
            axis(r#"(path: "gait.step_length", values: List([0.3])), (path: "gait.step_length", values: List([0.4]))"#),
            "appears twice",
        ),
        (axis(r#"(path: "sensors.angle_noise", values: List([0.001]))"#), "not set in the base scenario"),
        (axis(r#"(path: "gait.steps", values: List([2.5]))"#), "whole number"),
        (axis(r#"(path: "plant.friction.coulomb", values: Range(from: 0.0, to: 5.0))"#), "sampled designs"),
        (
            axis(r#"(path: "plant.friction.coulomb", values: Linear(from: 0.0, to: 5.0, count: 80)), (path: "plant.friction.viscous", values: Linear(from: 0.0, to: 1.0, count: 80))"#),
            "--force",
        ),
        (
            format!(r#"Atlas(name: "b", scenario: "{paper}", axes: [(path: "gait.steps", values: List([1.0]))], backends: ["ipopt"])"#),
            "ipopt",
        ),
        (
            r#"Atlas(name: "b", scenario: "no/such.ron", axes: [(path: "gait.steps", values: List([1.0]))])"#.to_string(),
            "no/such.ron",
        ),
        (format!(r#"Atlas(name: "b", scenario: "{paper}", axis: [])"#), "axis"),
    ];
    for (i, (spec, needle)) in cases.iter().enumerate() {
        assert_refused(&d, i, spec, &[needle]);
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn killed_atlas_resumes_without_losing_or_duplicating_rows_and_shards_merge() {
    let d = tmp("resume");
    let spec = write(&d, "tiny.ron", &tiny_spec(""));
    let full = d.join("full");
    ok(&atlas(&spec, &full, &["--threads", "2"]));
    let reference = csv_without_timing(&full);
    assert_eq!(reference.len(), 1 + 8);
    // the same atlas on one thread gives the same table
    let one = d.join("one");
    ok(&atlas(&spec, &one, &["--threads", "1"]));
    assert_eq!(csv_without_timing(&one), reference);

    // a kill: the CSV has its header, 3 complete rows (out of order) and a cut one
    let text = std::fs::read_to_string(full.join("atlas.csv")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let killed = format!(
        "{}\n{}\n{}\n{}\n{}",
        lines[0],
        lines[5],
        lines[2],
        lines[7],
        &lines[3][..lines[3].len() / 2]
    );
    let part = d.join("part");
    std::fs::create_dir_all(&part).unwrap();
    std::fs::write(part.join("atlas.csv"), killed).unwrap();
    let o = atlas(&spec, &part, &["--resume"]);
    ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("5 runs to do") && err.contains("3 already in"),
        "{err}"
    );
    assert_eq!(csv_without_timing(&part), reference);
    // the rows that were kept keep their timing (they were not run again)
    let kept = std::fs::read_to_string(part.join("atlas.csv")).unwrap();
    for l in [lines[5], lines[2], lines[7]] {
        assert!(kept.lines().any(|k| k == l), "row not kept verbatim: {l}");
    }
    // a resume of a finished atlas runs nothing
    let o = atlas(&spec, &part, &["--resume"]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stderr).contains("0 runs to do"));

    // a resume with another spec into that folder is refused
    let other = write(&d, "other.ron", &tiny_spec("").replace("1.3", "1.4"));
    let o = atlas(&other, &part, &["--resume"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("holds another atlas"));
    assert_eq!(csv_without_timing(&part), reference);

    // three shards merge into the same table
    let mut dirs = Vec::new();
    for k in 1..=3 {
        let s = d.join(format!("shard{k}"));
        ok(&atlas(&spec, &s, &["--shard", &format!("{k}/3")]));
        assert_eq!(csv_without_timing(&s).len(), 1 + [3, 3, 2][k - 1]);
        dirs.push(s.display().to_string());
    }
    let merged = d.join("merged");
    let mut args = vec!["atlas-merge", "--out", merged.to_str().unwrap()];
    args.extend(dirs.iter().map(String::as_str));
    ok(&xtask(&args, &root()));
    assert_eq!(csv_without_timing(&merged), reference);
    // a missing shard is an error after writing what there is
    let o = xtask(
        &[
            "atlas-merge",
            "--out",
            d.join("m2").to_str().unwrap(),
            &dirs[0],
        ],
        &root(),
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("5 runs are missing"));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_run_past_the_time_limit_is_an_error_row_and_the_atlas_goes_on() {
    let d = tmp("limit");
    let spec = write(&d, "tiny.ron", &tiny_spec("time_limit_s: 0.000001,"));
    let out = d.join("out");
    ok(&atlas(&spec, &out, &[]));
    let rows = csv_without_timing(&out);
    assert_eq!(rows.len(), 1 + 8);
    let status = rows[0].iter().position(|h| h == "status").unwrap();
    let note = rows[0].iter().position(|h| h == "note").unwrap();
    for r in &rows[1..] {
        assert_eq!(r[status], "error");
        assert!(
            r[note].contains("time limit of 0.000001 s exceeded"),
            "{}",
            r[note]
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// The `walk` commands of atlas.html, by run index.
fn walk_commands(html: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for block in html.split("data-cmd=\"").skip(1) {
        let block = &block[..block.find('"').unwrap()];
        let lines: Vec<&str> = block.lines().collect();
        for w in lines.windows(2) {
            if let Some(rest) = w[0].strip_prefix("# run ") {
                let i: usize = rest.split(' ').next().unwrap().parse().unwrap();
                out.push((i, w[1].to_string()));
            }
        }
    }
    out
}

#[test]
fn a_cells_walk_command_repeats_its_run_bit_for_bit() {
    let d = tmp("repeat");
    let spec = write(&d, "tiny.ron", &tiny_spec(""));
    let out = d.join("out");
    ok(&atlas(&spec, &out, &[]));
    let html = std::fs::read_to_string(out.join("atlas.html")).unwrap();
    let cmds = walk_commands(&html);
    let rows = csv_without_timing(&out);
    let col = |n: &str| rows[0].iter().position(|h| h == n).unwrap();
    // a fallen run without the observer and a completed one with it
    for idx in [3usize, 6] {
        let (_, cmd) = cmds
            .iter()
            .find(|(i, _)| *i == idx)
            .expect("a command for the run");
        let words: Vec<String> = cmd
            .split(' ')
            .map(|w| w.trim_matches('\'').to_string())
            .collect();
        assert_eq!(&words[..3], ["cargo", "xtask", "walk"]);
        let mut args: Vec<String> = words[2..].to_vec();
        let o = args.iter().position(|a| a == "--out").unwrap();
        args[o + 1] = d.join(format!("walk{idx}")).display().to_string();
        args.extend(["--quiet", "--no-compare", "--no-report"].map(String::from));
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        ok(&xtask(&a, &root()));
        let s: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(d.join(format!("walk{idx}/summary.json"))).unwrap(),
        )
        .unwrap();
        let row = &rows[1 + idx];
        assert_eq!(
            s["status"].as_str().unwrap(),
            row[col("status")],
            "run {idx}"
        );
        assert_eq!(
            s["steps_completed"].as_u64().unwrap().to_string(),
            row[col("steps")]
        );
        let rms: f64 = row[col("rms_deg")].parse().unwrap();
        assert_eq!(
            s["rms_tracking_error_deg_all"].as_f64().unwrap().to_bits(),
            rms.to_bits(),
            "run {idx}"
        );
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn walk_set_refuses_unknown_fields_and_bad_values_naming_them() {
    let d = tmp("walkset");
    let out = d.join("w");
    let o = out.to_str().unwrap();
    for (set, needle) in [
        ("plant.mismatch.trunk_mas=1.2", "plant.mismatch.trunk_mas"),
        (
            "plant.mismatch.trunk_mass=-1",
            "`plant.mismatch.trunk_mass`",
        ),
        ("gait.steps=1.5", "whole number"),
        ("plant.mismatch.trunk_mass", "FIELD=VALUE"),
    ] {
        let r = xtask(
            &[
                "walk",
                "--scenario",
                "scenarios/paper.ron",
                "--set",
                set,
                "--quiet",
                "--no-compare",
                "--no-report",
                "--out",
                o,
            ],
            &root(),
        );
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{set}: {err}");
        assert!(err.contains(needle), "{set}: `{needle}` not in {err}");
        assert!(!out.exists(), "{set}: nothing may run");
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn an_atlas_killed_mid_run_resumes_to_the_same_table() {
    let d = tmp("kill");
    // 3-step walks on one thread: a few seconds, time to kill it in the middle
    let spec = write(
        &d,
        "tiny3.ron",
        &tiny_spec("").replace("value: 1)", "value: 3)"),
    );
    let full = d.join("full");
    ok(&atlas(&spec, &full, &["--threads", "1"]));
    let part = d.join("part");
    let mut child = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(["atlas", "--quiet", "--threads", "1", "--spec"])
        .arg(&spec)
        .arg("--out")
        .arg(&part)
        .current_dir(root())
        .env_remove("SLURM_ARRAY_TASK_ID")
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let csv = part.join("atlas.csv");
    let t0 = std::time::Instant::now();
    let rows_now = || {
        std::fs::read_to_string(&csv)
            .map(|t| t.lines().skip(1).filter(|l| l.ends_with(",end")).count())
            .unwrap_or(0)
    };
    while rows_now() < 1 && t0.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL: no chance to tidy up
    child.wait().unwrap();
    let at_kill = rows_now();
    assert!(
        (1..8).contains(&at_kill),
        "killed with {at_kill} of 8 rows written"
    );
    let o = atlas(&spec, &part, &["--resume", "--threads", "1"]);
    ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(&format!("{at_kill} already in")), "{err}");
    assert_eq!(csv_without_timing(&part), csv_without_timing(&full));
    let _ = std::fs::remove_dir_all(&d);
}
