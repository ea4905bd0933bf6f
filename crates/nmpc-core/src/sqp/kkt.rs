//! The SQP's measures of an iterate and its globalization.
//!
//! Termination, as IPOPT: primal infeasibility (largest defect or hard bound
//! violation) ≤ `tol_primal`, scaled stationarity `‖∇f + ∇cᵀy‖∞ / s_d ≤ tol_dual`
//! with `s_d = max(100, ‖y‖₁/m)/100` (over all rows but `ξ ≥ 0`, whose
//! multiplier is eliminated from the ξ-stationarity), and complementarity
//! ≤ `tol_compl` (`kkt_measures`).
//!
//! Globalization: a backtracking line search (`LineSearch`) on the exact
//! L1 merit `φ(z) = f(z) + μ (‖d‖₁ + ‖hard bound violations‖₁)` with `μ`
//! above the largest multiplier of those rows (`merit_multiplier`; Armijo
//! condition on the directional derivative `∇fᵀΔz − μ ·infeasibility`); `f`
//! includes the soft-limit penalty at the excess, whose model decrease is
//! bounded by convexity as `P_QP(ξ) − P(z)`.

use crate::backend::all_finite;
use crate::ocp::contact::SLOT_INFO;
use crate::ocp::prediction::{split, PredictionWorkspace};
use crate::ocp::{Ocp, StageLinearization};
use crate::qp::layout::R_ENTRIES;
use crate::qp::{QpLayout, QpStep};
use crate::sqp::settings::SqpSettings;
use crate::{Vec10, Vec5};
use biped_model::relative_angles;

/// Scaled stationarity, complementarity of the multipliers `y` at the
/// linearization point, and the max bound violation.
pub(crate) fn kkt_measures(
    ocp: &Ocp,
    u: &[Vec5],
    x: &[Vec10],
    lin: &[StageLinearization],
    y: &[f64],
) -> (f64, f64) {
    let l = QpLayout::of(ocp);
    let (np, nc) = (l.np, l.nc);
    let (q_u, q_l) = (l.q_upper(), l.q_lower());
    let yd = |j: usize| Vec10::from_fn(|r, _| y[10 * j + r]);
    let mut res = input_stationarity(ocp, &l, u, lin, y);
    for node in 1..=np {
        let j = node - 1;
        let (th, _) = split(&x[j]);
        let mut g = Vec10::zeros();
        let gt = (ocp.w2 * (th - ocp.stages[j].theta_ref)) * 2.0;
        g.fixed_rows_mut::<5>(0).copy_from(&gt);
        g += yd(j);
        if node < np {
            g -= lin[node].a.transpose() * yd(node);
        }
        for &(k, c, v) in R_ENTRIES.iter() {
            g[c] += v * (y[q_u + 5 * j + k] - y[q_l + 5 * j + k]);
        }
        if l.nr > 0 && node < np {
            g += contact_gradient(ocp, &l, &lin[node], y, node).0;
        }
        res = res.max(g.amax());
    }
    // IPOPT's scaling s_d over the multipliers, without those of `ξ ≥ 0`
    // (eliminated below; they equal l1 wherever a soft limit is inactive and
    // would loosen the tolerances by the penalty's size)
    let y_c = &y[l.contact_rows()..l.xi_c_rows()];
    let y_rows = &y[..l.xi_rows()];
    let m = (y_rows.len() + y_c.len()).max(1) as f64;
    let y1: f64 = y_rows.iter().chain(y_c).map(|v| v.abs()).sum();
    let sd = (100.0f64).max(y1 / m) / 100.0;
    // per node: soft groups' stationarity in ξ, l1 + 2 l2 ξ − y_up − y_lo −
    // y_ξ = 0 with y_ξ ≥ 0, y_ξ ξ = 0, at the best slack ξ = excess(q). The
    // multiplier y_ξ of `ξ ≥ 0` is eliminated at its best value max(0, rest),
    // its complementarity y_ξ ξ counted ([`eliminated_slack_multiplier`]):
    // an interior point leaves `ξ ≥ 0` rows
    // that are weakly active (l1 = 0, ξ = 0) with y_ξ ≈ ξ ≈ √μ, which must
    // not read as a dual residual. Then complementarity y_i · slack_i of the
    // q rows (relaxed by ξ for soft groups) and of the torque rows.
    let mut compl: f64 = 0.0;
    for j in 0..np {
        let q = relative_angles(&split(&x[j]).0);
        let mut xi = [0.0f64; 5];
        for (k, l1, l2) in ocp.soft_groups() {
            xi[k] = ocp.q_excess(k, q[k]);
            let rest = l1 + 2.0 * l2 * xi[k] - y[q_u + 5 * j + k] - y[q_l + 5 * j + k];
            let (r, c) = eliminated_slack_multiplier(rest, xi[k]);
            res = res.max(r);
            compl = compl.max(c);
        }
        for k in 0..5 {
            compl = compl.max((y[q_u + 5 * j + k] * (ocp.q_max[k] + xi[k] - q[k]).max(0.0)).abs());
            compl = compl.max((y[q_l + 5 * j + k] * (q[k] - ocp.q_min[k] + xi[k]).max(0.0)).abs());
        }
    }
    for i in 0..nc {
        compl = compl.max(tau_complementarity(ocp, &l, &u[i], y, i));
    }
    if l.nr > 0 {
        contact_measures(ocp, &l, lin, y, &mut res, &mut compl);
    }
    (res / sd, compl / sd)
}

