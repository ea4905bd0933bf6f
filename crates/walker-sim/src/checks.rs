//! Physical checks of the plant after each plant step: falls, contact
//! conditions and joint limits, returned as findings (the simulation turns
//! them into events, counts and, for a supporting foot, a fall).
//!
//! ```text
//! fall:     hip height < min_hip_height, |θ₃| > max_trunk_angle, swing tip below −max_foot_penetration
//! stance foot (SSP and DSP), F = M (p̈_com + g ŷ) − λ − ΣF_push:
//!           lifted   F_y ≤ 0
//!           slipped  |F_x| > μ F_y
//!           tipped   centre of pressure p = −(τ₁ − T_f,ankle) / F_y outside [−heel, toe]
//!                    (flat foot only; T_f,ankle = f(θ̇₁) the ankle's joint friction at the
//!                    step's end rates, zero without friction)
//! rear foot (DSP; a point contact: the unactuated tip of the swing shank):
//!           slipped  |λ_x| > μ λ_y   (λ_y ≤ 0 is a lift-off, not a violation)
//! swing foot (SSP): an unarmed swing tip below −1 mm (scuffing; counted, not a fall)
//! joints:   q = Rθ outside [q_min − 1e-3, q_max + 1e-3]
//! ```

use crate::plant::Plant;
use crate::scenario::{FallSettings, FootModel};
use biped_model::{relative_angles, Phase, Vec5};
use nmpc_core::Limits;

/// Which foot a contact finding is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Foot {
    /// The stance foot (legs 1–2).
    Stance,
    /// The rear foot of the double support (tip of legs 4–5).
    Rear,
    /// The swing foot of the single support.
    Swing,
}

impl Foot {
    pub fn name(self) -> &'static str {
        match self {
            Foot::Stance => "stance foot",
            Foot::Rear => "rear foot",
            Foot::Swing => "swing foot",
        }
    }
}

/// What is wrong with a contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Failure {
    /// A supporting foot's normal force is ≤ 0 (it would lift).
    Lifted,
    /// A supporting foot is outside its friction cone (it would slide).
    Slipped,
    /// A flat foot's centre of pressure is ahead of its toe.
    TippedToe,
    /// A flat foot's centre of pressure is behind its heel.
    TippedHeel,
    /// The swing foot is below the ground while it should be in the air.
    Scuffed,
}

impl Failure {
    /// Words of the fall cause: "stance foot lifted", "foot tipped over the toe".
    pub fn verb(self) -> &'static str {
        match self {
            Failure::Lifted => "lifted",
            Failure::Slipped => "slipped",
            Failure::TippedToe => "tipped over the toe",
            Failure::TippedHeel => "tipped over the heel",
            Failure::Scuffed => "scuffed the ground",
        }
    }
}

/// A violated contact condition.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ContactFinding {
    pub foot: Foot,
    pub failure: Failure,
    /// The numbers (forces, centre of pressure).
    pub detail: String,
}

impl ContactFinding {
    /// Index of the (foot, failure) pair among the conditions whose duration is
    /// timed (supporting feet only).
    pub fn timer(&self) -> Option<usize> {
        let f = match self.failure {
            Failure::Lifted => 0,
            Failure::Slipped => 1,
            Failure::TippedToe => 2,
            Failure::TippedHeel => 3,
            Failure::Scuffed => return None,
        };
        match self.foot {
            Foot::Stance => Some(f),
            Foot::Rear => Some(4 + f),
            Foot::Swing => None,
        }
    }
}

/// Number of timed contact conditions ([`ContactFinding::timer`]).
pub(crate) const TIMERS: usize = 8;

/// What one check of the plant found.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Findings {
    /// Why the robot has fallen, if it has.
    pub fall: Option<String>,
    /// Violated contact conditions (empty when all hold).
    pub contact: Vec<ContactFinding>,
    /// Violated joint limits (empty when all hold).
    pub joints: Vec<String>,
    /// Centre of pressure of the stance foot ahead of the ankle [m] (F_y > 1 N).
    pub cop: Option<f64>,
}

/// The centre of pressure of a foot ahead of its ankle, `p = −τ_a / F_y` [m],
/// with `τ_a` the torque the ankle transmits to the foot in the actuator's
/// sign convention (spec sign convention: a negative ankle torque, which
/// holds a forward lean, puts it ahead of the ankle); `None` unless
/// `F_y` > 1 N.
pub fn centre_of_pressure(ankle_torque: f64, normal_force: f64) -> Option<f64> {
    (normal_force > 1.0).then(|| -ankle_torque / normal_force)
}

