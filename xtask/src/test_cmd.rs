//! `cargo xtask test`: the whole test suite.
//!
//! Runs `cargo test --workspace`. When CMake is found (on `PATH`, or named by
//! the `CMAKE` variable), it also enables the `slsqp` feature, so the NLopt
//! backend is built and tested. Under CI (`CI=true`) a missing CMake is an
//! error, so CI always tests that backend.

use crate::CmdError;
use std::process::Command;

#[derive(clap::Args)]
pub struct Args {
    /// Never enable the NLopt backend, even when CMake is found.
    #[arg(long)]
    no_nlopt: bool,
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
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_string());
    let mut cmd = Command::new(cargo);
    cmd.args(["test", "--workspace"]);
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
    if status.success() {
        Ok(())
    } else {
        Err(CmdError::failed(format!("cargo test failed ({status})")))
    }
}
