//! The NMPC controller on top of a backend: builds each tick's [`Ocp`] from
//! the reference's mode schedule, warm-starts the caller-owned iterate, and
//! always returns a usable torque.

use crate::backend::{Iterate, OptimizerBackend, SolveError, SolveReport, SolveStatus};
use crate::ocp::{Ocp, StageSpec};
use crate::prediction::split;
use crate::settings::{NmpcSettings, SettingsError, TorqueReference};
use crate::{Vec10, Vec5};
use biped_model::{generalized_to_actuator, BipedModel, Phase};
use thiserror::Error;

/// One point of a reference gait, in the labels of its step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefPoint {
    /// θ_d.
    pub theta: Vec5,
    /// θ̇_d.
    pub thetadot: Vec5,
    /// θ̈_d.
    pub thetaddot: Vec5,
    /// Contact phase.
    pub phase: Phase,
}

/// What the controller needs to know of a reference gait.
pub trait HorizonReference {
    /// The reference of step `step` at time `t` (extrapolated past the step's
    /// scheduled end while its touchdown has not happened).
    fn point(&self, step: usize, t: f64) -> RefPoint;
    /// The scheduled touchdown that ends step `step` (`None` after the last step).
    fn touchdown(&self, step: usize) -> Option<f64>;
}

/// A controller construction error.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ControllerError {
    /// Invalid settings.
    #[error(transparent)]
    Settings(#[from] SettingsError),
    /// The backend cannot be built.
    #[error(transparent)]
    Backend(#[from] SolveError),
}

/// What one control tick returns.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlOutput {
    /// Actuator torque to apply (always finite and within the limits).
    pub tau: Vec5,
    /// Status of the solve (`NumericalFailure` also when the solve errored).
    pub status: SolveStatus,
    /// The backend's report (None if the solve returned an error).
    pub report: Option<SolveReport>,
    /// Whether `tau` is a fallback (shifted previous plan or reference torque).
    pub fallback: bool,
    /// Error message of a failed solve.
    pub error: Option<String>,
    /// Whether the iterate was warm (a shifted previous solution).
    pub warm: bool,
}

/// The inputs of one control tick: when, in which step (the labels of the
/// stance and swing leg) and contact phase the plant is, and its measured
/// state `x0 = (θ, θ̇)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickInput {
    /// Time of the tick [s].
    pub t: f64,
    /// Step index (the labels of `x0`).
    pub step: usize,
    /// Contact phase of the plant.
    pub phase: Phase,
    /// Measured state `(θ, θ̇)` (or, for a preparation, the predicted one).
    pub x0: Vec10,
}

/// A real-time-iteration preparation of one tick, returned by
/// [`NmpcController::prepare`] and handed back to
/// [`NmpcController::control`] with the tick it was made for.
///
/// The controller uses it when the tick has the step and phase it was made
/// for (the caller decides that the tick is the regular next one: after a
/// touchdown, which triggers a tick of its own, it passes `None`); otherwise
/// it undoes the preparation's shift of the iterate, so an unused
/// preparation leaves no trace.
#[derive(Debug, Clone, PartialEq)]
#[must_use = "hand the preparation back to `control` (or drop it: the next tick then undoes it)"]
pub struct Preparation {
    /// Which preparation of this controller it is.
    id: u64,
    /// The tick it was made for (`x0` the predicted state).
    tick: TickInput,
    /// Whether its iterate was warm (a shifted previous solution).
    warm: bool,
    /// Wall time it took [s].
    pub time_s: f64,
}

impl Preparation {
    /// The tick it was made for (with the predicted state as `x0`).
    pub fn tick(&self) -> &TickInput {
        &self.tick
    }
}

/// The label epoch (step index) of each input and each node of a plan.
#[derive(Debug, Clone, Default, PartialEq)]
struct Epochs {
    inputs: Vec<usize>,
    nodes: Vec<usize>,
}

/// The warm start as it was before a preparation shifted it (restored
/// when that preparation goes unused).
#[derive(Debug, Clone, Default)]
struct SavedWarmStart {
    iterate: Iterate,
    epochs: Epochs,
}

/// The last applied plan, for the fallback: its inputs, their epochs and
/// how many of them have been used.
#[derive(Debug, Clone)]
struct LastPlan {
    used: usize,
    inputs: Vec<Vec5>,
    epochs: Vec<usize>,
}

