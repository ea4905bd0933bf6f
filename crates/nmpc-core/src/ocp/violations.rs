//! Constraint violations and slacks of an iterate, measured and named: the
//! hard limits (torques, hard relative-angle groups) and, with the defects
//! `Φ_j(x_j) − x_{j+1}`, the dynamics; the soft groups' slacks separately.
//! Only the five worst are named, so no scan allocates per constraint.

use super::contact::{slot_applies, SlotVec, SLOTS, SLOT_INFO};
use super::prediction::split;
use super::Ocp;
use crate::Vec10;
use biped_model::{relative_angles, Vec5};
use serde::{Deserialize, Serialize};

/// A named constraint violation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Violation {
    /// E.g. `q3 upper, stage 7`, `tau2 lower, stage 0`, `dynamics x4, stage 3`.
    pub name: String,
    /// Amount by which the constraint is violated (> 0).
    pub amount: f64,
}

impl Ocp {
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

    /// Slacks of every soft group (relative angles and contact) at
    /// `(u, xs)`: (largest, worst five by name, e.g. `normal force slack,
    /// stage 2`). A contact group's slack is named by its largest row.
    pub fn all_slacks(&self, u: &[Vec5], xs: &[Vec10]) -> (f64, Vec<Violation>) {
        let mut worst = Worst::default();
        for (j, x) in xs.iter().enumerate() {
            let q = relative_angles(&split(x).0);
            for (k, _, _) in self.soft_groups() {
                worst.push(q[k] - self.q_max[k], 2, j + 1, k);
                worst.push(self.q_min[k] - q[k], 3, j + 1, k);
            }
        }
        if self.soft_contact_groups().next().is_some() {
            match self.contact_scan(u, xs) {
                Some(rows) => {
                    for (j, r) in rows.iter().enumerate() {
                        for (g, _, _) in self.soft_contact_groups() {
                            self.push_contact(&mut worst, j, r, |gg| gg == g);
                        }
                    }
                }
                None => worst.push(f64::NAN, 5, 0, 0),
            }
        }
        (worst.max, worst.named(" slack"))
    }

    /// Push the applicable rows of stage `j` whose group passes `keep`.
    fn push_contact(&self, worst: &mut Worst, j: usize, r: &SlotVec, keep: impl Fn(usize) -> bool) {
        let phase = self.stages[j].phase;
        for s in 0..SLOTS {
            if keep(SLOT_INFO[s].0) && slot_applies(&self.contact, phase, s) {
                worst.push(r[s], 5, j, s);
            }
        }
    }

    /// The hard contact rows' violations pushed into `worst` (a model
    /// failure counts as an infinite violation).
    fn contact_violations(&self, u: &[Vec5], xs: &[Vec10], worst: &mut Worst) {
        if !(0..3).any(|g| self.contact_hard(g)) {
            return;
        }
        match self.contact_scan(u, xs) {
            Some(rows) => {
                for (j, r) in rows.iter().enumerate() {
                    self.push_contact(worst, j, r, |g| self.contact_hard(g));
                }
            }
            None => worst.push(f64::NAN, 5, 0, 0),
        }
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
        self.contact_violations(u, xs, &mut worst);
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
        upd(self.contact_hard_violation(u, xs).1);
        max
    }
}

/// The five largest entries of a scan over named constraint rows, without
/// allocating per row. A NaN counts as an infinite violation (fail closed).
#[derive(Default)]
struct Worst {
    /// (amount, kind, stage, component); kind 0 tau upper, 1 tau lower,
    /// 2 q upper, 3 q lower, 4 dynamics, 5 contact (component: the slot).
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
                    5 => format!("{}{suffix}, stage {stage}", SLOT_INFO[k].2),
                    _ => format!("dynamics x{}, stage {stage}", k + 1),
                },
                amount,
            })
            .collect()
    }
}
