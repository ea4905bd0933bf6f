//! Criterion benchmarks of the model layer (biped-model): one evaluation each of
//! the terms, the forward dynamics in both phases, their analytic derivatives
//! and the impact map.
//!
//! Inputs are a fixed list of states: the seed's initial condition (spec
//! Section 14) and 31 states drawn with a seeded SplitMix64 inside the joint
//! limits of spec Section 16 (rates |θ̇| ≤ 3 rad/s, torques |T| ≤ 30 N m). Each
//! iteration evaluates the next state of the list, so the figures are per call.
//!
//! Run: `cargo bench -p benches --bench model -- --warm-up-time 1 --measurement-time 3`.

#![allow(missing_docs)]

use biped_model::{r_inverse, seed_initial_state, BipedData, BipedModel, ModelParams, Phase, Vec5};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

/// Number of benchmark states.
const N_STATES: usize = 32;

/// SplitMix64: a tiny, seeded, reproducible generator.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[lo, hi)`.
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let u = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }
}

/// One benchmark input: angles, rates, generalized torque.
type Input = (Vec5, Vec5, Vec5);

/// The fixed, seeded list of states.
fn inputs() -> Vec<Input> {
    let mut rng = SplitMix64(0x5EED_B1BE_D000_0001);
    let (th0, thd0) = seed_initial_state();
    let mut v = vec![(th0, thd0, Vec5::zeros())];
    while v.len() < N_STATES {
        // relative angles inside the default limits (knees bent, never straight)
        let q0 = rng.uniform(-0.8, 0.8);
        let q1 = rng.uniform(0.05, 2.0);
        let th3 = rng.uniform(-0.3, 0.3);
        let q2 = (q0 - q1 - th3).clamp(-1.2, 1.2);
        let q3 = rng.uniform(-1.2, 1.2);
        let q4 = rng.uniform(0.05, 2.0);
        let theta = r_inverse() * Vec5::new(q0, q1, q2, q3, q4);
        let thetadot = Vec5::from_fn(|_, _| rng.uniform(-3.0, 3.0));
        let torque = Vec5::from_fn(|_, _| rng.uniform(-30.0, 30.0));
        v.push((theta, thetadot, torque));
    }
    v
}

fn bench_model(c: &mut Criterion) {
    let model = BipedModel::new(ModelParams::default()).expect("default parameters");
    let states = inputs();
    let mut data = BipedData::new(&model);
    // every input is valid in both phases (checked once, outside the timing)
    for (th, thd, t) in &states {
        for phase in [Phase::Ssp, Phase::Dsp] {
            model
                .forward_dynamics_derivatives(&mut data, phase, th, thd, t)
                .expect("benchmark state must be regular");
        }
        model
            .impact(&mut data, th, thd)
            .expect("benchmark state must be regular");
    }

    let mut g = c.benchmark_group("model");

    g.bench_function("compute_terms", |b| {
        let mut i = 0;
        b.iter(|| {
            let (th, thd, _) = &states[i % N_STATES];
            i += 1;
            model.compute_terms(&mut data, black_box(th), black_box(thd));
            black_box(&data.d);
        })
    });

    for (name, phase) in [
        ("forward_dynamics_ssp", Phase::Ssp),
        ("forward_dynamics_dsp", Phase::Dsp),
    ] {
        g.bench_function(name, |b| {
            let mut i = 0;
            b.iter(|| {
                let (th, thd, t) = &states[i % N_STATES];
                i += 1;
                black_box(model.forward_dynamics(
                    &mut data,
                    phase,
                    black_box(th),
                    black_box(thd),
                    black_box(t),
                ))
            })
        });
    }

    for (name, phase) in [
        ("fd_derivatives_ssp", Phase::Ssp),
        ("fd_derivatives_dsp", Phase::Dsp),
    ] {
        g.bench_function(name, |b| {
            let mut i = 0;
            b.iter(|| {
                let (th, thd, t) = &states[i % N_STATES];
                i += 1;
                let r = model.forward_dynamics_derivatives(
                    &mut data,
                    phase,
                    black_box(th),
                    black_box(thd),
                    black_box(t),
                );
                black_box(&data.dacc_dtheta);
                black_box(r)
            })
        });
    }

    g.bench_function("impact", |b| {
        let mut i = 0;
        b.iter(|| {
            let (th, thd, _) = &states[i % N_STATES];
            i += 1;
            black_box(model.impact(&mut data, black_box(th), black_box(thd)))
        })
    });

    g.finish();
}

criterion_group!(benches, bench_model);
criterion_main!(benches);
