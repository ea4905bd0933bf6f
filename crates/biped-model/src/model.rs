//! The immutable model: constant coefficients `a`, `b` and the equations of
//! spec Sections 3-9 evaluated into a reusable [`BipedData`].

use crate::params::{ModelParams, ParamError};
use crate::{Mat25, Mat5, Phase, Vec2, Vec5};
use nalgebra::{Matrix2, SMatrix, SVector};
use thiserror::Error;

/// Sign `σ_k` of the vertical component of the unit vector of link `k`:
/// `u_k = (sin θ_k, σ_k cos θ_k)` (spec Section 1, convention B).
pub const SIGMA: [f64; 5] = [1.0, 1.0, 1.0, -1.0, -1.0];

/// Parent of each link in the kinematic tree 1 → 2 → {3, 4 → 5} (0-based; `None` for the root).
pub const PARENT: [Option<usize>; 5] = [None, Some(0), Some(1), Some(1), Some(3)];

/// A failure while evaluating the dynamics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum DynamicsError {
    /// An input (angle, rate or torque) is NaN or infinite.
    #[error("non-finite input to the dynamics ({0})")]
    NonFinite(&'static str),
    /// A matrix that must be positive definite is not (numerically singular).
    #[error("singular matrix in the dynamics: {0}")]
    Singular(&'static str),
}

/// Joint and end points in the stance-foot frame (spec Section 3) [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointPoints {
    /// Stance knee.
    pub knee1: Vec2,
    /// Hip.
    pub hip: Vec2,
    /// Top of the trunk.
    pub top: Vec2,
    /// Swing knee.
    pub knee2: Vec2,
    /// Swing-leg tip (foot).
    pub tip: Vec2,
}

/// Result of the plastic impact map (spec Section 9).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpactResult {
    /// Post-impact rates θ̇⁺ (old labels).
    pub thetadot_plus: Vec5,
    /// Impulse Λ on the landing foot, world (x, y) [N s].
    pub impulse: Vec2,
}

/// The immutable biped model: parameters and derived constants.
///
/// Build once with [`BipedModel::new`], share by reference; every evaluation
/// writes into a caller-owned [`BipedData`].
#[derive(Debug, Clone, PartialEq)]
pub struct BipedModel {
    params: ModelParams,
    /// Link lengths `l_k`.
    pub l: [f64; 5],
    /// Chain-wise CoM offsets `r = (d1, d2, d3, l4 − d4, l5 − d5)`.
    pub r: [f64; 5],
    /// Link masses.
    pub m: [f64; 5],
    /// Link inertias about their CoM.
    pub inertia: [f64; 5],
    /// Mass carried by each link, `M̂_k`.
    pub m_hat: [f64; 5],
    /// Constant inertia coefficients `a_ij` (symmetric).
    pub a: Mat5,
    /// Gravity coefficients `b_k = m_k r_k + M̂_k l_k`.
    pub b: [f64; 5],
    /// `ε_ij = −1` when i and j are in the same group ({1,2,3} or {4,5}), else `+1`,
    /// so that `D_ij = a_ij cos(θ_i + ε_ij θ_j)`.
    pub eps: [[f64; 5]; 5],
    /// Total mass.
    pub total_mass: f64,
    /// Gravity.
    pub g: f64,
}

fn same_group(i: usize, j: usize) -> bool {
    (i < 3) == (j < 3)
}

fn is_ancestor(i: usize, mut j: usize) -> bool {
    while let Some(p) = PARENT[j] {
        if p == i {
            return true;
        }
        j = p;
    }
    false
}

