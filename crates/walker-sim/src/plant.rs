//! The simulated robot: the hybrid model with its own ("true") parameters,
//! joint friction, pushes, event-located touchdown, impact, leg switch, DSP
//! with Baumgarte drift control, and lift-off.
//!
//! Integration: classical RK4 over each plant step `h`, subdivided where the
//! smoothed Coulomb friction is stiff. Its slope at zero rate is
//! `k = coulomb / ε + viscous` (500.6 N m s/rad for the seed's friction with
//! ε = 0.01 rad/s), and the fastest mode of `θ̈ = −D⁻¹ Sᵀ K S θ̇` (`S = I` on
//! absolute rates, `S = R` on relative ones) has the rate
//! `λ ≤ k · tr(S D⁻¹ Sᵀ)` (≈ 21 000 1/s at the seed's posture), outside
//! RK4's stability interval (`h λ ≤ 2.78`) for any `h` above ~0.13 ms. A step
//! is *stiff* when a friction rate can come within `3ε` of zero during it
//! (the interval from the rate at the step start to its first-order
//! prediction `v + h v̇` at the end, widened by `3ε`); a stiff step is split
//! into `n = ⌈h λ / 2⌉` equal RK4 substeps. Elsewhere the slope is below
//! `coulomb · sech²(3) / ε + viscous ≈ 5.6` N m s/rad and one RK4 step of
//! up to 5 ms is well inside the stability interval.

use crate::scenario::{FrictionKind, FrictionSettings, Push, PushPoint, SimSettings};
use biped_model::{
    actuator_to_generalized, r_matrix, switch_legs, BipedData, BipedModel, DynamicsError, Phase,
    Vec2, Vec5,
};
use thiserror::Error;

/// A failure of the plant integration.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum PlantError {
    /// The dynamics failed (non-finite state, singular matrix).
    #[error("plant dynamics at t = {t:.4} s: {source}")]
    Dynamics {
        /// Time.
        t: f64,
        /// Cause.
        source: DynamicsError,
    },
}

/// Something that happened during a plant step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlantEvent {
    /// The swing tip touched the ground: impact and leg switch applied.
    Touchdown {
        /// Located time [s].
        t: f64,
        /// Index of the step that ended.
        step: usize,
        /// World x of the landed foot [m].
        foot_x: f64,
        /// Impulse on the landing foot (x, y) [N s].
        impulse: Vec2,
        /// Kinetic energy before and after the impact [J].
        kinetic_energy: (f64, f64),
        /// Residual tip height at the located time [m].
        residual_height: f64,
        /// Impulse on the supporting (old stance) foot during the impact,
        /// `M Δv_com − Λ` (x, y) [N s]; it must push (y ≥ 0) for that foot
        /// to stay down.
        stance_impulse: Vec2,
    },
    /// The rear foot left the ground.
    Liftoff {
        /// Time [s].
        t: f64,
        /// Step index.
        step: usize,
        /// True if it left before the schedule because λ_y reached 0.
        early: bool,
    },
}

/// The plant's hybrid state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState {
    /// Time [s].
    pub t: f64,
    /// Angles (labels of the current step).
    pub theta: Vec5,
    /// Rates.
    pub thetadot: Vec5,
    /// Contact phase.
    pub phase: Phase,
    /// Step index (number of touchdowns so far).
    pub step: usize,
    /// World position of the stance foot.
    pub stance_foot: Vec2,
    /// World position where the rear (constrained) foot is held in DSP.
    pub rear_foot: Vec2,
}

/// Forces and disturbances at the end of a plant step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantOutputs {
    /// Accelerations.
    pub thetaddot: Vec5,
    /// Rear-foot force in DSP (zero in SSP) [N].
    pub lambda: Vec2,
    /// Stance-foot ground reaction `M (p̈_com + g ŷ) − λ − ΣF_push` [N].
    pub stance_force: Vec2,
    /// Sum of the pushes acting at the end of the step (world) [N].
    pub push_force: Vec2,
    /// The contact phase the step was integrated in (DSP or SSP; at a
    /// scheduled lift-off the plant switches to SSP before it integrates).
    pub integrated_phase: Phase,
    /// RK4 substeps the step was split into (1 where friction is not stiff).
    pub substeps: usize,
    /// External generalized disturbance (friction + pushes) [N m].
    pub external: Vec5,
    /// Generalized actuator torque `Rᵀτ` under which these outputs were
    /// computed (relabelled by `T_switch` after a touchdown).
    pub applied: Vec5,
}

impl Default for PlantOutputs {
    fn default() -> Self {
        Self {
            thetaddot: Vec5::zeros(),
            lambda: Vec2::zeros(),
            stance_force: Vec2::zeros(),
            push_force: Vec2::zeros(),
            external: Vec5::zeros(),
            applied: Vec5::zeros(),
            integrated_phase: Phase::Dsp,
            substeps: 1,
        }
    }
}

