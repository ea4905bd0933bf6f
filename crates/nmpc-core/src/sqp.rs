//! `sqp`: an IPOPT-like SQP in multiple-shooting form whose QP subproblems are
//! solved by clarabel.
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
//! is solved as a sparse conic problem. A soft group `k` ([`Ocp::q_soft`])
//! adds one slack column `ξ_{j,k}` (absolute, not a step) per node, relaxes
//! that group's rows to `±(RΔθ_j)_k − ξ_{j,k} ≤ b`, adds `ξ ≥ 0`, and puts
//! `l1 ξ + l2 ξ²` into the objective; the NLP's slack is always the excess
//! itself, so the iterate carries no slacks. The Hessian is Gauss–Newton, which is
//! the *exact* Hessian of the (quadratic) objective and drops only the
//! curvature of the dynamics constraints: `P = blkdiag(2W1, 2W2 ⊕ 0) + εI`
//! with a small regularization `ε` so that P stays positive definite. The
//! clarabel solver is built once, at the first QP, and then updated in place
//! (`update_P/q/A/b`; presolve and zero-dropping off so every update is
//! accepted). Clarabel's interior point has no warm start; the SQP iterate is
//! warm-started instead (the caller shifts it between ticks).
//!
//! Exact shortcut (`qp_equality_shortcut`, as the `riccati` backend): the
//! equality-constrained QP (dynamics rows only) is solved first by a second
//! clarabel instance; with no cone constraints clarabel's initial point (one
//! refined KKT solve) already meets its tolerances, so this costs about one
//! factorization. If that step satisfies every inequality row it is the
//! solution of the full QP (convexity; the inequality multipliers are zero)
//! and the full QP is skipped; otherwise the full QP is solved. On the
//! walking problem the limits are usually inactive.
//!
//! Globalization: a backtracking line search on the exact L1 merit
//! `φ(z) = f(z) + μ (‖d‖₁ + ‖hard bound violations‖₁)` with `μ` above the
//! largest multiplier of those rows (Armijo condition on the directional
//! derivative `∇fᵀΔz − μ ·infeasibility`); `f` includes the soft-limit
//! penalty at the excess, whose model decrease is bounded by convexity as
//! `P_QP(ξ) − P(z)`.
//!
//! Termination, as IPOPT: primal infeasibility (largest defect or hard bound
//! violation) ≤ `tol_primal`, scaled stationarity `‖∇f + ∇cᵀy‖∞ / s_d ≤ tol_dual`
//! with `s_d = max(100, ‖y‖₁/m)/100` (over all rows but `ξ ≥ 0`, whose
//! multiplier is eliminated from the ξ-stationarity), and complementarity
//! ≤ `tol_compl`.
//! The real-time-iteration mode takes `rti_steps` full SQP steps per tick.

use crate::backend::{
    all_finite, cold_start, Iterate, OptimizerBackend, PhaseTimes, SolveError, SolveReport,
    SolveStatus,
};
use crate::ocp::prediction::{split, PredictionWorkspace};
use crate::ocp::{Ocp, StageLinearization};
use crate::settings::problem::{check_positive, invalid, SettingsError};
use crate::{Vec10, Vec5};
use biped_model::{relative_angles, Mat5};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use serde::{Deserialize, Serialize};
use std::time::Instant;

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

/// The sparse multiple-shooting QP in clarabel's form, with a fixed pattern.
///
/// Variables `(Δτ_0..Δτ_{Nc−1}, Δx_1..Δx_Np, ξ)`, where `ξ` (absolute, not a
/// step: the NLP slack is always the violation itself) holds `ns` slacks per
/// node for the `ns` soft groups, node-major. Rows `[dynamics 10Np | q upper
/// 5Np | q lower 5Np | τ upper 5Nc | τ lower 5Nc | ξ ≥ 0 ns·Np]`; a soft
/// group's q rows read `±RΔθ − ξ ≤ b`.
struct MsQp {
    np: usize,
    nc: usize,
    /// soft groups as (k, l1, l2)
    soft: Vec<(usize, f64, f64)>,
    p: CscMatrix<f64>,
    a: CscMatrix<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    solver: Option<DefaultSolver<f64>>,
    /// (W1, W2) that `p` was filled with.
    weights: (Mat5, Mat5),
    /// The dynamics rows of `a` only (the equality-constrained QP).
    a_eq: CscMatrix<f64>,
    /// The dynamics rows of `b`.
    b_eq: Vec<f64>,
    /// clarabel solver of the equality-constrained QP.
    eq_solver: Option<DefaultSolver<f64>>,
}

/// Solve the QP `(P, q, A, b)` with the cached clarabel `solver`: update its
/// data in place, or build it on first use (the pattern is fixed).
#[allow(clippy::ptr_arg)] // clarabel's update_q/update_b take sized vectors
fn run_clarabel<'s>(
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

/// `R` as (row, col, value) entries.
const R_ENTRIES: [(usize, usize, f64); 9] = [
    (0, 0, 1.0),
    (1, 0, 1.0),
    (1, 1, -1.0),
    (2, 1, 1.0),
    (2, 2, -1.0),
    (3, 2, 1.0),
    (3, 3, 1.0),
    (4, 3, 1.0),
    (4, 4, -1.0),
];

impl MsQp {
    fn n(np: usize, nc: usize, ns: usize) -> usize {
        5 * nc + 10 * np + ns * np
    }
    fn m(np: usize, nc: usize, ns: usize) -> usize {
        20 * np + 10 * nc + ns * np
    }

