//! Analytic inverse kinematics of the two legs (spec Section 14) and its
//! rate and acceleration versions through the 2×2 leg Jacobians.

use biped_model::{BipedModel, Vec2, Vec5};
use nalgebra::Matrix2;
use std::fmt;
use thiserror::Error;

/// Knee angles closer than this to 0 (straight) or π (folded) are rejected
/// by the inverse kinematics: the leg Jacobian is singular there (rad).
pub const IK_SINGULAR_KNEE: f64 = 1e-7;

/// One of the two legs of the current labelling.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Leg {
    /// Links 1–2, from the stance foot to the hip.
    Stance,
    /// Links 4–5, from the hip to the swing (or, in DSP, rear) foot.
    Swing,
}

impl fmt::Display for Leg {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Leg::Stance => "stance leg (links 1-2)",
            Leg::Swing => "swing leg (links 4-5)",
        })
    }
}

/// A failure of the inverse kinematics. No NaN is ever returned instead.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
#[non_exhaustive]
pub enum IkError {
    /// An input is NaN or infinite.
    #[error("non-finite input to the inverse kinematics ({what})")]
    NonFinite {
        /// Which input.
        what: &'static str,
    },
    /// The target is outside the annulus the leg can reach: the argument of
    /// the knee's `acos` lies outside `[−1, 1]`.
    #[error(
        "{leg}: target at distance {distance:.4} m is outside the reachable range \
         [{min:.4}, {max:.4}] m (acos argument {cos_arg:.4})"
    )]
    Unreachable {
        /// The leg.
        leg: Leg,
        /// Distance between the leg's ends that was asked for (m).
        distance: f64,
        /// Shortest reachable distance `|l_a − l_b|` (m).
        min: f64,
        /// Longest reachable distance `l_a + l_b` (knee straight) (m).
        max: f64,
        /// The `acos` argument `(d² − l_a² − l_b²) / (2 l_a l_b)`.
        cos_arg: f64,
    },
    /// The knee would be straight (singular leg Jacobian).
    #[error("{leg}: the knee would straighten (knee angle {knee:.3e} rad)")]
    KneeStraight {
        /// The leg.
        leg: Leg,
        /// Knee angle (rad).
        knee: f64,
    },
    /// The knee would be folded completely (singular leg Jacobian).
    #[error("{leg}: the knee would fold completely (knee angle {knee:.6} rad)")]
    KneeFolded {
        /// The leg.
        leg: Leg,
        /// Knee angle (rad).
        knee: f64,
    },
}

/// Task-space state of the gait at one instant, relative to the stance foot:
/// hip and swing-tip positions, velocities and accelerations, trunk angle
/// and its rates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskState {
    /// Hip position relative to the stance foot (m).
    pub hip: Vec2,
    /// Hip velocity (m/s).
    pub hip_vel: Vec2,
    /// Hip acceleration (m/s²).
    pub hip_acc: Vec2,
    /// Tip of legs 4–5 relative to the stance foot (m).
    pub tip: Vec2,
    /// Tip velocity (m/s).
    pub tip_vel: Vec2,
    /// Tip acceleration (m/s²).
    pub tip_acc: Vec2,
    /// Trunk angle θ₃ (rad).
    pub trunk: f64,
    /// θ̇₃ (rad/s).
    pub trunk_rate: f64,
    /// θ̈₃ (rad/s²).
    pub trunk_acc: f64,
}

/// Joint angles with their first and second time derivatives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointState {
    /// θ (rad).
    pub theta: Vec5,
    /// θ̇ (rad/s).
    pub thetadot: Vec5,
    /// θ̈ (rad/s²).
    pub thetaddot: Vec5,
}

fn finite2(v: &Vec2) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn finite5(v: &Vec5) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Two-link planar IK: returns (proximal angle, knee angle) for a target at
/// `dist` in direction `dir` (angle of the target, measured like the links).
fn two_link(leg: Leg, la: f64, lb: f64, dir: f64, dist: f64) -> Result<(f64, f64), IkError> {
    let cos_arg = (dist * dist - la * la - lb * lb) / (2.0 * la * lb);
    if !(-1.0..=1.0).contains(&cos_arg) {
        return Err(IkError::Unreachable {
            leg,
            distance: dist,
            min: (la - lb).abs(),
            max: la + lb,
            cos_arg,
        });
    }
    let q = cos_arg.acos();
    if q < IK_SINGULAR_KNEE {
        return Err(IkError::KneeStraight { leg, knee: q });
    }
    if std::f64::consts::PI - q < IK_SINGULAR_KNEE {
        return Err(IkError::KneeFolded { leg, knee: q });
    }
    let beta = (lb * q.sin()).atan2(la + lb * q.cos());
    Ok((dir + beta, q))
}

