//! Shared test harness: a fixed-step RK4 simulation of the nominal plant
//! (biped-model forward dynamics; KKT forward dynamics in DSP) with a
//! zero-order-hold torque, a state-dependent injected disturbance and the
//! observer in the loop, plus the linear algebra the tests check against.
#![allow(dead_code)]

use biped_model::{
    seed_initial_state, BipedData, BipedModel, Mat25, Mat5, ModelParams, Phase, Vec2, Vec5,
};
use nalgebra::{Matrix2, SMatrix, SymmetricEigen};
use ndo::{DisturbanceObserver, Measurement, ObserverSettings};

/// Observer / controller sample time [s].
pub const H: f64 = 1e-3;
/// RK4 substeps of the plant per sample (0.1 ms: the smooth friction of spec
/// Section 13, tanh(θ̇/0.01), has a slope of 500 N m s/rad, which with
/// λ_min(D) ≈ 0.029 kg m² is a 17 000 1/s pole; RK4 needs |h λ| < 2.78).
pub const SUBSTEPS: usize = 10;

pub fn model() -> BipedModel {
    BipedModel::new(ModelParams::default()).unwrap()
}

/// The nominal plant.
pub struct Plant {
    pub model: BipedModel,
    data: BipedData,
    pub theta: Vec5,
    pub thetadot: Vec5,
    pub phase: Phase,
}

impl Plant {
    pub fn new(theta: Vec5, thetadot: Vec5, phase: Phase) -> Self {
        let model = model();
        let data = BipedData::new(&model);
        Self {
            model,
            data,
            theta,
            thetadot,
            phase,
        }
    }

    pub fn meas(&self) -> Measurement {
        Measurement::new(self.theta, self.thetadot)
    }

    fn acc(&mut self, th: &Vec5, thd: &Vec5, torque: &Vec5) -> Result<Vec5, String> {
        self.model
            .forward_dynamics(&mut self.data, self.phase, th, thd, torque)
            .map_err(|e| e.to_string())
    }

    /// Advance by `h` under the held torque `applied` plus the disturbance
    /// `dist(θ, θ̇)` (evaluated at every RK4 stage), `n` RK4 substeps.
    pub fn step(
        &mut self,
        applied: &Vec5,
        dist: &dyn Fn(&Vec5, &Vec5) -> Vec5,
        h: f64,
        n: usize,
    ) -> Result<(), String> {
        let dt = h / n as f64;
        for _ in 0..n {
            let (x, v) = (self.theta, self.thetadot);
            let a1 = self.acc(&x, &v, &(applied + dist(&x, &v)))?;
            let (x2, v2) = (x + v * (dt / 2.0), v + a1 * (dt / 2.0));
            let a2 = self.acc(&x2, &v2, &(applied + dist(&x2, &v2)))?;
            let (x3, v3) = (x + v2 * (dt / 2.0), v + a2 * (dt / 2.0));
            let a3 = self.acc(&x3, &v3, &(applied + dist(&x3, &v3)))?;
            let (x4, v4) = (x + v3 * dt, v + a3 * dt);
            let a4 = self.acc(&x4, &v4, &(applied + dist(&x4, &v4)))?;
            self.theta = x + (v + v2 * 2.0 + v3 * 2.0 + v4) * (dt / 6.0);
            self.thetadot = v + (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (dt / 6.0);
            if !(self
                .theta
                .iter()
                .chain(self.thetadot.iter())
                .all(|x| x.is_finite()))
            {
                return Err("plant state not finite".into());
            }
        }
        Ok(())
    }
}

/// PD about a reference plus gravity compensation (generalized torques).
pub fn pd_gravity(model: &BipedModel, meas: &Measurement, th_ref: &Vec5, thd_ref: &Vec5) -> Vec5 {
    const KP: f64 = 300.0;
    const KD: f64 = 15.0;
    model.gravity_vector(&meas.theta) + (th_ref - meas.theta) * KP + (thd_ref - meas.thetadot) * KD
}

/// One recorded sample (at t_{k+1}, after the observer update).
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    pub t: f64,
    pub theta: Vec5,
    pub thetadot: Vec5,
    /// Observer estimate T̂_{k+1}.
    pub estimate: Vec5,
    /// True injected disturbance at (θ_{k+1}, θ̇_{k+1}).
    pub disturbance: Vec5,
}

impl Sample {
    pub fn error(&self) -> Vec5 {
        self.disturbance - self.estimate
    }
}

