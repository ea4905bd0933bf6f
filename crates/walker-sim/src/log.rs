//! What a run records: one [`LogRow`] per control tick and the [`Event`]s,
//! with typed phase, status and event kind (serialized as the lower-case
//! names the log files use).

use biped_model::Phase;
use nmpc_core::SolveStatus;
use serde::{Serialize, Serializer};

/// Kind of a logged event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum EventKind {
    /// The initial rates were projected onto the rear-foot constraint.
    InitialState,
    /// The swing foot touched down (impact and leg switch).
    Touchdown,
    /// The rear foot left the ground.
    Liftoff,
    /// The next step's reference was re-phased to the actual touchdown.
    Rephase,
    /// Re-phasing failed; the run ends (a `fell` event follows).
    RephaseFailed,
    /// A measurement reaching the control law was not finite: the law held
    /// its fallback torque (named in the detail).
    BadMeasurement,
    /// A solve was not usable (the fallback torque was applied).
    SolverFailure,
    /// A solve stopped short of convergence with a usable plan.
    SolverNotConverged,
    /// A fallback torque was applied.
    Fallback,
    /// A contact condition was violated (onset).
    ContactViolation,
    /// A relative-angle limit was violated by the plant (onset).
    JointLimit,
    /// A plan relaxes a soft limit (onset).
    SoftLimitRelaxed,
    /// Every soft limit holds in the plan again.
    SoftLimitRestored,
    /// The robot fell; the run ends.
    Fell,
    /// The plant's integration (or the observer) failed numerically; the run ends.
    NumericalFailure,
}

impl EventKind {
    /// The name used in events.csv.
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::InitialState => "initial_state",
            EventKind::Touchdown => "touchdown",
            EventKind::Liftoff => "liftoff",
            EventKind::Rephase => "rephase",
            EventKind::RephaseFailed => "rephase_failed",
            EventKind::BadMeasurement => "bad_measurement",
            EventKind::SolverFailure => "solver_failure",
            EventKind::SolverNotConverged => "solver_not_converged",
            EventKind::Fallback => "fallback",
            EventKind::ContactViolation => "contact_violation",
            EventKind::JointLimit => "joint_limit",
            EventKind::SoftLimitRelaxed => "soft_limit_relaxed",
            EventKind::SoftLimitRestored => "soft_limit_restored",
            EventKind::Fell => "fell",
            EventKind::NumericalFailure => "numerical_failure",
        }
    }
}

impl std::fmt::Display for EventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for EventKind {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

fn phase_name<S: Serializer>(p: &Phase, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(p.as_str())
}

fn status_name<S: Serializer>(v: &SolveStatus, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(v.as_str())
}

/// One row of the closed-loop log (one per control tick).
#[derive(Debug, Clone, Serialize)]
pub struct LogRow {
    /// Time [s].
    pub t: f64,
    /// Plant phase (`ssp`, `dsp`).
    #[serde(serialize_with = "phase_name")]
    pub phase: Phase,
    /// Step index.
    pub step: usize,
    /// Angles [rad].
    pub theta: [f64; 5],
    /// Rates [rad/s].
    pub thetadot: [f64; 5],
    /// Reference angles [rad] (the reference in effect, re-phased at each touchdown).
    pub theta_ref: [f64; 5],
    /// The nominal reference (as planned before any re-phasing) at `t`, in
    /// the labels of this row's step [rad].
    pub theta_ref_nominal: [f64; 5],
    /// Applied actuator torque at the start of the tick (after the
    /// computation delay, if any) [N m] (the summary's peak torque is over
    /// every plant step).
    pub tau: [f64; 5],
    /// NMPC torque [N m].
    pub tau_nmpc: [f64; 5],
    /// True lumped generalized disturbance as seen by the nominal model [N m].
    pub td_true: [f64; 5],
    /// Observer estimate [N m].
    pub td_hat: [f64; 5],
    /// Hip, world [m].
    pub hip: [f64; 2],
    /// Swing tip, world [m].
    pub tip: [f64; 2],
    /// Stance foot, world x [m] (joint points follow from θ and this).
    pub stance_foot_x: f64,
    /// Solve time [ms] (the feedback phase when the tick was prepared).
    pub solve_ms: f64,
    /// Real-time-iteration preparation time for the next tick [ms] (0 if none).
    pub prep_ms: f64,
    /// Part of the solve spent linearizing (rollouts, stage Jacobians) [ms].
    pub linearize_ms: f64,
    /// Part of the solve spent in QP subproblems (assembly and solve) [ms].
    pub qp_ms: f64,
    /// Part of the solve spent in the line search (trial rollouts) [ms].
    pub line_search_ms: f64,
    /// Observer updates over the control period [ms].
    pub observer_ms: f64,
    /// Largest slack of the soft relative-angle limits in the last applied
    /// plan [rad] (0 when every limit is hard or none is relaxed; a failed
    /// tick, which applies the fallback, keeps the previous value).
    pub max_slack: f64,
    /// Solve status (`converged`, `rti`, …).
    #[serde(serialize_with = "status_name")]
    pub status: SolveStatus,
    /// SQP iterations.
    pub iterations: usize,
    /// Whether the iterate was warm.
    pub warm: bool,
    /// Whether a fallback torque was applied.
    pub fallback: bool,
    /// The angles the law saw at this tick [rad] (only with a `sensors`
    /// section; `theta` is the true state).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub theta_meas: Option<[f64; 5]>,
    /// The rates the law saw at this tick [rad/s] (only with a `sensors`
    /// section).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub thetadot_meas: Option<[f64; 5]>,
}

/// A logged event.
#[derive(Debug, Clone, Serialize)]
pub struct Event {
    /// Time [s].
    pub t: f64,
    /// Step index.
    pub step: usize,
    /// Kind.
    pub kind: EventKind,
    /// Details.
    pub detail: String,
}

/// `name by amount; …` of named violations or slacks, for the event log.
pub(crate) fn describe(v: &[nmpc_core::Violation]) -> String {
    v.iter()
        .map(|v| format!("{} by {:.3e}", v.name, v.amount))
        .collect::<Vec<_>>()
        .join("; ")
}

/// ` worst: …` of a report's named violations, or nothing when there are none.
pub(crate) fn worst_suffix(r: Option<&nmpc_core::SolveReport>) -> String {
    match r {
        Some(r) if !r.worst_violations.is_empty() => {
            format!(" worst: {}", describe(&r.worst_violations))
        }
        _ => String::new(),
    }
}
