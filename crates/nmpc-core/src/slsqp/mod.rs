//! `slsqp`: NLopt's SLSQP in single-shooting form, standing in for MATLAB's
//! fmincon (the seed paper's solver).
//!
//! Variables: the `Nc` torques, followed by one slack `ξ_{j,s}` per node
//! `j = 1..Np` and soft group `s` (the groups of `Ocp::soft_groups`, in
//! order of `k`), node-major: `z = (τ_0, …, τ_{Nc−1}, ξ_{1,·}, …, ξ_{Np,·})`,
//! `ns · Np` slacks in all (none when every limit is hard). The states are a
//! rollout of the prediction, `x_j(τ)`, and the gradients come from forward
//! sensitivities `S_{j+1} = A_j S_j + B_j E_{σ(j)}` built from the same exact
//! stage Jacobians as the other backends:
//!
//! ```text
//! min  f(τ, ξ) = Σ_i ‖τ_i − τ_ref,i‖²_W1 + Σ_j ‖θ_j(τ) − θ_d,j‖²_W2
//!              + Σ_{j,s} l1_s ξ_{j,s} + l2_s ξ_{j,s}²  + Σ_{j,g} l1_g ξc_{j,g} + l2_g ξc_{j,g}²
//! s.t. (R θ_j(τ))_k − q_max,k − ξ_{j,s} ≤ 0
//!      q_min,k − (R θ_j(τ))_k − ξ_{j,s} ≤ 0    (one vector constraint, 10 Np rows;
//!                                              no ξ in the rows of a hard group k)
//!      g_r(x_j(τ), τ_σ(j)) − ξc_{j,g(r)} ≤ 0   (contact rows of stage j = 0..Np−1 at its
//!                                              start node, nr Np; no ξc when hard)
//!      τ_min ≤ τ ≤ τ_max,  ξ, ξc ≥ 0            (NLopt box bounds, unbounded above)
//! ```
//!
//! where `s` is the slot of soft group `k`, with penalty weights `l1_s`, `l2_s`.
//! NLopt sees the slacks scaled, `η = ξ / 10⁻⁴`, so that SLSQP's initial
//! identity Hessian makes a slack step look costly next to a torque step;
//! unscaled, SLSQP stops early (its L1 merit function has no descent once
//! the QP trades slack against its penalty at weight `l1`). The slacks start
//! at 0, so that with an exact penalty SLSQP takes the steps of the hard
//! problem while the QP multipliers stay below `l1`.
//!
//! The contact rows (`nr` per stage, `crate::ocp::contact`) are a second
//! vector constraint, `g_r(x_j, τ_σ(j)) − ξc_{j,g} ≤ 0` with one slack
//! `ξc_{j,g} ≥ 0` per stage and soft contact group `g` after the limit
//! slacks in `z`, penalty `l1_g ξc + l2_g ξc²`, seen unscaled by NLopt
//! (scale 1 in N or N m; `eval`'s `XI_C_SCALE` has the measurements). With
//! soft contact groups the solve has two phases: SLSQP first solves the
//! problem with those groups hard and, when that converges, the soft problem
//! from its torques (slacks 0); otherwise the soft problem from the
//! caller's start. From a cold start SLSQP stops far above the optimum on
//! an exact contact penalty (`SlsqpBackend::hard_contact_phase`). The
//! report counts the evaluations and iterations of both phases, and the
//! hard phase's evaluations and time count against `max_eval` and
//! `time_limit`. Measured
//! on the soft instances of tests/contact.rs, whose agreement test now
//! covers them: costs within 1.7e-12 relative of `sqp`, torques within
//! 3.3e-6 N m (`ssp toe soft, relaxed` 493 iterations, `after impact all
//! groups soft` 604, `touchdown in horizon, exact soft` 124).
//!
//! The returned `Iterate` holds the torques and their rollout only: at given
//! states the best slack is the excess, so the report's cost is `Ocp::cost`
//! and its slacks are `Ocp::slacks` at that rollout, as for `sqp`, and its
//! violations (`Ocp::violations`) exclude the soft groups.
//!
//! Callbacks never unwind across the FFI boundary: each body runs under
//! `catch_unwind`, and an error or panic is stored and turned into a status
//! after `optimize` returns (NLopt is then told to stop via a huge objective
//! and NaN-free values). A returned point that violates a hard limit is
//! replaced by the best point seen that meets them (status `max_iterations`),
//! or, when SLSQP stopped (converged or at the evaluation cap) without ever
//! evaluating one, reported `infeasible` (fail closed: not usable).
//!
//! Known cost of the binding: the nlopt crate boxes each vector constraint
//! and never frees the box (a few dozen bytes per `Nlopt` object, and this
//! backend builds one per solve, since the closures borrow the tick's
//! problem). SLSQP is the reference backend for comparisons, not for long
//! real-time runs.
//!
//! The files: this one holds the settings and the build switch, `eval` the
//! rollout with sensitivities and the objective and constraint callbacks,
//! `backend` the NLopt problem, its run and the report.

use crate::backend::SolveError;
use crate::settings::problem::{check_positive, invalid, SettingsError};
use serde::{Deserialize, Serialize};

