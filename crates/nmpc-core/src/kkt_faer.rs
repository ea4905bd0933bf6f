//! `kkt_faer`: the equality-constrained QP as one sparse symmetric KKT solve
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

/// A borrowed compressed-sparse-column pattern (clarabel's `CscMatrix`
/// fields `m, n, colptr, rowval`): column `j` holds the rows
/// `rowval[colptr[j]..colptr[j+1]]`, strictly increasing.
#[derive(Debug, Clone, Copy)]
pub struct CscPattern<'a> {
    /// Number of rows.
    pub nrows: usize,
    /// Number of columns.
    pub ncols: usize,
    /// Column pointers, `ncols + 1` of them, `colptr[0] = 0`.
    pub colptr: &'a [usize],
    /// Row index of each stored entry.
    pub rowval: &'a [usize],
}

impl<'a> CscPattern<'a> {
    /// A pattern from clarabel-style fields.
    pub fn new(nrows: usize, ncols: usize, colptr: &'a [usize], rowval: &'a [usize]) -> Self {
        Self {
            nrows,
            ncols,
            colptr,
            rowval,
        }
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.rowval.len()
    }

    /// Check the CSC invariants (and, if `upper`, that no entry lies below
    /// the diagonal).
    fn validate(&self, matrix: &'static str, upper: bool) -> Result<(), KktError> {
        let bad = |column, reason| KktError::InvalidPattern {
            matrix,
            column,
            reason,
        };
        if self.colptr.len() != self.ncols + 1 {
            return Err(KktError::DimensionMismatch {
                what: if upper { "P.colptr" } else { "A.colptr" },
                expected: self.ncols + 1,
                found: self.colptr.len(),
            });
        }
        if self.colptr[0] != 0 {
            return Err(bad(0, "colptr[0] must be 0"));
        }
        if self.colptr[self.ncols] != self.rowval.len() {
            return Err(bad(
                self.ncols,
                "colptr[ncols] must equal the number of entries",
            ));
        }
        for j in 0..self.ncols {
            let (s, e) = (self.colptr[j], self.colptr[j + 1]);
            if s > e {
                return Err(bad(j, "column pointers decrease"));
            }
            let rows = &self.rowval[s..e];
            for (k, &i) in rows.iter().enumerate() {
                if i >= self.nrows {
                    return Err(bad(j, "row index out of range"));
                }
                if upper && i > j {
                    return Err(bad(j, "entry below the diagonal (P must be upper)"));
                }
                if k > 0 && rows[k - 1] >= i {
                    return Err(bad(j, "row indices not strictly increasing"));
                }
            }
        }
        Ok(())
    }
}

/// Errors of [`FaerKkt`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KktError {
    /// A dimension or a length does not match the problem.
    #[error("{what}: expected {expected}, found {found}")]
    DimensionMismatch {
        /// What was measured.
        what: &'static str,
        /// The length the problem needs.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// A CSC pattern breaks an invariant.
    #[error("{matrix}: invalid CSC pattern at column {column}: {reason}")]
    InvalidPattern {
        /// `"P"` or `"A"`.
        matrix: &'static str,
        /// The offending column.
        column: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// A matrix handed to [`FaerKkt::factor_csc`] has another pattern than
    /// the one the solver was built for.
    #[error("{matrix}: the pattern differs from the one given to FaerKkt::new")]
    PatternChanged {
        /// `"P"` or `"A"`.
        matrix: &'static str,
    },
    /// An input value is NaN or infinite.
    #[error("{what}[{index}] is not finite")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// Index of the first non-finite value.
        index: usize,
    },
    /// A settings value is out of range.
    #[error("invalid setting {0}")]
    InvalidSettings(&'static str),
    /// [`FaerKkt::solve`] before a successful [`FaerKkt::factor`].
    #[error("solve called without a successful factorization")]
    NotFactored,
    /// The numeric factorization met a zero or non-finite pivot.
    #[error("zero or non-finite pivot at (permuted) index {index}")]
    ZeroPivot {
        /// One-based index of the pivot, in the permuted order.
        index: usize,
    },
    /// Iterative refinement could not bring the backward error to
    /// `accept_tol`: K is numerically singular (or too ill-conditioned).
    #[error("KKT matrix numerically singular: backward error {backward_error:e} after refinement")]
    Singular {
        /// The smallest normwise backward error reached.
        backward_error: f64,
    },
    /// faer's symbolic analysis failed (index overflow, out of memory).
    #[error("faer symbolic factorization: {0}")]
    Faer(String),
}

/// Which of faer's numeric factorizations to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KktMethod {
    /// faer decides from the flop count of the symbolic analysis.
    Auto,
    /// Simplicial (entry by entry; best for very sparse factors).
    Simplicial,
    /// Supernodal (dense blocks).
    Supernodal,
}

