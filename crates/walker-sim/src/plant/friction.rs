//! The joint friction of seed eq. (21) and its implicit stage equation.
//!
//! Friction on the rates `u = S θ̇` (`S = I` on absolute rates, the seed's
//! form; `S = R` on relative ones), generalized force `−Sᵀ f(u)` with
//! `f(u) = c tanh(u / ε) + μ u` per rate (the spec's smoothed sign). `f` is
//! the derivative of the convex potential
//! `F(u) = c ε ln cosh(u / ε) + ½ μ u²`.
//!
//! An implicit stage of length `k = γ h` asks for the rates `v` with
//! `D (v − v*) + k Sᵀ f(S v) = Jᵀ ν`, `J (v − v*) = 0` (the `J` rows only in
//! double support, where the friction impulse also moves the rear-foot
//! force): `v*` is the stage's explicit prediction and `D = D(θ)` at the
//! stage's positions. That is the stationarity condition of
//!
//! ```text
//! minimize Φ(v) = ½ (v − v*)ᵀ D (v − v*) + k Σᵢ F((S v)ᵢ)   s.t. J (v − v*) = 0,
//! ```
//!
//! a strictly convex problem (`D` positive definite, `F` convex): its
//! solution exists, is unique, and damped Newton (Hessian
//! `D + k Sᵀ diag(f'(S v)) S`, backtracking on Φ) converges to it from any
//! start. This is how physics engines treat friction (an implicit impulse
//! from a convex problem), here with the spec's smooth law, so the slope
//! `c / ε` = 500 N m s/rad at zero rate costs nothing in stability.

use crate::scenario::{FrictionKind, FrictionSettings};
use biped_model::{r_matrix, DynamicsError, Mat25, Mat5, Vec2, Vec5};

/// Newton iterations of one stage before the plant reports a failure (the
/// problem is strictly convex; the paper run needs 1-4).
const MAX_NEWTON: usize = 60;

/// Converged when the Newton step is below this [rad/s]; the step is still
/// taken, and Newton's quadratic convergence leaves an error of order
/// `NEWTON_TOL² / ε` ≈ 1e-16 rad/s.
const NEWTON_TOL: f64 = 1e-9;

/// The friction law of a run.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Friction {
    settings: FrictionSettings,
    /// `S` on relative rates (`R`); `None` on absolute rates (`S = I`).
    s: Option<Mat5>,
}

impl Friction {
    pub(crate) fn new(settings: FrictionSettings) -> Self {
        // the level folded into the two coefficients (level 1: unchanged, exactly)
        let (coulomb, viscous) = settings.effective();
        let settings = FrictionSettings {
            coulomb,
            viscous,
            level: 1.0,
            ..settings
        };
        let s = (settings.kind == FrictionKind::Relative).then(r_matrix);
        Self { settings, s }
    }

    /// No friction at all (nothing to solve).
    pub(crate) fn is_none(&self) -> bool {
        let f = &self.settings;
        f.kind == FrictionKind::None || (f.coulomb == 0.0 && f.viscous == 0.0)
    }

    /// `u = S v`.
    fn rates(&self, v: &Vec5) -> Vec5 {
        self.s.map_or(*v, |s| s * v)
    }

    /// `Sᵀ x`.
    fn back(&self, x: &Vec5) -> Vec5 {
        self.s.map_or(*x, |s| s.transpose() * x)
    }

    /// `f(u)` of one rate.
    fn force(&self, u: f64) -> f64 {
        let f = &self.settings;
        f.coulomb * (u / f.smoothing).tanh() + f.viscous * u
    }

    /// `F(u)` of one rate (`F' = f`).
    fn potential(&self, u: f64) -> f64 {
        let f = &self.settings;
        let x = (u / f.smoothing).abs();
        // ln cosh x = x + ln(1 + e^(−2x)) − ln 2, without overflow
        let lncosh = x + (-2.0 * x).exp().ln_1p() - std::f64::consts::LN_2;
        f.coulomb * f.smoothing * lncosh + 0.5 * f.viscous * u * u
    }

    /// The generalized friction force `−Sᵀ f(S θ̇)` (what the plant feels).
    pub(crate) fn generalized(&self, thetadot: &Vec5) -> Vec5 {
        if self.settings.kind == FrictionKind::None {
            return Vec5::zeros();
        }
        -self.back(&self.rates(thetadot).map(|u| self.force(u)))
    }

    /// The friction torque `f(u₀)` on the ankle's rate `u₀ = (S θ̇)₀ = θ̇₁`
    /// (`q̇₀ = θ̇₁` on relative rates; the first absolute rate, the shank's
    /// relative to the pinned foot, on absolute ones) [N m]; its
    /// generalized force is `−f(u₀)` on `θ₁`, as an ankle torque `−f(u₀)`
    /// would be (`Rᵀ e₀ = e₀`). Zero without friction.
    pub(crate) fn ankle(&self, thetadot: &Vec5) -> f64 {
        if self.is_none() {
            return 0.0;
        }
        self.force(self.rates(thetadot)[0])
    }

    /// `Φ(v)`.
    fn objective(&self, d: &Mat5, v_star: &Vec5, k: f64, v: &Vec5) -> f64 {
        let dv = v - v_star;
        let pot: f64 = self.rates(v).iter().map(|&u| self.potential(u)).sum();
        0.5 * dv.dot(&(d * dv)) + k * pot
    }

