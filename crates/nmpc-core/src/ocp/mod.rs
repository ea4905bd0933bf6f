//! The optimal control problem of one control tick, stage by stage.
//!
//! ```text
//! min  Σ_{i<Nc} (τ_i − τ_ref,i)ᵀ W1 (τ_i − τ_ref,i) + Σ_{j=1..Np} (θ_j − θ_d,j)ᵀ W2 (θ_j − θ_d,j)
//! s.t. x_{j+1} = Φ_j(x_j, τ_{min(j, Nc−1)})      j = 0..Np−1, x_0 given
//!      q_min ≤ R θ_j ≤ q_max                      j = 1..Np
//!      τ_min ≤ τ_i ≤ τ_max                        i = 0..Nc−1
//! ```
//!
//! A relative-angle group `k` can be soft ([`Softness`]): its pair of limits
//! becomes `q_min,k − ξ_{j,k} ≤ (Rθ_j)_k ≤ q_max,k + ξ_{j,k}`, `ξ ≥ 0`, and
//! `Σ_j l1 ξ_{j,k} + l2 ξ_{j,k}²` joins the objective. At any state the best
//! slack is the violation itself, `ξ = max(0, q − q_max, q_min − q)`, so
//! [`Ocp::cost`] is the objective with that slack (an exact penalty function)
//! and [`Ocp::slacks`] reports it; the soft groups do not count as violations.
//!
//! `Φ_j` is stage `j` of the prediction ([`prediction`]): its contact
//! phase, and whether the impact map and leg switch apply at its start, come
//! from the reference's mode schedule. Every backend sees this same object:
//! the stage-wise blocks (dynamics Jacobians `A_j`, `B_j`, cost blocks `W1`,
//! `W2`, the constant constraint rows `R` and the torque boxes) are exposed so
//! that a structure-exploiting backend can use them.
//!
//! The files: this one holds the problem and its cost; [`stage`] evaluates
//! and linearizes one stage, [`prediction`] integrates it, [`violations`]
//! measures and names constraint violations and slacks, [`instance`] is the
//! JSON form (docs/ocp-schema.md), [`record`] the JSON form of a solve's
//! result. `Ocp::from_settings` lives with the
//! controller's settings (`crate::settings::nmpc`), above the backends.

pub mod contact;
pub mod instance;
pub mod prediction;
pub mod record;
pub mod stage;
pub mod violations;

pub use instance::{OcpInstance, StageInstance, OCP_SCHEMA, OCP_SCHEMA_V1};
pub use record::{SolveRecord, TimesMs, SOLVE_SCHEMA};
pub use stage::StageLinearization;
pub use violations::Violation;

use crate::settings::contact::ContactConstraints;
use crate::settings::problem::{IntegratorSettings, Softness};
use crate::Vec10;
use biped_model::{relative_angles, BipedModel, Mat5, Phase, Vec5};
use prediction::split;

/// One prediction interval `x_j → x_{j+1}`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageSpec {
    /// Contact phase during the interval.
    pub phase: Phase,
    /// Apply the impact map and the leg switch to `x_j` before integrating.
    pub impact_at_start: bool,
    /// Joint-angle reference `θ_d` for the node at the end of the interval
    /// (in the labels of that node).
    pub theta_ref: Vec5,
}

/// The optimal control problem of one tick.
#[derive(Debug, Clone)]
pub struct Ocp {
    /// Nominal prediction model.
    pub model: BipedModel,
    /// Time of the tick [s] (informational).
    pub t0: f64,
    /// Measured initial state `x_0 = (θ, θ̇)`.
    pub x0: Vec10,
    /// Prediction sample time [s].
    pub dt: f64,
    /// Prediction integrator.
    pub integrator: IntegratorSettings,
    /// The `Np` stages.
    pub stages: Vec<StageSpec>,
    /// Torque reference for each free input (`Nc` entries).
    pub tau_ref: Vec<Vec5>,
    /// Torque weight `W1`.
    pub w1: Mat5,
    /// Tracking weight `W2`.
    pub w2: Mat5,
    /// Relative-angle lower bounds.
    pub q_min: Vec5,
    /// Relative-angle upper bounds.
    pub q_max: Vec5,
    /// Torque lower bounds.
    pub tau_min: Vec5,
    /// Torque upper bounds.
    pub tau_max: Vec5,
    /// Hard or soft, per relative-angle group.
    pub q_soft: [Softness; 5],
    /// Contact-force constraint groups ([`contact`]; all off by default).
    pub contact: ContactConstraints,
}

impl Ocp {
    /// Prediction horizon `Np`.
    pub fn np(&self) -> usize {
        self.stages.len()
    }

    /// Control horizon `Nc`.
    pub fn nc(&self) -> usize {
        self.tau_ref.len()
    }

    /// Index of the free input used by stage `j` (move blocking).
    #[inline]
    pub fn input_index(&self, j: usize) -> usize {
        j.min(self.nc() - 1)
    }

