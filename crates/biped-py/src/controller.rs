//! `biped_nmpc.BipedController`: the whole walking controller (NMPC,
//! observer and its compensation, saturation, phase machine, leg switch,
//! re-phasing) behind a robot's interface, one call per sensor sample:
//!
//! ```text
//! torques, diag = ctrl.step(t, q, qdot, (left_down, right_down))
//!     q, qdot: link pitches [trunk, left_thigh, left_shank, right_thigh, right_shank]
//!              (or joint angles [trunk, left_hip, left_knee, right_hip, right_knee]
//!               with angles="joints"), pitch about the robot's left axis,
//!              positive when a link's upper end is ahead (biped_control::frames)
//!     torques: [left_hip, left_knee, left_ankle, right_hip, right_knee, right_ankle],
//!              each conjugate to its joint angle; τ = sat(τ_NMPC − R⁻ᵀ T̂_d)
//! ```
//!
//! The Rust work of a call (`BipedController::step`: sense, the NMPC tick
//! when due, the command) runs with the GIL released.

use biped_control::{
    BipedController, Contact, ControllerEvent, JointAngles, JointState, JointTorques, Leg,
    LiftoffRule, LinkAngles, Output, PlantFacts, Sample,
};
use biped_model::{BipedModel, Phase, Vec5};
use numpy::PyArray1;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use walker_sim::Scenario;

use crate::convert::{arr_vec5, floats, phase_arg};
use crate::errors::{no_panic, scenario_err, SimulationError};
use crate::scenario::PyScenario;
use crate::simulate::run_options;

/// How `q` and `qdot` are given.
#[derive(Clone, Copy, PartialEq, Eq)]
enum AngleInput {
    /// Link pitches `[trunk, left_thigh, left_shank, right_thigh, right_shank]`.
    Links,
    /// Trunk pitch and joint angles `[trunk, left_hip, left_knee, right_hip, right_knee]`.
    Joints,
}

pub(crate) fn leg_arg(name: &str, s: &str) -> PyResult<Leg> {
    match s.to_ascii_lowercase().as_str() {
        "left" => Ok(Leg::Left),
        "right" => Ok(Leg::Right),
        _ => Err(PyValueError::new_err(format!(
            "{name}: expected 'left' or 'right', got {s:?}"
        ))),
    }
}

fn phase_name(p: Phase) -> &'static str {
    match p {
        Phase::Ssp => "ssp",
        Phase::Dsp => "dsp",
    }
}

/// A 5-vector argument; non-finite values pass only when `allow_nonfinite`.
fn five(name: &str, obj: &Bound<'_, PyAny>, allow_nonfinite: bool) -> PyResult<[f64; 5]> {
    let v = floats(name, obj)?;
    if v.len() != 5 {
        return Err(PyValueError::new_err(format!(
            "{name}: expected 5 numbers, got {}",
            v.len()
        )));
    }
    if let Some(k) = v
        .iter()
        .position(|x| !x.is_finite())
        .filter(|_| !allow_nonfinite)
    {
        return Err(PyValueError::new_err(format!(
            "{name}[{k}] is not a finite number ({})",
            v[k]
        )));
    }
    Ok(std::array::from_fn(|k| v[k]))
}

/// A 6-vector of joint torques `[left_hip, left_knee, left_ankle, right_hip, right_knee, right_ankle]`.
pub(crate) fn six(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<JointTorques> {
    let v = floats(name, obj)?;
    if v.len() != 6 {
        return Err(PyValueError::new_err(format!(
            "{name}: expected 6 joint torques [left_hip, left_knee, left_ankle, right_hip, right_knee, right_ankle], got {} numbers",
            v.len()
        )));
    }
    if let Some(k) = v.iter().position(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}[{k}] is not a finite number ({})",
            v[k]
        )));
    }
    Ok(JointTorques::from_array(std::array::from_fn(|k| v[k])))
}

/// The contact flags: `(left, right)` (two bools) or `{"left": .., "right": ..}`.
fn contact_arg(obj: &Bound<'_, PyAny>) -> PyResult<Contact> {
    let bad = || {
        PyTypeError::new_err(
            "contacts: expected (left, right) as two bools, or a dict {'left': bool, 'right': bool}",
        )
    };
    if let Ok(d) = obj.cast::<PyDict>() {
        let get = |k: &str| -> PyResult<bool> {
            d.get_item(k)?
                .ok_or_else(bad)?
                .extract::<bool>()
                .map_err(|_| bad())
        };
        return Ok(Contact {
            left: get("left")?,
            right: get("right")?,
        });
    }
    let (left, right): (bool, bool) = obj.extract().map_err(|_| bad())?;
    Ok(Contact { left, right })
}