/// Numerical settings of [`FaerKkt`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KktSettings {
    /// Static regularization δ of the equilibrated K̃. Default 1e-9.
    pub static_reg: f64,
    /// Dynamic regularization threshold: a pivot of the wrong sign or with
    /// `|d| ≤ dynamic_eps` is replaced by `±dynamic_delta`. Default 1e-13.
    pub dynamic_eps: f64,
    /// Dynamic regularization value. Default 1e-7.
    pub dynamic_delta: f64,
    /// Ruiz equilibration passes per factorization, each continuing from
    /// the previous factorization's scaling (0 = keep it; the first
    /// factorization starts from I). Default 1.
    pub ruiz_iter: usize,
    /// Maximum refinement steps. Default 10.
    pub max_refine: usize,
    /// Backward error at which refinement stops. Default 1e-15.
    pub refine_tol: f64,
    /// Largest backward error accepted as a solution. Default 1e-12.
    pub accept_tol: f64,
    /// Simplicial or supernodal. Default `Auto`.
    pub method: KktMethod,
}

impl Default for KktSettings {
    fn default() -> Self {
        Self {
            static_reg: 1e-9,
            dynamic_eps: 1e-13,
            dynamic_delta: 1e-7,
            ruiz_iter: 1,
            max_refine: 10,
            refine_tol: 1e-15,
            accept_tol: 1e-12,
            method: KktMethod::Auto,
        }
    }
}

impl KktSettings {
    fn validate(&self) -> Result<(), KktError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.static_reg) {
            return Err(KktError::InvalidSettings("static_reg: finite and > 0"));
        }
        if !pos(self.dynamic_eps) || !pos(self.dynamic_delta) {
            return Err(KktError::InvalidSettings(
                "dynamic_eps, dynamic_delta: finite and > 0",
            ));
        }
        if !pos(self.refine_tol) || !pos(self.accept_tol) {
            return Err(KktError::InvalidSettings(
                "refine_tol, accept_tol: finite and > 0",
            ));
        }
        Ok(())
    }
}

