//! Summary statistics of an error vector, as evo's `get_all_statistics` computes them with
//! numpy: sums are pairwise (numpy's `add.reduce`), `std` is the population deviation, and the
//! median of an even count is the mean of the two middle values.

use serde::{Deserialize, Serialize};

/// Statistics of one error vector (units of the errors: metres or degrees).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub rmse: f64,
    pub mean: f64,
    pub median: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
    pub sse: f64,
}

/// numpy's pairwise summation (8 partial sums in blocks of up to 128 values, halves above).
pub fn pairwise_sum(a: &[f64]) -> f64 {
    pairwise_sum_by(a, |x| x)
}

fn pairwise_sum_by(a: &[f64], f: impl Fn(f64) -> f64 + Copy) -> f64 {
    let n = a.len();
    if n < 8 {
        let mut res = 0.0;
        for &x in a {
            res += f(x);
        }
        res
    } else if n <= 128 {
        let mut r = [0.0; 8];
        for (j, slot) in r.iter_mut().enumerate() {
            *slot = f(a[j]);
        }
        let blocks = n - n % 8;
        let mut i = 8;
        while i < blocks {
            for (j, slot) in r.iter_mut().enumerate() {
                *slot += f(a[i + j]);
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for &x in &a[blocks..] {
            res += f(x);
        }
        res
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        pairwise_sum_by(&a[..n2], f) + pairwise_sum_by(&a[n2..], f)
    }
}

impl Stats {
    /// Computes the statistics of `errors`, reordering the slice (for the median).
    ///
    /// # Panics
    /// On an empty slice: callers have at least 2 values by construction.
    pub fn of(errors: &mut [f64]) -> Self {
        assert!(!errors.is_empty(), "statistics need at least one value");
        let n = errors.len() as f64;
        let sum = pairwise_sum(errors);
        let mean = sum / n;
        let sse = pairwise_sum_by(errors, |x| x * x);
        let rmse = (sse / n).sqrt();
        let var = pairwise_sum_by(errors, |x| (x - mean) * (x - mean)) / n;
        let (mut min, mut max) = (f64::INFINITY, f64::NEG_INFINITY);
        for &x in errors.iter() {
            min = min.min(x);
            max = max.max(x);
        }
        let median = median(errors);
        Self {
            rmse,
            mean,
            median,
            std: var.sqrt(),
            min,
            max,
            sse,
        }
    }
}

fn median(a: &mut [f64]) -> f64 {
    let n = a.len();
    let mid = n / 2;
    let (_, upper, _) = a.select_nth_unstable_by(mid, f64::total_cmp);
    let upper = *upper;
    if n % 2 == 1 {
        upper
    } else {
        let lower = a[..mid].iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lower + upper) / 2.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_of_a_small_vector_are_the_textbook_ones() {
        let mut e = [3.0, 1.0, 4.0, 1.0];
        let s = Stats::of(&mut e);
        assert_eq!(s.mean, 2.25);
        assert_eq!(s.median, 2.0);
        assert_eq!(s.min, 1.0);
        assert_eq!(s.max, 4.0);
        assert_eq!(s.sse, 27.0);
        assert_eq!(s.rmse, (27.0f64 / 4.0).sqrt());
        assert_eq!(
            s.std,
            ((0.75f64 * 0.75 + 1.25 * 1.25 * 2.0 + 1.75 * 1.75) / 4.0).sqrt()
        );
        let mut odd = [5.0, 1.0, 3.0];
        assert_eq!(Stats::of(&mut odd).median, 3.0);
    }

    #[test]
    fn pairwise_sum_is_exact_on_integers_of_any_length() {
        for n in [0usize, 1, 7, 8, 9, 127, 128, 129, 1000, 4099] {
            let v: Vec<f64> = (0..n).map(|i| i as f64).collect();
            assert_eq!(
                pairwise_sum(&v),
                (n * n.saturating_sub(1) / 2) as f64,
                "n = {n}"
            );
        }
    }
}