    fn new(ocp: &Ocp, reg: f64) -> Self {
        let (np, nc, ns) = (ocp.np(), ocp.nc(), ocp.n_soft());
        let n = Self::n(np, nc, ns);
        let m = Self::m(np, nc, ns);
        let mut qp = MsQp {
            np,
            nc,
            soft: ocp.soft_groups().collect(),
            p: CscMatrix::new(n, n, vec![0; n + 1], vec![], vec![]),
            a: CscMatrix::new(m, n, vec![0; n + 1], vec![], vec![]),
            q: vec![0.0; n],
            b: vec![0.0; m],
            cones: vec![
                SupportedConeT::ZeroConeT(10 * np),
                SupportedConeT::NonnegativeConeT(10 * np + 10 * nc + ns * np),
            ],
            solver: None,
            weights: (ocp.w1, ocp.w2),
            a_eq: CscMatrix::new(10 * np + ns * np, n, vec![0; n + 1], vec![], vec![]),
            b_eq: vec![0.0; 10 * np + ns * np],
            eq_solver: None,
        };
        qp.fill_p(ocp, reg);
        qp
    }

    /// Upper triangle of P (pattern and values).
    fn fill_p(&mut self, ocp: &Ocp, reg: f64) {
        self.weights = (ocp.w1, ocp.w2);
        let p = &mut self.p;
        p.colptr.clear();
        p.rowval.clear();
        p.nzval.clear();
        p.colptr.push(0);
        for i in 0..self.nc {
            for c in 0..5 {
                for r in 0..=c {
                    p.rowval.push(5 * i + r);
                    p.nzval
                        .push(2.0 * ocp.w1[(r, c)] + if r == c { reg } else { 0.0 });
                }
                p.colptr.push(p.rowval.len());
            }
        }
        let off = 5 * self.nc;
        for j in 0..self.np {
            for c in 0..10 {
                if c < 5 {
                    for r in 0..=c {
                        p.rowval.push(off + 10 * j + r);
                        p.nzval
                            .push(2.0 * ocp.w2[(r, c)] + if r == c { reg } else { 0.0 });
                    }
                } else {
                    p.rowval.push(off + 10 * j + c);
                    p.nzval.push(reg.max(1e-12));
                }
                p.colptr.push(p.rowval.len());
            }
        }
        let off_s = off + 10 * self.np;
        let ns = self.soft.len();
        for j in 0..self.np {
            for (g, &(_, _, l2)) in self.soft.iter().enumerate() {
                p.rowval.push(off_s + ns * j + g);
                p.nzval.push(2.0 * l2 + reg.max(1e-12));
                p.colptr.push(p.rowval.len());
            }
        }
    }

    /// Constraint matrix A (pattern and values) from the stage linearizations.
    fn fill_a(&mut self, ocp: &Ocp, lin: &[StageLinearization]) {
        let (np, nc) = (self.np, self.nc);
        let a = &mut self.a;
        a.colptr.clear();
        a.rowval.clear();
        a.nzval.clear();
        a.colptr.push(0);
        let (q_u, q_l, t_u, t_l) = (10 * np, 15 * np, 20 * np, 20 * np + 5 * nc);
        for i in 0..nc {
            let stages = if i + 1 < nc { i..i + 1 } else { i..np };
            for c in 0..5 {
                for j in stages.clone() {
                    debug_assert_eq!(ocp.input_index(j), i);
                    for r in 0..10 {
                        a.rowval.push(10 * j + r);
                        a.nzval.push(-lin[j].b[(r, c)]);
                    }
                }
                a.rowval.push(t_u + 5 * i + c);
                a.nzval.push(1.0);
                a.rowval.push(t_l + 5 * i + c);
                a.nzval.push(-1.0);
                a.colptr.push(a.rowval.len());
            }
        }
        for node in 1..=np {
            for c in 0..10 {
                a.rowval.push(10 * (node - 1) + c);
                a.nzval.push(1.0);
                if node < np {
                    for r in 0..10 {
                        a.rowval.push(10 * node + r);
                        a.nzval.push(-lin[node].a[(r, c)]);
                    }
                }
                if c < 5 {
                    for &(k, col, v) in R_ENTRIES.iter().filter(|e| e.1 == c) {
                        let _ = col;
                        a.rowval.push(q_u + 5 * (node - 1) + k);
                        a.nzval.push(v);
                    }
                    for &(k, _, v) in R_ENTRIES.iter().filter(|e| e.1 == c) {
                        a.rowval.push(q_l + 5 * (node - 1) + k);
                        a.nzval.push(-v);
                    }
                }
                a.colptr.push(a.rowval.len());
            }
        }
        let ns = self.soft.len();
        let s_rows = 20 * np + 10 * nc;
        for node in 1..=np {
            for (g, &(k, _, _)) in self.soft.iter().enumerate() {
                a.rowval.push(q_u + 5 * (node - 1) + k);
                a.nzval.push(-1.0);
                a.rowval.push(q_l + 5 * (node - 1) + k);
                a.nzval.push(-1.0);
                a.rowval.push(s_rows + ns * (node - 1) + g);
                a.nzval.push(-1.0);
                a.colptr.push(a.rowval.len());
            }
        }
    }