/// The NMPC controller.
pub struct NmpcController {
    settings: NmpcSettings,
    backend: Box<dyn OptimizerBackend>,
    ocp: Ocp,
    iterate: Iterate,
    /// label epochs of the iterate, and of the OCP just built
    epochs: Epochs,
    new_epochs: Epochs,
    last_plan: Option<LastPlan>,
    /// The id of the preparation the backend and iterate are set up for.
    outstanding: Option<u64>,
    /// Ids handed out so far.
    preparations: u64,
    saved: SavedWarmStart,
}

impl NmpcController {
    /// Build a controller for the nominal `model`.
    ///
    /// # Errors
    /// Invalid settings, or a backend that is not built.
    pub fn new(model: BipedModel, settings: NmpcSettings) -> Result<Self, ControllerError> {
        settings.validate()?;
        let backend = settings.solver.build()?;
        Ok(Self::with_backend(model, settings, backend))
    }

    /// Build with an explicit backend object (settings are still validated by the caller).
    pub fn with_backend(
        model: BipedModel,
        settings: NmpcSettings,
        backend: Box<dyn OptimizerBackend>,
    ) -> Self {
        let ocp = Ocp::from_settings(model, &settings);
        Self {
            settings,
            backend,
            ocp,
            iterate: Iterate::default(),
            epochs: Epochs::default(),
            new_epochs: Epochs::default(),
            last_plan: None,
            outstanding: None,
            preparations: 0,
            saved: SavedWarmStart::default(),
        }
    }

    /// Settings.
    pub fn settings(&self) -> &NmpcSettings {
        &self.settings
    }

