//! The problem's settings: horizon, weights, limits (hard or soft),
//! integrator and torque reference, and the error type of every settings
//! check. Serde/RON, validated with errors that name the field. Nothing here
//! knows a backend (the backend choice is in [`super::nmpc`]).

use crate::{Mat5, Vec5};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// An invalid controller setting. The message names the field.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SettingsError {
    /// A field has an invalid value.
    #[error("`{field}`: {reason}")]
    Invalid {
        /// Dotted field path, e.g. `horizon.nc`.
        field: String,
        /// Why it is invalid.
        reason: String,
    },
}

/// A [`SettingsError::Invalid`] naming `field`.
pub(crate) fn invalid(field: impl Into<String>, reason: impl Into<String>) -> SettingsError {
    SettingsError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

/// Prediction horizon.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HorizonSettings {
    /// Prediction horizon `Np` (number of predicted states), ≥ `nc`.
    pub np: usize,
    /// Control horizon `Nc` (number of free torque vectors), 1 ≤ `nc` ≤ `np`.
    /// Inputs after `Nc` hold the last free one (move blocking).
    pub nc: usize,
    /// Prediction sample time [s], > 0.
    pub dt: f64,
}

/// Integrator of the prediction model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntegratorSettings {
    /// The scheme.
    pub method: IntegratorMethod,
    /// Substeps per prediction interval, ≥ 1.
    pub substeps: usize,
}

/// Explicit integration scheme of the prediction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum IntegratorMethod {
    /// Classical fourth-order Runge–Kutta (exactly differentiated).
    Rk4,
    /// Explicit Euler (first order; for comparison only).
    Euler,
}

/// A weight matrix, diagonal or full.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum WeightMatrix {
    /// `diag(w)`.
    Diagonal([f64; 5]),
    /// Full symmetric matrix, row-major.
    Full([[f64; 5]; 5]),
}

impl WeightMatrix {
    /// As a matrix.
    pub fn matrix(&self) -> Mat5 {
        match self {
            WeightMatrix::Diagonal(d) => Mat5::from_diagonal(&Vec5::from(*d)),
            WeightMatrix::Full(m) => Mat5::from_fn(|i, j| m[i][j]),
        }
    }

    pub(crate) fn validate(&self, field: &str, definite: bool) -> Result<(), SettingsError> {
        let m = self.matrix();
        if !m.iter().all(|x| x.is_finite()) {
            return Err(invalid(field, "all entries must be finite"));
        }
        if (m - m.transpose()).abs().max() > 1e-12 * (1.0 + m.abs().max()) {
            return Err(invalid(field, "must be symmetric"));
        }
        let e = m.symmetric_eigenvalues();
        let min = e.iter().copied().fold(f64::INFINITY, f64::min);
        if definite && !(min > 0.0) {
            return Err(invalid(
                field,
                format!("must be positive definite (smallest eigenvalue {min:e})"),
            ));
        }
        if !definite && !(min >= -1e-12) {
            return Err(invalid(
                field,
                format!("must be positive semi-definite (smallest eigenvalue {min:e})"),
            ));
        }
        Ok(())
    }
}

/// Cost weights of seed eq. (5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    /// `W1`: torque weight (positive definite: it fixes the torque split in DSP).
    pub w1: WeightMatrix,
    /// `W2`: joint-angle tracking weight (positive semi-definite).
    pub w2: WeightMatrix,
}

/// How one group of state constraints (the lower and upper limit of one
/// relative angle `q_k`, at every predicted node) is enforced.
///
/// `Soft { l1, l2 }` adds one slack `ξ_{j,k} ≥ 0` per node `j` and relaxes the
/// pair to `q_min,k − ξ ≤ q_k(x_j) ≤ q_max,k + ξ`, with the penalty
/// `l1 ξ + l2 ξ²` in the objective. One slack serves both sides (the bounds are
/// ordered, so at most one side can be violated). The L1 term is an *exact*
/// penalty: when the hard problem is feasible and `l1` exceeds the largest
/// multiplier of that group's limits, the soft problem has the hard solution
/// (with `ξ = 0`). The quadratic term alone is not exact.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Softness {
    /// A hard constraint (the default).
    #[default]
    Hard,
    /// Slack with penalty `l1 ξ + l2 ξ²` (`l1, l2 ≥ 0`, not both zero).
    Soft {
        /// Exact (L1) penalty weight [1/rad].
        l1: f64,
        /// Quadratic penalty weight [1/rad²].
        l2: f64,
    },
}

impl Softness {
    /// `(l1, l2)` of a soft group, `None` when hard.
    #[inline]
    pub fn penalty(&self) -> Option<(f64, f64)> {
        match *self {
            Softness::Hard => None,
            Softness::Soft { l1, l2 } => Some((l1, l2)),
        }
    }

