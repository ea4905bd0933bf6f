//! # biped-model: rigid-body model of a planar five-link biped
//!
//! Links (spec Section 1, "convention B"): 1 stance shank, 2 stance thigh,
//! 3 trunk, 4 swing thigh, 5 swing shank. Angles θ₁..θ₃ are measured from the
//! upward vertical, θ₄, θ₅ from the downward vertical, each positive when the
//! distal end is ahead. Unit vectors along the chain, away from the stance foot:
//!
//! ```text
//! u_k = (sin θ_k, σ_k cos θ_k),   σ = (1, 1, 1, −1, −1)
//! hip = l1 u1 + l2 u2,   tip = hip + l4 u4 + l5 u5
//! ```
//!
//! ## Dynamics (seed eq. 1, spec Section 4)
//!
//! With the constant coefficients `a_kk = I_k + m_k r_k² + M̂_k l_k²`,
//! `a_ij = l_i (m_j r_j + M̂_j l_j)` (i an ancestor of j in the tree
//! 1 → 2 → {3, 4 → 5}) and `b_k = m_k r_k + M̂_k l_k`:
//!
//! ```text
//! D_ij = a_ij cos(θ_i + ε_ij θ_j)     ε_ij = −1 same group ({1,2,3} or {4,5}), +1 otherwise
//! H_i  = Σ_j a_ij s_ij θ̇_j²          s_ij = sin(θ_i − θ_j) same group, −sin(θ_i + θ_j) otherwise
//! G    = g (−b1 s1, −b2 s2, −b3 s3, b4 s4, b5 s5) = ∂V/∂θ,   V = g Σ σ_k b_k cos θ_k
//! D(θ) θ̈ + H(θ, θ̇) + G(θ) = T,      T = Rᵀ τ
//! ```
//!
//! ## Contact phases
//!
//! * SSP: stance foot pinned, `θ̈ = D⁻¹ (T − H − G)`.
//! * DSP (seed eq. 2): the swing tip is also held, `J θ̈ + J̇θ̇ = 0`, solved as
//!   the KKT system `[D −Jᵀ; J 0] [θ̈; λ] = [T − H − G; −J̇θ̇]`, equal to the
//!   closed form `λ = −(J D⁻¹ Jᵀ)⁻¹ [J̇θ̇ + J D⁻¹ (T − N)]`.
//! * Impact (seed eq. 3): `[D −Jᵀ; J 0] [θ̇⁺; Λ] = [D θ̇⁻; 0]`.
//! * Leg switch (seed eq. 4): `θ_new = T_switch θ⁻`, `θ̇_new = T_switch θ̇⁺`.
//!
//! Analytic partial derivatives of θ̈ (and λ) with respect to θ, θ̇ and T come
//! from implicit differentiation of the same linear systems, so one
//! factorization serves the value and all 15 directional derivatives.
//!
//! ## Model / data
//!
//! [`BipedModel`] is immutable (parameters and constants); [`BipedData`] is the
//! caller-owned workspace that every evaluation fills. All types are
//! fixed-size; nothing allocates.
//!
//! Architecture invariant: this crate knows nothing of optimization, files or
//! time integration.

mod data;
mod dynamics;
mod model;
mod params;

pub use data::{vec5, BipedData, Trig};
pub use model::{BipedModel, DynamicsError, ImpactResult, JointPoints, PARENT, SIGMA};
pub use params::{LinkParams, ModelParams, ParamError};

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// 5-vector (angles, rates, torques).
pub type Vec5 = SVector<f64, 5>;
/// 2-vector (planar points, forces).
pub type Vec2 = SVector<f64, 2>;
/// 5×5 matrix.
pub type Mat5 = SMatrix<f64, 5, 5>;
/// 2×5 matrix (point Jacobians).
pub type Mat25 = SMatrix<f64, 2, 5>;

/// Contact phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Phase {
    /// Single support: only the stance foot (base of link 1) is on the ground.
    Ssp,
    /// Double support: the tip of links 4–5 is also held on the ground.
    Dsp,
}

