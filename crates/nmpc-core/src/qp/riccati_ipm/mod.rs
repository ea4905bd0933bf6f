//! `riccati`: the SQP of [`crate::sqp`] with a structure-exploiting QP
//! solver — a primal-dual interior point method (Mehrotra predictor-corrector)
//! whose Newton steps are Riccati recursions over the horizon (Rao, Wright and
//! Rawlings 1998; the approach of HPIPM, Frison and Diehl 2020), on
//! fixed-size nalgebra blocks (10×10, 10×5, 5×5). Nothing allocates per tick.
//!
//! The QP of one SQP iteration, stage-wise:
//!
//! ```text
//! min  Σ_i ½Δτ_iᵀ R_i Δτ_i + r_iᵀΔτ_i + Σ_{n=1..Np} ½Δx_nᵀ Q_n Δx_n + q_nᵀΔx_n + Σ_g l1 ξ_{n,g} + ½h_g ξ_{n,g}²
//! s.t. Δx_{j+1} = A_j Δx_j + B_j Δτ_{σ(j)} + d_j,   Δx_0 = 0,   σ(j) = min(j, Nc−1)
//!      ±R Δθ_n ≤ (q_max − Rθ_n, Rθ_n − q_min),   ±Δτ_i ≤ (τ_max − τ_i, τ_i − τ_min)
//!      soft group g (component k): ±(RΔθ_n)_k − ξ_{n,g} ≤ b,   −ξ_{n,g} ≤ 0
//! ```
//!
//! with `h_g = 2 l2 + max(ε, 1e-12)` (the clarabel QP's ξ-Hessian). The slacks
//! `ξ` are absolute (not steps): `ns` per node, seen only by that node's rows
//! and cost.
//!
//! **Move blocking stays exact and stage-wise**: after stage `Nc−1` the last
//! free input is carried in an augmented state `z_n = (Δx_n, Δτ_{Nc−1})` with
//! `z_{n+1} = [[A, B], [0, I]] z_n`; the junction stage `Nc−1` maps
//! `Δx → z` with `Ã = [A; 0]`, `B̃ = [B; I]`. The tail recursion works on the
//! blocks `(P_xx, P_xu, P_uu)` so it never forms a 15×15 product.
//!
//! **Interior point**: slacks `s` and multipliers `λ` of the inequality rows;
//! each Newton step eliminates them (`Σ = Λ S⁻¹`, `λ⁺ = Σ Cδ + v` with
//! `v = Σ r_s − (corr − σμ)/s`), adds `Rᵀ diag(Σ) R` to the θ-block of `Q_n`
//! and `diag(Σ)` to `R_i`, factors once by the Riccati recursion and solves
//! twice (predictor and corrector). Infeasible start: the dynamics defects
//! enter as affine terms of the recursion.
//!
//! **Soft rows** are eliminated at the stage, as HPIPM does: the recursion
//! keeps its blocks and cost. Per soft component (weights `Σu`, `Σl` of the
//! upper/lower rows, `Σ0` of `−ξ ≤ 0`, `δq = (RΔθ)_k`), ξ-stationarity
//! `h(ξ+δξ) + l1 − λu⁺ − λl⁺ − λ0⁺ = 0` gives
//! `δξ = ((Σu − Σl) δq + e)/D`, `D = Σu + Σl + Σ0 + h`,
//! `e = vu + vl + v0 − hξ − l1`; substituted into the θ-stationarity, the row
//! `R_k` carries the weight `Σu + Σl − (Σl − Σu)²/D` (computed as
//! `(4ΣuΣl + (Σu + Σl)(Σ0 + h))/D`) and the gradient `vu − vl + (Σl − Σu) e/D`.
//! After the solve δξ is back-substituted, then the rows' `δs`, `δλ`. The
//! start puts ξ at the current excess + 0.1, where the three soft rows hold
//! with margin (they always can). Soft q groups stop on the total gap
//! `m·μ ≤ tol·max(1, |f_QP|)` (a slack ξ > 0 leaves `λ0 = μ/ξ`, a residual of
//! the SQP's ξ-stationarity test), soft contact groups on the per-row test
//! `μ ≤ tol` as the hard rows (the SQP counts that left-over as
//! complementarity); the returned ξ is the linearized excess of
//! the returned Δ (the best slack for it). No soft group: no extra work.
//!
//! **With contact rows** (and only then, so the results without them are
//! those of before) the interior point takes `max(0.995, 1 − μ)` of the step
//! to the boundary (superlinear near the solution), stops in a real-time
//! iteration at the SQP's own tolerances instead of `qp_tol` (`rules.rs`),
//! and starts from the previous QP's slacks and multipliers when there are
//! any (`warm.rs`).
//!
//! **Exact shortcut**: the equality-constrained QP (dynamics only) is solved
//! first by one Riccati pass. If its solution satisfies every inequality it is
//! the solution of the full QP (convexity: the inequality multipliers are
//! zero), and the interior point is skipped. With soft groups the test uses
//! `ξ = 0`: then `ξ = 0` is optimal, the q-row multipliers are zero and those
//! of `−ξ ≤ 0` are `l1` (ξ-stationarity). On the walking problem this is the
//! common case (limits inactive); ticks with active limits run the IPM.
//!
//! **RTI split**: [`QpSubsolver::prepare_qp`] loads the data and factors the
//! barrier-free Hessian (the soft rows add nothing to it); the feedback only
//! replaces stage 0's defect and runs the shortcut (or the IPM, which factors
//! anew), so soft groups need nothing extra there.
//!
//! Multipliers are returned in the layout of the `sqp` backend
//! ([`crate::qp::QpLayout`]) so the outer SQP (convergence test, merit line
//! search, RTI) is shared verbatim.
//!
//! The files: this one holds the solver's state ([`RiccatiQp`]: the QP data,
//! the factorization, the interior-point iterate, the Newton step, the soft
//! rows), loading the data and writing the step; `factor` is the Riccati
//! recursion, `ipm` the shortcut and the interior point, `rules` its step
//! and stopping rules with contact rows, `soft` the
//! elimination of the soft rows, `stage_rows` the contact rows and
//! `stage_blocks` their Hessian blocks, `warm`
//! the warm start. nalgebra only: no file here imports
//! clarabel or the clarabel subsolvers.

