//! `cargo xtask`: the biped-nmpc runner.
//!
//! One binary, one `match` over subcommands (rust-analyzer's xtask pattern).
//! Only this runner (and walker-sim's scenario loader) reads or writes files.

#![allow(missing_docs)]

mod atlas;
mod batch;
mod mjcf_cmd;
mod model_cmd;
mod ocp_cmd;
mod output;
mod plot_cmd;
mod plots;
mod reference_cmd;
mod report;
mod solve_cmd;
mod sweep_cmd;
mod sweep_plot;
mod test_cmd;
mod walk_cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "cargo xtask", about = "biped-nmpc runner", version)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Print D, H, G, J, J̇θ̇, joint points, SSP/DSP accelerations and the impact map at a state.
    Model(model_cmd::Args),
    /// Sample the reference gait of a scenario (CSV).
    Reference(reference_cmd::Args),
    /// Run a scenario in closed loop and write summary, log, events and run record.
    Walk(walk_cmd::Args),
    /// Run a scenario up to a time and write the OCP of that control tick (JSON).
    Ocp(ocp_cmd::Args),
    /// Solve one OCP instance (JSON) with a backend and report the result.
    Solve(solve_cmd::Args),
    /// Run every scenario × backend × observer × horizon combination in parallel.
    Sweep(sweep_cmd::Args),
    /// Join the outputs of sweep shards.
    SweepMerge(sweep_cmd::MergeArgs),
    /// Robustness atlas: closed-loop runs over scenario fields, with and without the observer.
    Atlas(atlas::Args),
    /// Join the outputs of atlas shards.
    AtlasMerge(atlas::MergeArgs),
    /// Draw the figures and report of `walk` from a run's files (log.csv, …).
    Plot(plot_cmd::Args),
    /// Write the biped of a scenario as a MuJoCo model (MJCF).
    Mjcf(mjcf_cmd::Args),
    /// Run the whole test suite (adds the NLopt backend when CMake is available).
    Test(test_cmd::Args),
}

/// Error of a subcommand: message and exit code.
#[derive(Debug)]
pub struct CmdError {
    pub code: u8,
    pub msg: String,
}

impl CmdError {
    /// Bad user input: exit code 2.
    pub fn usage(msg: impl Into<String>) -> Self {
        Self {
            code: 2,
            msg: msg.into(),
        }
    }
    /// A failure while running: exit code 1.
    pub fn failed(msg: impl Into<String>) -> Self {
        Self {
            code: 1,
            msg: msg.into(),
        }
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let res = match cli.cmd {
        Cmd::Model(a) => model_cmd::run(a),
        Cmd::Reference(a) => reference_cmd::run(a),
        Cmd::Test(a) => test_cmd::run(a),
        Cmd::Walk(a) => walk_cmd::run(a),
        Cmd::Sweep(a) => sweep_cmd::run(a),
        Cmd::SweepMerge(a) => sweep_cmd::merge(a),
        Cmd::Ocp(a) => ocp_cmd::run(a),
        Cmd::Solve(a) => solve_cmd::run(a),
        Cmd::Mjcf(a) => mjcf_cmd::run(a),
        Cmd::Plot(a) => plot_cmd::run(a),
        Cmd::Atlas(a) => atlas::run(a),
        Cmd::AtlasMerge(a) => atlas::merge(a),
    };
    match res {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", e.msg);
            ExitCode::from(e.code)
        }
    }
}