    /// Linear term q and right-hand side b.
    fn fill_vectors(&mut self, ocp: &Ocp, u: &[Vec5], x: &[Vec10], gaps: &[Vec10]) {
        let (np, nc) = (self.np, self.nc);
        for i in 0..nc {
            let g = (ocp.w1 * (u[i] - ocp.tau_ref[i])) * 2.0;
            for c in 0..5 {
                self.q[5 * i + c] = g[c];
                self.b[20 * np + 5 * i + c] = ocp.tau_max[c] - u[i][c];
                self.b[20 * np + 5 * nc + 5 * i + c] = u[i][c] - ocp.tau_min[c];
            }
        }
        let off = 5 * nc;
        for j in 0..np {
            let (th, _) = split(&x[j]);
            let g = (ocp.w2 * (th - ocp.stages[j].theta_ref)) * 2.0;
            let q = relative_angles(&th);
            for c in 0..10 {
                self.q[off + 10 * j + c] = if c < 5 { g[c] } else { 0.0 };
                self.b[10 * j + c] = gaps[j][c];
            }
            for k in 0..5 {
                self.b[10 * np + 5 * j + k] = ocp.q_max[k] - q[k];
                self.b[15 * np + 5 * j + k] = q[k] - ocp.q_min[k];
            }
        }
        let ns = self.soft.len();
        let (off_s, s_rows) = (off + 10 * np, 20 * np + 10 * nc);
        for j in 0..np {
            for (g, &(_, l1, _)) in self.soft.iter().enumerate() {
                self.q[off_s + ns * j + g] = l1;
                self.b[s_rows + ns * j + g] = 0.0;
            }
        }
    }

    /// Solve; returns clarabel's status and iteration count.
    fn solve(&mut self, s: &SqpSettings) -> Result<(SolverStatus, u32), String> {
        let solver = run_clarabel(
            &mut self.solver,
            (&self.p, &self.q, &self.a, &self.b),
            &self.cones,
            s,
        )?;
        Ok((solver.solution.status, solver.solution.iterations))
    }

    /// Solve the equality-constrained QP (dynamics rows of `a` only, after
    /// `fill_a`/`fill_vectors`, and the slacks of soft groups pinned to
    /// `ξ = 0` by extra equality rows); returns clarabel's iteration count.
    fn solve_eq(&mut self, s: &SqpSettings) -> Result<u32, String> {
        let me = 10 * self.np;
        let off_s = 5 * self.nc + 10 * self.np;
        let (a, ae) = (&self.a, &mut self.a_eq);
        ae.colptr.clear();
        ae.rowval.clear();
        ae.nzval.clear();
        ae.colptr.push(0);
        for c in 0..a.n {
            for k in a.colptr[c]..a.colptr[c + 1] {
                if a.rowval[k] < me {
                    ae.rowval.push(a.rowval[k]);
                    ae.nzval.push(a.nzval[k]);
                }
            }
            if c >= off_s {
                ae.rowval.push(me + c - off_s);
                ae.nzval.push(1.0);
            }
            ae.colptr.push(ae.rowval.len());
        }
        self.b_eq[..me].copy_from_slice(&self.b[..me]);
        self.b_eq[me..].fill(0.0);
        let solver = run_clarabel(
            &mut self.eq_solver,
            (&self.p, &self.q, &self.a_eq, &self.b_eq),
            &[SupportedConeT::ZeroConeT(self.b_eq.len())],
            s,
        )?;
        Ok(solver.solution.iterations)
    }

    /// Whether `dz` satisfies every inequality row of the full QP, with the
    /// slacks (pinned in the equality QP) taken as exactly 0.
    fn inequalities_hold(&self, dz: &[f64], r: &mut Vec<f64>) -> bool {
        let me = 10 * self.np;
        let (a, m) = (&self.a, self.b.len());
        r.clear();
        r.resize(m - me, 0.0);
        for c in 0..(5 * self.nc + 10 * self.np) {
            for k in a.colptr[c]..a.colptr[c + 1] {
                if a.rowval[k] >= me {
                    r[a.rowval[k] - me] += a.nzval[k] * dz[c];
                }
            }
        }
        r.iter().zip(&self.b[me..]).all(|(v, b)| *v <= *b)
    }
}

