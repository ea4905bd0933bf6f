//! # biped-py: the `biped_nmpc` Python extension module
//!
//! PyO3 + numpy bindings of the workspace, built with maturin
//! (`crates/biped-py/pyproject.toml`; `scripts/python-env.sh` builds it into
//! `.venv`). The native module is `biped_nmpc._biped_nmpc`; the Python
//! package `biped_nmpc` (`python/biped_nmpc/`) re-exports it and adds the
//! pandas-aware `simulate` wrapper. Reference: docs/python.md.
//!
//! * [`PyModel`] (`biped_nmpc.Model`): D, C, H, G, J, J̇θ̇, points, energy,
//!   forward dynamics (SSP, DSP), inverse dynamics, impact map, at given
//!   states (numpy in, numpy out).
//! * [`PyScenario`] (`biped_nmpc.Scenario`): RON or JSON scenarios,
//!   validated by walker-sim, readable as a dict.
//! * [`simulate`]: one closed-loop run of `walker_sim::Simulation`, the GIL
//!   released while it runs; the log as columns named as in `log.csv`.
//!
//! Errors: every failure is a Python exception carrying the Rust message;
//! bad arguments raise `ValueError`/`TypeError` naming the argument, missing
//! files `FileNotFoundError`; no panic crosses the FFI boundary (simulations
//! run under `catch_unwind`, and PyO3 turns any other panic into an
//! exception).
//!
//! `BipedController` (the state-in/torque-out control law, the first part of
//! issue #14) is not here yet: it will be a `#[pyclass]` in this file next
//! to [`simulate`], registered in [`biped_nmpc_module`].

use biped_model::{BipedData, BipedModel, Mat25, Mat5, ModelParams, Phase, Vec2, Vec5};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::buffer::PyBuffer;
use pyo3::exceptions::{PyException, PyFileNotFoundError, PyOSError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::PathBuf;
use walker_sim::{RunOptions, RunResult, Scenario, Simulation};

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

// ------------------------------------------------------------------ arguments

/// The numbers of a 1-D argument (a numpy array, list or tuple).
fn floats(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    // float64 arrays (numpy, array.array, memoryview) through the buffer
    // protocol: a copy, without numpy's borrow tracking (3x faster)
    if let Ok(buf) = PyBuffer::<f64>::get(obj) {
        if buf.dimensions() != 1 {
            let shape: Vec<String> = buf.shape().iter().map(|n| n.to_string()).collect();
            return Err(PyTypeError::new_err(format!(
                "{name}: expected a 1-D array of numbers, got an array of shape ({})",
                shape.join(", ")
            )));
        }
        return buf.to_vec(obj.py());
    }
    if obj.is_instance_of::<pyo3::types::PyString>() {
        return Err(PyTypeError::new_err(format!(
            "{name}: expected a 1-D array of numbers, got a string"
        )));
    }
    obj.extract::<Vec<f64>>().map_err(|_| {
        let ty = obj
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "?".into());
        let shape = obj
            .getattr("shape")
            .map(|s| format!(" of shape {s}"))
            .unwrap_or_default();
        PyTypeError::new_err(format!(
            "{name}: expected a 1-D array of numbers, got {ty}{shape}"
        ))
    })
}

/// A 5-vector argument: exactly five finite numbers.
fn vec5(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec5> {
    let v = floats(name, obj)?;
    if v.len() != 5 {
        return Err(PyValueError::new_err(format!(
            "{name}: expected 5 numbers, got {}",
            v.len()
        )));
    }
    if let Some(k) = v.iter().position(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}[{k}] is not a finite number ({})",
            v[k]
        )));
    }
    Ok(Vec5::from_column_slice(&v))
}

fn phase_arg(phase: &str) -> PyResult<Phase> {
    match phase.to_ascii_lowercase().as_str() {
        "ssp" => Ok(Phase::Ssp),
        "dsp" => Ok(Phase::Dsp),
        _ => Err(PyValueError::new_err(format!(
            "phase: expected 'ssp' or 'dsp', got {phase:?}"
        ))),
    }
}

// -------------------------------------------------------------------- outputs

/// Two arrays returned together (e.g. θ̈ and λ).
type Pair<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// What the native `simulate` returns: log and event columns, summary, failures.
type SimOutput<'py> = (
    Bound<'py, PyDict>,
    Bound<'py, PyDict>,
    Bound<'py, PyAny>,
    Bound<'py, PyList>,
);

