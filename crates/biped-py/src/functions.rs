//! Free functions: the maps between angle and torque conventions, the leg
//! switch, the seed's initial condition.

use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;

use crate::convert::{arr_mat5, arr_vec5, vec5};

/// Relative (actuator) angles q = R θ: ankle, stance knee, stance hip, swing hip, swing knee.
#[pyfunction]
pub(crate) fn relative_angles<'py>(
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
pub(crate) fn actuator_to_generalized<'py>(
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
pub(crate) fn generalized_to_actuator<'py>(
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
pub(crate) fn switch_vector<'py>(
    py: Python<'py>,
    v: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    Ok(arr_vec5(py, &biped_model::switch_vector(&vec5("v", v)?)))
}

/// The matrix R of q = R θ (5×5).
#[pyfunction]
pub(crate) fn r_matrix(py: Python<'_>) -> Bound<'_, PyArray2<f64>> {
    arr_mat5(py, &biped_model::r_matrix())
}

/// The leg-switch matrix T_switch (5×5, symmetric, its own inverse).
#[pyfunction]
pub(crate) fn t_switch(py: Python<'_>) -> Bound<'_, PyArray2<f64>> {
    arr_mat5(py, &biped_model::t_switch())
}

/// The seed's initial condition (θ [rad], θ̇ [rad/s]) of spec Section 14.
#[pyfunction]
pub(crate) fn seed_initial_state(
    py: Python<'_>,
) -> (Bound<'_, PyArray1<f64>>, Bound<'_, PyArray1<f64>>) {
    let (th, thd) = biped_model::seed_initial_state();
    (arr_vec5(py, &th), arr_vec5(py, &thd))
}
