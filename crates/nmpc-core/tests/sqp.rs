//! The `sqp` backend: convergence, KKT residual, limits, infeasibility, NaN,
//! time budget, warm start, in-place QP updates, the line search's kept costs.

mod common;

use biped_model::{relative_angles, Phase, Vec5};
use nmpc_core::prediction::split;
use nmpc_core::*;

fn solve(ocp: &Ocp, s: SqpSettings) -> (SolveReport, Iterate) {
    let mut b = SqpBackend::new(s);
    let mut it = Iterate::default();
    let r = b.solve(ocp, &mut it).unwrap();
    (r, it)
}

fn assert_limits(ocp: &Ocp, it: &Iterate) {
    for u in &it.u {
        for k in 0..5 {
            assert!(
                u[k] <= ocp.tau_max[k] + 1e-7 && u[k] >= ocp.tau_min[k] - 1e-7,
                "tau {u}"
            );
        }
    }
    for x in &it.x {
        let q = relative_angles(&split(x).0);
        for k in 0..5 {
            assert!(
                q[k] <= ocp.q_max[k] + 1e-7 && q[k] >= ocp.q_min[k] - 1e-7,
                "q{k} = {}",
                q[k]
            );
        }
    }
}

#[test]
fn converges_with_small_kkt_residual_in_each_phase() {
    for (phase, ocp) in [
        (Phase::Ssp, common::hold_posture(20, 10, Phase::Ssp)),
        (Phase::Dsp, common::hold_posture(20, 10, Phase::Dsp)),
        (Phase::Dsp, common::across_touchdown(20, 10, 8)),
    ] {
        let s = common::sqp_converged();
        let (r, it) = solve(&ocp, s.clone());
        assert_eq!(r.status, SolveStatus::Converged, "{phase:?}: {r:?}");
        assert!(
            r.kkt_residual <= s.tol_dual,
            "{phase:?}: kkt {}",
            r.kkt_residual
        );
        assert!(
            r.max_violation <= s.tol_primal,
            "{phase:?}: viol {}",
            r.max_violation
        );
        assert!(r.cost.is_finite() && r.iterations >= 1);
        assert_limits(&ocp, &it);
        // the optimum beats the reference torque applied open loop
        let mut ws = prediction::PredictionWorkspace::new(&ocp.model);
        let mut xs = vec![Vec10::zeros(); ocp.np()];
        ocp.rollout(&mut ws, &ocp.tau_ref, &mut xs).unwrap();
        assert!(r.cost < ocp.cost(&ocp.tau_ref, &xs));
    }
}

#[test]
fn active_joint_limit_is_respected() {
    // ask the swing knee to straighten (q4 → 0) while the limit keeps it >= 0.3
    let mut ocp = common::hold_posture(15, 8, Phase::Ssp);
    ocp.q_min[4] = 0.3;
    for s in ocp.stages.iter_mut() {
        s.theta_ref[4] = s.theta_ref[3] - 0.0;
    }
    let (r, it) = solve(&ocp, common::sqp_converged());
    assert_eq!(r.status, SolveStatus::Converged, "{r:?}");
    assert_limits(&ocp, &it);
    let qmin =
        it.x.iter()
            .map(|x| relative_angles(&split(x).0)[4])
            .fold(f64::INFINITY, f64::min);
    assert!(
        (qmin - 0.3).abs() < 1e-6,
        "limit should be active, min q4 = {qmin}"
    );
}

#[test]
fn active_torque_limit_is_respected() {
    let mut ocp = common::hold_posture(15, 8, Phase::Ssp);
    ocp.tau_max[0] = 30.0; // below the ~42 N m needed at the ankle
    let (r, it) = solve(&ocp, common::sqp_converged());
    assert_eq!(r.status, SolveStatus::Converged, "{r:?}");
    assert_limits(&ocp, &it);
    assert!(it.u.iter().any(|u| (u[0] - 30.0).abs() < 1e-6));
}

