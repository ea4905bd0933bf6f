//! The infeasible-push scenario pair: scenarios/paper-push-hip-hard.ron and
//! paper-push-hip-soft.ron (shortened in code to 3 steps; the push acts in
//! step 1). A 400 N × 50 ms trunk push makes the foot land early; in the new
//! labels the stance hip is past its tightened limit `q2 ≥ −0.75 rad`.
//!
//! - Hard limit: the NMPC problem is infeasible, the failure is reported by
//!   name (`status infeasible … q2 lower, stage …` in the events), the
//!   controller falls back, and the run is not `completed`.
//! - Soft limit (L1 penalty 1000): no solver failure, the slack is logged
//!   (`max_slack` per tick, `soft_limit_relaxed` naming `q2 lower slack`,
//!   summary counts) and every planned step is walked; the push's landing
//!   has a pulling impulse (a contact violation the scenarios count instead
//!   of ending the run on), so the status is `completed_with_violations`.
//! - Before the push both runs are the same (to rounding: the soft QP has
//!   more columns): with the limit inactive, the exact penalty leaves the
//!   problem unchanged.

use nmpc_core::BackendSettings;
use walker_sim::{EventKind, RunOptions, RunResult, RunStatus, Scenario, Simulation};

const HARD: &str = include_str!("../../../scenarios/paper-push-hip-hard.ron");
const SOFT: &str = include_str!("../../../scenarios/paper-push-hip-soft.ron");

fn run(text: &str, name: &str, backend: Option<BackendSettings>) -> RunResult {
    let mut sc = Scenario::from_ron(text, name).unwrap_or_else(|e| panic!("{e}"));
    sc.gait.steps = 3;
    if let Some(b) = backend {
        sc.controller.solver = b;
    }
    Simulation::new(&sc, &RunOptions::default())
        .unwrap_or_else(|e| panic!("{e}"))
        .run(|_, _| {})
}

#[test]
fn hard_limit_is_infeasible_by_name_soft_limit_keeps_walking() {
    check(None);
}

/// The same with the Riccati backend (the scenario's sqp settings).
#[test]
fn the_same_with_the_riccati_backend() {
    let sc = Scenario::from_ron(SOFT, "paper-push-hip-soft.ron").unwrap();
    let BackendSettings::Sqp(s) = sc.controller.solver else {
        panic!("the scenario uses sqp")
    };
    check(Some(BackendSettings::Riccati(s)));
}

fn check(backend: Option<BackendSettings>) {
    let hard = run(HARD, "paper-push-hip-hard.ron", backend.clone());
    let soft = run(SOFT, "paper-push-hip-soft.ron", backend);
    let push = 1.7;

    // hard: infeasible, named, fallback, fall
    let failures: Vec<_> = hard
        .events
        .iter()
        .filter(|e| e.kind == EventKind::SolverFailure)
        .collect();
    assert!(!failures.is_empty(), "the hard problem should fail");
    assert!(failures.iter().all(|e| e.t > push));
    assert!(
        failures
            .iter()
            .any(|e| e.detail.contains("status infeasible") && e.detail.contains("q2 lower, stage")),
        "{failures:?}"
    );
    assert!(hard.summary.fallbacks > 0);
    // measured: 24 infeasible ticks with fallbacks; since the re-phasing
    // starts from the measured configuration the hard run no longer falls
    // (it walks the 3 steps with saturated torques and a centre of pressure
    // 3.1 m from the ankle): `completed_with_violations`, never `completed`
    assert_ne!(
        hard.summary.status,
        RunStatus::Completed,
        "{:?}",
        hard.summary
    );
    assert!(hard.summary.contact_violations > soft.summary.contact_violations);

    // soft: no failure, slack logged and named, walks every step (with the
    // push's non-physical landing counted: contact.end_run is false here)
    assert_eq!(soft.summary.solver_failures, 0, "{:?}", soft.events);
    assert_eq!(
        soft.summary.status,
        RunStatus::CompletedWithViolations,
        "{:?}",
        soft.summary
    );
    assert!(soft.summary.contact_violations >= 1);
    assert_eq!(soft.summary.steps_completed, 3);
    assert!(soft.summary.soft_limit_ticks >= 1);
    assert!(
        soft.summary.max_slack_rad > 0.01,
        "{}",
        soft.summary.max_slack_rad
    );
    let relaxed: Vec<_> = soft
        .events
        .iter()
        .filter(|e| e.kind == EventKind::SoftLimitRelaxed)
        .collect();
    assert!(
        !relaxed.is_empty() && relaxed.iter().all(|e| e.t > push),
        "{relaxed:?}"
    );
    assert!(
        relaxed[0].detail.starts_with("q2 lower slack, stage "),
        "{relaxed:?}"
    );
    let logged = soft.rows.iter().map(|r| r.max_slack).fold(0.0, f64::max);
    assert_eq!(logged, soft.summary.max_slack_rad);
    assert!(soft
        .events
        .iter()
        .any(|e| e.kind == EventKind::SoftLimitRestored));

    // before the push the two runs are the same (to rounding)
    let before = |r: &RunResult| {
        r.rows
            .iter()
            .filter(|row| row.t < push)
            .map(|row| (row.theta, row.tau))
            .collect::<Vec<_>>()
    };
    let (bh, bs) = (before(&hard), before(&soft));
    assert!(bh.len() > 100);
    assert_eq!(bh.len(), bs.len());
    let (mut dth, mut dtau) = (0.0f64, 0.0f64);
    for ((th_h, tau_h), (th_s, tau_s)) in bh.iter().zip(&bs) {
        for k in 0..5 {
            dth = dth.max((th_h[k] - th_s[k]).abs());
            dtau = dtau.max((tau_h[k] - tau_s[k]).abs());
        }
    }
    // not bit for bit: the soft QP has more columns (other rounding)
    assert!(
        dth < 1e-8 && dtau < 1e-6,
        "before the push: |Δθ| {dth:e}, |Δτ| {dtau:e}"
    );
}
