//! [`BipedController`]: the [`ControlLaw`] behind a robot's interface —
//! the joint state of the left and right legs and the contact flags in,
//! the joint torques of the left and right legs out.
//!
//! Frames and signs are those of [`crate::frames`]. Internally the law
//! works in the labels of the current step (stance leg first); the
//! controller keeps the stance leg `S` (the other leg `W`) and maps every
//! sample and every command with exact sign permutations:
//!
//! ```text
//! (θ, θ̇) = (A_S a, A_S ȧ):   θ = ( a_shank,S, a_thigh,S, a_trunk, −a_thigh,W, −a_shank,W )
//! τ_fixed = B_S τ:            hip_S = −τ2, knee_S = τ1, ankle_S = τ0,
//!                             hip_W =  τ3, knee_W = τ4, ankle_W = 0
//! ```
//!
//! With `M` the left/right exchange, `A_Right M = A_Left` and
//! `B_Right = M B_Left`: a mirrored robot (mirrored samples, the other leg
//! standing first) gets the mirrored torques, bit for bit.
//!
//! ## The phase machine (from the contact flags)
//!
//! ```text
//!         rear flag falls (at the scheduled lift-off, or early)
//!   DSP ───────────────────────────────────────────────────────► SSP
//!    ▲                                                            │
//!    └──── swing flag rises (after it was seen cleared in SSP) ───┘
//!          touchdown: S ← W, step += 1, re-phase, relabel, tick now
//! ```
//!
//! * Double support: both flags set. The rear foot is the leg `W ≠ S`. It
//!   ends at the first sample whose rear flag is cleared (`early` when
//!   before the scheduled end of the DSP, [`Diagnostics::liftoff_at`]), or
//!   at the sample after the first one at or past the scheduled end (the
//!   controller commands the lift-off there, whatever the flag says: a
//!   foot that drags is the next rule's case). With
//!   [`LiftoffRule::RearFlag`] only the cleared flag ends it.
//! * Single support: a touchdown is the *rising edge* of the swing foot's
//!   flag: the flag must have been seen cleared at a sample of this single
//!   support before it counts. A swing flag still set after the lift-off
//!   (scuffing) is ignored ([`ControllerEvent::ContactIgnored`], once per
//!   step). A cleared stance flag (the stance foot lifted or slipped off)
//!   is reported once per onset and changes nothing.
//! * Neither flag set at the first sample, or only the non-stance foot: a
//!   `ContactIgnored` event; the machine starts in double support.
//!
//! ## The call sequence
//!
//! One call per sensor sample at the fixed sample period `T_s`
//! ([`ControllerSettings::sample_period`]); a control tick every
//! `n = round(T_c / T_s)` samples and at once after a touchdown:
//!
//! ```text
//! per sensor sample k (time t_k):
//!     sensed = ctrl.sense(&Sample { t_k, joints, contact, facts })
//!         // phase machine; observer over (t_{k−1}, t_k] with the torque
//!         // applied there; at a touchdown: leg switch, re-phasing
//!     if sensed.tick_due { ctrl.tick() }   // NMPC solve at (t_k, joints)
//!     out = ctrl.command()                 // τ = sat(τ_NMPC − R⁻ᵀT̂_d), fixed frame
//!     apply out.torques until t_{k+1}
//! ```
//!
//! [`BipedController::step`] is that sequence in one call. The first sample
//! starts the observer (`reset`) and always ticks.
//!
//! ## What an exact simulator may add ([`PlantFacts`])
//!
//! The sensors alone give the contact at the sample times. A simulator that
//! knows more may say so, field by field; each field replaces one estimate:
//!
//! * `applied`: the torque its actuators delivered over the last sample
//!   period (a delay line, a motor model) instead of the last command;
//! * `integrated_phase`: the contact phase it integrated the end of the
//!   period in, instead of the controller's rule (the phase of the previous
//!   sample, single support from the scheduled lift-off on);
//! * `touchdown`: the event-located impact time, the landing foot's world
//!   x and the state just after the impact, instead of the sample time,
//!   the stance-foot x advanced by the swing tip's (nominal-model) x and
//!   the measured state.
//!
//! walker-sim passes all three; this keeps its runs identical to the loop
//! it had before it used this interface.