/// A soft slack's ξ-stationarity `rest − y_ξ = 0` (`rest = l1 + 2 l2 ξ −
/// Σ y_rows`) with the multiplier of `ξ ≥ 0` eliminated at its best value
/// `y_ξ = max(0, rest)`: returns (stationarity residual `max(0, −rest)`,
/// complementarity `y_ξ ξ`). A slack at a tiny excess (an active row met to
/// 1e-11 at a degenerate optimum, row multiplier below l1) is then a
/// complementarity of `l1·1e-11`, not a stationarity residual of `l1`, which
/// no SQP step can remove (it left such ticks at `max_iterations`).
fn eliminated_slack_multiplier(rest: f64, xi: f64) -> (f64, f64) {
    ((-rest).max(0.0), rest.max(0.0) * xi)
}

/// Stationarity residual (unscaled) in the free torques.
fn input_stationarity(
    ocp: &Ocp,
    l: &QpLayout,
    u: &[Vec5],
    lin: &[StageLinearization],
    y: &[f64],
) -> f64 {
    let (np, nc) = (l.np, l.nc);
    let (t_u, t_l) = (l.tau_upper(), l.tau_lower());
    let yd = |j: usize| Vec10::from_fn(|r, _| y[10 * j + r]);
    let mut res: f64 = 0.0;
    for i in 0..nc {
        let mut g = (ocp.w1 * (u[i] - ocp.tau_ref[i])) * 2.0;
        for j in 0..np {
            if ocp.input_index(j) == i {
                g -= lin[j].b.transpose() * yd(j);
            }
        }
        for c in 0..5 {
            g[c] += y[t_u + 5 * i + c] - y[t_l + 5 * i + c];
        }
        if l.nr > 0 {
            for j in (0..np).filter(|&j| ocp.input_index(j) == i) {
                g += contact_gradient(ocp, l, &lin[j], y, j).1;
            }
        }
        res = res.max(g.amax());
    }
    res
}

/// Complementarity of input `i`'s torque rows.
fn tau_complementarity(ocp: &Ocp, l: &QpLayout, u: &Vec5, y: &[f64], i: usize) -> f64 {
    let (t_u, t_l) = (l.tau_upper(), l.tau_lower());
    let mut compl: f64 = 0.0;
    for c in 0..5 {
        compl = compl.max((y[t_u + 5 * i + c] * (ocp.tau_max[c] - u[c]).max(0.0)).abs());
        compl = compl.max((y[t_l + 5 * i + c] * (u[c] - ocp.tau_min[c]).max(0.0)).abs());
    }
    compl
}

