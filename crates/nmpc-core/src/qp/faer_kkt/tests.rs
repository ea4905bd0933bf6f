//! Tests of [`FaerKkt`](super::FaerKkt) against a dense LU of the same KKT
//! matrix, on synthetic problems of the `sqp` layout (the comparison with
//! clarabel on the closed-loop ticks is the `nmpc_eq_qp` group of
//! `benches/benches/nmpc.rs`).

use super::*;
use nalgebra::{DMatrix, DVector};

/// splitmix64: a seeded, dependency-free generator of test data.
struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// uniform in [−1, 1)
    fn u(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
    fn mat(&mut self, r: usize, c: usize, s: f64) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |_, _| s * self.u())
    }
}

/// An owned CSC matrix (clarabel's field layout).
#[derive(Clone)]
struct Csc {
    m: usize,
    n: usize,
    colptr: Vec<usize>,
    rowval: Vec<usize>,
    nzval: Vec<f64>,
}
impl Csc {
    fn pattern(&self) -> CscPattern<'_> {
        CscPattern::new(self.m, self.n, &self.colptr, &self.rowval)
    }
    fn push(&mut self, r: usize, v: f64) {
        self.rowval.push(r);
        self.nzval.push(v);
    }
    fn end_col(&mut self) {
        self.colptr.push(self.rowval.len());
    }
    fn empty(m: usize, n: usize) -> Self {
        Csc {
            m,
            n,
            colptr: vec![0],
            rowval: vec![],
            nzval: vec![],
        }
    }
}

/// Options of a synthetic equality QP of the `sqp` layout.
#[derive(Clone, Copy)]
struct Shape {
    np: usize,
    nc: usize,
    /// soft groups (slack columns per node, pinned by unit rows)
    ns: usize,
    /// regularization on the whole diagonal (the code's ε; 0 = none)
    reg: f64,
    /// scale of W1 (0 = no torque weight: K singular)
    w1: f64,
    /// scale of W2
    w2: f64,
    /// quadratic slack weight l2
    l2: f64,
}

const REAL: Shape = Shape {
    np: 20,
    nc: 10,
    ns: 0,
    reg: 1e-8,
    w1: 1e-3,
    w2: 1e3,
    l2: 0.0,
};

/// A random SPD (or, with `rank < 5`, PSD) 5×5 matrix of size ~`s`.
fn weight(rng: &mut Rng, s: f64, rank: usize) -> DMatrix<f64> {
    let g = rng.mat(5, rank, 1.0);
    let d = DMatrix::from_diagonal(&DVector::from_fn(5, |_, _| 1.0 + 0.5 * rng.u()));
    if rank == 5 {
        (&g * g.transpose() * 0.2 + d) * s
    } else {
        &g * g.transpose() * s
    }
}

