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
//! with margin (they always can). Soft problems stop on the total gap
//! `m·μ ≤ tol·max(1, |f_QP|)` (a slack ξ > 0 leaves `λ0 = μ/ξ`, a residual of
//! the SQP's ξ-stationarity test); the returned ξ is the linearized excess of
//! the returned Δ (the best slack for it). No soft group: no extra work.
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
//! Multipliers are returned in the layout of the `sqp` backend so the outer
//! SQP (convergence test, merit line search, RTI) is shared verbatim.

use crate::ocp::prediction::split;
use crate::ocp::{Ocp, StageLinearization};
use crate::sqp::{QpOutcome, QpStep, QpSubsolver, SqpCore, SqpSettings};
use crate::{Mat10, Mat10x5, Vec10, Vec5};
use biped_model::{r_matrix, relative_angles, Mat5};
use nalgebra::SMatrix;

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
    // stage data
    a: Vec<Mat10>,
    b: Vec<Mat10x5>,
    d: Vec<Vec10>,
    // cost (θ-block of Q per node, R per input), without barrier terms
    q_th: Mat5,
    r_in: Mat5,
    reg: f64,
    g_node: Vec<Vec10>,
    g_in: Vec<Vec5>,
    // inequality data: b (distance to the bound) per node (10) and input (10)
    bn: Vec<[f64; 10]>,
    bu: Vec<[f64; 10]>,
    // IPM iterates
    sn: Vec<[f64; 10]>,
    ln: Vec<[f64; 10]>,
    su: Vec<[f64; 10]>,
    lu: Vec<[f64; 10]>,
    // barrier weights
    wn: Vec<[f64; 10]>,
    wu: Vec<[f64; 10]>,
    // factorization
    k_mat: Vec<Mat5x10>,
    huu_l: Vec<Mat5>,
    hux: Vec<Mat5x10>,
    p_head: Vec<Mat10>,
    pxx: Vec<Mat10>,
    pxu: Vec<Mat10x5>,
    puu: Vec<Mat5>,
    // vector pass
    px: Vec<Vec10>,
    pu: Vec<Vec5>,
    kv: Vec<Vec5>,
    // primal iterate and directions
    du: Vec<Vec5>,
    dx: Vec<Vec10>,
    ddu: Vec<Vec5>,
    ddx: Vec<Vec10>,
    y_dyn: Vec<Vec10>,
    pi: Vec<Vec10>,
    // right-hand sides of the current solve
    qt: Vec<Vec10>,
    rt: Vec<Vec5>,
    ct: Vec<Vec10>,
    rdyn: Vec<Vec10>,
    // interior-point workspace
    rs_node: Vec<[f64; 10]>,
    rs_in: Vec<[f64; 10]>,
    dsn: Vec<[f64; 10]>,
    dln: Vec<[f64; 10]>,
    dsu: Vec<[f64; 10]>,
    dlu: Vec<[f64; 10]>,
    corr_n: Vec<[f64; 10]>,
    corr_u: Vec<[f64; 10]>,
    // soft groups: the first `ns` entries of `soft` as (k, l1, l2), and the
    // ξ-Hessian `2 l2 + max(ε, 1e-12)` of each
    ns: usize,
    soft: [(usize, f64, f64); 5],
    h_xi: [f64; 5],
    // per node (index n = 1..Np) and soft group g < ns: slack ξ (absolute),
    // slack and multiplier of the row `−ξ ≤ 0`, its barrier weight, residual,
    // directions and corrector, and the affine part `e/D` of δξ
    xi: Vec<[f64; 5]>,
    s0: Vec<[f64; 5]>,
    l0: Vec<[f64; 5]>,
    w0: Vec<[f64; 5]>,
    wh: Vec<[f64; 10]>,
    rs0: Vec<[f64; 5]>,
    dxi: Vec<[f64; 5]>,
    ds0: Vec<[f64; 5]>,
    dl0: Vec<[f64; 5]>,
    corr0: Vec<[f64; 5]>,
    exi: Vec<[f64; 5]>,
}

