//! [`NmpcSettings`]: the controller's settings, the problem's
//! ([`super::problem`]) and the backend choice ([`BackendSettings`]) in one
//! serde/RON record, and [`Ocp::from_settings`], the problem skeleton they
//! define. This file sits above the backends (it names the backend choice),
//! so the problem modules never import it.

use super::contact::ContactConstraints;
use super::problem::{
    invalid, HorizonSettings, IntegratorMethod, IntegratorSettings, Limits, SettingsError,
    TorqueReference, WeightMatrix, Weights,
};
use crate::build::BackendSettings;
use crate::ocp::{Ocp, StageSpec};
use crate::sqp::settings::QpForm;
use crate::Vec10;
use biped_model::{BipedModel, Phase, Vec5};
use serde::{Deserialize, Serialize};

/// Settings of the NMPC.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NmpcSettings {
    /// Horizon.
    pub horizon: HorizonSettings,
    /// Prediction integrator.
    pub integrator: IntegratorSettings,
    /// Cost weights.
    pub weights: Weights,
    /// Torque reference of the cost.
    pub torque_reference: TorqueReference,
    /// Limits.
    pub limits: Limits,
    /// Optimizer backend and its settings.
    pub solver: BackendSettings,
    /// Contact-force constraint groups (scenario `controller.contact`; all
    /// off by default, and then not written out).
    #[serde(default, skip_serializing_if = "ContactConstraints::is_off")]
    pub contact: ContactConstraints,
}

impl NmpcSettings {
    /// The problem of `scenarios/paper.ron` at horizon `(np, nc)` with
    /// backend `solver`: 10 ms prediction steps integrated by one RK4 step
    /// each, the weights of spec Section 11's studies (`W1 = 1e-3 I`,
    /// `W2 = 100 I`), the inverse dynamics of the reference as `τ_ref` (the
    /// recommended default), the limits of spec Section 16 and no contact
    /// rows.
    pub fn paper(np: usize, nc: usize, solver: BackendSettings) -> Self {
        NmpcSettings {
            horizon: HorizonSettings { np, nc, dt: 0.01 },
            integrator: IntegratorSettings {
                method: IntegratorMethod::Rk4,
                substeps: 1,
            },
            weights: Weights {
                w1: WeightMatrix::Diagonal([1e-3; 5]),
                w2: WeightMatrix::Diagonal([100.0; 5]),
            },
            torque_reference: TorqueReference::InverseDynamics,
            limits: Limits::spec_defaults(),
            solver,
            contact: ContactConstraints::default(),
        }
    }

    /// Validate every field.
    ///
    /// # Errors
    /// [`SettingsError`] naming the field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let h = &self.horizon;
        if h.nc < 1 {
            return Err(invalid("horizon.nc", "must be at least 1"));
        }
        if h.np < h.nc {
            return Err(invalid(
                "horizon.np",
                format!("Np = {} must be >= Nc = {}", h.np, h.nc),
            ));
        }
        if h.np > 1000 {
            return Err(invalid("horizon.np", "must be at most 1000"));
        }
        if !(h.dt.is_finite() && h.dt > 0.0) {
            return Err(invalid(
                "horizon.dt",
                format!("must be a finite number > 0, got {}", h.dt),
            ));
        }
        if self.integrator.substeps < 1 {
            return Err(invalid("integrator.substeps", "must be at least 1"));
        }
        self.weights.w1.validate("weights.w1", true)?;
        self.weights.w2.validate("weights.w2", false)?;
        self.limits.validate("limits")?;
        self.contact.validate("contact")?;
        if let BackendSettings::Sqp(sq) = &self.solver {
            if sq.qp_form == QpForm::Condensed && !self.contact.is_off() {
                return Err(invalid(
                    "solver.qp_form",
                    "the condensed QP form does not support contact constraints (contact): use Sparse",
                ));
            }
            if sq.qp_form == QpForm::Condensed
                && self.limits.q_soft.iter().any(|s| s.penalty().is_some())
            {
                return Err(invalid(
                    "solver.qp_form",
                    "the condensed QP form does not support soft limits (limits.q_soft): use Sparse",
                ));
            }
        }
        self.solver.validate()
    }
}

impl Ocp {
    /// Build the OCP skeleton of a tick from settings: weights, limits,
    /// horizon; the caller fills `x0`, stages and `tau_ref`.
    pub fn from_settings(model: BipedModel, settings: &NmpcSettings) -> Self {
        let l = &settings.limits;
        Ocp {
            model,
            t0: 0.0,
            x0: Vec10::zeros(),
            dt: settings.horizon.dt,
            integrator: settings.integrator,
            stages: vec![
                StageSpec {
                    phase: Phase::Ssp,
                    impact_at_start: false,
                    theta_ref: Vec5::zeros()
                };
                settings.horizon.np
            ],
            tau_ref: vec![Vec5::zeros(); settings.horizon.nc],
            w1: settings.weights.w1.matrix(),
            w2: settings.weights.w2.matrix(),
            q_min: Vec5::from(l.q_min),
            q_max: Vec5::from(l.q_max),
            tau_min: Vec5::from(l.tau_min),
            tau_max: Vec5::from(l.tau_max),
            q_soft: l.q_soft,
            contact: settings.contact,
        }
    }
}
