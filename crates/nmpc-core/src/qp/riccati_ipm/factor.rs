//! The Riccati recursion of the QP's Newton system (Rao, Wright and Rawlings
//! 1998), on fixed-size blocks.
//!
//! Backward over the horizon: the tail `n ≥ Nc` carries the last free input
//! in the augmented state, on the blocks `(P_xx, P_xu, P_uu)` (never a 15×15
//! product); the junction stage `Nc−1` closes it with `Ã = [A; 0]`,
//! `B̃ = [B; I]`; the head stages are the classical recursion
//! `H_uu = R + BᵀPB`, `K = −H_uu⁻¹ H_ux`, `P = AᵀPA + H_uxᵀK + Q`, with a
//! 5×5 Cholesky factor of each `H_uu`. [`RiccatiQp::factorize`] does this
//! once per barrier-augmented Hessian; [`RiccatiQp::solve_vectors`] solves
//! for a right-hand side (gradients, affine dynamics terms) and recovers
//! the direction and the dynamics multipliers `y_j = −∂V_{j+1}/∂x`.

use super::{Mat5x10, RiccatiQp};
use crate::{Mat10, Mat10x5, Vec10, Vec5};
use biped_model::{r_matrix, Mat5};
use nalgebra::SMatrix;

/// The factorization (gains `K`, Cholesky factors of `H_uu`, `H_ux`, the
/// cost-to-go blocks of the head `P` and of the augmented tail
/// `P_xx, P_xu, P_uu`) and the vector pass's workspace (`p_x`, `p_u`, the
/// feed-forward terms `k`).
#[derive(Default)]
pub(super) struct Factorization {
    pub(super) k_mat: Vec<Mat5x10>,
    pub(super) huu_l: Vec<Mat5>,
    pub(super) hux: Vec<Mat5x10>,
    pub(super) p_head: Vec<Mat10>,
    pub(super) pxx: Vec<Mat10>,
    pub(super) pxu: Vec<Mat10x5>,
    pub(super) puu: Vec<Mat5>,
    pub(super) px: Vec<Vec10>,
    pub(super) pu: Vec<Vec5>,
    pub(super) kv: Vec<Vec5>,
}

/// Cholesky factor `L` (lower) of a symmetric 5×5 matrix; `None` unless
/// it is positive definite.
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