mod io;

pub use io::{
    BuildError, ControllerEvent, ControllerSettings, Diagnostics, ExactTouchdown, LiftoffRule,
    Output, PlantFacts, Sample, Sensed,
};

use crate::frames::{JointState, JointTorques, Leg};
use crate::law::{ControlLaw, SenseError, SensorEvent, TickOutcome};
use biped_model::{generalized_to_actuator, BipedModel, Phase, Vec5};
use ndo::Measurement;
use nmpc_core::prediction::join;
use nmpc_core::{SolveStatus, TickInput};
use std::time::Instant;
use traj_gen::Reference;

/// Touchdown rule: the phase machine's state.
#[derive(Debug, Clone, Copy)]
struct Machine {
    stance: Leg,
    phase: Phase,
    step: usize,
    /// The swing flag has been seen cleared in this single support.
    swing_seen_off: bool,
    /// A "still touching" swing flag has been reported in this step.
    scuff_reported: bool,
    /// The stance flag was cleared at the last sample.
    stance_off: bool,
    /// World x of the stance foot (estimated without exact touchdowns) [m].
    stance_x: f64,
}

/// The whole walking controller behind a left/right interface. See the
/// module documentation for the frames, the phase machine and the call
/// sequence.
pub struct BipedController {
    law: ControlLaw,
    model: BipedModel,
    sample_period: f64,
    samples_per_tick: usize,
    liftoff_rule: LiftoffRule,
    machine: Machine,
    /// Time, measurement (labels of the current stance) and contact of the
    /// last sample; `None` before the first good one.
    last: Option<(f64, Measurement)>,
    since_tick: usize,
    /// The torque of the last command (labels).
    last_tau: Vec5,
    last_tick: Option<TickOutcome>,
    tick_time_s: f64,
}

impl BipedController {
    /// Build the controller for the nominal `model` and the reference gait
    /// (in the labels of step 0, whose stance leg is
    /// `settings.initial_stance`).
    ///
    /// # Errors
    /// [`BuildError`]: the law's settings, or a sample period that does not
    /// divide the control period.
    pub fn new(
        model: BipedModel,
        settings: &ControllerSettings,
        reference: Reference,
    ) -> Result<Self, BuildError> {
        let (ts, tc) = (settings.sample_period, settings.law.control_period);
        let ratio = tc / ts;
        let n = ratio.round();
        if !(ts > 0.0 && ts.is_finite() && n >= 1.0 && (ratio - n).abs() <= 1e-9 * n) {
            return Err(BuildError::SamplePeriod {
                sample_period: ts,
                control_period: tc,
            });
        }
        let initial = Measurement::new(reference.initial_theta(), reference.initial_thetadot());
        let law = ControlLaw::new(model.clone(), &settings.law, reference, &initial)?;
        Ok(Self {
            law,
            model,
            sample_period: ts,
            samples_per_tick: n as usize,
            liftoff_rule: settings.liftoff,
            machine: Machine {
                stance: settings.initial_stance,
                phase: Phase::Dsp,
                step: 0,
                swing_seen_off: false,
                scuff_reported: false,
                stance_off: false,
                stance_x: 0.0,
            },
            last: None,
            since_tick: 0,
            last_tau: Vec5::zeros(),
            last_tick: None,
            tick_time_s: 0.0,
        })
    }

    /// One sensor sample: [`Self::sense`], [`Self::tick`] when due, then
    /// [`Self::command`].
    pub fn step(&mut self, sample: &Sample) -> Output {
        let sensed = self.sense(sample);
        let tick = sensed.tick_due.then(|| self.tick());
        let mut out = self.command();
        out.events = sensed.events;
        out.tick = tick;
        out
    }

