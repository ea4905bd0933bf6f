//! The clarabel glue shared by the clarabel subsolvers: solver settings
//! (presolve and zero-dropping off, so that in-place updates of a fixed
//! pattern are always accepted), building or updating a cached solver, and
//! the map from clarabel's status to a [`QpOutcome`].

use super::QpOutcome;
use crate::sqp::settings::SqpSettings;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// Solve the QP `(P, q, A, b)` with the cached clarabel `solver`: update its
/// data in place, or build it on first use (the pattern is fixed).
#[allow(clippy::ptr_arg)] // clarabel's update_q/update_b take sized vectors
pub(crate) fn run_clarabel<'s>(
    solver: &'s mut Option<DefaultSolver<f64>>,
    (p, q, a, b): (&CscMatrix<f64>, &Vec<f64>, &CscMatrix<f64>, &Vec<f64>),
    cones: &[SupportedConeT<f64>],
    s: &SqpSettings,
) -> Result<&'s DefaultSolver<f64>, String> {
    if let Some(sv) = solver {
        sv.update_q(q)
            .map_err(|e| format!("clarabel update_q: {e:?}"))?;
        sv.update_b(b)
            .map_err(|e| format!("clarabel update_b: {e:?}"))?;
        sv.update_A(a)
            .map_err(|e| format!("clarabel update_A: {e:?}"))?;
    } else {
        let sv = DefaultSolver::new(p, q, a, b, cones, clarabel_settings(s))
            .map_err(|e| format!("clarabel setup: {e:?}"))?;
        *solver = Some(sv);
    }
    let sv = solver.as_mut().expect("solver built above");
    sv.solve();
    Ok(sv)
}

/// clarabel settings of every SQP QP: presolve and zero-dropping off so that
/// in-place data updates are always accepted.
pub(crate) fn clarabel_settings(s: &SqpSettings) -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_iter(s.qp_max_iter)
        .tol_feas(s.qp_tol)
        .tol_gap_abs(s.qp_tol)
        .tol_gap_rel(s.qp_tol)
        .iterative_refinement_enable(s.qp_iterative_refinement)
        .build()
        .expect("static clarabel settings are valid")
}

/// Map a clarabel solution to a QP outcome; `Err` when the solution must not
/// be used (infeasible, failed, or non-finite).
pub(crate) fn clarabel_outcome(
    sol: &clarabel::solver::DefaultSolution<f64>,
) -> Result<QpOutcome, QpOutcome> {
    let outcome = match sol.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => QpOutcome::Solved,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            return Err(QpOutcome::Infeasible)
        }
        SolverStatus::MaxIterations
        | SolverStatus::MaxTime
        | SolverStatus::InsufficientProgress => QpOutcome::Inexact,
        other => return Err(QpOutcome::Failed(format!("clarabel status {other:?}"))),
    };
    if !sol.x.iter().all(|v| v.is_finite()) || !sol.z.iter().all(|v| v.is_finite()) {
        return Err(QpOutcome::Failed("non-finite QP solution".into()));
    }
    Ok(outcome)
}
