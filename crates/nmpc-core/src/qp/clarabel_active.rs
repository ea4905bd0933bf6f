//! The active-set shortcut of the sparse clarabel QP ([`super::clarabel_sparse`]),
//! used only when the problem has contact rows (without them every QP takes
//! the path it took before, so those results do not change).
//!
//! The QP `min ½ zᵀPz + qᵀz` s.t. `E z = e` (dynamics), `a_iᵀ z ≤ b_i`
//! (`i ∈ I`) is convex. If for a set `𝒜 ⊆ I` the equality QP
//!
//! ```text
//! min ½ zᵀPz + qᵀz   s.t.  E z = e,   a_iᵀ z = b_i  (i ∈ 𝒜)
//! ```
//!
//! has a solution `(z, y)` (`Pz + q + Eᵀy_E + Σ_{i∈𝒜} y_i a_i = 0`) with
//! `a_iᵀ z ≤ b_i` for every `i ∉ 𝒜` and `y_i ≥ 0` for every `i ∈ 𝒜`, then
//! `(z, y)` with `y_i = 0` off `𝒜` meets the full QP's KKT conditions and `z`
//! is its solution. The equality QP costs one factorization (clarabel with a
//! zero cone only: its initial point, one refined KKT solve, meets the
//! tolerances); the interior point costs about 11 here (docs/contact-constraints.md,
//! "Speed").
//!
//! The guess `𝒜`: the active set of the previous QP — as it is (the next SQP
//! iteration) or shifted by one stage (the next tick, after the
//! controller's shift), whichever alignment's torques `u + Δτ` are nearer
//! the new QP's torques ([`super::nearer_alignment`], the rule of the
//! Riccati warm start) — or, without
//! one, the farthest row the dynamics-only step of the equality shortcut
//! violated. A wrong guess is corrected by primal-dual active-set rounds
//! (add the farthest violated row — and the farthest of each other stage
//! that has a torque of its own — drop the rows with a negative
//! multiplier), an equality QP each, up to [`ROUNDS`] of them; when that
//! fails (a round's guess inconsistent or dependent, a violated limit row,
//! the rounds spent) the interior point solves the QP as before and its
//! active set (rows whose multiplier exceeds their slack) is kept. Every
//! slack column keeps either its `ξ ≥ 0` row or one of its rows in `𝒜` (a
//! free slack with a linear cost would be unbounded).
//!
//! The equality QP is given to clarabel with a fixed pattern (built once,
//! equilibrated with every row's values): the dynamics rows, the contact
//! rows and the slacks' `ξ ≥ 0` rows, those outside `𝒜` zeroed with
//! `b_i = 0` (such a row is decoupled in the KKT system and its multiplier
//! is exactly 0). The relative-angle and torque limits are left out: they
//! make the KKT system a third larger, and on the contact replay of the
//! bench none of them was ever active with a contact row; a QP whose
//! equality step violates one goes to the interior point.

use super::clarabel::{clarabel_settings, run_clarabel};
use super::QpLayout;
use crate::sqp::settings::SqpSettings;
use crate::Vec5;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolution, DefaultSolver, SolverStatus, SupportedConeT};

/// Equality QPs per QP before the interior point takes over.
pub(super) const ROUNDS: usize = 8;

/// clarabel's iteration cap on an equality QP: a well-posed one is solved
/// at its initial point (0 iterations, at most 1 seen); one that is not
/// (dependent or inconsistent guessed rows) is a wrong guess.
const MAX_ITER: u32 = 1;

