//! The SLSQP problem's evaluations: one rollout of the torques with forward
//! sensitivities `S_{j+1} = A_j S_j + B_j E_{σ(j)}` (cached per point) serves
//! the objective `f(τ, ξ)` with its gradient and the `10 Np` limit rows with
//! their Jacobian; slacks enter scaled, `ξ = XI_SCALE · η`. The contact rows
//! (`nr` per stage, [`crate::ocp::contact`]) are a second vector constraint,
//! `g_r(x_j, τ_{σ(j)}) − ξc_{j,g} ≤ 0` with gradient `gx S_j + gu E_{σ(j)}`
//! (`S_j` the state sensitivity at the stage's start), their slacks scaled by
//! `XI_C_SCALE`. It also remembers the best point seen that meets the hard
//! limits.

use crate::ocp::contact::{SLOTS, SLOT_INFO};
use crate::ocp::prediction::{split, PredictionWorkspace};
use crate::ocp::{Ocp, StageLinearization};
use crate::{Vec10, Vec5};
use biped_model::{r_matrix, relative_angles};
use nalgebra::DMatrix;
use std::time::Instant;

/// Largest hard-limit violation of a point counted as feasible when
/// remembering the best point seen [rad or N m].
pub(super) const FEASIBLE: f64 = 1e-6;
/// Largest hard-limit violation of the returned point before it is
/// replaced by the best feasible one (or reported infeasible).
pub(super) const ACCEPT: f64 = 1e-5;
/// Scale of the slack variables: NLopt sees `η = ξ / XI_SCALE`. SLSQP
/// starts from an identity Hessian, which in `η` puts a curvature of
/// `1 / XI_SCALE²` on `ξ`: the QP then prefers moving the torques to
/// using a slack until the BFGS update has learnt otherwise. Unscaled
/// (curvature 1, true curvature `2 l2`, often 0) the QP takes slack
/// steps that make the L1 merit function's directional derivative
/// vanish (its weight equals `l1` once a slack is used), and SLSQP stops
/// early at non-optimal points ("positive directional derivative").
/// On the knee fixture (tests/soft.rs) with exact penalties, 1e-4 takes
/// the hard problem's steps exactly; 1e-3 stops 3.6e-6 (relative) above
/// the optimum when every group is soft, 1e-2 and 1 far above it.
const XI_SCALE: f64 = 1e-4;
/// Scale of the contact slacks `ξc` (in N or N m, not rad). The joint-limit
/// argument above does not carry over: a contact slack that is used at the
/// optimum (a relaxed penalty) has true curvature `2 l2` (often 0) against
/// the `1 / XI_C_SCALE²` of the initial Hessian, and with a small scale
/// BFGS needs hundreds of iterations to unlearn it. Measured on the soft
/// instances of tests/contact.rs (`ssp toe soft, relaxed`: l1 1e-5, l2
/// 1e-6; `after impact all groups soft`: l1 1e-4, l2 0), started at the
/// hard problem's solution (see `backend`): 1e-2 converges with torques
/// 1.7e-4 N m from the optimum on the second, 1 within 2.1e-6 N m on both
/// (395 and 514 iterations after the hard phase), 10 faster (113, 129) but stops
/// (`RoundoffLimited`) 7e-6 relative above the optimum on the exact penalty
/// across the touchdown (l1 1e3).
const XI_C_SCALE: f64 = 1.0;

