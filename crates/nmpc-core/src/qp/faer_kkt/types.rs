//! The types of [`FaerKkt`](super::FaerKkt): the borrowed CSC pattern it is
//! built from, its settings, what a solve reports, and its typed errors.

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
    pub(super) fn validate(&self, matrix: &'static str, upper: bool) -> Result<(), KktError> {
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
    pub(super) fn validate(&self) -> Result<(), KktError> {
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
