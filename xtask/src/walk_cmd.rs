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
    /// Override the scenario's backend (default settings of that backend;
    /// the scenario's own settings when it already uses that one).
    #[arg(long, value_enum)]
    pub backend: Option<Backend>,
    /// Override the observer feedback.
    #[arg(long, value_enum)]
    pub ndo: Option<OnOff>,
    /// Set a scenario field before the run, by its dotted path (repeatable):
    /// a number, or a RON literal for a field that is not one:
    /// `--set plant.pushes[0].force[0]=120 --set gait.steps=4
    /// --set plant.pushes[0].point=TrunkTop`.
    #[arg(long = "set", value_name = "FIELD=VALUE", value_parser = crate::atlas::fields::parse_set)]
    pub set: Vec<crate::atlas::fields::FieldSet>,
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

/// A `--backend` value: a backend with its default settings.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Backend {
    /// Converged SQP, QPs by clarabel.
    #[value(name = "sqp")]
    Sqp,
    /// SQP, one real-time iteration per tick (preparation + feedback).
    #[value(name = "sqp-rti")]
    SqpRti,
    /// Converged SQP, QPs by the Riccati-recursion interior point.
    #[value(name = "riccati")]
    Riccati,
    /// Riccati SQP, one real-time iteration per tick.
    #[value(name = "riccati-rti")]
    RiccatiRti,
    /// NLopt SLSQP in single shooting (needs the `slsqp` feature).
    #[value(name = "slsqp")]
    Slsqp,
}

impl Backend {
    /// The name on the command line (and in sweep.json, solve --json).
    pub fn name(self) -> &'static str {
        match self {
            Backend::Sqp => "sqp",
            Backend::SqpRti => "sqp-rti",
            Backend::Riccati => "riccati",
            Backend::RiccatiRti => "riccati-rti",
            Backend::Slsqp => "slsqp",
        }
    }

    /// Default settings of this backend.
    pub fn settings(self) -> BackendSettings {
        let rti = SqpSettings {
            mode: nmpc_core::SqpMode::RealTimeIteration,
            ..SqpSettings::default()
        };
        match self {
            Backend::Sqp => BackendSettings::Sqp(SqpSettings::default()),
            Backend::SqpRti => BackendSettings::Sqp(rti),
            Backend::Riccati => BackendSettings::Riccati(SqpSettings::default()),
            Backend::RiccatiRti => BackendSettings::Riccati(rti),
            Backend::Slsqp => BackendSettings::Slsqp(SlsqpSettings::default()),
        }
    }
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An `on`/`off` flag value (`true`/`false` accepted too).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OnOff {
    #[value(name = "on", alias = "true")]
    On,
    #[value(name = "off", alias = "false")]
    Off,
}

impl OnOff {
    /// `true` for `on`.
    pub fn is_on(self) -> bool {
        self == OnOff::On
    }
}

/// A horizon `NPxNC` (prediction and control horizon, NP >= NC >= 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Horizon {
    pub np: usize,
    pub nc: usize,
}

/// Parse a horizon `NPxNC` (`NP,NC` accepted too, where a comma does not
/// separate list items); clap names the flag and the value around the message.
pub fn parse_horizon(v: &str) -> Result<Horizon, String> {
    let bad = || "expected NPxNC with NP >= NC >= 1 (e.g. 20x10)".to_string();
    let (a, b) = v.trim().split_once(['x', ',']).ok_or_else(bad)?;
    let np: usize = a.trim().parse().map_err(|_| bad())?;
    let nc: usize = b.trim().parse().map_err(|_| bad())?;
    if nc < 1 || np < nc {
        return Err(bad());
    }
    Ok(Horizon { np, nc })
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
    let mut scenario = load_scenario(&args.scenario)?;
    if !args.set.is_empty() {
        let origin = format!("{} with --set", args.scenario.display());
        scenario = crate::atlas::fields::apply(&scenario, &args.set, &origin)
            .map_err(|e| CmdError::usage(format!("--set: {e}")))?;
    }
    let mut opts = RunOptions::default();
    if let Some(b) = args.backend {
        // keep the scenario's settings when it already uses that backend
        let same = scenario.controller.solver.name() == b.name();
        if !same {
            opts.backend = Some(b.settings());
        }
    }
    if let Some(n) = args.ndo {
        opts.ndo = Some(n.is_on());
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

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    #[test]
    fn backend_names_agree_on_the_command_line_in_json_and_in_settings() {
        let names: Vec<&str> = Backend::value_variants().iter().map(|b| b.name()).collect();
        assert_eq!(names, ["sqp", "sqp-rti", "riccati", "riccati-rti", "slsqp"]);
        for b in Backend::value_variants() {
            let cli = b.to_possible_value().unwrap();
            assert_eq!(cli.get_name(), b.name());
            assert_eq!(Backend::from_str(b.name(), false), Ok(*b));
            assert_eq!(serde_json::to_value(b).unwrap(), b.name());
            assert_eq!(b.to_string(), b.name());
            // the family of the settings is the name without `-rti`
            let s = b.settings();
            assert_eq!(s.name(), b.name().trim_end_matches("-rti"));
            let rti = matches!(
                &s,
                BackendSettings::Sqp(q) | BackendSettings::Riccati(q)
                    if q.mode == nmpc_core::SqpMode::RealTimeIteration
            );
            assert_eq!(rti, b.name().ends_with("-rti"), "{b}");
        }
    }

    #[test]
    fn on_off_accepts_true_and_false() {
        assert_eq!(OnOff::from_str("on", false), Ok(OnOff::On));
        assert_eq!(OnOff::from_str("true", false), Ok(OnOff::On));
        assert_eq!(OnOff::from_str("off", false), Ok(OnOff::Off));
        assert_eq!(OnOff::from_str("false", false), Ok(OnOff::Off));
        assert!(OnOff::from_str("yes", false).is_err());
        assert!(OnOff::On.is_on() && !OnOff::Off.is_on());
    }

    #[test]
    fn horizons_are_np_x_nc_with_np_at_least_nc_at_least_one() {
        assert_eq!(parse_horizon("20x10"), Ok(Horizon { np: 20, nc: 10 }));
        assert_eq!(parse_horizon(" 12 x 6 "), Ok(Horizon { np: 12, nc: 6 }));
        assert_eq!(parse_horizon("20,10"), Ok(Horizon { np: 20, nc: 10 }));
        assert_eq!(parse_horizon("5x5"), Ok(Horizon { np: 5, nc: 5 }));
        for bad in ["20", "x10", "20x", "5x10", "10x0", "-1x1", "20x10x5", "ax1"] {
            let e = parse_horizon(bad).unwrap_err();
            assert!(e.contains("NPxNC"), "{bad}: {e}");
        }
    }
}
