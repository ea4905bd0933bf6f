//! Warm start is checked, not assumed: on the steady single support of the
//! paper gait, the shifted previous solution needs no more SQP iterations
//! than a cold start of the very same problem; and a failure does not stick.

use biped_model::Phase;
use nmpc_core::{Iterate, OptimizerBackend, SolveStatus, SqpBackend, SqpSettings};
use walker_sim::{RunOptions, Scenario, Simulation};

fn paper() -> Scenario {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/paper.ron");
    Scenario::from_ron(&std::fs::read_to_string(path).unwrap(), "paper.ron").unwrap()
}

#[test]
fn warm_start_needs_no_more_iterations_than_cold_on_a_steady_gait() {
    let mut sc = paper();
    sc.gait.steps = 1;
    let settings = SqpSettings {
        max_iter: 30,
        ..SqpSettings::default()
    };
    let opts = RunOptions {
        backend: Some(nmpc_core::BackendSettings::Sqp(settings.clone())),
        ..Default::default()
    };
    let mut sim = Simulation::new(&sc, &opts).unwrap();
    let (mut warm_sum, mut cold_sum, mut n) = (0usize, 0usize, 0usize);
    while sim.plant().state().t < 0.9 {
        sim.step();
        let row = sim.rows().last().unwrap().clone();
        // steady single support, away from lift-off and touchdown
        if row.t < 0.2 || row.phase != Phase::Ssp || !row.warm {
            continue;
        }
        let ocp = sim.controller().ocp().clone();
        let mut cold = SqpBackend::new(settings.clone());
        let mut it = Iterate::default();
        let r = cold.solve(&ocp, &mut it).unwrap();
        assert_eq!(
            r.status,
            SolveStatus::Converged,
            "cold solve at t = {}",
            row.t
        );
        assert_eq!(
            row.status,
            SolveStatus::Converged,
            "warm solve at t = {}",
            row.t
        );
        warm_sum += row.iterations;
        cold_sum += r.iterations;
        n += 1;
    }
    assert!(n >= 50, "too few ticks compared: {n}");
    // measured here: 161 warm vs 284 cold iterations over 70 ticks (2.3 vs 4.1 per tick)
    eprintln!("warm {warm_sum} vs cold {cold_sum} iterations over {n} ticks");
    assert!(
        warm_sum <= cold_sum,
        "warm {warm_sum} vs cold {cold_sum} over {n} ticks"
    );
    let s = sim.finish().summary;
    assert!(s.mean_iterations_warm_cold[0].is_finite());
}

#[test]
fn a_failed_tick_does_not_stick_to_the_next_ones() {
    // one infeasible problem (contradictory torque limits), then the normal
    // problem again: the backend recovers at once
    let sc = paper();
    let mut sim = Simulation::new(&sc, &RunOptions::default()).unwrap();
    for _ in 0..10 {
        sim.step();
    }
    let ocp = sim.controller().ocp().clone();
    let mut bad = ocp.clone();
    bad.tau_min[0] = 50.0;
    bad.tau_max[0] = -50.0;
    for backend in [
        Box::new(SqpBackend::new(SqpSettings::default())) as Box<dyn OptimizerBackend>,
        Box::new(nmpc_core::RiccatiBackend::new(SqpSettings::default())),
    ] {
        let mut b = backend;
        let mut it = Iterate::default();
        let r0 = b.solve(&ocp, &mut it).unwrap();
        assert_eq!(r0.status, SolveStatus::Converged);
        let r1 = b.solve(&bad, &mut it).unwrap();
        assert_eq!(r1.status, SolveStatus::Infeasible, "{}", b.name());
        // what the controller does after a failure
        it.invalidate();
        b.reset();
        let r2 = b.solve(&ocp, &mut it).unwrap();
        assert_eq!(
            r2.status,
            SolveStatus::Converged,
            "{} did not recover",
            b.name()
        );
        assert!((r2.cost - r0.cost).abs() <= 1e-6 * r0.cost.abs().max(1.0));
    }
}
