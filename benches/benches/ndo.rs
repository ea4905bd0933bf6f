//! One observer update (`ndo::DisturbanceObserver::update`), SSP and DSP, for
//! the paper form and the generalized-momentum form, with seeded fixed inputs.

use biped_model::{seed_initial_state, BipedModel, ModelParams, Phase, Vec5};
use criterion::{criterion_group, criterion_main, Criterion};
use ndo::{DisturbanceObserver, Measurement, ObserverSettings};
use std::hint::black_box;

/// Deterministic pseudo-random numbers in [−1, 1) (64-bit LCG, fixed seed).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
    fn vec(&mut self, scale: f64) -> Vec5 {
        Vec5::from_fn(|_, _| self.next() * scale)
    }
}

fn bench_update(c: &mut Criterion) {
    let model = BipedModel::new(ModelParams::default()).unwrap();
    let (theta, thetadot) = seed_initial_state();
    let mut rng = Lcg(0x5eed_0bd0);
    // two nearby measurements, alternated so every update advances the state
    let m0 = Measurement::new(theta, thetadot);
    let m1 = Measurement::new(theta + rng.vec(1e-3), thetadot + rng.vec(1e-2));
    let applied = rng.vec(40.0);
    let nmpc = applied + rng.vec(5.0);
    let h = 1e-3;
    for (name, settings) in [
        ("", ObserverSettings::paper(100.0)),
        ("_momentum", ObserverSettings::momentum(50.0)),
    ] {
        for (phase_name, phase) in [("ssp", Phase::Ssp), ("dsp", Phase::Dsp)] {
            let mut obs = DisturbanceObserver::new(model.clone(), settings).unwrap();
            obs.reset(&m0).unwrap();
            let mut flip = false;
            c.bench_function(&format!("ndo/update_{phase_name}{name}"), |b| {
                b.iter(|| {
                    flip = !flip;
                    let meas = if flip { &m1 } else { &m0 };
                    obs.update(
                        black_box(meas),
                        black_box(&applied),
                        black_box(&nmpc),
                        phase,
                        black_box(h),
                    )
                    .unwrap()
                })
            });
        }
    }
}

criterion_group!(benches, bench_update);
criterion_main!(benches);
