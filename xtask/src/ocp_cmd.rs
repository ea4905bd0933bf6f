//! `cargo xtask ocp`: run a scenario in closed loop up to a time and write the
//! optimal control problem the controller faced at that tick as JSON
//! ([`nmpc_core::OcpInstance`], schema in docs/ocp-schema.md).
//!
//! The closed loop is stepped tick by tick up to the first control tick whose
//! time is at or after `--at` (ticks are every `simulation.control_period`,
//! plus an event-triggered tick at each touchdown). The problem of that tick
//! is built with [`NmpcController::ocp_for`] from exactly what the
//! controller receives at that tick — time, step, contact phase, measured
//! state and the (re-phased) reference — and the scenario's controller
//! settings and nominal model. The stages and `tau_ref` depend only on these,
//! never on the controller's warm start, so this is the controller's problem
//! of that tick; when the controller still holds that tick's problem after
//! the tick, the two are checked to be identical. With `--horizon NPxNC` the
//! same tick's problem is built for another horizon. No `initial_guess` is
//! written (add one with `jq`, see docs/ocp-schema.md).

use crate::walk_cmd::{load_scenario, parse_horizon, Backend, Horizon};
use crate::CmdError;
use biped_model::{BipedModel, Phase};
use nmpc_core::NmpcController;
use std::path::PathBuf;
use walker_sim::{ReferenceAdapter, RunOptions, Simulation};

/// Slack on the tick time when comparing with `--at` (plant time is a sum of
/// sensor periods, so `0.5` may be reached as `0.49999999999999`).
const TIME_EPS: f64 = 1e-9;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (RON), or a run's `run.json`.
    #[arg(long, default_value = "scenarios/paper.ron")]
    pub scenario: PathBuf,
    /// Time [s]: dump the problem of the first control tick at or after it.
    #[arg(long)]
    pub at: f64,
    /// Output file (pretty JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// Override the scenario's backend for the closed loop (default settings
    /// of that backend); it changes the trajectory, hence the state of the tick.
    #[arg(long, value_enum)]
    pub backend: Option<Backend>,
    /// Build the tick's problem with another horizon `NPxNC` (`NP,NC` accepted
    /// too; the closed loop still runs at the scenario's horizon; this is the
    /// problem a controller of that horizon would face in the same state).
    #[arg(long, value_name = "NPxNC", value_parser = parse_horizon)]
    pub horizon: Option<Horizon>,
}

