//! Physical checks of the plant after each sensor period: falls, contact
//! conditions and joint limits, returned as findings (the simulation turns
//! them into events and counts).
//!
//! ```text
//! fall:     hip height < min_hip_height, |θ₃| > max_trunk_angle, swing tip below −max_foot_penetration
//! contact:  stance F_y ≤ 0, |F_x| > μ F_y; in DSP the rear foot |λ_x| > μ λ_y (λ_y > 0);
//!           in SSP an unarmed swing tip below −1 mm (scuffing)
//! CoP:      |τ₁ / F_y| of the stance foot in SSP (F_y > 1 N), the implied centre of pressure
//! joints:   q = Rθ outside [q_min − 1e-3, q_max + 1e-3]
//! ```

use crate::plant::Plant;
use crate::scenario::FallSettings;
use biped_model::{relative_angles, Phase, Vec5};
use nmpc_core::Limits;

/// What one check of the plant found.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Findings {
    /// Why the robot has fallen, if it has.
    pub fall: Option<String>,
    /// Violated contact conditions (empty when all hold).
    pub contact: Vec<String>,
    /// Violated joint limits (empty when all hold).
    pub joints: Vec<String>,
    /// Implied |centre of pressure| of the stance foot [m], in SSP.
    pub cop: Option<f64>,
}

/// Check the plant's current state, with `tau` the applied torque.
pub(crate) fn check(
    plant: &Plant,
    tau: &Vec5,
    mu: f64,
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
    let (contact, cop) = contact_conditions(plant, tau, mu);
    Findings {
        fall,
        contact,
        joints: joint_limits(&relative_angles(&s.theta), limits),
        cop,
    }
}

/// Violated contact conditions, and the implied centre of pressure in SSP.
fn contact_conditions(plant: &Plant, tau: &Vec5, mu: f64) -> (Vec<String>, Option<f64>) {
    let s = plant.state();
    let o = plant.outputs();
    let tip = plant.model().points(&s.theta).tip;
    let mut bad = Vec::new();
    let f = o.stance_force;
    if f[1] <= 0.0 {
        bad.push(format!("stance normal force {:.2} N <= 0", f[1]));
    } else if f[0].abs() > mu * f[1] {
        bad.push(format!(
            "stance force outside the friction cone (|Fx| = {:.2} > μ Fy = {:.2})",
            f[0].abs(),
            mu * f[1]
        ));
    }
    if s.phase == Phase::Dsp && o.lambda[1] > 0.0 && o.lambda[0].abs() > mu * o.lambda[1] {
        bad.push(format!(
            "rear foot outside the friction cone (|λx| = {:.2} > μ λy = {:.2})",
            o.lambda[0].abs(),
            mu * o.lambda[1]
        ));
    }
    if s.phase == Phase::Ssp && !plant.armed() && tip[1] < -1e-3 {
        bad.push(format!("swing foot scuffs the ground ({:.4} m)", tip[1]));
    }
    let cop = (s.phase == Phase::Ssp && f[1] > 1.0).then(|| (tau[0] / f[1]).abs());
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
