//! Dynamics of spec Sections 7–9 on the immutable model: inverse dynamics
//! (SSP, minimum-norm DSP), forward dynamics in SSP and DSP (the KKT system
//! `[D −Jᵀ; J 0][θ̈; λ] = [T − H − G; −J̇θ̇]`), their analytic derivatives by
//! implicit differentiation of the same linear systems, the stance ground
//! reaction `M(p̈_com + g) − λ`, and the plastic impact map
//! `θ̇⁺ = θ̇⁻ + D⁻¹JᵀΛ` with its derivatives.

use crate::data::BipedData;
use crate::model::{BipedModel, DynamicsError, ImpactResult, SIGMA};
use crate::{Mat5, Phase, Vec2, Vec5};

impl BipedModel {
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
