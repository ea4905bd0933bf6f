//! Stage Jacobians (RK4 through SSP/DSP dynamics and the impact map) against
//! central finite differences, over random valid states.

mod common;

use biped_model::{Phase, Vec5};
use nmpc_core::prediction::{join, PredictionWorkspace};
use nmpc_core::*;
use proptest::prelude::*;

fn check_stage(
    phase: Phase,
    impact: bool,
    substeps: usize,
    th: Vec5,
    v: Vec5,
    tau: Vec5,
) -> Result<(), TestCaseError> {
    let mut ocp = common::hold_posture(2, 1, phase);
    ocp.integrator.substeps = substeps;
    ocp.stages[0].phase = phase;
    ocp.stages[0].impact_at_start = impact;
    let m = common::model();
    let v = if phase == Phase::Dsp && !impact {
        common::project(&m, &th, &v)
    } else {
        v
    };
    let x = join(&th, &v);
    let mut ws = PredictionWorkspace::new(&ocp.model);
    let mut lin = StageLinearization::default();
    ocp.linearize_stage(&mut ws, 0, &x, &tau, &mut lin).unwrap();
    let f0 = ocp.stage(&mut ws, 0, &x, &tau).unwrap();
    prop_assert!((f0 - lin.x_next).norm() < 1e-12);
    let h = 1e-6;
    for k in 0..10 {
        let mut xp = x;
        let mut xm = x;
        xp[k] += h;
        xm[k] -= h;
        let fd = (ocp.stage(&mut ws, 0, &xp, &tau).unwrap()
            - ocp.stage(&mut ws, 0, &xm, &tau).unwrap())
            / (2.0 * h);
        let an = lin.a.column(k);
        let err = (fd - an).amax();
        // central differences: O(h²) truncation + O(eps/h) roundoff ≈ 1e-9 relative
        prop_assert!(err <= 1e-6 * (1.0 + an.amax()), "A column {k}: err {err:e}");
    }
    for k in 0..5 {
        let mut up = tau;
        let mut um = tau;
        up[k] += h;
        um[k] -= h;
        let fd = (ocp.stage(&mut ws, 0, &x, &up).unwrap()
            - ocp.stage(&mut ws, 0, &x, &um).unwrap())
            / (2.0 * h);
        let an = lin.b.column(k);
        prop_assert!((fd - an).amax() <= 1e-6 * (1.0 + an.amax()), "B column {k}");
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn ssp_stage_jacobians_match_finite_differences(
        (th, v) in test_support::state(), tau in test_support::torques(60.0)) {
        check_stage(Phase::Ssp, false, 1, th, v, tau)?;
    }

    #[test]
    fn dsp_stage_jacobians_match_finite_differences(
        (th, v) in test_support::state(), tau in test_support::torques(60.0)) {
        check_stage(Phase::Dsp, false, 2, th, v, tau)?;
    }

    #[test]
    fn impact_stage_jacobians_match_finite_differences(
        (th, v) in test_support::state(), tau in test_support::torques(60.0)) {
        check_stage(Phase::Dsp, true, 1, th, v, tau)?;
    }
}

#[test]
fn euler_stage_jacobians_match_finite_differences() {
    let (th, v) = biped_model::seed_initial_state();
    let mut ocp = common::hold_posture(2, 1, Phase::Ssp);
    ocp.integrator.method = IntegratorMethod::Euler;
    let x = join(&th, &v);
    let tau = Vec5::new(40.0, -40.0, 0.0, 1.0, 2.0);
    let mut ws = PredictionWorkspace::new(&ocp.model);
    let mut lin = StageLinearization::default();
    ocp.linearize_stage(&mut ws, 0, &x, &tau, &mut lin).unwrap();
    for k in 0..10 {
        let mut xp = x;
        let mut xm = x;
        xp[k] += 1e-6;
        xm[k] -= 1e-6;
        let fd = (ocp.stage(&mut ws, 0, &xp, &tau).unwrap()
            - ocp.stage(&mut ws, 0, &xm, &tau).unwrap())
            / 2e-6;
        assert!((fd - lin.a.column(k)).amax() < 1e-6);
    }
}
