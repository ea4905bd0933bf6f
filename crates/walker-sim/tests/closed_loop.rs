//! Short closed-loop runs of scenarios/paper.ron (shortened in code): the
//! observer's effect, determinism, falls, solver failures, and the touchdown
//! events of the loop.
//!
//! Figures quoted as "measured" come from this machine (2 cores, test
//! profile with the workspace's optimized crates).

use biped_model::relative_angles;
use nmpc_core::WeightMatrix;
use walker_sim::{
    Event, EventKind, LogRow, Push, PushPoint, RunOptions, RunResult, RunStatus, Scenario,
    Simulation,
};

const PAPER: &str = include_str!("../../../scenarios/paper.ron");

fn paper(steps: usize) -> Scenario {
    let mut sc = Scenario::from_ron(PAPER, "scenarios/paper.ron").expect("paper.ron is valid");
    sc.gait.steps = steps;
    sc
}

fn run(sc: &Scenario, opts: &RunOptions) -> RunResult {
    Simulation::new(sc, opts)
        .unwrap_or_else(|e| panic!("{e}"))
        .run(|_, _| {})
}

fn opts(ndo: bool, horizon: (usize, usize)) -> RunOptions {
    RunOptions {
        ndo: Some(ndo),
        horizon: Some(horizon),
        ..RunOptions::default()
    }
}

/// The number after `key` in a touchdown event's detail.
fn number_after(detail: &str, key: &str) -> f64 {
    let rest = &detail[detail
        .find(key)
        .unwrap_or_else(|| panic!("no `{key}` in {detail}"))
        + key.len()..];
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || "+-.e".contains(c)))
        .unwrap_or(rest.len());
    rest[..end]
        .parse()
        .unwrap_or_else(|e| panic!("`{}` in {detail}: {e}", &rest[..end]))
}

/// Every touchdown of a run: on the ground, not gaining energy, pushing up.
fn check_touchdowns(r: &RunResult) -> usize {
    let tds: Vec<&Event> = r
        .events
        .iter()
        .filter(|e| e.kind == EventKind::Touchdown)
        .collect();
    for e in &tds {
        let residual = number_after(&e.detail, "residual height ");
        assert!(
            residual.abs() < 1e-6,
            "touchdown residual {residual:e} m: {}",
            e.detail
        );
        let ke0 = number_after(&e.detail, "KE ");
        let ke1 = number_after(&e.detail, "→ ");
        assert!(ke1 <= ke0, "impact gained energy: {}", e.detail);
        // "impulse (x, y) N s"
        let ix = number_after(&e.detail, "impulse (");
        let iy = number_after(&e.detail, &format!("impulse ({ix:.3}, "));
        assert!(iy > 0.0, "landing impulse not upward: {}", e.detail);
    }
    tds.len()
}

fn rms(r: &RunResult) -> f64 {
    r.summary.rms_tracking_error_deg_all
}

#[test]
fn ndo_reduces_the_tracking_error_at_the_paper_weights() {
    // Paper weights (W2 = 100 I), Np = 20, Nc = 10, one step. Without the
    // observer the friction delays the first touchdown by ~170 ms (the
    // 10-step runs are in paper-no-ndo.ron); the 2-step comparison below
    // uses the stiffer W2 = 1000 I.
    let sc = paper(1);
    let (with, without) = std::thread::scope(|s| {
        let a = s.spawn(|| run(&sc, &opts(true, (20, 10))));
        let b = s.spawn(|| run(&sc, &opts(false, (20, 10))));
        (a.join().unwrap(), b.join().unwrap())
    });
    for r in [&with, &without] {
        assert_eq!(
            r.summary.status,
            RunStatus::Completed,
            "{:?}",
            r.summary.fall_reason
        );
        assert_eq!(check_touchdowns(r), 1);
    }
    assert!(with.summary.ndo && !without.summary.ndo);
    // measured: 0.117 deg with NDO (touchdown +35 ms), 1.557 deg without
    // (touchdown +166 ms): ratio 13.3
    let ratio = rms(&without) / rms(&with);
    assert!(
        ratio > 5.0,
        "RMS {:.4} deg with NDO vs {:.4} deg without (ratio {ratio:.2})",
        rms(&with),
        rms(&without)
    );
    assert!(rms(&with) < 0.3);
}

