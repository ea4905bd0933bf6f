//! The observer itself: state, update, reset, leg switch.

use crate::settings::{ObserverKind, ObserverSettings};
use crate::NdoError;
use biped_model::{switch_vector, BipedData, BipedModel, DynamicsError, Mat5, Phase, Vec5};
use nalgebra::Cholesky;
use serde::{Deserialize, Serialize};

/// One sensor sample: joint angles and joint rates, nothing else.
///
/// This is the only sensor input of the observer. It has exactly these two
/// fields and no observer method takes any other measured quantity, so the
/// observer *cannot* use accelerations: that is the API's guarantee (the
/// paper's point of the NDO). The DSP form evaluates the *nominal* constrained
/// dynamics for `λ̄`, which is a model quantity, not a measurement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Measurement {
    /// Absolute link angles θ (rad) (spec Section 1, current leg labels).
    pub theta: Vec5,
    /// Absolute link rates θ̇ (rad/s).
    pub thetadot: Vec5,
}

impl Measurement {
    /// A measurement from angles and rates.
    pub fn new(theta: Vec5, thetadot: Vec5) -> Self {
        Self { theta, thetadot }
    }

    fn check(&self, theta_name: &'static str, rate_name: &'static str) -> Result<(), NdoError> {
        finite(&self.theta, theta_name)?;
        finite(&self.thetadot, rate_name)
    }
}

fn finite(v: &Vec5, name: &'static str) -> Result<(), NdoError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(NdoError::NonFinite(name))
    }
}

/// The enhanced nonlinear disturbance observer (SSP and DSP), or its
/// generalized-momentum variant, with an owned nominal model.
///
/// Model/data style: the observer owns a clone of the nominal [`BipedModel`]
/// and a [`BipedData`] workspace; an update does not allocate.
///
/// Protocol at sample `k + 1` (see the crate documentation):
/// 1. measure `meas_{k+1}`;
/// 2. `T̂_{k+1} = update(meas_{k+1}, T̄_k, T_NMPC,k, phase over [t_k, t_{k+1}], h)`;
/// 3. compute `T_NMPC,k+1` and apply `T̄_{k+1} = T_NMPC,k+1 − T̂_{k+1}` over the
///    next interval.
///
/// All torques are *generalized* torques (conjugate to θ, `T = Rᵀ τ`), not
/// actuator torques; convert with [`biped_model::actuator_to_generalized`]
/// and back with [`biped_model::generalized_to_actuator`].
#[derive(Debug, Clone)]
pub struct DisturbanceObserver {
    model: BipedModel,
    data: BipedData,
    settings: ObserverSettings,
    /// `φ` (paper form) or `r` (momentum form).
    state: Vec5,
    /// Unclipped estimate `T̂_d` at the last sample.
    raw: Vec5,
    /// The previous measurement `(θ_k, θ̇_k)`; `None` before the first reset.
    prev: Option<Measurement>,
    /// `p_k = D̄(θ_k) θ̇_k` (momentum form only).
    prev_momentum: Vec5,
}

