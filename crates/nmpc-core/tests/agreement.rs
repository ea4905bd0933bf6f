//! Agreement of the backends on problems the controller really faced.
//!
//! The fixtures in `tests/fixtures/` are [`OcpInstance`]s of the closed-loop
//! paper run (`scenarios/paper.ron`: Np = 20, Nc = 10, dt = 10 ms, RK4, sqp
//! converged with `max_iter: 10` in the loop, NDO on), written by
//! `cargo xtask ocp` (schema: docs/ocp-schema.md). From the workspace root:
//!
//! ```text
//! F=crates/nmpc-core/tests/fixtures
//! cargo xtask ocp --at 0      --out $F/tick_0000_dsp_start.json              # first tick, DSP → SSP in the horizon
//! cargo xtask ocp --at 0.5    --out $F/tick_0500_ssp_mid.json                # single support, mid-step
//! cargo xtask ocp --at 0.9    --out $F/tick_0900_touchdown_in_horizon.json   # impact_at_start at stage 8
//! cargo xtask ocp --at 0.98   --out $F/tick_0980_touchdown_due.json          # planned touchdown due, not yet happened
//! cargo xtask ocp --at 1.0177 --out $F/tick_1018_after_impact.json           # event-triggered tick at the touchdown
//! cargo xtask ocp --at 1.1    --out $F/tick_1108_dsp_liftoff_in_horizon.json # DSP, lift-off at stage 15
//! jq '.limits.tau_min[1] = -28.0' $F/tick_0500_ssp_mid.json > $F/tick_0500_tau_limit.json
//! cargo xtask ocp --at 0.05 --out /tmp/k.json && jq '.limits.q_min[4] = 0.215' /tmp/k.json > $F/tick_0050_knee_limit.json
//! ```
//!
//! At t = 0.98 s the planned touchdown is due but the foot lands 38 ms late:
//! a due touchdown is not predicted (the reference pushes the swing foot
//! down), so the horizon is all single support in the old labels while the
//! previous tick's plan was relabelled for the new step. It is the hardest
//! tick found: the closed-loop controller (warm, `max_iter` 10) stops there at
//! `max_iterations` with cost 0.132; from a cold start the default settings
//! converge in 9 iterations to 0.0528, and SLSQP agrees.
//!
//! No limit is active anywhere in the paper run (the smallest margin is
//! 0.155 rad, swing knee, t ≈ 0.09 s), so the last two fixtures have a
//! *tightened* limit, edited into the file: the stance-knee torque
//! `tau_min[1]` = −28 N m (the unconstrained optimum goes to −29.9 N m) and
//! the swing-knee angle `q_min[4]` = 0.215 rad (the unconstrained prediction
//! dips to 0.207 rad at node 4). The tests check that these are active.
//!
//! Always built: `sqp` (default settings) converges on every fixture with
//! KKT residual ≤ `tol_dual`, violation ≤ `tol_primal`, and the limits hold on
//! a fresh single-shooting rollout of its torques. With the `slsqp` feature:
//! NLopt's SLSQP reaches the same optimum: cost within 1e-4 relative,
//! torques within `SLSQP_TAU_TOL`, violation ≤ 1e-6.

mod common;
use biped_model::{relative_angles, Phase};
use common::max_gap;
use nmpc_core::prediction::{split, PredictionWorkspace};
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

