//! A small cache of rendered leaderboards (JSON, CSV, LaTeX, the anonymous page), so that a
//! popular table costs a lookup rather than a ranking per request (SPEC 9).
//!
//! An entry is valid while the app's generation is unchanged (every write in this process
//! that can change a table bumps it, after its commit) and for at most [`TTL_MS`], which
//! bounds how stale a table can be when a separate `slamboard worker` process writes results.
//! An expired entry of the current generation is served while a background task renews it:
//! when the database says that nothing was committed since the entry was built
//! ([`Db::data_version`]: SQLite's, or `pg_current_snapshot()` on PostgreSQL), the entry is kept
//! for another [`TTL_MS`] without a build;
//! otherwise its successor is built. An entry that draws text from the clock (a page's "in 3
//! minutes" or "Time left", which the page's script counts down: [`Clock::Drawn`]) is kept so
//! at most [`MAX_KEPT_MS`] after its build, so that text is at most a minute old; the JSON,
//! CSV and LaTeX tables hold no such text ([`Clock::Free`]) and are kept until a commit. The
//! opening, reveal, freeze and close rebuild every entry at once through
//! [`BoardCache::changes_at`]. Once a write has bumped the generation (a track hidden, say),
//! no older entry is served again. A build that fails (the track is now hidden: 404) removes
//! its key.
//!
//! During an outage of the database (a build that fails with a 503: [`MayServeStale`]), the
//! last table built is served for up to [`BoardCache::stale_if_error_ms`] after its build
//! (`--stale-if-error-s`, 300 s by default), marked stale ([`Rendered::stale_for_s`]: a
//! `Warning: 110` header, and a note on the page), unless a write in this process or a
//! change announced by another has made it wrong since: only a listener's lost connection
//! ([`BoardCache::bump_unsure`]) may have missed a change, and that alone does not withhold
//! it.
//!
//! The check matters under load: a 1,000-entry table takes tens of milliseconds (the page
//! about 80 ms) to rank and render, and rebuilding it every second on one of two cores was
//! the slow tail of every other request (SPEC 9's p99.9).

use std::collections::HashSet;
use std::num::NonZeroUsize;
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock, PoisonError};

use axum::http::{HeaderMap, HeaderValue, header};
use axum::response::{IntoResponse, IntoResponseParts, Response};
use bytes::Bytes;

use crate::db::Db;

/// Longest life of an entry without asking whether the database changed, milliseconds.
pub const TTL_MS: i64 = 1000;
/// Longest life of a [`Clock::Drawn`] entry whose data has not changed, milliseconds.
pub const MAX_KEPT_MS: i64 = 60_000;

/// Whether an entry's bytes depend on the time they were built at, beyond the times given
/// to [`BoardCache::changes_at`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clock {
    /// Text drawn from the clock (relative times): renewed at least every [`MAX_KEPT_MS`].
    Drawn,
    /// Nothing drawn from the clock: kept while the database is unchanged. A rebuild of an
    /// unchanged 1,000-entry table (tens of milliseconds on one of two cores) was the slow
    /// tail of the JSON's requests once a minute (SPEC 9's p99.9).
    Free,
}

/// The smallest text answer that is compressed, bytes: a cached table's gzip here, any text
/// answer by the router's compression layer.
pub const COMPRESS_FROM: u64 = 1024;

/// Most entries held; the least recently used leaves first.
const MAX_ENTRIES: NonZeroUsize = NonZeroUsize::new(1024).expect("1024 is not zero");

/// A cached table: its bytes and, started by the first request that accepts it, their gzip
/// encoding, once per build. Without it tower-http's compression layer compressed the 600 KB
/// JSON of a 1,000-entry table on every request of a client that sends `Accept-Encoding:
/// gzip` (every browser, Python's requests): milliseconds of a core each time, where a cached
/// answer otherwise costs a lookup.
///
/// No request waits for the gzip: it is made on the blocking pool, and until it is there a
/// request that accepts gzip gets the bytes as they are ([`SendAsIs`], so that the
/// compression layer does not compress them for it either). When every request of the first
/// 15-25 ms of a table's life (a 600 KB table at the default level, on this 2-core machine)
/// waited for it instead, they were the table's slowest: `bench/load.py`'s "JSON, as browser"
/// had a p99.9 of 15.2 ms in the round that met a fresh table and 2.5 ms in the next.
#[derive(Debug, Clone)]
pub struct Rendered {
    bytes: Bytes,
    gzip: Arc<Gzip>,
    /// Served during an outage of the database, built this many seconds ago.
    stale_for_s: Option<u64>,
}

/// A build error after which the last table built may be served stale: the database (or the
/// store) out of reach, not a refusal (a track hidden, a phase not shown).
pub trait MayServeStale {
    /// True when a stale table may answer instead.
    fn may_serve_stale(&self) -> bool;
}

impl MayServeStale for crate::error::ApiError {
    fn may_serve_stale(&self) -> bool {
        self.is_unavailable()
    }
}

impl MayServeStale for () {
    fn may_serve_stale(&self) -> bool {
        false
    }
}

/// A table's gzip: whether a request started it, and the bytes once made.
#[derive(Debug, Default)]
struct Gzip {
    started: AtomicBool,
    made: OnceLock<Bytes>,
}

