//! The fixed frame: its maps to the spec's labels are exact inverses, link
//! and joint angles convert both ways, the angles mean the geometry the
//! docs say (checked against the model's kinematics) and the torques are
//! conjugate to the joint angles (the same power as the spec's τ · q̇).

use biped_control::{JointAngles, JointState, JointTorques, Leg, LinkAngles};
use biped_model::{r_matrix, BipedModel, ModelParams, Vec2, Vec5};
use ndo::Measurement;
use proptest::prelude::*;
use test_support::{angles, rates, torques};

fn leg() -> impl Strategy<Value = Leg> {
    prop_oneof![Just(Leg::Left), Just(Leg::Right)]
}

fn links() -> impl Strategy<Value = LinkAngles> {
    prop::array::uniform5(-3.0..3.0f64).prop_map(LinkAngles::from_array)
}

/// The link's lower→upper direction for a pitch `a` (the docs' definition).
fn up(a: f64) -> Vec2 {
    Vec2::new(a.sin(), a.cos())
}

proptest! {
    #[test]
    fn the_label_maps_are_exact_inverses(theta in angles(), v in rates(5.0), tau in torques(80.0), stance in leg()) {
        let m = Measurement::new(theta, v);
        let j = JointState::from_labels(&m, stance);
        let back = j.to_labels(stance);
        prop_assert_eq!(back.theta, theta);
        prop_assert_eq!(back.thetadot, v);
        let t = JointTorques::from_labels(&tau, stance);
        prop_assert_eq!(t.to_labels(stance), tau);
        prop_assert_eq!(t.leg(stance.other()).ankle, 0.0, "the swing ankle is not actuated");
        // the other stance is the mirror image
        prop_assert_eq!(JointState::from_labels(&m, stance.other()), j.mirrored());
        prop_assert_eq!(JointTorques::from_labels(&tau, stance.other()), t.mirrored());
    }

    #[test]
    fn link_and_joint_angles_round_trip(a in links()) {
        let back = a.to_joints().to_links();
        let (x, y) = (a.to_array(), back.to_array());
        for k in 0..5 {
            prop_assert!((x[k] - y[k]).abs() <= 1e-14 * (1.0 + x[k].abs()), "{k}: {} vs {}", x[k], y[k]);
        }
        let q = JointAngles::from_array([0.1, -0.4, 0.7, 0.2, 0.05]);
        let r = q.to_links().to_joints().to_array();
        for k in 0..5 {
            prop_assert!((r[k] - q.to_array()[k]).abs() < 1e-15);
        }
        let js = JointState { angles: a, rates: a.mirrored() };
        let (qa, qr) = js.to_joints();
        let js2 = JointState::from_joints(&qa, &qr);
        prop_assert!((js2.rates.left_shank - js.rates.left_shank).abs() < 1e-14);
    }

    #[test]
    fn the_pitches_are_the_geometry_of_the_docs(theta in angles(), stance in leg()) {
        // stance foot at the origin; every link's lower→upper direction is
        // (sin a, cos a): up the stance leg, up the trunk, down the other leg
        let model = BipedModel::new(ModelParams::default()).unwrap();
        let p = model.points(&theta);
        let a = LinkAngles::from_labels(&theta, stance);
        let (ts, ss) = a.leg(stance);
        let (tw, sw) = a.leg(stance.other());
        let l = model.l;
        let knee = up(ss) * l[0];
        let hip = knee + up(ts) * l[1];
        let top = hip + up(a.trunk) * l[2];
        let knee_w = hip - up(tw) * l[3];
        let foot_w = knee_w - up(sw) * l[4];
        for (got, want, name) in [(knee, p.knee1, "knee"), (hip, p.hip, "hip"), (top, p.top, "top"), (knee_w, p.knee2, "swing knee"), (foot_w, p.tip, "swing foot")] {
            prop_assert!((got - want).norm() < 1e-12, "{name}: {got} vs {want}");
        }
    }

    #[test]
    fn the_torques_are_conjugate_to_the_joint_angles(v in rates(5.0), tau in torques(80.0), stance in leg()) {
        // spec: power τ · q̇ with q̇ = R θ̇; fixed frame: Σ hip, knee torques
        // times their joint rates, plus the stance ankle (ankle = a_shank)
        let spec = tau.dot(&(r_matrix() * v));
        let t = JointTorques::from_labels(&tau, stance);
        let rates = LinkAngles::from_labels(&v, stance);
        let q = rates.to_joints();
        let (_, shank_s) = rates.leg(stance);
        let (l, r) = (t.left, t.right);
        let fixed = l.hip * q.left_hip + l.knee * q.left_knee + r.hip * q.right_hip
            + r.knee * q.right_knee + t.leg(stance).ankle * shank_s;
        prop_assert!((spec - fixed).abs() < 1e-9 * (1.0 + spec.abs()), "{spec} vs {fixed}");
    }
}

#[test]
fn arrays_have_the_documented_order() {
    let a = LinkAngles::from_array([1.0, 2.0, 3.0, 4.0, 5.0]);
    assert_eq!(
        (
            a.trunk,
            a.left_thigh,
            a.left_shank,
            a.right_thigh,
            a.right_shank
        ),
        (1.0, 2.0, 3.0, 4.0, 5.0)
    );
    let t = JointTorques::from_array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    assert_eq!((t.left.hip, t.left.knee, t.left.ankle), (1.0, 2.0, 3.0));
    assert_eq!((t.right.hip, t.right.knee, t.right.ankle), (4.0, 5.0, 6.0));
    assert_eq!(t.to_array(), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    // stance left: θ = (a_shank,L, a_thigh,L, trunk, −a_thigh,R, −a_shank,R)
    assert_eq!(a.to_labels(Leg::Left), Vec5::new(3.0, 2.0, 1.0, -4.0, -5.0));
    // joint angles, flexion positive: hip = trunk − thigh, knee = shank − thigh
    assert_eq!(
        a.to_joints(),
        JointAngles::from_array([1.0, -1.0, 1.0, -3.0, 1.0])
    );
    // the spec's q = Rθ, stance left: (ankle_L, knee_L, −hip_L, hip_R, knee_R)
    let q = r_matrix() * a.to_labels(Leg::Left);
    assert_eq!(q, Vec5::new(3.0, 1.0, 1.0, -3.0, 1.0));
    // τ the same way: (τ_ankle,L, τ_knee,L, −τ_hip,L, τ_hip,R, τ_knee,R)
    let tl = JointTorques::from_labels(&Vec5::new(1.0, 2.0, 3.0, 4.0, 5.0), Leg::Left);
    assert_eq!(tl.to_array(), [-3.0, 2.0, 1.0, 4.0, 5.0, 0.0]);
    assert_eq!(a.first_non_finite(), None, "finite values are not reported");
    let bad = LinkAngles {
        right_thigh: f64::NAN,
        ..a
    };
    assert_eq!(bad.first_non_finite().as_deref(), Some("right_thigh = NaN"));
}
