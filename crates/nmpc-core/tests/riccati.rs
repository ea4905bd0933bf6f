//! The `riccati` backend reaches the same optimum as `sqp` (clarabel), with
//! and without active limits, in DSP and across a touchdown.

mod common;
use common::max_gap;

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

// ---- soft limits -----------------------------------------------------------

use nmpc_core::prediction::PredictionWorkspace;
use nmpc_core::riccati::RiccatiQp;
use nmpc_core::sqp::{ClarabelQp, QpData, QpOutcome, QpStep, QpSubsolver};

fn load_fixture(name: &str) -> Ocp {
    let path = format!("{}/tests/fixtures/{name}.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let inst: OcpInstance = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
    Ocp::from_instance(&inst).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn with_soft(ocp: &Ocp, groups: &[usize], l1: f64, l2: f64) -> Ocp {
    let mut o = ocp.clone();
    for &k in groups {
        o.q_soft[k] = Softness::Soft { l1, l2 };
    }
    o
}

/// One QP of both subsolvers at the rollout of the clipped torque reference.
/// Also returns the riccati interior-point iterations (1: the shortcut).
fn qp_steps(ocp: &Ocp, s: &SqpSettings) -> ((QpOutcome, QpStep), (QpOutcome, QpStep), usize) {
    let np = ocp.np();
    let mut ws = PredictionWorkspace::new(&ocp.model);
    let u: Vec<Vec5> = ocp.tau_ref.iter().map(|t| ocp.clip_tau(t)).collect();
    let mut x = vec![Vec10::zeros(); np];
    ocp.rollout(&mut ws, &u, &mut x).unwrap();
    let mut lin = vec![StageLinearization::default(); np];
    let mut gaps = vec![Vec10::zeros(); np];
    let mut xp = ocp.x0;
    for j in 0..np {
        ocp.linearize_stage(&mut ws, j, &xp, &u[ocp.input_index(j)], &mut lin[j])
            .unwrap();
        gaps[j] = lin[j].x_next - x[j];
        xp = x[j];
    }
    let data = QpData {
        ocp,
        lin: &lin,
        gaps: &gaps,
        u: &u,
        x: &x,
        settings: s,
    };
    let mut a = ClarabelQp::default();
    a.ensure(ocp, s);
    let mut sa = QpStep::default();
    let oa = a.solve_qp(&data, &mut sa);
    let mut b = RiccatiQp::default();
    b.ensure(ocp, s);
    let mut sb = QpStep::default();
    let ob = b.solve_qp(&data, &mut sb);
    ((oa, sa), (ob, sb), b.last_iterations())
}

/// Tighten limit pair `k` of a fixture so that it cuts into the hard-free
/// optimum: the side the optimal prediction comes closer to moves inwards by
/// a third of the range of `q_k` over the horizon.
fn tightened(ocp: &Ocp, k: usize) -> Ocp {
    let mut b = SqpBackend::new(common::sqp_converged());
    let mut it = Iterate::default();
    b.solve(ocp, &mut it).unwrap();
    let q: Vec<f64> =
        it.x.iter()
            .map(|x| relative_angles(&split(x).0)[k])
            .collect();
    let (lo, hi) = q
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let mut o = ocp.clone();
    let cut = (hi - lo) / 3.0;
    if ocp.q_max[k] - hi < lo - ocp.q_min[k] {
        o.q_max[k] = hi - cut;
    } else {
        o.q_min[k] = lo + cut;
    }
    o
}

#[test]
fn same_optimum_as_sqp_with_active_soft_limits() {
    let knee = load_fixture("tick_0050_knee_limit");
    let mid = tightened(&load_fixture("tick_0500_ssp_mid"), 2);
    let touchdown = tightened(&load_fixture("tick_0900_touchdown_in_horizon"), 4);
    let s = common::sqp_converged();
    for (name, base, groups) in [
        ("knee q4", &knee, &[4][..]),
        ("knee, every group", &knee, &[0, 1, 2, 3, 4][..]),
        ("ssp mid q2", &mid, &[2][..]),
        ("touchdown q4 + q1", &touchdown, &[1, 4][..]),
    ] {
        for (l1, l2) in [(1e-3, 0.0), (1e-3, 10.0)] {
            let ocp = with_soft(base, groups, l1, l2);
            let what = format!("{name}, l1 {l1} l2 {l2}");
            assert_same(&ocp, &what);
            let ((ra, _), (rb, _)) = both(&ocp, s.clone());
            assert!(
                ra.max_slack > 1e-4 && (ra.max_slack - rb.max_slack).abs() < 1e-6,
                "{what}: penalty not active or slacks differ: sqp {} riccati {}",
                ra.max_slack,
                rb.max_slack
            );
        }
    }
}

/// One QP of both subsolvers on soft problems: same step, same slacks and
/// the same multipliers in the shared layout (incl. the `ξ ≥ 0` rows), both
/// when the IPM runs (penalty active) and on the equality-QP shortcut.
#[test]
fn soft_qp_step_slacks_and_multipliers_match_clarabel() {
    let knee = load_fixture("tick_0050_knee_limit");
    let mid = load_fixture("tick_0500_ssp_mid");
    let s = common::sqp_converged();
    for (what, ocp, active) in [
        ("knee l1", with_soft(&knee, &[4], 1e-3, 0.0), true),
        ("knee l1 + l2", with_soft(&knee, &[1, 4], 1e-3, 10.0), true),
        ("knee exact", with_soft(&knee, &[4], 1e4, 0.0), false),
        (
            "mid, inactive (shortcut)",
            with_soft(&mid, &[0, 2, 4], 1.0, 1.0),
            false,
        ),
    ] {
        let ((oa, sa), (ob, sb), iters) = qp_steps(&ocp, &s);
        assert_eq!(
            iters == 1,
            what.contains("shortcut"),
            "{what}: {iters} iterations"
        );
        assert_eq!(oa, QpOutcome::Solved, "{what}");
        assert_eq!(ob, QpOutcome::Solved, "{what}");
        let d = |a: &[f64], b: &[f64]| {
            assert_eq!(a.len(), b.len(), "{what}");
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
        };
        let du = max_gap(&sa.du, &sb.du);
        let dx = max_gap(&sa.dx, &sb.dx);
        let (dxi, dy) = (d(&sa.xi, &sb.xi), d(&sa.y, &sb.y));
        let ymax = sa.y.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        // the QP tolerance (1e-9, both solvers) leaves ~1e-5 N m on the
        // torque steps of a cold start already on hard problems
        assert!(
            du < 1e-4 && dx < 1e-5 && dxi < 1e-6,
            "{what}: {du:e} {dx:e} {dxi:e}"
        );
        assert!(dy < 1e-5 * ymax, "{what}: multipliers differ by {dy:e}");
        let xi_max = sb.xi.iter().fold(0.0f64, |m, v| m.max(*v));
        assert_eq!(xi_max > 1e-4, active, "{what}: largest slack {xi_max}");
    }
}

#[test]
fn soft_rti_step_and_preparation_match() {
    let ocp = with_soft(&load_fixture("tick_0050_knee_limit"), &[1, 4], 1e-3, 10.0);
    let s = SqpSettings {
        mode: SqpMode::RealTimeIteration,
        ..common::sqp_converged()
    };
    // one RTI step: the same as the clarabel QP's
    let ((ra, ia), (rb, ib)) = both(&ocp, s.clone());
    assert_eq!(ra.status, SolveStatus::RealTimeIteration);
    assert_eq!(rb.status, SolveStatus::RealTimeIteration);
    assert!(rb.max_slack > 1e-4, "{}", rb.max_slack);
    let rel = (ra.cost - rb.cost).abs() / ra.cost.abs();
    assert!(rel <= 1e-6, "cost sqp {} riccati {}", ra.cost, rb.cost);
    for (a, b) in ia.u.iter().zip(&ib.u) {
        assert!((a - b).amax() < 1e-4, "{a} vs {b}");
    }
    for (a, b) in ia.x.iter().zip(&ib.x) {
        assert!((a - b).amax() < 1e-6);
    }
    // preparation then feedback at the same x0: the plain step
    let mut b = RiccatiBackend::new(s.clone());
    let mut it = Iterate::default();
    assert!(b.prepare(&ocp, &mut it).unwrap());
    let rs = b.solve(&ocp, &mut it).unwrap();
    assert_eq!(rs.status, SolveStatus::RealTimeIteration);
    for (a, b) in it.u.iter().zip(&ib.u) {
        assert!((a - b).amax() < 1e-9, "{a} vs {b}");
    }
    // and a second tick from the shifted (here: same) iterate, prepared
    // against the predicted state and fed back the measured one
    let mut pred = ocp.clone();
    pred.x0[5] += 1e-3;
    let mut b2 = RiccatiBackend::new(s);
    let mut it2 = Iterate::default();
    assert!(b2.prepare(&pred, &mut it2).unwrap());
    b2.solve(&ocp, &mut it2).unwrap();
    for (a, b) in it2.u.iter().zip(&ib.u) {
        assert!((a - b).amax() < 1e-2 * (1.0 + b.amax()), "{a} vs {b}");
    }
}