    /// The backend's name.
    pub fn backend_name(&self) -> &'static str {
        self.backend.name()
    }

    /// The OCP of the last tick.
    pub fn ocp(&self) -> &Ocp {
        &self.ocp
    }

    /// The iterate after the last tick.
    pub fn iterate(&self) -> &Iterate {
        &self.iterate
    }

    /// Torque reference of a reference point (spec Section 11).
    pub fn torque_reference(&self, r: &RefPoint) -> Vec5 {
        torque_reference(&self.ocp.model, self.settings.torque_reference, r)
    }

    /// The OCP of the tick `input` (the problem [`NmpcController::control`]
    /// would solve for it, without a preparation), leaving the controller
    /// as it is: for exporting a tick's problem (`cargo xtask ocp`).
    pub fn ocp_for(&self, input: &TickInput, reference: &dyn HorizonReference) -> Ocp {
        let mut ocp = self.ocp.clone();
        let mut epochs = Epochs::default();
        fill_ocp(&mut ocp, &self.settings, input, reference, &mut epochs);
        ocp
    }

    /// Fill the controller's OCP for `input` (and the epochs of its nodes).
    fn build_ocp(&mut self, input: &TickInput, reference: &dyn HorizonReference) {
        fill_ocp(
            &mut self.ocp,
            &self.settings,
            input,
            reference,
            &mut self.new_epochs,
        );
    }

    /// Shift the previous solution for the OCP just built, keeping what has
    /// the right labels; returns whether the iterate is warm.
    fn warm_start(&mut self) -> bool {
        let mut warm = false;
        if self.iterate.fits(&self.ocp) {
            self.iterate.shift();
            let shift = |v: &mut Vec<usize>| {
                if v.len() > 1 {
                    v.rotate_left(1);
                    let n = v.len();
                    v[n - 1] = v[n - 2];
                }
            };
            shift(&mut self.epochs.inputs);
            shift(&mut self.epochs.nodes);
            if self.epochs.inputs != self.new_epochs.inputs {
                for i in 0..self.ocp.nc() {
                    if self.epochs.inputs.get(i) != Some(&self.new_epochs.inputs[i]) {
                        self.iterate.u[i] = self.ocp.clip_tau(&self.ocp.tau_ref[i]);
                    }
                }
            }
            if self.epochs.nodes != self.new_epochs.nodes {
                self.relabel_nodes();
            }
            warm = self.iterate.valid;
        }
        self.epochs.clone_from(&self.new_epochs);
        warm
    }

    /// The labels of some nodes changed (an actual touchdown came earlier or
    /// later than predicted): take each such node from the nearest node of
    /// the old plan in the same labels, or relabel it by the leg switch; the
    /// multiple-shooting solve closes the gaps. (A rollout of the whole
    /// horizon from x0 diverges on long horizons: the robot is open-loop
    /// unstable.)
    fn relabel_nodes(&mut self) {
        let old = self.iterate.x.clone();
        let (had, want) = (&self.epochs.nodes, &self.new_epochs.nodes);
        for j in 0..old.len() {
            let w = want[j];
            if had.get(j) == Some(&w) {
                continue;
            }
            let nearest = (0..old.len())
                .filter(|&k| had.get(k) == Some(&w))
                .min_by_key(|&k| k.abs_diff(j));
            self.iterate.x[j] = match nearest {
                Some(k) => old[k],
                None => {
                    let (th, thd) = split(&old[j]);
                    crate::prediction::join(
                        &biped_model::switch_vector(&th),
                        &biped_model::switch_vector(&thd),
                    )
                }
            };
        }
        self.iterate
            .lambda_dyn
            .iter_mut()
            .for_each(|l| *l = Vec10::zeros());
    }

    /// Real-time-iteration preparation of the tick `next`, whose `x0` is
    /// the predicted state (e.g. [`NmpcController::predicted_state`]):
    /// builds that tick's OCP, warm-starts, and lets the backend linearize
    /// and factor before the measurement. Hand the returned value to the
    /// [`NmpcController::control`] of that tick, which then only runs the
    /// feedback phase. `None` when the backend has no preparation/feedback
    /// split, the prediction is not finite, or the preparation failed (the
    /// controller is then as it was).
    pub fn prepare(
        &mut self,
        next: &TickInput,
        reference: &dyn HorizonReference,
    ) -> Option<Preparation> {
        self.drop_outstanding();
        if !self.backend.supports_preparation() || !next.x0.iter().all(|v| v.is_finite()) {
            return None;
        }
        let t0 = std::time::Instant::now();
        // keep what the shift below changes, in case the preparation is not used
        self.saved.iterate.clone_from(&self.iterate);
        self.saved.epochs.clone_from(&self.epochs);
        self.build_ocp(next, reference);
        let warm = self.warm_start();
        match self.backend.prepare(&self.ocp, &mut self.iterate) {
            Ok(true) => {
                let time_s = t0.elapsed().as_secs_f64();
                self.preparations += 1;
                self.outstanding = Some(self.preparations);
                Some(Preparation {
                    id: self.preparations,
                    tick: *next,
                    warm,
                    time_s,
                })
            }
            _ => {
                self.restore_saved();
                None
            }
        }
    }

    /// Undo the preparation the backend and iterate are set up for, if any.
    fn drop_outstanding(&mut self) {
        if self.outstanding.take().is_some() {
            self.backend.discard_preparation();
            self.restore_saved();
        }
    }

    /// Undo the shift of a preparation that will not be used.
    fn restore_saved(&mut self) {
        self.iterate.clone_from(&self.saved.iterate);
        self.epochs.clone_from(&self.saved.epochs);
    }

    /// The predicted state `dt_ahead` seconds from the last tick (the plan's
    /// nearest node), for [`NmpcController::prepare`].
    pub fn predicted_state(&self, dt_ahead: f64) -> Option<Vec10> {
        let k = ((dt_ahead / self.ocp.dt).round() as usize).max(1);
        self.iterate
            .x
            .get(k - 1)
            .copied()
            .filter(|_| self.iterate.valid)
    }

    /// Whether `prep` is this controller's outstanding preparation, made for
    /// the step and phase of `input`; returns its warm flag.
    fn usable_preparation(&self, input: &TickInput, prep: Option<&Preparation>) -> Option<bool> {
        prep.filter(|p| {
            self.outstanding == Some(p.id)
                && p.tick.step == input.step
                && p.tick.phase == input.phase
        })
        .map(|p| p.warm)
    }

    /// One control tick: build the OCP (or take the prepared one), warm-start,
    /// solve, and return a safe torque.
    ///
    /// `prep` is what [`NmpcController::prepare`] returned for this tick, or
    /// `None`; a preparation made for another step or phase (a touchdown or
    /// lift-off came first) is undone, not used.
    pub fn control(
        &mut self,
        input: &TickInput,
        prep: Option<Preparation>,
        reference: &dyn HorizonReference,
    ) -> ControlOutput {
        let warm = match self.usable_preparation(input, prep.as_ref()) {
            Some(w) => {
                // feedback phase: the prepared OCP with the measured state
                self.outstanding = None;
                self.ocp.x0 = input.x0;
                w
            }
            None => {
                self.drop_outstanding();
                self.build_ocp(input, reference);
                self.warm_start()
            }
        };
        let result = self.backend.solve(&self.ocp, &mut self.iterate);
        let (status, report, error) = match result {
            Ok(r) => (r.status, Some(r), None),
            Err(e) => (SolveStatus::NumericalFailure, None, Some(e.to_string())),
        };
        let usable = status.is_usable()
            && self
                .iterate
                .u
                .first()
                .is_some_and(|u| u.iter().all(|v| v.is_finite()))
            && report.as_ref().is_some_and(|r| r.cost.is_finite());
        let tau = if usable {
            self.last_plan = Some(LastPlan {
                used: 0,
                inputs: self.iterate.u.clone(),
                epochs: self.epochs.inputs.clone(),
            });
            self.ocp.clip_tau(&self.iterate.u[0])
        } else {
            let tau = self.fallback_torque(input.step);
            self.iterate.invalidate();
            self.backend.reset();
            tau
        };
        ControlOutput {
            tau,
            status,
            report,
            fallback: !usable,
            error,
            warm,
        }
    }

    /// The fallback torque: the previous plan shifted (if its labels still
    /// match the plant's step), else the reference torque; clipped.
    fn fallback_torque(&mut self, step: usize) -> Vec5 {
        match &mut self.last_plan {
            Some(p) if p.used + 1 < p.inputs.len() && p.epochs[p.used + 1] == step => {
                p.used += 1;
                self.ocp.clip_tau(&p.inputs[p.used])
            }
            _ => self.ocp.clip_tau(&self.ocp.tau_ref[0]),
        }
    }

    /// Predicted joint angles of the current plan (for logging).
    pub fn predicted_angles(&self) -> Vec<Vec5> {
        self.iterate.x.iter().map(|x| split(x).0).collect()
    }
}

