//! The run's statistics: counters kept while it runs ([`RunStats`]) and the
//! [`Summary`] computed from them and the log when it ends.

use crate::log::LogRow;
use biped_model::Phase;
use serde::{Serialize, Serializer};

/// Percentiles of a distribution [ms].
#[derive(Debug, Clone, Copy, Serialize, Default, PartialEq)]
pub struct Distribution {
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Maximum.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

impl Distribution {
    /// From samples (NaN-free).
    pub fn of(v: &[f64]) -> Self {
        if v.is_empty() {
            return Self::default();
        }
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let q = |p: f64| s[((s.len() - 1) as f64 * p).round() as usize];
        Self {
            p50: q(0.5),
            p95: q(0.95),
            max: s[s.len() - 1],
            mean: s.iter().sum::<f64>() / s.len() as f64,
        }
    }
}

/// Distributions of the per-phase times of a run [ms].
#[derive(Debug, Clone, Copy, Serialize, Default, PartialEq)]
pub struct PhaseTiming {
    /// Rollouts and stage Jacobians (model, RK4, sensitivities).
    pub linearize: Distribution,
    /// QP subproblems (assembly and solve).
    pub qp: Distribution,
    /// Merit line search.
    pub line_search: Distribution,
    /// Observer updates during the control period.
    pub observer: Distribution,
    /// The solve call (feedback phase when prepared).
    pub total: Distribution,
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum RunStatus {
    /// Every planned step was walked with every contact condition met
    /// throughout (no contact violation of any length).
    Completed,
    /// Every planned step was walked, but a contact condition was violated
    /// for less than the tolerance that ends a run (or a swing foot
    /// scuffed the ground); the summary counts them.
    CompletedWithViolations,
    /// The robot fell: a fall criterion, a supporting foot that lifted,
    /// slipped or tipped, or a reference that could not be re-phased
    /// (the summary names the cause).
    Fell,
    /// The plant's integration (or the observer) failed numerically: not a
    /// physical outcome.
    NumericalFailure,
    /// Time ran out before the last step.
    Incomplete,
}

impl RunStatus {
    /// The name used in summary.json (`completed`, `completed_with_violations`,
    /// `fell`, `numerical_failure`, `incomplete`).
    pub fn as_str(self) -> &'static str {
        match self {
            RunStatus::Completed => "completed",
            RunStatus::CompletedWithViolations => "completed_with_violations",
            RunStatus::Fell => "fell",
            RunStatus::NumericalFailure => "numerical_failure",
            RunStatus::Incomplete => "incomplete",
        }
    }
}

/// Mean and largest absolute value of a list of errors.
#[derive(Debug, Clone, Copy, Serialize, Default, PartialEq)]
pub struct AbsError {
    /// Number of samples.
    pub count: usize,
    /// Mean |e|.
    pub mean_abs: f64,
    /// Largest |e|.
    pub max_abs: f64,
}

impl AbsError {
    /// From samples (zeros when empty).
    pub fn of(v: &[f64]) -> Self {
        if v.is_empty() {
            return Self::default();
        }
        Self {
            count: v.len(),
            mean_abs: v.iter().map(|x| x.abs()).sum::<f64>() / v.len() as f64,
            max_abs: v.iter().fold(0.0, |m: f64, x| m.max(x.abs())),
        }
    }
}

impl std::fmt::Display for RunStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for RunStatus {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// Summary of a run (`summary.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Backend name.
    pub backend: String,
    /// Observer feedback on.
    pub ndo: bool,
    /// How the run ended.
    pub status: RunStatus,
    /// Why it fell, if it did.
    pub fall_reason: Option<String>,
    /// Why the run is not `completed` (the fall, the plant failure, the
    /// first contact violation, or the steps missing); null when completed.
    pub cause: Option<String>,
    /// Touchdowns completed.
    pub steps_completed: usize,
    /// Steps planned.
    pub steps_planned: usize,
    /// Simulated time [s].
    pub sim_time_s: f64,
    /// RMS tracking error per joint [deg].
    pub rms_tracking_error_deg: [f64; 5],
    /// RMS over all joints [deg].
    pub rms_tracking_error_deg_all: f64,
    /// Largest tracking error [deg].
    pub max_tracking_error_deg: f64,
    /// RMS over all joints against the nominal schedule [deg]: the reference
    /// as planned before any re-phasing, sampled at the same times (the
    /// plant's angles relabelled to the nominal step's legs). Includes
    /// the schedule mismatch the re-phased figure leaves out.
    pub rms_tracking_error_nominal_deg_all: f64,
    /// Largest tracking error against the nominal schedule [deg].
    pub max_tracking_error_nominal_deg: f64,
    /// Peak |τ| per actuator over every applied plant step [N m].
    pub peak_torque_nm: [f64; 5],
    /// Plant steps with at least one saturated actuator.
    pub torque_saturation_count: usize,
    /// Solve time distribution [ms].
    pub solve_time_ms: Distribution,
    /// Compute time per control tick [ms]: solve (feedback) plus the
    /// preparation made for that tick — the figure to compare backends by.
    pub tick_time_ms: Distribution,
    /// Real-time-iteration preparation time distribution [ms] (zeros when the
    /// backend or mode has no preparation/feedback split).
    pub preparation_time_ms: Distribution,
    /// Ticks whose solve was not usable.
    pub solver_failures: usize,
    /// Ticks whose solve stopped short of convergence with a usable plan
    /// (`max_iterations`, `time_limit`; each logged as a
    /// `solver_not_converged` event with its residuals and worst violations).
    pub solver_not_converged: usize,
    /// Ticks that applied a fallback torque.
    pub fallbacks: usize,
    /// Simulated time / wall time.
    pub real_time_factor: f64,
    /// RMS of (T̂_d − T_d) over the SSP ticks [N m] (null without NDO feedback).
    pub disturbance_estimate_rms_error_nm: Option<f64>,
    /// Contact-condition violations (onsets): a supporting foot's normal
    /// force ≤ 0, outside its friction cone, its centre of pressure off a
    /// flat foot, an impact impulse that pulls or slides, swing-foot scuffing.
    pub contact_violations: usize,
    /// Total time during which a contact condition was violated [s].
    pub contact_violation_time_s: f64,
    /// Touchdown time minus the touchdown of the schedule in effect [ms].
    pub touchdown_timing_error_ms: AbsError,
    /// Landing foot x minus the planned landing x of the schedule in effect [m].
    pub step_length_error_m: AbsError,
    /// Touchdowns whose re-phasing of the reference failed (each ends the run).
    pub rephase_failures: usize,
    /// Measurements (ticks or sensor samples) the control law refused as
    /// non-finite; it held its fallback torque.
    pub bad_measurements: usize,
    /// Joint-limit violations of the plant (onsets).
    pub joint_limit_violations: usize,
    /// Control ticks whose plan relaxes a soft limit (slack > 1e-6 rad).
    pub soft_limit_ticks: usize,
    /// Largest slack of the soft limits over the run [rad].
    pub max_slack_rad: f64,
    /// Norm of the projection of the initial rates onto the DSP constraint [rad/s].
    pub initial_velocity_correction: f64,
    /// Largest |centre of pressure| of the stance foot, `|τ₁ / F_y|` [m].
    pub max_cop_offset_m: f64,
    /// Smallest vertical impulse on the old stance (then rear) foot at an
    /// impact, `M Δv_com − Λ` [N s] (null without a touchdown). Spec
    /// Section 9 holds that foot pinned through the impact; a negative value
    /// means a real foot would unload there (not counted as a violation).
    pub min_rear_impulse_at_impact_ns: Option<f64>,
    /// Newton iterations of the plant's implicit friction stages, in total
    /// (four stages per plant step; docs/plant.md).
    pub friction_newton_iterations: usize,
    /// Mean SQP iterations per tick.
    pub mean_iterations: f64,
    /// Mean SQP iterations of the ticks that started warm (shifted previous
    /// solution) and of those that started cold.
    pub mean_iterations_warm_cold: [f64; 2],
    /// Per-phase time per tick [ms]: linearization, QP, line search, observer
    /// (sum over the control period), and the whole solve.
    pub timing_ms: PhaseTiming,
    /// Wall time of the run [s].
    pub wall_time_s: f64,
    /// Sensor and torque figures (only with a `sensors` section).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sensing: Option<crate::sensors::SensingSummary>,
}

/// Counters kept while the run goes.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct RunStats {
    /// Plant steps with a saturated actuator.
    pub saturated_steps: usize,
    /// Ticks whose solve was not usable.
    pub solver_failures: usize,
    /// Usable ticks that stopped short of convergence.
    pub not_converged: usize,
    /// Ticks that applied a fallback torque.
    pub fallbacks: usize,
    /// Contact-violation onsets.
    pub contact_violations: usize,
    /// Joint-limit-violation onsets.
    pub joint_limit_violations: usize,
    /// Ticks whose plan relaxes a soft limit.
    pub soft_limit_ticks: usize,
    /// Largest soft-limit slack [rad].
    pub max_slack: f64,
    /// Largest |centre of pressure| [m].
    pub max_cop: f64,
    /// Total contact-violation time [s].
    pub contact_violation_time: f64,
    /// Peak |τ| per actuator over the applied plant steps [N m].
    pub peak_torque: [f64; 5],
    /// Touchdown timing errors [s].
    pub touchdown_errors: Vec<f64>,
    /// Step-length errors [m].
    pub step_length_errors: Vec<f64>,
    /// Failed re-phasings.
    pub rephase_failures: usize,
    /// Measurements the control law refused as non-finite.
    pub bad_measurements: usize,
    /// Smallest vertical impulse on the old stance foot at an impact [N s].
    pub min_rear_impulse: f64,
    /// Newton iterations of the implicit friction stages of all plant steps.
    pub friction_iterations: usize,
}