impl BipedModel {
    /// Build the model from validated parameters.
    ///
    /// # Errors
    /// The [`ParamError`] of [`ModelParams::validate`].
    pub fn new(params: ModelParams) -> Result<Self, ParamError> {
        params.validate()?;
        let links = params.links();
        let l = links.map(|k| k.length);
        let m = links.map(|k| k.mass);
        let inertia = links.map(|k| k.inertia);
        let d = links.map(|k| k.com);
        let r = [d[0], d[1], d[2], l[3] - d[3], l[4] - d[4]];
        let mut m_hat = [0.0; 5];
        for k in 0..5 {
            for j in 0..5 {
                if is_ancestor(k, j) {
                    m_hat[k] += m[j];
                }
            }
        }
        let b: [f64; 5] = std::array::from_fn(|k| m[k] * r[k] + m_hat[k] * l[k]);
        let mut a = Mat5::zeros();
        let mut eps = [[0.0; 5]; 5];
        for i in 0..5 {
            for j in 0..5 {
                eps[i][j] = if same_group(i, j) { -1.0 } else { 1.0 };
                if i == j {
                    a[(i, i)] = inertia[i] + m[i] * r[i] * r[i] + m_hat[i] * l[i] * l[i];
                } else if is_ancestor(i, j) {
                    a[(i, j)] = l[i] * b[j];
                    a[(j, i)] = a[(i, j)];
                }
            }
        }
        Ok(Self {
            params,
            l,
            r,
            m,
            inertia,
            m_hat,
            a,
            b,
            eps,
            total_mass: params.total_mass(),
            g: params.gravity,
        })
    }

    /// The parameters this model was built from.
    pub fn params(&self) -> &ModelParams {
        &self.params
    }

    // ----------------------------------------------------------------- kinematics

    /// Unit vector `u_k` along link `k` (0-based).
    #[inline]
    pub fn unit(&self, k: usize, theta: &Vec5) -> Vec2 {
        Vec2::new(theta[k].sin(), SIGMA[k] * theta[k].cos())
    }

    /// `∂u_k/∂θ_k = (cos θ_k, −σ_k sin θ_k)`.
    #[inline]
    pub fn unit_d(&self, k: usize, theta: &Vec5) -> Vec2 {
        Vec2::new(theta[k].cos(), -SIGMA[k] * theta[k].sin())
    }

    /// Joint and end points (spec Section 3).
    pub fn points(&self, theta: &Vec5) -> JointPoints {
        let u: [Vec2; 5] = std::array::from_fn(|k| self.unit(k, theta));
        let knee1 = u[0] * self.l[0];
        let hip = knee1 + u[1] * self.l[1];
        let top = hip + u[2] * self.l[2];
        let knee2 = hip + u[3] * self.l[3];
        let tip = knee2 + u[4] * self.l[4];
        JointPoints {
            knee1,
            hip,
            top,
            knee2,
            tip,
        }
    }

    /// Centre of mass of each link (spec Section 3).
    pub fn link_coms(&self, theta: &Vec5) -> [Vec2; 5] {
        let p = self.points(theta);
        let base = [Vec2::zeros(), p.knee1, p.hip, p.hip, p.knee2];
        std::array::from_fn(|k| base[k] + self.unit(k, theta) * self.r[k])
    }

    /// Total centre of mass, `M p = Σ b_k u_k`.
    pub fn com(&self, theta: &Vec5) -> Vec2 {
        let mut p = Vec2::zeros();
        for k in 0..5 {
            p += self.unit(k, theta) * self.b[k];
        }
        p / self.total_mass
    }

    /// Velocity of the total centre of mass.
    pub fn com_velocity(&self, theta: &Vec5, thetadot: &Vec5) -> Vec2 {
        let mut v = Vec2::zeros();
        for k in 0..5 {
            v += self.unit_d(k, theta) * (self.b[k] * thetadot[k]);
        }
        v / self.total_mass
    }

    /// Acceleration of the total centre of mass.
    pub fn com_acceleration(&self, theta: &Vec5, thetadot: &Vec5, thetaddot: &Vec5) -> Vec2 {
        let mut a = Vec2::zeros();
        for k in 0..5 {
            let (s, c) = theta[k].sin_cos();
            let udd = Vec2::new(-s, -SIGMA[k] * c);
            a += self.unit_d(k, theta) * (self.b[k] * thetaddot[k])
                + udd * (self.b[k] * thetadot[k] * thetadot[k]);
        }
        a / self.total_mass
    }

    /// Jacobian (2×5) of a point on link `k` at distance `dist` from the
    /// link's joint nearer the stance foot.
    pub fn point_jacobian(&self, k: usize, dist: f64, theta: &Vec5) -> Mat25 {
        let mut j = Mat25::zeros();
        j.set_column(k, &(self.unit_d(k, theta) * dist));
        let mut c = k;
        while let Some(p) = PARENT[c] {
            j.set_column(p, &(self.unit_d(p, theta) * self.l[p]));
            c = p;
        }
        j
    }

