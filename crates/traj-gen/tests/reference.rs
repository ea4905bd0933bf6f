//! The reference: start at the initial state, analytic rates against finite
//! differences, continuity at every phase boundary, swing-tip lift-off and
//! touchdown, schedule, late-touchdown extrapolation, re-phasing, determinism.

mod common;

use biped_model::{Phase, Vec5};
use common::{gait_06, gait_10, gait_from, hip_rates, model, tip_rates};
use proptest::prelude::*;
use traj_gen::{
    project_dsp_velocity, GaitError, GaitParams, InitialState, RefSample, Reference,
    LATE_TOUCHDOWN_ACCEL,
};

fn paper() -> Reference {
    Reference::new(&model(), &GaitParams::paper(), &InitialState::seed()).unwrap()
}

/// A feasible random gait, started either from its periodic state or from the seed.
fn reference_strategy() -> impl Strategy<Value = Reference> {
    (test_support::gait_numbers(), any::<bool>()).prop_filter_map("infeasible gait", |(n, seed)| {
        let m = model();
        let g = gait_from(&n);
        let init = if seed {
            InitialState::seed()
        } else {
            InitialState::periodic(&m, &g).ok()?
        };
        Reference::new(&m, &g, &init).ok()
    })
}

fn close(a: &Vec5, b: &Vec5, tol: f64) -> bool {
    (a - b).amax() <= tol
}

// ------------------------------------------------------------------ start

#[test]
fn the_paper_reference_starts_exactly_at_the_projected_seed_state() {
    let m = model();
    let r = paper();
    let init = InitialState::seed();
    let theta0 = init.theta();
    let thd0 = project_dsp_velocity(&m, &theta0, &init.thetadot());
    let s = r.sample(0.0);
    assert_eq!(s.phase, Phase::Dsp);
    assert_eq!(s.step, 0);
    assert!(
        close(&s.theta, &theta0, 1e-9),
        "{:?} vs {:?}",
        s.theta,
        theta0
    );
    assert!(
        close(&s.thetadot, &thd0, 1e-9),
        "{:?} vs {:?}",
        s.thetadot,
        thd0
    );
    assert!(close(&r.initial_thetadot(), &thd0, 0.0));
    // the projection removed the rear-foot velocity of the seed (about 1 cm/s)
    let jt = m.tip_jacobian(&theta0);
    assert!((jt * init.thetadot()).norm() > 5e-3);
    assert!((jt * s.thetadot).norm() < 1e-12);
    assert!(r.initial_velocity_correction().amax() > 1e-3);
    // hip and rear foot where the seed puts them (spec Section 14)
    assert!(
        (s.hip.x + 0.150013).abs() < 1e-6 && (s.hip.y - 0.590004).abs() < 1e-6,
        "{:?}",
        s.hip
    );
    assert!(
        (s.tip.x + 0.360021).abs() < 1e-6 && s.tip.y.abs() < 1e-4,
        "{:?}",
        s.tip
    );
}