/// Shared evaluation cache: one rollout with sensitivities serves the
/// objective and the constraints at the same torques. All buffers are
/// allocated once per solve.
pub(super) struct Eval<'a> {
    ocp: &'a Ocp,
    ws: PredictionWorkspace,
    /// Number of torque variables, `5 Nc` (the slacks follow them).
    nu: usize,
    /// Soft groups `(k, l1, l2)`, in order of `k`.
    soft: Vec<(usize, f64, f64)>,
    /// Slot of group `k` among the soft groups (`None` when hard).
    slot: [Option<usize>; 5],
    last_u: Vec<f64>,
    have: bool,
    pub(super) u: Vec<Vec5>,
    pub(super) x: Vec<Vec10>,
    lin: Vec<StageLinearization>,
    /// dθ_j/dU, 5 × 5Nc per node (zero past the inputs node j depends on).
    s_theta: Vec<DMatrix<f64>>,
    /// Forward sensitivity of the full state and its successor, 10 × 5Nc.
    s: DMatrix<f64>,
    sn: DMatrix<f64>,
    /// `R dθ_j/dU`, 5 × 5Nc.
    rs: DMatrix<f64>,
    pub(super) evals: usize,
    pub(super) error: Option<String>,
    /// Exact cost ([`Ocp::cost`]) and torques of the best point seen that
    /// meets the hard limits (`INFINITY` while none).
    pub(super) best_f: f64,
    pub(super) best_u: Vec<f64>,
    pub(super) time_linearize: f64,
    /// Contact slots (the first `nr`) and their number.
    slots: [usize; SLOTS],
    pub(super) nr: usize,
    /// Soft contact groups `(g, l1, l2)`, and each group's index among them.
    soft_c: Vec<(usize, f64, f64)>,
    slot_c: [Option<usize>; 3],
    /// Full state sensitivity at each stage's start, 10 × 5Nc (contact only).
    s_full: Vec<DMatrix<f64>>,
}

impl<'a> Eval<'a> {
    pub(super) fn new(ocp: &'a Ocp) -> Self {
        let (np, nc) = (ocp.np(), ocp.nc());
        let nu = 5 * nc;
        let soft: Vec<(usize, f64, f64)> = ocp.soft_groups().collect();
        let mut slot = [None; 5];
        for (s, &(k, _, _)) in soft.iter().enumerate() {
            slot[k] = Some(s);
        }
        let (slots, nr) = ocp.contact_slots();
        let soft_c: Vec<(usize, f64, f64)> = ocp.soft_contact_groups().collect();
        let mut slot_c = [None; 3];
        for (s, &(g, _, _)) in soft_c.iter().enumerate() {
            slot_c[g] = Some(s);
        }
        let s_full = if nr > 0 {
            vec![DMatrix::zeros(10, nu); np]
        } else {
            Vec::new()
        };
        Self {
            slots,
            nr,
            soft_c,
            slot_c,
            s_full,
            ocp,
            ws: PredictionWorkspace::new(&ocp.model),
            nu,
            soft,
            slot,
            last_u: vec![f64::NAN; nu],
            have: false,
            u: vec![Vec5::zeros(); nc],
            x: vec![Vec10::zeros(); np],
            lin: vec![StageLinearization::default(); np],
            s_theta: vec![DMatrix::zeros(5, nu); np],
            s: DMatrix::zeros(10, nu),
            sn: DMatrix::zeros(10, nu),
            rs: DMatrix::zeros(5, nu),
            evals: 0,
            error: None,
            best_f: f64::INFINITY,
            best_u: vec![f64::NAN; nu],
            time_linearize: 0.0,
        }
    }

    /// Number of torque columns node `j` depends on.
    #[inline]
    fn ncol(&self, j: usize) -> usize {
        5 * (self.ocp.input_index(j) + 1)
    }

