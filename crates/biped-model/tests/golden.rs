//! Golden values of spec Section 15 (default parameters, seed initial condition).

use biped_model::*;

const TOL: f64 = 1e-6;

fn model() -> BipedModel {
    BipedModel::new(ModelParams::default()).unwrap()
}

fn close(a: f64, b: f64, what: &str) {
    // golden values are printed with 6 decimals: allow half a unit of the last digit
    assert!(
        (a - b).abs() <= 5e-7 + TOL * 0.0,
        "{what}: got {a:.9}, expected {b}"
    );
}

fn close_vec(a: &[f64], b: &[f64], what: &str) {
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        close(*x, *y, &format!("{what}[{i}]"));
    }
}

fn mat_rows(m: &Mat5) -> Vec<f64> {
    (0..5)
        .flat_map(|i| (0..5).map(move |j| m[(i, j)]))
        .collect()
}

#[test]
fn coefficients_a_and_b() {
    let m = model();
    let a = [
        3.140119, 2.649586, 1.193198, 0.339284, 0.105871, //
        2.649586, 2.368054, 1.085379, 0.308626, 0.096305, //
        1.193198, 1.085379, 1.164446, 0.0, 0.0, //
        0.339284, 0.308626, 0.0, 0.266514, 0.096305, //
        0.105871, 0.096305, 0.0, 0.096305, 0.066085,
    ];
    close_vec(&mat_rows(&m.a), &a, "a");
    // b is printed with 5 decimals
    for (k, bk) in [9.57803, 7.98068, 3.59397, 1.02194, 0.31889]
        .iter()
        .enumerate()
    {
        assert!((m.b[k] - bk).abs() <= 5e-6, "b[{k}] = {}", m.b[k]);
    }
    assert!((m.total_mass - 29.81).abs() < 1e-12);
}

#[test]
fn terms_at_seed_state() {
    let m = model();
    let (th, thd) = seed_initial_state();
    let mut data = BipedData::new(&m);
    m.compute_terms(&mut data, &th, &thd);
    let d = [
        3.140119, 2.235383, 1.192945, 0.335098, 0.094366, //
        2.235383, 2.368054, 0.927510, 0.231218, 0.048980, //
        1.192945, 0.927510, 1.164446, 0.0, 0.0, //
        0.335098, 0.231218, 0.0, 0.266514, 0.091617, //
        0.094366, 0.048980, 0.0, 0.091617, 0.066085,
    ];
    close_vec(&mat_rows(&data.d), &d, "D");
    close_vec(&mat_rows(&m.mass_matrix(&th)), &d, "mass_matrix");
    let eig = data.d.symmetric_eigenvalues();
    let mut e: Vec<f64> = eig.iter().copied().collect();
    e.sort_by(f64::total_cmp);
    close_vec(
        &e,
        &[0.029409, 0.216326, 0.490650, 0.695832, 5.573001],
        "eig(D)",
    );
    close_vec(
        data.h.as_slice(),
        &[0.100023, -1.265377, -0.011637, 0.061900, 0.017782],
        "H",
    );
    close_vec(
        m.coriolis_vector(&th, &thd).as_slice(),
        data.h.as_slice(),
        "H (standalone)",
    );
    close_vec(
        data.g.as_slice(),
        &[-1.934968, 40.661720, 0.0, -1.773593, -1.475398],
        "G",
    );
    let p = m.points(&th);
    close_vec(p.hip.as_slice(), &[-0.150013, 0.590004], "hip");
    close_vec(p.tip.as_slice(), &[-0.360021, 0.000010], "tip");
    let j = [
        0.331930, 0.258074, 0.0, 0.297236, 0.292757, -0.006837, 0.156850, 0.0, -0.053428, -0.156580,
    ];
    let jr: Vec<f64> = (0..2)
        .flat_map(|i| (0..5).map(move |k| data.j[(i, k)]))
        .collect();
    close_vec(&jr, &j, "J");
    let jt = m.tip_jacobian(&th);
    assert!((jt - data.j).norm() < 1e-15);
    close_vec(
        data.jdot_thetadot.as_slice(),
        &[0.061805, -0.002677],
        "Jdot thetadot",
    );
    close_vec(
        m.tip_jdot_thetadot(&th, &thd).as_slice(),
        data.jdot_thetadot.as_slice(),
        "Jdq",
    );
}

#[test]
fn forward_dynamics_at_seed_state() {
    let m = model();
    let (th, thd) = seed_initial_state();
    let mut data = BipedData::new(&m);
    let z = Vec5::zeros();
    let ssp = m
        .forward_dynamics(&mut data, Phase::Ssp, &th, &thd, &z)
        .unwrap();
    close_vec(
        ssp.as_slice(),
        &[34.973103, -52.976446, 6.377995, 8.592880, -0.531603],
        "SSP θ̈",
    );
    let dsp = m
        .forward_dynamics(&mut data, Phase::Dsp, &th, &thd, &z)
        .unwrap();
    close_vec(
        dsp.as_slice(),
        &[24.840604, -36.073218, 3.294643, 60.320409, -57.819309],
        "DSP θ̈",
    );
    close_vec(data.lambda.as_slice(), &[44.435449, 77.811345], "λ");
}

