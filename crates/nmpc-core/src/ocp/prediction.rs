//! One prediction interval: optional impact + leg switch, then RK4 (or Euler)
//! substeps of the SSP/DSP dynamics, with exact sensitivities.
//!
//! For `ẋ = f(x, T)`, `x = (θ, θ̇)`, `f = (θ̇, θ̈(θ, θ̇, T))` with `T = Rᵀ τ`, the
//! stage map `x⁺ = Φ(x, τ)` is differentiated stage by stage through the RK4
//! formulas, using biped-model's analytic `∂θ̈/∂θ`, `∂θ̈/∂θ̇`, `∂θ̈/∂T`:
//!
//! ```text
//! K1 = F1,                   K1u = G1
//! K2 = F2 (I + h/2 K1),      K2u = F2 h/2 K1u + G2     (same for K3)
//! K4 = F4 (I + h K3),        K4u = F4 h K3u + G4
//! Φx = I + h/6 (K1 + 2K2 + 2K3 + K4),  Φu likewise,   F = [0 I; ∂θ̈/∂θ ∂θ̈/∂θ̇], G = [0; ∂θ̈/∂T Rᵀ]
//! ```
//!
//! A scheduled touchdown at the start of the interval applies the impact map
//! (spec Section 9) and the leg switch (Section 10) first, `x ↦ Δ(x)`, with
//! Jacobian `[[T_sw, 0], [T_sw ∂θ̇⁺/∂θ, T_sw ∂θ̇⁺/∂θ̇⁻]]`. The prediction does
//! not stabilize the DSP constraint (no Baumgarte terms): over a horizon of a
//! few hundred milliseconds the drift of the acceleration-level constraint is
//! negligible, and the simulator, not the prediction, owns drift control.

use crate::settings::problem::{IntegratorMethod, IntegratorSettings};
use crate::{Mat10, Mat10x5, Vec10};
use biped_model::{
    actuator_to_generalized, r_matrix, switch_vector, BipedData, BipedModel, DynamicsError, Mat5,
    Phase, Vec5,
};
use nalgebra::SMatrix;

/// Split a state into (θ, θ̇).
#[inline]
pub fn split(x: &Vec10) -> (Vec5, Vec5) {
    (
        x.fixed_rows::<5>(0).into_owned(),
        x.fixed_rows::<5>(5).into_owned(),
    )
}

/// Join (θ, θ̇) into a state.
#[inline]
pub fn join(theta: &Vec5, thetadot: &Vec5) -> Vec10 {
    let mut x = Vec10::zeros();
    x.fixed_rows_mut::<5>(0).copy_from(theta);
    x.fixed_rows_mut::<5>(5).copy_from(thetadot);
    x
}

/// Impact map and leg switch applied to a state, with its Jacobian if asked.
///
/// # Errors
/// [`DynamicsError`] from the impact map.
pub fn impact_switch(
    model: &BipedModel,
    data: &mut BipedData,
    x: &Vec10,
    jac: Option<&mut Mat10>,
) -> Result<Vec10, DynamicsError> {
    let (th, thd) = split(x);
    let out;
    match jac {
        None => {
            let r = model.impact(data, &th, &thd)?;
            out = join(&switch_vector(&th), &switch_vector(&r.thetadot_plus));
        }
        Some(j) => {
            let (r, d_th, d_v) = model.impact_derivatives(data, &th, &thd)?;
            out = join(&switch_vector(&th), &switch_vector(&r.thetadot_plus));
            let ts = biped_model::t_switch();
            j.fill(0.0);
            j.fixed_view_mut::<5, 5>(0, 0).copy_from(&ts);
            j.fixed_view_mut::<5, 5>(5, 0).copy_from(&(ts * d_th));
            j.fixed_view_mut::<5, 5>(5, 5).copy_from(&(ts * d_v));
        }
    }
    Ok(out)
}

/// Reusable workspace of the prediction.
#[derive(Debug, Clone)]
pub struct PredictionWorkspace {
    /// Model data.
    pub data: BipedData,
    rt: Mat5,
}

impl PredictionWorkspace {
    /// A workspace for `model`.
    pub fn new(model: &BipedModel) -> Self {
        Self {
            data: BipedData::new(model),
            rt: r_matrix().transpose(),
        }
    }
}

/// One evaluation of the continuous dynamics and (optionally) its Jacobian blocks.
#[inline]
fn rhs(
    model: &BipedModel,
    ws: &mut PredictionWorkspace,
    phase: Phase,
    x: &Vec10,
    torque: &Vec5,
    jac: bool,
) -> Result<(Vec10, Mat5, Mat5, Mat5), DynamicsError> {
    let (th, thd) = split(x);
    let acc = if jac {
        model.forward_dynamics_derivatives(&mut ws.data, phase, &th, &thd, torque)?
    } else {
        model.forward_dynamics(&mut ws.data, phase, &th, &thd, torque)?
    };
    let f = join(&thd, &acc);
    if jac {
        let d = &ws.data;
        Ok((f, d.dacc_dtheta, d.dacc_dthetadot, d.dacc_dtorque * ws.rt))
    } else {
        Ok((f, Mat5::zeros(), Mat5::zeros(), Mat5::zeros()))
    }
}