mod factor;
mod ipm;
mod rules;
mod soft;
mod stage_blocks;
mod stage_rows;
mod warm;

use crate::ocp::prediction::split;
use crate::ocp::Ocp;
use crate::qp::{QpData, QpLayout, QpOutcome, QpStep, QpSubsolver};
use crate::sqp::core::SqpCore;
use crate::sqp::settings::SqpSettings;
use crate::{Mat10, Mat10x5, Vec10, Vec5};
use biped_model::{relative_angles, Mat5};
use factor::Factorization;
use ipm::{IpmIterate, NewtonStep};
use nalgebra::SMatrix;
use soft::SoftRows;
use stage_rows::StageRows;

type Mat5x10 = SMatrix<f64, 5, 10>;

/// The `riccati` backend.
pub type RiccatiBackend = SqpCore<RiccatiQp>;

impl RiccatiBackend {
    /// A backend with these settings (`qp_max_iter`, `qp_tol` apply to the
    /// interior point).
    pub fn new(settings: SqpSettings) -> Self {
        SqpCore::with_subsolver(settings, RiccatiQp::default())
    }
}

/// The Riccati interior-point QP solver and its workspace.
#[derive(Default)]
pub struct RiccatiQp {
    np: usize,
    nc: usize,
    iters: usize,
    /// the QP's data at the SQP iterate
    data: QpBlocks,
    /// the Riccati factorization and vector pass
    fac: Factorization,
    /// the interior-point iterate
    ipm: IpmIterate,
    /// the current Newton direction and its right-hand sides
    dir: NewtonStep,
    /// the soft groups' slacks and rows
    soft: SoftRows,
    /// the general stage rows (contact constraints)
    rows: StageRows,
    /// the previous solution, for a warm start (contact rows only)
    warm: warm::WarmStart,
}

/// The QP's data, without barrier terms: stage dynamics `(A_j, B_j, d_j)`,
/// the cost (θ-block of Q per node, R per input, the regularization `ε`,
/// gradients per node and input), and the inequality data `b` (distance to
/// the bound) per node (10: q upper, q lower) and input (10: τ upper, τ lower).
#[derive(Default)]
struct QpBlocks {
    a: Vec<Mat10>,
    b: Vec<Mat10x5>,
    d: Vec<Vec10>,
    q_th: Mat5,
    r_in: Mat5,
    reg: f64,
    g_node: Vec<Vec10>,
    g_in: Vec<Vec5>,
    bn: Vec<[f64; 10]>,
    bu: Vec<[f64; 10]>,
}

