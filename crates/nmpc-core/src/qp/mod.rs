//! QP subsolvers of the SQP: the [`QpSubsolver`] trait and the types every
//! subsolver shares.
//!
//! At an iterate `(u, x)` with stage linearizations `A_j`, `B_j` and defects
//! `d_j` ([`QpData`]) a subsolver solves
//!
//! ```text
//! min ½ Δzᵀ P Δz + ∇fᵀ Δz
//! s.t. Δx_{j+1} − A_j Δx_j − B_j Δτ_{σ(j)} = d_j       (Δx_0 = 0)
//!      q_min − Rθ_j ≤ R Δθ_j ≤ q_max − Rθ_j,   τ_min − τ ≤ Δτ ≤ τ_max − τ
//! ```
//!
//! (with the slack columns and rows of the soft groups, see
//! [`crate::sqp`]) and returns a [`QpStep`] whose multipliers follow
//! [`QpLayout`]. The implementations:
//!
//! - [`clarabel_sparse`]: the sparse multiple-shooting QP, solved by clarabel
//!   (the `sqp` backend);
//! - [`clarabel_condensed`]: the dense condensed QP in the torques, solved by
//!   clarabel (`qp_form: Condensed`, for comparison);
//! - [`riccati_ipm`]: an interior point whose Newton steps are Riccati
//!   recursions, on nalgebra only (the `riccati` backend).
//!
//! Architecture invariant: only the `clarabel*` files import clarabel;
//! `riccati_ipm` imports neither clarabel nor them.

pub mod clarabel;
mod clarabel_active;
pub mod clarabel_condensed;
pub mod clarabel_sparse;
pub mod layout;
pub mod riccati_ipm;

pub use layout::QpLayout;

use crate::ocp::{Ocp, StageLinearization};
use crate::sqp::settings::SqpSettings;
use crate::{Vec10, Vec5};

/// The data of one QP: the problem, the stage linearizations at the
/// iterate, the defects `d_j = Φ_j(x_j, τ) − x_{j+1}`, the iterate itself and
/// the SQP's settings.
#[derive(Clone, Copy)]
pub struct QpData<'a> {
    /// The problem.
    pub ocp: &'a Ocp,
    /// `(Φ_j, A_j, B_j)` of every stage at the iterate.
    pub lin: &'a [StageLinearization],
    /// Defects `d_j`, one per stage.
    pub gaps: &'a [Vec10],
    /// Torques of the iterate (`Nc`).
    pub u: &'a [Vec5],
    /// States of the iterate, nodes 1..Np.
    pub x: &'a [Vec10],
    /// Settings (regularization, QP tolerances and caps).
    pub settings: &'a SqpSettings,
}

/// A QP subproblem solver of the SQP: given the stage linearizations, the
/// defects and the iterate, return the step `(Δτ, Δx)`, the slacks `ξ` of the
/// soft groups, and the multipliers of every QP row in the layout
/// `[dynamics 10Np | q upper 5Np | q lower 5Np | τ upper 5Nc | τ lower 5Nc |
/// ξ ≥ 0 ns·Np]` ([`QpLayout`]; clarabel's sign convention: `∇f + Aᵀy = 0`,
/// inequality multipliers ≥ 0). A soft group's q rows read `±RΔθ − ξ ≤ b`.
pub trait QpSubsolver: Send {
    /// Short name of the backend that uses this subsolver.
    fn backend_name(&self) -> &'static str;
    /// Does this subsolver handle soft limits ([`Ocp::q_soft`])? Default no:
    /// the SQP then refuses a problem with soft groups.
    fn supports_soft(&self) -> bool {
        false
    }
    /// Does this subsolver handle contact rows ([`Ocp::contact`])? Default
    /// no: the SQP then refuses a problem with contact groups.
    fn supports_contact(&self) -> bool {
        false
    }
    /// Prepare for a problem of this size and these weights.
    fn ensure(&mut self, ocp: &Ocp, settings: &SqpSettings);
    /// Solve one QP.
    fn solve_qp(&mut self, qp: &QpData, step: &mut QpStep) -> QpOutcome;
    /// Real-time-iteration preparation: everything of the next QP that does
    /// not depend on the initial state (for the Riccati solver: the data and
    /// the factorization). Default: nothing.
    fn prepare_qp(&mut self, _qp: &QpData) -> bool {
        false
    }
    /// Feedback after [`QpSubsolver::prepare_qp`]: only the defect of stage 0
    /// (which carries the new initial state) changed. Default: a full solve.
    fn solve_prepared(&mut self, qp: &QpData, step: &mut QpStep) -> QpOutcome {
        self.solve_qp(qp, step)
    }
    /// Interior-point iterations of the last solve.
    fn last_iterations(&self) -> usize;
    /// Drop carried state.
    fn reset(&mut self);
}

/// Step and multipliers of one QP.
#[derive(Debug, Clone, Default)]
pub struct QpStep {
    /// Δτ_i.
    pub du: Vec<Vec5>,
    /// Δx_n, nodes 1..Np.
    pub dx: Vec<Vec10>,
    /// Slacks `ξ` of the soft groups (absolute), node-major: `ns·j + g`.
    pub xi: Vec<f64>,
    /// Multipliers of every row.
    pub y: Vec<f64>,
}

/// Outcome of a QP solve.
#[derive(Debug, Clone, PartialEq)]
pub enum QpOutcome {
    /// Solved to tolerance.
    Solved,
    /// Stopped early with a finite step of reduced accuracy.
    Inexact,
    /// The QP is infeasible.
    Infeasible,
    /// Numerical failure.
    Failed(String),
}

/// How a QP with torques `u` continues a kept solution whose next torques
/// (`u + Δτ`) are `u_next`: 0 if it is the next SQP iteration of the same
/// problem (equal after a full step, near after a shorter one), 1 if it is
/// the next tick, which the controller shifted by one control interval (the
/// last input repeated) — whichever alignment's torques are nearer, by the
/// largest entry. The warm starts of both subsolvers with contact rows use
/// it (`riccati_ipm/warm.rs`, `clarabel_active.rs`).
pub(crate) fn nearer_alignment(u: &[Vec5], u_next: &[Vec5]) -> usize {
    let n = u.len().min(u_next.len());
    let dist = |sh: usize| {
        (0..n).fold(0.0f64, |m, i| {
            m.max((u[i] - u_next[(i + sh).min(n - 1)]).amax())
        })
    };
    usize::from(dist(0) > dist(1))
}
