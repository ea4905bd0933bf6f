//! The sparse multiple-shooting QP in clarabel's form ([`ClarabelQp`], the
//! `sqp` backend's subsolver).
//!
//! Variables and rows as in [`QpLayout`]; the matrices (upper triangle of
//! `P`, constraint matrix `A`) keep a fixed pattern. `P = blkdiag(2W1 + εI,
//! (2W2 + εI) ⊕ max(ε, 1e-12) I, 2 l2 + max(ε, 1e-12))`; a soft group's q
//! rows read `±RΔθ − ξ ≤ b`, and `ξ ≥ 0` has rows of its own.
//!
//! The clarabel solver is built once, at the first QP, and then updated in place
//! (`update_P/q/A/b`; presolve and zero-dropping off so every update is
//! accepted). Clarabel's interior point has no warm start; the SQP iterate is
//! warm-started instead (the caller shifts it between ticks).
//!
//! Exact shortcut (`qp_equality_shortcut`, as the `riccati` backend): the
//! equality-constrained QP (dynamics rows only) is solved first by a second
//! clarabel instance; with no cone constraints clarabel's initial point (one
//! refined KKT solve) already meets its tolerances, so this costs about one
//! factorization. If that step satisfies every inequality row it is the
//! solution of the full QP (convexity; the inequality multipliers are zero)
//! and the full QP is skipped; otherwise the full QP is solved. On the
//! walking problem the limits are usually inactive. (Solving it instead as
//! one sparse KKT system with faer's `LDLᵀ` was measured and was not faster:
//! docs/benchmarks.md, issue #13 item 5.)
//!
//! With soft groups the equality QP also pins `ξ = 0` by equality rows; a
//! step that meets every inequality then has the multipliers `l1` on
//! `ξ ≥ 0` (stationarity in ξ). With contact rows a QP whose dynamics-only
//! step violates a row, or whose predecessor had active rows, is solved by
//! guessed active sets first (`qp/clarabel_active.rs`), the interior
//! point only when they fail.

use super::clarabel::{clarabel_outcome, run_clarabel};
use super::clarabel_active::ActiveSet;
use super::layout::R_ENTRIES;
use super::{QpData, QpLayout, QpOutcome, QpStep, QpSubsolver};
use crate::ocp::contact::{SLOTS, SLOT_INFO};
use crate::ocp::prediction::split;
use crate::ocp::{Ocp, StageLinearization};
use crate::settings::contact::ContactConstraints;
use crate::sqp::core::SqpCore;
use crate::sqp::settings::SqpSettings;
use crate::{Vec10, Vec5};
use biped_model::{relative_angles, Mat5};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolver, SolverStatus, SupportedConeT};

/// The sparse multiple-shooting QP in clarabel's form, with a fixed pattern.
///
/// Variables `(Δτ_0..Δτ_{Nc−1}, Δx_1..Δx_Np, ξ)`, where `ξ` (absolute, not a
/// step: the NLP slack is always the violation itself) holds `ns` slacks per
/// node for the `ns` soft groups, node-major. Rows `[dynamics 10Np | q upper
/// 5Np | q lower 5Np | τ upper 5Nc | τ lower 5Nc | ξ ≥ 0 ns·Np]`; a soft
/// group's q rows read `±RΔθ − ξ ≤ b`.
struct MsQp {
    layout: QpLayout,
    /// soft groups as (k, l1, l2)
    soft: Vec<(usize, f64, f64)>,
    /// the contact groups the pattern was built for
    contact: ContactConstraints,
    /// contact slots of the enabled groups (the first `layout.nr`)
    slots: [usize; SLOTS],
    /// soft contact groups as (g, l1, l2)
    soft_c: Vec<(usize, f64, f64)>,
    p: CscMatrix<f64>,
    a: CscMatrix<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    solver: Option<DefaultSolver<f64>>,
    /// (W1, W2) that `p` was filled with.
    weights: (Mat5, Mat5),
    /// The dynamics rows of `a` only, then the pins `ξ = 0` (the
    /// equality-constrained QP); its pattern is built at the first QP.
    a_eq: CscMatrix<f64>,
    /// Where each entry of `a_eq` comes from: its index in `a.nzval`, or
    /// `PIN` for the unit entries of the pins.
    a_eq_src: Vec<usize>,
    /// The dynamics rows of `b`, then zeros for the pins.
    b_eq: Vec<f64>,
    /// clarabel solver of the equality-constrained QP.
    eq_solver: Option<DefaultSolver<f64>>,
    /// The active-set shortcut (used with contact rows only).
    active: ActiveSet,
}