/// P (upper, as `MsQp::fill_p`) and A (dynamics rows plus the slack
/// pins, as `MsQp::solve_eq`), with RK4-like Jacobians at dt = 0.01
/// and one impact stage, plus q and b.
fn problem(seed: u64, sh: Shape, w2_rank: usize) -> (Csc, Csc, Vec<f64>, Vec<f64>) {
    let mut rng = Rng(seed);
    let (np, nc, ns) = (sh.np, sh.nc, sh.ns);
    let n = 5 * nc + 10 * np + ns * np;
    let me = 10 * np;
    let m = me + ns * np;
    let w1 = weight(&mut rng, sh.w1, 5);
    let w2 = weight(&mut rng, sh.w2, w2_rank);
    let mut p = Csc::empty(n, n);
    for _ in 0..nc {
        for c in 0..5 {
            for r in 0..=c {
                let v = 2.0 * w1[(r, c)] + if r == c { sh.reg } else { 0.0 };
                p.push(p.colptr.len() - 1 - c + r, v);
            }
            p.end_col();
        }
    }
    for _ in 0..np {
        for c in 0..10 {
            let col = p.colptr.len() - 1;
            if c < 5 {
                for r in 0..=c {
                    let v = 2.0 * w2[(r, c)] + if r == c { sh.reg } else { 0.0 };
                    p.push(col - c + r, v);
                }
            } else if sh.reg > 0.0 {
                p.push(col, sh.reg);
            }
            p.end_col();
        }
    }
    for _ in 0..np * ns {
        let col = p.colptr.len() - 1;
        if sh.l2 + sh.reg > 0.0 {
            p.push(col, 2.0 * sh.l2 + sh.reg);
        }
        p.end_col();
    }
    let dt = 0.01;
    let impact = np / 2;
    let (mut aj, mut bj) = (Vec::new(), Vec::new());
    for j in 0..np {
        let mut f = DMatrix::<f64>::zeros(10, 10);
        f.view_mut((0, 5), (5, 5)).fill_with_identity();
        f.view_mut((5, 0), (5, 5)).copy_from(&rng.mat(5, 5, 100.0));
        f.view_mut((5, 5), (5, 5)).copy_from(&rng.mat(5, 5, 10.0));
        let mut a = DMatrix::<f64>::identity(10, 10) + f * dt;
        if j == impact {
            // θ̇⁺ = Ξ θ̇⁻ (+ a position-dependent part), a relabelling of θ
            let xi = rng.mat(5, 5, 1.0) + DMatrix::identity(5, 5);
            let rates = &xi * a.rows(5, 5) + rng.mat(5, 10, 0.5);
            a.view_mut((5, 0), (5, 10)).copy_from(&rates);
            a.swap_rows(0, 4);
        }
        let mi = rng.mat(5, 5, 20.0);
        let mut b = DMatrix::<f64>::zeros(10, 5);
        b.view_mut((0, 0), (5, 5))
            .copy_from(&(&mi * (0.5 * dt * dt)));
        b.view_mut((5, 0), (5, 5)).copy_from(&(&mi * dt));
        aj.push(a);
        bj.push(b);
    }
    let mut a = Csc::empty(m, n);
    for i in 0..nc {
        let stages = if i + 1 < nc { i..i + 1 } else { i..np };
        for c in 0..5 {
            for j in stages.clone() {
                for r in 0..10 {
                    a.push(10 * j + r, -bj[j][(r, c)]);
                }
            }
            a.end_col();
        }
    }
    for node in 1..=np {
        for c in 0..10 {
            a.push(10 * (node - 1) + c, 1.0);
            if node < np {
                for r in 0..10 {
                    a.push(10 * node + r, -aj[node][(r, c)]);
                }
            }
            a.end_col();
        }
    }
    for s in 0..np * ns {
        a.push(me + s, 1.0);
        a.end_col();
    }
    let q = (0..n).map(|_| 10.0 * rng.u()).collect();
    let b = (0..m)
        .map(|i| if i < me { 0.1 * rng.u() } else { 0.0 })
        .collect();
    (p, a, q, b)
}

/// The full KKT matrix, dense.
fn dense_kkt(p: &Csc, a: &Csc) -> DMatrix<f64> {
    let (n, m) = (p.n, a.m);
    let mut k = DMatrix::zeros(n + m, n + m);
    for j in 0..n {
        for t in p.colptr[j]..p.colptr[j + 1] {
            let i = p.rowval[t];
            k[(i, j)] = p.nzval[t];
            k[(j, i)] = p.nzval[t];
        }
        for t in a.colptr[j]..a.colptr[j + 1] {
            let i = a.rowval[t];
            k[(n + i, j)] = a.nzval[t];
            k[(j, n + i)] = a.nzval[t];
        }
    }
    k
}

fn rhs(q: &[f64], b: &[f64]) -> DVector<f64> {
    DVector::from_iterator(
        q.len() + b.len(),
        q.iter().map(|v| -v).chain(b.iter().copied()),
    )
}

