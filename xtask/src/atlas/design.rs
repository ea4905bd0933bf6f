//! Designs of an atlas: the points in the unit cube `[0, 1)^d` of a seeded
//! Latin hypercube or a (digitally shifted) Sobol sequence, and the full
//! grid of listed values.
//!
//! Latin hypercube of `n` points: in each dimension the strata
//! `[k/n, (k+1)/n)` are a random permutation over the points, and the point
//! sits uniformly inside its stratum, so each one-dimensional projection hits
//! every stratum exactly once. Sobol: the Gray-code construction
//! `x_{i+1} = x_i ⊕ v_{c(i)}` with the direction numbers `v` of Joe and Kuo
//! (new-joe-kuo-6.21201, the first ten dimensions), XOR-shifted by a seeded
//! random word per dimension (a digital shift keeps the net property: every
//! aligned dyadic interval of length 2^-k in one dimension holds exactly one
//! of the first 2^k points).

/// SplitMix64: a small, seeded, portable generator (the same stream on every
/// machine).
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1) with 53 bits.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform integer in 0..n (n > 0), by rejection (no modulo bias).
    pub fn below(&mut self, n: u64) -> u64 {
        let zone = u64::MAX - u64::MAX % n;
        loop {
            let r = self.next_u64();
            if r < zone {
                return r % n;
            }
        }
    }
}

/// `n` points of a seeded Latin hypercube in `d` dimensions.
pub fn latin_hypercube(n: usize, d: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64::new(seed);
    let mut pts = vec![vec![0.0; d]; n];
    for j in 0..d {
        let mut perm: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            perm.swap(i, rng.below(i as u64 + 1) as usize);
        }
        for (i, p) in pts.iter_mut().enumerate() {
            p[j] = (perm[i] as f64 + rng.unit()) / n as f64;
        }
    }
    pts
}

/// Most Sobol dimensions (the direction numbers below).
pub const SOBOL_MAX_DIM: usize = 10;

/// (s, a, m_1..m_s) of dimensions 2..=10 (Joe & Kuo, new-joe-kuo-6.21201).
const JOE_KUO: [(u32, u32, &[u32]); SOBOL_MAX_DIM - 1] = [
    (1, 0, &[1]),
    (2, 1, &[1, 3]),
    (3, 1, &[1, 3, 1]),
    (3, 2, &[1, 1, 1]),
    (4, 1, &[1, 1, 3, 3]),
    (4, 4, &[1, 3, 5, 13]),
    (5, 2, &[1, 1, 5, 5, 17]),
    (5, 4, &[1, 1, 5, 5, 5]),
    (5, 7, &[1, 1, 7, 11, 19]),
];

const BITS: u32 = 32;

/// Direction numbers v_1..v_32 (as 32-bit fractions) of dimension `j` (0-based).
fn directions(j: usize) -> [u32; BITS as usize] {
    let mut v = [0u32; BITS as usize];
    if j == 0 {
        for (k, vk) in v.iter_mut().enumerate() {
            *vk = 1 << (BITS - 1 - k as u32);
        }
        return v;
    }
    let (s, a, m) = JOE_KUO[j - 1];
    let s = s as usize;
    for k in 0..s.min(BITS as usize) {
        v[k] = m[k] << (BITS - 1 - k as u32);
    }
    for k in s..BITS as usize {
        let mut x = v[k - s] ^ (v[k - s] >> s);
        for i in 1..s {
            if (a >> (s - 1 - i)) & 1 == 1 {
                x ^= v[k - i];
            }
        }
        v[k] = x;
    }
    v
}

/// The first `n` points of a digitally shifted Sobol sequence in `d <=`
/// [`SOBOL_MAX_DIM`] dimensions (`seed` 0: no shift, the plain sequence
/// starting at the origin).
pub fn sobol(n: usize, d: usize, seed: u64) -> Vec<Vec<f64>> {
    assert!(
        d <= SOBOL_MAX_DIM,
        "sobol: at most {SOBOL_MAX_DIM} dimensions"
    );
    let dirs: Vec<[u32; BITS as usize]> = (0..d).map(directions).collect();
    let mut rng = SplitMix64::new(seed);
    let shift: Vec<u32> = (0..d)
        .map(|_| {
            if seed == 0 {
                0
            } else {
                (rng.next_u64() >> 32) as u32
            }
        })
        .collect();
    let mut x = vec![0u32; d];
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        out.push(
            x.iter()
                .zip(&shift)
                .map(|(&xi, &s)| f64::from(xi ^ s) / 4_294_967_296.0)
                .collect(),
        );
        // Gray code: flip the direction of the lowest zero bit of i
        let c = (!i).trailing_zeros() as usize;
        if c < BITS as usize {
            for (xj, dj) in x.iter_mut().zip(&dirs) {
                *xj ^= dj[c];
            }
        }
    }
    out
}

/// Every combination of the listed values (the last axis varies fastest).
pub fn grid(values: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut out = vec![Vec::new()];
    for vals in values {
        out = out
            .into_iter()
            .flat_map(|p| {
                vals.iter().map(move |&v| {
                    let mut q = p.clone();
                    q.push(v);
                    q
                })
            })
            .collect();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Each 1-D projection has one point in each of `bins` equal strata.
    fn stratified(pts: &[Vec<f64>], j: usize, bins: usize) -> bool {
        let mut seen = vec![0usize; bins];
        for p in pts {
            if !(0.0..1.0).contains(&p[j]) {
                return false;
            }
            seen[(p[j] * bins as f64) as usize] += 1;
        }
        seen.iter().all(|&c| c == 1)
    }

    #[test]
    fn sobol_starts_like_the_published_sequence() {
        let p = sobol(4, 2, 0);
        assert_eq!(
            p,
            vec![
                vec![0.0, 0.0],
                vec![0.5, 0.5],
                vec![0.75, 0.25],
                vec![0.25, 0.75]
            ]
        );
        // dimension 3 (s = 2, a = 1, m = 1, 3): 0, .5, .25, .75, then .375 .875 ...
        let p = sobol(6, 3, 0);
        let third: Vec<f64> = p.iter().map(|x| x[2]).collect();
        assert_eq!(third, [0.0, 0.5, 0.25, 0.75, 0.625, 0.125]);
    }

    proptest! {
        #[test]
        fn latin_hypercube_hits_every_stratum_once(n in 1usize..60, d in 1usize..6, seed in any::<u64>()) {
            let p = latin_hypercube(n, d, seed);
            prop_assert_eq!(p.len(), n);
            for j in 0..d {
                prop_assert!(stratified(&p, j, n));
            }
            prop_assert_eq!(p, latin_hypercube(n, d, seed));
        }

        #[test]
        fn sobol_prefixes_of_two_to_the_k_are_stratified(k in 0u32..9, d in 1usize..=SOBOL_MAX_DIM, seed in any::<u64>()) {
            let n = 1usize << k;
            let p = sobol(n, d, seed);
            for j in 0..d {
                prop_assert!(stratified(&p, j, n), "dim {} of {} points", j, n);
            }
        }

        #[test]
        fn grid_is_the_full_product_in_order(a in prop::collection::vec(-5.0f64..5.0, 1..5), b in prop::collection::vec(-5.0f64..5.0, 1..5)) {
            let g = grid(&[a.clone(), b.clone()]);
            prop_assert_eq!(g.len(), a.len() * b.len());
            for (i, p) in g.iter().enumerate() {
                prop_assert_eq!(p, &vec![a[i / b.len()], b[i % b.len()]]);
            }
        }
    }
}
