//! Contact-force rows of the OCP ([`ContactConstraints`]), at each stage's
//! start, as `g(x_j, τ_{σ(j)}) ≤ 0`.
//!
//! Forces of the nominal model (spec Sections 7, 8) at the state the stage
//! integrates from (`Δ(x_j)` after a scheduled touchdown, else `x_j`) and
//! the stage's torque, with `T = Rᵀτ`, `θ̈ = θ̈(θ, θ̇, T)` and in DSP the
//! rear-foot force `λ(θ, θ̇, T)`:
//!
//! ```text
//! M p̈_com = Σ_k b_k (u'_k θ̈_k + u''_k θ̇_k²),  u'_k = (c_k, −σ_k s_k),  u''_k = (−s_k, −σ_k c_k)
//! F   = M p̈_com + (0, M g) − λ     stance foot (λ = 0 in SSP)
//! F_r = λ                          rear foot (DSP only)
//! ```
//!
//! The eight row slots of a stage (a slot exists when its group is on; the
//! rear-foot slots are inert in SSP: value −1, zero gradient):
//!
//! ```text
//! normal force            f_min − F_y ≤ 0        normal force rear        f_min − F_r,y ≤ 0
//! friction cone +         F_x − μ_c F_y ≤ 0      friction cone rear +     F_r,x − μ_c F_r,y ≤ 0
//! friction cone -        −F_x − μ_c F_y ≤ 0      friction cone rear -    −F_r,x − μ_c F_r,y ≤ 0
//! centre of pressure toe −τ1 − toe·F_y ≤ 0       centre of pressure heel  τ1 − heel·F_y ≤ 0
//! ```
//!
//! (`p = −τ1/F_y`: the foot's moment balance about the ankle, `τ1 + p F_y
//! = 0`.) Derivatives: `∂F/∂θ_k = b_k (u''_k θ̈_k + u'''_k θ̇_k²) e_kᵀ + P
//! ∂θ̈/∂θ − ∂λ/∂θ` with `P = [b_k u'_k]` and `u'''_k = (−c_k, σ_k s_k)`;
//! `∂F/∂θ̇_k = 2 b_k u''_k θ̇_k e_kᵀ + P ∂θ̈/∂θ̇ − ∂λ/∂θ̇`; `∂F/∂τ = (P
//! ∂θ̈/∂T − ∂λ/∂T) Rᵀ`, from biped-model's analytic `∂θ̈`, `∂λ`. A soft
//! group has one slack per stage, `ξ_{j,g} ≥ 0`, shared by its rows:
//! `g_r − ξ_{j,g} ≤ 0`, penalty `l1 ξ + l2 ξ²`, best slack `max(0, max_r g_r)`.

use super::prediction::{impact_switch, split, PredictionWorkspace};
use super::Ocp;
use crate::settings::contact::ContactConstraints;
use crate::settings::problem::Softness;
use crate::{Mat10, Vec10};
use biped_model::{actuator_to_generalized, r_matrix, BipedModel, DynamicsError, Phase, Vec5};
use biped_model::{BipedData, SIGMA};
use nalgebra::{SMatrix, SVector, Vector2};

/// Number of row slots per stage.
pub const SLOTS: usize = 8;
/// Row values of one stage, one per slot.
pub type SlotVec = SVector<f64, SLOTS>;

/// Group (0 normal, 1 friction, 2 centre of pressure), rear foot, and name
/// of every slot.
pub const SLOT_INFO: [(usize, bool, &str); SLOTS] = [
    (0, false, "normal force"),
    (0, true, "normal force rear"),
    (1, false, "friction cone +"),
    (1, false, "friction cone -"),
    (1, true, "friction cone rear +"),
    (1, true, "friction cone rear -"),
    (2, false, "centre of pressure toe"),
    (2, false, "centre of pressure heel"),
];

/// Contact forces at one state and torque, with their Jacobians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactForces {
    /// Stance-foot force `F` (world x, y) [N].
    pub stance: Vector2<f64>,
    /// Rear-foot force `λ` (zero in SSP) [N].
    pub rear: Vector2<f64>,
    /// `∂(F, λ)/∂x` (rows F_x, F_y, λ_x, λ_y), when asked.
    pub d_x: SMatrix<f64, 4, 10>,
    /// `∂(F, λ)/∂τ`, when asked.
    pub d_tau: SMatrix<f64, 4, 5>,
}

