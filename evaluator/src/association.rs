//! Association of estimate and ground-truth poses by time (SPEC 3.2, evo's `nearest_time`).

/// Indices into one trajectory: a list, or `0..n` without storing it (the common case of
/// a shorter trajectory whose every pose matched), which saves memory on large files.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Indices {
    All(usize),
    List(Vec<u32>),
}

/// [`Indices`] built one index at a time: a run `from..from + n` is counted, and a list is
/// written only from the first index that breaks it (a 1,000,000-pose pair at one rate then
/// writes no 8 MB of fresh pages for two lists it would drop). A run from 0 is
/// [`Indices::All`].
struct IndicesBuilder {
    list: Option<Vec<u32>>,
    from: u32,
    counted: usize,
    room: usize,
}

impl IndicesBuilder {
    fn new(room: usize) -> Self {
        Self {
            list: None,
            from: 0,
            counted: 0,
            room,
        }
    }

    fn push(&mut self, i: u32) {
        match &mut self.list {
            Some(list) => list.push(i),
            None if self.counted == 0 => {
                self.from = i;
                self.counted = 1;
            }
            None if i as usize == self.from as usize + self.counted => self.counted += 1,
            None => {
                let mut list = Vec::with_capacity(self.room);
                list.extend(self.run());
                list.push(i);
                self.list = Some(list);
            }
        }
    }

    /// The counted run `from..from + counted` (before any list is written).
    fn run(&self) -> impl Iterator<Item = u32> + use<> {
        let from = self.from;
        (0..self.counted as u32).map(move |k| from + k)
    }

    /// The indices, as a list.
    fn into_list(self) -> Vec<u32> {
        let run = self.run();
        self.list.unwrap_or_else(|| {
            let mut list = Vec::with_capacity(self.room);
            list.extend(run);
            list
        })
    }

    /// The indices of `self` followed by those of `next`: one run where `next` continues it.
    fn join(self, next: Self) -> Self {
        if self.list.is_none() && next.list.is_none() {
            if next.counted == 0 {
                return self;
            }
            if self.counted == 0 {
                return Self {
                    room: self.room,
                    ..next
                };
            }
            if next.from as usize == self.from as usize + self.counted {
                return Self {
                    counted: self.counted + next.counted,
                    ..self
                };
            }
        }
        let room = self.room;
        let mut list = self.into_list();
        match next.list {
            Some(theirs) => list.extend(theirs),
            None => list.extend(next.run()),
        }
        Self {
            list: Some(list),
            from: 0,
            counted: 0,
            room,
        }
    }

    fn finish(self) -> Indices {
        match self.list {
            Some(list) => Indices::List(list),
            None if self.from == 0 || self.counted == 0 => Indices::All(self.counted),
            None => Indices::List(self.run().collect()),
        }
    }
}

impl Indices {
    /// Number of indices.
    pub fn len(&self) -> usize {
        match self {
            Self::All(n) => *n,
            Self::List(l) => l.len(),
        }
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Index `k`.
    pub fn get(&self, k: usize) -> usize {
        match self {
            Self::All(_) => k,
            Self::List(l) => l[k] as usize,
        }
    }

    /// The indices as a vector (for tests and reports).
    pub fn to_vec(&self) -> Vec<usize> {
        (0..self.len()).map(|k| self.get(k)).collect()
    }
}

/// Associated pose indices: `est[k]` pairs with `gt[k]`, in the file order of the shorter
/// trajectory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pairs {
    pub est: Indices,
    pub gt: Indices,
}

impl Pairs {
    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.est.len()
    }

    /// True when nothing was associated.
    pub fn is_empty(&self) -> bool {
        self.est.is_empty()
    }

    /// Pose `i` of each trajectory with pose `i` of the other (KITTI: no stamps).
    pub fn by_index(n: usize) -> Self {
        Self {
            est: Indices::All(n),
            gt: Indices::All(n),
        }
    }

    /// Iterates `(est_index, gt_index)`.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = (usize, usize)> + '_ {
        (0..self.len()).map(|k| (self.est.get(k), self.gt.get(k)))
    }
}

/// Associations of at least this many stamps of the shorter trajectory are made on two
/// threads (halves of it; each stamp's match depends on nothing else).
const PARALLEL_FROM: usize = 1 << 16;

/// Associates two stamp vectors (seconds, non-decreasing) exactly as evo 1.38's
/// `associate_trajectories` with `matching_time_indices`: the shorter trajectory S (the
/// estimate on equal counts) is walked in order; each stamp takes the nearest stamp of the
/// other within `max_diff` (inclusive; on a tie the earlier one), or is skipped.
pub fn associate(gt: &[f64], est: &[f64], max_diff: f64) -> Pairs {
    let parts = if gt.len().min(est.len()) >= PARALLEL_FROM {
        2
    } else {
        1
    };
    associate_in(gt, est, max_diff, parts)
}

/// [`associate`] with the shorter trajectory's stamps cut into `parts` ranges, each walked
/// on its own thread, the results joined in order.
fn associate_in(gt: &[f64], est: &[f64], max_diff: f64, parts: usize) -> Pairs {
    let est_is_short = gt.len() >= est.len();
    let (short, long) = if est_is_short { (est, gt) } else { (gt, est) };
    let parts = parts.clamp(1, short.len().max(1));
    let cut = |k: usize| short.len() / parts * k + (short.len() % parts).min(k);
    let walk = |k: usize| matches(short, long, cut(k)..cut(k + 1), max_diff);
    let (short_idx, long_idx) = std::thread::scope(|s| {
        let others: Vec<_> = (1..parts).map(|k| s.spawn(move || walk(k))).collect();
        let first = walk(0);
        others.into_iter().fold(first, |(a, b), h| {
            let (c, d) = h
                .join()
                .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
            (a.join(c), b.join(d))
        })
    });
    let (short_idx, long_idx) = (short_idx.finish(), long_idx.finish());
    if est_is_short {
        Pairs {
            est: short_idx,
            gt: long_idx,
        }
    } else {
        Pairs {
            est: long_idx,
            gt: short_idx,
        }
    }
}

