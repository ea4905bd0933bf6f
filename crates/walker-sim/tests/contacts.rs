//! Contacts that can fail (issue 17): the centre-of-pressure sign, the ground
//! reaction with pushes, supporting feet that lift, slip or tip ending the
//! run with the cause named, outcomes that are `completed` only without
//! contact violations, and refused foot and friction settings.

use biped_model::{generalized_to_actuator, BipedModel, Phase, Vec2, Vec5};
use walker_sim::{
    centre_of_pressure, stance_centre_of_pressure, FootModel, FrictionKind, FrictionSettings,
    Plant, PlantState, Push, PushPoint, RunOptions, RunResult, RunStatus, Scenario, ScenarioError,
    Simulation,
};

const PAPER: &str = include_str!("../../../scenarios/paper.ron");

fn paper(steps: usize) -> Scenario {
    let mut sc = Scenario::from_ron(PAPER, "scenarios/paper.ron").expect("paper.ron is valid");
    sc.gait.steps = steps;
    sc
}

fn run(sc: &Scenario, ndo: bool) -> RunResult {
    let opts = RunOptions {
        ndo: Some(ndo),
        horizon: Some((10, 5)),
        ..RunOptions::default()
    };
    Simulation::new(sc, &opts)
        .unwrap_or_else(|e| panic!("{e}"))
        .run(|_, _| {})
}

fn no_friction() -> FrictionSettings {
    FrictionSettings {
        kind: FrictionKind::None,
        coulomb: 0.0,
        viscous: 0.0,
        smoothing: 0.01,
        level: 1.0,
    }
}

/// A forward-leaning single-support posture (the swing leg in the air).
fn leaning() -> Vec5 {
    let (mut th, _) = biped_model::seed_initial_state();
    th[0] += 0.45;
    th[1] += 0.45;
    th[2] = 0.1;
    th
}

fn ssp_plant(model: &BipedModel, theta: Vec5, pushes: Vec<Push>) -> Plant {
    let mut sim = paper(1).simulation;
    sim.touchdown_arm_height = 1e3; // never a touchdown
    let state = PlantState {
        t: 0.0,
        theta,
        thetadot: Vec5::zeros(),
        phase: Phase::Ssp,
        step: 0,
        stance_foot: Vec2::zeros(),
        rear_foot: Vec2::zeros(),
    };
    Plant::new(model.clone(), state, no_friction(), pushes, &sim)
}

#[test]
fn the_centre_of_pressure_of_a_statically_leaning_robot_is_under_its_centre_of_mass() {
    let m = BipedModel::new(paper(1).model).unwrap();
    let th = leaning();
    // the static holding torque: τ = R⁻ᵀ G(θ)
    let tau = generalized_to_actuator(&m.gravity_vector(&th));
    let mut plant = ssp_plant(&m, th, Vec::new());
    plant.step(&tau, 1e-5, f64::INFINITY).unwrap();
    let f = plant.outputs().stance_force;
    let x_com = m.com(&plant.state().theta)[0];
    let p = centre_of_pressure(tau[0], f[1]).expect("loaded foot");
    // measured: x_com = p = 0.12092 m (to 6e-17 m), τ1 = −35.36 N m,
    // F = (0, 292.44) N; with the opposite sign p = −x_com
    assert!(x_com > 0.05, "not leaning forward: x_com = {x_com}");
    assert!(tau[0] < 0.0, "a forward lean needs a negative ankle torque");
    assert!(
        (f[1] - m.total_mass * 9.81).abs() < 1e-3 * f[1],
        "F = {f:?}"
    );
    assert!(
        (p - x_com).abs() < 1e-5,
        "centre of pressure {p} m vs centre of mass x {x_com} m"
    );
}

/// The friction law `c tanh(u/ε) + b u` of the scenario (written out here,
/// independently of the plant).
fn friction_law(fr: &FrictionSettings, u: f64) -> f64 {
    fr.coulomb * (u / fr.smoothing).tanh() + fr.viscous * u
}

