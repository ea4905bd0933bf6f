//! `controller.contact` (issue #16) in scenario files: the pairs of
//! scenarios/ differ only in it (and the frictionless pair from the
//! flat-foot pair only in the joint friction), its fields are checked at
//! load with the field named, and a centre-of-pressure group on a point foot
//! is refused.

use std::path::PathBuf;
use walker_sim::{FootModel, Scenario};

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
