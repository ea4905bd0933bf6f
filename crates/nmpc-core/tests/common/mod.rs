//! Shared builders of test problems.
#![allow(dead_code, missing_docs)]

use biped_model::{
    generalized_to_actuator, seed_initial_state, BipedModel, ModelParams, Phase, Vec5,
};
use nmpc_core::prediction::join;
use nmpc_core::*;

pub fn model() -> BipedModel {
    BipedModel::new(ModelParams::default()).unwrap()
}

/// The paper's problem (`NmpcSettings::paper`) at `(np, nc)` with `solver`.
pub fn settings(np: usize, nc: usize, solver: BackendSettings) -> NmpcSettings {
    NmpcSettings::paper(np, nc, solver)
}

pub fn sqp_converged() -> SqpSettings {
    SqpSettings {
        tol_primal: 1e-8,
        tol_dual: 1e-7,
        tol_compl: 1e-7,
        max_iter: 50,
        ..SqpSettings::default()
    }
}

/// Hold the seed posture in SSP from a perturbed state.
pub fn hold_posture(np: usize, nc: usize, phase: Phase) -> Ocp {
    let m = model();
    let (th, _) = seed_initial_state();
    let mut ocp = Ocp::from_settings(
        m.clone(),
        &settings(np, nc, BackendSettings::Sqp(sqp_converged())),
    );
    let th0 = th + Vec5::new(0.02, -0.03, 0.01, 0.02, -0.01);
    let v0 = Vec5::new(0.1, -0.2, 0.05, 0.3, -0.1);
    let v0 = if phase == Phase::Dsp {
        project(&m, &th0, &v0)
    } else {
        v0
    };
    ocp.x0 = join(&th0, &v0);
    for s in ocp.stages.iter_mut() {
        s.phase = phase;
        s.theta_ref = th;
    }
    let g = generalized_to_actuator(&m.gravity_vector(&th));
    let g = if phase == Phase::Dsp {
        m.inverse_dynamics_dsp_min_norm(&th, &Vec5::zeros(), &Vec5::zeros())
            .0
    } else {
        g
    };
    for t in ocp.tau_ref.iter_mut() {
        *t = g;
    }
    ocp
}

/// Euclidean projection of θ̇ onto J θ̇ = 0.
pub fn project(m: &BipedModel, th: &Vec5, v: &Vec5) -> Vec5 {
    let j = m.tip_jacobian(th);
    let w = (j * j.transpose()).try_inverse().unwrap();
    v - j.transpose() * (w * (j * v))
}

/// A horizon with a scheduled touchdown at node `k`: SSP before, DSP after.
pub fn across_touchdown(np: usize, nc: usize, k: usize) -> Ocp {
    let mut ocp = hold_posture(np, nc, Phase::Ssp);
    let (th, _) = seed_initial_state();
    let th_new = biped_model::switch_vector(&th);
    let m = model();
    let (tau_dsp, _) = m.inverse_dynamics_dsp_min_norm(&th_new, &Vec5::zeros(), &Vec5::zeros());
    for j in 0..np {
        if j >= k {
            ocp.stages[j].phase = Phase::Dsp;
            ocp.stages[j].impact_at_start = j == k;
        }
        // the node at the end of stage j is in the new labels once the
        // impact (at the start of stage k) has happened; node k itself is pre-impact
        ocp.stages[j].theta_ref = if j >= k { th_new } else { th };
        if j < nc && j >= k {
            ocp.tau_ref[j] = tau_dsp;
        }
    }
    // give the swing leg a downward velocity so the impact is non-trivial
    let (th0, mut v0) = nmpc_core::prediction::split(&ocp.x0);
    v0[3] -= 0.5;
    ocp.x0 = join(&th0, &v0);
    ocp
}

/// The largest entry of `a_k − b_k` over two sequences of vectors (torques,
/// states, directions): how far two solutions are apart.
pub fn max_gap<const N: usize>(
    a: &[nalgebra::SVector<f64, N>],
    b: &[nalgebra::SVector<f64, N>],
) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).amax())
        .fold(0.0, f64::max)
}
