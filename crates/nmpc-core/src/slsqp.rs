//! `slsqp`: NLopt's SLSQP in single-shooting form, standing in for MATLAB's
//! fmincon (the seed paper's solver).
//!
//! Variables: the `Nc` torques, followed by one slack `ξ_{j,s}` per node
//! `j = 1..Np` and soft group `s` (the groups of `Ocp::soft_groups`, in
//! order of `k`), node-major: `z = (τ_0, …, τ_{Nc−1}, ξ_{1,·}, …, ξ_{Np,·})`,
//! `ns · Np` slacks in all (none when every limit is hard). The states are a
//! rollout of the prediction, `x_j(τ)`, and the gradients come from forward
//! sensitivities `S_{j+1} = A_j S_j + B_j E_{σ(j)}` built from the same exact
//! stage Jacobians as the other backends:
//!
//! ```text
//! min  f(τ, ξ) = Σ_i ‖τ_i − τ_ref,i‖²_W1 + Σ_j ‖θ_j(τ) − θ_d,j‖²_W2
//!              + Σ_{j,s} l1_s ξ_{j,s} + l2_s ξ_{j,s}²
//! s.t. (R θ_j(τ))_k − q_max,k − ξ_{j,s} ≤ 0
//!      q_min,k − (R θ_j(τ))_k − ξ_{j,s} ≤ 0    (one vector constraint, 10 Np rows;
//!                                              no ξ in the rows of a hard group k)
//!      τ_min ≤ τ ≤ τ_max,  ξ ≥ 0                (NLopt box bounds, ξ unbounded above)
//! ```
//!
//! where `s` is the slot of soft group `k`, with penalty weights `l1_s`, `l2_s`.
//! NLopt sees the slacks scaled, `η = ξ / 10⁻⁴`, so that SLSQP's initial
//! identity Hessian makes a slack step look costly next to a torque step;
//! unscaled, SLSQP stops early (its L1 merit function has no descent once
//! the QP trades slack against its penalty at weight `l1`). The slacks start
//! at 0, so that with an exact penalty SLSQP takes the steps of the hard
//! problem while the QP multipliers stay below `l1`.
//!
//! The returned `Iterate` holds the torques and their rollout only: at given
//! states the best slack is the excess, so the report's cost is `Ocp::cost`
//! and its slacks are `Ocp::slacks` at that rollout, as for `sqp`, and its
//! violations (`Ocp::violations`) exclude the soft groups.
//!
//! Callbacks never unwind across the FFI boundary: each body runs under
//! `catch_unwind`, and an error or panic is stored and turned into a status
//! after `optimize` returns (NLopt is then told to stop via a huge objective
//! and NaN-free values). A returned point that violates a hard limit is
//! replaced by the best point seen that meets them (status `max_iterations`),
//! or, when SLSQP stopped (converged or at the evaluation cap) without ever
//! evaluating one, reported `infeasible` (fail closed: not usable).
//!
//! Known cost of the binding: the nlopt crate boxes each vector constraint
//! and never frees the box (a few dozen bytes per `Nlopt` object, and this
//! backend builds one per solve, since the closures borrow the tick's
//! problem). SLSQP is the reference backend for comparisons, not for long
//! real-time runs.

use crate::backend::SolveError;
use crate::settings::problem::{check_positive, invalid, SettingsError};
use serde::{Deserialize, Serialize};

/// Settings of the `slsqp` backend. Every field has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlsqpSettings {
    /// Cap on objective evaluations, ≥ 1. Default 500.
    pub max_eval: u32,
    /// Wall-time budget per solve [s], > 0. Default 5.0.
    pub time_limit: f64,
    /// Relative tolerance on the objective. Default 1e-10.
    pub ftol_rel: f64,
    /// Relative tolerance on the torques. Default 1e-8.
    pub xtol_rel: f64,
    /// Tolerance of each inequality constraint [rad]. Default 1e-8.
    pub constraint_tol: f64,
}