/// A QP subproblem solver of the SQP: given the stage linearizations, the
/// defects and the iterate, return the step `(Δτ, Δx)`, the slacks `ξ` of the
/// soft groups, and the multipliers of every QP row in the layout
/// `[dynamics 10Np | q upper 5Np | q lower 5Np | τ upper 5Nc | τ lower 5Nc |
/// ξ ≥ 0 ns·Np]` (clarabel's sign convention: `∇f + Aᵀy = 0`, inequality
/// multipliers ≥ 0). A soft group's q rows read `±RΔθ − ξ ≤ b`.
pub trait QpSubsolver {
    /// Short name of the backend that uses this subsolver.
    fn backend_name(&self) -> &'static str;
    /// Does this subsolver handle soft limits ([`Ocp::q_soft`])? Default no:
    /// the SQP then refuses a problem with soft groups.
    fn supports_soft(&self) -> bool {
        false
    }
    /// Prepare for a problem of this size and these weights.
    fn ensure(&mut self, ocp: &Ocp, settings: &SqpSettings);
    /// Solve one QP.
    fn solve_qp(
        &mut self,
        ocp: &Ocp,
        lin: &[StageLinearization],
        gaps: &[Vec10],
        u: &[Vec5],
        x: &[Vec10],
        settings: &SqpSettings,
        step: &mut QpStep,
    ) -> QpOutcome;
    /// Real-time-iteration preparation: everything of the next QP that does
    /// not depend on the initial state (for the Riccati solver: the data and
    /// the factorization). Default: nothing.
    fn prepare_qp(
        &mut self,
        _ocp: &Ocp,
        _lin: &[StageLinearization],
        _gaps: &[Vec10],
        _u: &[Vec5],
        _x: &[Vec10],
        _settings: &SqpSettings,
    ) -> bool {
        false
    }
    /// Feedback after [`QpSubsolver::prepare_qp`]: only the defect of stage 0
    /// (which carries the new initial state) changed. Default: a full solve.
    fn solve_prepared(
        &mut self,
        ocp: &Ocp,
        lin: &[StageLinearization],
        gaps: &[Vec10],
        u: &[Vec5],
        x: &[Vec10],
        settings: &SqpSettings,
        step: &mut QpStep,
    ) -> QpOutcome {
        self.solve_qp(ocp, lin, gaps, u, x, settings, step)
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

/// `(Δτ, Δx, ξ)` of a solution vector `z` of the sparse QP.
fn write_step(ocp: &Ocp, z: &[f64], step: &mut QpStep) {
    let nc = ocp.nc();
    step.du.resize(nc, Vec5::zeros());
    step.dx.resize(ocp.np(), Vec10::zeros());
    for i in 0..nc {
        step.du[i] = Vec5::from_fn(|c, _| z[5 * i + c]);
    }
    for j in 0..ocp.np() {
        step.dx[j] = Vec10::from_fn(|c, _| z[5 * nc + 10 * j + c]);
    }
    step.xi.clear();
    step.xi.extend_from_slice(&z[5 * nc + 10 * ocp.np()..]);
}

/// The clarabel QP subsolver (sparse multiple-shooting form).
#[derive(Default)]
pub struct ClarabelQp {
    qp: Option<MsQp>,
    iters: usize,
    /// inequality-row values of the equality-QP step (scratch)
    rows: Vec<f64>,
}

impl QpSubsolver for ClarabelQp {
    fn backend_name(&self) -> &'static str {
        "sqp"
    }

    fn supports_soft(&self) -> bool {
        true
    }

    fn ensure(&mut self, ocp: &Ocp, settings: &SqpSettings) {
        let rebuild = match &self.qp {
            Some(q) => {
                q.np != ocp.np()
                    || q.nc != ocp.nc()
                    || !q.soft.iter().copied().eq(ocp.soft_groups())
            }
            None => true,
        };
        if rebuild {
            self.qp = Some(MsQp::new(ocp, settings.regularization));
        } else if let Some(qp) = &mut self.qp {
            // weights may change between instances: refresh P in place, but
            // only then (not every tick)
            if qp.weights != (ocp.w1, ocp.w2) {
                qp.fill_p(ocp, settings.regularization);
                if let Some(sv) = &mut qp.solver {
                    if sv.update_P(&qp.p).is_err() {
                        qp.solver = None;
                    }
                }
                if let Some(sv) = &mut qp.eq_solver {
                    if sv.update_P(&qp.p).is_err() {
                        qp.eq_solver = None;
                    }
                }
            }
        }
    }

    fn solve_qp(
        &mut self,
        ocp: &Ocp,
        lin: &[StageLinearization],
        gaps: &[Vec10],
        u: &[Vec5],
        x: &[Vec10],
        s: &SqpSettings,
        step: &mut QpStep,
    ) -> QpOutcome {
        let qp = self.qp.as_mut().expect("ensure() before solve_qp()");
        qp.fill_vectors(ocp, u, x, gaps);
        qp.fill_a(ocp, lin);
        self.iters = 0;
        if s.qp_equality_shortcut {
            match qp.solve_eq(s) {
                Ok(it) => {
                    self.iters = it as usize;
                    let sol = &qp.eq_solver.as_ref().expect("solver").solution;
                    // only a fully solved QP (not clarabel's AlmostSolved)
                    if sol.status == SolverStatus::Solved
                        && clarabel_outcome(sol).is_ok()
                        && qp.inequalities_hold(&sol.x, &mut self.rows)
                    {
                        // the full QP's solution: its inequality multipliers
                        // are zero, except those of `ξ ≥ 0`, which balance
                        // the L1 penalty at ξ = 0 (stationarity in ξ: y = l1)
                        write_step(ocp, &sol.x, step);
                        step.xi.fill(0.0);
                        step.y.clear();
                        step.y.extend_from_slice(&sol.z[..10 * ocp.np()]);
                        step.y.resize(qp.b.len(), 0.0);
                        let (ns, s_rows) = (qp.soft.len(), 20 * qp.np + 10 * qp.nc);
                        for j in 0..qp.np {
                            for (g, &(_, l1, _)) in qp.soft.iter().enumerate() {
                                step.y[s_rows + ns * j + g] = l1;
                            }
                        }
                        return QpOutcome::Solved;
                    }
                }
                Err(_) => qp.eq_solver = None,
            }
        }
        let it = match qp.solve(s) {
            Ok((_, it)) => it,
            Err(e) => return QpOutcome::Failed(e),
        };
        self.iters += it as usize;
        let sol = &qp.solver.as_ref().expect("solver").solution;
        let outcome = match clarabel_outcome(sol) {
            Ok(o) => o,
            Err(o) => return o,
        };
        write_step(ocp, &sol.x, step);
        step.y.clear();
        step.y.extend_from_slice(&sol.z);
        outcome
    }

    fn last_iterations(&self) -> usize {
        self.iters
    }

    fn reset(&mut self) {
        if let Some(q) = &mut self.qp {
            q.solver = None;
            q.eq_solver = None;
        }
    }
}

/// The SQP outer loop (linearization, convergence test, line search, RTI),
/// generic over the QP subsolver.
pub struct SqpCore<Q: QpSubsolver> {
    settings: SqpSettings,
    qp: Q,
    ws: Option<PredictionWorkspace>,
    lin: Vec<StageLinearization>,
    gaps: Vec<Vec10>,
    trial_u: Vec<Vec5>,
    trial_x: Vec<Vec10>,
    trial_gaps: Vec<Vec10>,
    step: QpStep,
    /// multipliers of all QP rows (dynamics, q bounds, τ bounds, ξ ≥ 0)
    y: Vec<f64>,
    y_valid: bool,
    merit_mu: f64,
    /// RTI preparation done for this predicted initial state (time it took, evaluations)
    prepared: Option<(Vec10, f64, usize, bool)>,
}

/// The `sqp` backend: the SQP with clarabel QPs.
pub type SqpBackend = SqpCore<ClarabelQp>;

impl SqpBackend {
    /// A backend with these settings (validated by the caller's settings).
    pub fn new(settings: SqpSettings) -> Self {
        SqpCore::with_subsolver(settings, ClarabelQp::default())
    }
}

impl<Q: QpSubsolver> SqpCore<Q> {
    /// An SQP with an explicit QP subsolver.
    pub fn with_subsolver(settings: SqpSettings, qp: Q) -> Self {
        Self {
            settings,
            qp,
            ws: None,
            lin: Vec::new(),
            gaps: Vec::new(),
            trial_u: Vec::new(),
            trial_x: Vec::new(),
            trial_gaps: Vec::new(),
            step: QpStep::default(),
            y: Vec::new(),
            y_valid: false,
            merit_mu: 0.0,
            prepared: None,
        }
    }

