//! BipedController: left/right relabelling (a mirrored robot gets mirrored
//! torques), the contact-flag phase machine (one leg switch per touchdown,
//! spurious flags ignored as documented), bad input (fallback + a named
//! event, never a panic) and named construction errors.

use biped_control::{
    BipedController, BuildError, Contact, ControllerEvent, ControllerSettings, JointState, Leg,
    LiftoffRule, Output, Sample,
};
use biped_model::{Phase, Vec5};
use ndo::Measurement;
use nmpc_core::SqpMode;
use proptest::prelude::*;

mod common;

fn settings(stance: Leg, sample_period: f64) -> ControllerSettings {
    ControllerSettings {
        law: common::law_settings(true, SqpMode::Converged),
        sample_period,
        initial_stance: stance,
        liftoff: LiftoffRule::Scheduled,
    }
}

use common::setup;

fn controller(stance: Leg, sample_period: f64) -> (BipedController, Measurement) {
    let (model, reference, m) = setup();
    let c = BipedController::new(model, &settings(stance, sample_period), reference).unwrap();
    (c, m)
}

fn touchdowns(events: &[ControllerEvent]) -> usize {
    events
        .iter()
        .filter(|e| matches!(e, ControllerEvent::Touchdown { .. }))
        .count()
}

/// The events with left and right exchanged.
fn mirrored(events: &[ControllerEvent]) -> Vec<ControllerEvent> {
    events
        .iter()
        .map(|e| match e.clone() {
            ControllerEvent::Touchdown { t, leg, step } => ControllerEvent::Touchdown {
                t,
                leg: leg.other(),
                step,
            },
            ControllerEvent::Liftoff { t, leg, early } => ControllerEvent::Liftoff {
                t,
                leg: leg.other(),
                early,
            },
            ControllerEvent::ContactIgnored { t, leg, reason } => ControllerEvent::ContactIgnored {
                t,
                leg: leg.other(),
                reason,
            },
            other => other,
        })
        .collect()
}

fn check_mirrored(a: &Output, b: &Output) -> Result<(), TestCaseError> {
    prop_assert_eq!(b.torques, a.torques.mirrored());
    prop_assert_eq!(b.tau, a.tau, "the same labelled torque");
    let (da, db) = (&a.diagnostics, &b.diagnostics);
    prop_assert_eq!(db.stance, da.stance.other());
    prop_assert_eq!(
        (db.step, db.phase, db.status),
        (da.step, da.phase, da.status)
    );
    prop_assert_eq!(db.td_hat, da.td_hat);
    prop_assert_eq!(db.compensation, da.compensation.mirrored());
    prop_assert_eq!(&b.events, &mirrored(&a.events));
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, ..ProptestConfig::default() })]

    /// A robot standing on its left leg and its mirror image standing on
    /// the right, fed mirrored samples (angles, rates, contact flags, with
    /// a lift-off and a touchdown), get mirrored torques and events.
    #[test]
    fn a_mirrored_robot_gets_mirrored_torques(
        offset in prop::array::uniform10(-0.02..0.02f64),
        drift in prop::array::uniform5(-0.5..0.5f64),
        liftoff in 2usize..12,
        swing in 2usize..12,
    ) {
        let (mut a, m) = controller(Leg::Left, 0.002);
        let (mut b, _) = controller(Leg::Right, 0.002);
        let touchdown = liftoff + swing;
        let mut differ = false;
        for k in 0..touchdown + 8 {
            let t = k as f64 * 0.002;
            let theta = m.theta + Vec5::from_fn(|i, _| offset[i] + drift[i] * t);
            let rates = m.thetadot + Vec5::from_fn(|i, _| offset[5 + i] + drift[i]);
            let joints = JointState::from_labels(&Measurement::new(theta, rates), Leg::Left);
            let contact = if k >= liftoff && k < touchdown {
                Contact::only(Leg::Left)
            } else {
                Contact::BOTH
            };
            let oa = a.step(&Sample::new(t, joints, contact));
            let ob = b.step(&Sample::new(t, joints.mirrored(), contact.mirrored()));
            check_mirrored(&oa, &ob)?;
            prop_assert!(oa.torques.to_array().iter().all(|x| x.is_finite()));
            differ |= oa.torques.left != oa.torques.right;
            if k == touchdown {
                prop_assert_eq!(touchdowns(&oa.events), 1);
                prop_assert_eq!(oa.diagnostics.stance, Leg::Right);
            }
        }
        prop_assert!(differ, "the test needs left and right torques that differ");
        prop_assert_eq!(a.step_index(), 1);
    }
}

