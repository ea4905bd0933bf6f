//! [`QpLayout`]: where every variable and row of the SQP's QP sits.
//!
//! Columns `z = (Δτ_0..Δτ_{Nc−1}, Δx_1..Δx_Np, ξ, ξc)`: `5 Nc` torque steps,
//! `10 Np` state steps, `ns` slacks per node (node-major, `ns` soft groups),
//! then `nsc` contact slacks per stage (stage-major, `nsc` soft contact
//! groups). Rows, with their multipliers `y` in the same order:
//!
//! ```text
//! [ dynamics 10Np | q upper 5Np | q lower 5Np | τ upper 5Nc | τ lower 5Nc | ξ ≥ 0 ns·Np
//!   | contact nr·Np | ξc ≥ 0 nsc·Np ]
//! ```
//!
//! where `nr` is the number of contact row slots of the enabled groups
//! ([`crate::ocp::contact`]), stage-major. Without contact groups
//! (`nr = nsc = 0`) the layout is the one without them.
//!
//! Every subsolver returns its multipliers in this layout (the condensed form
//! without the slack rows), and the SQP core reads them in it; the sparse
//! clarabel QP also builds its matrices in it. Node `j + 1` (state `x_{j+1}`)
//! has index `j` below.

use crate::ocp::Ocp;

/// `R` (relative angles `q = R θ`) as (row, col, value) entries.
pub(crate) const R_ENTRIES: [(usize, usize, f64); 9] = [
    (0, 0, 1.0),
    (1, 0, 1.0),
    (1, 1, -1.0),
    (2, 1, 1.0),
    (2, 2, -1.0),
    (3, 2, 1.0),
    (3, 3, 1.0),
    (4, 3, 1.0),
    (4, 4, -1.0),
];

/// Column and row offsets of the multiple-shooting QP of a problem with
/// `np` nodes, `nc` free inputs and `ns` soft groups.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QpLayout {
    /// Prediction horizon `Np`.
    pub np: usize,
    /// Control horizon `Nc`.
    pub nc: usize,
    /// Number of soft groups (slacks per node).
    pub ns: usize,
    /// Contact rows per stage.
    pub nr: usize,
    /// Soft contact groups (contact slacks per stage).
    pub nsc: usize,
}

impl QpLayout {
    /// The layout of `ocp`'s QP.
    pub fn of(ocp: &Ocp) -> Self {
        Self {
            np: ocp.np(),
            nc: ocp.nc(),
            ns: ocp.n_soft(),
            nr: ocp.contact_slots().1,
            nsc: ocp.soft_contact_groups().count(),
        }
    }

    /// A layout without contact groups.
    pub fn plain(np: usize, nc: usize, ns: usize) -> Self {
        Self {
            np,
            nc,
            ns,
            nr: 0,
            nsc: 0,
        }
    }

    /// Number of variables (columns).
    pub fn n(&self) -> usize {
        5 * self.nc + 10 * self.np + (self.ns + self.nsc) * self.np
    }

    /// Number of rows (and multipliers).
    pub fn m(&self) -> usize {
        20 * self.np + 10 * self.nc + (self.ns + self.nr + self.nsc) * self.np
    }

    /// First contact-slack column.
    pub fn xi_c_col(&self) -> usize {
        self.xi_col() + self.ns * self.np
    }

    /// First contact row.
    pub fn contact_rows(&self) -> usize {
        self.xi_rows() + self.ns * self.np
    }

    /// First row of `ξc ≥ 0`.
    pub fn xi_c_rows(&self) -> usize {
        self.contact_rows() + self.nr * self.np
    }

    /// First column of `Δx_1` (= number of torque columns).
    pub fn x_col(&self) -> usize {
        5 * self.nc
    }

    /// First slack column (= number of step columns).
    pub fn xi_col(&self) -> usize {
        5 * self.nc + 10 * self.np
    }

    /// Number of dynamics rows (they come first).
    pub fn dyn_rows(&self) -> usize {
        10 * self.np
    }

    /// First row of the upper relative-angle limits.
    pub fn q_upper(&self) -> usize {
        10 * self.np
    }

    /// First row of the lower relative-angle limits.
    pub fn q_lower(&self) -> usize {
        15 * self.np
    }

