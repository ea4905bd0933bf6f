//! `cargo xtask mjcf`: the biped of a scenario as a MuJoCo model (MJCF).
//!
//! ```text
//! cargo xtask mjcf [--scenario FILE] [--out FILE] [--root floating|stance-foot] [--foot-mass KG]
//!                  [--foot-heel M] [--foot-toe M] [--contact-timeconst S]
//! ```
//!
//! Planar (sagittal x–z plane, every hinge about the y axis), with the
//! scenario's *plant* parameters (`Scenario::plant_params`: nominal values
//! times the mismatch factors), its torque limits, its ground friction and
//! its sensor time step. Two roots (docs/python.md has the coordinates):
//!
//! * `floating` (default): the trunk is the root body, with slide-x, slide-z
//!   and a pitch hinge to the world; both legs hang from the hip (hip, knee,
//!   ankle hinges) and end in light flat box feet, which alone touch the
//!   floor. Six motors (hips, knees, ankles of the `left` and `right` leg).
//! * `stance-foot`: the spec's pinned-foot model. The stance ankle is a hinge
//!   to the world at the origin, the swing leg ends in a point (a massless
//!   marker); the five hinges are oriented so that MuJoCo's `qpos` is exactly
//!   the spec's relative angles `q = R θ`, and its five motors apply exactly
//!   the actuator torques τ. Used to check the model against MuJoCo:
//!   `D = Rᵀ M R`, `H + G = Rᵀ qfrc_bias`.
//!
//! The project's own plant has point feet; the feet of the floating model
//! are an addition of this export (`--foot-mass`, `--foot-heel`,
//! `--foot-toe`; defaults [`FOOT_HEEL`], [`FOOT_TOE`], ...). Contacts are
//! stiff: `solref` time constant `--contact-timeconst`, by default twice the
//! time step (MuJoCo's smallest stable value; its own default 0.02 s lets
//! the 30 kg biped sink about 4 mm and tilts a stance foot by 5° under a
//! 6 N m ankle torque, far from the spec's rigid ground).

use crate::CmdError;
use biped_model::{BipedModel, LinkParams, ModelParams, Vec5};
use std::path::PathBuf;
use walker_sim::Scenario;

/// Default heel: how far the foot box reaches behind the ankle [m].
pub const FOOT_HEEL: f64 = 0.07;
/// Default toe: how far the foot box reaches ahead of the ankle [m].
pub const FOOT_TOE: f64 = 0.13;
/// Foot box width along y [m].
pub const FOOT_WIDTH: f64 = 0.06;
/// Foot (sole) thickness along z [m]: the ankle sits this high above the floor.
pub const FOOT_THICKNESS: f64 = 0.01;
/// Default foot mass [kg] (each).
pub const FOOT_MASS: f64 = 0.1;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Root {
    /// Trunk as root body: slide-x, slide-z and pitch hinge to the world, feet.
    Floating,
    /// Stance ankle hinged to the world (the spec's pinned-foot model): qpos = R θ.
    StanceFoot,
}

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (RON), or a run's `run.json`.
    #[arg(long, default_value = "scenarios/paper.ron")]
    pub scenario: PathBuf,
    /// Output file (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Root of the kinematic tree.
    #[arg(long, value_enum, default_value = "floating")]
    pub root: Root,
    /// Mass of each foot box [kg] (floating root only), > 0.
    #[arg(long, default_value_t = FOOT_MASS, allow_hyphen_values = true)]
    pub foot_mass: f64,
    /// How far each foot box reaches behind the ankle [m] (floating root), >= 0.
    #[arg(long, default_value_t = FOOT_HEEL, allow_hyphen_values = true)]
    pub foot_heel: f64,
    /// How far each foot box reaches ahead of the ankle [m] (floating root), >= 0.
    #[arg(long, default_value_t = FOOT_TOE, allow_hyphen_values = true)]
    pub foot_toe: f64,
    /// Contact `solref` time constant [s] (default: twice `simulation.dt`).
    #[arg(long, allow_hyphen_values = true)]
    pub contact_timeconst: Option<f64>,
}

