//! The NLopt SLSQP backend against the `sqp` backend on the same problems.
#![cfg(feature = "slsqp")]

mod common;

use biped_model::Phase;
use nmpc_core::*;

fn slsqp() -> Box<dyn OptimizerBackend> {
    BackendSettings::Slsqp(SlsqpSettings::default())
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
