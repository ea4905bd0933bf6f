//! What the biped-control tests share: the law's settings at a short
//! horizon and the paper gait from the seed's initial condition.

use biped_control::{LawSettings, Measurement};
use biped_model::{BipedModel, ModelParams};
use ndo::ObserverSettings;
use nmpc_core::{BackendSettings, NmpcSettings, SqpMode, SqpSettings};
use traj_gen::{project_dsp_velocity, GaitParams, InitialState, Reference};

/// The paper's weights and limits at Np = 10, Nc = 5, the Riccati backend
/// in `mode`, the paper observer (c = 200), feedback on or off.
pub fn law_settings(feedback: bool, mode: SqpMode) -> LawSettings {
    LawSettings {
        nmpc: NmpcSettings::paper(
            10,
            5,
            BackendSettings::Riccati(SqpSettings {
                mode,
                ..SqpSettings::default()
            }),
        ),
        observer: ObserverSettings::paper(200.0),
        observer_feedback: feedback,
        control_period: 0.01,
    }
}

/// The model, the paper gait from the seed's initial condition (rates
/// projected onto the rear-foot constraint), and that condition.
pub fn setup() -> (BipedModel, Reference, Measurement) {
    let model = BipedModel::new(ModelParams::default()).unwrap();
    let mut init = InitialState::seed();
    let v0 = project_dsp_velocity(&model, &init.theta(), &init.thetadot());
    init.thetadot = std::array::from_fn(|k| v0[k]);
    let reference = Reference::new(&model, &GaitParams::paper(), &init).unwrap();
    (model, reference, Measurement::new(init.theta(), v0))
}