/// Solve with faer; return (x; z) and the info.
fn faer_solve(p: &Csc, a: &Csc, q: &[f64], b: &[f64]) -> (DVector<f64>, KktSolveInfo) {
    let mut kkt = FaerKkt::new(p.pattern(), a.pattern()).expect("new");
    kkt.factor(&p.nzval, &a.nzval).expect("factor");
    let (mut x, mut z) = (vec![0.0; p.n], vec![0.0; a.m]);
    let info = kkt.solve(q, b, &mut x, &mut z).expect("solve");
    let u = DVector::from_iterator(p.n + a.m, x.into_iter().chain(z));
    (u, info)
}

fn rel_residual(k: &DMatrix<f64>, u: &DVector<f64>, r: &DVector<f64>) -> f64 {
    (k * u - r).norm() / r.norm()
}

/// Faer against a dense LU of the same K, on problems of the real shape
/// and on singular-P variants.
#[test]
fn faer_kkt_matches_dense_solve() {
    let cases: [(&str, Shape, usize); 6] = [
        ("real (ε = 1e-8)", REAL, 5),
        (
            "singular P: no ε (rates unweighted)",
            Shape { reg: 0.0, ..REAL },
            5,
        ),
        ("singular P: rank-2 W2, no ε", Shape { reg: 0.0, ..REAL }, 2),
        (
            "singular P: W2 = 0, no ε",
            Shape {
                reg: 0.0,
                w2: 0.0,
                ..REAL
            },
            2,
        ),
        (
            "soft groups, l2 = 0, no ε",
            Shape {
                ns: 2,
                reg: 0.0,
                ..REAL
            },
            5,
        ),
        (
            "soft groups, l2 = 5",
            Shape {
                ns: 3,
                l2: 5.0,
                ..REAL
            },
            5,
        ),
    ];
    for (name, sh, rank) in cases {
        let (mut worst, mut worst_dense, mut worst_omega, mut steps) = (0.0f64, 0.0f64, 0.0f64, 0);
        for seed in 0..6 {
            let (p, a, q, b) = problem(seed, sh, rank);
            let k = dense_kkt(&p, &a);
            let r = rhs(&q, &b);
            let (u, info) = faer_solve(&p, &a, &q, &b);
            let u_dense = k.clone().lu().solve(&r).expect("dense K nonsingular");
            let res = rel_residual(&k, &u, &r);
            let res_dense = rel_residual(&k, &u_dense, &r);
            let diff = (&u - &u_dense).amax() / u_dense.amax();
            // 1e-12, or where the f64 round-off floor of this K is above
            // it (a dense partial-pivoting LU does no better), that floor
            assert!(
                res <= 1e-12f64.max(2.0 * res_dense),
                "{name}, seed {seed}: ‖Ku − r‖/‖r‖ = {res:e} (dense LU: {res_dense:e}), {info:?}"
            );
            // componentwise backward stable: a few ulps
            assert!(
                info.backward_error <= 1e-14,
                "{name}, seed {seed}: {info:?}"
            );
            assert!(
                diff <= 1e-8,
                "{name}, seed {seed}: ‖u − u_dense‖∞/‖u_dense‖∞ = {diff:e}"
            );
            worst = worst.max(res);
            worst_dense = worst_dense.max(res_dense);
            worst_omega = worst_omega.max(info.backward_error);
            steps = steps.max(info.refinement_steps);
        }
        println!(
            "{name}: max ‖Ku−r‖₂/‖r‖₂ faer {worst:.1e}, dense LU {worst_dense:.1e}; max ω {worst_omega:.1e}; max refinement steps {steps}"
        );
    }
}

