//! The plant step does not change the result (issue 17 item 3): a 2-step
//! paper run with `simulation.dt` = 1 ms and 0.1 ms, the observer at its
//! 1 ms sensor rate in both, agrees in RMS error and peak torques within 2 %
//! and in touchdown times within 0.5 ms.

use walker_sim::{EventKind, RunOptions, RunResult, Scenario, Simulation};

const PAPER: &str = include_str!("../../../scenarios/paper.ron");

fn run(dt: f64) -> RunResult {
    let mut sc = Scenario::from_ron(PAPER, "scenarios/paper.ron").unwrap();
    sc.gait.steps = 2;
    sc.simulation.dt = dt;
    sc.simulation.sensor_period = Some(1e-3);
    Simulation::new(&sc, &RunOptions::default())
        .unwrap()
        .run(|_, _| {})
}

// measured (ARS(4,4,3), friction implicit): RMS 0.08877 deg (1 ms) vs
// 0.08888 deg (0.1 ms), peak torques within 0.009 %, touchdowns 1.017105 /
// 2.243028 s vs 1.017150 / 2.243065 s (0.045 ms); 21 800 Newton
// iterations for the 2243 plant steps of 1 ms (2.4 per implicit stage).
#[test]
fn the_paper_run_is_converged_in_the_plant_step() {
    let (coarse, fine) = std::thread::scope(|s| {
        let a = s.spawn(|| run(1e-3));
        let b = s.spawn(|| run(1e-4));
        (a.join().unwrap(), b.join().unwrap())
    });
    let (a, b) = (&coarse.summary, &fine.summary);
    assert_eq!(a.status, b.status);
    assert_eq!(a.steps_completed, 2);
    let rel = |x: f64, y: f64| (x - y).abs() / y.abs().max(1e-12);
    let rms = rel(a.rms_tracking_error_deg_all, b.rms_tracking_error_deg_all);
    assert!(
        rms < 0.02,
        "RMS {} deg (1 ms) vs {} deg (0.1 ms)",
        a.rms_tracking_error_deg_all,
        b.rms_tracking_error_deg_all
    );
    for k in 0..5 {
        let p = rel(a.peak_torque_nm[k], b.peak_torque_nm[k]);
        assert!(
            p < 0.02,
            "peak |τ{}| {} vs {} N m",
            k + 1,
            a.peak_torque_nm[k],
            b.peak_torque_nm[k]
        );
    }
    let touchdowns = |r: &RunResult| -> Vec<f64> {
        r.events
            .iter()
            .filter(|e| e.kind == EventKind::Touchdown)
            .map(|e| e.t)
            .collect()
    };
    let (ta, tb) = (touchdowns(&coarse), touchdowns(&fine));
    assert_eq!(ta.len(), 2);
    assert_eq!(ta.len(), tb.len());
    for (x, y) in ta.iter().zip(&tb) {
        assert!(
            (x - y).abs() < 5e-4,
            "touchdown at {x} s (1 ms) vs {y} s (0.1 ms)"
        );
    }
    // the implicit friction stages were solved (Newton ran)
    assert!(a.friction_newton_iterations > 0 && b.friction_newton_iterations > 0);
    eprintln!(
        "dt 1 ms: RMS {:.5} deg, peaks {:?}, touchdowns {ta:?}, {} Newton iterations\n\
         dt 0.1 ms: RMS {:.5} deg, peaks {:?}, touchdowns {tb:?}, {} Newton iterations",
        a.rms_tracking_error_deg_all,
        a.peak_torque_nm,
        a.friction_newton_iterations,
        b.rms_tracking_error_deg_all,
        b.peak_torque_nm,
        b.friction_newton_iterations
    );
}
