//! End-to-end tests of `xtask ocp` and `xtask solve`: run the built binary.

#![allow(missing_docs)]

use nmpc_core::{Ocp, OcpInstance};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::{read_json, scenario, stderr, xtask};

fn paper() -> String {
    scenario("paper.ron")
}

/// A fresh scratch directory for one test.
fn scratch(name: &str) -> PathBuf {
    common::scratch(&format!("xtask-ocp-solve-{name}"))
}

/// `xtask ocp --scenario SCENARIO --at AT --out OUT` and `extra` flags.
fn ocp(scenario: &str, at: &str, out: &str, extra: &[&str]) -> Output {
    let mut a = vec!["ocp", "--scenario", scenario, "--at", at, "--out", out];
    a.extend_from_slice(extra);
    xtask(&a)
}

/// The problem of scenarios/paper.ron at `at` written to `out`.
fn dump(at: &str, out: &Path) -> Output {
    ocp(&paper(), at, out.to_str().unwrap(), &[])
}

/// [`dump`] into `dir/name`, which must succeed; the file's path.
fn dumped(dir: &Path, name: &str, at: &str) -> PathBuf {
    let file = dir.join(name);
    let o = dump(at, &file);
    assert!(o.status.success(), "xtask ocp failed: {}", stderr(&o));
    file
}

fn assert_exit(o: &Output, code: i32, needles: &[&str]) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(code), "stderr: {e}");
    for n in needles {
        assert!(e.contains(n), "stderr does not mention `{n}`: {e}");
    }
}