/// The active-set shortcut's state: the guess, the kept active set, and the
/// zero-cone clarabel solver of the equality QPs.
#[derive(Default)]
pub(super) struct ActiveSet {
    /// The equality QP's constraint matrix (rows: dynamics, then the full
    /// QP's rows from `ξ ≥ 0` on), the rows outside the guess zeroed.
    a: Option<CscMatrix<f64>>,
    /// Where each entry of `a` comes from in the full `A`.
    src: Vec<usize>,
    /// Its right-hand side, the rows outside the guess zeroed.
    b: Vec<f64>,
    solver: Option<DefaultSolver<f64>>,
    /// The guess, per inequality row of the full QP (`row − dyn_rows`).
    on: Vec<bool>,
    /// The active set of the last QP solved (valid if `kept_valid`).
    kept: Vec<bool>,
    kept_valid: bool,
    /// `u + Δτ` of that QP.
    u_next: Vec<Vec5>,
    /// Inequality-row values `a_iᵀ z` (scratch).
    rows: Vec<f64>,
    /// Per slack column: its `ξ ≥ 0` row and its other rows (inequality
    /// indices), from the pattern.
    slacks: Vec<(usize, Vec<usize>)>,
    /// The violated rows of the last equality QP, as (distance to the
    /// row's hyperplane, row), farthest first.
    cand: Vec<(f64, usize)>,
    /// `‖a_i‖₂` of every inequality row of the QP being solved.
    norms: Vec<f64>,
    /// Rows the shifted guess holds at the blocking's first stage
    /// ([`ActiveSet::hold_blocking_start`]) until its first equality QP.
    held: Vec<usize>,
}

/// Whether inequality row `i` (index `me + i`) of layout `l` is a `ξ ≥ 0` row.
fn is_pin(l: &QpLayout, me: usize, i: usize) -> bool {
    let r = me + i;
    (r >= l.xi_rows() && r < l.contact_rows()) || r >= l.xi_c_rows()
}

/// Rows of the full QP left out of the equality QP (the limits) before
/// row `xi_rows`: row `r ≥ xi_rows` is row `r − skipped` there.
fn skipped(l: &QpLayout) -> usize {
    l.xi_rows() - l.dyn_rows()
}

/// The outcome of checking an equality QP's solution.
enum Check {
    /// It solves the full QP.
    Optimal,
    /// The guess changed.
    Changed,
    /// A limit row is violated (not in the equality QP's pattern).
    Limit,
}

impl ActiveSet {
    /// Forget the kept active set (the next QP starts from the shortcut).
    pub(super) fn forget(&mut self) {
        self.kept_valid = false;
    }

    /// Drop the solver and the kept set.
    pub(super) fn reset(&mut self) {
        self.solver = None;
        self.kept_valid = false;
    }

    /// The slack columns' rows, from the pattern of `a` (once).
    fn ensure_slacks(&mut self, l: &QpLayout, a: &CscMatrix<f64>) {
        if !self.slacks.is_empty() || l.xi_col() == l.n() {
            return;
        }
        let me = l.dyn_rows();
        for c in l.xi_col()..l.n() {
            let rows: Vec<usize> = (a.colptr[c]..a.colptr[c + 1])
                .map(|k| a.rowval[k] - me)
                .collect();
            let pin = *rows
                .iter()
                .find(|&&i| is_pin(l, me, i))
                .expect("every slack column has its ξ ≥ 0 row");
            self.slacks
                .push((pin, rows.into_iter().filter(|&i| i != pin).collect()));
        }
    }

    /// Every slack column without a row in the guess gets its `ξ ≥ 0` row.
    fn fix_slacks(&mut self) {
        for (pin, rows) in &self.slacks {
            if !rows.iter().any(|&i| self.on[i]) {
                self.on[*pin] = true;
            }
        }
    }

    /// Whether the guess holds a row other than the `ξ ≥ 0` rows.
    fn has_rows(&self, l: &QpLayout) -> bool {
        let me = l.dyn_rows();
        self.on
            .iter()
            .enumerate()
            .any(|(i, &v)| v && !is_pin(l, me, i))
    }

    /// The guess from the kept active set, aligned as it is or shifted by
    /// one stage (whichever kept torques are nearer `u`); false when there
    /// is none, it holds a limit row, or no row but the `ξ ≥ 0` rows.
    pub(super) fn guess_kept(&mut self, l: &QpLayout, a: &CscMatrix<f64>, u: &[Vec5]) -> bool {
        if !self.kept_valid || self.u_next.len() != u.len() {
            return false;
        }
        self.ensure_slacks(l, a);
        let me = l.dyn_rows();
        self.on.resize(l.m() - me, false);
        self.held.clear();
        if super::nearer_alignment(u, &self.u_next) == 0 {
            self.on.copy_from_slice(&self.kept);
        } else {
            for i in 0..self.on.len() {
                self.on[i] = self.kept[l.shifted_row(me + i) - me];
            }
            self.hold_blocking_start(l);
        }
        self.fix_slacks();
        self.cand.clear();
        // an active limit row is outside the equality QP's pattern
        !self.on[..skipped(l)].contains(&true) && self.has_rows(l)
    }

