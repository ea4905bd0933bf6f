//! Polynomials in time: quintic Hermite segments, the swing-height bump and
//! their extensions outside the segment.

/// Position, velocity and acceleration of a scalar path at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Kin1 {
    /// Position.
    pub p: f64,
    /// First time derivative.
    pub v: f64,
    /// Second time derivative.
    pub a: f64,
}

impl Kin1 {
    /// A state from its three components.
    pub const fn new(p: f64, v: f64, a: f64) -> Self {
        Self { p, v, a }
    }

    /// Constant-acceleration (second-order Taylor) extension by `dt` (may be negative).
    pub fn taylor(self, dt: f64) -> Self {
        Self {
            p: self.p + self.v * dt + 0.5 * self.a * dt * dt,
            v: self.v + self.a * dt,
            a: self.a,
        }
    }

    /// Component-wise sum.
    pub fn add(self, o: Self) -> Self {
        Self::new(self.p + o.p, self.v + o.v, self.a + o.a)
    }
}

/// A polynomial `Σ c_i τ^i` in normalized time `τ = (t − t0)/h ∈ [0, 1]`
/// of degree ≤ 6, with value, velocity and acceleration in physical time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Poly {
    pub t0: f64,
    pub h: f64,
    pub c: [f64; 7],
}

impl Poly {
    /// Value and the first two time derivatives at `t` (no range check).
    pub fn eval_raw(&self, t: f64) -> Kin1 {
        let tau = (t - self.t0) / self.h;
        let c = &self.c;
        let mut p = c[6];
        let mut d1 = 6.0 * c[6];
        let mut d2 = 30.0 * c[6];
        for i in (0..6).rev() {
            p = p * tau + c[i];
        }
        for i in (1..6).rev() {
            d1 = d1 * tau + i as f64 * c[i];
        }
        for i in (2..6).rev() {
            d2 = d2 * tau + (i * (i - 1)) as f64 * c[i];
        }
        Kin1::new(p, d1 / self.h, d2 / (self.h * self.h))
    }

    /// End time.
    pub fn t1(&self) -> f64 {
        self.t0 + self.h
    }

    /// Evaluate inside `[t0, t1]`; outside, the second-order Taylor extension
    /// of the nearer end state (continuous position, velocity and acceleration).
    pub fn eval_extended(&self, t: f64) -> Kin1 {
        if t < self.t0 {
            self.eval_raw(self.t0).taylor(t - self.t0)
        } else if t > self.t1() {
            self.eval_raw(self.t1()).taylor(t - self.t1())
        } else {
            self.eval_raw(t)
        }
    }

    /// The quintic Hermite interpolant from state `s0` at `t0` to `s1` at
    /// `t0 + h` (position, velocity and acceleration at both ends).
    pub fn hermite(t0: f64, h: f64, s0: Kin1, s1: Kin1) -> Self {
        let (p0, v0, a0) = (s0.p, s0.v * h, s0.a * h * h);
        let (p1, v1, a1) = (s1.p, s1.v * h, s1.a * h * h);
        let dp = p1 - p0;
        let c3 = 10.0 * dp - 6.0 * v0 - 4.0 * v1 - 1.5 * a0 + 0.5 * a1;
        let c4 = -15.0 * dp + 8.0 * v0 + 7.0 * v1 + 1.5 * a0 - a1;
        let c5 = 6.0 * dp - 3.0 * (v0 + v1) - 0.5 * (a0 - a1);
        Self {
            t0,
            h,
            c: [p0, v0, 0.5 * a0, c3, c4, c5, 0.0],
        }
    }

    /// The swing-height bump `apex · 64 τ³ (1 − τ)³`: zero position, velocity
    /// and acceleration at both ends, `apex` at `τ = ½`, positive inside.
    pub fn bump(t0: f64, h: f64, apex: f64) -> Self {
        let k = 64.0 * apex;
        Self {
            t0,
            h,
            c: [0.0, 0.0, 0.0, k, -3.0 * k, 3.0 * k, -k],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hermite_meets_its_end_states() {
        let s0 = Kin1::new(0.3, -1.2, 4.0);
        let s1 = Kin1::new(-0.7, 0.5, -2.5);
        let p = Poly::hermite(1.5, 0.8, s0, s1);
        let a = p.eval_raw(1.5);
        let b = p.eval_raw(2.3);
        for (x, y) in [
            (a.p, s0.p),
            (a.v, s0.v),
            (a.a, s0.a),
            (b.p, s1.p),
            (b.v, s1.v),
            (b.a, s1.a),
        ] {
            assert!((x - y).abs() < 1e-12, "{x} vs {y}");
        }
    }

    #[test]
    fn hermite_reproduces_a_line_and_a_quartic_exactly() {
        let line = Poly::hermite(0.0, 2.0, Kin1::new(1.0, 0.5, 0.0), Kin1::new(2.0, 0.5, 0.0));
        let q = line.eval_raw(0.7);
        assert!((q.p - 1.35).abs() < 1e-14 && (q.v - 0.5).abs() < 1e-14 && q.a.abs() < 1e-13);
        // 32 τ²(1 − τ)² − 1 over h = 1: value −1 at the ends, +1 at τ = ½.
        let s = Kin1::new(-1.0, 0.0, 64.0);
        let quartic = Poly::hermite(0.0, 1.0, s, s);
        assert!((quartic.eval_raw(0.5).p - 1.0).abs() < 1e-13);
    }

    #[test]
    fn bump_has_apex_and_flat_ends() {
        let b = Poly::bump(0.2, 0.4, 0.04);
        assert!((b.eval_raw(0.4).p - 0.04).abs() < 1e-15);
        for t in [0.2, 0.6] {
            let k = b.eval_raw(t);
            assert!(
                k.p.abs() < 1e-15 && k.v.abs() < 1e-13 && k.a.abs() < 1e-11,
                "{k:?}"
            );
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let p = Poly::hermite(
            0.0,
            1.3,
            Kin1::new(0.1, 0.2, 0.3),
            Kin1::new(0.4, -0.5, 0.6),
        );
        let e = 1e-6;
        for t in [0.1, 0.5, 1.2] {
            let (m, c, pl) = (p.eval_raw(t - e), p.eval_raw(t), p.eval_raw(t + e));
            assert!(((pl.p - m.p) / (2.0 * e) - c.v).abs() < 1e-8);
            assert!(((pl.v - m.v) / (2.0 * e) - c.a).abs() < 1e-7);
        }
    }

    #[test]
    fn extension_is_second_order_taylor() {
        let p = Poly::hermite(0.0, 1.0, Kin1::new(0.0, 1.0, 0.0), Kin1::new(1.0, 1.0, 2.0));
        let k = p.eval_extended(1.5);
        assert!((k.p - (1.0 + 0.5 + 0.25)).abs() < 1e-13);
        assert!((k.v - 2.0).abs() < 1e-13 && (k.a - 2.0).abs() < 1e-12);
    }
}
