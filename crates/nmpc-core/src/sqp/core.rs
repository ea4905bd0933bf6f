//! [`SqpCore`]: the SQP outer loop over a [`QpSubsolver`].
//!
//! One iteration: linearize every stage at the iterate (or, in RTI, take the
//! preparation and correct stage 0's defect for the measured state) →
//! converged? (the KKT test of [`super::kkt`] with the current multipliers)
//! → QP (the subsolver's step and multipliers) → line search on the L1
//! merit (full steps in RTI) → take the step, blend the multipliers. Then a
//! report at the returned iterate. The real-time-iteration mode takes
//! `rti_steps` full SQP steps per tick, split into a preparation
//! ([`OptimizerBackend::prepare`]) and a feedback (`solve`).

use super::kkt::{kkt_measures, merit_multiplier, LineSearch};
use super::settings::{SqpMode, SqpSettings};
use crate::backend::{
    all_finite, cold_start, Iterate, OptimizerBackend, PhaseTimes, SolveError, SolveReport,
    SolveStatus,
};
use crate::ocp::prediction::PredictionWorkspace;
use crate::ocp::{Ocp, StageLinearization};
use crate::qp::{QpData, QpLayout, QpOutcome, QpStep, QpSubsolver};
use crate::Vec10;
use std::time::Instant;

/// The SQP outer loop (linearization, convergence test, line search, RTI),
/// generic over the QP subsolver.
pub struct SqpCore<Q: QpSubsolver> {
    settings: SqpSettings,
    qp: Q,
    ws: Option<PredictionWorkspace>,
    lin: Vec<StageLinearization>,
    gaps: Vec<Vec10>,
    /// trial points of the line search
    trial: LineSearch,
    step: QpStep,
    /// multipliers of all QP rows (dynamics, q bounds, τ bounds, ξ ≥ 0)
    y: Vec<f64>,
    y_valid: bool,
    merit_mu: f64,
    /// RTI preparation done for a predicted initial state
    prepared: Option<Prepared>,
}

/// An RTI preparation ([`OptimizerBackend::prepare`]) waiting for its
/// feedback.
#[derive(Debug, Clone, Copy)]
struct Prepared {
    /// The predicted initial state x̄0 the stages were linearized from.
    x0: Vec10,
    /// Time the preparation took [s].
    time: f64,
    /// Model evaluations it made.
    evals: usize,
    /// Whether the subsolver prepared its QP ([`QpSubsolver::prepare_qp`]).
    qp_ready: bool,
}

