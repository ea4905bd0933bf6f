//! Scenario files (RON): everything a run uses, explicit, validated before
//! anything runs. Unknown keys are rejected (`deny_unknown_fields`).

mod file;
mod ron_path;
mod validate;

pub use file::InitialStateSpec;

use crate::sensors::SensorSettings;
use biped_model::ModelParams;
use ndo::ObserverSettings;
use nmpc_core::NmpcSettings;
use serde::{Deserialize, Serialize};
use thiserror::Error;
use traj_gen::{GaitParams, InitialState};

/// A scenario could not be loaded or is inconsistent.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// The file does not parse (syntax, unknown or missing key, wrong type).
    #[error("{origin}: {message}")]
    Parse {
        /// File name (or other origin).
        origin: String,
        /// Parser message with line and column.
        message: String,
    },
    /// A field has an invalid or inconsistent value.
    #[error("{origin}: `{field}`: {reason}")]
    Invalid {
        /// File name.
        origin: String,
        /// Dotted field path.
        field: String,
        /// Why.
        reason: String,
    },
}

/// Parameter mismatch of the plant relative to the nominal model ("internal
/// disturbance", spec Section 13): factors on the nominal values, each finite
/// and > 0. The plant's trunk inertia is `inertia · trunk_inertia · I_trunk`,
/// each leg link's (shank, thigh) `inertia · leg_inertia · I_link`: `inertia`
/// is the overall factor, the per-link ones (default 1) refine it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mismatch {
    /// Factor on the trunk mass (1 = nominal).
    pub trunk_mass: f64,
    /// Factor on the shank and thigh masses.
    pub leg_mass: f64,
    /// Factor on every link inertia (multiplies the per-link factors).
    pub inertia: f64,
    /// Factor on the trunk inertia, on top of `inertia` (default 1).
    #[serde(default = "one")]
    pub trunk_inertia: f64,
    /// Factor on the shank and thigh inertias, on top of `inertia` (default 1).
    #[serde(default = "one")]
    pub leg_inertia: f64,
}

fn one() -> f64 {
    1.0
}

impl Mismatch {
    /// No mismatch.
    pub fn none() -> Self {
        Self {
            trunk_mass: 1.0,
            leg_mass: 1.0,
            inertia: 1.0,
            trunk_inertia: 1.0,
            leg_inertia: 1.0,
        }
    }
}

/// Which rates the friction of seed eq. (21) acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FrictionKind {
    /// No friction.
    None,
    /// On each absolute rate θ̇_i (the seed's form).
    Absolute,
    /// On each relative joint rate q̇_j, mapped to generalized forces by Rᵀ.
    Relative,
}

/// Joint friction `T_f,i = level · (coulomb · s(θ̇_i) + viscous · θ̇_i)`,
/// entering the plant as `−T_f`. Inside the integrator the sign is smoothed,
/// `s(v) = tanh(v / smoothing)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionSettings {
    /// Where it acts.
    pub kind: FrictionKind,
    /// Coulomb level [N m] (seed: 5).
    pub coulomb: f64,
    /// Viscous coefficient [N m s/rad] (seed: 0.6).
    pub viscous: f64,
    /// Smoothing rate ε of the sign [rad/s] (0.01).
    pub smoothing: f64,
    /// Friction level: a factor on both `coulomb` and `viscous` (finite,
    /// >= 0; default 1), one field for "more or less friction" (an atlas axis).
    #[serde(default = "one")]
    pub level: f64,
}

impl FrictionSettings {
    /// The Coulomb level and viscous coefficient in effect:
    /// `(level · coulomb, level · viscous)`.
    pub fn effective(&self) -> (f64, f64) {
        (self.level * self.coulomb, self.level * self.viscous)
    }
}

/// Where a push acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum PushPoint {
    /// At the hip.
    Hip,
    /// At the top of the trunk.
    TrunkTop,
}

/// An external force over a time window (world frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Push {
    /// Point of application.
    pub point: PushPoint,
    /// Force (x, y) [N].
    pub force: [f64; 2],
    /// Start [s].
    pub start: f64,
    /// Duration [s].
    pub duration: f64,
}

