//! The scenario files: every file in scenarios/ loads, the variants differ
//! from scenarios/paper.ron only where they say, the fast gaits start from
//! their periodic state, and bad files give errors naming the file and the
//! field.

use biped_model::{BipedModel, ModelParams};
use ndo::ObserverKind;
use std::path::PathBuf;
use traj_gen::{GaitParams, InitialState, Reference};
use walker_sim::{Mismatch, PushPoint, Scenario};

const PAPER: &str = include_str!("../../../scenarios/paper.ron");

/// Files of scenarios/ that are not full scenarios: the gait-only input of
/// `cargo xtask reference` (fields `gait`, `initial_state`, optional `model`).
const GAIT_ONLY: [&str; 3] = ["gait-0.6.ron", "gait-1.0.ron", "paper-gait.ron"];

fn scenario_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

fn ron_files() -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = std::fs::read_dir(scenario_dir())
        .expect("scenarios/ exists")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read_to_string(&p).unwrap())
        })
        .collect();
    v.sort();
    v
}

fn load(name: &str) -> Scenario {
    let text = std::fs::read_to_string(scenario_dir().join(name)).unwrap();
    Scenario::from_ron(&text, name).unwrap_or_else(|e| panic!("{e}"))
}

/// The gait-only format, read the way `cargo xtask reference` reads it: a
/// map whose fields are converted one by one (so `[..]` arrays are accepted
/// and `model` may be written without `Some`).
struct GaitOnly {
    model: ModelParams,
    gait: GaitParams,
    init: InitialState,
}

fn parse_gait_only(name: &str, text: &str) -> GaitOnly {
    let value: ron::Value = ron::from_str(text).unwrap_or_else(|e| panic!("{name}: {e}"));
    let ron::Value::Map(map) = value else {
        panic!("{name}: not a struct")
    };
    for (k, _) in map.iter() {
        let ron::Value::String(k) = k else {
            panic!("{name}: non-string key")
        };
        assert!(
            ["model", "gait", "initial_state"].contains(&k.as_str()),
            "{name}: unexpected field `{k}` in a gait-only file"
        );
    }
    fn field<T: serde::de::DeserializeOwned>(name: &str, map: &ron::Map, f: &str) -> Option<T> {
        let v = map.get(&ron::Value::String(f.to_string()))?.clone();
        let v = match v {
            ron::Value::Option(Some(inner)) => *inner,
            ron::Value::Option(None) => return None,
            other => other,
        };
        Some(
            v.into_rust::<T>()
                .unwrap_or_else(|e| panic!("{name}: field `{f}`: {e}")),
        )
    }
    GaitOnly {
        model: field(name, &map, "model").unwrap_or_default(),
        gait: field(name, &map, "gait").unwrap_or_else(|| panic!("{name}: no gait")),
        init: field(name, &map, "initial_state")
            .unwrap_or_else(|| panic!("{name}: no initial_state")),
    }
}

#[test]
fn every_scenario_file_parses_and_validates() {
    let files = ron_files();
    for g in GAIT_ONLY {
        assert!(
            files.iter().any(|(n, _)| n == g),
            "{g} is listed as gait-only but missing"
        );
    }
    let mut full = 0;
    for (name, text) in &files {
        if GAIT_ONLY.contains(&name.as_str()) {
            let g = parse_gait_only(name, text);
            let m = BipedModel::new(g.model).unwrap();
            g.gait
                .validate(&m)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            Reference::new(&m, &g.gait, &g.init).unwrap_or_else(|e| panic!("{name}: {e}"));
            continue;
        }
        let sc = Scenario::from_ron(text, name).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            format!("{}.ron", sc.name),
            *name,
            "scenario name should match the file"
        );
        assert!(!sc.description.is_empty());
        // what run.json stores (the resolved scenario as RON) reads back equal
        let back = Scenario::from_ron(&sc.to_ron(), name).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back, sc, "{name}: to_ron does not round-trip");
        full += 1;
    }
    assert!(full >= 9, "only {full} full scenarios found");
}

/// `sc` with the name and description of paper.ron.
fn renamed(mut sc: Scenario) -> Scenario {
    let p = load("paper.ron");
    sc.name = p.name;
    sc.description = p.description;
    sc
}

