//! The observer's own settings: which observer, its gain, the optional output
//! limit. Serde/RON with `deny_unknown_fields`; [`ObserverSettings::validate`]
//! names the offending field.

use crate::NdoError;
use serde::{Deserialize, Serialize};

/// Which observer runs, with its gain.
///
/// There is deliberately no `Default`: a scenario file must say which
/// observer it runs and with which gain.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ObserverKind {
    /// The paper's enhanced NDO (seed eqs. 14/17, spec Section 12), `L = c D̄⁻¹`
    /// from `p(θ̇) = c θ̇`. `gain` is the paper's coefficient `c`
    /// (N m s/rad = kg m²/s), finite and > 0. Error mode `i` converges at
    /// `c / λ_i(D̄)` [1/s]; the slowest (whole-body lean, `λ_max(D̄)` ≈ 5.6 kg m²)
    /// at about `c / 5.6`.
    Paper {
        /// Coefficient `c` [kg m²/s], > 0.
        gain: f64,
    },
    /// Generalized-momentum observer (optional, beyond the paper; spec Section
    /// 12, last paragraph): `ė = −K e` with the same rate `K = gain` [1/s] in
    /// every mode. Finite and > 0.
    Momentum {
        /// Rate `K` [1/s], > 0.
        gain: f64,
    },
}

impl ObserverKind {
    /// The gain (`c` for [`ObserverKind::Paper`], `K` for [`ObserverKind::Momentum`]).
    pub fn gain(&self) -> f64 {
        match *self {
            ObserverKind::Paper { gain } | ObserverKind::Momentum { gain } => gain,
        }
    }

    /// The dotted field path of the gain, as used in error messages.
    pub fn gain_field(&self) -> &'static str {
        match self {
            ObserverKind::Paper { .. } => "kind.Paper.gain",
            ObserverKind::Momentum { .. } => "kind.Momentum.gain",
        }
    }
}

/// Settings of a [`crate::DisturbanceObserver`].
///
/// RON form (a scenario file writes it out in full):
///
/// ```text
/// (kind: Paper(gain: 100.0), estimate_limit: Some(60.0))
/// (kind: Momentum(gain: 50.0), estimate_limit: None)
/// ```
///
/// `estimate_limit` may be left out, which means `None` (no limit).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObserverSettings {
    /// The observer and its gain.
    pub kind: ObserverKind,
    /// Safety setting: component-wise bound on the *output* estimate,
    /// `|T̂_d,i| ≤ estimate_limit` [N m, generalized torque], > 0 when set.
    /// `None` = no limit.
    ///
    /// Only what is handed out ([`crate::DisturbanceObserver::estimate`], the
    /// return of `update`) is clipped; the internal observer state keeps
    /// estimating the unclipped disturbance, so a limit never changes the
    /// observer's own convergence (it sees the torque actually applied). Use
    /// it to keep a wrong estimate (sensor fault, an impact inside a sample,
    /// model error far beyond the design) from using up the actuator budget.
    #[serde(default)]
    pub estimate_limit: Option<f64>,
}

impl ObserverSettings {
    /// The paper's observer with coefficient `c`, no output limit.
    pub fn paper(c: f64) -> Self {
        Self {
            kind: ObserverKind::Paper { gain: c },
            estimate_limit: None,
        }
    }

    /// The generalized-momentum observer with rate `k`, no output limit.
    pub fn momentum(k: f64) -> Self {
        Self {
            kind: ObserverKind::Momentum { gain: k },
            estimate_limit: None,
        }
    }

    /// The same settings with an output limit [N m].
    pub fn with_limit(mut self, limit: f64) -> Self {
        self.estimate_limit = Some(limit);
        self
    }

    /// Check every field; the error names the first bad one.
    ///
    /// # Errors
    /// [`NdoError::InvalidSetting`] when the gain is not a finite number > 0
    /// (field `kind.Paper.gain` / `kind.Momentum.gain`) or the limit is set
    /// and not a finite number > 0 (field `estimate_limit`).
    pub fn validate(&self) -> Result<(), NdoError> {
        let g = self.kind.gain();
        if !(g.is_finite() && g > 0.0) {
            return Err(NdoError::InvalidSetting {
                field: self.kind.gain_field(),
                value: g,
            });
        }
        if let Some(l) = self.estimate_limit {
            if !(l.is_finite() && l > 0.0) {
                return Err(NdoError::InvalidSetting {
                    field: "estimate_limit",
                    value: l,
                });
            }
        }
        Ok(())
    }
}