/// Feed `n` samples of the same state with the given contact, from `k0`.
fn hold(
    c: &mut BipedController,
    m: &Measurement,
    k0: usize,
    n: usize,
    dt: f64,
    contact: Contact,
) -> Vec<ControllerEvent> {
    let mut events = Vec::new();
    for k in k0..k0 + n {
        // the measurement in the current stance's labels
        let joints = JointState::from_labels(m, c.stance());
        events.extend(c.step(&Sample::new(k as f64 * dt, joints, contact)).events);
    }
    events
}

#[test]
fn a_touchdown_flag_switches_the_legs_once() {
    let dt = 0.002;
    let (mut c, m) = controller(Leg::Left, dt);
    assert!(hold(&mut c, &m, 0, 4, dt, Contact::BOTH).is_empty());
    assert_eq!((c.phase(), c.stance()), (Phase::Dsp, Leg::Left));
    let e = hold(&mut c, &m, 4, 3, dt, Contact::only(Leg::Left));
    assert!(
        matches!(
            e[0],
            ControllerEvent::Liftoff {
                leg: Leg::Right,
                early: true,
                ..
            }
        ),
        "{e:?}"
    );
    assert_eq!(c.phase(), Phase::Ssp);
    // the right foot lands: one switch, a tick at once
    let joints = JointState::from_labels(&m, Leg::Left);
    let sensed = c.sense(&Sample::new(7.0 * dt, joints, Contact::BOTH));
    assert!(sensed.touchdown && sensed.tick_due, "{sensed:?}");
    assert_eq!(touchdowns(&sensed.events), 1);
    assert!(matches!(
        sensed.events[0],
        ControllerEvent::Touchdown {
            leg: Leg::Right,
            step: 0,
            ..
        }
    ));
    c.tick();
    assert_eq!(
        (c.stance(), c.step_index(), c.phase()),
        (Leg::Right, 1, Phase::Dsp)
    );
    // both flags stay set: no second switch
    let e = hold(&mut c, &m, 8, 6, dt, Contact::BOTH);
    assert_eq!(touchdowns(&e), 0, "{e:?}");
    assert_eq!(c.step_index(), 1);
    // the next lift-off is the left (now rear) foot's
    let e = hold(&mut c, &m, 14, 1, dt, Contact::only(Leg::Right));
    assert!(
        matches!(e[0], ControllerEvent::Liftoff { leg: Leg::Left, .. }),
        "{e:?}"
    );
}

#[test]
fn spurious_flags_are_ignored_as_documented() {
    let dt = 0.01;
    let (mut c, m) = controller(Leg::Left, dt);
    let liftoff = c.liftoff_at();
    assert!(liftoff > 0.0 && liftoff < 1.0, "{liftoff}");
    let n = (liftoff / dt).ceil() as usize + 1;
    // both feet stay down past the scheduled lift-off: the controller ends
    // the double support at the sample after it, the rear foot drags
    let e = hold(&mut c, &m, 0, n + 3, dt, Contact::BOTH);
    let lift: Vec<_> = e
        .iter()
        .filter(|x| matches!(x, ControllerEvent::Liftoff { .. }))
        .collect();
    assert_eq!(lift.len(), 1, "{e:?}");
    assert!(matches!(
        lift[0],
        ControllerEvent::Liftoff {
            leg: Leg::Right,
            early: false,
            ..
        }
    ));
    let drags = e
        .iter()
        .filter(|x| {
            matches!(
                x,
                ControllerEvent::ContactIgnored {
                    leg: Leg::Right,
                    ..
                }
            )
        })
        .count();
    assert_eq!(drags, 1, "reported once: {e:?}");
    assert_eq!(touchdowns(&e), 0, "a dragging foot is no touchdown");
    assert_eq!((c.phase(), c.stance()), (Phase::Ssp, Leg::Left));
    // the stance foot's flag drops for two samples: reported once, no change
    let k = n + 3;
    let e = hold(&mut c, &m, k, 2, dt, Contact::default());
    assert_eq!(e.len(), 1, "{e:?}");
    assert!(matches!(
        e[0],
        ControllerEvent::ContactIgnored { leg: Leg::Left, .. }
    ));
    assert_eq!(
        (c.phase(), c.stance(), c.step_index()),
        (Phase::Ssp, Leg::Left, 0)
    );
    // now the swing foot lifts (seen cleared) and lands: exactly one switch
    let e = hold(&mut c, &m, k + 2, 2, dt, Contact::only(Leg::Left));
    assert!(e.is_empty(), "{e:?}");
    let e = hold(&mut c, &m, k + 4, 3, dt, Contact::BOTH);
    assert_eq!(touchdowns(&e), 1, "{e:?}");
    assert_eq!((c.stance(), c.step_index()), (Leg::Right, 1));
}