/// Largest `h λ` of a stiff RK4 substep (RK4's real stability interval ends
/// at −2.785).
const STIFF_H_LAMBDA: f64 = 2.0;

/// A friction rate within this many smoothing widths ε of zero makes a step stiff.
const STIFF_MARGIN: f64 = 3.0;

/// The simulated robot.
#[derive(Debug, Clone)]
pub struct Plant {
    model: BipedModel,
    data: BipedData,
    state: PlantState,
    friction: FrictionSettings,
    pushes: Vec<Push>,
    baumgarte: [f64; 2],
    arm_height: f64,
    armed: bool,
    outputs: PlantOutputs,
}

impl Plant {
    /// A plant at `state` with the true `model`.
    pub fn new(
        model: BipedModel,
        state: PlantState,
        friction: FrictionSettings,
        pushes: Vec<Push>,
        sim: &SimSettings,
    ) -> Self {
        let data = BipedData::new(&model);
        Self {
            model,
            data,
            state,
            friction,
            pushes,
            baumgarte: sim.baumgarte,
            arm_height: sim.touchdown_arm_height,
            armed: false,
            outputs: PlantOutputs::default(),
        }
    }

    /// The true model.
    pub fn model(&self) -> &BipedModel {
        &self.model
    }

    /// Current state.
    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// Outputs of the last step.
    pub fn outputs(&self) -> &PlantOutputs {
        &self.outputs
    }

    /// Whether touchdown detection is armed (the swing foot has risen).
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// Sum of the pushes acting at `t` (world frame) [N].
    pub fn push_force(&self, t: f64) -> Vec2 {
        self.pushes
            .iter()
            .filter(|p| t >= p.start && t < p.start + p.duration)
            .map(|p| Vec2::new(p.force[0], p.force[1]))
            .sum()
    }

    /// RK4 substeps for a step of length `h` from `(θ, θ̇)` (see the module
    /// documentation): 1 unless a friction rate may pass within `3ε` of zero.
    fn substeps_for(
        &mut self,
        phase: Phase,
        t: f64,
        theta: &Vec5,
        thetadot: &Vec5,
        torque: &Vec5,
        h: f64,
    ) -> Result<usize, DynamicsError> {
        let f = self.friction;
        if f.kind == FrictionKind::None || f.coulomb == 0.0 {
            return Ok(1);
        }
        let acc = self.accel(phase, t, theta, thetadot, torque)?;
        let r = r_matrix();
        let (v0, v1) = match f.kind {
            FrictionKind::Relative => (r * thetadot, r * (thetadot + acc * h)),
            _ => (*thetadot, thetadot + acc * h),
        };
        let w = STIFF_MARGIN * f.smoothing;
        let stiff = (0..5).any(|i| v0[i].min(v1[i]) - w < 0.0 && v0[i].max(v1[i]) + w > 0.0);
        if !stiff {
            return Ok(1);
        }
        let dinv = self
            .model
            .mass_matrix(theta)
            .try_inverse()
            .ok_or(DynamicsError::Singular("plant mass matrix"))?;
        let trace = match f.kind {
            FrictionKind::Relative => (r * dinv * r.transpose()).trace(),
            _ => dinv.trace(),
        };
        let lambda = (f.coulomb / f.smoothing + f.viscous) * trace;
        let n = (h * lambda / STIFF_H_LAMBDA).ceil();
        Ok(if n.is_finite() {
            n.clamp(1.0, 1e4) as usize
        } else {
            1
        })
    }

    /// External generalized force at `t`: friction (−T_f) plus pushes.
    pub fn external_torque(&self, t: f64, theta: &Vec5, thetadot: &Vec5) -> Vec5 {
        let f = &self.friction;
        let sgn = |v: f64| (v / f.smoothing).tanh();
        let mut td = match f.kind {
            FrictionKind::None => Vec5::zeros(),
            FrictionKind::Absolute => -thetadot.map(|v| f.coulomb * sgn(v) + f.viscous * v),
            FrictionKind::Relative => {
                let r = r_matrix();
                let qd = r * thetadot;
                -(r.transpose() * qd.map(|v| f.coulomb * sgn(v) + f.viscous * v))
            }
        };
        for p in &self.pushes {
            if t >= p.start && t < p.start + p.duration {
                let j = match p.point {
                    PushPoint::Hip => self.model.hip_jacobian(theta),
                    PushPoint::TrunkTop => self.model.point_jacobian(2, self.model.l[2], theta),
                };
                td += j.transpose() * Vec2::new(p.force[0], p.force[1]);
            }
        }
        td
    }

