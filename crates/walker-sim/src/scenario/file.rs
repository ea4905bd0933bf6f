//! The scenario as written in a file. It differs from [`Scenario`] in one
//! field: `initial_state` is either explicit, `(theta_deg: [θ₁..θ₅],
//! thetadot: [θ̇₁..θ̇₅])`, or `Periodic`, the gait's own periodic start of
//! double support, `traj_gen::InitialState::periodic(model, gait)` (hip at
//! `hip_offset`, `hip_height − hip_height_amplitude` from the front foot,
//! rear foot at `−step_length`, hip velocity `step_length / step_period`).
//! `Periodic` is resolved on load, from the file's own `model` and `gait`
//! (after every override of `walk --set` or an atlas axis, which go through
//! this form), into the concrete state every consumer reads from
//! `Scenario::initial_state`.
//!
//! Written back, a scenario keeps its spelling: `Periodic` while its
//! `initial_state` still equals the periodic start of its `model` and
//! `gait` (the computation is deterministic, so reading it again gives the
//! same state bit for bit), the explicit numbers otherwise.

use super::{ObserverConfig, PlantSettings, Scenario, SimSettings};
use crate::sensors::SensorSettings;
use biped_model::{BipedModel, ModelParams};
use nmpc_core::NmpcSettings;
use serde::de;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use traj_gen::{GaitParams, InitialState};

/// `initial_state` as a scenario file gives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InitialStateSpec {
    /// An explicit posture and rates: `(theta_deg: [..], thetadot: [..])`
    /// (a struct name `InitialState(…)` may be written).
    Explicit(InitialState),
    /// `Periodic`: the gait's periodic start of double support, computed on
    /// load from the scenario's `model` and `gait`.
    Periodic,
}

impl Serialize for InitialStateSpec {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::Explicit(x) => x.serialize(s),
            Self::Periodic => s.serialize_unit_variant("InitialStateSpec", 1, "Periodic"),
        }
    }
}

impl<'de> Deserialize<'de> for InitialStateSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        // The two spellings differ in kind, an identifier or a struct. RON
        // hands a bare identifier to a plain visitor as a unit value, its
        // name dropped; serde's buffered content of an untagged enum keeps
        // it (as a string, and a named struct `InitialState(…)` as a map of
        // one entry). So the value is buffered so into a `ron::Value` (JSON
        // gives the same: a string or a map), then read.
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Buffered {
            Any(ron::Value),
        }
        let Buffered::Any(v) = Buffered::deserialize(d)?;
        spec_from_value(v).map_err(de::Error::custom)
    }
}

const EXPECTED: &str = "`Periodic` or `(theta_deg: (5 angles), thetadot: (5 rates))`";

fn spec_from_value(v: ron::Value) -> Result<InitialStateSpec, String> {
    let v = match v {
        ron::Value::String(s) if s == "Periodic" => return Ok(InitialStateSpec::Periodic),
        ron::Value::String(s) => return Err(format!("expected {EXPECTED}, got `{s}`")),
        ron::Value::Map(m)
            if m.len() == 1 && m.keys().all(|k| k == &ron::Value::from("InitialState")) =>
        {
            m.into_iter()
                .map(|(_, v)| v)
                .next()
                .unwrap_or(ron::Value::Unit)
        }
        v => v,
    };
    if !matches!(v, ron::Value::Map(_)) {
        return Err(format!("expected {EXPECTED}"));
    }
    InitialState::deserialize(v)
        .map(InitialStateSpec::Explicit)
        .map_err(|e| format!("{e} (expected {EXPECTED})"))
}

/// The file form of [`Scenario`]: the same fields in the same order, but
/// `initial_state` as written. (A new scenario field goes into both; the
/// conversions below destructure every field, so a missing one does not
/// compile.)
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename = "Scenario")]
pub(super) struct ScenarioFile {
    name: String,
    description: String,
    seed: u64,
    model: ModelParams,
    plant: PlantSettings,
    initial_state: InitialStateSpec,
    gait: GaitParams,
    controller: NmpcSettings,
    observer: ObserverConfig,
    simulation: SimSettings,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "crate::sensors::de_section",
        serialize_with = "crate::sensors::ser_section"
    )]
    sensors: Option<SensorSettings>,
}

/// Why a file's `initial_state` could not be resolved: the field and the
/// reason.
pub(super) type ResolveError = (&'static str, String);

/// The periodic start of `gait` for `model`, or why there is none (the
/// gait's own error when the gait is invalid, else the inverse kinematics').
impl InitialStateSpec {
    /// The initial state this spec gives for `model` and `gait` (`Periodic`:
    /// the gait's periodic start of double support); an error names the
    /// field that makes it impossible (`model` or `initial_state`) and why.
    pub fn resolve(
        self,
        model: &ModelParams,
        gait: &GaitParams,
    ) -> Result<InitialState, (&'static str, String)> {
        match self {
            InitialStateSpec::Explicit(s) => Ok(s),
            InitialStateSpec::Periodic => periodic_start(model, gait),
        }
    }
}

fn periodic_start(model: &ModelParams, gait: &GaitParams) -> Result<InitialState, ResolveError> {
    let m = BipedModel::new(*model).map_err(|e| ("model", e.to_string()))?;
    InitialState::periodic(&m, gait).map_err(|e| {
        let cause = match gait.validate(&m) {
            Err(g) => format!("gait: {g}"),
            Ok(()) => e.to_string(),
        };
        (
            "initial_state",
            format!("`Periodic`: the gait has no periodic start of double support: {cause}"),
        )
    })
}

impl ScenarioFile {
    /// The scenario with `initial_state` resolved (not yet validated).
    pub(super) fn resolve(self) -> Result<Scenario, ResolveError> {
        let periodic_start = self.initial_state == InitialStateSpec::Periodic;
        let initial_state = self.initial_state.resolve(&self.model, &self.gait)?;
        Ok(Scenario {
            name: self.name,
            description: self.description,
            seed: self.seed,
            model: self.model,
            plant: self.plant,
            initial_state,
            gait: self.gait,
            controller: self.controller,
            observer: self.observer,
            simulation: self.simulation,
            sensors: self.sensors,
            periodic_start,
        })
    }
}

impl TryFrom<ScenarioFile> for Scenario {
    type Error = String;

    fn try_from(f: ScenarioFile) -> Result<Self, String> {
        f.resolve()
            .map_err(|(field, reason)| format!("`{field}`: {reason}"))
    }
}

impl From<Scenario> for ScenarioFile {
    fn from(sc: Scenario) -> Self {
        let initial_state = sc.initial_state_spec();
        let Scenario {
            name,
            description,
            seed,
            model,
            plant,
            initial_state: _,
            gait,
            controller,
            observer,
            simulation,
            sensors,
            periodic_start: _,
        } = sc;
        Self {
            name,
            description,
            seed,
            model,
            plant,
            initial_state,
            gait,
            controller,
            observer,
            simulation,
            sensors,
        }
    }
}
