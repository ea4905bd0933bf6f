//! The sampled reference: step plans, schedule, sampling and re-phasing.

use crate::gait::{
    project_dsp_velocity, Context, GaitError, GaitParams, InitialState, INITIAL_FOOT_TOLERANCE,
    KNEE_MAX, KNEE_MIN, VALIDATION_DT,
};
use crate::ik::{inverse_kinematics, inverse_kinematics_full, TaskState};
use crate::poly::{Kin1, Poly};
use biped_model::{relative_angles, switch_vector, BipedModel, Phase, Vec2, Vec5};
use serde::{Deserialize, Serialize};

/// Downward acceleration of the swing-tip reference after a scheduled
/// touchdown that has not happened yet ("late touchdown") (m/s²): the tip
/// reference continues as `y = −½ a (t − t_td)²` with x held, so it keeps
/// pushing the foot towards the ground with continuous position and velocity.
pub const LATE_TOUCHDOWN_ACCEL: f64 = 1.0;

/// The schedule of one step: step k occupies `[start, touchdown)`, double
/// support on `[start, liftoff)`, single support on `[liftoff, touchdown)`.
/// Foot positions are world x (m) (the ground is y = 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepSchedule {
    /// Step index k.
    pub index: usize,
    /// Start of the step (touchdown that ended step k − 1, or 0) (s).
    pub start: f64,
    /// Scheduled lift-off of the rear foot (s).
    pub liftoff: f64,
    /// Touchdown that ends the step (scheduled, or actual after
    /// [`Reference::rephase_touchdown`]) (s).
    pub touchdown: f64,
    /// World x of the stance foot (legs 1–2, the front foot of the double support).
    pub stance_foot_x: f64,
    /// World x of the rear foot (tip of legs 4–5 during the double support).
    pub rear_foot_x: f64,
    /// World x where the swing foot lands (planned, or actual after re-phasing).
    pub next_foot_x: f64,
}

/// The measured configuration a re-phasing starts from
/// ([`Reference::rephase_touchdown_from`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredStart {
    /// Hip position, world frame (m).
    pub hip: Vec2,
    /// Hip velocity (m/s).
    pub hip_vel: Vec2,
    /// Trunk angle θ₃ (rad).
    pub trunk: f64,
    /// Trunk rate (rad/s).
    pub trunk_rate: f64,
}

/// The reference at one instant, in the labels of its step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefSample {
    /// Time (s).
    pub t: f64,
    /// Contact mode.
    pub phase: Phase,
    /// Step index (equal to the number of steps in the final double support).
    pub step: usize,
    /// θ_d (rad).
    pub theta: Vec5,
    /// θ̇_d (rad/s).
    pub thetadot: Vec5,
    /// θ̈_d (rad/s²).
    pub thetaddot: Vec5,
    /// Hip, world frame (m).
    pub hip: Vec2,
    /// Tip of legs 4–5, world frame (m).
    pub tip: Vec2,
    /// Stance foot, world frame (m).
    pub stance_foot: Vec2,
}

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
    hip_x: Poly,
    hip_y: Poly,
    trunk: Poly,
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
fn check_knees(s: &RefSample, context: Context) -> Result<(), GaitError> {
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

/// A reference gait: joint-angle references θ_d(t) with analytic θ̇_d, θ̈_d,
/// the phase schedule, and re-phasing at the actual touchdowns.
///
/// See the crate documentation for the mathematics.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    model: BipedModel,
    gait: GaitParams,
    theta0: Vec5,
    thetadot0: Vec5,
    thetadot0_given: Vec5,
    plans: Vec<StepPlan>,
    schedule: Vec<StepSchedule>,
    /// The final double support (held still), at `end_time`.
    hold: RefSample,
}

