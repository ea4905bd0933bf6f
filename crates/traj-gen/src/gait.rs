//! Gait parameters, the initial state and their validation.

use crate::ik::{inverse_kinematics, inverse_kinematics_rates, leg_reach, IkError};
use crate::plan::{check_plan, plan_steps, Start};
use crate::poly::Kin1;
use biped_model::{BipedModel, Phase, Vec2, Vec5};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Lower knee limit (spec Section 16): a knee must stay bent by at least this (rad).
pub const KNEE_MIN: f64 = 0.05;
/// Upper knee limit (spec Section 16) (rad).
pub const KNEE_MAX: f64 = 2.0;
/// Largest sampling interval of the dense validation of a reference (s).
pub const VALIDATION_DT: f64 = 1e-3;
/// Largest height of the initial rear foot above or below the ground for a
/// double-support start (m).
pub const INITIAL_FOOT_TOLERANCE: f64 = 1e-3;

/// A walking pattern in the terms a user thinks in (spec Section 14).
///
/// Every field is required (no defaults). The paper scenario is
/// [`GaitParams::paper`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaitParams {
    /// Foot separation at double support, also the advance of the feet per
    /// step (m) (paper 0.36). The swing foot travels `2 · step_length`.
    pub step_length: f64,
    /// Duration of one step, double support plus single support (s) (paper 1.2).
    pub step_period: f64,
    /// Fraction of the step spent in double support, in (0, 1) (paper 0.2).
    pub dsp_fraction: f64,
    /// Centre of the hip-height oscillation (m) (paper scenario 0.58; the
    /// seed's initial condition has 0.59, see [`GaitParams::paper`]).
    pub hip_height: f64,
    /// Amplitude of the per-step hip-height oscillation (m) (may be 0): the
    /// hip is at `hip_height − amplitude` at each start of double support and
    /// at `hip_height + amplitude` in the middle of the step, along the
    /// quartic `hip_height + amplitude · (32 τ² (1 − τ)² − 1)`, `τ` the phase
    /// of the step (continuous position, velocity and acceleration from step
    /// to step).
    pub hip_height_amplitude: f64,
    /// Hip x relative to the front (stance) foot at the start of double
    /// support (m) (paper scenario −0.216; the seed's initial condition has
    /// the hip at −0.15 m, which is 0.22 s into that double support).
    pub hip_offset: f64,
    /// Apex height of the swing foot above the ground (m) (paper 0.04).
    pub clearance: f64,
    /// Trunk angle θ₃ held by the gait (rad) (paper 0, upright).
    pub trunk_angle: f64,
    /// Number of steps, ≥ 1.
    pub steps: usize,
}

impl GaitParams {
    /// The paper scenario's gait (spec Section 14): foot separation 0.36 m,
    /// 1.2 s per step (0.3 m/s), 20 % double support, 4 cm clearance,
    /// upright trunk, 10 steps; hip at 0.58 m and 0.216 m behind the front
    /// foot at the start of double support.
    ///
    /// Why not the seed's 0.59 m and −0.15 m: at 0.59 m the legs reach
    /// 0.2315 m ahead of or behind a foot (knee ≥ 0.05 rad), and a 0.24 s
    /// double support at 0.3 m/s moves the hip 0.072 m, so the double
    /// support must start with the hip between −0.2315 and −0.2005 m of the
    /// front foot; −0.15 m would need 0.654 m of rear leg at lift-off.
    /// −0.216 m = −(1 + dsp_fraction) · step_length / 2 centres the double
    /// support between the feet. The seed's initial condition (hip at
    /// −0.15 m) is then 0.22 s into that double support, 0.02 s before
    /// lift-off, and the reference starts there. The hip is 1 cm lower than
    /// the seed's because right after lift-off the swing foot (zero velocity
    /// and acceleration) moves slower than the hip and the trailing leg
    /// stretches: at 0.59 m its knee straightens below 0.05 rad; at 0.58 m the
    /// knees stay bent by at least 0.2 rad.
    pub fn paper() -> Self {
        Self {
            step_length: 0.36,
            step_period: 1.2,
            dsp_fraction: 0.2,
            hip_height: 0.58,
            hip_height_amplitude: 0.0,
            hip_offset: -0.216,
            clearance: 0.04,
            trunk_angle: 0.0,
            steps: 10,
        }
    }

    /// Mean walking speed `step_length / step_period` (m/s).
    pub fn speed(&self) -> f64 {
        self.step_length / self.step_period
    }

    /// Duration of the double support (s).
    pub fn dsp_duration(&self) -> f64 {
        self.dsp_fraction * self.step_period
    }