#[test]
fn a_nan_sample_gives_the_fallback_torque_and_a_named_event() {
    let dt = 0.002;
    let (mut c, m) = controller(Leg::Left, dt);
    let good = JointState::from_labels(&m, Leg::Left);
    let mut last = None;
    for k in 0..5 {
        last = Some(c.step(&Sample::new(k as f64 * dt, good, Contact::BOTH)));
    }
    let before = last.unwrap();
    assert!(!before.diagnostics.fallback);
    let mut bad = good;
    bad.angles.left_thigh = f64::NAN;
    // the fifth sample after the tick: a tick is due with a NaN state
    let out = c.step(&Sample::new(5.0 * dt, bad, Contact::BOTH));
    assert_eq!(
        out.events,
        vec![ControllerEvent::BadMeasurement {
            t: 5.0 * dt,
            detail: "angles.left_thigh = NaN".into()
        }]
    );
    let tick = out.tick.as_ref().expect("a tick was due");
    assert!(tick.bad_measurement.is_some() && tick.control.fallback);
    assert!(out.diagnostics.fallback);
    assert_eq!(out.torques, before.torques, "the last torque is held");
    // a sample out of time order is dropped whole
    let out = c.step(&Sample::new(4.0 * dt, good, Contact::only(Leg::Left)));
    assert!(matches!(
        out.events[..],
        [ControllerEvent::BadMeasurement { .. }]
    ));
    assert!(out.tick.is_none());
    assert_eq!(c.phase(), Phase::Dsp, "its contact flags were not used");
    // good samples solve again
    let mut solved = false;
    for k in 6..12 {
        let o = c.step(&Sample::new(k as f64 * dt, good, Contact::BOTH));
        solved |= o.tick.is_some_and(|t| !t.control.fallback);
    }
    assert!(solved);
}

#[test]
fn a_nan_first_sample_starts_the_observer_at_the_next_good_one() {
    let dt = 0.002;
    let (mut c, m) = controller(Leg::Right, dt);
    let good = JointState::from_labels(&m, Leg::Right);
    let mut bad = good;
    bad.rates.trunk = f64::INFINITY;
    let out = c.step(&Sample::new(0.0, bad, Contact::BOTH));
    assert!(
        matches!(&out.events[..], [ControllerEvent::BadMeasurement { detail, .. }] if detail == "rates.trunk = inf")
    );
    assert!(out.torques.to_array().iter().all(|x| x.is_finite()));
    let out = c.step(&Sample::new(dt, good, Contact::BOTH));
    assert!(out.events.is_empty(), "{:?}", out.events);
    let tick = out.tick.expect("the first good sample ticks");
    assert!(!tick.control.fallback);
}

#[test]
fn a_sample_period_that_does_not_divide_the_control_period_is_named() {
    let (model, reference, _) = setup();
    let e = BipedController::new(model, &settings(Leg::Left, 0.003), reference)
        .err()
        .unwrap();
    assert!(matches!(e, BuildError::SamplePeriod { .. }));
    assert!(e.to_string().contains("sample_period"), "{e}");
}

#[test]
fn with_the_rear_flag_rule_only_the_cleared_flag_ends_the_double_support() {
    let dt = 0.01;
    let (model, reference, m) = setup();
    let mut s = settings(Leg::Left, dt);
    s.liftoff = LiftoffRule::RearFlag;
    let mut c = BipedController::new(model, &s, reference).unwrap();
    let liftoff = c.liftoff_at();
    let n = (liftoff / dt).ceil() as usize + 1;
    // both feet down well past the scheduled lift-off: still double support
    // (the Scheduled rule ends it here: spurious_flags_are_ignored_as_documented)
    let e = hold(&mut c, &m, 0, n + 5, dt, Contact::BOTH);
    assert!(
        !e.iter()
            .any(|x| matches!(x, ControllerEvent::Liftoff { .. })),
        "{e:?}"
    );
    assert_eq!((c.phase(), c.stance()), (Phase::Dsp, Leg::Left));
    // the rear (right) foot is seen off the ground: a late lift-off, once
    let e = hold(&mut c, &m, n + 5, 2, dt, Contact::only(Leg::Left));
    let lift: Vec<_> = e
        .iter()
        .filter(|x| matches!(x, ControllerEvent::Liftoff { .. }))
        .collect();
    assert_eq!(lift.len(), 1, "{e:?}");
    assert!(matches!(
        lift[0],
        ControllerEvent::Liftoff {
            leg: Leg::Right,
            early: false,
            ..
        }
    ));
    assert_eq!(c.phase(), Phase::Ssp);
}
