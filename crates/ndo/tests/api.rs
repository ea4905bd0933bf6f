//! The API: settings (validation naming the field, RON), error handling
//! (NaN inputs give `NonFinite` naming the input and leave the observer
//! unchanged), reset, the output limit, and the measurement type that makes
//! accelerations impossible.

mod common;

use biped_model::{seed_initial_state, Phase, Vec5};
use common::*;
use ndo::{DisturbanceObserver, Measurement, NdoError, ObserverKind, ObserverSettings};

#[test]
fn validation_names_the_field() {
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let e = ObserverSettings::paper(bad).validate().unwrap_err();
        assert!(
            matches!(
                e,
                NdoError::InvalidSetting {
                    field: "kind.Paper.gain",
                    ..
                }
            ),
            "{e:?}"
        );
        assert!(e.to_string().contains("kind.Paper.gain"), "{e}");
        let e = ObserverSettings::momentum(bad).validate().unwrap_err();
        assert!(e.to_string().contains("kind.Momentum.gain"), "{e}");
        let e = ObserverSettings::paper(10.0)
            .with_limit(bad)
            .validate()
            .unwrap_err();
        assert!(
            matches!(
                e,
                NdoError::InvalidSetting {
                    field: "estimate_limit",
                    ..
                }
            ),
            "{e:?}"
        );
        assert!(e.to_string().contains("estimate_limit"), "{e}");
        // the constructor validates too
        assert!(DisturbanceObserver::new(model(), ObserverSettings::paper(bad)).is_err());
    }
    assert!(ObserverSettings::paper(1e-3)
        .with_limit(50.0)
        .validate()
        .is_ok());
    assert!(ObserverSettings::momentum(50.0).validate().is_ok());
}

#[test]
fn settings_ron_round_trip_and_strict_parsing() {
    for s in [
        ObserverSettings::paper(100.0),
        ObserverSettings::paper(250.5).with_limit(60.0),
        ObserverSettings::momentum(50.0).with_limit(1.5),
    ] {
        let text = ron::ser::to_string_pretty(&s, ron::ser::PrettyConfig::default()).unwrap();
        let back: ObserverSettings = ron::from_str(&text).unwrap();
        assert_eq!(back, s, "{text}");
    }
    // what a scenario file writes
    let s: ObserverSettings =
        ron::from_str("(kind: Paper(gain: 100.0), estimate_limit: Some(60.0))").unwrap();
    assert_eq!(s, ObserverSettings::paper(100.0).with_limit(60.0));
    let s: ObserverSettings = ron::from_str("(kind: Momentum(gain: 50.0))").unwrap();
    assert_eq!(s.kind, ObserverKind::Momentum { gain: 50.0 });
    assert_eq!(s.estimate_limit, None);
    // unknown fields, a missing kind or a missing gain are rejected
    assert!(ron::from_str::<ObserverSettings>("(kind: Paper(gain: 1.0), gain: 2.0)").is_err());
    assert!(ron::from_str::<ObserverSettings>("(kind: Paper(gain: 1.0, c: 2.0))").is_err());
    assert!(ron::from_str::<ObserverSettings>("(estimate_limit: None)").is_err());
    assert!(ron::from_str::<ObserverSettings>("(kind: Paper())").is_err());
}

#[test]
fn measurement_has_exactly_angles_and_rates() {
    // Compile-time guarantee: exhaustive destructuring and a struct literal
    // without `..` stop compiling if a field (an acceleration, say) is added.
    let (theta, thetadot) = seed_initial_state();
    let m = Measurement { theta, thetadot };
    let Measurement {
        theta: a,
        thetadot: b,
    } = m;
    assert_eq!((a, b), (theta, thetadot));
}

fn ready(settings: ObserverSettings) -> DisturbanceObserver {
    let (theta, thetadot) = seed_initial_state();
    let mut obs = DisturbanceObserver::new(model(), settings).unwrap();
    obs.reset(&Measurement::new(theta, thetadot)).unwrap();
    // advance a few samples with a disturbance so the state is non-trivial
    let mut plant = Plant::new(theta, thetadot, Phase::Ssp);
    let mm = model();
    run(
        &mut plant,
        &mut obs,
        0.0,
        20,
        true,
        &|_, me| pd_gravity(&mm, me, &theta, &Vec5::zeros()),
        &|_, _| Vec5::new(3.0, -4.0, 2.0, 1.5, -1.0),
    );
    obs
}

#[test]
fn update_before_reset_is_an_error() {
    let (theta, thetadot) = seed_initial_state();
    let mut obs = DisturbanceObserver::new(model(), ObserverSettings::paper(50.0)).unwrap();
    let meas = Measurement::new(theta, thetadot);
    let z = Vec5::zeros();
    assert_eq!(
        obs.update(&meas, &z, &z, Phase::Ssp, 1e-3),
        Err(NdoError::NotReset)
    );
    assert_eq!(obs.on_leg_switch(&meas), Err(NdoError::NotReset));
    assert_eq!(obs.estimate(), z);
}

