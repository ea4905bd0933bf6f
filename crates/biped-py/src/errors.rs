//! The exceptions of `biped_nmpc` and the conversions of Rust errors into them.

use pyo3::exceptions::PyException;
use pyo3::prelude::*;
pyo3::create_exception!(
    biped_nmpc,
    BipedError,
    PyException,
    "Base class of the errors raised by biped_nmpc (the message is the Rust one)."
);
pyo3::create_exception!(
    biped_nmpc,
    ScenarioError,
    BipedError,
    "A scenario does not parse or is invalid; the message names the file and the field."
);
pyo3::create_exception!(
    biped_nmpc,
    DynamicsError,
    BipedError,
    "The dynamics cannot be evaluated at this state (a singular matrix)."
);
pyo3::create_exception!(
    biped_nmpc,
    SimulationError,
    BipedError,
    "A simulation could not be set up or stopped on an internal error."
);

pyo3::create_exception!(
    biped_nmpc,
    OcpError,
    BipedError,
    "An OCP instance does not parse or is invalid; the message names the field."
);

/// A dynamics error as a [`DynamicsError`], prefixed by the call's name.
pub(crate) fn dyn_err(what: &str, e: biped_model::DynamicsError) -> PyErr {
    DynamicsError::new_err(format!("{what}: {e}"))
}

/// A scenario error as a [`ScenarioError`] (its message names the file and field).
pub(crate) fn scenario_err(e: walker_sim::ScenarioError) -> PyErr {
    ScenarioError::new_err(e.to_string())
}

/// The message of a caught panic (`catch_unwind`'s payload).
pub(crate) fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// Run `f` and turn a panic into a [`SimulationError`] naming `what`: no
/// panic crosses into Python (called with the GIL released).
pub(crate) fn no_panic<T>(what: &str, f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|p| {
        Err(SimulationError::new_err(format!(
            "internal error (panic) in {what}: {}",
            panic_message(p.as_ref())
        )))
    })
}
