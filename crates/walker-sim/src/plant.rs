//! The simulated robot: the hybrid model with its own ("true") parameters,
//! joint friction, pushes, event-located touchdown, impact, leg switch, DSP
//! with Baumgarte drift control, and lift-off.
//!
//! Integration (docs/plant.md): one step of the implicit–explicit
//! Runge–Kutta scheme ARS(4,4,3) of Ascher, Ruuth & Spiteri (1997) per plant
//! step `h`, third order, with the joint friction implicit and everything
//! else explicit. The friction of seed eq. (21), smoothed as the spec asks
//! (`tanh(θ̇/ε)`, ε = 0.01 rad/s), has the slope `c/ε + μ` = 500.6 N m s/rad
//! at zero rate: the mode `θ̈ = −D⁻¹ Sᵀ K S θ̇` it creates decays at up to
//! ~21 000 1/s at the seed's posture, and an explicit step of 1 ms (hλ ≈ −21)
//! is far outside any explicit method's stability region. Split the
//! dynamics as
//!
//! ```text
//! θ̇' = a_E(t, θ, θ̇) + a_I(θ, θ̇),   θ' = θ̇ (explicit),
//! a_E: actuation, pushes, gravity, Coriolis, DSP constraint with Baumgarte,
//! a_I = A(θ) (−Sᵀ f(S θ̇)): friction through the (constrained) inverse mass,
//! ```
//!
//! `A = D⁻¹` in single support, `A = D⁻¹ − D⁻¹Jᵀ(JD⁻¹Jᵀ)⁻¹JD⁻¹` in double
//! support (the friction also changes the rear-foot force). Stage `i` of the
//! scheme (`c = 0, ½, ⅔, ½, 1`) takes its positions explicitly,
//! `θᵢ = θₙ + h Σ_{j<i} a^E_ij θ̇ⱼ`, and its rates from the implicit stage
//! equation `θ̇ᵢ = θ̇*ᵢ + (h/2) a_I(θᵢ, θ̇ᵢ)`, solved exactly (`friction`:
//! a strictly convex problem, damped Newton). The scheme is stiffly accurate
//! and its implicit part L-stable, so a stiff "stick" of the smoothed
//! friction settles on its slow manifold in one step instead of ringing.
//! Without friction it is a four-stage explicit third-order method.
//! Per plant step: four evaluations of the forward dynamics, four mass
//! matrices and the Newton iterations (5×5 Cholesky each).

mod friction;

use crate::scenario::{FrictionSettings, Push, PushPoint, SimSettings};
use biped_model::{
    actuator_to_generalized, switch_legs, BipedData, BipedModel, DynamicsError, Phase, Vec2, Vec5,
};
use friction::Friction;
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
    /// Newton iterations of the step's implicit friction stages (0 without
    /// friction; four stages per step, more when a touchdown is located).
    pub friction_iterations: usize,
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
            friction_iterations: 0,
        }
    }
}

/// The implicit–explicit scheme ARS(4,4,3) (Ascher, Ruuth & Spiteri 1997,
/// Section 2.8): explicit tableau `A_E`, implicit `A_I` (diagonal ½), both
/// with the weights of their last row (stiffly accurate) and the nodes `C`.
/// Order 3, coupling conditions included (checked in the tests).
pub(crate) const ARS_AE: [[f64; 5]; 5] = [
    [0.0; 5],
    [0.5, 0.0, 0.0, 0.0, 0.0],
    [11.0 / 18.0, 1.0 / 18.0, 0.0, 0.0, 0.0],
    [5.0 / 6.0, -5.0 / 6.0, 0.5, 0.0, 0.0],
    [0.25, 1.75, 0.75, -1.75, 0.0],
];
/// Implicit tableau of ARS(4,4,3) (see [`ARS_AE`]).
pub(crate) const ARS_AI: [[f64; 5]; 5] = [
    [0.0; 5],
    [0.0, 0.5, 0.0, 0.0, 0.0],
    [0.0, 1.0 / 6.0, 0.5, 0.0, 0.0],
    [0.0, -0.5, 0.5, 0.5, 0.0],
    [0.0, 1.5, -1.5, 0.5, 0.5],
];
/// Nodes of ARS(4,4,3).
const ARS_C: [f64; 5] = [0.0, 0.5, 2.0 / 3.0, 0.5, 1.0];

/// The simulated robot.
#[derive(Debug, Clone)]
pub struct Plant {
    model: BipedModel,
    data: BipedData,
    state: PlantState,
    friction: Friction,
    pushes: Vec<Push>,
    baumgarte: [f64; 2],
    arm_height: f64,
    armed: bool,
    outputs: PlantOutputs,
    /// The friction acceleration `a_I` of the last stage of the last
    /// accepted step (Newton's start of the next step; zero after a change
    /// of contact phase).
    friction_accel: Vec5,
    /// `a_I` of the last stage of the last `integrate` call.
    last_stage_friction: Vec5,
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
            friction: Friction::new(friction),
            pushes,
            baumgarte: sim.baumgarte,
            arm_height: sim.touchdown_arm_height,
            armed: false,
            outputs: PlantOutputs::default(),
            friction_accel: Vec5::zeros(),
            last_stage_friction: Vec5::zeros(),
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

