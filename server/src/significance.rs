//! Rank significance (SPEC 3.9): the two-sided Wilcoxon signed-rank test between the entries
//! of a table, and each entry's rank bound ("Rank (UB)", after Chatbot Arena): 1 + how many
//! entries are significantly better on a metric.
//!
//! The p-value is exact when n <= 50 and no |d_i| are tied (the distribution of the sum of a
//! uniformly random subset of {1..n}, counted once per n and kept), and the normal
//! approximation without continuity correction otherwise, with the tie correction of the
//! variance: `scipy.stats.wilcoxon(d, method="exact")` and `method="asymptotic"` (zeros
//! dropped first, as SPEC 3.9 says). No correction for multiple comparisons.
//!
//! SPEC 3.9 says that with fewer than 6 non-zero differences no p is below 0.05. That holds
//! for the exact test; with tied |d_i| the normal approximation it prescribes can go below
//! (five equal differences: p = 0.025). The formula is followed as written (the p-values
//! equal scipy's); the "fewer than 6" remark is shown as the rule of thumb it is.

use std::sync::OnceLock;

/// Largest n with an exact p-value.
pub const EXACT_MAX: usize = 50;

/// For each n <= [`EXACT_MAX`], how many subsets of {1..n} sum to each s, cumulated:
/// `cumulative[n][s]` = #{subsets with sum <= s}. Counts are below 2^50, exact in f64.
fn cumulative() -> &'static [Vec<f64>] {
    static TABLES: OnceLock<Vec<Vec<f64>>> = OnceLock::new();
    TABLES.get_or_init(|| {
        let mut tables = Vec::with_capacity(EXACT_MAX + 1);
        let mut counts = vec![1.0_f64]; // n = 0: the empty subset, sum 0
        tables.push(counts.clone());
        for n in 1..=EXACT_MAX {
            let mut next = vec![0.0; counts.len() + n];
            for (s, c) in counts.iter().enumerate() {
                next[s] += c;
                next[s + n] += c;
            }
            counts = next;
            let mut acc = 0.0;
            tables.push(
                counts
                    .iter()
                    .map(|c| {
                        acc += c;
                        acc
                    })
                    .collect(),
            );
        }
        tables
    })
}

/// The two-sided Wilcoxon signed-rank p-value of the paired differences `d` (SPEC 3.9): 1
/// when no difference is non-zero.
pub fn wilcoxon_p(d: &[f64]) -> f64 {
    let mut scratch: Vec<u64> = d.iter().filter_map(|x| key(*x)).collect();
    p_of(&mut scratch)
}

/// A non-zero difference as one sortable number: the bits of |d| (a positive finite float
/// orders as its bits do) shifted left, its sign in the lowest bit. `None` for 0.
fn key(d: f64) -> Option<u64> {
    (d != 0.0).then(|| (d.abs().to_bits() << 1) | u64::from(d > 0.0))
}

/// [`wilcoxon_p`] of the non-zero differences given as [`key`]s, in any order (sorted here,
/// in place): the tables' inner loop, without an allocation per pair.
fn p_of(a: &mut [u64]) -> f64 {
    let n = a.len();
    if n == 0 {
        return 1.0;
    }
    a.sort_unstable();
    // Average ranks over groups of equal |d|; T = the sum of the positive ones' ranks.
    let (mut t, mut tie_term, mut tied) = (0.0_f64, 0.0_f64, false);
    let mut i = 0;
    while i < n {
        let mut j = i + 1;
        while j < n && a[j] >> 1 == a[i] >> 1 {
            j += 1;
        }
        let len = (j - i) as f64;
        let rank = (i + j + 1) as f64 / 2.0; // (i+1 + j) / 2
        if j - i > 1 {
            tied = true;
            tie_term += len * len * len - len;
        }
        t += a[i..j].iter().filter(|x| *x & 1 == 1).count() as f64 * rank;
        i = j;
    }
    let nf = n as f64;
    if n <= EXACT_MAX && !tied {
        let table = &cumulative()[n];
        let total = table[table.len() - 1];
        // T is an integer here; P(S <= T) and P(S >= T) = 1 - P(S <= T - 1).
        let t = t as usize;
        let below = table[t] / total;
        let above = 1.0 - if t == 0 { 0.0 } else { table[t - 1] / total };
        return (2.0 * below.min(above)).min(1.0);
    }
    let mean = nf * (nf + 1.0) / 4.0;
    let var = nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - tie_term / 48.0;
    if var <= 0.0 {
        return 1.0;
    }
    let z = (t - mean) / var.sqrt();
    // 2 (1 - Phi(|z|)) = erfc(|z| / sqrt 2), without the cancellation of 1 - Phi.
    libm::erfc(z.abs() / std::f64::consts::SQRT_2).min(1.0)
}

