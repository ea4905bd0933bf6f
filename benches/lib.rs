//! What the bench binaries of `benches/benches/` share: a closed-loop
//! recording of control ticks and its replay through one `NmpcController`.
//!
//! A [`Recording`] runs a scenario in closed loop with
//! `walker_sim::Simulation` up to a start time and keeps the inputs of the
//! next [`TICKS`]` + 1` control ticks — `(t, step, phase, x0)` and a clone of
//! the (re-phased) reference — and the closed loop's own OCP of each tick. A
//! [`Replay`] feeds those ticks, one `control` call each, to a controller
//! with other settings (backend, horizon, contact rows), so every variant
//! sees the same states; tick 0 only primes the warm start.

use biped_model::{BipedModel, Phase};
use nmpc_core::prediction::join;
use nmpc_core::{
    BackendSettings, ContactConstraints, NmpcController, NmpcSettings, Ocp, Preparation, Softness,
    SqpMode, SqpSettings, TickInput, Vec10,
};
use std::hint::black_box;
use std::time::{Duration, Instant};
use traj_gen::Reference;
use walker_sim::{ReferenceAdapter, RunOptions, Scenario, Simulation};

/// `scenarios/paper.ron`.
pub const PAPER: &str = include_str!("../scenarios/paper.ron");
/// First timed tick [s] (tick 0, the primer, is one control period earlier).
pub const T_START: f64 = 0.3;
/// Timed ticks per sequence (plus one priming tick).
pub const TICKS: usize = 100;

/// The inputs of one control tick.
pub struct Tick {
    /// Time [s].
    pub t: f64,
    /// Step counter.
    pub step: usize,
    /// Support phase.
    pub phase: Phase,
    /// Measured state `(θ, θ̇)`.
    pub x0: Vec10,
    /// The reference as the closed loop held it (re-phased).
    pub reference: Reference,
}

/// A recorded closed-loop sequence at one horizon.
pub struct Recording {
    /// The controller's (nominal) model.
    pub model: BipedModel,
    /// The scenario's controller settings.
    pub settings: NmpcSettings,
    /// Control period [s].
    pub control_period: f64,
    /// Tick 0 (the primer) and the [`TICKS`] timed ticks.
    pub ticks: Vec<Tick>,
    /// The closed-loop controller's OCP of each tick, when it still held it
    /// after the tick (it does unless it prepared the next one).
    pub ocps: Vec<Option<Ocp>>,
}

/// The paper run's sequence: t ≈ 0.29..1.30 s (late single support, the
/// touchdown near 1.02 s, double support, lift-off near 1.26 s).
pub fn record() -> Recording {
    record_from(PAPER, "scenarios/paper.ron", T_START)
}

/// Run `text`'s scenario in closed loop up to `t_start` and record the
/// inputs of the next `TICKS + 1` control ticks.
pub fn record_from(text: &str, name: &str, t_start: f64) -> Recording {
    let sc = Scenario::from_ron(text, name).expect("scenario");
    let opts = RunOptions::default();
    let tc = sc.simulation.control_period;
    let mut sim = Simulation::new(&sc, &opts).expect("simulation");
    while sim.plant().state().t < t_start - tc - 1e-9 {
        sim.step();
        assert!(!sim.finished(), "the run ended before {t_start} s");
    }
    let mut ticks = Vec::new();
    let mut ocps = Vec::new();
    for _ in 0..=TICKS {
        let st = *sim.plant().state();
        ticks.push(Tick {
            t: st.t,
            step: st.step,
            phase: st.phase,
            x0: join(&st.theta, &st.thetadot),
            reference: sim.reference().clone(),
        });
        sim.step();
        assert!(!sim.finished(), "the run ended during the recording");
        let o = sim.controller().ocp();
        ocps.push((o.t0 == st.t).then(|| o.clone()));
    }
    Recording {
        model: BipedModel::new(sc.model).expect("model"),
        settings: sim.scenario().controller.clone(),
        control_period: tc,
        ticks,
        ocps,
    }
}

/// A controller replaying a recording, primed with tick 0.
pub struct Replay<'a> {
    rec: &'a Recording,
    settings: NmpcSettings,
    prepare: bool,
    /// The controller (its OCP and iterate are those of the last tick).
    pub ctrl: NmpcController,
    next: usize,
    /// The preparation made for the next tick, handed back to it (the
    /// controller uses it only if that tick has its step and phase).
    preparation: Option<Preparation>,
}

