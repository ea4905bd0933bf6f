//! Property tests: the implementation is the spec's discretization, exactly.
//!
//! For a plant advanced by the same first-order rule the observer assumes
//! (`D_k (θ̇_{k+1} − θ̇_k) = h (T̄ + T_d + Jᵀλ − H_k − G_k)`, resp.
//! `p_{k+1} = p_k + h (T̄ + T_d + Jᵀλ + C_kᵀ θ̇_k − G_k)`), the observer's new
//! estimate obeys the closed-form error recursion of the crate docs, for
//! random valid states, torques, disturbances, gains and sample times:
//! * paper form: `(D_k + h c I) T̂_{k+1} = D_k T̂_k + h c (T_d + Jᵀ(λ − λ̄))`,
//!   hence in SSP `e_{k+1} = (D_k + h c I)⁻¹ D_k e_k` and
//!   `|e_{k+1}| ≤ λ_max/(λ_max + h c) |e_k|`;
//! * momentum form: `(1 + h K) r_{k+1} = r_k + h K (T_d + Jᵀ(λ − λ̄))`.

use biped_model::{switch_vector, BipedData, BipedModel, Mat5, ModelParams, Phase, Vec2, Vec5};
use nalgebra::SymmetricEigen;
use ndo::{DisturbanceObserver, Measurement, ObserverSettings};
use proptest::prelude::*;
use test_support::{state, torques};

fn model() -> BipedModel {
    BipedModel::new(ModelParams::default()).unwrap()
}

/// One plant step by the observer's own first-order rule (paper form):
/// returns the next measurement and λ (zero in SSP).
fn euler_step(
    m: &BipedModel,
    phase: Phase,
    x: &Measurement,
    torque: &Vec5,
    h: f64,
) -> (Measurement, Vec2) {
    let mut data = BipedData::new(m);
    let acc = m
        .forward_dynamics(&mut data, phase, &x.theta, &x.thetadot, torque)
        .unwrap();
    let thd = x.thetadot + acc * h;
    (Measurement::new(x.theta + thd * h, thd), data.lambda)
}

fn nominal_lambda(m: &BipedModel, x: &Measurement, torque: &Vec5) -> Vec2 {
    let mut data = BipedData::new(m);
    m.forward_dynamics(&mut data, Phase::Dsp, &x.theta, &x.thetadot, torque)
        .unwrap();
    data.lambda
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn paper_form_is_the_implicit_recursion(
        (theta, thetadot) in state(),
        applied in torques(60.0),
        nmpc in torques(60.0),
        td in torques(20.0),
        c in 1.0..1000.0f64,
        h in 1e-4..1e-2f64,
        dsp in any::<bool>(),
    ) {
        let m = model();
        let phase = if dsp { Phase::Dsp } else { Phase::Ssp };
        let mut obs = DisturbanceObserver::new(m.clone(), ObserverSettings::paper(c)).unwrap();
        let mut x = Measurement::new(theta, thetadot);
        obs.reset(&x).unwrap();
        for _ in 0..2 {
            let (next, lambda) = euler_step(&m, phase, &x, &(applied + td), h);
            let lbar = if dsp { nominal_lambda(&m, &x, &nmpc) } else { Vec2::zeros() };
            let d = m.mass_matrix(&x.theta);
            let j = m.tip_jacobian(&x.theta);
            let old = obs.estimate();
            let new = obs.update(&next, &applied, &nmpc, phase, h).unwrap();
            let a = d + Mat5::identity() * (h * c);
            let expected = a.try_inverse().unwrap() * (d * old + (td + j.transpose() * (lambda - lbar)) * (h * c));
            let scale = 1.0 + td.norm() + applied.norm() + c * next.thetadot.norm() + (lambda - lbar).norm();
            prop_assert!((new - expected).amax() < 1e-9 * scale, "{new} vs {expected}");
            if !dsp {
                // Euclidean contraction of the error by λ_max / (λ_max + h c)
                let lmax = SymmetricEigen::new(d).eigenvalues.max();
                let (e0, e1) = ((td - old).norm(), (td - new).norm());
                prop_assert!(e1 <= lmax / (lmax + h * c) * e0 + 1e-9 * scale);
            }
            x = next;
        }
    }

    #[test]
    fn momentum_form_is_the_backward_euler_recursion(
        (theta, thetadot) in state(),
        applied in torques(60.0),
        nmpc in torques(60.0),
        td in torques(20.0),
        k in 1.0..500.0f64,
        h in 1e-4..1e-2f64,
        dsp in any::<bool>(),
    ) {
        let m = model();
        let phase = if dsp { Phase::Dsp } else { Phase::Ssp };
        let mut obs = DisturbanceObserver::new(m.clone(), ObserverSettings::momentum(k)).unwrap();
        let mut x = Measurement::new(theta, thetadot);
        obs.reset(&x).unwrap();
        for _ in 0..2 {
            // momentum step: p_{k+1} = p_k + h (T̄ + T_d + Jᵀλ + Cᵀθ̇ − G), C from biped-model
            let mut data = BipedData::new(&m);
            m.forward_dynamics(&mut data, phase, &x.theta, &x.thetadot, &(applied + td)).unwrap();
            let lambda = data.lambda;
            let j = m.tip_jacobian(&x.theta);
            let ct = m.coriolis_matrix(&x.theta, &x.thetadot).transpose() * x.thetadot;
            let p = m.mass_matrix(&x.theta) * x.thetadot
                + (applied + td + j.transpose() * lambda + ct - m.gravity_vector(&x.theta)) * h;
            let theta_next = x.theta + x.thetadot * h;
            let next = Measurement::new(theta_next, m.mass_matrix(&theta_next).try_inverse().unwrap() * p);
            let lbar = if dsp { nominal_lambda(&m, &x, &nmpc) } else { Vec2::zeros() };
            let old = obs.estimate();
            let new = obs.update(&next, &applied, &nmpc, phase, h).unwrap();
            let expected = (old + (td + j.transpose() * (lambda - lbar)) * (h * k)) / (1.0 + h * k);
            let scale = 1.0 + td.norm() + applied.norm() + k * p.norm() + (lambda - lbar).norm();
            prop_assert!((new - expected).amax() < 1e-9 * scale, "{new} vs {expected}");
            x = next;
        }
    }

    #[test]
    fn leg_switch_relabels_exactly_and_is_an_involution(
        (theta, thetadot) in state(),
        applied in torques(60.0),
        c in 1.0..1000.0f64,
        momentum in any::<bool>(),
    ) {
        let m = model();
        let s = if momentum { ObserverSettings::momentum(c) } else { ObserverSettings::paper(c) };
        let mut obs = DisturbanceObserver::new(m.clone(), s).unwrap();
        let x = Measurement::new(theta, thetadot);
        obs.reset(&x).unwrap();
        let (next, _) = euler_step(&m, Phase::Ssp, &x, &(applied + Vec5::repeat(3.0)), 1e-3);
        obs.update(&next, &applied, &applied, Phase::Ssp, 1e-3).unwrap();
        let before = obs.estimate();
        let switched = Measurement::new(switch_vector(&next.theta), switch_vector(&next.thetadot));
        obs.on_leg_switch(&switched).unwrap();
        prop_assert_eq!(obs.estimate(), switch_vector(&before));
        obs.on_leg_switch(&next).unwrap();
        prop_assert_eq!(obs.estimate(), before);
    }
}
