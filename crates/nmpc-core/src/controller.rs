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

/// The NMPC controller.
pub struct NmpcController {
    settings: NmpcSettings,
    backend: Box<dyn OptimizerBackend>,
    ocp: Ocp,
    iterate: Iterate,
    /// label epoch (step index) of each input and each node of the iterate
    input_epochs: Vec<usize>,
    node_epochs: Vec<usize>,
    new_input_epochs: Vec<usize>,
    new_node_epochs: Vec<usize>,
    last_plan: Option<(usize, Vec<Vec5>, Vec<usize>)>,
    /// A real-time-iteration preparation made for (t, step, phase).
    pending: Option<(f64, usize, Phase, f64)>,
    /// The iterate and label epochs as they were before a preparation
    /// shifted them (restored when the preparation is not used).
    backup: (Iterate, Vec<usize>, Vec<usize>),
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
            input_epochs: Vec::new(),
            node_epochs: Vec::new(),
            new_input_epochs: Vec::new(),
            new_node_epochs: Vec::new(),
            last_plan: None,
            pending: None,
            backup: (Iterate::default(), Vec::new(), Vec::new()),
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
        let m = &self.ocp.model;
        let z = Vec5::zeros();
        match self.settings.torque_reference {
            TorqueReference::Zero => z,
            TorqueReference::GravityCompensation => match r.phase {
                Phase::Ssp => generalized_to_actuator(&m.gravity_vector(&r.theta)),
                Phase::Dsp => m.inverse_dynamics_dsp_min_norm(&r.theta, &z, &z).0,
            },
            TorqueReference::InverseDynamics => match r.phase {
                Phase::Ssp => generalized_to_actuator(&m.inverse_dynamics_ssp(
                    &r.theta,
                    &r.thetadot,
                    &r.thetaddot,
                )),
                Phase::Dsp => {
                    m.inverse_dynamics_dsp_min_norm(&r.theta, &r.thetadot, &r.thetaddot)
                        .0
                }
            },
        }
    }

    /// Fill the OCP of the tick at time `t`, with the plant in step `step`
    /// (its labels) and contact phase `phase` at state `x0`.
    ///
    /// The mode sequence follows the reference's schedule, except that a rear
    /// foot that has already left the ground (plant in SSP while the
    /// reference still says DSP) is predicted free for the rest of that step.
    pub fn build_ocp(
        &mut self,
        t: f64,
        step: usize,
        phase: Phase,
        x0: &Vec10,
        reference: &dyn HorizonReference,
    ) {
        let (np, nc, dt) = (
            self.settings.horizon.np,
            self.settings.horizon.nc,
            self.settings.horizon.dt,
        );
        self.ocp.t0 = t;
        self.ocp.x0 = *x0;
        self.new_input_epochs.clear();
        self.new_node_epochs.clear();
        let mut epoch = step;
        let mut td = reference.touchdown(epoch);
        // a touchdown that is already due (late) is not predicted: the
        // reference pushes the foot down until the plant touches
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
            if epoch == step && phase == Phase::Ssp {
                mid.phase = Phase::Ssp;
            }
            // the node at the end of this stage is pre-impact: labels of `epoch`
            let end = reference.point(epoch, tj + dt);
            self.ocp.stages[j] = StageSpec {
                phase: mid.phase,
                impact_at_start: impact,
                theta_ref: end.theta,
            };
            self.new_node_epochs.push(epoch);
            if j < nc {
                self.ocp.tau_ref[j] = self.torque_reference(&mid);
                self.new_input_epochs.push(epoch);
            }
        }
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
            shift(&mut self.input_epochs);
            shift(&mut self.node_epochs);
            let inputs_ok = self.input_epochs == self.new_input_epochs;
            let nodes_ok = self.node_epochs == self.new_node_epochs;
            if !inputs_ok {
                for i in 0..self.ocp.nc() {
                    if self.input_epochs.get(i) != Some(&self.new_input_epochs[i]) {
                        self.iterate.u[i] = self.ocp.clip_tau(&self.ocp.tau_ref[i]);
                    }
                }
            }
            if !nodes_ok {
                // the labels of some nodes changed (an actual touchdown came
                // earlier or later than predicted): take each such node from
                // the nearest node of the old plan in the same labels, or
                // relabel it by the leg switch; the multiple-shooting solve
                // closes the gaps. (A rollout of the whole horizon from x0
                // diverges on long horizons: the robot is open-loop unstable.)
                let old = self.iterate.x.clone();
                for j in 0..old.len() {
                    let want = self.new_node_epochs[j];
                    if self.node_epochs.get(j) == Some(&want) {
                        continue;
                    }
                    let nearest = (0..old.len())
                        .filter(|&k| self.node_epochs.get(k) == Some(&want))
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
            warm = self.iterate.valid;
        }
        self.input_epochs.clone_from(&self.new_input_epochs);
        self.node_epochs.clone_from(&self.new_node_epochs);
        warm
    }

    /// Real-time-iteration preparation for the tick at `t_next`, from the
    /// predicted state `x_pred` (e.g. [`NmpcController::predicted_state`]):
    /// builds that tick's OCP, warm-starts, and lets the backend linearize
    /// and factor before the measurement. The next [`NmpcController::control`]
    /// at the same `(t, step, phase)` then only runs the feedback phase.
    /// Returns the preparation time [s] (0 when the backend has no split).
    pub fn prepare(
        &mut self,
        t_next: f64,
        step: usize,
        phase: Phase,
        x_pred: &Vec10,
        reference: &dyn HorizonReference,
    ) -> f64 {
        self.pending = None;
        if !self.backend.supports_preparation() || !x_pred.iter().all(|v| v.is_finite()) {
            return 0.0;
        }
        let t0 = std::time::Instant::now();
        // keep what the shift below changes, in case the preparation is not used
        self.backup.0.clone_from(&self.iterate);
        self.backup.1.clone_from(&self.input_epochs);
        self.backup.2.clone_from(&self.node_epochs);
        self.build_ocp(t_next, step, phase, x_pred, reference);
        let warm = self.warm_start();
        match self.backend.prepare(&self.ocp, &mut self.iterate) {
            Ok(true) => {
                let dt = t0.elapsed().as_secs_f64();
                self.pending = Some((t_next, step, phase, if warm { 1.0 } else { 0.0 }));
                dt
            }
            _ => {
                self.restore_backup();
                0.0
            }
        }
    }

    /// Undo the shift of a preparation that will not be used.
    fn restore_backup(&mut self) {
        self.iterate.clone_from(&self.backup.0);
        self.input_epochs.clone_from(&self.backup.1);
        self.node_epochs.clone_from(&self.backup.2);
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

    /// One control tick: build the OCP, warm-start, solve, and return a safe torque.
    pub fn control(
        &mut self,
        t: f64,
        step: usize,
        phase: Phase,
        x0: &Vec10,
        reference: &dyn HorizonReference,
    ) -> ControlOutput {
        let prepared = match self.pending.take() {
            Some((tp, sp, pp, w)) if (tp - t).abs() < 1e-9 && sp == step && pp == phase => {
                Some(w > 0.5)
            }
            Some(_) => {
                // the tick is not the one prepared for (a touchdown or
                // lift-off came first): undo the preparation's shift
                self.backend.discard_preparation();
                self.restore_backup();
                None
            }
            None => None,
        };
        let warm = match prepared {
            Some(w) => {
                // feedback phase: the prepared OCP with the measured state
                self.ocp.x0 = *x0;
                w
            }
            None => {
                self.build_ocp(t, step, phase, x0, reference);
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
        if usable {
            let tau = self.ocp.clip_tau(&self.iterate.u[0]);
            self.last_plan = Some((0, self.iterate.u.clone(), self.input_epochs.clone()));
            ControlOutput {
                tau,
                status,
                report,
                fallback: false,
                error,
                warm,
            }
        } else {
            // fallback: the previous plan shifted (if its labels still match), else the reference torque
            let tau = match &mut self.last_plan {
                Some((used, plan, epochs))
                    if *used + 1 < plan.len() && epochs[*used + 1] == step =>
                {
                    *used += 1;
                    self.ocp.clip_tau(&plan[*used])
                }
                _ => self.ocp.clip_tau(&self.ocp.tau_ref[0]),
            };
            self.iterate.invalidate();
            self.backend.reset();
            self.pending = None;
            ControlOutput {
                tau,
                status,
                report,
                fallback: true,
                error,
                warm,
            }
        }
    }

    /// Predicted joint angles of the current plan (for logging).
    pub fn predicted_angles(&self) -> Vec<Vec5> {
        self.iterate.x.iter().map(|x| split(x).0).collect()
    }
}