/// Torque reference of a reference point (spec Section 11): zero, gravity
/// compensation, or inverse dynamics of the reference (minimum-norm in DSP).
pub fn torque_reference(model: &BipedModel, kind: TorqueReference, r: &RefPoint) -> Vec5 {
    let z = Vec5::zeros();
    match kind {
        TorqueReference::Zero => z,
        TorqueReference::GravityCompensation => match r.phase {
            Phase::Ssp => generalized_to_actuator(&model.gravity_vector(&r.theta)),
            Phase::Dsp => model.inverse_dynamics_dsp_min_norm(&r.theta, &z, &z).0,
        },
        TorqueReference::InverseDynamics => match r.phase {
            Phase::Ssp => generalized_to_actuator(&model.inverse_dynamics_ssp(
                &r.theta,
                &r.thetadot,
                &r.thetaddot,
            )),
            Phase::Dsp => {
                model
                    .inverse_dynamics_dsp_min_norm(&r.theta, &r.thetadot, &r.thetaddot)
                    .0
            }
        },
    }
}

/// Fill `ocp` for the tick `input`, and the label epoch of each node and
/// input into `epochs`.
///
/// The mode sequence follows the reference's schedule, except that a rear
/// foot that has already left the ground (plant in SSP while the reference
/// still says DSP) is predicted free for the rest of that step. A touchdown
/// that is already due (late) is not predicted: the reference pushes the foot
/// down until the plant touches.
fn fill_ocp(
    ocp: &mut Ocp,
    settings: &NmpcSettings,
    input: &TickInput,
    reference: &dyn HorizonReference,
    epochs: &mut Epochs,
) {
    let h = &settings.horizon;
    let (np, nc, dt) = (h.np, h.nc, h.dt);
    let (t, step) = (input.t, input.step);
    ocp.t0 = t;
    ocp.x0 = input.x0;
    epochs.inputs.clear();
    epochs.nodes.clear();
    let mut epoch = step;
    let mut td = reference.touchdown(epoch);
    if matches!(td, Some(v) if v <= t + 0.5 * dt) {
        td = None;
    }
    for j in 0..np {
        let tj = t + j as f64 * dt;
        let mut impact = false;
        if j >= 1 {
            if let Some(v) = td {
                if tj >= v - 0.5 * dt {
                    impact = true;
                    epoch += 1;
                    td = reference.touchdown(epoch);
                }
            }
        }
        let mut mid = reference.point(epoch, tj + 0.5 * dt);
        if epoch == step && input.phase == Phase::Ssp {
            mid.phase = Phase::Ssp;
        }
        // the node at the end of this stage is pre-impact: labels of `epoch`
        let end = reference.point(epoch, tj + dt);
        ocp.stages[j] = StageSpec {
            phase: mid.phase,
            impact_at_start: impact,
            theta_ref: end.theta,
        };
        epochs.nodes.push(epoch);
        if j < nc {
            ocp.tau_ref[j] = torque_reference(&ocp.model, settings.torque_reference, &mid);
            epochs.inputs.push(epoch);
        }
    }
}
