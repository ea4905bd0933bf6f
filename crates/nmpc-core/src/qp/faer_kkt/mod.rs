//! `faer_kkt`: the equality-constrained QP as one sparse symmetric KKT solve
//! with faer's sparse `LDLᵀ` (for the `sqp` backend's equality-QP shortcut).
//!
//! # The system
//!
//! The equality-only QP `min ½ xᵀP x + qᵀx  s.t.  A x = b` (P ∈ ℝⁿˣⁿ symmetric
//! positive *semi*-definite, given as its upper triangle; A ∈ ℝᵐˣⁿ) has, in
//! clarabel's sign convention (`P x + q + Aᵀz = 0`, `A x = b`, zero cone), the
//! optimality conditions
//!
//! ```text
//!     K u = r,     K = [ P   Aᵀ ],   u = [ x ],   r = [ −q ]
//!                      [ A   0  ]        [ z ]        [  b ]
//! ```
//!
//! K is symmetric indefinite. It is nonsingular iff A has full row rank and
//! P is positive definite on null(A) — true for the multiple-shooting QP even
//! with zero weight on the joint rates: A = [−B | I − A_j …] has a unit
//! block-bidiagonal state part (full row rank), the states of null(A) are
//! fixed by the torques, and `P ⪰ blkdiag(2W1, 0)` with `W1 ≻ 0`.
//!
//! # Factorization: equilibration, static regularization, then refinement
//!
//! The pattern of K is fixed by the problem shape, so the symbolic analysis
//! (AMD fill-reducing ordering, elimination tree, the pattern of L; simplicial
//! or supernodal as faer decides, simplicial on the walking problem) is done
//! once in [`FaerKkt::new`]. Each [`FaerKkt::factor`] first equilibrates K
//! symmetrically, `K̃ = S K S` with `S = diag(s) > 0` from Ruiz passes
//! `sᵢ ← sᵢ / √‖(S K S)ᵢ‖∞` (P's entries span 1e-3 … 1e3 on the walking
//! problem; without this a fixed δ works only in a narrow window) —
//! `ruiz_iter` passes per factorization, continuing from the previous
//! factorization's S, so a slowly drifting K is tracked for one O(nnz) pass
//! and S affects the answer only through round-off — then factors
//! numerically, without pivoting,
//!
//! ```text
//!     K̃_δ = S K S + blkdiag(δ Iₙ, −δ Iₘ)  =  L D Lᵀ   (after the AMD permutation)
//! ```
//!
//! K̃_δ is *quasi-definite* (S P S + δI ≻ 0, −δI ≺ 0), so an `LDLᵀ`
//! factorization with diagonal D exists for *every* symmetric permutation
//! (Vanderbei 1995), with n positive and m negative pivots; faer's dynamic
//! regularization (expected pivot signs `+1`/`−1`) guards against round-off
//! flipping a pivot's sign.
//!
//! `M = S⁻¹ K̃_δ S⁻¹` is not K. [`FaerKkt::solve`] removes the perturbation by
//! iterative refinement on the *unregularized, unscaled* K, in f64:
//!
//! ```text
//!     u₀ = M⁻¹ r,     u_{k+1} = u_k + M⁻¹ (r − K u_k),     M⁻¹ = S K̃_δ⁻¹ S,
//! ```
//!
//! whose error contracts by `‖I − M⁻¹K‖ = ‖S K̃_δ⁻¹ blkdiag(δI, −δI) S⁻¹‖ ≈ δ‖K̃⁻¹‖`
//! per step (plus the round-off of the factorization). The refinement stops
//! when the componentwise (Oettli–Prager) backward error
//!
//! ```text
//!     ω(u) = maxᵢ |r − K u|ᵢ / (|K| |u| + |r|)ᵢ
//! ```
//!
//! — the smallest relative change of the entries of K and r of which u is
//! the exact solution — is at round-off (`refine_tol`). In a row whose
//! denominator is itself at round-off level (a pin row `ξ = 0`, where
//! `(|K||u| + |r|)ᵢ = |ξ|` and so ω = 1 for every ξ ≠ 0) the denominator is
//! `(|K||u|)ᵢ + ‖Kᵢ‖∞‖u‖∞` instead (Arioli, Demmel, Duff 1989). Refinement
//! also ends when a step does not reduce ω (the better iterate is kept), or
//! reduces it by less than half once ω ≤ `accept_tol`. The answer is thus
//! the exact solution of a system within round-off of K itself, entry by
//! entry: the regularization changes the path, not the result. (A normwise
//! test `‖r − Ku‖/(‖K‖‖u‖ + ‖r‖)` is not enough here: P's entries span
//! 1e-3 … 1e3 and the multipliers are large, so it accepts residuals 1e5
//! times above what a dense LU reaches.) If the refinement cannot bring ω
//! below `accept_tol` (K numerically singular: P not definite on null(A), or
//! A rank deficient, with an inconsistent right-hand side), the solve fails
//! with [`KktError::Singular`] instead of returning an inexact step. A
//! singular K with a *consistent* right-hand side can still be solved to
//! round-off; the answer is then one of its solutions.
//!
//! # Memory
//!
//! Everything — the K pattern and values, the scatter maps of P and A into
//! K, the L values, faer's scratch ([`MemBuffer`]) and the refinement
//! vectors — is allocated in [`FaerKkt::new`]; `factor` and `solve` do not
//! allocate. Bad input is an error ([`KktError`]), never a panic.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::ldlt::factor::{LdltError, LdltRegularization};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LdltRef, SymbolicCholesky,
    SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{FaerError, SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side, Spec};

