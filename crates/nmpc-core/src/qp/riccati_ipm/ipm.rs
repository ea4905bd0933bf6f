//! The interior point of the Riccati QP solver (Mehrotra predictor-corrector,
//! infeasible start at `Δ = 0`), and the exact equality-QP shortcut before it.
//!
//! Slacks `s` and multipliers `λ` of the inequality rows `CΔ + s = b`; each
//! Newton step eliminates them (`Σ = Λ S⁻¹`, `λ⁺ = Σ Cδ + v` with
//! `v = Σ r_s − (corr − σμ)/s`), so the Riccati recursion of
//! [`super::factor`] sees only `Rᵀ diag(Σ) R` on the θ-block of `Q_n` and
//! `diag(Σ)` on `R_i`; it factors once and solves twice (predictor, then
//! corrector with Mehrotra's centering `σ = (μ_aff/μ)³`). The step is
//! `0.995` of the largest one to the boundary (with contact rows
//! `max(0.995, 1 − μ)` of it, and at most 1). The dynamics defects enter as
//! affine terms and shrink by `1 − α` per step. With contact rows the start
//! may be the previous solution's ([`super::warm`]).

use super::RiccatiQp;
use crate::ocp::prediction::split;
use crate::qp::{QpOutcome, QpStep};
use crate::sqp::settings::SqpSettings;
use crate::{Vec10, Vec5};
use biped_model::relative_angles;

/// The interior-point iterate: the step `Δ = (Δτ, Δx)`, the dynamics
/// multipliers, the slacks and multipliers of the hard rows (per node: q
/// upper, q lower; per input: τ upper, τ lower), their barrier weights
/// `Σ = λ/s`, and the residual of the linearized dynamics.
#[derive(Default)]
pub(super) struct IpmIterate {
    pub(super) du: Vec<Vec5>,
    pub(super) dx: Vec<Vec10>,
    pub(super) y_dyn: Vec<Vec10>,
    pub(super) sn: Vec<[f64; 10]>,
    pub(super) ln: Vec<[f64; 10]>,
    pub(super) su: Vec<[f64; 10]>,
    pub(super) lu: Vec<[f64; 10]>,
    pub(super) wn: Vec<[f64; 10]>,
    pub(super) wu: Vec<[f64; 10]>,
    pub(super) rdyn: Vec<Vec10>,
}

/// One Newton solve: the direction `(δτ, δx)` and dynamics multipliers
/// `pi` of the vector pass, its right-hand sides (gradients `qt`, `rt`,
/// affine dynamics terms `ct`), the rows' residuals `r_s`, the slack and
/// multiplier directions, and Mehrotra's corrector terms.
#[derive(Default)]
pub(super) struct NewtonStep {
    pub(super) ddu: Vec<Vec5>,
    pub(super) ddx: Vec<Vec10>,
    pub(super) pi: Vec<Vec10>,
    pub(super) qt: Vec<Vec10>,
    pub(super) rt: Vec<Vec5>,
    pub(super) ct: Vec<Vec10>,
    pub(super) rs_node: Vec<[f64; 10]>,
    pub(super) rs_in: Vec<[f64; 10]>,
    pub(super) dsn: Vec<[f64; 10]>,
    pub(super) dln: Vec<[f64; 10]>,
    pub(super) dsu: Vec<[f64; 10]>,
    pub(super) dlu: Vec<[f64; 10]>,
    pub(super) corr_n: Vec<[f64; 10]>,
    pub(super) corr_u: Vec<[f64; 10]>,
}

/// `Rᵀ v` for the relative-angle map.
#[inline]
fn rt_times(v: &Vec5) -> Vec5 {
    Vec5::new(v[0] + v[1], -v[1] + v[2], -v[2] + v[3], v[3] + v[4], -v[4])
}

impl RiccatiQp {
    /// Inequality residuals `C Δ − b` (≤ 0 when feasible) of node n / input i.
    #[inline]
    pub(super) fn node_rows(&self, n: usize, dx: &Vec10) -> [f64; 10] {
        let (dth, _) = split(dx);
        let q = relative_angles(&dth);
        let mut r = [0.0; 10];
        for k in 0..5 {
            r[k] = q[k] - self.data.bn[n][k];
            r[5 + k] = -q[k] - self.data.bn[n][5 + k];
        }
        r
    }

