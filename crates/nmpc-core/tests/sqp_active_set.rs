//! The `sqp` backend's active-set shortcut with contact rows
//! (`qp/clarabel_active.rs`): on instances with active contact rows it
//! reaches the optimum of the interior point alone (`qp_equality_shortcut:
//! false`), with far fewer interior-point iterations, and a warm solve
//! from the optimum needs none.

use biped_model::BipedData;
use nmpc_core::ocp::contact::contact_forces;
use nmpc_core::prediction::PredictionWorkspace;
use nmpc_core::*;

fn load(name: &str) -> Ocp {
    let path = format!("{}/tests/fixtures/{name}.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let inst: OcpInstance = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
    Ocp::from_instance(&inst).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn settings(shortcut: bool) -> SqpSettings {
    SqpSettings {
        tol_primal: 1e-8,
        tol_dual: 1e-7,
        tol_compl: 1e-7,
        max_iter: 60,
        qp_equality_shortcut: shortcut,
        ..SqpSettings::default()
    }
}

fn solve(s: SqpSettings, ocp: &Ocp, it: &mut Iterate) -> SolveReport {
    let mut backend = BackendSettings::Sqp(s).build().expect("backend builds");
    backend.solve(ocp, it).expect("solve")
}

/// Every contact group on (`soft`), the sole cut to 60 % of the reach of
/// the free optimum's centre of pressure, so that rows are active.
fn with_contact(name: &str, soft: Softness) -> Ocp {
    let base = load(name);
    let mut it = Iterate::default();
    assert_eq!(
        solve(settings(true), &base, &mut it).status,
        SolveStatus::Converged
    );
    let mut ws = PredictionWorkspace::new(&base.model);
    let mut xs = vec![Vec10::zeros(); base.np()];
    base.rollout(&mut ws, &it.u, &mut xs).unwrap();
    let mut data = BipedData::new(&base.model);
    let p: Vec<f64> = (0..base.np())
        .map(|j| {
            let x = if j == 0 { base.x0 } else { xs[j - 1] };
            let t = it.u[base.input_index(j)];
            let phase = base.stages[j].phase;
            let f = contact_forces(&base.model, &mut data, phase, &x, &t, false).unwrap();
            -t[0] / f.stance[1]
        })
        .collect();
    let pmax = p.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let pmin = p.iter().copied().fold(f64::INFINITY, f64::min);
    let (heel, toe) = if pmax > 0.0 {
        (1.0, 0.6 * pmax)
    } else {
        (-0.6 * pmin, 1.0)
    };
    let mut o = base;
    o.contact = ContactConstraints {
        normal: Some(NormalForceGroup { f_min: 20.0, soft }),
        friction: Some(FrictionGroup { mu: 0.6, soft }),
        cop: Some(CopGroup { heel, toe, soft }),
    };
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
        let ocp = with_contact(name, g);
        let (mut it_a, mut it_i) = (Iterate::default(), Iterate::default());
        let ra = solve(settings(true), &ocp, &mut it_a);
        let ri = solve(settings(false), &ocp, &mut it_i);
        assert_eq!(ra.status, SolveStatus::Converged, "{name} {g:?}: shortcut");
        assert_eq!(ri.status, SolveStatus::Converged, "{name} {g:?}: ipm");
        // the rows are active: the free optimum costs less
        let mut free = ocp.clone();
        free.contact = ContactConstraints::default();
        let rf = solve(settings(true), &free, &mut Iterate::default());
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
        let du = it_a
            .u
            .iter()
            .zip(&it_i.u)
            .map(|(a, b)| (a - b).amax())
            .fold(0.0f64, f64::max);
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
    let ocp = with_contact("tick_0500_ssp_mid", Softness::Soft { l1: 100.0, l2: 0.0 });
    let mut backend = BackendSettings::Sqp(settings(true)).build().unwrap();
    let mut it = Iterate::default();
    let r1 = backend.solve(&ocp, &mut it).unwrap();
    assert_eq!(r1.status, SolveStatus::Converged);
    let u1 = it.u.clone();
    // the same problem again from its solution: the kept active set solves
    // every QP, no interior point
    let r2 = backend.solve(&ocp, &mut it).unwrap();
    assert_eq!(r2.status, SolveStatus::Converged);
    assert_eq!(r2.qp_iterations, 0, "{r2:?}");
    let du =
        it.u.iter()
            .zip(&u1)
            .map(|(a, b)| (a - b).amax())
            .fold(0.0f64, f64::max);
    assert!(du <= 1e-6, "{du:e}");
}