#[test]
fn paper_variants_differ_from_paper_only_where_they_say() {
    let paper = load("paper.ron");

    let mut want = paper.clone();
    want.observer.enabled = false;
    assert_eq!(renamed(load("paper-no-ndo.ron")), want);

    let mut want = paper.clone();
    want.plant.mismatch = Mismatch {
        trunk_mass: 1.2,
        leg_mass: 1.0,
        inertia: 1.1,
        ..Mismatch::none()
    };
    assert_eq!(renamed(load("paper-mismatch.ron")), want);

    let push = load("paper-push.ron");
    let mut want = paper.clone();
    want.plant.pushes = push.plant.pushes.clone();
    assert_eq!(renamed(push.clone()), want);
    let [p] = push.plant.pushes[..] else {
        panic!("paper-push.ron should have one push")
    };
    assert_eq!(p.point, PushPoint::Hip);
    assert!(p.force[0] > 0.0 && p.force[1] == 0.0, "forward push");
    // mid single support of step 3 (0-based): in the paper run step 3 lifts
    // off at ~3.72 s and lands at ~4.71 s
    assert!(p.start > 3.8 && p.start + p.duration < 4.6);

    for (file, c) in [("paper-c50.ron", 50.0), ("paper-c500.ron", 500.0)] {
        let mut want = paper.clone();
        want.observer.settings.kind = ObserverKind::Paper { gain: c };
        assert_eq!(renamed(load(file)), want, "{file}");
    }

    let mut want = paper.clone();
    want.observer.settings.kind = ObserverKind::Momentum { gain: 50.0 };
    assert_eq!(renamed(load("paper-momentum.ron")), want);

    // the infeasible-push pair: a trunk push, a tighter stance-hip limit,
    // hard in one file and soft in the other
    let hard = load("paper-push-hip-hard.ron");
    let soft = load("paper-push-hip-soft.ron");
    let mut want = paper.clone();
    want.plant.pushes = hard.plant.pushes.clone();
    want.controller.limits.q_min[2] = -0.75;
    // the push makes the foot land with a pulling impulse: both keep walking
    // to show the hard/soft difference, and report the violations
    want.plant.contact.end_run = false;
    assert_eq!(renamed(hard.clone()), want);
    want.controller.limits.q_soft[2] = nmpc_core::Softness::Soft {
        l1: 1000.0,
        l2: 0.0,
    };
    assert_eq!(renamed(soft), want);
    let [p] = hard.plant.pushes[..] else {
        panic!("one push")
    };
    assert_eq!(p.point, PushPoint::TrunkTop);
}

#[test]
fn a_soft_group_may_start_outside_its_range() {
    // the seed posture has q4 = 0.313 rad; a lower limit of 0.4 rad rejects
    // it when hard, and is accepted when soft (the slack covers it)
    let limits = "q_min: (-0.8, 0.05, -1.2, -1.2, 0.05),";
    error_of(
        limits,
        "q_min: (-0.8, 0.05, -1.2, -1.2, 0.4),",
        &[
            "`initial_state.theta_deg`",
            "q4",
            "violates controller.limits",
        ],
    );
    let text = edited(
        limits,
        "q_min: (-0.8, 0.05, -1.2, -1.2, 0.4), q_soft: (Hard, Hard, Hard, Hard, Soft(l1: 10.0, l2: 0.0)),",
    );
    let sc = Scenario::from_ron(&text, "soft.ron").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(sc.controller.limits.q_min[4], 0.4);
    // an invalid penalty is named with the file
    let bad = edited(
        limits,
        "q_min: (-0.8, 0.05, -1.2, -1.2, 0.05), q_soft: (Hard, Hard, Hard, Hard, Soft(l1: -1.0, l2: 0.0)),",
    );
    let e = Scenario::from_ron(&bad, "bad.ron").unwrap_err().to_string();
    assert!(e.starts_with("bad.ron: ") && e.contains("q_soft[4]"), "{e}");
}

