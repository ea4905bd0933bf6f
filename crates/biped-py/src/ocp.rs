//! `biped_nmpc.Ocp`: one control tick's optimal control problem, exported
//! from a closed-loop run as `cargo xtask ocp` does, read and written as
//! the JSON instance of docs/ocp-schema.md (`biped-nmpc/ocp/1`), and
//! solved (or evaluated) with any backend as `cargo xtask solve --json`
//! does (`biped-nmpc/solve/1`: the same keys and, timing aside, the same
//! values).
//!
//! ```text
//! min_τ  Σ_i ‖τ_i − τ_ref,i‖²_W1 + Σ_j ‖θ_j − θ_d,j‖²_W2
//! s.t.   x_{j+1} = Φ_j(x_j, τ_σ(j)),  q_min ≤ R θ_j ≤ q_max,  τ_min ≤ τ_i ≤ τ_max
//! ```

use biped_model::{BipedModel, Vec5};
use nmpc_core::ocp::SolveRecord;
use nmpc_core::prediction::PredictionWorkspace;
use nmpc_core::{Iterate, NmpcController, Ocp, OcpInstance, SolveError, SolveReport, Vec10};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;
use walker_sim::{ReferenceAdapter, Scenario, Simulation};

use crate::convert::{floats, to_py};
use crate::errors::{no_panic, BipedError, OcpError, SimulationError};
use crate::scenario::PyScenario;
use crate::simulate::{backend_settings, run_options, sim_err};

/// Slack on the tick time when comparing with `t` (plant time is a sum of
/// sensor periods), as `cargo xtask ocp` has it.
const TIME_EPS: f64 = 1e-9;

/// One control tick's optimal control problem (spec Section 11): the
/// instance of docs/ocp-schema.md (``biped-nmpc/ocp/1``).
///
/// ``Ocp.from_scenario(scenario, t)`` runs the closed loop up to the first
/// control tick at or after ``t`` and takes that tick's problem (as
/// ``cargo xtask ocp --at t``); ``Ocp.load(path)``, ``from_json(text)``,
/// ``from_dict(d)`` read an instance, ``save(path)``, ``to_json()``,
/// ``to_dict()`` write it. ``solve(backend)`` solves it and returns what
/// ``cargo xtask solve --json`` prints, with ``tau`` (Nc×5) and ``x``
/// (Np×10) as numpy arrays; ``evaluate(tau)`` rolls torques out without
/// solving (``--evaluate``). Invalid instances raise ``OcpError`` naming the
/// field.
#[pyclass(name = "Ocp", module = "biped_nmpc", frozen)]
pub struct PyOcp {
    inst: OcpInstance,
    ocp: Ocp,
}

impl PyOcp {
    fn from_instance(inst: OcpInstance, origin: &str) -> PyResult<Self> {
        let ocp = Ocp::from_instance(&inst)
            .map_err(|e| OcpError::new_err(format!("{origin}: invalid OCP instance: {e}")))?;
        Ok(Self { inst, ocp })
    }

    fn parse(text: &str, origin: &str) -> PyResult<Self> {
        // serde_json, as `cargo xtask solve` reads it (the same floats)
        let inst: OcpInstance = serde_json::from_str(text).map_err(|e| {
            OcpError::new_err(format!(
                "{origin}: not a valid OCP instance (schema in docs/ocp-schema.md): {e}"
            ))
        })?;
        Self::from_instance(inst, origin)
    }
}