fn arr1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

fn arr_mat5<'py>(py: Python<'py>, m: &Mat5) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((5, 5), |(i, j)| m[(i, j)]).into_pyarray(py)
}

fn arr_mat25<'py>(py: Python<'py>, m: &Mat25) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((2, 5), |(i, j)| m[(i, j)]).into_pyarray(py)
}

fn arr_vec2<'py>(py: Python<'py>, v: &Vec2) -> Bound<'py, PyArray1<f64>> {
    arr1(py, v.as_slice())
}

fn arr_vec5<'py>(py: Python<'py>, v: &Vec5) -> Bound<'py, PyArray1<f64>> {
    arr1(py, v.as_slice())
}

fn dyn_err(what: &str, e: biped_model::DynamicsError) -> PyErr {
    DynamicsError::new_err(format!("{what}: {e}"))
}

/// A serializable value as Python dicts, lists and numbers, as its JSON form
/// would be (fixed-size arrays as lists, NaN as None) but without text in
/// between: the floats are the same bits.
fn to_py<'py, T: serde::Serialize>(py: Python<'py>, v: &T) -> PyResult<Bound<'py, PyAny>> {
    let value =
        serde_json::to_value(v).map_err(|e| BipedError::new_err(format!("conversion: {e}")))?;
    pythonize::pythonize(py, &value).map_err(|e| BipedError::new_err(format!("conversion: {e}")))
}

// ---------------------------------------------------------------------- Model

/// The rigid-body model of the planar five-link biped (spec Sections 1-10).
///
/// ``Model()`` has the spec's parameters; ``Model(scenario)`` the scenario's
/// nominal ones (the controller's), ``Model(scenario, plant=True)`` its plant
/// ones (nominal times the mismatch factors); ``Model(params)`` takes a dict
/// shaped like ``Model().params``.
///
/// States are the absolute link angles θ (5, rad; convention B of the spec:
/// links 1-3 from the upward vertical, 4-5 from the downward vertical) and
/// their rates θ̇ (5, rad/s). Torques: ``tau`` are the actuator torques τ
/// (conjugate to the relative angles q = R θ), ``T = Rᵀ τ`` the generalized
/// ones. Every method takes numpy arrays (or sequences) and returns new
/// numpy arrays.
#[pyclass(name = "Model", module = "biped_nmpc", frozen)]
pub struct PyModel {
    inner: BipedModel,
}

impl PyModel {
    fn torque(tau: Option<&Bound<'_, PyAny>>, t: Option<&Bound<'_, PyAny>>) -> PyResult<Vec5> {
        match (tau, t) {
            (Some(_), Some(_)) => Err(PyValueError::new_err(
                "tau, T: give the actuator torques tau or the generalized torque T, not both",
            )),
            (Some(a), None) => Ok(biped_model::actuator_to_generalized(&vec5("tau", a)?)),
            (None, Some(g)) => vec5("T", g),
            (None, None) => Ok(Vec5::zeros()),
        }
    }
}

#[pymethods]
impl PyModel {
    #[new]
    #[pyo3(signature = (source = None, *, plant = false))]
    fn new(source: Option<&Bound<'_, PyAny>>, plant: bool) -> PyResult<Self> {
        let params = match source {
            None if plant => {
                return Err(PyValueError::new_err(
                    "plant: plant=True needs a Scenario as source",
                ))
            }
            None => ModelParams::default(),
            Some(s) => {
                if let Ok(sc) = s.cast::<PyScenario>() {
                    let sc = &sc.get().inner;
                    if plant {
                        sc.plant_params()
                    } else {
                        sc.model
                    }
                } else if s.is_instance_of::<PyDict>() {
                    if plant {
                        return Err(PyValueError::new_err(
                            "plant: plant=True needs a Scenario as source, not a dict",
                        ));
                    }
                    pythonize::depythonize::<ModelParams>(s).map_err(|e| {
                        PyValueError::new_err(format!("source: model parameters: {e}"))
                    })?
                } else {
                    return Err(PyTypeError::new_err(
                        "source: expected None, a Scenario or a dict of model parameters",
                    ));
                }
            }
        };
        let inner = BipedModel::new(params)
            .map_err(|e| PyValueError::new_err(format!("source: invalid parameter: {e}")))?;
        Ok(Self { inner })
    }

