//! The dense *condensed* form of the SQP's QP, solved by clarabel — kept to
//! measure against the sparse multiple-shooting form (`SqpSettings::qp_form`).
//!
//! The states are eliminated through the linearized dynamics,
//! `Δx_n = S_n ΔU + f_n` with `S_{n+1} = A_n S_n + B_n E_{σ(n)}`,
//! `f_{n+1} = A_n f_n + d_n` (`S_0 = 0`, `f_0 = 0`), leaving a dense QP in the
//! `5 Nc` torques:
//!
//! ```text
//! min ½ ΔUᵀ (R + Σ_n S_nᵀ Q S_n) ΔU + (r + Σ_n S_nᵀ (Q f_n + q_n))ᵀ ΔU
//! s.t. ±R S_n^θ ΔU ≤ (q_max − Rθ_n − R f_n^θ, Rθ_n + R f_n^θ − q_min),  ±ΔU ≤ τ-box
//! ```
//!
//! with `10 Np + 10 Nc` dense inequality rows. The dynamics multipliers the
//! SQP's KKT test needs are recovered by the backward recursion
//! `y_{n−1} = A_nᵀ y_n − (Q Δx_n + q_n) − [Rᵀ(λ_U − λ_L); 0]`.

use super::clarabel::{clarabel_outcome, clarabel_settings};
use super::{QpData, QpLayout, QpOutcome, QpStep, QpSubsolver};
use crate::ocp::prediction::split;
use crate::ocp::{Ocp, StageLinearization};
use crate::sqp::settings::SqpSettings;
use crate::{Vec10, Vec5};
use biped_model::{r_matrix, relative_angles, Mat5};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolver, IPSolver, SupportedConeT};
use nalgebra::DMatrix;

/// The condensed clarabel QP subsolver and its workspace.
#[derive(Default)]
pub struct CondensedQp {
    np: usize,
    nc: usize,
    s: Vec<DMatrix<f64>>,
    f: Vec<Vec10>,
    h: DMatrix<f64>,
    g: Vec<f64>,
    a: DMatrix<f64>,
    b: Vec<f64>,
    p_csc: Option<CscMatrix<f64>>,
    a_csc: Option<CscMatrix<f64>>,
    solver: Option<DefaultSolver<f64>>,
    iters: usize,
}

