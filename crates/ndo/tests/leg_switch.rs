//! Leg switch: the estimate is relabelled exactly (`T̂_new = T_switch T̂_old`)
//! and stays continuous through the impact, the switch and the following
//! DSP; relabelling φ instead would jump by `c T_switch (θ̇⁺ − θ̇⁻)`.
//!
//! Scenario: SSP with a constant disturbance, PD + gravity compensation to a
//! 1 Hz sinusoid (so the rates are ≈ 1 rad/s at the impact), estimate fed
//! back; at t = 0.3 s the plastic impact (spec Section 9) and the switch
//! (Section 10) are applied to the plant state, the plant continues in DSP
//! holding the switched posture, and the disturbance, a generalized force,
//! relabels like the estimate.

mod common;

use biped_model::{seed_initial_state, switch_legs, switch_vector, BipedData, Phase, Vec2, Vec5};
use common::*;
use ndo::{Measurement, ObserverSettings};

fn td() -> Vec5 {
    Vec5::new(3.0, -4.0, 2.0, 1.5, -1.0)
}

#[test]
fn estimate_is_relabelled_exactly_and_stays_continuous() {
    let m = model();
    let (th0, _) = seed_initial_state();
    let amp = Vec5::new(0.1, 0.15, 0.05, 0.15, 0.15);
    let w = 2.0 * std::f64::consts::PI;
    let th_ref = move |t: f64| th0 + amp * (w * t).sin();
    let thd_ref = move |t: f64| amp * (w * (w * t).cos());
    for settings in [
        ObserverSettings::paper(200.0),
        ObserverSettings::momentum(50.0),
    ] {
        let mut plant = Plant::new(th0, thd_ref(0.0), Phase::Ssp);
        let mut obs = observer(settings, &plant);
        let ssp = run(
            &mut plant,
            &mut obs,
            0.0,
            300,
            true,
            &|t, me| pd_gravity(&m, me, &th_ref(t), &thd_ref(t)),
            &|_, _| td(),
        );
        let before = obs.estimate();
        assert!(
            ssp.last().unwrap().error().norm() < 0.05,
            "not converged before the switch"
        );

        // impact and switch of the plant
        let (th_minus, thd_minus) = (plant.theta, plant.thetadot);
        let mut data = BipedData::new(&m);
        let imp = m.impact(&mut data, &th_minus, &thd_minus).unwrap();
        let sw = switch_legs(&m, &th_minus, &imp.thetadot_plus, &Vec2::zeros());
        let dv = (imp.thetadot_plus - thd_minus).norm();
        plant.theta = sw.theta;
        plant.thetadot = sw.thetadot;
        plant.phase = Phase::Dsp;
        let after = Measurement::new(sw.theta, sw.thetadot);
        assert!(
            (m.tip_jacobian(&sw.theta) * sw.thetadot).norm() < 1e-9,
            "DSP start inconsistent"
        );

        let phi_old = obs.internal_state();
        obs.on_leg_switch(&after).unwrap();
        // exact relabelling (T_switch is a signed permutation: no rounding)
        assert_eq!(obs.estimate(), switch_vector(&before));
        assert_eq!(obs.previous_measurement(), Some(&after));
        let c = obs.gain();
        if let ndo::ObserverKind::Paper { .. } = settings.kind {
            let phi = obs.internal_state();
            assert!((phi + sw.thetadot * c - obs.estimate()).amax() < 1e-12 * (1.0 + c));
            // what relabelling φ would have given: a jump of c |Δθ̇|
            let naive = switch_vector(&phi_old) + sw.thetadot * c;
            let spike = (naive - obs.estimate()).norm();
            println!("paper c = {c}: |θ̇⁺ − θ̇⁻| = {dv:.3} rad/s, relabelling φ would jump by {spike:.1} N m");
            assert!((spike - c * dv).abs() < 1e-9 * spike.max(1.0));
            assert!(
                spike > 10.0,
                "the scenario should have a real velocity jump"
            );
        }

        // DSP after the switch: hold the switched posture, disturbance relabelled
        let td_new = switch_vector(&td());
        let th_hold = sw.theta;
        let dsp = run(
            &mut plant,
            &mut obs,
            0.3,
            100,
            true,
            &|_, me| pd_gravity(&m, me, &th_hold, &Vec5::zeros()),
            &|_, _| td_new,
        );
        let mut prev = switch_vector(&before);
        let mut max_jump: f64 = 0.0;
        let mut max_obs_err: f64 = 0.0;
        let mut max_err: f64 = 0.0;
        for s in &dsp {
            max_jump = max_jump.max((s.estimate - prev).amax());
            prev = s.estimate;
            let n = null_basis(&m, &s.theta);
            max_obs_err = max_obs_err.max((n.transpose() * s.error()).norm());
            max_err = max_err.max(s.error().norm());
        }
        let ssp_jump = ssp
            .windows(2)
            .skip(200)
            .map(|w| (w[1].estimate - w[0].estimate).amax())
            .fold(0.0, f64::max);
        println!(
            "{:?}: max |ΔT̂| per sample in the 100 ms after the switch {max_jump:.4} N m (last 100 ms of SSP: {ssp_jump:.4}); max |e| {max_err:.4}, max |Nᵀe| {max_obs_err:.4} N m",
            settings.kind
        );
        assert!(
            max_jump < 0.02,
            "estimate jumped by {max_jump} N m after the switch"
        );
        assert!(max_err < 0.1 && max_obs_err < 0.1);
    }
}