    /// The parameters as a dict (``shank``, ``thigh``, ``trunk``: mass, length, com, inertia; ``gravity``).
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, self.inner.params())
    }

    /// Total mass [kg].
    #[getter]
    fn total_mass(&self) -> f64 {
        self.inner.total_mass
    }

    /// The constant inertia coefficients a (5×5) of spec Section 4.
    #[getter]
    fn a<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        arr_mat5(py, &self.inner.a)
    }

    /// The gravity coefficients b (5) of spec Section 4.
    #[getter]
    fn b<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        arr1(py, &self.inner.b)
    }

    /// Inertia matrix D(θ) (5×5) [kg m²].
    #[pyo3(name = "D")]
    fn d<'py>(
        &self,
        py: Python<'py>,
        theta: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let th = vec5("theta", theta)?;
        Ok(arr_mat5(py, &self.inner.mass_matrix(&th)))
    }

    /// Coriolis/centrifugal matrix C(θ, θ̇) (5×5), with H = C θ̇.
    #[pyo3(name = "C")]
    fn c<'py>(
        &self,
        py: Python<'py>,
        theta: &Bound<'py, PyAny>,
        thetadot: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let th = vec5("theta", theta)?;
        let thd = vec5("thetadot", thetadot)?;
        Ok(arr_mat5(py, &self.inner.coriolis_matrix(&th, &thd)))
    }

    /// Coriolis/centrifugal vector H(θ, θ̇) (5) [N m].
    #[pyo3(name = "H")]
    fn h<'py>(
        &self,
        py: Python<'py>,
        theta: &Bound<'py, PyAny>,
        thetadot: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let th = vec5("theta", theta)?;
        let thd = vec5("thetadot", thetadot)?;
        Ok(arr_vec5(py, &self.inner.coriolis_vector(&th, &thd)))
    }

    /// Gravity vector G(θ) = ∂V/∂θ (5) [N m].
    #[pyo3(name = "G")]
    fn g<'py>(
        &self,
        py: Python<'py>,
        theta: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let th = vec5("theta", theta)?;
        Ok(arr_vec5(py, &self.inner.gravity_vector(&th)))
    }

    /// Swing-tip Jacobian J(θ) (2×5) [m] (spec Section 5).
    #[pyo3(name = "J")]
    fn j<'py>(
        &self,
        py: Python<'py>,
        theta: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let th = vec5("theta", theta)?;
        Ok(arr_mat25(py, &self.inner.tip_jacobian(&th)))
    }

    /// J̇(θ, θ̇) θ̇ (2) [m/s²] of the swing tip.
    #[pyo3(name = "Jdot_thetadot")]
    fn jdot_thetadot<'py>(
        &self,
        py: Python<'py>,
        theta: &Bound<'py, PyAny>,
        thetadot: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let th = vec5("theta", theta)?;
        let thd = vec5("thetadot", thetadot)?;
        Ok(arr_vec2(py, &self.inner.tip_jdot_thetadot(&th, &thd)))
    }

    /// Hip Jacobian (2×5) [m].
    fn hip_jacobian<'py>(
        &self,
        py: Python<'py>,
        theta: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let th = vec5("theta", theta)?;
        Ok(arr_mat25(py, &self.inner.hip_jacobian(&th)))
    }

    /// Joint points in the stance-foot frame (x forward, y up) [m]: a dict
    /// ``knee1, hip, top, knee2, tip`` of 2-arrays.
    fn points<'py>(
        &self,
        py: Python<'py>,
        theta: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let th = vec5("theta", theta)?;
        let p = self.inner.points(&th);
        let d = PyDict::new(py);
        for (k, v) in [
            ("knee1", p.knee1),
            ("hip", p.hip),
            ("top", p.top),
            ("knee2", p.knee2),
            ("tip", p.tip),
        ] {
            d.set_item(k, arr_vec2(py, &v))?;
        }
        Ok(d)
    }

    /// Total centre of mass (2) in the stance-foot frame [m].
    fn com<'py>(
        &self,
        py: Python<'py>,
        theta: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let th = vec5("theta", theta)?;
        Ok(arr_vec2(py, &self.inner.com(&th)))
    }

    /// Total energy ½ θ̇ᵀ D θ̇ + V(θ) [J] (V = 0 at the stance foot's height).
    fn energy(&self, theta: &Bound<'_, PyAny>, thetadot: &Bound<'_, PyAny>) -> PyResult<f64> {
        let th = vec5("theta", theta)?;
        let thd = vec5("thetadot", thetadot)?;
        Ok(self.inner.energy(&th, &thd))
    }

    /// Forward dynamics: ``(thetaddot, lam)``.
    ///
    /// ``phase="ssp"``: stance foot pinned, θ̈ = D⁻¹ (T − H − G), ``lam`` = 0.
    /// ``phase="dsp"``: the swing tip is held too (J θ̈ + J̇θ̇ = 0) and ``lam``
    /// is the ground force on it (x, y) [N]. The torque is ``tau`` (actuator
    /// torques, applied as T = Rᵀ τ) or ``T`` (generalized); zero when neither
    /// is given. Raises DynamicsError at a singular state.
    #[pyo3(signature = (theta, thetadot, tau = None, phase = "ssp", *, T = None))]
    #[allow(non_snake_case)]
    fn forward_dynamics<'py>(
        &self,
        py: Python<'py>,
        theta: &Bound<'py, PyAny>,
        thetadot: &Bound<'py, PyAny>,
        tau: Option<&Bound<'py, PyAny>>,
        phase: &str,
        T: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Pair<'py>> {
        let th = vec5("theta", theta)?;
        let thd = vec5("thetadot", thetadot)?;
        let torque = Self::torque(tau, T)?;
        let ph = phase_arg(phase)?;
        let mut data = BipedData::new(&self.inner);
        let acc = self
            .inner
            .forward_dynamics(&mut data, ph, &th, &thd, &torque)
            .map_err(|e| dyn_err("forward_dynamics", e))?;
        Ok((arr_vec5(py, &acc), arr_vec2(py, &data.lambda)))
    }

    /// Inverse dynamics. ``phase="ssp"``: the generalized torque
    /// T = D θ̈ + H + G; returns ``(T, zeros(2))``. ``phase="dsp"``: the
    /// minimum-norm *actuator* torque τ and the rear-foot force λ with
    /// Rᵀ τ + Jᵀ λ = D θ̈ + H + G; returns ``(tau, lam)``.
    #[pyo3(signature = (theta, thetadot, thetaddot, phase = "ssp"))]
    fn inverse_dynamics<'py>(
        &self,
        py: Python<'py>,
        theta: &Bound<'py, PyAny>,
        thetadot: &Bound<'py, PyAny>,
        thetaddot: &Bound<'py, PyAny>,
        phase: &str,
    ) -> PyResult<Pair<'py>> {
        let th = vec5("theta", theta)?;
        let thd = vec5("thetadot", thetadot)?;
        let thdd = vec5("thetaddot", thetaddot)?;
        let (t, lam) = match phase_arg(phase)? {
            Phase::Ssp => (
                self.inner.inverse_dynamics_ssp(&th, &thd, &thdd),
                Vec2::zeros(),
            ),
            Phase::Dsp => self.inner.inverse_dynamics_dsp_min_norm(&th, &thd, &thdd),
        };
        Ok((arr_vec5(py, &t), arr_vec2(py, &lam)))
    }

    /// Plastic impact of the swing tip (spec Section 9), old labels:
    /// ``(thetadot_plus, impulse)`` with J θ̇⁺ = 0 and the impulse Λ (x, y) [N s].
    fn impact<'py>(
        &self,
        py: Python<'py>,
        theta: &Bound<'py, PyAny>,
        thetadot_minus: &Bound<'py, PyAny>,
    ) -> PyResult<Pair<'py>> {
        let th = vec5("theta", theta)?;
        let thd = vec5("thetadot_minus", thetadot_minus)?;
        let mut data = BipedData::new(&self.inner);
        let r = self
            .inner
            .impact(&mut data, &th, &thd)
            .map_err(|e| dyn_err("impact", e))?;
        Ok((arr_vec5(py, &r.thetadot_plus), arr_vec2(py, &r.impulse)))
    }

    /// Stance-foot ground reaction in SSP, F = M (p̈_com + g ŷ) (2) [N].
    fn ssp_ground_reaction<'py>(
        &self,
        py: Python<'py>,
        theta: &Bound<'py, PyAny>,
        thetadot: &Bound<'py, PyAny>,
        thetaddot: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let th = vec5("theta", theta)?;
        let thd = vec5("thetadot", thetadot)?;
        let thdd = vec5("thetaddot", thetaddot)?;
        Ok(arr_vec2(
            py,
            &self.inner.ssp_ground_reaction(&th, &thd, &thdd),
        ))
    }

    fn __repr__(&self) -> String {
        let p = self.inner.params();
        format!(
            "Model(total_mass={:?}, shank={:?}, thigh={:?}, trunk={:?}, gravity={:?})",
            self.inner.total_mass, p.shank, p.thigh, p.trunk, p.gravity
        )
    }
}

