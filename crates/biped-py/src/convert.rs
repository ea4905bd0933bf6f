//! Arguments in (numpy arrays, sequences) and results out (numpy arrays,
//! dicts): the checks that name a bad argument.

use biped_model::{Mat25, Mat5, Phase, Vec2, Vec5};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::buffer::PyBuffer;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::errors::BipedError;

/// The numbers of a 1-D argument (a numpy array, list or tuple).
pub(crate) fn floats(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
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
pub(crate) fn vec5(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec5> {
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

pub(crate) fn phase_arg(phase: &str) -> PyResult<Phase> {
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
pub(crate) type Pair<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

pub(crate) fn arr1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

pub(crate) fn arr_mat5<'py>(py: Python<'py>, m: &Mat5) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((5, 5), |(i, j)| m[(i, j)]).into_pyarray(py)
}

pub(crate) fn arr_mat25<'py>(py: Python<'py>, m: &Mat25) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((2, 5), |(i, j)| m[(i, j)]).into_pyarray(py)
}

pub(crate) fn arr_vec2<'py>(py: Python<'py>, v: &Vec2) -> Bound<'py, PyArray1<f64>> {
    arr1(py, v.as_slice())
}

pub(crate) fn arr_vec5<'py>(py: Python<'py>, v: &Vec5) -> Bound<'py, PyArray1<f64>> {
    arr1(py, v.as_slice())
}

/// A serializable value as Python dicts, lists and numbers, as its JSON form
/// would be (fixed-size arrays as lists, NaN as None) but without text in
/// between: the floats are the same bits.
pub(crate) fn to_py<'py, T: serde::Serialize>(
    py: Python<'py>,
    v: &T,
) -> PyResult<Bound<'py, PyAny>> {
    let value =
        serde_json::to_value(v).map_err(|e| BipedError::new_err(format!("conversion: {e}")))?;
    pythonize::pythonize(py, &value).map_err(|e| BipedError::new_err(format!("conversion: {e}")))
}
