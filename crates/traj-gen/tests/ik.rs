//! Analytic inverse kinematics: round trip with the forward kinematics,
//! the seed's initial angles, rates and accelerations, errors.

mod common;

use biped_model::{seed_initial_state, Vec2, Vec5};
use common::model;
use proptest::prelude::*;
use traj_gen::{
    inverse_kinematics, inverse_kinematics_accelerations, inverse_kinematics_full,
    inverse_kinematics_rates, IkError, Leg, TaskState,
};

fn wrap(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    a - two_pi * (a / two_pi).round()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Over the reachable workspace (knees in [0.05, 2.0] rad, bent
    /// forward), FK(IK(hip, tip)) returns hip and tip to 1e-9 and IK(FK(θ)) = θ.
    #[test]
    fn fk_of_ik_returns_hip_and_tip(theta in test_support::angles()) {
        let m = model();
        let p = m.points(&theta);
        let ik = inverse_kinematics(&m, p.hip, p.tip, theta[2]).unwrap();
        let q = m.points(&ik);
        prop_assert!((q.hip - p.hip).amax() < 1e-9, "hip {:?} vs {:?}", q.hip, p.hip);
        prop_assert!((q.tip - p.tip).amax() < 1e-9, "tip {:?} vs {:?}", q.tip, p.tip);
        for k in 0..5 {
            prop_assert!(wrap(ik[k] - theta[k]).abs() < 1e-9, "θ{} {} vs {}", k + 1, ik[k], theta[k]);
        }
    }

    /// The rates and accelerations through the leg Jacobians invert the
    /// forward differential kinematics: task velocities J θ̇ give back θ̇,
    /// task accelerations J θ̈ + J̇θ̇ give back θ̈.
    #[test]
    fn rates_and_accelerations_invert_the_jacobians(
        theta in test_support::angles(),
        thd in test_support::rates(3.0),
        thdd in test_support::rates(30.0),
    ) {
        let m = model();
        let jh = m.hip_jacobian(&theta);
        let jt = m.tip_jacobian(&theta);
        let hip_vel = jh * thd;
        let tip_vel = jt * thd;
        // hip J̇θ̇ = Σ_{k=1,2} l_k (−s_k, −c_k) θ̇_k²
        let mut hip_bias = Vec2::zeros();
        for k in 0..2 {
            hip_bias += Vec2::new(-theta[k].sin(), -theta[k].cos()) * (m.l[k] * thd[k] * thd[k]);
        }
        let hip_acc = jh * thdd + hip_bias;
        let tip_acc = jt * thdd + m.tip_jdot_thetadot(&theta, &thd);
        let r = inverse_kinematics_rates(&m, &theta, hip_vel, tip_vel, thd[2]).unwrap();
        prop_assert!((r - thd).amax() < 1e-8 * (1.0 + thd.amax()), "{r:?} vs {thd:?}");
        let a = inverse_kinematics_accelerations(&m, &theta, &thd, hip_acc, tip_acc, thdd[2]).unwrap();
        prop_assert!((a - thdd).amax() < 1e-7 * (1.0 + thdd.amax()), "{a:?} vs {thdd:?}");
        let p = m.points(&theta);
        let full = inverse_kinematics_full(&m, &TaskState {
            hip: p.hip, hip_vel, hip_acc, tip: p.tip, tip_vel, tip_acc,
            trunk: theta[2], trunk_rate: thd[2], trunk_acc: thdd[2],
        }).unwrap();
        prop_assert!((full.thetaddot - thdd).amax() < 1e-7 * (1.0 + thdd.amax()));
    }
}

/// Spec Section 14: hip (−0.15, 0.59), feet at 0 and −0.36, upright trunk
/// give the seed's initial angles to 0.01°.
#[test]
fn seed_posture_gives_the_seed_angles() {
    let m = model();
    let th = inverse_kinematics(&m, Vec2::new(-0.15, 0.59), Vec2::new(-0.36, 0.0), 0.0).unwrap();
    let (seed, _) = seed_initial_state();
    for k in 0..5 {
        let err = (th[k] - seed[k]).to_degrees().abs();
        assert!(
            err < 0.01,
            "θ{}: {}° vs {}° (error {err}°)",
            k + 1,
            th[k].to_degrees(),
            seed[k].to_degrees()
        );
    }
}

#[test]
fn unreachable_targets_are_errors_naming_the_leg() {
    let m = model();
    let e = inverse_kinematics(&m, Vec2::new(0.2, 0.7), Vec2::new(0.0, 0.0), 0.0).unwrap_err();
    assert!(
        matches!(
            e,
            IkError::Unreachable {
                leg: Leg::Stance,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("stance leg"), "{e}");
    let e = inverse_kinematics(&m, Vec2::new(0.0, 0.55), Vec2::new(-0.8, 0.0), 0.0).unwrap_err();
    assert!(
        matches!(
            e,
            IkError::Unreachable {
                leg: Leg::Swing,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(
        e.to_string().contains("swing leg") && e.to_string().contains("acos"),
        "{e}"
    );
    // exactly stretched: the knee would straighten
    let l = m.l[0] + m.l[1];
    let e = inverse_kinematics(&m, Vec2::new(0.0, l), Vec2::new(-0.2, 0.0), 0.0).unwrap_err();
    assert!(
        matches!(
            e,
            IkError::KneeStraight {
                leg: Leg::Stance,
                ..
            }
        ),
        "{e:?}"
    );
    // the hip on the foot
    let e = inverse_kinematics(&m, Vec2::zeros(), Vec2::new(-0.2, 0.0), 0.0).unwrap_err();
    assert!(matches!(e, IkError::Unreachable { .. }), "{e:?}");
    let e =
        inverse_kinematics(&m, Vec2::new(f64::NAN, 0.5), Vec2::new(-0.2, 0.0), 0.0).unwrap_err();
    assert!(matches!(e, IkError::NonFinite { .. }), "{e:?}");
}

#[test]
fn straight_knee_rates_are_errors_not_infinities() {
    let m = model();
    let theta = Vec5::new(0.1, 0.1, 0.0, 0.2, 0.0);
    let e =
        inverse_kinematics_rates(&m, &theta, Vec2::new(0.1, 0.0), Vec2::zeros(), 0.0).unwrap_err();
    assert!(
        matches!(
            e,
            IkError::KneeStraight {
                leg: Leg::Stance,
                ..
            }
        ),
        "{e:?}"
    );
    let theta = Vec5::new(0.1, -0.3, 0.0, 0.2, 0.2);
    let e =
        inverse_kinematics_rates(&m, &theta, Vec2::new(0.1, 0.0), Vec2::zeros(), 0.0).unwrap_err();
    assert!(
        matches!(
            e,
            IkError::KneeStraight {
                leg: Leg::Swing,
                ..
            }
        ),
        "{e:?}"
    );
}
