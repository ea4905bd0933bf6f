//! General stage constraints `C_j Δx_j + D_j Δτ_{σ(j)} − ξ_{j,g} ≤ b_j` of the
//! Riccati interior point (the contact rows, [`crate::ocp::contact`]), as
//! HPIPM formulates them (Frison and Diehl 2020): each Newton step adds
//! `Cᵀ W C` to the stage's state block, `Dᵀ W D` to its input block and the
//! cross term `Dᵀ W C` to `H_ux` (in the move-blocked tail: to `P_xx`,
//! `P_uu` and `P_xu` of the augmented state), and `Cᵀ v'`, `Dᵀ v'` to the
//! gradients.
//!
//! Per row `r` (gradient `a_r = [C D]_r`): `λ_r⁺ = Σ_r (a_r δ − δξ_g) + v_r`,
//! `Σ = λ/s`, `v = Σ r_s − (corr − σμ)/s`. A soft group `g` (one slack per
//! stage shared by its rows, `−ξ ≤ 0` with weight `Σ0`, ξ-Hessian `h`) is
//! eliminated: ξ-stationarity `h(ξ+δξ) + l1 − Σ_{r∈g} λ_r⁺ − λ0⁺ = 0` gives
//! `δξ_g = (w_gᵀ A δ + e_g)/D_g` with `w_g = (Σ_r)_{r∈g}`, `D_g = Σ_{r∈g}
//! Σ_r + Σ0 + h`, `e_g = Σ_{r∈g} v_r + v0 − hξ − l1`; substituted, the rows
//! carry the weight matrix `W = diag(Σ) − Σ_g w_g w_gᵀ / D_g` (positive
//! semi-definite) and the vector `v' = v − Σ_g w_g e_g / D_g`. Hard groups:
//! `W = diag(Σ)`, `v' = v`. Slots of groups that are off do not exist; a
//! rear-foot slot in SSP is an inert row `0 ≤ 1`.
//!
//! The work per stage follows the rows that have a gradient (the *live*
//! ones: the inert rear-foot rows of SSP have none): the row products
//! `a_r δ`, `Aᵀ v'` skip the others. The Hessian blocks are formed in the
//! basis of the forces, [`super::stage_blocks`].

use super::RiccatiQp;
use crate::ocp::contact::{SLOTS, SLOT_INFO};
use crate::ocp::Ocp;
use crate::qp::QpData;
use crate::{Mat10, Mat10x5, Vec10, Vec5};
use biped_model::Mat5;
use nalgebra::SMatrix;

type Row8 = [f64; SLOTS];
/// A row's gradient `a_r = [C D]_r` in `(Δx_j, Δτ)`.
type Grad = [f64; 15];

/// Largest margin of a soft group's starting slack past its rows' excess.
const START_MARGIN: f64 = 1e-1;

