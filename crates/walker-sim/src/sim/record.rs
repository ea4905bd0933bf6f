//! The log and statistics of a run: what a tick's solve did (counts,
//! events, kept failures, soft-limit slack), the log row of each control
//! period, and the summary at the end.

use super::setup::arr5;
use super::{FailedTick, RunResult, Simulation, MAX_FAILURES_KEPT, SLACK_EVENT_THRESHOLD};
use crate::log::{describe, worst_suffix, EventKind, LogRow};
use crate::plant::PlantState;
use crate::sensors::Sensing;
use crate::stats::{RunFacts, RunStatus};
use biped_control::{sample_labels, TickOutcome};
use biped_model::{switch_vector, Phase, Vec5};
use nmpc_core::SolveStatus;

impl Simulation {
    /// True lumped disturbance as seen by the nominal model:
    /// `D̄ θ̈ + H̄ + Ḡ − T̄ − Jᵀλ` (λ the true rear-foot force in DSP).
    pub(super) fn lumped_disturbance(&self) -> Vec5 {
        let s = self.plant.state();
        let o = self.plant.outputs();
        let m = &self.nominal;
        let mut td = m.inverse_dynamics_ssp(&s.theta, &s.thetadot, &o.thetaddot) - o.applied;
        if s.phase == Phase::Dsp {
            td -= m.tip_jacobian(&s.theta).transpose() * o.lambda;
        }
        td
    }

    /// Count and log what the tick's solve did.
    pub(super) fn record_tick(&mut self, st: &PlantState, tick: &TickOutcome) {
        let out = &tick.control;
        if let Some(bad) = &tick.bad_measurement {
            self.stats.bad_measurements += 1;
            self.stats.fallbacks += 1;
            let msg = format!(
                "tick: non-finite measured state ({bad}); held the last NMPC torque {:?}",
                arr5(&out.tau)
            );
            self.event(st.t, st.step, EventKind::BadMeasurement, msg);
            return;
        }
        if !out.status.is_usable() {
            self.stats.solver_failures += 1;
            if self.failures.len() < MAX_FAILURES_KEPT {
                self.failures.push(FailedTick {
                    t: st.t,
                    step: st.step,
                    status: out.status,
                    instance: self.law().controller().ocp().to_instance(None),
                });
            }
            let msg = format!(
                "status {} {}{}",
                out.status.as_str(),
                out.error.clone().unwrap_or_default(),
                worst_suffix(out.report.as_ref())
            );
            self.event(st.t, st.step, EventKind::SolverFailure, msg);
        } else if matches!(
            out.status,
            SolveStatus::MaxIterations | SolveStatus::TimeLimit
        ) {
            // usable but not converged: say how far from it, and where
            self.stats.not_converged += 1;
            if let Some(r) = out.report.as_ref() {
                let msg = format!(
                    "status {} after {} iterations: KKT residual {:.3e}, max violation {:.3e}{}",
                    out.status.as_str(),
                    r.iterations,
                    r.kkt_residual,
                    r.max_violation,
                    worst_suffix(Some(r))
                );
                self.event(st.t, st.step, EventKind::SolverNotConverged, msg);
            }
        }
        self.record_slack(st, tick);
        if out.fallback {
            self.stats.fallbacks += 1;
            self.event(
                st.t,
                st.step,
                EventKind::Fallback,
                format!("applied fallback torque {:?}", arr5(&out.tau)),
            );
        }
    }

    /// Soft limits: log the slack, count the ticks, and mark where a
    /// relaxation starts (with the relaxed limits by name) and ends. Only a
    /// plan that is applied counts: a failed tick (fallback torque, or no
    /// report) leaves the slack state as it was.
    pub(super) fn record_slack(&mut self, st: &PlantState, tick: &TickOutcome) {
        let out = &tick.control;
        let Some(r) = out.report.as_ref().filter(|_| !out.fallback) else {
            return;
        };
        let slack = r.max_slack;
        let relaxed = slack > SLACK_EVENT_THRESHOLD;
        let was_relaxed = self.last_slack > SLACK_EVENT_THRESHOLD;
        if relaxed {
            self.stats.soft_limit_ticks += 1;
            self.stats.max_slack = self.stats.max_slack.max(slack);
            if !was_relaxed {
                let d = describe(&r.worst_slacks);
                self.event(st.t, st.step, EventKind::SoftLimitRelaxed, d);
            }
        } else if was_relaxed {
            self.event(
                st.t,
                st.step,
                EventKind::SoftLimitRestored,
                "every soft limit holds in the plan again".into(),
            );
        }
        self.last_slack = slack;
    }

