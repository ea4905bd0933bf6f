//! Step plans: the polynomial pieces of each step (hip, trunk, swing tip),
//! planned from a start condition, sampled through the inverse kinematics,
//! and checked densely against the knee limits.

use crate::gait::{Context, GaitError, GaitParams, KNEE_MAX, KNEE_MIN, VALIDATION_DT};
use crate::ik::{inverse_kinematics_full, TaskState};
use crate::poly::{Kin1, Poly};
use crate::reference::{RefSample, StepSchedule, LATE_TOUCHDOWN_ACCEL};
use biped_model::{relative_angles, BipedModel, Phase, Vec2};

/// Where the planning of a run of steps starts.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Start {
    pub index: usize,
    pub t: f64,
    /// Time of the first step's double support already elapsed at `t`
    /// (in `[0, dsp_duration]`): the first step is that much shorter.
    pub elapsed: f64,
    pub stance_x: f64,
    pub rear: Vec2,
    pub hip: [Kin1; 2],
    pub trunk: Kin1,
}

/// The polynomial pieces of one step (world frame).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StepPlan {
    pub index: usize,
    pub start: f64,
    pub liftoff: f64,
    /// Planned touchdown (end of the polynomials).
    pub touchdown: f64,
    pub stance_x: f64,
    pub rear: Vec2,
    pub next_x: f64,
    pub(crate) hip_x: Poly,
    pub(crate) hip_y: Poly,
    pub(crate) trunk: Poly,
    swing_x: Poly,
    swing_y: Poly,
    bump: Poly,
}

/// Plan steps `start.index .. n` from a start condition.
pub(crate) fn plan_steps(gait: &GaitParams, start: &Start, n: usize) -> Vec<StepPlan> {
    let period = gait.step_period;
    let ssp = period - gait.dsp_duration();
    let mut stance_x = start.stance_x;
    let mut rear = start.rear;
    let mut hip = start.hip;
    let mut trunk = start.trunk;
    let trunk_end = Kin1::new(gait.trunk_angle, 0.0, 0.0);
    let mut out = Vec::with_capacity(n.saturating_sub(start.index));
    let elapsed = start.elapsed.clamp(0.0, gait.dsp_duration());
    // Start time of step `i`; the touchdown of step i is exactly the start of i + 1.
    let start_time = |i: usize| {
        if i == start.index {
            start.t
        } else {
            start.t + (period - elapsed) + (i - start.index - 1) as f64 * period
        }
    };
    for index in start.index..n {
        let t0 = start_time(index);
        let td = start_time(index + 1);
        let dur = td - t0;
        let lo = (td - ssp).max(t0);
        let next_x = start.stance_x + (index - start.index + 1) as f64 * gait.step_length;
        let hip_end = gait.periodic_hip(next_x);
        out.push(StepPlan {
            index,
            start: t0,
            liftoff: lo,
            touchdown: td,
            stance_x,
            rear,
            next_x,
            hip_x: Poly::hermite(t0, dur, hip[0], hip_end[0]),
            hip_y: Poly::hermite(t0, dur, hip[1], hip_end[1]),
            trunk: Poly::hermite(t0, dur, trunk, trunk_end),
            swing_x: Poly::hermite(
                lo,
                td - lo,
                Kin1::new(rear.x, 0.0, 0.0),
                Kin1::new(next_x, 0.0, 0.0),
            ),
            swing_y: Poly::hermite(lo, td - lo, Kin1::new(rear.y, 0.0, 0.0), Kin1::default()),
            bump: Poly::bump(lo, td - lo, gait.clearance),
        });
        rear = Vec2::new(stance_x, 0.0);
        stance_x = next_x;
        hip = hip_end;
        trunk = trunk_end;
    }
    out
}

impl StepPlan {
    /// Hip (x, y) and trunk at `t` along the (extended) polynomials.
    pub(crate) fn kinematics_at(&self, t: f64) -> ([Kin1; 2], Kin1) {
        (
            [self.hip_x.eval_extended(t), self.hip_y.eval_extended(t)],
            self.trunk.eval_extended(t),
        )
    }