/// The feet and contacts of the floating model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feet {
    /// Mass of each foot [kg].
    pub mass: f64,
    /// Reach behind the ankle [m].
    pub heel: f64,
    /// Reach ahead of the ankle [m].
    pub toe: f64,
    /// Contact time constant [s]; `None`: twice the time step.
    pub contact_timeconst: Option<f64>,
}

impl Default for Feet {
    fn default() -> Self {
        Self {
            mass: FOOT_MASS,
            heel: FOOT_HEEL,
            toe: FOOT_TOE,
            contact_timeconst: None,
        }
    }
}

impl Feet {
    fn length(&self) -> f64 {
        self.heel + self.toe
    }

    /// Ankle to the centre of the box, forward [m].
    fn center_x(&self) -> f64 {
        (self.toe - self.heel) / 2.0
    }

    fn check(&self, root: Root, dt: f64) -> Result<f64, CmdError> {
        let tc = self.contact_timeconst.unwrap_or(2.0 * dt);
        if !(tc.is_finite() && tc > 0.0) {
            return Err(CmdError::usage(format!(
                "--contact-timeconst: must be a finite number > 0 s, got {tc}"
            )));
        }
        if root == Root::StanceFoot {
            return Ok(tc);
        }
        if !(self.mass.is_finite() && self.mass > 0.0) {
            return Err(CmdError::usage(format!(
                "--foot-mass: must be a finite number > 0 (MuJoCo needs a mass on a moving body), got {}",
                self.mass
            )));
        }
        for (flag, v) in [("--foot-heel", self.heel), ("--foot-toe", self.toe)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CmdError::usage(format!(
                    "{flag}: must be a finite length >= 0 m, got {v}"
                )));
            }
        }
        if !(self.length() > 0.0) {
            return Err(CmdError::usage(
                "--foot-heel, --foot-toe: the foot needs a length > 0",
            ));
        }
        Ok(tc)
    }
}

/// Shortest representation that parses back to the same f64.
fn n(v: f64) -> String {
    // `{:?}` is the shortest round trip; MJCF wants no exponent-less oddities
    // such as "-0.0" to matter, and MuJoCo reads exponents fine.
    format!("{v:?}")
}

fn v3(x: f64, y: f64, z: f64) -> String {
    format!("{} {} {}", n(x), n(y), n(z))
}

/// The `<inertial>` of a link whose CoM lies at `z` along the body's z axis.
/// The in-plane inertia is `Iyy`; `Ixx = Iyy` and `Izz = Iyy / 100` (a rod)
/// only satisfy MuJoCo's checks: nothing rotates about x or z.
fn link_inertial(link: &LinkParams, z: f64) -> String {
    let i = link.inertia;
    format!(
        r#"<inertial pos="{}" mass="{}" diaginertia="{}"/>"#,
        v3(0.0, 0.0, z),
        n(link.mass),
        v3(i, i, i / 100.0)
    )
}

/// A capsule drawn along the body's z axis from 0 to `z` (no mass, no contact).
fn link_geom(name: &str, z: f64, radius: f64, class: &str) -> String {
    format!(
        r#"<geom name="{name}" class="{class}" type="capsule" fromto="0 0 0 0 0 {}" size="{}"/>"#,
        n(z),
        n(radius)
    )
}

fn foot_inertial(feet: &Feet) -> String {
    let (lx, ly, lz) = (feet.length(), FOOT_WIDTH, FOOT_THICKNESS);
    let mass = feet.mass;
    let k = mass / 12.0;
    format!(
        r#"<inertial pos="{}" mass="{}" diaginertia="{}"/>"#,
        v3(feet.center_x(), 0.0, -FOOT_THICKNESS / 2.0),
        n(mass),
        v3(
            k * (ly * ly + lz * lz),
            k * (lx * lx + lz * lz),
            k * (lx * lx + ly * ly)
        )
    )
}

fn foot_geom(name: &str, class: &str, feet: &Feet) -> String {
    format!(
        r#"<geom name="{name}" class="{class}" type="box" pos="{}" size="{}"/>"#,
        v3(feet.center_x(), 0.0, -FOOT_THICKNESS / 2.0),
        v3(feet.length() / 2.0, FOOT_WIDTH / 2.0, FOOT_THICKNESS / 2.0)
    )
}

