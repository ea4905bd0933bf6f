//! Walk a scenario with the library API: load it, build the simulation, run
//! it, print the summary. `cargo run --release -p walker-sim --example walk
//! [-- scenarios/paper.ron]` (run by `cargo test` through tests/example.rs).

use walker_sim::{RunOptions, Scenario, Simulation, Summary};

/// Load the scenario file at `path` and walk it in closed loop.
pub fn walk(path: &str) -> Result<Summary, Box<dyn std::error::Error>> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let scenario = Scenario::from_ron(&text, path)?;
    let sim = Simulation::new(&scenario, &RunOptions::default())?;
    let result = sim.run(|_t, _t_end| {});
    Ok(result.summary)
}

#[allow(dead_code)]
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let default = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/paper.ron");
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| default.to_string());
    let s = walk(&path)?;
    println!(
        "{} with {} (observer feedback {})",
        s.scenario, s.backend, s.ndo
    );
    println!(
        "{}: {}/{} steps in {:.2} s{}",
        s.status,
        s.steps_completed,
        s.steps_planned,
        s.sim_time_s,
        s.fall_reason.map(|r| format!(" ({r})")).unwrap_or_default()
    );
    println!(
        "RMS tracking error {:.3}°, max {:.3}°, peak torques {:.1?} N m",
        s.rms_tracking_error_deg_all, s.max_tracking_error_deg, s.peak_torque_nm
    );
    println!(
        "solve time per tick: median {:.3} ms, max {:.3} ms; {} solver failures",
        s.solve_time_ms.p50, s.solve_time_ms.max, s.solver_failures
    );
    Ok(())
}
