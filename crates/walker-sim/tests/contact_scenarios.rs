//! `controller.contact` (issue #16) in scenario files: the pairs of
//! scenarios/ differ only in it (and the frictionless pair from the
//! flat-foot pair only in the joint friction), its fields are checked at
//! load with the field named, and a centre-of-pressure group on a point foot
//! is refused. The long-sole pair in closed loop: without the rows the foot
//! tips over the heel at the first lift-off, with them it walks its 10 steps;
//! the long-sole-push pair: without the rows a 60 N hip push tips the foot
//! over the toe and the run falls, with them it walks its 10 steps
//! (docs/contact-constraints.md, "Closed loop"; ~2 s each in the test profile).

use std::path::PathBuf;
use walker_sim::{FootModel, RunOptions, RunResult, RunStatus, Scenario, Simulation};

fn text(name: &str) -> String {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(name);
    std::fs::read_to_string(p).unwrap()
}

fn load(name: &str) -> Scenario {
    Scenario::from_ron(&text(name), name).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn each_pair_differs_only_in_controller_contact() {
    for base in [
        "flat-foot",
        "low-friction",
        "flat-foot-push",
        "flat-foot-frictionless",
        "long-sole",
        "long-sole-push",
        "short-steps",
    ] {
        let off = load(&format!("{base}.ron"));
        let on = load(&format!("{base}-contact.ron"));
        assert!(off.controller.contact.is_off(), "{base}");
        assert!(
            on.controller.contact.normal.is_some()
                && on.controller.contact.friction.is_some()
                && on.controller.contact.cop.is_some(),
            "{base}-contact has every group"
        );
        assert!(matches!(on.plant.foot, FootModel::Flat { .. }));
        let mut want = off.clone();
        want.controller.contact = on.controller.contact;
        want.name = on.name.clone();
        want.description = on.description.clone();
        assert_eq!(on, want, "{base}");
        // the controller's friction coefficient is below the floor's
        let mu_c = on.controller.contact.friction.unwrap().mu;
        assert!(mu_c < on.plant.ground_friction, "{base}");
    }
    let mut ff = load("flat-foot.ron");
    let nf = load("flat-foot-frictionless.ron");
    ff.plant.friction = nf.plant.friction;
    ff.name = nf.name.clone();
    ff.description = nf.description.clone();
    assert_eq!(ff, nf);
}

#[test]
fn bad_contact_groups_are_refused_naming_the_field() {
    let good = text("flat-foot-contact.ron");
    for (old, new, needle) in [
        ("f_min: 20.0", "f_min: -1.0", "contact.normal.f_min"),
        ("mu: 0.6", "mu: 0.0", "contact.friction.mu"),
        (
            "heel: 0.04, toe: 0.10",
            "heel: -0.1, toe: 0.05",
            "contact.cop",
        ),
    ] {
        assert_eq!(good.matches(old).count(), 1, "{old}");
        let e = Scenario::from_ron(&good.replacen(old, new, 1), "bad.ron")
            .expect_err(new)
            .to_string();
        assert!(e.contains(needle) && e.contains("controller"), "{e}");
    }
    // a centre-of-pressure group on the point foot
    let point = good.replacen("foot: Flat(heel: 0.05, toe: 0.12),", "foot: Point,", 1);
    let e = Scenario::from_ron(&point, "bad.ron")
        .expect_err("point foot")
        .to_string();
    assert!(e.contains("controller.contact.cop"), "{e}");
}

/// The gait pairs of the closed-loop table share the plant, the gait and
/// its periodic start, and keep the controller's sole inside the plant's.
#[test]
fn the_gait_pairs_keep_the_rows_inside_the_sole() {
    for base in ["long-sole", "long-sole-push", "short-steps"] {
        let on = load(&format!("{base}-contact.ron"));
        let FootModel::Flat { heel, toe } = on.plant.foot else {
            panic!("{base}: flat foot")
        };
        let cop = on.controller.contact.cop.unwrap();
        assert!(cop.heel < heel && cop.toe < toe, "{base}");
        // the same periodic start: the same gait as the reference planner's
        let model = biped_model::BipedModel::new(on.model).unwrap();
        let p = traj_gen::InitialState::periodic(&model, &on.gait).unwrap();
        for k in 0..5 {
            assert!(
                (on.initial_state.theta_deg[k] - p.theta_deg[k]).abs() < 1e-6,
                "{base}"
            );
            assert!(
                (on.initial_state.thetadot[k] - p.thetadot[k]).abs() < 1e-6,
                "{base}"
            );
        }
    }
}

fn walk(name: &str) -> RunResult {
    Simulation::new(&load(name), &RunOptions::default())
        .unwrap_or_else(|e| panic!("{e}"))
        .run(|_, _| {})
}

/// Issue #16 item 4 (observer on), with the plant's centre of pressure
/// including the ankle's joint friction (docs/plant.md): without the rows
/// the foot tips over the heel at the first lift-off for 2 ms, within the
/// tolerance (measured: p = −0.0737 m, heel at 0.07 m; with the actuator's
/// torque alone in p it was `fell` there); with them no violation at all.
#[test]
fn the_long_sole_pair_tips_briefly_without_the_rows_and_not_with_them() {
    let off = walk("long-sole.ron").summary;
    assert_eq!(
        off.status,
        RunStatus::CompletedWithViolations,
        "{:?}",
        off.cause
    );
    let cause = off.cause.unwrap();
    assert!(
        cause.contains("stance foot tipped over the heel"),
        "{cause}"
    );
    assert!(off.contact_violations >= 1);
    let on = walk("long-sole-contact.ron").summary;
    assert_eq!(on.status, RunStatus::Completed, "{:?}", on.cause);
    assert_eq!((on.steps_completed, on.contact_violations), (10, 0));
}

/// Issue #16 item 4, `fell` turned into `completed` (observer on): a 60 N
/// forward hip push for 0.2 s at 40 % of step 3. Without the rows the NMPC
/// answers with an ankle torque that puts the centre of pressure past the
/// 0.19 m toe and the foot tips over it (measured: t = 3.580 s, the same at
/// a plant step of 0.5 ms); with them the run walks its 10 steps with no
/// contact violation.
#[test]
fn the_rows_turn_the_push_that_tips_the_foot_into_a_completed_walk() {
    let off = walk("long-sole-push.ron").summary;
    assert_eq!(off.status, RunStatus::Fell, "{:?}", off.cause);
    let cause = off.cause.unwrap();
    assert!(cause.contains("stance foot tipped over the toe"), "{cause}");
    assert!(off.steps_completed < 10);
    let on = walk("long-sole-push-contact.ron").summary;
    assert_eq!(on.status, RunStatus::Completed, "{:?}", on.cause);
    assert_eq!((on.steps_completed, on.contact_violations), (10, 0));
}