impl Default for SlsqpSettings {
    fn default() -> Self {
        Self {
            max_eval: 500,
            time_limit: 5.0,
            ftol_rel: 1e-10,
            xtol_rel: 1e-8,
            constraint_tol: 1e-8,
        }
    }
}

impl SlsqpSettings {
    /// Validate.
    ///
    /// # Errors
    /// Names the bad field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        if self.max_eval < 1 {
            return Err(invalid("solver.max_eval", "must be at least 1"));
        }
        check_positive("solver.time_limit", self.time_limit)?;
        check_positive("solver.ftol_rel", self.ftol_rel)?;
        check_positive("solver.xtol_rel", self.xtol_rel)?;
        check_positive("solver.constraint_tol", self.constraint_tol)
    }
}

/// Whether the NLopt backend is compiled into this build.
pub const BUILT: bool = cfg!(feature = "slsqp");

/// How to enable the backend when it is not built.
pub const ENABLE_HINT: &str = "install CMake (`apt-get install -y cmake`) and run with the \
    `slsqp` feature, e.g. `cargo xtask-nlopt walk --backend slsqp`";

#[cfg(not(feature = "slsqp"))]
pub(crate) fn build(
    _s: SlsqpSettings,
) -> Result<Box<dyn crate::backend::OptimizerBackend>, SolveError> {
    Err(SolveError::NotBuilt {
        name: "slsqp",
        hint: ENABLE_HINT,
    })
}

#[cfg(feature = "slsqp")]
pub(crate) fn build(
    s: SlsqpSettings,
) -> Result<Box<dyn crate::backend::OptimizerBackend>, SolveError> {
    Ok(Box::new(imp::SlsqpBackend::new(s)))
}

#[cfg(feature = "slsqp")]
pub use imp::SlsqpBackend;

#[cfg(feature = "slsqp")]
mod imp {
    use super::SlsqpSettings;
    use crate::backend::{
        cold_start, Iterate, OptimizerBackend, PhaseTimes, SolveError, SolveReport, SolveStatus,
    };
    use crate::ocp::prediction::{split, PredictionWorkspace};
    use crate::ocp::{Ocp, StageLinearization};
    use crate::{Vec10, Vec5};
    use biped_model::{r_matrix, relative_angles};
    use nalgebra::DMatrix;
    use nlopt::{Algorithm, FailState, Nlopt, SuccessState, Target};
    use std::cell::RefCell;
    use std::panic::{catch_unwind, AssertUnwindSafe};
    use std::time::Instant;

    /// Largest hard-limit violation of a point counted as feasible when
    /// remembering the best point seen [rad or N m].
    const FEASIBLE: f64 = 1e-6;
    /// Largest hard-limit violation of the returned point before it is
    /// replaced by the best feasible one (or reported infeasible).
    const ACCEPT: f64 = 1e-5;
    /// Scale of the slack variables: NLopt sees `η = ξ / XI_SCALE`. SLSQP
    /// starts from an identity Hessian, which in `η` puts a curvature of
    /// `1 / XI_SCALE²` on `ξ`: the QP then prefers moving the torques to
    /// using a slack until the BFGS update has learnt otherwise. Unscaled
    /// (curvature 1, true curvature `2 l2`, often 0) the QP takes slack
    /// steps that make the L1 merit function's directional derivative
    /// vanish (its weight equals `l1` once a slack is used), and SLSQP stops
    /// early at non-optimal points ("positive directional derivative").
    /// On the knee fixture (tests/soft.rs) with exact penalties, 1e-4 takes
    /// the hard problem's steps exactly; 1e-3 stops 3.6e-6 (relative) above
    /// the optimum when every group is soft, 1e-2 and 1 far above it.
    const XI_SCALE: f64 = 1e-4;