/// The matches of the short stamps `range` in `long`: (short indices, long indices).
fn matches(
    short: &[f64],
    long: &[f64],
    range: std::ops::Range<usize>,
    max_diff: f64,
) -> (IndicesBuilder, IndicesBuilder) {
    // Room for every stamp of the short trajectory: a later range's list is appended to the
    // first's.
    let mut short_idx = IndicesBuilder::new(short.len());
    let mut long_idx = IndicesBuilder::new(short.len());
    if let (Some(&first), Some(&last), Some(&from)) =
        (long.first(), long.last(), short.get(range.start))
    {
        let lastj = long.len() - 1;
        // j = number of long stamps <= s (numpy searchsorted side="right"); monotone in s,
        // so a range may start from that of its first stamp.
        let mut j = long.partition_point(|&t| t <= from);
        for (i, &s) in short.iter().enumerate().take(range.end).skip(range.start) {
            if s < first - max_diff || s > last + max_diff {
                continue;
            }
            while j < long.len() && long[j] <= s {
                j += 1;
            }
            let idx = j.min(lastj);
            let ub = long[idx] - s;
            let lb = if idx > 0 {
                s - long[idx - 1]
            } else {
                f64::INFINITY
            };
            let best = if ub <= max_diff && ub < lb {
                idx
            } else if lb <= max_diff && lb <= ub {
                idx - 1
            } else {
                continue;
            };
            short_idx.push(i as u32);
            long_idx.push(best as u32);
        }
    }
    (short_idx, long_idx)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_that_count_from_zero_are_not_stored_and_others_are_listed_whole() {
        let stamps = [0.0, 1.0, 2.0, 3.0];
        let p = associate(&stamps, &stamps, 0.01);
        assert_eq!(p.est, Indices::All(4));
        assert_eq!(p.gt, Indices::All(4));
        // The estimate's third stamp matches nothing: 0, 1 then 3 (the list from the break).
        let p = associate(&stamps, &[0.0, 1.0, 2.5, 3.0], 0.01);
        assert_eq!(p.est, Indices::List(vec![0, 1, 3]));
        assert_eq!(p.gt, Indices::List(vec![0, 1, 3]));
        // A list that breaks at its first index.
        let p = associate(&stamps, &[1.0, 2.0], 0.01);
        assert_eq!(p.est, Indices::All(2));
        assert_eq!(p.gt, Indices::List(vec![1, 2]));
    }

    #[test]
    fn an_association_cut_into_ranges_is_the_one_made_whole() {
        // Stamps with repeats, gaps beyond max_diff, ties and a shared stretch.
        let mut x = 7u64;
        let mut next = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 33) % 10
        };
        let mut ragged = |n: usize, step: f64| {
            let mut t = 0.0;
            (0..n)
                .map(|_| {
                    t += match next() {
                        0 => 0.0,
                        1 => 0.5,
                        2 => step / 2.0,
                        _ => step,
                    };
                    t
                })
                .collect::<Vec<f64>>()
        };
        let gt = ragged(3000, 0.01);
        let est = ragged(1100, 0.03);
        let contiguous: Vec<f64> = (0..500).map(|i| f64::from(i) * 0.01).collect();
        for (g, e) in [
            (&gt, &est),
            (&est, &gt),
            (&contiguous, &contiguous),
            (&gt, &contiguous),
        ] {
            let whole = associate_in(g, e, 0.01, 1);
            assert!(whole.len() > 100);
            for parts in [2, 3, 5, 64, 5000] {
                assert_eq!(associate_in(g, e, 0.01, parts), whole, "{parts} ranges");
            }
        }
        // A run from 0 stays unstored however it is cut.
        assert_eq!(
            associate_in(&contiguous, &contiguous, 0.01, 7).gt,
            Indices::All(500)
        );
    }

    #[test]
    fn nearest_stamp_within_max_diff_is_taken_and_others_skipped() {
        let gt = [0.0, 1.0, 2.0, 3.0, 4.0];
        let est = [0.005, 1.02, 2.0, 3.995];
        let p = associate(&gt, &est, 0.01);
        assert_eq!(p.est.to_vec(), vec![0, 2, 3]);
        assert_eq!(p.gt.to_vec(), vec![0, 2, 4]);
    }

    #[test]
    fn a_tie_takes_the_earlier_pose_and_max_diff_is_inclusive() {
        let gt = [0.0, 0.5, 1.0];
        let est = [0.25, 0.75];
        let p = associate(&gt, &est, 0.25);
        assert_eq!(p.gt.to_vec(), vec![0, 1]);
    }

    #[test]
    fn the_shorter_trajectory_drives_and_long_poses_may_be_reused() {
        // GT shorter: each GT stamp picks its nearest estimate stamp.
        let gt = [1.0, 1.001];
        let est = [0.0, 1.0004, 5.0, 6.0];
        let p = associate(&gt, &est, 0.01);
        assert_eq!(p.gt.to_vec(), vec![0, 1]);
        assert_eq!(p.est.to_vec(), vec![1, 1]);
    }

    #[test]
    fn stamps_outside_the_other_span_are_skipped() {
        let gt = [10.0, 11.0];
        let est = [0.0, 9.98, 10.0, 11.0, 11.02];
        let p = associate(&gt, &est, 0.01);
        assert_eq!(p.est.to_vec(), vec![2, 3]);
    }
}