    /// Roll out the torques `uflat` (the first `5 Nc` variables) with
    /// sensitivities, unless cached.
    pub(super) fn ensure(&mut self, uflat: &[f64]) -> Result<(), String> {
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
        // forward sensitivities of the full state, 10 × 5Nc; the columns
        // of inputs not yet used are zero
        self.s.fill(0.0);
        self.sn.fill(0.0);
        let mut x = ocp.x0;
        for j in 0..np {
            let i = ocp.input_index(j);
            let ncol = 5 * (i + 1);
            ocp.linearize_stage(&mut self.ws, j, &x, &self.u[i], &mut self.lin[j])
                .map_err(|e| format!("stage {j}: {e}"))?;
            if self.nr > 0 {
                self.s_full[j].copy_from(&self.s);
            }
            let a = &self.lin[j].a;
            let b = &self.lin[j].b;
            // sn ← A s + B E_i (columns past ncol stay zero)
            for col in 0..ncol {
                for r in 0..10 {
                    let mut v = 0.0;
                    for k in 0..10 {
                        v += a[(r, k)] * self.s[(k, col)];
                    }
                    self.sn[(r, col)] = v;
                }
            }
            for c in 0..5 {
                for r in 0..10 {
                    self.sn[(r, 5 * i + c)] += b[(r, c)];
                }
            }
            std::mem::swap(&mut self.s, &mut self.sn);
            x = self.lin[j].x_next;
            if !x.iter().all(|v| v.is_finite()) {
                return Err(format!("non-finite predicted state at stage {j}"));
            }
            self.x[j] = x;
            self.s_theta[j].copy_from(&self.s.rows(0, 5));
        }
        self.evals += np;
        self.last_u.copy_from_slice(uflat);
        self.have = true;
        self.time_linearize += t.elapsed().as_secs_f64();
        Ok(())
    }

    /// Slack of node `j` (0-based) and soft slot `s` in the variables `z`.
    #[inline]
    fn xi(&self, z: &[f64], j: usize, s: usize) -> f64 {
        XI_SCALE * z[self.nu + j * self.soft.len() + s]
    }

    /// Contact slack of stage `j` and soft contact slot `s`.
    #[inline]
    fn xi_c(&self, z: &[f64], j: usize, s: usize) -> f64 {
        XI_C_SCALE * z[self.xi_c_col(j, s)]
    }

    /// Column of a contact slack.
    #[inline]
    fn xi_c_col(&self, j: usize, s: usize) -> usize {
        self.nu + self.ocp.np() * self.soft.len() + j * self.soft_c.len() + s
    }

    /// Penalty of the contact slacks, and its gradient into `g`.
    fn contact_slack_cost(&self, z: &[f64], g: Option<&mut [f64]>) -> f64 {
        let mut f = 0.0;
        let mut g = g;
        for j in 0..self.ocp.np() {
            for (s, &(_, l1, l2)) in self.soft_c.iter().enumerate() {
                let v = self.xi_c(z, j, s);
                f += l1 * v + l2 * v * v;
                if let Some(g) = g.as_deref_mut() {
                    g[self.xi_c_col(j, s)] = XI_C_SCALE * (l1 + 2.0 * l2 * v);
                }
            }
        }
        f
    }

    /// The contact rows `g_r − ξc_g` of every stage and their Jacobian
    /// (row-major, `z.len()` columns).
    pub(super) fn contact_constraints(
        &mut self,
        out: &mut [f64],
        z: &[f64],
        grad: Option<&mut [f64]>,
    ) -> Result<(), String> {
        let nu = self.nu;
        self.ensure(&z[..nu])?;
        let (np, nr) = (self.ocp.np(), self.nr);
        for j in 0..np {
            for r in 0..nr {
                let s = self.slots[r];
                let xi = self.slot_c[SLOT_INFO[s].0].map_or(0.0, |k| self.xi_c(z, j, k));
                out[nr * j + r] = self.lin[j].contact.g[s] - xi;
            }
        }
        if let Some(g) = grad {
            let n = z.len();
            g.iter_mut().for_each(|v| *v = 0.0);
            for j in 0..np {
                let c = &self.lin[j].contact;
                let i = self.ocp.input_index(j);
                let ncol = 5 * (i + 1);
                for r in 0..nr {
                    let s = self.slots[r];
                    let gr = &mut g[(nr * j + r) * n..(nr * j + r + 1) * n];
                    for col in 0..ncol {
                        let mut v = 0.0;
                        for k in 0..10 {
                            v += c.gx[(s, k)] * self.s_full[j][(k, col)];
                        }
                        gr[col] = v;
                    }
                    for cc in 0..5 {
                        gr[5 * i + cc] += c.gu[(s, cc)];
                    }
                    if let Some(k) = self.slot_c[SLOT_INFO[s].0] {
                        gr[self.xi_c_col(j, k)] = -XI_C_SCALE;
                    }
                }
            }
        }
        Ok(())
    }