/// The plant's stance-foot centre of pressure after a step under the
/// actuator torque `tau`: `p = −(τ₁ − T_f,ankle) / F_y`, the ankle's
/// transmitted torque being the actuator's plus the ankle's joint friction
/// (`−T_f,ankle`, [`Plant::ankle_friction`], at the end-of-step rates, as
/// `F` = [`crate::PlantOutputs::stance_force`] is); `None` unless `F_y` > 1 N.
pub fn stance_centre_of_pressure(plant: &Plant, tau: &Vec5) -> Option<f64> {
    let f = plant.outputs().stance_force;
    centre_of_pressure(tau[0] - plant.ankle_friction(), f[1])
}

/// The contact rules of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ContactRules {
    /// Ground friction coefficient μ.
    pub mu: f64,
    /// The supporting feet.
    pub foot: FootModel,
}

/// Check the plant's current state, with `tau` the applied torque.
pub(crate) fn check(
    plant: &Plant,
    tau: &Vec5,
    rules: &ContactRules,
    fall: &FallSettings,
    limits: &Limits,
) -> Findings {
    let s = plant.state();
    let p = plant.model().points(&s.theta);
    let fall = if p.hip[1] < fall.min_hip_height {
        Some(format!(
            "hip height {:.3} m below {:.3} m",
            p.hip[1], fall.min_hip_height
        ))
    } else if s.theta[2].abs() > fall.max_trunk_angle {
        Some(format!(
            "trunk angle {:.3} rad beyond ±{:.3} rad",
            s.theta[2], fall.max_trunk_angle
        ))
    } else if p.tip[1] < -fall.max_foot_penetration {
        Some(format!("swing foot {:.3} m through the ground", -p.tip[1]))
    } else {
        None
    };
    let (contact, cop) = contact_conditions(plant, tau, rules);
    Findings {
        fall,
        contact,
        joints: joint_limits(&relative_angles(&s.theta), limits),
        cop,
    }
}

/// Violated contact conditions, and the stance foot's centre of pressure.
fn contact_conditions(
    plant: &Plant,
    tau: &Vec5,
    rules: &ContactRules,
) -> (Vec<ContactFinding>, Option<f64>) {
    let s = plant.state();
    let o = plant.outputs();
    let mu = rules.mu;
    let tip = plant.model().points(&s.theta).tip;
    let mut bad = Vec::new();
    let mut push = |foot, failure, detail: String| {
        bad.push(ContactFinding {
            foot,
            failure,
            detail,
        })
    };
    let f = o.stance_force;
    let cop = stance_centre_of_pressure(plant, tau);
    if f[1] <= 0.0 {
        push(
            Foot::Stance,
            Failure::Lifted,
            format!("normal force {:.2} N <= 0", f[1]),
        );
    } else {
        if f[0].abs() > mu * f[1] {
            push(
                Foot::Stance,
                Failure::Slipped,
                format!(
                    "outside the friction cone: |Fx| = {:.2} N > μ Fy = {:.2} N",
                    f[0].abs(),
                    mu * f[1]
                ),
            );
        }
        if let (FootModel::Flat { heel, toe }, Some(p)) = (rules.foot, cop) {
            if p > toe {
                push(
                    Foot::Stance,
                    Failure::TippedToe,
                    format!("centre of pressure {p:.4} m ahead of the ankle, toe at {toe:.4} m"),
                );
            } else if p < -heel {
                push(
                    Foot::Stance,
                    Failure::TippedHeel,
                    format!(
                        "centre of pressure {:.4} m behind the ankle, heel at {heel:.4} m",
                        -p
                    ),
                );
            }
        }
    }
    if s.phase == Phase::Dsp && o.lambda[1] > 0.0 && o.lambda[0].abs() > mu * o.lambda[1] {
        push(
            Foot::Rear,
            Failure::Slipped,
            format!(
                "outside the friction cone: |λx| = {:.2} N > μ λy = {:.2} N",
                o.lambda[0].abs(),
                mu * o.lambda[1]
            ),
        );
    }
    if s.phase == Phase::Ssp && !plant.armed() && tip[1] < -1e-3 {
        push(
            Foot::Swing,
            Failure::Scuffed,
            format!("{:.4} m below the ground", tip[1]),
        );
    }
    (bad, cop)
}

/// Relative angles outside their limits (with a 1e-3 rad tolerance).
fn joint_limits(q: &Vec5, l: &Limits) -> Vec<String> {
    (0..5)
        .filter(|&k| q[k] < l.q_min[k] - 1e-3 || q[k] > l.q_max[k] + 1e-3)
        .map(|k| {
            format!(
                "q{k} = {:.4} outside [{}, {}]",
                q[k], l.q_min[k], l.q_max[k]
            )
        })
        .collect()
}

/// A condition counted at its onset: true when it starts.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Onset {
    active: bool,
}

impl Onset {
    /// Record whether the condition holds now; true when it has just started.
    pub fn update(&mut self, holds: bool) -> bool {
        let started = holds && !self.active;
        self.active = holds;
        started
    }
}
