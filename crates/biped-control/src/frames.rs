//! The robot's fixed frame (left/right legs) and its exact maps to and from
//! the spec's labels of a step (stance leg first).
//!
//! Every link angle is a pitch about the robot's lateral axis pointing to
//! its **left** (right-hand rule): with the world x forward and y up
//! (spec Section 1; MuJoCo's x forward, z up, axis `0 1 0`), a positive
//! pitch turns a link's upper end forward. In the side view with the robot
//! walking to the right, positive is clockwise.
//!
//! * Link pitch `a` (the native input, [`LinkAngles`]): the angle of the
//!   link's lower→upper direction from the upward vertical. The lower end
//!   of a shank is the foot, of a thigh the knee, of the trunk the hip.
//! * Joint angle ([`JointAngles`]), each positive in flexion:
//!   `hip = a_trunk − a_thigh` (the knee moves forward),
//!   `knee = a_shank − a_thigh` (the foot moves back) and, for a foot flat
//!   on the ground, `ankle = a_shank − a_foot = a_shank` (the shank leans
//!   forward over the foot). These are the hinge angles of the floating
//!   MJCF model of `cargo xtask mjcf` (docs/python.md: hip and ankle axes
//!   −y, knee +y).
//! * Joint torque ([`JointTorques`]): conjugate to the joint angle (power
//!   `τ · q̇`), as a motor on that hinge applies it.
//!
//! With `S` the stance leg and `W` the other one (the swing leg in single
//! support, the rear leg in double support), the spec's absolute angles
//! (convention B) and actuator torques (Section 6) are
//!
//! ```text
//! θ = ( a_shank,S,  a_thigh,S,  a_trunk,  −a_thigh,W,  −a_shank,W )
//! q = R θ = ( ankle_S, knee_S, −hip_S, hip_W, knee_W )
//! τ = ( τ_ankle,S, τ_knee,S, −τ_hip,S, τ_hip,W, τ_knee,W ),   τ_ankle,W = 0
//! ```
//!
//! (the swing links of convention B are measured from the downward
//! vertical, positive when the lower end is ahead, which is `−a`). Every
//! map between the frame and the labels is a permutation with sign flips,
//! exact in floating point; the maps between link and joint angles are
//! sums and differences (exact to one rounding each). The model has point
//! feet: only the stance ankle is actuated, and the torque of the other
//! ankle is 0 (a simulator with feet holds a swing foot itself).

use biped_model::Vec5;
use ndo::Measurement;

/// A leg of the robot, in its fixed frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Leg {
    /// The left leg.
    Left,
    /// The right leg.
    Right,
}

impl Leg {
    /// The other leg.
    pub fn other(self) -> Leg {
        match self {
            Leg::Left => Leg::Right,
            Leg::Right => Leg::Left,
        }
    }

    /// Lower-case name (`"left"`, `"right"`).
    pub fn as_str(self) -> &'static str {
        match self {
            Leg::Left => "left",
            Leg::Right => "right",
        }
    }

    /// The stance leg of step `step` when `first` stands at step 0 (the
    /// stance alternates at every touchdown).
    pub fn stance_of_step(first: Leg, step: usize) -> Leg {
        if step.is_multiple_of(2) {
            first
        } else {
            first.other()
        }
    }
}

impl std::fmt::Display for Leg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Which feet touch the ground.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Contact {
    /// The left foot touches the ground.
    pub left: bool,
    /// The right foot touches the ground.
    pub right: bool,
}

impl Contact {
    /// Both feet down.
    pub const BOTH: Contact = Contact {
        left: true,
        right: true,
    };

    /// Only `leg` down.
    pub fn only(leg: Leg) -> Contact {
        Contact {
            left: leg == Leg::Left,
            right: leg == Leg::Right,
        }
    }

    /// Whether the foot of `leg` touches the ground.
    pub fn of(self, leg: Leg) -> bool {
        match leg {
            Leg::Left => self.left,
            Leg::Right => self.right,
        }
    }

    /// Left and right exchanged.
    pub fn mirrored(self) -> Contact {
        Contact {
            left: self.right,
            right: self.left,
        }
    }
}

/// Pitch angles (or rates) of the five links in the fixed frame [rad,
/// rad/s]: the native input of [`crate::BipedController`]. As an array:
/// `[trunk, left_thigh, left_shank, right_thigh, right_shank]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkAngles {
    /// Trunk pitch (hip → top).
    pub trunk: f64,
    /// Left thigh pitch (knee → hip).
    pub left_thigh: f64,
    /// Left shank pitch (foot → knee).
    pub left_shank: f64,
    /// Right thigh pitch (knee → hip).
    pub right_thigh: f64,
    /// Right shank pitch (foot → knee).
    pub right_shank: f64,
}

