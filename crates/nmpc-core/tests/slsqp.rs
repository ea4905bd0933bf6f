//! The NLopt SLSQP backend against the `sqp` backend on the same problems,
//! with hard and with soft (slack + penalty) relative-angle limits.
#![cfg(feature = "slsqp")]

mod common;
use common::max_gap;

use biped_model::{relative_angles, Phase};
use nmpc_core::prediction::{split, PredictionWorkspace};
use nmpc_core::*;

/// SLSQP with a wall-clock limit no loaded machine reaches: the evaluation
/// cap, not the machine's speed, ends a solve in these tests.
fn slsqp() -> Box<dyn OptimizerBackend> {
    BackendSettings::Slsqp(SlsqpSettings {
        time_limit: 600.0,
        ..SlsqpSettings::default()
    })
    .build()
    .unwrap()
}

#[test]
fn slsqp_and_sqp_reach_the_same_optimum() {
    for ocp in [
        common::hold_posture(10, 5, Phase::Ssp),
        common::hold_posture(10, 5, Phase::Dsp),
        common::across_touchdown(12, 6, 4),
    ] {
        let mut sqp = SqpBackend::new(common::sqp_converged());
        let mut it_s = Iterate::default();
        let rs = sqp.solve(&ocp, &mut it_s).unwrap();
        let mut nl = slsqp();
        let mut it_n = Iterate::default();
        let rn = nl.solve(&ocp, &mut it_n).unwrap();
        assert_eq!(rs.status, SolveStatus::Converged);
        assert!(matches!(rn.status, SolveStatus::Converged), "{rn:?}");
        let rel = (rs.cost - rn.cost).abs() / rs.cost.abs().max(1e-12);
        assert!(
            rel <= 1e-4,
            "cost sqp {} slsqp {} rel {rel:e}",
            rs.cost,
            rn.cost
        );
        assert!(rn.max_violation <= 1e-6);
        for (a, b) in it_s.u.iter().zip(&it_n.u) {
            assert!((a - b).amax() < 0.5, "torques differ: {a} vs {b}");
        }
    }
}

#[test]
fn slsqp_reports_contradictory_limits_as_infeasible() {
    let mut ocp = common::hold_posture(8, 4, Phase::Ssp);
    ocp.tau_min[1] = 5.0;
    ocp.tau_max[1] = -5.0;
    let mut nl = slsqp();
    let mut it = Iterate::default();
    let r = nl.solve(&ocp, &mut it).unwrap();
    assert_eq!(r.status, SolveStatus::Infeasible);
}

#[test]
fn slsqp_nan_is_an_error_never_converged() {
    let mut ocp = common::hold_posture(8, 4, Phase::Ssp);
    ocp.x0[3] = f64::NAN;
    let mut nl = slsqp();
    let mut it = Iterate::default();
    assert!(nl.solve(&ocp, &mut it).is_err());
}

#[test]
fn slsqp_time_budget_is_honored() {
    let ocp = common::hold_posture(40, 20, Phase::Ssp);
    let s = SlsqpSettings {
        time_limit: 1e-4,
        ..SlsqpSettings::default()
    };
    let mut nl = BackendSettings::Slsqp(s).build().unwrap();
    let mut it = Iterate::default();
    let r = nl.solve(&ocp, &mut it).unwrap();
    assert!(
        matches!(
            r.status,
            SolveStatus::TimeLimit | SolveStatus::MaxIterations
        ),
        "{r:?}"
    );
}

