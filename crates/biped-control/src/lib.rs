//! # biped-control: the whole controller of one control tick
//!
//! "Measured state and contact in, actuator torque and diagnostics out":
//! everything the walking controller of the seed paper does between the
//! sensors and the motors, so that any plant — this workspace's
//! `walker-sim`, another simulator, a robot — runs the same law.
//!
//! ## The law
//!
//! With the state `x = (θ, θ̇)` in the labels of the current step (spec
//! Section 1: stance leg first), two rates:
//!
//! ```text
//! control tick  k (period T_c, or at once after a touchdown):
//!     τ_NMPC,k = first input of  min_u  Σ ‖θ_j − θ_d,j‖²_W1 + ‖τ_j − τ_ref,j‖²_W2
//!                                s.t. x_{j+1} = F_j(x_j, τ_j), limits       (spec Section 11)
//!     then prepare tick k+1 at t + T_c from the plan's predicted state
//!     (real-time iteration: linearize/factor before the measurement)
//!
//! sensor period (dt, inside the control period; τ_NMPC held):
//!     τ      = sat(τ_NMPC − R⁻ᵀ T̂_d)                                   (seed eq. 19)
//!     T̂_d    ← observer(θ, θ̇, Rᵀτ, Rᵀτ_NMPC, phase)                     (spec Section 12)
//!
//! touchdown of the swing foot at t_td, landing at x_td:
//!     reference of the next step re-phased to start at t_td (traj-gen)
//!     observer state relabelled by T_switch; NMPC iterate relabelled node by node
//! ```
//!
//! `R` maps absolute to relative angles (`q = Rθ`); `τ` is the actuator
//! torque conjugate to `q`, `T = Rᵀτ` the generalized one. `sat` clamps
//! each actuator to the torque limits of the NMPC settings. Without
//! observer feedback the observer still runs (and is logged) but
//! `τ = sat(τ_NMPC)`.
//!
//! ## The call sequence a plant follows
//!
//! ```text
//! law = ControlLaw::new(model, &settings, reference, &first_measurement)
//! loop every control period:
//!     law.tick(&TickInput { t, step, phase, x0 })          // solve (+ prepare next)
//!     for each sensor period of the control period:
//!         a = law.actuation()                              // τ to apply
//!         plant integrates dt with a.tau
//!         on touchdown:  law.touchdown(t, step, foot_x, &meas) // re-phase from the measured state
//!                        law.sense(&meas, SensorEvent::LegSwitch)
//!                        break (a new tick at once, in the new labels)
//!         else:          law.sense(&meas, SensorEvent::Integrated { applied: a.tau, phase, dt })
//! ```
//!
//! The law holds the real-time-iteration [`nmpc_core::Preparation`] between
//! ticks: the tick after a full control period uses it; a touchdown drops
//! it (its tick comes early, in the next step's labels), and a lift-off
//! inside the period makes the controller undo it (the phase differs).
//!
//! ## The robot's interface: [`BipedController`]
//!
//! A robot has a left and a right leg; the law speaks of a stance and a
//! swing leg. [`BipedController`] owns the [`ControlLaw`] and the phase
//! machine between the two (touchdown from the contact flags, lift-off,
//! the leg switch of the observer and the NMPC iterate, re-phasing), and
//! speaks the fixed frame ([`frames`]): every link angle a pitch about the
//! robot's left-pointing axis, positive when a link's upper end is ahead;
//! joint angles `hip = a_trunk − a_thigh`, `knee = a_shank − a_thigh`,
//! `ankle = a_shank − a_foot`, positive in flexion. The native input is the
//! link pitches `a` and their rates ([`JointState`]; [`JointAngles`]
//! converts from trunk pitch + hip and knee angles); with the stance leg
//! `S` and the other leg `W`,
//!
//! ```text
//! θ = ( a_shank,S, a_thigh,S, a_trunk, −a_thigh,W, −a_shank,W )        (spec Section 1)
//! τ = ( τ_ankle,S, τ_knee,S, −τ_hip,S, τ_hip,W, τ_knee,W ),  τ_ankle,W = 0   (Section 6)
//! ```
//!
//! The call per sensor sample is `sense → tick (when due) → command`
//! ([`BipedController::step`] does all three); docs/controller.md shows how
//! another simulator connects.

mod biped;
pub mod frames;
mod law;
mod reference;

pub use biped::{
    BipedController, BuildError, ControllerEvent, ControllerSettings, Diagnostics, ExactTouchdown,
    LiftoffRule, Output, PlantFacts, Sample, Sensed,
};
pub use frames::{Contact, JointAngles, JointState, JointTorques, Leg, LegTorques, LinkAngles};

pub use law::{Actuation, ControlLaw, LawError, LawSettings, SenseError, SensorEvent, TickOutcome};
pub use reference::{sample_labels, ReferenceAdapter};

pub use ndo::Measurement;
pub use nmpc_core::TickInput;