    /// Hip Jacobian (2×5).
    pub fn hip_jacobian(&self, theta: &Vec5) -> Mat25 {
        self.point_jacobian(1, self.l[1], theta)
    }

    /// Swing-tip Jacobian `J` (spec Section 5).
    pub fn tip_jacobian(&self, theta: &Vec5) -> Mat25 {
        self.point_jacobian(4, self.l[4], theta)
    }

    /// `J̇ θ̇` of the swing tip (spec Section 5).
    pub fn tip_jdot_thetadot(&self, theta: &Vec5, thetadot: &Vec5) -> Vec2 {
        let mut v = Vec2::zeros();
        for k in [0, 1, 3, 4] {
            let (s, c) = theta[k].sin_cos();
            v += Vec2::new(-s, -SIGMA[k] * c) * (self.l[k] * thetadot[k] * thetadot[k]);
        }
        v
    }

    // ------------------------------------------------------------------- dynamics

    /// Inertia matrix `D(θ)`.
    pub fn mass_matrix(&self, theta: &Vec5) -> Mat5 {
        let tr = Trig::new(theta, self);
        Mat5::from_fn(|i, j| self.a[(i, j)] * tr.cos_arg[i][j])
    }

    /// `∂D/∂θ_k`.
    pub fn mass_matrix_partial(&self, theta: &Vec5, k: usize) -> Mat5 {
        let tr = Trig::new(theta, self);
        let mut d = Mat5::zeros();
        for j in 0..5 {
            if j != k {
                // ∂D_kj/∂θ_k = −a_kj sin(arg_kj); ∂D_jk/∂θ_k = −a_jk ε_jk sin(arg_jk)
                d[(k, j)] = -self.a[(k, j)] * tr.sin_arg[k][j];
                d[(j, k)] = -self.a[(j, k)] * self.eps[j][k] * tr.sin_arg[j][k];
            }
        }
        d
    }

    /// Coriolis/centrifugal matrix `C(θ, θ̇)` with `C_ij = a_ij s_ij θ̇_j`.
    pub fn coriolis_matrix(&self, theta: &Vec5, thetadot: &Vec5) -> Mat5 {
        let tr = Trig::new(theta, self);
        Mat5::from_fn(|i, j| self.a[(i, j)] * tr.s(self, i, j) * thetadot[j])
    }

    /// `H(θ, θ̇) = C θ̇`.
    pub fn coriolis_vector(&self, theta: &Vec5, thetadot: &Vec5) -> Vec5 {
        let tr = Trig::new(theta, self);
        self.h_from(&tr, thetadot)
    }

    fn h_from(&self, tr: &Trig, thetadot: &Vec5) -> Vec5 {
        Vec5::from_fn(|i, _| {
            let mut h = 0.0;
            for j in 0..5 {
                h += self.a[(i, j)] * tr.s(self, i, j) * thetadot[j] * thetadot[j];
            }
            h
        })
    }

    /// Gravity vector `G(θ) = ∂V/∂θ`.
    pub fn gravity_vector(&self, theta: &Vec5) -> Vec5 {
        Vec5::from_fn(|k, _| -SIGMA[k] * self.g * self.b[k] * theta[k].sin())
    }

    /// Potential energy `V(θ) = g Σ b_k σ_k cos θ_k` [J] (zero at the stance foot).
    pub fn potential_energy(&self, theta: &Vec5) -> f64 {
        (0..5)
            .map(|k| SIGMA[k] * self.g * self.b[k] * theta[k].cos())
            .sum()
    }

    /// Kinetic energy `½ θ̇ᵀ D θ̇` [J].
    pub fn kinetic_energy(&self, theta: &Vec5, thetadot: &Vec5) -> f64 {
        0.5 * thetadot.dot(&(self.mass_matrix(theta) * thetadot))
    }

    /// Total energy `E = ½ θ̇ᵀ D θ̇ + V`.
    pub fn energy(&self, theta: &Vec5, thetadot: &Vec5) -> f64 {
        self.kinetic_energy(theta, thetadot) + self.potential_energy(theta)
    }