    /// The sample's work: the phase machine, the observer over the period
    /// that ends now, and at a touchdown the leg switch (stance, observer,
    /// and at the next tick the NMPC iterate) and the re-phasing of the
    /// reference. Never fails: what it cannot use is an event — a
    /// non-finite value (the observer holds its estimate; the tick holds the
    /// last NMPC torque), or a time that is not finite or not after the last
    /// sample's (the whole sample is dropped: no phase change, no tick).
    pub fn sense(&mut self, sample: &Sample) -> Sensed {
        let mut ev = Vec::new();
        let t0 = Instant::now();
        let (tick_due, touchdown) = match self.last {
            _ if !sample.t.is_finite() => {
                let detail = format!("t = {}", sample.t);
                ev.push(ControllerEvent::BadMeasurement {
                    t: sample.t,
                    detail,
                });
                (false, false)
            }
            Some((t_prev, _)) if sample.t <= t_prev => {
                let detail = format!("t = {}: not after the last sample's t = {t_prev}", sample.t);
                ev.push(ControllerEvent::BadMeasurement {
                    t: sample.t,
                    detail,
                });
                (false, false)
            }
            None => (self.start(sample, &mut ev), false),
            Some((t_prev, _)) => self.advance(sample, t_prev, &mut ev),
        };
        Sensed {
            events: ev,
            tick_due,
            touchdown,
            observer_time_s: t0.elapsed().as_secs_f64(),
        }
    }

    /// The control tick at the last sample (the NMPC solve, and the
    /// preparation of the next tick). A non-finite sample runs no solve: the
    /// last `τ_NMPC` is held (`bad_measurement`, fallback).
    pub fn tick(&mut self) -> TickOutcome {
        let t0 = Instant::now();
        let out = self.law.tick(&self.tick_input());
        self.since_tick = 0;
        self.tick_time_s = t0.elapsed().as_secs_f64();
        self.last_tick = Some(out.clone());
        out
    }

    /// The torque to apply now, `sat(τ_NMPC − R⁻ᵀ T̂_d)`, in the fixed frame
    /// and in labels, with the diagnostics.
    pub fn command(&mut self) -> Output {
        let a = self.law.actuation();
        self.last_tau = a.tau;
        Output {
            torques: JointTorques::from_labels(&a.tau, self.machine.stance),
            tau: a.tau,
            saturated: a.saturated,
            diagnostics: self.diagnostics(),
            events: Vec::new(),
            tick: None,
        }
    }

    /// The inputs of the next tick: the last sample's time and measured
    /// state (labels), the step and the phase at that sample.
    pub fn tick_input(&self) -> TickInput {
        let (t, m) = self.last.unwrap_or((
            0.0,
            Measurement::new(Vec5::repeat(f64::NAN), Vec5::repeat(f64::NAN)),
        ));
        TickInput {
            t,
            step: self.machine.step,
            phase: self.machine.phase,
            x0: join(&m.theta, &m.thetadot),
        }
    }

    /// The state and last solve.
    pub fn diagnostics(&self) -> Diagnostics {
        let tick = self.last_tick.as_ref();
        let ctl = tick.map(|o| &o.control);
        let td = self.law.estimate();
        Diagnostics {
            t: self.last.map_or(0.0, |l| l.0),
            step: self.machine.step,
            stance: self.machine.stance,
            phase: self.machine.phase,
            liftoff_at: self.liftoff_at(),
            status: ctl.map_or(SolveStatus::NumericalFailure, |c| c.status),
            fallback: ctl.is_none_or(|c| c.fallback),
            solve_time_s: ctl
                .and_then(|c| c.report.as_ref())
                .map_or(0.0, |r| r.solve_time),
            preparation_time_s: tick.map_or(0.0, |o| o.preparation_time_s),
            tick_time_s: self.tick_time_s,
            tau_nmpc: self.law.tau_nmpc(),
            td_hat: td,
            compensation: JointTorques::from_labels(
                &generalized_to_actuator(&td),
                self.machine.stance,
            ),
        }
    }