/// Counters and outcome of one `solve`, carried through its phases.
struct SolveRun {
    times: PhaseTimes,
    evals: usize,
    iterations: usize,
    qp_iters: usize,
    /// scaled stationarity of the last KKT test (NaN before one)
    kkt: f64,
    /// whether `gaps` are the defects at the current iterate
    linearized_at_current: bool,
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
            trial: LineSearch::default(),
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
        let m = QpLayout::of(ocp).m();
        if self.lin.len() != np || self.trial.u.len() != nc || self.y.len() != m {
            self.lin = vec![StageLinearization::default(); np];
            self.gaps = vec![Vec10::zeros(); np];
            self.trial = LineSearch::new(np, nc);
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

    /// Cold-start an iterate that does not fit the problem or is not finite
    /// (and forget the multipliers); returns whether it did.
    fn cold_start_if_unfit(&mut self, ocp: &Ocp, it: &mut Iterate) -> bool {
        let ws = self.ws.as_mut().expect("workspace");
        if !it.fits(ocp)
            || !it.u.iter().all(|u| u.iter().all(|v| v.is_finite()))
            || !all_finite(&it.x)
        {
            cold_start(ocp, ws, it);
            self.y_valid = false;
            true
        } else {
            false
        }
    }

    /// Linearize every stage at the iterate into `lin`, with the defects
    /// `d_j = Φ_j(x_j, τ) − x_{j+1}` in `gaps`; false at a model failure.
    fn linearize(&mut self, ocp: &Ocp, it: &Iterate) -> bool {
        let ws = self.ws.as_mut().expect("workspace");
        let mut xprev = ocp.x0;
        for j in 0..ocp.np() {
            let u = it.u[ocp.input_index(j)];
            if ocp
                .linearize_stage(ws, j, &xprev, &u, &mut self.lin[j])
                .is_err()
            {
                return false;
            }
            self.gaps[j] = self.lin[j].x_next - it.x[j];
            xprev = it.x[j];
        }
        true
    }

    /// The linearization phase of `solve` (timed, counted); `Err` when the
    /// model fails or a defect is not finite.
    fn linearize_phase(
        &mut self,
        ocp: &Ocp,
        it: &Iterate,
        run: &mut SolveRun,
    ) -> Result<(), SolveStatus> {
        let tl = Instant::now();
        let ok = self.linearize(ocp, it);
        run.evals += ocp.np();
        run.times.linearize += tl.elapsed().as_secs_f64();
        run.linearized_at_current = true;
        if !ok || !all_finite(&self.gaps) {
            return Err(SolveStatus::NumericalFailure);
        }
        Ok(())
    }

    /// RTI feedback: the linearization was made at the predicted x̄0; the
    /// measured x0 enters through stage 0's defect, to first order:
    /// `d_0 += A_0 (x0 − x̄0)`. Returns whether the QP was prepared too.
    fn feedback(&mut self, ocp: &Ocp, p: &Prepared, run: &mut SolveRun) -> bool {
        let e0 = ocp.x0 - p.x0;
        let corr = self.lin[0].a * e0;
        self.lin[0].x_next += corr;
        self.gaps[0] += corr;
        run.linearized_at_current = true;
        p.qp_ready
    }

    /// The KKT test at the linearization point with the current multipliers
    /// (none before a first QP); records the stationarity residual.
    fn converged(&self, ocp: &Ocp, it: &Iterate, s: &SqpSettings, run: &mut SolveRun) -> bool {
        let max_viol = ocp.max_violation(&it.u, &it.x, Some(&self.gaps));
        if self.y_valid {
            let (dual, compl) = kkt_measures(ocp, &it.u, &it.x, &self.lin, &self.y);
            run.kkt = dual;
            if max_viol <= s.tol_primal && dual <= s.tol_dual && compl <= s.tol_compl {
                return true;
            }
        }
        false
    }

    /// Solve the QP at the iterate into `step` (after a preparation, its
    /// feedback only); `Err` when it is infeasible, fails, or its step or
    /// multipliers are not finite.
    fn qp_phase(
        &mut self,
        ocp: &Ocp,
        it: &Iterate,
        s: &SqpSettings,
        use_prepared: bool,
        run: &mut SolveRun,
    ) -> Result<(), SolveStatus> {
        let tq = Instant::now();
        let data = QpData {
            ocp,
            lin: &self.lin,
            gaps: &self.gaps,
            u: &it.u,
            x: &it.x,
            settings: s,
        };
        let outcome = if use_prepared {
            self.qp.solve_prepared(&data, &mut self.step)
        } else {
            self.qp.solve_qp(&data, &mut self.step)
        };
        run.times.qp += tq.elapsed().as_secs_f64();
        run.qp_iters += self.qp.last_iterations();
        match outcome {
            QpOutcome::Solved | QpOutcome::Inexact => {}
            QpOutcome::Infeasible => return Err(SolveStatus::Infeasible),
            QpOutcome::Failed(_) => return Err(SolveStatus::NumericalFailure),
        }
        let step = &self.step;
        if !step.du.iter().all(|v| v.iter().all(|a| a.is_finite()))
            || !all_finite(&step.dx)
            || !step.y.iter().all(|v| v.is_finite())
        {
            return Err(SolveStatus::NumericalFailure);
        }
        Ok(())
    }

    /// The step length: backtracking on the L1 merit (its weight raised
    /// above the new multipliers first) when converging, 1 in RTI.
    fn line_search(&mut self, ocp: &Ocp, it: &Iterate, s: &SqpSettings, run: &mut SolveRun) -> f64 {
        let tls = Instant::now();
        let mut alpha = 1.0;
        if s.mode == SqpMode::Converged {
            let ymax = merit_multiplier(ocp, &self.step.y);
            self.merit_mu = self.merit_mu.max(1.1 * ymax + 1e-3);
            let ws = self.ws.as_mut().expect("workspace");
            alpha = self.trial.backtrack(
                ocp,
                ws,
                (&it.u, &it.x, &self.gaps),
                &self.step,
                self.merit_mu,
                s,
                &mut run.evals,
            );
        }
        run.times.line_search += tls.elapsed().as_secs_f64();
        alpha
    }

    /// Take the step of length `alpha`, and blend the multipliers
    /// `y ← (1 − α) y + α y_QP` (the QP's, at the first step).
    fn take_step(&mut self, ocp: &Ocp, it: &mut Iterate, alpha: f64) {
        let step = &self.step;
        for i in 0..ocp.nc() {
            it.u[i] += step.du[i] * alpha;
        }
        for j in 0..ocp.np() {
            it.x[j] += step.dx[j] * alpha;
        }
        for (yv, zv) in self.y.iter_mut().zip(&step.y) {
            *yv = if self.y_valid {
                (1.0 - alpha) * *yv + alpha * zv
            } else {
                *zv
            };
        }
        self.y_valid = true;
    }

    /// The report at the returned iterate: its violations (with the defects
    /// at that iterate, evaluated when the last linearization is older), cost
    /// and slacks; the dynamics multipliers go back into the iterate. A
    /// non-finite cost or violation is a numerical failure, and a failure
    /// clears the carried multipliers and merit weight.
    fn report(
        &mut self,
        ocp: &Ocp,
        it: &mut Iterate,
        status: SolveStatus,
        mut run: SolveRun,
        t_start: Instant,
    ) -> SolveReport {
        let np = ocp.np();
        let (max_viol, worst) = if run.linearized_at_current {
            ocp.violations(&it.u, &it.x, Some(&self.gaps))
        } else if status == SolveStatus::RealTimeIteration {
            // after a full RTI step the linearized defects are zero; the true
            // defects are measured by the next tick's linearization
            ocp.violations(&it.u, &it.x, None)
        } else {
            // evaluate the defects at the final iterate
            let ws = self.ws.as_mut().expect("workspace");
            let mut xp = ocp.x0;
            for j in 0..np {
                match ocp.stage(ws, j, &xp, &it.u[ocp.input_index(j)]) {
                    Ok(xn) => self.gaps[j] = xn - it.x[j],
                    Err(_) => self.gaps[j] = Vec10::repeat(f64::NAN),
                }
                xp = it.x[j];
            }
            run.evals += np;
            ocp.violations(&it.u, &it.x, Some(&self.gaps))
        };
        for j in 0..np {
            it.lambda_dyn.resize(np, Vec10::zeros());
            it.lambda_dyn[j] = Vec10::from_fn(|r, _| self.y[10 * j + r]);
        }
        let cost = self.trial.cost_at(ocp, &it.u, &it.x);
        let mut status = status;
        if !cost.is_finite() || !max_viol.is_finite() {
            status = SolveStatus::NumericalFailure;
        }
        if status == SolveStatus::NumericalFailure || status == SolveStatus::Infeasible {
            // never let a failure stick to the next tick
            self.y_valid = false;
            self.merit_mu = 0.0;
        }
        let mut times = run.times;
        times.total = t_start.elapsed().as_secs_f64();
        times.feedback = times.total;
        let mut report = SolveReport::new(status);
        report.iterations = run.iterations;
        report.qp_iterations = run.qp_iters;
        report.cost = cost;
        report.max_violation = max_viol;
        report.kkt_residual = run.kkt;
        report.solve_time = times.total;
        report.function_evals = run.evals;
        report.times = times;
        report.worst_violations = worst;
        if ocp.has_soft() || ocp.soft_contact_groups().next().is_some() {
            let (max_slack, worst_slacks) = ocp.all_slacks(&it.u, &it.x);
            report.max_slack = max_slack;
            report.worst_slacks = worst_slacks;
        }
        report
    }
}

impl<Q: QpSubsolver> SqpCore<Q> {
    /// A valid problem whose constraints the subsolver handles.
    fn check_supported(&self, ocp: &Ocp) -> Result<(), SolveError> {
        ocp.check().map_err(SolveError::InvalidProblem)?;
        if ocp.has_soft() && !self.qp.supports_soft() {
            return Err(SolveError::InvalidProblem(format!(
                "this QP form of `{}` does not support soft limits (limits.q_soft)",
                self.qp.backend_name()
            )));
        }
        if ocp.has_contact() && !self.qp.supports_contact() {
            return Err(SolveError::InvalidProblem(format!(
                "this QP form of `{}` does not support contact constraints (contact)",
                self.qp.backend_name()
            )));
        }
        Ok(())
    }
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
        self.cold_start_if_unfit(ocp, it);
        if !self.linearize(ocp, it) || !all_finite(&self.gaps) {
            return Ok(false);
        }
        let s = self.settings.clone();
        let data = QpData {
            ocp,
            lin: &self.lin,
            gaps: &self.gaps,
            u: &it.u,
            x: &it.x,
            settings: &s,
        };
        let qp_ready = self.qp.prepare_qp(&data);
        self.prepared = Some(Prepared {
            x0: ocp.x0,
            time: t.elapsed().as_secs_f64(),
            evals: ocp.np(),
            qp_ready,
        });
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
        self.check_supported(ocp)?;
        self.ensure_workspace(ocp);
        self.trial.forget();
        let s = self.settings.clone();
        let np = ocp.np();
        if !self.cold_start_if_unfit(ocp, it) && it.lambda_dyn.len() == np && self.y_valid {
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
        let mut run = SolveRun {
            times: PhaseTimes::default(),
            evals: 0,
            iterations: 0,
            qp_iters: 0,
            kkt: f64::NAN,
            linearized_at_current: false,
        };
        let mut prepared = self
            .prepared
            .take()
            .filter(|_| s.mode == SqpMode::RealTimeIteration);
        if let Some(p) = prepared {
            run.times.preparation = p.time;
            run.evals += p.evals;
        }
        let mut status = SolveStatus::MaxIterations;
        for iter in 0..max_iter {
            if t_start.elapsed().as_secs_f64() > s.time_limit {
                status = SolveStatus::TimeLimit;
                break;
            }
            // ---- linearize (RTI: the prepared linearization, corrected)
            let use_prepared = match prepared.take() {
                Some(p) => self.feedback(ocp, &p, &mut run),
                None => match self.linearize_phase(ocp, it, &mut run) {
                    Ok(()) => false,
                    Err(failed) => {
                        status = failed;
                        break;
                    }
                },
            };
            // ---- convergence test with the current multipliers
            if self.converged(ocp, it, &s, &mut run) {
                status = SolveStatus::Converged;
                break;
            }
            // ---- QP
            run.iterations = iter + 1;
            if let Err(failed) = self.qp_phase(ocp, it, &s, use_prepared, &mut run) {
                status = failed;
                break;
            }
            // ---- line search on the L1 merit, then the step
            let alpha = self.line_search(ocp, it, &s, &mut run);
            self.take_step(ocp, it, alpha);
            run.linearized_at_current = false;
            if s.mode == SqpMode::RealTimeIteration && iter + 1 >= max_iter {
                status = SolveStatus::RealTimeIteration;
            }
        }
        // ---- report at the returned iterate
        Ok(self.report(ocp, it, status, run, t_start))
    }
}