#[test]
fn ndo_reduces_the_tracking_error_over_two_steps() {
    // Two steps, W2 = 1000 I (both runs complete; at W2 = 100 I the run
    // without NDO cannot be re-phased after its late first touchdown), the
    // same weights with and without the observer (spec Section 12).
    let mut sc = paper(2);
    sc.controller.weights.w2 = WeightMatrix::Diagonal([1000.0; 5]);
    let (with, without) = std::thread::scope(|s| {
        let a = s.spawn(|| run(&sc, &opts(true, (20, 10))));
        let b = s.spawn(|| run(&sc, &opts(false, (20, 10))));
        (a.join().unwrap(), b.join().unwrap())
    });
    for r in [&with, &without] {
        assert_eq!(
            r.summary.status,
            RunStatus::Completed,
            "{:?}",
            r.summary.fall_reason
        );
        assert_eq!(r.summary.steps_completed, 2);
        assert_eq!(check_touchdowns(r), 2);
        assert_eq!(r.summary.solver_failures, 0);
    }
    // measured: 0.0266 deg with NDO, 0.539 deg without: ratio 20; the
    // estimate's RMS error over the single supports is 0.49 N m
    // (asserted > 5, well above the 1.5 a useful observer must reach)
    let ratio = rms(&without) / rms(&with);
    assert!(
        ratio > 5.0,
        "RMS {:.4} deg with NDO vs {:.4} deg without (ratio {ratio:.2})",
        rms(&with),
        rms(&without)
    );
    let est = with.summary.disturbance_estimate_rms_error_nm.unwrap();
    assert!(est < 1.0, "estimate RMS error {est} N m");
    assert!(without.summary.disturbance_estimate_rms_error_nm.is_none());
}

/// Compare two logs field by field, f64 by bits (the solve time is wall
/// time and is left out).
fn same_rows(a: &[LogRow], b: &[LogRow]) {
    assert_eq!(a.len(), b.len());
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        let fx = [
            &x.theta[..],
            &x.thetadot,
            &x.theta_ref,
            &x.tau,
            &x.tau_nmpc,
            &x.td_true,
            &x.td_hat,
            &x.hip,
            &x.tip,
            &[x.t, x.stance_foot_x],
        ]
        .concat();
        let fy = [
            &y.theta[..],
            &y.thetadot,
            &y.theta_ref,
            &y.tau,
            &y.tau_nmpc,
            &y.td_true,
            &y.td_hat,
            &y.hip,
            &y.tip,
            &[y.t, y.stance_foot_x],
        ]
        .concat();
        assert_eq!(bits(&fx), bits(&fy), "row {i} (t = {}) differs", x.t);
        assert_eq!(
            (x.phase, x.step, x.status, x.iterations, x.warm, x.fallback),
            (y.phase, y.step, y.status, y.iterations, y.warm, y.fallback),
            "row {i}"
        );
    }
}

#[test]
fn the_same_scenario_gives_bit_identical_logs() {
    let sc = paper(1);
    let o = opts(true, (10, 5));
    let (a, b) = std::thread::scope(|s| {
        let a = s.spawn(|| run(&sc, &o));
        let b = s.spawn(|| run(&sc, &o));
        (a.join().unwrap(), b.join().unwrap())
    });
    assert!(a.rows.len() > 100, "{} rows", a.rows.len());
    same_rows(&a.rows, &b.rows);
    assert_eq!(a.events.len(), b.events.len());
    for (x, y) in a.events.iter().zip(&b.events) {
        assert_eq!(
            (x.t.to_bits(), x.step, x.kind, &x.detail),
            (y.t.to_bits(), y.step, y.kind, &y.detail)
        );
    }
    let (s, t) = (&a.summary, &b.summary);
    assert_eq!(s.status, t.status);
    assert_eq!(s.sim_time_s.to_bits(), t.sim_time_s.to_bits());
    assert_eq!(
        s.rms_tracking_error_deg_all.to_bits(),
        t.rms_tracking_error_deg_all.to_bits()
    );
}