impl LinkAngles {
    /// From `[trunk, left_thigh, left_shank, right_thigh, right_shank]`.
    pub fn from_array(a: [f64; 5]) -> Self {
        Self {
            trunk: a[0],
            left_thigh: a[1],
            left_shank: a[2],
            right_thigh: a[3],
            right_shank: a[4],
        }
    }

    /// `[trunk, left_thigh, left_shank, right_thigh, right_shank]`.
    pub fn to_array(&self) -> [f64; 5] {
        [
            self.trunk,
            self.left_thigh,
            self.left_shank,
            self.right_thigh,
            self.right_shank,
        ]
    }

    /// Thigh and shank pitch of `leg`.
    pub fn leg(&self, leg: Leg) -> (f64, f64) {
        match leg {
            Leg::Left => (self.left_thigh, self.left_shank),
            Leg::Right => (self.right_thigh, self.right_shank),
        }
    }

    /// The spec's absolute angles θ in the labels of a step whose stance
    /// leg is `stance`: `(a_shank,S, a_thigh,S, a_trunk, −a_thigh,W, −a_shank,W)`.
    pub fn to_labels(&self, stance: Leg) -> Vec5 {
        let (ts, ss) = self.leg(stance);
        let (tw, sw) = self.leg(stance.other());
        Vec5::new(ss, ts, self.trunk, -tw, -sw)
    }

    /// The inverse of [`LinkAngles::to_labels`] (exact).
    pub fn from_labels(theta: &Vec5, stance: Leg) -> Self {
        let (s, w) = ((theta[1], theta[0]), (-theta[3], -theta[4]));
        let ((lt, ls), (rt, rs)) = match stance {
            Leg::Left => (s, w),
            Leg::Right => (w, s),
        };
        Self {
            trunk: theta[2],
            left_thigh: lt,
            left_shank: ls,
            right_thigh: rt,
            right_shank: rs,
        }
    }

    /// The joint angles (or rates): `hip = a_trunk − a_thigh`,
    /// `knee = a_shank − a_thigh`, the trunk pitch kept.
    pub fn to_joints(&self) -> JointAngles {
        JointAngles {
            trunk: self.trunk,
            left_hip: self.trunk - self.left_thigh,
            left_knee: self.left_shank - self.left_thigh,
            right_hip: self.trunk - self.right_thigh,
            right_knee: self.right_shank - self.right_thigh,
        }
    }

    /// Left and right exchanged.
    pub fn mirrored(&self) -> Self {
        Self {
            trunk: self.trunk,
            left_thigh: self.right_thigh,
            left_shank: self.right_shank,
            right_thigh: self.left_thigh,
            right_shank: self.left_shank,
        }
    }

    /// The first non-finite value, named (`left_thigh = NaN`).
    pub fn first_non_finite(&self) -> Option<String> {
        const NAMES: [&str; 5] = [
            "trunk",
            "left_thigh",
            "left_shank",
            "right_thigh",
            "right_shank",
        ];
        let a = self.to_array();
        (0..5)
            .find(|&k| !a[k].is_finite())
            .map(|k| format!("{} = {}", NAMES[k], a[k]))
    }
}

/// Trunk pitch and the joint angles (or rates) of both legs [rad, rad/s]
/// (what a robot's IMU and encoders measure). As an array:
/// `[trunk, left_hip, left_knee, right_hip, right_knee]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointAngles {
    /// Trunk pitch.
    pub trunk: f64,
    /// Left hip `a_trunk − a_thigh` (flexion positive).
    pub left_hip: f64,
    /// Left knee `a_shank − a_thigh` (flexion positive).
    pub left_knee: f64,
    /// Right hip.
    pub right_hip: f64,
    /// Right knee.
    pub right_knee: f64,
}

impl JointAngles {
    /// From `[trunk, left_hip, left_knee, right_hip, right_knee]`.
    pub fn from_array(a: [f64; 5]) -> Self {
        Self {
            trunk: a[0],
            left_hip: a[1],
            left_knee: a[2],
            right_hip: a[3],
            right_knee: a[4],
        }
    }

    /// `[trunk, left_hip, left_knee, right_hip, right_knee]`.
    pub fn to_array(&self) -> [f64; 5] {
        [
            self.trunk,
            self.left_hip,
            self.left_knee,
            self.right_hip,
            self.right_knee,
        ]
    }

    /// The link pitches: `a_thigh = a_trunk − hip`, `a_shank = a_thigh + knee`.
    pub fn to_links(&self) -> LinkAngles {
        let lt = self.trunk - self.left_hip;
        let rt = self.trunk - self.right_hip;
        LinkAngles {
            trunk: self.trunk,
            left_thigh: lt,
            left_shank: lt + self.left_knee,
            right_thigh: rt,
            right_shank: rt + self.right_knee,
        }
    }
}

