//! `sqp`: an IPOPT-like SQP in multiple-shooting form whose QP subproblems are
//! solved by a [`QpSubsolver`] — clarabel for the `sqp` backend
//! ([`crate::qp::clarabel_sparse`]), a Riccati interior point for `riccati`
//! ([`crate::qp::riccati_ipm`]).
//!
//! Variables `z = (τ_0..τ_{Nc−1}, x_1..x_Np)`. At an iterate the stages are
//! linearized (`A_j`, `B_j`, defects `d_j = Φ_j(x_j, τ) − x_{j+1}`) and the QP
//!
//! ```text
//! min ½ Δzᵀ P Δz + ∇fᵀ Δz
//! s.t. Δx_{j+1} − A_j Δx_j − B_j Δτ_{σ(j)} = d_j       (Δx_0 = 0)
//!      q_min − Rθ_j ≤ R Δθ_j ≤ q_max − Rθ_j,   τ_min − τ ≤ Δτ ≤ τ_max − τ
//! ```
//!
//! is solved by the subsolver (for `sqp`, as a sparse conic problem). A soft group `k` ([`Ocp::q_soft`])
//! adds one slack column `ξ_{j,k}` (absolute, not a step) per node, relaxes
//! that group's rows to `±(RΔθ_j)_k − ξ_{j,k} ≤ b`, adds `ξ ≥ 0`, and puts
//! `l1 ξ + l2 ξ²` into the objective; the NLP's slack is always the excess
//! itself, so the iterate carries no slacks. The Hessian is Gauss–Newton, which is
//! the *exact* Hessian of the (quadratic) objective and drops only the
//! curvature of the dynamics constraints: `P = blkdiag(2W1, 2W2 ⊕ 0) + εI`
//! with a small regularization `ε` so that P stays positive definite.
//!
//! The files: [`core`] is the SQP loop (linearize → converged? → QP → line
//! search → report; RTI preparation and feedback), [`kkt`] the termination
//! measures, the merit function and the line search, [`settings`] the
//! settings. The QP layout and the subsolvers are in [`crate::qp`].
//!
//! Globalization and termination ([`kkt`]): an exact L1 merit with a
//! backtracking line search, and IPOPT's scaled KKT test. The
//! real-time-iteration mode takes `rti_steps` full SQP steps per tick.

pub mod core;
pub mod kkt;
pub mod settings;

pub use self::core::SqpCore;
pub use crate::qp::clarabel_sparse::{ClarabelQp, SqpBackend};
pub use crate::qp::{QpData, QpOutcome, QpStep, QpSubsolver};
pub use settings::{QpForm, SqpMode, SqpSettings};
