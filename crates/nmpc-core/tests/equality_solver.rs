//! The two solvers of the `sqp` shortcut's equality-constrained QP
//! (`SqpSettings::qp_equality_solver`: a second clarabel instance, or one
//! sparse KKT solve with faer) give the same solves: on every fixture OCP
//! instance (`tests/fixtures/*.json`, see `agreement.rs`), converged and RTI,
//! hard limits and with soft groups, the same status and SQP iterations, the
//! cost within 1e-9 relative and the torques within 1e-9 N m (issue #13's
//! bound for exported solves). Where a limit is active the full QP must
//! still be solved.

use biped_model::Vec5;
use nmpc_core::sqp::{ClarabelQp, QpData, QpOutcome, QpStep, QpSubsolver};
use nmpc_core::*;

const FIXTURES: [&str; 8] = [
    "tick_0000_dsp_start",
    "tick_0050_knee_limit",
    "tick_0500_ssp_mid",
    "tick_0500_tau_limit",
    "tick_0900_touchdown_in_horizon",
    "tick_0980_touchdown_due",
    "tick_1018_after_impact",
    "tick_1108_dsp_liftoff_in_horizon",
];

/// The fixtures whose optimum has a (tightened) limit active.
const LIMIT_ACTIVE: [&str; 2] = ["tick_0050_knee_limit", "tick_0500_tau_limit"];

const COST_REL_TOL: f64 = 1e-9;
const TAU_TOL: f64 = 1e-9;

fn load(name: &str) -> Ocp {
    let path = format!("{}/tests/fixtures/{name}.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let inst: OcpInstance = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
    Ocp::from_instance(&inst).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn solve(ocp: &Ocp, s: &SqpSettings, solver: QpEqualitySolver) -> (SolveReport, Iterate) {
    let mut b = SqpBackend::new(SqpSettings {
        qp_equality_solver: solver,
        ..s.clone()
    });
    let mut it = Iterate::default();
    let r = b.solve(ocp, &mut it).expect("sqp solve");
    (r, it)
}

/// Largest |τ_faer − τ_clarabel| [N m] and relative cost difference.
fn compare(name: &str, ocp: &Ocp, s: &SqpSettings) -> (f64, f64, SolveReport) {
    let (rc, ic) = solve(ocp, s, QpEqualitySolver::Clarabel);
    let (rf, itf) = solve(ocp, s, QpEqualitySolver::Faer);
    assert_eq!(rf.status, rc.status, "{name}: status");
    assert_eq!(rf.iterations, rc.iterations, "{name}: SQP iterations");
    let dtau = itf
        .u
        .iter()
        .zip(&ic.u)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).amax()));
    let dcost = (rf.cost - rc.cost).abs() / rc.cost.abs();
    assert!(dtau <= TAU_TOL, "{name}: torques differ by {dtau:e} N m");
    assert!(
        dcost <= COST_REL_TOL,
        "{name}: cost differs by {dcost:e} relative"
    );
    (dtau, dcost, rf)
}

fn modes() -> [(&'static str, SqpSettings); 2] {
    [
        ("converged", SqpSettings::default()),
        (
            "rti",
            SqpSettings {
                mode: SqpMode::RealTimeIteration,
                ..SqpSettings::default()
            },
        ),
    ]
}

#[test]
fn faer_and_clarabel_equality_qps_give_the_same_solves() {
    let (mut worst_tau, mut worst_cost) = (0.0f64, 0.0f64);
    for name in FIXTURES {
        let ocp = load(name);
        for (mode, s) in modes() {
            let (dtau, dcost, rf) = compare(&format!("{name} ({mode})"), &ocp, &s);
            println!(
                "{name} ({mode}): {:?} in {} SQP iterations, {} QP iterations; |Δτ| {dtau:.1e} N m, cost {dcost:.1e} rel",
                rf.status, rf.iterations, rf.qp_iterations
            );
            worst_tau = worst_tau.max(dtau);
            worst_cost = worst_cost.max(dcost);
            if LIMIT_ACTIVE.contains(&name) && mode == "converged" {
                // faer's equality QP counts no interior-point iterations: any
                // is the full clarabel QP, which an active limit needs
                assert!(rf.qp_iterations > 0, "{name}: the full QP never ran");
            }
        }
    }
    println!("max |Δτ| {worst_tau:.1e} N m, max cost difference {worst_cost:.1e} relative");
}

#[test]
fn faer_and_clarabel_agree_with_soft_groups() {
    // the soft-limit slacks are pinned to 0 in the equality QP by extra rows
    for name in ["tick_0050_knee_limit", "tick_0500_ssp_mid"] {
        let mut ocp = load(name);
        for k in [1, 4] {
            ocp.q_soft[k] = Softness::Soft { l1: 1e3, l2: 10.0 };
        }
        let (dtau, dcost, rf) = compare(&format!("{name} (soft)"), &ocp, &SqpSettings::default());
        println!(
            "{name} (soft): {:?}, max slack {:.2e}; |Δτ| {dtau:.1e} N m, cost {dcost:.1e} rel",
            rf.status, rf.max_slack
        );
    }
}

/// One QP at the rollout of the clipped torque reference of the limit
/// fixtures: the equality step breaks the limit, so both solvers fall
/// through to the same full QP.
#[test]
fn an_active_limit_falls_through_to_the_full_qp() {
    for name in LIMIT_ACTIVE {
        let ocp = load(name);
        let np = ocp.np();
        let mut ws = prediction::PredictionWorkspace::new(&ocp.model);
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
        let mut steps = Vec::new();
        for solver in [QpEqualitySolver::Clarabel, QpEqualitySolver::Faer] {
            let s = SqpSettings {
                qp_equality_solver: solver,
                ..SqpSettings::default()
            };
            let d = QpData {
                ocp: &ocp,
                lin: &lin,
                gaps: &gaps,
                u: &u,
                x: &x,
                settings: &s,
            };
            let mut qp = ClarabelQp::default();
            qp.ensure(&ocp, &s);
            let mut step = QpStep::default();
            assert_eq!(qp.solve_qp(&d, &mut step), QpOutcome::Solved, "{name}");
            steps.push((qp.last_iterations(), step));
        }
        let (it_c, sc) = &steps[0];
        let (it_f, sf) = &steps[1];
        assert!(
            *it_f > 0,
            "{name}: faer's shortcut accepted a step breaking a limit"
        );
        assert!(*it_c > 0, "{name}: clarabel's shortcut accepted it");
        // the same full QP (clarabel's eq-QP iterations, if any, aside)
        let dmax = sc
            .du
            .iter()
            .zip(&sf.du)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).amax()));
        assert!(dmax <= 1e-9, "{name}: full-QP steps differ by {dmax:e}");
        println!(
            "{name}: full QP used ({it_c} / {it_f} interior-point iterations, clarabel / faer), |Δ step| {dmax:.1e}"
        );
    }
}