/// Closed loop: controller `ctrl(t, meas) -> T_NMPC` (generalized), observer in
/// the loop; with `feedback` the applied torque is `T_NMPC − T̂`.
pub fn run(
    plant: &mut Plant,
    obs: &mut DisturbanceObserver,
    t0: f64,
    steps: usize,
    feedback: bool,
    ctrl: &dyn Fn(f64, &Measurement) -> Vec5,
    dist: &dyn Fn(&Vec5, &Vec5) -> Vec5,
) -> Vec<Sample> {
    let mut out = Vec::with_capacity(steps);
    for k in 0..steps {
        let t = t0 + k as f64 * H;
        let meas = plant.meas();
        let t_nmpc = ctrl(t, &meas);
        let applied = if feedback {
            t_nmpc - obs.estimate()
        } else {
            t_nmpc
        };
        plant.step(&applied, dist, H, SUBSTEPS).unwrap();
        let est = obs
            .update(&plant.meas(), &applied, &t_nmpc, plant.phase, H)
            .unwrap();
        out.push(Sample {
            t: t + H,
            theta: plant.theta,
            thetadot: plant.thetadot,
            estimate: est,
            disturbance: dist(&plant.theta, &plant.thetadot),
        });
    }
    out
}

/// Observer on the nominal model, reset at the plant's state.
pub fn observer(settings: ObserverSettings, plant: &Plant) -> DisturbanceObserver {
    let mut obs = DisturbanceObserver::new(model(), settings).unwrap();
    obs.reset(&plant.meas()).unwrap();
    obs
}

/// The seed posture (spec Section 14) with zero rates.
pub fn seed_at_rest() -> (Vec5, Vec5) {
    (seed_initial_state().0, Vec5::zeros())
}

/// Eigenvalues of D(θ), ascending.
pub fn d_eigenvalues(model: &BipedModel, theta: &Vec5) -> [f64; 5] {
    let e = SymmetricEigen::new(model.mass_matrix(theta));
    let mut v: [f64; 5] = std::array::from_fn(|i| e.eigenvalues[i]);
    v.sort_by(|a, b| a.total_cmp(b));
    v
}

/// Unit eigenvector of D(θ) for its largest eigenvalue (the whole-body lean mode).
pub fn slowest_mode(model: &BipedModel, theta: &Vec5) -> Vec5 {
    let e = SymmetricEigen::new(model.mass_matrix(theta));
    let i = e.eigenvalues.imax();
    e.eigenvectors.column(i).into_owned()
}

/// Orthonormal basis N (5×3) of null(J(θ)).
pub fn null_basis(model: &BipedModel, theta: &Vec5) -> SMatrix<f64, 5, 3> {
    let j = model.tip_jacobian(theta);
    let e = SymmetricEigen::new(j.transpose() * j);
    let mut idx: Vec<usize> = (0..5).collect();
    idx.sort_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]));
    let mut n = SMatrix::<f64, 5, 3>::zeros();
    for c in 0..3 {
        n.set_column(c, &e.eigenvectors.column(idx[c]));
    }
    n
}

/// Largest eigenvalue of the constrained inertia Nᵀ D N.
pub fn constrained_lambda_max(model: &BipedModel, theta: &Vec5) -> f64 {
    let n = null_basis(model, theta);
    let s = n.transpose() * model.mass_matrix(theta) * n;
    SymmetricEigen::new(s).eigenvalues.max()
}

/// The DSP projector Q = I − Jᵀ (J D⁻¹ Jᵀ)⁻¹ J D⁻¹ (kernel range(Jᵀ)).
pub fn dsp_projector(model: &BipedModel, theta: &Vec5) -> Mat5 {
    let j: Mat25 = model.tip_jacobian(theta);
    let dinv = model.mass_matrix(theta).try_inverse().unwrap();
    let w: Matrix2<f64> = j * dinv * j.transpose();
    Mat5::identity() - j.transpose() * w.try_inverse().unwrap() * j * dinv
}

/// Coefficients μ of the Euclidean projection of `v` onto range(Jᵀ):
/// `μ = (J Jᵀ)⁻¹ J v` [N] (the rear-foot force the vector looks like).
pub fn range_jt_coeffs(model: &BipedModel, theta: &Vec5, v: &Vec5) -> Vec2 {
    let j = model.tip_jacobian(theta);
    (j * j.transpose()).try_inverse().unwrap() * (j * v)
}

/// First time |e(t)| ≤ frac · |e0| and stays there until the end.
pub fn settle_time(
    samples: &[Sample],
    e0: f64,
    frac: f64,
    f: &dyn Fn(&Sample) -> f64,
) -> Option<f64> {
    let mut t = None;
    for s in samples {
        if f(s) <= frac * e0 {
            if t.is_none() {
                t = Some(s.t);
            }
        } else {
            t = None;
        }
    }
    t
}

/// Friction of spec Section 13, seed eq. (21), on the absolute rates, with the
/// smooth sign tanh(θ̇/0.01): T_f,i = 5 tanh(θ̇_i/0.01) + 0.6 θ̇_i.
pub fn friction(thetadot: &Vec5) -> Vec5 {
    thetadot.map(|w| 5.0 * (w / 0.01).tanh() + 0.6 * w)
}

pub fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}
