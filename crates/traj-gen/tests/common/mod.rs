//! Shared helpers of the traj-gen integration tests.
#![allow(dead_code)]

use biped_model::{BipedModel, ModelParams, Vec2, Vec5, SIGMA};
use test_support::GaitNumbers;
use traj_gen::{GaitParams, RefSample};

pub fn model() -> BipedModel {
    BipedModel::new(ModelParams::default()).unwrap()
}

pub fn gait_from(n: &GaitNumbers) -> GaitParams {
    GaitParams {
        step_length: n.step_length,
        step_period: n.step_period,
        dsp_fraction: n.dsp_fraction,
        hip_height: n.hip_height,
        hip_height_amplitude: n.hip_height_amplitude,
        hip_offset: n.hip_offset,
        clearance: n.clearance,
        trunk_angle: n.trunk_angle,
        steps: n.steps,
    }
}

/// The 0.6 m/s gait of the scenarios (scenarios/gait-0.6.ron).
pub fn gait_06() -> GaitParams {
    GaitParams {
        step_length: 0.42,
        step_period: 0.7,
        dsp_fraction: 0.2,
        hip_height: 0.56,
        hip_height_amplitude: 0.0,
        hip_offset: -0.252,
        clearance: 0.04,
        trunk_angle: 0.0,
        steps: 10,
    }
}

/// The 1.0 m/s gait of the scenarios (scenarios/gait-1.0.ron).
pub fn gait_10() -> GaitParams {
    GaitParams {
        step_length: 0.45,
        step_period: 0.45,
        dsp_fraction: 0.2,
        hip_height: 0.55,
        hip_height_amplitude: 0.0,
        hip_offset: -0.27,
        clearance: 0.04,
        trunk_angle: 0.0,
        steps: 10,
    }
}

/// Velocity and acceleration of the chain point after links `ks` (relative
/// to the stance foot), computed from the joint state by forward kinematics.
fn chain_rates(m: &BipedModel, ks: &[usize], th: &Vec5, thd: &Vec5, thdd: &Vec5) -> (Vec2, Vec2) {
    let mut v = Vec2::zeros();
    let mut a = Vec2::zeros();
    for &k in ks {
        let (s, c) = th[k].sin_cos();
        let ud = Vec2::new(c, -SIGMA[k] * s);
        let udd = Vec2::new(-s, -SIGMA[k] * c);
        v += ud * (m.l[k] * thd[k]);
        a += ud * (m.l[k] * thdd[k]) + udd * (m.l[k] * thd[k] * thd[k]);
    }
    (v, a)
}

/// World hip velocity and acceleration implied by a sample's joint state.
pub fn hip_rates(m: &BipedModel, s: &RefSample) -> (Vec2, Vec2) {
    chain_rates(m, &[0, 1], &s.theta, &s.thetadot, &s.thetaddot)
}

/// World tip velocity and acceleration implied by a sample's joint state.
pub fn tip_rates(m: &BipedModel, s: &RefSample) -> (Vec2, Vec2) {
    chain_rates(m, &[0, 1, 3, 4], &s.theta, &s.thetadot, &s.thetaddot)
}

pub fn amax(v: &Vec5) -> f64 {
    v.amax()
}