impl Reference {
    /// Build and validate the reference of `gait` starting at `init`.
    ///
    /// The initial state must be a double-support posture with the knees
    /// bent forward and the rear foot (tip of legs 4–5) behind the stance
    /// foot and on the ground within [`INITIAL_FOOT_TOLERANCE`]. Its rates
    /// are projected onto `J θ̇ = 0` ([`project_dsp_velocity`]); the first
    /// step starts at the forward kinematics of that state and blends into
    /// the periodic gait by the end of the first step, so that θ_d(0) = θ(0)
    /// and θ̇_d(0) = the projected θ̇(0).
    ///
    /// The first step enters the periodic double support where the periodic
    /// hip x (relative to the front foot) equals the initial one:
    /// `e = clamp((x_hip(0) − hip_offset) / v, 0, dsp_duration)` of it has
    /// elapsed, so its lift-off is at `dsp_duration − e` and its touchdown at
    /// `step_period − e` (the seed's state in the paper gait: e = 0.22 s). With
    /// `e = dsp_duration` the rear foot lifts off at t = 0 (phase SSP).
    ///
    /// # Errors
    /// [`GaitError`] from [`GaitParams::validate`], a rejected initial state
    /// ([`GaitError::InitialState`]), or the dense check of the whole
    /// reference (IK failure or knee limit, naming time, step and joint).
    pub fn new(
        model: &BipedModel,
        gait: &GaitParams,
        init: &InitialState,
    ) -> Result<Self, GaitError> {
        gait.validate(model)?;
        let bad = |reason: String| GaitError::InitialState { reason };
        for (k, v) in init.theta_deg.iter().enumerate() {
            if !v.is_finite() {
                return Err(bad(format!("theta_deg[{k}] = {v} is not finite")));
            }
        }
        for (k, v) in init.thetadot.iter().enumerate() {
            if !v.is_finite() {
                return Err(bad(format!("thetadot[{k}] = {v} is not finite")));
            }
        }
        let theta0 = init.theta();
        let given = init.thetadot();
        let q = relative_angles(&theta0);
        if q[1] <= 0.0 || q[4] <= 0.0 {
            return Err(bad(format!(
                "the knees must be bent forward (q1 = θ1 − θ2 = {:.4} rad, q4 = θ4 − θ5 = {:.4} rad, both must be > 0)",
                q[1], q[4]
            )));
        }
        let pts = model.points(&theta0);
        if pts.tip.y.abs() > INITIAL_FOOT_TOLERANCE {
            return Err(bad(format!(
                "not a double-support posture: the rear foot (tip of legs 4-5) is at height {:.2} mm, \
                 it must be on the ground within {} mm",
                pts.tip.y * 1e3,
                INITIAL_FOOT_TOLERANCE * 1e3
            )));
        }
        if pts.tip.x >= 0.0 {
            return Err(bad(format!(
                "the rear foot (tip of legs 4-5) is at x = {:.4} m, it must be behind the stance foot (x < 0)",
                pts.tip.x
            )));
        }
        if pts.hip.y <= 0.0 {
            return Err(bad(format!(
                "the hip is at height {:.4} m, below the ground",
                pts.hip.y
            )));
        }
        let thetadot0 = project_dsp_velocity(model, &theta0, &given);
        let hip_vel = model.hip_jacobian(&theta0) * thetadot0;
        // Enter the periodic double support where its hip x equals the initial one.
        let elapsed =
            ((pts.hip.x - gait.hip_offset) / gait.speed()).clamp(0.0, gait.dsp_duration());
        let start = Start {
            index: 0,
            t: 0.0,
            elapsed,
            stance_x: 0.0,
            rear: pts.tip,
            hip: [
                Kin1::new(pts.hip.x, hip_vel.x, 0.0),
                Kin1::new(pts.hip.y, hip_vel.y, 0.0),
            ],
            trunk: Kin1::new(theta0[2], thetadot0[2], 0.0),
        };
        let plans = plan_steps(gait, &start, gait.steps);
        let schedule = plans.iter().map(schedule_of).collect();
        let mut r = Reference {
            model: model.clone(),
            gait: *gait,
            theta0,
            thetadot0,
            thetadot0_given: given,
            plans,
            schedule,
            hold: dummy_sample(),
        };
        for k in 0..r.plans.len() {
            check_plan(
                model,
                &r.plans[k],
                r.schedule[k].touchdown,
                Context::Reference,
            )?;
        }
        r.hold = r.final_hold()?;
        let s0 = r.plans[0].sample(model, 0.0, Context::Reference)?;
        let err_theta = (s0.theta - theta0).amax();
        let err_rate = (s0.thetadot - thetadot0).amax();
        if err_theta > 1e-9 || err_rate > 1e-9 * (1.0 + thetadot0.amax()) {
            return Err(bad(format!(
                "the inverse kinematics does not reproduce it (angle error {err_theta:.3e} rad, \
                 rate error {err_rate:.3e} rad/s): use angles in (-180°, 180°]"
            )));
        }
        Ok(r)
    }

