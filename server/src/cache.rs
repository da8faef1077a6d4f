//! A small cache of rendered leaderboards (JSON, CSV, LaTeX, the anonymous page), so that a
//! popular table costs a lookup rather than a ranking per request (SPEC 9).
//!
//! An entry is valid while the app's generation is unchanged (every write in this process
//! that can change a table bumps it, after its commit) and for at most [`TTL_MS`], which
//! bounds how stale a table can be when a separate `slamboard worker` process writes results.
//! While one build runs, another request may get an expired entry instead of waiting, but
//! only one of the current generation: once a write has bumped it (a track hidden, say), no
//! older entry is served again. A build that fails (the track is now hidden: 404) removes
//! its key.

use std::num::NonZeroUsize;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use bytes::Bytes;

/// Longest life of an entry, milliseconds.
pub const TTL_MS: i64 = 1000;
/// Most entries held; the least recently used leaves first.
const MAX_ENTRIES: NonZeroUsize = NonZeroUsize::new(1024).expect("1024 is not zero");

type Entries = lru::LruCache<String, (u64, i64, Bytes)>;

/// The cache.
#[derive(Debug)]
pub struct BoardCache {
    generation: AtomicU64,
    entries: Mutex<Entries>,
    building: tokio::sync::Mutex<()>,
}

impl Default for BoardCache {
    fn default() -> Self {
        Self {
            generation: AtomicU64::default(),
            entries: Mutex::new(lru::LruCache::new(MAX_ENTRIES)),
            building: tokio::sync::Mutex::default(),
        }
    }
}

impl BoardCache {
    /// Invalidates every entry (call after any write that can change a leaderboard).
    pub fn bump(&self) {
        self.generation.fetch_add(1, Ordering::SeqCst);
    }

    /// The entry for `key`, or `build()`'s result, stored for the next caller.
    ///
    /// # Errors
    /// `build`'s error (nothing is stored then).
    pub async fn get_or_build<E, F: std::future::Future<Output = Result<Bytes, E>>>(
        &self,
        key: &str,
        now: i64,
        build: impl FnOnce() -> F,
    ) -> Result<Bytes, E> {
        let current = |entry: Option<&(u64, i64, Bytes)>, max_age: i64| -> Option<Bytes> {
            let (g, at, bytes) = entry?;
            (*g == self.generation.load(Ordering::SeqCst) && now - *at < max_age)
                .then(|| bytes.clone())
        };
        let fresh = |entry: Option<&(u64, i64, Bytes)>| current(entry, TTL_MS);
        if let Some(bytes) = fresh(self.lock().get(key)) {
            return Ok(bytes);
        }
        // One build at a time. While one runs, a request that has an expired copy of the
        // current generation gets it (stale while revalidating) rather than waiting; one
        // without waits for the build.
        let building = match self.building.try_lock() {
            Ok(guard) => guard,
            Err(_) => {
                if let Some(stale) = current(self.lock().get(key), i64::MAX) {
                    return Ok(stale);
                }
                self.building.lock().await
            }
        };
        if let Some(bytes) = fresh(self.lock().get(key)) {
            return Ok(bytes);
        }
        let generation = self.generation.load(Ordering::SeqCst);
        let started = std::time::Instant::now();
        let bytes = match build().await {
            Ok(bytes) => bytes,
            Err(e) => {
                self.lock().pop(key);
                return Err(e);
            }
        };
        drop(building);
        tracing::debug!(
            cache.key = key,
            cache.build_ms = started.elapsed().as_millis() as u64,
            cache.bytes = bytes.len(),
            "leaderboard built"
        );
        self.lock()
            .put(key.to_owned(), (generation, now, bytes.clone()));
        Ok(bytes)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Entries> {
        self.entries
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}
