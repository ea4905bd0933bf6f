//! # traj-gen: reference gaits from task-space polynomials and analytic IK
//!
//! The NMPC tracks joint-angle references θ_d(t). They come from a walking
//! pattern designed in task space (seed paper Section II.E, spec Section 14):
//! polynomials in time for the hip (waist) and the swing tip, a trunk angle,
//! then analytic inverse kinematics with the knees bent forward.
//!
//! ## Time structure and frames
//!
//! Step k occupies `[t_k, t_{k+1})`: first a double support (DSP) of
//! `dsp_fraction · step_period`, then a single support (SSP) until the
//! touchdown at `t_{k+1}`, where the impact and the leg switch (spec
//! Section 10) happen and step k + 1 starts with its DSP. Within step k, θ_d
//! is expressed in the labels of step k: legs 1–2 stand on the stance foot
//! (the front foot of that step's DSP), legs 4–5 end at the rear foot in DSP
//! and swing in SSP. World frame: x forward, y up, origin at the initial
//! stance foot, flat ground y = 0. Stance foot of step k + 1 = landing point
//! of step k = stance foot of step k + `step_length` (the first step's rear
//! foot is where the initial state puts it).
//!
//! ## Polynomials
//!
//! With `τ = (t − t0)/h` the normalized time of a segment of duration `h`:
//!
//! * Hip x and y: per step one quintic Hermite segment from the hip state
//!   (position, velocity, acceleration) at the start of the step to the
//!   periodic state at its end, so position, velocity **and acceleration**
//!   are continuous at every phase boundary and from step to step. The
//!   periodic state at the start of a DSP with the front foot at `x_f` is
//!   `x = x_f + hip_offset`, `ẋ = step_length / step_period`, `ẍ = 0`,
//!   `y = hip_height − A`, `ẏ = 0`, `ÿ = 64 A / T²`. The quintic through
//!   these end states is exactly the steady gait: x linear in t, and
//!   `y = hip_height + A (32 τ² (1 − τ)² − 1)` (A = `hip_height_amplitude`).
//! * First step: the initial state is a double-support posture. The
//!   reference enters the periodic double support where the periodic hip x
//!   equals the initial one, i.e. `e = clamp((x_h(0) − hip_offset) / v, 0,
//!   T_dsp)` of it has already elapsed (the seed's initial condition is 0.22 s
//!   into the 0.24 s double support of the paper gait), so the first step
//!   lasts `T − e`. Its hip quintic starts at the initial state (forward
//!   kinematics of θ(0) and of the projected θ̇(0), zero acceleration), the
//!   rear foot is the actual `tip(θ(0))`: the reference equals the initial
//!   state at t = 0 (θ_d(0) = θ(0), θ̇_d(0) = θ̇(0) to 1e-9) and blends into
//!   the periodic gait by the first touchdown. The trunk angle θ₃ is a
//!   quintic from (θ₃(0), θ̇₃(0), 0) to (`trunk_angle`, 0, 0) the same way
//!   (constant afterwards).
//! * Swing tip in SSP (`τ` over the SSP): x is the minimum-jerk quintic from
//!   the rear foot to the landing point (travel `2 · step_length` in steady
//!   state), `x = x_r + (x_n − x_r)(10 τ³ − 15 τ⁴ + 6 τ⁵)`; y is
//!   `clearance · 64 τ³ (1 − τ)³` (plus a minimum-jerk blend from the initial
//!   rear-foot height, within 1 mm, to 0 in the first step). Position,
//!   velocity and acceleration vanish at lift-off and touchdown; the apex
//!   `clearance` is at mid-swing and the tip is above the ground in between.
//!   In DSP the tip is fixed at the rear foot.
//!
//! The whole reference is therefore C² in task space; in joint space θ_d,
//! θ̇_d, θ̈_d are continuous within a step and, at a touchdown, satisfy
//! `θ_d⁺ = T_switch θ_d⁻` (rates and accelerations likewise): the tip lands
//! with zero velocity, so the impact map of the reference is the identity.
//!
//! Late touchdown ([`Reference::sample_step`] past the scheduled
//! touchdown): the tip continues downwards, `y = −½ a (t − t_td)²`,
//! `a =` [`LATE_TOUCHDOWN_ACCEL`] = 1 m/s², x held; hip and trunk continue
//! with the constant-acceleration extension of their quintics (C² at t_td
//! for the hip, C¹ for the tip). [`Reference::rephase_touchdown`] restarts
//! the following steps from the actual touchdown.
//!
//! ## Inverse kinematics (spec Section 14)
//!
//! Hip `(x_h, y_h)` relative to the stance foot, `w = tip − hip`:
//!
//! ```text
//! q1 = acos((x_h² + y_h² − l1² − l2²) / (2 l1 l2))
//! θ1 = atan2(x_h, y_h) + atan2(l2 sin q1, l1 + l2 cos q1),      θ2 = θ1 − q1
//! q4 = acos((|w|² − l4² − l5²) / (2 l4 l5))
//! θ4 = atan2(w_x, −w_y) + atan2(l5 sin q4, l4 + l5 cos q4),     θ5 = θ4 − q4
//! θ3 = trunk angle
//! ```
//!
//! An `acos` argument outside `[−1, 1]` is an error naming the leg (and, in
//! a reference, the time), never a NaN.
//!
//! ## Rates and accelerations (analytic, through the leg Jacobians)
//!
//! ```text
//! hip = l1 u1 + l2 u2:   J_s = [[l1 c1, l2 c2], [−l1 s1, −l2 s2]],   det = l1 l2 sin q1
//! w   = l4 u4 + l5 u5:   J_w = [[l4 c4, l5 c5], [ l4 s4,  l5 s5]],   det = −l4 l5 sin q4
//! (θ̇1, θ̇2) = J_s⁻¹ ḣ,                 (θ̇4, θ̇5) = J_w⁻¹ (ṫip − ḣ)
//! (θ̈1, θ̈2) = J_s⁻¹ (ḧ − J̇_s q̇_s),     (θ̈4, θ̈5) = J_w⁻¹ (ẗip − ḧ − J̇_w q̇_w)
//! J̇_s q̇_s = −(l1 s1 θ̇1² + l2 s2 θ̇2²,  l1 c1 θ̇1² + l2 c2 θ̇2²)
//! J̇_w q̇_w = (−l4 s4 θ̇4² − l5 s5 θ̇5²,  l4 c4 θ̇4² + l5 c5 θ̇5²)
//! ```
//!
//! with ḣ, ḧ, ṫip, ẗip the analytic derivatives of the polynomials (no
//! finite differences).
//!
//! ## Validation
//!
//! [`GaitParams::validate`] checks the ranges of the fields, the reach of
//! the legs at the start of double support and at lift-off (naming
//! `step_length`, `hip_height`, `hip_offset`, `dsp_fraction`, ...), then
//! samples one periodic step densely ([`VALIDATION_DT`]) and checks that both
//! knees stay in `[KNEE_MIN, KNEE_MAX]` = [0.05, 2.0] rad (spec Section 16).
//! [`Reference::new`] repeats the dense check on the whole reference from
//! the initial state, reporting the first time, step and joint that fails.
//!
//! Architecture: this crate reads no files; the `cargo xtask reference`
//! command samples a scenario's reference to CSV.

mod gait;
mod ik;
mod plan;
mod poly;
mod reference;

pub use gait::{
    project_dsp_velocity, Context, GaitError, GaitParams, InitialState, INITIAL_FOOT_TOLERANCE,
    KNEE_MAX, KNEE_MIN, VALIDATION_DT,
};
pub use ik::{
    inverse_kinematics, inverse_kinematics_accelerations, inverse_kinematics_full,
    inverse_kinematics_rates, leg_reach, stance_leg_jacobian, swing_leg_jacobian, IkError,
    JointState, Leg, TaskState, IK_SINGULAR_KNEE,
};
pub use reference::{MeasuredStart, RefSample, Reference, StepSchedule, LATE_TOUCHDOWN_ACCEL};
