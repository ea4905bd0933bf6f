//! `simulate`: one closed-loop run of walker-sim's `Simulation`, the log as
//! columns named as in `log.csv`.

use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use walker_sim::{LogRow, RunOptions, RunResult, Scenario, Simulation};

use crate::convert::to_py;
use crate::errors::{no_panic, scenario_err, BipedError, SimulationError};
use crate::scenario::PyScenario;

/// What the native `simulate` returns: log and event columns, summary, failures.
type SimOutput<'py> = (
    Bound<'py, PyDict>,
    Bound<'py, PyDict>,
    Bound<'py, PyAny>,
    Bound<'py, PyList>,
);

/// A simulation error as a Python exception (a scenario error as ScenarioError).
pub(crate) fn sim_err(e: walker_sim::SimError) -> PyErr {
    match e {
        walker_sim::SimError::Scenario(s) => scenario_err(s),
        other => SimulationError::new_err(other.to_string()),
    }
}

/// The default settings of the backend `name` (as `cargo xtask walk/solve
/// --backend NAME`).
pub(crate) fn backend_settings(name: &str) -> PyResult<nmpc_core::BackendSettings> {
    use nmpc_core::{BackendSettings, SlsqpSettings, SqpMode, SqpSettings};
    let rti = SqpSettings {
        mode: SqpMode::RealTimeIteration,
        ..SqpSettings::default()
    };
    Ok(match name {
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
    })
}

/// The backend of `cargo xtask walk --backend NAME` (default settings), or
/// `None` when the scenario already uses that backend (its settings kept).
pub(crate) fn backend_option(
    sc: &Scenario,
    name: &str,
) -> PyResult<Option<nmpc_core::BackendSettings>> {
    let settings = backend_settings(name)?;
    Ok((sc.controller.solver.name() != name).then_some(settings))
}

/// `backend`, `ndo` and `horizon` of `simulate` (and `Ocp.from_scenario`) as
/// walker-sim's run options.
pub(crate) fn run_options(
    sc: &Scenario,
    backend: Option<&str>,
    ndo: Option<bool>,
    horizon: Option<(usize, usize)>,
) -> PyResult<RunOptions> {
    let mut opts = RunOptions::default();
    if let Some(b) = backend {
        opts.backend = backend_option(sc, b)?;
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
    Ok(opts)
}

/// One float column per row.
fn column<'py>(
    py: Python<'py>,
    rows: &[LogRow],
    get: impl Fn(&LogRow) -> f64,
) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_vec(py, rows.iter().map(get).collect())
}

/// One string column per row.
fn text_column<'py>(
    py: Python<'py>,
    rows: &[LogRow],
    get: impl Fn(&LogRow) -> String,
) -> PyResult<Bound<'py, PyList>> {
    PyList::new(py, rows.iter().map(get))
}

/// `NAME1..NAME5` of the vector blocks, in log.csv's order.
fn vector_blocks(d: &Bound<'_, PyDict>, rows: &[LogRow]) -> PyResult<()> {
    type Block = fn(&LogRow) -> &[f64; 5];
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
                column(d.py(), rows, |r| get(r)[k]),
            )?;
        }
    }
    Ok(())
}

/// The scalar columns after the vector blocks, up to `max_slack`.
fn scalar_columns(d: &Bound<'_, PyDict>, rows: &[LogRow]) -> PyResult<()> {
    type Scalar = fn(&LogRow) -> f64;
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
        d.set_item(name, column(d.py(), rows, get))?;
    }
    Ok(())
}

/// What the law saw (`theta_meas1..5`, `thetadot_meas1..5`), after every
/// other column, only with a sensors section.
fn measured_columns(d: &Bound<'_, PyDict>, rows: &[LogRow]) -> PyResult<()> {
    type Measured = fn(&LogRow) -> Option<&[f64; 5]>;
    let measured: [(&str, Measured); 2] = [
        ("theta_meas", |r| r.theta_meas.as_ref()),
        ("thetadot_meas", |r| r.thetadot_meas.as_ref()),
    ];
    if rows.first().is_none_or(|r| r.theta_meas.is_none()) {
        return Ok(());
    }
    for (name, get) in measured {
        for k in 0..5 {
            let col = column(d.py(), rows, |r| get(r).map_or(f64::NAN, |a| a[k]));
            d.set_item(format!("{name}{}", k + 1), col)?;
        }
    }
    Ok(())
}

/// The log of a run as columns named (and ordered) as in `cargo xtask
/// walk`'s log.csv.
fn log_columns<'py>(py: Python<'py>, r: &RunResult) -> PyResult<Bound<'py, PyDict>> {
    let rows = &r.rows[..];
    let d = PyDict::new(py);
    d.set_item("t", column(py, rows, |r| r.t))?;
    d.set_item("phase", text_column(py, rows, |r| r.phase.to_string())?)?;
    let steps: Vec<i64> = rows.iter().map(|r| r.step as i64).collect();
    d.set_item("step", PyArray1::from_vec(py, steps))?;
    vector_blocks(&d, rows)?;
    scalar_columns(&d, rows)?;
    d.set_item("status", text_column(py, rows, |r| r.status.to_string())?)?;
    let iters: Vec<i64> = rows.iter().map(|r| r.iterations as i64).collect();
    d.set_item("iterations", PyArray1::from_vec(py, iters))?;
    let warm: Vec<bool> = rows.iter().map(|r| r.warm).collect();
    d.set_item("warm", PyArray1::from_vec(py, warm))?;
    let fallback: Vec<bool> = rows.iter().map(|r| r.fallback).collect();
    d.set_item("fallback", PyArray1::from_vec(py, fallback))?;
    measured_columns(&d, rows)?;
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
pub(crate) fn simulate<'py>(
    py: Python<'py>,
    scenario: PyRef<'py, PyScenario>,
    backend: Option<&str>,
    ndo: Option<bool>,
    horizon: Option<(usize, usize)>,
) -> PyResult<SimOutput<'py>> {
    let sc = scenario.inner.clone();
    drop(scenario);
    let opts = run_options(&sc, backend, ndo, horizon)?;
    let result: PyResult<RunResult> = py.detach(move || {
        no_panic("the simulation", || {
            Simulation::new(&sc, &opts)
                .map(|sim| sim.run(|_, _| {}))
                .map_err(sim_err)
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
