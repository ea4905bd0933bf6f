//! Warm start of the interior point from the previous QP's solution, only
//! when the problem has contact rows (without them the interior point starts
//! cold, as before, so those results do not change).
//!
//! After a solve that ran the interior point, its slacks and multipliers of
//! every row (q, τ, soft q slacks, contact rows and their slacks) are kept,
//! with the torques the step leads to, `u + Δτ`. The next QP starts from
//! them as they are (the next SQP iteration: its torques equal those after
//! a full step, are near them after a shorter one) or shifted by one stage,
//! the last repeated (the next tick, which the controller shifted by one
//! control interval: the RTI case), whichever alignment's torques are
//! nearer the QP's. (When neither fits — a new problem, a re-phased
//! reference — the start is merely worse.) The interior point then starts at `Δ = 0` with
//! those slacks and multipliers, each pair moved off the boundary as
//! HPIPM's warm start does, here to `s λ ≥ μ_w` = [`WARM_MU`] by raising
//! the smaller of the two ([`recentre`]). A solve that ends otherwise (the
//! equality shortcut, a failure) forgets the kept solution, so the next QP
//! starts cold.
//!
//! The start only changes the interior point's path, never its answer: the
//! start's row and dynamics residuals are closed by the infeasible-start
//! iteration, and the stopping test is the same.
//!
//! Measured (paper replay of the `nmpc/*_contact/20x10` bench, every
//! contact group soft): mean interior-point iterations per RTI tick 5.2
//! cold → 3.5 warm; per converged tick 15.6 → 11.8.

use super::RiccatiQp;
use crate::ocp::contact::SLOTS;
use crate::qp::QpData;
use crate::Vec5;

/// The complementarity floor of a warm start.
pub(super) const WARM_MU: f64 = 1e-3;

/// The kept solution: torques after the full step, and every row's slack
/// and multiplier (and soft slacks), in the solver's own layout.
#[derive(Default)]
pub(super) struct WarmStart {
    /// whether the vectors below hold a solution
    valid: bool,
    /// the torques of the QP being solved (copied at load)
    u_cur: Vec<Vec5>,
    /// `u + Δτ` of the kept solution
    u_next: Vec<Vec5>,
    /// shift of the QP being solved against the kept one (0 or 1); None: cold
    shift: Option<usize>,
    sn: Vec<[f64; 10]>,
    ln: Vec<[f64; 10]>,
    su: Vec<[f64; 10]>,
    lu: Vec<[f64; 10]>,
    xi: Vec<[f64; 5]>,
    s0: Vec<[f64; 5]>,
    l0: Vec<[f64; 5]>,
    rs: Vec<[f64; SLOTS]>,
    rl: Vec<[f64; SLOTS]>,
    rxi: Vec<[f64; 3]>,
    rs0: Vec<[f64; 3]>,
    rl0: Vec<[f64; 3]>,
}

/// `v[k] ← src[k + shift]` (the last entry repeated past the end).
fn shifted<T: Copy>(dst: &mut [T], src: &[T], shift: usize, first: usize) {
    let n = src.len();
    for k in first..dst.len() {
        dst[k] = src[(k + shift).min(n - 1)];
    }
}

/// A slack–multiplier pair moved off the boundary: both positive, and if
/// their product is below `μ_w`, the smaller of the two raised so that it is
/// `μ_w` (an inactive row keeps its slack and gets the multiplier `μ_w/s`,
/// an active one keeps its multiplier and gets the slack `μ_w/λ`).
#[inline]
fn recentre(s: &mut f64, l: &mut f64) {
    let mu_w = WARM_MU;
    *s = s.max(1e-12);
    *l = l.max(1e-12);
    if *s * *l < mu_w {
        if *s >= *l {
            *l = mu_w / *s;
        } else {
            *s = mu_w / *l;
        }
    }
}

