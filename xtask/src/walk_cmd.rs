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
    /// Skip the companion run with the observer feedback flipped (written to
    /// OUT/compare/; the figures then show this run only).
    #[arg(long)]
    pub no_compare: bool,
    /// Skip the figures (OUT/plots/*.svg) and OUT/report.html.
    #[arg(long)]
    pub no_report: bool,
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
        "riccati" => Ok(BackendSettings::Riccati(SqpSettings::default())),
        "riccati-rti" => Ok(BackendSettings::Riccati(SqpSettings { mode: nmpc_core::SqpMode::RealTimeIteration, ..SqpSettings::default() })),
        other => Err(CmdError::usage(format!(
            "--backend: unknown backend `{other}` (expected sqp, sqp-rti, riccati, riccati-rti or slsqp)"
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
    /// Run one simulation with a progress bar (`label` names it).
    fn simulate(
        scenario: &Scenario,
        opts: &RunOptions,
        quiet: bool,
        label: &str,
    ) -> Result<walker_sim::RunResult, CmdError> {
        let sim = Simulation::new(scenario, opts).map_err(|e| CmdError::usage(e.to_string()))?;
        let t_end = sim.end_time();
        let bar = if quiet {
            indicatif::ProgressBar::hidden()
        } else {
            indicatif::ProgressBar::new(1000)
        };
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix}[{bar:40}] {msg} ({elapsed}, eta {eta})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("#>-"),
        );
        bar.set_prefix(label.to_string());
        let result = sim.run(|t, _| {
            bar.set_position(((t / t_end).clamp(0.0, 1.0) * 1000.0) as u64);
            bar.set_message(format!("{t:5.2}/{t_end:.2} s sim"));
        });
        bar.finish_and_clear();
        Ok(result)
    }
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
    let started = std::time::Instant::now();
    let result = simulate(&scenario, &opts, args.quiet, "")?;
    let meta = RunMeta::collect(started.elapsed().as_secs_f64());
    write_run(&args.out, &result, &meta)
        .map_err(|e| CmdError::failed(format!("writing outputs to {}: {e}", args.out.display())))?;
    crate::output::print_summary(&result.summary);
    // companion: the same scenario with the observer feedback flipped
    let companion = if args.no_compare {
        None
    } else {
        let ndo = !opts.ndo.unwrap_or(scenario.observer.enabled);
        let copts = RunOptions {
            ndo: Some(ndo),
            ..opts.clone()
        };
        let label = if ndo { "with NDO " } else { "without NDO " };
        let c = simulate(&scenario, &copts, args.quiet, label)?;
        let dir = args.out.join("compare");
        let write = || -> std::io::Result<()> {
            std::fs::create_dir_all(&dir)?;
            std::fs::write(
                dir.join("summary.json"),
                serde_json::to_string_pretty(&c.summary)? + "\n",
            )?;
            crate::output::write_log(&dir.join("log.csv"), &c)?;
            crate::output::write_events(&dir.join("events.csv"), &c)
        };
        write().map_err(|e| CmdError::failed(format!("writing {}: {e}", dir.display())))?;
        if let Some(line) = crate::report::comparison(&result, Some(&c)) {
            println!("compare: {line}");
        }
        Some(c)
    };
    if !args.no_report {
        let page =
            crate::report::write_report(&args.out, &result, companion.as_ref()).map_err(|e| {
                CmdError::failed(format!("writing the report to {}: {e}", args.out.display()))
            })?;
        println!("report: {}", page.display());
    }
    println!("outputs: {}", args.out.display());
    Ok(())
}