/// One symbolic analysis, many numeric factorizations with new values.
#[test]
fn faer_kkt_refactors_with_the_same_pattern() {
    let (p0, a0, _, _) = problem(100, REAL, 5);
    let mut kkt = FaerKkt::new(p0.pattern(), a0.pattern()).unwrap();
    let (mut x, mut z) = (vec![0.0; p0.n], vec![0.0; a0.m]);
    for seed in 101..106 {
        let (p, a, q, b) = problem(seed, REAL, 5);
        assert_eq!(
            (p.colptr.clone(), a.rowval.clone()),
            (p0.colptr.clone(), a0.rowval.clone())
        );
        kkt.factor_csc(p.pattern(), &p.nzval, a.pattern(), &a.nzval)
            .unwrap();
        kkt.solve(&q, &b, &mut x, &mut z).unwrap();
        let u = DVector::from_iterator(p.n + a.m, x.iter().chain(&z).copied());
        let res = rel_residual(&dense_kkt(&p, &a), &u, &rhs(&q, &b));
        assert!(res <= 1e-12, "seed {seed}: {res:e}");
    }
    assert!(kkt.factor_nnz() >= kkt.kkt_nnz() - (p0.n + a0.m));
}

/// A singular K with a generic right-hand side is an error, not a step.
#[test]
fn faer_kkt_singular_is_an_error() {
    // P = 0: the torque directions of null(A) are free
    let sh = Shape {
        reg: 0.0,
        w1: 0.0,
        w2: 0.0,
        ..REAL
    };
    let (p, a, q, b) = problem(7, sh, 2);
    let mut kkt = FaerKkt::new(p.pattern(), a.pattern()).unwrap();
    let (mut x, mut z) = (vec![0.0; p.n], vec![0.0; a.m]);
    match kkt.factor(&p.nzval, &a.nzval) {
        // the pivots of K_δ grow like 1/δ until they overflow
        Err(KktError::ZeroPivot { .. }) => {}
        Ok(()) => match kkt.solve(&q, &b, &mut x, &mut z) {
            Err(KktError::Singular { backward_error }) => assert!(backward_error > 1e-12),
            other => panic!("P = 0 accepted: {other:?}"),
        },
        Err(e) => panic!("unexpected {e}"),
    }
    assert!(kkt.solve(&q, &b, &mut x, &mut z).is_err());
    // A rank deficient: a zero slack pin row with b ≠ 0
    let (p, mut a, q, mut b) = problem(8, Shape { ns: 1, ..REAL }, 5);
    let last = a.nzval.len() - 1;
    a.nzval[last] = 0.0;
    let mlast = b.len() - 1;
    b[mlast] = 1.0;
    let mut kkt = FaerKkt::new(p.pattern(), a.pattern()).unwrap();
    let (mut x, mut z) = (vec![0.0; p.n], vec![0.0; a.m]);
    match kkt.factor(&p.nzval, &a.nzval) {
        Err(KktError::ZeroPivot { .. }) => {}
        Ok(()) => assert!(matches!(
            kkt.solve(&q, &b, &mut x, &mut z),
            Err(KktError::Singular { .. })
        )),
        Err(e) => panic!("unexpected {e}"),
    }
}

