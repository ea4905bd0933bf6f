//! `biped_nmpc.Model`: the rigid-body model at given states.

use biped_model::{BipedData, BipedModel, ModelParams, Phase, Vec2, Vec5};
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{arr1, arr_mat25, arr_mat5, arr_vec2, arr_vec5, phase_arg, to_py, vec5, Pair};
use crate::errors::dyn_err;
use crate::scenario::PyScenario;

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
