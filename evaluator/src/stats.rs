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

fn pairwise_sum_by(a: &[f64], f: impl Fn(f64) -> f64) -> f64 {
    let [sum] = pairwise_at(0, a.len(), &|i| [f(a[i])]);
    sum
}

impl Stats {
    /// Computes the statistics of `errors`, reordering the slice (for the median).
    ///
    /// # Panics
    /// On an empty slice: callers have at least 2 values by construction.
    pub fn of(errors: &mut [f64]) -> Self {
        assert!(!errors.is_empty(), "statistics need at least one value");
        let n = errors.len() as f64;
        // The sum and the sum of squares in one pass (each added as `pairwise_sum` would).
        let [sum, sse] = pairwise_at(0, errors.len(), &|i| [errors[i], errors[i] * errors[i]]);
        let mean = sum / n;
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

/// numpy's pairwise summation of `f(lo..lo + n)`, `K` sums at once (each as [`pairwise_sum`]
/// would add it).
fn pairwise_at<const K: usize>(lo: usize, n: usize, f: &impl Fn(usize) -> [f64; K]) -> [f64; K] {
    let mut res = [0.0; K];
    if n < 8 {
        for i in lo..lo + n {
            let v = f(i);
            for k in 0..K {
                res[k] += v[k];
            }
        }
    } else if n <= 128 {
        let mut r = [[0.0; K]; 8];
        for (j, slot) in r.iter_mut().enumerate() {
            *slot = f(lo + j);
        }
        let blocks = n - n % 8;
        let mut i = 8;
        while i < blocks {
            for (j, slot) in r.iter_mut().enumerate() {
                let v = f(lo + i + j);
                for k in 0..K {
                    slot[k] += v[k];
                }
            }
            i += 8;
        }
        for k in 0..K {
            res[k] = ((r[0][k] + r[1][k]) + (r[2][k] + r[3][k]))
                + ((r[4][k] + r[5][k]) + (r[6][k] + r[7][k]));
        }
        for i in lo + blocks..lo + n {
            let v = f(i);
            for k in 0..K {
                res[k] += v[k];
            }
        }
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        let (a, b) = (pairwise_at(lo, n2, f), pairwise_at(lo + n2, n - n2, f));
        for k in 0..K {
            res[k] = a[k] + b[k];
        }
    }
    res
}

/// The value of rank `upper` of `a` (an odd count), or the mean of ranks `upper - 1` and
/// `upper` (an even count: the largest value below rank `upper` is the one of rank
/// `upper - 1`).
fn median_of_ranks(a: &mut [f64], upper: usize, odd: bool) -> f64 {
    let (_, u, _) = a.select_nth_unstable_by(upper, f64::total_cmp);
    let u = *u;
    if odd {
        return u;
    }
    let l = a[..upper].iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (l + u) / 2.0
}

/// The median of `a` as numpy computes it (the mean of the two middle values for an even
/// count), reordering `a`.
///
/// # Panics
/// When `a` is empty.
pub fn median(a: &mut [f64]) -> f64 {
    let n = a.len();
    median_of_ranks(a, n / 2, n % 2 == 1)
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
