//! End-to-end tests of `xtask model`: run the built binary.

#![allow(missing_docs)]

use serde_json::Value;
use std::collections::BTreeSet;
mod common;
use common::{stderr, xtask};

/// The seed's initial condition (spec Section 14), θ in degrees.
const THETA_DEG: [f64; 5] = [1.18, -31.29, 0.0, -10.19, -28.14];
const THETADOT: [f64; 5] = [1.03, -0.16, 0.0, -1.09, 0.1];

fn csv(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:e}"))
        .collect::<Vec<_>>()
        .join(",")
}

fn seed_theta() -> String {
    let rad: Vec<f64> = THETA_DEG.iter().map(|d| d.to_radians()).collect();
    csv(&rad)
}

fn run_json(extra: &[&str]) -> Value {
    let theta = seed_theta();
    let thetadot = csv(&THETADOT);
    let mut args = vec![
        "model",
        "--theta",
        &theta,
        "--thetadot",
        &thetadot,
        "--json",
    ];
    args.extend_from_slice(extra);
    let o = xtask(&args);
    assert!(o.status.success(), "xtask model failed: {}", stderr(&o));
    let text = String::from_utf8(o.stdout).expect("UTF-8 output");
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("not one JSON value ({e}):\n{text}"))
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap_or_else(|| panic!("not a number: {x}")))
        .collect()
}

fn matrix(v: &Value, rows: usize, cols: usize) -> Vec<Vec<f64>> {
    let m: Vec<Vec<f64>> = v
        .as_array()
        .expect("matrix rows")
        .iter()
        .map(nums)
        .collect();
    assert_eq!(m.len(), rows);
    assert!(m.iter().all(|r| r.len() == cols), "{m:?}");
    m
}

fn assert_close(got: &[f64], want: &[f64], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!((g - w).abs() <= tol, "{what}[{i}]: got {g}, expected {w}");
    }
}

#[test]
fn json_at_seed_state_has_exact_keys_and_golden_values() {
    let v = run_json(&[]);
    let obj = v.as_object().expect("a JSON object");
    let keys: BTreeSet<&str> = obj.keys().map(String::as_str).collect();
    let expected: BTreeSet<&str> = [
        "D",
        "H",
        "G",
        "J",
        "Jdot_thetadot",
        "points",
        "ssp_thetaddot",
        "dsp_thetaddot",
        "dsp_lambda",
        "impact_thetadot_plus",
        "impact_impulse",
    ]
    .into_iter()
    .collect();
    assert_eq!(keys, expected);
    let pkeys: BTreeSet<&str> = obj["points"]
        .as_object()
        .expect("points object")
        .keys()
        .map(String::as_str)
        .collect();
    assert_eq!(
        pkeys,
        ["knee1", "hip", "top", "knee2", "tip"]
            .into_iter()
            .collect()
    );
    for p in pkeys {
        assert_eq!(nums(&obj["points"][p]).len(), 2, "points.{p}");
    }
    let d = matrix(&obj["D"], 5, 5);
    let j = matrix(&obj["J"], 2, 5);
    for k in [
        "H",
        "G",
        "ssp_thetaddot",
        "dsp_thetaddot",
        "impact_thetadot_plus",
    ] {
        assert_eq!(nums(&obj[k]).len(), 5, "{k}");
    }
    for k in ["Jdot_thetadot", "dsp_lambda", "impact_impulse"] {
        assert_eq!(nums(&obj[k]).len(), 2, "{k}");
    }

    // golden values of spec Section 15 (printed to 6 decimals)
    assert!((d[0][0] - 3.140119).abs() <= 1e-6, "D[0][0] = {}", d[0][0]);
    assert!((d[1][2] - 0.927510).abs() <= 1e-6, "D[1][2] = {}", d[1][2]);
    assert_close(
        &nums(&obj["dsp_lambda"]),
        &[44.435449, 77.811345],
        1e-6,
        "dsp_lambda",
    );
    assert_close(
        &nums(&obj["ssp_thetaddot"]),
        &[34.973103, -52.976446, 6.377995, 8.592880, -0.531603],
        1e-6,
        "ssp_thetaddot",
    );
    assert_close(
        &nums(&obj["impact_thetadot_plus"]),
        &[1.046354, -0.187592, 0.005223, -1.168090, 0.164968],
        1e-6,
        "impact_thetadot_plus",
    );
    assert_close(
        &nums(&obj["impact_impulse"]),
        &[-0.075243, -0.123634],
        1e-6,
        "impact_impulse",
    );
    assert_close(
        &nums(&obj["points"]["tip"]),
        &[-0.360021, 0.000010],
        1e-6,
        "tip",
    );
    assert_close(
        &j[1],
        &[-0.006837, 0.156850, 0.0, -0.053428, -0.156580],
        1e-6,
        "J[1]",
    );
    assert_close(
        &nums(&obj["Jdot_thetadot"]),
        &[0.061805, -0.002677],
        1e-6,
        "Jdot_thetadot",
    );
}

