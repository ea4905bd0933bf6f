//! Bad measurements reaching the control law (issue 17 item 6): a NaN or
//! infinite angle or rate gives the fallback torque and a named error or
//! outcome, never a panic.

use biped_control::{ControlLaw, LawSettings, SenseError, SensorEvent, TickInput};
use biped_model::{BipedModel, Phase, Vec5};
use ndo::Measurement;
use nmpc_core::prediction::join;
use walker_sim::Scenario;

const PAPER: &str = include_str!("../../../scenarios/paper.ron");

fn law() -> (ControlLaw, Vec5, Vec5) {
    let mut sc = Scenario::from_ron(PAPER, "scenarios/paper.ron").unwrap();
    sc.gait.steps = 1;
    sc.controller.horizon.np = 10;
    sc.controller.horizon.nc = 5;
    let model = BipedModel::new(sc.model).unwrap();
    let th = sc.initial_state.theta();
    let v = traj_gen::project_dsp_velocity(&model, &th, &sc.initial_state.thetadot());
    let mut init = sc.initial_state;
    init.thetadot = std::array::from_fn(|k| v[k]);
    let reference = traj_gen::Reference::new(&model, &sc.gait, &init).unwrap();
    let settings = LawSettings {
        nmpc: sc.controller.clone(),
        observer: sc.observer.settings,
        observer_feedback: true,
        control_period: sc.simulation.control_period,
    };
    let law = ControlLaw::new(model, &settings, reference, &Measurement::new(th, v)).unwrap();
    (law, th, v)
}

#[test]
fn a_non_finite_measured_state_holds_the_last_torque_and_names_the_component() {
    let (mut law, th, v) = law();
    let good = law.tick(&TickInput {
        t: 0.0,
        step: 0,
        phase: Phase::Dsp,
        x0: join(&th, &v),
    });
    assert!(good.bad_measurement.is_none() && !good.control.fallback);
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut v_bad = v;
        v_bad[3] = bad;
        let out = law.tick(&TickInput {
            t: 0.01,
            step: 0,
            phase: Phase::Dsp,
            x0: join(&th, &v_bad),
        });
        let name = out.bad_measurement.expect("named");
        assert!(name.starts_with("θ̇[3] = "), "{name}");
        assert!(out.control.fallback);
        assert_eq!(out.control.tau, good.control.tau, "the last torque is held");
        assert!(law.actuation().tau.iter().all(|x| x.is_finite()));
    }
    let mut th_bad = th;
    th_bad[0] = f64::NAN;
    let out = law.tick(&TickInput {
        t: 0.02,
        step: 0,
        phase: Phase::Dsp,
        x0: join(&th_bad, &v),
    });
    assert_eq!(out.bad_measurement.as_deref(), Some("θ[0] = NaN"));
    // a good measurement afterwards solves again
    let again = law.tick(&TickInput {
        t: 0.03,
        step: 0,
        phase: Phase::Dsp,
        x0: join(&th, &v),
    });
    assert!(again.bad_measurement.is_none() && !again.control.fallback);
}

#[test]
fn a_non_finite_sensor_sample_is_dropped_and_the_estimate_held() {
    let (mut law, th, v) = law();
    let tau = law.actuation().tau;
    let step = SensorEvent::Integrated {
        applied: tau,
        phase: Phase::Dsp,
        dt: 1e-3,
    };
    law.sense(&Measurement::new(th, v), step).unwrap();
    let before = law.estimate();
    let before_tau = law.actuation().tau;
    let mut th_bad = th;
    th_bad[2] = f64::INFINITY;
    for event in [step, SensorEvent::LegSwitch] {
        match law.sense(&Measurement::new(th_bad, v), event) {
            Err(SenseError::BadMeasurement(name)) => assert_eq!(name, "θ[2] = inf"),
            other => panic!("expected a bad measurement, got {other:?}"),
        }
        assert_eq!(law.estimate(), before);
        assert_eq!(law.actuation().tau, before_tau);
    }
    law.sense(&Measurement::new(th, v), step).unwrap();
    assert!(law.estimate().iter().all(|x| x.is_finite()));
}