#[test]
fn the_paper_schedule() {
    let r = paper();
    let g = GaitParams::paper();
    let s = r.steps();
    assert_eq!(s.len(), 10);
    // the seed's hip (−0.15 m) is 0.22 s into the periodic double support (hip at −0.216 m)
    let elapsed = g.dsp_duration() - s[0].liftoff;
    assert!((elapsed - 0.22).abs() < 1e-3, "elapsed {elapsed}");
    assert!((s[0].touchdown - (g.step_period - elapsed)).abs() < 1e-12);
    for k in 0..10 {
        assert_eq!(s[k].index, k);
        if k > 0 {
            assert_eq!(
                s[k].start,
                s[k - 1].touchdown,
                "steps must tile time exactly"
            );
            assert!((s[k].liftoff - s[k].start - 0.24).abs() < 1e-9);
            assert!((s[k].touchdown - s[k].start - 1.2).abs() < 1e-9);
            assert_eq!(s[k].rear_foot_x, s[k - 1].stance_foot_x);
            assert_eq!(s[k].stance_foot_x, s[k - 1].next_foot_x);
        }
        assert!((s[k].stance_foot_x - 0.36 * k as f64).abs() < 1e-12);
        assert!((s[k].next_foot_x - s[k].stance_foot_x - 0.36).abs() < 1e-12);
        // phase and step queries
        let mid_dsp = 0.5 * (s[k].start + s[k].liftoff);
        let mid_ssp = 0.5 * (s[k].liftoff + s[k].touchdown);
        assert_eq!((r.step_at(mid_dsp), r.phase_at(mid_dsp)), (k, Phase::Dsp));
        assert_eq!((r.step_at(mid_ssp), r.phase_at(mid_ssp)), (k, Phase::Ssp));
        assert_eq!(r.sample(mid_ssp).phase, Phase::Ssp);
        assert_eq!(r.step_at(s[k].start), k);
        assert_eq!(r.phase_at(s[k].liftoff), Phase::Ssp);
        assert_eq!(r.next_touchdown_after(mid_dsp), Some(s[k].touchdown));
        assert_eq!(
            r.next_touchdown_after(s[k].touchdown - 1e-9),
            Some(s[k].touchdown)
        );
    }
    assert_eq!(s[0].rear_foot_x, r.sample(0.0).tip.x);
    assert_eq!(r.end_time(), s[9].touchdown);
    assert_eq!(r.next_touchdown_after(r.end_time()), None);
    // after the end: the final double support, held
    let end = r.sample(r.end_time() + 0.5);
    assert_eq!((end.step, end.phase), (10, Phase::Dsp));
    assert_eq!(end.thetadot, Vec5::zeros());
    assert!((end.stance_foot.x - 3.6).abs() < 1e-9 && (end.tip.x - 3.24).abs() < 1e-9);
}

#[test]
fn sampling_never_returns_nan() {
    let r = paper();
    for t in [
        -1.0,
        -1e-3,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        1e9,
        r.end_time(),
    ] {
        let s = r.sample(t);
        let all = s
            .theta
            .iter()
            .chain(s.thetadot.iter())
            .chain(s.thetaddot.iter());
        assert!(all.copied().all(f64::is_finite), "t = {t}: {s:?}");
        assert!(s.hip.iter().chain(s.tip.iter()).all(|x| x.is_finite()));
    }
    assert!(matches!(
        r.try_sample(f64::NAN),
        Err(GaitError::NonFiniteTime { .. })
    ));
    assert!(matches!(
        r.sample_step(10, 1.0),
        Err(GaitError::NoSuchStep {
            step: 10,
            steps: 10
        })
    ));
    // far past its touchdown, a step's extrapolation leaves the workspace: an error naming time and leg
    let e = r.sample_step(0, 5.0).unwrap_err();
    assert!(matches!(e, GaitError::Ik { .. }), "{e}");
    assert!(
        e.to_string().contains("t = 5.0000") && e.to_string().contains("leg"),
        "{e}"
    );
}

#[test]
fn references_are_deterministic() {
    let a = paper();
    let b = paper();
    assert_eq!(a, b);
    let mut t = 0.0;
    while t < a.end_time() {
        let (x, y) = (a.sample(t), b.sample(t));
        assert_eq!(x.theta.as_slice(), y.theta.as_slice());
        assert_eq!(x.thetaddot.as_slice(), y.thetaddot.as_slice());
        t += 0.0137;
    }
}

// ------------------------------------------------------ properties of gaits

