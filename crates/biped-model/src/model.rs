//! The immutable model: constant coefficients `a`, `b` and the equations of
//! spec Sections 3-9 evaluated into a reusable [`BipedData`].

use crate::data::{BipedData, Trig};
use crate::params::{ModelParams, ParamError};
use crate::{Mat25, Mat5, Vec2, Vec5};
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
}