fn load_instance(name: &str) -> OcpInstance {
    let path = format!("{}/tests/fixtures/{name}.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn load(name: &str) -> Ocp {
    Ocp::from_instance(&load_instance(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// States of a fresh single-shooting rollout of `u`.
fn rollout(ocp: &Ocp, u: &[Vec5]) -> Vec<Vec10> {
    let mut ws = PredictionWorkspace::new(&ocp.model);
    let mut xs = vec![Vec10::zeros(); ocp.np()];
    ocp.rollout(&mut ws, u, &mut xs).expect("rollout");
    xs
}

/// Smallest margin of every limit, `(q lower, q upper, τ lower, τ upper)` per
/// component, over all nodes / inputs (negative = violated).
fn margins(ocp: &Ocp, u: &[Vec5], xs: &[Vec10]) -> [[f64; 5]; 4] {
    let mut m = [[f64::INFINITY; 5]; 4];
    for x in xs {
        let q = relative_angles(&split(x).0);
        for k in 0..5 {
            m[0][k] = m[0][k].min(q[k] - ocp.q_min[k]);
            m[1][k] = m[1][k].min(ocp.q_max[k] - q[k]);
        }
    }
    for ui in u {
        for k in 0..5 {
            m[2][k] = m[2][k].min(ui[k] - ocp.tau_min[k]);
            m[3][k] = m[3][k].min(ocp.tau_max[k] - ui[k]);
        }
    }
    m
}

fn solve_sqp(ocp: &Ocp) -> (SolveReport, Iterate, SqpSettings) {
    let s = SqpSettings::default();
    let mut b = SqpBackend::new(s.clone());
    let mut it = Iterate::default();
    let r = b.solve(ocp, &mut it).expect("sqp solve");
    (r, it, s)
}

#[test]
fn fixtures_are_the_ticks_they_claim_to_be() {
    let impacts = |o: &Ocp| -> Vec<usize> {
        (0..o.np())
            .filter(|&j| o.stages[j].impact_at_start)
            .collect()
    };
    let phases = |o: &Ocp| -> String {
        o.stages
            .iter()
            .map(|s| if s.phase == Phase::Ssp { 'S' } else { 'D' })
            .collect()
    };
    for name in FIXTURES {
        let inst = load_instance(name);
        let o = load(name);
        assert_eq!((o.np(), o.nc()), (20, 10), "{name}");
        assert!(inst.initial_guess.is_none(), "{name}");
        // a fixture is stable under a serialization round trip
        assert_eq!(o.to_instance(None), inst, "{name}");
    }
    let o = load("tick_0000_dsp_start");
    assert_eq!(o.t0, 0.0);
    assert!(phases(&o).starts_with("DD") && phases(&o).ends_with('S'));
    let o = load("tick_0500_ssp_mid");
    assert_eq!(phases(&o), "S".repeat(20));
    assert!(impacts(&o).is_empty());
    let o = load("tick_0900_touchdown_in_horizon");
    assert_eq!(impacts(&o), vec![8]);
    assert!(phases(&o).starts_with("SSSSSSSS") && phases(&o).ends_with('D'));
    let o = load("tick_0980_touchdown_due");
    assert_eq!(phases(&o), "S".repeat(20));
    assert!(impacts(&o).is_empty());
    let o = load("tick_1018_after_impact");
    assert_eq!(phases(&o), "D".repeat(20));
    let o = load("tick_1108_dsp_liftoff_in_horizon");
    assert!(phases(&o).starts_with('D') && phases(&o).ends_with('S'));
    assert!(impacts(&o).is_empty());
    // the tightened fixtures differ from the run's limits in one bound only
    let o = load("tick_0500_tau_limit");
    assert_eq!(o.tau_min[1], -28.0);
    let o = load("tick_0050_knee_limit");
    assert_eq!(o.q_min[4], 0.215);
}

#[test]
fn sqp_converges_on_every_fixture() {
    for name in FIXTURES {
        let ocp = load(name);
        let (r, it, s) = solve_sqp(&ocp);
        assert_eq!(r.status, SolveStatus::Converged, "{name}: {r:?}");
        assert!(
            r.kkt_residual <= s.tol_dual,
            "{name}: kkt {:e}",
            r.kkt_residual
        );
        assert!(
            r.max_violation <= s.tol_primal,
            "{name}: violation {:e} {:?}",
            r.max_violation,
            r.worst_violations
        );
        // the limits hold on a single-shooting rollout of the torques, and
        // the multiple-shooting states are that rollout
        let xs = rollout(&ocp, &it.u);
        let m = margins(&ocp, &it.u, &xs);
        let worst = m.iter().flatten().copied().fold(f64::INFINITY, f64::min);
        assert!(worst >= -s.tol_primal, "{name}: a limit is violated: {m:?}");
        let c = ocp.cost(&it.u, &xs);
        assert!(
            (c - r.cost).abs() <= 1e-8 * r.cost,
            "{name}: cost {} vs rollout {c}",
            r.cost
        );
        let dx = max_gap(&it.x, &xs);
        assert!(
            dx <= 1e-6,
            "{name}: states differ from the rollout by {dx:e}"
        );
    }
}

#[test]
fn tightened_limits_are_active() {
    // torque: the stance-knee torque sits on its tightened lower bound
    let ocp = load("tick_0500_tau_limit");
    let (r, it, _) = solve_sqp(&ocp);
    assert_eq!(r.status, SolveStatus::Converged);
    let m = margins(&ocp, &it.u, &rollout(&ocp, &it.u));
    assert!(m[2][1].abs() <= 1e-6, "tau2 lower margin {:e}", m[2][1]);
    let free = load("tick_0500_ssp_mid");
    let (rf, itf, _) = solve_sqp(&free);
    assert!(
        itf.u[0][1] < -28.0 - 1.0,
        "untightened tau2 {}",
        itf.u[0][1]
    );
    assert!(r.cost > rf.cost * (1.0 + 1e-3), "{} vs {}", r.cost, rf.cost);

    // joint: the swing-knee angle touches its tightened lower bound
    let ocp = load("tick_0050_knee_limit");
    let (r, it, _) = solve_sqp(&ocp);
    assert_eq!(r.status, SolveStatus::Converged);
    let xs = rollout(&ocp, &it.u);
    let m = margins(&ocp, &it.u, &xs);
    assert!(m[0][4].abs() <= 1e-6, "q4 lower margin {:e}", m[0][4]);
    let mut free = ocp.clone();
    free.q_min[4] = Limits::spec_defaults().q_min[4];
    let (rf, itf, _) = solve_sqp(&free);
    let mf = margins(&free, &itf.u, &rollout(&free, &itf.u));
    assert!(
        mf[0][4] + free.q_min[4] < 0.215 - 1e-3,
        "untightened q4 min {}",
        mf[0][4] + free.q_min[4]
    );
    assert!(r.cost > rf.cost * (1.0 + 1e-3), "{} vs {}", r.cost, rf.cost);
}

/// Largest |Δτ| [N m] between the sqp and slsqp solutions that the test
/// accepts. Measured (both from a cold start, default settings): at most
/// 3.3e-4 N m (DSP with lift-off in the horizon), 0.4–2.2e-4 N m elsewhere,
/// with relative cost differences of 2e-10 to 7e-9. W1 = 1e-3 I is small next
/// to W2 = 100 I but the problem is not flat: even in DSP, where the torque
/// split is fixed by W1 alone, the two optima agree to 1e-4 N m. The
/// tolerance is six times the worst measured difference.
#[cfg(feature = "slsqp")]
const SLSQP_TAU_TOL: f64 = 2e-3;

#[cfg(feature = "slsqp")]
#[test]
fn slsqp_reaches_the_same_optimum() {
    let mut report = String::new();
    for name in FIXTURES {
        let ocp = load(name);
        let (rs, its, _) = solve_sqp(&ocp);
        assert_eq!(rs.status, SolveStatus::Converged, "{name}");
        // the evaluation cap, not the machine's load, ends the solve
        let mut nl = BackendSettings::Slsqp(SlsqpSettings {
            time_limit: 600.0,
            ..SlsqpSettings::default()
        })
        .build()
        .unwrap();
        let mut itn = Iterate::default();
        let rn = nl.solve(&ocp, &mut itn).unwrap();
        let rel = (rs.cost - rn.cost).abs() / rs.cost.abs();
        let dtau = max_gap(&its.u, &itn.u);
        report += &format!(
            "{name}: slsqp {} cost rel diff {rel:.2e}, max |dtau| {dtau:.3e} N m, violation {:.1e}\n",
            rn.status.as_str(),
            rn.max_violation
        );
        eprint!("{}", report.lines().last().unwrap_or_default());
        eprintln!();
        assert_eq!(rn.status, SolveStatus::Converged, "{name}: {rn:?}");
        assert!(
            rel <= 1e-4,
            "{name}: cost sqp {} slsqp {}",
            rs.cost,
            rn.cost
        );
        assert!(rn.max_violation <= 1e-6, "{name}: {rn:?}");
        assert!(dtau <= SLSQP_TAU_TOL, "{report}");
    }
}

/// The `riccati` backend on the same fixtures: the same optimum as `sqp`
/// (cost within 1e-6 relative, torques within `RICCATI_TAU_TOL`), including
/// the active torque and joint limits, DSP, and touchdowns in the horizon.
const RICCATI_TAU_TOL: f64 = 1e-4;

#[test]
fn riccati_reaches_the_same_optimum_as_sqp() {
    for name in FIXTURES {
        let ocp = load(name);
        let (rs, its, s) = solve_sqp(&ocp);
        let mut b = RiccatiBackend::new(s.clone());
        let mut it = Iterate::default();
        let rr = b.solve(&ocp, &mut it).expect("riccati solve");
        assert_eq!(rs.status, SolveStatus::Converged, "{name}: sqp {rs:?}");
        assert_eq!(rr.status, SolveStatus::Converged, "{name}: riccati {rr:?}");
        let rel = (rs.cost - rr.cost).abs() / rs.cost.abs().max(1e-12);
        assert!(
            rel <= 1e-6,
            "{name}: cost sqp {} riccati {} (rel {rel:e})",
            rs.cost,
            rr.cost
        );
        assert!(
            rr.kkt_residual <= s.tol_dual,
            "{name}: kkt {}",
            rr.kkt_residual
        );
        assert!(
            rr.max_violation <= s.tol_primal,
            "{name}: violation {}",
            rr.max_violation
        );
        let dtau = max_gap(&its.u, &it.u);
        assert!(
            dtau <= RICCATI_TAU_TOL,
            "{name}: torques differ by {dtau:e} N m"
        );
        // the limits hold on a fresh single-shooting rollout of its torques
        let xs = rollout(&ocp, &it.u);
        for m in margins(&ocp, &it.u, &xs) {
            for v in m {
                assert!(v >= -1e-6, "{name}: a limit is violated by {v:e}");
            }
        }
    }
}
