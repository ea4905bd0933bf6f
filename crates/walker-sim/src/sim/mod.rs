//! The closed loop: the plant integrated at the sensor rate, driven through
//! the [`BipedController`] interface (fixed-frame joint state and contact
//! flags in, joint torques out), with the log, events, physical checks and
//! statistics of the run.
//!
//! Per control period ([`Simulation::step`]): `controller.tick()` at the last
//! sample, then per sensor period `controller.command()` → the plant
//! integrates `plant_steps` plant steps under that torque (through the
//! sensors' delay line) → the sensors sample the plant → the sample (left/
//! right joint state, contact flags from the plant's phase, and the plant's
//! exact facts: the applied torque, the integrated phase, the located
//! touchdown) goes to `controller.sense`, until the controller says a tick
//! is due (a full period, or a touchdown) or the run ends.
//!
//! Files: `setup.rs` (the parts from the scenario), `period.rs` (the sensor
//! periods), `record.rs` (log rows, tick statistics, the summary),
//! `physical.rs` (plant events and physical checks).

mod period;
mod physical;
mod record;
mod setup;

pub use setup::{controller_for, controller_settings, FIRST_STANCE};

use crate::checks::{Onset, TIMERS};
use crate::log::{Event, EventKind, LogRow};
use crate::plant::Plant;
use crate::scenario::{Scenario, ScenarioError};
use crate::sensors::Sensing;
use crate::stats::{RunStats, Summary};
use biped_control::{BipedController, Contact, ControlLaw, JointState, Leg, Sample, TickInput};
use biped_model::{BipedModel, Phase};
use ndo::Measurement;
use nmpc_core::{BackendSettings, NmpcController, SolveStatus};
use std::time::Instant;
use thiserror::Error;
use traj_gen::Reference;

/// A failure to set up a run.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SimError {
    /// The scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A component could not be built.
    #[error("{0}")]
    Setup(String),
}

/// Options that override the scenario for one run (command-line flags).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunOptions {
    /// Replace the scenario's backend.
    pub backend: Option<BackendSettings>,
    /// Force the observer feedback on or off.
    pub ndo: Option<bool>,
    /// Replace (Np, Nc).
    pub horizon: Option<(usize, usize)>,
}

/// A plan whose largest soft-limit slack exceeds this [rad] relaxes a limit
/// (counted in the summary, marked in the events).
pub const SLACK_EVENT_THRESHOLD: f64 = 1e-6;

/// Everything a run produced (in memory; the runner writes the files).
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Log rows, one per control tick.
    pub rows: Vec<LogRow>,
    /// Events.
    pub events: Vec<Event>,
    /// Summary.
    pub summary: Summary,
    /// The resolved scenario, as run.
    pub scenario: Scenario,
    /// Ticks whose solve failed, with their problem instances (at most 50).
    pub failures: Vec<FailedTick>,
}

/// A tick whose solve was not usable, with its exact problem (replayable by
/// `cargo xtask solve --ocp`).
#[derive(Debug, Clone)]
pub struct FailedTick {
    /// Time of the tick.
    pub t: f64,
    /// Step index.
    pub step: usize,
    /// Status.
    pub status: SolveStatus,
    /// The problem of that tick, with the warm start it was given.
    pub instance: nmpc_core::OcpInstance,
}

/// At most this many failed ticks keep their problem instance.
const MAX_FAILURES_KEPT: usize = 50;

/// The closed-loop simulation.
pub struct Simulation {
    scenario: Scenario,
    nominal: BipedModel,
    plant: Plant,
    controller: BipedController,
    /// The reference as planned, never re-phased (the nominal schedule).
    nominal_reference: Reference,
    /// Sensor periods per control period.
    sensor_periods: usize,
    /// Plant steps per sensor period.
    plant_steps: usize,
    /// Since when (time of the first violating plant step) each timed
    /// contact condition has been violated.
    violation_since: [Option<f64>; TIMERS],
    /// The first contact violation (for the summary's cause).
    first_violation: Option<String>,
    /// Why the run ended in a numerical failure.
    numerical: Option<String>,
    rows: Vec<LogRow>,
    events: Vec<Event>,
    stats: RunStats,
    contact: Onset,
    joints: Onset,
    /// Largest soft-limit slack of the last applied plan [rad].
    last_slack: f64,
    fell: Option<String>,
    finished: bool,
    init_correction: f64,
    wall: f64,
    failures: Vec<FailedTick>,
    /// Sensors and computation delay (`None`: the law sees the true state
    /// and its torque is applied at once).
    sensing: Option<Sensing>,
}