#[test]
fn contradictory_limits_are_infeasible_not_converged() {
    let mut ocp = common::hold_posture(10, 5, Phase::Ssp);
    ocp.tau_min[2] = 10.0;
    ocp.tau_max[2] = -10.0;
    let (r, _) = solve(&ocp, common::sqp_converged());
    assert_eq!(r.status, SolveStatus::Infeasible, "{r:?}");
    // a joint limit that excludes the next state is infeasible too
    let mut ocp = common::hold_posture(10, 5, Phase::Ssp);
    let q = relative_angles(&split(&ocp.x0).0);
    ocp.q_min[1] = q[1] + 0.5;
    let (r, _) = solve(&ocp, common::sqp_converged());
    assert_eq!(r.status, SolveStatus::Infeasible, "{r:?}");
}

#[test]
fn nan_input_is_an_error_never_converged() {
    let mut ocp = common::hold_posture(10, 5, Phase::Ssp);
    ocp.stages[3].theta_ref[2] = f64::NAN;
    let mut b = SqpBackend::new(common::sqp_converged());
    let mut it = Iterate::default();
    assert!(matches!(
        b.solve(&ocp, &mut it),
        Err(SolveError::InvalidProblem(_))
    ));
    let mut ocp = common::hold_posture(10, 5, Phase::Ssp);
    ocp.w1[(0, 0)] = f64::NAN;
    assert!(b.solve(&ocp, &mut it).is_err());
    // a NaN in the warm start is discarded, not propagated
    let ocp = common::hold_posture(10, 5, Phase::Ssp);
    let (_, mut it) = solve(&ocp, common::sqp_converged());
    it.u[2][1] = f64::NAN;
    let r = b.solve(&ocp, &mut it).unwrap();
    assert_eq!(r.status, SolveStatus::Converged);
    assert!(it.u.iter().all(|u| u.iter().all(|v| v.is_finite())));
}

#[test]
fn time_budget_is_honored() {
    let ocp = common::hold_posture(40, 20, Phase::Ssp);
    let s = SqpSettings {
        time_limit: 1e-9,
        ..common::sqp_converged()
    };
    let (r, _) = solve(&ocp, s);
    assert_eq!(r.status, SolveStatus::TimeLimit);
    assert_eq!(r.iterations, 0);
}

#[test]
fn iteration_cap_returns_max_iterations_with_finite_iterate() {
    let ocp = common::across_touchdown(20, 10, 5);
    let s = SqpSettings {
        max_iter: 1,
        ..common::sqp_converged()
    };
    let (r, it) = solve(&ocp, s);
    assert_eq!(r.status, SolveStatus::MaxIterations);
    assert!(it.u.iter().all(|u| u.iter().all(|v| v.is_finite())));
}

#[test]
fn rti_mode_takes_one_step_and_converges_over_ticks() {
    let ocp = common::hold_posture(20, 10, Phase::Ssp);
    let s = SqpSettings {
        mode: SqpMode::RealTimeIteration,
        ..common::sqp_converged()
    };
    let mut b = SqpBackend::new(s);
    let mut it = Iterate::default();
    let (conv, _) = solve(&ocp, common::sqp_converged());
    let mut last = f64::INFINITY;
    for k in 0..6 {
        let r = b.solve(&ocp, &mut it).unwrap();
        // one SQP step per tick; once the iterate satisfies the KKT test the
        // tick reports Converged without a step
        if k == 0 {
            assert_eq!(r.status, SolveStatus::RealTimeIteration);
        }
        assert!(
            matches!(
                r.status,
                SolveStatus::RealTimeIteration | SolveStatus::Converged
            ),
            "{r:?}"
        );
        assert!(r.iterations <= 1);
        last = r.cost;
        let _ = k;
    }
    // repeated RTI steps on the same problem reach the converged cost
    assert!(
        (last - conv.cost).abs() <= 1e-6 * conv.cost.abs().max(1.0),
        "{last} vs {}",
        conv.cost
    );
}

