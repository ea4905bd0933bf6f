//! The plant on its own: touchdown location, the impact's energy bookkeeping,
//! energy conservation of the passive single support, and the drift of the
//! Baumgarte-stabilized double-support constraint.
//!
//! Every test uses `walker_sim::Plant` directly with the true (= nominal)
//! model of scenarios/paper.ron, no friction and no pushes, so the only
//! physics is the rigid-body model of spec Sections 7-10.

use biped_model::{switch_vector, BipedData, BipedModel, Phase, Vec2, Vec5};
use walker_sim::{
    FrictionKind, FrictionSettings, Plant, PlantEvent, PlantState, Scenario, SimSettings,
};

const PAPER: &str = include_str!("../../../scenarios/paper.ron");

fn paper() -> Scenario {
    Scenario::from_ron(PAPER, "scenarios/paper.ron").expect("paper.ron is valid")
}

fn no_friction() -> FrictionSettings {
    FrictionSettings {
        kind: FrictionKind::None,
        coulomb: 0.0,
        viscous: 0.0,
        smoothing: 0.01,
        level: 1.0,
    }
}

fn model() -> BipedModel {
    BipedModel::new(paper().model).unwrap()
}

/// The paper reference in the middle of the single support of step 0: the
/// swing tip is near its apex (~4 cm), moving forward.
fn mid_swing_state() -> (Vec5, Vec5) {
    let sc = paper();
    let m = model();
    let r = traj_gen::Reference::new(&m, &sc.gait, &sc.initial_state).unwrap();
    let st = r.steps()[0];
    let s = r.sample(0.5 * (st.liftoff + st.touchdown));
    (s.theta, s.thetadot)
}

fn ssp_plant(theta: Vec5, thetadot: Vec5, sim: &SimSettings) -> Plant {
    let state = PlantState {
        t: 0.0,
        theta,
        thetadot,
        phase: Phase::Ssp,
        step: 0,
        stance_foot: Vec2::zeros(),
        rear_foot: Vec2::zeros(),
    };
    Plant::new(model(), state, no_friction(), Vec::new(), sim)
}

/// One step of the passive (zero torque, frictionless) SSP dynamics by the
/// plant's scheme, written out independently: without friction ARS(4,4,3)
/// is the explicit four-stage third-order method of its explicit tableau.
fn explicit_ars_passive(m: &BipedModel, th: &Vec5, thd: &Vec5, h: f64) -> (Vec5, Vec5) {
    const A: [[f64; 4]; 5] = [
        [0.0; 4],
        [0.5, 0.0, 0.0, 0.0],
        [11.0 / 18.0, 1.0 / 18.0, 0.0, 0.0],
        [5.0 / 6.0, -5.0 / 6.0, 0.5, 0.0],
        [0.25, 1.75, 0.75, -1.75],
    ];
    let mut d = BipedData::new(m);
    let zero = Vec5::zeros();
    let (mut p, mut v) = ([*th; 5], [*thd; 5]);
    let mut a = [Vec5::zeros(); 4];
    for i in 0..5 {
        for j in 0..i {
            p[i] += v[j] * (h * A[i][j]);
            v[i] += a[j] * (h * A[i][j]);
        }
        if i < 4 {
            a[i] = m
                .forward_dynamics(&mut d, Phase::Ssp, &p[i], &v[i], &zero)
                .unwrap();
        }
    }
    (p[4], v[4])
}

/// Run a passive fall from mid swing with plant step `h` until the first
/// touchdown; returns the state before the step that touched down, the
/// event and the state after it.
fn fall_to_touchdown(h: f64) -> (PlantState, PlantEvent, PlantState) {
    let sc = paper();
    let (th, thd) = mid_swing_state();
    let mut plant = ssp_plant(th, thd, &sc.simulation);
    let zero = Vec5::zeros();
    let n = (1.0 / h) as usize;
    for _ in 0..n {
        let before = *plant.state();
        let events = plant.step(&zero, h, f64::INFINITY).unwrap();
        if let Some(e) = events
            .iter()
            .find(|e| matches!(e, PlantEvent::Touchdown { .. }))
        {
            return (before, *e, *plant.state());
        }
    }
    panic!("no touchdown within 1 s of passive fall");
}

#[test]
fn touchdown_is_located_inside_the_crossing_step_on_the_ground() {
    let m = model();
    let h = paper().simulation.dt;
    let (before, ev, after) = fall_to_touchdown(h);
    let PlantEvent::Touchdown {
        t,
        residual_height,
        step,
        ..
    } = ev
    else {
        unreachable!()
    };
    // the step that touched down started with the tip above the ground and
    // would have ended below it
    let y0 = m.points(&before.theta).tip[1];
    let (th1, _) = explicit_ars_passive(&m, &before.theta, &before.thetadot, h);
    let y1 = m.points(&th1).tip[1];
    assert!(y0 > 0.0 && y1 < 0.0, "tip {y0} -> {y1}");
    assert!(
        t > before.t && t <= before.t + h,
        "t = {t}, step [{}, {}]",
        before.t,
        before.t + h
    );
    // measured: t = 0.095677 s, tip 0.55 mm → −0.26 mm over that step,
    // residual −3.4e-11 m
    assert!(
        residual_height.abs() < 1e-6,
        "residual {residual_height:e} m"
    );
    assert!(residual_height <= 0.0);
    // the step ends at the event, after the leg switch
    assert_eq!(after.t, t);
    assert_eq!((step, after.step, after.phase), (0, 1, Phase::Dsp));
}

