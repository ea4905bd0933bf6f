//! The closed loop: plant, reference, NMPC, NDO; one control tick at a time.

use crate::plant::{Plant, PlantError, PlantEvent, PlantState};
use crate::scenario::{Scenario, ScenarioError};
use biped_model::{
    actuator_to_generalized, generalized_to_actuator, relative_angles, BipedModel, Phase, Vec2,
    Vec5,
};
use ndo::{DisturbanceObserver, Measurement};
use nmpc_core::prediction::join;
use nmpc_core::{BackendSettings, HorizonReference, NmpcController, RefPoint, SolveStatus};
use serde::Serialize;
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

/// Adapter: traj-gen's reference as the controller's horizon reference.
pub struct ReferenceAdapter<'a>(pub &'a Reference);

impl HorizonReference for ReferenceAdapter<'_> {
    fn point(&self, step: usize, t: f64) -> RefPoint {
        let s = sample_labels(self.0, step, t);
        RefPoint {
            theta: s.theta,
            thetadot: s.thetadot,
            thetaddot: s.thetaddot,
            phase: s.phase,
        }
    }
    fn touchdown(&self, step: usize) -> Option<f64> {
        // the last touchdown ends the run: it is not predicted
        let steps = self.0.steps();
        if step + 1 < steps.len() {
            Some(steps[step].touchdown)
        } else {
            None
        }
    }
}

/// The reference of step `step` at `t` in that step's labels, never failing:
/// an extrapolation that leaves the workspace is clamped to the step's span.
pub fn sample_labels(r: &Reference, step: usize, t: f64) -> traj_gen::RefSample {
    let steps = r.steps();
    let k = step.min(steps.len().saturating_sub(1));
    r.sample_step(k, t).unwrap_or_else(|_| {
        let sc = &steps[k];
        r.sample_step(k, t.clamp(sc.start, sc.touchdown))
            .unwrap_or_else(|_| r.sample(t))
    })
}

/// `name by amount; …` of named violations or slacks, for the event log.
fn describe(v: &[nmpc_core::Violation]) -> String {
    v.iter()
        .map(|v| format!("{} by {:.3e}", v.name, v.amount))
        .collect::<Vec<_>>()
        .join("; ")
}

/// ` worst: …` of a report's named violations, or nothing when there are none.
fn worst_suffix(r: Option<&nmpc_core::SolveReport>) -> String {
    match r {
        Some(r) if !r.worst_violations.is_empty() => {
            format!(" worst: {}", describe(&r.worst_violations))
        }
        _ => String::new(),
    }
}

/// A plan whose largest soft-limit slack exceeds this [rad] relaxes a limit
/// (counted in the summary, marked in the events).
pub const SLACK_EVENT_THRESHOLD: f64 = 1e-6;

/// One row of the closed-loop log (one per control tick).
#[derive(Debug, Clone, Serialize)]
pub struct LogRow {
    /// Time [s].
    pub t: f64,
    /// Plant phase.
    pub phase: &'static str,
    /// Step index.
    pub step: usize,
    /// Angles [rad].
    pub theta: [f64; 5],
    /// Rates [rad/s].
    pub thetadot: [f64; 5],
    /// Reference angles [rad].
    pub theta_ref: [f64; 5],
    /// Applied actuator torque at the start of the tick [N m].
    pub tau: [f64; 5],
    /// NMPC torque [N m].
    pub tau_nmpc: [f64; 5],
    /// True lumped generalized disturbance as seen by the nominal model [N m].
    pub td_true: [f64; 5],
    /// Observer estimate [N m].
    pub td_hat: [f64; 5],
    /// Hip, world [m].
    pub hip: [f64; 2],
    /// Swing tip, world [m].
    pub tip: [f64; 2],
    /// Stance foot, world x [m] (joint points follow from θ and this).
    pub stance_foot_x: f64,
    /// Solve time [ms] (the feedback phase when the tick was prepared).
    pub solve_ms: f64,
    /// Real-time-iteration preparation time for the next tick [ms] (0 if none).
    pub prep_ms: f64,
    /// Part of the solve spent linearizing (rollouts, stage Jacobians) [ms].
    pub linearize_ms: f64,
    /// Part of the solve spent in QP subproblems (assembly and solve) [ms].
    pub qp_ms: f64,
    /// Part of the solve spent in the line search (trial rollouts) [ms].
    pub line_search_ms: f64,
    /// Observer updates over the control period [ms].
    pub observer_ms: f64,
    /// Largest slack of the soft relative-angle limits in the last applied
    /// plan [rad] (0 when every limit is hard or none is relaxed; a failed
    /// tick, which applies the fallback, keeps the previous value).
    pub max_slack: f64,
    /// Solve status.
    pub status: &'static str,
    /// SQP iterations.
    pub iterations: usize,
    /// Whether the iterate was warm.
    pub warm: bool,
    /// Whether a fallback torque was applied.
    pub fallback: bool,
}

