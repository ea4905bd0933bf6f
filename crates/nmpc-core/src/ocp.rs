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
//! `Φ_j` is stage `j` of the prediction ([`crate::prediction`]): its contact
//! phase, and whether the impact map and leg switch apply at its start, come
//! from the reference's mode schedule. Every backend sees this same object:
//! the stage-wise blocks (dynamics Jacobians `A_j`, `B_j`, cost blocks `W1`,
//! `W2`, the constant constraint rows `R` and the torque boxes) are exposed so
//! that a structure-exploiting backend can use them.

use crate::backend::Violation;
use crate::prediction::{impact_switch, integrate, split, PredictionWorkspace};
use crate::settings::{invalid, IntegratorSettings, Limits, NmpcSettings, SettingsError, Softness};
use crate::{Mat10, Mat10x5, Vec10};
use biped_model::{relative_angles, BipedModel, DynamicsError, Mat5, ModelParams, Phase, Vec5};
use serde::{Deserialize, Serialize};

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
}

/// Evaluation of one stage: end state and Jacobians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageLinearization {
    /// `Φ_j(x_j, u)`.
    pub x_next: Vec10,
    /// `∂Φ_j/∂x_j`.
    pub a: Mat10,
    /// `∂Φ_j/∂τ`.
    pub b: Mat10x5,
}

impl Default for StageLinearization {
    fn default() -> Self {
        Self {
            x_next: Vec10::zeros(),
            a: Mat10::zeros(),
            b: Mat10x5::zeros(),
        }
    }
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
        Ok(())
    }

    /// Evaluate stage `j` at `(x, u)` (no Jacobians).
    ///
    /// # Errors
    /// [`DynamicsError`] from the model.
    pub fn stage(
        &self,
        ws: &mut PredictionWorkspace,
        j: usize,
        x: &Vec10,
        u: &Vec5,
    ) -> Result<Vec10, DynamicsError> {
        let s = &self.stages[j];
        let xs = if s.impact_at_start {
            impact_switch(&self.model, &mut ws.data, x, None)?
        } else {
            *x
        };
        integrate(
            &self.model,
            ws,
            &self.integrator,
            s.phase,
            &xs,
            u,
            self.dt,
            None,
        )
    }

    /// Evaluate and linearize stage `j` at `(x, u)`.
    ///
    /// # Errors
    /// [`DynamicsError`] from the model.
    pub fn linearize_stage(
        &self,
        ws: &mut PredictionWorkspace,
        j: usize,
        x: &Vec10,
        u: &Vec5,
        out: &mut StageLinearization,
    ) -> Result<(), DynamicsError> {
        let s = &self.stages[j];
        if s.impact_at_start {
            let mut d = Mat10::zeros();
            let xs = impact_switch(&self.model, &mut ws.data, x, Some(&mut d))?;
            let mut a = Mat10::zeros();
            out.x_next = integrate(
                &self.model,
                ws,
                &self.integrator,
                s.phase,
                &xs,
                u,
                self.dt,
                Some((&mut a, &mut out.b)),
            )?;
            out.a = a * d;
        } else {
            out.x_next = integrate(
                &self.model,
                ws,
                &self.integrator,
                s.phase,
                x,
                u,
                self.dt,
                Some((&mut out.a, &mut out.b)),
            )?;
        }
        Ok(())
    }

    /// Forward simulation of the prediction under `u` from `x_0`, writing
    /// `x_1..x_Np` into `xs`.
    ///
    /// # Errors
    /// [`DynamicsError`] from the model.
    pub fn rollout(
        &self,
        ws: &mut PredictionWorkspace,
        u: &[Vec5],
        xs: &mut [Vec10],
    ) -> Result<(), DynamicsError> {
        let mut x = self.x0;
        for j in 0..self.np() {
            x = self.stage(ws, j, &x, &u[self.input_index(j)])?;
            xs[j] = x;
        }
        Ok(())
    }

    /// Objective value at `(u, x_1..x_Np)`, including the penalty of the
    /// soft limits at their best slack ([`Ocp::slack_penalty`]).
    pub fn cost(&self, u: &[Vec5], xs: &[Vec10]) -> f64 {
        self.tracking_cost(u, xs) + self.slack_penalty(xs)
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

    /// Slacks of the soft groups at `xs`: (largest, worst five by name,
    /// e.g. `q1 lower slack, stage 3`).
    pub fn slacks(&self, xs: &[Vec10]) -> (f64, Vec<Violation>) {
        let mut worst = Worst::default();
        for (j, x) in xs.iter().enumerate() {
            let q = relative_angles(&split(x).0);
            for (k, _, _) in self.soft_groups() {
                worst.push(q[k] - self.q_max[k], 2, j + 1, k);
                worst.push(self.q_min[k] - q[k], 3, j + 1, k);
            }
        }
        (worst.max, worst.named(" slack"))
    }

    /// Violations of the limits at `(u, x)`, as (largest, worst five by name).
    /// With `gaps`, the dynamics defects `Φ_j(x_j) − x_{j+1}` are included.
    /// A NaN counts as an infinite violation (fail closed). Only the five
    /// worst are named, so the call does not allocate per constraint.
    pub fn violations(
        &self,
        u: &[Vec5],
        xs: &[Vec10],
        gaps: Option<&[Vec10]>,
    ) -> (f64, Vec<Violation>) {
        let mut worst = Worst::default();
        for (i, ui) in u.iter().enumerate() {
            for k in 0..5 {
                worst.push(ui[k] - self.tau_max[k], 0, i, k);
                worst.push(self.tau_min[k] - ui[k], 1, i, k);
            }
        }
        for (j, x) in xs.iter().enumerate() {
            let (th, _) = split(x);
            let q = relative_angles(&th);
            for k in (0..5).filter(|&k| self.is_hard(k)) {
                worst.push(q[k] - self.q_max[k], 2, j + 1, k);
                worst.push(self.q_min[k] - q[k], 3, j + 1, k);
            }
        }
        if let Some(g) = gaps {
            for (j, gj) in g.iter().enumerate() {
                for k in 0..10 {
                    worst.push(gj[k].abs(), 4, j, k);
                }
            }
        }
        (worst.max, worst.named(""))
    }

    /// Largest violation only (no names, no allocation).
    pub fn max_violation(&self, u: &[Vec5], xs: &[Vec10], gaps: Option<&[Vec10]>) -> f64 {
        let mut max = 0.0f64;
        let mut upd = |a: f64| {
            if a.is_nan() {
                max = f64::INFINITY;
            } else if a > max {
                max = a;
            }
        };
        for ui in u {
            for k in 0..5 {
                upd(ui[k] - self.tau_max[k]);
                upd(self.tau_min[k] - ui[k]);
            }
        }
        for x in xs {
            let q = relative_angles(&split(x).0);
            for k in (0..5).filter(|&k| self.is_hard(k)) {
                upd(q[k] - self.q_max[k]);
                upd(self.q_min[k] - q[k]);
            }
        }
        if let Some(g) = gaps {
            for gj in g {
                for k in 0..10 {
                    upd(gj[k].abs());
                }
            }
        }
        max
    }
}