// ------------------------------------------------------------------- Scenario

/// A scenario: nominal model, plant, initial state, gait, controller,
/// observer, time stepping (walker-sim's ``Scenario``), validated on load.
///
/// ``Scenario.load(path)`` reads RON (``.ron``) or JSON (``.json``: a
/// scenario object shaped like ``to_dict()``, or a run's ``run.json``).
/// ``to_dict()`` gives every field; ``Scenario.from_dict(d)`` takes one
/// back (so a copy can be changed in Python). Errors are ``ScenarioError``
/// naming the file and the field.
#[pyclass(name = "Scenario", module = "biped_nmpc", frozen)]
#[derive(Clone)]
pub struct PyScenario {
    inner: Scenario,
    origin: String,
}

fn scenario_err(e: walker_sim::ScenarioError) -> PyErr {
    ScenarioError::new_err(e.to_string())
}

impl PyScenario {
    fn from_value(value: &Bound<'_, PyAny>, origin: &str) -> PyResult<Self> {
        // a run's run.json carries the scenario as RON text too: exact
        if let Ok(d) = value.cast::<PyDict>() {
            if let Some(ron_text) = d.get_item("scenario_ron")? {
                let text: String = ron_text.extract().map_err(|_| {
                    ScenarioError::new_err(format!("{origin}: `scenario_ron` is not a string"))
                })?;
                return Self::from_ron(&text, origin);
            }
        } else {
            return Err(ScenarioError::new_err(format!(
                "{origin}: a scenario must be a JSON object (a dict)"
            )));
        }
        let inner: Scenario = pythonize::depythonize(value)
            .map_err(|e| ScenarioError::new_err(format!("{origin}: {e}")))?;
        inner.validate(origin).map_err(scenario_err)?;
        Ok(Self {
            inner,
            origin: origin.to_string(),
        })
    }
}