    fn accel(
        &mut self,
        phase: Phase,
        t: f64,
        theta: &Vec5,
        thetadot: &Vec5,
        torque: &Vec5,
    ) -> Result<Vec5, DynamicsError> {
        let total = torque + self.external_torque(t, theta, thetadot);
        match phase {
            Phase::Ssp => {
                self.model
                    .forward_dynamics(&mut self.data, Phase::Ssp, theta, thetadot, &total)
            }
            Phase::Dsp => {
                let [alpha, beta] = self.baumgarte;
                let tip = self.model.points(theta).tip;
                let target = self.state.rear_foot - self.state.stance_foot;
                let j = self.model.tip_jacobian(theta);
                let bias = -(j * thetadot) * (2.0 * alpha) - (tip - target) * (beta * beta);
                self.model.forward_dynamics_dsp_biased(
                    &mut self.data,
                    theta,
                    thetadot,
                    &total,
                    &bias,
                )
            }
        }
    }

    /// Integrate over `h` with RK4, split into the substeps the friction
    /// needs; returns the state and the number of substeps.
    fn integrate(
        &mut self,
        phase: Phase,
        t: f64,
        theta: &Vec5,
        thetadot: &Vec5,
        torque: &Vec5,
        h: f64,
    ) -> Result<(Vec5, Vec5, usize), DynamicsError> {
        let n = self.substeps_for(phase, t, theta, thetadot, torque, h)?;
        let hs = h / n as f64;
        let (mut th, mut thd) = (*theta, *thetadot);
        for i in 0..n {
            (th, thd) = self.rk4(phase, t + i as f64 * hs, &th, &thd, torque, hs)?;
        }
        Ok((th, thd, n))
    }

    fn rk4(
        &mut self,
        phase: Phase,
        t: f64,
        theta: &Vec5,
        thetadot: &Vec5,
        torque: &Vec5,
        h: f64,
    ) -> Result<(Vec5, Vec5), DynamicsError> {
        let a1 = self.accel(phase, t, theta, thetadot, torque)?;
        let (p2, v2) = (theta + thetadot * (0.5 * h), thetadot + a1 * (0.5 * h));
        let a2 = self.accel(phase, t + 0.5 * h, &p2, &v2, torque)?;
        let (p3, v3) = (theta + v2 * (0.5 * h), thetadot + a2 * (0.5 * h));
        let a3 = self.accel(phase, t + 0.5 * h, &p3, &v3, torque)?;
        let (p4, v4) = (theta + v3 * h, thetadot + a3 * h);
        let a4 = self.accel(phase, t + h, &p4, &v4, torque)?;
        let th = theta + (thetadot + (v2 + v3) * 2.0 + v4) * (h / 6.0);
        let thd = thetadot + (a1 + (a2 + a3) * 2.0 + a4) * (h / 6.0);
        if !th.iter().chain(thd.iter()).all(|v| v.is_finite()) {
            return Err(DynamicsError::NonFinite("plant state"));
        }
        Ok((th, thd))
    }

    /// Advance by `h` under constant actuator torque `tau`. `liftoff_time` is
    /// the scheduled lift-off of the current step (DSP ends there).
    ///
    /// A touchdown ends the step early, at the located impact time, right
    /// after the leg switch: the torque was computed in the old labels, so the
    /// caller must choose a new one before integrating on.
    ///
    /// # Errors
    /// [`PlantError`] when the dynamics fail.
    pub fn step(
        &mut self,
        tau: &Vec5,
        h: f64,
        liftoff_time: f64,
    ) -> Result<Vec<PlantEvent>, PlantError> {
        let mut events = Vec::new();
        let torque = actuator_to_generalized(tau);
        let t0 = self.state.t;
        let wrap = |source| PlantError::Dynamics { t: t0, source };
        if self.state.phase == Phase::Dsp && t0 >= liftoff_time - 1e-9 {
            self.state.phase = Phase::Ssp;
            self.armed = false;
            events.push(PlantEvent::Liftoff {
                t: t0,
                step: self.state.step,
                early: false,
            });
        }
        let s = self.state;
        let (th1, thd1, substeps) = self
            .integrate(s.phase, t0, &s.theta, &s.thetadot, &torque, h)
            .map_err(wrap)?;
        let mut touched: Option<f64> = None;
        let (mut th, mut thd) = (th1, thd1);
        if s.phase == Phase::Ssp {
            let y1 = self.model.points(&th1).tip[1];
            let vy1 = (self.model.tip_jacobian(&th1) * thd1)[1];
            if self.armed && y1 < 0.0 && vy1 < 0.0 {
                let crossing = self
                    .locate_touchdown(&s, &torque, (th1, thd1, h, y1))
                    .map_err(wrap)?;
                let (event, sw) = self.touchdown(crossing).map_err(wrap)?;
                events.push(event);
                th = sw.theta;
                thd = sw.thetadot;
                touched = Some(t0 + crossing.2);
            } else if y1 > self.arm_height {
                self.armed = true;
            }
        }
        let torque = if touched.is_some() {
            biped_model::switch_vector(&torque)
        } else {
            torque
        };
        self.state.t = touched.unwrap_or(t0 + h);
        self.state.theta = th;
        self.state.thetadot = thd;
        self.update_outputs(&torque, s.phase, substeps)?;
        let (t1, lambda) = (self.state.t, self.outputs.lambda);
        if touched.is_none() && self.state.phase == Phase::Dsp && lambda[1] <= 0.0 {
            self.state.phase = Phase::Ssp;
            self.armed = false;
            events.push(PlantEvent::Liftoff {
                t: t1,
                step: self.state.step,
                early: true,
            });
        }
        Ok(events)
    }

