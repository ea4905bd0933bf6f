//! The caller's workspace of the model (Pinocchio's model/data split):
//! the trigonometric cache and the evaluated terms `D`, `H`, `G`, `J`,
//! `J̇θ̇` with the factorizations the dynamics solve with.

use crate::model::{BipedModel, DynamicsError};
use crate::{Mat25, Mat5, Phase, Vec2, Vec5};
use nalgebra::{Matrix2, SMatrix, SVector};

/// Trigonometric cache: `sin θ_k`, `cos θ_k`, and `sin/cos(θ_i + ε_ij θ_j)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Trig {
    /// `sin θ_k`.
    pub sin: [f64; 5],
    /// `cos θ_k`.
    pub cos: [f64; 5],
    /// `sin(θ_i + ε_ij θ_j)`.
    pub sin_arg: [[f64; 5]; 5],
    /// `cos(θ_i + ε_ij θ_j)`.
    pub cos_arg: [[f64; 5]; 5],
}

impl Trig {
    /// Evaluate the cache at `θ`.
    #[inline]
    pub fn new(theta: &Vec5, model: &BipedModel) -> Self {
        let mut t = Trig::default();
        for k in 0..5 {
            let (s, c) = theta[k].sin_cos();
            t.sin[k] = s;
            t.cos[k] = c;
        }
        for i in 0..5 {
            for j in 0..5 {
                let e = model.eps[i][j];
                // sin(θi + e θj) = si cj + e ci sj ; cos(θi + e θj) = ci cj − e si sj
                t.sin_arg[i][j] = t.sin[i] * t.cos[j] + e * t.cos[i] * t.sin[j];
                t.cos_arg[i][j] = t.cos[i] * t.cos[j] - e * t.sin[i] * t.sin[j];
            }
        }
        t
    }

    /// The spec's `s_ij` (`sin(θi − θj)` same group, `−sin(θi + θj)` otherwise).
    #[inline]
    pub fn s(&self, model: &BipedModel, i: usize, j: usize) -> f64 {
        -model.eps[i][j] * self.sin_arg[i][j]
    }
}

/// The reusable workspace of [`BipedModel`] evaluations (Pinocchio's *Data*).
///
/// All buffers are fixed-size; no evaluation allocates.
#[derive(Debug, Clone, PartialEq)]
pub struct BipedData {
    /// Inertia matrix `D`.
    pub d: Mat5,
    /// Coriolis/centrifugal vector `H`.
    pub h: Vec5,
    /// Gravity vector `G`.
    pub g: Vec5,
    /// Swing-tip Jacobian `J`.
    pub j: Mat25,
    /// `J̇ θ̇`.
    pub jdot_thetadot: Vec2,
    /// Trigonometric cache of the last evaluation.
    pub trig: Trig,
    /// Lower Cholesky factor of `D`.
    pub chol_l: Mat5,
    /// `D⁻¹ Jᵀ`.
    pub dinv_jt: SMatrix<f64, 5, 2>,
    /// Inverse of `J D⁻¹ Jᵀ`.
    pub w_inv: Matrix2<f64>,
    /// Last accelerations `θ̈`.
    pub thetaddot: Vec5,
    /// Last DSP rear-foot force `λ` (zero in SSP).
    pub lambda: Vec2,
    /// `∂θ̈/∂θ`.
    pub dacc_dtheta: Mat5,
    /// `∂θ̈/∂θ̇`.
    pub dacc_dthetadot: Mat5,
    /// `∂θ̈/∂T` (generalized torque; multiply by `Rᵀ` for actuator torques).
    pub dacc_dtorque: Mat5,
    /// `∂λ/∂θ` (DSP).
    pub dlambda_dtheta: Mat25,
    /// `∂λ/∂θ̇` (DSP).
    pub dlambda_dthetadot: Mat25,
    /// `∂λ/∂T` (DSP).
    pub dlambda_dtorque: Mat25,
}

impl BipedData {
    /// A zeroed workspace for `model`.
    pub fn new(_model: &BipedModel) -> Self {
        Self {
            d: Mat5::zeros(),
            h: Vec5::zeros(),
            g: Vec5::zeros(),
            j: Mat25::zeros(),
            jdot_thetadot: Vec2::zeros(),
            trig: Trig::default(),
            chol_l: Mat5::zeros(),
            dinv_jt: SMatrix::zeros(),
            w_inv: Matrix2::zeros(),
            thetaddot: Vec5::zeros(),
            lambda: Vec2::zeros(),
            dacc_dtheta: Mat5::zeros(),
            dacc_dthetadot: Mat5::zeros(),
            dacc_dtorque: Mat5::zeros(),
            dlambda_dtheta: Mat25::zeros(),
            dlambda_dthetadot: Mat25::zeros(),
            dlambda_dtorque: Mat25::zeros(),
        }
    }

    /// Factorize `D` (and `J D⁻¹ Jᵀ` in DSP) after [`BipedModel::compute_terms`].
    ///
    /// # Errors
    /// [`DynamicsError::Singular`] if a factorization fails.
    pub fn factorize(&mut self, phase: Phase) -> Result<(), DynamicsError> {
        let chol = nalgebra::Cholesky::new(self.d).ok_or(DynamicsError::Singular("D"))?;
        self.chol_l = chol.l();
        if phase == Phase::Dsp {
            let jt = self.j.transpose();
            self.dinv_jt = self.dinv(&jt);
            let w = self.j * self.dinv_jt;
            self.w_inv = w
                .try_inverse()
                .ok_or(DynamicsError::Singular("J D^-1 J^T"))?;
            if !self.w_inv.iter().all(|x| x.is_finite()) {
                return Err(DynamicsError::Singular("J D^-1 J^T"));
            }
        }
        Ok(())
    }

    /// `D⁻¹ B` by the stored Cholesky factor.
    #[inline]
    pub fn dinv<const C: usize>(&self, b: &SMatrix<f64, 5, C>) -> SMatrix<f64, 5, C> {
        let mut x = *b;
        // forward: L y = b ; backward: Lᵀ x = y
        for c in 0..C {
            for i in 0..5 {
                let mut s = x[(i, c)];
                for k in 0..i {
                    s -= self.chol_l[(i, k)] * x[(k, c)];
                }
                x[(i, c)] = s / self.chol_l[(i, i)];
            }
            for i in (0..5).rev() {
                let mut s = x[(i, c)];
                for k in i + 1..5 {
                    s -= self.chol_l[(k, i)] * x[(k, c)];
                }
                x[(i, c)] = s / self.chol_l[(i, i)];
            }
        }
        x
    }

    /// Solve the SSP system `D x = r1` or the DSP KKT system
    /// `[D −Jᵀ; J 0] [x; y] = [r1; r2]` (`y = 0` in SSP).
    #[inline]
    pub fn solve_kkt(&self, phase: Phase, r1: &Vec5, r2: &Vec2) -> (Vec5, Vec2) {
        let x0 = self.dinv(r1);
        match phase {
            Phase::Ssp => (x0, Vec2::zeros()),
            Phase::Dsp => {
                let y = self.w_inv * (r2 - self.j * x0);
                (x0 + self.dinv_jt * y, y)
            }
        }
    }
}

/// Convert a `SVector` slice-like input into a [`Vec5`] (helper for callers).
pub fn vec5(v: [f64; 5]) -> Vec5 {
    SVector::from(v)
}
