//! DSP: the observable part of a constant disturbance converges, the part
//! along range(Jᵀ) is not observable (crate docs, "Double support").
//!
//! Plant: KKT forward dynamics (rear tip held), RK4, seed posture at rest
//! (so J θ̇ = 0 holds exactly at the start), PD + gravity compensation about
//! it; `λ = 0` at that equilibrium.
//!
//! Derivation used by the assertions. With the estimate fed back
//! (`T̄ = T_NMPC − T̂`) the true rear-foot force is `λ(T_NMPC + e)` and the
//! observer uses `λ̄ = λ(T_NMPC)`, so `λ − λ̄ = −W⁻¹ J D⁻¹ e`, `W = J D⁻¹ Jᵀ`, and
//! `ė = −c D⁻¹ Q e`, `Q = I − Jᵀ W⁻¹ J D⁻¹`, `D⁻¹ Q = N (Nᵀ D N)⁻¹ Nᵀ` (N an
//! orthonormal basis of null J). Split `e = N a + Jᵀ μ`:
//! * `a = Nᵀ e` (observable: the disturbance's generalized force on the three
//!   constrained degrees of freedom) obeys `ȧ = −c (Nᵀ D N)⁻¹ a`, so
//!   `t_5% ≤ ln 20 · λ_max(Nᵀ D N) / c` (discrete: ln 20 / (ln(1 + h c/λ)/h));
//! * `μ = (J Jᵀ)⁻¹ J e` (a rear-foot force) does not decay. In the discrete
//!   scheme `e_{k+1} = (D + hcI)⁻¹ (D + hc Jᵀ W⁻¹ J D⁻¹) e_k`, whose left
//!   eigenvectors for the eigenvalue 1 are `(I + hc D⁻¹) Jᵀ`, so the limit is
//!   `e_∞ = Jᵀ μ_∞` with `μ_∞ = [J (I + hc D⁻¹) Jᵀ]⁻¹ J (I + hc D⁻¹) T_d`.

mod common;

use biped_model::{Phase, Vec2, Vec5};
use common::*;
use ndo::ObserverSettings;

fn td() -> Vec5 {
    Vec5::new(3.0, -4.0, 2.0, 1.5, -1.0)
}

fn dsp_run(
    settings: ObserverSettings,
    feedback: bool,
    steps: usize,
    dist: &dyn Fn(&Vec5, &Vec5) -> Vec5,
) -> (Vec<Sample>, f64) {
    let m = model();
    let (th0, thd0) = seed_at_rest();
    let tip0 = m.points(&th0).tip;
    let mut plant = Plant::new(th0, thd0, Phase::Dsp);
    let mut obs = observer(settings, &plant);
    let s = run(
        &mut plant,
        &mut obs,
        0.0,
        steps,
        feedback,
        &|_, me| pd_gravity(&m, me, &th0, &Vec5::zeros()),
        dist,
    );
    let drift = s
        .iter()
        .map(|x| (m.points(&x.theta).tip - tip0).norm())
        .fold(0.0, f64::max);
    (s, drift)
}

#[test]
fn paper_form_observable_part_converges_range_jt_part_stays() {
    let m = model();
    let th0 = seed_at_rest().0;
    let n0 = null_basis(&m, &th0);
    for c in [50.0, 200.0] {
        let (s, drift) = dsp_run(ObserverSettings::paper(c), true, 400, &|_, _| td());
        assert!(drift < 1e-6, "rear tip drifted {drift} m");
        let a0 = (n0.transpose() * td()).norm();
        let lam_c = s
            .iter()
            .map(|x| constrained_lambda_max(&m, &x.theta))
            .fold(constrained_lambda_max(&m, &th0), f64::max);
        let t5_theory = 20f64.ln() * H / (1.0 + H * c / lam_c).ln();
        let obs_err = |x: &Sample| (null_basis(&m, &x.theta).transpose() * x.error()).norm();
        let t5 = settle_time(&s, a0, 0.05, &obs_err).expect("observable part did not converge");
        // prediction of the unobservable remainder
        let dinv = m.mass_matrix(&th0).try_inverse().unwrap();
        let j = m.tip_jacobian(&th0);
        let w = biped_model::Mat5::identity() + dinv * (H * c);
        let mu_pred: Vec2 = (j * w * j.transpose()).try_inverse().unwrap() * (j * w * td());
        let last = s.last().unwrap();
        let mu = range_jt_coeffs(&m, &last.theta, &last.error());
        let mu_euclid0 = range_jt_coeffs(&m, &th0, &td());
        println!(
            "DSP paper c = {c}: |Nᵀe| {a0:.3} → {:.2e} N m, t_5% {t5:.4} s (theory bound {t5_theory:.4} s, λ_max(NᵀDN) = {lam_c:.3}); \
             range(Jᵀ) part of e: μ = ({:.3}, {:.3}) N (predicted ({:.3}, {:.3}), at t = 0 ({:.3}, {:.3})), |Jᵀμ| = {:.3} N m of |T_d| = {:.3}; tip drift {drift:.1e} m",
            obs_err(last),
            mu[0], mu[1], mu_pred[0], mu_pred[1], mu_euclid0[0], mu_euclid0[1],
            (j.transpose() * mu).norm(),
            td().norm()
        );
        assert!(
            t5 <= 1.2 * t5_theory,
            "c = {c}: t_5% {t5} > 1.2 × {t5_theory}"
        );
        assert!(obs_err(last) < 0.01 * a0);
        // not observable: a sizeable rear-foot-force-like error remains, as predicted
        assert!((j.transpose() * mu).norm() > 0.2 * td().norm());
        assert!(
            (mu - mu_pred).norm() < 0.05 * mu_pred.norm(),
            "μ {mu:?} vs {mu_pred:?}"
        );
    }
}