    /// The touchdown inside a single-support step from `s` whose end state
    /// `end = (θ, θ̇, h, tip height)` is below the ground: the crossing
    /// located by bisection on the step length, as `(θ, θ̇, τ_c, tip height)`
    /// with `τ_c` the time into the step.
    fn locate_touchdown(
        &mut self,
        s: &PlantState,
        torque: &Vec5,
        end: (Vec5, Vec5, f64, f64),
    ) -> Result<(Vec5, Vec5, f64, f64), DynamicsError> {
        let (mut lo, mut hi) = (0.0, end.2);
        let mut best = end;
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            let (pm, vm, _) =
                self.integrate(Phase::Ssp, s.t, &s.theta, &s.thetadot, torque, mid)?;
            let ym = self.model.points(&pm).tip[1];
            if ym > 0.0 {
                lo = mid;
            } else {
                hi = mid;
                best = (pm, vm, mid, ym);
            }
            if hi - lo < 1e-10 {
                break;
            }
        }
        Ok(best)
    }

    /// Impact and leg switch at the located `crossing` (see
    /// [`Self::locate_touchdown`]): the event, and the state switched to
    /// the new labels; the plant's feet, phase and step are updated.
    fn touchdown(
        &mut self,
        crossing: (Vec5, Vec5, f64, f64),
    ) -> Result<(PlantEvent, biped_model::SwitchedState), DynamicsError> {
        let (pc, vc, tc, yc) = crossing;
        let ke0 = self.model.kinetic_energy(&pc, &vc);
        let imp = self.model.impact(&mut self.data, &pc, &vc)?;
        let ke1 = self.model.kinetic_energy(&pc, &imp.thetadot_plus);
        // momentum balance over the impact: M Δv_com = Λ + Λ_stance
        let dv_com =
            self.model.com_velocity(&pc, &imp.thetadot_plus) - self.model.com_velocity(&pc, &vc);
        let stance_impulse = dv_com * self.model.total_mass - imp.impulse;
        let sw = switch_legs(
            &self.model,
            &pc,
            &imp.thetadot_plus,
            &self.state.stance_foot,
        );
        let foot_x = sw.stance_foot_world[0];
        let event = PlantEvent::Touchdown {
            t: self.state.t + tc,
            step: self.state.step,
            foot_x,
            impulse: imp.impulse,
            kinetic_energy: (ke0, ke1),
            residual_height: yc,
            stance_impulse,
        };
        self.state.rear_foot = self.state.stance_foot;
        // the landed foot is on the ground: its world y is 0 by definition
        self.state.stance_foot = Vec2::new(foot_x, 0.0);
        self.state.phase = Phase::Dsp;
        self.state.step += 1;
        self.armed = false;
        Ok((event, sw))
    }

    /// Accelerations, forces and disturbances at the (new) state under the
    /// generalized `torque`, stored as the step's outputs.
    fn update_outputs(
        &mut self,
        torque: &Vec5,
        integrated_phase: Phase,
        substeps: usize,
    ) -> Result<(), PlantError> {
        let (t1, th, thd, phase) = (
            self.state.t,
            self.state.theta,
            self.state.thetadot,
            self.state.phase,
        );
        let acc = self
            .accel(phase, t1, &th, &thd, torque)
            .map_err(|source| PlantError::Dynamics { t: t1, source })?;
        let lambda = if phase == Phase::Dsp {
            self.data.lambda
        } else {
            Vec2::zeros()
        };
        // Newton for the whole robot: M p̈_com = F_stance + λ + ΣF_push − M g ŷ
        let total_force = self.model.ssp_ground_reaction(&th, &thd, &acc);
        let push_force = self.push_force(t1);
        let external = self.external_torque(t1, &th, &thd);
        self.outputs = PlantOutputs {
            thetaddot: acc,
            lambda,
            stance_force: total_force - lambda - push_force,
            push_force,
            external,
            applied: *torque,
            integrated_phase,
            substeps,
        };
        Ok(())
    }
}