    /// After the shift, the contact rows of the first stage that shares the
    /// last torque (stage `nc − 1`, when `nc < np`) also keep their own
    /// state: that torque is held by its earliest stage's rows, which the
    /// shift moves to stage `nc − 2` (with a torque of its own), so a row
    /// active there was found missing from the shifted guess tick after
    /// tick on the bench's replay (one more equality QP each time).
    fn hold_blocking_start(&mut self, l: &QpLayout) {
        if l.nr == 0 || l.nc >= l.np {
            return;
        }
        let first = l.contact_rows() - l.dyn_rows() + l.nr * (l.nc - 1);
        self.held.clear();
        for i in first..first + l.nr {
            if self.kept[i] && !self.on[i] {
                self.on[i] = true;
                self.held.push(i);
            }
        }
    }

    /// The guess from the inequality-row values `rows` of the dynamics-only
    /// step (slacks at 0): every `ξ ≥ 0` row and the farthest row it
    /// violates; false if that is a limit row or there is none.
    fn guess_violated(
        &mut self,
        l: &QpLayout,
        a: &CscMatrix<f64>,
        rows: &[f64],
        b_ineq: &[f64],
    ) -> bool {
        self.ensure_slacks(l, a);
        self.held.clear();
        let me = l.dyn_rows();
        self.on.clear();
        self.on.extend((0..rows.len()).map(|i| is_pin(l, me, i)));
        self.cand.clear();
        for (i, (v, b)) in rows.iter().zip(b_ineq).enumerate() {
            if v > b {
                self.cand.push(((v - b) / self.norms[i].max(1e-300), i));
            }
        }
        self.add_farthest(l) && self.has_rows(l)
    }

    /// Add the farthest candidate to the guess, and the farthest contact row
    /// of every other stage before `nc − 1` (each such stage has a torque of
    /// its own); false if the farthest is a limit row. The rows of the stages
    /// from `nc − 1` on share the last torque and are nearly dependent: adding
    /// several of them at once made the guess inconsistent, so only the
    /// farthest of them is added (docs/contact-constraints.md, "Speed",
    /// session 7).
    fn add_farthest(&mut self, l: &QpLayout) -> bool {
        self.cand.sort_by(|x, y| y.0.total_cmp(&x.0));
        let Some(&(_, i0)) = self.cand.first() else {
            return true;
        };
        if i0 < skipped(l) {
            return false;
        }
        self.on[i0] = true;
        let c0 = l.contact_rows() - l.dyn_rows();
        let stage = |i: usize| (i >= c0 && i < c0 + l.nr * l.np).then(|| (i - c0) / l.nr);
        let mut used: Vec<usize> = stage(i0).into_iter().collect();
        for &(_, i) in &self.cand[1..] {
            if let Some(j) = stage(i).filter(|&j| j + 1 < l.nc && !used.contains(&j)) {
                used.push(j);
                self.on[i] = true;
            }
        }
        true
    }

    /// Guess (from `rows`, the inequality-row values of a solved
    /// dynamics-only step, or else from the kept active set, which
    /// [`ActiveSet::guess_kept`] set up) and solve.
    pub(super) fn try_solve(
        &mut self,
        (p, q, a, b): (&CscMatrix<f64>, &Vec<f64>, &CscMatrix<f64>, &Vec<f64>),
        l: &QpLayout,
        (u, s): (&[Vec5], &SqpSettings),
        rows: Option<&[f64]>,
    ) -> (bool, usize) {
        let me = l.dyn_rows();
        // the rows' norms, once per QP (its `a` is fixed over the rounds)
        row_norms(a, me, &mut self.norms);
        if let Some(r) = rows {
            if !self.guess_violated(l, a, r, &b[me..]) {
                return (false, 0);
            }
        }
        self.solve((p, q, a, b), l, u, s)
    }

