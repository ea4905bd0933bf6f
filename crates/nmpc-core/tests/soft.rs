//! Soft relative-angle limits (slack + exact L1 penalty, optional quadratic),
//! for every backend.
//!
//! The problem is the fixture `tick_0050_knee_limit` of the closed-loop paper
//! run (see tests/agreement.rs): its swing-knee limit `q_min[4]` = 0.215 rad
//! is active (the unconstrained prediction dips to 0.207 rad). Checks:
//!
//! - exact penalty: with `l1` above the limit's multiplier, the soft problem
//!   returns the hard solution (cost, torques) with zero slack, also with a
//!   quadratic term added and with every group soft;
//! - a penalty below the multiplier relaxes the limit: the slack is positive,
//!   named, equal to the violation of the rollout, and the cost (tracking +
//!   penalty) is below the hard optimum; the quadratic-only penalty is not
//!   exact (positive slack);
//! - an instance made infeasible by a limit no torque can meet within one
//!   step is reported infeasible by the hard problem (the violated limit
//!   named) and solved by the soft one, with the slack on that limit.

use biped_model::relative_angles;
use nmpc_core::prediction::{split, PredictionWorkspace};
use nmpc_core::*;

fn load(name: &str) -> Ocp {
    let path = format!("{}/tests/fixtures/{name}.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let inst: OcpInstance = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
    Ocp::from_instance(&inst).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn knee() -> Ocp {
    load("tick_0050_knee_limit")
}

/// The backends under test, with tight tolerances.
fn backends() -> Vec<BackendSettings> {
    let sqp = SqpSettings {
        tol_primal: 1e-8,
        tol_dual: 1e-7,
        tol_compl: 1e-7,
        max_iter: 50,
        ..SqpSettings::default()
    };
    let mut v = vec![
        BackendSettings::Sqp(sqp.clone()),
        BackendSettings::Riccati(sqp),
    ];
    if cfg!(feature = "slsqp") {
        // the evaluation cap ends a solve, not the wall time: the 5 s
        // default ran out on "l1 on every group" with the tests in parallel
        // on the loaded 2-core machine (71 iterations in 5.0 s)
        v.push(BackendSettings::Slsqp(SlsqpSettings {
            time_limit: 600.0,
            ..SlsqpSettings::default()
        }));
    }
    v
}

fn solve(b: &BackendSettings, ocp: &Ocp) -> (SolveReport, Iterate) {
    let mut backend = b.build().expect("backend builds");
    let mut it = Iterate::default();
    let r = backend
        .solve(ocp, &mut it)
        .unwrap_or_else(|e| panic!("{}: {e}", b.name()));
    (r, it)
}

fn rollout(ocp: &Ocp, u: &[Vec5]) -> Vec<Vec10> {
    let mut ws = PredictionWorkspace::new(&ocp.model);
    let mut xs = vec![Vec10::zeros(); ocp.np()];
    ocp.rollout(&mut ws, u, &mut xs).expect("rollout");
    xs
}

/// Smallest swing-knee angle q4 over the rollout of `u`.
fn min_q4(ocp: &Ocp, u: &[Vec5]) -> f64 {
    rollout(ocp, u)
        .iter()
        .map(|x| relative_angles(&split(x).0)[4])
        .fold(f64::INFINITY, f64::min)
}

fn max_tau_diff(a: &[Vec5], b: &[Vec5]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).amax())
        .fold(0.0, f64::max)
}

fn soft(ocp: &Ocp, groups: &[usize], l1: f64, l2: f64) -> Ocp {
    let mut o = ocp.clone();
    for &k in groups {
        o.q_soft[k] = Softness::Soft { l1, l2 };
    }
    o
}