#[test]
fn reset_zeroes_the_estimate() {
    let (theta, thetadot) = seed_initial_state();
    for s in [
        ObserverSettings::paper(80.0),
        ObserverSettings::momentum(30.0),
    ] {
        let mut obs = ready(s);
        assert!(obs.estimate().norm() > 1.0);
        obs.reset(&Measurement::new(theta, thetadot)).unwrap();
        assert_eq!(obs.estimate(), Vec5::zeros());
        if let ObserverKind::Paper { gain } = s.kind {
            assert_eq!(obs.internal_state(), -thetadot * gain);
        }
    }
}

#[test]
fn non_finite_inputs_are_errors_and_leave_the_state_unchanged() {
    let (theta, thetadot) = seed_initial_state();
    let good = Measurement::new(theta, thetadot);
    let z = Vec5::zeros();
    let mut bad_v = Vec5::zeros();
    bad_v[2] = f64::NAN;
    let mut inf_v = Vec5::zeros();
    inf_v[4] = f64::INFINITY;
    for s in [
        ObserverSettings::paper(80.0),
        ObserverSettings::momentum(30.0),
    ] {
        for phase in [Phase::Ssp, Phase::Dsp] {
            let mut obs = ready(s);
            let snapshot = (
                obs.estimate(),
                obs.internal_state(),
                *obs.previous_measurement().unwrap(),
            );
            let unchanged = |o: &DisturbanceObserver| {
                assert_eq!(
                    (
                        o.estimate(),
                        o.internal_state(),
                        *o.previous_measurement().unwrap()
                    ),
                    snapshot
                );
            };
            let cases: [(Measurement, Vec5, Vec5, f64, NdoError); 7] = [
                (
                    Measurement::new(theta + bad_v, thetadot),
                    z,
                    z,
                    1e-3,
                    NdoError::NonFinite("meas_next.theta"),
                ),
                (
                    Measurement::new(theta, thetadot + inf_v),
                    z,
                    z,
                    1e-3,
                    NdoError::NonFinite("meas_next.thetadot"),
                ),
                (good, bad_v, z, 1e-3, NdoError::NonFinite("applied_torque")),
                (good, z, inf_v, 1e-3, NdoError::NonFinite("nmpc_torque")),
                (good, z, z, f64::NAN, NdoError::NonFinite("h")),
                (good, z, z, 0.0, NdoError::InvalidSampleTime(0.0)),
                (good, z, z, -1e-3, NdoError::InvalidSampleTime(-1e-3)),
            ];
            for (meas, applied, nmpc, h, expected) in cases {
                assert_eq!(obs.update(&meas, &applied, &nmpc, phase, h), Err(expected));
                unchanged(&obs);
            }
            // absurd but finite inputs that overflow are refused as well
            let huge = Vec5::repeat(f64::MAX);
            assert_eq!(
                obs.update(&good, &huge, &z, phase, 1.0),
                Err(NdoError::NonFinite("estimate"))
            );
            unchanged(&obs);
            assert_eq!(
                obs.on_leg_switch(&Measurement::new(theta + bad_v, thetadot)),
                Err(NdoError::NonFinite("meas_after_switch.theta"))
            );
            unchanged(&obs);
            assert_eq!(
                obs.reset(&Measurement::new(theta, thetadot + bad_v)),
                Err(NdoError::NonFinite("meas.thetadot"))
            );
            unchanged(&obs);
            // and it still works afterwards
            assert!(obs.update(&good, &z, &z, phase, 1e-3).is_ok());
        }
    }
}

#[test]
fn estimate_limit_clips_the_output_only() {
    // A 5 N m disturbance on every joint, limit 2 N m: the handed-out estimate
    // saturates at ±2, the internal (raw) estimate still converges to 5.
    let (theta, _) = seed_initial_state();
    let td = Vec5::repeat(5.0);
    let m = model();
    for s in [
        ObserverSettings::paper(200.0).with_limit(2.0),
        ObserverSettings::momentum(50.0).with_limit(2.0),
    ] {
        let mut plant = Plant::new(theta, Vec5::zeros(), Phase::Ssp);
        let mut obs = observer(s, &plant);
        let samples = run(
            &mut plant,
            &mut obs,
            0.0,
            300,
            true,
            &|_, me| pd_gravity(&m, me, &theta, &Vec5::zeros()),
            &|_, _| td,
        );
        assert!(samples.iter().all(|x| x.estimate.amax() <= 2.0));
        assert_eq!(obs.estimate(), Vec5::repeat(2.0));
        assert!(
            (obs.raw_estimate() - td).amax() < 0.05,
            "{:?}",
            obs.raw_estimate()
        );
    }
}