/// The controller of a scenario as walker-sim builds it (`controller_for`):
/// nominal model, the reference gait from the initial state with its rates
/// projected onto the rear-foot constraint (plant model, spec Section 14),
/// `controller_settings` (NMPC, observer, periods); the sample period and
/// the first stance leg may differ here.
fn build(
    sc: &Scenario,
    sample_period: Option<f64>,
    initial_stance: Leg,
    liftoff: LiftoffRule,
) -> PyResult<BipedController> {
    let setup = |e: &dyn std::fmt::Display| SimulationError::new_err(e.to_string());
    let nominal = BipedModel::new(sc.model).map_err(|e| setup(&e))?;
    let truth = BipedModel::new(sc.plant_params()).map_err(|e| setup(&e))?;
    let th0 = sc.initial_state.theta();
    let v0 = traj_gen::project_dsp_velocity(&truth, &th0, &sc.initial_state.thetadot());
    let mut init = sc.initial_state;
    init.thetadot = std::array::from_fn(|k| v0[k]);
    let reference = traj_gen::Reference::new(&nominal, &sc.gait, &init).map_err(|e| setup(&e))?;
    // walker-sim's settings of the scenario's controller (as `controller_for`),
    // with this call's sample period and first stance leg
    let mut settings = walker_sim::controller_settings(sc);
    if let Some(ts) = sample_period {
        settings.sample_period = ts;
    }
    settings.initial_stance = initial_stance;
    settings.liftoff = liftoff;
    BipedController::new(nominal, &settings, reference).map_err(|e| match e {
        biped_control::BuildError::SamplePeriod { .. } => {
            PyValueError::new_err(format!("sample_period: {e}"))
        }
        other => setup(&other),
    })
}

/// The NMPC-NDO walking controller of a scenario, for any simulator or
/// robot: ``step(t, q, qdot, contacts)`` once per sensor sample (period
/// ``sample_period``, default the scenario's sensor period) returns the
/// joint torques and a diagnostics dict. See docs/python.md for the frame.
///
/// ``q``, ``qdot``: link pitches ``[trunk, left_thigh, left_shank,
/// right_thigh, right_shank]`` [rad, rad/s] (``angles="links"``), or the
/// trunk pitch and joint angles ``[trunk, left_hip, left_knee, right_hip,
/// right_knee]`` (``angles="joints"``; ``hip = a_trunk − a_thigh``,
/// ``knee = a_shank − a_thigh``). ``contacts``: ``(left_down,
/// right_down)``. Returns ``(torques, diag)`` with ``torques`` =
/// ``[left_hip, left_knee, left_ankle, right_hip, right_knee,
/// right_ankle]`` [N m] (the non-stance ankle is 0: point feet).
///
/// Not shared between threads (``unsendable``: the controller is `Send`
/// but not `Sync`); use it from the thread that made it. ``step`` releases
/// the GIL while the controller runs.
#[pyclass(name = "BipedController", module = "biped_nmpc", unsendable)]
pub struct PyBipedController {
    inner: BipedController,
    angles: AngleInput,
    allow_nonfinite: bool,
    last_t: f64,
    iterations: usize,
}

/// The Rust side of one `step` call, timed.
struct Stepped {
    out: Output,
    step_time_s: f64,
}

impl PyBipedController {
    fn joint_state(&self, q: [f64; 5], qdot: [f64; 5]) -> JointState {
        match self.angles {
            AngleInput::Links => JointState {
                angles: LinkAngles::from_array(q),
                rates: LinkAngles::from_array(qdot),
            },
            AngleInput::Joints => {
                JointState::from_joints(&JointAngles::from_array(q), &JointAngles::from_array(qdot))
            }
        }
    }

    fn facts(
        &self,
        applied: Option<&Bound<'_, PyAny>>,
        phase: Option<&str>,
    ) -> PyResult<PlantFacts> {
        Ok(PlantFacts {
            applied: applied.map(|a| six("applied", a)).transpose()?,
            integrated_phase: phase.map(phase_arg).transpose()?,
            touchdown: None,
        })
    }