#[test]
fn dsp_closed_form_agrees_with_kkt() {
    // λ = −(J D⁻¹ Jᵀ)⁻¹ [J̇θ̇ + J D⁻¹ (T − N)], θ̈ = D⁻¹ (T − N + Jᵀ λ)
    let m = model();
    let (th, thd) = seed_initial_state();
    let t = Vec5::new(10.0, -5.0, 3.0, 1.0, -2.0);
    let d = m.mass_matrix(&th);
    let dinv = d.try_inverse().unwrap();
    let j = m.tip_jacobian(&th);
    let n = m.coriolis_vector(&th, &thd) + m.gravity_vector(&th);
    let w = j * dinv * j.transpose();
    let lam = -w.try_inverse().unwrap() * (m.tip_jdot_thetadot(&th, &thd) + j * dinv * (t - n));
    let acc = dinv * (t - n + j.transpose() * lam);
    let mut data = BipedData::new(&m);
    let acc2 = m
        .forward_dynamics(&mut data, Phase::Dsp, &th, &thd, &t)
        .unwrap();
    assert!((acc - acc2).norm() < 1e-10);
    assert!((lam - data.lambda).norm() < 1e-9);
}

#[test]
fn impact_and_switch_at_seed_state() {
    let m = model();
    let (th, thd) = seed_initial_state();
    let mut data = BipedData::new(&m);
    let imp = m.impact(&mut data, &th, &thd).unwrap();
    close_vec(
        imp.thetadot_plus.as_slice(),
        &[1.046354, -0.187592, 0.005223, -1.168090, 0.164968],
        "θ̇⁺",
    );
    close_vec(imp.impulse.as_slice(), &[-0.075243, -0.123634], "Λ");
    assert!((m.tip_jacobian(&th) * imp.thetadot_plus).norm() < 1e-12);
    let sw = switch_vector(&imp.thetadot_plus);
    close_vec(
        sw.as_slice(),
        &[-0.164968, 1.168090, 0.005223, 0.187592, -1.046354],
        "T_switch θ̇⁺",
    );
    assert!((t_switch() * imp.thetadot_plus - sw).norm() < 1e-15);
}

#[test]
fn relative_angle_map_and_actuation() {
    let (th, _) = seed_initial_state();
    let q = relative_angles(&th);
    assert!((r_matrix() * th - q).norm() < 1e-15);
    assert!((r_inverse() * q - th).norm() < 1e-15);
    assert!((r_matrix() * r_inverse() - Mat5::identity()).norm() < 1e-15);
    let tau = Vec5::new(1.0, 2.0, 3.0, 4.0, 5.0);
    let t = actuator_to_generalized(&tau);
    assert!((r_matrix().transpose() * tau - t).norm() < 1e-15);
    assert!((generalized_to_actuator(&t) - tau).norm() < 1e-12);
    // virtual work: τ·q̇ = T·θ̇
    let thd = Vec5::new(0.3, -0.2, 0.1, 0.5, -0.7);
    assert!((tau.dot(&(r_matrix() * thd)) - t.dot(&thd)).abs() < 1e-12);
}

#[test]
fn static_holding_torques_match_spec_section_16() {
    // "Static holding torques at the initial posture in SSP are about (42, −44, −3, −3, 1.5) N m"
    let m = model();
    let (th, _) = seed_initial_state();
    let tau = generalized_to_actuator(&m.gravity_vector(&th));
    let expect = [42.0, -44.0, -3.0, -3.0, 1.5];
    for k in 0..5 {
        assert!((tau[k] - expect[k]).abs() < 1.0, "τ[{k}] = {}", tau[k]);
    }
}

#[test]
fn dsp_min_norm_inverse_dynamics_is_consistent_and_minimal() {
    let m = model();
    let (th, thd) = seed_initial_state();
    let mut data = BipedData::new(&m);
    // a consistent DSP acceleration: forward dynamics under some torque
    let t0 = Vec5::new(30.0, 20.0, -5.0, 4.0, -1.0);
    let acc = m
        .forward_dynamics(&mut data, Phase::Dsp, &th, &thd, &t0)
        .unwrap();
    let (tau, lam) = m.inverse_dynamics_dsp_min_norm(&th, &thd, &acc);
    // the min-norm torque reproduces the same motion
    let acc2 = m
        .forward_dynamics(
            &mut data,
            Phase::Dsp,
            &th,
            &thd,
            &actuator_to_generalized(&tau),
        )
        .unwrap();
    assert!((acc - acc2).norm() < 1e-8, "{acc} vs {acc2}");
    let lhs = actuator_to_generalized(&tau) + m.tip_jacobian(&th).transpose() * lam;
    assert!((lhs - m.inverse_dynamics_ssp(&th, &thd, &acc)).norm() < 1e-9);
    // and it is no larger than the torque that produced the motion
    assert!(tau.norm() <= generalized_to_actuator(&t0).norm() + 1e-9);
}
