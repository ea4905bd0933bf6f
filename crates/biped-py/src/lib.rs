//! # biped-py: the `biped_nmpc` Python extension module
//!
//! PyO3 + numpy bindings of the workspace, built with maturin
//! (`crates/biped-py/pyproject.toml`; `scripts/python-env.sh` builds it into
//! `.venv`). The native module is `biped_nmpc._biped_nmpc`; the Python
//! package `biped_nmpc` (`python/biped_nmpc/`) re-exports it and adds the
//! pandas-aware `simulate` wrapper. Reference: docs/python.md.
//!
//! Modules, one per Python object:
//!
//! * [`model`] (`biped_nmpc.Model`): D, C, H, G, J, J̇θ̇, points, energy,
//!   forward dynamics (SSP, DSP), inverse dynamics, impact map, at given
//!   states (numpy in, numpy out);
//! * [`scenario`] (`biped_nmpc.Scenario`): RON or JSON scenarios, validated
//!   by walker-sim, readable as a dict;
//! * [`simulate`] (`biped_nmpc.simulate`): one closed-loop run of
//!   `walker_sim::Simulation`, the GIL released while it runs; the log as
//!   columns named as in `log.csv`;
//! * [`ocp`] (`biped_nmpc.Ocp`): one tick's OCP exported from a run, its
//!   JSON instance read and written, solved or evaluated with any backend
//!   (the report of `cargo xtask solve --json`);
//! * [`controller`] (`biped_nmpc.BipedController`): the whole walking
//!   controller behind a robot's interface (link pitches or joint angles
//!   and contact flags in, joint torques and diagnostics out), the GIL
//!   released in each call; [`frames`]: the fixed frame ↔ spec labels maps;
//! * [`functions`]: the angle and torque maps (`q = Rθ`, `T = Rᵀτ`), the
//!   leg switch, the seed's initial condition;
//! * [`convert`]: arguments in (the checks that name a bad argument) and
//!   numpy results out; [`errors`]: the exception classes.
//!
//! Errors: every failure is a Python exception carrying the Rust message;
//! bad arguments raise `ValueError`/`TypeError` naming the argument, missing
//! files `FileNotFoundError`; no panic crosses the FFI boundary (simulations
//! run under `catch_unwind`, and PyO3 turns any other panic into an
//! exception).

mod controller;
mod convert;
mod errors;
mod frames;
mod functions;
mod model;
mod ocp;
mod scenario;
mod simulate;

use pyo3::prelude::*;

use controller::PyBipedController;
use errors::{BipedError, DynamicsError, OcpError, ScenarioError, SimulationError};
use frames::*;
use functions::*;
use model::PyModel;
use ocp::PyOcp;
use scenario::PyScenario;

/// The native module `biped_nmpc._biped_nmpc`.
#[pymodule]
#[pyo3(name = "_biped_nmpc")]
fn biped_nmpc_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("BipedError", py.get_type::<BipedError>())?;
    m.add("ScenarioError", py.get_type::<ScenarioError>())?;
    m.add("DynamicsError", py.get_type::<DynamicsError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("OcpError", py.get_type::<OcpError>())?;
    m.add_class::<PyModel>()?;
    m.add_class::<PyScenario>()?;
    m.add_class::<PyOcp>()?;
    m.add_class::<PyBipedController>()?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(relative_angles, m)?)?;
    m.add_function(wrap_pyfunction!(actuator_to_generalized, m)?)?;
    m.add_function(wrap_pyfunction!(generalized_to_actuator, m)?)?;
    m.add_function(wrap_pyfunction!(switch_vector, m)?)?;
    m.add_function(wrap_pyfunction!(r_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(t_switch, m)?)?;
    m.add_function(wrap_pyfunction!(seed_initial_state, m)?)?;
    m.add_function(wrap_pyfunction!(joints_to_links, m)?)?;
    m.add_function(wrap_pyfunction!(links_to_joints, m)?)?;
    m.add_function(wrap_pyfunction!(links_to_labels, m)?)?;
    m.add_function(wrap_pyfunction!(labels_to_links, m)?)?;
    m.add_function(wrap_pyfunction!(labels_to_torques, m)?)?;
    m.add_function(wrap_pyfunction!(torques_to_labels, m)?)?;
    Ok(())
}