/// A fixture of the closed-loop paper run (see tests/agreement.rs).
fn fixture(name: &str) -> Ocp {
    let path = format!("{}/tests/fixtures/{name}.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let inst: OcpInstance = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
    Ocp::from_instance(&inst).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Largest relative-angle excess of group `k` over the rollout of `u`.
fn max_excess(ocp: &Ocp, u: &[Vec5], k: usize) -> f64 {
    let mut ws = PredictionWorkspace::new(&ocp.model);
    let mut xs = vec![Vec10::zeros(); ocp.np()];
    ocp.rollout(&mut ws, u, &mut xs).expect("rollout");
    xs.iter()
        .map(|x| ocp.q_excess(k, relative_angles(&split(x).0)[k]))
        .fold(0.0, f64::max)
}

/// Soft problems with an active penalty: the fixture's own (active) swing-knee
/// limit `q_min[4]` of `tick_0050_knee_limit`, and on three other fixtures
/// (mid-step SSP, touchdown in the horizon, DSP with lift-off in the horizon)
/// the swing-knee lower limit raised 0.01 rad above the smallest angle of the
/// sqp solution. Each is softened with l1-only and l1 + l2 penalties, small
/// and large, all below the limit's multiplier (the slack is used: 0.8 to
/// 9.9 mrad of the up to 13.5 mrad the unconstrained optimum needs).
fn active_soft_problems() -> Vec<(String, Ocp)> {
    let mut out = Vec::new();
    for name in [
        "tick_0050_knee_limit",
        "tick_0500_ssp_mid",
        "tick_0900_touchdown_in_horizon",
        "tick_1108_dsp_liftoff_in_horizon",
    ] {
        let mut base = fixture(name);
        if name != "tick_0050_knee_limit" {
            let mut sqp = SqpBackend::new(common::sqp_converged());
            let mut it = Iterate::default();
            let r = sqp.solve(&base, &mut it).unwrap();
            assert_eq!(r.status, SolveStatus::Converged, "{name}");
            let mut ws = PredictionWorkspace::new(&base.model);
            let mut xs = vec![Vec10::zeros(); base.np()];
            base.rollout(&mut ws, &it.u, &mut xs).unwrap();
            let qmin = xs
                .iter()
                .map(|x| relative_angles(&split(x).0)[4])
                .fold(f64::INFINITY, f64::min);
            base.q_min[4] = qmin + 0.01;
        }
        for (label, l1, l2) in [
            ("l1 = 0.01", 1e-2, 0.0),
            ("l1 = 0.01, l2 = 10", 1e-2, 10.0),
            ("l1 = 1", 1.0, 0.0),
            ("l1 = 1, l2 = 100", 1.0, 100.0),
        ] {
            let mut o = base.clone();
            o.q_soft[4] = Softness::Soft { l1, l2 };
            out.push((format!("{name} / {label}"), o));
        }
    }
    out
}

/// Largest |Δτ| [N m] between the sqp and slsqp solutions of the soft
/// problems that the test accepts. Measured (both from a cold start): at
/// most 4.1e-4 N m (DSP with lift-off in the horizon, l1 = 1, l2 = 100),
/// 3e-6 to 1.7e-4 N m elsewhere, with relative cost differences of 3e-13 to
/// 5e-9 and slacks that agree to about 1e-6 rad (asserted: 1e-4). The
/// tolerance is five times the worst difference, the same as on the hard
/// fixtures (tests/agreement.rs).
const SOFT_TAU_TOL: f64 = 2e-3;

#[test]
fn slsqp_and_sqp_agree_with_active_soft_limits() {
    let mut log = String::new();
    for (name, ocp) in active_soft_problems() {
        let mut sqp = SqpBackend::new(common::sqp_converged());
        let mut its = Iterate::default();
        let rs = sqp.solve(&ocp, &mut its).unwrap();
        let mut nl = slsqp();
        let mut itn = Iterate::default();
        let rn = nl.solve(&ocp, &mut itn).unwrap();
        let rel = (rs.cost - rn.cost).abs() / rs.cost.abs().max(1e-12);
        let dtau = max_gap(&its.u, &itn.u);
        log += &format!(
            "{name}: sqp {} slsqp {}, cost rel diff {rel:.2e}, max |dtau| {dtau:.2e} N m, \
             slack sqp {:.3e} slsqp {:.3e}\n",
            rs.status.as_str(),
            rn.status.as_str(),
            rs.max_slack,
            rn.max_slack
        );
        eprint!("{}", log.lines().last().unwrap_or_default());
        eprintln!();
        assert_eq!(rs.status, SolveStatus::Converged, "{name}: sqp {rs:?}");
        assert_eq!(rn.status, SolveStatus::Converged, "{name}: slsqp {rn:?}");
        // the penalty is active: the limit is relaxed, by the same slack
        assert!(rs.max_slack > 1e-4 && rn.max_slack > 1e-4, "{log}");
        assert!((rs.max_slack - rn.max_slack).abs() <= 1e-4, "{log}");
        assert!(
            (rn.max_slack - max_excess(&ocp, &itn.u, 4)).abs() <= 1e-12,
            "{name}: the reported slack is the rollout's excess"
        );
        assert!(rn.worst_slacks[0]
            .name
            .starts_with("q4 lower slack, stage "));
        assert!(rn.max_violation <= 1e-6, "{name}: {rn:?}");
        assert!(rel <= 1e-4, "{log}");
        assert!(dtau <= SOFT_TAU_TOL, "{log}");
    }
}