/// The problem of the first control tick at or after `t_at` of a closed-loop
/// run (the logic of `cargo xtask ocp`).
fn tick_problem(
    sc: &Scenario,
    opts: &walker_sim::RunOptions,
    t_at: f64,
    horizon: Option<(usize, usize)>,
) -> PyResult<Ocp> {
    let mut sim = Simulation::new(sc, opts).map_err(sim_err)?;
    let t_end = sim.end_time();
    if t_at > t_end + TIME_EPS {
        return Err(PyValueError::new_err(format!(
            "t: {t_at} s is beyond the run of scenario `{}`, which ends at the latest at {t_end:.3} s",
            sc.name
        )));
    }
    loop {
        if sim.finished() {
            let fell = sim
                .events()
                .iter()
                .find(|e| e.kind == walker_sim::EventKind::Fell);
            let why = fell.map_or_else(
                || format!("the run ended at t = {:.4} s", sim.plant().state().t),
                |e| {
                    format!(
                        "the robot fell at t = {:.4} s (step {}): {}",
                        e.t, e.step, e.detail
                    )
                },
            );
            return Err(SimulationError::new_err(format!(
                "t: no control tick at or after {t_at} s: {why}"
            )));
        }
        if sim.plant().state().t >= t_at - TIME_EPS {
            break;
        }
        sim.step();
    }
    let input = sim.tick_input();
    let Some((np, nc)) = horizon else {
        return Ok(sim.law().ocp_for(&input));
    };
    let mut settings = sim.scenario().controller.clone();
    settings.horizon.np = np;
    settings.horizon.nc = nc;
    settings
        .validate()
        .map_err(|e| PyValueError::new_err(format!("horizon: {e}")))?;
    let nominal = BipedModel::new(sim.scenario().model)
        .map_err(|e| SimulationError::new_err(format!("nominal model: {e}")))?;
    let ctrl = NmpcController::new(nominal, settings)
        .map_err(|e| SimulationError::new_err(format!("controller: {e}")))?;
    Ok(ctrl.ocp_for(&input, &ReferenceAdapter(sim.reference())))
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// A finished solve (or evaluation): the report and the iterate.
struct Solved {
    out: SolveRecord,
    it: Iterate,
}

impl Solved {
    /// The record of `cargo xtask solve --json` (nmpc-core's [`SolveRecord`],
    /// the same type), `tau` and `x` left empty: [`report_dict`] fills them
    /// in from the iterate as numpy arrays (the keys keep their place).
    fn new(out: SolveRecord, it: Iterate) -> Self {
        let mut out = out;
        out.tau.clear();
        out.x.clear();
        Self { out, it }
    }
}

/// The rollout of `u` from the instance's `x0`, when it exists and is finite.
fn rollout(ocp: &Ocp, ws: &mut PredictionWorkspace, u: &[Vec5]) -> Option<Vec<Vec10>> {
    let mut xs = vec![Vec10::zeros(); ocp.np()];
    let ok = u.len() == ocp.nc() && ocp.rollout(ws, u, &mut xs).is_ok();
    ok.then_some(xs)
}

/// Solve as `cargo xtask solve --backend NAME [--cold]`: from the instance's
/// `initial_guess` (its rollout) unless `cold` or it has none.
fn solve(inst: &OcpInstance, ocp: &Ocp, name: &'static str, cold: bool) -> PyResult<Solved> {
    let mut backend = backend_settings(name)?.build().map_err(|e| match e {
        SolveError::NotBuilt { .. } => BipedError::new_err(format!("backend: {e}")),
        other => BipedError::new_err(format!("cannot build backend `{name}`: {other}")),
    })?;
    let mut ws = PredictionWorkspace::new(&ocp.model);
    let mut it = Iterate::default();
    let mut start = "cold";
    if let (Some(g), false) = (&inst.initial_guess, cold) {
        let u: Vec<Vec5> = g.iter().map(|t| Vec5::from(*t)).collect();
        match rollout(ocp, &mut ws, &u)
            .filter(|xs| xs.iter().all(|x| x.iter().all(|v| v.is_finite())))
        {
            Some(xs) => {
                let n = xs.len();
                it = Iterate {
                    u,
                    x: xs,
                    lambda_dyn: vec![Vec10::zeros(); n],
                    valid: true,
                };
                start = "initial_guess";
            }
            None => start = "cold (the rollout of initial_guess failed)",
        }
    }
    let report = backend.solve(ocp, &mut it).map_err(|e| match e {
        SolveError::InvalidProblem(m) => OcpError::new_err(format!("invalid problem: {m}")),
        other => BipedError::new_err(format!("{name} failed: {other}")),
    })?;
    // the torques evaluated by a fresh single-shooting rollout
    let checked = SolveRecord::rollout_check(ocp, &mut ws, &it.u);
    let status = report.status.as_str();
    let out = SolveRecord::new(ocp, name, start, status, &report, &it, checked);
    Ok(Solved::new(out, it))
}

/// `cargo xtask solve --evaluate`: the rollout of `u`, no solve.
fn evaluate(ocp: &Ocp, u: Vec<Vec5>) -> Solved {
    let mut ws = PredictionWorkspace::new(&ocp.model);
    let t = std::time::Instant::now();
    let xs = rollout(ocp, &mut ws, &u);
    let mut report = SolveReport::new(nmpc_core::SolveStatus::Converged);
    let status = match &xs {
        Some(xs) => {
            let (v, worst) = ocp.violations(&u, xs, None);
            report.worst_violations = worst;
            (report.max_slack, report.worst_slacks) = ocp.slacks(xs);
            report.cost = ocp.cost(&u, xs);
            report.max_violation = v;
            "evaluated"
        }
        None => "rollout_failed",
    };
    report.function_evals = ocp.np();
    report.solve_time = t.elapsed().as_secs_f64();
    let checked = (finite(report.cost), finite(report.max_violation));
    let valid = xs.is_some();
    let it = Iterate {
        u,
        x: xs.unwrap_or_default(),
        lambda_dyn: Vec::new(),
        valid,
    };
    let out = SolveRecord::new(
        ocp,
        "evaluate",
        "initial_guess",
        status,
        &report,
        &it,
        checked,
    );
    Solved::new(out, it)
}

/// Rows of `n` columns as an `(len, n)` array.
fn rows_array<'py, const N: usize>(
    py: Python<'py>,
    rows: impl Iterator<Item = [f64; N]>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = rows.flatten().collect();
    let len = flat.len() / N;
    let a = Array2::from_shape_vec((len, N), flat)
        .map_err(|e| BipedError::new_err(format!("conversion: {e}")))?;
    Ok(a.into_pyarray(py))
}