#[test]
fn the_hard_knee_limit_is_active() {
    let hard = knee();
    for b in backends() {
        let (r, it) = solve(&b, &hard);
        assert_eq!(r.status, SolveStatus::Converged, "{}", b.name());
        let q = min_q4(&hard, &it.u);
        assert!(
            (q - hard.q_min[4]).abs() < 1e-5,
            "{}: q4 min {q} vs limit {}",
            b.name(),
            hard.q_min[4]
        );
    }
}

#[test]
fn exact_penalty_returns_the_hard_solution() {
    let hard = knee();
    for b in backends() {
        let (rh, ith) = solve(&b, &hard);
        assert_eq!(rh.status, SolveStatus::Converged, "{}", b.name());
        for (label, ocp) in [
            ("l1 on q4", soft(&hard, &[4], 1e4, 0.0)),
            ("l1 + l2 on q4", soft(&hard, &[4], 1e4, 1e3)),
            ("l1 on every group", soft(&hard, &[0, 1, 2, 3, 4], 1e4, 0.0)),
        ] {
            let (rs, its) = solve(&b, &ocp);
            let name = format!("{} / {label}", b.name());
            assert_eq!(rs.status, SolveStatus::Converged, "{name}: {rs:?}");
            assert!(
                (rs.cost - rh.cost).abs() <= 1e-6 * rh.cost.abs().max(1e-12),
                "{name}: soft cost {} vs hard {}",
                rs.cost,
                rh.cost
            );
            let d = max_tau_diff(&its.u, &ith.u);
            assert!(d < 1e-3, "{name}: torques differ by {d} N m");
            assert!(rs.max_slack < 1e-6, "{name}: slack {}", rs.max_slack);
            assert!(min_q4(&ocp, &its.u) >= hard.q_min[4] - 1e-6, "{name}");
        }
    }
}

#[test]
fn a_small_penalty_relaxes_the_limit_and_reports_the_slack() {
    let hard = knee();
    for b in backends() {
        let (rh, _) = solve(&b, &hard);
        for (label, ocp) in [
            ("small l1", soft(&hard, &[4], 1e-3, 0.0)),
            ("quadratic only", soft(&hard, &[4], 0.0, 1.0)),
        ] {
            let (rs, its) = solve(&b, &ocp);
            let name = format!("{} / {label}", b.name());
            assert_eq!(rs.status, SolveStatus::Converged, "{name}: {rs:?}");
            let q = min_q4(&ocp, &its.u);
            let excess = ocp.q_min[4] - q;
            assert!(
                excess > 1e-4,
                "{name}: the limit should be relaxed, q4 min {q}"
            );
            assert!(
                (rs.max_slack - excess).abs() < 1e-4,
                "{name}: slack {} vs excess {excess}",
                rs.max_slack
            );
            let top = &rs.worst_slacks[0];
            assert!(
                top.name.starts_with("q4 lower slack, stage "),
                "{name}: {top:?}"
            );
            assert!(rs.cost < rh.cost, "{name}: {} !< {}", rs.cost, rh.cost);
            // the soft group is not a violation
            assert!(rs.max_violation < 1e-6, "{name}: {}", rs.max_violation);
        }
    }
}

/// The knee fixture with the swing-knee lower limit raised far above the
/// current angle (by 1 rad): no admissible torque reaches it within one
/// step (10 ms).
fn infeasible(ocp: &Ocp) -> Ocp {
    let mut o = ocp.clone();
    let q0 = relative_angles(&split(&o.x0).0)[4];
    o.q_min[4] = q0 + 1.0;
    o
}