    #[inline]
    pub(super) fn input_rows(&self, i: usize, du: &Vec5) -> [f64; 10] {
        let mut r = [0.0; 10];
        for k in 0..5 {
            r[k] = du[k] - self.data.bu[i][k];
            r[5 + k] = -du[k] - self.data.bu[i][5 + k];
        }
        r
    }

    /// Objective gradient at the current Δ (without inequality terms).
    pub(super) fn objective_gradients(&mut self) {
        for n in 1..=self.np {
            let (dth, dv) = split(&self.ipm.dx[n]);
            let gth = self.data.q_th * dth + dth * self.data.reg;
            let mut g = self.data.g_node[n];
            for k in 0..5 {
                g[k] += gth[k];
                g[5 + k] += self.data.reg.max(1e-12) * dv[k];
            }
            self.dir.qt[n] = g;
        }
        for i in 0..self.nc {
            self.dir.rt[i] = self.data.g_in[i] + self.data.r_in * self.ipm.du[i];
        }
    }

    /// Barrier-free Hessian (the equality QP and the RTI preparation).
    pub(super) fn zero_barrier_weights(&mut self) {
        for w in self.ipm.wn.iter_mut().chain(self.ipm.wu.iter_mut()) {
            *w = [0.0; 10];
        }
        if self.rows.nr > 0 {
            self.stage_rows_zero_weights();
        }
        if self.soft.ns > 0 {
            for w in self.soft.w0.iter_mut() {
                *w = [0.0; 5];
            }
            for w in self.soft.wh.iter_mut() {
                *w = [0.0; 10];
            }
        }
    }

    /// With the barrier-free factorization in place: the equality-QP pass,
    /// the feasibility test, and the interior point if a limit is active.
    pub(super) fn finish_solve(&mut self, s: &SqpSettings, step: &mut QpStep) -> QpOutcome {
        if self.soft.ns == 0 {
            self.finish_solve_impl::<false>(s, step)
        } else {
            self.finish_solve_impl::<true>(s, step)
        }
    }

    /// [`Self::finish_solve`], compiled once without soft groups (`SOFT =
    /// false`: every slack loop and test vanishes) and once with them.
    fn finish_solve_impl<const SOFT: bool>(
        &mut self,
        s: &SqpSettings,
        step: &mut QpStep,
    ) -> QpOutcome {
        self.iters = 0;
        if self.equality_step_is_feasible() {
            self.warm_forget();
            self.accept_equality_step::<SOFT>(step);
            return QpOutcome::Solved;
        }
        self.interior_point::<SOFT>(s, step)
    }