impl<'a> Replay<'a> {
    /// The recording's settings with `backend` at horizon `(np, nc)`;
    /// with `prepare`, each tick prepares the next one (RTI feedback).
    pub fn new(
        rec: &'a Recording,
        (np, nc): (usize, usize),
        backend: &BackendSettings,
        prepare: bool,
    ) -> Self {
        let mut settings = rec.settings.clone();
        settings.solver = backend.clone();
        settings.horizon.np = np;
        settings.horizon.nc = nc;
        Self::with_settings(rec, settings, prepare)
    }

    /// A replay with these settings, primed with tick 0; at the end of
    /// the sequence it starts again with a new controller (primed, untimed).
    pub fn with_settings(rec: &'a Recording, settings: NmpcSettings, prepare: bool) -> Self {
        let ctrl = NmpcController::new(rec.model.clone(), settings.clone()).expect("controller");
        let mut r = Self {
            rec,
            settings,
            prepare,
            ctrl,
            next: 0,
            preparation: None,
        };
        r.tick();
        r
    }

    /// Run the next tick; returns its output and the time of the `control` call.
    pub fn tick(&mut self) -> (nmpc_core::ControlOutput, Duration) {
        if self.next > TICKS {
            *self = Self::with_settings(self.rec, self.settings.clone(), self.prepare);
        }
        let k = self.next;
        let tk = &self.rec.ticks[k];
        let adapter = ReferenceAdapter(&tk.reference);
        let start = Instant::now();
        let input = TickInput {
            t: tk.t,
            step: tk.step,
            phase: tk.phase,
            x0: tk.x0,
        };
        let prep = self.preparation.take();
        let out = self.ctrl.control(black_box(&input), prep, &adapter);
        let elapsed = start.elapsed();
        if self.prepare {
            // as the closed loop: prepare the next tick from the prediction
            let tc = self.rec.control_period;
            if let Some(x0) = self.ctrl.predicted_state(tc) {
                let next = TickInput {
                    t: tk.t + tc,
                    x0,
                    ..input
                };
                self.preparation = self.ctrl.prepare(&next, &adapter);
            }
        }
        self.next = k + 1;
        (out, elapsed)
    }
}

/// The `p`-quantile (0..1, nearest rank) of `v`.
pub fn percentile(v: &[f64], p: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() - 1) as f64 * p).round() as usize]
}

/// `scenarios/long-sole-push-contact.ron`.
pub const LONG_SOLE_PUSH_CONTACT: &str = include_str!("../scenarios/long-sole-push-contact.ron");

/// The closed loop of `scenarios/long-sole-push-contact.ron` (0.07/0.19 m
/// sole, rows CoP in [−0.02, 0.14] m, μ_c 0.6, f_min 20 N, each soft
/// l1 = 100; riccati-rti, observer on), which walks its 10 steps only with
/// the rows, over its 60 N hip push: t ≈ 3.30..4.30 s (the push at
/// 3.4–3.6 s, the touchdown near 4.0 s, double support).
pub fn record_walk() -> Recording {
    let rec = record_from(
        LONG_SOLE_PUSH_CONTACT,
        "scenarios/long-sole-push-contact.ron",
        3.3,
    );
    assert!(
        !rec.settings.contact.is_off(),
        "the scenario has contact rows"
    );
    rec
}

/// Every contact group on, soft as in `scenarios/flat-foot-contact.ron`:
/// f_min 20 N, μ_c 0.6, centre of pressure in [−0.05, 0.12] m (the flat
/// foot's sole, so rows are active on some of the paper run's ticks), each
/// l1 = 100.
pub fn paper_contact_groups() -> ContactConstraints {
    let soft = Softness::Soft { l1: 100.0, l2: 0.0 };
    ContactConstraints::all(20.0, 0.6, 0.05, 0.12, soft)
}

/// The backends of the contact benches, with the paper scenario's
/// converged settings (`max_iter` 10, 0.5 s) and their one-iteration RTI:
/// `sqp_converged`, `riccati_converged`, `riccati_rti`.
pub fn contact_backends() -> [(&'static str, BackendSettings); 3] {
    let conv = SqpSettings {
        max_iter: 10,
        time_limit: 0.5,
        ..SqpSettings::default()
    };
    let rti = SqpSettings {
        mode: SqpMode::RealTimeIteration,
        rti_steps: 1,
        ..conv.clone()
    };
    [
        ("sqp_converged", BackendSettings::Sqp(conv.clone())),
        ("riccati_converged", BackendSettings::Riccati(conv)),
        ("riccati_rti", BackendSettings::Riccati(rti)),
    ]
}