/// A response extension: the body is sent as it is (the router's compression layer leaves
/// it alone).
#[derive(Debug, Clone, Copy)]
pub struct SendAsIs;

impl Rendered {
    fn new(bytes: Bytes) -> Self {
        Self {
            bytes,
            gzip: Arc::default(),
            stale_for_s: None,
        }
    }

    /// Marked as served from an older build while the database is out of reach.
    fn stale(&self, age_ms: i64) -> Self {
        Self {
            stale_for_s: Some(u64::try_from(age_ms / 1000).unwrap_or(0)),
            ..self.clone()
        }
    }

    /// The same answer (stale mark included) with other bytes: a stale page with its note.
    pub fn with_bytes(&self, bytes: Bytes) -> Self {
        Self {
            bytes,
            gzip: Arc::default(),
            stale_for_s: self.stale_for_s,
        }
    }

    /// `Some(age in seconds)` when this is an older table served during a database outage.
    pub fn stale_for_s(&self) -> Option<u64> {
        self.stale_for_s
    }

    /// The table's bytes, not encoded.
    pub fn bytes(&self) -> &Bytes {
        &self.bytes
    }

    /// The answer with `headers` for a request with `request`'s headers: gzip-encoded (made
    /// once per build, at the default level) when the request accepts gzip, the table has
    /// [`COMPRESS_FROM`] bytes or more and its gzip is made; as it is while the gzip is being
    /// made ([`SendAsIs`]); as it is otherwise (tower-http's layer then encodes it as the
    /// request asks, brotli say, by the same rules). All with `Vary: Accept-Encoding`.
    pub fn into_response(self, request: &HeaderMap, headers: impl IntoResponseParts) -> Response {
        if let Some(age) = self.stale_for_s {
            let mut response = (headers, self.bytes).into_response();
            let marks = response.headers_mut();
            marks.insert(
                header::WARNING,
                HeaderValue::from_static("110 slamboard \"Response is Stale\""),
            );
            if let Ok(v) = HeaderValue::from_str(&age.to_string()) {
                marks.insert(header::AGE, v);
            }
            marks.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
            return response;
        }
        let vary = (header::VARY, HeaderValue::from_static("accept-encoding"));
        if u64::try_from(self.bytes.len()).is_ok_and(|n| n < COMPRESS_FROM)
            || !accepts_gzip(request)
        {
            return (headers, [vary], self.bytes).into_response();
        }
        if let Some(gzip) = self.gzip.made.get() {
            return (
                headers,
                [
                    vary,
                    (header::CONTENT_ENCODING, HeaderValue::from_static("gzip")),
                ],
                gzip.clone(),
            )
                .into_response();
        }
        if !self.gzip.started.swap(true, Ordering::SeqCst) {
            let (plain, cell) = (self.bytes.clone(), Arc::clone(&self.gzip));
            // Dropped when the blocking pool is shutting down: the table is then never
            // encoded, which only costs bytes.
            drop(tokio::task::spawn_blocking(move || {
                let _ = cell.made.set(gzip(&plain));
            }));
        }
        let mut response = (headers, [vary], self.bytes).into_response();
        response.extensions_mut().insert(SendAsIs);
        response
    }
}

/// `bytes` compressed with gzip at the default level (a 600 KB JSON table to about 7 %).
fn gzip(bytes: &[u8]) -> Bytes {
    use std::io::Write;
    let mut out = flate2::write::GzEncoder::new(
        Vec::with_capacity(bytes.len() / 8),
        flate2::Compression::default(),
    );
    let gzip = out
        .write_all(bytes)
        .and_then(|()| out.finish())
        .unwrap_or_else(|e| unreachable!("writing to memory cannot fail: {e}"));
    Bytes::from(gzip)
}

/// Whether `headers`' `Accept-Encoding` accepts gzip (RFC 9110 12.5.3: a listed `gzip` with
/// a non-zero quality, or `*` with one when gzip is not listed).
fn accepts_gzip(headers: &HeaderMap) -> bool {
    let mut star = false;
    for value in headers.get_all(header::ACCEPT_ENCODING) {
        let Ok(value) = value.to_str() else {
            continue;
        };
        for item in value.split(',') {
            let mut params = item.split(';');
            let coding = params.next().unwrap_or_default().trim();
            let quality = params
                .filter_map(|p| {
                    let (k, v) = p.split_once('=')?;
                    k.trim().eq_ignore_ascii_case("q").then(|| v.trim())
                })
                .next()
                .map_or(Some(1.0), |q| q.parse::<f32>().ok());
            let accepted = quality.is_some_and(|q| q > 0.0);
            if coding.eq_ignore_ascii_case("gzip") || coding.eq_ignore_ascii_case("x-gzip") {
                return accepted;
            }
            if coding == "*" {
                star = accepted;
            }
        }
    }
    star
}

/// One rendered table.
#[derive(Debug)]
struct Entry {
    generation: u64,
    built_at: i64,
    /// Until when it is served without a question.
    checked_at: i64,
    /// [`Db::data_version`] read before the build.
    version: Option<i64>,
    clock: Clock,
    rendered: Rendered,
    /// The last renewal failed for an outage: served stale (marked) until one succeeds.
    renewal_failed: bool,
}

type Entries = lru::LruCache<String, Entry>;