/// A logged event.
#[derive(Debug, Clone, Serialize)]
pub struct Event {
    /// Time [s].
    pub t: f64,
    /// Step index.
    pub step: usize,
    /// Kind (`touchdown`, `liftoff`, `rephase`, `rephase_failed`,
    /// `solver_failure`, `solver_not_converged`, `fallback`, `saturation`,
    /// `contact_violation`, `joint_limit`, `soft_limit_relaxed`,
    /// `soft_limit_restored`, `fell`).
    pub kind: &'static str,
    /// Details.
    pub detail: String,
}

/// Percentiles of a distribution [ms].
#[derive(Debug, Clone, Copy, Serialize, Default, PartialEq)]
pub struct Distribution {
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Maximum.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

impl Distribution {
    /// From samples (NaN-free).
    pub fn of(v: &[f64]) -> Self {
        if v.is_empty() {
            return Self::default();
        }
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let q = |p: f64| s[((s.len() - 1) as f64 * p).round() as usize];
        Self {
            p50: q(0.5),
            p95: q(0.95),
            max: s[s.len() - 1],
            mean: s.iter().sum::<f64>() / s.len() as f64,
        }
    }
}

/// Distributions of the per-phase times of a run [ms].
#[derive(Debug, Clone, Copy, Serialize, Default, PartialEq)]
pub struct PhaseTiming {
    /// Rollouts and stage Jacobians (model, RK4, sensitivities).
    pub linearize: Distribution,
    /// QP subproblems (assembly and solve).
    pub qp: Distribution,
    /// Merit line search.
    pub line_search: Distribution,
    /// Observer updates during the control period.
    pub observer: Distribution,
    /// The solve call (feedback phase when prepared).
    pub total: Distribution,
}

/// Summary of a run (`summary.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Backend name.
    pub backend: String,
    /// Observer feedback on.
    pub ndo: bool,
    /// `completed`, `fell` or `incomplete` (time ran out before the last step).
    pub status: String,
    /// Why it fell, if it did.
    pub fall_reason: Option<String>,
    /// Touchdowns completed.
    pub steps_completed: usize,
    /// Steps planned.
    pub steps_planned: usize,
    /// Simulated time [s].
    pub sim_time_s: f64,
    /// RMS tracking error per joint [deg].
    pub rms_tracking_error_deg: [f64; 5],
    /// RMS over all joints [deg].
    pub rms_tracking_error_deg_all: f64,
    /// Largest tracking error [deg].
    pub max_tracking_error_deg: f64,
    /// Peak |τ| per actuator [N m].
    pub peak_torque_nm: [f64; 5],
    /// Plant steps with at least one saturated actuator.
    pub torque_saturation_count: usize,
    /// Solve time distribution [ms].
    pub solve_time_ms: Distribution,
    /// Compute time per control tick [ms]: solve (feedback) plus the
    /// preparation made for that tick — the figure to compare backends by.
    pub tick_time_ms: Distribution,
    /// Real-time-iteration preparation time distribution [ms] (zeros when the
    /// backend or mode has no preparation/feedback split).
    pub preparation_time_ms: Distribution,
    /// Ticks whose solve was not usable.
    pub solver_failures: usize,
    /// Ticks whose solve stopped short of convergence with a usable plan
    /// (`max_iterations`, `time_limit`; each logged as a
    /// `solver_not_converged` event with its residuals and worst violations).
    #[serde(default)]
    pub solver_not_converged: usize,
    /// Ticks that applied a fallback torque.
    pub fallbacks: usize,
    /// Simulated time / wall time.
    pub real_time_factor: f64,
    /// RMS of (T̂_d − T_d) over the SSP ticks [N m] (null without NDO feedback).
    pub disturbance_estimate_rms_error_nm: Option<f64>,
    /// Contact-condition violations (onsets): normal force ≤ 0, outside the
    /// friction cone, downward landing impulse, swing foot scuffing.
    pub contact_violations: usize,
    /// Joint-limit violations of the plant (onsets).
    pub joint_limit_violations: usize,
    /// Control ticks whose plan relaxes a soft limit (slack > 1e-6 rad).
    #[serde(default)]
    pub soft_limit_ticks: usize,
    /// Largest slack of the soft limits over the run [rad].
    #[serde(default)]
    pub max_slack_rad: f64,
    /// Norm of the projection of the initial rates onto the DSP constraint [rad/s].
    pub initial_velocity_correction: f64,
    /// Largest |centre of pressure| implied by the stance ankle torque [m].
    pub max_cop_offset_m: f64,
    /// Mean SQP iterations per tick.
    pub mean_iterations: f64,
    /// Mean SQP iterations of the ticks that started warm (shifted previous
    /// solution) and of those that started cold.
    pub mean_iterations_warm_cold: [f64; 2],
    /// Per-phase time per tick [ms]: linearization, QP, line search, observer
    /// (sum over the control period), and the whole solve.
    pub timing_ms: PhaseTiming,
    /// Wall time of the run [s].
    pub wall_time_s: f64,
}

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