impl RiccatiQp {
    fn resize(&mut self, np: usize, nc: usize) {
        self.np = np;
        self.nc = nc;
        let n1 = np + 1;
        self.data.a = vec![Mat10::zeros(); np];
        self.data.b = vec![Mat10x5::zeros(); np];
        self.data.d = vec![Vec10::zeros(); np];
        self.data.g_node = vec![Vec10::zeros(); n1];
        self.data.g_in = vec![Vec5::zeros(); nc];
        self.data.bn = vec![[0.0; 10]; n1];
        self.data.bu = vec![[0.0; 10]; nc];
        self.ipm.sn = vec![[0.0; 10]; n1];
        self.ipm.ln = vec![[0.0; 10]; n1];
        self.ipm.su = vec![[0.0; 10]; nc];
        self.ipm.lu = vec![[0.0; 10]; nc];
        self.ipm.wn = vec![[0.0; 10]; n1];
        self.ipm.wu = vec![[0.0; 10]; nc];
        self.fac.k_mat = vec![Mat5x10::zeros(); nc];
        self.fac.huu_l = vec![Mat5::zeros(); nc];
        self.fac.hux = vec![Mat5x10::zeros(); nc];
        self.fac.p_head = vec![Mat10::zeros(); n1];
        self.fac.pxx = vec![Mat10::zeros(); n1];
        self.fac.pxu = vec![Mat10x5::zeros(); n1];
        self.fac.puu = vec![Mat5::zeros(); n1];
        self.fac.px = vec![Vec10::zeros(); n1];
        self.fac.pu = vec![Vec5::zeros(); n1];
        self.fac.kv = vec![Vec5::zeros(); nc];
        self.ipm.du = vec![Vec5::zeros(); nc];
        self.ipm.dx = vec![Vec10::zeros(); n1];
        self.dir.ddu = vec![Vec5::zeros(); nc];
        self.dir.ddx = vec![Vec10::zeros(); n1];
        self.ipm.y_dyn = vec![Vec10::zeros(); np];
        self.dir.pi = vec![Vec10::zeros(); np];
        self.dir.qt = vec![Vec10::zeros(); n1];
        self.dir.rt = vec![Vec5::zeros(); nc];
        self.dir.ct = vec![Vec10::zeros(); np];
        self.ipm.rdyn = vec![Vec10::zeros(); np];
        self.dir.rs_node = vec![[0.0; 10]; n1];
        self.dir.rs_in = vec![[0.0; 10]; nc];
        self.dir.dsn = vec![[0.0; 10]; n1];
        self.dir.dln = vec![[0.0; 10]; n1];
        self.dir.dsu = vec![[0.0; 10]; nc];
        self.dir.dlu = vec![[0.0; 10]; nc];
        self.dir.corr_n = vec![[0.0; 10]; n1];
        self.dir.corr_u = vec![[0.0; 10]; nc];
        for v in [
            &mut self.soft.xi,
            &mut self.soft.s0,
            &mut self.soft.l0,
            &mut self.soft.w0,
            &mut self.soft.rs0,
            &mut self.soft.dxi,
            &mut self.soft.ds0,
            &mut self.soft.dl0,
            &mut self.soft.corr0,
            &mut self.soft.exi,
        ] {
            *v = vec![[0.0; 5]; n1];
        }
        self.soft.wh = vec![[0.0; 10]; n1];
        self.warm = warm::WarmStart::default();
    }

    /// Load the QP data; false if the bounds are contradictory.
    fn load(&mut self, d: &QpData) -> bool {
        let (ocp, lin, gaps, u, x) = (d.ocp, d.lin, d.gaps, d.u, d.x);
        let (np, nc) = (self.np, self.nc);
        for j in 0..np {
            self.data.a[j] = lin[j].a;
            self.data.b[j] = lin[j].b;
            self.data.d[j] = gaps[j];
        }
        // Δx_0 = 0: stage 0's A never multiplies anything nonzero
        for n in 1..=np {
            let (th, _) = split(&x[n - 1]);
            let g = (ocp.w2 * (th - ocp.stages[n - 1].theta_ref)) * 2.0;
            let mut gn = Vec10::zeros();
            gn.fixed_rows_mut::<5>(0).copy_from(&g);
            self.data.g_node[n] = gn;
            let q = relative_angles(&th);
            for k in 0..5 {
                self.data.bn[n][k] = ocp.q_max[k] - q[k];
                self.data.bn[n][5 + k] = q[k] - ocp.q_min[k];
            }
        }
        for i in 0..nc {
            self.data.g_in[i] = (ocp.w1 * (u[i] - ocp.tau_ref[i])) * 2.0;
            for k in 0..5 {
                self.data.bu[i][k] = ocp.tau_max[k] - u[i][k];
                self.data.bu[i][5 + k] = u[i][k] - ocp.tau_min[k];
            }
        }
        if self.rows.nr > 0 {
            self.rows.load(d);
        }
        self.warm_detect(d);
        // contradictory bounds: the QP is infeasible whatever the step
        !ocp.has_contradictory_limits()
    }

