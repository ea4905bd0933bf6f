//! SSP: a constant generalized disturbance injected into the nominal plant
//! (biped-model forward dynamics, RK4, observer in the loop with the estimate
//! fed back) is estimated with the error decay the theory predicts.
//!
//! Theory used by the assertions (crate docs): the discrete error of the
//! implicit scheme is `e_{k+1} = (D_k + h c I)⁻¹ D_k e_k` (plus an O(h) bias
//! from the plant's own integration), so the Euclidean norm contracts per
//! step by at least `ρ_k = λ_max(D_k) / (λ_max(D_k) + h c)`: with
//! `λ̂ = max_k λ_max(D_k)` along the trajectory (D changes with θ),
//! `|e(t)| ≤ |e0| exp(−r t)`, `r = ln(1 + h c / λ̂) / h → c / λ̂` as h → 0, and
//! the time to 5 % is at most `t_5% = ln 20 / r ≈ ln 20 · λ̂ / c`. The slowest
//! mode (the eigenvector of D for λ_max ≈ 5.57 kg m², whole-body lean) decays
//! at exactly that rate, which the second test checks sharply.

mod common;

use biped_model::{seed_initial_state, Phase, Vec5};
use common::*;
use ndo::ObserverSettings;

/// A generic constant disturbance [N m] (mostly in the fast modes of D).
fn generic_td() -> Vec5 {
    Vec5::new(3.0, -4.0, 2.0, 1.5, -1.0)
}

struct Run {
    samples: Vec<Sample>,
    lambda_hat: f64,
    max_dev: f64,
}

/// Hold the seed posture with PD + gravity compensation, starting from the
/// seed's rates (`moving`) or at rest, estimate fed back.
fn simulate(settings: ObserverSettings, td: Vec5, moving: bool, steps: usize) -> Run {
    let (th0, thd0) = seed_initial_state();
    let m = model();
    let mut plant = Plant::new(th0, if moving { thd0 } else { Vec5::zeros() }, Phase::Ssp);
    let mut obs = observer(settings, &plant);
    let samples = run(
        &mut plant,
        &mut obs,
        0.0,
        steps,
        true,
        &|_, me| pd_gravity(&m, me, &th0, &Vec5::zeros()),
        &|_, _| td,
    );
    let lambda_hat = samples
        .iter()
        .map(|s| d_eigenvalues(&m, &s.theta)[4])
        .fold(d_eigenvalues(&m, &th0)[4], f64::max);
    let max_dev = samples
        .iter()
        .map(|s| (s.theta - th0).amax())
        .fold(0.0, f64::max);
    Run {
        samples,
        lambda_hat,
        max_dev,
    }
}

/// Discrete-time rate bound r = ln(1 + h c / λ) / h [1/s].
fn rate(c: f64, lambda: f64) -> f64 {
    (1.0 + H * c / lambda).ln() / H
}

#[test]
fn error_decays_exponentially_within_theory_time_c50_c200() {
    let td = generic_td();
    let e0 = td.norm();
    for c in [50.0, 200.0] {
        let r = simulate(ObserverSettings::paper(c), td, true, 600);
        let m = model();
        // The robot moves (seed rates, PD transient): D changes along the run.
        assert!(r.max_dev > 0.02, "c = {c}: the test should move the robot");
        assert!(
            r.max_dev < 0.2,
            "c = {c}: the robot left the posture ({})",
            r.max_dev
        );
        // Exponential envelope, step by step with the local λ_max(D_k):
        // |e_k| ≤ |e0| Π ρ_j (1 + 2 %) + a floor of 1 % of |e0| for the O(h)
        // bias of the discretization (measured: ≤ 0.3 % of |e0|).
        let mut bound = e0;
        let mut theta_prev = seed_initial_state().0;
        for s in &r.samples {
            let l = d_eigenvalues(&m, &theta_prev)[4];
            bound *= l / (l + H * c);
            theta_prev = s.theta;
            let e = s.error().norm();
            assert!(
                e <= 1.02 * bound + 0.01 * e0,
                "c = {c}, t = {:.3}: |e| = {e:.4} above the envelope {bound:.4}",
                s.t
            );
        }
        // Time to 5 %: theory t_5% = ln 20 / r(c, λ̂) (≈ ln 20 λ̂ / c), safety factor 1.2.
        let t5_theory = 20f64.ln() / rate(c, r.lambda_hat);
        let t5 = settle_time(&r.samples, e0, 0.05, &|s| s.error().norm())
            .expect("error never within 5 %");
        println!(
            "c = {c}: λ̂ = {:.4} kg m², t_5% theory {t5_theory:.4} s, measured {t5:.4} s, final |e| = {:.2e} N m",
            r.lambda_hat,
            r.samples.last().unwrap().error().norm()
        );
        assert!(
            t5 <= 1.2 * t5_theory,
            "c = {c}: t_5% = {t5} > 1.2 × {t5_theory}"
        );
        // It stays converged (the bias is small): last 100 ms within 1 % of |e0|.
        for s in &r.samples[r.samples.len() - 100..] {
            assert!(
                s.error().norm() < 0.01 * e0,
                "c = {c}: bias {}",
                s.error().norm()
            );
        }
    }
}

