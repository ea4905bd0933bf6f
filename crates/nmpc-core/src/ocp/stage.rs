//! One stage of the OCP, `x_{j+1} = Φ_j(x_j, τ_{σ(j)})`: its evaluation, its
//! linearization `(Φ_j, A_j = ∂Φ_j/∂x_j, B_j = ∂Φ_j/∂τ)` (the impact map's
//! Jacobian chained in front of the integrator's when the stage starts with a
//! touchdown), and the rollout of the whole horizon.

use super::contact::{contact_forces_at, ContactLinearization};
use super::prediction::{
    impact_switch, integrate, integrate_tapped, FirstEvaluation, PredictionWorkspace,
};
use super::Ocp;
use crate::{Mat10, Mat10x5, Vec10};
use biped_model::{BipedData, DynamicsError, Vec5};

/// Evaluation of one stage: end state and Jacobians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageLinearization {
    /// `Φ_j(x_j, u)`.
    pub x_next: Vec10,
    /// `∂Φ_j/∂x_j`.
    pub a: Mat10,
    /// `∂Φ_j/∂τ`.
    pub b: Mat10x5,
    /// The contact rows at the stage's start and their gradients (zero
    /// without contact groups).
    pub contact: ContactLinearization,
}

impl Default for StageLinearization {
    fn default() -> Self {
        Self {
            x_next: Vec10::zeros(),
            a: Mat10::zeros(),
            b: Mat10x5::zeros(),
            contact: ContactLinearization::default(),
        }
    }
}

impl Ocp {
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

    /// Evaluate and linearize stage `j` at `(x, u)`, with its contact rows
    /// when the problem has contact groups. The rows are functions of the
    /// model at the stage's start, which the integrator's first evaluation
    /// computes (with the derivatives): they are taken from it
    /// (`prediction::integrate_tapped`), the same values as [`Ocp::contact_rows`]
    /// without a model evaluation of their own.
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
        let mut d = None;
        let xs = if s.impact_at_start {
            let mut m = Mat10::zeros();
            let xs = impact_switch(&self.model, &mut ws.data, x, Some(&mut m))?;
            d = Some(m);
            xs
        } else {
            *x
        };
        let contact = &mut out.contact;
        let mut rows = |data: &BipedData, acc: &Vec5| {
            let f = contact_forces_at(&self.model, data, s.phase, &xs, acc, true);
            self.contact_rows_of(j, &f, u, true, d.as_ref(), contact);
        };
        let tap: Option<FirstEvaluation<'_>> = if self.has_contact() {
            Some(&mut rows)
        } else {
            None
        };
        out.x_next = integrate_tapped(
            &self.model,
            ws,
            &self.integrator,
            s.phase,
            &xs,
            u,
            self.dt,
            Some((&mut out.a, &mut out.b)),
            tap,
        )?;
        if let Some(d) = &d {
            out.a *= d;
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
}
