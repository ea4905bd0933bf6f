//! The integrator's tableau and the implicit friction stage.

use super::friction::Friction;
use super::{ARS_AE, ARS_AI, ARS_C};
use crate::scenario::{FrictionKind, FrictionSettings};
use biped_model::{BipedModel, Mat25, ModelParams, Vec5};

/// ARS(4,4,3) has order 3: the order conditions of each tableau and the
/// coupling conditions between them up to order 3 (a wrong coefficient
/// breaks one of them).
#[test]
fn ars443_satisfies_the_order_conditions_up_to_three() {
    let tab = [ARS_AE, ARS_AI];
    let c = |a: &[[f64; 5]; 5]| -> [f64; 5] { std::array::from_fn(|i| a[i].iter().sum()) };
    let b = |a: &[[f64; 5]; 5]| a[4];
    for a in &tab {
        let ci = c(a);
        for i in 0..5 {
            assert!((ci[i] - ARS_C[i]).abs() < 1e-15, "c[{i}]");
        }
    }
    for p in &tab {
        let bp = b(p);
        assert!((bp.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        for q in &tab {
            let cq = c(q);
            let o2: f64 = (0..5).map(|i| bp[i] * cq[i]).sum();
            assert!((o2 - 0.5).abs() < 1e-14, "order 2: {o2}");
            for r in &tab {
                let cr = c(r);
                let o3a: f64 = (0..5).map(|i| bp[i] * cq[i] * cr[i]).sum();
                let o3b: f64 = (0..5)
                    .flat_map(|i| (0..5).map(move |j| (i, j)))
                    .map(|(i, j)| bp[i] * q[i][j] * cr[j])
                    .sum();
                assert!((o3a - 1.0 / 3.0).abs() < 1e-14, "order 3a: {o3a}");
                assert!((o3b - 1.0 / 6.0).abs() < 1e-14, "order 3b: {o3b}");
            }
        }
    }
}

fn seed_friction(kind: FrictionKind) -> Friction {
    Friction::new(FrictionSettings {
        kind,
        coulomb: 5.0,
        viscous: 0.6,
        smoothing: 0.01,
        level: 1.0,
    })
}

fn model() -> BipedModel {
    let text = include_str!("../../../../scenarios/paper.ron");
    let sc = crate::Scenario::from_ron(text, "paper.ron").unwrap();
    let p: ModelParams = sc.model;
    BipedModel::new(p).unwrap()
}

/// The stage's rates satisfy `D (v − v*) + k Sᵀ f(S v) = Jᵀ ν` and
/// `J (v − v*) = 0` (checked independently of the solver: the residual is
/// orthogonal to the constraint's null space), in both supports and for both
/// friction kinds, from predictions that slip, stick and cross zero.
#[test]
fn the_implicit_stage_solves_its_equation() {
    let m = model();
    let (th, _) = biped_model::seed_initial_state();
    let d = m.mass_matrix(&th);
    let j: Mat25 = m.tip_jacobian(&th);
    let k = 0.5e-3;
    let preds = [
        Vec5::new(0.8, -0.3, 0.004, -1.1, 0.02),
        Vec5::new(-0.01, 0.0, 0.0, 0.015, -0.003),
        Vec5::new(0.05, 0.3, -0.05, 0.2, 2.0),
    ];
    for kind in [FrictionKind::Absolute, FrictionKind::Relative] {
        let fr = seed_friction(kind);
        for pred in &preds {
            for jac in [None, Some(&j)] {
                let (v, it) = fr.implicit_stage(&d, jac, pred, k, &Vec5::zeros()).unwrap();
                assert!(it >= 1);
                // residual r = D (v − v*) − k T_f(v) (T_f = generalized force)
                let r = d * (v - pred) - fr.generalized(&v) * k;
                match jac {
                    None => assert!(r.amax() < 1e-10, "{kind:?}: residual {r:?}"),
                    Some(j) => {
                        assert!((j * (v - pred)).amax() < 1e-12);
                        // r = Jᵀ ν: its part orthogonal to range(Jᵀ) vanishes
                        let jt = j.transpose();
                        let nu = (j * jt).try_inverse().unwrap() * (j * r);
                        assert!((r - jt * nu).amax() < 1e-10, "{kind:?}: {r:?}");
                    }
                }
            }
        }
    }
}

/// L-stability where it matters: the swing shank (`(D⁻¹)₅₅` ≈ 30, the
/// stiffest friction mode) held by the smoothed friction ("stick") lands
/// on the slow manifold instead of ringing: the stage from a prediction 3ε
/// off zero ends within ε of zero on the same side, where an explicit
/// (Euler) stage overshoots to the other side, and a start guess does not
/// change the answer.
#[test]
fn a_sticking_rate_settles_in_one_stage_and_the_start_does_not_matter() {
    let m = model();
    let (th, _) = biped_model::seed_initial_state();
    let d = m.mass_matrix(&th);
    let fr = seed_friction(FrictionKind::Absolute);
    let pred = Vec5::new(0.0, 0.0, 0.0, 0.0, 0.03);
    let (v, _) = fr
        .implicit_stage(&d, None, &pred, 0.5e-3, &Vec5::zeros())
        .unwrap();
    assert!(v[4].abs() < 0.01 && v[4] > 0.0, "shank rate {}", v[4]);
    let explicit = pred + d.try_inverse().unwrap() * fr.generalized(&pred) * 0.5e-3;
    // measured: −0.04 rad/s
    assert!(explicit[4] < -0.01, "explicit {}", explicit[4]);
    let guess = Vec5::new(0.01, -0.02, -0.05, 0.0, 0.03);
    let (w, _) = fr.implicit_stage(&d, None, &pred, 0.5e-3, &guess).unwrap();
    assert!((v - w).amax() < 1e-12, "{v:?} vs {w:?}");
}

/// `level` scales both coefficients: friction at level 2 on (5, 0.6) is
/// friction at level 1 on (10, 1.2), in the force law and in the implicit
/// stage; level 0 is no friction.
#[test]
fn the_friction_level_scales_coulomb_and_viscous_together() {
    let with = |coulomb: f64, viscous: f64, level: f64| {
        Friction::new(FrictionSettings {
            kind: FrictionKind::Absolute,
            coulomb,
            viscous,
            smoothing: 0.01,
            level,
        })
    };
    let (a, b) = (with(5.0, 0.6, 2.0), with(10.0, 1.2, 1.0));
    let v = Vec5::new(0.8, -0.3, 0.004, -1.1, 0.02);
    assert_eq!(a.generalized(&v), b.generalized(&v));
    assert_ne!(a.generalized(&v), with(5.0, 0.6, 1.0).generalized(&v));
    let m = model();
    let (th, _) = biped_model::seed_initial_state();
    let d = m.mass_matrix(&th);
    let sa = a
        .implicit_stage(&d, None, &v, 0.5e-3, &Vec5::zeros())
        .unwrap();
    let sb = b
        .implicit_stage(&d, None, &v, 0.5e-3, &Vec5::zeros())
        .unwrap();
    assert_eq!(sa.0, sb.0);
    assert!(with(5.0, 0.6, 0.0).is_none());
}
