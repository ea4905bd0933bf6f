//! `cargo xtask test`: the whole test suite.
//!
//! 1. `cargo test --workspace --exclude biped-py`. When CMake is found (on
//!    `PATH`, or named by the `CMAKE` variable), it also enables the `slsqp`
//!    feature, so the NLopt backend is built and tested. Under CI
//!    (`CI=true`) a missing CMake is an error, so CI always tests that
//!    backend. Step 1 includes the atlas's Slurm test
//!    (xtask/tests/atlas_slurm.rs), which starts a single-node Slurm of its
//!    own: it needs root and Debian's `slurm-wlm` and `munge`, prints why it
//!    skips where they are missing, and fails under CI when they are.
//! 2. The Python package: `scripts/python-env.sh` makes `.venv` (python3 -m
//!    venv), installs `python/requirements.txt` from PyPI and builds
//!    `crates/biped-py` into it with maturin; then `pytest python/tests`,
//!    with `BIPED_XTASK` naming this binary (the tests compare against
//!    `xtask model`, `walk` and `mjcf`). Without a `python3` the step is
//!    skipped with a note, except under CI, where it is an error.
//!    `--no-python` skips it (not allowed under CI either).
//!
//! pytest's exit code 5 (no test collected) passes only when `--pytest`
//! arguments were given (a `-k` that selects nothing); otherwise the tests
//! have gone missing and the command fails.

use crate::CmdError;
use std::path::{Path, PathBuf};
use std::process::Command;

#[derive(clap::Args)]
pub struct Args {
    /// Never enable the NLopt backend, even when CMake is found.
    #[arg(long)]
    no_nlopt: bool,
    /// Skip the Python package (build and pytest).
    #[arg(long)]
    no_python: bool,
    /// Extra arguments for pytest (one flag per use, e.g. `--pytest=-k --pytest=mjcf`).
    #[arg(long = "pytest", value_name = "ARG", allow_hyphen_values = true)]
    pytest: Vec<String>,
    /// Extra arguments passed to `cargo test` (after `--` they go to the test binaries).
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    rest: Vec<String>,
}

/// Whether a CMake executable is available to the nlopt crate's build script.
pub fn cmake_available() -> bool {
    let exe = std::env::var("CMAKE").unwrap_or_else(|_| "cmake".to_string());
    Command::new(exe)
        .arg("--version")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// Whether the interpreter `scripts/python-env.sh` would use (`$PYTHON`, else
/// `python3`) runs.
fn python_available() -> bool {
    let exe = std::env::var("PYTHON").unwrap_or_else(|_| "python3".to_string());
    Command::new(exe)
        .arg("--version")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// The workspace root (this crate's parent folder).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
}

/// How pytest's exit code is judged: 0 passes; 5 (no test collected) passes
/// only when the caller narrowed the selection; anything else fails.
pub fn pytest_verdict(code: Option<i32>, narrowed: bool) -> Result<&'static str, String> {
    match code {
        Some(0) => Ok("passed"),
        Some(5) if narrowed => Ok("no test selected by the --pytest arguments"),
        Some(5) => Err("pytest collected no test: python/tests has gone missing".to_string()),
        Some(c) => Err(format!("pytest failed (exit code {c})")),
        None => Err("pytest was killed by a signal".to_string()),
    }
}

/// This binary's path for the Python tests. `cargo test` above may have
/// rebuilt it in place (with other features): Linux then names the running
/// file "PATH (deleted)", and the new binary at PATH is the one to run.
fn xtask_binary() -> Result<PathBuf, CmdError> {
    let exe = std::env::current_exe()
        .map_err(|e| CmdError::failed(format!("cannot locate the xtask binary: {e}")))?;
    let shown = exe.to_string_lossy();
    match shown.strip_suffix(" (deleted)") {
        Some(p) if Path::new(p).is_file() => Ok(PathBuf::from(p)),
        _ => Ok(exe),
    }
}

fn python_step(args: &Args) -> Result<(), CmdError> {
    let root = root();
    eprintln!("xtask test: building the Python package (scripts/python-env.sh)");
    let status = Command::new("bash")
        .arg(root.join("scripts").join("python-env.sh"))
        .current_dir(&root)
        .status()
        .map_err(|e| CmdError::failed(format!("cannot run scripts/python-env.sh: {e}")))?;
    if !status.success() {
        return Err(CmdError::failed(format!(
            "scripts/python-env.sh failed ({status}): the Python environment or the biped_nmpc build"
        )));
    }
    let venv = std::env::var_os("BIPED_VENV").map_or_else(|| root.join(".venv"), PathBuf::from);
    let python = venv.join("bin").join("python");
    let exe = xtask_binary()?;
    eprintln!("xtask test: pytest python/tests");
    let status = Command::new(&python)
        .args(["-m", "pytest", "python/tests", "-q"])
        .args(&args.pytest)
        .env("BIPED_XTASK", &exe)
        .current_dir(&root)
        .status()
        .map_err(|e| CmdError::failed(format!("cannot run {}: {e}", python.display())))?;
    let verdict =
        pytest_verdict(status.code(), !args.pytest.is_empty()).map_err(CmdError::failed)?;
    eprintln!("xtask test: Python tests {verdict}");
    Ok(())
}

pub fn run(args: Args) -> Result<(), CmdError> {
    let ci = std::env::var("CI")
        .map(|v| v == "true" || v == "1")
        .unwrap_or(false);
    let nlopt = !args.no_nlopt && cmake_available();
    if ci && !nlopt && !args.no_nlopt {
        return Err(CmdError::failed(
            "CI=true but CMake was not found: CI must build and test the NLopt backend \
             (install it with `apt-get install -y cmake`)",
        ));
    }
    let python = !args.no_python && python_available();
    if ci && !python {
        return Err(CmdError::failed(
            "CI=true but the Python step is off or python3 was not found: CI must build and \
             test the biped_nmpc package (Debian: `apt-get install -y python3 python3-venv`)",
        ));
    }
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
    let mut cmd = Command::new(cargo);
    // the Python extension needs an interpreter to build: pytest tests it
    cmd.args(["test", "--workspace", "--exclude", "biped-py"]);
    if nlopt {
        cmd.args(["--features", "nmpc-core/slsqp,walker-sim/slsqp,xtask/slsqp"]);
        eprintln!("xtask test: CMake found, testing with the NLopt SLSQP backend");
    } else {
        eprintln!(
            "xtask test: CMake not found, the NLopt SLSQP backend is skipped \
             (install CMake, e.g. `apt-get install -y cmake`, to include it)"
        );
    }
    cmd.args(&args.rest);
    let status = cmd
        .status()
        .map_err(|e| CmdError::failed(format!("cannot run cargo: {e}")))?;
    if !status.success() {
        return Err(CmdError::failed(format!("cargo test failed ({status})")));
    }
    if python {
        python_step(&args)
    } else {
        eprintln!(
            "xtask test: the Python package is skipped ({}); install python3 (with venv) to include it",
            if args.no_python {
                "--no-python"
            } else {
                "python3 not found"
            }
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::pytest_verdict;

    #[test]
    fn pytest_exit_codes() {
        assert!(pytest_verdict(Some(0), false).is_ok());
        assert!(pytest_verdict(Some(5), true).is_ok());
        assert!(pytest_verdict(Some(5), false)
            .unwrap_err()
            .contains("no test"));
        assert!(pytest_verdict(Some(1), true).is_err());
        assert!(pytest_verdict(Some(2), false).is_err());
        assert!(pytest_verdict(None, false).is_err());
    }
}