/// `(gxᵀ y_c, guᵀ y_c)`: the contact rows' part of the stationarity of
/// stage `j`'s start node and torque.
fn contact_gradient(
    ocp: &Ocp,
    l: &QpLayout,
    lin: &StageLinearization,
    y: &[f64],
    j: usize,
) -> (Vec10, Vec5) {
    let slots = ocp.contact_slots().0;
    let (mut gx, mut gu) = (Vec10::zeros(), Vec5::zeros());
    for (r, &s) in slots.iter().enumerate().take(l.nr) {
        let yr = y[l.contact_rows() + l.nr * j + r];
        gx += lin.contact.gx.row(s).transpose() * yr;
        gu += lin.contact.gu.row(s).transpose() * yr;
    }
    (gx, gu)
}

/// The contact rows' ξ-stationarity (soft groups, at the best slack, the
/// multiplier of `ξc ≥ 0` eliminated as for the q groups) into `res` and
/// their complementarity `y_r · (ξ_g − g_r)` into `compl`.
fn contact_measures(
    ocp: &Ocp,
    l: &QpLayout,
    lin: &[StageLinearization],
    y: &[f64],
    res: &mut f64,
    compl: &mut f64,
) {
    let slots = ocp.contact_slots().0;
    for j in 0..l.np {
        let rows = &lin[j].contact.g;
        let base = l.contact_rows() + l.nr * j;
        let mut xi = [0.0f64; 3];
        for (g, l1, l2) in ocp.soft_contact_groups() {
            xi[g] = ocp.contact_excess(j, g, rows);
            let ysum: f64 = (0..l.nr)
                .filter(|&r| SLOT_INFO[slots[r]].0 == g)
                .map(|r| y[base + r])
                .sum();
            let rest = l1 + 2.0 * l2 * xi[g] - ysum;
            let (r, c) = eliminated_slack_multiplier(rest, xi[g]);
            *res = res.max(r);
            *compl = compl.max(c);
        }
        for (r, &s) in slots.iter().enumerate().take(l.nr) {
            let g = SLOT_INFO[s].0;
            *compl = compl.max((y[base + r] * (xi[g] - rows[s]).max(0.0)).abs());
        }
    }
}

/// L1 infeasibility: defects and bound violations (hard limits only; the
/// soft groups' excess is a slack, priced in the objective).
pub(crate) fn infeasibility_l1(ocp: &Ocp, u: &[Vec5], x: &[Vec10], gaps: &[Vec10]) -> f64 {
    let mut s = 0.0;
    for g in gaps {
        s += g.iter().map(|v| v.abs()).sum::<f64>();
    }
    for ui in u {
        for k in 0..5 {
            s += (ui[k] - ocp.tau_max[k]).max(0.0) + (ocp.tau_min[k] - ui[k]).max(0.0);
        }
    }
    for xj in x {
        let (th, _) = split(xj);
        let q = relative_angles(&th);
        for k in (0..5).filter(|&k| ocp.is_hard(k)) {
            s += (q[k] - ocp.q_max[k]).max(0.0) + (ocp.q_min[k] - q[k]).max(0.0);
        }
    }
    if ocp.has_contact() {
        s += ocp.contact_hard_violation(u, x).0;
    }
    s
}

/// Penalty `Σ l1 ξ + l2 ξ²` of the QP's slacks (layout of [`QpStep::xi`]:
/// `ns` per node, then `nsc` contact slacks per stage).
pub(crate) fn qp_slack_penalty(ocp: &Ocp, xi: &[f64]) -> f64 {
    let (ns, np) = (ocp.n_soft(), ocp.np());
    let nsc = ocp.soft_contact_groups().count();
    let mut c = 0.0;
    if ns > 0 {
        for row in xi[..ns * np].chunks(ns) {
            for (g, (_, l1, l2)) in ocp.soft_groups().enumerate() {
                let v = row[g].max(0.0);
                c += l1 * v + l2 * v * v;
            }
        }
    }
    if nsc > 0 {
        for row in xi[ns * np..].chunks(nsc) {
            for (g, (_, l1, l2)) in ocp.soft_contact_groups().enumerate() {
                let v = row[g].max(0.0);
                c += l1 * v + l2 * v * v;
            }
        }
    }
    c
}