/// What the summary says of the run besides the statistics.
pub(crate) struct RunFacts {
    pub scenario: String,
    pub backend: String,
    pub ndo: bool,
    pub status: RunStatus,
    pub fall_reason: Option<String>,
    pub cause: Option<String>,
    pub steps_completed: usize,
    pub steps_planned: usize,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub initial_velocity_correction: f64,
}

/// Tracking, torque and estimate figures of the log.
struct Tracking {
    rms: [f64; 5],
    rms_all: f64,
    max_err: f64,
    rms_nominal: f64,
    max_nominal: f64,
    estimate_rms: Option<f64>,
}

impl Tracking {
    fn of(rows: &[LogRow]) -> Self {
        let n = rows.len().max(1) as f64;
        let mut sq = [0.0; 5];
        let mut max_err: f64 = 0.0;
        let (mut sq_nom, mut max_nom) = (0.0, 0.0f64);
        let mut est_sq = 0.0;
        let mut est_n = 0usize;
        for r in rows {
            for k in 0..5 {
                let e = (r.theta[k] - r.theta_ref[k]).to_degrees();
                sq[k] += e * e;
                max_err = max_err.max(e.abs());
                let en = (r.theta[k] - r.theta_ref_nominal[k]).to_degrees();
                sq_nom += en * en;
                max_nom = max_nom.max(en.abs());
            }
            if r.phase == Phase::Ssp {
                for k in 0..5 {
                    let e = r.td_hat[k] - r.td_true[k];
                    est_sq += e * e;
                }
                est_n += 5;
            }
        }
        Self {
            rms: std::array::from_fn(|k| (sq[k] / n).sqrt()),
            rms_all: (sq.iter().sum::<f64>() / (5.0 * n)).sqrt(),
            max_err,
            rms_nominal: (sq_nom / (5.0 * n)).sqrt(),
            max_nominal: max_nom,
            estimate_rms: (est_n > 0).then(|| (est_sq / est_n as f64).sqrt()),
        }
    }
}