/// The stage rows: which slots exist, their groups' softness, the data per
/// stage (`C`, `D`, `b`), the interior-point slacks and multipliers, the
/// Newton step's pieces, and the Hessian blocks they add.
#[derive(Default)]
pub(super) struct StageRows {
    /// number of existing slots (0: no stage rows at all)
    pub(super) nr: usize,
    pub(super) on: [bool; SLOTS],
    /// per group: its existing slots, in order, and their number
    pub(super) gslots: [[usize; SLOTS]; 3],
    pub(super) ngslots: [usize; 3],
    /// per group (0 normal, 1 friction, 2 CoP): `Some((l1, h))` when soft
    pub(super) soft: [Option<(f64, f64)>; 3],
    pub(super) nsc: usize,
    /// per stage: the rows' gradients `a_r = [C D]_r` by slot
    pub(super) a: Vec<[Grad; SLOTS]>,
    /// per stage: the live slots (on, with a nonzero gradient), in order,
    /// and their number
    pub(super) live: Vec<[usize; SLOTS]>,
    pub(super) nlive: Vec<usize>,
    pub(super) b: Vec<Row8>,
    pub(super) s: Vec<Row8>,
    pub(super) l: Vec<Row8>,
    pub(super) w: Vec<Row8>,
    /// the rows' residuals `r_s = a Δ − ξ + s − b` (and `r0 = s0 − ξ`):
    /// evaluated once per interior point, then scaled by each step
    pub(super) rs: Vec<Row8>,
    pub(super) rs_valid: bool,
    pub(super) ds: Vec<Row8>,
    pub(super) dl: Vec<Row8>,
    pub(super) corr: Vec<Row8>,
    pub(super) xi: Vec<[f64; 3]>,
    pub(super) s0: Vec<[f64; 3]>,
    pub(super) l0: Vec<[f64; 3]>,
    pub(super) w0: Vec<[f64; 3]>,
    pub(super) rs0: Vec<[f64; 3]>,
    pub(super) dxi: Vec<[f64; 3]>,
    pub(super) ds0: Vec<[f64; 3]>,
    pub(super) dl0: Vec<[f64; 3]>,
    pub(super) corr0: Vec<[f64; 3]>,
    pub(super) exi: Vec<[f64; 3]>,
    /// per stage: the rows in the force basis, `a_r = Σ_i K_ri (φx, φu)_i`
    /// ([`crate::ocp::contact::ContactLinearization::coef`], `basis_x`, `basis_u`)
    pub(super) coef: Vec<SMatrix<f64, SLOTS, 5>>,
    pub(super) phx: Vec<[[f64; 10]; 5]>,
    pub(super) phu: Vec<[[f64; 5]; 5]>,
    /// per stage: whether the rear foot's force rows of `phx`, `phu` may be nonzero (DSP)
    pub(super) dsp: Vec<bool>,
    /// Hessian blocks per stage: `CᵀWC`, `CᵀWD`, `DᵀWD`
    pub(super) hxx: Vec<Mat10>,
    pub(super) hxu: Vec<Mat10x5>,
    pub(super) huu: Vec<Mat5>,
    /// the tail stages' input gradient `Dᵀ v'` (index n ≥ Nc)
    pub(super) ru: Vec<Vec5>,
}

impl StageRows {
    /// Configure for `ocp` (slots, soft groups) and size for `np` stages.
    pub(super) fn ensure(&mut self, ocp: &Ocp, np: usize) {
        let (slots, nr) = ocp.contact_slots();
        self.nr = nr;
        self.on = [false; SLOTS];
        self.ngslots = [0; 3];
        for &s in &slots[..nr] {
            self.on[s] = true;
            let g = SLOT_INFO[s].0;
            self.gslots[g][self.ngslots[g]] = s;
            self.ngslots[g] += 1;
        }
        self.soft = [None; 3];
        self.nsc = 0;
        for (g, l1, l2) in ocp.soft_contact_groups() {
            // the clarabel QP's ξc-Hessian: no ε (ξc is absolute, in N)
            self.soft[g] = Some((l1, 2.0 * l2 + 1e-12));
            self.nsc += 1;
        }
        if nr == 0 || self.a.len() == np {
            return;
        }
        self.a = vec![[[0.0; 15]; SLOTS]; np];
        self.live = vec![[0; SLOTS]; np];
        self.nlive = vec![0; np];
        for v in [
            &mut self.b,
            &mut self.s,
            &mut self.l,
            &mut self.w,
            &mut self.rs,
            &mut self.ds,
            &mut self.dl,
            &mut self.corr,
        ] {
            *v = vec![[0.0; SLOTS]; np];
        }
        for v in [
            &mut self.xi,
            &mut self.s0,
            &mut self.l0,
            &mut self.w0,
            &mut self.rs0,
            &mut self.dxi,
            &mut self.ds0,
            &mut self.dl0,
            &mut self.corr0,
            &mut self.exi,
        ] {
            *v = vec![[0.0; 3]; np];
        }
        self.coef = vec![SMatrix::zeros(); np];
        self.phx = vec![[[0.0; 10]; 5]; np];
        self.phu = vec![[[0.0; 5]; 5]; np];
        self.dsp = vec![false; np];
        self.hxx = vec![Mat10::zeros(); np];
        self.hxu = vec![Mat10x5::zeros(); np];
        self.huu = vec![Mat5::zeros(); np];
        self.ru = vec![Vec5::zeros(); np + 1];
    }