/// The rate `u > 0` at which the friction law gives `torque` (bisection).
fn creep_rate(fr: &FrictionSettings, torque: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if friction_law(fr, mid) < torque {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn the_centre_of_pressure_of_a_creeping_lean_includes_the_ankle_friction() {
    // The leaning robot with 3 N m less ankle torque than holds it
    // statically: the ankle's joint friction carries the rest while the
    // robot creeps forward at the rate where the friction is 3 N m
    // (only the ankle moves: a rigid rotation about the ankle with the
    // friction on joint rates, the shank alone with it on absolute rates).
    // Quasi-static, so the centre of pressure is under the centre of mass
    // (docs/plant.md); the actuator's torque alone misses it by
    // T_f,ankle / F_y ≈ 1 cm, and the opposite sign of the friction by 2 cm.
    let m = BipedModel::new(paper(1).model).unwrap();
    let th = leaning();
    let deficit = 3.0;
    let mut tau = generalized_to_actuator(&m.gravity_vector(&th));
    tau[0] += deficit; // τ1 < 0 holds the forward lean; this holds less
    for (kind, dir) in [
        (FrictionKind::Relative, [1.0, 1.0, 1.0, -1.0, -1.0]),
        (FrictionKind::Absolute, [1.0, 0.0, 0.0, 0.0, 0.0]),
    ] {
        let mut fr = paper(1).plant.friction;
        fr.kind = kind;
        let w = creep_rate(&fr, deficit);
        let mut sim = paper(1).simulation;
        sim.touchdown_arm_height = 1e3;
        let state = PlantState {
            t: 0.0,
            theta: th,
            thetadot: Vec5::from(dir) * w,
            phase: Phase::Ssp,
            step: 0,
            stance_foot: Vec2::zeros(),
            rear_foot: Vec2::zeros(),
        };
        let mut plant = Plant::new(m.clone(), state, fr, Vec::new(), &sim);
        let (mut worst, mut worst_actuator): (f64, f64) = (0.0, 0.0);
        for _ in 0..20 {
            plant.step(&tau, 1e-3, f64::INFINITY).unwrap();
            let s = plant.state();
            let f = plant.outputs().stance_force;
            let p = stance_centre_of_pressure(&plant, &tau).expect("loaded foot");
            let actuator = centre_of_pressure(tau[0], f[1]).unwrap();
            // the friction term: exactly T_f,ankle / F_y, T_f,ankle = f(θ̇1)
            let t_f = friction_law(&fr, s.thetadot[0]);
            assert!(
                (plant.ankle_friction() - t_f).abs() < 1e-12,
                "{kind:?}: ankle friction {} vs {t_f} N m",
                plant.ankle_friction()
            );
            assert!(
                (p - actuator - t_f / f[1]).abs() < 1e-12,
                "{kind:?}: p = {p}, actuator only {actuator}, T_f/F_y = {}",
                t_f / f[1]
            );
            assert!(
                s.thetadot[0] > 0.0 && t_f > 0.9 * deficit,
                "{kind:?}: T_f = {t_f}"
            );
            let x_com = m.com(&s.theta)[0];
            worst = worst.max((p - x_com).abs());
            worst_actuator = worst_actuator.max((actuator - x_com).abs());
        }
        // measured over 20 ms: |p − x_com| ≤ 7.0e-5 m (Relative; the creep
        // accelerates as the lean grows) and 1.2e-5 m (Absolute); the
        // actuator's torque alone 1.03e-2 m
        println!("{kind:?}: |p − x_com| ≤ {worst:.3e} m, actuator only {worst_actuator:.3e} m");
        assert!(worst < 1e-4, "{kind:?}: p misses x_com by {worst} m");
        assert!(worst_actuator > 8e-3, "{kind:?}: {worst_actuator} m");
    }
}

#[test]
fn the_stance_ground_reaction_during_a_push_is_newton_minus_the_push() {
    let m = BipedModel::new(paper(1).model).unwrap();
    let th = leaning();
    let tau = generalized_to_actuator(&m.gravity_vector(&th));
    let push = Push {
        point: PushPoint::Hip,
        force: [80.0, 30.0],
        start: 0.0,
        duration: 1.0,
    };
    let mut plant = ssp_plant(&m, th, vec![push]);
    // the centre of mass along the trajectory, differentiated twice
    let h = 1e-4;
    let mut com = vec![m.com(&th)];
    let mut forces = vec![];
    for _ in 0..40 {
        plant.step(&tau, h, f64::INFINITY).unwrap();
        com.push(m.com(&plant.state().theta));
        forces.push(plant.outputs().stance_force);
    }
    let g = Vec2::new(0.0, 9.81);
    let f_push = Vec2::new(80.0, 30.0);
    let mut worst: f64 = 0.0;
    for k in 1..com.len() - 1 {
        let acc = (com[k + 1] - com[k] * 2.0 + com[k - 1]) / (h * h);
        let independent = (acc + g) * m.total_mass - f_push;
        worst = worst.max((forces[k - 1] - independent).norm());
    }
    // measured: 8.6e-6 N (finite differences at 0.1 ms); without −ΣF_push
    // the difference is |F_push| = 85 N
    assert!(worst < 1.0, "ground reaction differs by {worst} N");
}

#[test]
fn an_upward_push_lifts_the_stance_foot_and_the_run_ends_there() {
    // 400 N up at the hip (the robot weighs 292 N) for 50 ms in mid swing
    let mut sc = paper(1);
    sc.plant.pushes = vec![Push {
        point: PushPoint::Hip,
        force: [0.0, 400.0],
        start: 0.5,
        duration: 0.05,
    }];
    let r = run(&sc, true);
    let s = &r.summary;
    assert_eq!(s.status, RunStatus::Fell, "{:?}", s.cause);
    let cause = s.fall_reason.as_deref().unwrap();
    assert!(
        cause.starts_with("stance foot lifted at t = 0.50"),
        "{cause}"
    );
    // measured: "stance foot lifted at t = 0.5080 s: normal force -40.36 N
    // <= 0 (violated for 3.0 ms, tolerance 2.0 ms)", the run ends at 0.510 s
    assert!(s.sim_time_s < 0.52, "ended at {} s", s.sim_time_s);
    assert!(s.contact_violations >= 1);
}

#[test]
fn a_slippery_floor_makes_a_supporting_foot_slip() {
    // measured: "stance foot slipped at t = 0.0010 s: outside the friction
    // cone: |Fx| = 53.92 N > μ Fy = 22.50 N" (in the first double support)
    let mut sc = paper(1);
    sc.plant.ground_friction = 0.1;
    let r = run(&sc, true);
    let s = &r.summary;
    assert_eq!(s.status, RunStatus::Fell, "{:?}", s.cause);
    let cause = s.fall_reason.as_deref().unwrap();
    assert!(cause.contains("foot slipped"), "{cause}");
    assert!(cause.contains("friction cone"), "{cause}");
}

#[test]
fn a_flat_foot_with_a_three_centimetre_toe_tips_over_the_toe() {
    // the paper gait needs its centre of pressure 0.14 m behind the ankle
    // right after the first lift-off (a 5 cm heel tips there, at 0.021 s):
    // with a long heel the 3 cm toe is what fails; measured: "stance foot
    // tipped over the toe at t = 0.4210 s: centre of pressure 0.0340 m ahead
    // of the ankle, toe at 0.0300 m"
    let mut sc = paper(1);
    sc.plant.foot = FootModel::Flat {
        heel: 0.25,
        toe: 0.03,
    };
    let r = run(&sc, true);
    let s = &r.summary;
    assert_eq!(s.status, RunStatus::Fell, "{:?}", s.cause);
    let cause = s.fall_reason.as_deref().unwrap();
    assert!(
        cause.starts_with("stance foot tipped over the toe"),
        "{cause}"
    );
    // the same walk on a point foot: completed, its centre of pressure
    // reaching far beyond 3 cm
    let point = run(&paper(1), true);
    assert_eq!(point.summary.status, RunStatus::Completed);
    assert!(point.summary.max_cop_offset_m > 0.03);
}

#[test]
fn violations_within_the_tolerance_do_not_leave_a_run_completed() {
    // μ = 0.1 for long enough to be counted, never long enough to end the run
    let mut sc = paper(1);
    sc.plant.ground_friction = 0.1;
    sc.plant.contact.tolerance = 10.0;
    let r = run(&sc, true);
    let s = &r.summary;
    assert!(s.contact_violations > 0);
    assert!(s.contact_violation_time_s > 0.0);
    assert_eq!(s.status, RunStatus::CompletedWithViolations);
    let cause = s.cause.as_deref().unwrap();
    assert!(cause.contains("contact violations"), "{cause}");
}

#[test]
fn the_paper_run_without_observer_is_completed_only_without_contact_violations() {
    let opts = RunOptions {
        ndo: Some(false),
        ..RunOptions::default()
    };
    let r = Simulation::new(&paper(2), &opts).unwrap().run(|_, _| {});
    let s = &r.summary;
    assert_eq!(
        s.status == RunStatus::Completed,
        s.contact_violations == 0 && s.steps_completed == 2,
        "status {} with {} contact violations, {} steps ({:?})",
        s.status,
        s.contact_violations,
        s.steps_completed,
        s.cause
    );
    if s.status == RunStatus::Completed {
        assert_eq!(s.contact_violation_time_s, 0.0);
    }
    // the late touchdowns are re-phased, not tracked on a stale schedule
    assert_eq!(s.rephase_failures, 0, "{:?}", s.cause);
    assert!(
        s.touchdown_timing_error_ms.max_abs > 100.0,
        "{:?}",
        s.touchdown_timing_error_ms
    );
    assert!(s.rms_tracking_error_nominal_deg_all > s.rms_tracking_error_deg_all);
}

fn invalid_field(text: &str) -> String {
    match Scenario::from_ron(text, "x.ron") {
        Err(ScenarioError::Invalid { field, .. }) => field,
        other => panic!("expected a field error, got {other:?}"),
    }
}

#[test]
fn feet_without_length_and_floors_without_friction_are_refused() {
    let flat = |heel: &str, toe: &str| {
        PAPER.replace(
            "foot: Point,",
            &format!("foot: Flat(heel: {heel}, toe: {toe}),"),
        )
    };
    assert!(Scenario::from_ron(&flat("0.05", "0.15"), "x.ron").is_ok());
    assert_eq!(invalid_field(&flat("0.0", "0.0")), "plant.foot");
    assert_eq!(invalid_field(&flat("-0.05", "0.15")), "plant.foot.heel");
    assert_eq!(invalid_field(&flat("0.05", "-0.1")), "plant.foot.toe");
    assert_eq!(invalid_field(&flat("0.05", "inf")), "plant.foot.toe");
    for mu in ["0.0", "-0.5"] {
        let t = PAPER.replace("ground_friction: 0.8,", &format!("ground_friction: {mu},"));
        assert_eq!(invalid_field(&t), "plant.ground_friction");
    }
    let t = PAPER.replace("tolerance: 0.002", "tolerance: -1.0");
    assert_eq!(invalid_field(&t), "plant.contact.tolerance");
}
