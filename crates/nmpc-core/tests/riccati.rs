//! The `riccati` backend reaches the same optimum as `sqp` (clarabel), with
//! and without active limits, in DSP and across a touchdown.

mod common;

use biped_model::{relative_angles, Phase};
use nmpc_core::prediction::split;
use nmpc_core::*;

fn both(ocp: &Ocp, s: SqpSettings) -> ((SolveReport, Iterate), (SolveReport, Iterate)) {
    let mut a = SqpBackend::new(s.clone());
    let mut ia = Iterate::default();
    let ra = a.solve(ocp, &mut ia).unwrap();
    let mut b = RiccatiBackend::new(s);
    let mut ib = Iterate::default();
    let rb = b.solve(ocp, &mut ib).unwrap();
    ((ra, ia), (rb, ib))
}

fn assert_same(ocp: &Ocp, what: &str) {
    let s = common::sqp_converged();
    let ((ra, ia), (rb, ib)) = both(ocp, s.clone());
    assert_eq!(ra.status, SolveStatus::Converged, "{what}: sqp {ra:?}");
    assert_eq!(rb.status, SolveStatus::Converged, "{what}: riccati {rb:?}");
    let rel = (ra.cost - rb.cost).abs() / ra.cost.abs().max(1e-12);
    assert!(
        rel <= 1e-6,
        "{what}: cost sqp {} riccati {} (rel {rel:e})",
        ra.cost,
        rb.cost
    );
    assert!(
        rb.kkt_residual <= s.tol_dual,
        "{what}: kkt {}",
        rb.kkt_residual
    );
    assert!(
        rb.max_violation <= s.tol_primal,
        "{what}: violation {}",
        rb.max_violation
    );
    for (u1, u2) in ia.u.iter().zip(&ib.u) {
        assert!((u1 - u2).amax() < 1e-4, "{what}: {u1} vs {u2}");
    }
}

#[test]
fn same_optimum_as_sqp_without_active_limits() {
    assert_same(&common::hold_posture(20, 10, Phase::Ssp), "ssp 20x10");
    assert_same(
        &common::hold_posture(10, 10, Phase::Ssp),
        "ssp 10x10 (no move blocking)",
    );
    assert_same(&common::hold_posture(20, 1, Phase::Ssp), "ssp 20x1");
    assert_same(&common::hold_posture(20, 10, Phase::Dsp), "dsp 20x10");
    assert_same(&common::across_touchdown(20, 10, 8), "touchdown at node 8");
    assert_same(
        &common::across_touchdown(20, 5, 12),
        "touchdown in the blocked tail",
    );
}

#[test]
fn same_optimum_as_sqp_with_active_joint_limit() {
    let mut ocp = common::hold_posture(15, 8, Phase::Ssp);
    ocp.q_min[4] = 0.3;
    for s in ocp.stages.iter_mut() {
        s.theta_ref[4] = s.theta_ref[3];
    }
    assert_same(&ocp, "active knee limit");
    let mut b = RiccatiBackend::new(common::sqp_converged());
    let mut it = Iterate::default();
    b.solve(&ocp, &mut it).unwrap();
    let qmin =
        it.x.iter()
            .map(|x| relative_angles(&split(x).0)[4])
            .fold(f64::INFINITY, f64::min);
    assert!((qmin - 0.3).abs() < 1e-6, "limit active at {qmin}");
}

#[test]
fn same_optimum_as_sqp_with_active_torque_limit() {
    let mut ocp = common::hold_posture(15, 8, Phase::Ssp);
    ocp.tau_max[0] = 30.0;
    assert_same(&ocp, "active ankle torque limit");
    let mut ocp = common::across_touchdown(20, 10, 6);
    ocp.tau_min[1] = -30.0;
    ocp.tau_max[1] = 30.0;
    assert_same(&ocp, "active knee torque limit across a touchdown");
}

