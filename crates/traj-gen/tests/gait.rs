//! Gait parameters: RON loading, validation with errors naming the field,
//! feasible gaits at 0.3, 0.6 and 1.0 m/s.

mod common;

use biped_model::relative_angles;
use common::{gait_06, gait_10, model};
use traj_gen::{GaitError, GaitParams, InitialState, Reference, KNEE_MIN};

const PAPER_RON: &str = "(
    step_length: 0.36, step_period: 1.2, dsp_fraction: 0.2,
    hip_height: 0.58, hip_height_amplitude: 0.0, hip_offset: -0.216,
    clearance: 0.04, trunk_angle: 0.0, steps: 10,
)";

#[test]
fn gait_and_initial_state_load_from_ron() {
    let g: GaitParams = ron::from_str(PAPER_RON).unwrap();
    assert_eq!(g, GaitParams::paper());
    let s: InitialState = ron::from_str(
        "(theta_deg: (1.18, -31.29, 0.0, -10.19, -28.14), thetadot: (1.03, -0.16, 0.0, -1.09, 0.1))",
    )
    .unwrap();
    assert_eq!(s, InitialState::seed());
}

#[test]
fn unknown_and_missing_fields_are_rejected() {
    let unknown = PAPER_RON.replace("steps: 10,", "steps: 10, speed: 1.0,");
    let e = ron::from_str::<GaitParams>(&unknown)
        .unwrap_err()
        .to_string();
    assert!(e.contains("speed"), "{e}");
    let missing = PAPER_RON.replace("clearance: 0.04,", "");
    let e = ron::from_str::<GaitParams>(&missing)
        .unwrap_err()
        .to_string();
    assert!(e.contains("clearance"), "{e}");
}

fn rejected(g: GaitParams) -> GaitError {
    let e = g.validate(&model()).unwrap_err();
    // the same error from the reference constructor, never a NaN reference
    let e2 = Reference::new(&model(), &g, &InitialState::seed()).unwrap_err();
    assert_eq!(e2.to_string(), e.to_string());
    e
}

#[test]
fn a_step_too_long_names_step_length() {
    let e = rejected(GaitParams {
        step_length: 0.9,
        ..GaitParams::paper()
    });
    assert_eq!(e.field_name(), Some("step_length"), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("step_length") && msg.contains("rear leg needs") && msg.contains("0.6338"),
        "{msg}"
    );
}

#[test]
fn a_hip_too_high_names_hip_height() {
    let e = rejected(GaitParams {
        hip_height: 0.7,
        ..GaitParams::paper()
    });
    assert_eq!(e.field_name(), Some("hip_height"), "{e}");
    assert!(e.to_string().contains("too high to reach"), "{e}");
}

#[test]
fn a_dsp_fraction_outside_the_unit_interval_names_dsp_fraction() {
    for d in [1.2, 0.0, 1.0, -0.1, f64::NAN] {
        let e = rejected(GaitParams {
            dsp_fraction: d,
            ..GaitParams::paper()
        });
        assert_eq!(e.field_name(), Some("dsp_fraction"), "{e}");
        assert!(e.to_string().contains("(0, 1)"), "{e}");
    }
}

#[test]
fn other_bad_fields_are_named() {
    let p = GaitParams::paper();
    let cases: [(GaitParams, &str); 8] = [
        (GaitParams { steps: 0, ..p }, "steps"),
        (
            GaitParams {
                step_period: 0.0,
                ..p
            },
            "step_period",
        ),
        (
            GaitParams {
                step_length: -0.1,
                ..p
            },
            "step_length",
        ),
        (
            GaitParams {
                clearance: f64::NAN,
                ..p
            },
            "clearance",
        ),
        (
            GaitParams {
                hip_height_amplitude: 0.1,
                ..p
            },
            "hip_height_amplitude",
        ),
        (
            GaitParams {
                hip_offset: -0.5,
                ..p
            },
            "hip_offset",
        ),
        (
            GaitParams {
                trunk_angle: 2.0,
                ..p
            },
            "trunk_angle",
        ),
        (
            GaitParams {
                hip_offset: f64::INFINITY,
                ..p
            },
            "hip_offset",
        ),
    ];
    for (g, field) in cases {
        let e = rejected(g);
        assert_eq!(e.field_name(), Some(field), "{e}");
        assert!(e.to_string().contains(field), "{e}");
    }
}

