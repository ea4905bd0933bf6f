//! Helpers of the atlas tests: small specs and atlas.csv without its timing
//! columns.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Columns that measure time (differ between machines and runs).
pub const TIMING: [&str; 3] = ["tick_p50_ms", "tick_max_ms", "wall_s"];

/// A fresh temporary folder for one test.
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("biped-atlas-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// Run the xtask binary with `args` in `dir`, outside any Slurm job array.
pub fn xtask(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .current_dir(dir)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .output()
        .unwrap()
}

/// `xtask atlas --spec SPEC --out OUT --quiet` and `more` flags, from the
/// workspace root.
pub fn atlas(spec: &Path, out: &Path, more: &[&str]) -> Output {
    let mut a = vec![
        "atlas",
        "--spec",
        spec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    a.extend_from_slice(more);
    xtask(&a, &root())
}

/// Case `i` of bad specs: `spec` written as DIR/badI.ron is refused (exit 2)
/// before any run, its stderr naming every needle, nothing written.
pub fn assert_refused(dir: &Path, i: usize, spec: &str, needles: &[&str]) {
    let p = write(dir, &format!("bad{i}.ron"), spec);
    let out = dir.join(format!("out{i}"));
    let o = atlas(&p, &out, &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "case {i}: {err}");
    for n in needles {
        assert!(err.contains(n), "case {i}: `{n}` not in: {err}");
    }
    assert!(
        !out.exists(),
        "case {i}: nothing may be written before the checks pass"
    );
}

/// A small atlas: 1-step walks of paper.ron, 2 × 2 grid, NDO on/off,
/// riccati-rti 10x5: 8 runs.
pub fn tiny_spec(extra: &str) -> String {
    format!(
        r#"Atlas(
    name: "tiny",
    scenario: "{}",
    fixed: [(path: "gait.steps", value: 1)],
    axes: [
        (path: "plant.mismatch.trunk_mass", values: List([1.0, 1.3])),
        (path: "plant.friction.coulomb", values: Linear(from: 0.0, to: 5.0, count: 2)),
    ],
    backends: ["riccati-rti"],
    horizons: ["10x5"],
    {extra}
)"#,
        root().join("scenarios/paper.ron").display()
    )
}

/// Write `text` as DIR/NAME and return the path.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// atlas.csv as records, the timing columns removed (header first).
pub fn csv_without_timing(dir: &Path) -> Vec<Vec<String>> {
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_path(dir.join("atlas.csv"))
        .unwrap();
    let recs: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
    let keep: Vec<usize> = (0..recs[0].len())
        .filter(|&i| !TIMING.contains(&&recs[0][i]))
        .collect();
    assert_eq!(
        keep.len() + TIMING.len(),
        recs[0].len(),
        "timing columns present"
    );
    recs.iter()
        .map(|rec| keep.iter().map(|&i| rec[i].to_string()).collect())
        .collect()
}