#[test]
fn ocp_then_solve_json() {
    let dir = scratch("roundtrip");
    let file = dumped(&dir, "ocp.json", "0.5");
    let text = std::fs::read_to_string(&file).expect("the instance file exists");
    let inst: OcpInstance = serde_json::from_str(&text).expect("parses as OcpInstance");
    assert!(
        inst.t0 >= 0.5 - 1e-9 && inst.t0 < 0.5 + 0.01,
        "t0 = {}",
        inst.t0
    );
    let ocp = Ocp::from_instance(&inst).expect("a valid instance");
    assert_eq!((ocp.np(), ocp.nc()), (20, 10));
    assert!(inst.initial_guess.is_none());

    let o = xtask(&["solve", "--ocp", file.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "xtask solve failed: {}", stderr(&o));
    let out = String::from_utf8(o.stdout).unwrap();
    let v: Value =
        serde_json::from_str(&out).unwrap_or_else(|e| panic!("not one JSON object ({e}): {out}"));
    for key in [
        "status",
        "cost",
        "iterations",
        "solve_time_ms",
        "max_violation",
        "tau",
        "kkt_residual",
        "worst_violations",
        "backend",
    ] {
        assert!(v.get(key).is_some(), "key `{key}` missing: {out}");
    }
    assert_eq!(v["status"], "converged", "{out}");
    assert_eq!(v["backend"], "sqp");
    let tau = v["tau"].as_array().unwrap();
    assert_eq!(tau.len(), 10);
    assert!(tau.iter().all(|r| r.as_array().unwrap().len() == 5));
    assert!(v["max_violation"].as_f64().unwrap() <= 1e-6);
    assert!(v["kkt_residual"].as_f64().unwrap() <= 1e-6);
    assert!(v["cost"].as_f64().unwrap() > 0.0);
    // the torques alone reproduce the cost by a single-shooting rollout
    let rel = (v["rollout_cost"].as_f64().unwrap() - v["cost"].as_f64().unwrap()).abs()
        / v["cost"].as_f64().unwrap();
    assert!(rel < 1e-6, "rollout cost differs by {rel:e}");
    assert!(v["worst_violations"].as_array().is_some());

    // the text report names the same status
    let o = xtask(&["solve", "--ocp", file.to_str().unwrap()]);
    assert!(o.status.success());
    let txt = String::from_utf8(o.stdout).unwrap();
    assert!(txt.contains("converged") && txt.contains("tau_9"), "{txt}");

    // the slsqp backend: NotBuilt (exit 1, naming the command that enables it) or a converged solve
    let o = xtask(&[
        "solve",
        "--ocp",
        file.to_str().unwrap(),
        "--backend",
        "slsqp",
        "--json",
    ]);
    if nmpc_core::slsqp::BUILT {
        assert!(o.status.success(), "{}", stderr(&o));
        let v: Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["status"], "converged");
        assert_eq!(v["backend"], "slsqp");
    } else {
        assert_exit(&o, 1, &["slsqp", "not built", "xtask-nlopt"]);
        assert!(o.stdout.is_empty());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn initial_guess_and_evaluate() {
    let dir = scratch("guess");
    let file = dumped(&dir, "ocp.json", "0.3");
    let solve = |f: &Path, extra: &[&str]| -> Value {
        let mut a = vec!["solve", "--ocp", f.to_str().unwrap(), "--json"];
        a.extend_from_slice(extra);
        let o = xtask(&a);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let cold = solve(&file, &[]);
    assert_eq!(cold["start"], "cold");
    assert_eq!(cold["status"], "converged");
    // the solution as the instance's initial guess
    let mut inst: Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    inst["initial_guess"] = cold["tau"].clone();
    let warm_file = dir.join("warm.json");
    std::fs::write(&warm_file, serde_json::to_string_pretty(&inst).unwrap()).unwrap();
    let warm = solve(&warm_file, &[]);
    assert_eq!(warm["start"], "initial_guess");
    assert_eq!(warm["status"], "converged");
    assert!(
        warm["iterations"].as_u64().unwrap() < cold["iterations"].as_u64().unwrap(),
        "warm {} cold {}",
        warm["iterations"],
        cold["iterations"]
    );
    let rel = (warm["cost"].as_f64().unwrap() - cold["cost"].as_f64().unwrap()).abs()
        / cold["cost"].as_f64().unwrap();
    assert!(rel < 1e-6, "{rel:e}");
    assert_eq!(solve(&warm_file, &["--cold"])["start"], "cold");
    // --evaluate: the rollout of the guess, no solve
    let e = solve(&warm_file, &["--evaluate"]);
    assert_eq!(e["status"], "evaluated");
    assert_eq!(e["iterations"], 0);
    assert_eq!(e["tau"], cold["tau"]);
    let rel = (e["cost"].as_f64().unwrap() - cold["cost"].as_f64().unwrap()).abs()
        / cold["cost"].as_f64().unwrap();
    assert!(rel < 1e-8, "evaluated cost differs by {rel:e}");
    assert!(e["max_violation"].as_f64().unwrap() <= 1e-6);
    // a guess that breaks a limit is reported by name
    let mut bad = inst.clone();
    bad["initial_guess"][3][1] = Value::from(150.0);
    let bad_file = dir.join("bad-guess.json");
    std::fs::write(&bad_file, serde_json::to_string(&bad).unwrap()).unwrap();
    let e = solve(&bad_file, &["--evaluate"]);
    assert!(
        (e["max_violation"].as_f64().unwrap() - 50.0).abs() < 1e-9,
        "{e}"
    );
    assert_eq!(e["worst_violations"][0]["name"], "tau2 upper, stage 3");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ocp_bad_inputs_exit_2() {
    let dir = scratch("bad-ocp");
    let out = dir.join("x.json");
    let out_s = out.to_str().unwrap();
    // beyond the run (10 steps of 1.2 s + 0.5 s overrun)
    let o = dump("100", &out);
    assert_exit(&o, 2, &["--at 100", "beyond"]);
    assert!(!out.exists());
    // negative / non-finite time
    assert_exit(&dump("-1", &out), 2, &["--at"]);
    assert_exit(&dump("nan", &out), 2, &["--at"]);
    // missing scenario
    let o = ocp("/nonexistent/s.ron", "0.1", out_s, &[]);
    assert_exit(&o, 2, &["/nonexistent/s.ron"]);
    // unknown backend
    let o = ocp(&paper(), "0.1", out_s, &["--backend", "ipopt"]);
    assert_exit(&o, 2, &["ipopt"]);
    // a backend that is not built: its own message, exit code 1
    if !nmpc_core::slsqp::BUILT {
        let o = ocp(&paper(), "0.1", out_s, &["--backend", "slsqp"]);
        assert_exit(&o, 1, &["slsqp", "not built", "xtask-nlopt"]);
    }
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ocp_after_a_fall_is_an_error() {
    let dir = scratch("fell");
    // a fall threshold above the gait's hip height: the run "falls" at once
    let text = std::fs::read_to_string(paper()).unwrap();
    assert!(text.contains("min_hip_height: 0.4"));
    let sc = dir.join("falls.ron");
    std::fs::write(
        &sc,
        text.replace("min_hip_height: 0.4", "min_hip_height: 0.7"),
    )
    .unwrap();
    let out = dir.join("x.json");
    let o = ocp(sc.to_str().unwrap(), "0.5", out.to_str().unwrap(), &[]);
    assert_exit(&o, 1, &["fell", "hip height", "--at 0.5"]);
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn solve_bad_inputs_exit_2() {
    let dir = scratch("bad-solve");
    let good_file = dumped(&dir, "good.json", "0");
    let good = read_json(&good_file);
    let solve = |v: &Value, name: &str| {
        let f = dir.join(name);
        std::fs::write(&f, serde_json::to_string(v).unwrap()).unwrap();
        xtask(&["solve", "--ocp", f.to_str().unwrap(), "--json"])
    };
    // missing file
    let o = xtask(&["solve", "--ocp", "/nonexistent/ocp.json"]);
    assert_exit(&o, 2, &["/nonexistent/ocp.json"]);
    // not JSON
    let f = dir.join("garbage.json");
    std::fs::write(&f, "this is not json").unwrap();
    let o = xtask(&["solve", "--ocp", f.to_str().unwrap()]);
    assert_exit(&o, 2, &["garbage.json", "not a valid OCP instance"]);
    // a missing field is named
    let mut v = good.clone();
    v.as_object_mut().unwrap().remove("x0");
    assert_exit(&solve(&v, "no-x0.json"), 2, &["x0"]);
    // an unknown field is named
    let mut v = good.clone();
    v["extra_weight"] = Value::from(1.0);
    assert_exit(&solve(&v, "extra.json"), 2, &["extra_weight"]);
    // a wrong length is reported
    let mut v = good.clone();
    v["x0"] = serde_json::json!([0.0, 1.0]);
    assert_exit(&solve(&v, "short-x0.json"), 2, &["x0"]);
    // semantic errors name the field
    let mut v = good.clone();
    v["integrator"]["substeps"] = Value::from(0);
    assert_exit(&solve(&v, "substeps.json"), 2, &["integrator.substeps"]);
    let mut v = good.clone();
    v["schema"] = Value::from("biped-nmpc/ocp/0");
    assert_exit(&solve(&v, "schema.json"), 2, &["schema"]);
    let mut v = good.clone();
    v["tau_ref"] = serde_json::json!([]);
    assert_exit(&solve(&v, "no-tau-ref.json"), 2, &["tau_ref"]);
    let mut v = good.clone();
    v["dt"] = Value::from(-0.01);
    assert_exit(&solve(&v, "dt.json"), 2, &["dt"]);
    let mut v = good.clone();
    v["initial_guess"] = serde_json::json!([[0.0, 0.0, 0.0, 0.0, 0.0]]);
    assert_exit(&solve(&v, "guess.json"), 2, &["initial_guess"]);
    let mut v = good.clone();
    v["model"]["trunk"]["mass"] = Value::from(-1.0);
    assert_exit(&solve(&v, "mass.json"), 2, &["trunk.mass"]);
    let mut v = good.clone();
    v["limits"]["q_soft"] =
        serde_json::json!(["Hard", {"Soft": {"l1": -1.0, "l2": 0.0}}, "Hard", "Hard", "Hard"]);
    assert_exit(&solve(&v, "soft.json"), 2, &["limits.q_soft[1]"]);
    // --evaluate needs an initial guess
    let o = xtask(&["solve", "--ocp", good_file.to_str().unwrap(), "--evaluate"]);
    assert_exit(&o, 2, &["initial_guess", "--evaluate"]);
    // unknown backend
    let o = xtask(&[
        "solve",
        "--ocp",
        good_file.to_str().unwrap(),
        "--backend",
        "ipopt",
    ]);
    assert_exit(&o, 2, &["ipopt"]);
    // contradictory limits are not rejected on load: the solver reports them
    let mut v = good.clone();
    v["limits"]["tau_min"][1] = Value::from(5.0);
    v["limits"]["tau_max"][1] = Value::from(-5.0);
    let o = solve(&v, "contradictory.json");
    assert!(o.status.success(), "{}", stderr(&o));
    let r: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["status"], "infeasible", "{r}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A soft limit in the instance file: `solve` reports the slack by name, and
/// the relaxed problem costs less than the hard one.
#[test]
fn soft_limit_slack_is_reported() {
    let dir = scratch("soft");
    let file = dumped(&dir, "t.json", "0.05");
    let mut v = read_json(&file);
    // tighten the swing-knee limit so that it binds (see nmpc-core's
    // tests/agreement.rs, fixture tick_0050_knee_limit)
    v["limits"]["q_min"][4] = Value::from(0.215);
    let run = |v: &Value, name: &str| -> Value {
        let f = dir.join(name);
        std::fs::write(&f, serde_json::to_string(v).unwrap()).unwrap();
        let o = xtask(&["solve", "--ocp", f.to_str().unwrap(), "--json"]);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let hard = run(&v, "hard.json");
    v["limits"]["q_soft"] =
        serde_json::json!(["Hard", "Hard", "Hard", "Hard", {"Soft": {"l1": 1e-3, "l2": 0.0}}]);
    let soft = run(&v, "soft.json");
    assert_eq!(soft["status"], "converged");
    assert!(soft["max_slack"].as_f64().unwrap() > 1e-4, "{soft}");
    let name = soft["worst_slacks"][0]["name"].as_str().unwrap();
    assert!(name.starts_with("q4 lower slack, stage "), "{name}");
    assert!(soft["cost"].as_f64().unwrap() < hard["cost"].as_f64().unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}