    /// The state of the final double support, held still after the last touchdown.
    fn final_hold(&self) -> Result<RefSample, GaitError> {
        let last = self.plans.len() - 1;
        let sch = &self.schedule[last];
        let plan = &self.plans[last];
        let t = sch.touchdown;
        let hip = Vec2::new(plan.hip_x.eval_extended(t).p, plan.hip_y.eval_extended(t).p);
        let trunk = plan.trunk.eval_extended(t).p;
        let stance = Vec2::new(sch.next_foot_x, 0.0);
        let rear = Vec2::new(sch.stance_foot_x, 0.0);
        let step = self.plans.len();
        let theta = inverse_kinematics(&self.model, hip - stance, rear - stance, trunk).map_err(
            |source| GaitError::Ik {
                context: Context::FinalStance,
                t,
                step,
                phase: Phase::Dsp,
                source,
            },
        )?;
        let s = RefSample {
            t,
            phase: Phase::Dsp,
            step,
            theta,
            thetadot: Vec5::zeros(),
            thetaddot: Vec5::zeros(),
            hip,
            tip: rear,
            stance_foot: stance,
        };
        check_knees(&s, Context::FinalStance)?;
        Ok(s)
    }

    /// The model the reference was built for.
    pub fn model(&self) -> &BipedModel {
        &self.model
    }

    /// The gait parameters.
    pub fn gait(&self) -> &GaitParams {
        &self.gait
    }

    /// θ(0) (rad).
    pub fn initial_theta(&self) -> Vec5 {
        self.theta0
    }

    /// θ̇(0) after the projection onto the rear-foot constraint (rad/s)
    /// (equal to θ̇_d(0)).
    pub fn initial_thetadot(&self) -> Vec5 {
        self.thetadot0
    }

    /// The correction the projection applied to the given θ̇(0) (projected − given).
    pub fn initial_velocity_correction(&self) -> Vec5 {
        self.thetadot0 - self.thetadot0_given
    }

    /// The step schedule.
    pub fn steps(&self) -> &[StepSchedule] {
        &self.schedule
    }

    /// The last touchdown, where the gait ends (s).
    pub fn end_time(&self) -> f64 {
        self.schedule.last().map_or(0.0, |s| s.touchdown)
    }

    /// Index of the step in progress at `t`: the k with
    /// `start_k ≤ t < touchdown_k` (0 before the start; the number of steps
    /// from [`Reference::end_time`] on, the final double support).
    pub fn step_at(&self, t: f64) -> usize {
        if t >= self.end_time() {
            return self.schedule.len();
        }
        self.schedule
            .partition_point(|s| s.start <= t)
            .saturating_sub(1)
    }

    /// Contact mode at `t` according to the schedule.
    pub fn phase_at(&self, t: f64) -> Phase {
        let k = self.step_at(t);
        match self.schedule.get(k) {
            Some(s) if t >= s.liftoff => Phase::Ssp,
            _ => Phase::Dsp,
        }
    }

    /// The first scheduled touchdown strictly after `t`.
    pub fn next_touchdown_after(&self, t: f64) -> Option<f64> {
        self.schedule.iter().map(|s| s.touchdown).find(|&td| td > t)
    }

    /// The first scheduled lift-off strictly after `t`.
    pub fn next_liftoff_after(&self, t: f64) -> Option<f64> {
        self.schedule.iter().map(|s| s.liftoff).find(|&lo| lo > t)
    }

    /// The reference at `t` according to the schedule.
    ///
    /// Before 0 it extrapolates step 0 backwards (hip and trunk along their
    /// constant-acceleration extension, rear foot fixed); from
    /// [`Reference::end_time`] on it is the final double support held still
    /// (zero rates; `step` = number of steps, labels after the last leg
    /// switch). A non-finite `t` gives the sample at 0. Never NaN: inside
    /// `[0, end_time]` the reference was validated at construction; should
    /// an evaluation fail anyway, the validated posture at the start of that
    /// step is returned with zero rates.
    pub fn sample(&self, t: f64) -> RefSample {
        let t = if t.is_finite() { t } else { 0.0 };
        match self.try_sample(t) {
            Ok(s) => s,
            Err(_) => {
                let k = self.step_at(t).min(self.plans.len() - 1);
                let plan = &self.plans[k];
                match plan.sample(&self.model, plan.start, Context::Reference) {
                    Ok(s) => RefSample {
                        t,
                        thetadot: Vec5::zeros(),
                        thetaddot: Vec5::zeros(),
                        ..s
                    },
                    Err(_) => RefSample { t, ..self.hold },
                }
            }
        }
    }