#[pymethods]
impl PyScenario {
    /// Load a scenario file: RON (``.ron``, the project's format) or JSON
    /// (``.json``: a scenario object, or a ``run.json`` written by
    /// ``cargo xtask walk``). Raises FileNotFoundError for a missing file and
    /// ScenarioError (file and field named) for an invalid one.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(&path).map_err(|e| {
            let msg = format!("path: cannot read scenario {shown}: {e}");
            if e.kind() == std::io::ErrorKind::NotFound {
                PyFileNotFoundError::new_err(msg)
            } else {
                PyOSError::new_err(msg)
            }
        })?;
        if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"))
        {
            // Python's json parses floats exactly (correctly rounded)
            let value = py
                .import("json")?
                .call_method1("loads", (text,))
                .map_err(|e| ScenarioError::new_err(format!("{shown}: not valid JSON: {e}")))?;
            Self::from_value(&value, &shown)
        } else {
            Self::from_ron(&text, &shown)
        }
    }

    /// Parse and validate RON text; ``origin`` names it in errors.
    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>"))]
    fn from_ron(text: &str, origin: &str) -> PyResult<Self> {
        let inner = Scenario::from_ron(text, origin).map_err(scenario_err)?;
        Ok(Self {
            inner,
            origin: origin.to_string(),
        })
    }

    /// Parse and validate JSON text (a scenario object or a run.json).
    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>"))]
    fn from_json(py: Python<'_>, text: &str, origin: &str) -> PyResult<Self> {
        let value = py
            .import("json")?
            .call_method1("loads", (text,))
            .map_err(|e| ScenarioError::new_err(format!("{origin}: not valid JSON: {e}")))?;
        Self::from_value(&value, origin)
    }

    /// Build and validate a scenario from a dict shaped like ``to_dict()``.
    #[staticmethod]
    #[pyo3(signature = (d, origin = "<dict>"))]
    fn from_dict(d: &Bound<'_, PyAny>, origin: &str) -> PyResult<Self> {
        Self::from_value(d, origin)
    }

    /// Every field as nested dicts, lists and numbers (enums as
    /// ``{"Variant": {...}}`` or ``"Variant"``).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.inner)
    }

    /// The scenario as pretty RON (what ``cargo xtask walk`` reads).
    fn to_ron(&self) -> String {
        self.inner.to_ron()
    }

    /// The scenario as JSON text (``Scenario.from_json`` reads it back).
    fn to_json(&self, py: Python<'_>) -> PyResult<String> {
        let d = self.to_dict(py)?;
        py.import("json")?
            .call_method1("dumps", (d,))?
            .extract::<String>()
    }

    /// Where it was loaded from (the file name, or ``<string>``/``<dict>``).
    #[getter]
    fn origin(&self) -> &str {
        &self.origin
    }

    /// Short name.
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }

    /// What the scenario shows.
    #[getter]
    fn description(&self) -> &str {
        &self.inner.description
    }

    /// Seed recorded with the run.
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed
    }

    /// The nominal model parameters (the controller's) as a dict.
    #[getter]
    fn model<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.inner.model)
    }

    /// The plant's (true) parameters, nominal times mismatch, as a dict.
    #[getter]
    fn plant_params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.inner.plant_params())
    }

    /// A top-level field (``"gait"``, ``"controller"``, ...) as a dict.
    fn __getitem__<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Bound<'py, PyAny>> {
        let d = self.to_dict(py)?;
        d.get_item(key).map_err(|_| {
            pyo3::exceptions::PyKeyError::new_err(format!("key: a scenario has no field {key:?}"))
        })
    }

    /// The top-level field names.
    fn keys<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let d = self.to_dict(py)?;
        d.call_method0("keys")
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyScenario>()
            .is_ok_and(|o| o.get().inner == self.inner)
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario(name={:?}, origin={:?}, steps={})",
            self.inner.name, self.origin, self.inner.gait.steps
        )
    }
}

