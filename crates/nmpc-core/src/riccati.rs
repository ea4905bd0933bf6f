//! `riccati`: the SQP of [`crate::sqp`] with a structure-exploiting QP
//! solver — a primal-dual interior point method (Mehrotra predictor-corrector)
//! whose Newton steps are Riccati recursions over the horizon (Rao, Wright and
//! Rawlings 1998; the approach of HPIPM, Frison and Diehl 2020), on
//! fixed-size nalgebra blocks (10×10, 10×5, 5×5). Nothing allocates per tick.
//!
//! The QP of one SQP iteration, stage-wise:
//!
//! ```text
//! min  Σ_i ½Δτ_iᵀ R_i Δτ_i + r_iᵀΔτ_i + Σ_{n=1..Np} ½Δx_nᵀ Q_n Δx_n + q_nᵀΔx_n
//! s.t. Δx_{j+1} = A_j Δx_j + B_j Δτ_{σ(j)} + d_j,   Δx_0 = 0,   σ(j) = min(j, Nc−1)
//!      ±R Δθ_n ≤ (q_max − Rθ_n, Rθ_n − q_min),   ±Δτ_i ≤ (τ_max − τ_i, τ_i − τ_min)
//! ```
//!
//! **Move blocking stays exact and stage-wise**: after stage `Nc−1` the last
//! free input is carried in an augmented state `z_n = (Δx_n, Δτ_{Nc−1})` with
//! `z_{n+1} = [[A, B], [0, I]] z_n`; the junction stage `Nc−1` maps
//! `Δx → z` with `Ã = [A; 0]`, `B̃ = [B; I]`. The tail recursion works on the
//! blocks `(P_xx, P_xu, P_uu)` so it never forms a 15×15 product.
//!
//! **Interior point**: slacks `s` and multipliers `λ` of the inequality rows;
//! each Newton step eliminates them (`Σ = Λ S⁻¹`), adds `Rᵀ diag(Σ) R` to the
//! θ-block of `Q_n` and `diag(Σ)` to `R_i`, factors once by the Riccati
//! recursion and solves twice (predictor and corrector). Infeasible start:
//! the dynamics defects enter as affine terms of the recursion.
//!
//! **Exact shortcut**: the equality-constrained QP (dynamics only) is solved
//! first by one Riccati pass. If its solution satisfies every inequality it is
//! the solution of the full QP (convexity: the inequality multipliers are
//! zero), and the interior point is skipped. On the walking problem this is
//! the common case (limits inactive); ticks with active limits run the IPM.
//!
//! Multipliers are returned in the layout of the `sqp` backend so the outer
//! SQP (convergence test, merit line search, RTI) is shared verbatim.

