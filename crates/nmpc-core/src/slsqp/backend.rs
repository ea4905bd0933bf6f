//! [`SlsqpBackend`]: the NLopt SLSQP problem of one tick (bounds, the vector
//! constraint of the limit rows, tolerances and caps), its run from the
//! caller's torques (slacks at 0), and the report at the returned point —
//! or at the best feasible point seen when SLSQP stopped at an infeasible
//! one (fail closed when there was none).

use super::eval::{Eval, ACCEPT};
use super::SlsqpSettings;
use crate::backend::{
    cold_start, Iterate, OptimizerBackend, PhaseTimes, SolveError, SolveReport, SolveStatus,
};
use crate::ocp::prediction::PredictionWorkspace;
use crate::ocp::Ocp;
use crate::settings::problem::Softness;
use crate::Vec10;
use nlopt::{Algorithm, FailState, Nlopt, SuccessState, Target};
use std::cell::RefCell;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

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

/// What NLopt's `optimize` returns.
type NloptResult = Result<(SuccessState, f64), (FailState, f64)>;

/// The objective callback: never unwinds; an error or panic is stored in
/// the evaluation and NLopt sees a huge value.
fn objective(z: &[f64], g: Option<&mut [f64]>, c: &mut &RefCell<Eval>) -> f64 {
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
}

/// The constraint callback, as [`objective`].
fn constraints(out: &mut [f64], z: &[f64], g: Option<&mut [f64]>, c: &mut &RefCell<Eval>) {
    let r = catch_unwind(AssertUnwindSafe(|| c.borrow_mut().constraints(out, z, g)));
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
}

/// The contact-rows callback, as [`constraints`].
fn contact_constraints(out: &mut [f64], z: &[f64], g: Option<&mut [f64]>, c: &mut &RefCell<Eval>) {
    let r = catch_unwind(AssertUnwindSafe(|| {
        c.borrow_mut().contact_constraints(out, z, g)
    }));
    let failed = !matches!(r, Ok(Ok(())));
    if failed {
        if let Ok(mut e) = c.try_borrow_mut() {
            e.error.get_or_insert_with(|| match r {
                Ok(Err(m)) => m,
                _ => "panic in contact constraints".into(),
            });
        }
        out.iter_mut().for_each(|v| *v = PENALTY);
    }
}

impl SlsqpBackend {
    /// Set NLopt up for `ocp` (`n` variables, tolerances and caps of `s`)
    /// and run it from the iterate's torques; returns NLopt's result, the
    /// final point, and whether the limits are contradictory (then NLopt is
    /// not run).
    fn run_nlopt<'c, 'o>(
        s: &SlsqpSettings,
        ocp: &Ocp,
        it: &Iterate,
        cell: &'c RefCell<Eval<'o>>,
        n: usize,
    ) -> Result<(NloptResult, Vec<f64>, bool), SolveError> {
        let (np, nu) = (ocp.np(), 5 * ocp.nc());
        let mut opt = Nlopt::new(Algorithm::Slsqp, n, objective, Target::Minimize, cell);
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
            && opt.set_maxeval(s.max_eval).is_ok()
            && opt.set_maxtime(s.time_limit).is_ok()
            && opt.set_ftol_rel(s.ftol_rel).is_ok()
            && opt.set_xtol_rel(s.xtol_rel).is_ok();
        let tols = vec![s.constraint_tol; 10 * np];
        let ok = ok
            && opt
                .add_inequality_mconstraint(10 * np, constraints, cell, &tols)
                .is_ok();
        let nr = ocp.contact_slots().1;
        let tols_c = vec![s.constraint_tol; nr * np];
        let ok = ok
            && (nr == 0
                || opt
                    .add_inequality_mconstraint(nr * np, contact_constraints, cell, &tols_c)
                    .is_ok());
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
        Ok((result, x, contradictory))
    }
}

/// The status NLopt's result means (a stored callback error overrides it).
fn nlopt_status(result: NloptResult, contradictory: bool, ev: &Eval) -> SolveStatus {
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
    status
}

