//! A run's parts from its scenario: the resolved scenario, the plant at the
//! initial state, and the [`BipedController`] (also for other simulators:
//! [`controller_for`]).

use super::{RunOptions, SimError};
use crate::plant::{Plant, PlantState};
use crate::scenario::Scenario;
use biped_control::{BipedController, ControllerSettings, LawSettings, Leg, LiftoffRule};
use biped_model::{BipedModel, Phase, Vec2, Vec5};
use traj_gen::Reference;

/// The stance leg of step 0 in walker-sim (legs 1–2 of the reference's
/// first step are the left leg).
pub const FIRST_STANCE: Leg = Leg::Left;

/// The scenario with the run's overrides, validated again.
pub(super) fn resolve(scenario: &Scenario, opts: &RunOptions) -> Result<Scenario, SimError> {
    let mut sc = scenario.clone();
    if let Some(b) = &opts.backend {
        sc.controller.solver = b.clone();
    }
    if let Some(n) = opts.ndo {
        sc.observer.enabled = n;
    }
    if let Some((np, nc)) = opts.horizon {
        sc.controller.horizon.np = np;
        sc.controller.horizon.nc = nc;
    }
    sc.validate(&sc.name.clone())?;
    Ok(sc)
}

fn setup(e: &dyn std::fmt::Display) -> SimError {
    SimError::Setup(e.to_string())
}

/// The settings of the controller a scenario describes (sample period: the
/// sensor period).
pub fn controller_settings(sc: &Scenario) -> ControllerSettings {
    ControllerSettings {
        law: LawSettings {
            nmpc: sc.controller.clone(),
            observer: sc.observer.settings,
            observer_feedback: sc.observer.enabled,
            control_period: sc.simulation.control_period,
        },
        sample_period: sc.sensor_period(),
        initial_stance: FIRST_STANCE,
        liftoff: LiftoffRule::Scheduled,
    }
}

/// What a run starts from.
pub(super) struct Start {
    /// The nominal model (the controller's).
    pub nominal: BipedModel,
    /// The reference gait (nominal model, projected initial rates).
    pub reference: Reference,
    /// The plant at the initial state.
    pub plant: Plant,
    /// `|Δθ̇|` of the projection of the initial rates [rad/s].
    pub init_correction: f64,
}

/// The nominal model, the reference and the plant of a (resolved) scenario:
/// the initial rates projected onto the rear-foot constraint with the
/// plant's model (spec Section 14).
pub(super) fn start(sc: &Scenario) -> Result<Start, SimError> {
    let nominal = BipedModel::new(sc.model).map_err(|e| setup(&e))?;
    let truth = BipedModel::new(sc.plant_params()).map_err(|e| setup(&e))?;
    let th0 = sc.initial_state.theta();
    let v_raw = sc.initial_state.thetadot();
    let v0 = traj_gen::project_dsp_velocity(&truth, &th0, &v_raw);
    let init_correction = (v0 - v_raw).norm();
    let mut init = sc.initial_state;
    init.thetadot = arr5(&v0);
    let reference = Reference::new(&nominal, &sc.gait, &init).map_err(|e| setup(&e))?;
    let tip0 = truth.points(&th0).tip;
    let state = PlantState {
        t: 0.0,
        theta: th0,
        thetadot: v0,
        phase: Phase::Dsp,
        step: 0,
        stance_foot: Vec2::zeros(),
        rear_foot: Vec2::new(tip0[0], 0.0),
    };
    let plant = Plant::new(
        truth,
        state,
        sc.plant.friction,
        sc.plant.pushes.clone(),
        &sc.simulation,
    );
    Ok(Start {
        nominal,
        reference,
        plant,
        init_correction,
    })
}

/// The controller a scenario's run uses, for another simulator (the
/// Python binding, MuJoCo): the nominal model, the reference gait from the
/// scenario's initial state and [`controller_settings`]; the left leg
/// stands first. Overrides are applied as in [`super::Simulation::new`].
///
/// # Errors
/// [`SimError`] if the scenario or a component is invalid.
pub fn controller_for(scenario: &Scenario, opts: &RunOptions) -> Result<BipedController, SimError> {
    let sc = resolve(scenario, opts)?;
    let s = start(&sc)?;
    BipedController::new(s.nominal, &controller_settings(&sc), s.reference).map_err(|e| setup(&e))
}

pub(super) fn arr5(v: &Vec5) -> [f64; 5] {
    std::array::from_fn(|k| v[k])
}