#[test]
fn fast_scenarios_run_their_gait_from_its_periodic_state() {
    let paper = load("paper.ron");
    for (file, gait_file) in [
        ("fast-0.6.ron", "gait-0.6.ron"),
        ("fast-1.0.ron", "gait-1.0.ron"),
    ] {
        let sc = load(file);
        let text = std::fs::read_to_string(scenario_dir().join(gait_file)).unwrap();
        let g = parse_gait_only(gait_file, &text);
        assert_eq!(sc.gait, g.gait, "{file}: gait differs from {gait_file}");
        // gait-1.0.ron has no `model` (spec Section 2 by default, whose rod
        // inertias differ from the written-out ones in the last digit)
        let (a, b) = (sc.model.links(), g.model.links());
        for k in 0..5 {
            for (x, y) in [
                (a[k].mass, b[k].mass),
                (a[k].length, b[k].length),
                (a[k].com, b[k].com),
                (a[k].inertia, b[k].inertia),
            ] {
                assert!(
                    (x - y).abs() <= 1e-12 * y.abs(),
                    "{file}: model differs from {gait_file}"
                );
            }
        }
        assert_eq!(sc.model.gravity, g.model.gravity);
        assert_eq!(sc.model, paper.model);
        let m = BipedModel::new(sc.model).unwrap();
        let periodic = InitialState::periodic(&m, &sc.gait).unwrap();
        for k in 0..5 {
            // pasted to 6 decimals
            assert!(
                (sc.initial_state.theta_deg[k] - periodic.theta_deg[k]).abs() < 1e-6,
                "{file}: theta_deg[{k}] = {} but the periodic state has {}",
                sc.initial_state.theta_deg[k],
                periodic.theta_deg[k]
            );
            assert!(
                (sc.initial_state.thetadot[k] - periodic.thetadot[k]).abs() < 1e-6,
                "{file}: thetadot[{k}] = {} but the periodic state has {}",
                sc.initial_state.thetadot[k],
                periodic.thetadot[k]
            );
        }
        assert_eq!(
            sc.initial_state, g.init,
            "{file}: initial state differs from {gait_file}"
        );
        // the rest is the paper's, except the documented W2 retune
        let mut want = paper.clone();
        want.gait = sc.gait;
        want.initial_state = sc.initial_state;
        want.controller.weights.w2 = nmpc_core::WeightMatrix::Diagonal([1000.0; 5]);
        assert_eq!(renamed(sc), want, "{file}");
    }
}

// ---- bad files ------------------------------------------------------------

/// paper.ron with `old` (which must occur exactly once) replaced by `new`.
fn edited(old: &str, new: &str) -> String {
    assert_eq!(
        PAPER.matches(old).count(),
        1,
        "`{old}` is not unique in paper.ron"
    );
    PAPER.replacen(old, new, 1)
}