#[test]
fn slowest_mode_decays_at_c_over_lambda_max() {
    // A disturbance along the eigenvector of D(θ0) for λ_max, robot at rest,
    // estimate fed back: D stays ≈ D(θ0), so the error stays in that mode and
    // decays at exactly r = ln(1 + h c / λ_max) / h. The fitted rate must match
    // within 5 % and t_5% within 5 %, and the t_5% ratio of the two gains must
    // be the gain ratio (4) within 5 %.
    let m = model();
    let th0 = seed_initial_state().0;
    let lmax = d_eigenvalues(&m, &th0)[4];
    let td = slowest_mode(&m, &th0) * 10.0;
    let mut t5s = vec![];
    for c in [50.0, 200.0] {
        let r = simulate(ObserverSettings::paper(c), td, false, 600);
        let theory_rate = rate(c, lmax);
        let t5_theory = 20f64.ln() / theory_rate;
        let t5 = settle_time(&r.samples, td.norm(), 0.05, &|s| s.error().norm()).unwrap();
        // least-squares slope of ln|e| over the samples with 5 % < |e|/|e0| < 80 %
        let pts: Vec<(f64, f64)> = r
            .samples
            .iter()
            .map(|s| (s.t, (s.error().norm() / td.norm()).ln()))
            .filter(|&(_, l)| l < 0.8f64.ln() && l > 0.05f64.ln())
            .collect();
        let n = pts.len() as f64;
        let (mt, ml) = (
            pts.iter().map(|p| p.0).sum::<f64>() / n,
            pts.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let slope = pts.iter().map(|p| (p.0 - mt) * (p.1 - ml)).sum::<f64>()
            / pts.iter().map(|p| (p.0 - mt).powi(2)).sum::<f64>();
        println!(
            "c = {c}: λ_max = {lmax:.4}, rate theory {theory_rate:.3} 1/s (c/λ = {:.3}), fitted {:.3}; t_5% theory {t5_theory:.4} s, measured {t5:.4} s",
            c / lmax,
            -slope
        );
        assert!(
            (-slope / theory_rate - 1.0).abs() < 0.05,
            "c = {c}: fitted rate {} vs theory {theory_rate}",
            -slope
        );
        assert!(
            (t5 / t5_theory - 1.0).abs() < 0.05,
            "c = {c}: t_5% {t5} vs {t5_theory}"
        );
        t5s.push(t5);
    }
    let ratio = t5s[0] / t5s[1];
    assert!(
        (ratio / 4.0 - 1.0).abs() < 0.05,
        "t_5% ratio {ratio}, expected ≈ 4"
    );
}

#[test]
fn larger_gain_converges_faster() {
    // The paper's remark, over two gains, same scenario (seed rates, generic
    // disturbance): the error after 100 ms and the time to 5 %.
    let td = generic_td();
    let r50 = simulate(ObserverSettings::paper(50.0), td, true, 300);
    let r200 = simulate(ObserverSettings::paper(200.0), td, true, 300);
    let e50 = r50.samples[99].error().norm();
    let e200 = r200.samples[99].error().norm();
    let t50 = settle_time(&r50.samples, td.norm(), 0.05, &|s| s.error().norm()).unwrap();
    let t200 = settle_time(&r200.samples, td.norm(), 0.05, &|s| s.error().norm()).unwrap();
    println!("|e(0.1 s)|: c = 50 {e50:.4}, c = 200 {e200:.4} N m; t_5%: {t50:.4} s vs {t200:.4} s");
    assert!(
        e200 < 0.2 * e50,
        "c = 200 not faster at 0.1 s: {e200} vs {e50}"
    );
    assert!(
        t200 < 0.5 * t50,
        "c = 200 not faster to 5 %: {t200} vs {t50}"
    );
}

#[test]
fn below_the_lyapunov_bound_the_error_still_contracts() {
    // The paper's V = eᵀDe asks for c > λ_max(Ḋ)/2. That is sufficient, not
    // necessary: for a constant disturbance d|e|²/dt = −2c eᵀD⁻¹e < 0 for
    // every c > 0. Here c = 1 and the robot swings (PD to a 2 Hz sinusoid), so
    // λ_max(Ḋ)/2 exceeds c along the run; |e| must still decrease at every step
    // (up to the O(h) bias) and follow |e0| Π ρ_k.
    let m = model();
    let (th0, _) = seed_initial_state();
    let amp = Vec5::new(0.15, 0.2, 0.1, 0.2, 0.2);
    let w = 2.0 * std::f64::consts::PI * 2.0;
    let th_ref = move |t: f64| th0 + amp * (w * t).sin();
    let thd_ref = move |t: f64| amp * (w * (w * t).cos());
    let mut plant = Plant::new(th0, thd_ref(0.0), Phase::Ssp);
    let c = 1.0;
    let mut obs = observer(ObserverSettings::paper(c), &plant);
    let td = slowest_mode(&m, &th0) * 10.0;
    let samples = run(
        &mut plant,
        &mut obs,
        0.0,
        500,
        true,
        &|t, me| pd_gravity(&m, me, &th_ref(t), &thd_ref(t)),
        &|_, _| td,
    );
    let mut max_ddot_half: f64 = 0.0;
    let mut prev = td.norm();
    let mut bound = td.norm();
    let mut theta_prev = th0;
    for s in &samples {
        let ddot = (0..5).fold(biped_model::Mat5::zeros(), |acc, k| {
            acc + m.mass_matrix_partial(&s.theta, k) * s.thetadot[k]
        });
        let lmax_ddot = nalgebra::SymmetricEigen::new(ddot).eigenvalues.max();
        max_ddot_half = max_ddot_half.max(lmax_ddot / 2.0);
        let l = d_eigenvalues(&m, &theta_prev)[4];
        bound *= l / (l + H * c);
        theta_prev = s.theta;
        let e = s.error().norm();
        assert!(
            e <= prev + 1e-3,
            "t = {:.3}: |e| grew from {prev} to {e}",
            s.t
        );
        assert!(
            e <= bound * 1.01 + 1e-2,
            "t = {:.3}: |e| = {e} above {bound}",
            s.t
        );
        prev = e;
    }
    println!(
        "c = {c}, max λ_max(Ḋ)/2 = {max_ddot_half:.2}, |e| {:.3} → {:.3} N m",
        td.norm(),
        prev
    );
    assert!(
        max_ddot_half > c,
        "the run should violate the Lyapunov bound"
    );
    assert!(prev < 0.95 * td.norm());
}

#[test]
fn momentum_observer_converges_at_rate_k_in_every_mode() {
    // ė = −K e for every mode: discrete e_{k+1} = e_k / (1 + h K), so
    // t_5% = ln 20 / (ln(1 + h K) / h) whatever the direction of T_d — the
    // generic disturbance and the slowest mode of D give the same time.
    let k = 50.0;
    let t5_theory = 20f64.ln() * H / (1.0 + H * k).ln();
    let m = model();
    let th0 = seed_initial_state().0;
    for (name, td) in [
        ("generic", generic_td()),
        ("slowest D mode", slowest_mode(&m, &th0) * 10.0),
    ] {
        let r = simulate(ObserverSettings::momentum(k), td, true, 300);
        let t5 = settle_time(&r.samples, td.norm(), 0.05, &|s| s.error().norm()).unwrap();
        // the error after 40 ms against (1 + hK)^−40
        let ratio = r.samples[39].error().norm() / td.norm();
        let expected = (1.0 + H * k).powi(-40);
        println!("momentum K = {k}, {name}: t_5% theory {t5_theory:.4} s, measured {t5:.4} s; |e(40 ms)|/|e0| {ratio:.4} (theory {expected:.4})");
        assert!(
            (t5 / t5_theory - 1.0).abs() < 0.05,
            "{name}: t_5% {t5} vs {t5_theory}"
        );
        assert!(
            (ratio / expected - 1.0).abs() < 0.05,
            "{name}: {ratio} vs {expected}"
        );
        for s in &r.samples[200..] {
            assert!(
                s.error().norm() < 0.01 * td.norm(),
                "{name}: bias {}",
                s.error().norm()
            );
        }
    }
}