/// Smallest range containing both `[a0, a1]` and `[b0, b1]`.
fn union(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0.min(b.0), a.1.max(b.1))
}

/// Torque ranges of the six physical motors of the floating model: hip, knee,
/// ankle. A physical hip is the swing hip q3 (τ3) or, as stance hip, −q2
/// (−τ2); a knee is q1 or q4; the ankle is q0 when its foot is the stance
/// foot. The ranges cover both roles so the motor never clips a torque the
/// controller may command.
pub fn physical_ranges(tau_min: &[f64; 5], tau_max: &[f64; 5]) -> [(f64, f64); 3] {
    let hip = union((tau_min[3], tau_max[3]), (-tau_max[2], -tau_min[2]));
    let knee = union((tau_min[1], tau_max[1]), (tau_min[4], tau_max[4]));
    let ankle = (tau_min[0], tau_max[0]);
    [hip, knee, ankle]
}

/// The MJCF text of a scenario's biped.
///
/// # Errors
/// A usage error naming the field when a value cannot be represented in
/// MuJoCo (a zero inertia of a moving body, a non-positive foot mass).
pub fn mjcf(
    scenario: &Scenario,
    origin: &str,
    root: Root,
    feet: &Feet,
) -> Result<String, CmdError> {
    let timeconst = feet.check(root, scenario.simulation.dt)?;
    let p: ModelParams = scenario.plant_params();
    for (name, link) in [
        ("shank", &p.shank),
        ("thigh", &p.thigh),
        ("trunk", &p.trunk),
    ] {
        if !(link.inertia > 0.0) {
            return Err(CmdError::usage(format!(
                "{origin}: `model.{name}.inertia` (times plant.mismatch.inertia) is {}: \
                 MuJoCo needs a positive inertia on a moving body",
                link.inertia
            )));
        }
    }
    let truth = BipedModel::new(p)
        .map_err(|e| CmdError::usage(format!("{origin}: plant parameters: {e}")))?;
    let lim = &scenario.controller.limits;
    let mu = scenario.plant.ground_friction;
    let (s, t, tr) = (p.shank, p.thigh, p.trunk);
    let root_name = match root {
        Root::Floating => "floating",
        Root::StanceFoot => "stance-foot",
    };

    let mut x = Xml::default();
    let w = &mut x;
    w.line(
        0,
        format!(
            r#"<mujoco model="biped-nmpc {} ({root_name})">"#,
            xml_escape(&scenario.name)
        ),
    );
    w.line(1, format!("<!-- Generated by `cargo xtask mjcf --root {root_name}` from {}.\n       \
         Plant parameters (nominal x mismatch), SI units, radians. Coordinates: docs/python.md. -->", xml_escape(origin)));
    w.line(
        1,
        r#"<compiler angle="radian" inertiafromgeom="false" autolimits="true"/>"#,
    );
    w.line(
        1,
        format!(
            r#"<option timestep="{}" gravity="0 0 {}" integrator="implicitfast"/>"#,
            n(scenario.simulation.dt),
            n(-p.gravity)
        ),
    );
    w.line(1, "<default>");
    w.line(
        2,
        r#"<joint type="hinge" axis="0 1 0" limited="false" damping="0" armature="0"/>"#,
    );
    w.line(
        2,
        r#"<motor gear="1" ctrllimited="true" forcelimited="true"/>"#,
    );
    w.line(2, r#"<default class="link"><geom contype="0" conaffinity="0" rgba="0.55 0.6 0.7 1"/></default>"#);
    w.line(2, format!(r#"<default class="foot"><geom contype="2" conaffinity="0" condim="3" friction="{} 0.005 0.0001" solref="{} 1" rgba="0.3 0.3 0.35 1"/></default>"#, n(mu), n(timeconst)));
    w.line(1, "</default>");
    w.line(1, "<worldbody>");
    w.line(
        2,
        r#"<light name="sun" pos="0 -2 3" dir="0 0.6 -1" directional="true"/>"#,
    );
    // only feet (contype 2) touch the floor; friction = the scenario's ground friction
    let floor_z = match root {
        Root::Floating => 0.0,
        Root::StanceFoot => -FOOT_THICKNESS,
    };
    w.line(2, format!(r#"<geom name="floor" type="plane" pos="{}" size="0 0 0.05" contype="0" conaffinity="2" condim="3" friction="{} 0.005 0.0001" solref="{} 1" rgba="0.8 0.8 0.8 1"/>"#, v3(0.0, 0.0, floor_z),
        n(mu), n(timeconst)));
    let tau = |k: usize| format!("{} {}", n(lim.tau_min[k]), n(lim.tau_max[k]));
    let (th0, v0) = initial_state(scenario, &truth);
    match root {
        Root::StanceFoot => {
            // qpos = (q0, q1, q2, q3, q4) = R θ: every axis sign below follows
            // from the spec's angle convention (docs/python.md).
            w.line(2, "<!-- the stance foot, welded to the world (drawn only; the spec's point foot is the ankle at the origin) -->");
            w.line(2, foot_geom("stance_foot", "link", feet));
            w.line(2, r#"<body name="stance_shank" pos="0 0 0">"#);
            w.line(
                3,
                r#"<joint name="q0_ankle" axis="0 1 0"/>  <!-- q0 = θ1 -->"#,
            );
            w.line(3, link_inertial(&s, s.com));
            w.line(3, link_geom("stance_shank", s.length, 0.02, "link"));
            w.line(
                3,
                format!(
                    r#"<body name="stance_thigh" pos="{}">"#,
                    v3(0.0, 0.0, s.length)
                ),
            );
            w.line(
                4,
                r#"<joint name="q1_stance_knee" axis="0 -1 0"/>  <!-- q1 = θ1 − θ2 -->"#,
            );
            w.line(4, link_inertial(&t, t.com));
            w.line(4, link_geom("stance_thigh", t.length, 0.025, "link"));
            w.line(
                4,
                format!(r#"<body name="trunk" pos="{}">"#, v3(0.0, 0.0, t.length)),
            );
            w.line(
                5,
                r#"<joint name="q2_stance_hip" axis="0 -1 0"/>  <!-- q2 = θ2 − θ3 -->"#,
            );
            w.line(5, link_inertial(&tr, tr.com));
            w.line(5, link_geom("trunk", tr.length, 0.04, "link"));
            w.line(5, r#"<body name="swing_thigh" pos="0 0 0">"#);
            w.line(
                6,
                r#"<joint name="q3_swing_hip" axis="0 -1 0"/>  <!-- q3 = θ3 + θ4 -->"#,
            );
            w.line(6, link_inertial(&t, -(t.length - t.com)));
            w.line(6, link_geom("swing_thigh", -t.length, 0.025, "link"));
            w.line(
                6,
                format!(
                    r#"<body name="swing_shank" pos="{}">"#,
                    v3(0.0, 0.0, -t.length)
                ),
            );
            w.line(
                7,
                r#"<joint name="q4_swing_knee" axis="0 1 0"/>  <!-- q4 = θ4 − θ5 -->"#,
            );
            w.line(7, link_inertial(&s, -(s.length - s.com)));
            w.line(7, link_geom("swing_shank", -s.length, 0.02, "link"));
            w.line(7, format!(r#"<site name="swing_tip" pos="{}" size="0.015"/>  <!-- point foot, massless -->"#, v3(0.0, 0.0, -s.length)));
            w.line(6, "</body>");
            w.line(5, "</body>");
            w.line(4, "</body>");
            w.line(3, "</body>");
            w.line(2, "</body>");
            w.line(1, "</worldbody>");
            w.line(1, "<actuator>");
            for (k, j) in [
                "q0_ankle",
                "q1_stance_knee",
                "q2_stance_hip",
                "q3_swing_hip",
                "q4_swing_knee",
            ]
            .iter()
            .enumerate()
            {
                w.line(
                    2,
                    format!(
                        r#"<motor name="tau{k}" joint="{j}" ctrlrange="{}" forcerange="{}"/>"#,
                        tau(k),
                        tau(k)
                    ),
                );
            }
            w.line(1, "</actuator>");
            let q = biped_model::r_matrix() * th0;
            let qd = biped_model::r_matrix() * v0;
            w.line(1, "<keyframe>");
            w.line(2, format!(r#"<key name="initial" qpos="{}" qvel="{}"/>  <!-- the scenario's initial state (rates projected onto the rear-foot constraint) -->"#, join(q.iter()),
                join(qd.iter())));
            w.line(1, "</keyframe>");
        }
        Root::Floating => {
            let stand = s.length + t.length + FOOT_THICKNESS;
            w.line(2, "<!-- root: the trunk, its origin at the hip; qpos root_x, root_z = hip position, root_pitch = θ3 -->");
            w.line(
                2,
                format!(r#"<body name="trunk" pos="{}">"#, v3(0.0, 0.0, stand)),
            );
            w.line(3, r#"<joint name="root_x" type="slide" axis="1 0 0"/>"#);
            w.line(
                3,
                format!(
                    r#"<joint name="root_z" type="slide" axis="0 0 1" ref="{}"/>"#,
                    n(stand)
                ),
            );
            w.line(3, r#"<joint name="root_pitch" axis="0 1 0"/>"#);
            w.line(3, link_inertial(&tr, tr.com));
            w.line(3, link_geom("trunk", tr.length, 0.04, "link"));
            w.line(3, r#"<site name="hip" pos="0 0 0" size="0.01"/>"#);
            for (leg, y) in [("left", 0.04), ("right", -0.04)] {
                w.line(
                    3,
                    format!(r#"<body name="{leg}_thigh" pos="{}">"#, v3(0.0, y, 0.0)),
                );
                w.line(4, format!(r#"<joint name="{leg}_hip" axis="0 -1 0"/>  <!-- swing: q3 = θ3 + θ4; stance: −q2 = θ3 − θ2 -->"#));
                w.line(4, link_inertial(&t, -(t.length - t.com)));
                w.line(
                    4,
                    link_geom(&format!("{leg}_thigh"), -t.length, 0.025, "link"),
                );
                w.line(
                    4,
                    format!(
                        r#"<body name="{leg}_shank" pos="{}">"#,
                        v3(0.0, 0.0, -t.length)
                    ),
                );
                w.line(5, format!(r#"<joint name="{leg}_knee" axis="0 1 0"/>  <!-- swing: q4 = θ4 − θ5; stance: q1 = θ1 − θ2 -->"#));
                w.line(5, link_inertial(&s, -(s.length - s.com)));
                w.line(
                    5,
                    link_geom(&format!("{leg}_shank"), -s.length, 0.02, "link"),
                );
                w.line(
                    5,
                    format!(
                        r#"<body name="{leg}_foot" pos="{}">"#,
                        v3(0.0, 0.0, -s.length)
                    ),
                );
                w.line(6, format!(r#"<joint name="{leg}_ankle" axis="0 -1 0"/>  <!-- foot flat: stance q0 = θ1; swing −θ5 -->"#));
                w.line(6, foot_inertial(feet));
                w.line(6, foot_geom(&format!("{leg}_foot"), "foot", feet));
                w.line(
                    6,
                    format!(r#"<site name="{leg}_ankle" pos="0 0 0" size="0.01"/>"#),
                );
                w.line(5, "</body>");
                w.line(4, "</body>");
                w.line(3, "</body>");
            }
            w.line(2, "</body>");
            w.line(1, "</worldbody>");
            let ranges = physical_ranges(&lim.tau_min, &lim.tau_max);
            w.line(1, "<!-- motor ranges cover both roles of a leg (hip: tau3 and -tau2, knee: tau1 and tau4, ankle: tau0) -->");
            w.line(1, "<actuator>");
            for leg in ["left", "right"] {
                for (j, (lo, hi)) in ["hip", "knee", "ankle"].iter().zip(ranges) {
                    let r = format!("{} {}", n(lo), n(hi));
                    w.line(2, format!(r#"<motor name="{leg}_{j}" joint="{leg}_{j}" ctrlrange="{r}" forcerange="{r}"/>"#));
                }
            }
            w.line(1, "</actuator>");
            let (q, qd) = floating_initial(&truth, &th0, &v0);
            w.line(1, "<keyframe>");
            w.line(
                2,
                format!(
                    r#"<key name="stand" qpos="{}"/>"#,
                    join([0.0, stand, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0].iter())
                ),
            );
            w.line(2, format!(r#"<key name="initial" qpos="{}" qvel="{}"/>  <!-- the scenario's initial state, left leg = stance (legs 1-2), rates projected onto the rear-foot constraint -->"#, join(q.iter()),
                join(qd.iter())));
            w.line(1, "</keyframe>");
        }
    }
    w.line(0, "</mujoco>");
    Ok(x.0)
}

/// MJCF text, one line at a time.
#[derive(Default)]
struct Xml(String);

impl Xml {
    /// Append `text` indented by `depth` levels of two spaces.
    fn line(&mut self, depth: usize, text: impl AsRef<str>) {
        for _ in 0..depth {
            self.0.push_str("  ");
        }
        self.0.push_str(text.as_ref());
        self.0.push('\n');
    }
}

fn join<'a>(v: impl Iterator<Item = &'a f64>) -> String {
    v.map(|x| n(*x)).collect::<Vec<_>>().join(" ")
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace("--", "- -")
}

/// The scenario's initial state with the rates projected onto the rear-foot
/// constraint, as `walker_sim::Simulation::new` does.
fn initial_state(sc: &Scenario, truth: &BipedModel) -> (Vec5, Vec5) {
    let th = sc.initial_state.theta();
    let v = traj_gen::project_dsp_velocity(truth, &th, &sc.initial_state.thetadot());
    (th, v)
}

/// `qpos`, `qvel` of the floating model for the spec state `(θ, θ̇)`, the
/// stance foot (legs 1–2 = `left`) at the world origin and both feet flat.
pub fn floating_initial(truth: &BipedModel, th: &Vec5, v: &Vec5) -> ([f64; 9], [f64; 9]) {
    let hip = truth.points(th).hip;
    let hipd = truth.hip_jacobian(th) * v;
    let q = [
        hip[0],
        hip[1] + FOOT_THICKNESS,
        th[2],
        th[2] - th[1],
        th[0] - th[1],
        th[0],
        th[2] + th[3],
        th[3] - th[4],
        -th[4],
    ];
    let qd = [
        hipd[0],
        hipd[1],
        v[2],
        v[2] - v[1],
        v[0] - v[1],
        v[0],
        v[2] + v[3],
        v[3] - v[4],
        -v[4],
    ];
    (q, qd)
}

pub fn run(args: Args) -> Result<(), CmdError> {
    let scenario = crate::walk_cmd::load_scenario(&args.scenario)?;
    let origin = args.scenario.display().to_string();
    let feet = Feet {
        mass: args.foot_mass,
        heel: args.foot_heel,
        toe: args.foot_toe,
        contact_timeconst: args.contact_timeconst,
    };
    let text = mjcf(&scenario, &origin, args.root, &feet)?;
    match &args.out {
        Some(path) => {
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).map_err(|e| {
                    CmdError::failed(format!("--out: cannot create {}: {e}", dir.display()))
                })?;
            }
            std::fs::write(path, text).map_err(|e| {
                CmdError::failed(format!("--out: cannot write {}: {e}", path.display()))
            })?;
            eprintln!("mjcf: wrote {}", path.display());
        }
        None => print!("{text}"),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mass(m: f64) -> Feet {
        Feet {
            mass: m,
            ..Feet::default()
        }
    }

    #[test]
    fn bad_feet_and_contact_time_constants_are_usage_errors() {
        let sc = paper();
        let bad = |f: Feet, flag: &str| {
            let e = mjcf(&sc, "paper.ron", Root::Floating, &f).unwrap_err();
            assert!(e.code == 2 && e.msg.contains(flag), "{}", e.msg);
        };
        let d = Feet::default();
        bad(Feet { heel: -0.1, ..d }, "--foot-heel");
        bad(Feet { toe: f64::NAN, ..d }, "--foot-toe");
        bad(
            Feet {
                heel: 0.0,
                toe: 0.0,
                ..d
            },
            "--foot-heel, --foot-toe",
        );
        bad(
            Feet {
                contact_timeconst: Some(0.0),
                ..d
            },
            "--contact-timeconst",
        );
        // the default time constant is twice the time step
        let f = mjcf(&sc, "paper.ron", Root::Floating, &d).unwrap();
        assert_eq!(f.matches(r#"solref="0.002 1""#).count(), 2);
        let long = Feet {
            heel: 0.3,
            toe: 0.3,
            ..d
        };
        let f = mjcf(&sc, "paper.ron", Root::Floating, &long).unwrap();
        assert!(
            f.contains(r#"type="box" pos="0.0 0.0 -0.005" size="0.3 0.03 0.005""#),
            "{f}"
        );
    }

    fn paper() -> Scenario {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/paper.ron"
        ))
        .unwrap();
        Scenario::from_ron(&text, "paper.ron").unwrap()
    }

    #[test]
    fn ranges_cover_both_roles_of_a_leg() {
        let lo = [-10.0, -20.0, -30.0, -40.0, -50.0];
        let hi = [11.0, 21.0, 35.0, 41.0, 51.0];
        let [hip, knee, ankle] = physical_ranges(&lo, &hi);
        assert_eq!(hip, (-40.0, 41.0));
        assert_eq!(knee, (-50.0, 51.0));
        assert_eq!(ankle, (-10.0, 11.0));
        // the stance hip range mirrored: −τ2 ∈ [−35, 30]
        let [hip, _, _] = physical_ranges(&lo, &[0.0, 0.0, 99.0, 1.0, 0.0]);
        assert_eq!(hip, (-99.0, 30.0));
    }

    #[test]
    fn bad_foot_mass_and_zero_inertia_are_usage_errors_naming_the_field() {
        let sc = paper();
        let e = mjcf(&sc, "paper.ron", Root::Floating, &mass(0.0)).unwrap_err();
        assert_eq!(e.code, 2);
        assert!(e.msg.contains("--foot-mass"), "{}", e.msg);
        let e = mjcf(&sc, "paper.ron", Root::Floating, &mass(f64::NAN)).unwrap_err();
        assert!(e.msg.contains("--foot-mass"), "{}", e.msg);
        // the foot mass does not matter with the stance foot welded
        assert!(mjcf(&sc, "paper.ron", Root::StanceFoot, &mass(0.0)).is_ok());
        let mut sc0 = sc.clone();
        sc0.model.thigh.inertia = 0.0;
        let e = mjcf(&sc0, "x.ron", Root::StanceFoot, &Feet::default()).unwrap_err();
        assert_eq!(e.code, 2);
        assert!(
            e.msg.contains("x.ron") && e.msg.contains("model.thigh.inertia"),
            "{}",
            e.msg
        );
    }

    #[test]
    fn floating_initial_maps_the_spec_angles_and_puts_the_hip_above_the_stance_foot() {
        let sc = paper();
        let m = BipedModel::new(sc.plant_params()).unwrap();
        let (th, v) = initial_state(&sc, &m);
        let (q, qd) = floating_initial(&m, &th, &v);
        // right (swing) leg: hip q3, knee q4; left (stance): hip −q2, knee q1, ankle q0
        let rel = biped_model::relative_angles(&th);
        assert_eq!(q[6], rel[3]);
        assert_eq!(q[7], rel[4]);
        assert_eq!(q[3], -rel[2]);
        assert_eq!(q[4], rel[1]);
        assert_eq!(q[5], rel[0]);
        assert!((q[1] - FOOT_THICKNESS - m.points(&th).hip[1]).abs() < 1e-15);
        assert_eq!(qd[2], v[2]);
        // the rear ankle (right foot) of the initial DSP posture is on the ground
        assert!(m.points(&th).tip[1].abs() < 1e-3);
    }

    #[test]
    fn the_text_names_every_joint_and_motor() {
        let sc = paper();
        let f = mjcf(&sc, "paper.ron", Root::Floating, &Feet::default()).unwrap();
        for j in ["root_x", "root_z", "root_pitch", "left_hip", "right_ankle"] {
            assert!(f.contains(&format!(r#"name="{j}""#)), "{j}");
        }
        assert_eq!(f.matches("<motor name=").count(), 6);
        let r = mjcf(&sc, "paper.ron", Root::StanceFoot, &Feet::default()).unwrap();
        assert_eq!(r.matches("<motor name=").count(), 5);
        assert_eq!(r.matches("<joint name=").count(), 5);
        assert!(r.contains(r#"friction="0.8 0.005 0.0001""#));
        assert!(r.contains(r#"ctrlrange="-100.0 100.0""#));
    }
}