    /// The gradient and the Hessian of `Φ` at `v`.
    fn derivatives(&self, d: &Mat5, v_star: &Vec5, k: f64, v: &Vec5) -> (Vec5, Mat5) {
        let f = &self.settings;
        let u = self.rates(v);
        let (mut fu, mut slope) = (Vec5::zeros(), Vec5::zeros());
        for i in 0..5 {
            let t = (u[i] / f.smoothing).tanh();
            fu[i] = f.coulomb * t + f.viscous * u[i];
            slope[i] = k * (f.coulomb / f.smoothing * (1.0 - t * t) + f.viscous);
        }
        let grad = d * (v - v_star) + self.back(&fu) * k;
        let hess = match &self.s {
            None => d + Mat5::from_diagonal(&slope),
            Some(s) => d + s.transpose() * Mat5::from_diagonal(&slope) * s,
        };
        (grad, hess)
    }

    /// Solve the implicit stage (module documentation) for the explicit
    /// prediction `v_star`, with `D` and, in double support, the rear-foot
    /// Jacobian `j`, starting from `v_star + guess` (`guess`: the previous
    /// stage's friction increment, a close predictor; projected onto
    /// `J (v − v*) = 0` and dropped when it does not lower Φ). Returns the
    /// rates and the Newton iterations.
    ///
    /// # Errors
    /// [`DynamicsError::Singular`] if a Newton system cannot be factorized
    /// or Newton does not converge (neither happens for finite inputs: the
    /// problem is strictly convex), [`DynamicsError::NonFinite`] for
    /// non-finite rates.
    pub(crate) fn implicit_stage(
        &self,
        d: &Mat5,
        j: Option<&Mat25>,
        v_star: &Vec5,
        k: f64,
        guess: &Vec5,
    ) -> Result<(Vec5, usize), DynamicsError> {
        if self.is_none() {
            return Ok((*v_star, 0));
        }
        let mut v = self.start(d, j, v_star, k, guess);
        for it in 1..=MAX_NEWTON {
            let (grad, hess) = self.derivatives(d, v_star, k, &v);
            let step = newton_step(&hess, j, &grad)?;
            let slope = grad.dot(&step);
            let size = step.amax();
            if !size.is_finite() {
                return Err(DynamicsError::NonFinite("implicit friction stage"));
            }
            if size <= NEWTON_TOL {
                return Ok((v + step, it));
            }
            // backtracking (Armijo) on Φ; near the solution (steps far below
            // the smoothing width) the full Newton step is taken
            let mut s = 1.0;
            if size > 1e-6 * self.settings.smoothing {
                let phi = self.objective(d, v_star, k, &v);
                while s > 1e-10 {
                    let trial = v + step * s;
                    let phi_t = self.objective(d, v_star, k, &trial);
                    if phi_t <= phi + 1e-4 * s * slope + 1e-15 * phi.abs() {
                        break;
                    }
                    s *= 0.5;
                }
            }
            v += step * s;
        }
        Err(DynamicsError::Singular(
            "implicit friction stage (Newton did not converge)",
        ))
    }
}

impl Friction {
    /// Newton's start: `v* + guess` (projected onto the constraint in the
    /// metric of `D`) when that lowers Φ below `Φ(v*)`, else `v*`.
    fn start(&self, d: &Mat5, j: Option<&Mat25>, v_star: &Vec5, k: f64, guess: &Vec5) -> Vec5 {
        if guess.amax() == 0.0 || !guess.iter().all(|x| x.is_finite()) {
            return *v_star;
        }
        let correction = match (j, d.cholesky()) {
            (None, _) => *guess,
            (Some(j), Some(chol)) => {
                let dinv_jt = chol.solve(&j.transpose());
                match (j * dinv_jt).cholesky() {
                    Some(schur) => guess - dinv_jt * schur.solve(&(j * guess)),
                    None => return *v_star,
                }
            }
            (Some(_), None) => return *v_star,
        };
        let candidate = v_star + correction;
        if self.objective(d, v_star, k, &candidate) < self.objective(d, v_star, k, v_star) {
            candidate
        } else {
            *v_star
        }
    }
}

/// The Newton step `Δ` of `min Φ` (s.t. `J Δ = 0` in double support):
/// `H Δ = −(g + Jᵀ ν)`, `J Δ = 0`, by Cholesky of `H` and the 2×2 Schur
/// complement `J H⁻¹ Jᵀ`.
fn newton_step(hess: &Mat5, j: Option<&Mat25>, grad: &Vec5) -> Result<Vec5, DynamicsError> {
    let chol = hess
        .cholesky()
        .ok_or(DynamicsError::Singular("implicit friction Newton matrix"))?;
    let free = chol.solve(&(-grad));
    let Some(j) = j else {
        return Ok(free);
    };
    let hinv_jt = chol.solve(&j.transpose());
    let schur = j * hinv_jt;
    let nu: Vec2 = schur
        .cholesky()
        .ok_or(DynamicsError::Singular("implicit friction constraint"))?
        .solve(&(-(j * free)));
    Ok(free + hinv_jt * nu)
}