/// Hessian regularization of the contact slacks (see `fill_p`).
pub(crate) const CONTACT_XI_REG: f64 = 1e-12;

/// `MsQp::a_eq_src` of a pin entry.
const PIN: usize = usize::MAX;

impl MsQp {
    fn new(ocp: &Ocp, reg: f64) -> Self {
        let layout = QpLayout::of(ocp);
        let (n, m) = (layout.n(), layout.m());
        let (me, ns, np) = (layout.dyn_rows(), layout.ns + layout.nsc, layout.np);
        let mut qp = MsQp {
            layout,
            soft: ocp.soft_groups().collect(),
            contact: ocp.contact,
            slots: ocp.contact_slots().0,
            soft_c: ocp.soft_contact_groups().collect(),
            p: CscMatrix::new(n, n, vec![0; n + 1], vec![], vec![]),
            a: CscMatrix::new(m, n, vec![0; n + 1], vec![], vec![]),
            q: vec![0.0; n],
            b: vec![0.0; m],
            cones: vec![
                SupportedConeT::ZeroConeT(me),
                SupportedConeT::NonnegativeConeT(m - me),
            ],
            solver: None,
            weights: (ocp.w1, ocp.w2),
            a_eq: CscMatrix::new(me + ns * np, n, vec![0; n + 1], vec![], vec![]),
            a_eq_src: Vec::new(),
            b_eq: vec![0.0; me + ns * np],
            eq_solver: None,
            active: ActiveSet::default(),
        };
        qp.fill_p(ocp, reg);
        qp
    }

    /// Upper triangle of P (pattern and values).
    fn fill_p(&mut self, ocp: &Ocp, reg: f64) {
        self.weights = (ocp.w1, ocp.w2);
        let l = self.layout;
        let p = &mut self.p;
        p.colptr.clear();
        p.rowval.clear();
        p.nzval.clear();
        p.colptr.push(0);
        for i in 0..l.nc {
            for c in 0..5 {
                for r in 0..=c {
                    p.rowval.push(5 * i + r);
                    p.nzval
                        .push(2.0 * ocp.w1[(r, c)] + if r == c { reg } else { 0.0 });
                }
                p.colptr.push(p.rowval.len());
            }
        }
        let off = l.x_col();
        for j in 0..l.np {
            for c in 0..10 {
                if c < 5 {
                    for r in 0..=c {
                        p.rowval.push(off + 10 * j + r);
                        p.nzval
                            .push(2.0 * ocp.w2[(r, c)] + if r == c { reg } else { 0.0 });
                    }
                } else {
                    p.rowval.push(off + 10 * j + c);
                    p.nzval.push(reg.max(1e-12));
                }
                p.colptr.push(p.rowval.len());
            }
        }
        let (off_s, ns) = (l.xi_col(), l.ns);
        for j in 0..l.np {
            for (g, &(_, _, l2)) in self.soft.iter().enumerate() {
                p.rowval.push(off_s + ns * j + g);
                p.nzval.push(2.0 * l2 + reg.max(1e-12));
                p.colptr.push(p.rowval.len());
            }
        }
        let (off_c, nsc) = (l.xi_c_col(), l.nsc);
        for j in 0..l.np {
            for (g, &(_, _, l2)) in self.soft_c.iter().enumerate() {
                // no ε here: ξc is absolute (not a step) and measured in N,
                // so ε ξc would bias the optimum and the ξ-stationarity
                p.rowval.push(off_c + nsc * j + g);
                p.nzval.push(2.0 * l2 + CONTACT_XI_REG);
                p.colptr.push(p.rowval.len());
            }
        }
    }