    /// The diagnostics dict of one output.
    fn diagnostics<'py>(&self, py: Python<'py>, s: &Stepped) -> PyResult<Bound<'py, PyDict>> {
        let o = &s.out;
        let dg = &o.diagnostics;
        let d = PyDict::new(py);
        d.set_item("t", dg.t)?;
        d.set_item("step", dg.step)?;
        d.set_item("stance", dg.stance.as_str())?;
        d.set_item("phase", phase_name(dg.phase))?;
        d.set_item("ticked", o.tick.is_some())?;
        d.set_item("status", dg.status.as_str())?;
        d.set_item("fallback", dg.fallback)?;
        d.set_item("iterations", self.iterations)?;
        d.set_item("saturated", o.saturated)?;
        d.set_item("liftoff_at", dg.liftoff_at)?;
        d.set_item("solve_time_s", dg.solve_time_s)?;
        d.set_item("preparation_time_s", dg.preparation_time_s)?;
        d.set_item("tick_time_s", dg.tick_time_s)?;
        d.set_item("step_time_s", s.step_time_s)?;
        d.set_item("tau", arr_vec5(py, &o.tau))?;
        d.set_item("tau_nmpc", arr_vec5(py, &dg.tau_nmpc))?;
        d.set_item("td_hat", arr_vec5(py, &dg.td_hat))?;
        d.set_item(
            "compensation",
            PyArray1::from_slice(py, &dg.compensation.to_array()),
        )?;
        let input = self.inner.tick_input();
        d.set_item("theta", PyArray1::from_slice(py, &input.x0.as_slice()[..5]))?;
        d.set_item(
            "thetadot",
            PyArray1::from_slice(py, &input.x0.as_slice()[5..]),
        )?;
        d.set_item("events", events(py, &o.events)?)?;
        Ok(d)
    }
}

/// The events of a call as dicts `{kind, t, text}`.
fn events<'py>(py: Python<'py>, ev: &[ControllerEvent]) -> PyResult<Bound<'py, PyList>> {
    let l = PyList::empty(py);
    for e in ev {
        let d = PyDict::new(py);
        d.set_item("kind", e.kind())?;
        d.set_item("text", e.to_string())?;
        l.append(d)?;
    }
    Ok(l)
}