/// `F M` for `F = [0 I; Fa Fb]` without forming F.
#[inline]
fn f_times<const C: usize>(fa: &Mat5, fb: &Mat5, m: &SMatrix<f64, 10, C>) -> SMatrix<f64, 10, C> {
    let top = m.fixed_rows::<5>(0);
    let bot = m.fixed_rows::<5>(5);
    let mut out = SMatrix::<f64, 10, C>::zeros();
    out.fixed_rows_mut::<5>(0).copy_from(&bot);
    out.fixed_rows_mut::<5>(5).copy_from(&(fa * top + fb * bot));
    out
}

/// Integrate one interval of length `dt` in `phase` under constant actuator
/// torque `tau`, from `x`. With `jac`, also returns `∂x⁺/∂x` and `∂x⁺/∂τ`.
///
/// # Errors
/// [`DynamicsError`] from the model (non-finite values, singular matrices).
pub fn integrate(
    model: &BipedModel,
    ws: &mut PredictionWorkspace,
    settings: &IntegratorSettings,
    phase: Phase,
    x: &Vec10,
    tau: &Vec5,
    dt: f64,
    jac: Option<(&mut Mat10, &mut Mat10x5)>,
) -> Result<Vec10, DynamicsError> {
    integrate_tapped(model, ws, settings, phase, x, tau, dt, jac, None)
}

/// What [`integrate_tapped`] hands its tap: the model data of the first
/// evaluation of the dynamics (at `x` and `tau`, with the derivatives when
/// the Jacobians are asked) and its accelerations `θ̈`.
pub(super) type FirstEvaluation<'a> = &'a mut dyn FnMut(&BipedData, &Vec5);

/// [`integrate`], calling `tap` (if any) right after the first evaluation
/// of the dynamics, the one at the start `(x, τ)`: the contact rows of a
/// stage are functions of that evaluation, so they need no evaluation of
/// their own. The integration itself is the same, operation for operation.
pub(super) fn integrate_tapped(
    model: &BipedModel,
    ws: &mut PredictionWorkspace,
    settings: &IntegratorSettings,
    phase: Phase,
    x: &Vec10,
    tau: &Vec5,
    dt: f64,
    jac: Option<(&mut Mat10, &mut Mat10x5)>,
    mut tap: Option<FirstEvaluation<'_>>,
) -> Result<Vec10, DynamicsError> {
    let torque = actuator_to_generalized(tau);
    let h = dt / settings.substeps as f64;
    let want = jac.is_some();
    let mut xs = *x;
    let mut a_tot = Mat10::identity();
    let mut b_tot = Mat10x5::zeros();
    for _ in 0..settings.substeps {
        match settings.method {
            IntegratorMethod::Euler => {
                let (k1, fa, fb, fu) = rhs(model, ws, phase, &xs, &torque, want)?;
                if let Some(t) = tap.take() {
                    t(&ws.data, &k1.fixed_rows::<5>(5).into_owned());
                }
                if want {
                    let phi_x = Mat10::identity() + f_times(&fa, &fb, &Mat10::identity()) * h;
                    let mut phi_u = Mat10x5::zeros();
                    phi_u.fixed_rows_mut::<5>(5).copy_from(&(fu * h));
                    b_tot = phi_x * b_tot + phi_u;
                    a_tot = phi_x * a_tot;
                }
                xs += k1 * h;
            }
            IntegratorMethod::Rk4 => {
                let (k1, fa1, fb1, fu1) = rhs(model, ws, phase, &xs, &torque, want)?;
                if let Some(t) = tap.take() {
                    t(&ws.data, &k1.fixed_rows::<5>(5).into_owned());
                }
                let x2 = xs + k1 * (0.5 * h);
                let (k2, fa2, fb2, fu2) = rhs(model, ws, phase, &x2, &torque, want)?;
                let x3 = xs + k2 * (0.5 * h);
                let (k3, fa3, fb3, fu3) = rhs(model, ws, phase, &x3, &torque, want)?;
                let x4 = xs + k3 * h;
                let (k4, fa4, fb4, fu4) = rhs(model, ws, phase, &x4, &torque, want)?;
                if want {
                    let id = Mat10::identity();
                    let g = |fu: &Mat5| {
                        let mut m = Mat10x5::zeros();
                        m.fixed_rows_mut::<5>(5).copy_from(fu);
                        m
                    };
                    let k1x = f_times(&fa1, &fb1, &id);
                    let k1u = g(&fu1);
                    let k2x = f_times(&fa2, &fb2, &(id + k1x * (0.5 * h)));
                    let k2u = f_times(&fa2, &fb2, &(k1u * (0.5 * h))) + g(&fu2);
                    let k3x = f_times(&fa3, &fb3, &(id + k2x * (0.5 * h)));
                    let k3u = f_times(&fa3, &fb3, &(k2u * (0.5 * h))) + g(&fu3);
                    let k4x = f_times(&fa4, &fb4, &(id + k3x * h));
                    let k4u = f_times(&fa4, &fb4, &(k3u * h)) + g(&fu4);
                    let phi_x = id + (k1x + (k2x + k3x) * 2.0 + k4x) * (h / 6.0);
                    let phi_u = (k1u + (k2u + k3u) * 2.0 + k4u) * (h / 6.0);
                    b_tot = phi_x * b_tot + phi_u;
                    a_tot = phi_x * a_tot;
                }
                xs += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
            }
        }
    }
    if !xs.iter().all(|v| v.is_finite()) {
        return Err(DynamicsError::NonFinite("predicted state"));
    }
    if let Some((a, b)) = jac {
        *a = a_tot;
        *b = b_tot;
    }
    Ok(xs)
}