mod types;
pub use types::{CscPattern, KktError, KktMethod, KktSettings, KktSolveInfo};

/// Sparse `LDLᵀ` solver of the KKT system `[P Aᵀ; A 0] [x; z] = [−q; b]`
/// with a fixed pattern: symbolic analysis once, numeric factorization per
/// [`FaerKkt::factor`], refined solves by [`FaerKkt::solve`]. See the module
/// documentation for the mathematics.
pub struct FaerKkt {
    n: usize,
    m: usize,
    settings: KktSettings,
    /// the patterns given to `new` (checked by `factor_csc`)
    p_colptr: Vec<usize>,
    p_rowval: Vec<usize>,
    a_colptr: Vec<usize>,
    a_rowval: Vec<usize>,
    /// upper triangle of K (CSC, sorted rows, every diagonal entry stored)
    k_colptr: Vec<usize>,
    k_rowval: Vec<usize>,
    /// K's values, unregularized (the refinement's matrix)
    k_val: Vec<f64>,
    /// K_δ's values (the factorized matrix)
    k_reg: Vec<f64>,
    /// entry k of P lands at k_val[p_map[k]]
    p_map: Vec<usize>,
    /// entry k of A lands at k_val[a_map[k]] (as Aᵀ in the upper triangle)
    a_map: Vec<usize>,
    /// position of K's diagonal entry of each column
    diag: Vec<usize>,
    /// expected pivot signs: +1 primal, −1 dual
    signs: Vec<i8>,
    symbolic: SymbolicCholesky<usize>,
    l_val: Vec<f64>,
    mem: MemBuffer,
    /// the static regularization of the factored matrix
    delta: f64,
    factored: bool,
    rhs: Vec<f64>,
    u: Vec<f64>,
    res: Vec<f64>,
    res_new: Vec<f64>,
    corr: Vec<f64>,
    scale: Vec<f64>,
    /// ‖Kᵢ‖∞ of each row
    row_max: Vec<f64>,
    /// the equilibration D
    dscale: Vec<f64>,
}

impl std::fmt::Debug for FaerKkt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FaerKkt")
            .field("n", &self.n)
            .field("m", &self.m)
            .field("kkt_nnz", &self.k_val.len())
            .field("factor_nnz", &self.l_val.len())
            .field("factored", &self.factored)
            .field("delta", &self.delta)
            .finish_non_exhaustive()
    }
}

impl FaerKkt {
    /// Build the solver for `P` (n×n, upper triangle) and `A` (m×n) of these
    /// patterns, with default settings. Values are not read.
    pub fn new(p: CscPattern<'_>, a: CscPattern<'_>) -> Result<Self, KktError> {
        Self::with_settings(p, a, KktSettings::default())
    }