/// Analytic inverse kinematics, knees bent forward (spec Section 14).
///
/// `hip_rel` and `tip_rel` are the hip and the tip of legs 4–5 relative to
/// the stance foot; `trunk` is θ₃. With `w = tip − hip`:
///
/// ```text
/// q1 = acos((xh² + yh² − l1² − l2²) / (2 l1 l2))
/// θ1 = atan2(xh, yh) + atan2(l2 sin q1, l1 + l2 cos q1),   θ2 = θ1 − q1
/// q4 = acos((|w|² − l4² − l5²) / (2 l4 l5))
/// θ4 = atan2(w_x, −w_y) + atan2(l5 sin q4, l4 + l5 cos q4), θ5 = θ4 − q4,   θ3 = trunk
/// ```
///
/// # Errors
/// [`IkError::Unreachable`] when an `acos` argument leaves `[−1, 1]`,
/// [`IkError::KneeStraight`] / [`IkError::KneeFolded`] at a singular knee,
/// [`IkError::NonFinite`] for NaN/∞ inputs.
pub fn inverse_kinematics(
    model: &BipedModel,
    hip_rel: Vec2,
    tip_rel: Vec2,
    trunk: f64,
) -> Result<Vec5, IkError> {
    if !finite2(&hip_rel) {
        return Err(IkError::NonFinite { what: "hip" });
    }
    if !finite2(&tip_rel) {
        return Err(IkError::NonFinite { what: "tip" });
    }
    if !trunk.is_finite() {
        return Err(IkError::NonFinite { what: "trunk" });
    }
    let l = &model.l;
    let (th1, q1) = two_link(
        Leg::Stance,
        l[0],
        l[1],
        hip_rel.x.atan2(hip_rel.y),
        hip_rel.norm(),
    )?;
    let w = tip_rel - hip_rel;
    let (th4, q4) = two_link(Leg::Swing, l[3], l[4], w.x.atan2(-w.y), w.norm())?;
    Ok(Vec5::new(th1, th1 - q1, trunk, th4, th4 - q4))
}

/// Jacobian of the hip (relative to the stance foot) with respect to (θ₁, θ₂):
/// `[[l1 c1, l2 c2], [−l1 s1, −l2 s2]]`, determinant `l1 l2 sin q1`.
pub fn stance_leg_jacobian(model: &BipedModel, theta: &Vec5) -> Matrix2<f64> {
    let a = model.unit_d(0, theta) * model.l[0];
    let b = model.unit_d(1, theta) * model.l[1];
    Matrix2::new(a.x, b.x, a.y, b.y)
}

/// Jacobian of `w = tip − hip` with respect to (θ₄, θ₅):
/// `[[l4 c4, l5 c5], [l4 s4, l5 s5]]`, determinant `−l4 l5 sin q4`.
pub fn swing_leg_jacobian(model: &BipedModel, theta: &Vec5) -> Matrix2<f64> {
    let a = model.unit_d(3, theta) * model.l[3];
    let b = model.unit_d(4, theta) * model.l[4];
    Matrix2::new(a.x, b.x, a.y, b.y)
}

/// `J̇ q̇` of a leg pair of links (k, k+1): `Σ l_k ∂²u_k/∂θ_k² θ̇_k²`.
fn leg_bias(model: &BipedModel, theta: &Vec5, thetadot: &Vec5, k: usize) -> Vec2 {
    let mut v = Vec2::zeros();
    for j in [k, k + 1] {
        let (s, c) = theta[j].sin_cos();
        v += Vec2::new(-s, -biped_model::SIGMA[j] * c) * (model.l[j] * thetadot[j] * thetadot[j]);
    }
    v
}

fn solve_leg(leg: Leg, j: Matrix2<f64>, knee: f64, rhs: Vec2) -> Result<Vec2, IkError> {
    let det = j.determinant();
    let scale = j.norm_squared().max(f64::MIN_POSITIVE);
    if det.abs() <= 1e-14 * scale || !det.is_finite() {
        return Err(if knee.cos() > 0.0 {
            IkError::KneeStraight { leg, knee }
        } else {
            IkError::KneeFolded { leg, knee }
        });
    }
    let inv = Matrix2::new(j[(1, 1)], -j[(0, 1)], -j[(1, 0)], j[(0, 0)]) / det;
    Ok(inv * rhs)
}