/// The report as a dict, `tau` (Nc×5) and `x` (Np×10) as numpy arrays.
fn report_dict<'py>(py: Python<'py>, s: &Solved) -> PyResult<Bound<'py, PyDict>> {
    let d = to_py(py, &s.out)?.cast_into::<PyDict>()?;
    let tau =
        s.it.u
            .iter()
            .map(|u| std::array::from_fn::<f64, 5, _>(|k| u[k]));
    d.set_item("tau", rows_array(py, tau)?)?;
    let x =
        s.it.x
            .iter()
            .map(|x| std::array::from_fn::<f64, 10, _>(|k| x[k]));
    d.set_item("x", rows_array(py, x)?)?;
    Ok(d)
}

/// An `(Nc, 5)` torque argument (array, nested lists), finite.
fn torques(name: &str, obj: &Bound<'_, PyAny>, nc: usize) -> PyResult<Vec<[f64; 5]>> {
    let rows: Vec<Bound<'_, PyAny>> = obj.try_iter().and_then(|i| i.collect()).map_err(|_| {
        pyo3::exceptions::PyTypeError::new_err(format!(
            "{name}: expected an array of shape ({nc}, 5)"
        ))
    })?;
    if rows.len() != nc {
        return Err(PyValueError::new_err(format!(
            "{name}: expected {nc} rows of 5 torques (Nc = {nc}), got {}",
            rows.len()
        )));
    }
    let mut out = Vec::with_capacity(nc);
    for (i, r) in rows.iter().enumerate() {
        let v = floats(&format!("{name}[{i}]"), r)?;
        if v.len() != 5 {
            return Err(PyValueError::new_err(format!(
                "{name}[{i}]: expected 5 numbers, got {}",
                v.len()
            )));
        }
        if let Some(k) = v.iter().position(|x| !x.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "{name}[{i}][{k}] is not a finite number ({})",
                v[k]
            )));
        }
        out.push(std::array::from_fn(|k| v[k]));
    }
    Ok(out)
}