#[test]
fn touchdown_time_agrees_with_a_hundred_times_finer_integration() {
    let t_of = |h: f64| match fall_to_touchdown(h).1 {
        PlantEvent::Touchdown { t, .. } => t,
        _ => unreachable!(),
    };
    let coarse = t_of(1e-3);
    let fine = t_of(1e-5);
    // measured: touchdown at 0.095677 s, |Δt| = 3.3e-10 s (ARS(4,4,3) at
    // 1 ms is converged on this 0.1 s fall; the bisection stops at 1e-10 s;
    // RK4 gave 3.1e-11 s). The
    // brief asked for 1e-4 s; asserted 1e-8 s.
    assert!(
        (coarse - fine).abs() < 1e-8,
        "touchdown at {coarse} s (1 ms) vs {fine} s (10 us)"
    );
}

#[test]
fn impact_loses_exactly_the_plastic_impact_energy() {
    let m = model();
    let h = paper().simulation.dt;
    let (before, ev, after) = fall_to_touchdown(h);
    let PlantEvent::Touchdown {
        t,
        foot_x,
        impulse,
        kinetic_energy: (ke0, ke1),
        ..
    } = ev
    else {
        unreachable!()
    };
    // pre-impact state, integrated independently from the start of the step
    let (th_m, thd_m) = explicit_ars_passive(&m, &before.theta, &before.thetadot, t - before.t);
    // post-impact state in the old labels (T_switch is an involution)
    let th_p = switch_vector(&after.theta);
    let thd_p = switch_vector(&after.thetadot);
    assert!(
        (th_m - th_p).amax() < 1e-12,
        "position jumped at the impact"
    );
    let ke_m = m.kinetic_energy(&th_m, &thd_m);
    let ke_p = m.kinetic_energy(&th_m, &thd_p);
    assert!((ke_m - ke0).abs() < 1e-12 * ke0 && (ke_p - ke1).abs() < 1e-12 * ke0);
    assert!(ke1 <= ke0, "impact gained energy: {ke0} -> {ke1}");
    let dv = thd_m - thd_p;
    let loss = 0.5 * (dv.transpose() * m.mass_matrix(&th_m) * dv)[(0, 0)];
    // measured: KE 14.137 → 13.159 J, loss 0.97750 J, identity to 4e-15 J,
    // impulse (−0.69, 1.08) N s
    assert!(
        ((ke0 - ke1) - loss).abs() < 1e-9 * ke0,
        "KE loss {} J vs 1/2 dv' D dv = {loss} J",
        ke0 - ke1
    );
    // the landed foot stops, and D (v+ - v-) is the contact impulse J^T Λ
    let j = m.tip_jacobian(&th_m);
    assert!((j * thd_p).amax() < 1e-12);
    let mom = m.mass_matrix(&th_m) * (thd_p - thd_m) - j.transpose() * impulse;
    assert!(mom.amax() < 1e-10, "D Δv - Jᵀ Λ = {mom:?}");
    // world bookkeeping: the new stance foot is where the tip landed
    assert!((foot_x - m.points(&th_m).tip[0]).abs() < 1e-12);
    assert_eq!(after.stance_foot, Vec2::new(foot_x, 0.0));
    assert_eq!(after.rear_foot, Vec2::zeros());
    // the old stance foot is now the constrained tip, at rest
    let tip_new = m.points(&after.theta).tip;
    assert!((tip_new - (after.rear_foot - after.stance_foot)).norm() < 1e-6);
    assert!((m.tip_jacobian(&after.theta) * after.thetadot).amax() < 1e-12);
}