    /// Evaluate `D`, `H`, `G`, `J`, `J̇θ̇` together into `data` (shared trigonometry).
    pub fn compute_terms(&self, data: &mut BipedData, theta: &Vec5, thetadot: &Vec5) {
        let tr = Trig::new(theta, self);
        data.d = Mat5::from_fn(|i, j| self.a[(i, j)] * tr.cos_arg[i][j]);
        data.h = self.h_from(&tr, thetadot);
        for k in 0..5 {
            let (s, c) = (tr.sin[k], tr.cos[k]);
            data.g[k] = -SIGMA[k] * self.g * self.b[k] * s;
            if k == 2 {
                data.j.set_column(2, &Vec2::zeros());
                continue;
            }
            data.j[(0, k)] = self.l[k] * c;
            data.j[(1, k)] = -SIGMA[k] * self.l[k] * s;
        }
        let mut jd = Vec2::zeros();
        for k in [0, 1, 3, 4] {
            let w = self.l[k] * thetadot[k] * thetadot[k];
            jd += Vec2::new(-tr.sin[k], -SIGMA[k] * tr.cos[k]) * w;
        }
        data.jdot_thetadot = jd;
        data.trig = tr;
    }

    /// Inverse dynamics in SSP: `T = D θ̈ + H + G`.
    pub fn inverse_dynamics_ssp(&self, theta: &Vec5, thetadot: &Vec5, thetaddot: &Vec5) -> Vec5 {
        self.mass_matrix(theta) * thetaddot
            + self.coriolis_vector(theta, thetadot)
            + self.gravity_vector(theta)
    }

    /// Inverse dynamics in DSP: the minimum-norm actuator torque `τ` (and the
    /// rear-foot force `λ`) with `Rᵀ τ + Jᵀ λ = D θ̈ + H + G`.
    ///
    /// The DSP is over-actuated (5 torques, 3 degrees of freedom), so the torque
    /// is not unique; this is the least-squares choice of spec Section 11.
    /// `θ̈` should satisfy the constraint `J θ̈ + J̇θ̇ = 0` for `λ` to be the
    /// physical force.
    pub fn inverse_dynamics_dsp_min_norm(
        &self,
        theta: &Vec5,
        thetadot: &Vec5,
        thetaddot: &Vec5,
    ) -> (Vec5, Vec2) {
        let b = self.inverse_dynamics_ssp(theta, thetadot, thetaddot);
        let rit = crate::r_inverse().transpose();
        let c = rit * b;
        let a = rit * self.tip_jacobian(theta).transpose();
        let ata = a.transpose() * a;
        let lambda = ata
            .try_inverse()
            .map(|m| m * (a.transpose() * c))
            .unwrap_or_else(Vec2::zeros);
        (c - a * lambda, lambda)
    }

    /// Forward dynamics for generalized torque `T`. Writes `θ̈` to `data.thetaddot`
    /// and, in DSP, the rear-foot force `λ` to `data.lambda` (zero in SSP).
    ///
    /// # Errors
    /// [`DynamicsError::NonFinite`] for a NaN/∞ input, [`DynamicsError::Singular`]
    /// when `D` or `J D⁻¹ Jᵀ` cannot be factorized.
    pub fn forward_dynamics(
        &self,
        data: &mut BipedData,
        phase: Phase,
        theta: &Vec5,
        thetadot: &Vec5,
        torque: &Vec5,
    ) -> Result<Vec5, DynamicsError> {
        check_finite(theta, thetadot, torque)?;
        self.compute_terms(data, theta, thetadot);
        data.factorize(phase)?;
        let rhs = torque - data.h - data.g;
        let (acc, lambda) = data.solve_kkt(phase, &rhs, &(-data.jdot_thetadot));
        data.thetaddot = acc;
        data.lambda = lambda;
        Ok(acc)
    }