#[test]
fn warm_start_needs_no_more_iterations_than_cold() {
    let ocp = common::hold_posture(20, 10, Phase::Ssp);
    let (cold, mut it) = solve(&ocp, common::sqp_converged());
    let mut b = SqpBackend::new(common::sqp_converged());
    // warm start from the solution of the same problem: converges at once
    let warm = b.solve(&ocp, &mut it).unwrap();
    assert_eq!(warm.status, SolveStatus::Converged);
    assert!(
        warm.iterations <= cold.iterations,
        "warm {} cold {}",
        warm.iterations,
        cold.iterations
    );
}

#[test]
fn in_place_qp_update_equals_rebuilt_solver() {
    let a = common::hold_posture(12, 6, Phase::Ssp);
    let bocp = common::across_touchdown(12, 6, 4);
    let s = common::sqp_converged();
    let mut reused = SqpBackend::new(s.clone());
    let mut it = Iterate::default();
    reused.solve(&a, &mut it).unwrap();
    let mut it_r = Iterate::default();
    let r1 = reused.solve(&bocp, &mut it_r).unwrap();
    let (r2, it_f) = solve(&bocp, s);
    assert_eq!(r1.status, SolveStatus::Converged);
    assert_eq!(r2.status, SolveStatus::Converged);
    assert!((r1.cost - r2.cost).abs() <= 1e-8 * r2.cost.abs().max(1.0));
    for (u1, u2) in it_r.u.iter().zip(&it_f.u) {
        assert!((u1 - u2).amax() < 1e-5, "{u1} vs {u2}");
    }
}

#[test]
fn violations_are_named() {
    let ocp = common::hold_posture(5, 2, Phase::Ssp);
    let mut u = ocp.tau_ref.clone();
    u[1][2] = ocp.tau_max[2] + 3.0;
    let xs = vec![ocp.x0; 5];
    let (max, worst) = ocp.violations(&u, &xs, None);
    assert!((max - 3.0).abs() < 1e-12);
    assert_eq!(worst[0].name, "tau3 upper, stage 1");
    let _ = Vec5::zeros();
}

#[test]
fn iterative_refinement_off_reaches_the_same_optimum() {
    let ocp = common::across_touchdown(20, 10, 8);
    let (on, it_on) = solve(&ocp, common::sqp_converged());
    let s = SqpSettings {
        qp_iterative_refinement: false,
        ..common::sqp_converged()
    };
    let (off, it_off) = solve(&ocp, s);
    assert_eq!(off.status, SolveStatus::Converged);
    assert!((on.cost - off.cost).abs() <= 1e-8 * on.cost.abs().max(1.0));
    for (a, b) in it_on.u.iter().zip(&it_off.u) {
        assert!((a - b).amax() < 1e-5);
    }
}

#[test]
fn condensed_qp_form_reaches_the_same_optimum_as_the_sparse_form() {
    for (what, ocp) in [
        ("ssp", common::hold_posture(20, 10, Phase::Ssp)),
        ("touchdown", common::across_touchdown(20, 10, 8)),
        ("active torque limit", {
            let mut o = common::hold_posture(15, 8, Phase::Ssp);
            o.tau_max[0] = 30.0;
            o
        }),
    ] {
        let (sp, it_sp) = solve(&ocp, common::sqp_converged());
        let s = SqpSettings {
            qp_form: QpForm::Condensed,
            ..common::sqp_converged()
        };
        let mut b = BackendSettings::Sqp(s).build().unwrap();
        let mut it = Iterate::default();
        let cd = b.solve(&ocp, &mut it).unwrap();
        assert_eq!(cd.status, SolveStatus::Converged, "{what}: {cd:?}");
        assert!(
            (sp.cost - cd.cost).abs() <= 1e-6 * sp.cost.abs().max(1.0),
            "{what}: {} vs {}",
            sp.cost,
            cd.cost
        );
        assert!(cd.kkt_residual <= 1e-7, "{what}: kkt {}", cd.kkt_residual);
        for (a, b) in it_sp.u.iter().zip(&it.u) {
            assert!((a - b).amax() < 1e-4, "{what}: {a} vs {b}");
        }
    }
}