/// A fall ends the run at the fall: status, reason, last event, and every
/// row computed before it kept.
fn check_fall(r: &RunResult, control_period: f64) -> &Event {
    let s = &r.summary;
    assert_eq!(s.status, RunStatus::Fell);
    let reason = s.fall_reason.as_deref().expect("a fall has a reason");
    let last = r.events.last().unwrap();
    assert_eq!(last.kind, EventKind::Fell);
    assert_eq!(last.detail, reason);
    assert_eq!(
        r.events
            .iter()
            .filter(|e| e.kind == EventKind::Fell)
            .count(),
        1
    );
    // the run ends at the fall time
    assert_eq!(s.sim_time_s, last.t);
    // rows: one per tick from t = 0 up to the tick in which it fell
    assert!(!r.rows.is_empty());
    assert_eq!(r.rows[0].t, 0.0);
    assert!(r.rows.windows(2).all(|w| w[1].t > w[0].t));
    let t_last = r.rows.last().unwrap().t;
    assert!(
        t_last < last.t && last.t <= t_last + control_period + 1e-9,
        "last row at {t_last} s, fell at {} s",
        last.t
    );
    for row in &r.rows {
        assert!(row.theta.iter().chain(&row.tau).all(|v| v.is_finite()));
    }
    last
}

#[test]
fn a_robot_without_torque_falls_and_the_run_stops_there() {
    // |τ| ≤ 2 N m cannot hold the robot (it needs ~40 N m at the stance
    // ankle and knee): it collapses; the swing foot, never lifted far enough
    // to arm the touchdown detection, is driven through the ground.
    // measured: fell at 0.080 s ("swing foot 0.020 m through the ground"),
    // 8 rows (t = 0 … 0.07 s)
    let mut sc = paper(1);
    sc.controller.limits.tau_min = [-2.0; 5];
    sc.controller.limits.tau_max = [2.0; 5];
    let r = run(&sc, &opts(true, (10, 5)));
    let fell = check_fall(&r, sc.simulation.control_period);
    assert!(fell.t < 0.5, "fell only at {} s", fell.t);
    assert!(r.summary.torque_saturation_count > 0);
    assert!(r
        .rows
        .iter()
        .all(|row| row.tau.iter().all(|v| v.abs() <= 2.0)));
}

#[test]
fn a_huge_push_topples_the_robot() {
    // 600 N backwards at the hip for 0.1 s from t = 0.5 s (mid single
    // support of step 0): 60 N s against a 30 kg robot walking at 0.3 m/s.
    // measured: the push is more than the floor's friction can take: the
    // stance foot is outside its friction cone (|Fx| 213 N > μ Fy 189 N)
    // from 0.591 s and the run ends at 0.593 s, "stance foot slipped"
    // (with a pinned foot it went on to land early and pitch the trunk back
    // beyond 0.6 rad at 0.914 s).
    let mut sc = paper(2);
    sc.plant.pushes = vec![Push {
        point: PushPoint::Hip,
        force: [-600.0, 0.0],
        start: 0.5,
        duration: 0.1,
    }];
    let r = run(&sc, &opts(true, (10, 5)));
    let fell = check_fall(&r, sc.simulation.control_period);
    assert!(
        fell.t > 0.5 && fell.t < 0.7 && fell.detail.starts_with("stance foot slipped"),
        "fell at {} s: {}",
        fell.t,
        fell.detail
    );
    assert!(r.summary.steps_completed < 2);
    // the rows before the push are those of the undisturbed run
    let calm = run(&paper(2), &opts(true, (10, 5)));
    let before = r.rows.iter().take_while(|row| row.t < 0.5).count();
    assert!(before >= 50);
    same_rows(&r.rows[..before], &calm.rows[..before]);
}

