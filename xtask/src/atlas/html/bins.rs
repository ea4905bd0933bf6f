//! The bins of an axis (by value, by range, or one per literal of a
//! categorical axis), their labels, and the Wilson interval of a rate.

use super::super::spec::Resolved;
use super::super::table::Row;

/// Wilson score interval of k successes in n at 95 %.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (n, p, z) = (n as f64, k as f64 / n as f64, 1.96f64);
    let d = 1.0 + z * z / n;
    let c = (p + z * z / (2.0 * n)) / d;
    let h = z / d * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    ((c - h).max(0.0), (c + h).min(1.0))
}

/// Bins of one axis.
pub(in crate::atlas) struct Bins {
    /// Representative value (the value, or the bin centre; a categorical
    /// axis's literal index).
    pub(in crate::atlas) centres: Vec<f64>,
    /// Bin edges when binned by range.
    edges: Option<(f64, f64)>,
    /// The literals of a categorical axis (one bin each, in spec order).
    labels: Option<Vec<String>>,
}

impl Bins {
    pub(in crate::atlas) fn new(values: impl Iterator<Item = f64>) -> Self {
        let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        if v.len() <= 12 {
            return Self {
                centres: v,
                edges: None,
                labels: None,
            };
        }
        let (lo, hi) = (v[0], v[v.len() - 1]);
        let w = (hi - lo) / 8.0;
        Self {
            centres: (0..8).map(|i| lo + w * (i as f64 + 0.5)).collect(),
            edges: Some((lo, hi)),
            labels: None,
        }
    }

    /// The bins of axis `i` over these rows: one per literal of a
    /// categorical axis (every literal, whether or not a row has it),
    /// otherwise [`Bins::new`] of the values.
    pub(in crate::atlas) fn of_axis(res: &Resolved, rows: &[&Row], i: usize) -> Self {
        match res.categorical(i) {
            Some(l) => Self {
                centres: (0..l.len()).map(|k| k as f64).collect(),
                edges: None,
                labels: Some(l.to_vec()),
            },
            None => Self::new(rows.iter().map(|r| r.values[i])),
        }
    }

    /// One unlabelled bin at 0 (the y of a one-row map).
    pub(in crate::atlas) fn single() -> Self {
        Self {
            centres: vec![0.0],
            edges: None,
            labels: Some(vec![String::new()]),
        }
    }

    /// The literals of a categorical axis.
    pub(in crate::atlas) fn labels(&self) -> Option<&[String]> {
        self.labels.as_deref()
    }
    pub(in crate::atlas) fn index(&self, x: f64) -> Option<usize> {
        match self.edges {
            None => self.centres.iter().position(|&c| c == x),
            Some((lo, hi)) => {
                let i = ((x - lo) / (hi - lo) * 8.0).floor();
                (i.is_finite()).then_some((i.max(0.0) as usize).min(7))
            }
        }
    }
    pub(in crate::atlas) fn label(&self, i: usize) -> String {
        match &self.labels {
            Some(l) => l[i].clone(),
            None => short(self.centres[i]),
        }
    }
}

pub(in crate::atlas) fn short(x: f64) -> String {
    let a = x.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        format!("{x:.2e}")
    } else {
        let s = format!("{x:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".into()
        } else {
            s.to_string()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_the_formula_at_known_points() {
        // 0 of 10: [0, 0.2775]; 10 of 10: [0.7225, 1]; 5 of 10: [0.2366, 0.7634]
        let (lo, hi) = wilson(0, 10);
        assert!(lo == 0.0 && (hi - 0.2775).abs() < 1e-4, "{hi}");
        let (lo, hi) = wilson(10, 10);
        assert!(
            (lo - 0.7225).abs() < 1e-4 && (hi - 1.0).abs() < 1e-12,
            "{lo}"
        );
        let (lo, hi) = wilson(5, 10);
        assert!(
            (lo - 0.2366).abs() < 1e-4 && (hi - 0.7634).abs() < 1e-4,
            "{lo} {hi}"
        );
        assert_eq!(wilson(0, 0), (0.0, 1.0));
    }

    #[test]
    fn bins_keep_few_values_and_range_many() {
        let b = Bins::new([3.0, 1.0, 2.0, 1.0].into_iter());
        assert_eq!(b.centres, [1.0, 2.0, 3.0]);
        assert_eq!(b.index(2.0), Some(1));
        assert_eq!(b.index(2.5), None);
        let b = Bins::new((0..100).map(|i| i as f64));
        assert_eq!(b.centres.len(), 8);
        assert_eq!(b.index(0.0), Some(0));
        assert_eq!(b.index(99.0), Some(7));
        assert_eq!(b.index(50.0), Some(4));
    }
}