/// The five largest entries of a scan over named constraint rows, without
/// allocating per row. A NaN counts as an infinite violation (fail closed).
#[derive(Default)]
struct Worst {
    /// (amount, kind, stage, component); kind 0 tau upper, 1 tau lower,
    /// 2 q upper, 3 q lower, 4 dynamics.
    rows: [(f64, u8, usize, usize); 5],
    max: f64,
}

impl Worst {
    fn push(&mut self, amount: f64, kind: u8, stage: usize, comp: usize) {
        let a = if amount.is_nan() {
            f64::INFINITY
        } else {
            amount
        };
        if a > 0.0 {
            self.max = self.max.max(a);
            if a > self.rows[4].0 {
                self.rows[4] = (a, kind, stage, comp);
                self.rows.sort_by(|x, y| y.0.total_cmp(&x.0));
            }
        }
    }

    fn named(&self, suffix: &str) -> Vec<Violation> {
        self.rows
            .iter()
            .filter(|w| w.0 > 0.0)
            .map(|&(amount, kind, stage, k)| Violation {
                name: match kind {
                    0 => format!("tau{} upper, stage {stage}", k + 1),
                    1 => format!("tau{} lower, stage {stage}", k + 1),
                    2 => format!("q{k} upper{suffix}, stage {stage}"),
                    3 => format!("q{k} lower{suffix}, stage {stage}"),
                    _ => format!("dynamics x{}, stage {stage}", k + 1),
                },
                amount,
            })
            .collect()
    }
}

/// A self-contained, serializable problem instance (`cargo xtask ocp` writes
/// it, `cargo xtask solve` reads it). Schema: docs/ocp-schema.md.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OcpInstance {
    /// Schema tag, `"biped-nmpc/ocp/1"`.
    pub schema: String,
    /// Time of the tick [s].
    pub t0: f64,
    /// Nominal model parameters.
    pub model: ModelParams,
    /// Initial state `(θ1..θ5, θ̇1..θ̇5)` [rad, rad/s].
    pub x0: [f64; 10],
    /// Prediction sample time [s].
    pub dt: f64,
    /// Integrator.
    pub integrator: IntegratorSettings,
    /// Stages (length Np).
    pub stages: Vec<StageInstance>,
    /// Torque reference per free input (length Nc) [N m].
    pub tau_ref: Vec<[f64; 5]>,
    /// `W1`, row-major.
    pub w1: [[f64; 5]; 5],
    /// `W2`, row-major.
    pub w2: [[f64; 5]; 5],
    /// Limits.
    pub limits: Limits,
    /// Optional initial guess of the torques (length Nc).
    #[serde(default)]
    pub initial_guess: Option<Vec<[f64; 5]>>,
}