    pub(super) fn push_row(
        &mut self,
        s: &PlantState,
        tau: &Vec5,
        td_true: &Vec5,
        tick: &TickOutcome,
    ) {
        let r = sample_labels(self.reference(), s.step, s.t);
        // the nominal schedule's reference, in this step's labels
        let nom = self.nominal_reference.sample(s.t);
        let nominal = if (nom.step + s.step) % 2 == 1 {
            switch_vector(&nom.theta)
        } else {
            nom.theta
        };
        let p = self.plant.model().points(&s.theta);
        let out = &tick.control;
        let report = out.report.as_ref();
        let times = report.map(|r| r.times).unwrap_or_default();
        self.rows.push(LogRow {
            t: s.t,
            phase: s.phase,
            step: s.step,
            theta: arr5(&s.theta),
            thetadot: arr5(&s.thetadot),
            theta_ref: arr5(&r.theta),
            theta_ref_nominal: arr5(&nominal),
            tau: arr5(tau),
            tau_nmpc: arr5(&self.law().tau_nmpc()),
            td_true: arr5(td_true),
            td_hat: arr5(&self.law().estimate()),
            hip: [s.stance_foot[0] + p.hip[0], p.hip[1]],
            tip: [s.stance_foot[0] + p.tip[0], p.tip[1]],
            stance_foot_x: s.stance_foot[0],
            solve_ms: report.map(|r| r.solve_time * 1e3).unwrap_or(0.0),
            prep_ms: 1e3 * tick.preparation_time_s,
            linearize_ms: times.linearize * 1e3,
            qp_ms: times.qp * 1e3,
            line_search_ms: times.line_search * 1e3,
            observer_ms: 0.0,
            max_slack: self.last_slack,
            status: out.status,
            iterations: report.map(|r| r.iterations).unwrap_or(0),
            warm: out.warm,
            fallback: out.fallback,
            theta_meas: self.sensing.as_ref().map(|x| arr5(&x.sensors.last().theta)),
            thetadot_meas: self
                .sensing
                .as_ref()
                .map(|x| arr5(&x.sensors.last().thetadot)),
        });
    }

    /// Close the run and compute the summary.
    pub fn finish(self) -> RunResult {
        let st = self.plant.state();
        let planned = self.scenario.gait.steps;
        let (status, cause) = if let Some(r) = &self.fell {
            (RunStatus::Fell, Some(r.clone()))
        } else if let Some(r) = &self.numerical {
            (RunStatus::NumericalFailure, Some(r.clone()))
        } else if st.step >= planned && self.stats.contact_violations == 0 {
            (RunStatus::Completed, None)
        } else if st.step >= planned {
            let first = self.first_violation.clone().unwrap_or_default();
            (
                RunStatus::CompletedWithViolations,
                Some(format!(
                    "{} contact violations over {:.1} ms in total, the first {first}",
                    self.stats.contact_violations,
                    self.stats.contact_violation_time * 1e3
                )),
            )
        } else {
            (
                RunStatus::Incomplete,
                Some(format!(
                    "time ran out at t = {:.3} s after {} of {planned} steps",
                    st.t, st.step
                )),
            )
        };
        let facts = RunFacts {
            scenario: self.scenario.name.clone(),
            backend: self.law().controller().backend_name().to_string(),
            ndo: self.law().observer_feedback(),
            status,
            fall_reason: self.fell.clone(),
            cause,
            steps_completed: st.step,
            steps_planned: self.scenario.gait.steps,
            sim_time_s: st.t,
            wall_time_s: self.wall,
            initial_velocity_correction: self.init_correction,
        };
        let mut summary = self.stats.summary(facts, &self.rows);
        summary.sensing = self.sensing.as_ref().map(Sensing::summary);
        RunResult {
            rows: self.rows,
            events: self.events,
            summary,
            scenario: self.scenario,
            failures: self.failures,
        }
    }
}