// ------------------------------------------------------------------- simulate

/// The backend of `cargo xtask walk --backend NAME` (default settings), or
/// `None` when the scenario already uses that backend (its settings kept).
fn backend_option(sc: &Scenario, name: &str) -> PyResult<Option<nmpc_core::BackendSettings>> {
    use nmpc_core::{BackendSettings, SlsqpSettings, SqpMode, SqpSettings};
    if sc.controller.solver.name() == name {
        return Ok(None);
    }
    let rti = SqpSettings {
        mode: SqpMode::RealTimeIteration,
        ..SqpSettings::default()
    };
    Ok(Some(match name {
        "sqp" => BackendSettings::Sqp(SqpSettings::default()),
        "sqp-rti" => BackendSettings::Sqp(rti),
        "riccati" => BackendSettings::Riccati(SqpSettings::default()),
        "riccati-rti" => BackendSettings::Riccati(rti),
        "slsqp" => BackendSettings::Slsqp(SlsqpSettings::default()),
        other => {
            return Err(PyValueError::new_err(format!(
                "backend: unknown backend {other:?} (expected sqp, sqp-rti, riccati, riccati-rti or slsqp)"
            )))
        }
    }))
}

/// The log of a run as columns named as in `cargo xtask walk`'s log.csv.
fn log_columns<'py>(py: Python<'py>, r: &RunResult) -> PyResult<Bound<'py, PyDict>> {
    let rows = &r.rows;
    let d = PyDict::new(py);
    let f =
        |get: &dyn Fn(&walker_sim::LogRow) -> f64| -> Vec<f64> { rows.iter().map(get).collect() };
    d.set_item("t", PyArray1::from_vec(py, f(&|r| r.t)))?;
    d.set_item(
        "phase",
        PyList::new(py, rows.iter().map(|r| r.phase.to_string()))?,
    )?;
    d.set_item(
        "step",
        PyArray1::from_vec(py, rows.iter().map(|r| r.step as i64).collect()),
    )?;
    type Block = fn(&walker_sim::LogRow) -> &[f64; 5];
    let blocks: [(&str, Block); 8] = [
        ("theta", |r| &r.theta),
        ("thetadot", |r| &r.thetadot),
        ("theta_ref", |r| &r.theta_ref),
        ("theta_ref_nominal", |r| &r.theta_ref_nominal),
        ("tau", |r| &r.tau),
        ("tau_nmpc", |r| &r.tau_nmpc),
        ("td_true", |r| &r.td_true),
        ("td_hat", |r| &r.td_hat),
    ];
    for (name, get) in blocks {
        for k in 0..5 {
            d.set_item(
                format!("{name}{}", k + 1),
                PyArray1::from_vec(py, f(&|r| get(r)[k])),
            )?;
        }
    }
    type Scalar = fn(&walker_sim::LogRow) -> f64;
    let scalars: [(&str, Scalar); 12] = [
        ("hip_x", |r| r.hip[0]),
        ("hip_y", |r| r.hip[1]),
        ("tip_x", |r| r.tip[0]),
        ("tip_y", |r| r.tip[1]),
        ("stance_foot_x", |r| r.stance_foot_x),
        ("solve_ms", |r| r.solve_ms),
        ("prep_ms", |r| r.prep_ms),
        ("linearize_ms", |r| r.linearize_ms),
        ("qp_ms", |r| r.qp_ms),
        ("line_search_ms", |r| r.line_search_ms),
        ("observer_ms", |r| r.observer_ms),
        ("max_slack", |r| r.max_slack),
    ];
    for (name, get) in scalars {
        d.set_item(name, PyArray1::from_vec(py, f(&|r| get(r))))?;
    }
    d.set_item(
        "status",
        PyList::new(py, rows.iter().map(|r| r.status.to_string()))?,
    )?;
    d.set_item(
        "iterations",
        PyArray1::from_vec(py, rows.iter().map(|r| r.iterations as i64).collect()),
    )?;
    d.set_item(
        "warm",
        PyArray1::from_vec(py, rows.iter().map(|r| r.warm).collect()),
    )?;
    d.set_item(
        "fallback",
        PyArray1::from_vec(py, rows.iter().map(|r| r.fallback).collect()),
    )?;
    // what the law saw, after every other column (only with a sensors section)
    type Measured = fn(&walker_sim::LogRow) -> Option<&[f64; 5]>;
    let measured: [(&str, Measured); 2] = [
        ("theta_meas", |r| r.theta_meas.as_ref()),
        ("thetadot_meas", |r| r.thetadot_meas.as_ref()),
    ];
    if rows.first().is_some_and(|r| r.theta_meas.is_some()) {
        for (name, get) in measured {
            for k in 0..5 {
                d.set_item(
                    format!("{name}{}", k + 1),
                    PyArray1::from_vec(py, f(&|r| get(r).map_or(f64::NAN, |a| a[k]))),
                )?;
            }
        }
    }
    Ok(d)
}

