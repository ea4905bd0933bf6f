//! The control law: the compensation and saturation of seed eq. (19), the
//! observer switched on and off, the preparation dropped at a touchdown, and
//! named construction errors.

use biped_control::{ControlLaw, LawError, LawSettings, Measurement, SensorEvent, TickInput};
use biped_model::{generalized_to_actuator, Phase, Vec5};
use nmpc_core::prediction::join;
use nmpc_core::{Limits, SqpMode};

mod common;

fn settings(feedback: bool, mode: SqpMode) -> LawSettings {
    common::law_settings(feedback, mode)
}

/// The law at the seed's initial condition, and that condition.
fn law(feedback: bool, mode: SqpMode) -> (ControlLaw, Measurement) {
    let (model, reference, meas) = common::setup();
    let law = ControlLaw::new(model, &settings(feedback, mode), reference, &meas).unwrap();
    (law, meas)
}

fn input(m: &Measurement, t: f64) -> TickInput {
    TickInput {
        t,
        step: 0,
        phase: Phase::Dsp,
        x0: join(&m.theta, &m.thetadot),
    }
}

/// Drive the observer away from zero with a torque the nominal model does
/// not explain (the measurement does not move).
fn disturb(law: &mut ControlLaw, m: &Measurement) {
    for _ in 0..20 {
        let applied = law.actuation().tau + Vec5::repeat(15.0);
        let e = SensorEvent::Integrated {
            applied,
            phase: Phase::Dsp,
            dt: 0.001,
        };
        law.sense(m, e).unwrap();
    }
}

#[test]
fn the_applied_torque_is_the_saturated_compensated_nmpc_torque() {
    let (mut law, m) = law(true, SqpMode::Converged);
    law.tick(&input(&m, 0.0));
    disturb(&mut law, &m);
    let td = law.estimate();
    assert!(td.amax() > 1.0, "the estimate moved: {td}");
    let a = law.actuation();
    let raw = law.tau_nmpc() - generalized_to_actuator(&td);
    let lim = Limits::spec_defaults();
    for k in 0..5 {
        let want = raw[k].clamp(lim.tau_min[k], lim.tau_max[k]);
        assert_eq!(a.tau[k], want, "actuator {k}");
    }
    let clipped = (0..5).any(|k| raw[k] != a.tau[k]);
    assert_eq!(a.saturated, clipped);
}

#[test]
fn without_feedback_the_observer_runs_but_is_not_applied() {
    let (mut law, m) = law(false, SqpMode::Converged);
    law.tick(&input(&m, 0.0));
    disturb(&mut law, &m);
    assert!(law.estimate().amax() > 1.0);
    assert_eq!(law.actuation().tau, law.tau_nmpc());
}

#[test]
fn a_touchdown_drops_the_preparation_of_the_regular_next_tick() {
    // two laws, same ticks; one is told of a touchdown in between: its next
    // tick must be a full solve (no feedback-only phase), the other's not
    let (mut a, m) = law(true, SqpMode::RealTimeIteration);
    let (mut b, _) = law(true, SqpMode::RealTimeIteration);
    let ta = a.tick(&input(&m, 0.0));
    b.tick(&input(&m, 0.0));
    assert!(ta.preparation_time_s > 0.0, "RTI prepares the next tick");
    // the rephasing itself may fail (the step is not over): only the
    // dropped preparation matters here
    let _ = a.touchdown(0.005, 0, 0.36, &m);
    let oa = a.tick(&input(&m, 0.01)).control;
    let ob = b.tick(&input(&m, 0.01)).control;
    let prep = |o: &nmpc_core::ControlOutput| o.report.as_ref().unwrap().times.preparation;
    assert_eq!(
        prep(&oa),
        0.0,
        "a used a preparation a touchdown had dropped"
    );
    assert!(prep(&ob) > 0.0, "b should have used its preparation");
}

#[test]
fn bad_settings_are_named() {
    let (model, reference, m) = common::setup();
    let mut s = settings(true, SqpMode::Converged);
    s.control_period = 0.0;
    let e = ControlLaw::new(model.clone(), &s, reference.clone(), &m)
        .err()
        .unwrap();
    assert!(matches!(e, LawError::ControlPeriod(_)));
    assert!(e.to_string().contains("control_period"), "{e}");
    let bad = Measurement::new(Vec5::repeat(f64::NAN), Vec5::zeros());
    let e = ControlLaw::new(model, &settings(true, SqpMode::Converged), reference, &bad)
        .err()
        .unwrap();
    assert!(matches!(e, LawError::Observer(_)), "{e}");
}
