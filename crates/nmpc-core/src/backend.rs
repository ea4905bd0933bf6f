//! The `OptimizerBackend` trait and the types every backend shares:
//! caller-owned iterate (warm start, and its cold start), report and status.
//! It imports no backend: choosing and building one is [`crate::build`].

use crate::ocp::prediction::PredictionWorkspace;
use crate::ocp::Ocp;
use crate::{Vec10, Vec5};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Outcome of a solve that ran to an end (an `Ok` report).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[non_exhaustive]
pub enum SolveStatus {
    /// Primal and dual residuals below tolerance.
    Converged,
    /// Real-time iteration: the configured number of SQP steps was taken
    /// (the residuals are reported but not required to be small).
    RealTimeIteration,
    /// The iteration cap was hit; the best iterate is returned.
    MaxIterations,
    /// The wall-time budget was hit; the best iterate is returned.
    TimeLimit,
    /// The (linearized) constraints cannot be satisfied.
    Infeasible,
    /// The solver failed numerically (non-finite values, failed factorization,
    /// no progress); the iterate is not to be trusted.
    NumericalFailure,
}

impl SolveStatus {
    /// Whether the returned iterate may be applied to the plant.
    pub fn is_usable(self) -> bool {
        matches!(
            self,
            SolveStatus::Converged
                | SolveStatus::RealTimeIteration
                | SolveStatus::MaxIterations
                | SolveStatus::TimeLimit
        )
    }

    /// Lower-case name used in logs.
    pub fn as_str(self) -> &'static str {
        match self {
            SolveStatus::Converged => "converged",
            SolveStatus::RealTimeIteration => "rti",
            SolveStatus::MaxIterations => "max_iterations",
            SolveStatus::TimeLimit => "time_limit",
            SolveStatus::Infeasible => "infeasible",
            SolveStatus::NumericalFailure => "numerical_failure",
        }
    }

    /// Every status, in declaration order.
    pub const ALL: [SolveStatus; 6] = [
        SolveStatus::Converged,
        SolveStatus::RealTimeIteration,
        SolveStatus::MaxIterations,
        SolveStatus::TimeLimit,
        SolveStatus::Infeasible,
        SolveStatus::NumericalFailure,
    ];

    /// The status whose log name ([`SolveStatus::as_str`]) is `name`.
    pub fn from_name(name: &str) -> Option<SolveStatus> {
        Self::ALL.into_iter().find(|x| x.as_str() == name)
    }
}

#[cfg(test)]
mod status_tests {
    use super::SolveStatus;

    /// `ALL` lists every variant (the match makes a new one a compile
    /// error here), and every log name reads back to its status.
    #[test]
    fn every_status_name_reads_back() {
        for s in SolveStatus::ALL {
            match s {
                SolveStatus::Converged
                | SolveStatus::RealTimeIteration
                | SolveStatus::MaxIterations
                | SolveStatus::TimeLimit
                | SolveStatus::Infeasible
                | SolveStatus::NumericalFailure => {}
            }
            assert_eq!(SolveStatus::from_name(s.as_str()), Some(s));
        }
        let names: std::collections::HashSet<_> =
            SolveStatus::ALL.iter().map(|s| s.as_str()).collect();
        assert_eq!(names.len(), SolveStatus::ALL.len());
        assert_eq!(SolveStatus::from_name("Converged"), None);
    }
}

/// The lower-case log name ([`SolveStatus::as_str`]).
impl std::fmt::Display for SolveStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A failure that stops a solve before it can report (invalid input, a
/// backend that is not compiled in, dimension mismatch).
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SolveError {
    /// The problem or the iterate is malformed.
    #[error("invalid problem: {0}")]
    InvalidProblem(String),
    /// The backend is not available in this build.
    #[error("backend `{name}` is not built: {hint}")]
    NotBuilt {
        /// Backend name.
        name: &'static str,
        /// How to enable it.
        hint: &'static str,
    },
    /// A numerical failure before any usable iterate existed.
    #[error("numerical failure: {0}")]
    Numerical(String),
}

/// Time spent in each phase of a solve [s] (thread CPU time is not used:
/// wall-clock `Instant`, so steal shows; see docs/benchmarks.md).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseTimes {
    /// Rollouts and stage linearizations (model, RK4, sensitivities).
    pub linearize: f64,
    /// QP (or NLP subproblem) solves, including matrix assembly.
    pub qp: f64,
    /// Merit-function line search (trial rollouts).
    pub line_search: f64,
    /// The whole `solve` call.
    pub total: f64,
    /// Real-time iteration: time of the preparation phase done before the
    /// state was known (`prepare`), not included in `total` (0 if none).
    pub preparation: f64,
    /// Real-time iteration: time from the measured state to the torque
    /// (the `solve` call after `prepare`; equals `total`).
    pub feedback: f64,
}

pub use crate::ocp::Violation;