#[pymethods]
impl PyBipedController {
    /// Build the controller of ``scenario`` (its nominal model, gait,
    /// NMPC, observer, control period). ``ndo``, ``backend`` and
    /// ``horizon=(np, nc)`` override the scenario as in :func:`simulate`;
    /// ``sample_period`` [s] is the period of the ``step`` calls (default
    /// the scenario's sensor period; it must divide the control period);
    /// ``angles`` is ``"links"`` or ``"joints"``; ``initial_stance`` the
    /// leg standing at step 0 (``"left"``: legs 1–2 of the spec). With
    /// ``allow_nonfinite=True`` a NaN in ``q``/``qdot`` is passed to the
    /// controller, which holds its last torque (event ``bad_measurement``)
    /// instead of raising ValueError. ``liftoff`` says what ends a double
    /// support: ``"scheduled"`` (the rear flag clearing or the scheduled
    /// end, whichever comes first; walker-sim's rigid feet) or
    /// ``"rear_flag"`` (only the rear foot seen off the ground: soft or
    /// flat feet that still carry load at the scheduled end, e.g. MuJoCo).
    #[new]
    #[pyo3(signature = (scenario, *, ndo = None, backend = None, horizon = None,
        sample_period = None, angles = "links", initial_stance = "left", allow_nonfinite = false,
        liftoff = "scheduled"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        scenario: PyRef<'_, PyScenario>,
        ndo: Option<bool>,
        backend: Option<&str>,
        horizon: Option<(usize, usize)>,
        sample_period: Option<f64>,
        angles: &str,
        initial_stance: &str,
        allow_nonfinite: bool,
        liftoff: &str,
    ) -> PyResult<Self> {
        let liftoff = match liftoff {
            "scheduled" => LiftoffRule::Scheduled,
            "rear_flag" => LiftoffRule::RearFlag,
            other => {
                return Err(PyValueError::new_err(format!(
                    "liftoff: expected 'scheduled' or 'rear_flag', got {other:?}"
                )))
            }
        };
        let angles = match angles {
            "links" => AngleInput::Links,
            "joints" => AngleInput::Joints,
            other => {
                return Err(PyValueError::new_err(format!(
                    "angles: expected 'links' or 'joints', got {other:?}"
                )))
            }
        };
        let stance = leg_arg("initial_stance", initial_stance)?;
        let mut sc = scenario.inner.clone();
        let opts = run_options(&sc, backend, ndo, horizon)?;
        if let Some(b) = opts.backend {
            sc.controller.solver = b;
        }
        if let Some(n) = opts.ndo {
            sc.observer.enabled = n;
        }
        if let Some((np, nc)) = opts.horizon {
            (sc.controller.horizon.np, sc.controller.horizon.nc) = (np, nc);
        }
        sc.validate(&sc.name.clone()).map_err(scenario_err)?;
        Ok(Self {
            inner: build(&sc, sample_period, stance, liftoff)?,
            angles,
            allow_nonfinite,
            last_t: f64::NEG_INFINITY,
            iterations: 0,
        })
    }

    /// One sensor sample at time ``t`` [s] (increasing): the phase machine
    /// and the observer, the NMPC tick when due (every
    /// ``samples_per_tick`` samples and at once after a touchdown), and the
    /// torque to apply until the next sample. ``applied`` (6 joint
    /// torques) and ``phase`` (``"ssp"``/``"dsp"``) optionally tell what a
    /// simulator really applied and integrated over the last period.
    ///
    /// Returns ``(torques, diag)``: ``torques`` a float64 array of 6;
    /// ``diag`` with ``t, step, stance, phase, ticked, status, fallback,
    /// iterations, saturated, liftoff_at, solve_time_s,
    /// preparation_time_s, tick_time_s, step_time_s`` (the Rust call), and
    /// arrays ``tau`` (the spec's τ, labels), ``tau_nmpc``, ``td_hat``
    /// (T̂d), ``compensation`` (6, fixed frame), ``theta``, ``thetadot``
    /// (the measured state in the spec's labels), and ``events`` (list of
    /// ``{kind, text}``: touchdown, liftoff, rephase, ...).
    #[pyo3(signature = (t, q, qdot, contacts, *, applied = None, phase = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        q: &Bound<'py, PyAny>,
        qdot: &Bound<'py, PyAny>,
        contacts: &Bound<'py, PyAny>,
        applied: Option<&Bound<'py, PyAny>>,
        phase: Option<&str>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyDict>)> {
        if !t.is_finite() || t <= self.last_t {
            return Err(PyValueError::new_err(format!(
                "t: expected a finite time after the last sample's ({} s), got {t}",
                self.last_t
            )));
        }
        let joints = self.joint_state(
            five("q", q, self.allow_nonfinite)?,
            five("qdot", qdot, self.allow_nonfinite)?,
        );
        let sample = Sample {
            t,
            joints,
            contact: contact_arg(contacts)?,
            facts: self.facts(applied, phase)?,
        };
        // The GIL is released for the Rust work (another Python thread may
        // run meanwhile); the object itself stays on its thread
        // (`unsendable`: it is `Send` but not `Sync`).
        let inner = &mut self.inner;
        let stepped = py.detach(|| {
            no_panic("the controller", || {
                let t0 = std::time::Instant::now();
                let out = inner.step(&sample);
                let step_time_s = t0.elapsed().as_secs_f64();
                Ok(Stepped { out, step_time_s })
            })
        })?;
        self.last_t = t;
        if let Some(r) = stepped
            .out
            .tick
            .as_ref()
            .and_then(|k| k.control.report.as_ref())
        {
            self.iterations = r.iterations;
        }
        let torques = PyArray1::from_slice(py, &stepped.out.torques.to_array());
        Ok((torques, self.diagnostics(py, &stepped)?))
    }

    /// The reference θ_d of the current step at ``t`` [s], in the spec's
    /// labels of that step (as the log's ``theta_ref``) [rad].
    fn reference<'py>(&self, py: Python<'py>, t: f64) -> Bound<'py, PyArray1<f64>> {
        let r = self.inner.law().reference();
        let s = biped_control::sample_labels(r, self.inner.step_index(), t);
        arr_vec5(py, &s.theta)
    }

    /// The stance leg (``"left"``/``"right"``).
    #[getter]
    fn stance(&self) -> &'static str {
        self.inner.stance().as_str()
    }

    /// Step index (touchdowns so far).
    #[getter]
    fn step_index(&self) -> usize {
        self.inner.step_index()
    }

    /// Contact phase at the last sample (``"ssp"``/``"dsp"``).
    #[getter]
    fn phase(&self) -> &'static str {
        phase_name(self.inner.phase())
    }

    /// Number of steps of the reference gait.
    #[getter]
    fn steps(&self) -> usize {
        self.inner.law().reference().steps().len()
    }

    /// Scheduled end of the double support of the current step [s].
    #[getter]
    fn liftoff_at(&self) -> f64 {
        self.inner.liftoff_at()
    }

    /// Period of the ``step`` calls [s].
    #[getter]
    fn sample_period(&self) -> f64 {
        self.inner.sample_period()
    }

    /// Samples per control tick (control period / sample period).
    #[getter]
    fn samples_per_tick(&self) -> usize {
        self.inner.samples_per_tick()
    }

    /// Whether the observer's estimate is fed back.
    #[getter]
    fn observer_feedback(&self) -> bool {
        self.inner.law().observer_feedback()
    }

    /// The initial state (θ, θ̇) of the reference gait, spec labels of
    /// step 0 (rates projected onto the rear-foot constraint).
    fn initial_state<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let r = self.inner.law().reference();
        (
            arr_vec5(py, &r.initial_theta()),
            arr_vec5(py, &r.initial_thetadot()),
        )
    }

    fn __repr__(&self) -> String {
        format!(
            "BipedController(step={}, stance={}, phase={}, sample_period={}, samples_per_tick={})",
            self.inner.step_index(),
            self.inner.stance(),
            phase_name(self.inner.phase()),
            self.inner.sample_period(),
            self.inner.samples_per_tick()
        )
    }
}

/// `Vec5` from a 5-array.
pub(crate) fn v5(a: [f64; 5]) -> Vec5 {
    Vec5::from(a)
}
