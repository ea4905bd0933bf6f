//! Helpers shared by the xtask integration tests: run the built binary and
//! read what it printed.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Run the xtask binary with `args` (working directory: the test's).
pub fn xtask(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .output()
        .expect("run the xtask binary")
}

/// The xtask binary as a command whose working directory is the workspace
/// root (so relative paths such as `scenarios/paper.ron` resolve).
pub fn xtask_at_root() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_xtask"));
    c.current_dir(root());
    c
}

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives in the workspace")
        .to_path_buf()
}

/// Path of a file in `scenarios/`.
pub fn scenario(name: &str) -> String {
    root().join("scenarios").join(name).display().to_string()
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Run `cmd` and assert that it succeeded (its stderr in the message).
pub fn run_ok(cmd: &mut Command) -> Output {
    let o = cmd.output().expect("run the xtask binary");
    assert!(o.status.success(), "{}", stderr(&o));
    o
}

/// A JSON file as a value.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).expect("read the JSON file");
    serde_json::from_str(&text).expect("parse the JSON file")
}

/// A fresh, empty scratch folder `NAME` for one test, under Cargo's
/// per-target temporary folder (`target/tmp`, removed by `cargo clean`),
/// so runs leave nothing in the system's `/tmp`.
pub fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create the scratch folder");
    d
}