    /// The step, slacks and multipliers in the SQP's layout ([`QpLayout`]);
    /// the inequality rows' multipliers only `with_ineq` (else left zero).
    fn write_step(&self, step: &mut QpStep, with_ineq: bool) {
        let (np, nc) = (self.np, self.nc);
        step.du.resize(nc, Vec5::zeros());
        step.dx.resize(np, Vec10::zeros());
        step.du.copy_from_slice(&self.ipm.du);
        step.dx.copy_from_slice(&self.ipm.dx[1..]);
        let ns = self.soft.ns;
        let l = QpLayout {
            np,
            nc,
            ns,
            nr: self.rows.nr,
            nsc: self.rows.nsc,
        };
        let (q_u, q_l, t_u, t_l, s_rows) = (
            l.q_upper(),
            l.q_lower(),
            l.tau_upper(),
            l.tau_lower(),
            l.xi_rows(),
        );
        step.xi.clear();
        step.xi.resize((ns + l.nsc) * np, 0.0);
        step.y.clear();
        step.y.resize(l.m(), 0.0);
        for n in 1..=np {
            for g in 0..ns {
                step.xi[ns * (n - 1) + g] = self.soft.xi[n][g];
                step.y[s_rows + ns * (n - 1) + g] = self.soft.l0[n][g];
            }
        }
        for j in 0..np {
            for r in 0..10 {
                step.y[10 * j + r] = self.ipm.y_dyn[j][r];
            }
        }
        if l.nr > 0 {
            self.write_stage_rows(step, &l, with_ineq);
        }
        if with_ineq {
            for n in 1..=np {
                for k in 0..5 {
                    step.y[q_u + 5 * (n - 1) + k] = self.ipm.ln[n][k];
                    step.y[q_l + 5 * (n - 1) + k] = self.ipm.ln[n][5 + k];
                }
            }
            for i in 0..nc {
                for k in 0..5 {
                    step.y[t_u + 5 * i + k] = self.ipm.lu[i][k];
                    step.y[t_l + 5 * i + k] = self.ipm.lu[i][5 + k];
                }
            }
        }
    }

    /// The stage rows' slacks (after the q slacks) and multipliers.
    fn write_stage_rows(&self, step: &mut QpStep, l: &QpLayout, with_ineq: bool) {
        let r = &self.rows;
        for (gi, g) in (0..3).filter(|&g| r.soft[g].is_some()).enumerate() {
            for j in 0..self.np {
                step.xi[l.ns * self.np + l.nsc * j + gi] = r.xi[j][g];
                step.y[l.xi_c_rows() + l.nsc * j + gi] = r.l0[j][g];
            }
        }
        if with_ineq {
            for (ri, s) in (0..r.on.len()).filter(|&s| r.on[s]).enumerate() {
                for j in 0..self.np {
                    step.y[l.contact_rows() + l.nr * j + ri] = r.l[j][s];
                }
            }
        }
    }

    /// Objective of the QP at the current iterate (Δ, ξ).
    #[inline(never)]
    fn qp_objective(&self) -> f64 {
        let mut f = if self.rows.nr > 0 {
            self.rows_objective()
        } else {
            0.0
        };
        let rv = self.data.reg.max(1e-12);
        for n in 1..=self.np {
            let (dth, dv) = split(&self.ipm.dx[n]);
            f += 0.5 * dth.dot(&(self.data.q_th * dth)) + 0.5 * self.data.reg * dth.norm_squared();
            f += 0.5 * rv * dv.norm_squared() + self.data.g_node[n].dot(&self.ipm.dx[n]);
            for g in 0..self.soft.ns {
                let xi = self.soft.xi[n][g];
                f += self.soft.groups[g].1 * xi + 0.5 * self.soft.h_xi[g] * xi * xi;
            }
        }
        for i in 0..self.nc {
            let du = &self.ipm.du[i];
            f += 0.5 * du.dot(&(self.data.r_in * du)) + self.data.g_in[i].dot(du);
        }
        f
    }

