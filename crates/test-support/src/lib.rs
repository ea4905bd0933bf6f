//! Shared proptest strategies for the biped-nmpc workspace.
//!
//! Valid states are generated in relative-angle space within the default joint
//! limits of spec Section 16 (knees 0.05..2.0 rad, hips |q| ≤ 1.2, ankle
//! |θ₁| ≤ 0.8, trunk |θ₃| ≤ 0.3) and mapped to absolute angles by `θ = R⁻¹ q`,
//! with bounded rates.

use biped_model::{r_inverse, LinkParams, ModelParams, Vec5};
use proptest::prelude::*;

/// Relative angles `q` within the default joint limits, with the trunk angle
/// θ₃ also within its limit.
pub fn relative_angles() -> impl Strategy<Value = Vec5> {
    (
        -0.8..0.8f64,
        0.05..2.0f64,
        -1.2..1.2f64,
        -1.2..1.2f64,
        0.05..2.0f64,
        -0.3..0.3f64,
    )
        .prop_map(|(q0, q1, _q2, q3, q4, th3)| {
            // choose q2 so that θ3 = q0 − q1 − q2 = th3, then clamp the hip
            let q2 = (q0 - q1 - th3).clamp(-1.2, 1.2);
            Vec5::new(q0, q1, q2, q3, q4)
        })
}

/// Absolute angles `θ` of a valid posture.
pub fn angles() -> impl Strategy<Value = Vec5> {
    relative_angles().prop_map(|q| r_inverse() * q)
}

/// Absolute rates with |θ̇_k| ≤ `bound` rad/s.
pub fn rates(bound: f64) -> impl Strategy<Value = Vec5> {
    prop::array::uniform5(-bound..bound).prop_map(Vec5::from)
}

/// A valid state `(θ, θ̇)` with rates bounded by 3 rad/s.
pub fn state() -> impl Strategy<Value = (Vec5, Vec5)> {
    (angles(), rates(3.0))
}

/// Generalized torques with |T_k| ≤ `bound` N m.
pub fn torques(bound: f64) -> impl Strategy<Value = Vec5> {
    prop::array::uniform5(-bound..bound).prop_map(Vec5::from)
}

/// Model parameters perturbed around the default by up to ±40 % per field,
/// keeping every CoM inside its link.
pub fn model_params() -> impl Strategy<Value = ModelParams> {
    let link = |p: LinkParams| {
        (0.6..1.4f64, 0.8..1.2f64, 0.05..0.95f64, 0.6..1.4f64).prop_map(move |(fm, fl, fc, fi)| {
            let length = p.length * fl;
            LinkParams {
                mass: p.mass * fm,
                length,
                com: length * fc,
                inertia: p.inertia * fi,
            }
        })
    };
    let d = ModelParams::default();
    (link(d.shank), link(d.thigh), link(d.trunk)).prop_map(|(shank, thigh, trunk)| ModelParams {
        shank,
        thigh,
        trunk,
        gravity: 9.81,
    })
}

/// Gait parameters as plain numbers, field for field like
/// `traj_gen::GaitParams` (this crate does not depend on traj-gen).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitNumbers {
    /// Foot separation at double support [m].
    pub step_length: f64,
    /// Step period [s].
    pub step_period: f64,
    /// Double-support fraction of the step.
    pub dsp_fraction: f64,
    /// Hip height [m].
    pub hip_height: f64,
    /// Hip-height oscillation amplitude [m].
    pub hip_height_amplitude: f64,
    /// Hip x relative to the front foot at the start of double support [m].
    pub hip_offset: f64,
    /// Swing-foot apex height [m].
    pub clearance: f64,
    /// Trunk angle [rad].
    pub trunk_angle: f64,
    /// Number of steps.
    pub steps: usize,
}

/// Walking gaits around the feasible region of the default model: speeds
/// from about 0.2 to 0.9 m/s, the hip offset near the value that centres the
/// double support between the feet, `−(1 + dsp_fraction) step_length / 2`.
/// Most, not all, pass `GaitParams::validate`; filter with it.
pub fn gait_numbers() -> impl Strategy<Value = GaitNumbers> {
    (
        (0.25..0.42f64, 0.5..1.3f64, 0.1..0.3f64, 0.53..0.57f64),
        (
            0.0..0.008f64,
            -0.015..0.015f64,
            0.02..0.05f64,
            -0.1..0.1f64,
            1usize..4,
        ),
    )
        .prop_map(
            |(
                (step_length, step_period, dsp_fraction, hip_height),
                (amp, doff, clearance, trunk_angle, steps),
            )| {
                GaitNumbers {
                    step_length,
                    step_period,
                    dsp_fraction,
                    hip_height,
                    hip_height_amplitude: amp,
                    hip_offset: -(1.0 + dsp_fraction) * step_length / 2.0 + doff,
                    clearance,
                    trunk_angle,
                    steps,
                }
            },
        )
}
