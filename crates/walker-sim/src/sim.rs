//! The closed loop: the plant integrated at the sensor rate, driven by the
//! [`ControlLaw`] (NMPC, observer, saturation, re-phasing), with the log,
//! events, physical checks and statistics of the run.

use crate::checks::{self, ContactRules, Onset, TIMERS};
use crate::log::{describe, worst_suffix, Event, EventKind, LogRow};
use crate::plant::{Plant, PlantError, PlantEvent, PlantState};
use crate::scenario::{Scenario, ScenarioError};
use crate::sensors::Sensing;
use crate::stats::{RunFacts, RunStats, RunStatus, Summary};
use biped_control::{
    sample_labels, ControlLaw, LawSettings, SenseError, SensorEvent, TickInput, TickOutcome,
};
use biped_model::{switch_vector, BipedModel, Phase, Vec2, Vec5};
use ndo::Measurement;
use nmpc_core::prediction::join;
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
    law: ControlLaw,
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

fn arr5(v: &Vec5) -> [f64; 5] {
    std::array::from_fn(|k| v[k])
}

impl Simulation {
    /// Build the run of a scenario (validated again here).
    ///
    /// # Errors
    /// [`SimError`] if the scenario or a component is invalid.
    pub fn new(scenario: &Scenario, opts: &RunOptions) -> Result<Self, SimError> {
        let mut sc = scenario.clone();
        if let Some(b) = &opts.backend {
            sc.controller.solver = b.clone();
        }
        if let Some(n) = opts.ndo {
            sc.observer.enabled = n;
        }
        if let Some((np, nc)) = opts.horizon {
            sc.controller.horizon.np = np;
            sc.controller.horizon.nc = nc;
        }
        sc.validate(&sc.name.clone())?;
        let setup = |e: &dyn std::fmt::Display| SimError::Setup(e.to_string());
        let nominal = BipedModel::new(sc.model).map_err(|e| setup(&e))?;
        let truth = BipedModel::new(sc.plant_params()).map_err(|e| setup(&e))?;
        // project the initial rates onto the rear-foot constraint (spec Section 14)
        let th0 = sc.initial_state.theta();
        let v_raw = sc.initial_state.thetadot();
        let v0 = traj_gen::project_dsp_velocity(&truth, &th0, &v_raw);
        let init_correction = (v0 - v_raw).norm();
        let mut init = sc.initial_state;
        init.thetadot = arr5(&v0);
        let reference = Reference::new(&nominal, &sc.gait, &init).map_err(|e| setup(&e))?;
        let nominal_reference = reference.clone();
        let tip0 = truth.points(&th0).tip;
        let state = PlantState {
            t: 0.0,
            theta: th0,
            thetadot: v0,
            phase: Phase::Dsp,
            step: 0,
            stance_foot: Vec2::zeros(),
            rear_foot: Vec2::new(tip0[0], 0.0),
        };
        let plant = Plant::new(
            truth,
            state,
            sc.plant.friction,
            sc.plant.pushes.clone(),
            &sc.simulation,
        );
        let settings = LawSettings {
            nmpc: sc.controller.clone(),
            observer: sc.observer.settings,
            observer_feedback: sc.observer.enabled,
            control_period: sc.simulation.control_period,
        };
        let sensing = sc
            .sensors
            .map(|ss| Sensing::new(ss, sc.seed, sc.simulation.dt, nominal.clone(), &th0, &v0));
        let initial = sensing
            .as_ref()
            .map_or(Measurement::new(th0, v0), |x| x.sensors.last());
        let law = ControlLaw::new(nominal.clone(), &settings, reference, &initial)
            .map_err(|e| setup(&e))?;
        let sensor_periods = (sc.simulation.control_period / sc.sensor_period()).round() as usize;
        let plant_steps = (sc.sensor_period() / sc.simulation.dt).round() as usize;
        let mut sim = Self {
            scenario: sc,
            nominal,
            plant,
            law,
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
        self.law.reference()
    }

    /// The control law (NMPC, observer, reference).
    pub fn law(&self) -> &ControlLaw {
        &self.law
    }

    /// The NMPC controller.
    pub fn controller(&self) -> &NmpcController {
        self.law.controller()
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

    /// The inputs of a control tick at the plant's current state: the
    /// measured state (the true one without a `sensors` section); time,
    /// step and contact phase are known exactly.
    pub fn tick_input(&self) -> TickInput {
        let s = self.plant.state();
        let m = self.measurement();
        TickInput {
            t: s.t,
            step: s.step,
            phase: s.phase,
            x0: join(&m.theta, &m.thetadot),
        }
    }

    /// What the law sees of the plant's current state.
    pub fn measurement(&self) -> Measurement {
        match &self.sensing {
            Some(x) => x.sensors.last(),
            None => {
                let s = self.plant.state();
                Measurement::new(s.theta, s.thetadot)
            }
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

    /// True lumped disturbance as seen by the nominal model:
    /// `D̄ θ̈ + H̄ + Ḡ − T̄ − Jᵀλ` (λ the true rear-foot force in DSP).
    fn lumped_disturbance(&self) -> Vec5 {
        let s = self.plant.state();
        let o = self.plant.outputs();
        let m = &self.nominal;
        let mut td = m.inverse_dynamics_ssp(&s.theta, &s.thetadot, &o.thetaddot) - o.applied;
        if s.phase == Phase::Dsp {
            td -= m.tip_jacobian(&s.theta).transpose() * o.lambda;
        }
        td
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
        let tick = self.law.tick(&self.tick_input());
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

    /// Count and log what the tick's solve did.
    fn record_tick(&mut self, st: &PlantState, tick: &TickOutcome) {
        let out = &tick.control;
        if let Some(bad) = &tick.bad_measurement {
            self.stats.bad_measurements += 1;
            self.stats.fallbacks += 1;
            let msg = format!(
                "tick: non-finite measured state ({bad}); held the last NMPC torque {:?}",
                arr5(&out.tau)
            );
            self.event(st.t, st.step, EventKind::BadMeasurement, msg);
            return;
        }
        if !out.status.is_usable() {
            self.stats.solver_failures += 1;
            if self.failures.len() < MAX_FAILURES_KEPT {
                self.failures.push(FailedTick {
                    t: st.t,
                    step: st.step,
                    status: out.status,
                    instance: self.law.controller().ocp().to_instance(None),
                });
            }
            let msg = format!(
                "status {} {}{}",
                out.status.as_str(),
                out.error.clone().unwrap_or_default(),
                worst_suffix(out.report.as_ref())
            );
            self.event(st.t, st.step, EventKind::SolverFailure, msg);
        } else if matches!(
            out.status,
            SolveStatus::MaxIterations | SolveStatus::TimeLimit
        ) {
            // usable but not converged: say how far from it, and where
            self.stats.not_converged += 1;
            if let Some(r) = out.report.as_ref() {
                let msg = format!(
                    "status {} after {} iterations: KKT residual {:.3e}, max violation {:.3e}{}",
                    out.status.as_str(),
                    r.iterations,
                    r.kkt_residual,
                    r.max_violation,
                    worst_suffix(Some(r))
                );
                self.event(st.t, st.step, EventKind::SolverNotConverged, msg);
            }
        }
        self.record_slack(st, tick);
        if out.fallback {
            self.stats.fallbacks += 1;
            self.event(
                st.t,
                st.step,
                EventKind::Fallback,
                format!("applied fallback torque {:?}", arr5(&out.tau)),
            );
        }
    }

    /// Soft limits: log the slack, count the ticks, and mark where a
    /// relaxation starts (with the relaxed limits by name) and ends. Only a
    /// plan that is applied counts: a failed tick (fallback torque, or no
    /// report) leaves the slack state as it was.
    fn record_slack(&mut self, st: &PlantState, tick: &TickOutcome) {
        let out = &tick.control;
        let Some(r) = out.report.as_ref().filter(|_| !out.fallback) else {
            return;
        };
        let slack = r.max_slack;
        let relaxed = slack > SLACK_EVENT_THRESHOLD;
        let was_relaxed = self.last_slack > SLACK_EVENT_THRESHOLD;
        if relaxed {
            self.stats.soft_limit_ticks += 1;
            self.stats.max_slack = self.stats.max_slack.max(slack);
            if !was_relaxed {
                let d = describe(&r.worst_slacks);
                self.event(st.t, st.step, EventKind::SoftLimitRelaxed, d);
            }
        } else if was_relaxed {
            self.event(
                st.t,
                st.step,
                EventKind::SoftLimitRestored,
                "every soft limit holds in the plan again".into(),
            );
        }
        self.last_slack = slack;
    }

    /// The sensor periods of one control period, each of `plant_steps`
    /// plant steps under the torque of its start; returns the observer's
    /// wall time over them [s].
    fn control_period(&mut self, tick: &TickOutcome) -> f64 {
        let dt = self.scenario.simulation.dt;
        let sensor_dt = self.scenario.sensor_period();
        let mut observer_s = 0.0;
        for sub in 0..self.sensor_periods {
            let act = self.law.actuation();
            let mut switched = false;
            let mut phase = self.plant.state().phase;
            let mut applied = act.tau;
            for k in 0..self.plant_steps {
                let s = *self.plant.state();
                if act.saturated {
                    self.stats.saturated_steps += 1;
                }
                // the computation delay: the plant gets the torque commanded
                // d plant steps ago (sensors section; none by default)
                applied = match &mut self.sensing {
                    Some(x) => x.delay.apply(&act.tau),
                    None => act.tau,
                };
                if sub == 0 && k == 0 {
                    let td_true = self.lumped_disturbance();
                    self.push_row(&s, &applied, &td_true, tick);
                }
                for j in 0..5 {
                    self.stats.peak_torque[j] = self.stats.peak_torque[j].max(applied[j].abs());
                }
                let liftoff = self
                    .reference()
                    .steps()
                    .get(s.step)
                    .map(|x| x.liftoff)
                    .unwrap_or(f64::INFINITY);
                let events = match self.plant.step(&applied, dt, liftoff) {
                    Ok(e) => e,
                    Err(PlantError::Dynamics { t, source }) => {
                        self.numerical_failure(t, s.step, format!("plant dynamics: {source}"));
                        return observer_s;
                    }
                };
                let o = *self.plant.outputs();
                self.stats.friction_iterations += o.friction_iterations;
                phase = o.integrated_phase;
                switched = self.plant_events(events);
                // at a touchdown the outputs were computed with the old torque
                // relabelled; the new torque comes with the next tick
                if !switched {
                    self.physical_checks(&applied);
                }
                if self.finished || switched {
                    break;
                }
            }
            if self.finished {
                break;
            }
            // observer at the sensor rate, with the phase the plant integrated
            // in; it sees only what the sensors measured of the true state
            let after = *self.plant.state();
            let t_obs = Instant::now();
            let meas = match &mut self.sensing {
                Some(x) => {
                    if switched {
                        x.delay.leg_switch();
                    }
                    x.sensors
                        .sample(after.t, &after.theta, &after.thetadot, switched)
                }
                None => Measurement::new(after.theta, after.thetadot),
            };
            let sensed = if switched {
                SensorEvent::LegSwitch
            } else {
                SensorEvent::Integrated {
                    applied,
                    phase,
                    dt: sensor_dt,
                }
            };
            match self.law.sense(&meas, sensed) {
                Ok(()) => {}
                Err(SenseError::BadMeasurement(bad)) => {
                    self.stats.bad_measurements += 1;
                    self.event(
                        after.t,
                        after.step,
                        EventKind::BadMeasurement,
                        format!("sensor sample dropped ({bad}): the observer holds its estimate"),
                    );
                }
                Err(e) => self.numerical_failure(after.t, after.step, format!("observer: {e}")),
            }
            observer_s += t_obs.elapsed().as_secs_f64();
            if self.finished {
                break;
            }
            if after.step >= self.scenario.gait.steps {
                self.finished = true;
                break;
            }
            if switched {
                // the held torque is in the old labels: re-solve at once
                // (event-triggered control tick at the touchdown)
                break;
            }
        }
        observer_s
    }

    /// Log the plant's events of one sensor period and hand touchdowns to
    /// the law (re-phasing); returns whether the legs switched.
    fn plant_events(&mut self, events: Vec<PlantEvent>) -> bool {
        let mut switched = false;
        for e in events {
            match e {
                PlantEvent::Touchdown {
                    t,
                    step,
                    foot_x,
                    impulse,
                    kinetic_energy,
                    residual_height,
                    stance_impulse,
                } => {
                    switched = true;
                    let (planned, planned_x) = self
                        .reference()
                        .steps()
                        .get(step)
                        .map_or((f64::NAN, f64::NAN), |x| (x.touchdown, x.next_foot_x));
                    self.stats.touchdown_errors.push(t - planned);
                    self.stats.step_length_errors.push(foot_x - planned_x);
                    self.event(t, step, EventKind::Touchdown, format!(
                        "foot at x = {foot_x:.4} m (planned {planned_x:.4} m), planned t = {planned:.4} s, actual t = {t:.6} s (Δ = {:+.1} ms), impulse ({:.3}, {:.3}) N s, rear-foot impulse ({:.3}, {:.3}) N s, KE {:.4} → {:.4} J, residual height {residual_height:.2e} m",
                        (t - planned) * 1e3, impulse[0], impulse[1], stance_impulse[0], stance_impulse[1], kinetic_energy.0, kinetic_energy.1));
                    self.stats.min_rear_impulse =
                        self.stats.min_rear_impulse.min(stance_impulse[1]);
                    if let Some(cause) = self.impulse_violation(t, &impulse) {
                        self.stats.contact_violations += 1;
                        self.first_violation.get_or_insert_with(|| cause.clone());
                        self.event(t, step, EventKind::ContactViolation, cause.clone());
                        if self.scenario.plant.contact.end_run {
                            self.fall(t, step, cause);
                            continue;
                        }
                    }
                    let after = *self.plant.state();
                    let meas = Measurement::new(after.theta, after.thetadot);
                    match self.law.touchdown(t, step, foot_x, &meas) {
                        None => {}
                        Some(Err(err)) => {
                            // a stale schedule would be tracked from here on:
                            // end the run instead
                            self.stats.rephase_failures += 1;
                            self.event(
                                t,
                                step + 1,
                                EventKind::RephaseFailed,
                                format!("the reference cannot be re-planned: {err}"),
                            );
                            self.fall(
                                t,
                                step,
                                format!(
                                    "re-phasing failed at the touchdown at t = {t:.4} s: {err}"
                                ),
                            );
                        }
                        Some(Ok(())) => self.event(
                            t,
                            step + 1,
                            EventKind::Rephase,
                            format!(
                                "step {} starts at the actual touchdown t = {t:.6} s",
                                step + 1
                            ),
                        ),
                    }
                }
                PlantEvent::Liftoff { t, step, early } => {
                    let detail = if early {
                        "rear foot left early: normal force reached zero".to_string()
                    } else {
                        "scheduled lift-off".to_string()
                    };
                    self.event(t, step, EventKind::Liftoff, detail);
                }
            }
        }
        switched
    }

    /// A landing impulse a unilateral frictional contact cannot give (it
    /// acts at once: no tolerance), as the cause of the fall. The impulse on
    /// the other (old stance) foot is not checked: spec Section 9 keeps that
    /// foot pinned through the impact; it is logged and its smallest
    /// vertical value is in the summary (see docs/plant.md).
    fn impulse_violation(&self, t: f64, landing: &Vec2) -> Option<String> {
        let mu = self.scenario.plant.ground_friction;
        if landing[1] <= 0.0 {
            Some(format!(
                "landing foot bounced at the touchdown at t = {t:.4} s: impulse Λ_y = {:.4} N s <= 0",
                landing[1]
            ))
        } else if landing[0].abs() > mu * landing[1] {
            Some(format!(
                "landing foot slipped at the touchdown at t = {t:.4} s: impulse |Λ_x| = {:.4} > μ Λ_y = {:.4} N s",
                landing[0].abs(),
                mu * landing[1]
            ))
        } else {
            None
        }
    }

    fn push_row(&mut self, s: &PlantState, tau: &Vec5, td_true: &Vec5, tick: &TickOutcome) {
        let r = sample_labels(self.reference(), s.step, s.t);
        // the nominal schedule's reference, in this step's labels
        let nom = self.nominal_reference.sample(s.t);
        let nominal = if (nom.step + s.step) % 2 == 1 {
            switch_vector(&nom.theta)
        } else {
            nom.theta
        };
        let p = self.plant.model().points(&s.theta);
        let out = &tick.control;
        let report = out.report.as_ref();
        let times = report.map(|r| r.times).unwrap_or_default();
        self.rows.push(LogRow {
            t: s.t,
            phase: s.phase,
            step: s.step,
            theta: arr5(&s.theta),
            thetadot: arr5(&s.thetadot),
            theta_ref: arr5(&r.theta),
            theta_ref_nominal: arr5(&nominal),
            tau: arr5(tau),
            tau_nmpc: arr5(&self.law.tau_nmpc()),
            td_true: arr5(td_true),
            td_hat: arr5(&self.law.estimate()),
            hip: [s.stance_foot[0] + p.hip[0], p.hip[1]],
            tip: [s.stance_foot[0] + p.tip[0], p.tip[1]],
            stance_foot_x: s.stance_foot[0],
            solve_ms: report.map(|r| r.solve_time * 1e3).unwrap_or(0.0),
            prep_ms: 1e3 * tick.preparation_time_s,
            linearize_ms: times.linearize * 1e3,
            qp_ms: times.qp * 1e3,
            line_search_ms: times.line_search * 1e3,
            observer_ms: 0.0,
            max_slack: self.last_slack,
            status: out.status,
            iterations: report.map(|r| r.iterations).unwrap_or(0),
            warm: out.warm,
            fallback: out.fallback,
            theta_meas: self.sensing.as_ref().map(|x| arr5(&x.sensors.last().theta)),
            thetadot_meas: self
                .sensing
                .as_ref()
                .map(|x| arr5(&x.sensors.last().thetadot)),
        });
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

    /// Falls, contact conditions (counted at their onset, timed, and ending
    /// the run when a supporting foot's lasts longer than the tolerance), the
    /// centre of pressure and joint limits after a plant step.
    fn physical_checks(&mut self, tau: &Vec5) {
        let s = *self.plant.state();
        let dt = self.scenario.simulation.dt;
        let rules = ContactRules {
            mu: self.scenario.plant.ground_friction,
            foot: self.scenario.plant.foot,
        };
        let f = checks::check(
            &self.plant,
            tau,
            &rules,
            &self.scenario.simulation.fall,
            &self.scenario.controller.limits,
        );
        if let Some(reason) = f.fall {
            self.fall(s.t, s.step, reason);
        }
        if let Some(cop) = f.cop {
            self.stats.max_cop = self.stats.max_cop.max(cop.abs());
        }
        if !f.contact.is_empty() {
            self.stats.contact_violation_time += dt;
        }
        let tolerance = self.scenario.plant.contact.tolerance;
        let mut active = [false; TIMERS];
        for c in &f.contact {
            let Some(i) = c.timer() else { continue };
            active[i] = true;
            let since = *self.violation_since[i].get_or_insert(s.t);
            // each violating plant step counts in full
            let lasted = s.t - since + dt;
            if lasted > tolerance + 1e-12 && self.scenario.plant.contact.end_run {
                let cause = format!(
                    "{} {} at t = {since:.4} s: {} (violated for {:.1} ms, tolerance {:.1} ms)",
                    c.foot.name(),
                    c.failure.verb(),
                    c.detail,
                    lasted * 1e3,
                    tolerance * 1e3
                );
                self.fall(s.t, s.step, cause);
            }
        }
        for (since, on) in self.violation_since.iter_mut().zip(active) {
            if !on {
                *since = None;
            }
        }
        if self.contact.update(!f.contact.is_empty()) {
            self.stats.contact_violations += 1;
            let d = f
                .contact
                .iter()
                .map(|c| format!("{} {}: {}", c.foot.name(), c.failure.verb(), c.detail))
                .collect::<Vec<_>>()
                .join("; ");
            self.first_violation
                .get_or_insert_with(|| format!("at t = {:.4} s: {d}", s.t));
            self.event(s.t, s.step, EventKind::ContactViolation, d);
        }
        if self.joints.update(!f.joints.is_empty()) {
            self.stats.joint_limit_violations += 1;
            self.event(s.t, s.step, EventKind::JointLimit, f.joints.join("; "));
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

    /// Close the run and compute the summary.
    pub fn finish(self) -> RunResult {
        let st = self.plant.state();
        let planned = self.scenario.gait.steps;
        let (status, cause) = if let Some(r) = &self.fell {
            (RunStatus::Fell, Some(r.clone()))
        } else if let Some(r) = &self.numerical {
            (RunStatus::NumericalFailure, Some(r.clone()))
        } else if st.step >= planned && self.stats.contact_violations == 0 {
            (RunStatus::Completed, None)
        } else if st.step >= planned {
            let first = self.first_violation.clone().unwrap_or_default();
            (
                RunStatus::CompletedWithViolations,
                Some(format!(
                    "{} contact violations over {:.1} ms in total, the first {first}",
                    self.stats.contact_violations,
                    self.stats.contact_violation_time * 1e3
                )),
            )
        } else {
            (
                RunStatus::Incomplete,
                Some(format!(
                    "time ran out at t = {:.3} s after {} of {planned} steps",
                    st.t, st.step
                )),
            )
        };
        let facts = RunFacts {
            scenario: self.scenario.name.clone(),
            backend: self.law.controller().backend_name().to_string(),
            ndo: self.law.observer_feedback(),
            status,
            fall_reason: self.fell.clone(),
            cause,
            steps_completed: st.step,
            steps_planned: self.scenario.gait.steps,
            sim_time_s: st.t,
            wall_time_s: self.wall,
            initial_velocity_correction: self.init_correction,
        };
        let mut summary = self.stats.summary(facts, &self.rows);
        summary.sensing = self.sensing.as_ref().map(Sensing::summary);
        RunResult {
            rows: self.rows,
            events: self.events,
            summary,
            scenario: self.scenario,
            failures: self.failures,
        }
    }
}