/// The error of loading the edited text as `bad.ron`, checked to name the
/// file and to contain every one of `needles`.
fn error_of(old: &str, new: &str, needles: &[&str]) -> String {
    let err = match Scenario::from_ron(&edited(old, new), "bad.ron") {
        Ok(_) => panic!("`{old}` -> `{new}` was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(
        err.starts_with("bad.ron: "),
        "error does not name the file: {err}"
    );
    for n in needles {
        assert!(err.contains(n), "error should contain `{n}`: {err}");
    }
    err
}

#[test]
fn unknown_key_is_named() {
    error_of(
        "    seed: 0,",
        "    sed: 0,",
        &["`sed`", "Scenario", "expected one of"],
    );
    error_of(
        "gravity: 9.81",
        "gravty: 9.81",
        &["field `model`", "`gravty`"],
    );
}

#[test]
fn missing_field_is_named() {
    error_of("    seed: 0,\n", "", &["missing field named `seed`"]);
    error_of(
        "        max_overrun: 0.5,\n",
        "",
        &["field `simulation`", "missing field named `max_overrun`"],
    );
}

#[test]
fn wrong_type_names_the_field() {
    error_of(
        "    seed: 0,",
        "    seed: \"zero\",",
        &["field `seed`", "Expected integer"],
    );
    error_of(
        "        dt: 0.001,",
        "        dt: \"1ms\",",
        &["field `simulation.dt`", "Expected float"],
    );
    // inside an enum variant and an option; an integer where a float is due
    error_of(
        "Paper(gain: 200.0)",
        "Paper(gain: true)",
        &["field `observer.settings.kind.gain`"],
    );
    error_of(
        "estimate_limit: Some(100.0)",
        "estimate_limit: Some(\"100\")",
        &["field `observer.settings.estimate_limit`"],
    );
    error_of("steps: 10,", "steps: 10.5,", &["field `gait.steps`"]);
}

#[test]
fn np_below_nc_is_rejected() {
    error_of(
        "np: 20, nc: 10",
        "np: 5, nc: 10",
        &["`controller`", "`horizon.np`", "Np = 5 must be >= Nc = 10"],
    );
}

#[test]
fn non_positive_dt_is_rejected() {
    error_of(
        "        dt: 0.001,",
        "        dt: 0.0,",
        &["`simulation.dt`", "must be a finite number > 0"],
    );
    error_of(
        "horizon: (np: 20, nc: 10, dt: 0.01)",
        "horizon: (np: 20, nc: 10, dt: -0.01)",
        &["`controller`", "`horizon.dt`"],
    );
}

#[test]
fn control_period_must_be_a_multiple_of_dt() {
    error_of(
        "control_period: 0.01,",
        "control_period: 0.0105,",
        &[
            "`simulation.control_period`",
            "whole multiple of simulation.dt",
        ],
    );
}

#[test]
fn contradictory_limits_are_rejected() {
    error_of(
        "q_min: (-0.8, 0.05, -1.2, -1.2, 0.05)",
        "q_min: (-0.8, 2.5, -1.2, -1.2, 0.05)",
        &["`controller`", "`limits.q_min[1]`", "contradictory"],
    );
    error_of(
        "tau_min: (-100.0, -100.0, -100.0, -100.0, -100.0)",
        "tau_min: (-100.0, -100.0, -100.0, -100.0, 150.0)",
        &["`limits.tau_min[4]`", "contradictory"],
    );
}

#[test]
fn initial_state_outside_the_joint_limits_is_rejected() {
    // θ5 = −10° straightens the swing knee: q4 = θ4 − θ5 = −0.19° < 0.05 rad
    error_of(
        "theta_deg: (1.18, -31.29, 0.0, -10.19, -28.14)",
        "theta_deg: (1.18, -31.29, 0.0, -10.19, -10.0)",
        &[
            "`initial_state.theta_deg`",
            "q4",
            "violates controller.limits",
        ],
    );
}

#[test]
fn unreachable_gait_is_rejected() {
    error_of(
        "step_length: 0.36,",
        "step_length: 0.9,",
        &["`gait`", "`step_length` = 0.9", "rear leg needs"],
    );
}

#[test]
fn non_positive_mass_is_rejected() {
    error_of(
        "trunk: (mass: 14.79,",
        "trunk: (mass: 0.0,",
        &["`model`", "`trunk.mass` must be a finite number > 0"],
    );
    error_of(
        "trunk_mass: 1.0,",
        "trunk_mass: -1.2,",
        &["`plant.mismatch.trunk_mass`"],
    );
}

#[test]
fn per_link_inertia_and_friction_level_are_checked_and_default_to_one() {
    let paper = load("paper.ron");
    assert_eq!(paper.plant.mismatch, Mismatch::none());
    assert_eq!(paper.plant.friction.level, 1.0);
    for (field, bad) in [
        ("trunk_inertia", "0.0"),
        ("leg_inertia", "-1.0"),
        ("trunk_inertia", "inf"),
    ] {
        error_of(
            "inertia: 1.0),",
            &format!("inertia: 1.0, {field}: {bad}),"),
            &[&format!("`plant.mismatch.{field}`"), "> 0"],
        );
    }
    for bad in ["-0.5", "NaN"] {
        error_of(
            "smoothing: 0.01),",
            &format!("smoothing: 0.01, level: {bad}),"),
            &["`plant.friction.level`", ">= 0"],
        );
    }
}

#[test]
fn the_per_link_inertia_factors_multiply_the_overall_one_link_by_link() {
    let text = edited(
        "inertia: 1.0),",
        "inertia: 1.5, trunk_inertia: 2.0, leg_inertia: 0.5),",
    );
    let sc = Scenario::from_ron(&text, "t.ron").unwrap();
    let (n, p) = (sc.model, sc.plant_params());
    assert_eq!(p.trunk.inertia, n.trunk.inertia * 1.5 * 2.0);
    assert_eq!(p.shank.inertia, n.shank.inertia * 1.5 * 0.5);
    assert_eq!(p.thigh.inertia, n.thigh.inertia * 1.5 * 0.5);
    // masses are untouched by the inertia factors
    assert_eq!(
        (p.trunk.mass, p.shank.mass, p.thigh.mass),
        (n.trunk.mass, n.shank.mass, n.thigh.mass)
    );
    let text = edited("smoothing: 0.01),", "smoothing: 0.01, level: 2.5),");
    let sc = Scenario::from_ron(&text, "t.ron").unwrap();
    assert_eq!(sc.plant.friction.effective(), (2.5 * 5.0, 2.5 * 0.6));
}

#[test]
fn nan_weight_is_rejected() {
    error_of(
        "w2: Diagonal((100.0, 100.0",
        "w2: Diagonal((NaN, 100.0",
        &["`controller`", "`weights.w2`", "finite"],
    );
}

/// `NmpcSettings::paper`, the problem the crates' tests build, is the
/// controller of scenarios/paper.ron but for its backend.
#[test]
fn nmpc_settings_paper_is_the_paper_scenarios_problem() {
    let sc = Scenario::from_ron(PAPER, "scenarios/paper.ron").unwrap();
    let c = &sc.controller;
    let built = nmpc_core::NmpcSettings::paper(c.horizon.np, c.horizon.nc, c.solver.clone());
    assert_eq!(&built, c);
}