    /// Scheduled end of the double support of the current step [s]
    /// (+∞ after the last step).
    pub fn liftoff_at(&self) -> f64 {
        self.law
            .reference()
            .steps()
            .get(self.machine.step)
            .map_or(f64::INFINITY, |s| s.liftoff)
    }

    /// The stance leg.
    pub fn stance(&self) -> Leg {
        self.machine.stance
    }

    /// The contact phase at the last sample.
    pub fn phase(&self) -> Phase {
        self.machine.phase
    }

    /// Step index (touchdowns so far).
    pub fn step_index(&self) -> usize {
        self.machine.step
    }

    /// Samples per control tick `n = T_c / T_s`.
    pub fn samples_per_tick(&self) -> usize {
        self.samples_per_tick
    }

    /// The sample period `T_s` [s].
    pub fn sample_period(&self) -> f64 {
        self.sample_period
    }

    /// The control law inside (NMPC, observer, reference).
    pub fn law(&self) -> &ControlLaw {
        &self.law
    }

    /// The nominal model.
    pub fn model(&self) -> &BipedModel {
        &self.model
    }

    /// The first sample: start the observer, the phase from the flags.
    fn start(&mut self, sample: &Sample, ev: &mut Vec<ControllerEvent>) -> bool {
        let t = sample.t;
        let m = &mut self.machine;
        let c = sample.contact;
        m.phase = match (c.of(m.stance), c.of(m.stance.other())) {
            (true, true) => Phase::Dsp,
            (true, false) => {
                m.swing_seen_off = true;
                Phase::Ssp
            }
            (false, rear) => {
                let (leg, reason) = if rear {
                    (
                        m.stance.other(),
                        "only the non-stance foot is down at the start",
                    )
                } else {
                    (m.stance, "no foot is down at the start")
                };
                ev.push(ControllerEvent::ContactIgnored { t, leg, reason });
                Phase::Dsp
            }
        };
        let meas = sample.joints.to_labels(m.stance);
        match self.law.reset_observer(&meas) {
            Ok(()) => {}
            Err(SenseError::BadMeasurement(_)) => {
                let detail = sample.joints.first_non_finite().unwrap_or_default();
                ev.push(ControllerEvent::BadMeasurement { t, detail });
                // the observer starts at the next good sample; the tick
                // holds the (zero) torque
                self.last = None;
                return true;
            }
            Err(e) => ev.push(ControllerEvent::ObserverFailed {
                t,
                error: e.to_string(),
            }),
        }
        self.last = Some((t, meas));
        true
    }

    /// A later sample: the phase machine, then the observer.
    fn advance(
        &mut self,
        sample: &Sample,
        t_prev: f64,
        ev: &mut Vec<ControllerEvent>,
    ) -> (bool, bool) {
        self.since_tick += 1;
        let t = sample.t;
        // the double support ends with the period after the sample at or
        // past the scheduled lift-off (the controller commands it there)
        let scheduled = self.machine.phase == Phase::Dsp
            && self.liftoff_rule == LiftoffRule::Scheduled
            && t_prev >= self.liftoff_at() - 1e-9;
        // the phase over (t_prev, t]: the simulator's, else the previous
        // sample's, single support from the scheduled lift-off on
        let integrated = sample.facts.integrated_phase.unwrap_or(
            if self.machine.phase == Phase::Dsp && !scheduled {
                Phase::Dsp
            } else {
                Phase::Ssp
            },
        );
        if self.contact_flags(sample, scheduled, ev) {
            self.leg_switch(sample, ev);
            return (true, true);
        }
        let meas = sample.joints.to_labels(self.machine.stance);
        let applied = sample
            .facts
            .applied
            .map_or(self.last_tau, |a| a.to_labels(self.machine.stance));
        let event = SensorEvent::Integrated {
            applied,
            phase: integrated,
            dt: self.sample_period,
        };
        self.observe(t, &sample.joints, &meas, event, ev);
        (self.since_tick >= self.samples_per_tick, false)
    }