/// Largest multiplier of the rows the merit's infeasibility measures:
/// dynamics, hard q limits, torque limits (the soft rows always hold).
pub(crate) fn merit_multiplier(ocp: &Ocp, y: &[f64]) -> f64 {
    let l = QpLayout::of(ocp);
    let (q_u, q_l) = (l.q_upper(), l.q_lower());
    let mut m = y[..l.dyn_rows()]
        .iter()
        .chain(&y[l.tau_upper()..l.xi_rows()])
        .fold(0.0f64, |m, v| m.max(v.abs()));
    for j in 0..l.np {
        for k in (0..5).filter(|&k| ocp.is_hard(k)) {
            m = m
                .max(y[q_u + 5 * j + k].abs())
                .max(y[q_l + 5 * j + k].abs());
        }
    }
    let slots = ocp.contact_slots().0;
    for j in 0..l.np {
        for (r, &s) in slots.iter().enumerate().take(l.nr) {
            if ocp.contact_hard(SLOT_INFO[s].0) {
                m = m.max(y[l.contact_rows() + l.nr * j + r].abs());
            }
        }
    }
    m
}

/// `∇f(z)ᵀ Δz` of the objective.
pub(crate) fn grad_dot_step(ocp: &Ocp, u: &[Vec5], x: &[Vec10], du: &[Vec5], dx: &[Vec10]) -> f64 {
    let mut g = 0.0;
    for i in 0..u.len() {
        g += ((ocp.w1 * (u[i] - ocp.tau_ref[i])) * 2.0).dot(&du[i]);
    }
    for j in 0..x.len() {
        let (th, _) = split(&x[j]);
        let (dth, _) = split(&dx[j]);
        g += ((ocp.w2 * (th - ocp.stages[j].theta_ref)) * 2.0).dot(&dth);
    }
    g
}
/// The trial points of the line search (workspace, sized to the problem).
#[derive(Default)]
pub(crate) struct LineSearch {
    /// Trial torques.
    pub(crate) u: Vec<Vec5>,
    /// Trial states.
    pub(crate) x: Vec<Vec10>,
    /// Defects at the trial point.
    pub(crate) gaps: Vec<Vec10>,
    /// `(tracking cost, penalty)` at the trial point `(u, x)`, when the last
    /// trial evaluated them: the SQP's next iterate is usually that point
    /// (bit for bit), whose costs the next line search then reuses.
    at_trial: Option<(f64, f64)>,
}

impl LineSearch {
    /// Workspace for `np` nodes and `nc` inputs.
    pub(crate) fn new(np: usize, nc: usize) -> Self {
        Self {
            u: vec![Vec5::zeros(); nc],
            x: vec![Vec10::zeros(); np],
            gaps: vec![Vec10::zeros(); np],
            at_trial: None,
        }
    }

    /// Forget the last trial's costs (at the start of every solve: the
    /// problem may have changed, the point not).
    pub(crate) fn forget(&mut self) {
        self.at_trial = None;
    }

    /// `ocp.cost(u, x)`, from the last trial's costs when it is that point.
    pub(crate) fn cost_at(&self, ocp: &Ocp, u: &[Vec5], x: &[Vec10]) -> f64 {
        let (track, pen) = self.costs_at(ocp, u, x);
        track + pen
    }

    /// `(tracking cost, penalty)` at `(u, x)`: those of the last trial when it
    /// is the same point bit for bit, else evaluated.
    fn costs_at(&self, ocp: &Ocp, u: &[Vec5], x: &[Vec10]) -> (f64, f64) {
        match self.at_trial {
            Some(c) if same_bits(&self.u, u) && same_bits(&self.x, x) => c,
            _ => (ocp.tracking_cost(u, x), ocp.penalty(u, x)),
        }
    }