/// The supporting feet (stance foot, and the rear foot in double support).
///
/// Every supporting foot is a unilateral frictional contact: it stays down
/// only while its normal force is > 0 and `|F_x| ≤ μ F_y` (μ =
/// `plant.ground_friction`). A flat foot also needs its centre of pressure
/// `p = −τ₁ / F_y` (spec sign convention: a negative ankle torque, the one a
/// forward lean needs, moves it toward the toe) inside `[−heel, toe]`; the
/// rear foot in double support is the unactuated tip of the swing shank, a
/// point contact whose centre of pressure is at the ankle.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum FootModel {
    /// The seed's pinned point foot with ankle torque: no limit on the centre
    /// of pressure (it is reported). The default.
    #[default]
    Point,
    /// A rigid flat foot reaching `heel` behind and `toe` ahead of the ankle [m].
    Flat {
        /// Length behind the ankle [m] (>= 0).
        heel: f64,
        /// Length ahead of the ankle [m] (>= 0; heel + toe > 0).
        toe: f64,
    },
}

/// When a violated contact condition of a supporting foot ends the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSettings {
    /// A violation of a supporting foot's condition (normal force ≤ 0
    /// outside a lift-off, outside the friction cone, centre of pressure off
    /// the foot) that lasts longer than this ends the run as `fell` [s]; an
    /// impulsive violation (at an impact) ends it at once.
    pub tolerance: f64,
    /// Whether such a violation ends the run (default true). When false the
    /// violations are only counted and timed, and a run that walks every
    /// step ends `completed_with_violations`, never `completed`: for
    /// demonstrations of the controller beyond what the contacts allow.
    #[serde(default = "yes")]
    pub end_run: bool,
}

fn yes() -> bool {
    true
}

impl Default for ContactSettings {
    fn default() -> Self {
        Self {
            tolerance: 0.002,
            end_run: true,
        }
    }
}

/// The simulated robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSettings {
    /// Parameter mismatch relative to the nominal model.
    pub mismatch: Mismatch,
    /// Joint friction.
    pub friction: FrictionSettings,
    /// External pushes.
    pub pushes: Vec<Push>,
    /// Ground friction coefficient μ of the supporting feet.
    pub ground_friction: f64,
    /// The supporting feet (default `Point`).
    #[serde(default)]
    pub foot: FootModel,
    /// When a contact violation ends the run (default: longer than 2 ms).
    #[serde(default)]
    pub contact: ContactSettings,
}

/// The disturbance observer of the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObserverConfig {
    /// Feed the estimate back (`τ = τ_NMPC − R⁻ᵀ T̂_d`). When false the
    /// observer still runs and is logged, but nothing is fed back.
    pub enabled: bool,
    /// Observer settings.
    pub settings: ObserverSettings,
}

/// Fall detection.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FallSettings {
    /// Hip height below which the robot has fallen [m].
    pub min_hip_height: f64,
    /// Largest |θ₃| (trunk from upright) [rad].
    pub max_trunk_angle: f64,
    /// Depth of the swing foot below the ground that counts as a fall [m].
    pub max_foot_penetration: f64,
}

/// Time stepping of the closed loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSettings {
    /// Plant integration step [s] (one step of the implicit–explicit
    /// scheme, the friction implicit, see `docs/plant.md`).
    pub dt: f64,
    /// Sensor and observer period [s], a whole multiple of `dt` dividing
    /// `control_period` (default: `dt`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_period: Option<f64>,
    /// Control period [s] (a whole multiple of `dt`; zero-order hold).
    pub control_period: f64,
    /// Extra time after the scheduled end of the gait before the run stops [s].
    pub max_overrun: f64,
    /// Baumgarte constants (α [1/s], β [1/s]) of the DSP constraint:
    /// `J θ̈ + J̇θ̇ = −2α J θ̇ − β² (tip − foot)`.
    pub baumgarte: [f64; 2],
    /// Swing-tip height [m] above which touchdown detection is armed (no
    /// touchdown is detected while the foot has not yet risen this high).
    pub touchdown_arm_height: f64,
    /// Fall detection.
    pub fall: FallSettings,
}

