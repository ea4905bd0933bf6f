//! The values that cross the [`super::BipedController`] interface: its
//! settings, a sensor sample with the optional exact facts of a simulator,
//! the events, and the command with its diagnostics.

use crate::frames::{Contact, JointState, JointTorques, Leg};
use crate::law::{LawError, LawSettings, TickOutcome};
use biped_model::{Phase, Vec5};
use nmpc_core::SolveStatus;
use thiserror::Error;

/// Settings of a [`super::BipedController`].
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerSettings {
    /// The control law (NMPC, observer, feedback on/off, control period `T_c`).
    pub law: LawSettings,
    /// Sensor sample period `T_s` [s]: one [`super::BipedController::sense`] per
    /// sample; the observer integrates over `T_s`; `T_c / T_s` must be a
    /// whole number.
    pub sample_period: f64,
    /// The stance leg of step 0 (legs 1–2 of the reference's first step).
    pub initial_stance: Leg,
    /// What ends the double support (see [`LiftoffRule`]).
    pub liftoff: LiftoffRule,
}

/// What ends a double support.
///
/// The reference schedules the lift-off of the rear foot at the end of its
/// double support `T_dsp`. A rigid foot (walker-sim's plant, the seed's
/// model) leaves the ground exactly when the controller stops holding it,
/// so the schedule is the event. A compliant or flat foot in another
/// simulator (MuJoCo's soft contacts) can still carry load at that time:
/// switching the NMPC's model to single support then predicts a free swing
/// foot that is in fact on the ground.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LiftoffRule {
    /// The first of: the rear flag clears (`early`), or the sample after the
    /// first sample at or past the scheduled end. The default; walker-sim's.
    #[default]
    Scheduled,
    /// Only the rear flag clearing ends it; past the scheduled end the
    /// controller stays in double support (holding the rear foot) until the
    /// foot is seen off the ground.
    RearFlag,
}

/// A controller that cannot be built.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum BuildError {
    /// The law (its settings or backend).
    #[error(transparent)]
    Law(#[from] LawError),
    /// The sample period.
    #[error("sample_period: must be finite, > 0 s and divide control_period ({control_period} s), got {sample_period}")]
    SamplePeriod {
        /// The sample period given [s].
        sample_period: f64,
        /// The law's control period [s].
        control_period: f64,
    },
}

/// The exact touchdown, as an event-locating simulator knows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExactTouchdown {
    /// Impact time [s].
    pub t: f64,
    /// World x of the landing foot [m].
    pub foot_x: f64,
    /// The state just after the impact (fixed frame).
    pub joints: JointState,
}

/// What a simulator knows beyond its sensors (every field optional; see the
/// module documentation). `PlantFacts::default()` is "sensors only".
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantFacts {
    /// The torque delivered over the sample period that ends now.
    pub applied: Option<JointTorques>,
    /// The contact phase the end of that period was integrated in.
    pub integrated_phase: Option<Phase>,
    /// The touchdown located inside that period.
    pub touchdown: Option<ExactTouchdown>,
}

/// One sensor sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time [s].
    pub t: f64,
    /// Measured joint state (fixed frame).
    pub joints: JointState,
    /// Which feet touch the ground.
    pub contact: Contact,
    /// What an exact simulator adds.
    pub facts: PlantFacts,
}

impl Sample {
    /// A sample with sensors only.
    pub fn new(t: f64, joints: JointState, contact: Contact) -> Self {
        Self {
            t,
            joints,
            contact,
            facts: PlantFacts::default(),
        }
    }
}

/// Something the controller noticed or did.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum ControllerEvent {
    /// The swing foot of `leg` landed and became the stance leg; `step` is
    /// the step that ended.
    Touchdown {
        /// Time (exact when the simulator gave it, else the sample's) [s].
        t: f64,
        /// The landing leg.
        leg: Leg,
        /// The step that ended.
        step: usize,
    },
    /// The rear foot of `leg` left the ground.
    Liftoff {
        /// Sample time [s].
        t: f64,
        /// The leg that lifted.
        leg: Leg,
        /// Before the scheduled end of the double support.
        early: bool,
    },
    /// The reference of `step` was re-planned to start at `t`.
    Rephase {
        /// Touchdown time [s].
        t: f64,
        /// The step that starts.
        step: usize,
    },
    /// The re-planning failed: the reference's schedule is stale from here
    /// on (a plant should end the run).
    RephaseFailed {
        /// Touchdown time [s].
        t: f64,
        /// The step that starts.
        step: usize,
        /// Why.
        error: String,
    },
    /// A non-finite measured value: the observer kept its state (and, at a
    /// tick, the last NMPC torque is held).
    BadMeasurement {
        /// Sample time [s].
        t: f64,
        /// The first bad value, named (`angles.left_thigh = NaN`).
        detail: String,
    },
    /// The observer failed (its own error); its estimate is held.
    ObserverFailed {
        /// Sample time [s].
        t: f64,
        /// Why.
        error: String,
    },
    /// Contact flags that contradict the phase machine, ignored.
    ContactIgnored {
        /// Sample time [s].
        t: f64,
        /// The foot.
        leg: Leg,
        /// What was seen.
        reason: &'static str,
    },
}

