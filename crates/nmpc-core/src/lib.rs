//! # nmpc-core: the NMPC of dynamic walking, and pluggable optimizers
//!
//! At every control instant the controller solves (seed eqs. 5–7, spec Section 11)
//!
//! ```text
//! min   Σ_{i=1..Nc} (τ_i − τ_ref,i)ᵀ W1 (τ_i − τ_ref,i) + Σ_{j=1..Np} (θ_j − θ_d,j)ᵀ W2 (θ_j − θ_d,j)
//! s.t.  x_{j+1} = F(x_j, τ_j, mode_j)     (RK4 of the SSP/DSP dynamics; impact + switch at a scheduled touchdown)
//!       q_min ≤ R θ_j ≤ q_max             j = 1..Np
//!       τ_min ≤ τ_i ≤ τ_max               i = 1..Nc,   τ_j = τ_Nc for j > Nc
//! ```
//!
//! where any relative-angle group may be soft (`Limits::q_soft`): a slack per
//! node and an exact L1 (plus optional quadratic) penalty in the objective.
//!
//! with `x = (θ, θ̇)` and the nominal model of biped-model. The problem is kept
//! stage-wise ([`Ocp`], [`StageSpec`], [`StageLinearization`]): each stage has
//! its own contact phase, impact flag, reference and exact Jacobians
//! `A_j = ∂x_{j+1}/∂x_j`, `B_j = ∂x_{j+1}/∂τ` (from the analytic derivatives of
//! the dynamics, differentiated through RK4 and the impact map).
//!
//! Backends implement [`OptimizerBackend`]: `sqp` (multiple shooting, clarabel
//! QPs), `slsqp` (NLopt, single shooting; behind the `slsqp` cargo feature
//! because NLopt is built with CMake). [`NmpcController`] builds each tick's
//! problem from a reference ([`HorizonReference`]), warm-starts the iterate
//! and always returns a safe, finite, limited torque.
//!
//! Torque reference: the seed's eq. (5) penalizes the absolute torque, which
//! with a short horizon makes a slow fall optimal (holding the robot up needs
//! about 40 N m); [`TorqueReference`] offers `Zero` (the paper),
//! `GravityCompensation` and `InverseDynamics` of the reference (minimum norm
//! in DSP), the recommended default.
//!
//! Layout: the problem ([`ocp`], [`settings`]), the trait ([`backend`]), the
//! SQP shared by `sqp` and `riccati` ([`sqp`]), its QP subsolvers ([`qp`]),
//! NLopt ([`slsqp`]), building a backend from its settings ([`build`]) and
//! the controller ([`controller`]).
//!
//! Architecture invariant: only the clarabel subsolvers (`qp/clarabel*.rs`)
//! import clarabel and only [`slsqp`] imports nlopt; the Riccati subsolver
//! uses nalgebra only; nothing here reads files.

pub mod backend;
pub mod build;
pub mod controller;
pub mod ocp;
pub mod qp;
pub mod settings;
pub mod slsqp;
pub mod sqp;

pub use ocp::prediction;
pub use qp::clarabel_condensed as condensed;
pub use qp::riccati_ipm as riccati;

pub use backend::{
    Iterate, OptimizerBackend, PhaseTimes, SolveError, SolveReport, SolveStatus, Violation,
};
pub use build::BackendSettings;
pub use controller::{
    torque_reference, ControlOutput, ControllerError, HorizonReference, NmpcController,
    Preparation, RefPoint, TickInput,
};
pub use ocp::{
    Ocp, OcpInstance, StageInstance, StageLinearization, StageSpec, OCP_SCHEMA, OCP_SCHEMA_V1,
};
pub use qp::riccati_ipm::RiccatiBackend;
pub use settings::{
    ContactConstraints, CopGroup, FrictionGroup, HorizonSettings, IntegratorMethod,
    IntegratorSettings, Limits, NmpcSettings, NormalForceGroup, SettingsError, Softness,
    TorqueReference, WeightMatrix, Weights,
};
pub use slsqp::SlsqpSettings;
pub use sqp::{QpForm, SqpBackend, SqpMode, SqpSettings};

pub use biped_model::{Mat5, Vec5};

/// State vector `x = (θ, θ̇)`.
pub type Vec10 = nalgebra::SVector<f64, 10>;
/// 10×10 matrix (state Jacobian).
pub type Mat10 = nalgebra::SMatrix<f64, 10, 10>;
/// 10×5 matrix (input Jacobian).
pub type Mat10x5 = nalgebra::SMatrix<f64, 10, 5>;