/// The cache.
#[derive(Debug)]
pub struct BoardCache {
    generation: AtomicU64,
    /// The generation of the last change known to have happened (a write, a notification):
    /// an entry built before it is never served, not even stale.
    changed: AtomicU64,
    /// How long after its build an entry may answer while the database is out of reach.
    stale_if_error_ms: AtomicI64,
    /// The next time at which what a table shows changes without a write (a track's reveal):
    /// the first request at or after it bumps the generation.
    change_at: AtomicI64,
    entries: Mutex<Entries>,
    building: tokio::sync::Mutex<()>,
    /// Keys whose successor a background task is building.
    refreshing: Mutex<HashSet<String>>,
    /// Asked whether anything was committed since an entry was built (`None`: always rebuild).
    db: Option<Db>,
}

impl Default for BoardCache {
    fn default() -> Self {
        Self::new(None)
    }
}

impl BoardCache {
    /// A cache that asks `db` whether an expired entry's data changed before rebuilding it.
    pub fn new(db: Option<Db>) -> Self {
        Self {
            generation: AtomicU64::default(),
            changed: AtomicU64::default(),
            stale_if_error_ms: AtomicI64::new(300_000),
            change_at: AtomicI64::new(i64::MAX),
            entries: Mutex::new(lru::LruCache::new(MAX_ENTRIES)),
            building: tokio::sync::Mutex::default(),
            refreshing: Mutex::default(),
            db,
        }
    }

    /// Invalidates every entry (call after any write that can change a leaderboard).
    pub fn bump(&self) {
        let g = self.generation.fetch_add(1, Ordering::SeqCst) + 1;
        self.changed.fetch_max(g, Ordering::SeqCst);
    }

    /// Invalidates every entry after something may have changed unseen (a notification
    /// listener that lost its connection): entries are built again, but during an outage the
    /// last one may still answer, marked stale.
    pub fn bump_unsure(&self) {
        self.generation.fetch_add(1, Ordering::SeqCst);
    }

    /// Sets how long after its build an entry may answer, marked stale, while builds fail
    /// for an outage (`--stale-if-error-s`; 0 turns it off).
    pub fn set_stale_if_error_ms(&self, ms: i64) {
        self.stale_if_error_ms.store(ms, Ordering::SeqCst);
    }

    /// How long after its build an entry may answer during an outage, milliseconds.
    pub fn stale_if_error_ms(&self) -> i64 {
        self.stale_if_error_ms.load(Ordering::SeqCst)
    }

    /// Says that what an entry being built shows changes at `at` with no write (a reveal):
    /// no entry is served from `at` on that was built before it.
    pub fn changes_at(&self, at: i64) {
        self.change_at.fetch_min(at, Ordering::SeqCst);
    }

    /// Bumps the generation once `now` has reached the next time of [`Self::changes_at`].
    fn pass_time(&self, now: i64) {
        let at = self.change_at.load(Ordering::SeqCst);
        if now >= at
            && self
                .change_at
                .compare_exchange(at, i64::MAX, Ordering::SeqCst, Ordering::SeqCst)
                .is_ok()
        {
            self.bump();
        }
    }

    /// The entry for `key`, or `build()`'s result, stored for the next caller.
    ///
    /// An entry of the current generation that has only outlived [`TTL_MS`] is served at
    /// once while one background task renews it (see the module), so no request waits for
    /// a rebuild that only refreshes the cross-process bound. A request finds no usable
    /// entry only after a write bumped the generation, or the first time; it then builds
    /// (one build at a time) and waits for it.
    ///
    /// # Errors
    /// `build`'s error (nothing is stored then, and the key is removed).
    pub async fn get_or_build<E, F, B>(
        self: &Arc<Self>,
        key: &str,
        now: i64,
        clock: Clock,
        build: B,
    ) -> Result<Rendered, E>
    where
        B: FnOnce() -> F + Send + 'static,
        F: std::future::Future<Output = Result<Bytes, E>> + Send + 'static,
        E: MayServeStale + Send + 'static,
    {
        self.pass_time(now);
        let generation = self.generation.load(Ordering::SeqCst);
        let stale_limit = self.stale_if_error_ms();
        let found = self
            .lock()
            .get(key)
            .filter(|e| e.generation == generation)
            .filter(|e| !e.renewal_failed || now - e.built_at <= stale_limit)
            .map(|e| {
                let rendered = if e.renewal_failed {
                    e.rendered.stale(now - e.built_at)
                } else {
                    e.rendered.clone()
                };
                (now < e.checked_at, rendered)
            });
        match found {
            Some((true, bytes)) => return Ok(bytes),
            Some((false, stale)) => {
                if self
                    .refreshing
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .insert(key.to_owned())
                {
                    let (cache, key) = (Arc::clone(self), key.to_owned());
                    tokio::spawn(async move {
                        if !cache.keep_unchanged(&key, now).await {
                            let _ = cache.build_and_store(&key, now, clock, build).await;
                        }
                        cache
                            .refreshing
                            .lock()
                            .unwrap_or_else(PoisonError::into_inner)
                            .remove(&key);
                    });
                }
                return Ok(stale);
            }
            None => {}
        }
        self.build_and_store(key, now, clock, build).await
    }