    /// DSP forward dynamics with a stabilizing bias on the constraint:
    /// `J θ̈ + J̇θ̇ = bias` (for Baumgarte stabilization,
    /// `bias = −2α J θ̇ − β² (tip(θ) − tip_target)`). Writes `λ` to `data.lambda`.
    ///
    /// # Errors
    /// As [`BipedModel::forward_dynamics`].
    pub fn forward_dynamics_dsp_biased(
        &self,
        data: &mut BipedData,
        theta: &Vec5,
        thetadot: &Vec5,
        torque: &Vec5,
        bias: &Vec2,
    ) -> Result<Vec5, DynamicsError> {
        check_finite(theta, thetadot, torque)?;
        if !bias.iter().all(|x| x.is_finite()) {
            return Err(DynamicsError::NonFinite("constraint bias"));
        }
        self.compute_terms(data, theta, thetadot);
        data.factorize(Phase::Dsp)?;
        let rhs = torque - data.h - data.g;
        let (acc, lambda) = data.solve_kkt(Phase::Dsp, &rhs, &(bias - data.jdot_thetadot));
        data.thetaddot = acc;
        data.lambda = lambda;
        Ok(acc)
    }

    /// Forward dynamics and its analytic partial derivatives `∂θ̈/∂θ`, `∂θ̈/∂θ̇`,
    /// `∂θ̈/∂T` (and in DSP `∂λ/∂·`), written into `data`.
    ///
    /// DSP uses the KKT form `[D −Jᵀ; J 0] [θ̈; λ] = [T − H − G; −J̇θ̇]`,
    /// differentiated implicitly.
    ///
    /// # Errors
    /// As [`BipedModel::forward_dynamics`].
    pub fn forward_dynamics_derivatives(
        &self,
        data: &mut BipedData,
        phase: Phase,
        theta: &Vec5,
        thetadot: &Vec5,
        torque: &Vec5,
    ) -> Result<Vec5, DynamicsError> {
        let acc = self.forward_dynamics(data, phase, theta, thetadot, torque)?;
        let lambda = data.lambda;
        let tr = data.trig;
        let dsp = phase == Phase::Dsp;
        for k in 0..5 {
            // --- ∂/∂θ_k of the right-hand side, minus ∂D/∂θ_k θ̈ (+ ∂Jᵀ/∂θ_k λ).
            let mut r1 = Vec5::zeros();
            // −∂D/∂θ_k θ̈
            for j in 0..5 {
                if j != k {
                    r1[k] += self.a[(k, j)] * tr.sin_arg[k][j] * acc[j];
                    r1[j] += self.a[(j, k)] * self.eps[j][k] * tr.sin_arg[j][k] * acc[k];
                }
            }
            // −∂H/∂θ_k
            for i in 0..5 {
                if i == k {
                    let mut s = 0.0;
                    for j in 0..5 {
                        if j != k {
                            s += self.a[(k, j)]
                                * (-self.eps[k][j] * tr.cos_arg[k][j])
                                * thetadot[j]
                                * thetadot[j];
                        }
                    }
                    r1[k] -= s;
                } else {
                    r1[i] -= self.a[(i, k)] * (-tr.cos_arg[i][k]) * thetadot[k] * thetadot[k];
                }
            }
            // −∂G/∂θ_k
            r1[k] += SIGMA[k] * self.g * self.b[k] * tr.cos[k];
            let mut r2 = Vec2::zeros();
            if dsp && k != 2 {
                // column k of J depends on θ_k only: ∂col/∂θ_k = l_k (−s, −σ c)
                let dcol = Vec2::new(-tr.sin[k], -SIGMA[k] * tr.cos[k]) * self.l[k];
                r1[k] += dcol.dot(&lambda);
                // −∂(J̇θ̇)/∂θ_k − ∂J/∂θ_k θ̈
                let djd = Vec2::new(-tr.cos[k], SIGMA[k] * tr.sin[k])
                    * (self.l[k] * thetadot[k] * thetadot[k]);
                r2 = -djd - dcol * acc[k];
            }
            let (da, dl) = data.solve_kkt(phase, &r1, &r2);
            data.dacc_dtheta.set_column(k, &da);
            data.dlambda_dtheta.set_column(k, &dl);

            // --- ∂/∂θ̇_k
            let mut r1 = Vec5::zeros();
            for i in 0..5 {
                r1[i] = -2.0 * self.a[(i, k)] * tr.s(self, i, k) * thetadot[k];
            }
            let mut r2 = Vec2::zeros();
            if dsp && k != 2 {
                r2 =
                    -Vec2::new(-tr.sin[k], -SIGMA[k] * tr.cos[k]) * (2.0 * self.l[k] * thetadot[k]);
            }
            let (da, dl) = data.solve_kkt(phase, &r1, &r2);
            data.dacc_dthetadot.set_column(k, &da);
            data.dlambda_dthetadot.set_column(k, &dl);

            // --- ∂/∂T_k
            let (da, dl) = data.solve_kkt(phase, &Vec5::ith(k, 1.0), &Vec2::zeros());
            data.dacc_dtorque.set_column(k, &da);
            data.dlambda_dtorque.set_column(k, &dl);
        }
        Ok(acc)
    }