#[inline]
fn chol5(m: &Mat5) -> Option<Mat5> {
    let mut l = Mat5::zeros();
    for j in 0..5 {
        let mut s = m[(j, j)];
        for k in 0..j {
            s -= l[(j, k)] * l[(j, k)];
        }
        if !(s > 0.0) {
            return None;
        }
        let d = s.sqrt();
        l[(j, j)] = d;
        for i in j + 1..5 {
            let mut v = m[(i, j)];
            for k in 0..j {
                v -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = v / d;
        }
    }
    Some(l)
}

/// Solve `L Lᵀ X = B` for X.
#[inline]
fn chol_solve<const C: usize>(l: &Mat5, b: &SMatrix<f64, 5, C>) -> SMatrix<f64, 5, C> {
    let mut x = *b;
    for c in 0..C {
        for i in 0..5 {
            let mut s = x[(i, c)];
            for k in 0..i {
                s -= l[(i, k)] * x[(k, c)];
            }
            x[(i, c)] = s / l[(i, i)];
        }
        for i in (0..5).rev() {
            let mut s = x[(i, c)];
            for k in i + 1..5 {
                s -= l[(k, i)] * x[(k, c)];
            }
            x[(i, c)] = s / l[(i, i)];
        }
    }
    x
}

/// `Rᵀ v` for the relative-angle map.
#[inline]
fn rt_times(v: &Vec5) -> Vec5 {
    Vec5::new(v[0] + v[1], -v[1] + v[2], -v[2] + v[3], v[3] + v[4], -v[4])
}

impl RiccatiQp {
    fn resize(&mut self, np: usize, nc: usize) {
        self.np = np;
        self.nc = nc;
        let n1 = np + 1;
        self.a = vec![Mat10::zeros(); np];
        self.b = vec![Mat10x5::zeros(); np];
        self.d = vec![Vec10::zeros(); np];
        self.g_node = vec![Vec10::zeros(); n1];
        self.g_in = vec![Vec5::zeros(); nc];
        self.bn = vec![[0.0; 10]; n1];
        self.bu = vec![[0.0; 10]; nc];
        self.sn = vec![[0.0; 10]; n1];
        self.ln = vec![[0.0; 10]; n1];
        self.su = vec![[0.0; 10]; nc];
        self.lu = vec![[0.0; 10]; nc];
        self.wn = vec![[0.0; 10]; n1];
        self.wu = vec![[0.0; 10]; nc];
        self.k_mat = vec![Mat5x10::zeros(); nc];
        self.huu_l = vec![Mat5::zeros(); nc];
        self.hux = vec![Mat5x10::zeros(); nc];
        self.p_head = vec![Mat10::zeros(); n1];
        self.pxx = vec![Mat10::zeros(); n1];
        self.pxu = vec![Mat10x5::zeros(); n1];
        self.puu = vec![Mat5::zeros(); n1];
        self.px = vec![Vec10::zeros(); n1];
        self.pu = vec![Vec5::zeros(); n1];
        self.kv = vec![Vec5::zeros(); nc];
        self.du = vec![Vec5::zeros(); nc];
        self.dx = vec![Vec10::zeros(); n1];
        self.ddu = vec![Vec5::zeros(); nc];
        self.ddx = vec![Vec10::zeros(); n1];
        self.y_dyn = vec![Vec10::zeros(); np];
        self.pi = vec![Vec10::zeros(); np];
        self.qt = vec![Vec10::zeros(); n1];
        self.rt = vec![Vec5::zeros(); nc];
        self.ct = vec![Vec10::zeros(); np];
        self.rdyn = vec![Vec10::zeros(); np];
        self.rs_node = vec![[0.0; 10]; n1];
        self.rs_in = vec![[0.0; 10]; nc];
        self.dsn = vec![[0.0; 10]; n1];
        self.dln = vec![[0.0; 10]; n1];
        self.dsu = vec![[0.0; 10]; nc];
        self.dlu = vec![[0.0; 10]; nc];
        self.corr_n = vec![[0.0; 10]; n1];
        self.corr_u = vec![[0.0; 10]; nc];
        for v in [
            &mut self.xi,
            &mut self.s0,
            &mut self.l0,
            &mut self.w0,
            &mut self.rs0,
            &mut self.dxi,
            &mut self.ds0,
            &mut self.dl0,
            &mut self.corr0,
            &mut self.exi,
        ] {
            *v = vec![[0.0; 5]; n1];
        }
        self.wh = vec![[0.0; 10]; n1];
    }

    /// θ-block of the node Hessian with barrier weights `w` (rows ±R).
    #[inline]
    fn node_theta_hessian(&self, w: &[f64; 10]) -> Mat5 {
        let mut h = self.q_th;
        let r = r_matrix();
        for k in 0..5 {
            let s = w[k] + w[5 + k];
            if s != 0.0 {
                let row = r.row(k);
                h += row.transpose() * row * s;
            }
        }
        h
    }

    /// Node Hessian with the barrier weights `w` of its rows.
    #[inline]
    fn node_hessian(&self, w: &[f64; 10]) -> Mat10 {
        let mut q = Mat10::zeros();
        q.fixed_view_mut::<5, 5>(0, 0)
            .copy_from(&self.node_theta_hessian(w));
        for k in 0..5 {
            q[(k, k)] += self.reg;
            q[(5 + k, 5 + k)] += self.reg.max(1e-12);
        }
        q
    }

    #[inline]
    fn input_hessian(&self, i: usize) -> Mat5 {
        let mut r = self.r_in;
        for k in 0..5 {
            r[(k, k)] += self.wu[i][k] + self.wu[i][5 + k];
        }
        r
    }

    /// `wh` from `wn`, `w0`: a soft component's pair merges into the upper
    /// slot, `Σu + Σl − (Σl − Σu)²/D` with `D = Σu + Σl + Σ0 + h`, in the
    /// cancellation-free form `(4 Σu Σl + (Σu + Σl)(Σ0 + h)) / D`.
    fn soft_hessian_weights(&mut self) {
        for n in 1..=self.np {
            self.wh[n] = self.wn[n];
            for g in 0..self.ns {
                let k = self.soft[g].0;
                let (wu, wl) = (self.wn[n][k], self.wn[n][5 + k]);
                let d0 = self.w0[n][g] + self.h_xi[g];
                self.wh[n][k] = (4.0 * wu * wl + (wu + wl) * d0) / (wu + wl + d0);
                self.wh[n][5 + k] = 0.0;
            }
        }
    }

    /// Riccati factorization of the current (barrier-augmented) Hessian.
    fn factorize(&mut self) -> Result<(), String> {
        let (np, nc) = (self.np, self.nc);
        // the node rows' barrier weights as the Hessian sees them: `wn`, or
        // with soft groups `wh` (slacks eliminated, [`Self::soft_hessian_weights`])
        let wh: &[[f64; 10]] = if self.ns == 0 { &self.wn } else { &self.wh };
        // tail: node np
        self.pxx[np] = self.node_hessian(&wh[np]);
        self.pxu[np] = Mat10x5::zeros();
        self.puu[np] = Mat5::zeros();
        for n in (nc..np).rev() {
            let (a, b) = (&self.a[n], &self.b[n]);
            let m = self.pxx[n + 1] * a;
            let nn = self.pxx[n + 1] * b;
            let at = a.transpose();
            let mut pxx = at * m + self.node_hessian(&wh[n]);
            pxx = (pxx + pxx.transpose()) * 0.5;
            let pxu = at * (nn + self.pxu[n + 1]);
            let btpxu = b.transpose() * self.pxu[n + 1];
            let mut puu = b.transpose() * nn + btpxu + btpxu.transpose() + self.puu[n + 1];
            puu = (puu + puu.transpose()) * 0.5;
            self.pxx[n] = pxx;
            self.pxu[n] = pxu;
            self.puu[n] = puu;
        }
        // junction stage nc−1
        let j = nc - 1;
        {
            let (a, b) = (&self.a[j], &self.b[j]);
            let nn = self.pxx[nc] * b;
            let btpxu = b.transpose() * self.pxu[nc];
            let huu = self.input_hessian(j)
                + b.transpose() * nn
                + btpxu
                + btpxu.transpose()
                + self.puu[nc];
            let hux = (nn + self.pxu[nc]).transpose() * a;
            let l = chol5(&((huu + huu.transpose()) * 0.5))
                .ok_or("junction Huu not positive definite")?;
            let k = -chol_solve(&l, &hux);
            self.huu_l[j] = l;
            self.hux[j] = hux;
            self.k_mat[j] = k;
            if j >= 1 {
                let mut p = a.transpose() * (self.pxx[nc] * a)
                    + hux.transpose() * k
                    + self.node_hessian(&wh[j]);
                p = (p + p.transpose()) * 0.5;
                self.p_head[j] = p;
            }
        }
        // head stages
        for j in (0..nc.saturating_sub(1)).rev() {
            let (a, b) = (&self.a[j], &self.b[j]);
            let pn = &self.p_head[j + 1];
            let nn = pn * b;
            let huu = self.input_hessian(j) + b.transpose() * nn;
            let hux = nn.transpose() * a;
            let l = chol5(&((huu + huu.transpose()) * 0.5)).ok_or("Huu not positive definite")?;
            let k = -chol_solve(&l, &hux);
            if j >= 1 {
                let mut p =
                    a.transpose() * (pn * a) + hux.transpose() * k + self.node_hessian(&wh[j]);
                p = (p + p.transpose()) * 0.5;
                self.p_head[j] = p;
            }
            self.huu_l[j] = l;
            self.hux[j] = hux;
            self.k_mat[j] = k;
        }
        Ok(())
    }

    /// Vector pass for gradients `qt` (nodes), `rt` (inputs) and affine
    /// dynamics terms `ct`: writes the direction to `ddu`, `ddx` and the
    /// dynamics multipliers to `pi`.
    fn solve_vectors(&mut self) {
        let (np, nc) = (self.np, self.nc);
        self.px[np] = self.qt[np];
        self.pu[np] = Vec5::zeros();
        for n in (nc..np).rev() {
            let c = &self.ct[n];
            let wx = self.pxx[n + 1] * c + self.px[n + 1];
            let wu = self.pxu[n + 1].transpose() * c + self.pu[n + 1];
            self.px[n] = self.qt[n] + self.a[n].transpose() * wx;
            self.pu[n] = self.b[n].transpose() * wx + wu;
        }
        let j = nc - 1;
        {
            let c = &self.ct[j];
            let wx = self.pxx[nc] * c + self.px[nc];
            let wu = self.pxu[nc].transpose() * c + self.pu[nc];
            let hu = self.rt[j] + self.b[j].transpose() * wx + wu;
            let k = -chol_solve(&self.huu_l[j], &hu);
            self.kv[j] = k;
            if j >= 1 {
                self.px[j] = self.qt[j] + self.a[j].transpose() * wx + self.hux[j].transpose() * k;
            }
        }
        for j in (0..nc.saturating_sub(1)).rev() {
            let w = self.p_head[j + 1] * self.ct[j] + self.px[j + 1];
            let hu = self.rt[j] + self.b[j].transpose() * w;
            let k = -chol_solve(&self.huu_l[j], &hu);
            self.kv[j] = k;
            if j >= 1 {
                self.px[j] = self.qt[j] + self.a[j].transpose() * w + self.hux[j].transpose() * k;
            }
        }
        // forward
        self.ddx[0] = Vec10::zeros();
        for j in 0..np {
            let i = j.min(nc - 1);
            if j < nc {
                self.ddu[j] = self.k_mat[j] * self.ddx[j] + self.kv[j];
            }
            self.ddx[j + 1] = self.a[j] * self.ddx[j] + self.b[j] * self.ddu[i] + self.ct[j];
        }
        // multipliers of the dynamics rows: y_j = −∂V_{j+1}/∂x
        for j in 0..np {
            let n = j + 1;
            let g = if n < nc {
                self.p_head[n] * self.ddx[n] + self.px[n]
            } else {
                self.pxx[n] * self.ddx[n] + self.pxu[n] * self.ddu[nc - 1] + self.px[n]
            };
            self.pi[j] = -g;
        }
    }

    /// Inequality residuals `C Δ − b` (≤ 0 when feasible) of node n / input i.
    #[inline]
    fn node_rows(&self, n: usize, dx: &Vec10) -> [f64; 10] {
        let (dth, _) = split(dx);
        let q = relative_angles(&dth);
        let mut r = [0.0; 10];
        for k in 0..5 {
            r[k] = q[k] - self.bn[n][k];
            r[5 + k] = -q[k] - self.bn[n][5 + k];
        }
        r
    }

    /// [`Self::node_rows`] with the current slacks: a soft group's rows read
    /// `±RΔθ − ξ − b`.
    #[inline]
    fn node_rows_soft<const SOFT: bool>(&self, n: usize, dx: &Vec10) -> [f64; 10] {
        let ns = if SOFT { self.ns } else { 0 };
        let mut r = self.node_rows(n, dx);
        for g in 0..ns {
            let k = self.soft[g].0;
            r[k] -= self.xi[n][g];
            r[5 + k] -= self.xi[n][g];
        }
        r
    }

    #[inline]
    fn input_rows(&self, i: usize, du: &Vec5) -> [f64; 10] {
        let mut r = [0.0; 10];
        for k in 0..5 {
            r[k] = du[k] - self.bu[i][k];
            r[5 + k] = -du[k] - self.bu[i][5 + k];
        }
        r
    }

    /// Objective gradient at the current Δ (without inequality terms).
    fn objective_gradients(&mut self) {
        for n in 1..=self.np {
            let (dth, dv) = split(&self.dx[n]);
            let gth = self.q_th * dth + dth * self.reg;
            let mut g = self.g_node[n];
            for k in 0..5 {
                g[k] += gth[k];
                g[5 + k] += self.reg.max(1e-12) * dv[k];
            }
            self.qt[n] = g;
        }
        for i in 0..self.nc {
            self.rt[i] = self.g_in[i] + self.r_in * self.du[i];
        }
    }

    fn write_step(&self, step: &mut QpStep, with_ineq: bool) {
        let (np, nc) = (self.np, self.nc);
        step.du.resize(nc, Vec5::zeros());
        step.dx.resize(np, Vec10::zeros());
        step.du.copy_from_slice(&self.du);
        step.dx.copy_from_slice(&self.dx[1..]);
        let ns = self.ns;
        step.xi.clear();
        step.xi.resize(ns * np, 0.0);
        step.y.clear();
        step.y.resize(20 * np + 10 * nc + ns * np, 0.0);
        for n in 1..=np {
            for g in 0..ns {
                step.xi[ns * (n - 1) + g] = self.xi[n][g];
                step.y[20 * np + 10 * nc + ns * (n - 1) + g] = self.l0[n][g];
            }
        }
        for j in 0..np {
            for r in 0..10 {
                step.y[10 * j + r] = self.y_dyn[j][r];
            }
        }
        if with_ineq {
            for n in 1..=np {
                for k in 0..5 {
                    step.y[10 * np + 5 * (n - 1) + k] = self.ln[n][k];
                    step.y[15 * np + 5 * (n - 1) + k] = self.ln[n][5 + k];
                }
            }
            for i in 0..nc {
                for k in 0..5 {
                    step.y[20 * np + 5 * i + k] = self.lu[i][k];
                    step.y[20 * np + 5 * nc + 5 * i + k] = self.lu[i][5 + k];
                }
            }
        }
    }
}

impl RiccatiQp {
    /// `r_s = CΔ + s − b` into the workspace; returns (μ, max |r_s|).
    fn inequality_residuals<const SOFT: bool>(&mut self, m: f64) -> (f64, f64) {
        let ns = if SOFT { self.ns } else { 0 };
        let mut mu = 0.0;
        let mut rs_max: f64 = 0.0;
        for n in 1..=self.np {
            let r = self.node_rows_soft::<SOFT>(n, &self.dx[n]);
            for k in 0..10 {
                self.rs_node[n][k] = r[k] + self.sn[n][k];
                rs_max = rs_max.max(self.rs_node[n][k].abs());
                mu += self.sn[n][k] * self.ln[n][k];
            }
            for g in 0..ns {
                self.rs0[n][g] = self.s0[n][g] - self.xi[n][g];
                rs_max = rs_max.max(self.rs0[n][g].abs());
                mu += self.s0[n][g] * self.l0[n][g];
            }
        }
        for i in 0..self.nc {
            let r = self.input_rows(i, &self.du[i]);
            for k in 0..10 {
                self.rs_in[i][k] = r[k] + self.su[i][k];
                rs_max = rs_max.max(self.rs_in[i][k].abs());
                mu += self.su[i][k] * self.lu[i][k];
            }
        }
        (mu / m, rs_max)
    }

    /// One Newton direction with the factorization in place, for the
    /// complementarity target `σμ` and the corrector terms in `corr_*`:
    /// `g̃ = HΔ + g + Cᵀ(Σ r_s − (corr − σμ)/s)`, then `δs = −r_s − Cδ`,
    /// `δλ = −S⁻¹(λs + corr − σμ + Λ δs)`. Returns the largest step to the boundary.
    fn newton_direction<const SOFT: bool>(&mut self, sigma_mu: f64) -> f64 {
        let ns = if SOFT { self.ns } else { 0 };
        let (np, nc) = (self.np, self.nc);
        self.objective_gradients();
        for n in 1..=np {
            let mut v = [0.0; 10];
            for k in 0..10 {
                v[k] = self.wn[n][k] * self.rs_node[n][k]
                    - (self.corr_n[n][k] - sigma_mu) / self.sn[n][k];
            }
            let mut vq = Vec5::from_fn(|k, _| v[k] - v[5 + k]);
            // soft group: ξ-stationarity `h(ξ+δξ) + l1 − λu⁺ − λl⁺ − λ0⁺ = 0`
            // gives δξ = ((Σu − Σl) δq + e)/D; its e-part enters the θ-gradient
            for g in 0..ns {
                let (k, l1, _) = self.soft[g];
                let (wu, wl, w0, h) = (
                    self.wn[n][k],
                    self.wn[n][5 + k],
                    self.w0[n][g],
                    self.h_xi[g],
                );
                let v0 = w0 * self.rs0[n][g] - (self.corr0[n][g] - sigma_mu) / self.s0[n][g];
                let e = v[k] + v[5 + k] + v0 - h * self.xi[n][g] - l1;
                let ed = e / (wu + wl + w0 + h);
                self.exi[n][g] = ed;
                vq[k] += (wl - wu) * ed;
            }
            let g = rt_times(&vq);
            for k in 0..5 {
                self.qt[n][k] += g[k];
            }
        }
        for i in 0..nc {
            for k in 0..5 {
                let vu = self.wu[i][k] * self.rs_in[i][k]
                    - (self.corr_u[i][k] - sigma_mu) / self.su[i][k];
                let vl = self.wu[i][5 + k] * self.rs_in[i][5 + k]
                    - (self.corr_u[i][5 + k] - sigma_mu) / self.su[i][5 + k];
                self.rt[i][k] += vu - vl;
            }
        }
        self.ct.copy_from_slice(&self.rdyn);
        self.solve_vectors();
        let mut amax: f64 = 1.0;
        for n in 1..=np {
            let (dth, _) = split(&self.ddx[n]);
            let mut q = relative_angles(&dth);
            let mut ql = -q;
            for g in 0..ns {
                // back-substitution of δξ; rows ±δq − δξ and −δξ
                let k = self.soft[g].0;
                let (wu, wl) = (self.wn[n][k], self.wn[n][5 + k]);
                let d = wu + wl + self.w0[n][g] + self.h_xi[g];
                let dxi = (wu - wl) / d * q[k] + self.exi[n][g];
                self.dxi[n][g] = dxi;
                let ds = dxi - self.rs0[n][g];
                let rc = self.l0[n][g] * self.s0[n][g] + self.corr0[n][g] - sigma_mu;
                let dl = -(rc + self.l0[n][g] * ds) / self.s0[n][g];
                self.ds0[n][g] = ds;
                self.dl0[n][g] = dl;
                if ds < 0.0 {
                    amax = amax.min(-self.s0[n][g] / ds);
                }
                if dl < 0.0 {
                    amax = amax.min(-self.l0[n][g] / dl);
                }
                q[k] -= dxi;
                ql[k] -= dxi;
            }
            for k in 0..10 {
                let cd = if k < 5 { q[k] } else { ql[k - 5] };
                let ds = -self.rs_node[n][k] - cd;
                let rc = self.ln[n][k] * self.sn[n][k] + self.corr_n[n][k] - sigma_mu;
                let dl = -(rc + self.ln[n][k] * ds) / self.sn[n][k];
                self.dsn[n][k] = ds;
                self.dln[n][k] = dl;
                if ds < 0.0 {
                    amax = amax.min(-self.sn[n][k] / ds);
                }
                if dl < 0.0 {
                    amax = amax.min(-self.ln[n][k] / dl);
                }
            }
        }
        for i in 0..nc {
            for k in 0..10 {
                let cd = if k < 5 {
                    self.ddu[i][k]
                } else {
                    -self.ddu[i][k - 5]
                };
                let ds = -self.rs_in[i][k] - cd;
                let rc = self.lu[i][k] * self.su[i][k] + self.corr_u[i][k] - sigma_mu;
                let dl = -(rc + self.lu[i][k] * ds) / self.su[i][k];
                self.dsu[i][k] = ds;
                self.dlu[i][k] = dl;
                if ds < 0.0 {
                    amax = amax.min(-self.su[i][k] / ds);
                }
                if dl < 0.0 {
                    amax = amax.min(-self.lu[i][k] / dl);
                }
            }
        }
        amax
    }
}

impl QpSubsolver for RiccatiQp {
    fn backend_name(&self) -> &'static str {
        "riccati"
    }

    fn supports_soft(&self) -> bool {
        true
    }

    fn ensure(&mut self, ocp: &Ocp, settings: &SqpSettings) {
        if self.np != ocp.np() || self.nc != ocp.nc() || self.a.is_empty() {
            self.resize(ocp.np(), ocp.nc());
        }
        self.q_th = ocp.w2 * 2.0;
        self.r_in = ocp.w1 * 2.0 + Mat5::identity() * settings.regularization;
        self.reg = settings.regularization;
        self.ns = 0;
        for (k, l1, l2) in ocp.soft_groups() {
            self.soft[self.ns] = (k, l1, l2);
            self.h_xi[self.ns] = 2.0 * l2 + settings.regularization.max(1e-12);
            self.ns += 1;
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
        if !self.load(ocp, lin, gaps, u, x) {
            return QpOutcome::Infeasible;
        }
        self.zero_barrier_weights();
        if let Err(e) = self.factorize() {
            return QpOutcome::Failed(e);
        }
        self.finish_solve(s, step)
    }

    fn prepare_qp(
        &mut self,
        ocp: &Ocp,
        lin: &[StageLinearization],
        gaps: &[Vec10],
        u: &[Vec5],
        x: &[Vec10],
        _s: &SqpSettings,
    ) -> bool {
        if !self.load(ocp, lin, gaps, u, x) {
            return false;
        }
        self.zero_barrier_weights();
        self.factorize().is_ok()
    }

    fn solve_prepared(
        &mut self,
        _ocp: &Ocp,
        _lin: &[StageLinearization],
        gaps: &[Vec10],
        _u: &[Vec5],
        _x: &[Vec10],
        s: &SqpSettings,
        step: &mut QpStep,
    ) -> QpOutcome {
        // only stage 0's defect carries the measured state
        self.d[0] = gaps[0];
        self.finish_solve(s, step)
    }

    fn last_iterations(&self) -> usize {
        self.iters
    }

    fn reset(&mut self) {}
}

impl RiccatiQp {
    /// Replace the interior point's slacks by the best ones for its Δ: the
    /// penalty increases in ξ ≥ 0, so that is the linearized excess
    /// `max(0, δq − b_u, −δq − b_l)`. The IPM leaves `ξ ≈ μ/l1` on rows whose
    /// limit is inactive, which would read as penalty in the merit model.
    #[inline(never)]
    fn polish_slacks(&mut self) {
        if self.ns == 0 {
            return;
        }
        for n in 1..=self.np {
            let r = self.node_rows(n, &self.dx[n]);
            for g in 0..self.ns {
                let k = self.soft[g].0;
                self.xi[n][g] = 0.0f64.max(r[k]).max(r[5 + k]);
            }
        }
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
            self.polish_slacks();
            self.write_step(step, true);
            QpOutcome::Solved
        } else {
            QpOutcome::Failed(e.into())
        }
    }

    /// Objective of the QP at the current iterate (Δ, ξ).
    #[inline(never)]
    fn qp_objective(&self) -> f64 {
        let mut f = 0.0;
        let rv = self.reg.max(1e-12);
        for n in 1..=self.np {
            let (dth, dv) = split(&self.dx[n]);
            f += 0.5 * dth.dot(&(self.q_th * dth)) + 0.5 * self.reg * dth.norm_squared();
            f += 0.5 * rv * dv.norm_squared() + self.g_node[n].dot(&self.dx[n]);
            for g in 0..self.ns {
                let xi = self.xi[n][g];
                f += self.soft[g].1 * xi + 0.5 * self.h_xi[g] * xi * xi;
            }
        }
        for i in 0..self.nc {
            let du = &self.du[i];
            f += 0.5 * du.dot(&(self.r_in * du)) + self.g_in[i].dot(du);
        }
        f
    }

    /// Barrier-free Hessian (the equality QP and the RTI preparation).
    fn zero_barrier_weights(&mut self) {
        for w in self.wn.iter_mut().chain(self.wu.iter_mut()) {
            *w = [0.0; 10];
        }
        if self.ns > 0 {
            for w in self.w0.iter_mut() {
                *w = [0.0; 5];
            }
            for w in self.wh.iter_mut() {
                *w = [0.0; 10];
            }
        }
    }

    /// Load the QP data; false if the bounds are contradictory.
    fn load(
        &mut self,
        ocp: &Ocp,
        lin: &[StageLinearization],
        gaps: &[Vec10],
        u: &[Vec5],
        x: &[Vec10],
    ) -> bool {
        let (np, nc) = (self.np, self.nc);
        for j in 0..np {
            self.a[j] = lin[j].a;
            self.b[j] = lin[j].b;
            self.d[j] = gaps[j];
        }
        // Δx_0 = 0: stage 0's A never multiplies anything nonzero
        for n in 1..=np {
            let (th, _) = split(&x[n - 1]);
            let g = (ocp.w2 * (th - ocp.stages[n - 1].theta_ref)) * 2.0;
            let mut gn = Vec10::zeros();
            gn.fixed_rows_mut::<5>(0).copy_from(&g);
            self.g_node[n] = gn;
            let q = relative_angles(&th);
            for k in 0..5 {
                self.bn[n][k] = ocp.q_max[k] - q[k];
                self.bn[n][5 + k] = q[k] - ocp.q_min[k];
            }
        }
        for i in 0..nc {
            self.g_in[i] = (ocp.w1 * (u[i] - ocp.tau_ref[i])) * 2.0;
            for k in 0..5 {
                self.bu[i][k] = ocp.tau_max[k] - u[i][k];
                self.bu[i][5 + k] = u[i][k] - ocp.tau_min[k];
            }
        }
        // contradictory bounds: the QP is infeasible whatever the step
        !ocp.has_contradictory_limits()
    }

    /// With the barrier-free factorization in place: the equality-QP pass,
    /// the feasibility test, and the interior point if a limit is active.
    fn finish_solve(&mut self, s: &SqpSettings, step: &mut QpStep) -> QpOutcome {
        if self.ns == 0 {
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
        let ns = if SOFT { self.ns } else { 0 };
        let (np, nc) = (self.np, self.nc);
        self.iters = 0;
        for v in self.du.iter_mut() {
            *v = Vec5::zeros();
        }
        for v in self.dx.iter_mut() {
            *v = Vec10::zeros();
        }
        self.objective_gradients();
        self.ct.copy_from_slice(&self.d);
        self.solve_vectors();
        let mut feasible = true;
        'check: for n in 1..=np {
            for v in self.node_rows(n, &self.ddx[n]) {
                if !(v <= 0.0) {
                    feasible = false;
                    break 'check;
                }
            }
        }
        if feasible {
            'check2: for i in 0..nc {
                for v in self.input_rows(i, &self.ddu[i]) {
                    if !(v <= 0.0) {
                        feasible = false;
                        break 'check2;
                    }
                }
            }
        }
        if feasible {
            self.du.copy_from_slice(&self.ddu);
            self.dx.copy_from_slice(&self.ddx);
            self.y_dyn.copy_from_slice(&self.pi);
            for l in self.ln.iter_mut().chain(self.lu.iter_mut()) {
                *l = [0.0; 10];
            }
            // soft groups: ξ = 0 is optimal with the q-row multipliers zero
            // and that of `−ξ ≤ 0` from ξ-stationarity, y_ξ = l1 ≥ 0
            for n in 1..=np {
                for g in 0..ns {
                    self.xi[n][g] = 0.0;
                    self.l0[n][g] = self.soft[g].1;
                }
            }
            self.iters = 1;
            self.write_step(step, true);
            return QpOutcome::Solved;
        }
        // ---- interior point (Mehrotra), infeasible start at Δ = 0
        for v in self.du.iter_mut() {
            *v = Vec5::zeros();
        }
        for v in self.dx.iter_mut() {
            *v = Vec10::zeros();
        }
        for y in self.y_dyn.iter_mut() {
            *y = Vec10::zeros();
        }
        let m = (10 * np + 10 * nc + ns * np) as f64;
        for n in 1..=np {
            for k in 0..10 {
                self.sn[n][k] = self.bn[n][k].max(1e-1);
                self.ln[n][k] = 1.0 / self.sn[n][k];
            }
            // soft group: the slack that meets its rows with margin 0.1
            // (a feasible start for these three rows)
            for g in 0..ns {
                let k = self.soft[g].0;
                let (bu, bl) = (self.bn[n][k], self.bn[n][5 + k]);
                let xi = 0.0f64.max(-bu).max(-bl) + 1e-1;
                self.xi[n][g] = xi;
                self.s0[n][g] = xi;
                self.l0[n][g] = 1.0 / xi;
                self.sn[n][k] = bu + xi;
                self.sn[n][5 + k] = bl + xi;
                self.ln[n][k] = 1.0 / self.sn[n][k];
                self.ln[n][5 + k] = 1.0 / self.sn[n][5 + k];
            }
        }
        for i in 0..nc {
            for k in 0..10 {
                self.su[i][k] = self.bu[i][k].max(1e-1);
                self.lu[i][k] = 1.0 / self.su[i][k];
            }
        }
        for j in 0..np {
            // affine term of the Newton dynamics: −(Δx_{j+1} − AΔx_j − BΔτ − d) = d at Δ = 0
            self.rdyn[j] = self.d[j];
        }
        let mut dual_scale = 1.0f64;
        let tol = s.qp_tol;
        let max_iter = s.qp_max_iter as usize;
        for it in 0..max_iter {
            self.iters = it + 1;
            let (mu, rs_max) = self.inequality_residuals::<SOFT>(m);
            let dyn_max = self.rdyn.iter().fold(0.0f64, |a, v| a.max(v.amax()));
            if !(mu.is_finite() && rs_max.is_finite()) {
                return QpOutcome::Failed("non-finite interior-point iterate".into());
            }
            let done = rs_max <= tol && dyn_max <= tol && dual_scale <= tol;
            // soft groups: the multiplier of `−ξ ≤ 0` at a slack ξ > 0 is μ/ξ,
            // a ξ-stationarity residual in the SQP's KKT test, so with slacks
            // the gap must close further: total gap m·μ ≤ tol·max(1, |f|), f
            // the QP objective (clarabel's relative gap). Hard case unchanged.
            let gap_ok =
                mu <= tol && (ns == 0 || mu * m <= tol * self.qp_objective().abs().max(1.0));
            // the iterate meets the hard-case test (the soft case may iterate
            // on for a smaller gap): a breakdown then returns it
            let acceptable = done && mu <= tol;
            if done && gap_ok {
                self.polish_slacks();
                self.write_step(step, true);
                return QpOutcome::Solved;
            }
            // barrier weights Σ = λ/s
            for n in 1..=np {
                for k in 0..10 {
                    self.wn[n][k] = self.ln[n][k] / self.sn[n][k];
                }
                for g in 0..ns {
                    self.w0[n][g] = self.l0[n][g] / self.s0[n][g];
                }
            }
            if ns > 0 {
                self.soft_hessian_weights();
            }
            for i in 0..nc {
                for k in 0..10 {
                    self.wu[i][k] = self.lu[i][k] / self.su[i][k];
                }
            }
            if let Err(e) = self.factorize() {
                return self.accept_or_fail(acceptable, e, step);
            }
            // predictor (σ = 0), then corrector with Mehrotra's centering
            for c in self.corr_n.iter_mut().chain(self.corr_u.iter_mut()) {
                *c = [0.0; 10];
            }
            for n in 1..=np {
                for g in 0..ns {
                    self.corr0[n][g] = 0.0;
                }
            }
            let amax_aff = self.newton_direction::<SOFT>(0.0);
            let mut mu_aff = 0.0;
            for n in 1..=np {
                for k in 0..10 {
                    mu_aff += (self.sn[n][k] + amax_aff * self.dsn[n][k])
                        * (self.ln[n][k] + amax_aff * self.dln[n][k]);
                    self.corr_n[n][k] = self.dsn[n][k] * self.dln[n][k];
                }
                for g in 0..ns {
                    mu_aff += (self.s0[n][g] + amax_aff * self.ds0[n][g])
                        * (self.l0[n][g] + amax_aff * self.dl0[n][g]);
                    self.corr0[n][g] = self.ds0[n][g] * self.dl0[n][g];
                }
            }
            for i in 0..nc {
                for k in 0..10 {
                    mu_aff += (self.su[i][k] + amax_aff * self.dsu[i][k])
                        * (self.lu[i][k] + amax_aff * self.dlu[i][k]);
                    self.corr_u[i][k] = self.dsu[i][k] * self.dlu[i][k];
                }
            }
            mu_aff /= m;
            let sigma = (mu_aff / mu).clamp(0.0, 1.0).powi(3);
            let amax = self.newton_direction::<SOFT>(sigma * mu);
            let alpha = (0.995 * amax).min(1.0);
            if !(alpha > 0.0) || !alpha.is_finite() {
                return self.accept_or_fail(acceptable, "interior point made no progress", step);
            }
            for i in 0..nc {
                self.du[i] += self.ddu[i] * alpha;
                for k in 0..10 {
                    self.su[i][k] += alpha * self.dsu[i][k];
                    self.lu[i][k] += alpha * self.dlu[i][k];
                }
            }
            for n in 1..=np {
                self.dx[n] += self.ddx[n] * alpha;
                for k in 0..10 {
                    self.sn[n][k] += alpha * self.dsn[n][k];
                    self.ln[n][k] += alpha * self.dln[n][k];
                }
                for g in 0..ns {
                    self.xi[n][g] += alpha * self.dxi[n][g];
                    self.s0[n][g] += alpha * self.ds0[n][g];
                    self.l0[n][g] += alpha * self.dl0[n][g];
                }
            }
            for j in 0..np {
                self.y_dyn[j] = self.y_dyn[j] * (1.0 - alpha) + self.pi[j] * alpha;
                self.rdyn[j] *= 1.0 - alpha;
            }
            dual_scale *= 1.0 - alpha;
        }
        // out of iterations: infeasible if the primal residuals did not close
        let mut rs_max: f64 = 0.0;
        for n in 1..=np {
            let r = self.node_rows_soft::<SOFT>(n, &self.dx[n]);
            for k in 0..10 {
                rs_max = rs_max.max(r[k] + self.sn[n][k]);
            }
            for g in 0..ns {
                rs_max = rs_max.max(self.s0[n][g] - self.xi[n][g]);
            }
        }
        for i in 0..nc {
            let r = self.input_rows(i, &self.du[i]);
            for k in 0..10 {
                rs_max = rs_max.max(r[k] + self.su[i][k]);
            }
        }
        let dyn_max = self.rdyn.iter().fold(0.0f64, |a, v| a.max(v.amax()));
        if rs_max > 1e3 * tol.max(1e-9) || dyn_max > 1e3 * tol.max(1e-9) {
            QpOutcome::Infeasible
        } else {
            self.polish_slacks();
            self.write_step(step, true);
            QpOutcome::Inexact
        }
    }
}