/// A backend name as the `'static` one `cargo xtask solve` reports.
fn backend_name(name: &str) -> PyResult<&'static str> {
    const NAMES: [&str; 5] = ["sqp", "sqp-rti", "riccati", "riccati-rti", "slsqp"];
    NAMES.into_iter().find(|n| *n == name).ok_or_else(|| {
        PyValueError::new_err(format!(
            "backend: unknown backend {name:?} (expected sqp, sqp-rti, riccati, riccati-rti or slsqp)"
        ))
    })
}

fn read_text(path: &std::path::Path, what: &str) -> PyResult<String> {
    std::fs::read_to_string(path).map_err(|e| {
        let msg = format!("path: cannot read {what} {}: {e}", path.display());
        if e.kind() == std::io::ErrorKind::NotFound {
            PyFileNotFoundError::new_err(msg)
        } else {
            PyOSError::new_err(msg)
        }
    })
}

#[pymethods]
impl PyOcp {
    /// The problem of the first control tick at or after ``t`` [s] of the
    /// scenario's closed loop, as ``cargo xtask ocp --at t`` writes it (no
    /// ``initial_guess``). ``backend`` runs the loop with another backend
    /// (default settings; it changes the trajectory); ``horizon=(np, nc)``
    /// builds the same tick's problem for another horizon (the loop keeps
    /// the scenario's). The GIL is released while the loop runs.
    #[staticmethod]
    #[pyo3(signature = (scenario, t, *, backend = None, horizon = None))]
    fn from_scenario(
        py: Python<'_>,
        scenario: PyRef<'_, PyScenario>,
        t: f64,
        backend: Option<&str>,
        horizon: Option<(usize, usize)>,
    ) -> PyResult<Self> {
        if !(t.is_finite() && t >= 0.0) {
            return Err(PyValueError::new_err(format!(
                "t: must be a finite time >= 0 s, got {t}"
            )));
        }
        if let Some((np, nc)) = horizon.filter(|&(np, nc)| nc == 0 || np < nc) {
            return Err(PyValueError::new_err(format!(
                "horizon: expected (np, nc) with np >= nc >= 1, got ({np}, {nc})"
            )));
        }
        let sc = scenario.inner.clone();
        drop(scenario);
        let opts = run_options(&sc, backend, None, None)?;
        let ocp =
            py.detach(move || no_panic("the simulation", || tick_problem(&sc, &opts, t, horizon)))?;
        Self::from_instance(ocp.to_instance(None), "<tick>")
    }

    /// Read an instance file (JSON, schema docs/ocp-schema.md), e.g. one of
    /// ``cargo xtask ocp``. FileNotFoundError for a missing file, OcpError
    /// naming the file and the field for an invalid one.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let text = read_text(&path, "OCP instance")?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parse an instance from JSON text; ``origin`` names it in errors.
    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>"))]
    fn from_json(text: &str, origin: &str) -> PyResult<Self> {
        Self::parse(text, origin)
    }

    /// An instance from a dict shaped like ``to_dict()``.
    #[staticmethod]
    #[pyo3(signature = (d, origin = "<dict>"))]
    fn from_dict(d: &Bound<'_, PyAny>, origin: &str) -> PyResult<Self> {
        let inst: OcpInstance = pythonize::depythonize(d)
            .map_err(|e| OcpError::new_err(format!("{origin}: not a valid OCP instance: {e}")))?;
        Self::from_instance(inst, origin)
    }