/// One stage of an [`OcpInstance`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageInstance {
    /// Contact phase.
    pub phase: Phase,
    /// Impact + leg switch at the start of the interval.
    pub impact_at_start: bool,
    /// Reference angles of the end node [rad].
    pub theta_ref: [f64; 5],
}

/// Schema tag of [`OcpInstance`].
pub const OCP_SCHEMA: &str = "biped-nmpc/ocp/1";

fn mat_to_rows(m: &Mat5) -> [[f64; 5]; 5] {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

impl Ocp {
    /// The serializable form.
    pub fn to_instance(&self, initial_guess: Option<&[Vec5]>) -> OcpInstance {
        OcpInstance {
            schema: OCP_SCHEMA.to_string(),
            t0: self.t0,
            model: *self.model.params(),
            x0: std::array::from_fn(|k| self.x0[k]),
            dt: self.dt,
            integrator: self.integrator,
            stages: self
                .stages
                .iter()
                .map(|s| StageInstance {
                    phase: s.phase,
                    impact_at_start: s.impact_at_start,
                    theta_ref: std::array::from_fn(|k| s.theta_ref[k]),
                })
                .collect(),
            tau_ref: self
                .tau_ref
                .iter()
                .map(|t| std::array::from_fn(|k| t[k]))
                .collect(),
            w1: mat_to_rows(&self.w1),
            w2: mat_to_rows(&self.w2),
            limits: Limits {
                q_min: self.q_min.into(),
                q_max: self.q_max.into(),
                tau_min: self.tau_min.into(),
                tau_max: self.tau_max.into(),
                q_soft: self.q_soft,
            },
            initial_guess: initial_guess
                .map(|g| g.iter().map(|t| std::array::from_fn(|k| t[k])).collect()),
        }
    }

    /// Build from the serializable form. Contradictory limits are *not*
    /// rejected here (a solver must report them as infeasible).
    ///
    /// # Errors
    /// [`SettingsError`] naming the bad field.
    pub fn from_instance(inst: &OcpInstance) -> Result<Self, SettingsError> {
        if inst.schema != OCP_SCHEMA {
            return Err(invalid(
                "schema",
                format!("expected \"{OCP_SCHEMA}\", got \"{}\"", inst.schema),
            ));
        }
        let model = BipedModel::new(inst.model).map_err(|e| invalid("model", e.to_string()))?;
        if inst.tau_ref.is_empty() {
            return Err(invalid("tau_ref", "needs Nc >= 1 entries"));
        }
        if inst.stages.len() < inst.tau_ref.len() {
            return Err(invalid("stages", "needs Np >= Nc entries"));
        }
        inst.limits.validate_soft("limits")?;
        if inst.integrator.substeps == 0 {
            return Err(invalid("integrator.substeps", "must be at least 1"));
        }
        let ocp = Ocp {
            model,
            t0: inst.t0,
            x0: Vec10::from_column_slice(&inst.x0),
            dt: inst.dt,
            integrator: inst.integrator,
            stages: inst
                .stages
                .iter()
                .map(|s| StageSpec {
                    phase: s.phase,
                    impact_at_start: s.impact_at_start,
                    theta_ref: Vec5::from(s.theta_ref),
                })
                .collect(),
            tau_ref: inst.tau_ref.iter().map(|t| Vec5::from(*t)).collect(),
            w1: Mat5::from_fn(|i, j| inst.w1[i][j]),
            w2: Mat5::from_fn(|i, j| inst.w2[i][j]),
            q_min: Vec5::from(inst.limits.q_min),
            q_max: Vec5::from(inst.limits.q_max),
            tau_min: Vec5::from(inst.limits.tau_min),
            tau_max: Vec5::from(inst.limits.tau_max),
            q_soft: inst.limits.q_soft,
        };
        ocp.check().map_err(|e| invalid("instance", e))?;
        if let Some(g) = &inst.initial_guess {
            if g.len() != ocp.nc() {
                return Err(invalid(
                    "initial_guess",
                    format!("needs {} entries, got {}", ocp.nc(), g.len()),
                ));
            }
        }
        Ok(ocp)
    }

    /// Build the OCP skeleton of a tick from settings: weights, limits,
    /// horizon; the caller fills `x0`, stages and `tau_ref`.
    pub fn from_settings(model: BipedModel, settings: &NmpcSettings) -> Self {
        let l = &settings.limits;
        Ocp {
            model,
            t0: 0.0,
            x0: Vec10::zeros(),
            dt: settings.horizon.dt,
            integrator: settings.integrator,
            stages: vec![
                StageSpec {
                    phase: Phase::Ssp,
                    impact_at_start: false,
                    theta_ref: Vec5::zeros()
                };
                settings.horizon.np
            ],
            tau_ref: vec![Vec5::zeros(); settings.horizon.nc],
            w1: settings.weights.w1.matrix(),
            w2: settings.weights.w2.matrix(),
            q_min: Vec5::from(l.q_min),
            q_max: Vec5::from(l.q_max),
            tau_min: Vec5::from(l.tau_min),
            tau_max: Vec5::from(l.tau_max),
            q_soft: l.q_soft,
        }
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