    /// Hip height at phase `τ ∈ [0, 1]` of a periodic step.
    pub fn periodic_hip_height(&self, tau: f64) -> f64 {
        let b = 32.0 * tau * tau * (1.0 - tau) * (1.0 - tau) - 1.0;
        self.hip_height + self.hip_height_amplitude * b
    }

    /// Periodic hip state (world x and y: position, velocity, acceleration)
    /// at the start of double support with the front foot at `front_x`.
    pub(crate) fn periodic_hip(&self, front_x: f64) -> [Kin1; 2] {
        let t = self.step_period;
        [
            Kin1::new(front_x + self.hip_offset, self.speed(), 0.0),
            Kin1::new(
                self.hip_height - self.hip_height_amplitude,
                0.0,
                64.0 * self.hip_height_amplitude / (t * t),
            ),
        ]
    }

    /// Check every field, the reach of the legs at the critical instants of
    /// the periodic gait, and the knee limits along one densely sampled
    /// periodic step. The error names the field and the reason.
    ///
    /// # Errors
    /// [`GaitError::Field`] for a bad value or an unreachable posture,
    /// [`GaitError::JointLimit`] / [`GaitError::Ik`] from the dense check.
    pub fn validate(&self, model: &BipedModel) -> Result<(), GaitError> {
        self.check_fields()?;
        self.check_reach(model)?;
        let start = Start {
            index: 0,
            t: 0.0,
            elapsed: 0.0,
            stance_x: 0.0,
            rear: Vec2::new(-self.step_length, 0.0),
            hip: self.periodic_hip(0.0),
            trunk: Kin1::new(self.trunk_angle, 0.0, 0.0),
        };
        let plans = plan_steps(self, &start, 1);
        check_plan(model, &plans[0], plans[0].touchdown, Context::Periodic)
    }

    fn check_fields(&self) -> Result<(), GaitError> {
        let f = |field: &'static str, value: f64, ok: bool, reason: &str| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(GaitError::field(field, value, reason))
            }
        };
        f(
            "step_length",
            self.step_length,
            self.step_length > 0.0,
            "must be a finite number > 0 m",
        )?;
        f(
            "step_period",
            self.step_period,
            self.step_period > 0.0,
            "must be a finite number > 0 s",
        )?;
        f(
            "dsp_fraction",
            self.dsp_fraction,
            self.dsp_fraction > 0.0 && self.dsp_fraction < 1.0,
            "must lie in the open interval (0, 1)",
        )?;
        f(
            "hip_height",
            self.hip_height,
            self.hip_height > 0.0,
            "must be a finite number > 0 m",
        )?;
        f(
            "hip_height_amplitude",
            self.hip_height_amplitude,
            self.hip_height_amplitude.abs() < self.hip_height,
            "must be finite and smaller in magnitude than hip_height",
        )?;
        f("hip_offset", self.hip_offset, true, "must be finite")?;
        f(
            "clearance",
            self.clearance,
            self.clearance > 0.0,
            "must be a finite number > 0 m",
        )?;
        f(
            "trunk_angle",
            self.trunk_angle,
            self.trunk_angle.abs() < std::f64::consts::FRAC_PI_2,
            "must be finite with |trunk_angle| < π/2 rad",
        )?;
        f(
            "steps",
            self.steps as f64,
            self.steps >= 1,
            "must be at least 1",
        )
    }

    fn check_reach(&self, model: &BipedModel) -> Result<(), GaitError> {
        let l = &model.l;
        let reach = leg_reach(l[0], l[1], KNEE_MIN).min(leg_reach(l[3], l[4], KNEE_MIN));
        let limit =
            format!("the leg reaches at most {reach:.4} m (knee bent at least {KNEE_MIN} rad)");
        let h = self.hip_height;
        let a = self.hip_height_amplitude;
        if h > reach {
            return Err(GaitError::field(
                "hip_height",
                h,
                &format!("the hip is too high to reach: {limit}"),
            ));
        }
        if h + a.abs() > reach {
            return Err(GaitError::field(
                "hip_height_amplitude",
                a,
                &format!(
                    "the hip rises to {:.4} m, too high to reach: {limit}",
                    h + a.abs()
                ),
            ));
        }
        let y_dsp = h - a;
        let front = Vec2::new(self.hip_offset, y_dsp).norm();
        if front > reach {
            return Err(GaitError::field(
                "hip_offset",
                self.hip_offset,
                &format!(
                    "at the start of double support the front leg needs {front:.4} m but {limit}"
                ),
            ));
        }
        let rear = Vec2::new(self.hip_offset + self.step_length, y_dsp).norm();
        if rear > reach {
            return Err(GaitError::field(
                "step_length",
                self.step_length,
                &format!(
                    "at double support the rear leg needs {rear:.4} m but {limit} \
                     (hip_offset = {} m, hip at {y_dsp:.4} m)",
                    self.hip_offset
                ),
            ));
        }
        let tau = self.dsp_fraction;
        let rear_lo = Vec2::new(
            self.hip_offset + self.step_length * (1.0 + tau),
            self.periodic_hip_height(tau),
        )
        .norm();
        if rear_lo > reach {
            return Err(GaitError::field(
                "dsp_fraction",
                self.dsp_fraction,
                &format!(
                    "at lift-off, after {:.3} s of double support, the rear leg needs \
                     {rear_lo:.4} m but {limit}",
                    self.dsp_duration()
                ),
            ));
        }
        Ok(())
    }
}

