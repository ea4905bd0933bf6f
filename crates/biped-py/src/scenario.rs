//! `biped_nmpc.Scenario`: scenario files (RON, JSON), validated.

use pyo3::exceptions::{PyFileNotFoundError, PyOSError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use walker_sim::Scenario;

use crate::convert::to_py;
use crate::errors::{scenario_err, ScenarioError};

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
    pub(crate) inner: Scenario,
    origin: String,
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
