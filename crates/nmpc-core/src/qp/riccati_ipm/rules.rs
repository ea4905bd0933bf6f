//! The interior point's step and stopping rules where they differ with
//! contact rows (and only there: without them the rules are those of
//! before, so those results do not change).
//!
//! - **Fraction to the boundary** `max(0.995, 1 − μ)` (IPOPT's rule) instead
//!   of a fixed 0.995: near the solution the gap then shrinks superlinearly
//!   instead of by at most 200× per iteration.
//! - **Tolerance of a real-time iteration**: `max(qp_tol, min(tol_primal,
//!   tol_compl))` for the residuals, the dual scale and the per-row gap,
//!   instead of `qp_tol`. An RTI tick applies its one QP step without an
//!   SQP convergence test after it; the SQP's own tolerances are the
//!   accuracy the converged mode asks of the whole problem, and the QP's
//!   last iterations below them (its quadratic end-game, 1e-6 → 1e-9 and
//!   below) change the step by less. Measured on the paper replay of the
//!   `nmpc/riccati_rti_contact/20x10` bench: interior-point iterations per
//!   tick 3.50 → 3.22 (see docs/contact-constraints.md, "Speed").
//!   The converged mode keeps `qp_tol` (its SQP test needs the exact
//!   multipliers).

use super::RiccatiQp;
use crate::sqp::settings::{SqpMode, SqpSettings};

impl RiccatiQp {
    /// The fraction `τ` of the largest step to the boundary taken: 0.995;
    /// with contact rows `max(0.995, 1 − μ)`.
    pub(super) fn fraction_to_boundary(&self, mu: f64) -> f64 {
        if self.rows.nr > 0 {
            0.995f64.max(1.0 - mu)
        } else {
            0.995
        }
    }

    /// The interior point's stopping tolerance: `qp_tol`; with contact rows
    /// in a real-time iteration `max(qp_tol, min(tol_primal, tol_compl))`.
    pub(super) fn stopping_tolerance(&self, s: &SqpSettings) -> f64 {
        if self.rows.nr > 0 && s.mode == SqpMode::RealTimeIteration {
            s.qp_tol.max(s.tol_primal.min(s.tol_compl))
        } else {
            s.qp_tol
        }
    }
}
