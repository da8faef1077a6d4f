//! The cache of parsed ground truths, shared by the worker and the trajectory plots of one
//! process, and the one function that reads a sequence's stored ground truth.

use std::sync::{Arc, Mutex};

use slamboard_evaluator::formats;
use slamboard_evaluator::{Params, Trajectory};

use crate::db::sequences::SequenceRow;
use crate::store::{Kind, Store};
use crate::upload::parse_named;

/// Poses the ground-truth cache holds at most (about 50 to 100 MB); a larger ground truth is
/// parsed each time and not kept.
pub const GT_CACHE_POSES: usize = 2_000_000;

/// What identifies a parsed ground truth: the GT file's and the times file's hashes, the
/// pose limit it was parsed under, and whether it is SPEC 3.1's reading or `rm-head`'s own
/// CSV reading (COMPAT.md). Files are content-addressed and never change, so an entry never
/// goes stale.
type GtKey = (String, Option<String>, usize, bool);

/// Parsed ground truths, shared by the worker and the pages of one process: a sequence's GT
/// is parsed once, not once per scored file or page view. The least recently used entries
/// leave first when more than the budget of poses is held.
#[derive(Debug)]
pub struct GroundTruths {
    budget: usize,
    entries: Mutex<Held>,
}

/// The entries (the `lru` crate keeps their order of use) and the poses they hold. The budget
/// is in poses, not entries, so the cache is unbounded in count and trimmed by weight here.
#[derive(Debug)]
struct Held {
    lru: lru::LruCache<GtKey, Arc<Trajectory>>,
    poses: usize,
}

impl Default for GroundTruths {
    fn default() -> Self {
        Self::with_budget(GT_CACHE_POSES)
    }
}