/// The forces of spec Sections 7–8 at `x = (θ, θ̇)`, actuator torque `tau`,
/// in `phase`; with `jac`, their exact derivatives.
///
/// # Errors
/// [`DynamicsError`] from the model.
pub fn contact_forces(
    model: &BipedModel,
    data: &mut BipedData,
    phase: Phase,
    x: &Vec10,
    tau: &Vec5,
    jac: bool,
) -> Result<ContactForces, DynamicsError> {
    let (th, thd) = split(x);
    let t = actuator_to_generalized(tau);
    let acc = if jac {
        model.forward_dynamics_derivatives(data, phase, &th, &thd, &t)?
    } else {
        model.forward_dynamics(data, phase, &th, &thd, &t)?
    };
    Ok(contact_forces_at(model, data, phase, x, &acc, jac))
}

/// [`contact_forces`] from a model evaluation already in `data`: the
/// accelerations `acc` (and with `jac` their derivatives) of
/// `forward_dynamics(_derivatives)` at `x` and `tau` in `phase`. The
/// linearization of a stage takes them from its integrator's first
/// evaluation, which is at the same point ([`Ocp::linearize_stage`]);
/// the sines and cosines of θ are that evaluation's (`data.trig`).
pub(super) fn contact_forces_at(
    model: &BipedModel,
    data: &BipedData,
    phase: Phase,
    x: &Vec10,
    acc: &Vec5,
    jac: bool,
) -> ContactForces {
    let (th, thd) = split(x);
    let lam = if phase == Phase::Dsp {
        data.lambda
    } else {
        Vector2::zeros()
    };
    // the model evaluation at `x` left `sin θ_k`, `cos θ_k` in `data.trig`
    let (sin, cos) = (&data.trig.sin, &data.trig.cos);
    debug_assert!((0..5).all(|k| th[k].sin_cos() == (sin[k], cos[k])));
    let mut p = SMatrix::<f64, 2, 5>::zeros();
    let mut mp = Vector2::new(0.0, model.total_mass * model.g);
    for k in 0..5 {
        let (s, c) = (sin[k], cos[k]);
        let (u1, u2) = (
            Vector2::new(c, -SIGMA[k] * s),
            Vector2::new(-s, -SIGMA[k] * c),
        );
        p.set_column(k, &(u1 * model.b[k]));
        mp += (u1 * acc[k] + u2 * (thd[k] * thd[k])) * model.b[k];
    }
    let mut out = ContactForces {
        stance: mp - lam,
        rear: lam,
        d_x: SMatrix::zeros(),
        d_tau: SMatrix::zeros(),
    };
    if jac {
        let dsp = phase == Phase::Dsp;
        let rt = r_matrix().transpose();
        let mut fth = p * data.dacc_dtheta;
        let mut fv = p * data.dacc_dthetadot;
        for k in 0..5 {
            let (s, c) = (sin[k], cos[k]);
            let u2 = Vector2::new(-s, -SIGMA[k] * c);
            let u3 = Vector2::new(-c, SIGMA[k] * s);
            let col_th = fth.column(k) + (u2 * acc[k] + u3 * (thd[k] * thd[k])) * model.b[k];
            fth.set_column(k, &col_th);
            let col_v = fv.column(k) + u2 * (2.0 * model.b[k] * thd[k]);
            fv.set_column(k, &col_v);
        }
        let mut fu = p * data.dacc_dtorque * rt;
        if dsp {
            fth -= data.dlambda_dtheta;
            fv -= data.dlambda_dthetadot;
            fu -= data.dlambda_dtorque * rt;
            out.d_x
                .fixed_view_mut::<2, 5>(2, 0)
                .copy_from(&data.dlambda_dtheta);
            out.d_x
                .fixed_view_mut::<2, 5>(2, 5)
                .copy_from(&data.dlambda_dthetadot);
            out.d_tau
                .fixed_view_mut::<2, 5>(2, 0)
                .copy_from(&(data.dlambda_dtorque * rt));
        }
        out.d_x.fixed_view_mut::<2, 5>(0, 0).copy_from(&fth);
        out.d_x.fixed_view_mut::<2, 5>(0, 5).copy_from(&fv);
        out.d_tau.fixed_view_mut::<2, 5>(0, 0).copy_from(&fu);
    }
    out
}