pub fn run(args: Args) -> Result<(), CmdError> {
    let t_at = args.at;
    if !(t_at.is_finite() && t_at >= 0.0) {
        return Err(CmdError::usage(format!(
            "--at: must be a finite time >= 0 s, got {t_at}"
        )));
    }
    let horizon = args.horizon;
    let scenario = load_scenario(&args.scenario)?;
    let mut opts = RunOptions::default();
    if let Some(b) = args.backend {
        let settings = b.settings();
        // a backend that is not compiled in: its own message, exit code 1
        settings
            .build()
            .map_err(|e| CmdError::failed(e.to_string()))?;
        if scenario.controller.solver.name() != b.name() || b == Backend::SqpRti {
            opts.backend = Some(settings);
        }
    }
    let mut sim = Simulation::new(&scenario, &opts).map_err(|e| CmdError::usage(e.to_string()))?;
    let t_end = sim.end_time();
    if t_at > t_end + TIME_EPS {
        return Err(CmdError::usage(format!(
            "--at {t_at} s is beyond the run of scenario `{}`, which ends at the latest at {t_end:.3} s",
            scenario.name
        )));
    }
    let t_tick = loop {
        if sim.finished() {
            let t_now = sim.plant().state().t;
            if let Some(e) = sim
                .events()
                .iter()
                .find(|e| e.kind == walker_sim::EventKind::Fell)
            {
                return Err(CmdError::failed(format!(
                    "the robot fell at t = {:.4} s (step {}) before a control tick at or after --at {t_at} s: {}",
                    e.t, e.step, e.detail
                )));
            }
            return Err(CmdError::usage(format!(
                "the run of scenario `{}` ended at t = {t_now:.4} s, before a control tick at or after --at {t_at} s",
                scenario.name
            )));
        }
        let t = sim.plant().state().t;
        if t >= t_at - TIME_EPS {
            break t;
        }
        sim.step();
    };
    // the controller's problem of this tick, from the tick's inputs; another
    // horizon needs a controller of that shape (the closed loop keeps the
    // scenario's)
    let input = sim.tick_input();
    let ocp = match horizon {
        None => sim.law().ocp_for(&input),
        Some(Horizon { np, nc }) => {
            let mut settings = sim.scenario().controller.clone();
            settings.horizon.np = np;
            settings.horizon.nc = nc;
            settings
                .validate()
                .map_err(|e| CmdError::usage(format!("--horizon: {e}")))?;
            let nominal = BipedModel::new(sim.scenario().model)
                .map_err(|e| CmdError::failed(format!("nominal model: {e}")))?;
            NmpcController::new(nominal, settings)
                .map_err(|e| CmdError::failed(format!("controller: {e}")))?
                .ocp_for(&input, &ReferenceAdapter(sim.reference()))
        }
    };
    let inst = ocp.to_instance(None);
    // run the tick itself (for the report, and to cross-check the problem)
    sim.step();
    let ctrl = sim.controller();
    let same_tick = ctrl.ocp().t0 == t_tick && horizon.is_none();
    if same_tick && ctrl.ocp().to_instance(None) != inst {
        return Err(CmdError::failed(format!(
            "internal: the controller's problem at t = {t_tick} s differs from the one rebuilt from its inputs"
        )));
    }
    let text = serde_json::to_string_pretty(&inst)
        .map_err(|e| CmdError::failed(format!("serializing the instance: {e}")))?;
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| CmdError::failed(format!("creating {}: {e}", dir.display())))?;
    }
    std::fs::write(&args.out, text + "\n")
        .map_err(|e| CmdError::failed(format!("writing {}: {e}", args.out.display())))?;

    // what the tick was, for the user
    let st_row = sim.rows().last();
    let phases: String = ocp
        .stages
        .iter()
        .map(|s| match (s.impact_at_start, s.phase) {
            (true, _) => '|',
            (false, Phase::Ssp) => 'S',
            (false, Phase::Dsp) => 'D',
        })
        .collect();
    let impacts: Vec<usize> = ocp
        .stages
        .iter()
        .enumerate()
        .filter(|(_, s)| s.impact_at_start)
        .map(|(j, _)| j)
        .collect();
    println!(
        "wrote {}: tick t0 = {:.6} s (first tick at or after {t_at} s)",
        args.out.display(),
        ocp.t0
    );
    if let Some(r) = st_row {
        println!("  plant             step {}, phase {}", r.step, r.phase);
    }
    println!(
        "  horizon           Np = {}, Nc = {}, dt = {} s, {:?} x {} substeps",
        ocp.np(),
        ocp.nc(),
        ocp.dt,
        ocp.integrator.method,
        ocp.integrator.substeps
    );
    println!(
        "  stages            {phases}   (S ssp, D dsp, | impact + switch at the start of the stage, then dsp)"
    );
    if impacts.is_empty() {
        println!("  touchdown         none scheduled in the horizon");
    } else {
        println!("  touchdown         impact_at_start at stage(s) {impacts:?}");
    }
    if let Some(r) = st_row {
        let it = ctrl.iterate();
        let cost = if same_tick && it.fits(&ocp) {
            format!(", cost {:.6e}", ocp.cost(&it.u, &it.x))
        } else {
            String::new()
        };
        println!(
            "  controller        {} ({}, {} iterations, {:.3} ms, {}){cost}",
            ctrl.backend_name(),
            r.status,
            r.iterations,
            r.solve_ms,
            if r.warm { "warm" } else { "cold" }
        );
    }
    Ok(())
}