    /// Shared evaluation cache: one rollout with sensitivities serves the
    /// objective and the constraints at the same torques. All buffers are
    /// allocated once per solve.
    pub(super) struct Eval<'a> {
        ocp: &'a Ocp,
        ws: PredictionWorkspace,
        /// Number of torque variables, `5 Nc` (the slacks follow them).
        nu: usize,
        /// Soft groups `(k, l1, l2)`, in order of `k`.
        soft: Vec<(usize, f64, f64)>,
        /// Slot of group `k` among the soft groups (`None` when hard).
        slot: [Option<usize>; 5],
        last_u: Vec<f64>,
        have: bool,
        u: Vec<Vec5>,
        x: Vec<Vec10>,
        lin: Vec<StageLinearization>,
        /// dθ_j/dU, 5 × 5Nc per node (zero past the inputs node j depends on).
        s_theta: Vec<DMatrix<f64>>,
        /// Forward sensitivity of the full state and its successor, 10 × 5Nc.
        s: DMatrix<f64>,
        sn: DMatrix<f64>,
        /// `R dθ_j/dU`, 5 × 5Nc.
        rs: DMatrix<f64>,
        evals: usize,
        error: Option<String>,
        /// Exact cost ([`Ocp::cost`]) and torques of the best point seen that
        /// meets the hard limits (`INFINITY` while none).
        best_f: f64,
        best_u: Vec<f64>,
        time_linearize: f64,
    }

    impl<'a> Eval<'a> {
        pub(super) fn new(ocp: &'a Ocp) -> Self {
            let (np, nc) = (ocp.np(), ocp.nc());
            let nu = 5 * nc;
            let soft: Vec<(usize, f64, f64)> = ocp.soft_groups().collect();
            let mut slot = [None; 5];
            for (s, &(k, _, _)) in soft.iter().enumerate() {
                slot[k] = Some(s);
            }
            Self {
                ocp,
                ws: PredictionWorkspace::new(&ocp.model),
                nu,
                soft,
                slot,
                last_u: vec![f64::NAN; nu],
                have: false,
                u: vec![Vec5::zeros(); nc],
                x: vec![Vec10::zeros(); np],
                lin: vec![StageLinearization::default(); np],
                s_theta: vec![DMatrix::zeros(5, nu); np],
                s: DMatrix::zeros(10, nu),
                sn: DMatrix::zeros(10, nu),
                rs: DMatrix::zeros(5, nu),
                evals: 0,
                error: None,
                best_f: f64::INFINITY,
                best_u: vec![f64::NAN; nu],
                time_linearize: 0.0,
            }
        }

        /// Number of torque columns node `j` depends on.
        #[inline]
        fn ncol(&self, j: usize) -> usize {
            5 * (self.ocp.input_index(j) + 1)
        }

        /// Roll out the torques `uflat` (the first `5 Nc` variables) with
        /// sensitivities, unless cached.
        fn ensure(&mut self, uflat: &[f64]) -> Result<(), String> {
            if self.have && self.last_u.as_slice() == uflat {
                return Ok(());
            }
            let t = Instant::now();
            self.have = false;
            if !uflat.iter().all(|v| v.is_finite()) {
                return Err("non-finite torque from SLSQP".into());
            }
            let ocp = self.ocp;
            let (np, nc) = (ocp.np(), ocp.nc());
            for i in 0..nc {
                self.u[i] = Vec5::from_fn(|c, _| uflat[5 * i + c]);
            }
            // forward sensitivities of the full state, 10 × 5Nc; the columns
            // of inputs not yet used are zero
            self.s.fill(0.0);
            self.sn.fill(0.0);
            let mut x = ocp.x0;
            for j in 0..np {
                let i = ocp.input_index(j);
                let ncol = 5 * (i + 1);
                ocp.linearize_stage(&mut self.ws, j, &x, &self.u[i], &mut self.lin[j])
                    .map_err(|e| format!("stage {j}: {e}"))?;
                let a = &self.lin[j].a;
                let b = &self.lin[j].b;
                // sn ← A s + B E_i (columns past ncol stay zero)
                for col in 0..ncol {
                    for r in 0..10 {
                        let mut v = 0.0;
                        for k in 0..10 {
                            v += a[(r, k)] * self.s[(k, col)];
                        }
                        self.sn[(r, col)] = v;
                    }
                }
                for c in 0..5 {
                    for r in 0..10 {
                        self.sn[(r, 5 * i + c)] += b[(r, c)];
                    }
                }
                std::mem::swap(&mut self.s, &mut self.sn);
                x = self.lin[j].x_next;
                if !x.iter().all(|v| v.is_finite()) {
                    return Err(format!("non-finite predicted state at stage {j}"));
                }
                self.x[j] = x;
                self.s_theta[j].copy_from(&self.s.rows(0, 5));
            }
            self.evals += np;
            self.last_u.copy_from_slice(uflat);
            self.have = true;
            self.time_linearize += t.elapsed().as_secs_f64();
            Ok(())
        }

        /// Slack of node `j` (0-based) and soft slot `s` in the variables `z`.
        #[inline]
        fn xi(&self, z: &[f64], j: usize, s: usize) -> f64 {
            XI_SCALE * z[self.nu + j * self.soft.len() + s]
        }

        pub(super) fn objective(
            &mut self,
            z: &[f64],
            grad: Option<&mut [f64]>,
        ) -> Result<f64, String> {
            let nu = self.nu;
            self.ensure(&z[..nu])?;
            let ocp = self.ocp;
            let ns = self.soft.len();
            let tracking = ocp.tracking_cost(&self.u, &self.x);
            let mut f = tracking;
            for j in 0..ocp.np() {
                for (s, &(_, l1, l2)) in self.soft.iter().enumerate() {
                    let v = self.xi(z, j, s);
                    f += l1 * v + l2 * v * v;
                }
            }
            if let Some(g) = grad {
                g.iter_mut().for_each(|v| *v = 0.0);
                for i in 0..ocp.nc() {
                    let gi = (ocp.w1 * (self.u[i] - ocp.tau_ref[i])) * 2.0;
                    for c in 0..5 {
                        g[5 * i + c] += gi[c];
                    }
                }
                for j in 0..ocp.np() {
                    let (th, _) = split(&self.x[j]);
                    let e = (ocp.w2 * (th - ocp.stages[j].theta_ref)) * 2.0;
                    let st = &self.s_theta[j];
                    for col in 0..self.ncol(j) {
                        let mut v = 0.0;
                        for k in 0..5 {
                            v += e[k] * st[(k, col)];
                        }
                        g[col] += v;
                    }
                    for (s, &(_, l1, l2)) in self.soft.iter().enumerate() {
                        g[nu + j * ns + s] = XI_SCALE * (l1 + 2.0 * l2 * self.xi(z, j, s));
                    }
                }
            }
            // remember the best point seen that meets the hard limits, by its
            // exact cost (penalty at the best slack, ≤ f where the soft rows hold)
            if ocp.max_violation(&self.u, &self.x, None) <= FEASIBLE {
                let exact = tracking + ocp.slack_penalty(&self.x);
                if exact.is_finite() && exact < self.best_f {
                    self.best_f = exact;
                    self.best_u.copy_from_slice(&z[..nu]);
                }
            }
            Ok(f)
        }

        pub(super) fn constraints(
            &mut self,
            out: &mut [f64],
            z: &[f64],
            grad: Option<&mut [f64]>,
        ) -> Result<(), String> {
            let nu = self.nu;
            self.ensure(&z[..nu])?;
            let ocp = self.ocp;
            let np = ocp.np();
            let ns = self.soft.len();
            for j in 0..np {
                let (th, _) = split(&self.x[j]);
                let q = relative_angles(&th);
                for k in 0..5 {
                    let xi = self.slot[k].map_or(0.0, |s| self.xi(z, j, s));
                    out[10 * j + k] = q[k] - ocp.q_max[k] - xi;
                    out[10 * j + 5 + k] = ocp.q_min[k] - q[k] - xi;
                }
            }
            if let Some(g) = grad {
                let n = z.len();
                let r = r_matrix();
                for j in 0..np {
                    let ncol = self.ncol(j);
                    let st = &self.s_theta[j];
                    for col in 0..ncol {
                        for k in 0..5 {
                            let mut v = 0.0;
                            for m in 0..5 {
                                v += r[(k, m)] * st[(m, col)];
                            }
                            self.rs[(k, col)] = v;
                        }
                    }
                    for k in 0..5 {
                        for (row, sign) in [(10 * j + k, 1.0), (10 * j + 5 + k, -1.0)] {
                            let gr = &mut g[row * n..(row + 1) * n];
                            for col in 0..ncol {
                                gr[col] = sign * self.rs[(k, col)];
                            }
                            gr[ncol..].iter_mut().for_each(|v| *v = 0.0);
                            if let Some(s) = self.slot[k] {
                                gr[nu + j * ns + s] = -XI_SCALE;
                            }
                        }
                    }
                }
            }
            Ok(())
        }
    }

    /// The `slsqp` backend.
    pub struct SlsqpBackend {
        settings: SlsqpSettings,
    }

    impl SlsqpBackend {
        /// A backend with these settings.
        pub fn new(settings: SlsqpSettings) -> Self {
            Self { settings }
        }
    }

    const PENALTY: f64 = 1e30;

    impl OptimizerBackend for SlsqpBackend {
        fn name(&self) -> &'static str {
            "slsqp"
        }

        fn solve(&mut self, ocp: &Ocp, it: &mut Iterate) -> Result<SolveReport, SolveError> {
            let t0 = Instant::now();
            ocp.check().map_err(SolveError::InvalidProblem)?;
            let (np, nc) = (ocp.np(), ocp.nc());
            let nu = 5 * nc;
            let ns = ocp.n_soft();
            // torques, then ns slacks per node (node-major)
            let n = nu + ns * np;
            if !it.fits(ocp) || !it.u.iter().all(|u| u.iter().all(|v| v.is_finite())) {
                let mut ws = PredictionWorkspace::new(&ocp.model);
                cold_start(ocp, &mut ws, it);
            }
            let cell = RefCell::new(Eval::new(ocp));
            let obj = |z: &[f64], g: Option<&mut [f64]>, c: &mut &RefCell<Eval>| -> f64 {
                let r = catch_unwind(AssertUnwindSafe(|| c.borrow_mut().objective(z, g)));
                match r {
                    Ok(Ok(f)) if f.is_finite() => f,
                    Ok(Ok(_)) => {
                        c.borrow_mut()
                            .error
                            .get_or_insert_with(|| "non-finite objective".into());
                        PENALTY
                    }
                    Ok(Err(e)) => {
                        c.borrow_mut().error.get_or_insert(e);
                        PENALTY
                    }
                    Err(_) => {
                        if let Ok(mut e) = c.try_borrow_mut() {
                            e.error.get_or_insert_with(|| "panic in objective".into());
                        }
                        PENALTY
                    }
                }
            };
            let mut opt = Nlopt::new(Algorithm::Slsqp, n, obj, Target::Minimize, &cell);
            let lb: Vec<f64> = (0..n)
                .map(|k| if k < nu { ocp.tau_min[k % 5] } else { 0.0 })
                .collect();
            let ub: Vec<f64> = (0..n)
                .map(|k| {
                    if k < nu {
                        ocp.tau_max[k % 5]
                    } else {
                        f64::INFINITY
                    }
                })
                .collect();
            let ok = opt.set_lower_bounds(&lb).is_ok()
                && opt.set_upper_bounds(&ub).is_ok()
                && opt.set_maxeval(self.settings.max_eval).is_ok()
                && opt.set_maxtime(self.settings.time_limit).is_ok()
                && opt.set_ftol_rel(self.settings.ftol_rel).is_ok()
                && opt.set_xtol_rel(self.settings.xtol_rel).is_ok();
            let cons =
                |out: &mut [f64], z: &[f64], g: Option<&mut [f64]>, c: &mut &RefCell<Eval>| {
                    let r =
                        catch_unwind(AssertUnwindSafe(|| c.borrow_mut().constraints(out, z, g)));
                    let failed = !matches!(r, Ok(Ok(())));
                    if failed {
                        if let Ok(mut e) = c.try_borrow_mut() {
                            e.error.get_or_insert_with(|| match r {
                                Ok(Err(m)) => m,
                                _ => "panic in constraints".into(),
                            });
                        }
                        out.iter_mut().for_each(|v| *v = PENALTY);
                    }
                };
            let tols = vec![self.settings.constraint_tol; 10 * np];
            let ok = ok
                && opt
                    .add_inequality_mconstraint(10 * np, cons, &cell, &tols)
                    .is_ok();
            if !ok {
                return Err(SolveError::InvalidProblem(
                    "NLopt rejected the problem setup".into(),
                ));
            }
            // contradictory bounds: NLopt would report invalid arguments
            let contradictory = ocp.has_contradictory_limits();
            let mut x: Vec<f64> = it.u.iter().flat_map(|u| u.iter().copied()).collect();
            x.resize(n, 0.0); // slacks
            for k in 0..n {
                x[k] = x[k].max(lb[k].min(ub[k])).min(ub[k].max(lb[k]));
            }
            // the slacks start at 0 (set by the resize above): with an exact
            // penalty, SLSQP then takes the steps of the hard problem for as long
            // as the QP multipliers stay below l1
            let result = if contradictory {
                Err((FailState::InvalidArgs, f64::NAN))
            } else {
                opt.optimize(&mut x)
            };
            drop(opt);
            let mut ev = cell.into_inner();
            let mut status = match result {
                Ok((SuccessState::MaxEvalReached, _)) => SolveStatus::MaxIterations,
                Ok((SuccessState::MaxTimeReached, _)) => SolveStatus::TimeLimit,
                Ok(_) => SolveStatus::Converged,
                Err((FailState::InvalidArgs, _)) if contradictory => SolveStatus::Infeasible,
                Err((FailState::RoundoffLimited, _)) => SolveStatus::MaxIterations,
                Err(_) => SolveStatus::NumericalFailure,
            };
            if ev.error.is_some() {
                status = SolveStatus::NumericalFailure;
            }
            let mut report = SolveReport::new(status);
            // evaluate the returned torques (their rollout defines the slacks)
            let mut evaluated = ev.ensure(&x[..nu]).is_ok();
            if evaluated && ocp.max_violation(&ev.u, &ev.x, None) > ACCEPT {
                // SLSQP stops "successfully" (or at the evaluation cap) at
                // infeasible points when the linearized constraints are
                // inconsistent: fall back to the best feasible point seen,
                // or fail closed when there was none
                if ev.best_f.is_finite() {
                    let b = std::mem::take(&mut ev.best_u);
                    evaluated = ev.ensure(&b).is_ok();
                    if matches!(status, SolveStatus::Converged) {
                        status = SolveStatus::MaxIterations;
                    }
                } else if matches!(status, SolveStatus::Converged | SolveStatus::MaxIterations) {
                    status = SolveStatus::Infeasible;
                }
            }
            if evaluated {
                let (viol, worst) = ocp.violations(&ev.u, &ev.x, None);
                it.u.clone_from(&ev.u);
                it.x.clone_from(&ev.x);
                it.lambda_dyn = vec![Vec10::zeros(); np];
                it.valid = true;
                report.cost = ocp.cost(&ev.u, &ev.x);
                report.max_violation = viol;
                report.worst_violations = worst;
                report.kkt_residual = f64::NAN;
                if ocp.has_soft() {
                    let (max_slack, worst_slacks) = ocp.slacks(&ev.x);
                    report.max_slack = max_slack;
                    report.worst_slacks = worst_slacks;
                }
                if !viol.is_finite() || !report.max_slack.is_finite() {
                    status = SolveStatus::NumericalFailure;
                }
            } else {
                status = SolveStatus::NumericalFailure;
            }
            if !report.cost.is_finite() {
                status = SolveStatus::NumericalFailure;
            }
            report.status = status;
            report.iterations = ev.evals / np.max(1);
            report.function_evals = ev.evals;
            let total = t0.elapsed().as_secs_f64();
            report.times = PhaseTimes {
                linearize: ev.time_linearize,
                qp: total - ev.time_linearize,
                line_search: 0.0,
                total,
                preparation: 0.0,
                feedback: total,
            };
            report.solve_time = total;
            Ok(report)
        }
    }
}

