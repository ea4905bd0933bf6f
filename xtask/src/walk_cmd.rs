//! `cargo xtask walk`: run a scenario in closed loop and write its outputs.

use crate::output::{write_run, RunMeta};
use crate::CmdError;
use nmpc_core::{BackendSettings, SlsqpSettings, SqpSettings};
use std::path::PathBuf;
use walker_sim::{RunOptions, Scenario, Simulation};

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (RON), or a run's `run.json` to repeat it.
    #[arg(long, default_value = "scenarios/paper.ron")]
    pub scenario: PathBuf,
    /// Override the scenario's backend (`sqp`, `slsqp`; default settings of that backend).
    #[arg(long)]
    pub backend: Option<String>,
    /// Override the observer feedback (`on` or `off`).
    #[arg(long)]
    pub ndo: Option<String>,
    /// Output folder.
    #[arg(long, default_value = "out/walk")]
    pub out: PathBuf,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Load a scenario from a RON file or from a `run.json` (its `scenario` field).
pub fn load_scenario(path: &std::path::Path) -> Result<Scenario, CmdError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CmdError::usage(format!("cannot read scenario {}: {e}", path.display())))?;
    let origin = path.display().to_string();
    if path.extension().is_some_and(|e| e == "json") {
        let v: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| CmdError::usage(format!("{origin}: not valid JSON: {e}")))?;
        let ron_text = v
            .get("scenario_ron")
            .and_then(|s| s.as_str())
            .ok_or_else(|| {
                CmdError::usage(format!(
                    "{origin}: no `scenario_ron` field (is it a run.json?)"
                ))
            })?;
        return Scenario::from_ron(ron_text, &origin).map_err(|e| CmdError::usage(e.to_string()));
    }
    Scenario::from_ron(&text, &origin).map_err(|e| CmdError::usage(e.to_string()))
}

/// Parse a `--backend` name into default settings of that backend.
pub fn backend_by_name(name: &str) -> Result<BackendSettings, CmdError> {
    match name {
        "sqp" => Ok(BackendSettings::Sqp(SqpSettings::default())),
        "sqp-rti" => Ok(BackendSettings::Sqp(SqpSettings {
            mode: nmpc_core::SqpMode::RealTimeIteration,
            ..SqpSettings::default()
        })),
        "slsqp" => Ok(BackendSettings::Slsqp(SlsqpSettings::default())),
        other => Err(CmdError::usage(format!(
            "--backend: unknown backend `{other}` (expected sqp, sqp-rti or slsqp)"
        ))),
    }
}

/// Parse `on`/`off`.
pub fn on_off(flag: &str, v: &str) -> Result<bool, CmdError> {
    match v {
        "on" | "true" => Ok(true),
        "off" | "false" => Ok(false),
        _ => Err(CmdError::usage(format!(
            "{flag}: expected `on` or `off`, got `{v}`"
        ))),
    }
}

pub fn run(args: Args) -> Result<(), CmdError> {
    let scenario = load_scenario(&args.scenario)?;
    let mut opts = RunOptions::default();
    if let Some(b) = &args.backend {
        // keep the scenario's settings when it already uses that backend
        let same = scenario.controller.solver.name() == b.as_str();
        if !same {
            opts.backend = Some(backend_by_name(b)?);
        }
    }
    if let Some(n) = &args.ndo {
        opts.ndo = Some(on_off("--ndo", n)?);
    }
    let sim = Simulation::new(&scenario, &opts).map_err(|e| CmdError::usage(e.to_string()))?;
    let t_end = sim.end_time();
    let started = std::time::Instant::now();
    let mut last_print = 0.0;
    let quiet = args.quiet;
    let result = sim.run(|t, _| {
        if !quiet && (t - last_print >= 0.25 || t >= t_end) {
            last_print = t;
            let frac = (t / t_end).clamp(0.0, 1.0);
            let n = (frac * 40.0) as usize;
            eprint!(
                "\r[{}{}] {:5.2}/{:.2} s sim",
                "#".repeat(n),
                "-".repeat(40 - n),
                t,
                t_end
            );
        }
    });
    if !quiet {
        eprintln!();
    }
    let meta = RunMeta::collect(started.elapsed().as_secs_f64());
    write_run(&args.out, &result, &meta)
        .map_err(|e| CmdError::failed(format!("writing outputs to {}: {e}", args.out.display())))?;
    crate::output::print_summary(&result.summary);
    println!("outputs: {}", args.out.display());
    Ok(())
}