/// Times inside the pieces of step k, at least `margin` from every boundary.
fn interior_times(s: &traj_gen::StepSchedule, margin: f64) -> Vec<f64> {
    let mut out = Vec::new();
    for (a, b) in [(s.start, s.liftoff), (s.liftoff, s.touchdown)] {
        if b - a > 4.0 * margin {
            for u in [0.13, 0.5, 0.87] {
                out.push(a + margin + u * (b - a - 2.0 * margin));
            }
        }
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// θ̇_d and θ̈_d (analytic, through the leg Jacobians) match central
    /// differences of θ_d and θ̇_d.
    #[test]
    fn analytic_rates_match_finite_differences(r in reference_strategy()) {
        let h = 1e-5;
        for s in r.steps() {
            for t in interior_times(s, 1e-3) {
                let (m, c, p) = (r.sample(t - h), r.sample(t), r.sample(t + h));
                prop_assert_eq!(m.step, p.step);
                let fd1 = (p.theta - m.theta) / (2.0 * h);
                let fd2 = (p.thetadot - m.thetadot) / (2.0 * h);
                prop_assert!(close(&fd1, &c.thetadot, 1e-6 * (1.0 + c.thetadot.amax())),
                    "t = {}: θ̇ {:?} vs fd {:?}", t, c.thetadot, fd1);
                prop_assert!(close(&fd2, &c.thetaddot, 1e-5 * (1.0 + c.thetaddot.amax())),
                    "t = {}: θ̈ {:?} vs fd {:?}", t, c.thetaddot, fd2);
            }
        }
    }

    /// Position, velocity and acceleration are continuous at every lift-off
    /// (within a step) and at every touchdown (after the relabelling
    /// θ⁺ = T_switch θ⁻); the hip is continuous in the world frame.
    #[test]
    fn continuity_at_every_phase_boundary(r in reference_strategy()) {
        let d = 1e-7;
        for s in r.steps() {
            let k = s.index;
            // lift-off
            let a = r.sample_step(k, s.liftoff - d).unwrap();
            let b = r.sample_step(k, s.liftoff + d).unwrap();
            if s.liftoff - d >= s.start {
                prop_assert_eq!((a.phase, b.phase), (Phase::Dsp, Phase::Ssp));
            }
            prop_assert!(close(&a.theta, &b.theta, 1e-5), "lift-off {k}: θ {:?} {:?}", a.theta, b.theta);
            prop_assert!(close(&a.thetadot, &b.thetadot, 1e-4), "lift-off {k}: θ̇ {:?} {:?}", a.thetadot, b.thetadot);
            prop_assert!(close(&a.thetaddot, &b.thetaddot, 1e-2), "lift-off {k}: θ̈ {:?} {:?}", a.thetaddot, b.thetaddot);
            prop_assert!((a.hip - b.hip).amax() < 1e-6);
            // touchdown: end of step k against the start of step k + 1
            if k + 1 < r.steps().len() {
                let end = Reference::switch_labels(&r.sample_step(k, s.touchdown).unwrap());
                let next = r.sample(s.touchdown);
                prop_assert_eq!((next.step, next.phase), (k + 1, Phase::Dsp));
                prop_assert!(close(&end.theta, &next.theta, 1e-9), "touchdown {k}: θ {:?} {:?}", end.theta, next.theta);
                prop_assert!(close(&end.thetadot, &next.thetadot, 1e-8), "touchdown {k}: θ̇ {:?} {:?}", end.thetadot, next.thetadot);
                prop_assert!(close(&end.thetaddot, &next.thetaddot, 1e-6), "touchdown {k}: θ̈ {:?} {:?}", end.thetaddot, next.thetaddot);
                prop_assert!((end.hip - next.hip).amax() < 1e-12);
                prop_assert!((end.stance_foot - next.stance_foot).amax() < 1e-12);
                prop_assert!((end.tip - next.tip).amax() < 1e-12);
                // just before the touchdown the same holds to first order
                let before = Reference::switch_labels(&r.sample(s.touchdown - d));
                prop_assert_eq!(before.step, k + 1);
                prop_assert!(close(&before.theta, &next.theta, 1e-5));
                prop_assert!(close(&before.thetadot, &next.thetadot, 1e-4));
            }
        }
    }

    /// The swing tip lifts off and touches down with zero velocity (and
    /// acceleration), keeps still in double support, stays above the ground
    /// during single support and reaches the clearance.
    #[test]
    fn swing_tip_lift_off_touchdown_and_clearance(r in reference_strategy()) {
        let m = model();
        let g = *r.gait();
        for s in r.steps() {
            let k = s.index;
            for t in [s.liftoff, s.touchdown] {
                let x = r.sample_step(k, t).unwrap();
                let (v, a) = tip_rates(&m, &x);
                let v_j = m.tip_jacobian(&x.theta) * x.thetadot;
                prop_assert!(v.amax() < 1e-9 && v_j.amax() < 1e-9, "step {k} t = {t}: tip velocity {v:?}");
                prop_assert!(a.amax() < 1e-7, "step {k} t = {t}: tip acceleration {a:?}");
            }
            let n = 200;
            let mut apex = f64::NEG_INFINITY;
            for i in 0..=n {
                let t = s.start + (s.touchdown - s.start) * i as f64 / n as f64;
                let x = r.sample_step(k, t).unwrap();
                // the joint state reproduces the task-space paths
                let p = m.points(&x.theta);
                prop_assert!((p.hip + x.stance_foot - x.hip).amax() < 1e-9);
                prop_assert!((p.tip + x.stance_foot - x.tip).amax() < 1e-9);
                if t < s.liftoff {
                    prop_assert_eq!(x.tip.x, s.rear_foot_x);
                    prop_assert!(tip_rates(&m, &x).0.amax() < 1e-9);
                } else {
                    prop_assert!(x.tip.y >= -1e-12, "step {k} t = {t}: tip below ground {}", x.tip.y);
                    if t > s.liftoff + 1e-3 && t < s.touchdown - 1e-3 {
                        prop_assert!(x.tip.y > 0.0);
                    }
                    apex = apex.max(x.tip.y);
                }
            }
            prop_assert!((apex - g.clearance).abs() < 2e-4, "step {k}: apex {apex} vs clearance {}", g.clearance);
        }
    }
}

#[test]
fn fast_gaits_keep_the_boundary_properties() {
    // the same checks, deterministic, on the 0.6 and 1.0 m/s scenario gaits from the seed
    let m = model();
    for g in [gait_06(), gait_10()] {
        let r = Reference::new(&m, &g, &InitialState::seed()).unwrap();
        for s in r.steps() {
            for t in [s.liftoff, s.touchdown] {
                let x = r.sample_step(s.index, t).unwrap();
                assert!(tip_rates(&m, &x).0.amax() < 1e-9);
            }
            if s.index + 1 < r.steps().len() {
                let a = Reference::switch_labels(&r.sample_step(s.index, s.touchdown).unwrap());
                let b = r.sample(s.touchdown);
                assert!(close(&a.thetadot, &b.thetadot, 1e-8));
            }
        }
    }
}

// --------------------------------------------------------- late touchdown

#[test]
fn past_its_touchdown_a_step_pushes_the_foot_down_smoothly() {
    let m = model();
    let r = paper();
    let s = r.steps()[3];
    let at = r.sample_step(3, s.touchdown).unwrap();
    for dt in [1e-6, 0.02, 0.05] {
        let x = r.sample_step(3, s.touchdown + dt).unwrap();
        assert_eq!(x.phase, Phase::Ssp);
        assert_eq!(x.step, 3);
        let expect = -0.5 * LATE_TOUCHDOWN_ACCEL * dt * dt;
        assert!((x.tip.y - expect).abs() < 1e-12, "{} vs {expect}", x.tip.y);
        assert!((x.tip.x - s.next_foot_x).abs() < 1e-12);
        let (v, a) = tip_rates(&m, &x);
        assert!(
            (v.y + LATE_TOUCHDOWN_ACCEL * dt).abs() < 1e-9 && v.x.abs() < 1e-9,
            "{v:?}"
        );
        assert!((a.y + LATE_TOUCHDOWN_ACCEL).abs() < 1e-7, "{a:?}");
        // the hip continues with constant velocity (steady paper gait: ẍ = 0)
        let (hv, _) = hip_rates(&m, &x);
        assert!((hv.x - 0.3).abs() < 1e-9 && (x.hip.x - at.hip.x - 0.3 * dt).abs() < 1e-9);
    }
    let x = r.sample_step(3, s.touchdown + 1e-7).unwrap();
    assert!(close(&x.theta, &at.theta, 1e-6) && close(&x.thetadot, &at.thetadot, 1e-5));
}

// --------------------------------------------------------------- rephasing

fn hip_state(r: &Reference, s: &RefSample) -> [f64; 6] {
    let (v, a) = hip_rates(r.model(), s);
    [s.hip.x, s.hip.y, v.x, v.y, a.x, a.y]
}

fn check_rephase(dt: f64, dx: f64) {
    let old = paper();
    let k = 3;
    let s = old.steps()[k];
    let t_act = s.touchdown + dt;
    let x_land = s.next_foot_x + dx;
    let mut r = old.clone();
    r.rephase_touchdown(k, t_act, x_land).unwrap();
    // hip continuous (position, velocity, acceleration) across the real touchdown
    let before = old.sample_step(k, t_act).unwrap();
    let after = r.sample(t_act);
    assert_eq!((after.step, after.phase), (k + 1, Phase::Dsp));
    let (hb, ha) = (hip_state(&r, &before), hip_state(&r, &after));
    for i in 0..6 {
        assert!(
            (hb[i] - ha[i]).abs() < 1e-8,
            "hip component {i}: {} vs {}",
            hb[i],
            ha[i]
        );
    }
    assert!(
        (after.stance_foot.x - x_land).abs() < 1e-15
            && (after.tip.x - s.stance_foot_x).abs() < 1e-15
    );
    // the joint reference jumps only by the relabelling and the landing point:
    // with the foot where the old reference had its tip, no jump at all
    if dx == 0.0 && dt == 0.0 {
        let sw = Reference::switch_labels(&before);
        assert!(close(&sw.theta, &after.theta, 1e-9) && close(&sw.thetadot, &after.thetadot, 1e-8));
    }
    // the trunk continues too
    assert!((before.theta[2] - after.theta[2]).abs() < 1e-12);
    assert!((before.thetadot[2] - after.thetadot[2]).abs() < 1e-12);
    // schedule: steps before are untouched, step k ends at t_act, later ones shifted by dt
    let (a, b) = (old.steps(), r.steps());
    assert_eq!(&a[..k], &b[..k]);
    assert_eq!(b[k].touchdown, t_act);
    assert_eq!(b[k].next_foot_x, x_land);
    for j in k + 1..a.len() {
        assert_eq!(b[j].start, b[j - 1].touchdown);
        assert!((b[j].start - a[j].start - dt).abs() < 1e-9, "step {j}");
        assert!((b[j].liftoff - a[j].liftoff - dt).abs() < 1e-9);
        assert!((b[j].stance_foot_x - a[j].stance_foot_x - dx).abs() < 1e-9);
    }
    assert!((r.end_time() - old.end_time() - dt).abs() < 1e-9);
    assert_eq!(r.step_at(t_act - 1e-9), k);
    assert_eq!(r.next_touchdown_after(t_act - 1e-9), Some(t_act));
    // the re-planned reference is back on the periodic gait one step later
    let t1 = b[k + 2].start + 0.3;
    let t0 = a[k + 2].start + 0.3;
    assert!((r.sample(t1).hip.x - old.sample(t0).hip.x - dx).abs() < 1e-9);
    assert!(close(&r.sample(t1).theta, &old.sample(t0).theta, 1e-9));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// Every step from the second after a re-phased touchdown on is the old
    /// step translated by the touchdown's time and landing-point shifts,
    /// densely (the controller's re-phasing checks only the step that ended
    /// and the first re-planned one, and relies on this).
    #[test]
    fn steps_two_after_a_rephasing_are_the_old_steps_translated(
        k in 1usize..8,
        dt in -0.06f64..0.05,
        dx in -0.015f64..0.01,
    ) {
        let old = paper();
        let s = old.steps()[k];
        let mut r = old.clone();
        r.rephase_touchdown(k, s.touchdown + dt, s.next_foot_x + dx).unwrap();
        let (a, b) = (old.steps(), r.steps());
        prop_assert_eq!(a.len(), b.len());
        for j in k + 2..a.len() {
            let (sa, sb) = (a[j], b[j]);
            prop_assert!((sb.start - sa.start - dt).abs() < 1e-9, "step {} start", j);
            prop_assert!((sb.touchdown - sa.touchdown - dt).abs() < 1e-9, "step {} touchdown", j);
            // interior instants (at a phase boundary itself, a 1e-16 s shift
            // of the schedule selects the other side)
            for i in 0..40 {
                let u = (f64::from(i) + 0.5) / 40.0;
                let ta = sa.start + u * (sa.touchdown - sa.start);
                let (x, y) = (old.sample_step(j, ta).unwrap(), r.sample_step(j, ta + dt).unwrap());
                prop_assert_eq!((x.phase, x.step), (y.phase, y.step), "step {} at {}", j, u);
                prop_assert!(close(&x.theta, &y.theta, 1e-9), "θ, step {} at {}", j, u);
                prop_assert!(close(&x.thetadot, &y.thetadot, 1e-8), "θ̇, step {} at {}", j, u);
                prop_assert!(close(&x.thetaddot, &y.thetaddot, 1e-6), "θ̈, step {} at {}", j, u);
                prop_assert!((y.hip.x - x.hip.x - dx).abs() < 1e-9 && (y.hip.y - x.hip.y).abs() < 1e-9);
                prop_assert!((y.stance_foot.x - x.stance_foot.x - dx).abs() < 1e-12);
            }
        }
    }
}

#[test]
fn rephase_at_the_scheduled_touchdown_changes_nothing() {
    check_rephase(0.0, 0.0);
}

#[test]
fn rephase_early_touchdown() {
    check_rephase(-0.06, -0.015);
}

#[test]
fn rephase_late_touchdown() {
    check_rephase(0.05, 0.01);
}

#[test]
fn rephase_rejects_bad_touchdowns_and_leaves_the_reference_unchanged() {
    let r0 = paper();
    let s = r0.steps()[2];
    let mut r = r0.clone();
    let e = r
        .rephase_touchdown(2, s.liftoff - 0.01, s.next_foot_x)
        .unwrap_err();
    assert_eq!(e.field_name(), Some("t_actual"), "{e}");
    let e = r
        .rephase_touchdown(2, s.touchdown, s.stance_foot_x - 0.1)
        .unwrap_err();
    assert_eq!(e.field_name(), Some("landed_foot_world_x"), "{e}");
    let e = r.rephase_touchdown(2, f64::NAN, s.next_foot_x).unwrap_err();
    assert_eq!(e.field_name(), Some("t_actual"), "{e}");
    let e = r
        .rephase_touchdown(12, s.touchdown, s.next_foot_x)
        .unwrap_err();
    assert!(matches!(e, GaitError::NoSuchStep { .. }));
    // a landing 0.5 m too far cannot be reached by the legs
    let e = r
        .rephase_touchdown(2, s.touchdown, s.next_foot_x + 0.5)
        .unwrap_err();
    assert!(
        matches!(e, GaitError::Ik { .. } | GaitError::JointLimit { .. }),
        "{e}"
    );
    assert_eq!(r, r0);
}

#[test]
fn rephase_of_the_last_step_ends_the_gait() {
    let mut r = paper();
    let s = r.steps()[9];
    r.rephase_touchdown(9, s.touchdown - 0.03, s.next_foot_x - 0.01)
        .unwrap();
    assert!((r.end_time() - (s.touchdown - 0.03)).abs() < 1e-12);
    let end = r.sample(r.end_time());
    assert_eq!(end.step, 10);
    assert!((end.stance_foot.x - (s.next_foot_x - 0.01)).abs() < 1e-12);
}
