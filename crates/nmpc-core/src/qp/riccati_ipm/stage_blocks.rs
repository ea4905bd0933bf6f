//! The Hessian blocks of the stage rows, `[C D]ᵀ W [C D]` with
//! `W = diag(Σ) − Σ_g w_g w_gᵀ / D_g` (the soft groups' slacks eliminated,
//! [`super::stage_rows`]), in the basis of the forces.
//!
//! Every contact row is a combination of five quantities of the stage,
//! `g_r = K_r v + c_r` with `v = (F_x, F_y, λ_x, λ_y, τ1)`
//! ([`crate::ocp::contact::ContactLinearization::coef`]), so its gradient is
//! `a_r = K_r Φ` with `Φ` (5 × 15) the gradients of `v`, and
//!
//! ```text
//! [C D]ᵀ W [C D] = Φᵀ M Φ,   M = Kᵀ W K = Σ_r Σ_r k_r k_rᵀ − Σ_g u_g u_gᵀ / D_g,   u_g = Σ_{r∈g} Σ_r k_r
//! ```
//!
//! `k_r` has at most three nonzeros, so `M` costs ≤ 15 multiply-adds per
//! row; `Φ`'s row of `τ1` is `(0, e_1ᵀ)` and in SSP the rear foot's rows
//! are zero, so `Φᵀ M Φ` is about 450 multiply-adds per stage (SSP),
//! column by column as sums of `Φ`'s rows (they vectorize), against 8
//! rank-one terms of 15 × 15 (960, upper triangle) over the rows' own
//! gradients. Measured on the paper replay of the
//! `nmpc/riccati_rti_contact/20x10` bench (callgrind): this pass 23.6 M →
//! 10.6 M instructions per 100 ticks (docs/contact-constraints.md,
//! "Speed", session 7).

use super::RiccatiQp;
use crate::{Mat10, Mat10x5, Vec5};
use biped_model::Mat5;

impl RiccatiQp {
    /// The rows' barrier weights `Σ = λ/s` (and `Σ0` of the soft groups)
    /// and every stage's Hessian blocks `Φᵀ M Φ`.
    pub(super) fn stage_rows_weights(&mut self) {
        let r = &mut self.rows;
        for j in 0..self.np {
            let k = &r.coef[j];
            let mut m = [[0.0; 5]; 5];
            for g in 0..3 {
                // every slot of the group: an inert one has `k_r = 0` (and
                // any row without a gradient adds nothing to `Φᵀ M Φ`)
                let mut u = [0.0; 5];
                let mut dg = 0.0;
                for si in 0..r.ngslots[g] {
                    let s = r.gslots[g][si];
                    let w = r.l[j][s] / r.s[j][s];
                    r.w[j][s] = w;
                    dg += w;
                    let ks: [f64; 5] = std::array::from_fn(|i| k[(s, i)]);
                    // a row combines at most three of the five (k_r sparse)
                    for p in (0..5).filter(|&p| ks[p] != 0.0) {
                        let kw = w * ks[p];
                        u[p] += kw;
                        for q in 0..5 {
                            m[p][q] += kw * ks[q];
                        }
                    }
                }
                if let Some((_, hg)) = r.soft[g] {
                    r.w0[j][g] = r.l0[j][g] / r.s0[j][g];
                    dg += r.w0[j][g] + hg;
                    for p in (0..5).filter(|&p| u[p] != 0.0) {
                        let up = u[p] / dg;
                        for q in 0..5 {
                            m[p][q] -= up * u[q];
                        }
                    }
                }
            }
            let m = Mat5::from_fn(|p, q| m[p][q]);
            let (phx, phu) = (&r.phx[j], &r.phu[j]);
            let out = (&mut r.hxx[j], &mut r.hxu[j], &mut r.huu[j]);
            if r.dsp[j] {
                basis_blocks::<4>(&m, phx, phu, out);
            } else {
                basis_blocks::<2>(&m, phx, phu, out);
            }
        }
    }

    /// Barrier-free: no stage-row terms in the Hessian.
    pub(super) fn stage_rows_zero_weights(&mut self) {
        let r = &mut self.rows;
        for j in 0..self.np {
            r.hxx[j] = Mat10::zeros();
            r.hxu[j] = Mat10x5::zeros();
            r.huu[j] = Mat5::zeros();
            r.ru[j] = Vec5::zeros();
        }
    }
}

/// `Φᵀ M Φ` into the blocks `(xx, xu, uu)`, for `Φ = (φx, φu)` (rows
/// stored as arrays) whose rows past the first `ND` force rows are zero
/// except the last, `τ1`'s: `(0, e_1ᵀ)` (`ND` = 2 in SSP, where the rear
/// foot's `λ` is zero, 4 in DSP). Column by column, each a sum of rows of
/// `Φ` (contiguous: the loops vectorize).
#[inline]
fn basis_blocks<const ND: usize>(
    m: &Mat5,
    phx: &[[f64; 10]; 5],
    phu: &[[f64; 5]; 5],
    (xx, xu, uu): (&mut Mat10, &mut Mat10x5, &mut Mat5),
) {
    // rows of M Φ: the force rows and τ1's (index 4); φx's τ1 row is zero
    let mut gx = [[0.0; 10]; ND];
    let mut gu = [[0.0; 5]; 5];
    for i in (0..ND).chain(4..5) {
        for l in 0..ND {
            let mil = m[(i, l)];
            if i < ND {
                for q in 0..10 {
                    gx[i][q] += mil * phx[l][q];
                }
            }
            for q in 0..5 {
                gu[i][q] += mil * phu[l][q];
            }
        }
        gu[i][0] += m[(i, 4)];
    }
    for q in 0..10 {
        let mut c = [0.0; 10];
        for i in 0..ND {
            let g = gx[i][q];
            for p in 0..10 {
                c[p] += g * phx[i][p];
            }
        }
        xx.column_mut(q).copy_from_slice(&c);
    }
    for q in 0..5 {
        let mut c = [0.0; 10];
        let mut d = [0.0; 5];
        for i in 0..ND {
            let g = gu[i][q];
            for p in 0..10 {
                c[p] += g * phx[i][p];
            }
            for p in 0..5 {
                d[p] += g * phu[i][p];
            }
        }
        d[0] += gu[4][q];
        xu.column_mut(q).copy_from_slice(&c);
        uu.column_mut(q).copy_from_slice(&d);
    }
}