/// The state a reference starts from: a double-support posture (front foot =
/// stance foot at the world origin, the tip of legs 4–5 = rear foot on the
/// ground) in degrees, with rates in rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialState {
    /// Absolute angles θ₁..θ₅ (deg).
    pub theta_deg: [f64; 5],
    /// Absolute rates θ̇₁..θ̇₅ (rad/s) (projected onto the rear-foot
    /// constraint by [`crate::Reference::new`]).
    pub thetadot: [f64; 5],
}

impl InitialState {
    /// The seed's initial condition (spec Section 14).
    pub fn seed() -> Self {
        Self {
            theta_deg: [1.18, -31.29, 0.0, -10.19, -28.14],
            thetadot: [1.03, -0.16, 0.0, -1.09, 0.1],
        }
    }

    /// Angles in radians.
    pub fn theta(&self) -> Vec5 {
        Vec5::from(self.theta_deg.map(f64::to_radians))
    }

    /// Rates (rad/s).
    pub fn thetadot(&self) -> Vec5 {
        Vec5::from(self.thetadot)
    }

    /// The state of the periodic gait at the start of a double support:
    /// hip at (`hip_offset`, `hip_height − hip_height_amplitude`) from the
    /// front foot, rear foot at `−step_length`, hip velocity
    /// (`step_length / step_period`, 0), trunk at `trunk_angle`. A reference
    /// started here has no transient (exactly none when the amplitude is 0).
    ///
    /// # Errors
    /// [`GaitError::Ik`] when the posture cannot be reached.
    pub fn periodic(model: &BipedModel, gait: &GaitParams) -> Result<Self, GaitError> {
        let [hx, hy] = gait.periodic_hip(0.0);
        let hip = Vec2::new(hx.p, hy.p);
        let tip = Vec2::new(-gait.step_length, 0.0);
        let wrap = |source| GaitError::Ik {
            context: Context::Periodic,
            t: 0.0,
            step: 0,
            phase: Phase::Dsp,
            source,
        };
        let theta = inverse_kinematics(model, hip, tip, gait.trunk_angle).map_err(wrap)?;
        let rates =
            inverse_kinematics_rates(model, &theta, Vec2::new(hx.v, hy.v), Vec2::zeros(), 0.0)
                .map_err(wrap)?;
        Ok(Self {
            theta_deg: std::array::from_fn(|k| theta[k].to_degrees()),
            thetadot: std::array::from_fn(|k| rates[k]),
        })
    }
}

/// Euclidean minimum-norm correction of `θ̇` onto the rear-foot constraint
/// `J θ̇ = 0` (spec Section 14): `θ̇ − Jᵀ (J Jᵀ)⁻¹ J θ̇`, `J` the tip Jacobian.
///
/// Returns the input unchanged if `J Jᵀ` is singular (a degenerate posture).
pub fn project_dsp_velocity(model: &BipedModel, theta: &Vec5, thetadot: &Vec5) -> Vec5 {
    let j = model.tip_jacobian(theta);
    match (j * j.transpose()).try_inverse() {
        Some(w) => thetadot - j.transpose() * (w * (j * thetadot)),
        None => *thetadot,
    }
}

/// Where a reference check was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Context {
    /// One periodic step checked by [`GaitParams::validate`] (t from the
    /// start of its double support).
    Periodic,
    /// The reference itself (world time).
    Reference,
    /// The final double support after the last touchdown.
    FinalStance,
}

impl Context {
    fn as_str(self) -> &'static str {
        match self {
            Context::Periodic => "periodic step (t from the start of its double support)",
            Context::Reference => "reference",
            Context::FinalStance => "final double support",
        }
    }
}