    /// [`FaerKkt::new`] with explicit settings.
    pub fn with_settings(
        p: CscPattern<'_>,
        a: CscPattern<'_>,
        settings: KktSettings,
    ) -> Result<Self, KktError> {
        settings.validate()?;
        if p.nrows != p.ncols {
            return Err(KktError::DimensionMismatch {
                what: "P rows (P must be square)",
                expected: p.ncols,
                found: p.nrows,
            });
        }
        if a.ncols != p.ncols {
            return Err(KktError::DimensionMismatch {
                what: "A columns (= P columns)",
                expected: p.ncols,
                found: a.ncols,
            });
        }
        p.validate("P", true)?;
        a.validate("A", false)?;
        let (n, m) = (p.ncols, a.nrows);
        let dim = n + m;

        // Upper triangle of K. Column j < n: P's column j with its diagonal
        // (inserted if absent). Column n+i: row i of A (as Aᵀ's column),
        // then the diagonal (n+i, n+i).
        let mut a_row_count = vec![0usize; m];
        for &i in a.rowval {
            a_row_count[i] += 1;
        }
        let mut k_colptr = Vec::with_capacity(dim + 1);
        let mut k_rowval = Vec::with_capacity(p.nnz() + n + a.nnz() + m);
        let mut p_map = vec![0usize; p.nnz()];
        let mut diag = vec![0usize; dim];
        k_colptr.push(0);
        for j in 0..n {
            let mut has_diag = false;
            for k in p.colptr[j]..p.colptr[j + 1] {
                let i = p.rowval[k];
                p_map[k] = k_rowval.len();
                if i == j {
                    has_diag = true;
                    diag[j] = k_rowval.len();
                }
                k_rowval.push(i);
            }
            if !has_diag {
                // rows are < j (upper, sorted): the diagonal goes last
                diag[j] = k_rowval.len();
                k_rowval.push(j);
            }
            k_colptr.push(k_rowval.len());
        }
        // transpose of A into columns n..n+m
        let mut next = vec![0usize; m];
        for i in 0..m {
            next[i] = k_colptr[n + i];
            k_colptr.push(k_colptr[n + i] + a_row_count[i] + 1);
        }
        k_rowval.resize(k_colptr[dim], 0);
        let mut a_map = vec![0usize; a.nnz()];
        for j in 0..n {
            for k in a.colptr[j]..a.colptr[j + 1] {
                let i = a.rowval[k];
                a_map[k] = next[i];
                k_rowval[next[i]] = j;
                next[i] += 1;
            }
        }
        for i in 0..m {
            debug_assert_eq!(next[i] + 1, k_colptr[n + i + 1]);
            diag[n + i] = next[i];
            k_rowval[next[i]] = n + i;
        }
        let nnz = k_rowval.len();

        let k_sym = SymbolicSparseColMatRef::new_checked(dim, dim, &k_colptr, None, &k_rowval);
        let symbolic = factorize_symbolic_cholesky(
            k_sym,
            Side::Upper,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: match settings.method {
                    KktMethod::Auto => SupernodalThreshold::AUTO,
                    KktMethod::Simplicial => SupernodalThreshold::FORCE_SIMPLICIAL,
                    KktMethod::Supernodal => SupernodalThreshold::FORCE_SUPERNODAL,
                },
                ..CholeskySymbolicParams::default()
            },
        )
        .map_err(|e: FaerError| KktError::Faer(format!("{e}")))?;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Spec::default()),
            symbolic.solve_in_place_scratch::<f64>(1, Par::Seq),
        ]);
        let mem = MemBuffer::try_new(req)
            .map_err(|_| KktError::Faer("out of memory for the scratch".into()))?;
        let l_val = vec![0.0; symbolic.len_val()];
        let signs = (0..dim).map(|j| if j < n { 1 } else { -1 }).collect();

        Ok(Self {
            n,
            m,
            settings,
            p_colptr: p.colptr.to_vec(),
            p_rowval: p.rowval.to_vec(),
            a_colptr: a.colptr.to_vec(),
            a_rowval: a.rowval.to_vec(),
            k_colptr,
            k_rowval,
            k_val: vec![0.0; nnz],
            k_reg: vec![0.0; nnz],
            p_map,
            a_map,
            diag,
            signs,
            symbolic,
            l_val,
            mem,
            delta: 0.0,
            factored: false,
            rhs: vec![0.0; dim],
            u: vec![0.0; dim],
            res: vec![0.0; dim],
            res_new: vec![0.0; dim],
            corr: vec![0.0; dim],
            scale: vec![0.0; dim],
            row_max: vec![0.0; dim],
            dscale: vec![1.0; dim],
        })
    }

    /// Number of primal variables n.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of equality rows m.
    pub fn m(&self) -> usize {
        self.m
    }

    /// Stored entries of L (fill of the ordering).
    pub fn factor_nnz(&self) -> usize {
        self.l_val.len()
    }

    /// Stored entries of K's upper triangle.
    pub fn kkt_nnz(&self) -> usize {
        self.k_val.len()
    }

    /// Whether faer chose (or was told) the supernodal factorization.
    pub fn is_supernodal(&self) -> bool {
        matches!(self.symbolic.raw(), SymbolicCholeskyRaw::Supernodal(_))
    }

    /// The static regularization δ of the last factorization.
    pub fn delta(&self) -> f64 {
        self.delta
    }

    /// Factor K for these values (P's upper-triangle `nzval`, A's `nzval`,
    /// in the order of the patterns given to [`FaerKkt::new`]).
    pub fn factor(&mut self, p_val: &[f64], a_val: &[f64]) -> Result<(), KktError> {
        self.factored = false;
        check_len("P values", self.p_map.len(), p_val.len())?;
        check_len("A values", self.a_map.len(), a_val.len())?;
        check_finite("P values", p_val)?;
        check_finite("A values", a_val)?;
        self.k_val.fill(0.0);
        for (&k, &v) in self.p_map.iter().zip(p_val) {
            self.k_val[k] = v;
        }
        for (&k, &v) in self.a_map.iter().zip(a_val) {
            self.k_val[k] = v;
        }
        // ‖Kᵢ‖∞ of every row, from the upper triangle
        self.row_max.fill(0.0);
        for j in 0..self.n + self.m {
            for k in self.k_colptr[j]..self.k_colptr[j + 1] {
                let (i, v) = (self.k_rowval[k], self.k_val[k].abs());
                self.row_max[i] = self.row_max[i].max(v);
                self.row_max[j] = self.row_max[j].max(v);
            }
        }
        // symmetric Ruiz equilibration: K̃ = D K D with every row of K̃ of
        // ∞-norm ≈ 1 (a zero row keeps its dᵢ), `ruiz_iter` passes starting
        // from the previous factorization's D (from I after `new` or when D
        // degenerated): a drifting K is tracked at the cost of one pass
        let dim = self.n + self.m;
        if !self
            .dscale
            .iter()
            .all(|d| d.is_finite() && *d > 1e-150 && *d < 1e150)
        {
            self.dscale.fill(1.0);
        }
        for _ in 0..self.settings.ruiz_iter {
            let rm = &mut self.scale;
            rm.fill(0.0);
            for j in 0..dim {
                let dj = self.dscale[j];
                for k in self.k_colptr[j]..self.k_colptr[j + 1] {
                    let i = self.k_rowval[k];
                    let v = (self.dscale[i] * self.k_val[k] * dj).abs();
                    rm[i] = rm[i].max(v);
                    rm[j] = rm[j].max(v);
                }
            }
            for (d, &r) in self.dscale.iter_mut().zip(rm.iter()) {
                if r > 0.0 {
                    *d /= r.sqrt();
                }
            }
        }
        let delta = self.settings.static_reg;
        self.delta = delta;
        for j in 0..dim {
            let dj = self.dscale[j];
            for k in self.k_colptr[j]..self.k_colptr[j + 1] {
                self.k_reg[k] = self.dscale[self.k_rowval[k]] * self.k_val[k] * dj;
            }
        }
        for (j, &d) in self.diag.iter().enumerate() {
            self.k_reg[d] += if j < self.n { delta } else { -delta };
        }
        let k = SparseColMatRef::new(
            SymbolicSparseColMatRef::new_checked(
                self.n + self.m,
                self.n + self.m,
                &self.k_colptr,
                None,
                &self.k_rowval,
            ),
            &self.k_reg,
        );
        let reg = LdltRegularization {
            dynamic_regularization_signs: Some(&self.signs),
            dynamic_regularization_delta: self.settings.dynamic_delta,
            dynamic_regularization_epsilon: self.settings.dynamic_eps,
        };
        let stack = MemStack::new(&mut self.mem);
        match self.symbolic.factorize_numeric_ldlt(
            &mut self.l_val,
            k,
            Side::Upper,
            reg,
            Par::Seq,
            stack,
            Spec::default(),
        ) {
            Ok(_) => {}
            Err(LdltError::ZeroPivot { index }) => return Err(KktError::ZeroPivot { index }),
        }
        if let Some(i) = self.l_val.iter().position(|v| !v.is_finite()) {
            return Err(KktError::ZeroPivot { index: i + 1 });
        }
        self.factored = true;
        Ok(())
    }

    /// [`FaerKkt::factor`] from full CSC matrices (clarabel's `CscMatrix`
    /// fields), checking that their patterns are the ones of `new`.
    pub fn factor_csc(
        &mut self,
        p: CscPattern<'_>,
        p_val: &[f64],
        a: CscPattern<'_>,
        a_val: &[f64],
    ) -> Result<(), KktError> {
        if p.nrows != self.n
            || p.ncols != self.n
            || p.colptr != self.p_colptr.as_slice()
            || p.rowval != self.p_rowval.as_slice()
        {
            self.factored = false;
            return Err(KktError::PatternChanged { matrix: "P" });
        }
        if a.nrows != self.m
            || a.ncols != self.n
            || a.colptr != self.a_colptr.as_slice()
            || a.rowval != self.a_rowval.as_slice()
        {
            self.factored = false;
            return Err(KktError::PatternChanged { matrix: "A" });
        }
        self.factor(p_val, a_val)
    }

    /// Solve `P x + Aᵀ z = −q`, `A x = b` with the last factorization, to
    /// round-off by iterative refinement on the unregularized K.
    pub fn solve(
        &mut self,
        q: &[f64],
        b: &[f64],
        x_out: &mut [f64],
        z_out: &mut [f64],
    ) -> Result<KktSolveInfo, KktError> {
        let (n, m) = (self.n, self.m);
        check_len("q", n, q.len())?;
        check_len("b", m, b.len())?;
        check_len("x_out", n, x_out.len())?;
        check_len("z_out", m, z_out.len())?;
        check_finite("q", q)?;
        check_finite("b", b)?;
        if !self.factored {
            return Err(KktError::NotFactored);
        }
        for (r, &v) in self.rhs[..n].iter_mut().zip(q) {
            *r = -v;
        }
        self.rhs[n..].copy_from_slice(b);
        let r_norm = norm_inf(&self.rhs);

        self.u.copy_from_slice(&self.rhs);
        self.apply_inverse_u();
        let mut omega = kkt_residual(
            (&self.k_colptr, &self.k_rowval, &self.k_val, &self.row_max),
            &self.rhs,
            &self.u,
            &mut self.res,
            &mut self.scale,
        );
        let mut steps = 0;
        while steps < self.settings.max_refine
            && omega.is_finite()
            && omega > self.settings.refine_tol
        {
            self.corr.copy_from_slice(&self.res);
            self.apply_inverse_corr();
            for (u, c) in self.u.iter_mut().zip(&self.corr) {
                *u += c;
            }
            let omega_new = kkt_residual(
                (&self.k_colptr, &self.k_rowval, &self.k_val, &self.row_max),
                &self.rhs,
                &self.u,
                &mut self.res_new,
                &mut self.scale,
            );
            if !(omega_new < omega) {
                // no progress: keep the previous iterate
                for (u, c) in self.u.iter_mut().zip(&self.corr) {
                    *u -= c;
                }
                break;
            }
            steps += 1;
            std::mem::swap(&mut self.res, &mut self.res_new);
            let ratio = omega_new / omega;
            omega = omega_new;
            // slow progress ends the refinement once the answer is
            // acceptable; before that, up to `max_refine` steps are spent
            if ratio > 0.5 && omega <= self.settings.accept_tol {
                break;
            }
        }
        if !(omega <= self.settings.accept_tol) || self.u.iter().any(|v| !v.is_finite()) {
            return Err(KktError::Singular {
                backward_error: if omega.is_nan() { f64::INFINITY } else { omega },
            });
        }
        let res_norm = norm_inf(&self.res);
        x_out.copy_from_slice(&self.u[..n]);
        z_out.copy_from_slice(&self.u[n..]);
        Ok(KktSolveInfo {
            refinement_steps: steps,
            backward_error: omega,
            relative_residual: if r_norm > 0.0 { res_norm / r_norm } else { 0.0 },
        })
    }

    /// `u ← M⁻¹ u` with `M = D⁻¹ K̃_δ D⁻¹` (the regularized K).
    fn apply_inverse_u(&mut self) {
        apply_inverse(
            &self.symbolic,
            &self.l_val,
            &self.dscale,
            &mut self.u,
            &mut self.mem,
        );
    }

    /// `corr ← M⁻¹ corr`.
    fn apply_inverse_corr(&mut self) {
        apply_inverse(
            &self.symbolic,
            &self.l_val,
            &self.dscale,
            &mut self.corr,
            &mut self.mem,
        );
    }
}

