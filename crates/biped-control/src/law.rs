//! [`ControlLaw`]: the whole controller of the walking loop.

use crate::reference::ReferenceAdapter;
use biped_model::{actuator_to_generalized, generalized_to_actuator, BipedModel, Phase, Vec5};
use ndo::{DisturbanceObserver, Measurement, NdoError, ObserverSettings};
use nmpc_core::{
    ControlOutput, ControllerError, NmpcController, NmpcSettings, Ocp, Preparation, SolveStatus,
    TickInput,
};
use thiserror::Error;
use traj_gen::{GaitError, MeasuredStart, Reference};

/// Settings of the control law.
#[derive(Debug, Clone, PartialEq)]
pub struct LawSettings {
    /// The NMPC (horizon, weights, limits, backend).
    pub nmpc: NmpcSettings,
    /// The disturbance observer.
    pub observer: ObserverSettings,
    /// Feed the estimate back (`τ = sat(τ_NMPC − R⁻ᵀ T̂_d)`); when false the
    /// observer still runs, but `τ = sat(τ_NMPC)`.
    pub observer_feedback: bool,
    /// Control period `T_c` [s]: the real-time-iteration preparation is made
    /// for the tick `T_c` after the current one.
    pub control_period: f64,
}

/// A control law that cannot be built.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum LawError {
    /// The NMPC settings or backend.
    #[error(transparent)]
    Controller(#[from] ControllerError),
    /// The observer settings or its initial measurement.
    #[error(transparent)]
    Observer(#[from] NdoError),
    /// The control period.
    #[error("control_period: must be finite and > 0 s, got {0}")]
    ControlPeriod(f64),
}

/// What one control tick produced.
#[derive(Debug, Clone, PartialEq)]
pub struct TickOutcome {
    /// The NMPC's output: `tau` is `τ_NMPC` (finite, within the limits),
    /// with the solve's status and report.
    pub control: ControlOutput,
    /// Wall time of the real-time-iteration preparation made for the next
    /// tick [s] (0 when the backend or mode has none).
    pub preparation_time_s: f64,
    /// The measured state was not finite (which component, which value):
    /// no solve ran and the last `τ_NMPC` is held (the fallback).
    pub bad_measurement: Option<String>,
}

/// A measurement the law could not use.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SenseError {
    /// A non-finite angle or rate: the observer keeps its state and its
    /// estimate (the fallback), and the measurement is dropped.
    #[error("bad measurement: {0}")]
    BadMeasurement(String),
    /// The observer failed (its own error).
    #[error(transparent)]
    Observer(#[from] NdoError),
}

/// The first non-finite component of a measurement, named (`θ[2] = NaN`).
fn first_non_finite(theta: &Vec5, thetadot: &Vec5) -> Option<String> {
    let find = |v: &Vec5, name: &str| {
        (0..5)
            .find(|&k| !v[k].is_finite())
            .map(|k| format!("{name}[{k}] = {}", v[k]))
    };
    find(theta, "θ").or_else(|| find(thetadot, "θ̇"))
}

/// The applied actuator torque of one sensor period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuation {
    /// `τ = sat(τ_NMPC − R⁻ᵀ T̂_d)` [N m].
    pub tau: Vec5,
    /// Whether at least one actuator was saturated.
    pub saturated: bool,
}

/// What the sensors saw over one sensor period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorEvent {
    /// The plant integrated over `dt` in `phase` with the applied torque
    /// `applied`; the observer integrates with it.
    Integrated {
        /// Applied actuator torque over the period [N m].
        applied: Vec5,
        /// Contact phase during the period.
        phase: Phase,
        /// Sensor period [s].
        dt: f64,
    },
    /// A touchdown and leg switch happened: the measurement is in the new
    /// labels; the observer relabels its state.
    LegSwitch,
}

/// The whole controller of the walking loop: NMPC, disturbance observer
/// and its compensation, saturation, re-phasing of the reference at the
/// actual touchdown and the leg switch of the observer and the NMPC
/// iterate. See the crate documentation for the mathematics and the call
/// sequence.
pub struct ControlLaw {
    controller: NmpcController,
    observer: DisturbanceObserver,
    reference: Reference,
    feedback: bool,
    control_period: f64,
    tau_min: Vec5,
    tau_max: Vec5,
    tau_nmpc: Vec5,
    td_hat: Vec5,
    preparation: Option<Preparation>,
}