fn event_columns<'py>(py: Python<'py>, r: &RunResult) -> PyResult<Bound<'py, PyDict>> {
    let ev = &r.events;
    let d = PyDict::new(py);
    d.set_item(
        "t",
        PyArray1::from_vec(py, ev.iter().map(|e| e.t).collect()),
    )?;
    d.set_item(
        "step",
        PyArray1::from_vec(py, ev.iter().map(|e| e.step as i64).collect()),
    )?;
    d.set_item(
        "kind",
        PyList::new(py, ev.iter().map(|e| e.kind.to_string()))?,
    )?;
    d.set_item(
        "detail",
        PyList::new(py, ev.iter().map(|e| e.detail.clone()))?,
    )?;
    Ok(d)
}

/// Run a scenario in closed loop (walker-sim's ``Simulation``), with the GIL
/// released; the native half of ``biped_nmpc.simulate``.
///
/// Returns ``(log, events, summary, failures)``: ``log`` and ``events`` as
/// dicts of columns (numpy arrays; ``phase``, ``status``, ``kind`` and
/// ``detail`` as lists of str) named as in log.csv and events.csv,
/// ``summary`` as in summary.json, ``failures`` a list of dicts
/// ``{t, step, status, ocp_json}`` (the exact problem of each failed tick).
/// ``backend``, ``ndo`` and ``horizon=(np, nc)`` override the scenario as
/// ``cargo xtask walk --backend/--ndo`` do.
#[pyfunction]
#[pyo3(signature = (scenario, *, backend = None, ndo = None, horizon = None))]
fn simulate<'py>(
    py: Python<'py>,
    scenario: PyRef<'py, PyScenario>,
    backend: Option<&str>,
    ndo: Option<bool>,
    horizon: Option<(usize, usize)>,
) -> PyResult<SimOutput<'py>> {
    let sc = scenario.inner.clone();
    drop(scenario);
    let mut opts = RunOptions::default();
    if let Some(b) = backend {
        opts.backend = backend_option(&sc, b)?;
    }
    opts.ndo = ndo;
    if let Some((np, nc)) = horizon {
        if nc == 0 || np < nc {
            return Err(PyValueError::new_err(format!(
                "horizon: expected (np, nc) with np >= nc >= 1, got ({np}, {nc})"
            )));
        }
        opts.horizon = Some((np, nc));
    }
    let result: Result<RunResult, PyErr> = py.detach(move || {
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            Simulation::new(&sc, &opts).map(|sim| sim.run(|_, _| {}))
        }))
        .map_err(|p| {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            SimulationError::new_err(format!("internal error (panic) in the simulation: {msg}"))
        })?
        .map_err(|e| match e {
            walker_sim::SimError::Scenario(s) => scenario_err(s),
            other => SimulationError::new_err(other.to_string()),
        })
    });
    let r = result?;
    let log = log_columns(py, &r)?;
    let events = event_columns(py, &r)?;
    let summary = to_py(py, &r.summary)?;
    let failures = PyList::empty(py);
    for f in &r.failures {
        let d = PyDict::new(py);
        d.set_item("t", f.t)?;
        d.set_item("step", f.step)?;
        d.set_item("status", f.status.to_string())?;
        d.set_item(
            "ocp_json",
            serde_json::to_string(&f.instance)
                .map_err(|e| BipedError::new_err(format!("OCP instance: {e}")))?,
        )?;
        failures.append(d)?;
    }
    Ok((log, events, summary, failures))
}

