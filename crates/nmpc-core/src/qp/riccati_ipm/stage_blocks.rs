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
//! The 5 × 5 `M` costs 25 multiply-adds per row; `Φ`'s row of `τ1` is
//! `(0, e_1ᵀ)` and in SSP the rear foot's rows are zero, so `Φᵀ M Φ` is
//! about 350 multiply-adds per stage (SSP), against 8 rank-one terms of
//! 15 × 15 (960) over the rows' own gradients. Measured on the paper replay
//! of the `nmpc/riccati_rti_contact/20x10` bench (callgrind): this pass
//! 23.6 M → 16.4 M instructions per 100 ticks (docs/contact-constraints.md,
//! "Speed", session 7).

use super::RiccatiQp;
use crate::{Mat10, Mat10x5, Vec5};
use biped_model::Mat5;
use nalgebra::SMatrix;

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
                    let kw: [f64; 5] = std::array::from_fn(|i| w * k[(s, i)]);
                    for p in 0..5 {
                        u[p] += kw[p];
                        for q in 0..5 {
                            m[p][q] += kw[p] * k[(s, q)];
                        }
                    }
                }
                if let Some((_, hg)) = r.soft[g] {
                    r.w0[j][g] = r.l0[j][g] / r.s0[j][g];
                    dg += r.w0[j][g] + hg;
                    for p in 0..5 {
                        for q in 0..5 {
                            m[p][q] -= u[p] * u[q] / dg;
                        }
                    }
                }
            }
            let m = Mat5::from_fn(|p, q| m[p][q]);
            let (phx, phu) = (&r.phx[j], &r.phu[j]);
            let blocks = if r.dsp[j] {
                basis_blocks::<4>(&m, phx, phu)
            } else {
                basis_blocks::<2>(&m, phx, phu)
            };
            (r.hxx[j], r.hxu[j], r.huu[j]) = blocks;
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

/// `Φᵀ M Φ` in blocks `(xx, xu, uu)`, for `Φ = (φx, φu)` whose rows past
/// the first `ND` force rows are zero except the last, `τ1`'s: `(0, e_1ᵀ)`
/// (`ND` = 2 in SSP, where the rear foot's `λ` is zero, 4 in DSP); the
/// state block as its upper triangle, mirrored.
#[inline]
fn basis_blocks<const ND: usize>(
    m: &Mat5,
    phx: &SMatrix<f64, 5, 10>,
    phu: &Mat5,
) -> (Mat10, Mat10x5, Mat5) {
    // rows of M Φ: the force rows and τ1's (index 4)
    let mut gx = [[0.0; 10]; ND];
    let mut gu = [[0.0; 5]; 5];
    for i in (0..ND).chain(4..5) {
        for l in 0..ND {
            let mil = m[(i, l)];
            if i < ND {
                for q in 0..10 {
                    gx[i][q] += mil * phx[(l, q)];
                }
            }
            for q in 0..5 {
                gu[i][q] += mil * phu[(l, q)];
            }
        }
        gu[i][0] += m[(i, 4)];
    }
    let mut xx = Mat10::zeros();
    let mut xu = Mat10x5::zeros();
    let mut uu = Mat5::zeros();
    for p in 0..10 {
        for q in p..10 {
            let mut v = 0.0;
            for i in 0..ND {
                v += phx[(i, p)] * gx[i][q];
            }
            xx[(p, q)] = v;
            xx[(q, p)] = v;
        }
        for q in 0..5 {
            let mut v = 0.0;
            for i in 0..ND {
                v += phx[(i, p)] * gu[i][q];
            }
            xu[(p, q)] = v;
        }
    }
    for p in 0..5 {
        for q in 0..5 {
            let mut v = if p == 0 { gu[4][q] } else { 0.0 };
            for i in 0..ND {
                v += phu[(i, p)] * gu[i][q];
            }
            uu[(p, q)] = v;
        }
    }
    (xx, xu, uu)
}
