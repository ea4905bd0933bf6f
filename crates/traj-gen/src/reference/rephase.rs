//! Re-phasing at the actual touchdown: the steps after it planned again
//! from the landing (or from the measured configuration).

use super::Reference;
use crate::gait::{Context, GaitError};
use crate::plan::{check_plan, plan_steps, schedule_of, Start};
use crate::poly::Kin1;
use biped_model::Vec2;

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

impl MeasuredStart {
    /// Hip (x, y) and trunk as start conditions of a plan: the measured
    /// position and velocity, zero acceleration.
    fn kinematics(&self) -> ([Kin1; 2], Kin1) {
        (
            [
                Kin1::new(self.hip.x, self.hip_vel.x, 0.0),
                Kin1::new(self.hip.y, self.hip_vel.y, 0.0),
            ],
            Kin1::new(self.trunk, self.trunk_rate, 0.0),
        )
    }
}

impl Reference {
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
        self.check_rephase(step, t_actual, landed_foot_world_x)?;
        let r = self.clone();
        let plan = &r.plans[step];
        let (hip, trunk) = match measured {
            Some(m) => m.kinematics(),
            None => plan.kinematics_at(t_actual),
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

    /// The arguments of a re-phasing: `step` exists, the touchdown comes after
    /// its lift-off, the landing foot is ahead of its stance foot.
    fn check_rephase(
        &self,
        step: usize,
        t_actual: f64,
        landed_foot_world_x: f64,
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
        Ok(())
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
        // Checked densely: the step that just ended (its touchdown moved to
        // `t_actual`) and the first step planned again (from the landing or
        // the measured configuration). The steps after that are the gait's
        // periodic step translated in x and t (`plan_steps` starts each from
        // the periodic hip, the nominal trunk, a rear foot one step length
        // behind and the full double support), the shape `Reference::new`
        // checked for every step of the initial plan; re-checking them at
        // each touchdown cost about 10 % of a closed-loop walk (docs/benchmarks.md).
        for k in step..n.min(step + 2) {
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
}