/// Settings of the `slsqp` backend. Every field has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlsqpSettings {
    /// Cap on objective evaluations, ≥ 1. Default 500.
    pub max_eval: u32,
    /// Wall-time budget per solve [s], > 0. Default 5.0.
    pub time_limit: f64,
    /// Relative tolerance on the objective. Default 1e-10.
    pub ftol_rel: f64,
    /// Relative tolerance on the torques. Default 1e-8.
    pub xtol_rel: f64,
    /// Tolerance of each inequality constraint [rad]. Default 1e-8.
    pub constraint_tol: f64,
}

impl Default for SlsqpSettings {
    fn default() -> Self {
        Self {
            max_eval: 500,
            time_limit: 5.0,
            ftol_rel: 1e-10,
            xtol_rel: 1e-8,
            constraint_tol: 1e-8,
        }
    }
}

impl SlsqpSettings {
    /// Validate.
    ///
    /// # Errors
    /// Names the bad field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        if self.max_eval < 1 {
            return Err(invalid("solver.max_eval", "must be at least 1"));
        }
        check_positive("solver.time_limit", self.time_limit)?;
        check_positive("solver.ftol_rel", self.ftol_rel)?;
        check_positive("solver.xtol_rel", self.xtol_rel)?;
        check_positive("solver.constraint_tol", self.constraint_tol)
    }
}

/// Whether the NLopt backend is compiled into this build.
pub const BUILT: bool = cfg!(feature = "slsqp");

/// How to enable the backend when it is not built.
pub const ENABLE_HINT: &str = "install CMake (`apt-get install -y cmake`) and run with the \
    `slsqp` feature, e.g. `cargo xtask-nlopt walk --backend slsqp`";

#[cfg(not(feature = "slsqp"))]
pub(crate) fn build(
    _s: SlsqpSettings,
) -> Result<Box<dyn crate::backend::OptimizerBackend>, SolveError> {
    Err(SolveError::NotBuilt {
        name: "slsqp",
        hint: ENABLE_HINT,
    })
}

#[cfg(feature = "slsqp")]
pub(crate) fn build(
    s: SlsqpSettings,
) -> Result<Box<dyn crate::backend::OptimizerBackend>, SolveError> {
    Ok(Box::new(backend::SlsqpBackend::new(s)))
}

#[cfg(feature = "slsqp")]
pub use backend::SlsqpBackend;

#[cfg(feature = "slsqp")]
mod backend;
#[cfg(feature = "slsqp")]
mod eval;

/// The analytic gradients of the objective and of the constraint rows,
/// including the slack columns, against central differences.
#[cfg(all(test, feature = "slsqp"))]
mod tests {
    use crate::ocp::{Ocp, OcpInstance};
    use crate::settings::problem::Softness;

    #[test]
    fn gradients_match_finite_differences() {
        let path = format!(
            "{}/tests/fixtures/tick_0050_knee_limit.json",
            env!("CARGO_MANIFEST_DIR")
        );
        let inst: OcpInstance =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let mut ocp = Ocp::from_instance(&inst).unwrap();
        ocp.q_soft[1] = Softness::Soft { l1: 2.0, l2: 5.0 };
        ocp.q_soft[4] = Softness::Soft { l1: 3.0, l2: 7.0 };
        let (np, nu, ns) = (ocp.np(), 5 * ocp.nc(), 2);
        let (n, m) = (nu + ns * np, 10 * np);
        // torques near the reference, slacks (scaled) of order 10 (ξ ~ 0.01)
        let mut z: Vec<f64> = (0..n)
            .map(|k| {
                if k < nu {
                    ocp.tau_ref[k / 5][k % 5] + 0.3 * (0.7 * k as f64).sin()
                } else {
                    10.0 * (1.3 * k as f64).cos().abs()
                }
            })
            .collect();
        let mut ev = super::eval::Eval::new(&ocp);
        let mut g = vec![0.0; n];
        ev.objective(&z, Some(&mut g)).unwrap();
        let mut jac = vec![0.0; m * n];
        let mut c = vec![0.0; m];
        ev.constraints(&mut c, &z, Some(&mut jac)).unwrap();
        let (mut cp, mut cm) = (vec![0.0; m], vec![0.0; m]);
        let (mut worst_g, mut worst_c) = (0.0f64, 0.0f64);
        for k in 0..n {
            let h = 1e-6;
            let old = z[k];
            z[k] = old + h;
            let fp = ev.objective(&z, None).unwrap();
            ev.constraints(&mut cp, &z, None).unwrap();
            z[k] = old - h;
            let fm = ev.objective(&z, None).unwrap();
            ev.constraints(&mut cm, &z, None).unwrap();
            z[k] = old;
            let fd = (fp - fm) / (2.0 * h);
            worst_g = worst_g.max((fd - g[k]).abs() / (1.0 + g[k].abs()));
            for i in 0..m {
                let fd = (cp[i] - cm[i]) / (2.0 * h);
                let a = jac[i * n + k];
                worst_c = worst_c.max((fd - a).abs() / (1.0 + a.abs()));
            }
        }
        assert!(worst_g < 1e-6, "objective gradient: rel err {worst_g:e}");
        assert!(worst_c < 1e-6, "constraint Jacobian: rel err {worst_c:e}");
    }
}