    /// Check dimensions and finiteness.
    ///
    /// # Errors
    /// A message naming what is wrong.
    pub fn check(&self) -> Result<(), String> {
        if self.nc() == 0 || self.np() < self.nc() {
            return Err(format!(
                "need Np >= Nc >= 1, got Np = {}, Nc = {}",
                self.np(),
                self.nc()
            ));
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(format!("dt must be > 0, got {}", self.dt));
        }
        if !self.x0.iter().all(|v| v.is_finite()) {
            return Err("x0 has a non-finite entry".into());
        }
        for (j, s) in self.stages.iter().enumerate() {
            if !s.theta_ref.iter().all(|v| v.is_finite()) {
                return Err(format!("theta_ref of stage {j} has a non-finite entry"));
            }
        }
        for (i, t) in self.tau_ref.iter().enumerate() {
            if !t.iter().all(|v| v.is_finite()) {
                return Err(format!("tau_ref {i} has a non-finite entry"));
            }
        }
        let fin = |m: &Mat5| m.iter().all(|v| v.is_finite());
        if !fin(&self.w1) || !fin(&self.w2) {
            return Err("weights have a non-finite entry".into());
        }
        for v in [&self.q_min, &self.q_max, &self.tau_min, &self.tau_max] {
            if !v.iter().all(|x| x.is_finite()) {
                return Err("limits have a non-finite entry".into());
            }
        }
        self.contact
            .validate("contact")
            .map_err(|e| e.to_string())?;
        Ok(())
    }

    /// Objective value at `(u, x_1..x_Np)`, including the penalty of the
    /// soft limits and soft contact groups at their best slack
    /// ([`Ocp::penalty`]).
    pub fn cost(&self, u: &[Vec5], xs: &[Vec10]) -> f64 {
        self.tracking_cost(u, xs) + self.penalty(u, xs)
    }

    /// Penalty of every soft group at its best slack: the relative-angle
    /// groups ([`Ocp::slack_penalty`]) and the contact groups
    /// ([`Ocp::contact_penalty`]).
    pub fn penalty(&self, u: &[Vec5], xs: &[Vec10]) -> f64 {
        let p = self.slack_penalty(xs);
        if self.has_contact() {
            p + self.contact_penalty(u, xs)
        } else {
            p
        }
    }

    /// Objective without the soft-limit penalty (seed eq. 5).
    pub fn tracking_cost(&self, u: &[Vec5], xs: &[Vec10]) -> f64 {
        let mut c = 0.0;
        for (i, ui) in u.iter().enumerate() {
            let e = ui - self.tau_ref[i];
            c += e.dot(&(self.w1 * e));
        }
        for (j, x) in xs.iter().enumerate() {
            let (th, _) = split(x);
            let e = th - self.stages[j].theta_ref;
            c += e.dot(&(self.w2 * e));
        }
        c
    }

    /// Does any relative-angle group have soft limits?
    pub fn has_soft(&self) -> bool {
        self.q_soft.iter().any(|s| s.penalty().is_some())
    }

    /// Is relative-angle group `k` hard?
    #[inline]
    pub fn is_hard(&self, k: usize) -> bool {
        self.q_soft[k] == Softness::Hard
    }

    /// Are some limits contradictory (`min > max`) so that no point meets
    /// them? Torque pairs and hard angle pairs; a soft pair is always met by
    /// a slack of at least half its gap.
    pub fn has_contradictory_limits(&self) -> bool {
        (0..5).any(|k| {
            self.tau_min[k] > self.tau_max[k] || (self.is_hard(k) && self.q_min[k] > self.q_max[k])
        })
    }

    /// Number of soft groups (slacks per node).
    pub fn n_soft(&self) -> usize {
        self.q_soft.iter().filter(|s| s.penalty().is_some()).count()
    }

    /// The soft groups as `(k, l1, l2)`, in order of `k`.
    pub fn soft_groups(&self) -> impl Iterator<Item = (usize, f64, f64)> + '_ {
        self.q_soft
            .iter()
            .enumerate()
            .filter_map(|(k, s)| s.penalty().map(|(l1, l2)| (k, l1, l2)))
    }

    /// Violation of the limit pair `k` by the relative angle `q` (≥ 0).
    #[inline]
    pub fn q_excess(&self, k: usize, q: f64) -> f64 {
        (q - self.q_max[k]).max(self.q_min[k] - q).max(0.0)
    }

    /// Penalty `Σ l1 ξ + l2 ξ²` of the soft groups at the best slack
    /// `ξ = max(0, q − q_max, q_min − q)`.
    pub fn slack_penalty(&self, xs: &[Vec10]) -> f64 {
        if !self.has_soft() {
            return 0.0;
        }
        let mut c = 0.0;
        for x in xs {
            let q = relative_angles(&split(x).0);
            for (k, _, _) in self.soft_groups() {
                c += self.q_soft[k].cost(self.q_excess(k, q[k]));
            }
        }
        c
    }

    /// Clip a torque into the box limits.
    pub fn clip_tau(&self, u: &Vec5) -> Vec5 {
        Vec5::from_fn(|k, _| {
            let v = u[k];
            if v.is_nan() {
                0.0f64.clamp(
                    self.tau_min[k].min(self.tau_max[k]),
                    self.tau_max[k].max(self.tau_min[k]),
                )
            } else {
                v.max(self.tau_min[k]).min(self.tau_max[k])
            }
        })
    }
}