    /// Keeps the expired entry `key` for another [`TTL_MS`] when the database has had no
    /// commit since it was built and, for a [`Clock::Drawn`] entry, it is younger than
    /// [`MAX_KEPT_MS`]; false otherwise.
    async fn keep_unchanged(&self, key: &str, now: i64) -> bool {
        let Some(version) = self.data_version().await else {
            return false;
        };
        let generation = self.generation.load(Ordering::SeqCst);
        let mut entries = self.lock();
        match entries.peek_mut(key) {
            Some(e)
                if e.generation == generation
                    && e.version == Some(version)
                    && (e.clock == Clock::Free || now - e.built_at < MAX_KEPT_MS) =>
            {
                e.checked_at = now + TTL_MS;
                true
            }
            _ => false,
        }
    }

    /// Builds `key` (one build at a time; a build that another caller finished meanwhile is
    /// not repeated) and stores it under the generation and data version read before
    /// building.
    async fn build_and_store<
        E: MayServeStale,
        F: std::future::Future<Output = Result<Bytes, E>>,
    >(
        &self,
        key: &str,
        now: i64,
        clock: Clock,
        build: impl FnOnce() -> F,
    ) -> Result<Rendered, E> {
        // During an outage the last table answers at once (marked stale) instead of after
        // the pool's wait for a connection (`--busy-timeout-ms`, 10 s), which every build in
        // line would repeat: a database that does not answer a ping within a second is out
        // of reach for this purpose.
        if self.stale_candidate(key, now).is_some() && !self.database_answers().await {
            let mut entries = self.lock();
            if let Some(old) = entries.peek_mut(key) {
                // Current again, so that the next requests are answered from it at once while
                // one renewal at a time tries the database.
                old.generation = self.generation.load(Ordering::SeqCst);
                old.renewal_failed = true;
                tracing::warn!(
                    cache.key = key,
                    cache.age_ms = now - old.built_at,
                    "database out of reach: serving the last table built, marked stale"
                );
                return Ok(old.rendered.stale(now - old.built_at));
            }
        }
        let building = self.building.lock().await;
        let generation = self.generation.load(Ordering::SeqCst);
        if let Some(e) = self.lock().get(key)
            && e.generation == generation
            && now < e.checked_at
        {
            return Ok(e.rendered.clone());
        }
        let version = self.data_version().await;
        let started = std::time::Instant::now();
        let bytes = match build().await {
            Ok(bytes) => bytes,
            Err(e) => {
                let mut entries = self.lock();
                let changed = self.changed.load(Ordering::SeqCst);
                let limit = self.stale_if_error_ms();
                if e.may_serve_stale()
                    && let Some(old) = entries.peek_mut(key)
                    && old.generation >= changed
                    && now - old.built_at <= limit
                {
                    tracing::warn!(
                        cache.key = key,
                        cache.age_ms = now - old.built_at,
                        "database out of reach: serving the last table built, marked stale"
                    );
                    old.renewal_failed = true;
                    old.generation = generation;
                    return Ok(old.rendered.stale(now - old.built_at));
                }
                entries.pop(key);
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
        let rendered = Rendered::new(bytes);
        let entry = Entry {
            generation,
            built_at: now,
            checked_at: now + TTL_MS,
            version,
            clock,
            rendered: rendered.clone(),
            renewal_failed: false,
        };
        self.lock().put(key.to_owned(), entry);
        Ok(rendered)
    }

    /// The entry of `key` that may answer during an outage: built no longer than
    /// [`BoardCache::stale_if_error_ms`] ago, and not made wrong since by a known change.
    fn stale_candidate(&self, key: &str, now: i64) -> Option<i64> {
        let changed = self.changed.load(Ordering::SeqCst);
        let limit = self.stale_if_error_ms();
        self.lock()
            .peek(key)
            .filter(|e| e.generation >= changed && now - e.built_at <= limit)
            .map(|e| e.built_at)
    }

    /// Whether the database answers a ping within a second (true without one).
    async fn database_answers(&self) -> bool {
        match &self.db {
            Some(db) => {
                tokio::time::timeout(std::time::Duration::from_secs(1), db.ping()).await == Ok(true)
            }
            None => true,
        }
    }

    /// [`Db::data_version`], `None` without a database.
    async fn data_version(&self) -> Option<i64> {
        match &self.db {
            Some(db) => db.data_version().await,
            None => None,
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Entries> {
        self.entries.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Values built from the database and kept under the same rule as the rendered tables: while
/// the app's generation is unchanged, and past [`TTL_MS`] only when the database says nothing
/// was committed since ([`Db::data_version`]). The ranked tables are kept so
/// ([`crate::leaderboard::board`]): the JSON, CSV, LaTeX, page and every submission's standing
/// of a track share one ranking instead of one each, and a submission's page no longer ranks
/// the whole table at every view. At most [`MEMO_ENTRIES`] values are kept.
pub struct Memo<K, T> {
    entries: Mutex<lru::LruCache<K, Memoed<T>>>,
    building: tokio::sync::Mutex<()>,
}

impl<K, T> std::fmt::Debug for Memo<K, T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Memo").finish_non_exhaustive()
    }
}

/// Most values of a [`Memo`].
pub const MEMO_ENTRIES: NonZeroUsize = NonZeroUsize::new(256).expect("256 is not zero");

#[derive(Debug)]
struct Memoed<T> {
    generation: u64,
    checked_at: i64,
    version: Option<i64>,
    value: Arc<T>,
}

impl<K: std::hash::Hash + Eq + Clone, T> Default for Memo<K, T> {
    fn default() -> Self {
        Self {
            entries: Mutex::new(lru::LruCache::new(MEMO_ENTRIES)),
            building: tokio::sync::Mutex::default(),
        }
    }
}

impl<K: std::hash::Hash + Eq + Clone, T> Memo<K, T> {
    /// The value of `key` if it may still be used at `now` under generation `generation`.
    fn fresh(&self, key: &K, generation: u64, now: i64) -> Option<Arc<T>> {
        self.lock()
            .get(key)
            .filter(|e| e.generation == generation && now < e.checked_at)
            .map(|e| Arc::clone(&e.value))
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, lru::LruCache<K, Memoed<T>>> {
        self.entries.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

impl BoardCache {
    /// The value of `key` in `memo`, or `build()`'s (one build at a time per memo; a
    /// value that another caller built meanwhile is not built again).
    ///
    /// # Errors
    /// `build`'s error (nothing is stored then).
    pub async fn memoized<K, T, E, F>(
        &self,
        memo: &Memo<K, T>,
        key: K,
        now: i64,
        build: impl FnOnce() -> F,
    ) -> Result<Arc<T>, E>
    where
        K: std::hash::Hash + Eq + Clone,
        F: std::future::Future<Output = Result<T, E>>,
    {
        self.pass_time(now);
        let generation = self.generation.load(Ordering::SeqCst);
        if let Some(v) = memo.fresh(&key, generation, now) {
            return Ok(v);
        }
        let _building = memo.building.lock().await;
        if let Some(v) = memo.fresh(&key, generation, now) {
            return Ok(v);
        }
        let version = self.data_version().await;
        let kept = {
            let mut entries = memo.lock();
            match entries.get_mut(&key) {
                Some(e)
                    if e.generation == generation && version.is_some() && e.version == version =>
                {
                    e.checked_at = now + TTL_MS;
                    Some(Arc::clone(&e.value))
                }
                _ => None,
            }
        };
        if let Some(v) = kept {
            return Ok(v);
        }
        let value = Arc::new(build().await?);
        memo.lock().put(
            key,
            Memoed {
                generation,
                checked_at: now + TTL_MS,
                version,
                value: Arc::clone(&value),
            },
        );
        Ok(value)
    }
}

#[cfg(test)]
mod reveal_tests {
    use super::*;

    #[tokio::test]
    async fn an_entry_is_not_served_past_a_time_its_builder_said_it_changes() {
        let cache = Arc::new(BoardCache::default());
        let v1 = cache
            .get_or_build("k", 0, Clock::Drawn, || async {
                Ok::<_, ()>(Bytes::from("before"))
            })
            .await
            .map(|r| r.bytes().clone());
        cache.changes_at(500);
        assert_eq!(v1, Ok(Bytes::from("before")));
        let early = cache
            .get_or_build("k", 499, Clock::Drawn, || async {
                Ok::<_, ()>(Bytes::from("after"))
            })
            .await
            .map(|r| r.bytes().clone());
        assert_eq!(
            early,
            Ok(Bytes::from("before")),
            "still fresh before the change"
        );
        let at = cache
            .get_or_build("k", 500, Clock::Drawn, || async {
                Ok::<_, ()>(Bytes::from("after"))
            })
            .await
            .map(|r| r.bytes().clone());
        assert_eq!(
            at,
            Ok(Bytes::from("after")),
            "built again at the change, not served stale"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text(r: &Rendered) -> &str {
        std::str::from_utf8(r.bytes()).unwrap_or("?")
    }

    #[tokio::test]
    async fn an_expired_entry_is_served_while_its_successor_builds_and_a_bump_waits_for_a_build() {
        let cache = Arc::new(BoardCache::default());
        let first = cache
            .get_or_build("k", 0, Clock::Drawn, || async {
                Ok::<_, ()>(Bytes::from("v1"))
            })
            .await;
        assert_eq!(first.as_ref().map(text), Ok("v1"));
        // Past the TTL: the old copy comes back at once, while a build that cannot finish
        // until the test says so runs in the background.
        let release = Arc::new(tokio::sync::Notify::new());
        let gate = Arc::clone(&release);
        let stale = tokio::time::timeout(
            std::time::Duration::from_secs(5),
            cache.get_or_build("k", TTL_MS + 1, Clock::Drawn, move || async move {
                gate.notified().await;
                Ok::<_, ()>(Bytes::from("v2"))
            }),
        )
        .await
        .expect("the expired copy is served without waiting for the rebuild");
        assert_eq!(stale.as_ref().map(text), Ok("v1"));
        release.notify_one();
        let mut seen = String::new();
        for _ in 0..100 {
            let got = cache
                .get_or_build("k", TTL_MS + 2, Clock::Drawn, || async {
                    Ok::<_, ()>(Bytes::from("never"))
                })
                .await
                .expect("cached");
            seen = text(&got).to_owned();
            if seen == "v2" {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(10)).await;
        }
        assert_eq!(seen, "v2", "the background build replaced the entry");
        // After a write, nothing older is served: the caller waits for the new build.
        cache.bump();
        let fresh = cache
            .get_or_build("k", TTL_MS + 3, Clock::Drawn, || async {
                Ok::<_, ()>(Bytes::from("v3"))
            })
            .await;
        assert_eq!(fresh.as_ref().map(text), Ok("v3"));
        // A failed build removes the key.
        cache.bump();
        let failed = cache
            .get_or_build("k", TTL_MS + 4, Clock::Drawn, || async {
                Err::<Bytes, _>(())
            })
            .await;
        assert_eq!(failed.err(), Some(()));
        assert!(cache.lock().get("k").is_none());
    }

    /// During an outage (builds fail with a 503) the last table answers, marked stale with
    /// its age, until `--stale-if-error-s` after its build; a listener's lost connection does
    /// not withhold it, a known change (a write) does, and a refusal (404) is never hidden.
    #[tokio::test]
    async fn the_last_table_answers_marked_stale_while_the_database_is_out_of_reach() {
        use crate::error::ApiError;
        let down = || async { Err::<Bytes, _>(ApiError::Unavailable("database down".into())) };
        let cache = Arc::new(BoardCache::default());
        cache.set_stale_if_error_ms(300_000);
        let v1 = cache
            .get_or_build("k", 0, Clock::Free, || async {
                Ok::<_, ApiError>(Bytes::from("v1"))
            })
            .await
            .expect("built");
        assert_eq!(v1.stale_for_s(), None);
        // The listener lost its connection: every entry is built again, and the build fails.
        cache.bump_unsure();
        let stale = cache
            .get_or_build("k", 90_000, Clock::Free, down)
            .await
            .expect("served stale");
        assert_eq!((text(&stale), stale.stale_for_s()), ("v1", Some(90)));
        let response = stale.into_response(&HeaderMap::new(), ());
        assert!(
            response.headers()[header::WARNING]
                .to_str()
                .expect("ascii")
                .starts_with("110")
        );
        assert_eq!(response.headers()[header::AGE], "90");
        // Later requests get it too (the renewal keeps failing) until the limit.
        let again = cache
            .get_or_build("k", 200_000, Clock::Free, down)
            .await
            .expect("still");
        assert_eq!(again.stale_for_s(), Some(200));
        for _ in 0..50 {
            if cache.refreshing.lock().expect("lock").is_empty() {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(5)).await;
        }
        let past = cache.get_or_build("k", 300_001, Clock::Free, down).await;
        assert!(past.is_err(), "not past --stale-if-error-s");
        // A fresh table, then a write this process made: nothing older is served.
        cache
            .get_or_build("k", 400_000, Clock::Free, || async {
                Ok::<_, ApiError>(Bytes::from("v2"))
            })
            .await
            .expect("built");
        cache.bump();
        assert!(
            cache
                .get_or_build("k", 400_001, Clock::Free, down)
                .await
                .is_err()
        );
        // A refusal is not an outage.
        cache
            .get_or_build("h", 500_000, Clock::Free, || async {
                Ok::<_, ApiError>(Bytes::from("h"))
            })
            .await
            .expect("built");
        cache.bump_unsure();
        let hidden = cache
            .get_or_build("h", 500_001, Clock::Free, || async {
                Err::<Bytes, _>(ApiError::not_found("track"))
            })
            .await;
        assert!(matches!(hidden, Err(ApiError::NotFound(_))));
        // Turned off: a 503 at once.
        cache.set_stale_if_error_ms(0);
        cache
            .get_or_build("z", 600_000, Clock::Free, || async {
                Ok::<_, ApiError>(Bytes::from("z"))
            })
            .await
            .expect("built");
        cache.bump_unsure();
        assert!(
            cache
                .get_or_build("z", 601_000, Clock::Free, down)
                .await
                .is_err()
        );
    }

    /// Requests `k` (`clock` as given) at `now` until the background renewal has settled,
    /// counting builds.
    async fn settle(
        cache: &Arc<BoardCache>,
        now: i64,
        clock: Clock,
        builds: &Arc<std::sync::atomic::AtomicUsize>,
        value: &'static str,
    ) -> String {
        let mut last = String::new();
        for _ in 0..50 {
            let counter = Arc::clone(builds);
            let got = cache
                .get_or_build("k", now, clock, move || async move {
                    counter.fetch_add(1, Ordering::SeqCst);
                    Ok::<_, ()>(Bytes::from(value))
                })
                .await
                .expect("built");
            last = text(&got).to_owned();
            if cache.refreshing.lock().expect("lock").is_empty()
                && cache.lock().peek("k").is_some_and(|e| now < e.checked_at)
            {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(10)).await;
        }
        last
    }

    #[tokio::test]
    async fn an_expired_entry_is_kept_without_a_build_until_another_connection_commits() {
        let dir = tempfile::tempdir().expect("dir");
        let path = dir.path().join("c.db");
        let open = || {
            crate::db::Db::open(
                &path,
                std::time::Duration::from_secs(5),
                std::time::Duration::from_secs(60),
            )
        };
        let db = open().await.expect("db");
        let cache = Arc::new(BoardCache::new(Some(db.clone())));
        let builds = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        assert_eq!(settle(&cache, 0, Clock::Drawn, &builds, "v1").await, "v1");
        assert_eq!(builds.load(Ordering::SeqCst), 1);
        // Expired twice over, with nothing committed: served and kept, never built again.
        settle(&cache, TTL_MS + 1, Clock::Drawn, &builds, "v2").await;
        assert_eq!(
            settle(&cache, 3 * TTL_MS, Clock::Drawn, &builds, "v2").await,
            "v1"
        );
        assert_eq!(
            builds.load(Ordering::SeqCst),
            1,
            "an unchanged database needs no build"
        );
        // Another process (its own pool on the same file) commits: the next renewal builds.
        let other = open().await.expect("second process");
        sqlx::query("CREATE TABLE written_elsewhere (x INTEGER)")
            .execute(other.sqlite_pool().expect("sqlite"))
            .await
            .expect("write");
        settle(&cache, 5 * TTL_MS, Clock::Drawn, &builds, "v2").await;
        assert_eq!(
            settle(&cache, 5 * TTL_MS + 1, Clock::Drawn, &builds, "v3").await,
            "v2"
        );
        assert_eq!(builds.load(Ordering::SeqCst), 2);
        // Unchanged, but as old as an entry may be: built again (clock-drawn text renews).
        settle(
            &cache,
            5 * TTL_MS + MAX_KEPT_MS,
            Clock::Drawn,
            &builds,
            "v4",
        )
        .await;
        assert_eq!(
            settle(
                &cache,
                5 * TTL_MS + MAX_KEPT_MS + 1,
                Clock::Drawn,
                &builds,
                "v5"
            )
            .await,
            "v4"
        );
        assert_eq!(builds.load(Ordering::SeqCst), 3);
        other.close().await;
        db.close().await;
    }

    /// The test PostgreSQL's URL (`.ci/run` starts one; in CI its absence fails the test).
    fn postgres_url() -> Option<String> {
        match std::env::var("SLAMBOARD_TEST_DATABASE_URL") {
            Ok(url) if !url.is_empty() => Some(url),
            _ if std::env::var_os("CI").is_some() => {
                panic!("the PostgreSQL cache test needs SLAMBOARD_TEST_DATABASE_URL in CI")
            }
            _ => {
                eprintln!("SKIPPED the PostgreSQL cache test: set SLAMBOARD_TEST_DATABASE_URL");
                None
            }
        }
    }

    #[tokio::test]
    async fn on_postgresql_an_expired_table_is_kept_until_a_write_commits_anywhere() {
        use sqlx::Connection;
        let Some(url) = postgres_url() else {
            return;
        };
        let options = crate::db::Options {
            url: Some(url.clone()),
            path: std::path::PathBuf::new(),
            busy_timeout: std::time::Duration::from_secs(5),
            lifetime: std::time::Duration::from_secs(60),
            max_connections: 4,
            migrate: false,
        };
        let db = crate::db::Db::connect(&options).await.expect("postgres");
        let cache = Arc::new(BoardCache::new(Some(db.clone())));
        let builds = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        assert_eq!(settle(&cache, 0, Clock::Free, &builds, "v1").await, "v1");
        // Reads alone, by anyone, change nothing: never built again. (Another transaction
        // that writes anywhere on the server, autovacuum's say, is a change: the first
        // renewal may build once more.)
        let mut other = sqlx::PgConnection::connect(&url).await.expect("other");
        let mut now = 0;
        for _ in 0..10 {
            sqlx::query("SELECT 1")
                .execute(&mut other)
                .await
                .expect("read");
            now += TTL_MS + 1;
            settle(&cache, now, Clock::Free, &builds, "v2").await;
        }
        let before = builds.load(Ordering::SeqCst);
        assert!(before <= 2, "{before} builds without a write");
        // Another connection commits a write: the next renewal builds.
        sqlx::query("CREATE TEMP TABLE written_elsewhere (x INTEGER)")
            .execute(&mut other)
            .await
            .expect("write");
        now += TTL_MS + 1;
        settle(&cache, now, Clock::Free, &builds, "v3").await;
        assert_eq!(
            settle(&cache, now + 1, Clock::Free, &builds, "v3").await,
            "v3",
            "a commit elsewhere renews the table"
        );
        assert_eq!(builds.load(Ordering::SeqCst), before + 1);
        other.close().await.expect("close");
        db.close().await;
    }

    #[tokio::test]
    async fn a_table_that_draws_nothing_from_the_clock_is_kept_until_a_commit() {
        let dir = tempfile::tempdir().expect("dir");
        let db = crate::db::Db::open(
            &dir.path().join("c.db"),
            std::time::Duration::from_secs(5),
            std::time::Duration::from_secs(60),
        )
        .await
        .expect("db");
        let cache = Arc::new(BoardCache::new(Some(db.clone())));
        let builds = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        assert_eq!(settle(&cache, 0, Clock::Free, &builds, "v1").await, "v1");
        // Ten times as old as a page may be, nothing committed: still the first build.
        for minute in 1..=10 {
            let now = minute * MAX_KEPT_MS;
            settle(&cache, now, Clock::Free, &builds, "v2").await;
            assert_eq!(
                settle(&cache, now + 1, Clock::Free, &builds, "v2").await,
                "v1"
            );
        }
        assert_eq!(
            builds.load(Ordering::SeqCst),
            1,
            "no build without a commit"
        );
        sqlx::query("CREATE TABLE written (x INTEGER)")
            .execute(db.sqlite_pool().expect("sqlite"))
            .await
            .expect("write");
        let now = 11 * MAX_KEPT_MS;
        settle(&cache, now, Clock::Free, &builds, "v3").await;
        assert_eq!(
            settle(&cache, now + 1, Clock::Free, &builds, "v4").await,
            "v3"
        );
        assert_eq!(builds.load(Ordering::SeqCst), 2);
        db.close().await;
    }

    /// The answer of `rendered` to a request with `accept_encoding`: its encoding, body and
    /// whether the compression layer is to leave it alone.
    async fn answer(rendered: &Rendered, accept_encoding: &str) -> (Option<String>, Bytes, bool) {
        let mut request = HeaderMap::new();
        request.insert(
            header::ACCEPT_ENCODING,
            HeaderValue::from_str(accept_encoding).expect("header"),
        );
        let response = rendered.clone().into_response(&request, ());
        assert_eq!(
            response
                .headers()
                .get(header::VARY)
                .map(HeaderValue::as_bytes),
            Some(&b"accept-encoding"[..])
        );
        let encoding = response
            .headers()
            .get(header::CONTENT_ENCODING)
            .map(|v| v.to_str().unwrap_or("?").to_owned());
        let as_is = response.extensions().get::<SendAsIs>().is_some();
        let body = axum::body::to_bytes(response.into_body(), usize::MAX)
            .await
            .expect("body");
        (encoding, body, as_is)
    }

    /// The answers to `accept_encoding` until one comes as gzip (which is returned): each
    /// before it was the table as it is, marked to be sent so.
    async fn until_gzip(rendered: &Rendered, accept_encoding: &str) -> Bytes {
        for _ in 0..2000 {
            match answer(rendered, accept_encoding).await {
                (Some(encoding), gzip, as_is) => {
                    assert_eq!(encoding, "gzip");
                    assert!(!as_is);
                    return gzip;
                }
                (None, body, as_is) => {
                    assert_eq!(&body, rendered.bytes(), "as it is while the gzip is made");
                    assert!(as_is, "not compressed by the layer either");
                }
            }
            tokio::time::sleep(std::time::Duration::from_millis(5)).await;
        }
        panic!("the gzip was never made");
    }

    #[tokio::test]
    async fn a_table_s_gzip_is_made_once_per_build_off_the_request_and_decodes_to_the_table() {
        let cache = Arc::new(BoardCache::default());
        let table: String = (0..200).map(|i| format!("{{\"rank\":{i}}},")).collect();
        let build = |text: String| move || async move { Ok::<_, ()>(Bytes::from(text)) };
        let first = cache
            .get_or_build("k", 0, Clock::Free, build(table.clone()))
            .await
            .expect("built");
        // The first request that accepts gzip does not wait for it: the table as it is.
        let (encoding, body, as_is) = answer(&first, "br;q=1.0, gzip;q=0.5").await;
        assert_eq!((encoding, &body, as_is), (None, first.bytes(), true));
        let gzipped = until_gzip(&first, "br;q=1.0, gzip;q=0.5").await;
        let mut plain = String::new();
        std::io::Read::read_to_string(&mut flate2::read::GzDecoder::new(&gzipped[..]), &mut plain)
            .expect("gzip");
        assert_eq!(plain, table);
        // The next request, served from the cache, gets the very same bytes: not compressed
        // again.
        let again = cache
            .get_or_build("k", 1, Clock::Free, build("never".to_owned()))
            .await
            .expect("cached");
        let (_, second, _) = answer(&again, "gzip").await;
        assert_eq!(second.as_ptr(), gzipped.as_ptr());
        // A rebuild has its own.
        cache.bump();
        let rebuilt = cache
            .get_or_build("k", 2, Clock::Free, build(format!("{table}!")))
            .await
            .expect("rebuilt");
        assert_ne!(until_gzip(&rebuilt, "gzip").await, gzipped);
        // Not asked for (or refused), and under the size worth compressing: as it is, and
        // the layer may encode it as the request asks.
        for refused in ["identity", "gzip;q=0, br", "br", "*;q=0"] {
            let (encoding, body, as_is) = answer(&rebuilt, refused).await;
            assert_eq!(encoding, None, "{refused}");
            assert_eq!(body, rebuilt.bytes(), "{refused}");
            assert!(!as_is, "{refused}");
        }
        let small = cache
            .get_or_build("small", 3, Clock::Free, build("{}".to_owned()))
            .await
            .expect("built");
        assert_eq!(
            answer(&small, "gzip").await,
            (None, Bytes::from("{}"), false)
        );
    }

    #[test]
    fn accept_encoding_is_read_with_its_qualities() {
        let accepts = |value: &str| {
            let mut h = HeaderMap::new();
            h.insert(
                header::ACCEPT_ENCODING,
                HeaderValue::from_str(value).expect("header"),
            );
            accepts_gzip(&h)
        };
        for yes in [
            "gzip",
            "GZIP",
            "gzip, deflate, br, zstd",
            "br;q=1, gzip ; q=0.001",
            "x-gzip",
            "*",
            "br, *;q=0.1",
        ] {
            assert!(accepts(yes), "{yes}");
        }
        for no in [
            "identity",
            "br",
            "gzip;q=0",
            "gzip; q=0.000",
            "*;q=0",
            "gzip;q=0, *",
            "gzip;q=x",
            "",
        ] {
            assert!(!accepts(no), "{no}");
        }
        assert!(!accepts_gzip(&HeaderMap::new()), "no header: identity");
    }
}