    /// The instance as pretty JSON, exactly as ``cargo xtask ocp`` writes it.
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string_pretty(&self.inst)
            .map_err(|e| BipedError::new_err(format!("serializing the instance: {e}")))
    }

    /// Write the instance to ``path`` (pretty JSON and a newline, as
    /// ``cargo xtask ocp --out``; ``cargo xtask solve --ocp`` reads it).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        let text = self.to_json()? + "\n";
        std::fs::write(&path, text)
            .map_err(|e| PyOSError::new_err(format!("path: cannot write {}: {e}", path.display())))
    }

    /// Every field as nested dicts, lists and numbers.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_py(py, &self.inst)
    }

    /// A copy with ``initial_guess`` set to ``tau`` (Nc×5 actuator torques
    /// [N m]), or removed with ``None``.
    #[pyo3(signature = (tau))]
    fn with_initial_guess(&self, tau: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let mut inst = self.inst.clone();
        inst.initial_guess = tau.map(|t| torques("tau", t, self.ocp.nc())).transpose()?;
        Self::from_instance(inst, "with_initial_guess")
    }

    /// Solve with ``backend`` (``sqp``, ``sqp-rti``, ``riccati``,
    /// ``riccati-rti``, ``slsqp`` when built; default settings), from the
    /// instance's ``initial_guess`` unless ``cold``, with the GIL released.
    /// Returns the dict ``cargo xtask solve --json`` prints (``status``,
    /// ``cost``, ``iterations``, ``max_violation``, ``kkt_residual``,
    /// ``worst_violations``, ``rollout_cost``, ``solve_time_ms``, ...),
    /// ``tau`` (Nc×5) and ``x`` (Np×10, nodes 1..Np) as numpy arrays. A
    /// solver that does not converge returns its status; it does not raise.
    #[pyo3(signature = (backend = "sqp", *, cold = false))]
    fn solve<'py>(
        &self,
        py: Python<'py>,
        backend: &str,
        cold: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let name = backend_name(backend)?;
        let (inst, ocp) = (&self.inst, &self.ocp);
        let solved = py.detach(|| no_panic("the solve", || solve(inst, ocp, name, cold)))?;
        report_dict(py, &solved)
    }

    /// The cost and limit violations of the single-shooting rollout of
    /// ``tau`` (Nc×5; default: the instance's ``initial_guess``), no solve
    /// (``cargo xtask solve --evaluate``): status ``evaluated`` or
    /// ``rollout_failed``.
    #[pyo3(signature = (tau = None))]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        tau: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let u = match (tau, &self.inst.initial_guess) {
            (Some(t), _) => torques("tau", t, self.ocp.nc())?,
            (None, Some(g)) => g.clone(),
            (None, None) => {
                return Err(PyValueError::new_err(
                    "tau: give the Nc torques to evaluate (the instance has no initial_guess)",
                ))
            }
        };
        let u: Vec<Vec5> = u.iter().map(|t| Vec5::from(*t)).collect();
        report_dict(py, &evaluate(&self.ocp, u))
    }

    /// Time of the tick [s].
    #[getter]
    fn t0(&self) -> f64 {
        self.inst.t0
    }

    /// Prediction horizon Np (stages).
    #[getter]
    fn np(&self) -> usize {
        self.ocp.np()
    }

    /// Control horizon Nc (free inputs).
    #[getter]
    fn nc(&self) -> usize {
        self.ocp.nc()
    }

    /// Prediction sample time [s].
    #[getter]
    fn dt(&self) -> f64 {
        self.inst.dt
    }

    /// The measured initial state (θ, θ̇) (10) [rad, rad/s].
    #[getter]
    fn x0<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.inst.x0)
    }

    /// The stages as a string: ``S`` SSP, ``D`` DSP, ``|`` impact and leg
    /// switch at the start of the stage (as ``cargo xtask ocp`` prints).
    #[getter]
    fn phases(&self) -> String {
        self.inst
            .stages
            .iter()
            .map(|s| match (s.impact_at_start, s.phase) {
                (true, _) => '|',
                (false, biped_model::Phase::Ssp) => 'S',
                (false, biped_model::Phase::Dsp) => 'D',
            })
            .collect()
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<PyOcp>()
            .is_ok_and(|o| o.get().inst == self.inst)
    }

    fn __repr__(&self) -> String {
        format!(
            "Ocp(t0={:?}, np={}, nc={}, stages={:?})",
            self.inst.t0,
            self.ocp.np(),
            self.ocp.nc(),
            self.phases()
        )
    }
}