    /// Settings.
    pub fn settings(&self) -> &SqpSettings {
        &self.settings
    }

    fn ensure_workspace(&mut self, ocp: &Ocp) {
        let (np, nc) = (ocp.np(), ocp.nc());
        let m = MsQp::m(np, nc, ocp.n_soft());
        if self.lin.len() != np || self.trial_u.len() != nc || self.y.len() != m {
            self.lin = vec![StageLinearization::default(); np];
            self.gaps = vec![Vec10::zeros(); np];
            self.trial_u = vec![Vec5::zeros(); nc];
            self.trial_x = vec![Vec10::zeros(); np];
            self.trial_gaps = vec![Vec10::zeros(); np];
            self.y = vec![0.0; m];
            self.y_valid = false;
            // a preparation made for another problem shape is void
            self.prepared = None;
        }
        self.qp.ensure(ocp, &self.settings);
        if self.ws.is_none() {
            self.ws = Some(PredictionWorkspace::new(&ocp.model));
        }
    }
}

/// Scaled stationarity, complementarity of the multipliers `y` at the
/// linearization point, and the max bound violation.
fn kkt_measures(
    ocp: &Ocp,
    u: &[Vec5],
    x: &[Vec10],
    lin: &[StageLinearization],
    y: &[f64],
) -> (f64, f64) {
    let (np, nc) = (ocp.np(), ocp.nc());
    let (q_u, q_l, t_u, t_l) = (10 * np, 15 * np, 20 * np, 20 * np + 5 * nc);
    let yd = |j: usize| Vec10::from_fn(|r, _| y[10 * j + r]);
    let mut res: f64 = 0.0;
    for i in 0..nc {
        let mut g = (ocp.w1 * (u[i] - ocp.tau_ref[i])) * 2.0;
        for j in 0..np {
            if ocp.input_index(j) == i {
                g -= lin[j].b.transpose() * yd(j);
            }
        }
        for c in 0..5 {
            g[c] += y[t_u + 5 * i + c] - y[t_l + 5 * i + c];
        }
        res = res.max(g.amax());
    }
    for node in 1..=np {
        let j = node - 1;
        let (th, _) = split(&x[j]);
        let mut g = Vec10::zeros();
        let gt = (ocp.w2 * (th - ocp.stages[j].theta_ref)) * 2.0;
        g.fixed_rows_mut::<5>(0).copy_from(&gt);
        g += yd(j);
        if node < np {
            g -= lin[node].a.transpose() * yd(node);
        }
        for &(k, c, v) in R_ENTRIES.iter() {
            g[c] += v * (y[q_u + 5 * j + k] - y[q_l + 5 * j + k]);
        }
        res = res.max(g.amax());
    }
    // IPOPT's scaling s_d over the multipliers, without those of `ξ ≥ 0`
    // (eliminated below; they equal l1 wherever a soft limit is inactive and
    // would loosen the tolerances by the penalty's size)
    let y_rows = &y[..20 * np + 10 * nc];
    let m = y_rows.len().max(1) as f64;
    let y1: f64 = y_rows.iter().map(|v| v.abs()).sum();
    let sd = (100.0f64).max(y1 / m) / 100.0;
    // per node: soft groups' stationarity in ξ, l1 + 2 l2 ξ − y_up − y_lo −
    // y_ξ = 0 with y_ξ ≥ 0, y_ξ ξ = 0, at the best slack ξ = excess(q). The
    // multiplier y_ξ of `ξ ≥ 0` is eliminated (its best value is max(0, rest)
    // when ξ = 0 and 0 when ξ > 0): an interior point leaves `ξ ≥ 0` rows
    // that are weakly active (l1 = 0, ξ = 0) with y_ξ ≈ ξ ≈ √μ, which must
    // not read as a dual residual. Then complementarity y_i · slack_i of the
    // q rows (relaxed by ξ for soft groups) and of the torque rows.
    let mut compl: f64 = 0.0;
    for j in 0..np {
        let q = relative_angles(&split(&x[j]).0);
        let mut xi = [0.0f64; 5];
        for (k, l1, l2) in ocp.soft_groups() {
            xi[k] = ocp.q_excess(k, q[k]);
            let rest = l1 + 2.0 * l2 * xi[k] - y[q_u + 5 * j + k] - y[q_l + 5 * j + k];
            let r = if xi[k] > 0.0 {
                rest.abs()
            } else {
                (-rest).max(0.0)
            };
            res = res.max(r);
        }
        for k in 0..5 {
            compl = compl.max((y[q_u + 5 * j + k] * (ocp.q_max[k] + xi[k] - q[k]).max(0.0)).abs());
            compl = compl.max((y[q_l + 5 * j + k] * (q[k] - ocp.q_min[k] + xi[k]).max(0.0)).abs());
        }
    }
    for i in 0..nc {
        for c in 0..5 {
            compl = compl.max((y[t_u + 5 * i + c] * (ocp.tau_max[c] - u[i][c]).max(0.0)).abs());
            compl = compl.max((y[t_l + 5 * i + c] * (u[i][c] - ocp.tau_min[c]).max(0.0)).abs());
        }
    }
    (res / sd, compl / sd)
}

/// L1 infeasibility: defects and bound violations (hard limits only; the
/// soft groups' excess is a slack, priced in the objective).
fn infeasibility_l1(ocp: &Ocp, u: &[Vec5], x: &[Vec10], gaps: &[Vec10]) -> f64 {
    let mut s = 0.0;
    for g in gaps {
        s += g.iter().map(|v| v.abs()).sum::<f64>();
    }
    for ui in u {
        for k in 0..5 {
            s += (ui[k] - ocp.tau_max[k]).max(0.0) + (ocp.tau_min[k] - ui[k]).max(0.0);
        }
    }
    for xj in x {
        let (th, _) = split(xj);
        let q = relative_angles(&th);
        for k in (0..5).filter(|&k| ocp.is_hard(k)) {
            s += (q[k] - ocp.q_max[k]).max(0.0) + (ocp.q_min[k] - q[k]).max(0.0);
        }
    }
    s
}

/// Penalty `Σ l1 ξ + l2 ξ²` of the QP's slacks (layout of [`QpStep::xi`]).
fn qp_slack_penalty(ocp: &Ocp, xi: &[f64]) -> f64 {
    let ns = ocp.n_soft();
    if ns == 0 {
        return 0.0;
    }
    let mut c = 0.0;
    for row in xi.chunks(ns) {
        for (g, (_, l1, l2)) in ocp.soft_groups().enumerate() {
            let v = row[g].max(0.0);
            c += l1 * v + l2 * v * v;
        }
    }
    c
}

/// Largest multiplier of the rows the merit's infeasibility measures:
/// dynamics, hard q limits, torque limits (the soft rows always hold).
fn merit_multiplier(ocp: &Ocp, y: &[f64]) -> f64 {
    let (np, nc) = (ocp.np(), ocp.nc());
    let mut m = y[..10 * np]
        .iter()
        .chain(&y[20 * np..20 * np + 10 * nc])
        .fold(0.0f64, |m, v| m.max(v.abs()));
    for j in 0..np {
        for k in (0..5).filter(|&k| ocp.is_hard(k)) {
            m = m
                .max(y[10 * np + 5 * j + k].abs())
                .max(y[15 * np + 5 * j + k].abs());
        }
    }
    m
}

/// `∇f(z)ᵀ Δz` of the objective.
fn grad_dot_step(ocp: &Ocp, u: &[Vec5], x: &[Vec10], du: &[Vec5], dx: &[Vec10]) -> f64 {
    let mut g = 0.0;
    for i in 0..u.len() {
        g += ((ocp.w1 * (u[i] - ocp.tau_ref[i])) * 2.0).dot(&du[i]);
    }
    for j in 0..x.len() {
        let (th, _) = split(&x[j]);
        let (dth, _) = split(&dx[j]);
        g += ((ocp.w2 * (th - ocp.stages[j].theta_ref)) * 2.0).dot(&dth);
    }
    g
}

impl<Q: QpSubsolver> OptimizerBackend for SqpCore<Q> {
    fn name(&self) -> &'static str {
        self.qp.backend_name()
    }