    /// Constraint matrix A (pattern and values) from the stage linearizations.
    fn fill_a(&mut self, ocp: &Ocp, lin: &[StageLinearization]) {
        let l = self.layout;
        let (np, nc) = (l.np, l.nc);
        let a = &mut self.a;
        a.colptr.clear();
        a.rowval.clear();
        a.nzval.clear();
        a.colptr.push(0);
        let (q_u, q_l, t_u, t_l) = (l.q_upper(), l.q_lower(), l.tau_upper(), l.tau_lower());
        let (nr, c_rows) = (l.nr, l.contact_rows());
        for i in 0..nc {
            let stages = if i + 1 < nc { i..i + 1 } else { i..np };
            for c in 0..5 {
                for j in stages.clone() {
                    debug_assert_eq!(ocp.input_index(j), i);
                    for r in 0..10 {
                        a.rowval.push(10 * j + r);
                        a.nzval.push(-lin[j].b[(r, c)]);
                    }
                }
                a.rowval.push(t_u + 5 * i + c);
                a.nzval.push(1.0);
                a.rowval.push(t_l + 5 * i + c);
                a.nzval.push(-1.0);
                for j in stages.clone() {
                    for r in 0..nr {
                        a.rowval.push(c_rows + nr * j + r);
                        a.nzval.push(lin[j].contact.gu[(self.slots[r], c)]);
                    }
                }
                a.colptr.push(a.rowval.len());
            }
        }
        for node in 1..=np {
            for c in 0..10 {
                a.rowval.push(10 * (node - 1) + c);
                a.nzval.push(1.0);
                if node < np {
                    for r in 0..10 {
                        a.rowval.push(10 * node + r);
                        a.nzval.push(-lin[node].a[(r, c)]);
                    }
                }
                if c < 5 {
                    for &(k, _, v) in R_ENTRIES.iter().filter(|e| e.1 == c) {
                        a.rowval.push(q_u + 5 * (node - 1) + k);
                        a.nzval.push(v);
                    }
                    for &(k, _, v) in R_ENTRIES.iter().filter(|e| e.1 == c) {
                        a.rowval.push(q_l + 5 * (node - 1) + k);
                        a.nzval.push(-v);
                    }
                }
                if node < np {
                    for r in 0..nr {
                        a.rowval.push(c_rows + nr * node + r);
                        a.nzval.push(lin[node].contact.gx[(self.slots[r], c)]);
                    }
                }
                a.colptr.push(a.rowval.len());
            }
        }
        let (ns, s_rows) = (l.ns, l.xi_rows());
        for node in 1..=np {
            for (g, &(k, _, _)) in self.soft.iter().enumerate() {
                a.rowval.push(q_u + 5 * (node - 1) + k);
                a.nzval.push(-1.0);
                a.rowval.push(q_l + 5 * (node - 1) + k);
                a.nzval.push(-1.0);
                a.rowval.push(s_rows + ns * (node - 1) + g);
                a.nzval.push(-1.0);
                a.colptr.push(a.rowval.len());
            }
        }
        self.fill_a_contact_slacks();
    }

    /// The contact slack columns: `−1` on the rows of their group at their
    /// stage and on their own `ξc ≥ 0` row.
    fn fill_a_contact_slacks(&mut self) {
        let l = self.layout;
        let (nr, nsc, c_rows, sc_rows) = (l.nr, l.nsc, l.contact_rows(), l.xi_c_rows());
        let a = &mut self.a;
        for j in 0..l.np {
            for (gi, &(g, _, _)) in self.soft_c.iter().enumerate() {
                for r in 0..nr {
                    if SLOT_INFO[self.slots[r]].0 == g {
                        a.rowval.push(c_rows + nr * j + r);
                        a.nzval.push(-1.0);
                    }
                }
                a.rowval.push(sc_rows + nsc * j + gi);
                a.nzval.push(-1.0);
                a.colptr.push(a.rowval.len());
            }
        }
    }

