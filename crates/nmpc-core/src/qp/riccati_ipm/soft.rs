//! The soft rows of the Riccati QP, eliminated at their stage as HPIPM does.
//!
//! Per soft component (weights `Σu`, `Σl` of the upper/lower rows, `Σ0` of
//! `−ξ ≤ 0`, `δq = (RΔθ)_k`), ξ-stationarity
//! `h(ξ+δξ) + l1 − λu⁺ − λl⁺ − λ0⁺ = 0` gives
//! `δξ = ((Σu − Σl) δq + e)/D`, `D = Σu + Σl + Σ0 + h`; the row `R_k` then
//! carries the weight [`RiccatiQp::soft_hessian_weights`] in the recursion.
//! The slacks `ξ` are absolute (not steps): `ns` per node.

use super::RiccatiQp;
use crate::ocp::prediction::split;
use crate::Vec10;
use biped_model::relative_angles;

/// Soft groups and their rows: the first `ns` entries of `groups` as
/// `(k, l1, l2)`, the ξ-Hessian `h = 2 l2 + max(ε, 1e-12)` of each, and per
/// node (index n = 1..Np) and group g < ns: the slack ξ (absolute), slack
/// and multiplier of the row `−ξ ≤ 0`, its barrier weight, the merged
/// weights `wh` the recursion sees, the row's residual, the directions and
/// corrector, and the affine part `e/D` of δξ.
#[derive(Default)]
pub(super) struct SoftRows {
    pub(super) ns: usize,
    pub(super) groups: [(usize, f64, f64); 5],
    pub(super) h_xi: [f64; 5],
    pub(super) xi: Vec<[f64; 5]>,
    pub(super) s0: Vec<[f64; 5]>,
    pub(super) l0: Vec<[f64; 5]>,
    pub(super) w0: Vec<[f64; 5]>,
    pub(super) wh: Vec<[f64; 10]>,
    pub(super) rs0: Vec<[f64; 5]>,
    pub(super) dxi: Vec<[f64; 5]>,
    pub(super) ds0: Vec<[f64; 5]>,
    pub(super) dl0: Vec<[f64; 5]>,
    pub(super) corr0: Vec<[f64; 5]>,
    pub(super) exi: Vec<[f64; 5]>,
}

impl RiccatiQp {
    /// `wh` from `wn`, `w0`: a soft component's pair merges into the upper
    /// slot, `Σu + Σl − (Σl − Σu)²/D` with `D = Σu + Σl + Σ0 + h`, in the
    /// cancellation-free form `(4 Σu Σl + (Σu + Σl)(Σ0 + h)) / D`.
    pub(super) fn soft_hessian_weights(&mut self) {
        for n in 1..=self.np {
            self.soft.wh[n] = self.ipm.wn[n];
            for g in 0..self.soft.ns {
                let k = self.soft.groups[g].0;
                let (wu, wl) = (self.ipm.wn[n][k], self.ipm.wn[n][5 + k]);
                let d0 = self.soft.w0[n][g] + self.soft.h_xi[g];
                self.soft.wh[n][k] = (4.0 * wu * wl + (wu + wl) * d0) / (wu + wl + d0);
                self.soft.wh[n][5 + k] = 0.0;
            }
        }
    }

    /// [`Self::node_rows`] with the current slacks: a soft group's rows read
    /// `±RΔθ − ξ − b`.
    #[inline]
    pub(super) fn node_rows_soft<const SOFT: bool>(&self, n: usize, dx: &Vec10) -> [f64; 10] {
        let ns = if SOFT { self.soft.ns } else { 0 };
        let mut r = self.node_rows(n, dx);
        for g in 0..ns {
            let k = self.soft.groups[g].0;
            r[k] -= self.soft.xi[n][g];
            r[5 + k] -= self.soft.xi[n][g];
        }
        r
    }

    /// Replace the interior point's slacks by the best ones for its Δ: the
    /// penalty increases in ξ ≥ 0, so that is the linearized excess
    /// `max(0, δq − b_u, −δq − b_l)`. The IPM leaves `ξ ≈ μ/l1` on rows whose
    /// limit is inactive, which would read as penalty in the merit model.
    #[inline(never)]
    pub(super) fn polish_slacks(&mut self) {
        if self.rows.nsc > 0 {
            self.stage_rows_polish();
        }
        if self.soft.ns == 0 {
            return;
        }
        for n in 1..=self.np {
            let r = self.node_rows(n, &self.ipm.dx[n]);
            for g in 0..self.soft.ns {
                let k = self.soft.groups[g].0;
                self.soft.xi[n][g] = 0.0f64.max(r[k]).max(r[5 + k]);
            }
        }
    }

    /// After the vector pass: each node's `δξ` (back-substituted), `δs`,
    /// `δλ` of its rows; returns `amax` lowered to the largest step that
    /// keeps those slacks and multipliers positive.
    pub(super) fn node_directions<const SOFT: bool>(&mut self, sigma_mu: f64, amax: f64) -> f64 {
        let ns = if SOFT { self.soft.ns } else { 0 };
        let np = self.np;
        let mut amax = amax;
        for n in 1..=np {
            let (dth, _) = split(&self.dir.ddx[n]);
            let mut q = relative_angles(&dth);
            let mut ql = -q;
            for g in 0..ns {
                // back-substitution of δξ; rows ±δq − δξ and −δξ
                let k = self.soft.groups[g].0;
                let (wu, wl) = (self.ipm.wn[n][k], self.ipm.wn[n][5 + k]);
                let d = wu + wl + self.soft.w0[n][g] + self.soft.h_xi[g];
                let dxi = (wu - wl) / d * q[k] + self.soft.exi[n][g];
                self.soft.dxi[n][g] = dxi;
                let ds = dxi - self.soft.rs0[n][g];
                let rc = self.soft.l0[n][g] * self.soft.s0[n][g] + self.soft.corr0[n][g] - sigma_mu;
                let dl = -(rc + self.soft.l0[n][g] * ds) / self.soft.s0[n][g];
                self.soft.ds0[n][g] = ds;
                self.soft.dl0[n][g] = dl;
                if ds < 0.0 {
                    amax = amax.min(-self.soft.s0[n][g] / ds);
                }
                if dl < 0.0 {
                    amax = amax.min(-self.soft.l0[n][g] / dl);
                }
                q[k] -= dxi;
                ql[k] -= dxi;
            }
            for k in 0..10 {
                let cd = if k < 5 { q[k] } else { ql[k - 5] };
                let ds = -self.dir.rs_node[n][k] - cd;
                let rc = self.ipm.ln[n][k] * self.ipm.sn[n][k] + self.dir.corr_n[n][k] - sigma_mu;
                let dl = -(rc + self.ipm.ln[n][k] * ds) / self.ipm.sn[n][k];
                self.dir.dsn[n][k] = ds;
                self.dir.dln[n][k] = dl;
                if ds < 0.0 {
                    amax = amax.min(-self.ipm.sn[n][k] / ds);
                }
                if dl < 0.0 {
                    amax = amax.min(-self.ipm.ln[n][k] / dl);
                }
            }
        }
        amax
    }
}