    fn prepare(&mut self, ocp: &Ocp, it: &mut Iterate) -> Result<bool, SolveError> {
        self.prepared = None;
        if self.settings.mode != SqpMode::RealTimeIteration {
            return Ok(false);
        }
        let t = Instant::now();
        ocp.check().map_err(SolveError::InvalidProblem)?;
        self.ensure_workspace(ocp);
        let np = ocp.np();
        let ws = self.ws.as_mut().expect("workspace");
        if !it.fits(ocp)
            || !it.u.iter().all(|u| u.iter().all(|v| v.is_finite()))
            || !all_finite(&it.x)
        {
            cold_start(ocp, ws, it);
            self.y_valid = false;
        }
        let mut xprev = ocp.x0;
        for j in 0..np {
            let u = it.u[ocp.input_index(j)];
            if ocp
                .linearize_stage(ws, j, &xprev, &u, &mut self.lin[j])
                .is_err()
            {
                return Ok(false);
            }
            self.gaps[j] = self.lin[j].x_next - it.x[j];
            xprev = it.x[j];
        }
        if !all_finite(&self.gaps) {
            return Ok(false);
        }
        let s = self.settings.clone();
        let qp_ready = self
            .qp
            .prepare_qp(ocp, &self.lin, &self.gaps, &it.u, &it.x, &s);
        self.prepared = Some((ocp.x0, t.elapsed().as_secs_f64(), np, qp_ready));
        Ok(true)
    }