    /// Linear term q and right-hand side b.
    fn fill_vectors(
        &mut self,
        ocp: &Ocp,
        (u, x, gaps): (&[Vec5], &[Vec10], &[Vec10]),
        lin: &[StageLinearization],
    ) {
        let l = self.layout;
        let (np, nc) = (l.np, l.nc);
        let (q_u, q_l, t_u, t_l) = (l.q_upper(), l.q_lower(), l.tau_upper(), l.tau_lower());
        for i in 0..nc {
            let g = (ocp.w1 * (u[i] - ocp.tau_ref[i])) * 2.0;
            for c in 0..5 {
                self.q[5 * i + c] = g[c];
                self.b[t_u + 5 * i + c] = ocp.tau_max[c] - u[i][c];
                self.b[t_l + 5 * i + c] = u[i][c] - ocp.tau_min[c];
            }
        }
        let off = l.x_col();
        for j in 0..np {
            let (th, _) = split(&x[j]);
            let g = (ocp.w2 * (th - ocp.stages[j].theta_ref)) * 2.0;
            let q = relative_angles(&th);
            for c in 0..10 {
                self.q[off + 10 * j + c] = if c < 5 { g[c] } else { 0.0 };
                self.b[10 * j + c] = gaps[j][c];
            }
            for k in 0..5 {
                self.b[q_u + 5 * j + k] = ocp.q_max[k] - q[k];
                self.b[q_l + 5 * j + k] = q[k] - ocp.q_min[k];
            }
        }
        let (ns, off_s, s_rows) = (l.ns, l.xi_col(), l.xi_rows());
        for j in 0..np {
            for (g, &(_, l1, _)) in self.soft.iter().enumerate() {
                self.q[off_s + ns * j + g] = l1;
                self.b[s_rows + ns * j + g] = 0.0;
            }
        }
        let (nr, c_rows) = (l.nr, l.contact_rows());
        let (nsc, off_c, sc_rows) = (l.nsc, l.xi_c_col(), l.xi_c_rows());
        for j in 0..np {
            for r in 0..nr {
                self.b[c_rows + nr * j + r] = -lin[j].contact.g[self.slots[r]];
            }
            for (g, &(_, l1, _)) in self.soft_c.iter().enumerate() {
                self.q[off_c + nsc * j + g] = l1;
                self.b[sc_rows + nsc * j + g] = 0.0;
            }
        }
    }

    /// Solve; returns clarabel's status and iteration count.
    fn solve(&mut self, s: &SqpSettings) -> Result<(SolverStatus, u32), String> {
        let solver = run_clarabel(
            &mut self.solver,
            (&self.p, &self.q, &self.a, &self.b),
            &self.cones,
            s,
        )?;
        Ok((solver.solution.status, solver.solution.iterations))
    }

    /// Fill the equality-constrained QP's `a_eq` and `b_eq` from `a` and `b`
    /// (after `fill_a`/`fill_vectors`): the dynamics rows, and the slacks of
    /// soft groups pinned to `ξ = 0` by extra equality rows. The pattern is
    /// built once (the pattern of `a` is fixed); later the values are copied.
    fn fill_eq(&mut self) {
        let me = self.layout.dyn_rows();
        let off_s = self.layout.xi_col();
        let (a, ae) = (&self.a, &mut self.a_eq);
        if self.a_eq_src.is_empty() {
            ae.colptr.clear();
            ae.rowval.clear();
            ae.colptr.push(0);
            for c in 0..a.n {
                for k in a.colptr[c]..a.colptr[c + 1] {
                    if a.rowval[k] < me {
                        ae.rowval.push(a.rowval[k]);
                        self.a_eq_src.push(k);
                    }
                }
                if c >= off_s {
                    ae.rowval.push(me + c - off_s);
                    self.a_eq_src.push(PIN);
                }
                ae.colptr.push(ae.rowval.len());
            }
            ae.nzval.resize(ae.rowval.len(), 0.0);
        }
        debug_assert_eq!(ae.nzval.len(), self.a_eq_src.len());
        for (v, &k) in ae.nzval.iter_mut().zip(&self.a_eq_src) {
            *v = if k == PIN { 1.0 } else { a.nzval[k] };
        }
        self.b_eq[..me].copy_from_slice(&self.b[..me]);
        self.b_eq[me..].fill(0.0);
    }