    /// The reference at `t` according to the schedule, reporting failures.
    ///
    /// # Errors
    /// [`GaitError::NonFiniteTime`], or [`GaitError::Ik`] if the
    /// extrapolation before 0 leaves the workspace.
    pub fn try_sample(&self, t: f64) -> Result<RefSample, GaitError> {
        if !t.is_finite() {
            return Err(GaitError::NonFiniteTime { t });
        }
        let k = self.step_at(t);
        if k >= self.plans.len() {
            return Ok(RefSample { t, ..self.hold });
        }
        self.plans[k].sample(&self.model, t, Context::Reference)
    }

    /// The pieces of step `step` evaluated at any `t`, in that step's labels.
    ///
    /// Inside the step this equals [`Reference::sample`]. Past the step's
    /// planned touchdown (the plant has not touched down yet) the swing tip
    /// continues downwards, `y = −½ a (t − t_td)²` with
    /// `a =` [`LATE_TOUCHDOWN_ACCEL`] and x held, and the hip and trunk
    /// continue along the constant-acceleration extension of their
    /// polynomials (phase reported as SSP). Before the step start the hip
    /// and trunk extrapolate backwards with the rear foot fixed (DSP).
    ///
    /// # Errors
    /// [`GaitError::NoSuchStep`], [`GaitError::NonFiniteTime`], or
    /// [`GaitError::Ik`] when the extrapolation leaves the workspace (naming
    /// the time and the leg).
    pub fn sample_step(&self, step: usize, t: f64) -> Result<RefSample, GaitError> {
        if !t.is_finite() {
            return Err(GaitError::NonFiniteTime { t });
        }
        let plan = self.plans.get(step).ok_or(GaitError::NoSuchStep {
            step,
            steps: self.plans.len(),
        })?;
        plan.sample(&self.model, t, Context::Reference)
    }

    /// The touchdown that ends step `step` happened at `t_actual` with the
    /// landing foot at world x `landed_foot_world_x`.
    ///
    /// The schedule of `step` now ends at `t_actual`; the steps after it
    /// are planned again from `t_actual`: the new stance foot at
    /// `landed_foot_world_x`, the rear foot at the old stance foot, the hip
    /// and trunk starting from the old reference's position, velocity and
    /// acceleration at `t_actual` (so the hip has no jump beyond the
    /// relabelling), blending into the periodic gait by the end of the next
    /// step; the remaining steps keep `step_period`. On error the reference
    /// is left unchanged.
    ///
    /// # Errors
    /// [`GaitError::NoSuchStep`]; [`GaitError::Rephase`] for a non-finite
    /// argument, a touchdown before the lift-off of `step`, or a landing
    /// point not ahead of the stance foot; the dense check of the re-planned
    /// steps ([`GaitError::Ik`], [`GaitError::JointLimit`]).
    pub fn rephase_touchdown(
        &mut self,
        step: usize,
        t_actual: f64,
        landed_foot_world_x: f64,
    ) -> Result<(), GaitError> {
        self.rephase_touchdown_with(step, t_actual, landed_foot_world_x, None)
    }

    /// As [`Reference::rephase_touchdown`], but the re-planned steps start
    /// from the measured configuration at the touchdown instead of the old
    /// reference's extrapolation: the hip at `measured.hip` (world) with
    /// velocity `measured.hip_vel` and zero acceleration, the trunk at
    /// `measured.trunk` with rate `measured.trunk_rate`. With the rear foot
    /// at the old stance foot and the stance foot where the foot landed, the
    /// re-planned reference then equals the measured angles at `t_actual`
    /// (no jump for the controller to track, however late the touchdown).
    ///
    /// # Errors
    /// As [`Reference::rephase_touchdown`], and [`GaitError::Rephase`] for a
    /// non-finite measured value.
    pub fn rephase_touchdown_from(
        &mut self,
        step: usize,
        t_actual: f64,
        landed_foot_world_x: f64,
        measured: &MeasuredStart,
    ) -> Result<(), GaitError> {
        let values = [
            measured.hip.x,
            measured.hip.y,
            measured.hip_vel.x,
            measured.hip_vel.y,
            measured.trunk,
            measured.trunk_rate,
        ];
        if let Some(v) = values.iter().find(|v| !v.is_finite()) {
            return Err(GaitError::Rephase {
                field: "measured",
                value: *v,
                reason: "the measured hip and trunk must be finite".into(),
            });
        }
        self.rephase_touchdown_with(step, t_actual, landed_foot_world_x, Some(measured))
    }