/// Evaluate the returned torques `u` (their rollout defines the slacks),
/// falling back to the best feasible point seen when they violate a hard
/// limit; returns whether a point was evaluated (the status may change).
fn evaluate_result(ocp: &Ocp, ev: &mut Eval, u: &[f64], status: &mut SolveStatus) -> bool {
    let mut evaluated = ev.ensure(u).is_ok();
    if evaluated && ocp.max_violation(&ev.u, &ev.x, None) > ACCEPT {
        // SLSQP stops "successfully" (or at the evaluation cap) at
        // infeasible points when the linearized constraints are
        // inconsistent: fall back to the best feasible point seen,
        // or fail closed when there was none
        if ev.best_f.is_finite() {
            let b = std::mem::take(&mut ev.best_u);
            evaluated = ev.ensure(&b).is_ok();
            if matches!(*status, SolveStatus::Converged) {
                *status = SolveStatus::MaxIterations;
            }
        } else if matches!(*status, SolveStatus::Converged | SolveStatus::MaxIterations) {
            *status = SolveStatus::Infeasible;
        }
    }
    evaluated
}

/// The report at the evaluated point (written back into the iterate), or a
/// numerical failure when there is none or it is not finite.
fn report(
    ocp: &Ocp,
    it: &mut Iterate,
    ev: &Eval,
    evaluated: bool,
    mut status: SolveStatus,
    t0: Instant,
) -> SolveReport {
    let np = ocp.np();
    let mut report = SolveReport::new(status);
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
        if ocp.has_soft() || ocp.soft_contact_groups().next().is_some() {
            let (max_slack, worst_slacks) = ocp.all_slacks(&ev.u, &ev.x);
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
    report
}

impl SlsqpBackend {
    /// With soft contact groups: solve the problem with those groups hard
    /// first and, when that converges, start the soft problem from its
    /// torques (its report is returned so that its work is counted).
    ///
    /// From a cold start SLSQP does not find the soft problem's optimum
    /// when the penalty is exact: on `touchdown in horizon, exact soft` of
    /// tests/contact.rs (l1 = 1e3, every group soft) it stops
    /// `RoundoffLimited` without a point that meets the rows (slack scale
    /// 1e-2 or 10) or at a point 4 to 16 times the optimal cost reported
    /// as converged (`FtolReached`, scale 1), restarts from its own answer
    /// included, while the hard problem converges from the same start in
    /// 123 iterations. The likely cause: the cold start violates the rows
    /// by tens of newtons, the QP multipliers and the L1 merit weights
    /// reach `l1`, and the quasi-Newton matrix learnt there is far off
    /// once the rows hold. Started at the hard solution, an exact penalty
    /// keeps it (the slacks stay 0) and a relaxed one moves off it.
    fn hard_contact_phase(&mut self, ocp: &Ocp, it: &mut Iterate) -> Option<SolveReport> {
        ocp.soft_contact_groups().next()?;
        let mut hard = ocp.clone();
        let c = &mut hard.contact;
        for soft in [
            c.normal.as_mut().map(|g| &mut g.soft),
            c.friction.as_mut().map(|g| &mut g.soft),
            c.cop.as_mut().map(|g| &mut g.soft),
        ]
        .into_iter()
        .flatten()
        {
            *soft = Softness::Hard;
        }
        let mut start = it.clone();
        let r = self.solve(&hard, &mut start).ok()?;
        if r.status == SolveStatus::Converged {
            it.u = start.u;
        }
        Some(r)
    }
}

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
        // torques, then ns slacks per node (node-major), then the contact
        // slacks per stage
        let n = nu + (ns + ocp.soft_contact_groups().count()) * np;
        if !it.fits(ocp) || !it.u.iter().all(|u| u.iter().all(|v| v.is_finite())) {
            let mut ws = PredictionWorkspace::new(&ocp.model);
            cold_start(ocp, &mut ws, it);
        }
        let hard_phase = self.hard_contact_phase(ocp, it);
        // the hard phase's evaluations and time count against the caps
        let budget = match &hard_phase {
            Some(h) => SlsqpSettings {
                max_eval: self
                    .settings
                    .max_eval
                    .saturating_sub(u32::try_from(h.iterations).unwrap_or(u32::MAX))
                    .max(1),
                time_limit: (self.settings.time_limit - t0.elapsed().as_secs_f64()).max(1e-3),
                ..self.settings.clone()
            },
            None => self.settings.clone(),
        };
        let cell = RefCell::new(Eval::new(ocp));
        let (result, x, contradictory) = Self::run_nlopt(&budget, ocp, it, &cell, n)?;
        let mut ev = cell.into_inner();
        if let Some(h) = &hard_phase {
            ev.evals += h.function_evals;
            ev.time_linearize += h.times.linearize;
        }
        let mut status = nlopt_status(result, contradictory, &ev);
        let evaluated = evaluate_result(ocp, &mut ev, &x[..nu], &mut status);
        Ok(report(ocp, it, &ev, evaluated, status, t0))
    }
}