    /// Solve the equality-constrained QP (after `fill_eq`) with clarabel;
    /// returns clarabel's iteration count.
    fn solve_eq(&mut self, s: &SqpSettings) -> Result<u32, String> {
        let solver = run_clarabel(
            &mut self.eq_solver,
            (&self.p, &self.q, &self.a_eq, &self.b_eq),
            &[SupportedConeT::ZeroConeT(self.b_eq.len())],
            s,
        )?;
        Ok(solver.solution.iterations)
    }

    /// The shortcut: solve the equality-constrained QP and, if its step
    /// meets every inequality row, write it (and the multipliers) to `step`.
    /// Returns whether it did and clarabel's iterations.
    fn try_equality_step(
        &mut self,
        ocp: &Ocp,
        s: &SqpSettings,
        rows: &mut Vec<f64>,
        step: &mut QpStep,
    ) -> (bool, usize, bool) {
        self.fill_eq();
        match self.solve_eq(s) {
            Ok(it) => {
                let sol = &self.eq_solver.as_ref().expect("solver").solution;
                // only a fully solved QP (not clarabel's AlmostSolved)
                let solved = sol.status == SolverStatus::Solved && clarabel_outcome(sol).is_ok();
                let ok = solved && self.inequalities_hold(&sol.x, rows);
                if ok {
                    self.write_equality_step(ocp, &sol.x, &sol.z, step);
                }
                (ok, it as usize, solved)
            }
            Err(_) => {
                self.eq_solver = None;
                (false, 0, false)
            }
        }
    }

    /// Whether `dz` satisfies every inequality row of the full QP, with the
    /// slacks (pinned in the equality QP) taken as exactly 0.
    fn inequalities_hold(&self, dz: &[f64], r: &mut Vec<f64>) -> bool {
        let me = self.layout.dyn_rows();
        let (a, m) = (&self.a, self.b.len());
        r.clear();
        r.resize(m - me, 0.0);
        for c in 0..self.layout.xi_col() {
            for k in a.colptr[c]..a.colptr[c + 1] {
                if a.rowval[k] >= me {
                    r[a.rowval[k] - me] += a.nzval[k] * dz[c];
                }
            }
        }
        r.iter().zip(&self.b[me..]).all(|(v, b)| *v <= *b)
    }

    /// The full QP's step and multipliers from the equality QP's solution
    /// `(x, z)` when its step meets every inequality: those multipliers are
    /// zero, except the ones of `ξ ≥ 0`, which balance the L1 penalty at
    /// `ξ = 0` (stationarity in ξ: `y = l1`).
    fn write_equality_step(&self, ocp: &Ocp, x: &[f64], z: &[f64], step: &mut QpStep) {
        let l = self.layout;
        write_step(ocp, x, step);
        step.xi.fill(0.0);
        step.y.clear();
        step.y.extend_from_slice(&z[..l.dyn_rows()]);
        step.y.resize(self.b.len(), 0.0);
        let (ns, s_rows) = (self.soft.len(), l.xi_rows());
        for j in 0..l.np {
            for (g, &(_, l1, _)) in self.soft.iter().enumerate() {
                step.y[s_rows + ns * j + g] = l1;
            }
        }
        let (nsc, sc_rows) = (l.nsc, l.xi_c_rows());
        for j in 0..l.np {
            for (g, &(_, l1, _)) in self.soft_c.iter().enumerate() {
                step.y[sc_rows + nsc * j + g] = l1;
            }
        }
    }
}

/// `(Δτ, Δx, ξ)` of a solution vector `z` of the sparse QP.
fn write_step(ocp: &Ocp, z: &[f64], step: &mut QpStep) {
    let l = QpLayout::of(ocp);
    let nc = l.nc;
    step.du.resize(nc, Vec5::zeros());
    step.dx.resize(l.np, Vec10::zeros());
    for i in 0..nc {
        step.du[i] = Vec5::from_fn(|c, _| z[5 * i + c]);
    }
    for j in 0..l.np {
        step.dx[j] = Vec10::from_fn(|c, _| z[l.x_col() + 10 * j + c]);
    }
    step.xi.clear();
    step.xi.extend_from_slice(&z[l.xi_col()..]);
}

