//! `slsqp`: NLopt's SLSQP in single-shooting form, standing in for MATLAB's
//! fmincon (the seed paper's solver).
//!
//! Variables: the `Nc` torques only. The states are a rollout of the
//! prediction, `x_j(τ)`, and the gradients come from forward sensitivities
//! `S_{j+1} = A_j S_j + B_j E_{σ(j)}` built from the same exact stage
//! Jacobians as the other backends:
//!
//! ```text
//! min  f(τ) = Σ_i ‖τ_i − τ_ref,i‖²_W1 + Σ_j ‖θ_j(τ) − θ_d,j‖²_W2
//! s.t. R θ_j(τ) − q_max ≤ 0,  q_min − R θ_j(τ) ≤ 0   (one vector constraint, 10 Np rows)
//!      τ_min ≤ τ ≤ τ_max                              (NLopt box bounds)
//! ```
//!
//! Callbacks never unwind across the FFI boundary: each body runs under
//! `catch_unwind`, and an error or panic is stored and turned into a status
//! after `optimize` returns (NLopt is then told to stop via a huge objective
//! and NaN-free values).
//!
//! Known cost of the binding: the nlopt crate boxes each vector constraint
//! and never frees the box (a few dozen bytes per `Nlopt` object, and this
//! backend builds one per solve, since the closures borrow the tick's
//! problem). SLSQP is the reference backend for comparisons, not for long
//! real-time runs.