/// The closed-loop simulation.
pub struct Simulation {
    scenario: Scenario,
    nominal: BipedModel,
    plant: Plant,
    reference: Reference,
    controller: NmpcController,
    observer: DisturbanceObserver,
    ndo_on: bool,
    substeps: usize,
    tau_nmpc: Vec5,
    td_hat: Vec5,
    rows: Vec<LogRow>,
    events: Vec<Event>,
    // statistics
    saturation_count: usize,
    solver_failures: usize,
    not_converged: usize,
    fallbacks: usize,
    contact_violations: usize,
    joint_limit_violations: usize,
    soft_limit_ticks: usize,
    max_slack: f64,
    last_slack: f64,
    contact_bad: bool,
    joint_bad: bool,
    max_cop: f64,
    fell: Option<String>,
    finished: bool,
    init_correction: f64,
    wall: f64,
    last_solve_ms: f64,
    last_status: &'static str,
    last_iters: usize,
    last_warm: bool,
    last_fallback: bool,
    last_prep_ms: f64,
    last_times: nmpc_core::PhaseTimes,
    last_observer_ms: f64,
    failures: Vec<FailedTick>,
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
    pub status: &'static str,
    /// The problem of that tick, with the warm start it was given.
    pub instance: nmpc_core::OcpInstance,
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
        let nominal = BipedModel::new(sc.model).map_err(|e| SimError::Setup(e.to_string()))?;
        let truth =
            BipedModel::new(sc.plant_params()).map_err(|e| SimError::Setup(e.to_string()))?;
        // project the initial rates onto the rear-foot constraint (spec Section 14)
        let th0 = sc.initial_state.theta();
        let v_raw = sc.initial_state.thetadot();
        let v0 = traj_gen::project_dsp_velocity(&truth, &th0, &v_raw);
        let init_correction = (v0 - v_raw).norm();
        let mut init = sc.initial_state;
        init.thetadot = arr5(&v0);
        let reference = Reference::new(&nominal, &sc.gait, &init)
            .map_err(|e| SimError::Setup(e.to_string()))?;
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
        let controller = NmpcController::new(nominal.clone(), sc.controller.clone())
            .map_err(|e| SimError::Setup(e.to_string()))?;
        let mut observer = DisturbanceObserver::new(nominal.clone(), sc.observer.settings)
            .map_err(|e| SimError::Setup(e.to_string()))?;
        observer
            .reset(&Measurement::new(th0, v0))
            .map_err(|e| SimError::Setup(e.to_string()))?;
        let substeps = (sc.simulation.control_period / sc.simulation.dt).round() as usize;
        let mut sim = Self {
            ndo_on: sc.observer.enabled,
            scenario: sc,
            nominal,
            plant,
            reference,
            controller,
            observer,
            substeps,
            tau_nmpc: Vec5::zeros(),
            td_hat: Vec5::zeros(),
            rows: Vec::new(),
            events: Vec::new(),
            saturation_count: 0,
            solver_failures: 0,
            not_converged: 0,
            fallbacks: 0,
            contact_violations: 0,
            joint_limit_violations: 0,
            soft_limit_ticks: 0,
            max_slack: 0.0,
            last_slack: 0.0,
            contact_bad: false,
            joint_bad: false,
            max_cop: 0.0,
            fell: None,
            finished: false,
            init_correction,
            wall: 0.0,
            last_solve_ms: 0.0,
            last_status: "none",
            last_iters: 0,
            last_warm: false,
            last_fallback: false,
            last_prep_ms: 0.0,
            last_times: nmpc_core::PhaseTimes::default(),
            last_observer_ms: 0.0,
            failures: Vec::new(),
        };
        sim.event(0.0, 0, "initial_state", format!("initial rates projected onto the rear-foot constraint: |Δθ̇| = {init_correction:.6} rad/s"));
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
        &self.reference
    }

    /// The controller.
    pub fn controller(&self) -> &NmpcController {
        &self.controller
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

    fn event(&mut self, t: f64, step: usize, kind: &'static str, detail: String) {
        self.events.push(Event {
            t,
            step,
            kind,
            detail,
        });
    }

    /// Planned end of the run [s].
    pub fn end_time(&self) -> f64 {
        self.reference.end_time() + self.scenario.simulation.max_overrun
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

    /// One control period: solve, then integrate the plant at the sensor rate
    /// with the observer in the loop.
    pub fn step(&mut self) {
        if self.finished {
            return;
        }
        let wall0 = Instant::now();
        let st = *self.plant.state();
        let x0 = join(&st.theta, &st.thetadot);
        let out = {
            let adapter = ReferenceAdapter(&self.reference);
            self.controller
                .control(st.t, st.step, st.phase, &x0, &adapter)
        };
        self.tau_nmpc = out.tau;
        // real-time iteration: prepare the next tick from the predicted state
        // (linearize and factor before the measurement; timed separately)
        let tc = self.scenario.simulation.control_period;
        if let Some(xp) = self.controller.predicted_state(tc) {
            let adapter = ReferenceAdapter(&self.reference);
            self.last_prep_ms = 1e3
                * self
                    .controller
                    .prepare(st.t + tc, st.step, st.phase, &xp, &adapter);
        } else {
            self.last_prep_ms = 0.0;
        }
        let solve_ms = out
            .report
            .as_ref()
            .map(|r| r.solve_time * 1e3)
            .unwrap_or(0.0);
        self.last_times = out.report.as_ref().map(|r| r.times).unwrap_or_default();
        self.last_solve_ms = solve_ms;
        self.last_status = out.status.as_str();
        self.last_iters = out.report.as_ref().map(|r| r.iterations).unwrap_or(0);
        self.last_warm = out.warm;
        self.last_fallback = out.fallback;
        if !out.status.is_usable() {
            self.solver_failures += 1;
            if self.failures.len() < 50 {
                self.failures.push(FailedTick {
                    t: st.t,
                    step: st.step,
                    status: out.status.as_str(),
                    instance: self.controller.ocp().to_instance(None),
                });
            }
            let msg = format!(
                "status {} {}{}",
                out.status.as_str(),
                out.error.clone().unwrap_or_default(),
                worst_suffix(out.report.as_ref())
            );
            self.event(st.t, st.step, "solver_failure", msg);
        } else if matches!(
            out.status,
            SolveStatus::MaxIterations | SolveStatus::TimeLimit
        ) {
            // usable but not converged: say how far from it, and where
            self.not_converged += 1;
            if let Some(r) = out.report.as_ref() {
                let msg = format!(
                    "status {} after {} iterations: KKT residual {:.3e}, max violation {:.3e}{}",
                    out.status.as_str(),
                    r.iterations,
                    r.kkt_residual,
                    r.max_violation,
                    worst_suffix(Some(r))
                );
                self.event(st.t, st.step, "solver_not_converged", msg);
            }
        }
        // soft limits: log the slack, count the ticks, and mark where a
        // relaxation starts (with the relaxed limits by name) and ends. Only a
        // plan that is applied counts: a failed tick (fallback torque, or no
        // report) leaves the slack state as it was.
        if let Some(r) = out.report.as_ref().filter(|_| !out.fallback) {
            let slack = r.max_slack;
            let relaxed = slack > SLACK_EVENT_THRESHOLD;
            let was_relaxed = self.last_slack > SLACK_EVENT_THRESHOLD;
            if relaxed {
                self.soft_limit_ticks += 1;
                self.max_slack = self.max_slack.max(slack);
                if !was_relaxed {
                    self.event(
                        st.t,
                        st.step,
                        "soft_limit_relaxed",
                        describe(&r.worst_slacks),
                    );
                }
            } else if was_relaxed {
                self.event(
                    st.t,
                    st.step,
                    "soft_limit_restored",
                    "every soft limit holds in the plan again".into(),
                );
            }
            self.last_slack = slack;
        }
        if out.fallback {
            self.fallbacks += 1;
            self.event(
                st.t,
                st.step,
                "fallback",
                format!("applied fallback torque {:?}", arr5(&out.tau)),
            );
        }
        let limits = self.scenario.controller.limits;
        let dt = self.scenario.simulation.dt;
        let mut tau_first = Vec5::zeros();
        let mut obs_time = 0.0;
        self.last_observer_ms = 0.0;
        for sub in 0..self.substeps {
            let s = *self.plant.state();
            // applied torque: NMPC minus the estimate, saturated
            let mut tau = self.tau_nmpc;
            if self.ndo_on {
                tau -= generalized_to_actuator(&self.td_hat);
            }
            let mut sat = false;
            for k in 0..5 {
                let c = tau[k].clamp(limits.tau_min[k], limits.tau_max[k]);
                if c != tau[k] {
                    sat = true;
                }
                tau[k] = c;
            }
            if sat {
                self.saturation_count += 1;
            }
            if sub == 0 {
                tau_first = tau;
                let td_true = self.lumped_disturbance();
                self.push_row(&s, &tau, &td_true);
            }
            let liftoff = self
                .reference
                .steps()
                .get(s.step)
                .map(|x| x.liftoff)
                .unwrap_or(f64::INFINITY);
            let events = match self.plant.step(&tau, dt, liftoff) {
                Ok(e) => e,
                Err(PlantError::Dynamics { t, source }) => {
                    self.fall(t, s.step, format!("plant dynamics failed: {source}"));
                    break;
                }
            };
            let after = *self.plant.state();
            let meas = Measurement::new(after.theta, after.thetadot);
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
                    } => {
                        switched = true;
                        let planned = self
                            .reference
                            .steps()
                            .get(step)
                            .map(|x| x.touchdown)
                            .unwrap_or(f64::NAN);
                        self.event(t, step, "touchdown", format!(
                            "foot at x = {foot_x:.4} m, planned t = {planned:.4} s, actual t = {t:.6} s (Δ = {:+.1} ms), impulse ({:.3}, {:.3}) N s, KE {:.4} → {:.4} J, residual height {residual_height:.2e} m",
                            (t - planned) * 1e3, impulse[0], impulse[1], kinetic_energy.0, kinetic_energy.1));
                        if impulse[1] <= 0.0 {
                            self.contact_violations += 1;
                            self.event(
                                t,
                                step,
                                "contact_violation",
                                format!("landing impulse not upward: Λ_y = {:.4} N s", impulse[1]),
                            );
                        }
                        if step + 1 < self.reference.steps().len() {
                            if let Err(err) = self.reference.rephase_touchdown(step, t, foot_x) {
                                // keep the planned schedule: the next step's
                                // reference continues from its planned start
                                self.event(
                                    t,
                                    step + 1,
                                    "rephase_failed",
                                    format!("kept the planned schedule: {err}"),
                                );
                            } else {
                                self.event(
                                    t,
                                    step + 1,
                                    "rephase",
                                    format!(
                                        "step {} starts at the actual touchdown t = {t:.6} s",
                                        step + 1
                                    ),
                                );
                            }
                        }
                    }
                    PlantEvent::Liftoff { t, step, early } => {
                        let detail = if early {
                            "rear foot left early: normal force reached zero".to_string()
                        } else {
                            "scheduled lift-off".to_string()
                        };
                        self.event(t, step, "liftoff", detail);
                    }
                }
            }
            // observer at the sensor rate
            let t_obs = Instant::now();
            if switched {
                if let Err(e) = self.observer.on_leg_switch(&meas) {
                    self.fall(after.t, after.step, format!("observer: {e}"));
                }
            } else {
                let nmpc_gen = actuator_to_generalized(&self.tau_nmpc);
                match self.observer.update(
                    &meas,
                    &actuator_to_generalized(&tau),
                    &nmpc_gen,
                    s.phase,
                    dt,
                ) {
                    Ok(_) => {}
                    Err(e) => self.fall(after.t, after.step, format!("observer: {e}")),
                }
            }
            self.td_hat = self.observer.estimate();
            obs_time += t_obs.elapsed().as_secs_f64();
            // at a touchdown the outputs were computed with the old torque
            // relabelled; the new torque comes with the next tick
            if !switched {
                self.physical_checks(&tau);
            }
            if self.fell.is_some() {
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
        let _ = tau_first;
        self.last_observer_ms = obs_time * 1e3;
        if let Some(r) = self.rows.last_mut() {
            r.observer_ms = self.last_observer_ms;
        }
        if self.plant.state().t >= self.end_time() - 1e-12 {
            self.finished = true;
        }
        self.wall += wall0.elapsed().as_secs_f64();
    }

    fn push_row(&mut self, s: &PlantState, tau: &Vec5, td_true: &Vec5) {
        let r = sample_labels(&self.reference, s.step, s.t);
        let p = self.plant.model().points(&s.theta);
        self.rows.push(LogRow {
            t: s.t,
            phase: s.phase.as_str(),
            step: s.step,
            theta: arr5(&s.theta),
            thetadot: arr5(&s.thetadot),
            theta_ref: arr5(&r.theta),
            tau: arr5(tau),
            tau_nmpc: arr5(&self.tau_nmpc),
            td_true: arr5(td_true),
            td_hat: arr5(&self.td_hat),
            hip: [s.stance_foot[0] + p.hip[0], p.hip[1]],
            tip: [s.stance_foot[0] + p.tip[0], p.tip[1]],
            stance_foot_x: s.stance_foot[0],
            solve_ms: self.last_solve_ms,
            prep_ms: self.last_prep_ms,
            linearize_ms: self.last_times.linearize * 1e3,
            qp_ms: self.last_times.qp * 1e3,
            line_search_ms: self.last_times.line_search * 1e3,
            observer_ms: self.last_observer_ms,
            max_slack: self.last_slack,
            status: self.last_status,
            iterations: self.last_iters,
            warm: self.last_warm,
            fallback: self.last_fallback,
        });
    }

    fn fall(&mut self, t: f64, step: usize, reason: String) {
        if self.fell.is_none() {
            self.event(t, step, "fell", reason.clone());
            self.fell = Some(reason);
            self.finished = true;
        }
    }

    fn physical_checks(&mut self, tau: &Vec5) {
        let s = *self.plant.state();
        let o = *self.plant.outputs();
        let mu = self.scenario.plant.ground_friction;
        let fall = self.scenario.simulation.fall;
        let p = self.plant.model().points(&s.theta);
        // falls
        if p.hip[1] < fall.min_hip_height {
            self.fall(
                s.t,
                s.step,
                format!(
                    "hip height {:.3} m below {:.3} m",
                    p.hip[1], fall.min_hip_height
                ),
            );
        } else if s.theta[2].abs() > fall.max_trunk_angle {
            self.fall(
                s.t,
                s.step,
                format!(
                    "trunk angle {:.3} rad beyond ±{:.3} rad",
                    s.theta[2], fall.max_trunk_angle
                ),
            );
        } else if p.tip[1] < -fall.max_foot_penetration {
            self.fall(
                s.t,
                s.step,
                format!("swing foot {:.3} m through the ground", -p.tip[1]),
            );
        }
        // contact conditions
        let mut bad = Vec::new();
        let f = o.stance_force;
        if f[1] <= 0.0 {
            bad.push(format!("stance normal force {:.2} N <= 0", f[1]));
        } else if f[0].abs() > mu * f[1] {
            bad.push(format!(
                "stance force outside the friction cone (|Fx| = {:.2} > μ Fy = {:.2})",
                f[0].abs(),
                mu * f[1]
            ));
        }
        if s.phase == Phase::Dsp && o.lambda[1] > 0.0 && o.lambda[0].abs() > mu * o.lambda[1] {
            bad.push(format!(
                "rear foot outside the friction cone (|λx| = {:.2} > μ λy = {:.2})",
                o.lambda[0].abs(),
                mu * o.lambda[1]
            ));
        }
        if s.phase == Phase::Ssp && !self.plant.armed() && p.tip[1] < -1e-3 {
            bad.push(format!("swing foot scuffs the ground ({:.4} m)", p.tip[1]));
        }
        if s.phase == Phase::Ssp && f[1] > 1.0 {
            self.max_cop = self.max_cop.max((tau[0] / f[1]).abs());
        }
        if !bad.is_empty() {
            if !self.contact_bad {
                self.contact_violations += 1;
                let d = bad.join("; ");
                self.event(s.t, s.step, "contact_violation", d);
            }
            self.contact_bad = true;
        } else {
            self.contact_bad = false;
        }
        let q = relative_angles(&s.theta);
        let l = &self.scenario.controller.limits;
        let viol: Vec<String> = (0..5)
            .filter(|&k| q[k] < l.q_min[k] - 1e-3 || q[k] > l.q_max[k] + 1e-3)
            .map(|k| {
                format!(
                    "q{k} = {:.4} outside [{}, {}]",
                    q[k], l.q_min[k], l.q_max[k]
                )
            })
            .collect();
        if !viol.is_empty() {
            if !self.joint_bad {
                self.joint_limit_violations += 1;
                self.event(s.t, s.step, "joint_limit", viol.join("; "));
            }
            self.joint_bad = true;
        } else {
            self.joint_bad = false;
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
        let n = self.rows.len().max(1) as f64;
        let mut sq = [0.0; 5];
        let mut max_err: f64 = 0.0;
        let mut peak = [0.0f64; 5];
        let mut est_sq = 0.0;
        let mut est_n = 0usize;
        let mut solve = Vec::new();
        let mut prep = Vec::new();
        let mut tick = Vec::new();
        let mut prev_prep = 0.0;
        let mut iters = 0.0;
        let (mut wi, mut wn, mut ci, mut cn) = (0.0, 0usize, 0.0, 0usize);
        let (mut lin, mut qp, mut ls, mut obs) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for r in &self.rows {
            for k in 0..5 {
                let e = (r.theta[k] - r.theta_ref[k]).to_degrees();
                sq[k] += e * e;
                max_err = max_err.max(e.abs());
                peak[k] = peak[k].max(r.tau[k].abs());
            }
            if r.phase == "ssp" {
                for k in 0..5 {
                    let e = r.td_hat[k] - r.td_true[k];
                    est_sq += e * e;
                }
                est_n += 5;
            }
            solve.push(r.solve_ms);
            prep.push(r.prep_ms);
            // the preparation logged on a row is for the next tick
            tick.push(r.solve_ms + prev_prep);
            prev_prep = r.prep_ms;
            iters += r.iterations as f64;
            if r.warm {
                wi += r.iterations as f64;
                wn += 1;
            } else {
                ci += r.iterations as f64;
                cn += 1;
            }
            lin.push(r.linearize_ms);
            qp.push(r.qp_ms);
            ls.push(r.line_search_ms);
            obs.push(r.observer_ms);
        }
        let rms: [f64; 5] = std::array::from_fn(|k| (sq[k] / n).sqrt());
        let rms_all = (sq.iter().sum::<f64>() / (5.0 * n)).sqrt();
        let st = self.plant.state();
        let status = if self.fell.is_some() {
            "fell"
        } else if st.step >= self.scenario.gait.steps {
            "completed"
        } else {
            "incomplete"
        };
        let summary = Summary {
            scenario: self.scenario.name.clone(),
            backend: self.controller.backend_name().to_string(),
            ndo: self.ndo_on,
            status: status.to_string(),
            fall_reason: self.fell.clone(),
            steps_completed: st.step,
            steps_planned: self.scenario.gait.steps,
            sim_time_s: st.t,
            rms_tracking_error_deg: rms,
            rms_tracking_error_deg_all: rms_all,
            max_tracking_error_deg: max_err,
            peak_torque_nm: peak,
            torque_saturation_count: self.saturation_count,
            solve_time_ms: Distribution::of(&solve),
            preparation_time_ms: Distribution::of(&prep),
            tick_time_ms: Distribution::of(&tick),
            solver_failures: self.solver_failures,
            solver_not_converged: self.not_converged,
            fallbacks: self.fallbacks,
            real_time_factor: if self.wall > 0.0 {
                st.t / self.wall
            } else {
                f64::NAN
            },
            disturbance_estimate_rms_error_nm: if self.ndo_on && est_n > 0 {
                Some((est_sq / est_n as f64).sqrt())
            } else {
                None
            },
            contact_violations: self.contact_violations,
            joint_limit_violations: self.joint_limit_violations,
            soft_limit_ticks: self.soft_limit_ticks,
            max_slack_rad: self.max_slack,
            initial_velocity_correction: self.init_correction,
            max_cop_offset_m: self.max_cop,
            mean_iterations: iters / n,
            mean_iterations_warm_cold: [
                if wn > 0 { wi / wn as f64 } else { f64::NAN },
                if cn > 0 { ci / cn as f64 } else { f64::NAN },
            ],
            timing_ms: PhaseTiming {
                linearize: Distribution::of(&lin),
                qp: Distribution::of(&qp),
                line_search: Distribution::of(&ls),
                observer: Distribution::of(&obs),
                total: Distribution::of(&solve),
            },
            wall_time_s: self.wall,
        };
        RunResult {
            rows: self.rows,
            events: self.events,
            summary,
            scenario: self.scenario,
            failures: self.failures,
        }
    }
}
