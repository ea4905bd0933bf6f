//! The seed's friction (eq. 21, spec Section 13) injected into an SSP
//! simulation: the estimate follows the true friction torque.
//!
//! Plant: nominal SSP forward dynamics with `T_d = −T_f(θ̇)`,
//! `T_f,i = 5 tanh(θ̇_i / 0.01) + 0.6 θ̇_i` on the absolute rates (smooth sign
//! with ε = 0.01 rad/s inside the integrator, 0.1 ms RK4 substeps). PD +
//! gravity compensation to a 1 Hz sinusoidal reference (0.1–0.3 rad) about the seed posture
//! so the rates are not ≈ 0 and each joint reverses several times; the
//! estimate is fed back (friction compensation). The estimate is compared
//! with the true friction at the same sample, over 0.1..1.1 s (after the
//! start-up transient from a zero estimate).
//!
//! The error concentrates at the rate reversals: there the Coulomb term is a
//! 10 N m step (tanh(θ̇/0.01) switches within a few ms), which any observer
//! follows only with its own time constants (λ_i(D)/c for the paper form, 1/K
//! for the momentum form). The test therefore also reports the RMS error over
//! the samples at least 50 ms after the last reversal of any joint.

mod common;

use biped_model::{seed_initial_state, Phase, Vec5};
use common::*;
use ndo::ObserverSettings;

struct Result {
    rms_err: f64,
    /// RMS error over the samples at least 50 ms after the last rate reversal of any joint.
    rms_err_smooth: f64,
    smooth_fraction: f64,
    rms_friction: f64,
    rms_rate: f64,
    reversals: usize,
}

fn run_friction(settings: ObserverSettings) -> Result {
    let m = model();
    let (th0, _) = seed_initial_state();
    let amp = Vec5::new(0.2, 0.3, 0.1, 0.3, 0.3);
    let phase = Vec5::new(0.0, 0.7, 1.4, 2.1, 2.8);
    let w = 2.0 * std::f64::consts::PI * 1.0;
    let th_ref = move |t: f64| th0 + amp.component_mul(&(phase.map(|p| (w * t + p).sin())));
    let thd_ref = move |t: f64| amp.component_mul(&(phase.map(|p| w * (w * t + p).cos())));
    let mut plant = Plant::new(th_ref(0.0), thd_ref(0.0), Phase::Ssp);
    let mut obs = observer(settings, &plant);
    let s = run(
        &mut plant,
        &mut obs,
        0.0,
        1100,
        true,
        &|t, me| pd_gravity(&m, me, &th_ref(t), &thd_ref(t)),
        &|_, thd| -friction(thd),
    );
    let tail: Vec<&Sample> = s.iter().filter(|x| x.t > 0.1).collect();
    let comp = |f: &dyn Fn(&Sample) -> Vec5| {
        rms(&tail
            .iter()
            .flat_map(|x| f(x).iter().copied().collect::<Vec<_>>())
            .collect::<Vec<_>>())
    };
    let mut reversals = 0;
    let mut last_reversal = f64::NEG_INFINITY;
    let mut smooth = vec![];
    for w in s.windows(2) {
        for i in 0..5 {
            if w[0].thetadot[i].signum() != w[1].thetadot[i].signum() {
                reversals += 1;
                last_reversal = w[1].t;
            }
        }
        if w[1].t > 0.1 && w[1].t - last_reversal >= 0.05 {
            smooth.extend(w[1].error().iter().copied());
        }
    }
    Result {
        rms_err: comp(&|x| x.error()),
        rms_err_smooth: rms(&smooth),
        smooth_fraction: smooth.len() as f64 / (5 * tail.len()) as f64,
        rms_friction: comp(&|x| x.disturbance),
        rms_rate: comp(&|x| x.thetadot),
        reversals,
    }
}

#[test]
fn estimate_follows_friction_in_ssp() {
    // Measured (per-component RMS over 0.1..1.1 s, RMS friction 5.75 N m,
    // RMS rate 1.5 rad/s, 10 reversals):
    //   paper c = 50:     2.17 N m overall (38 %), 1.45 N m away from reversals
    //   paper c = 200:    0.87 N m overall (15 %), 0.26 N m away from reversals
    //   momentum K = 50:  1.26 N m overall (22 %), 0.41 N m away from reversals
    // Asserted with about 35-50 % margin.
    let mut overall = vec![];
    for (settings, bound, bound_smooth) in [
        (ObserverSettings::paper(50.0), 3.0, 2.0),
        (ObserverSettings::paper(200.0), 1.2, 0.4),
        (ObserverSettings::momentum(50.0), 1.7, 0.6),
    ] {
        let r = run_friction(settings);
        println!(
            "{:?}: RMS error {:.3} N m, away from reversals {:.3} N m ({:.0} % of the samples), RMS friction {:.3} N m ({:.1} %), RMS rate {:.2} rad/s, {} rate reversals",
            settings.kind,
            r.rms_err,
            r.rms_err_smooth,
            100.0 * r.smooth_fraction,
            r.rms_friction,
            100.0 * r.rms_err / r.rms_friction,
            r.rms_rate,
            r.reversals
        );
        assert!(r.rms_rate > 0.3, "the joints should move");
        assert!(r.reversals >= 10, "the friction should switch sign");
        assert!(
            r.rms_err < bound,
            "{:?}: RMS error {}",
            settings.kind,
            r.rms_err
        );
        assert!(
            r.rms_err_smooth < bound_smooth,
            "{:?}: RMS error away from reversals {}",
            settings.kind,
            r.rms_err_smooth
        );
        assert!(r.rms_err < 0.4 * r.rms_friction);
        overall.push(r.rms_err);
    }
    // the larger paper gain follows the friction more closely
    assert!(overall[1] < 0.6 * overall[0]);
}
