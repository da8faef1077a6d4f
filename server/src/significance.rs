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
    let mut diffs = Differences::default();
    d.iter().for_each(|x| diffs.push(*x));
    diffs.p()
}

/// Most differences counted without a sort (the rank of each |d| by comparing it with every
/// other: n^2 comparisons that the compiler turns into vector instructions, several times
/// faster than a sort of 20 numbers); longer lists are sorted.
const COUNTED_MAX: usize = 64;

/// The non-zero differences of one pair, as |d| and whether d > 0, in a buffer reused from
/// pair to pair (no allocation in the tables' inner loop).
#[derive(Default)]
struct Differences {
    magnitude: Vec<f64>,
    positive: Vec<bool>,
}

impl Differences {
    fn clear(&mut self) {
        self.magnitude.clear();
        self.positive.clear();
    }

    /// Adds one difference; zeros are dropped (SPEC 3.9).
    fn push(&mut self, d: f64) {
        if d != 0.0 {
            self.magnitude.push(d.abs());
            self.positive.push(d > 0.0);
        }
    }

    /// T (twice it, an integer), whether any |d| are tied, and the tie term
    /// sum over groups (t^3 - t) = sum over differences (t_i^2 - 1), t_i the size of the group
    /// of difference i: by counting for each difference the smaller and the equal ones.
    fn counted(&self) -> (u64, bool, u64) {
        let m = &self.magnitude;
        let (mut t2, mut tied, mut tie_term) = (0u64, false, 0u64);
        for (i, &mi) in m.iter().enumerate() {
            let (mut less, mut equal) = (0u64, 0u64);
            for &mj in m {
                less += u64::from(mj < mi);
                equal += u64::from(mj == mi);
            }
            // Average rank of the group: less + (equal + 1) / 2.
            if self.positive[i] {
                t2 += 2 * less + equal + 1;
            }
            tied |= equal > 1;
            tie_term += equal * equal - 1;
        }
        (t2, tied, tie_term)
    }

    /// The same three by sorting, for long lists.
    fn sorted(&self) -> (u64, bool, u64) {
        let mut order: Vec<(f64, bool)> = self
            .magnitude
            .iter()
            .copied()
            .zip(self.positive.iter().copied())
            .collect();
        order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        let (mut t2, mut tied, mut tie_term) = (0u64, false, 0u64);
        let mut i = 0;
        while i < order.len() {
            let mut j = i + 1;
            while j < order.len() && order[j].0 == order[i].0 {
                j += 1;
            }
            let len = (j - i) as u64;
            tied |= len > 1;
            tie_term += len * len * len - len;
            // Twice the average rank (i+1 + j) / 2.
            let positives = order[i..j].iter().filter(|x| x.1).count() as u64;
            t2 += positives * (i + 1 + j) as u64;
            i = j;
        }
        (t2, tied, tie_term)
    }

    fn p(&self) -> f64 {
        let n = self.magnitude.len();
        if n == 0 {
            return 1.0;
        }
        let (t2, tied, tie_term) = if n <= COUNTED_MAX {
            self.counted()
        } else {
            self.sorted()
        };
        if n <= EXACT_MAX && !tied {
            let table = &cumulative()[n];
            let total = table[table.len() - 1];
            // T is an integer here; P(S <= T) and P(S >= T) = 1 - P(S <= T - 1).
            let t = (t2 / 2) as usize;
            let below = table[t] / total;
            let above = 1.0 - if t == 0 { 0.0 } else { table[t - 1] / total };
            return (2.0 * below.min(above)).min(1.0);
        }
        let nf = n as f64;
        let mean = nf * (nf + 1.0) / 4.0;
        let var = nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - tie_term as f64 / 48.0;
        if var <= 0.0 {
            return 1.0;
        }
        let z = (t2 as f64 / 2.0 - mean) / var.sqrt();
        // 2 (1 - Phi(|z|)) = erfc(|z| / sqrt 2), without the cancellation of 1 - Phi.
        libm::erfc(z.abs() / std::f64::consts::SQRT_2).min(1.0)
    }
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

/// What the test says of one pair of entries on one metric.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// The two-sided p-value over the paired sequences (1 for none).
    pub p: f64,
    /// How many sequences were paired (both entries have a value).
    pub paired: usize,
    /// Whether the first entry's mean of the paired values is the better one: `None` when the
    /// means are equal or nothing is paired.
    pub first_better: Option<bool>,
}

impl Outcome {
    /// The better entry is significantly so at level `alpha` (0: never).
    pub fn significant(&self, alpha: f64) -> bool {
        self.first_better.is_some() && self.p < alpha
    }
}

/// [`Outcome`] of `a` against `b` (values per sequence, `None` where an entry has none), in
/// the buffer `d`.
fn outcome(a: &[Option<f64>], b: &[Option<f64>], better: Better, d: &mut Differences) -> Outcome {
    d.clear();
    let (mut sum_a, mut sum_b, mut paired) = (0.0, 0.0, 0usize);
    for (x, y) in a.iter().zip(b) {
        if let (Some(x), Some(y)) = (x, y) {
            d.push(x - y);
            sum_a += x;
            sum_b += y;
            paired += 1;
        }
    }
    // Equal counts: comparing sums is comparing means.
    let first_better = (paired > 0 && sum_a != sum_b).then_some(match better {
        Better::Lower => sum_a < sum_b,
        Better::Higher => sum_a > sum_b,
    });
    Outcome {
        p: d.p(),
        paired,
        first_better,
    }
}

/// [`Outcome`] of entry `a` against entry `b` on one metric.
pub fn pair(a: &[Option<f64>], b: &[Option<f64>], better: Better) -> Outcome {
    outcome(a, b, better, &mut Differences::default())
}

/// The rank bound of each entry on one metric: 1 + the number of entries significantly
/// better (p < `alpha` and a better mean over the paired values). `values[e][i]` is entry e's
/// value on sequence i, `None` where it has none: a pair is compared over the sequences where
/// both have a value (for R_p the caller gives 0 for a missing or failed sequence, SPEC 3.7).
pub fn rank_bounds(values: &[Vec<Option<f64>>], better: Better, alpha: f64) -> Vec<usize> {
    let mut ub = vec![1; values.len()];
    let mut d = Differences::default();
    for a in 0..values.len() {
        for b in a + 1..values.len() {
            let o = outcome(&values[a], &values[b], better, &mut d);
            match o.first_better {
                Some(true) if o.p < alpha => ub[b] += 1,
                Some(false) if o.p < alpha => ub[a] += 1,
                _ => {}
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

    /// The counted ranks (short lists) and the sorted ones (long lists) agree, ties included.
    #[test]
    fn counting_and_sorting_give_the_same_statistic() {
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        for round in 0..200 {
            let n = 1 + round % 90;
            let mut d = Differences::default();
            for _ in 0..n {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                // Few distinct magnitudes every other round, so that ties are common.
                let levels = if round % 2 == 0 { 7 } else { 1 << 20 };
                let magnitude = (state % levels) as f64 * 0.125;
                d.push(if state >> 40 & 1 == 1 {
                    magnitude
                } else {
                    -magnitude
                });
            }
            assert_eq!(d.counted(), d.sorted(), "{:?}", d.magnitude);
        }
    }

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