    /// Largest primal residual of the iterate: inequality rows `CΔ + s − b`
    /// (signed) and the dynamics.
    fn primal_residual<const SOFT: bool>(&self) -> f64 {
        let ns = if SOFT { self.soft.ns } else { 0 };
        let (np, nc) = (self.np, self.nc);
        let mut rs_max: f64 = 0.0;
        for n in 1..=np {
            let r = self.node_rows_soft::<SOFT>(n, &self.ipm.dx[n]);
            for k in 0..10 {
                rs_max = rs_max.max(r[k] + self.ipm.sn[n][k]);
            }
            for g in 0..ns {
                rs_max = rs_max.max(self.soft.s0[n][g] - self.soft.xi[n][g]);
            }
        }
        for i in 0..nc {
            let r = self.input_rows(i, &self.ipm.du[i]);
            for k in 0..10 {
                rs_max = rs_max.max(r[k] + self.ipm.su[i][k]);
            }
        }
        if self.rows.nr > 0 {
            rs_max = rs_max.max(self.stage_rows_primal_residual());
        }
        let dyn_max = self.ipm.rdyn.iter().fold(0.0f64, |a, v| a.max(v.amax()));
        rs_max.max(dyn_max)
    }

    /// A breakdown of the interior point (factorization or no progress):
    /// the iterate if it met the stopping test; infeasible when the primal
    /// residuals are still open after a few iterations (an infeasible QP
    /// drives the multipliers up until the Newton system breaks down);
    /// else the failure.
    fn breakdown<const SOFT: bool>(
        &mut self,
        acceptable: bool,
        tol: f64,
        e: impl Into<String>,
        step: &mut QpStep,
    ) -> QpOutcome {
        if !acceptable && self.iters > 5 && self.primal_residual::<SOFT>() > 1e3 * tol.max(1e-9) {
            self.warm_forget();
            return QpOutcome::Infeasible;
        }
        self.accept_or_fail(acceptable, e, step)
    }

    /// After a breakdown of the interior point: the current iterate if it
    /// met the hard-case stopping test, else the failure.
    #[inline(never)]
    fn accept_or_fail(
        &mut self,
        acceptable: bool,
        e: impl Into<String>,
        step: &mut QpStep,
    ) -> QpOutcome {
        if acceptable {
            self.warm_keep();
            self.polish_slacks();
            self.write_step(step, true);
            QpOutcome::Solved
        } else {
            self.warm_forget();
            QpOutcome::Failed(e.into())
        }
    }
}

impl QpSubsolver for RiccatiQp {
    fn backend_name(&self) -> &'static str {
        "riccati"
    }

    fn supports_soft(&self) -> bool {
        true
    }

    fn supports_contact(&self) -> bool {
        true
    }

    fn ensure(&mut self, ocp: &Ocp, settings: &SqpSettings) {
        if self.np != ocp.np() || self.nc != ocp.nc() || self.data.a.is_empty() {
            self.resize(ocp.np(), ocp.nc());
        }
        self.data.q_th = ocp.w2 * 2.0;
        self.data.r_in = ocp.w1 * 2.0 + Mat5::identity() * settings.regularization;
        self.data.reg = settings.regularization;
        self.rows.ensure(ocp, ocp.np());
        self.soft.ns = 0;
        for (k, l1, l2) in ocp.soft_groups() {
            self.soft.groups[self.soft.ns] = (k, l1, l2);
            self.soft.h_xi[self.soft.ns] = 2.0 * l2 + settings.regularization.max(1e-12);
            self.soft.ns += 1;
        }
    }

    fn solve_qp(&mut self, d: &QpData, step: &mut QpStep) -> QpOutcome {
        if !self.load(d) {
            return QpOutcome::Infeasible;
        }
        self.zero_barrier_weights();
        if let Err(e) = self.factorize() {
            return QpOutcome::Failed(e);
        }
        self.finish_solve(d.settings, step)
    }

    fn prepare_qp(&mut self, d: &QpData) -> bool {
        if !self.load(d) {
            return false;
        }
        self.zero_barrier_weights();
        self.factorize().is_ok()
    }

    fn solve_prepared(&mut self, d: &QpData, step: &mut QpStep) -> QpOutcome {
        // only stage 0's defect carries the measured state
        self.data.d[0] = d.gaps[0];
        self.finish_solve(d.settings, step)
    }

    fn last_iterations(&self) -> usize {
        self.iters
    }

    fn reset(&mut self) {
        self.warm_forget();
    }
}