impl Simulation {
    /// Build the run of a scenario (validated again here). The controller
    /// gets the first sensor sample (t = 0, both feet down) at once.
    ///
    /// # Errors
    /// [`SimError`] if the scenario or a component is invalid.
    pub fn new(scenario: &Scenario, opts: &RunOptions) -> Result<Self, SimError> {
        let sc = setup::resolve(scenario, opts)?;
        let start = setup::start(&sc)?;
        let nominal_reference = start.reference.clone();
        let s0 = *start.plant.state();
        let sensing = sc.sensors.map(|ss| {
            let (dt, model) = (sc.simulation.dt, start.nominal.clone());
            Sensing::new(ss, sc.seed, dt, model, &s0.theta, &s0.thetadot)
        });
        let settings = setup::controller_settings(&sc);
        let controller = BipedController::new(start.nominal.clone(), &settings, start.reference)
            .map_err(|e| SimError::Setup(e.to_string()))?;
        let sensor_periods = (sc.simulation.control_period / sc.sensor_period()).round() as usize;
        let plant_steps = (sc.sensor_period() / sc.simulation.dt).round() as usize;
        let init_correction = start.init_correction;
        let mut sim = Self {
            scenario: sc,
            nominal: start.nominal,
            plant: start.plant,
            controller,
            nominal_reference,
            sensor_periods,
            plant_steps,
            violation_since: [None; TIMERS],
            first_violation: None,
            numerical: None,
            rows: Vec::new(),
            events: Vec::new(),
            stats: RunStats {
                min_rear_impulse: f64::INFINITY,
                ..RunStats::default()
            },
            contact: Onset::default(),
            joints: Onset::default(),
            last_slack: 0.0,
            fell: None,
            finished: false,
            init_correction,
            wall: 0.0,
            failures: Vec::new(),
            sensing,
        };
        sim.event(0.0, 0, EventKind::InitialState, format!("initial rates projected onto the rear-foot constraint: |Δθ̇| = {init_correction:.6} rad/s"));
        // the first sample starts the observer (its tick is the first step's)
        let first = Sample::new(0.0, sim.joint_state(&sim.measurement()), Contact::BOTH);
        sim.controller.sense(&first);
        Ok(sim)
    }

    /// The resolved scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The reference (re-phased as the run goes).
    pub fn reference(&self) -> &Reference {
        self.law().reference()
    }

    /// The controller interface the plant drives.
    pub fn biped_controller(&self) -> &BipedController {
        &self.controller
    }

    /// The control law (NMPC, observer, reference).
    pub fn law(&self) -> &ControlLaw {
        self.controller.law()
    }

    /// The NMPC controller.
    pub fn controller(&self) -> &NmpcController {
        self.law().controller()
    }

    /// Whether the run has ended (completed, fell or out of time).
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// Log so far.
    pub fn rows(&self) -> &[LogRow] {
        &self.rows
    }

    /// Events so far.
    pub fn events(&self) -> &[Event] {
        &self.events
    }

    /// The inputs of the next control tick: the last sensor sample's time
    /// and measured state (the true one without a `sensors` section), the
    /// controller's step and phase.
    pub fn tick_input(&self) -> TickInput {
        self.controller.tick_input()
    }

    /// What the law sees of the plant's current state (labels).
    pub fn measurement(&self) -> Measurement {
        match &self.sensing {
            Some(x) => x.sensors.last(),
            None => {
                let s = self.plant.state();
                Measurement::new(s.theta, s.thetadot)
            }
        }
    }

    /// The stance leg of the plant's current step.
    fn stance(&self) -> Leg {
        Leg::stance_of_step(FIRST_STANCE, self.plant.state().step)
    }

    /// A measurement (labels of the plant's current step) in the fixed frame.
    fn joint_state(&self, m: &Measurement) -> JointState {
        JointState::from_labels(m, self.stance())
    }

    /// The contact flags of the plant's phase: both feet in double support,
    /// the stance foot in single support.
    fn contact_flags(&self) -> Contact {
        match self.plant.state().phase {
            Phase::Dsp => Contact::BOTH,
            Phase::Ssp => Contact::only(self.stance()),
        }
    }

    fn event(&mut self, t: f64, step: usize, kind: EventKind, detail: String) {
        self.events.push(Event {
            t,
            step,
            kind,
            detail,
        });
    }

    /// Planned end of the run [s].
    pub fn end_time(&self) -> f64 {
        self.reference().end_time() + self.scenario.simulation.max_overrun
    }

    /// One control period: a control tick, then the plant integrated at the
    /// sensor rate with the observer in the loop, until the period ends, a
    /// touchdown comes (which triggers the next tick at once), or the run ends.
    pub fn step(&mut self) {
        if self.finished {
            return;
        }
        let wall0 = Instant::now();
        let st = *self.plant.state();
        let tick = self.controller.tick();
        self.record_tick(&st, &tick);
        let observer_s = self.control_period(&tick);
        if let Some(r) = self.rows.last_mut() {
            r.observer_ms = observer_s * 1e3;
        }
        if self.plant.state().t >= self.end_time() - 1e-12 {
            self.finished = true;
        }
        self.wall += wall0.elapsed().as_secs_f64();
    }

    fn fall(&mut self, t: f64, step: usize, reason: String) {
        if self.fell.is_none() {
            self.event(t, step, EventKind::Fell, reason.clone());
            self.fell = Some(reason);
            self.finished = true;
        }
    }

    fn numerical_failure(&mut self, t: f64, step: usize, reason: String) {
        if self.numerical.is_none() && self.fell.is_none() {
            self.event(t, step, EventKind::NumericalFailure, reason.clone());
            self.numerical = Some(reason);
            self.finished = true;
        }
    }

    /// Run to the end, calling `progress(t, t_end)` after every tick.
    pub fn run(mut self, mut progress: impl FnMut(f64, f64)) -> RunResult {
        let t_end = self.end_time();
        while !self.finished {
            self.step();
            progress(self.plant.state().t, t_end);
        }
        self.finish()
    }
}