    fn supports_preparation(&self) -> bool {
        self.settings.mode == SqpMode::RealTimeIteration
    }

    fn discard_preparation(&mut self) {
        self.prepared = None;
    }

    fn reset(&mut self) {
        self.prepared = None;
        self.y_valid = false;
        self.merit_mu = 0.0;
        self.qp.reset();
    }

    fn solve(&mut self, ocp: &Ocp, it: &mut Iterate) -> Result<SolveReport, SolveError> {
        let t_start = Instant::now();
        ocp.check().map_err(SolveError::InvalidProblem)?;
        if ocp.has_soft() && !self.qp.supports_soft() {
            return Err(SolveError::InvalidProblem(format!(
                "this QP form of `{}` does not support soft limits (limits.q_soft)",
                self.qp.backend_name()
            )));
        }
        self.ensure_workspace(ocp);
        let s = self.settings.clone();
        let (np, nc) = (ocp.np(), ocp.nc());
        let mut times = PhaseTimes::default();
        let mut report = SolveReport::new(SolveStatus::MaxIterations);
        let ws = self.ws.as_mut().expect("workspace");
        if !it.fits(ocp)
            || !it.u.iter().all(|u| u.iter().all(|v| v.is_finite()))
            || !all_finite(&it.x)
        {
            cold_start(ocp, ws, it);
            self.y_valid = false;
        } else if it.lambda_dyn.len() == np && self.y_valid {
            // shifted dynamics multipliers from the caller's iterate
            for j in 0..np {
                for r in 0..10 {
                    self.y[10 * j + r] = it.lambda_dyn[j][r];
                }
            }
        }
        let max_iter = match s.mode {
            SqpMode::Converged => s.max_iter,
            SqpMode::RealTimeIteration => s.rti_steps.min(s.max_iter),
        };
        let mut status: Option<SolveStatus> = None;
        let mut kkt = f64::NAN;
        let mut evals = 0usize;
        let mut iterations = 0usize;
        let mut qp_iters = 0usize;
        let mut linearized_at_current = false;
        let mut prepared = self
            .prepared
            .take()
            .filter(|_| s.mode == SqpMode::RealTimeIteration);
        if let Some((_, t_prep, ev, _)) = prepared {
            times.preparation = t_prep;
            evals += ev;
        }
        for iter in 0..max_iter {
            if t_start.elapsed().as_secs_f64() > s.time_limit {
                status = Some(SolveStatus::TimeLimit);
                break;
            }
            let mut use_prepared = false;
            if let Some((x0p, _, _, qp_ready)) = prepared.take() {
                // feedback: the linearization was made at the predicted x̄0;
                // the measured x0 enters through stage 0's defect, to first
                // order: d_0 += A_0 (x0 − x̄0)
                let e0 = ocp.x0 - x0p;
                let corr = self.lin[0].a * e0;
                self.lin[0].x_next += corr;
                self.gaps[0] += corr;
                linearized_at_current = true;
                use_prepared = qp_ready;
            } else {
                // ---- linearize
                let tl = Instant::now();
                let mut xprev = ocp.x0;
                let mut fail = false;
                for j in 0..np {
                    let u = it.u[ocp.input_index(j)];
                    if ocp
                        .linearize_stage(ws, j, &xprev, &u, &mut self.lin[j])
                        .is_err()
                    {
                        fail = true;
                        break;
                    }
                    self.gaps[j] = self.lin[j].x_next - it.x[j];
                    xprev = it.x[j];
                }
                evals += np;
                times.linearize += tl.elapsed().as_secs_f64();
                linearized_at_current = true;
                if fail || !all_finite(&self.gaps) {
                    status = Some(SolveStatus::NumericalFailure);
                    break;
                }
            }
            // ---- convergence test with the current multipliers
            let max_viol = ocp.max_violation(&it.u, &it.x, Some(&self.gaps));
            if self.y_valid {
                let (dual, compl) = kkt_measures(ocp, &it.u, &it.x, &self.lin, &self.y);
                kkt = dual;
                if max_viol <= s.tol_primal && dual <= s.tol_dual && compl <= s.tol_compl {
                    status = Some(SolveStatus::Converged);
                    break;
                }
            }
            // ---- QP
            let tq = Instant::now();
            let outcome = if use_prepared {
                self.qp
                    .solve_prepared(ocp, &self.lin, &self.gaps, &it.u, &it.x, &s, &mut self.step)
            } else {
                self.qp
                    .solve_qp(ocp, &self.lin, &self.gaps, &it.u, &it.x, &s, &mut self.step)
            };
            times.qp += tq.elapsed().as_secs_f64();
            qp_iters += self.qp.last_iterations();
            iterations = iter + 1;
            match outcome {
                QpOutcome::Solved | QpOutcome::Inexact => {}
                QpOutcome::Infeasible => {
                    status = Some(SolveStatus::Infeasible);
                    break;
                }
                QpOutcome::Failed(_) => {
                    status = Some(SolveStatus::NumericalFailure);
                    break;
                }
            }
            let step = &self.step;
            if !step.du.iter().all(|v| v.iter().all(|a| a.is_finite()))
                || !all_finite(&step.dx)
                || !step.y.iter().all(|v| v.is_finite())
            {
                status = Some(SolveStatus::NumericalFailure);
                break;
            }
            // ---- line search on the L1 merit
            let tls = Instant::now();
            let du = |i: usize| step.du[i];
            let dx = |j: usize| step.dx[j];
            let mut alpha = 1.0;
            if s.mode == SqpMode::Converged {
                let ymax = merit_multiplier(ocp, &step.y);
                self.merit_mu = self.merit_mu.max(1.1 * ymax + 1e-3);
                let mu = self.merit_mu;
                let f0 = ocp.cost(&it.u, &it.x);
                let inf0 = infeasibility_l1(ocp, &it.u, &it.x, &self.gaps);
                let phi0 = f0 + mu * inf0;
                // the soft penalty is convex along the step and the QP's
                // slacks bound the excess at the full step, so
                // P(α) ≤ P(0) + α (P_qp − P(0)): a valid model decrease
                let pen_step = if ocp.has_soft() {
                    qp_slack_penalty(ocp, &step.xi) - ocp.slack_penalty(&it.x)
                } else {
                    0.0
                };
                let grad_dz = grad_dot_step(ocp, &it.u, &it.x, &step.du, &step.dx) + pen_step;
                let dphi = grad_dz - mu * inf0;
                loop {
                    for i in 0..nc {
                        self.trial_u[i] = it.u[i] + du(i) * alpha;
                    }
                    for j in 0..np {
                        self.trial_x[j] = it.x[j] + dx(j) * alpha;
                    }
                    let mut ok = true;
                    let mut xp = ocp.x0;
                    for j in 0..np {
                        match ocp.stage(ws, j, &xp, &self.trial_u[ocp.input_index(j)]) {
                            Ok(xn) => self.trial_gaps[j] = xn - self.trial_x[j],
                            Err(_) => {
                                ok = false;
                                break;
                            }
                        }
                        xp = self.trial_x[j];
                    }
                    evals += np;
                    if ok && all_finite(&self.trial_gaps) {
                        let f = ocp.cost(&self.trial_u, &self.trial_x);
                        let inf =
                            infeasibility_l1(ocp, &self.trial_u, &self.trial_x, &self.trial_gaps);
                        let phi = f + mu * inf;
                        if phi <= phi0 + s.armijo * alpha * dphi.min(0.0) || alpha <= s.min_step {
                            break;
                        }
                    } else if alpha <= s.min_step {
                        break;
                    }
                    alpha *= 0.5;
                }
            }
            times.line_search += tls.elapsed().as_secs_f64();
            for i in 0..nc {
                it.u[i] += du(i) * alpha;
            }
            for j in 0..np {
                it.x[j] += dx(j) * alpha;
            }
            linearized_at_current = false;
            for (yv, zv) in self.y.iter_mut().zip(&step.y) {
                *yv = if self.y_valid {
                    (1.0 - alpha) * *yv + alpha * zv
                } else {
                    *zv
                };
            }
            self.y_valid = true;
            if s.mode == SqpMode::RealTimeIteration && iter + 1 >= max_iter {
                status = Some(SolveStatus::RealTimeIteration);
            }
        }
        let status = status.unwrap_or(SolveStatus::MaxIterations);
        // ---- report at the returned iterate
        let gaps_ok = linearized_at_current;
        let (max_viol, worst) = if gaps_ok {
            ocp.violations(&it.u, &it.x, Some(&self.gaps))
        } else if status == SolveStatus::RealTimeIteration {
            // after a full RTI step the linearized defects are zero; the true
            // defects are measured by the next tick's linearization
            ocp.violations(&it.u, &it.x, None)
        } else {
            // evaluate the defects at the final iterate
            let mut xp = ocp.x0;
            for j in 0..np {
                match ocp.stage(ws, j, &xp, &it.u[ocp.input_index(j)]) {
                    Ok(xn) => self.gaps[j] = xn - it.x[j],
                    Err(_) => self.gaps[j] = Vec10::repeat(f64::NAN),
                }
                xp = it.x[j];
            }
            evals += np;
            ocp.violations(&it.u, &it.x, Some(&self.gaps))
        };
        for j in 0..np {
            it.lambda_dyn.resize(np, Vec10::zeros());
            it.lambda_dyn[j] = Vec10::from_fn(|r, _| self.y[10 * j + r]);
        }
        let cost = ocp.cost(&it.u, &it.x);
        let mut status = status;
        if !cost.is_finite() || !max_viol.is_finite() {
            status = SolveStatus::NumericalFailure;
        }
        if status == SolveStatus::NumericalFailure || status == SolveStatus::Infeasible {
            // never let a failure stick to the next tick
            self.y_valid = false;
            self.merit_mu = 0.0;
        }
        times.total = t_start.elapsed().as_secs_f64();
        times.feedback = times.total;
        report.status = status;
        report.iterations = iterations;
        report.qp_iterations = qp_iters;
        report.cost = cost;
        report.max_violation = max_viol;
        report.kkt_residual = kkt;
        report.solve_time = times.total;
        report.function_evals = evals;
        report.times = times;
        report.worst_violations = worst;
        if ocp.has_soft() {
            let (max_slack, worst_slacks) = ocp.slacks(&it.x);
            report.max_slack = max_slack;
            report.worst_slacks = worst_slacks;
        }
        Ok(report)
    }
}