/// Contact rows of one stage at the iterate: values of the eight slots and
/// their gradients in the stage's start node `x_j` and its torque.
/// (Cache-line aligned, so the stage linearizations that hold it keep the
/// 64-byte stride they had before the force basis was added: the copies of
/// their blocks cost the same instructions with and without contact.)
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(align(64))]
pub struct ContactLinearization {
    /// Row values `g` (≤ 0 when met; −1 for an inert slot).
    pub g: SlotVec,
    /// `∂g/∂x_j`.
    pub gx: SMatrix<f64, SLOTS, 10>,
    /// `∂g/∂τ_{σ(j)}`.
    pub gu: SMatrix<f64, SLOTS, 5>,
    /// The rows in the basis of the forces: `g_r = Σ_i coef[(r, i)] v_i +
    /// c_r` with `v = (F_x, F_y, λ_x, λ_y, τ1)`, so the gradient of row r
    /// is `Σ_{i<4} coef[(r, i)] (basis_x, basis_u)_i + coef[(r, 4)] (0, e_1ᵀ)`
    /// (with the gradients).
    pub coef: SMatrix<f64, SLOTS, 5>,
    /// `∂(F_x, F_y, λ_x, λ_y)/∂x_j` (through the impact map at an impact stage).
    pub basis_x: SMatrix<f64, 4, 10>,
    /// `∂(F_x, F_y, λ_x, λ_y)/∂τ_{σ(j)}`.
    pub basis_u: SMatrix<f64, 4, 5>,
}

impl Default for ContactLinearization {
    fn default() -> Self {
        Self {
            g: SlotVec::zeros(),
            gx: SMatrix::zeros(),
            gu: SMatrix::zeros(),
            coef: SMatrix::zeros(),
            basis_x: SMatrix::zeros(),
            basis_u: SMatrix::zeros(),
        }
    }
}

/// The row coefficients: `g = K (F_x, F_y, λ_x, λ_y, τ1) + c` per slot, and
/// whether the slot applies in `phase`.
fn row_coefficients(c: &ContactConstraints, phase: Phase) -> ([[f64; 5]; SLOTS], SlotVec) {
    let mut k = [[0.0; 5]; SLOTS];
    let mut c0 = SlotVec::zeros();
    let dsp = phase == Phase::Dsp;
    if let Some(n) = &c.normal {
        k[0] = [0.0, -1.0, 0.0, 0.0, 0.0];
        c0[0] = n.f_min;
        if dsp {
            k[1] = [0.0, 0.0, 0.0, -1.0, 0.0];
            c0[1] = n.f_min;
        }
    }
    if let Some(f) = &c.friction {
        k[2] = [1.0, -f.mu, 0.0, 0.0, 0.0];
        k[3] = [-1.0, -f.mu, 0.0, 0.0, 0.0];
        if dsp {
            k[4] = [0.0, 0.0, 1.0, -f.mu, 0.0];
            k[5] = [0.0, 0.0, -1.0, -f.mu, 0.0];
        }
    }
    if let Some(p) = &c.cop {
        k[6] = [0.0, -p.toe, 0.0, 0.0, -1.0];
        k[7] = [0.0, -p.heel, 0.0, 0.0, 1.0];
    }
    for s in 0..SLOTS {
        if !slot_applies(c, phase, s) {
            c0[s] = -1.0;
        }
    }
    (k, c0)
}

/// Is slot `s` a constraint (its group on, and a rear-foot slot only in DSP)?
pub fn slot_applies(c: &ContactConstraints, phase: Phase, s: usize) -> bool {
    let (g, rear, _) = SLOT_INFO[s];
    c.group(g).is_some() && (!rear || phase == Phase::Dsp)
}

impl Ocp {
    /// Are any contact groups on?
    #[inline]
    pub fn has_contact(&self) -> bool {
        !self.contact.is_off()
    }

    /// The slots of the enabled groups, in order (the QP's contact rows per
    /// stage), and their number.
    pub fn contact_slots(&self) -> ([usize; SLOTS], usize) {
        let mut s = [0; SLOTS];
        let mut n = 0;
        for (k, info) in SLOT_INFO.iter().enumerate() {
            if self.contact.group(info.0).is_some() {
                s[n] = k;
                n += 1;
            }
        }
        (s, n)
    }