    /// Update the phase machine from the flags (`scheduled`: the double
    /// support has reached its scheduled end); true at a touchdown.
    fn contact_flags(
        &mut self,
        sample: &Sample,
        scheduled: bool,
        ev: &mut Vec<ControllerEvent>,
    ) -> bool {
        let (t, c) = (sample.t, sample.contact);
        let liftoff_at = self.liftoff_at();
        let m = &mut self.machine;
        let (stance, other) = (m.stance, m.stance.other());
        let stance_off = !c.of(stance);
        if stance_off && !m.stance_off {
            ev.push(ControllerEvent::ContactIgnored {
                t,
                leg: stance,
                reason: "the stance foot is off the ground",
            });
        }
        m.stance_off = stance_off;
        match m.phase {
            Phase::Dsp => {
                if scheduled || !c.of(other) {
                    ev.push(ControllerEvent::Liftoff {
                        t,
                        leg: other,
                        early: t < liftoff_at - 1e-9,
                    });
                    m.phase = Phase::Ssp;
                    m.swing_seen_off = !c.of(other);
                }
                false
            }
            Phase::Ssp if !c.of(other) => {
                m.swing_seen_off = true;
                false
            }
            Phase::Ssp if m.swing_seen_off => true,
            Phase::Ssp => {
                if !m.scuff_reported {
                    m.scuff_reported = true;
                    ev.push(ControllerEvent::ContactIgnored {
                        t,
                        leg: other,
                        reason: "the swing foot has not left the ground since the lift-off",
                    });
                }
                false
            }
        }
    }

    /// The touchdown: stance ← landing leg, re-phase, relabel the observer.
    fn leg_switch(&mut self, sample: &Sample, ev: &mut Vec<ControllerEvent>) {
        let old = self.machine;
        let landing = old.stance.other();
        let (t_td, foot_x, state) = match sample.facts.touchdown {
            Some(x) => (x.t, x.foot_x, x.joints),
            None => {
                // the landing foot relative to the stance foot, old labels
                let before = sample.joints.angles.to_labels(old.stance);
                let tip = self.model.points(&before).tip;
                (sample.t, old.stance_x + tip[0], sample.joints)
            }
        };
        ev.push(ControllerEvent::Touchdown {
            t: t_td,
            leg: landing,
            step: old.step,
        });
        self.machine = Machine {
            stance: landing,
            phase: Phase::Dsp,
            step: old.step + 1,
            swing_seen_off: false,
            scuff_reported: false,
            stance_off: false,
            stance_x: foot_x,
        };
        let after = state.to_labels(landing);
        match self.law.touchdown(t_td, old.step, foot_x, &after) {
            None => {}
            Some(Ok(())) => ev.push(ControllerEvent::Rephase {
                t: t_td,
                step: old.step + 1,
            }),
            Some(Err(e)) => ev.push(ControllerEvent::RephaseFailed {
                t: t_td,
                step: old.step + 1,
                error: e.to_string(),
            }),
        }
        let meas = sample.joints.to_labels(landing);
        self.observe(sample.t, &sample.joints, &meas, SensorEvent::LegSwitch, ev);
    }

    /// Run the observer on a measurement (labels) and keep it for the tick.
    fn observe(
        &mut self,
        t: f64,
        joints: &JointState,
        meas: &Measurement,
        event: SensorEvent,
        ev: &mut Vec<ControllerEvent>,
    ) {
        match self.law.sense(meas, event) {
            Ok(()) => {}
            Err(SenseError::BadMeasurement(_)) => ev.push(ControllerEvent::BadMeasurement {
                t,
                detail: joints.first_non_finite().unwrap_or_default(),
            }),
            Err(e) => ev.push(ControllerEvent::ObserverFailed {
                t,
                error: e.to_string(),
            }),
        }
        self.last = Some((t, *meas));
    }
}
