//! One plant step (1 ms RK4 of the true hybrid model with friction, SSP and
//! DSP) and one closed-loop control period (NMPC tick + 10 plant steps with
//! the observer), on the paper scenario.

use biped_model::Vec5;
use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use std::hint::black_box;
use walker_sim::{RunOptions, Scenario, Simulation};

fn scenario() -> Scenario {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/paper.ron");
    Scenario::from_ron(
        &std::fs::read_to_string(path).expect("paper.ron"),
        "paper.ron",
    )
    .expect("valid")
}

fn rti_riccati() -> RunOptions {
    RunOptions {
        backend: Some(nmpc_core::BackendSettings::Riccati(
            nmpc_core::SqpSettings {
                mode: nmpc_core::SqpMode::RealTimeIteration,
                ..Default::default()
            },
        )),
        ..RunOptions::default()
    }
}

fn bench(c: &mut Criterion) {
    let sc = scenario();
    let mut g = c.benchmark_group("sim");
    // a simulation advanced into single support (t ≈ 0.5 s) and into double support (t ≈ 1.1 s)
    for (name, t_at) in [("ssp", 0.5), ("dsp", 1.1)] {
        let opts = rti_riccati();
        let mut sim = Simulation::new(&sc, &opts).expect("sim");
        while sim.plant().state().t < t_at {
            sim.step();
        }
        let phase = sim.plant().state().phase;
        let liftoff = sim.reference().steps()[sim.plant().state().step].liftoff;
        let liftoff = if phase == biped_model::Phase::Dsp {
            liftoff.max(sim.plant().state().t + 1.0)
        } else {
            liftoff
        };
        let tau = Vec5::from(sim.rows().last().expect("rows").tau);
        g.bench_function(format!("plant_step_{name}"), |b| {
            b.iter_batched(
                || sim.plant().clone(),
                |mut p| black_box(p.step(&tau, 1e-3, liftoff).map(|e| e.len())),
                BatchSize::SmallInput,
            )
        });
    }
    // one control period of the closed loop (RTI riccati, NDO on): the
    // simulation runs on across iterations and restarts (untimed) at its end
    let opts = rti_riccati();
    let mut sim = Simulation::new(&sc, &opts).expect("sim");
    g.bench_function("control_period_riccati_rti", |b| {
        b.iter_custom(|iters| {
            let mut total = std::time::Duration::ZERO;
            for _ in 0..iters {
                if sim.finished() {
                    sim = Simulation::new(&sc, &opts).expect("sim");
                }
                let t0 = std::time::Instant::now();
                sim.step();
                total += t0.elapsed();
            }
            black_box(sim.rows().len());
            total
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
