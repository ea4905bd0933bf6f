//! [`SolveRecord`]: the JSON form of one solve's (or evaluation's) result,
//! schema `biped-nmpc/solve/1` (docs/ocp-schema.md): what `cargo xtask solve
//! --json` prints and what `biped_nmpc.Ocp.solve` returns, one type for both
//! so that their keys and values cannot drift apart.
//!
//! ```text
//! cost                  Ocp::cost at the returned iterate (soft groups priced at their best slack)
//! max_violation         largest hard-constraint violation (SolveReport::max_violation)
//! rollout_cost          Ocp::cost of a fresh single-shooting rollout of the returned torques
//! rollout_max_violation Ocp::violations of that rollout
//! ```
//!
//! Non-finite figures are written as `null` (`Option`). Unlike the rest of
//! `ocp/`, this file sits above `backend.rs`: it reads a [`SolveReport`] and
//! an [`Iterate`].

use super::prediction::PredictionWorkspace;
use super::{Ocp, Violation};
use crate::backend::{Iterate, SolveReport};
use crate::{Vec10, Vec5};
use serde::{Deserialize, Serialize};

/// Schema tag of a [`SolveRecord`].
pub const SOLVE_SCHEMA: &str = "biped-nmpc/solve/1";

/// Phase times of a solve [ms].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TimesMs {
    /// Linearization (stage evaluations with sensitivities).
    pub linearize: f64,
    /// QP subproblems.
    pub qp: f64,
    /// Line search.
    pub line_search: f64,
    /// The whole solve.
    pub total: f64,
}

/// One solve's (or evaluation's) result, `biped-nmpc/solve/1`. The field
/// order is the key order of the JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolveRecord {
    /// [`SOLVE_SCHEMA`].
    pub schema: String,
    /// Backend name (`sqp`, ..., or `evaluate` for an evaluation).
    pub backend: String,
    /// Where the solve started (`cold`, `initial_guess`, ...).
    pub start: String,
    /// Time of the tick [s].
    pub t0: f64,
    /// Prediction horizon.
    pub np: usize,
    /// Control horizon.
    pub nc: usize,
    /// `SolveStatus::as_str`, or `evaluated` / `rollout_failed`.
    pub status: String,
    /// Objective at the returned iterate (`null` when not finite).
    pub cost: Option<f64>,
    /// Outer iterations.
    pub iterations: usize,
    /// QP interior-point iterations.
    pub qp_iterations: usize,
    /// Stage evaluations.
    pub function_evals: usize,
    /// Wall time of the solve [ms].
    pub solve_time_ms: f64,
    /// Per-phase times [ms].
    pub times_ms: TimesMs,
    /// Largest hard-constraint violation (`null` when not finite).
    pub max_violation: Option<f64>,
    /// Scaled KKT residual (`null` when not available).
    pub kkt_residual: Option<f64>,
    /// The worst violations by name, largest first.
    pub worst_violations: Vec<Violation>,
    /// Largest slack of the soft groups (0 when all are hard).
    pub max_slack: f64,
    /// The largest slacks by name.
    pub worst_slacks: Vec<Violation>,
    /// Cost of the single-shooting rollout of `tau`.
    pub rollout_cost: Option<f64>,
    /// Largest hard-constraint violation of that rollout.
    pub rollout_max_violation: Option<f64>,
    /// The `Nc` torques [N m].
    pub tau: Vec<[f64; 5]>,
    /// The predicted states `x_1..x_Np` of the iterate.
    pub x: Vec<[f64; 10]>,
}

/// `Some(v)` when `v` is finite.
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

impl SolveRecord {
    /// The record of report `r` of `backend` on `ocp`, started from
    /// `start`, with `status` (the report's, or `evaluated`...), the
    /// iterate's torques and states, and the rollout figures
    /// ([`SolveRecord::rollout_check`]).
    pub fn new(
        ocp: &Ocp,
        backend: &str,
        start: &str,
        status: &str,
        r: &SolveReport,
        it: &Iterate,
        rollout: (Option<f64>, Option<f64>),
    ) -> Self {
        Self {
            schema: SOLVE_SCHEMA.into(),
            backend: backend.into(),
            start: start.into(),
            t0: ocp.t0,
            np: ocp.np(),
            nc: ocp.nc(),
            status: status.into(),
            cost: finite(r.cost),
            iterations: r.iterations,
            qp_iterations: r.qp_iterations,
            function_evals: r.function_evals,
            solve_time_ms: r.solve_time * 1e3,
            times_ms: TimesMs {
                linearize: r.times.linearize * 1e3,
                qp: r.times.qp * 1e3,
                line_search: r.times.line_search * 1e3,
                total: r.times.total * 1e3,
            },
            max_violation: finite(r.max_violation),
            kkt_residual: finite(r.kkt_residual),
            worst_violations: r.worst_violations.clone(),
            max_slack: r.max_slack,
            worst_slacks: r.worst_slacks.clone(),
            rollout_cost: rollout.0,
            rollout_max_violation: rollout.1,
            tau: it.u.iter().map(|u| std::array::from_fn(|k| u[k])).collect(),
            x: it.x.iter().map(|x| std::array::from_fn(|k| x[k])).collect(),
        }
    }

    /// `(cost, largest hard violation)` of a fresh single-shooting rollout
    /// of the torques `u` from `x0` (the figures to compare with any other
    /// solver), each `None` when not finite, both when `u` is not `Nc`
    /// torques or the rollout fails.
    pub fn rollout_check(
        ocp: &Ocp,
        ws: &mut PredictionWorkspace,
        u: &[Vec5],
    ) -> (Option<f64>, Option<f64>) {
        let mut xs = vec![Vec10::zeros(); ocp.np()];
        if u.len() == ocp.nc() && ocp.rollout(ws, u, &mut xs).is_ok() {
            let (v, _) = ocp.violations(u, &xs, None);
            (finite(ocp.cost(u, &xs)), finite(v))
        } else {
            (None, None)
        }
    }
}
