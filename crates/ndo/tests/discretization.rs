//! The implicit discretization stays stable at h c ≫ 2 λ_min(D) with the
//! estimate fed back, where the explicit variants diverge (crate docs,
//! "Discretization"): here c = 500, h = 1 ms, so h c = 0.5 while
//! 2 λ_min(D) ≈ 0.059 at the seed posture. Error multiplier per step of the
//! explicit variants, mode i: 1 − h c / λ_i ≈ −16 for the lightest mode.

mod common;

use biped_model::{seed_initial_state, BipedData, BipedModel, Mat5, Phase, Vec5};
use common::*;
use ndo::{Measurement, ObserverSettings};

const C: f64 = 500.0;

fn td() -> Vec5 {
    Vec5::new(3.0, -4.0, 2.0, 1.5, -1.0)
}

#[derive(Clone, Copy, PartialEq)]
enum Variant {
    /// Implicit formula but θ̇_k (not θ̇_{k+1}) in the c θ̇ term.
    OldRate,
    /// Forward Euler: φ_{k+1} = φ_k + h c D⁻¹ (H + G − T̄ − c θ̇_k − φ_k).
    ForwardEuler,
}

/// The explicit alternatives, written out here only to show that they fail.
struct ExplicitObserver {
    model: BipedModel,
    data: BipedData,
    phi: Vec5,
    prev: Measurement,
    variant: Variant,
}

impl ExplicitObserver {
    fn update(&mut self, next: &Measurement, applied: &Vec5) -> Vec5 {
        let (th, thd) = (self.prev.theta, self.prev.thetadot);
        self.model.compute_terms(&mut self.data, &th, &thd);
        let d = self.data.d;
        let f = self.data.h + self.data.g - applied - thd * C;
        self.phi = match self.variant {
            Variant::OldRate => {
                (d + Mat5::identity() * (H * C)).try_inverse().unwrap()
                    * (d * self.phi + f * (H * C))
            }
            Variant::ForwardEuler => {
                self.phi + d.try_inverse().unwrap() * ((f - self.phi) * (H * C))
            }
        };
        self.prev = *next;
        self.phi + next.thetadot * C
    }
}

#[test]
fn implicit_is_stable_at_large_hc_with_feedback() {
    let m = model();
    let (th0, _) = seed_at_rest();
    let lmin = d_eigenvalues(&m, &th0)[0];
    assert!(
        H * C > 8.0 * lmin,
        "h c = {} vs 2 λ_min = {}",
        H * C,
        2.0 * lmin
    );
    let mut plant = Plant::new(th0, seed_initial_state().1, Phase::Ssp);
    let mut obs = observer(ObserverSettings::paper(C), &plant);
    let s = run(
        &mut plant,
        &mut obs,
        0.0,
        300,
        true,
        &|_, me| pd_gravity(&m, me, &th0, &Vec5::zeros()),
        &|_, _| td(),
    );
    let lmax = d_eigenvalues(&m, &th0)[4];
    let t5_theory = 20f64.ln() * H / (1.0 + H * C / lmax).ln();
    let t5 = settle_time(&s, td().norm(), 0.05, &|x| x.error().norm()).unwrap();
    let dev = s.iter().map(|x| (x.theta - th0).amax()).fold(0.0, f64::max);
    let max_est = s.iter().map(|x| x.estimate.amax()).fold(0.0, f64::max);
    println!(
        "implicit, h c = {}, 2 λ_min = {:.4}: t_5% {t5:.4} s (theory bound {t5_theory:.4} s), max |T̂| {max_est:.2} N m, max posture deviation {dev:.4} rad, final |e| {:.2e}",
        H * C,
        2.0 * lmin,
        s.last().unwrap().error().norm()
    );
    assert!(t5 <= 1.2 * t5_theory);
    // no overshoot beyond the disturbance itself, the robot keeps its posture
    assert!(max_est <= 1.05 * td().amax());
    assert!(dev < 0.1);
    for x in &s[100..] {
        assert!(x.error().norm() < 0.01 * td().norm());
    }
}

/// Run a variant in the loop; returns (steps until |e| > 1e9 |T_d|, |e_k|).
fn run_explicit(variant: Variant, feedback: bool, steps: usize) -> (Option<usize>, Vec<f64>) {
    let m = model();
    let (th0, _) = seed_at_rest();
    let mut plant = Plant::new(th0, seed_initial_state().1, Phase::Ssp);
    let mut obs = ExplicitObserver {
        model: model(),
        data: BipedData::new(&m),
        phi: -plant.thetadot * C,
        prev: plant.meas(),
        variant,
    };
    let mut est = Vec5::zeros();
    let mut errs = vec![td().norm()];
    for k in 0..steps {
        let t_nmpc = pd_gravity(&m, &plant.meas(), &th0, &Vec5::zeros());
        let applied = if feedback { t_nmpc - est } else { t_nmpc };
        if plant.step(&applied, &|_, _| td(), H, SUBSTEPS).is_err() {
            return (Some(k), errs);
        }
        est = obs.update(&plant.meas(), &applied);
        let e = (td() - est).norm();
        errs.push(e);
        if !(e < 1e9 * td().norm()) {
            return (Some(k + 1), errs);
        }
    }
    (None, errs)
}

#[test]
fn explicit_variants_diverge_with_feedback() {
    let m = model();
    let lmin = d_eigenvalues(&m, &seed_at_rest().0)[0];
    let predicted = H * C / lmin - 1.0; // |1 − h c / λ_min|
    for (name, v) in [
        ("θ̇_k in the c θ̇ term", Variant::OldRate),
        ("forward Euler", Variant::ForwardEuler),
    ] {
        let (diverged, errs) = run_explicit(v, true, 300);
        let k = diverged.unwrap_or_else(|| panic!("{name}: did not diverge"));
        // growth factor per step over the last four steps before blow-up
        let n = errs.len();
        let growth = (errs[n - 1] / errs[n - 5]).powf(0.25);
        println!(
            "{name}, feedback: |e| > 1e9 |T_d| after {k} steps; growth {growth:.1}/step (|1 − h c/λ_min| = {predicted:.1})"
        );
        assert!(k <= 15, "{name}: diverged only after {k} steps");
        assert!(
            growth > 0.5 * predicted && growth < 1.5 * predicted,
            "{name}: growth {growth} vs predicted {predicted}"
        );
    }
    // Open loop the θ̇_k variant is a stable filter (with a large transient:
    // its extra term h c² (θ̇_{k+1} − θ̇_k) acts like a bias): the instability
    // comes from feeding the estimate back, as the crate docs derive.
    let (diverged, errs) = run_explicit(Variant::OldRate, false, 300);
    let worst = errs.iter().fold(0.0f64, |a, &b| a.max(b));
    let tail = errs[200..].iter().fold(0.0f64, |a, &b| a.max(b));
    println!(
        "θ̇_k variant, open loop: max |e| {worst:.2} N m, max over the last 100 ms {tail:.3} N m"
    );
    assert!(diverged.is_none() && tail < td().norm());
}