    /// Load `a_r = (∂g_r/∂x_j, ∂g_r/∂τ)`, `b = −g` of every stage, and
    /// which of its slots are live.
    pub(super) fn load(&mut self, d: &QpData) {
        for (j, lin) in d.lin.iter().enumerate() {
            let mut n = 0;
            self.coef[j] = lin.contact.coef;
            let (bx, bu) = (&lin.contact.basis_x, &lin.contact.basis_u);
            // the fifth row: τ1's, (0, e_1ᵀ)
            self.phx[j] = std::array::from_fn(|i| {
                std::array::from_fn(|k| if i < 4 { bx[(i, k)] } else { 0.0 })
            });
            self.phu[j] = std::array::from_fn(|i| {
                std::array::from_fn(|k| match i {
                    4 => f64::from(u8::from(k == 0)),
                    _ => bu[(i, k)],
                })
            });
            self.dsp[j] = (2..4).any(|i| {
                self.phx[j][i].iter().any(|v| *v != 0.0) || self.phu[j][i].iter().any(|v| *v != 0.0)
            });
            for s in 0..SLOTS {
                self.b[j][s] = -lin.contact.g[s];
                let a = &mut self.a[j][s];
                for k in 0..10 {
                    a[k] = lin.contact.gx[(s, k)];
                }
                for k in 0..5 {
                    a[10 + k] = lin.contact.gu[(s, k)];
                }
                if self.on[s] && a.iter().any(|v| *v != 0.0) {
                    self.live[j][n] = s;
                    n += 1;
                }
            }
            self.nlive[j] = n;
        }
    }

    /// The existing slots of group `g` (0 normal, 1 friction, 2 CoP).
    #[inline]
    pub(super) fn group_slots(&self, g: usize) -> &[usize] {
        &self.gslots[g][..self.ngslots[g]]
    }

    /// The live slots of stage `j`.
    #[inline]
    fn live(&self, j: usize) -> &[usize] {
        &self.live[j][..self.nlive[j]]
    }

    /// `a_r δ` of every live row of stage `j` (0 for the others).
    #[inline]
    fn products(&self, j: usize, dx: &Vec10, du: &Vec5) -> Row8 {
        let mut v = [0.0; SLOTS];
        for &s in self.live(j) {
            let a = &self.a[j][s];
            let (mut px, mut pu) = (0.0, 0.0);
            for k in 0..10 {
                px += a[k] * dx[k];
            }
            for k in 0..5 {
                pu += a[10 + k] * du[k];
            }
            v[s] = px + pu;
        }
        v
    }

    /// Soft group of slot `s`, if its group is soft.
    #[inline]
    fn soft_of(&self, s: usize) -> Option<(usize, f64, f64)> {
        let g = SLOT_INFO[s].0;
        self.soft[g].map(|(l1, h)| (g, l1, h))
    }

    /// Row residuals `a_r Δ − ξ_g − b_r` (≤ 0 when met) of stage `j`.
    #[inline]
    pub(super) fn rows(&self, j: usize, dx: &Vec10, du: &Vec5, with_xi: bool) -> Row8 {
        let v = self.products(j, dx, du);
        let mut r = [0.0; SLOTS];
        for g in 0..3 {
            let xi = self.soft[g].is_some() && with_xi;
            for &s in self.group_slots(g) {
                r[s] = v[s] - self.b[j][s];
                if xi {
                    r[s] -= self.xi[j][g];
                }
            }
        }
        r
    }
}

impl RiccatiQp {
    /// Δτ of stage `j` (move blocking).
    #[inline]
    pub(super) fn stage_du(&self, j: usize) -> Vec5 {
        self.ipm.du[j.min(self.nc - 1)]
    }

    /// The stage rows of the equality step `(ddx, ddu)` with `ξ = 0`: met?
    pub(super) fn stage_rows_hold(&self) -> bool {
        let r = &self.rows;
        (0..self.np).all(|j| {
            let du = self.dir.ddu[j.min(self.nc - 1)];
            r.rows(j, &self.dir.ddx[j], &du, false)
                .iter()
                .all(|v| *v <= 0.0)
        })
    }