/// An invalid gait, initial state or request. Messages name the field or the
/// time, step and joint concerned.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum GaitError {
    /// A gait parameter is out of range or makes a posture unreachable.
    #[error("`{field}` = {value}: {reason}")]
    Field {
        /// Field of [`GaitParams`].
        field: &'static str,
        /// Its value.
        value: f64,
        /// Why it is rejected.
        reason: String,
    },
    /// The initial state is not a usable double-support start.
    #[error("`initial_state`: {reason}")]
    InitialState {
        /// Why it is rejected.
        reason: String,
    },
    /// A knee leaves its limits (spec Section 16) along the reference.
    #[error(
        "{}: at t = {t:.4} s (step {step}, {}) the {joint} = {value:.4} rad is outside \
         [{min}, {max}] rad: {}",
        .context.as_str(), .phase.as_str(),
        if .value < .min {
            "the knee would straighten (shorten step_length, lower hip_height or move hip_offset)"
        } else {
            "the knee would fold too far (raise hip_height or lower clearance)"
        }
    )]
    JointLimit {
        /// Where the check was made.
        context: Context,
        /// Time (s).
        t: f64,
        /// Step index.
        step: usize,
        /// Phase at that time.
        phase: Phase,
        /// Joint name.
        joint: &'static str,
        /// Its value (rad).
        value: f64,
        /// Lower limit (rad).
        min: f64,
        /// Upper limit (rad).
        max: f64,
    },
    /// The inverse kinematics failed (unreachable target, singular knee).
    #[error("{}: at t = {t:.4} s (step {step}, {}): {source}", .context.as_str(), .phase.as_str())]
    Ik {
        /// Where the evaluation was made.
        context: Context,
        /// Time (s).
        t: f64,
        /// Step index.
        step: usize,
        /// Phase at that time.
        phase: Phase,
        /// The leg and the reason.
        source: IkError,
    },
    /// A step index beyond the schedule.
    #[error("step {step} does not exist (the reference has {steps} steps)")]
    NoSuchStep {
        /// The index asked for.
        step: usize,
        /// Number of steps.
        steps: usize,
    },
    /// A time that is NaN or infinite.
    #[error("non-finite time t = {t}")]
    NonFiniteTime {
        /// The time.
        t: f64,
    },
    /// A bad argument to [`crate::Reference::rephase_touchdown`].
    #[error("rephase_touchdown: `{field}` = {value}: {reason}")]
    Rephase {
        /// Argument name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// Why it is rejected.
        reason: String,
    },
}

impl GaitError {
    fn field(field: &'static str, value: f64, reason: &str) -> Self {
        GaitError::Field {
            field,
            value,
            reason: reason.to_string(),
        }
    }

    /// The gait field this error names, if any.
    pub fn field_name(&self) -> Option<&'static str> {
        match self {
            GaitError::Field { field, .. } => Some(field),
            GaitError::InitialState { .. } => Some("initial_state"),
            GaitError::Rephase { field, .. } => Some(field),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use biped_model::ModelParams;

    #[test]
    fn periodic_hip_state_is_the_quartic_at_the_step_boundary() {
        let g = GaitParams {
            hip_height_amplitude: 0.01,
            ..GaitParams::paper()
        };
        let [x, y] = g.periodic_hip(0.36);
        assert!((x.p - (0.36 + g.hip_offset)).abs() < 1e-15 && (x.v - 0.3).abs() < 1e-15);
        assert!((y.p - g.periodic_hip_height(0.0)).abs() < 1e-15);
        assert!((g.periodic_hip_height(0.5) - 0.59).abs() < 1e-15);
        // ÿ = d²/dt² of the quartic at τ = 0, by a central difference in τ
        let e = 1e-4;
        let t = g.step_period;
        let fd = (g.periodic_hip_height(e) - 2.0 * g.periodic_hip_height(0.0)
            + g.periodic_hip_height(-e))
            / (e * e * t * t);
        assert!((fd - y.a).abs() < 1e-6 * y.a.abs(), "{fd} vs {}", y.a);
    }

    #[test]
    fn projection_removes_the_rear_foot_velocity_only() {
        let m = BipedModel::new(ModelParams::default()).unwrap();
        let s = InitialState::seed();
        let p = project_dsp_velocity(&m, &s.theta(), &s.thetadot());
        let j = m.tip_jacobian(&s.theta());
        assert!((j * p).norm() < 1e-14);
        // minimum norm: the correction lies in the row space of J
        let c = p - s.thetadot();
        let w = (j * j.transpose()).try_inverse().unwrap();
        let back = j.transpose() * (w * (j * c));
        assert!((back - c).amax() < 1e-14);
        assert_eq!(p[2], s.thetadot()[2]);
    }
}