#[test]
fn passive_single_support_conserves_energy() {
    let mut sim = paper().simulation;
    // never arm the touchdown detection: a pure SSP ODE
    sim.touchdown_arm_height = 1e3;
    let (th, thd) = biped_model::seed_initial_state();
    let m = model();
    let mut plant = ssp_plant(th, thd, &sim);
    let e0 = m.energy(&th, &thd);
    let zero = Vec5::zeros();
    let mut drift: f64 = 0.0;
    let mut ke_max: f64 = 0.0;
    for _ in 0..300 {
        let ev = plant.step(&zero, 1e-3, f64::INFINITY).unwrap();
        assert!(ev.is_empty());
        let s = plant.state();
        drift = drift.max((m.energy(&s.theta, &s.thetadot) - e0).abs());
        ke_max = ke_max.max(m.kinetic_energy(&s.theta, &s.thetadot));
    }
    // measured: the robot collapses (KE up to 119 J in 0.3 s, E0 = 184.6 J
    // with the potential energy's zero at the stance foot); the total energy
    // drifts by 2.5e-5 J, 1.3e-7 of E0 (third-order ARS(4,4,3) at 1 ms;
    // classical RK4 drifted 4.3e-8 J)
    let scale = e0.abs().max(ke_max);
    assert!(ke_max > 1.0, "not much of a fall: KE max {ke_max} J");
    assert!(
        drift < 1e-6 * scale,
        "energy drift {drift:e} J over 0.3 s (E0 = {e0} J, KE max {ke_max} J)"
    );
}

/// Drive a DSP plant from the seed's posture (rates projected onto the
/// constraint) for 0.3 s with the rear foot held at `rear`; returns the
/// largest and the final |tip − rear|, the largest |J θ̇| and how far the
/// joints moved.
fn dsp_drift(rear: Vec2, baumgarte: [f64; 2]) -> (f64, f64, f64, f64) {
    let m = model();
    let mut sim = paper().simulation;
    sim.baumgarte = baumgarte;
    let (th, v_raw) = biped_model::seed_initial_state();
    let v = traj_gen::project_dsp_velocity(&m, &th, &v_raw);
    let state = PlantState {
        t: 0.0,
        theta: th,
        thetadot: v,
        phase: Phase::Dsp,
        step: 0,
        stance_foot: Vec2::zeros(),
        rear_foot: rear,
    };
    let mut plant = Plant::new(m.clone(), state, no_friction(), Vec::new(), &sim);
    // torque: the minimum-norm double-support torque for zero acceleration
    // at the state of each step (a "keep moving as you are" feed-forward):
    // the robot keeps its initial rates (~1 rad/s) and travels ~0.3 rad, so
    // the constraint is exercised along a moving trajectory with both feet
    // loaded
    let (mut pos_max, mut pos_end, mut vel_max, mut moved) = (0.0f64, 0.0, 0.0f64, 0.0f64);
    for _ in 0..300 {
        let s = *plant.state();
        let (tau, _) = m.inverse_dynamics_dsp_min_norm(&s.theta, &s.thetadot, &Vec5::zeros());
        let ev = plant.step(&tau, sim.dt, f64::INFINITY).unwrap();
        assert!(ev.is_empty(), "unexpected event {ev:?}");
        let s = plant.state();
        assert_eq!(s.phase, Phase::Dsp);
        assert!(plant.outputs().lambda[1] > 0.0);
        pos_end = (m.points(&s.theta).tip - rear).norm();
        pos_max = pos_max.max(pos_end);
        vel_max = vel_max.max((m.tip_jacobian(&s.theta) * s.thetadot).norm());
        moved = moved.max((s.theta - th).amax());
    }
    (pos_max, pos_end, vel_max, moved)
}

#[test]
fn baumgarte_keeps_the_rear_foot_on_its_point_in_double_support() {
    let m = model();
    let (th, _) = biped_model::seed_initial_state();
    let tip0 = m.points(&th).tip;
    // held exactly where the tip starts
    let (pos, _, vel, moved) = dsp_drift(tip0, [20.0, 20.0]);
    // measured: |tip − foot| ≤ 9.3e-10 m, |J θ̇| ≤ 1.9e-8 m/s, joints move
    // 0.34 rad (third-order ARS(4,4,3) at 1 ms; RK4 gave 3e-12 m, 3e-11 m/s)
    assert!(moved > 0.1, "the robot hardly moved ({moved} rad)");
    assert!(pos < 1e-8, "rear foot drifted {pos:e} m");
    assert!(vel < 1e-7, "rear foot speed {vel:e} m/s");

    // the simulator's start: the seed's tip is 1e-5 m above the ground and
    // the foot is held on the ground (y = 0); Baumgarte (α = β = 20 1/s,
    // critically damped) pulls the 1e-5 m error in
    let held = Vec2::new(tip0[0], 0.0);
    let e0 = (tip0 - held).norm();
    let (_, end, vel, _) = dsp_drift(held, [20.0, 20.0]);
    let (_, end_free, _, _) = dsp_drift(held, [0.0, 0.0]);
    // measured: 1.03e-5 m → 1.78e-7 m after 0.3 s (the critically damped
    // (1 + 20 t) e^(−20 t) = 0.017); without Baumgarte the offset stays at
    // 1.03e-5 m; |J θ̇| ≤ 7.5e-5 m/s while it is pulled in
    assert!(e0 > 5e-6);
    assert!(end < 1e-6 && end < 0.05 * e0, "error {end:e} m after 0.3 s");
    assert!(end_free > 0.5 * e0);
    assert!(vel < 1e-4, "rear foot speed {vel:e} m/s");
}