    /// Multipliers of the accepted equality step: rows 0, `−ξ ≤ 0` at `l1`.
    pub(super) fn stage_rows_equality(&mut self) {
        let r = &mut self.rows;
        for j in 0..self.np {
            r.l[j] = [0.0; SLOTS];
            for g in 0..3 {
                r.xi[j][g] = 0.0;
                r.l0[j][g] = r.soft[g].map_or(0.0, |(l1, _)| l1);
            }
        }
    }

    /// Start: slacks `max(b, 0.1)`, `λ = 1/s`; a soft group's slack past its
    /// rows' excess by the margin `min(0.1, 1/l1)`, so that the multiplier of
    /// `−ξ ≤ 0` starts at `1/ξ ≈ l1`, the value ξ-stationarity gives it where
    /// the group is inactive (with the margin 0.1 it started at 10 and the
    /// interior point spent its first iterations raising the gap from 1 to
    /// ~50 before closing it: mean iterations per RTI tick of the contact
    /// bench 8.6 → 5.3 with this start). Returns the number of rows and slacks.
    pub(super) fn stage_rows_start(&mut self) -> f64 {
        let r = &mut self.rows;
        for j in 0..self.np {
            for g in 0..3 {
                if let Some((l1, _)) = r.soft[g] {
                    let margin = START_MARGIN.min(1.0 / l1.max(1e-300));
                    let xi = (0..SLOTS)
                        .filter(|&s| r.on[s] && SLOT_INFO[s].0 == g)
                        .fold(0.0f64, |m, s| m.max(-r.b[j][s]))
                        + margin;
                    r.xi[j][g] = xi;
                    r.s0[j][g] = xi;
                    r.l0[j][g] = 1.0 / xi;
                }
            }
            for s in (0..SLOTS).filter(|&s| r.on[s]) {
                let xi = r.soft_of(s).map_or(0.0, |(g, _, _)| r.xi[j][g]);
                r.s[j][s] = if r.soft_of(s).is_some() {
                    r.b[j][s] + xi
                } else {
                    r.b[j][s].max(1e-1)
                };
                r.l[j][s] = 1.0 / r.s[j][s];
            }
        }
        r.rs_valid = false;
        ((r.nr + r.nsc) * self.np) as f64
    }

    /// Residuals `r_s` of the rows and of `−ξ ≤ 0` (evaluated at the start,
    /// then kept by [`Self::stage_rows_step`]); returns (Σ sλ, max |r_s|).
    pub(super) fn stage_rows_residuals(&mut self) -> (f64, f64) {
        let (mut mu, mut rmax) = (0.0, 0.0f64);
        let fresh = !self.rows.rs_valid;
        self.rows.rs_valid = true;
        for j in 0..self.np {
            let rr = if fresh {
                let du = self.stage_du(j);
                self.rows.rows(j, &self.ipm.dx[j], &du, true)
            } else {
                [0.0; SLOTS]
            };
            let r = &mut self.rows;
            for s in (0..SLOTS).filter(|&s| r.on[s]) {
                if fresh {
                    r.rs[j][s] = rr[s] + r.s[j][s];
                }
                rmax = rmax.max(r.rs[j][s].abs());
                mu += r.s[j][s] * r.l[j][s];
            }
            for g in (0..3).filter(|&g| r.soft[g].is_some()) {
                if fresh {
                    r.rs0[j][g] = r.s0[j][g] - r.xi[j][g];
                }
                rmax = rmax.max(r.rs0[j][g].abs());
                mu += r.s0[j][g] * r.l0[j][g];
            }
        }
        (mu, rmax)
    }

