//! The controller: safe torques, warm start across ticks, and an unused
//! real-time-iteration preparation leaves no trace.

mod common;

use biped_model::{seed_initial_state, Phase, Vec5};
use nmpc_core::prediction::join;
use nmpc_core::*;

/// Hold the seed posture, in single support, forever.
struct Hold;

impl HorizonReference for Hold {
    fn point(&self, _step: usize, _t: f64) -> RefPoint {
        let (th, _) = seed_initial_state();
        RefPoint {
            theta: th,
            thetadot: Vec5::zeros(),
            thetaddot: Vec5::zeros(),
            phase: Phase::Ssp,
        }
    }
    fn touchdown(&self, _step: usize) -> Option<f64> {
        None
    }
}

fn controller(mode: SqpMode) -> NmpcController {
    let s = common::settings(
        20,
        10,
        BackendSettings::Riccati(SqpSettings {
            mode,
            ..SqpSettings::default()
        }),
    );
    NmpcController::new(common::model(), s).unwrap()
}

fn tick(t: f64, phase: Phase, x0: Vec10) -> TickInput {
    TickInput {
        t,
        step: 0,
        phase,
        x0,
    }
}

fn x0() -> Vec10 {
    let (th, _) = seed_initial_state();
    join(
        &(th + Vec5::new(0.01, -0.02, 0.0, 0.01, 0.0)),
        &Vec5::new(0.1, -0.1, 0.0, 0.2, 0.0),
    )
}

#[test]
fn an_unused_preparation_changes_nothing() {
    let mut a = controller(SqpMode::RealTimeIteration);
    let mut b = controller(SqpMode::RealTimeIteration);
    let x = x0();
    let oa = a.control(&tick(0.0, Phase::Ssp, x), None, &Hold);
    let ob = b.control(&tick(0.0, Phase::Ssp, x), None, &Hold);
    assert_eq!(oa.tau, ob.tau);
    // a prepares the tick at 0.01 s, but the next tick comes in another phase
    let xp = a.predicted_state(0.01).unwrap();
    let prep = a.prepare(&tick(0.01, Phase::Ssp, xp), &Hold).unwrap();
    assert!(prep.time_s > 0.0);
    let x1 = xp + Vec10::repeat(1e-4);
    let oa = a.control(&tick(0.01, Phase::Dsp, x1), Some(prep), &Hold);
    let ob = b.control(&tick(0.01, Phase::Dsp, x1), None, &Hold);
    assert_eq!(
        oa.tau, ob.tau,
        "the discarded preparation shifted the iterate twice"
    );
    assert_eq!(a.iterate().u, b.iterate().u);
    // a dropped preparation (the caller passes none) is undone as well
    let xp = a.predicted_state(0.01).unwrap();
    let _ = a.prepare(&tick(0.02, Phase::Dsp, xp), &Hold).unwrap();
    let oa = a.control(&tick(0.02, Phase::Dsp, x1), None, &Hold);
    let ob = b.control(&tick(0.02, Phase::Dsp, x1), None, &Hold);
    assert_eq!(oa.tau, ob.tau, "a dropped preparation left its shift");
    assert_eq!(a.iterate().u, b.iterate().u);
}

#[test]
fn a_used_preparation_gives_a_usable_tick_and_the_same_plan_at_the_predicted_state() {
    let mut a = controller(SqpMode::RealTimeIteration);
    let mut b = controller(SqpMode::RealTimeIteration);
    let x = x0();
    a.control(&tick(0.0, Phase::Ssp, x), None, &Hold);
    b.control(&tick(0.0, Phase::Ssp, x), None, &Hold);
    let xp = a.predicted_state(0.01).unwrap();
    let prep = a.prepare(&tick(0.01, Phase::Ssp, xp), &Hold);
    assert_eq!(prep.as_ref().map(|p| p.tick().t), Some(0.01));
    // measured state = predicted state: the feedback equals a plain RTI tick
    let oa = a.control(&tick(0.01, Phase::Ssp, xp), prep, &Hold);
    let ob = b.control(&tick(0.01, Phase::Ssp, xp), None, &Hold);
    assert!(oa.status.is_usable() && !oa.fallback);
    assert!(oa.report.as_ref().unwrap().times.preparation > 0.0);
    assert!((oa.tau - ob.tau).amax() < 1e-9, "{} vs {}", oa.tau, ob.tau);
}

#[test]
fn the_torque_is_always_finite_and_within_the_limits() {
    let mut c = controller(SqpMode::Converged);
    // a NaN in the measured state: the solve is refused, the fallback is clipped
    let mut x = x0();
    let o = c.control(&tick(0.0, Phase::Ssp, x), None, &Hold);
    assert!(o.status.is_usable());
    x[2] = f64::NAN;
    let o = c.control(&tick(0.01, Phase::Ssp, x), None, &Hold);
    assert!(o.fallback);
    assert!(o.tau.iter().all(|v| v.is_finite() && v.abs() <= 100.0));
    assert_eq!(o.status, SolveStatus::NumericalFailure);
    assert!(
        o.error.as_deref().is_some_and(|e| e.contains("non-finite")),
        "{:?}",
        o.error
    );
}

#[test]
fn a_converged_backend_prepares_nothing() {
    let mut c = controller(SqpMode::Converged);
    let x = x0();
    c.control(&tick(0.0, Phase::Ssp, x), None, &Hold);
    let xp = c.predicted_state(0.01).unwrap();
    assert!(c.prepare(&tick(0.01, Phase::Ssp, xp), &Hold).is_none());
}

#[test]
fn ocp_for_is_the_problem_control_solves_and_changes_nothing() {
    let mut a = controller(SqpMode::Converged);
    let mut b = controller(SqpMode::Converged);
    let x = x0();
    a.control(&tick(0.0, Phase::Ssp, x), None, &Hold);
    b.control(&tick(0.0, Phase::Ssp, x), None, &Hold);
    let next = tick(0.01, Phase::Ssp, x + Vec10::repeat(1e-3));
    let exported = a.ocp_for(&next, &Hold).to_instance(None);
    // exporting did not touch a: it solves the same tick exactly as b
    let oa = a.control(&next, None, &Hold);
    let ob = b.control(&next, None, &Hold);
    assert_eq!(oa.tau, ob.tau);
    assert_eq!(a.ocp().to_instance(None), exported);
    assert_ne!(
        a.ocp_for(&tick(0.02, Phase::Ssp, x), &Hold)
            .to_instance(None),
        exported,
        "another tick, another problem"
    );
}