/// `v ← D K̃_δ⁻¹ D v` with the factorization of `K̃_δ` in `l_val`.
fn apply_inverse(
    symbolic: &SymbolicCholesky<usize>,
    l_val: &[f64],
    dscale: &[f64],
    v: &mut [f64],
    mem: &mut MemBuffer,
) {
    for (x, d) in v.iter_mut().zip(dscale) {
        *x *= d;
    }
    let dim = v.len();
    LdltRef::new(symbolic, l_val).solve_in_place_with_conj(
        Conj::No,
        MatMut::from_column_major_slice_mut(v, dim, 1),
        Par::Seq,
        MemStack::new(mem),
    );
    for (x, d) in v.iter_mut().zip(dscale) {
        *x *= d;
    }
}

fn check_len(what: &'static str, expected: usize, found: usize) -> Result<(), KktError> {
    if expected == found {
        Ok(())
    } else {
        Err(KktError::DimensionMismatch {
            what,
            expected,
            found,
        })
    }
}

fn check_finite(what: &'static str, v: &[f64]) -> Result<(), KktError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(KktError::NonFinite { what, index }),
        None => Ok(()),
    }
}

fn norm_inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a: f64, &b| a.max(b.abs()))
}

/// `out = r − K u` for K symmetric given by its upper triangle (CSC), and
/// the backward error `maxᵢ |r − K u|ᵢ / dᵢ` with the componentwise
/// denominator `dᵢ = (|K||u| + |r|)ᵢ`, or, in a row where that is at
/// round-off level (Arioli–Demmel–Duff 1989), `dᵢ = (|K||u|)ᵢ + ‖Kᵢ‖∞‖u‖∞`
/// (`row_max` = `‖Kᵢ‖∞`, `scale` is scratch).
fn kkt_residual(
    (colptr, rowval, val, row_max): (&[usize], &[usize], &[f64], &[f64]),
    r: &[f64],
    u: &[f64],
    out: &mut [f64],
    scale: &mut [f64],
) -> f64 {
    out.copy_from_slice(r);
    scale.fill(0.0);
    for j in 0..u.len() {
        let uj = u[j];
        let (mut acc, mut acc_abs) = (0.0, 0.0);
        for k in colptr[j]..colptr[j + 1] {
            let (i, v) = (rowval[k], val[k]);
            out[i] -= v * uj;
            scale[i] += (v * uj).abs();
            if i != j {
                acc += v * u[i];
                acc_abs += (v * u[i]).abs();
            }
        }
        out[j] -= acc;
        scale[j] += acc_abs;
    }
    let u_norm = norm_inf(u);
    let tau = 1000.0 * u.len() as f64 * f64::EPSILON;
    let mut omega = 0.0f64;
    for i in 0..u.len() {
        let e = out[i].abs();
        if e.is_nan() {
            return f64::NAN;
        }
        if e == 0.0 {
            continue;
        }
        let normwise = row_max[i] * u_norm;
        let mut d = scale[i] + r[i].abs();
        if d <= tau * (normwise + r[i].abs()) {
            d = scale[i] + normwise;
        }
        omega = omega.max(if d > 0.0 { e / d } else { f64::INFINITY });
    }
    omega
}

#[cfg(test)]
mod tests;