impl RiccatiQp {
    /// At load: how the QP of `d` continues the kept solution (shift 0 or
    /// 1, the nearer; see the module documentation). Nothing without
    /// contact rows.
    pub(super) fn warm_detect(&mut self, d: &QpData) {
        let w = &mut self.warm;
        w.shift = None;
        if self.rows.nr == 0 {
            w.valid = false;
            return;
        }
        w.u_cur.clear();
        w.u_cur.extend_from_slice(d.u);
        if !w.valid || w.u_next.len() != d.u.len() || d.u.is_empty() {
            return;
        }
        w.shift = Some(crate::qp::nearer_alignment(d.u, &w.u_next));
    }

    /// Keep the interior point's solution for the next QP (contact rows only).
    pub(super) fn warm_keep(&mut self) {
        if self.rows.nr == 0 {
            return;
        }
        let w = &mut self.warm;
        w.u_next.clear();
        w.u_next
            .extend(w.u_cur.iter().zip(&self.ipm.du).map(|(u, du)| u + du));
        w.sn.clone_from(&self.ipm.sn);
        w.ln.clone_from(&self.ipm.ln);
        w.su.clone_from(&self.ipm.su);
        w.lu.clone_from(&self.ipm.lu);
        w.xi.clone_from(&self.soft.xi);
        w.s0.clone_from(&self.soft.s0);
        w.l0.clone_from(&self.soft.l0);
        w.rs.clone_from(&self.rows.s);
        w.rl.clone_from(&self.rows.l);
        w.rxi.clone_from(&self.rows.xi);
        w.rs0.clone_from(&self.rows.s0);
        w.rl0.clone_from(&self.rows.l0);
        w.valid = true;
    }

    /// Forget the kept solution (a QP solved otherwise, or failed).
    pub(super) fn warm_forget(&mut self) {
        self.warm.valid = false;
    }

    /// After the cold start of [`Self::ipm_start`]: replace the slacks and
    /// multipliers by the kept ones (shifted, re-centred) if there are any;
    /// `Δ = 0` and the dynamics residual stay as they are.
    pub(super) fn warm_apply(&mut self) {
        let Some(sh) = self.warm.shift.filter(|_| self.warm.valid) else {
            return;
        };
        let w = &self.warm;
        shifted(&mut self.ipm.sn, &w.sn, sh, 1);
        shifted(&mut self.ipm.ln, &w.ln, sh, 1);
        shifted(&mut self.ipm.su, &w.su, sh, 0);
        shifted(&mut self.ipm.lu, &w.lu, sh, 0);
        shifted(&mut self.rows.s, &w.rs, sh, 0);
        shifted(&mut self.rows.l, &w.rl, sh, 0);
        shifted(&mut self.rows.xi, &w.rxi, sh, 0);
        shifted(&mut self.rows.s0, &w.rs0, sh, 0);
        shifted(&mut self.rows.l0, &w.rl0, sh, 0);
        if self.soft.ns > 0 {
            shifted(&mut self.soft.xi, &w.xi, sh, 1);
            shifted(&mut self.soft.s0, &w.s0, sh, 1);
            shifted(&mut self.soft.l0, &w.l0, sh, 1);
        }
        for n in 1..=self.np {
            for k in 0..10 {
                recentre(&mut self.ipm.sn[n][k], &mut self.ipm.ln[n][k]);
            }
            for g in 0..self.soft.ns {
                recentre(&mut self.soft.s0[n][g], &mut self.soft.l0[n][g]);
                self.soft.xi[n][g] = self.soft.xi[n][g].max(0.0);
            }
        }
        for i in 0..self.nc {
            for k in 0..10 {
                recentre(&mut self.ipm.su[i][k], &mut self.ipm.lu[i][k]);
            }
        }
        let r = &mut self.rows;
        for j in 0..self.np {
            for s in (0..SLOTS).filter(|&s| r.on[s]) {
                recentre(&mut r.s[j][s], &mut r.l[j][s]);
            }
            for g in (0..3).filter(|&g| r.soft[g].is_some()) {
                recentre(&mut r.s0[j][g], &mut r.l0[j][g]);
                r.xi[j][g] = r.xi[j][g].max(0.0);
            }
        }
    }
}