impl ControlLaw {
    /// Build the law for the nominal `model` and the reference gait
    /// `reference`; the observer starts from `initial` (zero estimate).
    ///
    /// # Errors
    /// Invalid NMPC or observer settings, an unbuilt backend, a non-finite
    /// initial measurement, or a control period that is not > 0.
    pub fn new(
        model: BipedModel,
        settings: &LawSettings,
        reference: Reference,
        initial: &Measurement,
    ) -> Result<Self, LawError> {
        if !(settings.control_period > 0.0 && settings.control_period.is_finite()) {
            return Err(LawError::ControlPeriod(settings.control_period));
        }
        let controller = NmpcController::new(model.clone(), settings.nmpc.clone())?;
        let mut observer = DisturbanceObserver::new(model, settings.observer)?;
        observer.reset(initial)?;
        let limits = &settings.nmpc.limits;
        Ok(Self {
            controller,
            observer,
            reference,
            feedback: settings.observer_feedback,
            control_period: settings.control_period,
            tau_min: Vec5::from(limits.tau_min),
            tau_max: Vec5::from(limits.tau_max),
            tau_nmpc: Vec5::zeros(),
            td_hat: Vec5::zeros(),
            preparation: None,
        })
    }

    /// One control tick at the measured state `input`: the NMPC solve (the
    /// feedback phase of the preparation made at the previous tick, when
    /// this is the tick it was made for), then the real-time-iteration
    /// preparation of the next regular tick `t + T_c` from the plan's
    /// prediction. The new `τ_NMPC` is held until the next tick.
    ///
    /// A measured state with a non-finite value runs no solve: the last
    /// `τ_NMPC` is held (clamped to the limits) and the outcome names the
    /// bad component (`bad_measurement`; status `numerical_failure`,
    /// `fallback`).
    pub fn tick(&mut self, input: &TickInput) -> TickOutcome {
        let theta = Vec5::from_fn(|k, _| input.x0[k]);
        let thetadot = Vec5::from_fn(|k, _| input.x0[5 + k]);
        if let Some(bad) = first_non_finite(&theta, &thetadot) {
            // the preparation was made for a state this tick cannot confirm
            self.preparation = None;
            let tau = self
                .tau_nmpc
                .zip_map(&self.tau_min, f64::max)
                .zip_map(&self.tau_max, f64::min);
            self.tau_nmpc = tau;
            return TickOutcome {
                control: ControlOutput {
                    tau,
                    status: SolveStatus::NumericalFailure,
                    report: None,
                    fallback: true,
                    error: Some(format!("non-finite measurement {bad}: last torque held")),
                    warm: false,
                },
                preparation_time_s: 0.0,
                bad_measurement: Some(bad),
            };
        }
        let prep = self.preparation.take();
        let adapter = ReferenceAdapter(&self.reference);
        let control = self.controller.control(input, prep, &adapter);
        self.tau_nmpc = control.tau;
        // real-time iteration: prepare the next tick from the predicted state
        // (linearize and factor before the measurement; timed separately)
        let tc = self.control_period;
        self.preparation = self.controller.predicted_state(tc).and_then(|x0| {
            let next = TickInput {
                t: input.t + tc,
                x0,
                ..*input
            };
            self.controller.prepare(&next, &adapter)
        });
        TickOutcome {
            control,
            preparation_time_s: self.preparation.as_ref().map_or(0.0, |p| p.time_s),
            bad_measurement: None,
        }
    }

    /// The actuator torque to apply now: `sat(τ_NMPC − R⁻ᵀ T̂_d)` (without
    /// the estimate when the feedback is off), clamped to the torque limits.
    pub fn actuation(&self) -> Actuation {
        let mut tau = self.tau_nmpc;
        if self.feedback {
            tau -= generalized_to_actuator(&self.td_hat);
        }
        let mut saturated = false;
        for k in 0..5 {
            let c = tau[k].clamp(self.tau_min[k], self.tau_max[k]);
            if c != tau[k] {
                saturated = true;
            }
            tau[k] = c;
        }
        Actuation { tau, saturated }
    }

