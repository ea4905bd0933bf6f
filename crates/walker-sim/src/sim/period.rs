//! The sensor periods of one control period: the controller's command, the
//! plant steps under it, the sensor sample handed back to the controller.

use super::Simulation;
use crate::log::EventKind;
use crate::plant::{PlantError, PlantState};
use biped_control::{
    ControllerEvent, ExactTouchdown, JointState, JointTorques, PlantFacts, Sample, Sensed,
    TickOutcome,
};
use biped_model::{Phase, Vec5};
use ndo::Measurement;
use std::time::Instant;

/// What the plant did over one sensor period.
struct Period {
    /// The torque applied over its last plant step (labels of the period).
    applied: Vec5,
    /// The phase its last plant step was integrated in.
    phase: Phase,
    /// The located touchdown (time, landing-foot x), which ended it.
    touchdown: Option<(f64, f64)>,
}

impl Simulation {
    /// The sensor periods of one control period, each of `plant_steps`
    /// plant steps under the command of its start, each ended by a sample
    /// for the controller, until the controller says a tick is due or the
    /// run ends; returns the sensing and observer wall time [s].
    pub(super) fn control_period(&mut self, tick: &TickOutcome) -> f64 {
        let mut observer_s = 0.0;
        for sub in 0..self.sensor_periods {
            let Some(period) = self.plant_period(sub == 0, tick) else {
                return observer_s;
            };
            if self.finished {
                break;
            }
            let t_obs = Instant::now();
            let sensed = self.sense(&period);
            observer_s += t_obs.elapsed().as_secs_f64();
            if self.finished {
                break;
            }
            if self.plant.state().step >= self.scenario.gait.steps {
                self.finished = true;
                break;
            }
            if sensed.tick_due {
                // a full period, or a touchdown: the held torque is in the
                // old labels, the next tick comes at once
                break;
            }
        }
        observer_s
    }

    /// The plant steps of one sensor period under the controller's command
    /// (through the sensors' delay line); the first of a control period
    /// logs the row. `None` when the plant dynamics failed.
    fn plant_period(&mut self, first: bool, tick: &TickOutcome) -> Option<Period> {
        let dt = self.scenario.simulation.dt;
        let cmd = self.controller.command();
        let tau = cmd.torques.to_labels(self.stance());
        let mut p = Period {
            applied: tau,
            phase: self.plant.state().phase,
            touchdown: None,
        };
        for k in 0..self.plant_steps {
            let s = *self.plant.state();
            if cmd.saturated {
                self.stats.saturated_steps += 1;
            }
            // the computation delay: the plant gets the torque commanded
            // d plant steps ago (sensors section; none by default)
            p.applied = match &mut self.sensing {
                Some(x) => x.delay.apply(&tau),
                None => tau,
            };
            if first && k == 0 {
                let td_true = self.lumped_disturbance();
                self.push_row(&s, &p.applied, &td_true, tick);
            }
            for j in 0..5 {
                self.stats.peak_torque[j] = self.stats.peak_torque[j].max(p.applied[j].abs());
            }
            let liftoff = self.controller.liftoff_at();
            let events = match self.plant.step(&p.applied, dt, liftoff) {
                Ok(e) => e,
                Err(PlantError::Dynamics { t, source }) => {
                    self.numerical_failure(t, s.step, format!("plant dynamics: {source}"));
                    return None;
                }
            };
            let o = *self.plant.outputs();
            self.stats.friction_iterations += o.friction_iterations;
            p.phase = o.integrated_phase;
            p.touchdown = self.plant_events(events);
            // at a touchdown the outputs were computed with the old torque
            // relabelled; the new torque comes with the next tick
            if p.touchdown.is_none() {
                self.physical_checks(&p.applied);
            }
            if self.finished || p.touchdown.is_some() {
                break;
            }
        }
        Some(p)
    }

    /// The sensor sample at the end of a period, handed to the controller:
    /// the measured state and the contact flags in the fixed frame, with
    /// the plant's exact facts (applied torque, integrated phase, located
    /// touchdown with the true state after it).
    fn sense(&mut self, p: &Period) -> Sensed {
        let after = *self.plant.state();
        let switched = p.touchdown.is_some();
        let meas = match &mut self.sensing {
            Some(x) => {
                if switched {
                    x.delay.leg_switch();
                }
                x.sensors
                    .sample(after.t, &after.theta, &after.thetadot, switched)
            }
            None => Measurement::new(after.theta, after.thetadot),
        };
        let stance = self.stance();
        let truth = Measurement::new(after.theta, after.thetadot);
        let facts = PlantFacts {
            applied: (!switched).then(|| JointTorques::from_labels(&p.applied, stance)),
            integrated_phase: Some(p.phase),
            touchdown: p.touchdown.map(|(t, foot_x)| ExactTouchdown {
                t,
                foot_x,
                joints: JointState::from_labels(&truth, stance),
            }),
        };
        let sample = Sample {
            t: after.t,
            joints: self.joint_state(&meas),
            contact: self.contact_flags(),
            facts,
        };
        let sensed = self.controller.sense(&sample);
        self.controller_events(&sensed.events, &after);
        sensed
    }

    /// Log what the controller reports (the plant logs its own touchdowns
    /// and lift-offs, with more detail, and its flags never contradict the
    /// phase machine); stops once the run has ended.
    fn controller_events(&mut self, events: &[ControllerEvent], after: &PlantState) {
        for e in events {
            if self.finished {
                break;
            }
            match e {
                ControllerEvent::Rephase { t, step } => self.event(
                    *t,
                    *step,
                    EventKind::Rephase,
                    format!("step {step} starts at the actual touchdown t = {t:.6} s"),
                ),
                ControllerEvent::RephaseFailed { t, step, error } => {
                    // a stale schedule would be tracked from here on: end the run
                    self.stats.rephase_failures += 1;
                    let msg = format!("the reference cannot be re-planned: {error}");
                    self.event(*t, *step, EventKind::RephaseFailed, msg);
                    let why =
                        format!("re-phasing failed at the touchdown at t = {t:.4} s: {error}");
                    self.fall(*t, step - 1, why);
                }
                ControllerEvent::BadMeasurement { detail, .. } => {
                    self.stats.bad_measurements += 1;
                    self.event(
                        after.t,
                        after.step,
                        EventKind::BadMeasurement,
                        format!(
                            "sensor sample dropped ({detail}): the observer holds its estimate"
                        ),
                    );
                }
                ControllerEvent::ObserverFailed { error, .. } => {
                    let why = format!("observer: {error}");
                    self.numerical_failure(after.t, after.step, why);
                }
                _ => {}
            }
        }
    }
}
