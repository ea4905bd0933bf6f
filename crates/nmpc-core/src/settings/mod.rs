//! Controller settings: horizon, weights, limits, integrator, torque reference
//! and the backend choice. Serde/RON, validated with errors that name the field.
//!
//! Two layers: [`problem`] holds what defines the OCP (used by the problem
//! and every backend), [`nmpc`] the controller's whole record
//! ([`NmpcSettings`], which also names the backend). The crate's modules
//! import the layer they need, so no backend depends on the backend choice.

pub mod contact;
pub mod nmpc;
pub mod problem;

pub use contact::{ContactConstraints, CopGroup, FrictionGroup, NormalForceGroup};
pub use nmpc::NmpcSettings;
pub use problem::{
    HorizonSettings, IntegratorMethod, IntegratorSettings, Limits, SettingsError, Softness,
    TorqueReference, WeightMatrix, Weights,
};