    /// The measurement at the end of a sensor period: the observer
    /// integrates (or relabels its state at a leg switch) and its estimate
    /// `T̂_d` is updated.
    ///
    /// # Errors
    /// [`SenseError::BadMeasurement`] for a non-finite angle or rate (the
    /// observer keeps its state and estimate: the torque stays the fallback
    /// `τ_NMPC − R⁻ᵀ T̂_d` of the last good sample); the observer's own
    /// error otherwise.
    pub fn sense(&mut self, meas: &Measurement, event: SensorEvent) -> Result<(), SenseError> {
        if let Some(bad) = first_non_finite(&meas.theta, &meas.thetadot) {
            return Err(SenseError::BadMeasurement(bad));
        }
        let r = match event {
            SensorEvent::LegSwitch => self.observer.on_leg_switch(meas),
            SensorEvent::Integrated { applied, phase, dt } => self
                .observer
                .update(
                    meas,
                    &actuator_to_generalized(&applied),
                    &actuator_to_generalized(&self.tau_nmpc),
                    phase,
                    dt,
                )
                .map(|_| ()),
        };
        self.td_hat = self.observer.estimate();
        r.map_err(SenseError::from)
    }

    /// Restart the observer at `meas` (zero estimate), as at construction.
    ///
    /// # Errors
    /// [`SenseError::BadMeasurement`] for a non-finite angle or rate (the
    /// observer is left as it was).
    pub fn reset_observer(&mut self, meas: &Measurement) -> Result<(), SenseError> {
        if let Some(bad) = first_non_finite(&meas.theta, &meas.thetadot) {
            return Err(SenseError::BadMeasurement(bad));
        }
        self.observer.reset(meas)?;
        self.td_hat = self.observer.estimate();
        Ok(())
    }

    /// The landing foot of `step` touched down at `t` at world x `foot_x`,
    /// `meas` the state right after the leg switch (new labels): the
    /// preparation made for the regular next tick is dropped (the touchdown
    /// triggers a tick of its own, in the new labels) and the reference of
    /// the following steps is re-planned from the measured configuration
    /// (hip and trunk position and velocity), starting now
    /// ([`Reference::rephase_touchdown_from`]). `None` after the last step
    /// (nothing to re-phase).
    ///
    /// # Errors
    /// The re-phasing's (the reference is then unchanged: its schedule is
    /// stale, and a plant should end the run).
    pub fn touchdown(
        &mut self,
        t: f64,
        step: usize,
        foot_x: f64,
        meas: &Measurement,
    ) -> Option<Result<(), GaitError>> {
        self.preparation = None;
        if step + 1 >= self.reference.steps().len() {
            return None;
        }
        let m = self.reference.model();
        let hip = m.points(&meas.theta).hip;
        let hip_vel = m.hip_jacobian(&meas.theta) * meas.thetadot;
        let start = MeasuredStart {
            hip: biped_model::Vec2::new(foot_x + hip[0], hip[1]),
            hip_vel,
            trunk: meas.theta[2],
            trunk_rate: meas.thetadot[2],
        };
        Some(
            self.reference
                .rephase_touchdown_from(step, t, foot_x, &start),
        )
    }

    /// The problem the NMPC solves for `input` without a preparation (the
    /// law is left as it is).
    pub fn ocp_for(&self, input: &TickInput) -> Ocp {
        self.controller
            .ocp_for(input, &ReferenceAdapter(&self.reference))
    }

    /// The NMPC torque `τ_NMPC` of the last tick [N m].
    pub fn tau_nmpc(&self) -> Vec5 {
        self.tau_nmpc
    }

    /// The observer's estimate `T̂_d` (generalized) [N m].
    pub fn estimate(&self) -> Vec5 {
        self.td_hat
    }

    /// Whether the estimate is fed back.
    pub fn observer_feedback(&self) -> bool {
        self.feedback
    }

    /// The NMPC controller.
    pub fn controller(&self) -> &NmpcController {
        &self.controller
    }

    /// The observer.
    pub fn observer(&self) -> &DisturbanceObserver {
        &self.observer
    }

    /// The reference gait (re-phased as the run goes).
    pub fn reference(&self) -> &Reference {
        &self.reference
    }
}