/// The p-value of two entries' values over the sequences where both have one (1 for none).
pub fn paired_p(a: &[Option<f64>], b: &[Option<f64>]) -> f64 {
    let d: Vec<f64> = a
        .iter()
        .zip(b)
        .filter_map(|(x, y)| Some((*x)? - (*y)?))
        .collect();
    wilcoxon_p(&d)
}

/// Which way a metric is better.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Better {
    /// ATE: lower is better.
    Lower,
    /// R_p: higher is better.
    Higher,
}

/// The rank bound of each entry on one metric: 1 + the number of entries significantly
/// better (p < `alpha` and a better mean over the paired values). `values[e][i]` is entry e's
/// value on sequence i, `None` where it has none: a pair is compared over the sequences where
/// both have a value (for R_p the caller gives 0 for a missing or failed sequence, SPEC 3.7).
pub fn rank_bounds(values: &[Vec<Option<f64>>], better: Better, alpha: f64) -> Vec<usize> {
    let mut ub = vec![1; values.len()];
    let mut d: Vec<u64> = Vec::new();
    for a in 0..values.len() {
        for b in a + 1..values.len() {
            d.clear();
            let (mut sum_a, mut sum_b, mut pairs) = (0.0, 0.0, 0usize);
            for (x, y) in values[a].iter().zip(&values[b]) {
                if let (Some(x), Some(y)) = (x, y) {
                    d.extend(key(x - y));
                    sum_a += x;
                    sum_b += y;
                    pairs += 1;
                }
            }
            // Equal counts: comparing sums is comparing means.
            let a_better = match better {
                Better::Lower => sum_a < sum_b,
                Better::Higher => sum_a > sum_b,
            };
            if pairs == 0 || sum_a == sum_b || p_of(&mut d) >= alpha {
                continue;
            }
            if a_better {
                ub[b] += 1;
            } else {
                ub[a] += 1;
            }
        }
    }
    ub
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SPEC 3.9's exact p by enumerating every sign assignment (2^n), the reference for the
    /// counted table.
    fn brute_force_p(d: &[f64]) -> f64 {
        let mut a: Vec<f64> = d.iter().filter(|x| **x != 0.0).copied().collect();
        a.sort_by(|x, y| x.abs().total_cmp(&y.abs()));
        let n = a.len();
        let t: usize = a
            .iter()
            .enumerate()
            .filter(|(_, x)| **x > 0.0)
            .map(|(i, _)| i + 1)
            .sum();
        let (mut le, mut ge) = (0u64, 0u64);
        for mask in 0u64..(1 << n) {
            let s: usize = (0..n).filter(|i| mask >> i & 1 == 1).map(|i| i + 1).sum();
            le += u64::from(s <= t);
            ge += u64::from(s >= t);
        }
        let total = (1u64 << n) as f64;
        (2.0 * (le as f64 / total).min(ge as f64 / total)).min(1.0)
    }

    #[test]
    fn the_exact_p_equals_the_enumeration_of_every_sign_assignment() {
        let cases: [&[f64]; 6] = [
            &[0.1, -0.2, 0.3, 0.4, 0.5, 0.6, -0.7],
            &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            &[
                -1.5, 2.5, -3.5, 0.0, 4.5, 5.5, 6.5, -7.5, 8.5, 9.5, 10.5, 11.5, 12.5,
            ],
            &[0.25],
            &[3.0, -1.0, 2.0],
            &[
                0.011, 0.012, -0.013, 0.014, 0.015, 0.016, 0.017, 0.018, -0.019, 0.02, 0.021,
                0.022, 0.023, 0.024, 0.025, 0.026,
            ],
        ];
        for d in cases {
            let (p, reference) = (wilcoxon_p(d), brute_force_p(d));
            assert!(
                (p - reference).abs() <= 1e-15 * reference.max(1e-300),
                "{d:?}: {p} vs {reference}"
            );
        }
    }

    /// Values of scipy 1.17.1, `scipy.stats.wilcoxon(d, method=...).pvalue` (zeros dropped
    /// first), printed with repr: exact without ties, asymptotic with ties or n > 50.
    #[test]
    fn p_values_equal_scipy_exact_and_asymptotic() {
        let twenty: Vec<f64> = (1..=60)
            .map(|i| f64::from(i) * if i % 3 == 0 { -1.0 } else { 1.0 })
            .collect();
        let cases: Vec<(Vec<f64>, f64)> = vec![
            (vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0], 0.03125),
            (vec![1.0, 2.0, 3.0, 4.0, 5.0], 0.0625),
            (vec![0.1, -0.2, 0.3, 0.4, 0.5, 0.6, -0.7], SCIPY_EXACT_7),
            (vec![1.0, 1.0, 2.0, -2.0, 3.0, 4.0, 5.0, 6.0], SCIPY_TIES_8),
            (twenty, SCIPY_ASYMPTOTIC_60),
            // A zero is dropped: scipy's exact p of the seven others.
            (
                vec![0.0, 1.5, -2.5, 3.5, 4.5, 5.5, 6.5, 7.5],
                SCIPY_ZERO_DROPPED,
            ),
        ];
        for (d, scipy) in cases {
            let p = wilcoxon_p(&d);
            assert!(
                (p - scipy).abs() <= 1e-12 * scipy,
                "{d:?}: {p} vs scipy {scipy}"
            );
        }
    }

    const SCIPY_EXACT_7: f64 = 0.46875;
    const SCIPY_TIES_8: f64 = 0.04181054297657881;
    const SCIPY_ASYMPTOTIC_60: f64 = 0.03590012321587811;
    const SCIPY_ZERO_DROPPED: f64 = 0.046875;

    #[test]
    fn no_difference_or_too_few_is_never_significant() {
        assert_eq!(wilcoxon_p(&[]), 1.0);
        assert_eq!(wilcoxon_p(&[0.0, 0.0, 0.0]), 1.0);
        // Five differences all of one sign: the smallest two-sided p is 2/32.
        assert!(wilcoxon_p(&[1.0, 2.0, 3.0, 4.0, 5.0]) >= 0.05);
    }

    #[test]
    fn rank_bounds_count_the_entries_significantly_better() {
        // Six sequences. A beats B and C on every one (six distinct differences: exact, p =
        // 2/64); B and C trade places by the same amount (p = 1).
        let a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let b = [11.0, 23.0, 15.0, 27.0, 19.0, 31.0];
        let c = [23.0, 11.0, 27.0, 15.0, 31.0, 19.0];
        let table: Vec<Vec<Option<f64>>> = [a, b, c]
            .iter()
            .map(|v| v.iter().copied().map(Some).collect())
            .collect();
        assert_eq!(rank_bounds(&table, Better::Lower, 0.05), vec![1, 2, 2]);
        // Higher is better: the same differences turned around.
        assert_eq!(rank_bounds(&table, Better::Higher, 0.05), vec![3, 1, 1]);
        // Off (alpha 0): nothing is significant.
        assert_eq!(rank_bounds(&table, Better::Lower, 0.0), vec![1, 1, 1]);
        // A missing sequence leaves five distinct differences: exact, never below 0.05.
        let mut short = table.clone();
        short[0][5] = None;
        assert_eq!(rank_bounds(&short, Better::Lower, 0.05), vec![1, 1, 1]);
        // The same table, the same answer: deterministic.
        assert_eq!(
            rank_bounds(&table, Better::Lower, 0.05),
            rank_bounds(&table, Better::Lower, 0.05)
        );
    }
}