/// Solve-time and iteration figures of the log.
struct Timing {
    solve: Distribution,
    prep: Distribution,
    tick: Distribution,
    mean_iterations: f64,
    warm_cold: [f64; 2],
    phases: PhaseTiming,
}

impl Timing {
    fn of(rows: &[LogRow]) -> Self {
        let n = rows.len().max(1) as f64;
        let (mut solve, mut prep, mut tick) = (Vec::new(), Vec::new(), Vec::new());
        let mut prev_prep = 0.0;
        let mut iters = 0.0;
        let (mut wi, mut wn, mut ci, mut cn) = (0.0, 0usize, 0.0, 0usize);
        let (mut lin, mut qp, mut ls, mut obs) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for r in rows {
            solve.push(r.solve_ms);
            prep.push(r.prep_ms);
            // the preparation logged on a row is for the next tick
            tick.push(r.solve_ms + prev_prep);
            prev_prep = r.prep_ms;
            iters += r.iterations as f64;
            if r.warm {
                wi += r.iterations as f64;
                wn += 1;
            } else {
                ci += r.iterations as f64;
                cn += 1;
            }
            lin.push(r.linearize_ms);
            qp.push(r.qp_ms);
            ls.push(r.line_search_ms);
            obs.push(r.observer_ms);
        }
        let mean = |s: f64, c: usize| if c > 0 { s / c as f64 } else { f64::NAN };
        let solve = Distribution::of(&solve);
        Self {
            solve,
            prep: Distribution::of(&prep),
            tick: Distribution::of(&tick),
            mean_iterations: iters / n,
            warm_cold: [mean(wi, wn), mean(ci, cn)],
            phases: PhaseTiming {
                linearize: Distribution::of(&lin),
                qp: Distribution::of(&qp),
                line_search: Distribution::of(&ls),
                observer: Distribution::of(&obs),
                total: solve,
            },
        }
    }
}