/// What a solve reports (the same meaning for every backend).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolveReport {
    /// Outcome.
    pub status: SolveStatus,
    /// Outer iterations (SQP steps, or NLopt objective evaluations for SLSQP).
    pub iterations: usize,
    /// QP interior-point iterations summed over the solve (0 if not applicable).
    pub qp_iterations: usize,
    /// Objective value of the returned iterate.
    pub cost: f64,
    /// Largest violation of any hard constraint (torque limits, hard
    /// relative-angle limits and, for multiple shooting, dynamics continuity)
    /// at the returned iterate; soft limits are reported as slacks
    /// (`max_slack`).
    pub max_violation: f64,
    /// Scaled KKT stationarity residual of the returned iterate (NaN if not available).
    pub kkt_residual: f64,
    /// Wall time of the solve [s].
    pub solve_time: f64,
    /// Model function evaluations (stage integrations, each with or without sensitivities).
    pub function_evals: usize,
    /// Per-phase times.
    pub times: PhaseTimes,
    /// The worst violations by name (at most 5), largest first.
    pub worst_violations: Vec<Violation>,
    /// Largest slack of the soft limits at the returned iterate (0 when
    /// there are none or none is used) [rad].
    pub max_slack: f64,
    /// The (up to five) largest slacks, by name (`q1 lower slack, stage 3`).
    pub worst_slacks: Vec<Violation>,
}

impl SolveReport {
    /// An empty report with a status.
    pub fn new(status: SolveStatus) -> Self {
        Self {
            status,
            iterations: 0,
            qp_iterations: 0,
            cost: f64::NAN,
            max_violation: f64::NAN,
            kkt_residual: f64::NAN,
            solve_time: 0.0,
            function_evals: 0,
            times: PhaseTimes::default(),
            worst_violations: Vec::new(),
            max_slack: 0.0,
            worst_slacks: Vec::new(),
        }
    }
}

/// The primal-dual iterate, owned by the caller and reused between ticks
/// (warm start). Backends read it as the initial guess and overwrite it with
/// their solution.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Iterate {
    /// Free torques τ_0..τ_{Nc−1} (actuator torques, labels of their interval).
    pub u: Vec<Vec5>,
    /// Predicted states x_1..x_Np (x = (θ, θ̇), labels of their node).
    pub x: Vec<Vec10>,
    /// Multipliers of the dynamics (length Np; zero if unknown).
    pub lambda_dyn: Vec<Vec10>,
    /// Whether `u` and `x` hold a previous solution.
    pub valid: bool,
}

impl Iterate {
    /// Whether the iterate fits the problem dimensions.
    pub fn fits(&self, ocp: &Ocp) -> bool {
        self.valid && self.u.len() == ocp.nc() && self.x.len() == ocp.np()
    }

    /// Shift by one control interval for the next tick: drop the first input
    /// and state, repeat the last ones. Multipliers shift the same way.
    pub fn shift(&mut self) {
        if !self.valid {
            return;
        }
        fn shift_vec<T: Copy>(v: &mut [T]) {
            if v.len() > 1 {
                v.rotate_left(1);
                let n = v.len();
                v[n - 1] = v[n - 2];
            }
        }
        shift_vec(&mut self.u);
        shift_vec(&mut self.x);
        shift_vec(&mut self.lambda_dyn);
    }

    /// Forget the iterate (after a failure, so it never sticks to later ticks).
    pub fn invalidate(&mut self) {
        self.valid = false;
    }
}

/// A pluggable optimizer: solves one [`Ocp`] from the caller's [`Iterate`].
///
/// Object-safe and f64-concrete. A backend owns its settings (immutable) and
/// its workspace (sized at first use, reused every tick). It never panics on
/// numerical trouble: non-convergence is a [`SolveStatus`] in an `Ok`
/// report, and a non-finite value never ends as `Converged`.
pub trait OptimizerBackend: Send {
    /// Short name (`"sqp"`, `"slsqp"`, `"riccati"`).
    fn name(&self) -> &'static str;

    /// Solve `ocp` starting from `iterate`, writing the solution back into it.
    ///
    /// # Errors
    /// [`SolveError`] for malformed input; everything else is a status.
    fn solve(&mut self, ocp: &Ocp, iterate: &mut Iterate) -> Result<SolveReport, SolveError>;

    /// Real-time-iteration preparation for the *predicted* initial state in
    /// `ocp.x0`: linearize (and factor) before the measurement arrives, so the
    /// next [`OptimizerBackend::solve`] on the same problem with the measured
    /// `x0` only runs the feedback phase. Returns whether anything was
    /// prepared (backends or modes without a split return `false`).
    ///
    /// # Errors
    /// As [`OptimizerBackend::solve`].
    fn prepare(&mut self, _ocp: &Ocp, _iterate: &mut Iterate) -> Result<bool, SolveError> {
        Ok(false)
    }

    /// Whether [`OptimizerBackend::prepare`] does anything (real-time iteration).
    fn supports_preparation(&self) -> bool {
        false
    }

    /// Forget a preparation that will not be used.
    fn discard_preparation(&mut self) {}

    /// Drop any internal state carried between solves (e.g. after a failure).
    fn reset(&mut self) {}
}

/// Whether every entry of every state is finite.
pub(crate) fn all_finite(v: &[Vec10]) -> bool {
    v.iter().all(|x| x.iter().all(|a| a.is_finite()))
}

/// Initialize an iterate that does not fit: torques = clipped reference,
/// states = rollout (or x0 repeated if the rollout fails).
pub(crate) fn cold_start(ocp: &Ocp, ws: &mut PredictionWorkspace, it: &mut Iterate) {
    it.u = ocp.tau_ref.iter().map(|t| ocp.clip_tau(t)).collect();
    it.x = vec![ocp.x0; ocp.np()];
    let mut xs = vec![Vec10::zeros(); ocp.np()];
    if ocp.rollout(ws, &it.u, &mut xs).is_ok() && all_finite(&xs) {
        it.x = xs;
    }
    it.lambda_dyn = vec![Vec10::zeros(); ocp.np()];
    it.valid = true;
}