/// What one [`FaerKkt::solve`] did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct KktSolveInfo {
    /// Refinement steps taken (each one triangular solve pair and one K·u).
    pub refinement_steps: usize,
    /// Componentwise backward error `maxᵢ |r − K u|ᵢ / (|K||u| + |r|)ᵢ` of
    /// the answer (Oettli–Prager: the smallest relative perturbation of the
    /// entries of K and r of which u is the exact solution).
    pub backward_error: f64,
    /// `‖r − K u‖∞ / ‖r‖∞` of the answer (0 when r = 0).
    pub relative_residual: f64,
}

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
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// splitmix64: a seeded, dependency-free generator of test data.
    struct Rng(u64);
    impl Rng {
        fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        /// uniform in [−1, 1)
        fn u(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
        fn mat(&mut self, r: usize, c: usize, s: f64) -> DMatrix<f64> {
            DMatrix::from_fn(r, c, |_, _| s * self.u())
        }
    }

    /// An owned CSC matrix (clarabel's field layout).
    #[derive(Clone)]
    struct Csc {
        m: usize,
        n: usize,
        colptr: Vec<usize>,
        rowval: Vec<usize>,
        nzval: Vec<f64>,
    }
    impl Csc {
        fn pattern(&self) -> CscPattern<'_> {
            CscPattern::new(self.m, self.n, &self.colptr, &self.rowval)
        }
        fn push(&mut self, r: usize, v: f64) {
            self.rowval.push(r);
            self.nzval.push(v);
        }
        fn end_col(&mut self) {
            self.colptr.push(self.rowval.len());
        }
        fn empty(m: usize, n: usize) -> Self {
            Csc {
                m,
                n,
                colptr: vec![0],
                rowval: vec![],
                nzval: vec![],
            }
        }
    }

    /// Options of a synthetic equality QP of the `sqp` layout.
    #[derive(Clone, Copy)]
    struct Shape {
        np: usize,
        nc: usize,
        /// soft groups (slack columns per node, pinned by unit rows)
        ns: usize,
        /// regularization on the whole diagonal (the code's ε; 0 = none)
        reg: f64,
        /// scale of W1 (0 = no torque weight: K singular)
        w1: f64,
        /// scale of W2
        w2: f64,
        /// quadratic slack weight l2
        l2: f64,
    }

    const REAL: Shape = Shape {
        np: 20,
        nc: 10,
        ns: 0,
        reg: 1e-8,
        w1: 1e-3,
        w2: 1e3,
        l2: 0.0,
    };

    /// A random SPD (or, with `rank < 5`, PSD) 5×5 matrix of size ~`s`.
    fn weight(rng: &mut Rng, s: f64, rank: usize) -> DMatrix<f64> {
        let g = rng.mat(5, rank, 1.0);
        let d = DMatrix::from_diagonal(&DVector::from_fn(5, |_, _| 1.0 + 0.5 * rng.u()));
        if rank == 5 {
            (&g * g.transpose() * 0.2 + d) * s
        } else {
            &g * g.transpose() * s
        }
    }

    /// P (upper, as `MsQp::fill_p`) and A (dynamics rows plus the slack
    /// pins, as `MsQp::solve_eq`), with RK4-like Jacobians at dt = 0.01
    /// and one impact stage, plus q and b.
    fn problem(seed: u64, sh: Shape, w2_rank: usize) -> (Csc, Csc, Vec<f64>, Vec<f64>) {
        let mut rng = Rng(seed);
        let (np, nc, ns) = (sh.np, sh.nc, sh.ns);
        let n = 5 * nc + 10 * np + ns * np;
        let me = 10 * np;
        let m = me + ns * np;
        let w1 = weight(&mut rng, sh.w1, 5);
        let w2 = weight(&mut rng, sh.w2, w2_rank);
        let mut p = Csc::empty(n, n);
        for _ in 0..nc {
            for c in 0..5 {
                for r in 0..=c {
                    let v = 2.0 * w1[(r, c)] + if r == c { sh.reg } else { 0.0 };
                    p.push(p.colptr.len() - 1 - c + r, v);
                }
                p.end_col();
            }
        }
        for _ in 0..np {
            for c in 0..10 {
                let col = p.colptr.len() - 1;
                if c < 5 {
                    for r in 0..=c {
                        let v = 2.0 * w2[(r, c)] + if r == c { sh.reg } else { 0.0 };
                        p.push(col - c + r, v);
                    }
                } else if sh.reg > 0.0 {
                    p.push(col, sh.reg);
                }
                p.end_col();
            }
        }
        for _ in 0..np * ns {
            let col = p.colptr.len() - 1;
            if sh.l2 + sh.reg > 0.0 {
                p.push(col, 2.0 * sh.l2 + sh.reg);
            }
            p.end_col();
        }
        let dt = 0.01;
        let impact = np / 2;
        let (mut aj, mut bj) = (Vec::new(), Vec::new());
        for j in 0..np {
            let mut f = DMatrix::<f64>::zeros(10, 10);
            f.view_mut((0, 5), (5, 5)).fill_with_identity();
            f.view_mut((5, 0), (5, 5)).copy_from(&rng.mat(5, 5, 100.0));
            f.view_mut((5, 5), (5, 5)).copy_from(&rng.mat(5, 5, 10.0));
            let mut a = DMatrix::<f64>::identity(10, 10) + f * dt;
            if j == impact {
                // θ̇⁺ = Ξ θ̇⁻ (+ a position-dependent part), a relabelling of θ
                let xi = rng.mat(5, 5, 1.0) + DMatrix::identity(5, 5);
                let rates = &xi * a.rows(5, 5) + rng.mat(5, 10, 0.5);
                a.view_mut((5, 0), (5, 10)).copy_from(&rates);
                a.swap_rows(0, 4);
            }
            let mi = rng.mat(5, 5, 20.0);
            let mut b = DMatrix::<f64>::zeros(10, 5);
            b.view_mut((0, 0), (5, 5))
                .copy_from(&(&mi * (0.5 * dt * dt)));
            b.view_mut((5, 0), (5, 5)).copy_from(&(&mi * dt));
            aj.push(a);
            bj.push(b);
        }
        let mut a = Csc::empty(m, n);
        for i in 0..nc {
            let stages = if i + 1 < nc { i..i + 1 } else { i..np };
            for c in 0..5 {
                for j in stages.clone() {
                    for r in 0..10 {
                        a.push(10 * j + r, -bj[j][(r, c)]);
                    }
                }
                a.end_col();
            }
        }
        for node in 1..=np {
            for c in 0..10 {
                a.push(10 * (node - 1) + c, 1.0);
                if node < np {
                    for r in 0..10 {
                        a.push(10 * node + r, -aj[node][(r, c)]);
                    }
                }
                a.end_col();
            }
        }
        for s in 0..np * ns {
            a.push(me + s, 1.0);
            a.end_col();
        }
        let q = (0..n).map(|_| 10.0 * rng.u()).collect();
        let b = (0..m)
            .map(|i| if i < me { 0.1 * rng.u() } else { 0.0 })
            .collect();
        (p, a, q, b)
    }

    /// The full KKT matrix, dense.
    fn dense_kkt(p: &Csc, a: &Csc) -> DMatrix<f64> {
        let (n, m) = (p.n, a.m);
        let mut k = DMatrix::zeros(n + m, n + m);
        for j in 0..n {
            for t in p.colptr[j]..p.colptr[j + 1] {
                let i = p.rowval[t];
                k[(i, j)] = p.nzval[t];
                k[(j, i)] = p.nzval[t];
            }
            for t in a.colptr[j]..a.colptr[j + 1] {
                let i = a.rowval[t];
                k[(n + i, j)] = a.nzval[t];
                k[(j, n + i)] = a.nzval[t];
            }
        }
        k
    }

    fn rhs(q: &[f64], b: &[f64]) -> DVector<f64> {
        DVector::from_iterator(
            q.len() + b.len(),
            q.iter().map(|v| -v).chain(b.iter().copied()),
        )
    }

    /// Solve with faer; return (x; z) and the info.
    fn faer_solve(p: &Csc, a: &Csc, q: &[f64], b: &[f64]) -> (DVector<f64>, KktSolveInfo) {
        let mut kkt = FaerKkt::new(p.pattern(), a.pattern()).expect("new");
        kkt.factor(&p.nzval, &a.nzval).expect("factor");
        let (mut x, mut z) = (vec![0.0; p.n], vec![0.0; a.m]);
        let info = kkt.solve(q, b, &mut x, &mut z).expect("solve");
        let u = DVector::from_iterator(p.n + a.m, x.into_iter().chain(z));
        (u, info)
    }

    fn rel_residual(k: &DMatrix<f64>, u: &DVector<f64>, r: &DVector<f64>) -> f64 {
        (k * u - r).norm() / r.norm()
    }

    /// Faer against a dense LU of the same K, on problems of the real shape
    /// and on singular-P variants.
    #[test]
    fn kkt_faer_matches_dense_solve() {
        let cases: [(&str, Shape, usize); 6] = [
            ("real (ε = 1e-8)", REAL, 5),
            (
                "singular P: no ε (rates unweighted)",
                Shape { reg: 0.0, ..REAL },
                5,
            ),
            ("singular P: rank-2 W2, no ε", Shape { reg: 0.0, ..REAL }, 2),
            (
                "singular P: W2 = 0, no ε",
                Shape {
                    reg: 0.0,
                    w2: 0.0,
                    ..REAL
                },
                2,
            ),
            (
                "soft groups, l2 = 0, no ε",
                Shape {
                    ns: 2,
                    reg: 0.0,
                    ..REAL
                },
                5,
            ),
            (
                "soft groups, l2 = 5",
                Shape {
                    ns: 3,
                    l2: 5.0,
                    ..REAL
                },
                5,
            ),
        ];
        for (name, sh, rank) in cases {
            let (mut worst, mut worst_dense, mut worst_omega, mut steps) =
                (0.0f64, 0.0f64, 0.0f64, 0);
            for seed in 0..6 {
                let (p, a, q, b) = problem(seed, sh, rank);
                let k = dense_kkt(&p, &a);
                let r = rhs(&q, &b);
                let (u, info) = faer_solve(&p, &a, &q, &b);
                let u_dense = k.clone().lu().solve(&r).expect("dense K nonsingular");
                let res = rel_residual(&k, &u, &r);
                let res_dense = rel_residual(&k, &u_dense, &r);
                let diff = (&u - &u_dense).amax() / u_dense.amax();
                // 1e-12, or where the f64 round-off floor of this K is above
                // it (a dense partial-pivoting LU does no better), that floor
                assert!(
                    res <= 1e-12f64.max(2.0 * res_dense),
                    "{name}, seed {seed}: ‖Ku − r‖/‖r‖ = {res:e} (dense LU: {res_dense:e}), {info:?}"
                );
                // componentwise backward stable: a few ulps
                assert!(
                    info.backward_error <= 1e-14,
                    "{name}, seed {seed}: {info:?}"
                );
                assert!(
                    diff <= 1e-8,
                    "{name}, seed {seed}: ‖u − u_dense‖∞/‖u_dense‖∞ = {diff:e}"
                );
                worst = worst.max(res);
                worst_dense = worst_dense.max(res_dense);
                worst_omega = worst_omega.max(info.backward_error);
                steps = steps.max(info.refinement_steps);
            }
            println!(
                "{name}: max ‖Ku−r‖₂/‖r‖₂ faer {worst:.1e}, dense LU {worst_dense:.1e}; max ω {worst_omega:.1e}; max refinement steps {steps}"
            );
        }
    }

    /// One symbolic analysis, many numeric factorizations with new values.
    #[test]
    fn kkt_faer_refactors_with_the_same_pattern() {
        let (p0, a0, _, _) = problem(100, REAL, 5);
        let mut kkt = FaerKkt::new(p0.pattern(), a0.pattern()).unwrap();
        let (mut x, mut z) = (vec![0.0; p0.n], vec![0.0; a0.m]);
        for seed in 101..106 {
            let (p, a, q, b) = problem(seed, REAL, 5);
            assert_eq!(
                (p.colptr.clone(), a.rowval.clone()),
                (p0.colptr.clone(), a0.rowval.clone())
            );
            kkt.factor_csc(p.pattern(), &p.nzval, a.pattern(), &a.nzval)
                .unwrap();
            kkt.solve(&q, &b, &mut x, &mut z).unwrap();
            let u = DVector::from_iterator(p.n + a.m, x.iter().chain(&z).copied());
            let res = rel_residual(&dense_kkt(&p, &a), &u, &rhs(&q, &b));
            assert!(res <= 1e-12, "seed {seed}: {res:e}");
        }
        assert!(kkt.factor_nnz() >= kkt.kkt_nnz() - (p0.n + a0.m));
    }

    /// A singular K with a generic right-hand side is an error, not a step.
    #[test]
    fn kkt_faer_singular_is_an_error() {
        // P = 0: the torque directions of null(A) are free
        let sh = Shape {
            reg: 0.0,
            w1: 0.0,
            w2: 0.0,
            ..REAL
        };
        let (p, a, q, b) = problem(7, sh, 2);
        let mut kkt = FaerKkt::new(p.pattern(), a.pattern()).unwrap();
        let (mut x, mut z) = (vec![0.0; p.n], vec![0.0; a.m]);
        match kkt.factor(&p.nzval, &a.nzval) {
            // the pivots of K_δ grow like 1/δ until they overflow
            Err(KktError::ZeroPivot { .. }) => {}
            Ok(()) => match kkt.solve(&q, &b, &mut x, &mut z) {
                Err(KktError::Singular { backward_error }) => assert!(backward_error > 1e-12),
                other => panic!("P = 0 accepted: {other:?}"),
            },
            Err(e) => panic!("unexpected {e}"),
        }
        assert!(kkt.solve(&q, &b, &mut x, &mut z).is_err());
        // A rank deficient: a zero slack pin row with b ≠ 0
        let (p, mut a, q, mut b) = problem(8, Shape { ns: 1, ..REAL }, 5);
        let last = a.nzval.len() - 1;
        a.nzval[last] = 0.0;
        let mlast = b.len() - 1;
        b[mlast] = 1.0;
        let mut kkt = FaerKkt::new(p.pattern(), a.pattern()).unwrap();
        let (mut x, mut z) = (vec![0.0; p.n], vec![0.0; a.m]);
        match kkt.factor(&p.nzval, &a.nzval) {
            Err(KktError::ZeroPivot { .. }) => {}
            Ok(()) => assert!(matches!(
                kkt.solve(&q, &b, &mut x, &mut z),
                Err(KktError::Singular { .. })
            )),
            Err(e) => panic!("unexpected {e}"),
        }
    }

    /// Bad input is a typed error, never a panic.
    #[test]
    fn kkt_faer_rejects_bad_input() {
        let sh = Shape {
            np: 3,
            nc: 2,
            ..REAL
        };
        let (p, a, q, b) = problem(3, sh, 5);
        let (n, m) = (p.n, a.m);
        let new = |p: &Csc, a: &Csc| FaerKkt::new(p.pattern(), a.pattern()).map(|_| ());
        // shapes
        let mut bad = p.clone();
        bad.m += 1;
        assert!(matches!(
            new(&bad, &a),
            Err(KktError::DimensionMismatch { .. })
        ));
        let mut bad = a.clone();
        bad.n -= 1;
        assert!(matches!(
            new(&p, &bad),
            Err(KktError::DimensionMismatch { .. })
        ));
        let mut bad = a.clone();
        bad.colptr.pop();
        assert!(matches!(
            new(&p, &bad),
            Err(KktError::DimensionMismatch { .. })
        ));
        // patterns
        let mut bad = a.clone();
        bad.rowval[3] = m;
        assert!(matches!(
            new(&p, &bad),
            Err(KktError::InvalidPattern { .. })
        ));
        let mut bad = a.clone();
        bad.rowval.swap(0, 1);
        assert!(matches!(
            new(&p, &bad),
            Err(KktError::InvalidPattern { .. })
        ));
        let mut bad = p.clone();
        let t = bad.colptr[1];
        bad.rowval[t] = 4; // column 1 gets a row-4 entry: below the diagonal
        assert!(matches!(
            new(&bad, &a),
            Err(KktError::InvalidPattern { .. })
        ));
        let mut bad = p.clone();
        bad.colptr[2] = bad.colptr[3] + 1;
        assert!(matches!(
            new(&bad, &a),
            Err(KktError::InvalidPattern { .. })
        ));
        let mut bad = p.clone();
        *bad.colptr.last_mut().unwrap() += 1;
        assert!(matches!(
            new(&bad, &a),
            Err(KktError::InvalidPattern { .. })
        ));
        let bad_settings = KktSettings {
            static_reg: 0.0,
            ..KktSettings::default()
        };
        assert!(matches!(
            FaerKkt::with_settings(p.pattern(), a.pattern(), bad_settings),
            Err(KktError::InvalidSettings(_))
        ));

        let mut kkt = FaerKkt::new(p.pattern(), a.pattern()).unwrap();
        let (mut x, mut z) = (vec![0.0; n], vec![0.0; m]);
        assert_eq!(
            kkt.solve(&q, &b, &mut x, &mut z),
            Err(KktError::NotFactored)
        );
        // values
        assert!(matches!(
            kkt.factor(&p.nzval[1..], &a.nzval),
            Err(KktError::DimensionMismatch { .. })
        ));
        let mut pv = p.nzval.clone();
        pv[2] = f64::NAN;
        assert_eq!(
            kkt.factor(&pv, &a.nzval),
            Err(KktError::NonFinite {
                what: "P values",
                index: 2
            })
        );
        let mut av = a.nzval.clone();
        av[5] = f64::INFINITY;
        assert!(matches!(
            kkt.factor(&p.nzval, &av),
            Err(KktError::NonFinite { .. })
        ));
        let mut other = a.clone();
        other.rowval.swap(0, 1);
        assert_eq!(
            kkt.factor_csc(p.pattern(), &p.nzval, other.pattern(), &a.nzval),
            Err(KktError::PatternChanged { matrix: "A" })
        );
        assert_eq!(
            kkt.solve(&q, &b, &mut x, &mut z),
            Err(KktError::NotFactored)
        );
        kkt.factor(&p.nzval, &a.nzval).unwrap();
        let mut qq = q.clone();
        qq[0] = f64::NAN;
        assert!(matches!(
            kkt.solve(&qq, &b, &mut x, &mut z),
            Err(KktError::NonFinite { what: "q", .. })
        ));
        assert!(matches!(
            kkt.solve(&q, &b[1..], &mut x, &mut z),
            Err(KktError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            kkt.solve(&q, &b, &mut x[1..], &mut z),
            Err(KktError::DimensionMismatch { .. })
        ));
        // overflowing values: finite in, non-finite inside
        let big: Vec<f64> = a.nzval.iter().map(|v| v * 1e300).collect();
        match kkt.factor(&p.nzval, &big) {
            Ok(()) => assert!(kkt.solve(&q, &b, &mut x, &mut z).is_err()),
            Err(e) => assert!(matches!(e, KktError::ZeroPivot { .. }), "{e}"),
        }
        // and the solver recovers with good values
        kkt.factor(&p.nzval, &a.nzval).unwrap();
        kkt.solve(&q, &b, &mut x, &mut z).unwrap();
    }

    /// Timing against clarabel's equality QP on the same data (as
    /// `run_clarabel`: solver built once, then `update_q/b/A` + `solve`),
    /// interleaved rep by rep so that load from other processes hits every
    /// variant alike. Run in release mode:
    /// `cargo test --release -p nmpc-core --lib kkt_faer_timing -- --ignored --nocapture`.
    #[test]
    #[ignore = "timing; run in release mode with --ignored --nocapture"]
    fn kkt_faer_timing_against_clarabel() {
        use clarabel::algebra::CscMatrix;
        use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
        use std::time::Instant;
        let reps = 400;
        let faer_variants: Vec<(String, KktSettings)> = [
            (KktMethod::Simplicial, 1e-9, 0, 1e-15),
            (KktMethod::Simplicial, 1e-9, 1, 1e-15),
            (KktMethod::Simplicial, 1e-9, 1, 1e-14),
            (KktMethod::Simplicial, 1e-9, 3, 1e-15),
            (KktMethod::Auto, 1e-9, 1, 1e-15),
            (KktMethod::Supernodal, 1e-9, 1, 1e-15),
        ]
        .iter()
        .map(|&(method, static_reg, ruiz_iter, refine_tol)| {
            (
                format!("faer {method:?}, δ {static_reg:e}, Ruiz {ruiz_iter}/factor, refine to {refine_tol:e}"),
                KktSettings {
                    method,
                    static_reg,
                    ruiz_iter,
                    refine_tol,
                    ..KktSettings::default()
                },
            )
        })
        .collect();
        for (name, sh) in [
            ("real (ε = 1e-8)", REAL),
            ("soft groups ns = 2", Shape { ns: 2, ..REAL }),
        ] {
            let (p, a, q, b) = problem(42, sh, 5);
            let k = dense_kkt(&p, &a);
            let r = rhs(&q, &b);
            // clarabel, the shortcut's settings (sqp::clarabel_settings)
            let settings = DefaultSettingsBuilder::default()
                .verbose(false)
                .presolve_enable(false)
                .input_sparse_dropzeros(false)
                .max_iter(100)
                .tol_feas(1e-9)
                .tol_gap_abs(1e-9)
                .tol_gap_rel(1e-9)
                .iterative_refinement_enable(true)
                .build()
                .unwrap();
            let pc = CscMatrix::new(
                p.m,
                p.n,
                p.colptr.clone(),
                p.rowval.clone(),
                p.nzval.clone(),
            );
            let ac = CscMatrix::new(
                a.m,
                a.n,
                a.colptr.clone(),
                a.rowval.clone(),
                a.nzval.clone(),
            );
            let cones = [SupportedConeT::ZeroConeT(a.m)];
            let mut sv = DefaultSolver::new(&pc, &q, &ac, &b, &cones, settings).unwrap();
            sv.solve();
            let mut solvers: Vec<FaerKkt> = faer_variants
                .iter()
                .map(|(_, st)| FaerKkt::with_settings(p.pattern(), a.pattern(), *st).unwrap())
                .collect();
            let (mut x, mut z) = (vec![0.0; p.n], vec![0.0; a.m]);
            let mut t_clarabel = Vec::with_capacity(reps);
            let mut t_faer = vec![Vec::with_capacity(reps); solvers.len()];
            let mut t_factor_only = Vec::with_capacity(reps);
            let mut t_solve_only = Vec::with_capacity(reps);
            let mut infos = vec![KktSolveInfo::default(); solvers.len()];
            for _ in 0..reps {
                let t = Instant::now();
                sv.update_q(&q).unwrap();
                sv.update_b(&b).unwrap();
                sv.update_A(&ac).unwrap();
                sv.solve();
                t_clarabel.push(t.elapsed().as_secs_f64());
                for (i, kk) in solvers.iter_mut().enumerate() {
                    let t = Instant::now();
                    kk.factor(&p.nzval, &a.nzval).unwrap();
                    let t1 = Instant::now();
                    infos[i] = kk.solve(&q, &b, &mut x, &mut z).unwrap();
                    t_faer[i].push(t.elapsed().as_secs_f64());
                    if i == 4 {
                        t_factor_only.push((t1 - t).as_secs_f64());
                        t_solve_only.push(t1.elapsed().as_secs_f64());
                    }
                }
            }
            let uc = DVector::from_iterator(
                p.n + a.m,
                sv.solution.x.iter().chain(&sv.solution.z).copied(),
            );
            let uf = DVector::from_iterator(p.n + a.m, x.iter().chain(&z).copied());
            let pct = |v: &[f64], f: f64| {
                let mut w = v.to_vec();
                w.sort_by(f64::total_cmp);
                1e6 * w[((w.len() - 1) as f64 * f) as usize]
            };
            println!(
                "{name}: n = {}, m = {}, nnz(K upper) = {}, nnz(L) = {}, {reps} interleaved reps, µs median (p10)",
                p.n, a.m, solvers[0].kkt_nnz(), solvers[0].factor_nnz()
            );
            println!(
                "  clarabel eq QP: {:.1} ({:.1}) — {} IP iterations, {:?}, ‖Ku−r‖₂/‖r‖₂ = {:.1e}",
                pct(&t_clarabel, 0.5),
                pct(&t_clarabel, 0.1),
                sv.solution.iterations,
                sv.solution.status,
                rel_residual(&k, &uc, &r)
            );
            for (i, (vname, _)) in faer_variants.iter().enumerate() {
                println!(
                    "  {vname}: {:.1} ({:.1}) — {} refinement steps, ω = {:.1e}",
                    pct(&t_faer[i], 0.5),
                    pct(&t_faer[i], 0.1),
                    infos[i].refinement_steps,
                    infos[i].backward_error
                );
            }
            println!(
                "  of which ({}): factor {:.1} ({:.1}), solve {:.1} ({:.1}); ‖Ku−r‖₂/‖r‖₂ = {:.1e}, ‖u_faer − u_clarabel‖∞/‖u‖∞ = {:.1e}",
                faer_variants[4].0,
                pct(&t_factor_only, 0.5),
                pct(&t_factor_only, 0.1),
                pct(&t_solve_only, 0.5),
                pct(&t_solve_only, 0.1),
                rel_residual(&k, &uf, &r),
                (&uf - &uc).amax() / uf.amax()
            );
        }
    }
}