    /// Penalty of a slack `ξ ≥ 0` (0 when hard).
    #[inline]
    pub fn cost(&self, xi: f64) -> f64 {
        match *self {
            Softness::Hard => 0.0,
            Softness::Soft { l1, l2 } => l1 * xi + l2 * xi * xi,
        }
    }
}

/// Limits of seed eqs. (6), (7).
///
/// Torque limits are always hard (they are the actuator's); the relative-angle
/// limits are hard unless `q_soft` makes a group soft ([`Softness`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Lower bounds of the relative angles `q = R θ` [rad].
    pub q_min: [f64; 5],
    /// Upper bounds of the relative angles [rad].
    pub q_max: [f64; 5],
    /// Lower bounds of the actuator torques τ [N m].
    pub tau_min: [f64; 5],
    /// Upper bounds of the actuator torques τ [N m].
    pub tau_max: [f64; 5],
    /// Per relative angle `q_k`: hard (default) or soft limits.
    #[serde(default)]
    pub q_soft: [Softness; 5],
}

impl Limits {
    /// The defaults of spec Section 16: knees 0.05..2.0 rad, hips |q| ≤ 1.2,
    /// ankle |θ₁| ≤ 0.8, |τ| ≤ 100 N m. (The trunk limit |θ₃| ≤ 0.3 is not a
    /// relative angle and is checked by the simulator's fall detection.)
    pub fn spec_defaults() -> Self {
        Self {
            q_min: [-0.8, 0.05, -1.2, -1.2, 0.05],
            q_max: [0.8, 2.0, 1.2, 1.2, 2.0],
            tau_min: [-100.0; 5],
            tau_max: [100.0; 5],
            q_soft: [Softness::Hard; 5],
        }
    }

    /// Check finiteness and ordering.
    ///
    /// # Errors
    /// Names the first bad bound.
    pub fn validate(&self, prefix: &str) -> Result<(), SettingsError> {
        for k in 0..5 {
            for (name, lo, hi) in [
                ("q", self.q_min[k], self.q_max[k]),
                ("tau", self.tau_min[k], self.tau_max[k]),
            ] {
                if !lo.is_finite() || !hi.is_finite() {
                    return Err(invalid(
                        format!("{prefix}.{name}_min/{name}_max[{k}]"),
                        "must be finite",
                    ));
                }
                if lo > hi {
                    return Err(invalid(
                        format!("{prefix}.{name}_min[{k}]"),
                        format!("lower bound {lo} exceeds upper bound {hi}: the limits are contradictory"),
                    ));
                }
            }
        }
        self.validate_soft(prefix)
    }

    /// Check the soft-limit penalties only (finite, ≥ 0, not both zero).
    ///
    /// # Errors
    /// Names the first bad group, e.g. `limits.q_soft[1]`.
    pub fn validate_soft(&self, prefix: &str) -> Result<(), SettingsError> {
        for k in 0..5 {
            validate_soft(&format!("{prefix}.q_soft[{k}]"), &self.q_soft[k], "limit")?;
        }
        Ok(())
    }
}

/// Check the penalties of one soft group (a joint-limit group or a contact
/// group): finite, ≥ 0 and not both zero; `Hard` always passes. `what`
/// names the thing a zero penalty would leave unenforced (`limit`,
/// `constraint`).
///
/// # Errors
/// [`SettingsError`] naming `field`.
pub(crate) fn validate_soft(field: &str, soft: &Softness, what: &str) -> Result<(), SettingsError> {
    let Some((l1, l2)) = soft.penalty() else {
        return Ok(());
    };
    if !(l1.is_finite() && l1 >= 0.0 && l2.is_finite() && l2 >= 0.0) {
        return Err(invalid(
            field,
            format!("penalties must be finite and >= 0, got l1 = {l1}, l2 = {l2}"),
        ));
    }
    if l1 == 0.0 && l2 == 0.0 {
        return Err(invalid(
            field,
            format!(
                "l1 = l2 = 0 would leave the {what} unenforced: use Hard or a positive penalty"
            ),
        ));
    }
    Ok(())
}

/// What the torque term of the cost is measured against (spec Section 11).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum TorqueReference {
    /// `τ_ref = 0`: the seed's eq. (5) as printed.
    Zero,
    /// `τ_ref` = static gravity compensation at the reference posture.
    GravityCompensation,
    /// `τ_ref` = inverse dynamics of the reference (minimum-norm in DSP).
    InverseDynamics,
}

/// `Ok` when `v` is finite and > 0, else an error naming `field`.
pub(crate) fn check_positive(field: &str, v: f64) -> Result<(), SettingsError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("must be a finite number > 0, got {v}"),
        ))
    }
}
