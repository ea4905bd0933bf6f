//! End-to-end tests of `xtask reference`: run the built binary on scenario files.

#![allow(missing_docs)]

use std::path::PathBuf;

mod common;
use common::{scenario, stderr, stdout, xtask};

const THETA_DEG: [f64; 5] = [1.18, -31.29, 0.0, -10.19, -28.14];

const HEADER: &str = "t,phase,step,theta1,theta2,theta3,theta4,theta5,\
thetadot1,thetadot2,thetadot3,thetadot4,thetadot5,\
thetaddot1,thetaddot2,thetaddot3,thetaddot4,thetaddot5,hip_x,hip_y,tip_x,tip_y";

/// Write a scenario file into the test's temporary directory.
fn temp_file(name: &str, text: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("reference-cmd-{name}"));
    std::fs::write(&p, text).unwrap();
    p
}

const GAIT: &str = "gait: (
        step_length: 0.36, step_period: 1.2, dsp_fraction: 0.2,
        hip_height: 0.58, hip_height_amplitude: 0.0, hip_offset: -0.216,
        clearance: 0.04, trunk_angle: 0.0, steps: 10,
    )";
const INIT: &str = "initial_state: (
        theta_deg: [1.18, -31.29, 0.0, -10.19, -28.14],
        thetadot: [1.03, -0.16, 0.0, -1.09, 0.1],
    )";