#[test]
fn failing_solves_fall_back_to_finite_torques_and_are_counted() {
    // Zero-width joint ranges at the initial posture pass the scenario
    // validation (the initial state is inside [q0, q0]) but no torque can
    // keep a moving robot there: every QP is infeasible.
    let mut sc = paper(1);
    let q0 = relative_angles(&sc.initial_state.theta());
    for k in 0..5 {
        sc.controller.limits.q_min[k] = q0[k];
        sc.controller.limits.q_max[k] = q0[k];
    }
    let mut sim = Simulation::new(&sc, &opts(true, (10, 5))).unwrap();
    for _ in 0..30 {
        sim.step();
        if sim.finished() {
            break;
        }
    }
    let r = sim.finish();
    let s = &r.summary;
    // measured: 30 ticks, 30 infeasible solves, 30 fallbacks (the reference
    // torque first, then the reference torque of each tick)
    assert!(r.rows.len() >= 10);
    assert_eq!(s.solver_failures, r.rows.len());
    assert_eq!(s.fallbacks, r.rows.len());
    let lim = sc.controller.limits;
    for row in &r.rows {
        assert_eq!(
            (row.status, row.fallback),
            (nmpc_core::SolveStatus::Infeasible, true),
            "t = {}",
            row.t
        );
        for k in 0..5 {
            assert!(row.tau_nmpc[k].is_finite() && row.tau[k].is_finite());
            assert!(row.tau[k] >= lim.tau_min[k] && row.tau[k] <= lim.tau_max[k]);
        }
    }
    let failures: Vec<&Event> = r
        .events
        .iter()
        .filter(|e| e.kind == EventKind::SolverFailure)
        .collect();
    assert_eq!(failures.len(), s.solver_failures);
    assert!(
        failures[0].detail.contains("infeasible"),
        "{}",
        failures[0].detail
    );
    assert!(
        failures[0].detail.contains("worst: q"),
        "{}",
        failures[0].detail
    );
    assert_eq!(
        r.events
            .iter()
            .filter(|e| e.kind == EventKind::Fallback)
            .count(),
        s.fallbacks
    );
    // the plant saw the violated joint ranges
    assert!(s.joint_limit_violations > 0);
}

#[test]
fn ticks_stopped_short_of_convergence_are_logged_with_their_residuals() {
    // one SQP iteration per tick in converged mode: most ticks stop at
    // `max_iterations` with a usable plan; each says so in the events
    let mut sc = paper(1);
    let nmpc_core::BackendSettings::Sqp(s) = &mut sc.controller.solver else {
        panic!("paper.ron uses sqp")
    };
    s.max_iter = 1;
    let mut sim = Simulation::new(&sc, &opts(true, (20, 10))).unwrap();
    for _ in 0..20 {
        sim.step();
    }
    let r = sim.finish();
    let capped = r
        .rows
        .iter()
        .filter(|row| row.status == nmpc_core::SolveStatus::MaxIterations)
        .count();
    assert!(capped >= 10, "{capped} of {} ticks", r.rows.len());
    assert_eq!(r.summary.solver_not_converged, capped);
    assert_eq!(r.summary.solver_failures, 0);
    let ev: Vec<&Event> = r
        .events
        .iter()
        .filter(|e| e.kind == EventKind::SolverNotConverged)
        .collect();
    assert_eq!(ev.len(), capped);
    for e in &ev {
        assert!(
            e.detail
                .starts_with("status max_iterations after 1 iterations: KKT residual "),
            "{}",
            e.detail
        );
        assert!(e.detail.contains("max violation"), "{}", e.detail);
    }
}