/// Joint rates from task-space velocities (relative to the stance foot):
/// `(θ̇1, θ̇2) = J_s⁻¹ ḣ`, `(θ̇4, θ̇5) = J_w⁻¹ (ṫip − ḣ)`, `θ̇3 = trunk_rate`.
///
/// # Errors
/// [`IkError::KneeStraight`] / [`IkError::KneeFolded`] at a singular leg,
/// [`IkError::NonFinite`] for NaN/∞ inputs.
pub fn inverse_kinematics_rates(
    model: &BipedModel,
    theta: &Vec5,
    hip_vel: Vec2,
    tip_vel: Vec2,
    trunk_rate: f64,
) -> Result<Vec5, IkError> {
    if !finite5(theta) || !finite2(&hip_vel) || !finite2(&tip_vel) || !trunk_rate.is_finite() {
        return Err(IkError::NonFinite { what: "rates" });
    }
    let s = solve_leg(
        Leg::Stance,
        stance_leg_jacobian(model, theta),
        theta[0] - theta[1],
        hip_vel,
    )?;
    let w = solve_leg(
        Leg::Swing,
        swing_leg_jacobian(model, theta),
        theta[3] - theta[4],
        tip_vel - hip_vel,
    )?;
    Ok(Vec5::new(s.x, s.y, trunk_rate, w.x, w.y))
}

/// Joint accelerations from task-space accelerations:
/// `(θ̈1, θ̈2) = J_s⁻¹ (ḧ − J̇_s q̇_s)`, `(θ̈4, θ̈5) = J_w⁻¹ (ẅ − J̇_w q̇_w)`,
/// `θ̈3 = trunk_acc`, with `J̇ q̇ = Σ l_k ∂²u_k/∂θ_k² θ̇_k²` per leg.
///
/// # Errors
/// As [`inverse_kinematics_rates`].
pub fn inverse_kinematics_accelerations(
    model: &BipedModel,
    theta: &Vec5,
    thetadot: &Vec5,
    hip_acc: Vec2,
    tip_acc: Vec2,
    trunk_acc: f64,
) -> Result<Vec5, IkError> {
    if !finite5(theta)
        || !finite5(thetadot)
        || !finite2(&hip_acc)
        || !finite2(&tip_acc)
        || !trunk_acc.is_finite()
    {
        return Err(IkError::NonFinite {
            what: "accelerations",
        });
    }
    let s = solve_leg(
        Leg::Stance,
        stance_leg_jacobian(model, theta),
        theta[0] - theta[1],
        hip_acc - leg_bias(model, theta, thetadot, 0),
    )?;
    let w = solve_leg(
        Leg::Swing,
        swing_leg_jacobian(model, theta),
        theta[3] - theta[4],
        tip_acc - hip_acc - leg_bias(model, theta, thetadot, 3),
    )?;
    Ok(Vec5::new(s.x, s.y, trunk_acc, w.x, w.y))
}

/// Angles, rates and accelerations from a complete task-space state.
///
/// # Errors
/// The first [`IkError`] of the three stages.
pub fn inverse_kinematics_full(
    model: &BipedModel,
    task: &TaskState,
) -> Result<JointState, IkError> {
    let theta = inverse_kinematics(model, task.hip, task.tip, task.trunk)?;
    let thetadot =
        inverse_kinematics_rates(model, &theta, task.hip_vel, task.tip_vel, task.trunk_rate)?;
    let thetaddot = inverse_kinematics_accelerations(
        model,
        &theta,
        &thetadot,
        task.hip_acc,
        task.tip_acc,
        task.trunk_acc,
    )?;
    Ok(JointState {
        theta,
        thetadot,
        thetaddot,
    })
}

/// Largest distance a leg of links `(la, lb)` reaches with the knee bent by
/// at least `knee_min`: `sqrt(la² + lb² + 2 la lb cos knee_min)`.
pub fn leg_reach(la: f64, lb: f64, knee: f64) -> f64 {
    (la * la + lb * lb + 2.0 * la * lb * knee.cos()).sqrt()
}