#[test]
fn equality_shortcut_reaches_the_same_optimum_as_the_full_qp() {
    for (what, ocp, limit_active) in [
        ("ssp", common::hold_posture(20, 10, Phase::Ssp), false),
        ("touchdown", common::across_touchdown(20, 10, 8), false),
        (
            "active torque limit",
            {
                let mut o = common::hold_posture(15, 8, Phase::Ssp);
                o.tau_max[0] = 30.0;
                o
            },
            true,
        ),
        (
            "active joint limit",
            {
                let mut o = common::hold_posture(15, 8, Phase::Ssp);
                o.q_min[4] = 0.3;
                for s in o.stages.iter_mut() {
                    s.theta_ref[4] = s.theta_ref[3];
                }
                o
            },
            true,
        ),
        (
            "every group soft, inactive",
            {
                let mut o = common::hold_posture(20, 10, Phase::Ssp);
                o.q_soft = [Softness::Soft { l1: 1e3, l2: 1.0 }; 5];
                o
            },
            false,
        ),
        (
            "soft joint limit, relaxed",
            {
                let mut o = common::hold_posture(15, 8, Phase::Ssp);
                o.q_min[4] = 0.3;
                o.q_soft[4] = Softness::Soft { l1: 1e-2, l2: 0.0 };
                for s in o.stages.iter_mut() {
                    s.theta_ref[4] = s.theta_ref[3];
                }
                o
            },
            true,
        ),
    ] {
        let full = SqpSettings {
            qp_equality_shortcut: false,
            ..common::sqp_converged()
        };
        let (f, it_f) = solve(&ocp, full);
        let (s, it_s) = solve(&ocp, common::sqp_converged());
        assert_eq!(f.status, SolveStatus::Converged, "{what}: {f:?}");
        assert_eq!(s.status, SolveStatus::Converged, "{what}: {s:?}");
        assert_eq!(f.iterations, s.iterations, "{what}");
        assert!(
            (f.cost - s.cost).abs() <= 1e-8 * f.cost.abs().max(1.0),
            "{what}: {} vs {}",
            f.cost,
            s.cost
        );
        for (a, b) in it_f.u.iter().zip(&it_s.u) {
            assert!((a - b).amax() < 1e-5, "{what}: {a} vs {b}");
        }
        if !ocp.has_soft() {
            assert_limits(&ocp, &it_s);
        }
        // with an active limit some QP must have fallen back to the interior point
        if ocp.has_soft() && limit_active {
            assert!(
                s.max_slack > 1e-4,
                "{what}: the soft limit should be relaxed"
            );
        }
        if limit_active {
            assert!(s.qp_iterations > 0, "{what}: {s:?}");
        } else {
            // every QP was the equality QP (no interior-point iterations)
            assert_eq!(s.qp_iterations, 0, "{what}: {s:?}");
            assert!(f.qp_iterations > 0, "{what}");
        }
        assert!((f.max_slack - s.max_slack).abs() < 1e-8, "{what}");
    }
}

#[test]
fn a_new_problem_at_the_same_point_does_not_reuse_the_line_search_costs() {
    // the line search keeps the costs of its last trial point, which is the
    // returned iterate; a second problem solved from that very point (here
    // with 100× the weights) must evaluate its own
    let a = common::across_touchdown(12, 6, 4);
    let mut b = a.clone();
    b.w1 *= 100.0;
    b.w2 *= 100.0;
    let s = common::sqp_converged();
    let mut reused = SqpBackend::new(s.clone());
    let mut it = Iterate::default();
    reused.solve(&a, &mut it).unwrap();
    let mut it_fresh = it.clone();
    reused.reset();
    let r1 = reused.solve(&b, &mut it).unwrap();
    let r2 = SqpBackend::new(s).solve(&b, &mut it_fresh).unwrap();
    assert_eq!(r1.status, r2.status);
    assert_eq!(r1.iterations, r2.iterations);
    assert_eq!(r1.cost.to_bits(), r2.cost.to_bits());
    assert_eq!(it.u, it_fresh.u);
}