impl RunStats {
    /// The summary of a run with these counters and this log.
    pub fn summary(&self, facts: RunFacts, rows: &[LogRow]) -> Summary {
        let tr = Tracking::of(rows);
        let ti = Timing::of(rows);
        Summary {
            scenario: facts.scenario,
            backend: facts.backend,
            ndo: facts.ndo,
            status: facts.status,
            fall_reason: facts.fall_reason,
            cause: facts.cause,
            steps_completed: facts.steps_completed,
            steps_planned: facts.steps_planned,
            sim_time_s: facts.sim_time_s,
            rms_tracking_error_deg: tr.rms,
            rms_tracking_error_deg_all: tr.rms_all,
            max_tracking_error_deg: tr.max_err,
            rms_tracking_error_nominal_deg_all: tr.rms_nominal,
            max_tracking_error_nominal_deg: tr.max_nominal,
            peak_torque_nm: self.peak_torque,
            torque_saturation_count: self.saturated_steps,
            solve_time_ms: ti.solve,
            preparation_time_ms: ti.prep,
            tick_time_ms: ti.tick,
            solver_failures: self.solver_failures,
            solver_not_converged: self.not_converged,
            fallbacks: self.fallbacks,
            real_time_factor: if facts.wall_time_s > 0.0 {
                facts.sim_time_s / facts.wall_time_s
            } else {
                f64::NAN
            },
            disturbance_estimate_rms_error_nm: tr.estimate_rms.filter(|_| facts.ndo),
            contact_violations: self.contact_violations,
            contact_violation_time_s: self.contact_violation_time,
            touchdown_timing_error_ms: AbsError::of(
                &self
                    .touchdown_errors
                    .iter()
                    .map(|e| e * 1e3)
                    .collect::<Vec<_>>(),
            ),
            step_length_error_m: AbsError::of(&self.step_length_errors),
            rephase_failures: self.rephase_failures,
            bad_measurements: self.bad_measurements,
            joint_limit_violations: self.joint_limit_violations,
            soft_limit_ticks: self.soft_limit_ticks,
            max_slack_rad: self.max_slack,
            initial_velocity_correction: facts.initial_velocity_correction,
            max_cop_offset_m: self.max_cop,
            min_rear_impulse_at_impact_ns: self
                .min_rear_impulse
                .is_finite()
                .then_some(self.min_rear_impulse),
            friction_newton_iterations: self.friction_iterations,
            mean_iterations: ti.mean_iterations,
            mean_iterations_warm_cold: ti.warm_cold,
            timing_ms: ti.phases,
            wall_time_s: facts.wall_time_s,
            sensing: None,
        }
    }
}