    /// The rows' part of the Newton right-hand side: `Cᵀ v'` into the node
    /// gradient, `Dᵀ v'` into the input's (or, in the tail, into `ru`);
    /// each soft group's `e_g / D_g` kept in `exi`.
    pub(super) fn stage_rows_rhs(&mut self, sigma_mu: f64) {
        let nc = self.nc;
        for j in 0..self.np {
            let r = &mut self.rows;
            let mut vp = [0.0; SLOTS];
            for g in 0..3 {
                let (gs, n) = (r.gslots[g], r.ngslots[g]);
                for &s in &gs[..n] {
                    vp[s] = r.w[j][s] * r.rs[j][s] - (r.corr[j][s] - sigma_mu) / r.s[j][s];
                }
                if let Some((l1, h)) = r.soft[g] {
                    let v0 = r.w0[j][g] * r.rs0[j][g] - (r.corr0[j][g] - sigma_mu) / r.s0[j][g];
                    let mut e = v0 - h * r.xi[j][g] - l1;
                    let mut dg = r.w0[j][g] + h;
                    for &s in &gs[..n] {
                        e += vp[s];
                        dg += r.w[j][s];
                    }
                    let ed = e / dg;
                    r.exi[j][g] = ed;
                    for &s in &gs[..n] {
                        vp[s] -= r.w[j][s] * ed;
                    }
                }
            }
            let (mut gx, mut gu) = (Vec10::zeros(), Vec5::zeros());
            for &s in &r.live[j][..r.nlive[j]] {
                let a = &r.a[j][s];
                for k in 0..10 {
                    gx[k] += a[k] * vp[s];
                }
                for k in 0..5 {
                    gu[k] += a[10 + k] * vp[s];
                }
            }
            r.ru[j] = Vec5::zeros();
            if j < nc {
                self.dir.rt[j] += gu;
            } else {
                self.rows.ru[j] = gu;
            }
            if j >= 1 {
                self.dir.qt[j] += gx;
            }
        }
    }

    /// After the vector pass: `δξ`, `δs`, `δλ` of the rows; returns `amax`
    /// lowered to keep their slacks and multipliers positive.
    pub(super) fn stage_rows_directions(&mut self, sigma_mu: f64, amax: f64) -> f64 {
        let mut amax = amax;
        let nc = self.nc;
        for j in 0..self.np {
            let du = self.dir.ddu[j.min(nc - 1)];
            let ad = self.rows.products(j, &self.dir.ddx[j], &du);
            let r = &mut self.rows;
            for g in 0..3 {
                let (gs, n) = (r.gslots[g], r.ngslots[g]);
                let mut dxi = 0.0;
                if let Some((_, h)) = r.soft[g] {
                    let mut num = 0.0;
                    let mut dg = r.w0[j][g] + h;
                    for &s in &gs[..n] {
                        num += r.w[j][s] * ad[s];
                        dg += r.w[j][s];
                    }
                    dxi = num / dg + r.exi[j][g];
                    r.dxi[j][g] = dxi;
                    let ds = dxi - r.rs0[j][g];
                    let (s0, l0) = (r.s0[j][g], r.l0[j][g]);
                    let dl = pair_step(s0, l0, r.corr0[j][g], ds, sigma_mu, &mut amax);
                    r.ds0[j][g] = ds;
                    r.dl0[j][g] = dl;
                }
                for &s in &gs[..n] {
                    let ds = -r.rs[j][s] - (ad[s] - dxi);
                    let (sv, lv) = (r.s[j][s], r.l[j][s]);
                    let dl = pair_step(sv, lv, r.corr[j][s], ds, sigma_mu, &mut amax);
                    r.ds[j][s] = ds;
                    r.dl[j][s] = dl;
                }
            }
        }
        amax
    }

    /// Mehrotra: the affine step's `Σ (s + α ds)(λ + α dl)` of the rows,
    /// and their corrector terms `ds·dl`.
    pub(super) fn stage_rows_affine(&mut self, amax_aff: f64) -> f64 {
        let r = &mut self.rows;
        let mut mu = 0.0;
        for j in 0..self.np {
            for s in (0..SLOTS).filter(|&s| r.on[s]) {
                mu += (r.s[j][s] + amax_aff * r.ds[j][s]) * (r.l[j][s] + amax_aff * r.dl[j][s]);
                r.corr[j][s] = r.ds[j][s] * r.dl[j][s];
            }
            for g in (0..3).filter(|&g| r.soft[g].is_some()) {
                mu += (r.s0[j][g] + amax_aff * r.ds0[j][g]) * (r.l0[j][g] + amax_aff * r.dl0[j][g]);
                r.corr0[j][g] = r.ds0[j][g] * r.dl0[j][g];
            }
        }
        mu
    }