    /// The soft contact groups as `(g, l1, l2)` (g: 0 normal, 1 friction,
    /// 2 centre of pressure), in order.
    pub fn soft_contact_groups(&self) -> impl Iterator<Item = (usize, f64, f64)> + '_ {
        (0..3).filter_map(|g| {
            self.contact
                .group(g)
                .and_then(|s| s.penalty())
                .map(|(l1, l2)| (g, l1, l2))
        })
    }

    /// Is contact group `g` on and hard?
    #[inline]
    pub fn contact_hard(&self, g: usize) -> bool {
        self.contact.group(g) == Some(Softness::Hard)
    }

    /// Contact rows of stage `j` at its start node `x` and torque `u`, with
    /// their gradients when `jac`.
    ///
    /// # Errors
    /// [`DynamicsError`] from the model.
    pub fn contact_rows(
        &self,
        ws: &mut PredictionWorkspace,
        j: usize,
        x: &Vec10,
        u: &Vec5,
        jac: bool,
        out: &mut ContactLinearization,
    ) -> Result<(), DynamicsError> {
        let s = &self.stages[j];
        let mut d = Mat10::zeros();
        let xs = if s.impact_at_start {
            impact_switch(&self.model, &mut ws.data, x, jac.then_some(&mut d))?
        } else {
            *x
        };
        let f = contact_forces(&self.model, &mut ws.data, s.phase, &xs, u, jac)?;
        self.contact_rows_of(j, &f, u, jac, s.impact_at_start.then_some(&d), out);
        Ok(())
    }

    /// The rows of stage `j` from its contact forces `f` at torque `u`;
    /// with `jac` also their gradients, chained with `d_impact`, the
    /// Jacobian of the stage's impact map when it starts with one.
    pub(super) fn contact_rows_of(
        &self,
        j: usize,
        f: &ContactForces,
        u: &Vec5,
        jac: bool,
        d_impact: Option<&Mat10>,
        out: &mut ContactLinearization,
    ) {
        let s = &self.stages[j];
        let (k, c0) = row_coefficients(&self.contact, s.phase);
        let v = [f.stance[0], f.stance[1], f.rear[0], f.rear[1], u[0]];
        for r in 0..SLOTS {
            out.g[r] = c0[r] + (0..5).map(|i| k[r][i] * v[i]).sum::<f64>();
        }
        if jac {
            let km = SMatrix::<f64, SLOTS, 4>::from_fn(|r, i| k[r][i]);
            let mut gx = km * f.d_x;
            let mut bx = f.d_x;
            if let Some(d) = d_impact {
                gx *= d;
                bx *= d;
            }
            out.gx = gx;
            out.gu = km * f.d_tau;
            for r in 0..SLOTS {
                out.gu[(r, 0)] += k[r][4];
            }
            out.coef = SMatrix::from_fn(|r, i| k[r][i]);
            out.basis_x = bx;
            out.basis_u = f.d_tau;
        }
    }

    /// Contact rows of every stage at `(u, x_1..x_Np)` (values only), or
    /// `None` at a model failure.
    pub fn contact_scan(&self, u: &[Vec5], xs: &[Vec10]) -> Option<Vec<SlotVec>> {
        let mut ws = PredictionWorkspace::new(&self.model);
        let mut out = ContactLinearization::default();
        let mut rows = Vec::with_capacity(self.np());
        for j in 0..self.np() {
            let x = if j == 0 { self.x0 } else { xs[j - 1] };
            self.contact_rows(&mut ws, j, &x, &u[self.input_index(j)], false, &mut out)
                .ok()?;
            if !out.g.iter().all(|v| v.is_finite()) {
                return None;
            }
            rows.push(out.g);
        }
        Some(rows)
    }

    /// Best slack of contact group `g` at stage `j` given its rows:
    /// `max(0, max_r g_r)` over the group's applicable slots.
    pub fn contact_excess(&self, j: usize, g: usize, rows: &SlotVec) -> f64 {
        let phase = self.stages[j].phase;
        (0..SLOTS)
            .filter(|&s| SLOT_INFO[s].0 == g && slot_applies(&self.contact, phase, s))
            .fold(0.0f64, |m, s| m.max(rows[s]))
    }

    /// Penalty of the soft contact groups at their best slack (0 without
    /// soft contact groups; infinite at a model failure).
    pub fn contact_penalty(&self, u: &[Vec5], xs: &[Vec10]) -> f64 {
        if self.soft_contact_groups().next().is_none() {
            return 0.0;
        }
        let Some(rows) = self.contact_scan(u, xs) else {
            return f64::INFINITY;
        };
        let mut c = 0.0;
        for (j, r) in rows.iter().enumerate() {
            for (g, l1, l2) in self.soft_contact_groups() {
                let xi = self.contact_excess(j, g, r);
                c += l1 * xi + l2 * xi * xi;
            }
        }
        c
    }

    /// Sum (L1) and largest violation of the hard contact rows at
    /// `(u, x)`; infinite at a model failure. (0, 0) without hard groups.
    pub fn contact_hard_violation(&self, u: &[Vec5], xs: &[Vec10]) -> (f64, f64) {
        if !(0..3).any(|g| self.contact_hard(g)) {
            return (0.0, 0.0);
        }
        let Some(rows) = self.contact_scan(u, xs) else {
            return (f64::INFINITY, f64::INFINITY);
        };
        let (mut sum, mut max) = (0.0f64, 0.0f64);
        for (j, r) in rows.iter().enumerate() {
            let phase = self.stages[j].phase;
            for s in 0..SLOTS {
                if self.contact_hard(SLOT_INFO[s].0) && slot_applies(&self.contact, phase, s) {
                    sum += r[s].max(0.0);
                    max = max.max(r[s]);
                }
            }
        }
        (sum, max)
    }
}