    /// First row of the upper torque limits.
    pub fn tau_upper(&self) -> usize {
        20 * self.np
    }

    /// First row of the lower torque limits.
    pub fn tau_lower(&self) -> usize {
        20 * self.np + 5 * self.nc
    }

    /// First row of `ξ ≥ 0` (= number of rows without the slack rows).
    pub fn xi_rows(&self) -> usize {
        20 * self.np + 10 * self.nc
    }

    /// The row of the same constraint one stage later (the last stage's,
    /// node's or input's own row for the last one): where the next tick's row
    /// `r` was in this tick's QP after the controller's shift by one control
    /// interval. Dynamics rows map to themselves.
    pub fn shifted_row(&self, r: usize) -> usize {
        // (first row of the block, rows per stage, stages in the block)
        let blocks = [
            (self.q_upper(), 5, self.np),
            (self.q_lower(), 5, self.np),
            (self.tau_upper(), 5, self.nc),
            (self.tau_lower(), 5, self.nc),
            (self.xi_rows(), self.ns, self.np),
            (self.contact_rows(), self.nr, self.np),
            (self.xi_c_rows(), self.nsc, self.np),
        ];
        for (first, per, stages) in blocks {
            if per > 0 && r >= first && r < first + per * stages {
                let (j, k) = ((r - first) / per, (r - first) % per);
                return first + per * (j + 1).min(stages - 1) + k;
            }
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::QpLayout;

    /// Every block present, each a different size.
    const LAYOUT: QpLayout = QpLayout {
        np: 7,
        nc: 3,
        ns: 2,
        nr: 4,
        nsc: 1,
    };

    #[test]
    fn blocks_tile_the_rows_and_columns() {
        let l = LAYOUT;
        assert_eq!(l.x_col(), 15);
        assert_eq!(l.xi_col(), 15 + 70);
        assert_eq!(l.q_upper(), l.dyn_rows());
        assert_eq!(l.q_lower(), l.q_upper() + 5 * 7);
        assert_eq!(l.tau_upper(), l.q_lower() + 5 * 7);
        assert_eq!(l.tau_lower(), l.tau_upper() + 5 * 3);
        assert_eq!(l.xi_rows(), l.tau_lower() + 5 * 3);
        assert_eq!(l.contact_rows(), l.xi_rows() + 2 * 7);
        assert_eq!(l.xi_c_rows(), l.contact_rows() + 4 * 7);
        assert_eq!(l.m(), l.xi_c_rows() + 7);
        assert_eq!(l.xi_c_col(), l.xi_col() + 2 * 7);
        assert_eq!(l.n(), l.xi_c_col() + 7);
    }

    #[test]
    fn a_shifted_row_is_the_same_constraint_one_stage_later() {
        let l = LAYOUT;
        // q upper, node 2, limit 3 -> node 3; the last node stays
        assert_eq!(
            l.shifted_row(l.q_upper() + 5 * 2 + 3),
            l.q_upper() + 5 * 3 + 3
        );
        assert_eq!(
            l.shifted_row(l.q_lower() + 5 * 6 + 1),
            l.q_lower() + 5 * 6 + 1
        );
        // torque rows shift by one input, the last repeated
        assert_eq!(l.shifted_row(l.tau_lower() + 4), l.tau_lower() + 5 + 4);
        assert_eq!(l.shifted_row(l.tau_upper() + 5 * 2), l.tau_upper() + 5 * 2);
        // slack, contact and contact-slack rows by one stage
        assert_eq!(l.shifted_row(l.xi_rows() + 1), l.xi_rows() + 2 + 1);
        assert_eq!(
            l.shifted_row(l.contact_rows() + 4 * 5 + 2),
            l.contact_rows() + 4 * 6 + 2
        );
        assert_eq!(l.shifted_row(l.xi_c_rows() + 6), l.xi_c_rows() + 6);
        assert_eq!(l.shifted_row(l.xi_c_rows()), l.xi_c_rows() + 1);
        // dynamics rows are not shifted
        assert_eq!(l.shifted_row(13), 13);
        // every shifted row is a row of the same block
        for r in l.dyn_rows()..l.m() {
            let s = l.shifted_row(r);
            assert!(s >= r && s < l.m(), "{r} -> {s}");
        }
    }
}
