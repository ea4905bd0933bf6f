//! # walker-sim: the closed-loop walking simulation
//!
//! The plant is the hybrid model of spec Sections 7–10 with its own ("true")
//! parameters, joint friction (seed eq. 21, `T_f = 5 sgn(θ̇) + 0.6 θ̇` with the
//! sign smoothed as `tanh(θ̇/ε)` inside the integrator) and pushes. Each
//! plant step (`simulation.dt`; one step of the IMEX Runge–Kutta scheme
//! ARS(4,4,3), the friction implicit: `plant` module, docs/plant.md):
//!
//! ```text
//! τ = sat(τ_NMPC − R⁻ᵀ T̂_d)                       (seed eq. 19; τ_NMPC held over the control period)
//! SSP: D θ̈ + H + G = Rᵀτ + T_ext                  touchdown located by bisection when tip_y crosses 0 downward
//! impact:  θ̇⁺ = θ̇⁻ + D⁻¹JᵀΛ,  switch θ ← T_sw θ, θ̇ ← T_sw θ̇⁺
//! DSP: [D −Jᵀ; J 0][θ̈; λ] = [Rᵀτ + T_ext − H − G; −J̇θ̇ − 2αJθ̇ − β²(tip − foot)]   (Baumgarte)
//! lift-off at the scheduled time, or early when λ_y ≤ 0
//! ```
//!
//! The controller is `biped-control`'s [`biped_control::BipedController`]
//! (NMPC, observer compensation, saturation, phase machine, re-phasing, leg
//! switch): this crate only simulates the plant and drives it through that
//! interface — the joint state of the left and right legs, contact flags
//! from the plant's phase and the plant's exact facts in, joint torques out
//! ([`controller_for`] builds the same controller for another simulator). The observer runs at the sensor
//! rate; the NMPC at the control rate. The
//! true lumped disturbance logged as `td_true` is what the nominal model does
//! not explain: `D̄θ̈ + H̄ + Ḡ − Rᵀτ − Jᵀλ` (friction, pushes and parameter
//! mismatch together). Every supporting foot is a unilateral frictional
//! contact (`plant.foot`: `Point` or `Flat(heel, toe)`): a normal force
//! ≤ 0, a force outside the friction cone or (flat foot) a centre of
//! pressure off the foot that lasts longer than `plant.contact.tolerance`,
//! or a landing impulse that pulls or slides, ends the run as `fell` with
//! the cause named (the plant does not change mode: docs/plant.md).
//!
//! Sensors and timing (`sensors` section, [`sensors`]): encoder
//! quantization, white noise, rates by filtered finite differences and a
//! computation delay, seeded by the scenario's `seed`; absent, the law sees
//! the exact state at once.
//!
//! The same scenario gives the same result bit for bit: the only randomness
//! is the sensor noise, drawn from a generator seeded by the scenario; no
//! threads, fixed-order arithmetic. This crate reads no files: scenarios are
//! parsed from text ([`Scenario::from_ron`]) and results are returned in memory.

mod checks;
mod log;
mod plant;
mod scenario;
pub mod sensors;
mod sim;
mod stats;

pub use biped_control::{sample_labels, ReferenceAdapter};
pub use checks::{centre_of_pressure, stance_centre_of_pressure};
pub use log::{Event, EventKind, LogRow};
pub use plant::{Plant, PlantError, PlantEvent, PlantOutputs, PlantState};
pub use scenario::{
    ContactSettings, FallSettings, FootModel, FrictionKind, FrictionSettings, InitialStateSpec,
    Mismatch, ObserverConfig, PlantSettings, Push, PushPoint, Scenario, ScenarioError, SimSettings,
};
pub use sensors::{RateSensing, SensingSummary, SensorSettings};
pub use sim::{
    controller_for, controller_settings, FailedTick, RunOptions, RunResult, SimError, Simulation,
    FIRST_STANCE, SLACK_EVENT_THRESHOLD,
};
pub use stats::{AbsError, Distribution, PhaseTiming, RunStatus, Summary};