#[test]
fn tau_is_applied_as_r_transpose_tau() {
    // D θ̈ + H + G = Rᵀτ must hold with the printed D, H, G and SSP θ̈
    // (a leading minus sign must be accepted as a value, not read as a flag)
    let v = run_json(&["--tau", "-10,5,2.5,1,-3"]);
    let tau = [-10.0, 5.0, 2.5, 1.0, -3.0];
    let t = [
        tau[0] + tau[1],
        -tau[1] + tau[2],
        -tau[2] + tau[3],
        tau[3] + tau[4],
        -tau[4],
    ];
    let d = matrix(&v["D"], 5, 5);
    let (h, g, acc) = (nums(&v["H"]), nums(&v["G"]), nums(&v["ssp_thetaddot"]));
    for i in 0..5 {
        let lhs: f64 = (0..5).map(|j| d[i][j] * acc[j]).sum::<f64>() + h[i] + g[i];
        assert!((lhs - t[i]).abs() < 1e-9, "row {i}: {lhs} vs T = {}", t[i]);
    }
    // and the torque changes the answer (the SSP golden is for τ = 0)
    assert!((acc[0] - 34.973103).abs() > 1e-3);
}

#[test]
fn text_output_lists_every_quantity() {
    let theta = seed_theta();
    let thetadot = csv(&THETADOT);
    let o = xtask(&["model", "--theta", &theta, "--thetadot", &thetadot]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    for needle in [
        "D (inertia matrix)",
        "H (Coriolis",
        "G (gravity)",
        "J (swing-tip Jacobian)",
        "J̇θ̇",
        "knee1",
        "hip",
        "top",
        "knee2",
        "tip",
        "SSP θ̈",
        "DSP θ̈",
        "DSP λ",
        "impact θ̇⁺",
        "impact impulse",
        "3.140119",
        "44.435449",
    ] {
        assert!(text.contains(needle), "missing `{needle}` in:\n{text}");
    }
}

#[test]
fn wrong_count_exits_2_naming_the_flag() {
    let o = xtask(&[
        "model",
        "--theta",
        "0.1,0.2,0.3,0.4",
        "--thetadot",
        "0,0,0,0,0",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("--theta needs 5 comma-separated numbers, got 4"),
        "{e}"
    );
}

#[test]
fn non_number_exits_2_naming_flag_and_token() {
    let theta = seed_theta();
    let o = xtask(&["model", "--theta", &theta, "--thetadot", "abc"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("--thetadot") && e.contains("`abc`"), "{e}");
    assert!(!e.contains("panicked"), "{e}");

    let o = xtask(&[
        "model",
        "--theta",
        &theta,
        "--thetadot",
        "0,0,0,0,0",
        "--tau",
        "1,2,abc,4,5",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("--tau") && e.contains("`abc`"), "{e}");
}

#[test]
fn params_file_errors_name_file_and_field() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("xtask_model_cmd");
    std::fs::create_dir_all(&dir).unwrap();
    let theta = seed_theta();
    let base = [
        "model",
        "--theta",
        theta.as_str(),
        "--thetadot",
        "0,0,0,0,0",
    ];
    let run = |file: &std::path::Path| {
        let f = file.to_str().unwrap();
        let mut a = base.to_vec();
        a.extend_from_slice(&["--params", f, "--json"]);
        xtask(&a)
    };
    let link = |m: f64| format!("(mass: {m}, length: 0.3, com: 0.15, inertia: 0.02)");

    // a valid file with a heavier trunk changes D[2][2]
    let good = dir.join("good.ron");
    std::fs::write(
        &good,
        format!(
            "(shank: {}, thigh: {}, trunk: {}, gravity: 9.81)",
            link(2.0),
            link(5.0),
            link(20.0)
        ),
    )
    .unwrap();
    let o = run(&good);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    // a_33 = I + m r² = 0.02 + 20 · 0.15²
    let d33 = v["D"][2][2].as_f64().unwrap();
    assert!(
        (d33 - (0.02 + 20.0 * 0.0225)).abs() < 1e-12,
        "D[2][2] = {d33}"
    );

    // validation error: names the file and the field
    let bad = dir.join("bad_mass.ron");
    std::fs::write(
        &bad,
        format!(
            "(shank: {}, thigh: {}, trunk: {}, gravity: 9.81)",
            link(2.0),
            link(5.0),
            link(-1.0)
        ),
    )
    .unwrap();
    let o = run(&bad);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("bad_mass.ron") && e.contains("trunk.mass"),
        "{e}"
    );

    // parse error: unknown field named
    let unknown = dir.join("unknown.ron");
    std::fs::write(
        &unknown,
        format!(
            "(shank: {}, thigh: {}, trunk: {}, gravity: 9.81, wings: 2)",
            link(2.0),
            link(5.0),
            link(20.0)
        ),
    )
    .unwrap();
    let o = run(&unknown);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("unknown.ron") && e.contains("wings"), "{e}");

    // missing field named
    let missing = dir.join("missing.ron");
    std::fs::write(
        &missing,
        format!(
            "(shank: {}, thigh: {}, trunk: {})",
            link(2.0),
            link(5.0),
            link(20.0)
        ),
    )
    .unwrap();
    let o = run(&missing);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("missing.ron") && e.contains("gravity"), "{e}");

    // missing file
    let none = dir.join("does_not_exist.ron");
    let o = run(&none);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("does_not_exist.ron"), "{}", stderr(&o));
}

#[test]
fn singular_state_fails_cleanly() {
    // every link vertical: the DSP constraint matrix is singular; exit 1, no panic
    let o = xtask(&[
        "model",
        "--theta",
        "0,0,0,0,0",
        "--thetadot",
        "0,0,0,0,0",
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("DSP") && !e.contains("panicked"), "{e}");
    assert!(o.stdout.is_empty(), "no partial JSON on failure");
}