/// The analytic gradients of the objective and of the constraint rows,
/// including the slack columns, against central differences.
#[cfg(all(test, feature = "slsqp"))]
mod tests {
    use crate::ocp::{Ocp, OcpInstance};
    use crate::settings::problem::Softness;

    #[test]
    fn gradients_match_finite_differences() {
        let path = format!(
            "{}/tests/fixtures/tick_0050_knee_limit.json",
            env!("CARGO_MANIFEST_DIR")
        );
        let inst: OcpInstance =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let mut ocp = Ocp::from_instance(&inst).unwrap();
        ocp.q_soft[1] = Softness::Soft { l1: 2.0, l2: 5.0 };
        ocp.q_soft[4] = Softness::Soft { l1: 3.0, l2: 7.0 };
        let (np, nu, ns) = (ocp.np(), 5 * ocp.nc(), 2);
        let (n, m) = (nu + ns * np, 10 * np);
        // torques near the reference, slacks (scaled) of order 10 (ξ ~ 0.01)
        let mut z: Vec<f64> = (0..n)
            .map(|k| {
                if k < nu {
                    ocp.tau_ref[k / 5][k % 5] + 0.3 * (0.7 * k as f64).sin()
                } else {
                    10.0 * (1.3 * k as f64).cos().abs()
                }
            })
            .collect();
        let mut ev = super::imp::Eval::new(&ocp);
        let mut g = vec![0.0; n];
        ev.objective(&z, Some(&mut g)).unwrap();
        let mut jac = vec![0.0; m * n];
        let mut c = vec![0.0; m];
        ev.constraints(&mut c, &z, Some(&mut jac)).unwrap();
        let (mut cp, mut cm) = (vec![0.0; m], vec![0.0; m]);
        let (mut worst_g, mut worst_c) = (0.0f64, 0.0f64);
        for k in 0..n {
            let h = 1e-6;
            let old = z[k];
            z[k] = old + h;
            let fp = ev.objective(&z, None).unwrap();
            ev.constraints(&mut cp, &z, None).unwrap();
            z[k] = old - h;
            let fm = ev.objective(&z, None).unwrap();
            ev.constraints(&mut cm, &z, None).unwrap();
            z[k] = old;
            let fd = (fp - fm) / (2.0 * h);
            worst_g = worst_g.max((fd - g[k]).abs() / (1.0 + g[k].abs()));
            for i in 0..m {
                let fd = (cp[i] - cm[i]) / (2.0 * h);
                let a = jac[i * n + k];
                worst_c = worst_c.max((fd - a).abs() / (1.0 + a.abs()));
            }
        }
        assert!(worst_g < 1e-6, "objective gradient: rel err {worst_g:e}");
        assert!(worst_c < 1e-6, "constraint Jacobian: rel err {worst_c:e}");
    }
}