fn rows(csv: &str) -> Vec<Vec<String>> {
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[test]
fn csv_has_the_documented_columns_and_starts_at_the_seed() {
    let path = scenario("paper-gait.ron");
    let o = xtask(&["reference", "--scenario", &path, "--csv"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert_eq!(out.lines().next().unwrap(), HEADER);
    let rows = rows(&out);
    // 10 steps; the seed's state is 0.22 s into the first double support: 11.78 s at 10 ms
    assert_eq!(rows.len(), 1179);
    assert!(rows.iter().all(|r| r.len() == 22));
    let first = &rows[0];
    assert_eq!(
        (first[0].as_str(), first[1].as_str(), first[2].as_str()),
        ("0.000000", "dsp", "0")
    );
    for k in 0..5 {
        let th: f64 = first[3 + k].parse().unwrap();
        assert!(
            (th - THETA_DEG[k].to_radians()).abs() < 1e-6,
            "theta{}: {th}",
            k + 1
        );
    }
    let hip: (f64, f64) = (first[18].parse().unwrap(), first[19].parse().unwrap());
    assert!(
        (hip.0 + 0.150013).abs() < 1e-5 && (hip.1 - 0.590004).abs() < 1e-5,
        "{hip:?}"
    );
    // phases and steps: both modes, steps 0..9, time increasing by dt
    assert!(rows.iter().any(|r| r[1] == "ssp") && rows.iter().any(|r| r[1] == "dsp"));
    assert_eq!(rows.last().unwrap()[2], "9");
    let t1: f64 = rows[1][0].parse().unwrap();
    assert!((t1 - 0.01).abs() < 1e-12);
    // every number is finite
    for r in &rows {
        for x in &r[3..] {
            assert!(x.parse::<f64>().unwrap().is_finite(), "{x}");
        }
    }
}

#[test]
fn works_on_a_full_scenario_file_and_honours_dt_and_out() {
    // extra fields of any shape (enums, options, nested structs) are ignored
    let text = format!(
        "Scenario(\n    name: \"x\",\n    model: (\n        shank: (mass: 2.23, length: 0.332, com: 0.189, inertia: 0.02048329333333333),\n        thigh: (mass: 5.28, length: 0.302, com: 0.236, inertia: 0.04012976),\n        trunk: (mass: 14.79, length: 0.486, com: 0.243, inertia: 0.29111157),\n        gravity: 9.81,\n    ),\n    controller: (solver: Sqp((mode: Converged, max_iter: 10)), limit: Some(3.0), kind: Rk4),\n    {INIT},\n    {GAIT},\n)\n"
    );
    let path = temp_file("full.ron", &text);
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("reference-cmd-out.csv");
    let o = xtask(&[
        "reference",
        "--scenario",
        path.to_str().unwrap(),
        "--dt",
        "0.1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // without --csv: the summary
    let s = stdout(&o);
    for needle in [
        "touchdown",
        "max |θ̇_d|",
        "min knee angle",
        "10 steps",
        "CSV written",
    ] {
        assert!(s.contains(needle), "missing `{needle}` in\n{s}");
    }
    let csv = std::fs::read_to_string(&out).unwrap();
    assert_eq!(csv.lines().next().unwrap(), HEADER);
    assert_eq!(rows(&csv).len(), 118);
}

#[test]
fn errors_name_the_file_and_the_field() {
    let bad_gait = temp_file(
        "long-step.ron",
        &format!(
            "({INIT}, {})",
            GAIT.replace("step_length: 0.36", "step_length: 0.9")
        ),
    );
    let o = xtask(&["reference", "--scenario", bad_gait.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("long-step.ron") && e.contains("step_length") && e.contains("rear leg"),
        "{e}"
    );

    let unknown = temp_file(
        "unknown.ron",
        &format!(
            "({INIT}, {})",
            GAIT.replace("steps: 10,", "steps: 10, speed: 1.0,")
        ),
    );
    let o = xtask(&["reference", "--scenario", unknown.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("unknown.ron") && e.contains("`gait`") && e.contains("speed"),
        "{e}"
    );

    let missing = temp_file("missing.ron", &format!("({GAIT})"));
    let o = xtask(&["reference", "--scenario", missing.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("missing.ron") && e.contains("initial_state"),
        "{e}"
    );

    let o = xtask(&["reference", "--scenario", "/nonexistent/scenario.ron"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/scenario.ron"));

    let o = xtask(&[
        "reference",
        "--scenario",
        &scenario("paper-gait.ron"),
        "--dt",
        "-1",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--dt"));
}

#[test]
fn the_fast_example_gaits_run() {
    for name in ["gait-0.6.ron", "gait-1.0.ron"] {
        let o = xtask(&["reference", "--scenario", &scenario(name), "--csv"]);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let out = stdout(&o);
        let rows = rows(&out);
        let (x0, x1): (f64, f64) = (
            rows[0][18].parse().unwrap(),
            rows.last().unwrap()[18].parse().unwrap(),
        );
        let (t0, t1): (f64, f64) = (
            rows[0][0].parse().unwrap(),
            rows.last().unwrap()[0].parse().unwrap(),
        );
        let v = (x1 - x0) / (t1 - t0);
        let want = if name == "gait-0.6.ron" { 0.6 } else { 1.0 };
        assert!((v - want).abs() < 0.02, "{name}: mean hip speed {v}");
    }
}

/// `initial_state: Periodic` (walker-sim's scenario form) starts the
/// reference at the gait's own periodic start; a misspelled identifier is
/// refused naming the field.
#[test]
fn a_periodic_initial_state_starts_at_the_gaits_periodic_start() {
    let gait = traj_gen::GaitParams::paper();
    let model = biped_model::BipedModel::new(biped_model::ModelParams::default()).unwrap();
    let p = traj_gen::InitialState::periodic(&model, &gait).unwrap();
    for (k, text) in [
        format!("Scenario(\n    name: \"p\",\n    initial_state: Periodic,\n    {GAIT},\n)\n"),
        format!("(\n    {GAIT},\n    initial_state: Periodic,\n)\n"),
    ]
    .iter()
    .enumerate()
    {
        let path = temp_file(&format!("periodic{k}.ron"), text);
        let o = xtask(&["reference", "--scenario", path.to_str().unwrap(), "--csv"]);
        assert!(o.status.success(), "{k}: {}", stderr(&o));
        let first = rows(&stdout(&o))[0].clone();
        for i in 0..5 {
            let th: f64 = first[3 + i].parse().unwrap();
            assert!(
                (th - p.theta_deg[i].to_radians()).abs() < 1e-9,
                "{k}: θ{} = {th} vs {}",
                i + 1,
                p.theta_deg[i].to_radians()
            );
        }
        // not the seed's start
        let th1: f64 = first[3].parse().unwrap();
        assert!((th1 - THETA_DEG[0].to_radians()).abs() > 1e-3);
    }
    let path = temp_file(
        "periodik.ron",
        &format!("(\n    {GAIT},\n    initial_state: Periodik,\n)\n"),
    );
    let o = xtask(&["reference", "--scenario", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("initial_state"), "{}", stderr(&o));
    // a gait with no periodic start (a hip too high for the legs) is
    // refused the way walk refuses it, naming the field and the gait's cause
    let path = temp_file(
        "periodic-unreachable.ron",
        &format!(
            "(\n    {},\n    initial_state: Periodic,\n)\n",
            GAIT.replace("hip_height: 0.58", "hip_height: 1.5")
        ),
    );
    let o = xtask(&["reference", "--scenario", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("field `initial_state`") && e.contains("gait: `hip_height` = 1.5"),
        "{e}"
    );
}

/// A complete scenario is read by walker-sim's loader: scenarios/paper.ron
/// gives the reference of its gait-only twin paper-gait.ron, and a bad value
/// in a section the reference does not use (`seed`) is refused naming it.
#[test]
fn a_complete_scenario_is_loaded_and_validated_as_walk_loads_it() {
    let csv = |path: &str| {
        let o = xtask(&["reference", "--scenario", path, "--csv"]);
        assert!(o.status.success(), "{path}: {}", stderr(&o));
        stdout(&o)
    };
    let full = csv(&scenario("paper.ron"));
    assert_eq!(full, csv(&scenario("paper-gait.ron")));
    let text = std::fs::read_to_string(scenario("paper.ron")).unwrap();
    assert!(text.contains("\n    seed: 0,"));
    let bad = temp_file(
        "bad-seed.ron",
        &text.replacen("\n    seed: 0,", "\n    seed: \"zero\",", 1),
    );
    let o = xtask(&["reference", "--scenario", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("bad-seed.ron") && e.contains("`seed`"), "{e}");
}
