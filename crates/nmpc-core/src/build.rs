//! Building a backend from its settings: [`BackendSettings`] (the scenario's
//! `solver` field) names a backend and carries its settings;
//! [`BackendSettings::build`] makes the boxed [`OptimizerBackend`]. The only
//! module that knows every backend, so that the trait ([`crate::backend`])
//! and the backends depend on each other in one direction only.

use crate::backend::{OptimizerBackend, SolveError};
use crate::qp::clarabel_condensed::CondensedQp;
use crate::qp::clarabel_sparse::SqpBackend;
use crate::qp::riccati_ipm::RiccatiBackend;
use crate::settings::problem::SettingsError;
use crate::slsqp::SlsqpSettings;
use crate::sqp::core::SqpCore;
use crate::sqp::settings::{QpForm, SqpSettings};
use serde::{Deserialize, Serialize};

/// Backend choice, with its settings (the scenario's `solver` field).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum BackendSettings {
    /// IPOPT-like SQP with clarabel QP subproblems.
    Sqp(SqpSettings),
    /// NLopt SLSQP (single shooting), standing in for fmincon.
    Slsqp(SlsqpSettings),
    /// The same SQP with a Riccati interior-point QP solver (structure-exploiting).
    Riccati(SqpSettings),
}

impl BackendSettings {
    /// Name of the chosen backend.
    pub fn name(&self) -> &'static str {
        match self {
            BackendSettings::Sqp(_) => "sqp",
            BackendSettings::Slsqp(_) => "slsqp",
            BackendSettings::Riccati(_) => "riccati",
        }
    }

    /// Validate the backend's settings.
    ///
    /// # Errors
    /// Names the bad field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        match self {
            BackendSettings::Sqp(s) => s.validate(),
            BackendSettings::Slsqp(s) => s.validate(),
            BackendSettings::Riccati(s) => s.validate(),
        }
    }

    /// Build the backend.
    ///
    /// # Errors
    /// [`SolveError::NotBuilt`] when the backend is not compiled in.
    pub fn build(&self) -> Result<Box<dyn OptimizerBackend>, SolveError> {
        match self {
            BackendSettings::Sqp(s) => match s.qp_form {
                QpForm::Sparse => Ok(Box::new(SqpBackend::new(s.clone()))),
                QpForm::Condensed => Ok(Box::new(SqpCore::with_subsolver(
                    s.clone(),
                    CondensedQp::default(),
                ))),
            },
            BackendSettings::Slsqp(s) => crate::slsqp::build(s.clone()),
            BackendSettings::Riccati(s) => Ok(Box::new(RiccatiBackend::new(s.clone()))),
        }
    }
}