/// The measured joint state in the fixed frame: link pitches and their rates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointState {
    /// Link pitches [rad].
    pub angles: LinkAngles,
    /// Their rates [rad/s].
    pub rates: LinkAngles,
}

impl JointState {
    /// From joint angles and rates ([`JointAngles::to_links`] on both).
    pub fn from_joints(angles: &JointAngles, rates: &JointAngles) -> Self {
        Self {
            angles: angles.to_links(),
            rates: rates.to_links(),
        }
    }

    /// Joint angles and rates ([`LinkAngles::to_joints`] on both).
    pub fn to_joints(&self) -> (JointAngles, JointAngles) {
        (self.angles.to_joints(), self.rates.to_joints())
    }

    /// The spec's state `(θ, θ̇)` in the labels of a step whose stance leg
    /// is `stance` (exact).
    pub fn to_labels(&self, stance: Leg) -> Measurement {
        Measurement::new(self.angles.to_labels(stance), self.rates.to_labels(stance))
    }

    /// The inverse of [`JointState::to_labels`] (exact).
    pub fn from_labels(m: &Measurement, stance: Leg) -> Self {
        Self {
            angles: LinkAngles::from_labels(&m.theta, stance),
            rates: LinkAngles::from_labels(&m.thetadot, stance),
        }
    }

    /// Left and right exchanged.
    pub fn mirrored(&self) -> Self {
        Self {
            angles: self.angles.mirrored(),
            rates: self.rates.mirrored(),
        }
    }

    /// The first non-finite value, named (`rates.left_knee = inf`).
    pub fn first_non_finite(&self) -> Option<String> {
        self.angles
            .first_non_finite()
            .map(|s| format!("angles.{s}"))
            .or_else(|| self.rates.first_non_finite().map(|s| format!("rates.{s}")))
    }
}

/// The torques of one leg's joints [N m], each conjugate to its joint angle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegTorques {
    /// Hip, conjugate to `a_trunk − a_thigh`.
    pub hip: f64,
    /// Knee, conjugate to `a_shank − a_thigh`.
    pub knee: f64,
    /// Ankle, conjugate to `a_shank − a_foot`; 0 unless the leg is the
    /// stance leg (point feet: the other ankle is not actuated).
    pub ankle: f64,
}

/// Actuator torques in the fixed frame [N m]. As an array:
/// `[left_hip, left_knee, left_ankle, right_hip, right_knee, right_ankle]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointTorques {
    /// Left leg.
    pub left: LegTorques,
    /// Right leg.
    pub right: LegTorques,
}

impl JointTorques {
    /// `[left_hip, left_knee, left_ankle, right_hip, right_knee, right_ankle]`.
    pub fn to_array(&self) -> [f64; 6] {
        let (l, r) = (self.left, self.right);
        [l.hip, l.knee, l.ankle, r.hip, r.knee, r.ankle]
    }

    /// From `[left_hip, left_knee, left_ankle, right_hip, right_knee, right_ankle]`.
    pub fn from_array(a: [f64; 6]) -> Self {
        Self {
            left: LegTorques {
                hip: a[0],
                knee: a[1],
                ankle: a[2],
            },
            right: LegTorques {
                hip: a[3],
                knee: a[4],
                ankle: a[5],
            },
        }
    }

    /// The torques of `leg`.
    pub fn leg(&self, leg: Leg) -> LegTorques {
        match leg {
            Leg::Left => self.left,
            Leg::Right => self.right,
        }
    }

    /// From the spec's actuator torques `τ` (Section 6) of a step whose
    /// stance leg is `stance`: `ankle_S = τ0, knee_S = τ1, hip_S = −τ2,
    /// hip_W = τ3, knee_W = τ4, ankle_W = 0` (exact).
    pub fn from_labels(tau: &Vec5, stance: Leg) -> Self {
        let s = LegTorques {
            hip: -tau[2],
            knee: tau[1],
            ankle: tau[0],
        };
        let w = LegTorques {
            hip: tau[3],
            knee: tau[4],
            ankle: 0.0,
        };
        match stance {
            Leg::Left => Self { left: s, right: w },
            Leg::Right => Self { left: w, right: s },
        }
    }

    /// The spec's actuator torques `τ` (the inverse of
    /// [`JointTorques::from_labels`]; the ankle torque of the leg that is
    /// not `stance` is not part of τ and is ignored).
    pub fn to_labels(&self, stance: Leg) -> Vec5 {
        let (s, w) = (self.leg(stance), self.leg(stance.other()));
        Vec5::new(s.ankle, s.knee, -s.hip, w.hip, w.knee)
    }

    /// Left and right exchanged.
    pub fn mirrored(&self) -> Self {
        Self {
            left: self.right,
            right: self.left,
        }
    }
}