    /// Solve the QP `(p, q, a, b)` by equality QPs from the current guess
    /// (after a `guess_*` that returned true); on success the solution is
    /// in [`ActiveSet::solution`] and the active set is kept with `u + Δτ`.
    /// Returns whether it succeeded and clarabel's iterations.
    fn solve(
        &mut self,
        (p, q, a, b): (&CscMatrix<f64>, &Vec<f64>, &CscMatrix<f64>, &Vec<f64>),
        l: &QpLayout,
        u: &[Vec5],
        s: &SqpSettings,
    ) -> (bool, usize) {
        let mut iters = 0;
        for _ in 0..ROUNDS {
            let (solved, it) = self.solve_equality((p, q, a, b), l, s);
            iters += it;
            if !solved {
                if self.held.is_empty() {
                    return (false, iters);
                }
                // the held rows made the guess inconsistent: the plain shift
                for &i in &self.held {
                    self.on[i] = false;
                }
                self.held.clear();
                continue;
            }
            self.held.clear();
            match self.correct(a, b, l, s.qp_tol) {
                Check::Optimal => {
                    let x = &self.solver.as_ref().expect("solver").solution.x;
                    next_torques(&mut self.u_next, u, x);
                    self.kept.clone_from(&self.on);
                    self.kept_valid = true;
                    return (true, iters);
                }
                Check::Changed => self.fix_slacks(),
                Check::Limit => return (false, iters),
            }
        }
        (false, iters)
    }

    /// One equality QP of the current guess; returns whether clarabel
    /// solved it (finite) and its iterations.
    fn solve_equality(
        &mut self,
        (p, q, a, b): (&CscMatrix<f64>, &Vec<f64>, &CscMatrix<f64>, &Vec<f64>),
        l: &QpLayout,
        s: &SqpSettings,
    ) -> (bool, usize) {
        let first = self.a.is_none();
        self.mask(a, b, l, first);
        let cones = [SupportedConeT::ZeroConeT(self.b.len())];
        if first || self.solver.is_none() {
            // equilibrated on every row's values, then updated to the guess
            let mut settings = clarabel_settings(s);
            settings.max_iter = MAX_ITER;
            let am = self.a.as_ref().expect("masked A");
            match DefaultSolver::new(p, q, am, &self.b, &cones, settings) {
                Ok(sv) => self.solver = Some(sv),
                Err(_) => return (false, 0),
            }
            self.mask(a, b, l, false);
        }
        let am = self.a.as_ref().expect("masked A");
        match run_clarabel(&mut self.solver, (p, q, am, &self.b), &cones, s) {
            Ok(sv) => {
                let sol = &sv.solution;
                let ok = sol.status == SolverStatus::Solved
                    && sol.x.iter().chain(&sol.z).all(|v| v.is_finite());
                (ok, sol.iterations as usize)
            }
            Err(_) => {
                self.solver = None;
                (false, 0)
            }
        }
    }

    /// The equality QP's `A` and `b` from the full QP's `a` and `b`: its
    /// pattern at the first call, then the values, the rows outside the
    /// guess zeroed (unless `all`).
    fn mask(&mut self, a: &CscMatrix<f64>, b: &[f64], l: &QpLayout, all: bool) {
        let (me, skip) = (l.dyn_rows(), skipped(l));
        let kept_row = |r: usize| r < me || r >= me + skip;
        if self.a.is_none() {
            let mut m = CscMatrix::new(b.len() - skip, a.n, vec![0; a.n + 1], vec![], vec![]);
            m.colptr.clear();
            m.rowval.clear();
            m.colptr.push(0);
            self.src.clear();
            for c in 0..a.n {
                for k in a.colptr[c]..a.colptr[c + 1] {
                    let r = a.rowval[k];
                    if kept_row(r) {
                        m.rowval.push(if r < me { r } else { r - skip });
                        self.src.push(k);
                    }
                }
                m.colptr.push(m.rowval.len());
            }
            m.nzval.resize(m.rowval.len(), 0.0);
            self.a = Some(m);
        }
        let on = &self.on;
        let active = |r: usize| all || r < me || on[r - me];
        let am = self.a.as_mut().expect("pattern built above");
        for (v, &k) in am.nzval.iter_mut().zip(&self.src) {
            *v = if active(a.rowval[k]) { a.nzval[k] } else { 0.0 };
        }
        self.b.clear();
        self.b.extend_from_slice(&b[..me]);
        self.b
            .extend((me + skip..b.len()).map(|r| if active(r) { b[r] } else { 0.0 }));
    }