/// Bad input is a typed error, never a panic.
#[test]
fn faer_kkt_rejects_bad_input() {
    let sh = Shape {
        np: 3,
        nc: 2,
        ..REAL
    };
    let (p, a, q, b) = problem(3, sh, 5);
    let (n, m) = (p.n, a.m);
    let new = |p: &Csc, a: &Csc| FaerKkt::new(p.pattern(), a.pattern()).map(|_| ());
    // shapes
    let mut bad = p.clone();
    bad.m += 1;
    assert!(matches!(
        new(&bad, &a),
        Err(KktError::DimensionMismatch { .. })
    ));
    let mut bad = a.clone();
    bad.n -= 1;
    assert!(matches!(
        new(&p, &bad),
        Err(KktError::DimensionMismatch { .. })
    ));
    let mut bad = a.clone();
    bad.colptr.pop();
    assert!(matches!(
        new(&p, &bad),
        Err(KktError::DimensionMismatch { .. })
    ));
    // patterns
    let mut bad = a.clone();
    bad.rowval[3] = m;
    assert!(matches!(
        new(&p, &bad),
        Err(KktError::InvalidPattern { .. })
    ));
    let mut bad = a.clone();
    bad.rowval.swap(0, 1);
    assert!(matches!(
        new(&p, &bad),
        Err(KktError::InvalidPattern { .. })
    ));
    let mut bad = p.clone();
    let t = bad.colptr[1];
    bad.rowval[t] = 4; // column 1 gets a row-4 entry: below the diagonal
    assert!(matches!(
        new(&bad, &a),
        Err(KktError::InvalidPattern { .. })
    ));
    let mut bad = p.clone();
    bad.colptr[2] = bad.colptr[3] + 1;
    assert!(matches!(
        new(&bad, &a),
        Err(KktError::InvalidPattern { .. })
    ));
    let mut bad = p.clone();
    *bad.colptr.last_mut().unwrap() += 1;
    assert!(matches!(
        new(&bad, &a),
        Err(KktError::InvalidPattern { .. })
    ));
    let bad_settings = KktSettings {
        static_reg: 0.0,
        ..KktSettings::default()
    };
    assert!(matches!(
        FaerKkt::with_settings(p.pattern(), a.pattern(), bad_settings),
        Err(KktError::InvalidSettings(_))
    ));

    let mut kkt = FaerKkt::new(p.pattern(), a.pattern()).unwrap();
    let (mut x, mut z) = (vec![0.0; n], vec![0.0; m]);
    assert_eq!(
        kkt.solve(&q, &b, &mut x, &mut z),
        Err(KktError::NotFactored)
    );
    // values
    assert!(matches!(
        kkt.factor(&p.nzval[1..], &a.nzval),
        Err(KktError::DimensionMismatch { .. })
    ));
    let mut pv = p.nzval.clone();
    pv[2] = f64::NAN;
    assert_eq!(
        kkt.factor(&pv, &a.nzval),
        Err(KktError::NonFinite {
            what: "P values",
            index: 2
        })
    );
    let mut av = a.nzval.clone();
    av[5] = f64::INFINITY;
    assert!(matches!(
        kkt.factor(&p.nzval, &av),
        Err(KktError::NonFinite { .. })
    ));
    let mut other = a.clone();
    other.rowval.swap(0, 1);
    assert_eq!(
        kkt.factor_csc(p.pattern(), &p.nzval, other.pattern(), &a.nzval),
        Err(KktError::PatternChanged { matrix: "A" })
    );
    assert_eq!(
        kkt.solve(&q, &b, &mut x, &mut z),
        Err(KktError::NotFactored)
    );
    kkt.factor(&p.nzval, &a.nzval).unwrap();
    let mut qq = q.clone();
    qq[0] = f64::NAN;
    assert!(matches!(
        kkt.solve(&qq, &b, &mut x, &mut z),
        Err(KktError::NonFinite { what: "q", .. })
    ));
    assert!(matches!(
        kkt.solve(&q, &b[1..], &mut x, &mut z),
        Err(KktError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        kkt.solve(&q, &b, &mut x[1..], &mut z),
        Err(KktError::DimensionMismatch { .. })
    ));
    // overflowing values: finite in, non-finite inside
    let big: Vec<f64> = a.nzval.iter().map(|v| v * 1e300).collect();
    match kkt.factor(&p.nzval, &big) {
        Ok(()) => assert!(kkt.solve(&q, &b, &mut x, &mut z).is_err()),
        Err(e) => assert!(matches!(e, KktError::ZeroPivot { .. }), "{e}"),
    }
    // and the solver recovers with good values
    kkt.factor(&p.nzval, &a.nzval).unwrap();
    kkt.solve(&q, &b, &mut x, &mut z).unwrap();
}