#[test]
fn contradictory_limits_are_infeasible() {
    let mut ocp = common::hold_posture(10, 5, Phase::Ssp);
    ocp.q_min[2] = 1.0;
    ocp.q_max[2] = -1.0;
    let mut b = RiccatiBackend::new(common::sqp_converged());
    let mut it = Iterate::default();
    let r = b.solve(&ocp, &mut it).unwrap();
    assert_eq!(r.status, SolveStatus::Infeasible);
    // a joint limit the next state cannot reach is infeasible too
    let mut ocp = common::hold_posture(10, 5, Phase::Ssp);
    let q = relative_angles(&split(&ocp.x0).0);
    ocp.q_min[1] = q[1] + 0.5;
    let r = b.solve(&ocp, &mut it).unwrap();
    assert_eq!(r.status, SolveStatus::Infeasible, "{r:?}");
}

#[test]
fn nan_is_an_error_and_rti_matches_sqp_rti() {
    let mut ocp = common::hold_posture(10, 5, Phase::Ssp);
    ocp.x0[7] = f64::NAN;
    let mut b = RiccatiBackend::new(common::sqp_converged());
    let mut it = Iterate::default();
    assert!(b.solve(&ocp, &mut it).is_err());
    // one RTI step: same step as the clarabel QP (same linearization, same QP)
    let ocp = common::across_touchdown(20, 10, 8);
    let s = SqpSettings {
        mode: SqpMode::RealTimeIteration,
        ..common::sqp_converged()
    };
    let ((ra, ia), (rb, ib)) = both(&ocp, s);
    assert_eq!(ra.status, SolveStatus::RealTimeIteration);
    assert_eq!(rb.status, SolveStatus::RealTimeIteration);
    for (a, b) in ia.x.iter().zip(&ib.x) {
        assert!((a - b).amax() < 1e-6);
    }
    assert_eq!(b.name(), "riccati");
}

#[test]
fn rti_preparation_then_feedback_equals_a_plain_rti_step() {
    let ocp = common::across_touchdown(20, 10, 8);
    let s = SqpSettings {
        mode: SqpMode::RealTimeIteration,
        ..common::sqp_converged()
    };
    for which in ["sqp", "riccati"] {
        let mk = || -> Box<dyn OptimizerBackend> {
            if which == "sqp" {
                Box::new(SqpBackend::new(s.clone()))
            } else {
                Box::new(RiccatiBackend::new(s.clone()))
            }
        };
        // plain RTI step
        let mut plain = mk();
        let mut it_plain = Iterate::default();
        let rp = plain.solve(&ocp, &mut it_plain).unwrap();
        // prepared at the same x0, then feedback: identical step
        let mut split_b = mk();
        assert!(split_b.supports_preparation());
        let mut it = Iterate::default();
        assert!(split_b.prepare(&ocp, &mut it).unwrap());
        let rs = split_b.solve(&ocp, &mut it).unwrap();
        assert_eq!(rs.status, rp.status);
        assert!(rs.times.preparation > 0.0);
        for (a, b) in it.u.iter().zip(&it_plain.u) {
            assert!((a - b).amax() < 1e-9, "{which}: {a} vs {b}");
        }
        // prepared at a predicted x̄0, fed back the measured x0: the step is
        // the first-order (tangent) one, close to the plain step from x0
        let mut pred = ocp.clone();
        pred.x0[5] += 1e-3;
        let mut b2 = mk();
        let mut it2 = Iterate::default();
        assert!(b2.prepare(&pred, &mut it2).unwrap());
        b2.solve(&ocp, &mut it2).unwrap();
        for (a, b) in it2.u.iter().zip(&it_plain.u) {
            assert!(
                (a - b).amax() < 1e-2 * (1.0 + b.amax()),
                "{which}: {a} vs {b}"
            );
        }
    }
    // converged mode has no split
    let b = RiccatiBackend::new(common::sqp_converged());
    assert!(!b.supports_preparation());
}
