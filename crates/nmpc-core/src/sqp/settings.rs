//! Settings of the SQP (`sqp` and `riccati` backends): mode (converged or
//! real-time iteration), caps, tolerances of the IPOPT-like termination test,
//! Hessian regularization, line search constants, and the QP subsolver's
//! options. Serde/RON with defaults for every field.

use crate::settings::problem::{check_positive, invalid, SettingsError};
use serde::{Deserialize, Serialize};

/// SQP mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SqpMode {
    /// Iterate to convergence (or a cap).
    Converged,
    /// Real-time iteration: `rti_steps` full SQP steps per tick, no line search.
    RealTimeIteration,
}

/// Settings of the `sqp` backend. Every field has a default (`#[serde(default)]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SqpSettings {
    /// Mode. Default `Converged`.
    pub mode: SqpMode,
    /// SQP steps per tick in real-time-iteration mode, ≥ 1. Default 1.
    pub rti_steps: usize,
    /// Iteration cap, ≥ 1. Default 30.
    pub max_iter: usize,
    /// Wall-time budget per solve [s], > 0. Default 1.0.
    pub time_limit: f64,
    /// Primal tolerance (defects and bound violations). Default 1e-6.
    pub tol_primal: f64,
    /// Scaled dual (stationarity) tolerance. Default 1e-6.
    pub tol_dual: f64,
    /// Complementarity tolerance. Default 1e-6.
    pub tol_compl: f64,
    /// Hessian regularization `ε` added to the diagonal. Default 1e-8.
    pub regularization: f64,
    /// Armijo constant in (0, 0.5). Default 1e-4.
    pub armijo: f64,
    /// Smallest line-search step in (0, 1]. Default 1e-4.
    pub min_step: f64,
    /// Interior-point iteration cap of the QP solver. Default 100.
    pub qp_max_iter: u32,
    /// QP feasibility and gap tolerance. Default 1e-9.
    pub qp_tol: f64,
    /// clarabel's iterative refinement of each KKT solve. Default `true`.
    /// Turning it off made the full clarabel QPs of the paper fixtures about
    /// 30–40 % faster with the same iterates and costs (to 1e-9), but with
    /// `qp_equality_shortcut` it is slower: refinement is what makes the
    /// equality QP's initial point exact (0 interior-point iterations instead
    /// of about 2). Kept on. Ignored by `riccati`.
    pub qp_iterative_refinement: bool,
    /// Solve the equality-constrained QP (dynamics rows only) first; if its
    /// step satisfies every inequality row it is the full QP's solution
    /// (convexity; the inequality multipliers are zero) and the full QP is
    /// skipped, else the full QP is solved. Default `true`. Ignored by
    /// `riccati` (which always does this) and by the condensed form.
    pub qp_equality_shortcut: bool,
    /// Form of the QP given to clarabel. Default `Sparse` (multiple shooting);
    /// `Condensed` eliminates the states (dense, for comparison). Ignored by `riccati`.
    pub qp_form: QpForm,
}

/// The form of the `sqp` backend's QP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum QpForm {
    /// Sparse multiple-shooting QP (states and torques as variables).
    Sparse,
    /// Dense condensed QP in the torques only.
    Condensed,
}

impl Default for SqpSettings {
    fn default() -> Self {
        Self {
            mode: SqpMode::Converged,
            rti_steps: 1,
            max_iter: 30,
            time_limit: 1.0,
            tol_primal: 1e-6,
            tol_dual: 1e-6,
            tol_compl: 1e-6,
            regularization: 1e-8,
            armijo: 1e-4,
            min_step: 1e-4,
            qp_max_iter: 100,
            qp_tol: 1e-9,
            qp_iterative_refinement: true,
            qp_equality_shortcut: true,
            qp_form: QpForm::Sparse,
        }
    }
}

impl SqpSettings {
    /// Validate.
    ///
    /// # Errors
    /// Names the bad field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        if self.rti_steps < 1 {
            return Err(invalid("solver.rti_steps", "must be at least 1"));
        }
        if self.max_iter < 1 {
            return Err(invalid("solver.max_iter", "must be at least 1"));
        }
        check_positive("solver.time_limit", self.time_limit)?;
        check_positive("solver.tol_primal", self.tol_primal)?;
        check_positive("solver.tol_dual", self.tol_dual)?;
        check_positive("solver.tol_compl", self.tol_compl)?;
        check_positive("solver.qp_tol", self.qp_tol)?;
        if !(self.regularization.is_finite() && self.regularization >= 0.0) {
            return Err(invalid("solver.regularization", "must be >= 0"));
        }
        if !(self.armijo > 0.0 && self.armijo < 0.5) {
            return Err(invalid("solver.armijo", "must be in (0, 0.5)"));
        }
        if !(self.min_step > 0.0 && self.min_step <= 1.0) {
            return Err(invalid("solver.min_step", "must be in (0, 1]"));
        }
        if self.qp_max_iter < 1 {
            return Err(invalid("solver.qp_max_iter", "must be at least 1"));
        }
        Ok(())
    }
}