/// A complete scenario. It is read and written through its file form
/// (`scenario/file.rs`), whose `initial_state` may be `Periodic`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "file::ScenarioFile", into = "file::ScenarioFile")]
pub struct Scenario {
    /// Short name.
    pub name: String,
    /// What the scenario shows.
    pub description: String,
    /// Seed of the sensor noise (`sensors`); the same seed gives the same
    /// run bit for bit (recorded in run.json).
    pub seed: u64,
    /// Nominal model (the controller's and the observer's).
    pub model: ModelParams,
    /// The simulated robot.
    pub plant: PlantSettings,
    /// Initial state: as the file gives it, or for `initial_state:
    /// Periodic` the gait's periodic start of double support
    /// (`InitialState::periodic(model, gait)`), computed on load.
    pub initial_state: InitialState,
    /// Reference gait.
    pub gait: GaitParams,
    /// NMPC.
    pub controller: NmpcSettings,
    /// Disturbance observer.
    pub observer: ObserverConfig,
    /// Time stepping.
    pub simulation: SimSettings,
    /// Sensors and timing between the plant and the law (docs/sensors.md):
    /// `sensors: (…)`, every part off unless set. Absent: the law sees the
    /// exact state and its torque is applied at once (the seed's loop), and
    /// the run logs no measured columns.
    pub sensors: Option<SensorSettings>,
    /// Whether the file said `initial_state: Periodic` (written back so while
    /// `initial_state` is still that start: [`Scenario::initial_state_spec`]).
    periodic_start: bool,
}

impl Scenario {
    /// Parse and validate a scenario from RON text. `origin` names the source
    /// (the file name) in every error.
    ///
    /// # Errors
    /// [`ScenarioError`] naming the file, the field and the reason.
    pub fn from_ron(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        let raw: file::ScenarioFile = ron::from_str(text).map_err(|e| ScenarioError::Parse {
            origin: origin.to_string(),
            message: ron_path::parse_message(text, &e),
        })?;
        let sc = raw
            .resolve()
            .map_err(|(field, reason)| validate::invalid(origin, field, reason))?;
        sc.validate(origin)?;
        Ok(sc)
    }

    /// Serialize to pretty RON (the scenario as run; reading it back gives
    /// this scenario bit for bit). A periodic start is written `Periodic`,
    /// with the state it resolves to in a comment above it.
    pub fn to_ron(&self) -> String {
        let text =
            ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default().struct_names(true))
                .unwrap_or_else(|e| format!("// serialization failed: {e}"));
        if self.initial_state_spec() != InitialStateSpec::Periodic {
            return text;
        }
        let s = &self.initial_state;
        let line = "    initial_state: Periodic,";
        let note = format!(
            "    // Periodic: resolved on load to theta_deg: {:?}, thetadot: {:?}\n{line}",
            s.theta_deg, s.thetadot
        );
        text.replacen(line, &note, 1)
    }

    /// `initial_state` as it is written back: `Periodic` when the file said
    /// so and `initial_state` still equals the periodic start of `model` and
    /// `gait` (it does unless a field was changed in code after loading),
    /// else the explicit state.
    pub fn initial_state_spec(&self) -> InitialStateSpec {
        let periodic = self.periodic_start
            && InitialStateSpec::Periodic
                .resolve(&self.model, &self.gait)
                .ok()
                == Some(self.initial_state);
        if periodic {
            InitialStateSpec::Periodic
        } else {
            InitialStateSpec::Explicit(self.initial_state)
        }
    }

    /// The sensor and observer period [s] (`simulation.sensor_period`, or `dt`).
    pub fn sensor_period(&self) -> f64 {
        self.simulation.sensor_period.unwrap_or(self.simulation.dt)
    }

    /// The plant's (true) parameters.
    pub fn plant_params(&self) -> ModelParams {
        let m = self.plant.mismatch;
        let mut p = self.model.scaled(m.trunk_mass, m.leg_mass, m.inertia);
        // the per-link factors on top of the overall one (1 by default: exact)
        p.trunk.inertia *= m.trunk_inertia;
        p.shank.inertia *= m.leg_inertia;
        p.thigh.inertia *= m.leg_inertia;
        p
    }
}