    /// Task-space state (world frame) and phase at any `t` (extrapolating).
    fn task_world(&self, t: f64) -> (Phase, [Kin1; 2], [Kin1; 2], Kin1) {
        let hip = [self.hip_x.eval_extended(t), self.hip_y.eval_extended(t)];
        let trunk = self.trunk.eval_extended(t);
        let (phase, tip) = if t < self.liftoff {
            (
                Phase::Dsp,
                [
                    Kin1::new(self.rear.x, 0.0, 0.0),
                    Kin1::new(self.rear.y, 0.0, 0.0),
                ],
            )
        } else if t <= self.touchdown {
            (
                Phase::Ssp,
                [
                    self.swing_x.eval_raw(t),
                    self.swing_y.eval_raw(t).add(self.bump.eval_raw(t)),
                ],
            )
        } else {
            let dt = t - self.touchdown;
            (
                Phase::Ssp,
                [
                    Kin1::new(self.next_x, 0.0, 0.0),
                    Kin1::new(
                        -0.5 * LATE_TOUCHDOWN_ACCEL * dt * dt,
                        -LATE_TOUCHDOWN_ACCEL * dt,
                        -LATE_TOUCHDOWN_ACCEL,
                    ),
                ],
            )
        };
        (phase, hip, tip, trunk)
    }

    /// The reference of this step at `t`.
    pub(crate) fn sample(
        &self,
        model: &BipedModel,
        t: f64,
        context: Context,
    ) -> Result<RefSample, GaitError> {
        let (phase, hip, tip, trunk) = self.task_world(t);
        let stance = Vec2::new(self.stance_x, 0.0);
        let v = |k: [Kin1; 2], f: fn(Kin1) -> f64| Vec2::new(f(k[0]), f(k[1]));
        let hip_p = v(hip, |k| k.p);
        let tip_p = v(tip, |k| k.p);
        let task = TaskState {
            hip: hip_p - stance,
            hip_vel: v(hip, |k| k.v),
            hip_acc: v(hip, |k| k.a),
            tip: tip_p - stance,
            tip_vel: v(tip, |k| k.v),
            tip_acc: v(tip, |k| k.a),
            trunk: trunk.p,
            trunk_rate: trunk.v,
            trunk_acc: trunk.a,
        };
        let js = inverse_kinematics_full(model, &task).map_err(|source| GaitError::Ik {
            context,
            t,
            step: self.index,
            phase,
            source,
        })?;
        Ok(RefSample {
            t,
            phase,
            step: self.index,
            theta: js.theta,
            thetadot: js.thetadot,
            thetaddot: js.thetaddot,
            hip: hip_p,
            tip: tip_p,
            stance_foot: stance,
        })
    }
}

/// Check the knee limits of a sample.
pub(crate) fn check_knees(s: &RefSample, context: Context) -> Result<(), GaitError> {
    let q = relative_angles(&s.theta);
    for (k, joint) in [(1, "stance knee q1"), (4, "swing knee q4")] {
        if !(KNEE_MIN..=KNEE_MAX).contains(&q[k]) {
            return Err(GaitError::JointLimit {
                context,
                t: s.t,
                step: s.step,
                phase: s.phase,
                joint,
                value: q[k],
                min: KNEE_MIN,
                max: KNEE_MAX,
            });
        }
    }
    let finite = s
        .theta
        .iter()
        .chain(s.thetadot.iter())
        .chain(s.thetaddot.iter())
        .all(|x| x.is_finite());
    if !finite {
        return Err(GaitError::Ik {
            context,
            t: s.t,
            step: s.step,
            phase: s.phase,
            source: crate::ik::IkError::NonFinite {
                what: "joint state",
            },
        });
    }
    Ok(())
}

/// Densely sample a step plan on `[start, until]` (at most [`VALIDATION_DT`]
/// apart, plus the lift-off instant) and check the inverse kinematics and the
/// knee limits; the first violation is returned.
pub(crate) fn check_plan(
    model: &BipedModel,
    plan: &StepPlan,
    until: f64,
    context: Context,
) -> Result<(), GaitError> {
    let span = until - plan.start;
    let n = (span / VALIDATION_DT).ceil().max(1.0) as usize;
    let mut times: Vec<f64> = (0..=n)
        .map(|i| plan.start + span * i as f64 / n as f64)
        .collect();
    if plan.liftoff < until {
        let pos = times.partition_point(|&t| t < plan.liftoff);
        times.insert(pos, plan.liftoff);
    }
    for t in times {
        let s = plan.sample(model, t, context)?;
        check_knees(&s, context)?;
    }
    Ok(())
}

pub(crate) fn schedule_of(p: &StepPlan) -> StepSchedule {
    StepSchedule {
        index: p.index,
        start: p.start,
        liftoff: p.liftoff,
        touchdown: p.touchdown,
        stance_foot_x: p.stance_x,
        rear_foot_x: p.rear.x,
        next_foot_x: p.next_x,
    }
}