/// The clarabel QP subsolver (sparse multiple-shooting form).
#[derive(Default)]
pub struct ClarabelQp {
    qp: Option<MsQp>,
    iters: usize,
    /// inequality-row values of the equality-QP step (scratch)
    rows: Vec<f64>,
}

/// The `sqp` backend: the SQP with clarabel QPs.
pub type SqpBackend = SqpCore<ClarabelQp>;

impl SqpBackend {
    /// A backend with these settings (validated by the caller's settings).
    pub fn new(settings: SqpSettings) -> Self {
        SqpCore::with_subsolver(settings, ClarabelQp::default())
    }
}

impl QpSubsolver for ClarabelQp {
    fn backend_name(&self) -> &'static str {
        "sqp"
    }

    fn supports_soft(&self) -> bool {
        true
    }

    fn supports_contact(&self) -> bool {
        true
    }

    fn ensure(&mut self, ocp: &Ocp, settings: &SqpSettings) {
        let rebuild = match &self.qp {
            Some(q) => {
                q.layout.np != ocp.np()
                    || q.layout.nc != ocp.nc()
                    || !q.soft.iter().copied().eq(ocp.soft_groups())
                    || q.contact != ocp.contact
            }
            None => true,
        };
        if rebuild {
            self.qp = Some(MsQp::new(ocp, settings.regularization));
        } else if let Some(qp) = &mut self.qp {
            // weights may change between instances: refresh P in place, but
            // only then (not every tick)
            if qp.weights != (ocp.w1, ocp.w2) {
                qp.fill_p(ocp, settings.regularization);
                if let Some(sv) = &mut qp.solver {
                    if sv.update_P(&qp.p).is_err() {
                        qp.solver = None;
                    }
                }
                if let Some(sv) = &mut qp.eq_solver {
                    if sv.update_P(&qp.p).is_err() {
                        qp.eq_solver = None;
                    }
                }
            }
        }
    }

    fn solve_qp(&mut self, d: &QpData, step: &mut QpStep) -> QpOutcome {
        let (ocp, s) = (d.ocp, d.settings);
        let qp = self.qp.as_mut().expect("ensure() before solve_qp()");
        qp.fill_vectors(ocp, (d.u, d.x, d.gaps), d.lin);
        qp.fill_a(ocp, d.lin);
        self.iters = 0;
        let contact = qp.layout.nr > 0;
        if s.qp_equality_shortcut {
            // with contact rows: the kept active set first, if it has rows
            let kept = contact && qp.active.guess_kept(&qp.layout, &qp.a, d.u);
            let mut rows = None;
            if !kept {
                let (done, it, solved) = qp.try_equality_step(ocp, s, &mut self.rows, step);
                self.iters = it;
                if done {
                    qp.active.forget();
                    return QpOutcome::Solved;
                }
                rows = solved.then_some(&self.rows[..]);
            }
            if contact && (kept || rows.is_some()) {
                let (l, data) = (qp.layout, (&qp.p, &qp.q, &qp.a, &qp.b));
                let (done, it) = qp.active.try_solve(data, &l, (d.u, s), rows);
                self.iters += it;
                if done {
                    write_step(ocp, &qp.active.solution().x, step);
                    qp.active.multipliers(&l, &mut step.y);
                    return QpOutcome::Solved;
                }
            }
        }
        let it = match qp.solve(s) {
            Ok((_, it)) => it,
            Err(e) => return QpOutcome::Failed(e),
        };
        self.iters += it as usize;
        let sol = &qp.solver.as_ref().expect("solver").solution;
        let outcome = match clarabel_outcome(sol) {
            Ok(o) => o,
            Err(o) => return o,
        };
        write_step(ocp, &sol.x, step);
        step.y.clear();
        step.y.extend_from_slice(&sol.z);
        if contact {
            qp.active.keep_ipm(sol, d.u, &qp.layout);
        }
        outcome
    }

    fn last_iterations(&self) -> usize {
        self.iters
    }

    fn reset(&mut self) {
        if let Some(q) = &mut self.qp {
            q.solver = None;
            q.eq_solver = None;
            q.active.reset();
        }
    }
}
