//! Contact-force constraints (normal force, friction cone, centre of
//! pressure) in the OCP: the forces' analytic derivatives against finite
//! differences, the centre-of-pressure sign on a statically leaning robot,
//! and the solved problem with active contact rows, hard and soft, for every
//! backend that supports them.

mod common;
use biped_model::{generalized_to_actuator, BipedData, BipedModel, ModelParams, Phase, Vec5};
use common::max_gap;
use nmpc_core::ocp::contact::{contact_forces, ContactLinearization, SLOT_INFO};
use nmpc_core::prediction::{join, PredictionWorkspace};
use nmpc_core::*;

fn model() -> BipedModel {
    BipedModel::new(ModelParams::default()).unwrap()
}

fn load(name: &str) -> Ocp {
    let path = format!("{}/tests/fixtures/{name}.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let inst: OcpInstance = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
    Ocp::from_instance(&inst).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// A deterministic pseudo-random state near the gait's postures (LCG).
fn state(seed: u64) -> (Vec10, Vec5) {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut next = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let th = Vec5::new(0.1, -0.4, 0.05, -0.2, -0.5) + Vec5::from_fn(|_, _| 0.15 * next());
    let thd = Vec5::from_fn(|_, _| 0.8 * next());
    let tau = Vec5::from_fn(|_, _| 30.0 * next());
    (join(&th, &thd), tau)
}

#[test]
fn force_derivatives_match_finite_differences() {
    let m = model();
    let mut data = BipedData::new(&m);
    for phase in [Phase::Ssp, Phase::Dsp] {
        for seed in 0..4 {
            let (x, tau) = state(seed);
            let f = contact_forces(&m, &mut data, phase, &x, &tau, true).unwrap();
            let val = |x: &Vec10, t: &Vec5, d: &mut BipedData| {
                let f = contact_forces(&m, d, phase, x, t, false).unwrap();
                nalgebra::Vector4::new(f.stance[0], f.stance[1], f.rear[0], f.rear[1])
            };
            let h = 1e-6;
            for k in 0..10 {
                let (mut xp, mut xm) = (x, x);
                xp[k] += h;
                xm[k] -= h;
                let fd = (val(&xp, &tau, &mut data) - val(&xm, &tau, &mut data)) / (2.0 * h);
                let err = (fd - f.d_x.column(k)).amax();
                assert!(err < 1e-5 * (1.0 + fd.amax()), "{phase:?} x{k}: {err:e}");
            }
            for k in 0..5 {
                let (mut tp, mut tm) = (tau, tau);
                tp[k] += h;
                tm[k] -= h;
                let fd = (val(&x, &tp, &mut data) - val(&x, &tm, &mut data)) / (2.0 * h);
                let err = (fd - f.d_tau.column(k)).amax();
                assert!(err < 1e-6 * (1.0 + fd.amax()), "{phase:?} tau{k}: {err:e}");
            }
        }
    }
}

/// An OCP of the fixture with every contact group on.
fn with_all_groups(ocp: &Ocp, soft: Softness) -> Ocp {
    let mut o = ocp.clone();
    o.contact = ContactConstraints::all(20.0, 0.6, 0.05, 0.12, soft);
    o
}

#[test]
fn stage_rows_match_finite_differences_through_the_impact_map() {
    // (and the stage linearization's rows are those of `contact_rows`)
    // the touchdown fixture has an impact stage in the horizon
    let ocp = with_all_groups(&load("tick_0900_touchdown_in_horizon"), Softness::Hard);
    let j = ocp
        .stages
        .iter()
        .position(|s| s.impact_at_start)
        .expect("an impact stage");
    let mut ws = PredictionWorkspace::new(&ocp.model);
    let mut xs = vec![Vec10::zeros(); ocp.np()];
    let u = ocp.tau_ref.clone();
    ocp.rollout(&mut ws, &u, &mut xs).unwrap();
    for jj in [0, j, j + 1] {
        let x = if jj == 0 { ocp.x0 } else { xs[jj - 1] };
        let uu = u[ocp.input_index(jj)];
        let mut lin = ContactLinearization::default();
        ocp.contact_rows(&mut ws, jj, &x, &uu, true, &mut lin)
            .unwrap();
        // the stage's linearization takes its rows from the integrator's
        // first model evaluation: the same rows, bit for bit
        let mut st = StageLinearization::default();
        ocp.linearize_stage(&mut ws, jj, &x, &uu, &mut st).unwrap();
        assert_eq!(st.contact, lin, "stage {jj}: rows of the linearization");
        assert_rows_in_force_basis(&lin, jj);
        let mut v = ContactLinearization::default();
        let mut g = |x: &Vec10, u: &Vec5| {
            ocp.contact_rows(&mut ws, jj, x, u, false, &mut v).unwrap();
            v.g
        };
        let h = 1e-6;
        for k in 0..10 {
            let (mut xp, mut xm) = (x, x);
            xp[k] += h;
            xm[k] -= h;
            let fd = (g(&xp, &uu) - g(&xm, &uu)) / (2.0 * h);
            let err = (fd - lin.gx.column(k)).amax();
            assert!(err < 1e-4 * (1.0 + fd.amax()), "stage {jj} x{k}: {err:e}");
        }
        for k in 0..5 {
            let (mut up, mut um) = (uu, uu);
            up[k] += h;
            um[k] -= h;
            let fd = (g(&x, &up) - g(&x, &um)) / (2.0 * h);
            let err = (fd - lin.gu.column(k)).amax();
            assert!(err < 1e-5 * (1.0 + fd.amax()), "stage {jj} tau{k}: {err:e}");
        }
    }
}

/// The rows' gradients are `coef` times the force basis (the Riccati
/// interior point forms its Hessian blocks from the basis).
fn assert_rows_in_force_basis(lin: &ContactLinearization, j: usize) {
    let k4 = lin.coef.fixed_columns::<4>(0);
    let (gx, mut gu) = (k4 * lin.basis_x, k4 * lin.basis_u);
    for r in 0..gu.nrows() {
        gu[(r, 0)] += lin.coef[(r, 4)];
    }
    let ex = (gx - lin.gx).amax();
    let eu = (gu - lin.gu).amax();
    assert!(
        ex <= 1e-12 * (1.0 + lin.gx.amax()),
        "stage {j}: ∂g/∂x {ex:e}"
    );
    assert!(
        eu <= 1e-12 * (1.0 + lin.gu.amax()),
        "stage {j}: ∂g/∂τ {eu:e}"
    );
    assert!(lin.gu.amax() > 0.0, "stage {j}: rows without gradient");
}

#[test]
fn stage_rows_are_combinations_of_the_force_basis_in_both_phases() {
    let ocp = with_all_groups(&load("tick_0900_touchdown_in_horizon"), Softness::Hard);
    let mut ws = PredictionWorkspace::new(&ocp.model);
    let mut xs = vec![Vec10::zeros(); ocp.np()];
    let u = ocp.tau_ref.clone();
    ocp.rollout(&mut ws, &u, &mut xs).unwrap();
    let mut phases = Vec::new();
    for j in 0..ocp.np() {
        let x = if j == 0 { ocp.x0 } else { xs[j - 1] };
        let mut lin = ContactLinearization::default();
        ocp.contact_rows(&mut ws, j, &x, &u[ocp.input_index(j)], true, &mut lin)
            .unwrap();
        assert_rows_in_force_basis(&lin, j);
        phases.push(ocp.stages[j].phase);
    }
    assert!(phases.contains(&Phase::Dsp) && phases.contains(&Phase::Ssp));
}

#[test]
fn centre_of_pressure_of_a_static_lean_is_the_com() {
    // a robot held still (θ̇ = 0, θ̈ = 0) by gravity-compensating torques:
    // the ground carries M g at the point below the centre of mass
    let m = model();
    let mut data = BipedData::new(&m);
    for lean in [-0.15, 0.0, 0.1, 0.2] {
        let th = Vec5::new(lean, lean - 0.1, 0.05, -0.1, -0.2);
        let tau = generalized_to_actuator(&m.gravity_vector(&th));
        let x = join(&th, &Vec5::zeros());
        let f = contact_forces(&m, &mut data, Phase::Ssp, &x, &tau, false).unwrap();
        assert!((f.stance[1] - m.total_mass * m.g).abs() < 1e-9);
        assert!(f.stance[0].abs() < 1e-9);
        let p = -tau[0] / f.stance[1];
        let com = m.com(&th)[0];
        assert!((p - com).abs() < 1e-12, "lean {lean}: p {p} vs com {com}");
        if lean > 0.0 {
            // leaning forward: the CoP is ahead of the ankle, τ1 < 0
            assert!(tau[0] < 0.0 && p > 0.0);
        }
    }
}

fn tight() -> SqpSettings {
    SqpSettings {
        tol_primal: 1e-8,
        tol_dual: 1e-7,
        tol_compl: 1e-7,
        max_iter: 60,
        ..SqpSettings::default()
    }
}

fn backends() -> Vec<BackendSettings> {
    let mut v = vec![
        BackendSettings::Sqp(tight()),
        BackendSettings::Riccati(tight()),
    ];
    if cfg!(feature = "slsqp") {
        v.push(BackendSettings::Slsqp(SlsqpSettings {
            ftol_rel: 1e-14,
            xtol_rel: 1e-12,
            max_eval: 3000,
            // the evaluation cap ends a solve, not the wall time of a
            // loaded machine
            time_limit: 600.0,
            ..SlsqpSettings::default()
        }));
    }
    v
}

fn solve(b: &BackendSettings, ocp: &Ocp) -> (SolveReport, Iterate) {
    let mut backend = b.build().expect("backend builds");
    let mut it = Iterate::default();
    let r = backend
        .solve(ocp, &mut it)
        .unwrap_or_else(|e| panic!("{}: {e}", b.name()));
    (r, it)
}

/// Centre of pressure `p = −τ1/F_y` of the stance foot at every stage start
/// of the rollout of `u`.
fn cop_of(ocp: &Ocp, u: &[Vec5]) -> Vec<f64> {
    let mut ws = PredictionWorkspace::new(&ocp.model);
    let mut xs = vec![Vec10::zeros(); ocp.np()];
    ocp.rollout(&mut ws, u, &mut xs).unwrap();
    let mut data = BipedData::new(&ocp.model);
    (0..ocp.np())
        .map(|j| {
            let x = if j == 0 { ocp.x0 } else { xs[j - 1] };
            let t = u[ocp.input_index(j)];
            let f =
                contact_forces(&ocp.model, &mut data, ocp.stages[j].phase, &x, &t, false).unwrap();
            -t[0] / f.stance[1]
        })
        .collect()
}

/// The SSP fixture with a foot shorter than the unconstrained optimum needs.
fn short_toe(soft: Softness) -> (Ocp, f64) {
    short_foot("tick_0500_ssp_mid", soft)
}

/// A fixture with a foot shorter than its unconstrained optimum needs: the
/// side the CoP reaches furthest is cut to 60 % of that reach.
fn short_foot(name: &str, soft: Softness) -> (Ocp, f64) {
    let base = load(name);
    let (r, it) = solve(&BackendSettings::Sqp(tight()), &base);
    assert_eq!(r.status, SolveStatus::Converged);
    let p = cop_of(&base, &it.u);
    let pmax = p.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let pmin = p.iter().copied().fold(f64::INFINITY, f64::min);
    // a toe at 60 % of the furthest forward CoP (or a heel if it is behind)
    let mut o = base.clone();
    let (heel, toe) = if pmax > 0.0 {
        (1.0, 0.6 * pmax)
    } else {
        (-0.6 * pmin, 1.0)
    };
    o.contact.cop = Some(CopGroup { heel, toe, soft });
    (o, if pmax > 0.0 { toe } else { -heel })
}

#[test]
fn an_active_centre_of_pressure_limit_is_met_and_named() {
    let (ocp, edge) = short_toe(Softness::Hard);
    // the unconstrained optimum violates it, by name
    let mut free = ocp.clone();
    free.contact = ContactConstraints::default();
    let (rf, itf) = solve(&BackendSettings::Sqp(tight()), &free);
    let (v, names) = ocp.violations(&itf.u, &itf.x, None);
    assert!(
        v > 1.0,
        "the free optimum must violate the toe row, got {v}"
    );
    assert!(
        names[0].name.starts_with("centre of pressure"),
        "{:?}",
        names
    );
    for b in backends() {
        let (r, it) = solve(&b, &ocp);
        assert_eq!(r.status, SolveStatus::Converged, "{}", b.name());
        assert!(r.max_violation < 1e-6, "{}: {}", b.name(), r.max_violation);
        assert!(r.cost > rf.cost, "the constraint costs something");
        let p = cop_of(&ocp, &it.u);
        let reach = p.iter().map(|v| v * edge.signum()).fold(f64::MIN, f64::max);
        assert!(
            (reach - edge.abs()).abs() < 1e-5,
            "{}: the CoP must reach the edge {edge}: {reach}",
            b.name()
        );
    }
}

#[test]
fn soft_contact_groups_are_exact_penalties_and_relax_below_the_multiplier() {
    let (hard, _) = short_toe(Softness::Hard);
    let (rh, ith) = solve(&BackendSettings::Sqp(tight()), &hard);
    let (exact, _) = short_toe(Softness::Soft { l1: 1e3, l2: 0.0 });
    let (re, ite) = solve(&BackendSettings::Sqp(tight()), &exact);
    assert_eq!(re.status, SolveStatus::Converged);
    assert!((re.cost - rh.cost).abs() <= 1e-6 * rh.cost.abs());
    for (a, b) in ite.u.iter().zip(&ith.u) {
        assert!((a - b).amax() < 1e-4);
    }
    assert!(re.max_slack < 1e-6);
    let (cheap, _) = short_toe(Softness::Soft { l1: 1e-5, l2: 0.0 });
    let (rc, _) = solve(&BackendSettings::Sqp(tight()), &cheap);
    assert_eq!(rc.status, SolveStatus::Converged);
    assert!(rc.cost < rh.cost);
    assert!(rc.max_slack > 1e-3);
    assert!(rc.worst_slacks[0].name.starts_with("centre of pressure"));
    assert!(rc.worst_slacks[0].name.contains(" slack, stage "));
}

#[test]
fn every_group_on_a_double_support_instance_is_met() {
    let ocp = with_all_groups(&load("tick_0000_dsp_start"), Softness::Hard);
    let slots = ocp.contact_slots();
    assert_eq!(slots.1, 8);
    for b in backends() {
        let (r, _) = solve(&b, &ocp);
        assert!(
            matches!(r.status, SolveStatus::Converged),
            "{}: {:?} {:?}",
            b.name(),
            r.status,
            r.worst_violations
        );
        assert!(r.max_violation < 1e-6);
    }
    assert_eq!(SLOT_INFO[1].2, "normal force rear");
}

#[test]
fn a_normal_force_no_torque_reaches_is_infeasible_hard_and_a_slack_soft() {
    let mut ocp = load("tick_0500_ssp_mid");
    ocp.contact.normal = Some(NormalForceGroup {
        f_min: 5000.0,
        soft: Softness::Hard,
    });
    for b in [
        BackendSettings::Sqp(tight()),
        BackendSettings::Riccati(tight()),
    ] {
        let (r, it) = solve(&b, &ocp);
        assert_eq!(r.status, SolveStatus::Infeasible, "{}", b.name());

        assert!(it.u.iter().all(|u| u.iter().all(|v| v.is_finite())));
        assert!(r.worst_violations[0]
            .name
            .starts_with("normal force, stage "));
    }
    ocp.contact.normal = Some(NormalForceGroup {
        f_min: 5000.0,
        soft: Softness::Soft { l1: 1.0, l2: 0.0 },
    });
    let (r, it) = solve(&BackendSettings::Sqp(tight()), &ocp);
    assert!(it.u.iter().all(|u| u.iter().all(|v| v.is_finite())));
    assert!(r.max_slack > 1000.0, "{}", r.max_slack);
}

#[test]
fn bad_contact_fields_are_refused_by_name() {
    let path = format!(
        "{}/tests/fixtures/tick_0500_ssp_mid.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(path).unwrap();
    let mut inst: OcpInstance = serde_json::from_str(&text).unwrap();
    assert_eq!(inst.schema, OCP_SCHEMA_V1, "the fixtures are schema /1");
    inst.contact.friction = Some(FrictionGroup {
        mu: 0.5,
        soft: Softness::Hard,
    });
    let e = Ocp::from_instance(&inst).unwrap_err().to_string();
    assert!(e.contains("`contact`"), "{e}");
    inst.schema = OCP_SCHEMA.into();
    assert!(Ocp::from_instance(&inst).is_ok());
    inst.contact.friction = Some(FrictionGroup {
        mu: -0.5,
        soft: Softness::Hard,
    });
    let e = Ocp::from_instance(&inst).unwrap_err().to_string();
    assert!(e.contains("contact.friction.mu"), "{e}");
    // round trip of a /2 instance
    inst.contact.friction = Some(FrictionGroup {
        mu: 0.5,
        soft: Softness::Soft { l1: 2.0, l2: 0.5 },
    });
    let ocp = Ocp::from_instance(&inst).unwrap();
    let back = ocp.to_instance(None);
    assert_eq!(back.schema, OCP_SCHEMA);
    let mut off = ocp.clone();
    off.contact = ContactConstraints::default();
    let plain = serde_json::to_string(&off.to_instance(None)).unwrap();
    assert!(plain.contains(OCP_SCHEMA_V1) && !plain.contains("contact"));
    assert_eq!(back.contact, inst.contact);
    let json = serde_json::to_string(&back).unwrap();
    let again: OcpInstance = serde_json::from_str(&json).unwrap();
    assert_eq!(again, back);
}

/// Every contact group on, with the friction coefficient and the foot cut
/// below what the unconstrained optimum uses, so that rows of several groups
/// are active.
fn all_active(name: &str, soft: Softness) -> Ocp {
    let (mut o, _) = short_foot(name, soft);
    let base = load(name);
    let (_, it) = solve(&BackendSettings::Sqp(tight()), &base);
    // the largest |F_x| / F_y of the free optimum's stance foot
    let mut ws = PredictionWorkspace::new(&base.model);
    let mut xs = vec![Vec10::zeros(); base.np()];
    base.rollout(&mut ws, &it.u, &mut xs).unwrap();
    let mut data = BipedData::new(&base.model);
    let ratio = (0..base.np())
        .map(|j| {
            let x = if j == 0 { base.x0 } else { xs[j - 1] };
            let t = it.u[base.input_index(j)];
            let f = contact_forces(&base.model, &mut data, base.stages[j].phase, &x, &t, false)
                .unwrap();
            f.stance[0].abs() / f.stance[1]
        })
        .fold(0.0f64, f64::max);
    o.contact.normal = Some(NormalForceGroup { f_min: 10.0, soft });
    o.contact.friction = Some(FrictionGroup {
        mu: 0.7 * ratio,
        soft,
    });
    o
}

#[test]
fn backends_agree_on_instances_with_active_contact_rows() {
    let cases: Vec<(String, Ocp)> = vec![
        ("ssp toe hard".into(), short_toe(Softness::Hard).0),
        (
            "ssp toe soft, relaxed".into(),
            short_toe(Softness::Soft { l1: 1e-5, l2: 1e-6 }).0,
        ),
        (
            "ssp all groups hard".into(),
            all_active("tick_0500_ssp_mid", Softness::Hard),
        ),
        (
            "dsp all groups hard".into(),
            all_active("tick_0000_dsp_start", Softness::Hard),
        ),
        (
            "after impact all groups soft".into(),
            all_active(
                "tick_1018_after_impact",
                Softness::Soft { l1: 1e-4, l2: 0.0 },
            ),
        ),
        (
            "touchdown in horizon, exact soft".into(),
            all_active(
                "tick_0900_touchdown_in_horizon",
                Softness::Soft { l1: 1e3, l2: 0.0 },
            ),
        ),
    ];
    for (name, ocp) in &cases {
        let results: Vec<_> = backends()
            .iter()
            .map(|b| (b.name(), solve(b, ocp)))
            .collect();
        let (_, (r0, it0)) = &results[0];
        assert_eq!(r0.status, SolveStatus::Converged, "{name}: sqp");
        // the rows are active: the free problem's optimum violates them
        let mut free = ocp.clone();
        free.contact = ContactConstraints::default();
        let (rf, _) = solve(&BackendSettings::Sqp(tight()), &free);
        assert!(r0.cost > rf.cost * (1.0 + 1e-6), "{name}: no active row");
        for (bname, (r, it)) in &results[1..] {
            // slsqp too, on the soft instances: it starts them from the
            // solution with the soft contact groups made hard (without that
            // it stops far above the optimum on the exact penalty across
            // the touchdown; src/slsqp/backend.rs)
            assert_eq!(r.status, SolveStatus::Converged, "{name}: {bname}");
            let rel = (r.cost - r0.cost).abs() / r0.cost.abs();
            assert!(
                rel <= 1e-6,
                "{name}: {bname} cost {} vs {} ({rel:e})",
                r.cost,
                r0.cost
            );
            let du = max_gap(&it.u, &it0.u);
            assert!(du <= 1e-4, "{name}: {bname} torques differ by {du:e} N m");
        }
    }
}

#[test]
fn riccati_rti_runs_with_contact_rows_and_keeps_them_to_first_order() {
    let ocp = all_active("tick_0500_ssp_mid", Softness::Hard);
    let rti = SqpSettings {
        mode: SqpMode::RealTimeIteration,
        ..SqpSettings::default()
    };
    let mut backend = BackendSettings::Riccati(rti).build().unwrap();
    let mut it = Iterate::default();
    let mut last = f64::INFINITY;
    for _ in 0..6 {
        backend.prepare(&ocp, &mut it).unwrap();
        let r = backend.solve(&ocp, &mut it).unwrap();
        assert!(matches!(
            r.status,
            SolveStatus::RealTimeIteration | SolveStatus::Converged
        ));
        last = ocp.max_violation(&it.u, &it.x, None);
    }
    assert!(
        last < 1e-3,
        "RTI iterates approach the feasible set: {last}"
    );
}

#[test]
fn inactive_contact_rows_keep_the_equality_shortcut_and_the_solution() {
    // groups no iterate comes near: the solve is the one without them, and
    // riccati takes the equality-QP shortcut at every SQP iteration
    let base = load("tick_0500_ssp_mid");
    let mut ocp = base.clone();
    ocp.contact = ContactConstraints {
        normal: Some(NormalForceGroup {
            f_min: 0.0,
            soft: Softness::Hard,
        }),
        friction: Some(FrictionGroup {
            mu: 50.0,
            soft: Softness::Hard,
        }),
        cop: Some(CopGroup {
            heel: 5.0,
            toe: 5.0,
            soft: Softness::Soft { l1: 10.0, l2: 0.0 },
        }),
    };
    for b in [
        BackendSettings::Sqp(tight()),
        BackendSettings::Riccati(tight()),
    ] {
        let (r0, it0) = solve(&b, &base);
        let (r, it) = solve(&b, &ocp);
        assert_eq!(r.status, SolveStatus::Converged, "{}", b.name());
        assert_eq!(r.iterations, r0.iterations, "{}", b.name());
        assert!(
            (r.cost - r0.cost).abs() <= 1e-9 * r0.cost.abs(),
            "{}",
            b.name()
        );
        for (a, c) in it.u.iter().zip(&it0.u) {
            assert!((a - c).amax() < 1e-6, "{}", b.name());
        }
        if b.name() == "riccati" {
            // one Riccati pass per QP: the shortcut
            assert_eq!(r.qp_iterations, r.iterations, "riccati shortcut");
        }
    }
}

#[test]
fn a_warm_started_riccati_solve_reaches_the_cold_optimum() {
    // the second solve of one backend starts its interior point from the
    // first solve's last QP, shifted by one stage (the RTI guess, wrong here):
    // the optimum must be the cold one, the contact rows active
    let soft_q = Softness::Soft { l1: 10.0, l2: 0.0 };
    for (soft, q_soft) in [
        (Softness::Hard, Softness::Hard),
        (Softness::Soft { l1: 100.0, l2: 0.0 }, Softness::Hard),
        (Softness::Soft { l1: 100.0, l2: 0.0 }, soft_q),
    ] {
        let mut ocp = all_active("tick_0500_ssp_mid", soft);
        ocp.q_soft = [q_soft; 5];
        let mut backend = BackendSettings::Riccati(tight()).build().unwrap();
        let mut cold = Iterate::default();
        let r0 = backend.solve(&ocp, &mut cold).unwrap();
        let mut warm = Iterate::default();
        let r = backend.solve(&ocp, &mut warm).unwrap();
        assert_eq!(r0.status, SolveStatus::Converged, "{soft:?}");
        assert_eq!(r.status, SolveStatus::Converged, "{soft:?}");
        assert!(
            r0.qp_iterations > r0.iterations,
            "{soft:?}: no interior point ran"
        );
        let rel = (r.cost - r0.cost).abs() / r0.cost.abs();
        assert!(
            rel <= 1e-9,
            "{soft:?}: cost {} vs {} ({rel:e})",
            r.cost,
            r0.cost
        );
        let du = max_gap(&warm.u, &cold.u);
        assert!(du <= 1e-6, "{soft:?}: torques differ by {du:e} N m");
    }
}

// The `sqp` backend's active-set shortcut with contact rows
// (`qp/clarabel_active.rs`): on instances with active contact rows it
// reaches the optimum of the interior point alone (`qp_equality_shortcut:
// false`) with far fewer interior-point iterations, and a warm solve from
// the optimum needs none.

fn active_set_settings(shortcut: bool) -> SqpSettings {
    SqpSettings {
        tol_primal: 1e-8,
        tol_dual: 1e-7,
        tol_compl: 1e-7,
        max_iter: 60,
        qp_equality_shortcut: shortcut,
        ..SqpSettings::default()
    }
}

fn solve_sqp(s: SqpSettings, ocp: &Ocp, it: &mut Iterate) -> SolveReport {
    let mut backend = BackendSettings::Sqp(s).build().expect("backend builds");
    backend.solve(ocp, it).expect("solve")
}

/// Every contact group on (`soft`), the sole cut as in [`short_foot`], so
/// that rows are active.
fn sole_cut_every_group(name: &str, soft: Softness) -> Ocp {
    let (mut o, _) = short_foot(name, soft);
    o.contact.normal = Some(NormalForceGroup { f_min: 20.0, soft });
    o.contact.friction = Some(FrictionGroup { mu: 0.6, soft });
    o
}

#[test]
fn the_active_set_shortcut_reaches_the_interior_points_optimum_with_fewer_iterations() {
    let soft = Softness::Soft { l1: 100.0, l2: 0.0 };
    let cases = [
        ("tick_0500_ssp_mid", Softness::Hard),
        ("tick_0500_ssp_mid", soft),
        ("tick_1108_dsp_liftoff_in_horizon", soft),
        ("tick_0900_touchdown_in_horizon", soft),
    ];
    for (name, g) in cases {
        let ocp = sole_cut_every_group(name, g);
        let (mut it_a, mut it_i) = (Iterate::default(), Iterate::default());
        let ra = solve_sqp(active_set_settings(true), &ocp, &mut it_a);
        let ri = solve_sqp(active_set_settings(false), &ocp, &mut it_i);
        assert_eq!(ra.status, SolveStatus::Converged, "{name} {g:?}: shortcut");
        assert_eq!(ri.status, SolveStatus::Converged, "{name} {g:?}: ipm");
        // the rows are active: the free optimum costs less
        let mut free = ocp.clone();
        free.contact = ContactConstraints::default();
        let rf = solve_sqp(active_set_settings(true), &free, &mut Iterate::default());
        assert!(
            ra.cost > rf.cost * (1.0 + 1e-6),
            "{name} {g:?}: no active row"
        );
        let rel = (ra.cost - ri.cost).abs() / ri.cost.abs();
        assert!(
            rel <= 1e-8,
            "{name} {g:?}: cost {} vs {} ({rel:e})",
            ra.cost,
            ri.cost
        );
        let du = max_gap(&it_a.u, &it_i.u);
        assert!(du <= 1e-5, "{name} {g:?}: torques differ by {du:e} N m");
        assert!(
            2 * ra.qp_iterations < ri.qp_iterations,
            "{name} {g:?}: {} interior-point iterations with the shortcut, {} without",
            ra.qp_iterations,
            ri.qp_iterations
        );
    }
}

#[test]
fn a_warm_solve_from_the_optimum_keeps_its_active_set() {
    let ocp = sole_cut_every_group("tick_0500_ssp_mid", Softness::Soft { l1: 100.0, l2: 0.0 });
    let mut backend = BackendSettings::Sqp(active_set_settings(true))
        .build()
        .unwrap();
    let mut it = Iterate::default();
    let r1 = backend.solve(&ocp, &mut it).unwrap();
    assert_eq!(r1.status, SolveStatus::Converged);
    let u1 = it.u.clone();
    // the same problem again from its solution: the kept active set solves
    // every QP, no interior point
    let r2 = backend.solve(&ocp, &mut it).unwrap();
    assert_eq!(r2.status, SolveStatus::Converged);
    assert_eq!(r2.qp_iterations, 0, "{r2:?}");
    let du = max_gap(&it.u, &u1);
    assert!(du <= 1e-6, "{du:e}");
}
