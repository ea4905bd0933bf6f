//! The sampled reference: step plans, schedule, sampling and re-phasing.

use crate::gait::{
    project_dsp_velocity, Context, GaitError, GaitParams, InitialState, INITIAL_FOOT_TOLERANCE,
};
use crate::ik::inverse_kinematics;
use crate::plan::{check_knees, check_plan, plan_steps, schedule_of, Start, StepPlan};
use crate::poly::Kin1;
use biped_model::{relative_angles, switch_vector, BipedModel, JointPoints, Phase, Vec2, Vec5};
use serde::{Deserialize, Serialize};

mod rephase;

pub use rephase::MeasuredStart;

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
        let (theta0, given, pts) = check_initial_state(model, init)?;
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
        r.check_reproduces_initial_state()?;
        Ok(r)
    }

    /// θ_d(0) = θ(0) and θ̇_d(0) = θ̇(0) (projected): the inverse kinematics
    /// reproduces the initial state (angles given in (−180°, 180°]).
    fn check_reproduces_initial_state(&self) -> Result<(), GaitError> {
        let (theta0, thetadot0) = (self.theta0, self.thetadot0);
        let s0 = self.plans[0].sample(&self.model, 0.0, Context::Reference)?;
        let err_theta = (s0.theta - theta0).amax();
        let err_rate = (s0.thetadot - thetadot0).amax();
        if err_theta > 1e-9 || err_rate > 1e-9 * (1.0 + thetadot0.amax()) {
            return Err(GaitError::InitialState {
                reason: format!(
                    "the inverse kinematics does not reproduce it (angle error {err_theta:.3e} rad, \
                     rate error {err_rate:.3e} rad/s): use angles in (-180°, 180°]"
                ),
            });
        }
        Ok(())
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

/// The initial state's checks of [`Reference::new`]: finite, knees bent
/// forward, a double-support posture with the rear foot behind the stance
/// foot, the hip above the ground. Returns θ(0), the given θ̇(0) and the
/// joint points.
fn check_initial_state(
    model: &BipedModel,
    init: &InitialState,
) -> Result<(Vec5, Vec5, JointPoints), GaitError> {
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
    Ok((theta0, given, pts))
}