impl ControllerEvent {
    /// Lower-case name of the kind (`"touchdown"`, `"rephase_failed"`, …).
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Touchdown { .. } => "touchdown",
            Self::Liftoff { .. } => "liftoff",
            Self::Rephase { .. } => "rephase",
            Self::RephaseFailed { .. } => "rephase_failed",
            Self::BadMeasurement { .. } => "bad_measurement",
            Self::ObserverFailed { .. } => "observer_failed",
            Self::ContactIgnored { .. } => "contact_ignored",
        }
    }
}

impl std::fmt::Display for ControllerEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Touchdown { t, leg, step } => {
                write!(
                    f,
                    "t = {t:.6} s: {leg} foot touched down, step {step} ended"
                )
            }
            Self::Liftoff { t, leg, early } => {
                let how = if *early { "early" } else { "scheduled" };
                write!(f, "t = {t:.6} s: {leg} foot lifted off ({how})")
            }
            Self::Rephase { t, step } => write!(f, "t = {t:.6} s: step {step} re-phased"),
            Self::RephaseFailed { t, step, error } => {
                write!(f, "t = {t:.6} s: re-phasing step {step} failed: {error}")
            }
            Self::BadMeasurement { t, detail } => {
                write!(f, "t = {t:.6} s: bad measurement {detail}")
            }
            Self::ObserverFailed { t, error } => write!(f, "t = {t:.6} s: observer: {error}"),
            Self::ContactIgnored { t, leg, reason } => {
                write!(f, "t = {t:.6} s: {leg} contact flag ignored: {reason}")
            }
        }
    }
}

/// What [`super::BipedController::sense`] did with a sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensed {
    /// Events, in order.
    pub events: Vec<ControllerEvent>,
    /// A control tick is due now (the first sample, `n` samples after the
    /// last tick, or a touchdown).
    pub tick_due: bool,
    /// The legs switched at this sample.
    pub touchdown: bool,
    /// Wall time of the observer's work [s].
    pub observer_time_s: f64,
}

/// The controller's state and last solve, as reported with every command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diagnostics {
    /// Time of the last sample [s].
    pub t: f64,
    /// Step index (touchdowns so far).
    pub step: usize,
    /// The stance leg.
    pub stance: Leg,
    /// The contact phase at the last sample.
    pub phase: Phase,
    /// Scheduled end of the double support of this step [s] (+∞ after the
    /// last step); a plant that lifts the rear foot on command uses it.
    pub liftoff_at: f64,
    /// Status of the last tick's solve.
    pub status: SolveStatus,
    /// The last tick applied a fallback torque.
    pub fallback: bool,
    /// Solve time of the last tick [s] (the solver's report; 0 without one).
    pub solve_time_s: f64,
    /// Wall time of the preparation made at the last tick for the next [s].
    pub preparation_time_s: f64,
    /// Wall time of the last [`super::BipedController::tick`] call [s].
    pub tick_time_s: f64,
    /// `τ_NMPC` of the last tick, spec labels [N m].
    pub tau_nmpc: Vec5,
    /// Observer estimate `T̂_d`, generalized, spec labels [N m].
    pub td_hat: Vec5,
    /// The compensation `R⁻ᵀ T̂_d` in the fixed frame (subtracted from
    /// `τ_NMPC` when the feedback is on) [N m].
    pub compensation: JointTorques,
}

/// The torque to apply, with the diagnostics.
#[derive(Debug, Clone, PartialEq)]
pub struct Output {
    /// Actuator torques, fixed frame [N m].
    pub torques: JointTorques,
    /// The same torques as the spec's actuator vector `τ` (labels) [N m].
    pub tau: Vec5,
    /// At least one actuator is saturated.
    pub saturated: bool,
    /// State and last solve.
    pub diagnostics: Diagnostics,
    /// Events of this call ([`super::BipedController::step`]; empty from
    /// [`super::BipedController::command`]).
    pub events: Vec<ControllerEvent>,
    /// The tick this call ran ([`super::BipedController::step`] only).
    pub tick: Option<TickOutcome>,
}
