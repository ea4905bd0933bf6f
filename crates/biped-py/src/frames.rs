//! The robot's fixed frame and the spec's labels (`biped_control::frames`):
//! the exact conversions, as free functions.
//!
//! ```text
//! link pitches a = [trunk, left_thigh, left_shank, right_thigh, right_shank]
//! joint angles   = [trunk, left_hip, left_knee, right_hip, right_knee],
//!                  hip = a_trunk − a_thigh, knee = a_shank − a_thigh (flexion +)
//! θ = ( a_shank,S, a_thigh,S, a_trunk, −a_thigh,W, −a_shank,W )          stance leg S
//! τ = ( τ_ankle,S, τ_knee,S, −τ_hip,S, τ_hip,W, τ_knee,W ),  τ_ankle,W = 0
//! ```

use biped_control::{JointAngles, JointTorques, LinkAngles};
use numpy::PyArray1;
use pyo3::prelude::*;

use crate::controller::{leg_arg, six, v5};
use crate::convert::{arr_vec5, vec5};

fn arr5(v: &Bound<'_, PyAny>, name: &str) -> PyResult<[f64; 5]> {
    let x = vec5(name, v)?;
    Ok(std::array::from_fn(|k| x[k]))
}

/// Link pitches ``[trunk, left_thigh, left_shank, right_thigh, right_shank]``
/// from the trunk pitch and joint angles ``[trunk, left_hip, left_knee,
/// right_hip, right_knee]`` (angles or rates).
#[pyfunction]
pub(crate) fn joints_to_links<'py>(
    py: Python<'py>,
    joints: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let a = JointAngles::from_array(arr5(joints, "joints")?).to_links();
    Ok(PyArray1::from_slice(py, &a.to_array()))
}

/// The trunk pitch and joint angles from link pitches (the inverse of
/// :func:`joints_to_links`).
#[pyfunction]
pub(crate) fn links_to_joints<'py>(
    py: Python<'py>,
    links: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let j = LinkAngles::from_array(arr5(links, "links")?).to_joints();
    Ok(PyArray1::from_slice(py, &j.to_array()))
}

/// The spec's absolute angles θ (convention B) of link pitches when
/// ``stance`` (``"left"``/``"right"``) is the stance leg (angles or rates).
#[pyfunction]
pub(crate) fn links_to_labels<'py>(
    py: Python<'py>,
    links: &Bound<'py, PyAny>,
    stance: &str,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let leg = leg_arg("stance", stance)?;
    let th = LinkAngles::from_array(arr5(links, "links")?).to_labels(leg);
    Ok(arr_vec5(py, &th))
}

/// Link pitches from the spec's θ (the inverse of :func:`links_to_labels`).
#[pyfunction]
pub(crate) fn labels_to_links<'py>(
    py: Python<'py>,
    theta: &Bound<'py, PyAny>,
    stance: &str,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let leg = leg_arg("stance", stance)?;
    let a = LinkAngles::from_labels(&vec5("theta", theta)?, leg);
    Ok(PyArray1::from_slice(py, &a.to_array()))
}

/// Joint torques ``[left_hip, left_knee, left_ankle, right_hip, right_knee,
/// right_ankle]`` of the spec's actuator torques τ with ``stance`` the
/// stance leg (the other ankle 0).
#[pyfunction]
pub(crate) fn labels_to_torques<'py>(
    py: Python<'py>,
    tau: &Bound<'py, PyAny>,
    stance: &str,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let leg = leg_arg("stance", stance)?;
    let t = JointTorques::from_labels(&v5(arr5(tau, "tau")?), leg);
    Ok(PyArray1::from_slice(py, &t.to_array()))
}

/// The spec's τ of joint torques (the non-stance ankle is not part of τ).
#[pyfunction]
pub(crate) fn torques_to_labels<'py>(
    py: Python<'py>,
    torques: &Bound<'py, PyAny>,
    stance: &str,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let leg = leg_arg("stance", stance)?;
    Ok(arr_vec5(py, &six("torques", torques)?.to_labels(leg)))
}