    /// Backtracking from `α = 1` (halving) on the L1 merit with weight `mu`
    /// along `step` from `(u, x)` with defects `gaps`, until the Armijo
    /// condition holds or `α ≤ min_step`; returns `α`. Each trial rolls the
    /// stages out once (`evals += Np`).
    pub(crate) fn backtrack(
        &mut self,
        ocp: &Ocp,
        ws: &mut PredictionWorkspace,
        (u, x, gaps): (&[Vec5], &[Vec10], &[Vec10]),
        step: &QpStep,
        mu: f64,
        s: &SqpSettings,
        evals: &mut usize,
    ) -> f64 {
        let (np, nc) = (ocp.np(), ocp.nc());
        let du = |i: usize| step.du[i];
        let dx = |j: usize| step.dx[j];
        let mut alpha = 1.0;
        // `ocp.cost` is `tracking_cost + penalty`, summed in this order
        let (track0, pen0) = self.costs_at(ocp, u, x);
        let f0 = track0 + pen0;
        let inf0 = infeasibility_l1(ocp, u, x, gaps);
        let phi0 = f0 + mu * inf0;
        // the soft penalty is convex along the step and the QP's
        // slacks bound the excess at the full step, so
        // P(α) ≤ P(0) + α (P_qp − P(0)): a valid model decrease
        let pen_step = if ocp.has_soft() || ocp.soft_contact_groups().next().is_some() {
            qp_slack_penalty(ocp, &step.xi) - pen0
        } else {
            0.0
        };
        let grad_dz = grad_dot_step(ocp, u, x, &step.du, &step.dx) + pen_step;
        let dphi = grad_dz - mu * inf0;
        loop {
            self.at_trial = None;
            for i in 0..nc {
                self.u[i] = u[i] + du(i) * alpha;
            }
            for j in 0..np {
                self.x[j] = x[j] + dx(j) * alpha;
            }
            let mut ok = true;
            let mut xp = ocp.x0;
            for j in 0..np {
                match ocp.stage(ws, j, &xp, &self.u[ocp.input_index(j)]) {
                    Ok(xn) => self.gaps[j] = xn - self.x[j],
                    Err(_) => {
                        ok = false;
                        break;
                    }
                }
                xp = self.x[j];
            }
            *evals += np;
            if ok && all_finite(&self.gaps) {
                let c = (
                    ocp.tracking_cost(&self.u, &self.x),
                    ocp.penalty(&self.u, &self.x),
                );
                self.at_trial = Some(c);
                let f = c.0 + c.1;
                let inf = infeasibility_l1(ocp, &self.u, &self.x, &self.gaps);
                let phi = f + mu * inf;
                if phi <= phi0 + s.armijo * alpha * dphi.min(0.0) || alpha <= s.min_step {
                    break;
                }
            } else if alpha <= s.min_step {
                break;
            }
            alpha *= 0.5;
        }
        alpha
    }
}

/// Whether two vector sequences are equal bit for bit.
fn same_bits<const N: usize>(
    a: &[nalgebra::SVector<f64, N>],
    b: &[nalgebra::SVector<f64, N>],
) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(p, q)| {
            p.iter()
                .zip(q.iter())
                .all(|(v, w)| v.to_bits() == w.to_bits())
        })
}

#[cfg(test)]
mod tests {
    use super::eliminated_slack_multiplier;

    #[test]
    fn a_slack_at_a_tiny_excess_is_a_complementarity_not_a_dual_residual() {
        // active row met to 1e-11, its multiplier 50 below l1 = 100
        let (dual, compl) = eliminated_slack_multiplier(50.0, 1e-11);
        assert_eq!(dual, 0.0);
        assert!((compl - 5e-10).abs() < 1e-20);
        // a real excess with the same multiplier: complementarity violated
        assert_eq!(eliminated_slack_multiplier(50.0, 0.5), (0.0, 25.0));
        // the rows' multipliers above l1: a stationarity residual
        assert_eq!(eliminated_slack_multiplier(-3.0, 0.0), (3.0, 0.0));
    }
}