impl GroundTruths {
    /// A cache holding at most `budget` poses.
    pub fn with_budget(budget: usize) -> Self {
        Self {
            budget,
            entries: Mutex::new(Held {
                lru: lru::LruCache::unbounded(),
                poses: 0,
            }),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Held> {
        // A panic elsewhere cannot leave the list half-changed: every change is one call.
        self.entries
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Sequence `seq`'s ground truth (with its KITTI times, if any), from the cache or parsed.
    ///
    /// # Errors
    /// A message for the organisers' log; GT files were validated at upload, so this means
    /// the store was damaged.
    pub fn load(
        &self,
        store: &Store,
        seq: &SequenceRow,
        params: &Params,
    ) -> Result<Arc<Trajectory>, String> {
        self.load_as(seq, params, false, || {
            parse_ground_truth(store, seq, params)
        })
    }

    /// The ground truth as the track's robustness mode reads it where that differs from
    /// [`Self::load`]: a EuRoC ground truth read by `rm-head`'s CSV reader; `None` elsewhere.
    ///
    /// # Errors
    /// As [`Self::load`].
    pub fn load_compat(
        &self,
        store: &Store,
        seq: &SequenceRow,
        params: &Params,
    ) -> Result<Option<Arc<Trajectory>>, String> {
        let mode = params.robustness_mode;
        if !(mode.reads_csv() && seq.gt_format == formats::Format::Euroc) {
            return Ok(None);
        }
        self.load_as(seq, params, true, || {
            let path = store.path(Kind::GroundTruth, &seq.gt_sha256);
            let name = format!("{}.csv", seq.slug);
            let file = std::fs::File::open(&path)
                .map_err(|e| format!("ground truth of '{}': {e}", seq.slug))?;
            slamboard_evaluator::compat::reader::read_csv(mode, &name, file, params.max_poses)
                .map_err(|e| format!("ground truth of '{}': {e}", seq.slug))
        })
        .map(Some)
    }

    fn load_as(
        &self,
        seq: &SequenceRow,
        params: &Params,
        compat: bool,
        parse: impl FnOnce() -> Result<Trajectory, String>,
    ) -> Result<Arc<Trajectory>, String> {
        let key = (
            seq.gt_sha256.clone(),
            seq.times_sha256.clone(),
            params.max_poses,
            compat,
        );
        if let Some(hit) = self.lock().lru.get(&key) {
            return Ok(Arc::clone(hit));
        }
        // Parsed without the lock: two loads of one new GT may both parse it, once.
        let gt = Arc::new(parse()?);
        if gt.len() <= self.budget {
            let mut held = self.lock();
            if let Some(old) = held.lru.put(key, Arc::clone(&gt)) {
                held.poses -= old.len();
            }
            held.poses += gt.len();
            while held.poses > self.budget {
                let Some((_, out)) = held.lru.pop_lru() else {
                    break;
                };
                held.poses -= out.len();
            }
        }
        Ok(gt)
    }

    /// Number of ground truths held.
    pub fn len(&self) -> usize {
        self.lock().lru.len()
    }

    /// Whether none is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The stored files of a sequence's ground truth (poses, and times when separate).
pub fn files_of(seq: &SequenceRow) -> Vec<(Kind, &str)> {
    let mut files = vec![(Kind::GroundTruth, seq.gt_sha256.as_str())];
    if let Some(times) = &seq.times_sha256 {
        files.push((Kind::GroundTruth, times.as_str()));
    }
    files
}

fn parse_ground_truth(
    store: &Store,
    seq: &SequenceRow,
    params: &Params,
) -> Result<Trajectory, String> {
    let path = store.path(Kind::GroundTruth, &seq.gt_sha256);
    let mut gt = parse_named(&path, &seq.slug, seq.gt_format, params.max_poses)
        .map_err(|e| format!("ground truth of '{}': {e}", seq.slug))?;
    if let Some(times) = &seq.times_sha256 {
        let stamps =
            formats::parse_times_path(&store.path(Kind::GroundTruth, times), params.max_poses)
                .map_err(|e| format!("times of '{}': {e}", seq.slug))?;
        formats::attach_times(&mut gt, stamps, "times")
            .map_err(|e| format!("times of '{}': {e}", seq.slug))?;
    }
    Ok(gt.trajectory)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn real(name: &str) -> Vec<u8> {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../shared/data/real")
            .join(name);
        std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
    }

    fn sequence(store: &Store, slug: &str, file: &str) -> SequenceRow {
        SequenceRow {
            id: 1,
            track_id: 1,
            slug: slug.into(),
            name: slug.into(),
            category: String::new(),
            description: String::new(),
            gt_format: slamboard_evaluator::formats::Format::Tum,
            gt_sha256: tokio::runtime::Runtime::new()
                .expect("runtime")
                .block_on(store.put_bytes(Kind::GroundTruth, &real(file)))
                .expect("stored"),
            times_sha256: None,
            poses: 0,
            duration_s: None,
            length_m: 0.0,
            created_at: 0,
            split: crate::domain::Split::Public,
            position: 0,
            retired: false,
            data_url: String::new(),
        }
    }

    #[test]
    fn a_ground_truth_is_parsed_once_and_the_least_recently_used_leaves_first() {
        let dir = tempfile::tempdir().expect("tempdir");
        let store = Store::open(dir.path()).expect("store");
        let fr1 = sequence(&store, "fr1", "freiburg1_xyz-groundtruth.txt");
        let fr2 = sequence(&store, "fr2", "fr2_desk_groundtruth.txt");
        let params = Params::default();
        let cache = GroundTruths::default();
        let a = cache.load(&store, &fr1, &params).expect("fr1");
        let again = cache.load(&store, &fr1, &params).expect("fr1 again");
        assert!(
            Arc::ptr_eq(&a, &again),
            "the second load is the cached copy"
        );
        assert_eq!(a.len(), 3000);

        // Room for fr1 or fr2 but not both: loading fr2 drops fr1, the older.
        let b_len = GroundTruths::default()
            .load(&store, &fr2, &params)
            .expect("fr2")
            .len();
        let small = GroundTruths::with_budget(a.len().max(b_len));
        let a1 = small.load(&store, &fr1, &params).expect("fr1");
        small.load(&store, &fr2, &params).expect("fr2");
        assert_eq!(small.len(), 1);
        let a2 = small.load(&store, &fr1, &params).expect("fr1 parsed again");
        assert!(!Arc::ptr_eq(&a1, &a2), "fr1 had left the cache");
        assert_eq!(*a1, *a2, "and parses to the same trajectory");

        // A ground truth larger than the whole budget is served but not kept.
        let tiny = GroundTruths::with_budget(10);
        assert_eq!(tiny.load(&store, &fr1, &params).expect("fr1").len(), 3000);
        assert!(tiny.is_empty());
    }
}