    /// The equality QP (dynamics only) by one vector pass from `Δ = 0` with
    /// the barrier-free factorization in place, into `ddu`, `ddx`, `pi`;
    /// whether its step meets every inequality row (with `ξ = 0`).
    fn equality_step_is_feasible(&mut self) -> bool {
        let (np, nc) = (self.np, self.nc);
        for v in self.ipm.du.iter_mut() {
            *v = Vec5::zeros();
        }
        for v in self.ipm.dx.iter_mut() {
            *v = Vec10::zeros();
        }
        self.objective_gradients();
        self.dir.ct.copy_from_slice(&self.data.d);
        self.solve_vectors();
        let mut feasible = true;
        'check: for n in 1..=np {
            for v in self.node_rows(n, &self.dir.ddx[n]) {
                if !(v <= 0.0) {
                    feasible = false;
                    break 'check;
                }
            }
        }
        if feasible && self.rows.nr > 0 {
            feasible = self.stage_rows_hold();
        }
        if feasible {
            'check2: for i in 0..nc {
                for v in self.input_rows(i, &self.dir.ddu[i]) {
                    if !(v <= 0.0) {
                        feasible = false;
                        break 'check2;
                    }
                }
            }
        }
        feasible
    }

    /// The equality QP's step is the full QP's solution (convexity): the
    /// inequality multipliers are zero.
    fn accept_equality_step<const SOFT: bool>(&mut self, step: &mut QpStep) {
        let ns = if SOFT { self.soft.ns } else { 0 };
        self.ipm.du.copy_from_slice(&self.dir.ddu);
        self.ipm.dx.copy_from_slice(&self.dir.ddx);
        self.ipm.y_dyn.copy_from_slice(&self.dir.pi);
        for l in self.ipm.ln.iter_mut().chain(self.ipm.lu.iter_mut()) {
            *l = [0.0; 10];
        }
        // soft groups: ξ = 0 is optimal with the q-row multipliers zero
        // and that of `−ξ ≤ 0` from ξ-stationarity, y_ξ = l1 ≥ 0
        for n in 1..=self.np {
            for g in 0..ns {
                self.soft.xi[n][g] = 0.0;
                self.soft.l0[n][g] = self.soft.groups[g].1;
            }
        }
        if self.rows.nr > 0 {
            self.stage_rows_equality();
        }
        self.iters = 1;
        self.write_step(step, true);
    }

    /// The starting point of the interior point: `Δ = 0`, slacks
    /// `max(b, 0.1)` (a soft group's rows met with margin 0.1 by its slack),
    /// `λ = 1/s`, the dynamics residual `d`. Returns the number of rows `m`.
    fn ipm_start<const SOFT: bool>(&mut self) -> f64 {
        let ns = if SOFT { self.soft.ns } else { 0 };
        let (np, nc) = (self.np, self.nc);
        for v in self.ipm.du.iter_mut() {
            *v = Vec5::zeros();
        }
        for v in self.ipm.dx.iter_mut() {
            *v = Vec10::zeros();
        }
        for y in self.ipm.y_dyn.iter_mut() {
            *y = Vec10::zeros();
        }
        let m = (10 * np + 10 * nc + ns * np) as f64;
        for n in 1..=np {
            for k in 0..10 {
                self.ipm.sn[n][k] = self.data.bn[n][k].max(1e-1);
                self.ipm.ln[n][k] = 1.0 / self.ipm.sn[n][k];
            }
            // soft group: the slack that meets its rows with margin 0.1
            // (a feasible start for these three rows)
            for g in 0..ns {
                let k = self.soft.groups[g].0;
                let (bu, bl) = (self.data.bn[n][k], self.data.bn[n][5 + k]);
                let xi = 0.0f64.max(-bu).max(-bl) + 1e-1;
                self.soft.xi[n][g] = xi;
                self.soft.s0[n][g] = xi;
                self.soft.l0[n][g] = 1.0 / xi;
                self.ipm.sn[n][k] = bu + xi;
                self.ipm.sn[n][5 + k] = bl + xi;
                self.ipm.ln[n][k] = 1.0 / self.ipm.sn[n][k];
                self.ipm.ln[n][5 + k] = 1.0 / self.ipm.sn[n][5 + k];
            }
        }
        for i in 0..nc {
            for k in 0..10 {
                self.ipm.su[i][k] = self.data.bu[i][k].max(1e-1);
                self.ipm.lu[i][k] = 1.0 / self.ipm.su[i][k];
            }
        }
        for j in 0..np {
            // affine term of the Newton dynamics: −(Δx_{j+1} − AΔx_j − BΔτ − d) = d at Δ = 0
            self.ipm.rdyn[j] = self.data.d[j];
        }
        if self.rows.nr > 0 {
            m + self.stage_rows_start()
        } else {
            m
        }
    }

    /// The interior point (Mehrotra), infeasible start at Δ = 0: iterate
    /// until the residuals, the dual scale and the gap are below `qp_tol`
    /// (at most `qp_max_iter` iterations).
    fn interior_point<const SOFT: bool>(
        &mut self,
        s: &SqpSettings,
        step: &mut QpStep,
    ) -> QpOutcome {
        let ns = if SOFT { self.soft.ns } else { 0 };
        let m = self.ipm_start::<SOFT>();
        if self.rows.nr > 0 {
            self.warm_apply();
        }
        let mut dual_scale = 1.0f64;
        let tol = self.stopping_tolerance(s);
        let max_iter = s.qp_max_iter as usize;
        for it in 0..max_iter {
            self.iters = it + 1;
            let (mu, rs_max) = self.inequality_residuals::<SOFT>(m);
            let dyn_max = self.ipm.rdyn.iter().fold(0.0f64, |a, v| a.max(v.amax()));
            if !(mu.is_finite() && rs_max.is_finite()) {
                self.warm_forget();
                return QpOutcome::Failed("non-finite interior-point iterate".into());
            }
            let done = rs_max <= tol && dyn_max <= tol && dual_scale <= tol;
            // soft q groups: the multiplier of `−ξ ≤ 0` at a slack ξ > 0 is
            // μ/ξ, a ξ-stationarity residual in the SQP's KKT test, so with
            // them the gap must close further: total gap m·μ ≤ tol·max(1, |f|),
            // f the QP objective (clarabel's relative gap). The soft contact
            // groups stop on the per-row test as the hard rows: the SQP's test
            // counts their left-over `rest·ξ ≈ μ` as complementarity
            // (`kkt::eliminated_slack_multiplier`), so μ ≤ tol is enough.
            let gap_ok =
                mu <= tol && (ns == 0 || mu * m <= tol * self.qp_objective().abs().max(1.0));
            // the iterate meets the hard-case test (the soft case may iterate
            // on for a smaller gap): a breakdown then returns it
            let acceptable = done && mu <= tol;
            if done && gap_ok {
                self.warm_keep();
                self.polish_slacks();
                self.write_step(step, true);
                return QpOutcome::Solved;
            }
            self.barrier_weights::<SOFT>();
            if let Err(e) = self.factorize() {
                return self.breakdown::<SOFT>(acceptable, tol, e, step);
            }
            let amax = self.predictor_corrector::<SOFT>(mu, m);
            let alpha = (self.fraction_to_boundary(mu) * amax).min(1.0);
            if !(alpha > 0.0) || !alpha.is_finite() {
                return self.breakdown::<SOFT>(
                    acceptable,
                    tol,
                    "interior point made no progress",
                    step,
                );
            }
            self.take_step::<SOFT>(alpha);
            dual_scale *= 1.0 - alpha;
        }
        self.out_of_iterations::<SOFT>(tol, step)
    }

    /// Barrier weights `Σ = λ/s` of every row (and, with soft groups, the
    /// merged weights of [`Self::soft_hessian_weights`]).
    fn barrier_weights<const SOFT: bool>(&mut self) {
        let ns = if SOFT { self.soft.ns } else { 0 };
        let (np, nc) = (self.np, self.nc);
        for n in 1..=np {
            for k in 0..10 {
                self.ipm.wn[n][k] = self.ipm.ln[n][k] / self.ipm.sn[n][k];
            }
            for g in 0..ns {
                self.soft.w0[n][g] = self.soft.l0[n][g] / self.soft.s0[n][g];
            }
        }
        if ns > 0 {
            self.soft_hessian_weights();
        }
        for i in 0..nc {
            for k in 0..10 {
                self.ipm.wu[i][k] = self.ipm.lu[i][k] / self.ipm.su[i][k];
            }
        }
        if self.rows.nr > 0 {
            self.stage_rows_weights();
        }
    }

    /// With the factorization in place: predictor (σ = 0), then corrector
    /// with Mehrotra's centering `σ = (μ_aff/μ)³`; returns the corrector's
    /// largest step to the boundary.
    fn predictor_corrector<const SOFT: bool>(&mut self, mu: f64, m: f64) -> f64 {
        let ns = if SOFT { self.soft.ns } else { 0 };
        let (np, nc) = (self.np, self.nc);
        for c in self.dir.corr_n.iter_mut().chain(self.dir.corr_u.iter_mut()) {
            *c = [0.0; 10];
        }
        for n in 1..=np {
            for g in 0..ns {
                self.soft.corr0[n][g] = 0.0;
            }
        }
        if self.rows.nr > 0 {
            self.stage_rows_clear_corrector();
        }
        let amax_aff = self.newton_direction::<SOFT, false>(0.0).min(1.0);
        let mut mu_aff = if self.rows.nr > 0 {
            self.stage_rows_affine(amax_aff)
        } else {
            0.0
        };
        for n in 1..=np {
            for k in 0..10 {
                mu_aff += (self.ipm.sn[n][k] + amax_aff * self.dir.dsn[n][k])
                    * (self.ipm.ln[n][k] + amax_aff * self.dir.dln[n][k]);
                self.dir.corr_n[n][k] = self.dir.dsn[n][k] * self.dir.dln[n][k];
            }
            for g in 0..ns {
                mu_aff += (self.soft.s0[n][g] + amax_aff * self.soft.ds0[n][g])
                    * (self.soft.l0[n][g] + amax_aff * self.soft.dl0[n][g]);
                self.soft.corr0[n][g] = self.soft.ds0[n][g] * self.soft.dl0[n][g];
            }
        }
        for i in 0..nc {
            for k in 0..10 {
                mu_aff += (self.ipm.su[i][k] + amax_aff * self.dir.dsu[i][k])
                    * (self.ipm.lu[i][k] + amax_aff * self.dir.dlu[i][k]);
                self.dir.corr_u[i][k] = self.dir.dsu[i][k] * self.dir.dlu[i][k];
            }
        }
        mu_aff /= m;
        let sigma = (mu_aff / mu).clamp(0.0, 1.0).powi(3);
        self.newton_direction::<SOFT, true>(sigma * mu)
    }

    /// Move the iterate by `alpha` along the Newton direction; the dynamics
    /// residual shrinks by `1 − alpha`.
    fn take_step<const SOFT: bool>(&mut self, alpha: f64) {
        let ns = if SOFT { self.soft.ns } else { 0 };
        let (np, nc) = (self.np, self.nc);
        for i in 0..nc {
            self.ipm.du[i] += self.dir.ddu[i] * alpha;
            for k in 0..10 {
                self.ipm.su[i][k] += alpha * self.dir.dsu[i][k];
                self.ipm.lu[i][k] += alpha * self.dir.dlu[i][k];
            }
        }
        for n in 1..=np {
            self.ipm.dx[n] += self.dir.ddx[n] * alpha;
            for k in 0..10 {
                self.ipm.sn[n][k] += alpha * self.dir.dsn[n][k];
                self.ipm.ln[n][k] += alpha * self.dir.dln[n][k];
            }
            for g in 0..ns {
                self.soft.xi[n][g] += alpha * self.soft.dxi[n][g];
                self.soft.s0[n][g] += alpha * self.soft.ds0[n][g];
                self.soft.l0[n][g] += alpha * self.soft.dl0[n][g];
            }
        }
        for j in 0..np {
            self.ipm.y_dyn[j] = self.ipm.y_dyn[j] * (1.0 - alpha) + self.dir.pi[j] * alpha;
            self.ipm.rdyn[j] *= 1.0 - alpha;
        }
        if self.rows.nr > 0 {
            self.stage_rows_step(alpha);
        }
    }

    /// Out of iterations: infeasible if the primal residuals did not close,
    /// else the iterate as an inexact solution.
    fn out_of_iterations<const SOFT: bool>(&mut self, tol: f64, step: &mut QpStep) -> QpOutcome {
        if self.primal_residual::<SOFT>() > 1e3 * tol.max(1e-9) {
            self.warm_forget();
            QpOutcome::Infeasible
        } else {
            self.warm_keep();
            self.polish_slacks();
            self.write_step(step, true);
            QpOutcome::Inexact
        }
    }

    /// `r_s = CΔ + s − b` into the workspace; returns (μ, max |r_s|).
    fn inequality_residuals<const SOFT: bool>(&mut self, m: f64) -> (f64, f64) {
        let ns = if SOFT { self.soft.ns } else { 0 };
        let mut mu = 0.0;
        let mut rs_max: f64 = 0.0;
        for n in 1..=self.np {
            let r = self.node_rows_soft::<SOFT>(n, &self.ipm.dx[n]);
            for k in 0..10 {
                self.dir.rs_node[n][k] = r[k] + self.ipm.sn[n][k];
                rs_max = rs_max.max(self.dir.rs_node[n][k].abs());
                mu += self.ipm.sn[n][k] * self.ipm.ln[n][k];
            }
            for g in 0..ns {
                self.soft.rs0[n][g] = self.soft.s0[n][g] - self.soft.xi[n][g];
                rs_max = rs_max.max(self.soft.rs0[n][g].abs());
                mu += self.soft.s0[n][g] * self.soft.l0[n][g];
            }
        }
        for i in 0..self.nc {
            let r = self.input_rows(i, &self.ipm.du[i]);
            for k in 0..10 {
                self.dir.rs_in[i][k] = r[k] + self.ipm.su[i][k];
                rs_max = rs_max.max(self.dir.rs_in[i][k].abs());
                mu += self.ipm.su[i][k] * self.ipm.lu[i][k];
            }
        }
        if self.rows.nr > 0 {
            let (mc, rc) = self.stage_rows_residuals();
            mu += mc;
            rs_max = rs_max.max(rc);
        }
        (mu / m, rs_max)
    }

    /// One Newton direction with the factorization in place, for the
    /// complementarity target `σμ` and the corrector terms in `corr_*`:
    /// `g̃ = HΔ + g + Cᵀ(Σ r_s − (corr − σμ)/s)`, then `δs = −r_s − Cδ`,
    /// `δλ = −S⁻¹(λs + corr − σμ + Λ δs)`; with `PI` the dynamics multipliers
    /// `pi` too. Returns the largest step to the boundary.
    fn newton_direction<const SOFT: bool, const PI: bool>(&mut self, sigma_mu: f64) -> f64 {
        self.newton_rhs::<SOFT>(sigma_mu);
        self.dir.ct.copy_from_slice(&self.ipm.rdyn);
        if PI {
            self.solve_vectors();
        } else {
            self.solve_direction();
        }
        // with contact rows the largest step is not capped at 1 here, so that
        // `τ·amax ≥ 1` takes the full step (Mehrotra's `min(1, τ α_max)`) and
        // the defects and dual scale vanish at once; without them the step
        // rule is unchanged
        let a0 = if self.rows.nr > 0 { f64::INFINITY } else { 1.0 };
        let amax = self.node_directions::<SOFT>(sigma_mu, a0);
        let amax = self.input_directions(sigma_mu, amax);
        if self.rows.nr > 0 {
            self.stage_rows_directions(sigma_mu, amax)
        } else {
            amax
        }
    }

    /// The right-hand side of the Newton system: the objective gradient at
    /// Δ plus `Cᵀ(Σ r_s − (corr − σμ)/s)`, with a soft component's slack
    /// eliminated (`δξ = ((Σu − Σl) δq + e)/D`; `e/D` kept in `exi`).
    fn newton_rhs<const SOFT: bool>(&mut self, sigma_mu: f64) {
        let ns = if SOFT { self.soft.ns } else { 0 };
        let (np, nc) = (self.np, self.nc);
        self.objective_gradients();
        for n in 1..=np {
            let mut v = [0.0; 10];
            for k in 0..10 {
                v[k] = self.ipm.wn[n][k] * self.dir.rs_node[n][k]
                    - (self.dir.corr_n[n][k] - sigma_mu) / self.ipm.sn[n][k];
            }
            let mut vq = Vec5::from_fn(|k, _| v[k] - v[5 + k]);
            // soft group: ξ-stationarity `h(ξ+δξ) + l1 − λu⁺ − λl⁺ − λ0⁺ = 0`
            // gives δξ = ((Σu − Σl) δq + e)/D; its e-part enters the θ-gradient
            for g in 0..ns {
                let (k, l1, _) = self.soft.groups[g];
                let (wu, wl, w0, h) = (
                    self.ipm.wn[n][k],
                    self.ipm.wn[n][5 + k],
                    self.soft.w0[n][g],
                    self.soft.h_xi[g],
                );
                let v0 = w0 * self.soft.rs0[n][g]
                    - (self.soft.corr0[n][g] - sigma_mu) / self.soft.s0[n][g];
                let e = v[k] + v[5 + k] + v0 - h * self.soft.xi[n][g] - l1;
                let ed = e / (wu + wl + w0 + h);
                self.soft.exi[n][g] = ed;
                vq[k] += (wl - wu) * ed;
            }
            let g = rt_times(&vq);
            for k in 0..5 {
                self.dir.qt[n][k] += g[k];
            }
        }
        for i in 0..nc {
            for k in 0..5 {
                let vu = self.ipm.wu[i][k] * self.dir.rs_in[i][k]
                    - (self.dir.corr_u[i][k] - sigma_mu) / self.ipm.su[i][k];
                let vl = self.ipm.wu[i][5 + k] * self.dir.rs_in[i][5 + k]
                    - (self.dir.corr_u[i][5 + k] - sigma_mu) / self.ipm.su[i][5 + k];
                self.dir.rt[i][k] += vu - vl;
            }
        }
        if self.rows.nr > 0 {
            self.stage_rows_rhs(sigma_mu);
        }
    }

    /// [`Self::node_directions`] for the input rows.
    fn input_directions(&mut self, sigma_mu: f64, amax: f64) -> f64 {
        let nc = self.nc;
        let mut amax = amax;
        for i in 0..nc {
            for k in 0..10 {
                let cd = if k < 5 {
                    self.dir.ddu[i][k]
                } else {
                    -self.dir.ddu[i][k - 5]
                };
                let ds = -self.dir.rs_in[i][k] - cd;
                let rc = self.ipm.lu[i][k] * self.ipm.su[i][k] + self.dir.corr_u[i][k] - sigma_mu;
                let dl = -(rc + self.ipm.lu[i][k] * ds) / self.ipm.su[i][k];
                self.dir.dsu[i][k] = ds;
                self.dir.dlu[i][k] = dl;
                if ds < 0.0 {
                    amax = amax.min(-self.ipm.su[i][k] / ds);
                }
                if dl < 0.0 {
                    amax = amax.min(-self.ipm.lu[i][k] / dl);
                }
            }
        }
        amax
    }
}