    /// Check the equality QP's solution against the full QP: drop every
    /// guessed row whose multiplier is below `−tol·max(1, ‖y‖∞)`, and add
    /// rows outside the guess that it violates ([`ActiveSet::add_farthest`])
    /// (beyond `tol·max(1, |b_i|)`; far: by the distance to the row's
    /// hyperplane).
    fn correct(&mut self, a: &CscMatrix<f64>, b: &[f64], l: &QpLayout, tol: f64) -> Check {
        let (me, skip) = (l.dyn_rows(), skipped(l));
        let sol = &self.solver.as_ref().expect("solver").solution;
        let mi = b.len() - me;
        self.rows.clear();
        self.rows.resize(mi, 0.0);
        for c in 0..a.n {
            for k in a.colptr[c]..a.colptr[c + 1] {
                if a.rowval[k] >= me {
                    self.rows[a.rowval[k] - me] += a.nzval[k] * sol.x[c];
                }
            }
        }
        let ymax = sol.z[me..].iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let mut changed = false;
        self.cand.clear();
        for (i, on) in self.on.iter_mut().enumerate() {
            let excess = self.rows[i] - b[me + i];
            if *on {
                if sol.z[me + i - skip] < -tol * ymax {
                    *on = false;
                    changed = true;
                }
            } else if excess > tol * b[me + i].abs().max(1.0) {
                self.cand.push((excess / self.norms[i].max(1e-300), i));
            }
        }
        if !self.cand.is_empty() {
            if !self.add_farthest(l) {
                return Check::Limit;
            }
            changed = true;
        }
        if changed {
            Check::Changed
        } else {
            Check::Optimal
        }
    }

    /// The equality QP's solution of the last successful [`ActiveSet::solve`]
    /// (its `z` in the equality QP's rows: see [`ActiveSet::multipliers`]).
    pub(super) fn solution(&self) -> &DefaultSolution<f64> {
        &self.solver.as_ref().expect("solver").solution
    }

    /// The full QP's multipliers of the last successful solve into `y`
    /// (`m` rows): the equality QP's, 0 off the guess (and for the limits),
    /// a guessed row's clamped at 0 (within the tolerance).
    pub(super) fn multipliers(&self, l: &QpLayout, y: &mut Vec<f64>) {
        let (me, skip) = (l.dyn_rows(), skipped(l));
        let z = &self.solution().z;
        y.clear();
        y.extend_from_slice(&z[..me]);
        y.resize(l.m(), 0.0);
        for (i, &on) in self.on.iter().enumerate().skip(skip) {
            y[me + i] = if on { z[me + i - skip].max(0.0) } else { 0.0 };
        }
    }

    /// Keep the active set of an interior-point solution `sol` of the full
    /// QP: the rows whose multiplier exceeds their slack.
    pub(super) fn keep_ipm(&mut self, sol: &DefaultSolution<f64>, u: &[Vec5], l: &QpLayout) {
        let me = l.dyn_rows();
        self.kept.clear();
        self.kept
            .extend(sol.z[me..].iter().zip(&sol.s[me..]).map(|(z, s)| z > s));
        next_torques(&mut self.u_next, u, &sol.x);
        self.kept_valid = true;
    }
}

/// `‖a_i‖₂` of every inequality row `i` (row `me + i`) of `a` into `norms`.
fn row_norms(a: &CscMatrix<f64>, me: usize, norms: &mut Vec<f64>) {
    norms.clear();
    norms.resize(a.m - me, 0.0);
    for (&r, &v) in a.rowval.iter().zip(&a.nzval) {
        if r >= me {
            norms[r - me] += v * v;
        }
    }
    for n in norms.iter_mut() {
        *n = n.sqrt();
    }
}

/// `u + Δτ` into `u_next` from a solution vector `x` (torque steps first).
fn next_torques(u_next: &mut Vec<Vec5>, u: &[Vec5], x: &[f64]) {
    u_next.clear();
    u_next.extend(
        u.iter()
            .enumerate()
            .map(|(i, ui)| ui + Vec5::from_fn(|c, _| x[5 * i + c])),
    );
}