    /// Stance-foot ground reaction in SSP, `F = M (p̈_com + g ŷ)` [N].
    pub fn ssp_ground_reaction(&self, theta: &Vec5, thetadot: &Vec5, thetaddot: &Vec5) -> Vec2 {
        (self.com_acceleration(theta, thetadot, thetaddot) + Vec2::new(0.0, self.g))
            * self.total_mass
    }

    /// Plastic impact of the swing tip (spec Section 9), old labels.
    ///
    /// # Errors
    /// As [`BipedModel::forward_dynamics`].
    pub fn impact(
        &self,
        data: &mut BipedData,
        theta: &Vec5,
        thetadot_minus: &Vec5,
    ) -> Result<ImpactResult, DynamicsError> {
        check_finite(theta, thetadot_minus, &Vec5::zeros())?;
        self.compute_terms(data, theta, thetadot_minus);
        data.factorize(Phase::Dsp)?;
        let rhs1 = data.d * thetadot_minus;
        let (vplus, impulse) = data.solve_kkt(Phase::Dsp, &rhs1, &Vec2::zeros());
        Ok(ImpactResult {
            thetadot_plus: vplus,
            impulse,
        })
    }

    /// Impact map and its Jacobians `(∂θ̇⁺/∂θ, ∂θ̇⁺/∂θ̇⁻)`.
    ///
    /// Implicit differentiation of `[D −Jᵀ; J 0] [θ̇⁺; Λ] = [D θ̇⁻; 0]`.
    ///
    /// # Errors
    /// As [`BipedModel::impact`].
    pub fn impact_derivatives(
        &self,
        data: &mut BipedData,
        theta: &Vec5,
        thetadot_minus: &Vec5,
    ) -> Result<(ImpactResult, Mat5, Mat5), DynamicsError> {
        let res = self.impact(data, theta, thetadot_minus)?;
        let tr = data.trig;
        let (vp, lam) = (res.thetadot_plus, res.impulse);
        let dv = thetadot_minus - vp;
        let mut d_theta = Mat5::zeros();
        let mut d_vminus = Mat5::zeros();
        for k in 0..5 {
            // ∂D/∂θ_k (θ̇⁻ − θ̇⁺)
            let mut r1 = Vec5::zeros();
            for j in 0..5 {
                if j != k {
                    r1[k] -= self.a[(k, j)] * tr.sin_arg[k][j] * dv[j];
                    r1[j] -= self.a[(j, k)] * self.eps[j][k] * tr.sin_arg[j][k] * dv[k];
                }
            }
            let mut r2 = Vec2::zeros();
            if k != 2 {
                let dcol = Vec2::new(-tr.sin[k], -SIGMA[k] * tr.cos[k]) * self.l[k];
                r1[k] += dcol.dot(&lam);
                r2 = -dcol * vp[k];
            }
            let (a, _) = data.solve_kkt(Phase::Dsp, &r1, &r2);
            d_theta.set_column(k, &a);
            let col = data.d.column(k).into_owned();
            let (b, _) = data.solve_kkt(Phase::Dsp, &col, &Vec2::zeros());
            d_vminus.set_column(k, &b);
        }
        Ok((res, d_theta, d_vminus))
    }
}

fn check_finite(theta: &Vec5, thetadot: &Vec5, torque: &Vec5) -> Result<(), DynamicsError> {
    if !theta.iter().all(|x| x.is_finite()) {
        return Err(DynamicsError::NonFinite("theta"));
    }
    if !thetadot.iter().all(|x| x.is_finite()) {
        return Err(DynamicsError::NonFinite("thetadot"));
    }
    if !torque.iter().all(|x| x.is_finite()) {
        return Err(DynamicsError::NonFinite("torque"));
    }
    Ok(())
}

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