/// The seed's own numbers (hip at 0.59 m, −0.15 m from the front foot at the
/// start of a 0.24 s double support) are geometrically infeasible: the rear
/// leg would need 0.654 m at lift-off.
#[test]
fn the_literal_seed_numbers_are_rejected_with_the_reason() {
    let e = rejected(GaitParams {
        hip_height: 0.59,
        hip_offset: -0.15,
        ..GaitParams::paper()
    });
    assert_eq!(e.field_name(), Some("dsp_fraction"), "{e}");
    assert!(
        e.to_string().contains("at lift-off") && e.to_string().contains("0.6539"),
        "{e}"
    );
}

/// A gait that passes the analytic reach checks but straightens a knee
/// between them is caught by the dense check, naming time and joint.
#[test]
fn a_straightening_knee_is_reported_with_time_and_joint() {
    let e = rejected(GaitParams {
        hip_height: 0.59,
        ..GaitParams::paper()
    });
    match &e {
        GaitError::JointLimit {
            joint, value, t, ..
        } => {
            assert_eq!(*joint, "swing knee q4");
            assert!(*value < KNEE_MIN && *t > 0.24 && *t < 0.4, "{e}");
        }
        other => panic!("expected a knee limit, got {other}"),
    }
    let msg = e.to_string();
    assert!(
        msg.contains("swing knee q4") && msg.contains("t = 0.30") && msg.contains("straighten"),
        "{msg}"
    );
}

/// Mean speed of the steady part (steps 2..) from the hip motion.
fn mean_speed(r: &Reference) -> f64 {
    let s = r.steps();
    let (a, b) = (s[2].start, s[s.len() - 1].touchdown);
    (r.sample(b - 1e-9).hip.x - r.sample(a).hip.x) / (b - 1e-9 - a)
}

fn min_knee(r: &Reference) -> f64 {
    let mut q = f64::INFINITY;
    let mut t = 0.0;
    while t < r.end_time() {
        let qq = relative_angles(&r.sample(t).theta);
        q = q.min(qq[1]).min(qq[4]);
        t += 0.002;
    }
    q
}

#[test]
fn gaits_at_03_06_and_10_mps_are_generated_and_validated() {
    let m = model();
    for (g, v) in [
        (GaitParams::paper(), 0.3),
        (gait_06(), 0.6),
        (gait_10(), 1.0),
    ] {
        g.validate(&m).unwrap();
        assert!((g.speed() - v).abs() < 1e-12);
        for init in [
            InitialState::seed(),
            InitialState::periodic(&m, &g).unwrap(),
        ] {
            let r = Reference::new(&m, &g, &init).unwrap_or_else(|e| panic!("{v} m/s: {e}"));
            assert_eq!(r.steps().len(), 10);
            let vm = mean_speed(&r);
            assert!((vm - v).abs() < 1e-6, "{v} m/s gait walks at {vm}");
            let q = min_knee(&r);
            assert!(q >= KNEE_MIN, "{v} m/s: knee {q}");
        }
    }
}

#[test]
fn the_periodic_initial_state_starts_without_transient() {
    let m = model();
    for g in [GaitParams::paper(), gait_06(), gait_10()] {
        let init = InitialState::periodic(&m, &g).unwrap();
        let r = Reference::new(&m, &g, &init).unwrap();
        let s = r.steps();
        assert_eq!(s[0].start, 0.0);
        assert!((s[0].liftoff - g.dsp_duration()).abs() < 1e-9, "{:?}", s[0]);
        assert!((s[0].touchdown - g.step_period).abs() < 1e-9);
        // step 0 and step 3 are the same motion, shifted by 3 steps
        for u in [0.1, 0.37, 0.8] {
            let a = r.sample(u * g.step_period);
            let b = r.sample(s[3].start + u * g.step_period);
            assert!(
                (a.theta - b.theta).amax() < 1e-7,
                "{:?} vs {:?}",
                a.theta,
                b.theta
            );
            assert!((b.hip.x - a.hip.x - 3.0 * g.step_length).abs() < 1e-9);
        }
    }
}

#[test]
fn bad_initial_states_name_initial_state() {
    let m = model();
    let g = GaitParams::paper();
    let mut lifted = InitialState::seed();
    lifted.theta_deg[4] -= 3.0; // rear foot off the ground by centimetres
    let mut backwards = InitialState::seed();
    backwards.theta_deg[3] = -40.0; // swing knee bent backwards
    let mut nan = InitialState::seed();
    nan.thetadot[1] = f64::NAN;
    for (init, what) in [
        (lifted, "height"),
        (backwards, "bent forward"),
        (nan, "not finite"),
    ] {
        let e = Reference::new(&m, &g, &init).unwrap_err();
        assert_eq!(e.field_name(), Some("initial_state"), "{e}");
        let msg = e.to_string();
        assert!(
            msg.starts_with("`initial_state`") && msg.contains(what),
            "{msg}"
        );
    }
}
