//! [`OcpInstance`]: the self-contained JSON form of one tick's [`Ocp`]
//! (`cargo xtask ocp` writes it, `cargo xtask solve` reads it; schema in
//! docs/ocp-schema.md), and the conversions both ways.

use super::{Ocp, StageSpec};
use crate::settings::contact::ContactConstraints;
use crate::settings::problem::{invalid, IntegratorSettings, Limits, SettingsError};
use crate::Vec10;
use biped_model::{BipedModel, Mat5, ModelParams, Phase, Vec5};
use serde::{Deserialize, Serialize};

/// A self-contained, serializable problem instance (`cargo xtask ocp` writes
/// it, `cargo xtask solve` reads it). Schema: docs/ocp-schema.md.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OcpInstance {
    /// Schema tag, `"biped-nmpc/ocp/2"` (files of `"biped-nmpc/ocp/1"`,
    /// which have no `contact`, are read too).
    pub schema: String,
    /// Time of the tick [s].
    pub t0: f64,
    /// Nominal model parameters.
    pub model: ModelParams,
    /// Initial state `(θ1..θ5, θ̇1..θ̇5)` [rad, rad/s].
    pub x0: [f64; 10],
    /// Prediction sample time [s].
    pub dt: f64,
    /// Integrator.
    pub integrator: IntegratorSettings,
    /// Stages (length Np).
    pub stages: Vec<StageInstance>,
    /// Torque reference per free input (length Nc) [N m].
    pub tau_ref: Vec<[f64; 5]>,
    /// `W1`, row-major.
    pub w1: [[f64; 5]; 5],
    /// `W2`, row-major.
    pub w2: [[f64; 5]; 5],
    /// Limits.
    pub limits: Limits,
    /// Optional initial guess of the torques (length Nc).
    #[serde(default)]
    pub initial_guess: Option<Vec<[f64; 5]>>,
    /// Contact-force constraint groups (schema /2; absent in /1 = all off,
    /// and not written when all off).
    #[serde(default, skip_serializing_if = "ContactConstraints::is_off")]
    pub contact: ContactConstraints,
}

/// One stage of an [`OcpInstance`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageInstance {
    /// Contact phase.
    pub phase: Phase,
    /// Impact + leg switch at the start of the interval.
    pub impact_at_start: bool,
    /// Reference angles of the end node [rad].
    pub theta_ref: [f64; 5],
}

/// Schema tag of [`OcpInstance`] (written).
pub const OCP_SCHEMA: &str = "biped-nmpc/ocp/2";
/// The previous schema tag, still read (no `contact` section).
pub const OCP_SCHEMA_V1: &str = "biped-nmpc/ocp/1";

fn mat_to_rows(m: &Mat5) -> [[f64; 5]; 5] {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

impl Ocp {
    /// The serializable form: schema /2 with contact groups; without them
    /// the instance is a valid /1 file and is tagged so (old readers still
    /// read it, and its text is the one written before schema /2).
    pub fn to_instance(&self, initial_guess: Option<&[Vec5]>) -> OcpInstance {
        OcpInstance {
            schema: if self.has_contact() {
                OCP_SCHEMA
            } else {
                OCP_SCHEMA_V1
            }
            .to_string(),
            t0: self.t0,
            model: *self.model.params(),
            x0: std::array::from_fn(|k| self.x0[k]),
            dt: self.dt,
            integrator: self.integrator,
            stages: self
                .stages
                .iter()
                .map(|s| StageInstance {
                    phase: s.phase,
                    impact_at_start: s.impact_at_start,
                    theta_ref: std::array::from_fn(|k| s.theta_ref[k]),
                })
                .collect(),
            tau_ref: self
                .tau_ref
                .iter()
                .map(|t| std::array::from_fn(|k| t[k]))
                .collect(),
            w1: mat_to_rows(&self.w1),
            w2: mat_to_rows(&self.w2),
            limits: Limits {
                q_min: self.q_min.into(),
                q_max: self.q_max.into(),
                tau_min: self.tau_min.into(),
                tau_max: self.tau_max.into(),
                q_soft: self.q_soft,
            },
            initial_guess: initial_guess
                .map(|g| g.iter().map(|t| std::array::from_fn(|k| t[k])).collect()),
            contact: self.contact,
        }
    }

    /// Build from the serializable form. Contradictory limits are *not*
    /// rejected here (a solver must report them as infeasible).
    ///
    /// # Errors
    /// [`SettingsError`] naming the bad field.
    pub fn from_instance(inst: &OcpInstance) -> Result<Self, SettingsError> {
        if inst.schema != OCP_SCHEMA && inst.schema != OCP_SCHEMA_V1 {
            return Err(invalid(
                "schema",
                format!(
                    "expected \"{OCP_SCHEMA}\" (or \"{OCP_SCHEMA_V1}\"), got \"{}\"",
                    inst.schema
                ),
            ));
        }
        if inst.schema == OCP_SCHEMA_V1 && !inst.contact.is_off() {
            return Err(invalid(
                "contact",
                format!("contact groups need schema \"{OCP_SCHEMA}\""),
            ));
        }
        inst.contact.validate("contact")?;
        let model = BipedModel::new(inst.model).map_err(|e| invalid("model", e.to_string()))?;
        if inst.tau_ref.is_empty() {
            return Err(invalid("tau_ref", "needs Nc >= 1 entries"));
        }
        if inst.stages.len() < inst.tau_ref.len() {
            return Err(invalid("stages", "needs Np >= Nc entries"));
        }
        inst.limits.validate_soft("limits")?;
        if inst.integrator.substeps == 0 {
            return Err(invalid("integrator.substeps", "must be at least 1"));
        }
        let ocp = Ocp {
            model,
            t0: inst.t0,
            x0: Vec10::from_column_slice(&inst.x0),
            dt: inst.dt,
            integrator: inst.integrator,
            stages: inst
                .stages
                .iter()
                .map(|s| StageSpec {
                    phase: s.phase,
                    impact_at_start: s.impact_at_start,
                    theta_ref: Vec5::from(s.theta_ref),
                })
                .collect(),
            tau_ref: inst.tau_ref.iter().map(|t| Vec5::from(*t)).collect(),
            w1: Mat5::from_fn(|i, j| inst.w1[i][j]),
            w2: Mat5::from_fn(|i, j| inst.w2[i][j]),
            q_min: Vec5::from(inst.limits.q_min),
            q_max: Vec5::from(inst.limits.q_max),
            tau_min: Vec5::from(inst.limits.tau_min),
            tau_max: Vec5::from(inst.limits.tau_max),
            q_soft: inst.limits.q_soft,
            contact: inst.contact,
        };
        ocp.check().map_err(|e| invalid("instance", e))?;
        if let Some(g) = &inst.initial_guess {
            if g.len() != ocp.nc() {
                return Err(invalid(
                    "initial_guess",
                    format!("needs {} entries, got {}", ocp.nc(), g.len()),
                ));
            }
        }
        Ok(ocp)
    }
}