    /// Clear the corrector terms (before the predictor).
    pub(super) fn stage_rows_clear_corrector(&mut self) {
        let r = &mut self.rows;
        for j in 0..self.np {
            r.corr[j] = [0.0; SLOTS];
            r.corr0[j] = [0.0; 3];
        }
    }

    /// Move the rows' slacks, multipliers and ξ by `alpha`.
    pub(super) fn stage_rows_step(&mut self, alpha: f64) {
        let r = &mut self.rows;
        for j in 0..self.np {
            for s in 0..SLOTS {
                r.s[j][s] += alpha * r.ds[j][s];
                r.l[j][s] += alpha * r.dl[j][s];
            }
            for g in 0..3 {
                r.xi[j][g] += alpha * r.dxi[j][g];
                r.s0[j][g] += alpha * r.ds0[j][g];
                r.l0[j][g] += alpha * r.dl0[j][g];
            }
            // the rows are linear and `a δ − δξ + δs = −r_s`, `δs0 − δξ =
            // −r0` (the directions): the residuals shrink by `1 − α`
            for v in r.rs[j].iter_mut().chain(r.rs0[j].iter_mut()) {
                *v *= 1.0 - alpha;
            }
        }
    }

    /// Largest primal residual of the rows (for the out-of-iterations test).
    pub(super) fn stage_rows_primal_residual(&self) -> f64 {
        let r = &self.rows;
        let mut m = 0.0f64;
        for j in 0..self.np {
            let rr = r.rows(j, &self.ipm.dx[j], &self.stage_du(j), true);
            for s in (0..SLOTS).filter(|&s| r.on[s]) {
                m = m.max(rr[s] + r.s[j][s]);
            }
            for g in (0..3).filter(|&g| r.soft[g].is_some()) {
                m = m.max(r.s0[j][g] - r.xi[j][g]);
            }
        }
        m
    }

    /// The best slacks for the returned Δ: `ξ_g = max(0, max_r a_r Δ − b_r)`.
    pub(super) fn stage_rows_polish(&mut self) {
        for j in 0..self.np {
            let rr = self.rows.rows(j, &self.ipm.dx[j], &self.stage_du(j), false);
            let r = &mut self.rows;
            for g in (0..3).filter(|&g| r.soft[g].is_some()) {
                r.xi[j][g] = (0..SLOTS)
                    .filter(|&s| r.on[s] && SLOT_INFO[s].0 == g)
                    .fold(0.0f64, |m, s| m.max(rr[s]));
            }
        }
    }

    /// Penalty of the rows' slacks in the QP objective.
    pub(super) fn rows_objective(&self) -> f64 {
        let r = &self.rows;
        let mut f = 0.0;
        for j in 0..self.np {
            for g in 0..3 {
                if let Some((l1, h)) = r.soft[g] {
                    f += l1 * r.xi[j][g] + 0.5 * h * r.xi[j][g] * r.xi[j][g];
                }
            }
        }
        f
    }
}

/// The multiplier's step of one slack–multiplier pair `(s, λ)` with slack
/// step `ds`: `δλ = −(λs + corr − σμ + λ δs)/s`; lowers `amax` so that both
/// stay positive.
#[inline]
fn pair_step(s: f64, l: f64, corr: f64, ds: f64, sigma_mu: f64, amax: &mut f64) -> f64 {
    let rc = l * s + corr - sigma_mu;
    let dl = -(rc + l * ds) / s;
    *amax = limit(limit(*amax, s, ds), l, dl);
    dl
}

/// `amax` lowered so that `v + α dv` stays positive.
#[inline]
fn limit(amax: f64, v: f64, dv: f64) -> f64 {
    if dv < 0.0 {
        amax.min(-v / dv)
    } else {
        amax
    }
}