    fn rephase_touchdown_with(
        &mut self,
        step: usize,
        t_actual: f64,
        landed_foot_world_x: f64,
        measured: Option<&MeasuredStart>,
    ) -> Result<(), GaitError> {
        let n = self.plans.len();
        if step >= n {
            return Err(GaitError::NoSuchStep { step, steps: n });
        }
        let sch = self.schedule[step];
        if !t_actual.is_finite() || t_actual <= sch.liftoff {
            return Err(GaitError::Rephase {
                field: "t_actual",
                value: t_actual,
                reason: format!(
                    "a touchdown ending step {step} must come after its lift-off at {:.4} s",
                    sch.liftoff
                ),
            });
        }
        if !landed_foot_world_x.is_finite() || landed_foot_world_x <= sch.stance_foot_x {
            return Err(GaitError::Rephase {
                field: "landed_foot_world_x",
                value: landed_foot_world_x,
                reason: format!(
                    "the landing foot must be ahead of the stance foot at x = {:.4} m",
                    sch.stance_foot_x
                ),
            });
        }
        let r = self.clone();
        let plan = &r.plans[step];
        let (hip, trunk) = match measured {
            Some(m) => (
                [
                    Kin1::new(m.hip.x, m.hip_vel.x, 0.0),
                    Kin1::new(m.hip.y, m.hip_vel.y, 0.0),
                ],
                Kin1::new(m.trunk, m.trunk_rate, 0.0),
            ),
            None => (
                [
                    plan.hip_x.eval_extended(t_actual),
                    plan.hip_y.eval_extended(t_actual),
                ],
                plan.trunk.eval_extended(t_actual),
            ),
        };
        let start = Start {
            index: step + 1,
            t: t_actual,
            elapsed: 0.0,
            stance_x: landed_foot_world_x,
            rear: Vec2::new(plan.stance_x, 0.0),
            hip,
            trunk,
        };
        // From a measured start a late touchdown may leave the hip too far
        // ahead for the full double support (the rear knee would straighten
        // before the lift-off): the re-planned step then lifts off earlier,
        // its double support shortened by a quarter of it at a time (the
        // step ends that much earlier, catching up with the schedule).
        let fractions: &[f64] = if measured.is_some() {
            &[0.0, 0.25, 0.5, 0.75, 1.0]
        } else {
            &[0.0]
        };
        let mut first_error = None;
        for &f in fractions {
            let start = Start {
                elapsed: f * r.gait.dsp_duration(),
                ..start
            };
            match self.replanned(&r, step, n, &start, t_actual, landed_foot_world_x) {
                Ok(done) => {
                    *self = done;
                    return Ok(());
                }
                Err(e) => {
                    first_error.get_or_insert(e);
                }
            }
        }
        Err(first_error.unwrap_or(GaitError::NoSuchStep { step, steps: n }))
    }

    /// `base` with the steps after `step` planned again from `start`, checked.
    fn replanned(
        &self,
        base: &Reference,
        step: usize,
        n: usize,
        start: &Start,
        t_actual: f64,
        landed_foot_world_x: f64,
    ) -> Result<Reference, GaitError> {
        let mut r = base.clone();
        let replanned = plan_steps(&r.gait, start, n);
        r.plans.truncate(step + 1);
        r.plans.extend(replanned);
        r.schedule.truncate(step + 1);
        r.schedule[step].touchdown = t_actual;
        r.schedule[step].next_foot_x = landed_foot_world_x;
        r.schedule
            .extend(r.plans[step + 1..].iter().map(schedule_of));
        for k in step..n {
            check_plan(
                &r.model,
                &r.plans[k],
                r.schedule[k].touchdown,
                Context::Reference,
            )?;
        }
        r.hold = r.final_hold()?;
        Ok(r)
    }

    /// Relabel a sample of the end of a step into the labels of the next
    /// step (spec Section 10): `θ → T_switch θ`, rates and accelerations
    /// likewise, the tip becomes the new stance foot.
    pub fn switch_labels(s: &RefSample) -> RefSample {
        RefSample {
            t: s.t,
            phase: Phase::Dsp,
            step: s.step + 1,
            theta: switch_vector(&s.theta),
            thetadot: switch_vector(&s.thetadot),
            thetaddot: switch_vector(&s.thetaddot),
            hip: s.hip,
            tip: s.stance_foot,
            stance_foot: s.tip,
        }
    }
}

fn schedule_of(p: &StepPlan) -> StepSchedule {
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

fn dummy_sample() -> RefSample {
    RefSample {
        t: 0.0,
        phase: Phase::Dsp,
        step: 0,
        theta: Vec5::zeros(),
        thetadot: Vec5::zeros(),
        thetaddot: Vec5::zeros(),
        hip: Vec2::zeros(),
        tip: Vec2::zeros(),
        stance_foot: Vec2::zeros(),
    }
}