    pub(super) fn objective(&mut self, z: &[f64], grad: Option<&mut [f64]>) -> Result<f64, String> {
        let nu = self.nu;
        self.ensure(&z[..nu])?;
        let ocp = self.ocp;
        let ns = self.soft.len();
        let tracking = ocp.tracking_cost(&self.u, &self.x);
        let mut f = tracking;
        for j in 0..ocp.np() {
            for (s, &(_, l1, l2)) in self.soft.iter().enumerate() {
                let v = self.xi(z, j, s);
                f += l1 * v + l2 * v * v;
            }
        }
        let mut grad = grad;
        if let Some(g) = grad.as_deref_mut() {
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
                for col in 0..self.ncol(j) {
                    let mut v = 0.0;
                    for k in 0..5 {
                        v += e[k] * st[(k, col)];
                    }
                    g[col] += v;
                }
                for (s, &(_, l1, l2)) in self.soft.iter().enumerate() {
                    g[nu + j * ns + s] = XI_SCALE * (l1 + 2.0 * l2 * self.xi(z, j, s));
                }
            }
        }
        if !self.soft_c.is_empty() {
            f += self.contact_slack_cost(z, grad);
        }
        // remember the best point seen that meets the hard limits, by its
        // exact cost (penalty at the best slack, ≤ f where the soft rows hold)
        if ocp.max_violation(&self.u, &self.x, None) <= FEASIBLE {
            let exact = tracking + ocp.penalty(&self.u, &self.x);
            if exact.is_finite() && exact < self.best_f {
                self.best_f = exact;
                self.best_u.copy_from_slice(&z[..nu]);
            }
        }
        Ok(f)
    }

    pub(super) fn constraints(
        &mut self,
        out: &mut [f64],
        z: &[f64],
        grad: Option<&mut [f64]>,
    ) -> Result<(), String> {
        let nu = self.nu;
        self.ensure(&z[..nu])?;
        let ocp = self.ocp;
        let np = ocp.np();
        let ns = self.soft.len();
        for j in 0..np {
            let (th, _) = split(&self.x[j]);
            let q = relative_angles(&th);
            for k in 0..5 {
                let xi = self.slot[k].map_or(0.0, |s| self.xi(z, j, s));
                out[10 * j + k] = q[k] - ocp.q_max[k] - xi;
                out[10 * j + 5 + k] = ocp.q_min[k] - q[k] - xi;
            }
        }
        if let Some(g) = grad {
            let n = z.len();
            let r = r_matrix();
            for j in 0..np {
                let ncol = self.ncol(j);
                let st = &self.s_theta[j];
                for col in 0..ncol {
                    for k in 0..5 {
                        let mut v = 0.0;
                        for m in 0..5 {
                            v += r[(k, m)] * st[(m, col)];
                        }
                        self.rs[(k, col)] = v;
                    }
                }
                for k in 0..5 {
                    for (row, sign) in [(10 * j + k, 1.0), (10 * j + 5 + k, -1.0)] {
                        let gr = &mut g[row * n..(row + 1) * n];
                        for col in 0..ncol {
                            gr[col] = sign * self.rs[(k, col)];
                        }
                        gr[ncol..].iter_mut().for_each(|v| *v = 0.0);
                        if let Some(s) = self.slot[k] {
                            gr[nu + j * ns + s] = -XI_SCALE;
                        }
                    }
                }
            }
        }
        Ok(())
    }
}