// ------------------------------------------------------------- free functions

/// Relative (actuator) angles q = R θ: ankle, stance knee, stance hip, swing hip, swing knee.
#[pyfunction]
fn relative_angles<'py>(
    py: Python<'py>,
    theta: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    Ok(arr_vec5(
        py,
        &biped_model::relative_angles(&vec5("theta", theta)?),
    ))
}

/// Generalized torque from actuator torques, T = Rᵀ τ.
#[pyfunction]
fn actuator_to_generalized<'py>(
    py: Python<'py>,
    tau: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    Ok(arr_vec5(
        py,
        &biped_model::actuator_to_generalized(&vec5("tau", tau)?),
    ))
}

/// Actuator torques from a generalized torque, τ = R⁻ᵀ T.
#[pyfunction]
#[allow(non_snake_case)]
fn generalized_to_actuator<'py>(
    py: Python<'py>,
    T: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    Ok(arr_vec5(
        py,
        &biped_model::generalized_to_actuator(&vec5("T", T)?),
    ))
}

/// The leg-switch relabelling T_switch θ (spec Section 10).
#[pyfunction]
fn switch_vector<'py>(
    py: Python<'py>,
    v: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    Ok(arr_vec5(py, &biped_model::switch_vector(&vec5("v", v)?)))
}

/// The matrix R of q = R θ (5×5).
#[pyfunction]
fn r_matrix(py: Python<'_>) -> Bound<'_, PyArray2<f64>> {
    arr_mat5(py, &biped_model::r_matrix())
}

/// The leg-switch matrix T_switch (5×5, symmetric, its own inverse).
#[pyfunction]
fn t_switch(py: Python<'_>) -> Bound<'_, PyArray2<f64>> {
    arr_mat5(py, &biped_model::t_switch())
}

/// The seed's initial condition (θ [rad], θ̇ [rad/s]) of spec Section 14.
#[pyfunction]
fn seed_initial_state(py: Python<'_>) -> (Bound<'_, PyArray1<f64>>, Bound<'_, PyArray1<f64>>) {
    let (th, thd) = biped_model::seed_initial_state();
    (arr_vec5(py, &th), arr_vec5(py, &thd))
}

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
    m.add_class::<PyModel>()?;
    m.add_class::<PyScenario>()?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(relative_angles, m)?)?;
    m.add_function(wrap_pyfunction!(actuator_to_generalized, m)?)?;
    m.add_function(wrap_pyfunction!(generalized_to_actuator, m)?)?;
    m.add_function(wrap_pyfunction!(switch_vector, m)?)?;
    m.add_function(wrap_pyfunction!(r_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(t_switch, m)?)?;
    m.add_function(wrap_pyfunction!(seed_initial_state, m)?)?;
    Ok(())
}