impl RiccatiQp {
    /// θ-block of the node Hessian with barrier weights `w` (rows ±R).
    #[inline]
    fn node_theta_hessian(&self, w: &[f64; 10]) -> Mat5 {
        let mut h = self.data.q_th;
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
            q[(k, k)] += self.data.reg;
            q[(5 + k, 5 + k)] += self.data.reg.max(1e-12);
        }
        q
    }

    /// Input Hessian `R_i` with the barrier weights of its rows.
    #[inline]
    fn input_hessian(&self, i: usize) -> Mat5 {
        let mut r = self.data.r_in;
        for k in 0..5 {
            r[(k, k)] += self.ipm.wu[i][k] + self.ipm.wu[i][5 + k];
        }
        r
    }

    /// Riccati factorization of the current (barrier-augmented) Hessian.
    pub(super) fn factorize(&mut self) -> Result<(), String> {
        let (np, nc) = (self.np, self.nc);
        // the node rows' barrier weights as the Hessian sees them: `wn`, or
        // with soft groups `wh` (slacks eliminated, [`Self::soft_hessian_weights`])
        let wh: &[[f64; 10]] = if self.soft.ns == 0 {
            &self.ipm.wn
        } else {
            &self.soft.wh
        };
        // general stage rows (contact): CᵀWC, CᵀWD, DᵀWD per stage
        let c = self.rows.nr > 0;
        let rows = &self.rows;
        // tail: node np
        self.fac.pxx[np] = self.node_hessian(&wh[np]);
        self.fac.pxu[np] = Mat10x5::zeros();
        self.fac.puu[np] = Mat5::zeros();
        for n in (nc..np).rev() {
            let (a, b) = (&self.data.a[n], &self.data.b[n]);
            let m = self.fac.pxx[n + 1] * a;
            let nn = self.fac.pxx[n + 1] * b;
            let at = a.transpose();
            let mut pxx = at * m + self.node_hessian(&wh[n]);
            let mut pxu = at * (nn + self.fac.pxu[n + 1]);
            let btpxu = b.transpose() * self.fac.pxu[n + 1];
            let mut puu = b.transpose() * nn + btpxu + btpxu.transpose() + self.fac.puu[n + 1];
            if c {
                pxx += rows.hxx[n];
                pxu += rows.hxu[n];
                puu += rows.huu[n];
            }
            pxx = (pxx + pxx.transpose()) * 0.5;
            puu = (puu + puu.transpose()) * 0.5;
            self.fac.pxx[n] = pxx;
            self.fac.pxu[n] = pxu;
            self.fac.puu[n] = puu;
        }
        // junction stage nc−1
        let j = nc - 1;
        {
            let (a, b) = (&self.data.a[j], &self.data.b[j]);
            let nn = self.fac.pxx[nc] * b;
            let btpxu = b.transpose() * self.fac.pxu[nc];
            let mut huu = self.input_hessian(j)
                + b.transpose() * nn
                + btpxu
                + btpxu.transpose()
                + self.fac.puu[nc];
            let mut hux = (nn + self.fac.pxu[nc]).transpose() * a;
            if c {
                huu += rows.huu[j];
                hux += rows.hxu[j].transpose();
            }
            let l = chol5(&((huu + huu.transpose()) * 0.5))
                .ok_or("junction Huu not positive definite")?;
            let k = -chol_solve(&l, &hux);
            self.fac.huu_l[j] = l;
            self.fac.hux[j] = hux;
            self.fac.k_mat[j] = k;
            if j >= 1 {
                let mut p = a.transpose() * (self.fac.pxx[nc] * a)
                    + hux.transpose() * k
                    + self.node_hessian(&wh[j]);
                if c {
                    p += rows.hxx[j];
                }
                p = (p + p.transpose()) * 0.5;
                self.fac.p_head[j] = p;
            }
        }
        // head stages
        for j in (0..nc.saturating_sub(1)).rev() {
            let (a, b) = (&self.data.a[j], &self.data.b[j]);
            let pn = &self.fac.p_head[j + 1];
            let nn = pn * b;
            let mut huu = self.input_hessian(j) + b.transpose() * nn;
            let mut hux = nn.transpose() * a;
            if c {
                huu += rows.huu[j];
                hux += rows.hxu[j].transpose();
            }
            let l = chol5(&((huu + huu.transpose()) * 0.5)).ok_or("Huu not positive definite")?;
            let k = -chol_solve(&l, &hux);
            if j >= 1 {
                let mut p =
                    a.transpose() * (pn * a) + hux.transpose() * k + self.node_hessian(&wh[j]);
                if c {
                    p += rows.hxx[j];
                }
                p = (p + p.transpose()) * 0.5;
                self.fac.p_head[j] = p;
            }
            self.fac.huu_l[j] = l;
            self.fac.hux[j] = hux;
            self.fac.k_mat[j] = k;
        }
        Ok(())
    }

    /// Vector pass for gradients `qt` (nodes), `rt` (inputs) and affine
    /// dynamics terms `ct`: writes the direction to `ddu`, `ddx` and the
    /// dynamics multipliers to `pi`.
    pub(super) fn solve_vectors(&mut self) {
        self.solve_direction();
        self.dynamics_multipliers();
    }

    /// [`Self::solve_vectors`] without the dynamics multipliers (Mehrotra's
    /// predictor: only its direction is used).
    pub(super) fn solve_direction(&mut self) {
        let (np, nc) = (self.np, self.nc);
        self.fac.px[np] = self.dir.qt[np];
        self.fac.pu[np] = Vec5::zeros();
        for n in (nc..np).rev() {
            let c = &self.dir.ct[n];
            let wx = self.fac.pxx[n + 1] * c + self.fac.px[n + 1];
            let wu = self.fac.pxu[n + 1].transpose() * c + self.fac.pu[n + 1];
            self.fac.px[n] = self.dir.qt[n] + self.data.a[n].transpose() * wx;
            self.fac.pu[n] = self.data.b[n].transpose() * wx + wu;
            if self.rows.nr > 0 {
                self.fac.pu[n] += self.rows.ru[n];
            }
        }
        let j = nc - 1;
        {
            let c = &self.dir.ct[j];
            let wx = self.fac.pxx[nc] * c + self.fac.px[nc];
            let wu = self.fac.pxu[nc].transpose() * c + self.fac.pu[nc];
            let hu = self.dir.rt[j] + self.data.b[j].transpose() * wx + wu;
            let k = -chol_solve(&self.fac.huu_l[j], &hu);
            self.fac.kv[j] = k;
            if j >= 1 {
                self.fac.px[j] = self.dir.qt[j]
                    + self.data.a[j].transpose() * wx
                    + self.fac.hux[j].transpose() * k;
            }
        }
        for j in (0..nc.saturating_sub(1)).rev() {
            let w = self.fac.p_head[j + 1] * self.dir.ct[j] + self.fac.px[j + 1];
            let hu = self.dir.rt[j] + self.data.b[j].transpose() * w;
            let k = -chol_solve(&self.fac.huu_l[j], &hu);
            self.fac.kv[j] = k;
            if j >= 1 {
                self.fac.px[j] = self.dir.qt[j]
                    + self.data.a[j].transpose() * w
                    + self.fac.hux[j].transpose() * k;
            }
        }
        // forward
        self.dir.ddx[0] = Vec10::zeros();
        for j in 0..np {
            let i = j.min(nc - 1);
            if j < nc {
                self.dir.ddu[j] = self.fac.k_mat[j] * self.dir.ddx[j] + self.fac.kv[j];
            }
            self.dir.ddx[j + 1] = self.data.a[j] * self.dir.ddx[j]
                + self.data.b[j] * self.dir.ddu[i]
                + self.dir.ct[j];
        }
    }

    /// The dynamics rows' multipliers of the direction in place:
    /// `y_j = −∂V_{j+1}/∂x`.
    fn dynamics_multipliers(&mut self) {
        let (np, nc) = (self.np, self.nc);
        for j in 0..np {
            let n = j + 1;
            let g = if n < nc {
                self.fac.p_head[n] * self.dir.ddx[n] + self.fac.px[n]
            } else {
                self.fac.pxx[n] * self.dir.ddx[n]
                    + self.fac.pxu[n] * self.dir.ddu[nc - 1]
                    + self.fac.px[n]
            };
            self.dir.pi[j] = -g;
        }
    }
}