impl Phase {
    /// Lower-case name (`"ssp"`, `"dsp"`).
    pub fn as_str(self) -> &'static str {
        match self {
            Phase::Ssp => "ssp",
            Phase::Dsp => "dsp",
        }
    }
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The relative-angle map `q = R θ` (spec Section 6).
pub fn r_matrix() -> Mat5 {
    Mat5::from_row_slice(&[
        1.0, 0.0, 0.0, 0.0, 0.0, //
        1.0, -1.0, 0.0, 0.0, 0.0, //
        0.0, 1.0, -1.0, 0.0, 0.0, //
        0.0, 0.0, 1.0, 1.0, 0.0, //
        0.0, 0.0, 0.0, 1.0, -1.0,
    ])
}

/// `R⁻¹`, so that `θ = R⁻¹ q`.
pub fn r_inverse() -> Mat5 {
    Mat5::from_row_slice(&[
        1.0, 0.0, 0.0, 0.0, 0.0, //
        1.0, -1.0, 0.0, 0.0, 0.0, //
        1.0, -1.0, -1.0, 0.0, 0.0, //
        -1.0, 1.0, 1.0, 1.0, 0.0, //
        -1.0, 1.0, 1.0, 1.0, -1.0,
    ])
}

/// Relative (actuator) angles `q = R θ`: ankle, stance knee, stance hip, swing hip, swing knee.
pub fn relative_angles(theta: &Vec5) -> Vec5 {
    Vec5::new(
        theta[0],
        theta[0] - theta[1],
        theta[1] - theta[2],
        theta[2] + theta[3],
        theta[3] - theta[4],
    )
}

/// Generalized torque from actuator torques, `T = Rᵀ τ` (virtual work).
pub fn actuator_to_generalized(tau: &Vec5) -> Vec5 {
    Vec5::new(
        tau[0] + tau[1],
        -tau[1] + tau[2],
        -tau[2] + tau[3],
        tau[3] + tau[4],
        -tau[4],
    )
}

/// Actuator torques from a generalized torque, `τ = R⁻ᵀ T`.
pub fn generalized_to_actuator(t: &Vec5) -> Vec5 {
    r_inverse().transpose() * t
}

/// The leg-switch relabelling `T_switch` (spec Section 10; symmetric, `T_switch² = I`).
pub fn t_switch() -> Mat5 {
    Mat5::from_row_slice(&[
        0.0, 0.0, 0.0, 0.0, -1.0, //
        0.0, 0.0, 0.0, -1.0, 0.0, //
        0.0, 0.0, 1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0, 0.0, 0.0, //
        -1.0, 0.0, 0.0, 0.0, 0.0,
    ])
}

/// Apply `T_switch` to a vector without a matrix product.
#[inline]
pub fn switch_vector(v: &Vec5) -> Vec5 {
    Vec5::new(-v[4], -v[3], v[2], -v[1], -v[0])
}

/// State after the leg switch, with the world position of the new stance foot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwitchedState {
    /// `θ_new = T_switch θ⁻`.
    pub theta: Vec5,
    /// `θ̇_new = T_switch θ̇⁺`.
    pub thetadot: Vec5,
    /// World position of the new stance foot: old stance foot + `tip(θ⁻)`.
    pub stance_foot_world: Vec2,
}

/// Leg switch with world bookkeeping (spec Section 10).
pub fn switch_legs(
    model: &BipedModel,
    theta_minus: &Vec5,
    thetadot_plus: &Vec5,
    stance_foot_world: &Vec2,
) -> SwitchedState {
    let tip = model.points(theta_minus).tip;
    SwitchedState {
        theta: switch_vector(theta_minus),
        thetadot: switch_vector(thetadot_plus),
        stance_foot_world: stance_foot_world + tip,
    }
}

/// The seed's initial condition (spec Section 14), in radians and rad/s.
pub fn seed_initial_state() -> (Vec5, Vec5) {
    let d = std::f64::consts::PI / 180.0;
    (
        Vec5::new(1.18 * d, -31.29 * d, 0.0, -10.19 * d, -28.14 * d),
        Vec5::new(1.03, -0.16, 0.0, -1.09, 0.1),
    )
}