fn dense_csc(m: &DMatrix<f64>, upper: bool) -> CscMatrix<f64> {
    let (rows, cols) = m.shape();
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for c in 0..cols {
        let rmax = if upper { c + 1 } else { rows };
        for r in 0..rmax {
            rowval.push(r);
            nzval.push(m[(r, c)]);
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

fn refill(csc: &mut CscMatrix<f64>, m: &DMatrix<f64>, upper: bool) {
    let mut k = 0;
    for c in 0..m.ncols() {
        let rmax = if upper { c + 1 } else { m.nrows() };
        for r in 0..rmax {
            csc.nzval[k] = m[(r, c)];
            k += 1;
        }
    }
}

impl QpSubsolver for CondensedQp {
    fn backend_name(&self) -> &'static str {
        "sqp"
    }

    fn ensure(&mut self, ocp: &Ocp, _settings: &SqpSettings) {
        let (np, nc) = (ocp.np(), ocp.nc());
        if self.np != np || self.nc != nc || self.s.is_empty() {
            self.np = np;
            self.nc = nc;
            let n = 5 * nc;
            self.s = vec![DMatrix::zeros(10, n); np + 1];
            self.f = vec![Vec10::zeros(); np + 1];
            self.h = DMatrix::zeros(n, n);
            self.g = vec![0.0; n];
            self.a = DMatrix::zeros(10 * np + 10 * nc, n);
            self.b = vec![0.0; 10 * np + 10 * nc];
            self.p_csc = None;
            self.a_csc = None;
            self.solver = None;
        }
    }

    fn solve_qp(&mut self, d: &QpData, step: &mut QpStep) -> QpOutcome {
        let (ocp, st) = (d.ocp, d.settings);
        let reg = st.regularization;
        let qth: Mat5 = ocp.w2 * 2.0 + Mat5::identity() * reg;
        self.condense(ocp, d.lin, d.gaps);
        self.fill_inputs(ocp, d.u, reg);
        self.fill_nodes(ocp, d.x, &qth, reg);
        self.fill_tau_rows(ocp, d.u);
        if let Err(o) = self.run_solver(st) {
            return o;
        }
        let sol = &self.solver.as_ref().expect("solver").solution;
        let outcome = match clarabel_outcome(sol) {
            Ok(o) => o,
            Err(o) => return o,
        };
        self.write_step(d, &qth, &sol.x, &sol.z, step);
        outcome
    }

    fn last_iterations(&self) -> usize {
        self.iters
    }

    fn reset(&mut self) {
        self.solver = None;
        self.p_csc = None;
        self.a_csc = None;
    }
}

impl CondensedQp {
    /// Sensitivities `S_n` and free response `f_n` of the linearized
    /// dynamics: `Δx_n = S_n ΔU + f_n`.
    fn condense(&mut self, ocp: &Ocp, lin: &[StageLinearization], gaps: &[Vec10]) {
        let n = 5 * self.nc;
        self.s[0].fill(0.0);
        self.f[0] = Vec10::zeros();
        for j in 0..self.np {
            let i = ocp.input_index(j);
            let (a, b) = (&lin[j].a, &lin[j].b);
            let mut next = DMatrix::<f64>::zeros(10, n);
            for col in 0..n {
                for r in 0..10 {
                    let mut v = 0.0;
                    for k in 0..10 {
                        v += a[(r, k)] * self.s[j][(k, col)];
                    }
                    next[(r, col)] = v;
                }
            }
            for c in 0..5 {
                for r in 0..10 {
                    next[(r, 5 * i + c)] += b[(r, c)];
                }
            }
            self.s[j + 1] = next;
            self.f[j + 1] = a * self.f[j] + gaps[j];
        }
    }

    /// The torque blocks of the Hessian (`2W1 + εI`) and gradient; clears
    /// the Hessian first.
    fn fill_inputs(&mut self, ocp: &Ocp, u: &[Vec5], reg: f64) {
        self.h.fill(0.0);
        for i in 0..self.nc {
            for r in 0..5 {
                for c in 0..5 {
                    self.h[(5 * i + r, 5 * i + c)] =
                        2.0 * ocp.w1[(r, c)] + if r == c { reg } else { 0.0 };
                }
            }
            let gi = (ocp.w1 * (u[i] - ocp.tau_ref[i])) * 2.0;
            for c in 0..5 {
                self.g[5 * i + c] = gi[c];
            }
        }
    }

    /// Each node's terms `S_nᵀ Q S_n` and `S_nᵀ (Q f_n + q_n)` of the Hessian
    /// and gradient, and its relative-angle rows `±R S_n^θ ΔU ≤ …`.
    fn fill_nodes(&mut self, ocp: &Ocp, x: &[Vec10], qth: &Mat5, reg: f64) {
        let qth = *qth;
        let (np, n) = (self.np, 5 * self.nc);
        let rr = r_matrix();
        for node in 1..=np {
            let sn = &self.s[node];
            let (th, _) = split(&x[node - 1]);
            let qn = (ocp.w2 * (th - ocp.stages[node - 1].theta_ref)) * 2.0;
            let st_ = sn.rows(0, 5);
            let sv = sn.rows(5, 5);
            let qs = DMatrix::from_fn(5, 5, |r, c| qth[(r, c)]) * st_;
            self.h += st_.transpose() * qs + sv.transpose() * sv * reg.max(1e-12);
            let (fth, fv) = split(&self.f[node]);
            let w = qth * fth + qn;
            let wv = fv * reg.max(1e-12);
            for col in 0..n {
                let mut v = 0.0;
                for k in 0..5 {
                    v += st_[(k, col)] * w[k] + sv[(k, col)] * wv[k];
                }
                self.g[col] += v;
            }
            // limits on q = R θ
            let q = relative_angles(&th);
            let fq = rr * fth;
            let rs = DMatrix::from_fn(5, 5, |r, c| rr[(r, c)]) * st_;
            for k in 0..5 {
                let ru = 5 * (node - 1) + k;
                let rl = 5 * np + 5 * (node - 1) + k;
                for col in 0..n {
                    self.a[(ru, col)] = rs[(k, col)];
                    self.a[(rl, col)] = -rs[(k, col)];
                }
                self.b[ru] = ocp.q_max[k] - q[k] - fq[k];
                self.b[rl] = q[k] + fq[k] - ocp.q_min[k];
            }
        }
    }

    /// The torque rows `±ΔU ≤ (τ_max − τ, τ − τ_min)`.
    fn fill_tau_rows(&mut self, ocp: &Ocp, u: &[Vec5]) {
        let (np, nc, n) = (self.np, self.nc, 5 * self.nc);
        for i in 0..nc {
            for c in 0..5 {
                let ru = 10 * np + 5 * i + c;
                let rl = 10 * np + 5 * nc + 5 * i + c;
                for col in 0..n {
                    self.a[(ru, col)] = 0.0;
                    self.a[(rl, col)] = 0.0;
                }
                self.a[(ru, 5 * i + c)] = 1.0;
                self.a[(rl, 5 * i + c)] = -1.0;
                self.b[ru] = ocp.tau_max[c] - u[i][c];
                self.b[rl] = u[i][c] - ocp.tau_min[c];
            }
        }
    }

    /// clarabel: build once, then update in place (dense fixed pattern);
    /// then solve. `Err` when the solver cannot be set up.
    fn run_solver(&mut self, st: &SqpSettings) -> Result<(), QpOutcome> {
        let (np, nc) = (self.np, self.nc);
        let ok = match (&mut self.solver, &mut self.p_csc, &mut self.a_csc) {
            (Some(sv), Some(p), Some(a)) => {
                refill(p, &self.h, true);
                refill(a, &self.a, false);
                sv.update_P(&*p).is_ok()
                    && sv.update_A(&*a).is_ok()
                    && sv.update_q(&self.g).is_ok()
                    && sv.update_b(&self.b).is_ok()
            }
            _ => false,
        };
        if !ok {
            let p = dense_csc(&self.h, true);
            let a = dense_csc(&self.a, false);
            let settings = clarabel_settings(st);
            let cones = [SupportedConeT::NonnegativeConeT(10 * np + 10 * nc)];
            match DefaultSolver::new(&p, &self.g, &a, &self.b, &cones, settings) {
                Ok(sv) => self.solver = Some(sv),
                Err(e) => return Err(QpOutcome::Failed(format!("clarabel setup: {e:?}"))),
            }
            self.p_csc = Some(p);
            self.a_csc = Some(a);
        }
        let sv = self.solver.as_mut().expect("solver");
        sv.solve();
        self.iters = sv.solution.iterations as usize;
        Ok(())
    }

    /// The step from the torque solution `sol_x` (states by the
    /// sensitivities), and the multipliers `[dyn | qU | qL | τU | τL]` as in
    /// the sparse form: the inequality ones from `sol_z`, the dynamics ones
    /// by the backward recursion.
    fn write_step(&self, d: &QpData, qth: &Mat5, sol_x: &[f64], sol_z: &[f64], step: &mut QpStep) {
        let (ocp, reg, qth) = (d.ocp, d.settings.regularization, *qth);
        let (np, nc, n) = (self.np, self.nc, 5 * self.nc);
        let rr = r_matrix();
        step.du.resize(nc, Vec5::zeros());
        step.dx.resize(np, Vec10::zeros());
        for i in 0..nc {
            step.du[i] = Vec5::from_fn(|c, _| sol_x[5 * i + c]);
        }
        for node in 1..=np {
            let mut dxn = self.f[node];
            for r in 0..10 {
                let mut v = 0.0;
                for col in 0..n {
                    v += self.s[node][(r, col)] * sol_x[col];
                }
                dxn[r] += v;
            }
            step.dx[node - 1] = dxn;
        }
        let l = QpLayout::plain(np, nc, 0);
        step.y.clear();
        step.y.resize(l.m(), 0.0);
        let (q_u, q_l) = (l.q_upper(), l.q_lower());
        for k in 0..(10 * np + 10 * nc) {
            step.y[l.dyn_rows() + k] = sol_z[k];
        }
        let mut ynext = Vec10::zeros();
        for node in (1..=np).rev() {
            let (th, _) = split(&d.x[node - 1]);
            let qn = (ocp.w2 * (th - ocp.stages[node - 1].theta_ref)) * 2.0;
            let (dth, dv) = split(&step.dx[node - 1]);
            let mut gnode = Vec10::zeros();
            gnode.fixed_rows_mut::<5>(0).copy_from(&(qth * dth + qn));
            gnode
                .fixed_rows_mut::<5>(5)
                .copy_from(&(dv * reg.max(1e-12)));
            let lam = Vec5::from_fn(|k, _| {
                step.y[q_u + 5 * (node - 1) + k] - step.y[q_l + 5 * (node - 1) + k]
            });
            let rl = rr.transpose() * lam;
            let mut yprev = -gnode;
            for k in 0..5 {
                yprev[k] -= rl[k];
            }
            if node < np {
                yprev += d.lin[node].a.transpose() * ynext;
            }
            for r in 0..10 {
                step.y[10 * (node - 1) + r] = yprev[r];
            }
            ynext = yprev;
        }
    }
}