use crate::ocp::{Ocp, StageLinearization};
use crate::prediction::split;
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

    #[inline]
    fn node_hessian(&self, n: usize) -> Mat10 {
        let mut q = Mat10::zeros();
        q.fixed_view_mut::<5, 5>(0, 0)
            .copy_from(&self.node_theta_hessian(&self.wn[n]));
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

    /// Riccati factorization of the current (barrier-augmented) Hessian.
    fn factorize(&mut self) -> Result<(), String> {
        let (np, nc) = (self.np, self.nc);
        // tail: node np
        self.pxx[np] = self.node_hessian(np);
        self.pxu[np] = Mat10x5::zeros();
        self.puu[np] = Mat5::zeros();
        for n in (nc..np).rev() {
            let (a, b) = (&self.a[n], &self.b[n]);
            let m = self.pxx[n + 1] * a;
            let nn = self.pxx[n + 1] * b;
            let at = a.transpose();
            let mut pxx = at * m + self.node_hessian(n);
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
                let mut p =
                    a.transpose() * (self.pxx[nc] * a) + hux.transpose() * k + self.node_hessian(j);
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
                let mut p = a.transpose() * (pn * a) + hux.transpose() * k + self.node_hessian(j);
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
        step.y.clear();
        step.y.resize(20 * np + 10 * nc, 0.0);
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
    fn inequality_residuals(&mut self, m: f64) -> (f64, f64) {
        let mut mu = 0.0;
        let mut rs_max: f64 = 0.0;
        for n in 1..=self.np {
            let r = self.node_rows(n, &self.dx[n]);
            for k in 0..10 {
                self.rs_node[n][k] = r[k] + self.sn[n][k];
                rs_max = rs_max.max(self.rs_node[n][k].abs());
                mu += self.sn[n][k] * self.ln[n][k];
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
    fn newton_direction(&mut self, sigma_mu: f64) -> f64 {
        let (np, nc) = (self.np, self.nc);
        self.objective_gradients();
        for n in 1..=np {
            let mut v = [0.0; 10];
            for k in 0..10 {
                v[k] = self.wn[n][k] * self.rs_node[n][k]
                    - (self.corr_n[n][k] - sigma_mu) / self.sn[n][k];
            }
            let g = rt_times(&Vec5::from_fn(|k, _| v[k] - v[5 + k]));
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
            let q = relative_angles(&dth);
            for k in 0..10 {
                let cd = if k < 5 { q[k] } else { -q[k - 5] };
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

    fn ensure(&mut self, ocp: &Ocp, settings: &SqpSettings) {
        if self.np != ocp.np() || self.nc != ocp.nc() || self.a.is_empty() {
            self.resize(ocp.np(), ocp.nc());
        }
        self.q_th = ocp.w2 * 2.0;
        self.r_in = ocp.w1 * 2.0 + Mat5::identity() * settings.regularization;
        self.reg = settings.regularization;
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
        for w in self.wn.iter_mut().chain(self.wu.iter_mut()) {
            *w = [0.0; 10];
        }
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
        for w in self.wn.iter_mut().chain(self.wu.iter_mut()) {
            *w = [0.0; 10];
        }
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
        for k in 0..5 {
            if ocp.q_min[k] > ocp.q_max[k] || ocp.tau_min[k] > ocp.tau_max[k] {
                return false;
            }
        }
        true
    }

    /// With the barrier-free factorization in place: the equality-QP pass,
    /// the feasibility test, and the interior point if a limit is active.
    fn finish_solve(&mut self, s: &SqpSettings, step: &mut QpStep) -> QpOutcome {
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
        let m = (10 * np + 10 * nc) as f64;
        for n in 1..=np {
            for k in 0..10 {
                self.sn[n][k] = self.bn[n][k].max(1e-1);
                self.ln[n][k] = 1.0 / self.sn[n][k];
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
            let (mu, rs_max) = self.inequality_residuals(m);
            let dyn_max = self.rdyn.iter().fold(0.0f64, |a, v| a.max(v.amax()));
            if !(mu.is_finite() && rs_max.is_finite()) {
                return QpOutcome::Failed("non-finite interior-point iterate".into());
            }
            if mu <= tol && rs_max <= tol && dyn_max <= tol && dual_scale <= tol {
                self.write_step(step, true);
                return QpOutcome::Solved;
            }
            // barrier weights Σ = λ/s
            for n in 1..=np {
                for k in 0..10 {
                    self.wn[n][k] = self.ln[n][k] / self.sn[n][k];
                }
            }
            for i in 0..nc {
                for k in 0..10 {
                    self.wu[i][k] = self.lu[i][k] / self.su[i][k];
                }
            }
            if let Err(e) = self.factorize() {
                return QpOutcome::Failed(e);
            }
            // predictor (σ = 0), then corrector with Mehrotra's centering
            for c in self.corr_n.iter_mut().chain(self.corr_u.iter_mut()) {
                *c = [0.0; 10];
            }
            let amax_aff = self.newton_direction(0.0);
            let mut mu_aff = 0.0;
            for n in 1..=np {
                for k in 0..10 {
                    mu_aff += (self.sn[n][k] + amax_aff * self.dsn[n][k])
                        * (self.ln[n][k] + amax_aff * self.dln[n][k]);
                    self.corr_n[n][k] = self.dsn[n][k] * self.dln[n][k];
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
            let amax = self.newton_direction(sigma * mu);
            let alpha = (0.995 * amax).min(1.0);
            if !(alpha > 0.0) || !alpha.is_finite() {
                return QpOutcome::Failed("interior point made no progress".into());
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
            let r = self.node_rows(n, &self.dx[n]);
            for k in 0..10 {
                rs_max = rs_max.max(r[k] + self.sn[n][k]);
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
            self.write_step(step, true);
            QpOutcome::Inexact
        }
    }
}