#[test]
fn disturbances_differing_along_range_jt_are_indistinguishable() {
    // T_d and T_d + J(θ)ᵀ μ0 give the same motion (λ absorbs −μ0), hence the
    // same measurements and the same estimate: no observer of θ, θ̇ can tell
    // them apart. μ0 is a 20 N / −30 N rear-foot force.
    let mu0 = Vec2::new(20.0, -30.0);
    let (s1, _) = dsp_run(ObserverSettings::paper(100.0), true, 300, &|_, _| td());
    let m2 = model();
    let (s2, _) = dsp_run(ObserverSettings::paper(100.0), true, 300, &move |th, _| {
        td() + m2.tip_jacobian(th).transpose() * mu0
    });
    let mut dmeas: f64 = 0.0;
    let mut dest: f64 = 0.0;
    let mut ddist: f64 = 0.0;
    for (a, b) in s1.iter().zip(&s2) {
        dmeas = dmeas
            .max((a.theta - b.theta).amax())
            .max((a.thetadot - b.thetadot).amax());
        dest = dest.max((a.estimate - b.estimate).amax());
        ddist = ddist.max((a.disturbance - b.disturbance).norm());
    }
    println!("disturbances differ by |Jᵀμ0| = {ddist:.2} N m; measurements differ by {dmeas:.1e}, estimates by {dest:.1e} N m");
    assert!(ddist > 10.0);
    assert!(dmeas < 1e-9 && dest < 1e-6);
}

#[test]
fn without_feedback_the_estimate_converges_to_q_td() {
    // T̄ = T_NMPC: dT̂/dt = c D⁻¹ (Q T_d − T̂), all modes of D, so
    // |Q T_d − T̂| falls to 5 % by ln 20 / (ln(1 + h c/λ_max(D))/h); the
    // remaining error T_d − Q T_d = Jᵀ W⁻¹ J D⁻¹ T_d is the D⁻¹-orthogonal
    // range(Jᵀ) component.
    let m = model();
    let c = 100.0;
    let (s, _) = dsp_run(ObserverSettings::paper(c), false, 400, &|_, _| td());
    let target = |x: &Sample| dsp_projector(&m, &x.theta) * x.disturbance;
    let e0 = target(&s[0]).norm();
    let lmax = s
        .iter()
        .map(|x| d_eigenvalues(&m, &x.theta)[4])
        .fold(0.0, f64::max);
    let t5_theory = 20f64.ln() * H / (1.0 + H * c / lmax).ln();
    let t5 = settle_time(&s, e0, 0.05, &|x| (target(x) - x.estimate).norm()).unwrap();
    let last = s.last().unwrap();
    let rem = last.disturbance - last.estimate;
    let nt = null_basis(&m, &last.theta).transpose() * rem;
    println!(
        "DSP open loop c = {c}: |Q T_d − T̂| → {:.2e}, t_5% {t5:.4} s (bound {t5_theory:.4} s); remaining error {:.3} N m, its null(J) part {:.1e}",
        (target(last) - last.estimate).norm(),
        rem.norm(),
        nt.norm()
    );
    assert!(t5 <= 1.2 * t5_theory);
    assert!((target(last) - last.estimate).norm() < 0.01 * e0);
    assert!(nt.norm() < 1e-2 && rem.norm() > 0.2 * td().norm());
}

#[test]
fn momentum_form_q_part_decays_at_rate_k() {
    // Momentum observer, feedback: discrete e_{k+1} = (I − hK/(1+hK) Q) e_k, and
    // Q is a projector, so Q e decays by exactly 1/(1 + hK) per step and
    // (I − Q) e = Jᵀ W⁻¹ J D⁻¹ T_d stays.
    let m = model();
    let k = 50.0;
    let (s, _) = dsp_run(ObserverSettings::momentum(k), true, 300, &|_, _| td());
    let q0 = dsp_projector(&m, &seed_at_rest().0);
    let qe = |x: &Sample| (dsp_projector(&m, &x.theta) * x.error()).norm();
    let e0 = (q0 * td()).norm();
    let ratio = qe(&s[39]) / e0;
    let expected = (1.0 + H * k).powi(-40);
    let unobs0 = td() - q0 * td();
    let last = s.last().unwrap();
    let unobs = last.error() - dsp_projector(&m, &last.theta) * last.error();
    println!(
        "DSP momentum K = {k}: |Q e(40 ms)|/|Q e0| {ratio:.4} (theory {expected:.4}); (I − Q) e: {:.3} N m at t = 0, {:.3} N m at the end",
        unobs0.norm(),
        unobs.norm()
    );
    assert!((ratio / expected - 1.0).abs() < 0.05);
    assert!(qe(last) < 0.01 * e0);
    assert!((unobs - unobs0).norm() < 0.02 * unobs0.norm());
    assert!(unobs0.norm() > 0.2 * td().norm());
}