#[test]
fn hard_infeasible_limit_is_named_soft_one_is_solved() {
    let base = infeasible(&knee());
    for b in backends() {
        let (rh, _) = solve(&b, &base);
        assert_eq!(rh.status, SolveStatus::Infeasible, "{}: {rh:?}", b.name());
        assert!(
            rh.worst_violations
                .iter()
                .any(|v| v.name.starts_with("q4 lower, stage")),
            "{}: {:?}",
            b.name(),
            rh.worst_violations
        );
        let ocp = soft(&base, &[4], 1e3, 10.0);
        let (rs, its) = solve(&b, &ocp);
        assert!(
            rs.status.is_usable() && rs.status != SolveStatus::TimeLimit,
            "{}: {rs:?}",
            b.name()
        );
        assert!(
            rs.max_violation < 1e-6,
            "{}: {}",
            b.name(),
            rs.max_violation
        );
        assert!(rs.max_slack > 0.05, "{}: {}", b.name(), rs.max_slack);
        assert!(rs.worst_slacks[0].name.starts_with("q4 lower slack"));
        for u in &its.u {
            for k in 0..5 {
                assert!(u[k] <= ocp.tau_max[k] + 1e-6 && u[k] >= ocp.tau_min[k] - 1e-6);
            }
        }
    }
}

#[test]
fn bad_penalties_are_named() {
    let mut l = Limits::spec_defaults();
    l.q_soft[2] = Softness::Soft { l1: -1.0, l2: 0.0 };
    let e = l.validate("limits").unwrap_err().to_string();
    assert!(e.contains("limits.q_soft[2]"), "{e}");
    l.q_soft[2] = Softness::Soft { l1: 0.0, l2: 0.0 };
    let e = l.validate("limits").unwrap_err().to_string();
    assert!(
        e.contains("limits.q_soft[2]") && e.contains("unenforced"),
        "{e}"
    );
    l.q_soft[2] = Softness::Soft {
        l1: f64::NAN,
        l2: 0.0,
    };
    assert!(l.validate("limits").is_err());
    // unknown fields are rejected, as everywhere in the instance format
    let e = serde_json::from_str::<Softness>(r#"{"Soft": {"l1": 1.0, "l2": 0.0, "l3": 1.0}}"#)
        .unwrap_err()
        .to_string();
    assert!(e.contains("l3"), "{e}");
    let ok: Softness = serde_json::from_str(r#"{"Soft": {"l1": 1.0, "l2": 0.0}}"#).unwrap();
    assert_eq!(ok, Softness::Soft { l1: 1.0, l2: 0.0 });
}

/// A pair with `q_min > q_max` is contradictory when hard (infeasible) but
/// is met by a slack of at least half its gap when soft. Every backend
/// reaches the same optimum; `riccati` gets there (cost to 1e-9) but its KKT
/// residual stalls near 4e-6 with both rows of the pair active, so it stops
/// at the iteration cap (a usable status), which is all that is asserted.
#[test]
fn contradictory_pair_is_infeasible_hard_and_solved_soft() {
    // a 0.02 rad gap around the stance hip's current angle
    let mut base = knee();
    let q2 = relative_angles(&split(&base.x0).0)[2];
    base.q_min[2] = q2 + 0.01;
    base.q_max[2] = q2 - 0.01;
    assert!(base.has_contradictory_limits());
    let soft_ocp = soft(&base, &[2], 1e2, 0.0);
    assert!(!soft_ocp.has_contradictory_limits());
    let mut reference = None;
    for b in backends() {
        let (rh, _) = solve(&b, &base);
        assert_eq!(rh.status, SolveStatus::Infeasible, "{}: {rh:?}", b.name());
        let (rs, _) = solve(&b, &soft_ocp);
        if b.name() == "riccati" {
            assert!(rs.status.is_usable(), "{}: {rs:?}", b.name());
        } else {
            assert_eq!(rs.status, SolveStatus::Converged, "{}: {rs:?}", b.name());
        }
        assert!(
            rs.max_slack >= 0.01 - 1e-9,
            "{}: {}",
            b.name(),
            rs.max_slack
        );
        assert!(
            rs.max_violation < 1e-6,
            "{}: {}",
            b.name(),
            rs.max_violation
        );
        let c0 = *reference.get_or_insert(rs.cost);
        assert!(
            (rs.cost - c0).abs() <= 1e-6 * c0,
            "{}: cost {} vs sqp {c0}",
            b.name(),
            rs.cost
        );
    }
}