    /// The joint friction torque at the stance ankle, `T_f,ankle = f(θ̇₁)`
    /// [N m], at the current state's rates with the smoothed sign: the
    /// friction the last implicit stage of the step applied (the scheme is
    /// stiffly accurate: that stage's rates are the end-of-step rates) and
    /// the one in [`PlantOutputs::stance_force`]. It acts between shank and
    /// foot as an ankle torque `−T_f,ankle` (docs/plant.md, "Feet and
    /// contact conditions"). Zero without friction.
    pub fn ankle_friction(&self) -> f64 {
        self.friction.ankle(&self.state.thetadot)
    }

    /// External generalized force at `t`: friction (−T_f) plus pushes.
    pub fn external_torque(&self, t: f64, theta: &Vec5, thetadot: &Vec5) -> Vec5 {
        self.friction.generalized(thetadot) + self.push_torque(t, theta)
    }

    /// Generalized force of the pushes acting at `t`, `Σ Jᵀ F_push`.
    fn push_torque(&self, t: f64, theta: &Vec5) -> Vec5 {
        let mut td = Vec5::zeros();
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

    /// Accelerations under everything (friction included).
    fn accel(
        &mut self,
        phase: Phase,
        t: f64,
        theta: &Vec5,
        thetadot: &Vec5,
        torque: &Vec5,
    ) -> Result<Vec5, DynamicsError> {
        let total = torque + self.external_torque(t, theta, thetadot);
        self.dynamics(phase, theta, thetadot, &total)
    }

    /// The explicit part `a_E`: accelerations without the friction.
    fn accel_explicit(
        &mut self,
        phase: Phase,
        t: f64,
        theta: &Vec5,
        thetadot: &Vec5,
        torque: &Vec5,
    ) -> Result<Vec5, DynamicsError> {
        let total = torque + self.push_torque(t, theta);
        self.dynamics(phase, theta, thetadot, &total)
    }

    /// Forward dynamics under the generalized force `total` (Baumgarte-
    /// stabilized in double support).
    fn dynamics(
        &mut self,
        phase: Phase,
        theta: &Vec5,
        thetadot: &Vec5,
        total: &Vec5,
    ) -> Result<Vec5, DynamicsError> {
        match phase {
            Phase::Ssp => {
                self.model
                    .forward_dynamics(&mut self.data, Phase::Ssp, theta, thetadot, total)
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
                    total,
                    &bias,
                )
            }
        }
    }

    /// One ARS(4,4,3) step of length `h` (module documentation); returns
    /// the state and the Newton iterations of its implicit stages.
    fn integrate(
        &mut self,
        phase: Phase,
        t: f64,
        theta: &Vec5,
        thetadot: &Vec5,
        torque: &Vec5,
        h: f64,
    ) -> Result<(Vec5, Vec5, usize), DynamicsError> {
        let mut rates = [*thetadot; 5];
        let mut a_e = [Vec5::zeros(); 4];
        let mut a_i = [Vec5::zeros(); 5];
        // Newton's start at stage 1: the last friction acceleration of the
        // previous step (kept in the same contact phase and labels)
        a_i[0] = self.friction_accel;
        a_e[0] = self.accel_explicit(phase, t, theta, thetadot, torque)?;
        let (mut th, mut iterations) = (*theta, 0);
        for i in 1..5 {
            th = *theta;
            let mut pred = *thetadot;
            for j in 0..i {
                th += rates[j] * (h * ARS_AE[i][j]);
                pred += a_e[j] * (h * ARS_AE[i][j]) + a_i[j] * (h * ARS_AI[i][j]);
            }
            let k = h * ARS_AI[i][i];
            let guess = a_i[i - 1] * k;
            let (v, n) = self.implicit_friction(phase, &th, &pred, k, &guess)?;
            iterations += n;
            a_i[i] = (v - pred) / k;
            rates[i] = v;
            if i < 4 {
                a_e[i] = self.accel_explicit(phase, t + ARS_C[i] * h, &th, &v, torque)?;
            }
        }
        let thd = rates[4];
        self.last_stage_friction = a_i[4];
        if !th.iter().chain(thd.iter()).all(|v| v.is_finite()) {
            return Err(DynamicsError::NonFinite("plant state"));
        }
        Ok((th, thd, iterations))
    }

    /// The implicit stage `θ̇ = θ̇* + k a_I(θ, θ̇)` at the positions `theta`.
    fn implicit_friction(
        &self,
        phase: Phase,
        theta: &Vec5,
        pred: &Vec5,
        k: f64,
        guess: &Vec5,
    ) -> Result<(Vec5, usize), DynamicsError> {
        if self.friction.is_none() {
            return Ok((*pred, 0));
        }
        let d = self.model.mass_matrix(theta);
        let j = (phase == Phase::Dsp).then(|| self.model.tip_jacobian(theta));
        self.friction.implicit_stage(&d, j.as_ref(), pred, k, guess)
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
            self.friction_accel = Vec5::zeros();
            events.push(PlantEvent::Liftoff {
                t: t0,
                step: self.state.step,
                early: false,
            });
        }
        let s = self.state;
        let (th1, thd1, iterations) = self
            .integrate(s.phase, t0, &s.theta, &s.thetadot, &torque, h)
            .map_err(wrap)?;
        let carried = self.last_stage_friction;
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
        self.update_outputs(&torque, s.phase, iterations)?;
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
        self.friction_accel = if touched.is_none() && self.state.phase == s.phase {
            carried
        } else {
            Vec5::zeros()
        };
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
        friction_iterations: usize,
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
            friction_iterations,
        };
        Ok(())
    }
}

#[cfg(test)]
mod tests;