impl DisturbanceObserver {
    /// An observer on the nominal model with the given settings. Call
    /// [`DisturbanceObserver::reset`] before the first update.
    ///
    /// # Errors
    /// [`NdoError::InvalidSetting`] from [`ObserverSettings::validate`].
    pub fn new(nominal: BipedModel, settings: ObserverSettings) -> Result<Self, NdoError> {
        settings.validate()?;
        let data = BipedData::new(&nominal);
        Ok(Self {
            model: nominal,
            data,
            settings,
            state: Vec5::zeros(),
            raw: Vec5::zeros(),
            prev: None,
            prev_momentum: Vec5::zeros(),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &ObserverSettings {
        &self.settings
    }

    /// The nominal model the observer uses.
    pub fn model(&self) -> &BipedModel {
        &self.model
    }

    /// The gain (`c` of the paper form, `K` of the momentum form).
    pub fn gain(&self) -> f64 {
        self.settings.kind.gain()
    }

    /// Restart at `meas` with a zero estimate: `φ = −c θ̇` (paper form) or
    /// `r = 0` (momentum form).
    ///
    /// # Errors
    /// [`NdoError::NonFinite`] (`meas.theta` / `meas.thetadot`); the observer
    /// is then unchanged.
    pub fn reset(&mut self, meas: &Measurement) -> Result<(), NdoError> {
        meas.check("meas.theta", "meas.thetadot")?;
        self.prev_momentum = self.model.mass_matrix(&meas.theta) * meas.thetadot;
        self.state = match self.settings.kind {
            ObserverKind::Paper { gain } => -gain * meas.thetadot,
            ObserverKind::Momentum { .. } => Vec5::zeros(),
        };
        self.raw = Vec5::zeros();
        self.prev = Some(*meas);
        Ok(())
    }

    /// The disturbance estimate `T̂_d` [N m, generalized], clipped to
    /// `estimate_limit` if one is set. Zero before the first update.
    pub fn estimate(&self) -> Vec5 {
        self.limited(&self.raw)
    }

    /// The unclipped estimate (equal to [`DisturbanceObserver::estimate`]
    /// without an `estimate_limit`).
    pub fn raw_estimate(&self) -> Vec5 {
        self.raw
    }

    /// The observer's internal state: `φ` for the paper form (so that
    /// `T̂_d = φ + c θ̇`), the residual `r = T̂_d` for the momentum form.
    pub fn internal_state(&self) -> Vec5 {
        self.state
    }

    /// The measurement the next update starts from (`None` before a reset).
    pub fn previous_measurement(&self) -> Option<&Measurement> {
        self.prev.as_ref()
    }

    fn limited(&self, v: &Vec5) -> Vec5 {
        match self.settings.estimate_limit {
            Some(l) => v.map(|x| x.clamp(-l, l)),
            None => *v,
        }
    }

    /// Advance one sample of length `h` and return the new estimate `T̂_{k+1}`
    /// (clipped if `estimate_limit` is set).
    ///
    /// * `meas_next` = `(θ_{k+1}, θ̇_{k+1})`, measured at the end of the interval;
    ///   the start `(θ_k, θ̇_k)` is the measurement stored by the previous call
    ///   (or by `reset` / `on_leg_switch`).
    /// * `applied_torque` = `T̄_k`, the generalized torque actually applied over
    ///   `[t_k, t_{k+1}]` (with the observer in the loop `T_NMPC,k − T̂_k`).
    /// * `nmpc_torque` = `T_NMPC,k` (generalized); used only in DSP, for `λ̄`.
    /// * `phase` = the contact phase over the interval.
    ///
    /// Paper form: `(D̄_k + h c I) φ_{k+1} = D̄_k φ_k + h c (H̄_k + Ḡ_k − T̃_k − c θ̇_{k+1})`,
    /// `T̂_{k+1} = φ_{k+1} + c θ̇_{k+1}`, with `T̃ = T̄` in SSP and
    /// `T̃ = T̄ + Jᵀ λ̄` in DSP, `λ̄` of the nominal constrained dynamics
    /// (spec Section 8) with `T = T_NMPC,k` at `(θ_k, θ̇_k)`.
    ///
    /// Momentum form: `r_{k+1} = [r_k + K (p_{k+1} − p_k − h β_k)] / (1 + h K)`,
    /// `p = D̄ θ̇`, `β = T̃ + C̄ᵀ θ̇ − Ḡ` at `(θ_k, θ̇_k)`.
    ///
    /// # Errors
    /// [`NdoError::NotReset`] before the first reset; [`NdoError::NonFinite`]
    /// naming the input (`meas_next.theta`, `meas_next.thetadot`,
    /// `applied_torque`, `nmpc_torque`, `h`); [`NdoError::InvalidSampleTime`]
    /// for `h ≤ 0`; [`NdoError::Dynamics`] if the nominal dynamics cannot be
    /// evaluated; [`NdoError::NonFinite`]`("estimate")` if the result
    /// overflows. On every error the observer is unchanged.
    pub fn update(
        &mut self,
        meas_next: &Measurement,
        applied_torque: &Vec5,
        nmpc_torque: &Vec5,
        phase: Phase,
        h: f64,
    ) -> Result<Vec5, NdoError> {
        let prev = self.prev.ok_or(NdoError::NotReset)?;
        meas_next.check("meas_next.theta", "meas_next.thetadot")?;
        finite(applied_torque, "applied_torque")?;
        finite(nmpc_torque, "nmpc_torque")?;
        if !h.is_finite() {
            return Err(NdoError::NonFinite("h"));
        }
        if h <= 0.0 {
            return Err(NdoError::InvalidSampleTime(h));
        }

        // Nominal terms at (θ_k, θ̇_k) and the known generalized force T̃_k.
        let known = match phase {
            Phase::Ssp => {
                self.model
                    .compute_terms(&mut self.data, &prev.theta, &prev.thetadot);
                *applied_torque
            }
            Phase::Dsp => {
                self.model.forward_dynamics(
                    &mut self.data,
                    Phase::Dsp,
                    &prev.theta,
                    &prev.thetadot,
                    nmpc_torque,
                )?;
                applied_torque + self.data.j.transpose() * self.data.lambda
            }
        };
        let d = self.data.d;
        let (state, raw, momentum) = match self.settings.kind {
            ObserverKind::Paper { gain: c } => {
                let a = d + Mat5::identity() * (h * c);
                let rhs = d * self.state
                    + (self.data.h + self.data.g - known - meas_next.thetadot * c) * (h * c);
                let chol = Cholesky::new(a).ok_or(DynamicsError::Singular("D + h c I"))?;
                let phi = chol.solve(&rhs);
                (phi, phi + meas_next.thetadot * c, self.prev_momentum)
            }
            ObserverKind::Momentum { gain: k } => {
                let beta = known + self.coriolis_transpose_times_rate(&prev.thetadot) - self.data.g;
                let p_next = self.model.mass_matrix(&meas_next.theta) * meas_next.thetadot;
                let r = (self.state + (p_next - self.prev_momentum - beta * h) * k) / (1.0 + h * k);
                (r, r, p_next)
            }
        };
        if !(state.iter().all(|x| x.is_finite()) && raw.iter().all(|x| x.is_finite())) {
            return Err(NdoError::NonFinite("estimate"));
        }
        self.state = state;
        self.raw = raw;
        self.prev_momentum = momentum;
        self.prev = Some(*meas_next);
        Ok(self.limited(&raw))
    }

    /// `C̄(θ_k, θ̇_k)ᵀ θ̇_k` from the trigonometric cache of the last
    /// `compute_terms` (`C_ij = a_ij s_ij θ̇_j`, so `(Cᵀθ̇)_j = θ̇_j Σ_i a_ij s_ij θ̇_i`).
    fn coriolis_transpose_times_rate(&self, thetadot: &Vec5) -> Vec5 {
        let tr = &self.data.trig;
        Vec5::from_fn(|j, _| {
            let mut s = 0.0;
            for i in 0..5 {
                s += self.model.a[(i, j)] * tr.s(&self.model, i, j) * thetadot[i];
            }
            s * thetadot[j]
        })
    }

    /// Relabel at a leg switch (spec Sections 10 and 12).
    ///
    /// `meas_after_switch` is the measurement in the *new* labels right after
    /// the impact and the switch (`θ_new = T_switch θ⁻`, `θ̇_new = T_switch θ̇⁺`).
    /// The estimate is a generalized force and relabels exactly,
    /// `T̂_new = T_switch T̂_old`; then `φ_new = T̂_new − c θ̇_new` (paper form;
    /// relabelling φ instead would make the estimate jump by
    /// `c T_switch (θ̇⁺ − θ̇⁻)`), `r_new = T̂_new`, `p_new = D̄(θ_new) θ̇_new`
    /// (momentum form). `meas_after_switch` becomes the stored previous
    /// measurement, so the next update never differences across the impact.
    ///
    /// # Errors
    /// [`NdoError::NotReset`] before the first reset, [`NdoError::NonFinite`]
    /// (`meas_after_switch.theta` / `.thetadot`); the observer is then unchanged.
    pub fn on_leg_switch(&mut self, meas_after_switch: &Measurement) -> Result<(), NdoError> {
        if self.prev.is_none() {
            return Err(NdoError::NotReset);
        }
        meas_after_switch.check("meas_after_switch.theta", "meas_after_switch.thetadot")?;
        let raw = switch_vector(&self.raw);
        self.state = match self.settings.kind {
            ObserverKind::Paper { gain } => raw - meas_after_switch.thetadot * gain,
            ObserverKind::Momentum { .. } => raw,
        };
        self.prev_momentum =
            self.model.mass_matrix(&meas_after_switch.theta) * meas_after_switch.thetadot;
        self.raw = raw;
        self.prev = Some(*meas_after_switch);
        Ok(())
    }
}
