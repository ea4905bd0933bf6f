//! The controller as another simulator drives it: walker-sim's plant in a
//! loop of our own, one `BipedController::step` per plant step, contact
//! flags from the plant's phase and no exact facts (what a MuJoCo loop
//! gives). At one sample per plant step and without a delay the facts
//! carry nothing the controller does not estimate itself, so the loop must
//! reproduce `Simulation`'s torques.

use biped_control::{Contact, ControllerEvent, JointState, Leg, Sample};
use biped_model::Phase;
use ndo::Measurement;
use walker_sim::{controller_for, PlantEvent, RunOptions, Scenario, Simulation, FIRST_STANCE};

const PAPER: &str = include_str!("../../../scenarios/paper.ron");

#[test]
fn a_loop_of_our_own_with_flags_only_reproduces_the_simulation() {
    let mut sc = Scenario::from_ron(PAPER, "scenarios/paper.ron").unwrap();
    sc.gait.steps = 2;
    let opts = RunOptions::default();
    let sim = Simulation::new(&sc, &opts).unwrap();
    let mut plant = sim.plant().clone();
    let result = sim.run(|_, _| {});
    assert_eq!(
        result.summary.steps_completed, 2,
        "{:?}",
        result.summary.cause
    );

    let mut ctrl = controller_for(&sc, &opts).unwrap();
    let dt = sc.simulation.dt;
    let (mut ticks, mut touchdowns) = (Vec::new(), Vec::new());
    while plant.state().step < sc.gait.steps && plant.state().t < 3.0 {
        let s = *plant.state();
        let stance = Leg::stance_of_step(FIRST_STANCE, s.step);
        let joints = JointState::from_labels(&Measurement::new(s.theta, s.thetadot), stance);
        let contact = match s.phase {
            Phase::Dsp => Contact::BOTH,
            Phase::Ssp => Contact::only(stance),
        };
        let out = ctrl.step(&Sample::new(s.t, joints, contact));
        for e in &out.events {
            if let ControllerEvent::Touchdown { t, leg, .. } = e {
                touchdowns.push((*t, *leg));
            }
        }
        if out.tick.is_some() {
            ticks.push((s.t, out.tau));
        }
        let tau = out.torques.to_labels(stance);
        for e in plant.step(&tau, dt, out.diagnostics.liftoff_at).unwrap() {
            if let PlantEvent::Touchdown { t, .. } = e {
                // the swing leg of the step that ended lands
                let landing = Leg::stance_of_step(FIRST_STANCE, s.step).other();
                touchdowns.push((t, landing));
            }
        }
    }
    assert_eq!(plant.state().step, 2);
    // the last touchdown ends both runs; the controller still hears of it
    let s = *plant.state();
    let stance = Leg::stance_of_step(FIRST_STANCE, s.step);
    let joints = JointState::from_labels(&Measurement::new(s.theta, s.thetadot), stance);
    for e in ctrl.sense(&Sample::new(s.t, joints, Contact::BOTH)).events {
        if let ControllerEvent::Touchdown { t, leg, .. } = e {
            touchdowns.push((t, leg));
        }
    }
    // each touchdown twice: the plant's located one, then the controller's
    // from the flags at the next sample (which is at the located time)
    assert_eq!(touchdowns.len(), 4, "{touchdowns:?}");
    for pair in touchdowns.chunks(2) {
        assert_eq!(pair[0], pair[1]);
    }
    assert_eq!(ticks.len(), result.rows.len());
    for (row, (t, tau)) in result.rows.iter().zip(&ticks) {
        assert_eq!(row.t, *t);
        assert_eq!(row.tau, std::array::from_fn(|k| tau[k]), "t = {t}");
    }
}
