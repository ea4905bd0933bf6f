//! `cargo xtask sweep`: a small sweep runs, writes its table, keeps failed
//! runs as rows, and shards merge back into the same table.

use std::path::Path;

mod common;
use common::{read_json, run_ok, xtask_at_root as xtask};

fn rows(dir: &Path) -> Vec<serde_json::Value> {
    read_json(&dir.join("sweep.json"))["rows"]
        .as_array()
        .unwrap()
        .clone()
}

#[test]
fn quick_sweep_shards_and_merge() {
    let tmp = common::scratch("biped-sweep-test");
    let common = [
        "sweep",
        "--quick",
        "--scenarios",
        "scenarios/paper.ron",
        "--backends",
        "riccati-rti,sqp-rti,slsqp",
        "--ndo",
        "on",
        "--horizons",
        "10x5,12x6",
    ];
    let full = tmp.join("full");
    run_ok(
        xtask()
            .args(common)
            .args(["--threads", "2", "--out"])
            .arg(&full),
    );
    for f in [
        "sweep.csv",
        "sweep.md",
        "sweep.json",
        "sweep_time_vs_error.svg",
    ] {
        assert!(full.join(f).exists(), "{f} missing");
    }
    let r = rows(&full);
    assert_eq!(r.len(), 6);
    let header = std::fs::read_to_string(full.join("sweep.csv")).unwrap();
    assert!(header.starts_with("index,scenario,backend,ndo,np,nc,status,steps,rms_deg"));
    for row in &r {
        let b = row["backend"].as_str().unwrap();
        let status = row["status"].as_str().unwrap();
        if b == "slsqp" && !cfg!(feature = "slsqp") {
            // a backend that is not built stays in the table with its status
            assert_eq!(status, "not_built", "{row}");
            assert!(row["note"].as_str().unwrap().contains("cmake"), "{row}");
        } else {
            assert_eq!(status, "completed", "{row}");
            assert!(row["rms_deg"].as_f64().unwrap() < 2.0);
        }
    }
    // two shards with one thread each, merged: the same rows, bit for bit
    for k in 1..=2 {
        let d = tmp.join(format!("s{k}"));
        run_ok(
            xtask()
                .args(common)
                .args(["--threads", "1", "--shard", &format!("{k}/2"), "--out"])
                .arg(&d),
        );
        assert_eq!(rows(&d).len(), 3);
    }
    let merged = tmp.join("merged");
    run_ok(
        xtask()
            .args(["sweep-merge", "--out"])
            .arg(&merged)
            .arg(tmp.join("s1"))
            .arg(tmp.join("s2")),
    );
    let m = rows(&merged);
    assert_eq!(m.len(), r.len());
    let strip = |v: &serde_json::Value| {
        let mut v = v.clone();
        let o = v.as_object_mut().unwrap();
        // timings differ between runs; the closed-loop results must not
        for k in [
            "solve_p50_ms",
            "solve_p95_ms",
            "solve_max_ms",
            "prep_p50_ms",
            "tick_p50_ms",
            "tick_p95_ms",
            "real_time_factor",
            "wall_s",
        ] {
            o.remove(k);
        }
        v
    };
    for (a, b) in m.iter().zip(&r) {
        assert_eq!(strip(a), strip(b));
    }
    // bad arguments are usage errors
    let out = xtask()
        .args(["sweep", "--shard", "3/2", "--out"])
        .arg(tmp.join("bad"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--shard"));
    let _ = std::fs::remove_dir_all(&tmp);
}