use crate::backend::{check_positive, SolveError};
use crate::settings::{invalid, SettingsError};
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
        Iterate, OptimizerBackend, PhaseTimes, SolveError, SolveReport, SolveStatus,
    };
    use crate::ocp::{Ocp, StageLinearization};
    use crate::prediction::{split, PredictionWorkspace};
    use crate::sqp::cold_start;
    use crate::{Vec10, Vec5};
    use biped_model::{r_matrix, relative_angles};
    use nalgebra::DMatrix;
    use nlopt::{Algorithm, FailState, Nlopt, SuccessState, Target};
    use std::cell::RefCell;
    use std::panic::{catch_unwind, AssertUnwindSafe};
    use std::time::Instant;

    /// Shared evaluation cache: one rollout with sensitivities serves the
    /// objective and the constraints at the same point.
    struct Eval<'a> {
        ocp: &'a Ocp,
        ws: PredictionWorkspace,
        last_u: Vec<f64>,
        have: bool,
        u: Vec<Vec5>,
        x: Vec<Vec10>,
        lin: Vec<StageLinearization>,
        /// dθ_j/dU, 5 × 5Nc per node.
        s_theta: Vec<DMatrix<f64>>,
        evals: usize,
        error: Option<String>,
        best: Option<(f64, Vec<f64>)>,
        time_linearize: f64,
    }

    impl<'a> Eval<'a> {
        fn new(ocp: &'a Ocp) -> Self {
            let (np, nc) = (ocp.np(), ocp.nc());
            Self {
                ocp,
                ws: PredictionWorkspace::new(&ocp.model),
                last_u: vec![f64::NAN; 5 * nc],
                have: false,
                u: vec![Vec5::zeros(); nc],
                x: vec![Vec10::zeros(); np],
                lin: vec![StageLinearization::default(); np],
                s_theta: vec![DMatrix::zeros(5, 5 * nc); np],
                evals: 0,
                error: None,
                best: None,
                time_linearize: 0.0,
            }
        }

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
            // forward sensitivities of the full state, 10 × 5Nc
            let mut s = DMatrix::<f64>::zeros(10, 5 * nc);
            let mut x = ocp.x0;
            for j in 0..np {
                let i = ocp.input_index(j);
                ocp.linearize_stage(&mut self.ws, j, &x, &self.u[i], &mut self.lin[j])
                    .map_err(|e| format!("stage {j}: {e}"))?;
                let a = &self.lin[j].a;
                let b = &self.lin[j].b;
                // s ← A s + B E_i
                let mut sn = DMatrix::<f64>::zeros(10, 5 * nc);
                for col in 0..5 * nc {
                    for r in 0..10 {
                        let mut v = 0.0;
                        for k in 0..10 {
                            v += a[(r, k)] * s[(k, col)];
                        }
                        sn[(r, col)] = v;
                    }
                }
                for c in 0..5 {
                    for r in 0..10 {
                        sn[(r, 5 * i + c)] += b[(r, c)];
                    }
                }
                s = sn;
                x = self.lin[j].x_next;
                if !x.iter().all(|v| v.is_finite()) {
                    return Err(format!("non-finite predicted state at stage {j}"));
                }
                self.x[j] = x;
                self.s_theta[j] = s.rows(0, 5).into_owned();
            }
            self.evals += np;
            self.last_u.copy_from_slice(uflat);
            self.have = true;
            self.time_linearize += t.elapsed().as_secs_f64();
            Ok(())
        }

        fn objective(&mut self, uflat: &[f64], grad: Option<&mut [f64]>) -> Result<f64, String> {
            self.ensure(uflat)?;
            let ocp = self.ocp;
            let f = ocp.cost(&self.u, &self.x);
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
                    for col in 0..g.len() {
                        let mut v = 0.0;
                        for k in 0..5 {
                            v += e[k] * st[(k, col)];
                        }
                        g[col] += v;
                    }
                }
            }
            // remember the best feasible point seen
            let (viol, _) = ocp.violations(&self.u, &self.x, None);
            if f.is_finite() && viol <= 1e-6 && self.best.as_ref().is_none_or(|(bf, _)| f < *bf) {
                self.best = Some((f, uflat.to_vec()));
            }
            Ok(f)
        }

        fn constraints(
            &mut self,
            out: &mut [f64],
            uflat: &[f64],
            grad: Option<&mut [f64]>,
        ) -> Result<(), String> {
            self.ensure(uflat)?;
            let ocp = self.ocp;
            let np = ocp.np();
            let n = uflat.len();
            let r = r_matrix();
            for j in 0..np {
                let (th, _) = split(&self.x[j]);
                let q = relative_angles(&th);
                for k in 0..5 {
                    out[10 * j + k] = q[k] - ocp.q_max[k];
                    out[10 * j + 5 + k] = ocp.q_min[k] - q[k];
                }
            }
            if let Some(g) = grad {
                for j in 0..np {
                    let rs = r * &self.s_theta[j]; // 5 × n
                    for k in 0..5 {
                        for col in 0..n {
                            g[(10 * j + k) * n + col] = rs[(k, col)];
                            g[(10 * j + 5 + k) * n + col] = -rs[(k, col)];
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
            let n = 5 * nc;
            if !it.fits(ocp) || !it.u.iter().all(|u| u.iter().all(|v| v.is_finite())) {
                let mut ws = PredictionWorkspace::new(&ocp.model);
                cold_start(ocp, &mut ws, it);
            }
            let cell = RefCell::new(Eval::new(ocp));
            let obj = |u: &[f64], g: Option<&mut [f64]>, c: &mut &RefCell<Eval>| -> f64 {
                let r = catch_unwind(AssertUnwindSafe(|| c.borrow_mut().objective(u, g)));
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
            let lb: Vec<f64> = (0..n).map(|k| ocp.tau_min[k % 5]).collect();
            let ub: Vec<f64> = (0..n).map(|k| ocp.tau_max[k % 5]).collect();
            let ok = opt.set_lower_bounds(&lb).is_ok()
                && opt.set_upper_bounds(&ub).is_ok()
                && opt.set_maxeval(self.settings.max_eval).is_ok()
                && opt.set_maxtime(self.settings.time_limit).is_ok()
                && opt.set_ftol_rel(self.settings.ftol_rel).is_ok()
                && opt.set_xtol_rel(self.settings.xtol_rel).is_ok();
            let cons =
                |out: &mut [f64], u: &[f64], g: Option<&mut [f64]>, c: &mut &RefCell<Eval>| {
                    let r =
                        catch_unwind(AssertUnwindSafe(|| c.borrow_mut().constraints(out, u, g)));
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
            let contradictory =
                (0..5).any(|k| ocp.tau_min[k] > ocp.tau_max[k] || ocp.q_min[k] > ocp.q_max[k]);
            let mut x: Vec<f64> = it.u.iter().flat_map(|u| u.iter().copied()).collect();
            for k in 0..n {
                x[k] = x[k].max(lb[k].min(ub[k])).min(ub[k].max(lb[k]));
            }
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
            // evaluate the returned point (or the best feasible one seen)
            let final_u = if ev.ensure(&x).is_ok() {
                x.clone()
            } else {
                vec![f64::NAN; n]
            };
            let mut report = SolveReport::new(status);
            if ev.ensure(&final_u).is_ok() {
                let (viol, worst) = ocp.violations(&ev.u, &ev.x, None);
                if viol > 1e-5 && status == SolveStatus::Converged {
                    // SLSQP stops "successfully" at infeasible points when the
                    // linearized constraints are inconsistent
                    status = if let Some((_, b)) = ev.best.clone() {
                        let _ = ev.ensure(&b);
                        SolveStatus::MaxIterations
                    } else {
                        SolveStatus::Infeasible
                    };
                }
                let (viol, worst) = if ev.last_u != final_u {
                    ocp.violations(&ev.u, &ev.x, None)
                } else {
                    (viol, worst)
                };
                it.u.clone_from(&ev.u);
                it.x.clone_from(&ev.x);
                it.lambda_dyn = vec![Vec10::zeros(); np];
                it.valid = true;
                report.cost = ocp.cost(&ev.u, &ev.x);
                report.max_violation = viol;
                report.worst_violations = worst;
                report.kkt_residual = f64::NAN;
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
