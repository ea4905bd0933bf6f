//! The plant's events and the physical checks of a run: touchdowns
//! (statistics, the landing impulse), lift-offs, falls, contact conditions,
//! the centre of pressure and joint limits.

use super::Simulation;
use crate::checks::{self, ContactRules, TIMERS};
use crate::log::EventKind;
use crate::plant::PlantEvent;
use biped_model::{Vec2, Vec5};

impl Simulation {
    /// Log the plant's events of one plant step; returns the touchdown's
    /// located time and landing-foot x when the legs switched (the
    /// controller hears of it with the next sample).
    pub(super) fn plant_events(&mut self, events: Vec<PlantEvent>) -> Option<(f64, f64)> {
        let mut touchdown = None;
        for e in events {
            match e {
                PlantEvent::Touchdown {
                    t,
                    step,
                    foot_x,
                    impulse,
                    kinetic_energy,
                    residual_height,
                    stance_impulse,
                } => {
                    let (planned, planned_x) = self
                        .reference()
                        .steps()
                        .get(step)
                        .map_or((f64::NAN, f64::NAN), |x| (x.touchdown, x.next_foot_x));
                    self.stats.touchdown_errors.push(t - planned);
                    self.stats.step_length_errors.push(foot_x - planned_x);
                    self.event(t, step, EventKind::Touchdown, format!(
                        "foot at x = {foot_x:.4} m (planned {planned_x:.4} m), planned t = {planned:.4} s, actual t = {t:.6} s (Δ = {:+.1} ms), impulse ({:.3}, {:.3}) N s, rear-foot impulse ({:.3}, {:.3}) N s, KE {:.4} → {:.4} J, residual height {residual_height:.2e} m",
                        (t - planned) * 1e3, impulse[0], impulse[1], stance_impulse[0], stance_impulse[1], kinetic_energy.0, kinetic_energy.1));
                    self.stats.min_rear_impulse =
                        self.stats.min_rear_impulse.min(stance_impulse[1]);
                    touchdown = Some((t, foot_x));
                    if let Some(cause) = self.impulse_violation(t, &impulse) {
                        self.stats.contact_violations += 1;
                        self.first_violation.get_or_insert_with(|| cause.clone());
                        self.event(t, step, EventKind::ContactViolation, cause.clone());
                        if self.scenario.plant.contact.end_run {
                            self.fall(t, step, cause);
                            continue;
                        }
                    }
                }
                PlantEvent::Liftoff { t, step, early } => {
                    let detail = if early {
                        "rear foot left early: normal force reached zero".to_string()
                    } else {
                        "scheduled lift-off".to_string()
                    };
                    self.event(t, step, EventKind::Liftoff, detail);
                }
            }
        }
        touchdown
    }

    /// A landing impulse a unilateral frictional contact cannot give (it
    /// acts at once: no tolerance), as the cause of the fall. The impulse on
    /// the other (old stance) foot is not checked: spec Section 9 keeps that
    /// foot pinned through the impact; it is logged and its smallest
    /// vertical value is in the summary (see docs/plant.md).
    pub(super) fn impulse_violation(&self, t: f64, landing: &Vec2) -> Option<String> {
        let mu = self.scenario.plant.ground_friction;
        if landing[1] <= 0.0 {
            Some(format!(
                "landing foot bounced at the touchdown at t = {t:.4} s: impulse Λ_y = {:.4} N s <= 0",
                landing[1]
            ))
        } else if landing[0].abs() > mu * landing[1] {
            Some(format!(
                "landing foot slipped at the touchdown at t = {t:.4} s: impulse |Λ_x| = {:.4} > μ Λ_y = {:.4} N s",
                landing[0].abs(),
                mu * landing[1]
            ))
        } else {
            None
        }
    }

    /// Falls, contact conditions (counted at their onset, timed, and ending
    /// the run when a supporting foot's lasts longer than the tolerance), the
    /// centre of pressure and joint limits after a plant step.
    pub(super) fn physical_checks(&mut self, tau: &Vec5) {
        let s = *self.plant.state();
        let dt = self.scenario.simulation.dt;
        let rules = ContactRules {
            mu: self.scenario.plant.ground_friction,
            foot: self.scenario.plant.foot,
        };
        let f = checks::check(
            &self.plant,
            tau,
            &rules,
            &self.scenario.simulation.fall,
            &self.scenario.controller.limits,
        );
        if let Some(reason) = f.fall {
            self.fall(s.t, s.step, reason);
        }
        if let Some(cop) = f.cop {
            self.stats.max_cop = self.stats.max_cop.max(cop.abs());
        }
        if !f.contact.is_empty() {
            self.stats.contact_violation_time += dt;
        }
        let tolerance = self.scenario.plant.contact.tolerance;
        let mut active = [false; TIMERS];
        for c in &f.contact {
            let Some(i) = c.timer() else { continue };
            active[i] = true;
            let since = *self.violation_since[i].get_or_insert(s.t);
            // each violating plant step counts in full
            let lasted = s.t - since + dt;
            if lasted > tolerance + 1e-12 && self.scenario.plant.contact.end_run {
                let cause = format!(
                    "{} {} at t = {since:.4} s: {} (violated for {:.1} ms, tolerance {:.1} ms)",
                    c.foot.name(),
                    c.failure.verb(),
                    c.detail,
                    lasted * 1e3,
                    tolerance * 1e3
                );
                self.fall(s.t, s.step, cause);
            }
        }
        for (since, on) in self.violation_since.iter_mut().zip(active) {
            if !on {
                *since = None;
            }
        }
        if self.contact.update(!f.contact.is_empty()) {
            self.stats.contact_violations += 1;
            let d = f
                .contact
                .iter()
                .map(|c| format!("{} {}: {}", c.foot.name(), c.failure.verb(), c.detail))
                .collect::<Vec<_>>()
                .join("; ");
            self.first_violation
                .get_or_insert_with(|| format!("at t = {:.4} s: {d}", s.t));
            self.event(s.t, s.step, EventKind::ContactViolation, d);
        }
        if self.joints.update(!f.joints.is_empty()) {
            self.stats.joint_limit_violations += 1;
            self.event(s.t, s.step, EventKind::JointLimit, f.joints.join("; "));
        }
    }
}
