//! Content-addressed file store: submitted trajectories (`uploads/`) and ground truth (`gt/`,
//! served by no route but the worker API's, to the worker holding the job), named by their
//! SHA-256; user file names never reach a path.
//!
//! Where the files live is a [`BlobStore`]: the data directory ([`fs::FsBlobs`], the default)
//! or an S3 bucket (`s3::S3Blobs`, `--store s3://BUCKET[/PREFIX]`), with the same keys
//! (`uploads/ab/<sha256>`, `gt/ab/<sha256>`), so `aws s3 sync DATA_DIR/uploads s3://B/uploads`
//! moves a deployment. The data directory always holds `tmp/` (uploads in progress: they are
//! unzipped and parsed locally before anything is stored) and, with a remote backend, `cache/`:
//! local copies of objects, named by hash and verified on download, so never stale, bounded by
//! `--cache-limit-mb` with the least recently used copy removed first.
//!
//! The evaluator and the plots read paths: [`Store::path`] is where a file is readable, once
//! [`Store::ensure`] has fetched it (a no-op for the data directory).

pub mod fs;
#[cfg(feature = "s3")]
pub mod s3;

use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use futures_util::future::BoxFuture;
use sha2::{Digest, Sha256};
use tempfile::{NamedTempFile, TempPath};

/// What a stored file is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    Upload,
    GroundTruth,
}

impl Kind {
    fn folder(self) -> &'static str {
        match self {
            Self::Upload => "uploads",
            Self::GroundTruth => "gt",
        }
    }
}

/// The key of a file: `uploads/ab/<sha256>` or `gt/ab/<sha256>`.
pub fn key(kind: Kind, sha256: &str) -> String {
    format!(
        "{}/{}/{sha256}",
        kind.folder(),
        &sha256[..2.min(sha256.len())]
    )
}

/// Where stored files live. Files are immutable and named by content, so a put of a key that
/// exists is harmless (same bytes) and a backend needs no conditional writes.
pub trait BlobStore: Send + Sync + std::fmt::Debug {
    /// Stores the temporary file under `key`, durably when it returns `Ok`. Gives the file
    /// back when it is still a local copy (a remote backend), `None` when it was moved into
    /// place.
    fn put<'a>(
        &'a self,
        key: &'a str,
        file: TempPath,
    ) -> BoxFuture<'a, io::Result<Option<TempPath>>>;
    /// Writes the object's bytes into `dest` (an open temporary file); `NotFound` when absent.
    fn fetch<'a>(
        &'a self,
        key: &'a str,
        dest: &'a mut std::fs::File,
    ) -> BoxFuture<'a, io::Result<()>>;
    /// Whether the object exists.
    fn exists<'a>(&'a self, key: &'a str) -> BoxFuture<'a, io::Result<bool>>;
    /// The path of the object when the backend is a local folder (read in place, no cache).
    fn local_path(&self, key: &str) -> Option<PathBuf>;
    /// How the backend is named in logs (`fs`, `s3://bucket/prefix`).
    fn describe(&self) -> String;
    /// Whether the backend answers and may be read (the bucket exists, the credentials are
    /// good): at start-up and for `/readyz`. A local folder has nothing to ask.
    fn check(&self) -> BoxFuture<'_, io::Result<()>> {
        Box::pin(async { Ok(()) })
    }
}

/// The file store.
#[derive(Debug, Clone)]
pub struct Store {
    root: PathBuf,
    blobs: Arc<dyn BlobStore>,
    /// Local copies of a remote backend's objects.
    cache: Option<Arc<Cache>>,
}

/// A file written to `tmp/`, with its hash and size.
#[derive(Debug)]
pub struct TempUpload {
    /// The file, closed (so that many uploads hold no descriptors), deleted when dropped.
    file: TempPath,
    pub sha256: String,
    pub size: u64,
}

impl TempUpload {
    /// Where the bytes are, while this value lives.
    pub fn path(&self) -> &Path {
        &self.file
    }
}

impl Store {
    /// Opens the store in the data directory `data_dir`, creating its folders.
    ///
    /// # Errors
    /// When the folders cannot be created.
    pub fn open(data_dir: &Path) -> io::Result<Self> {
        std::fs::create_dir_all(data_dir.join("tmp"))?;
        Ok(Self {
            root: data_dir.to_path_buf(),
            blobs: Arc::new(fs::FsBlobs::open(data_dir)?),
            cache: None,
        })
    }

    /// Opens a store whose files live in `blobs`, with `data_dir` holding `tmp/` and a cache
    /// of at most `cache_limit` bytes.
    ///
    /// # Errors
    /// When the folders cannot be created or read.
    pub fn remote(
        data_dir: &Path,
        blobs: Arc<dyn BlobStore>,
        cache_limit: u64,
    ) -> io::Result<Self> {
        std::fs::create_dir_all(data_dir.join("tmp"))?;
        let cache = Cache::open(data_dir.join("cache"), cache_limit)?;
        Ok(Self {
            root: data_dir.to_path_buf(),
            blobs,
            cache: Some(Arc::new(cache)),
        })
    }

    /// How the backend is named in logs.
    pub fn describe(&self) -> String {
        self.blobs.describe()
    }

    /// Whether the backend answers (see [`BlobStore::check`]).
    ///
    /// # Errors
    /// What the backend said, naming it.
    pub async fn check(&self) -> io::Result<()> {
        self.blobs.check().await
    }

    /// Whether files live outside the data directory (a bucket): the data directory is then
    /// this process's scratch space, and must not be shared.
    pub fn is_remote(&self) -> bool {
        self.cache.is_some()
    }

    /// Removes what is left in `tmp/`: uploads that never completed (a crash mid-request),
    /// to which nothing refers. Only the server calls it, at start-up, before it accepts.
    ///
    /// # Errors
    /// When `tmp/` cannot be read.
    pub fn clear_tmp(&self) -> io::Result<usize> {
        let mut n = 0;
        for entry in std::fs::read_dir(self.root.join("tmp"))?.flatten() {
            if std::fs::remove_file(entry.path()).is_ok() {
                n += 1;
            }
        }
        Ok(n)
    }

    /// Where the file with this hash is readable (after [`Store::ensure`] for a remote
    /// backend).
    pub fn path(&self, kind: Kind, sha256: &str) -> PathBuf {
        let key = key(kind, sha256);
        match &self.cache {
            Some(cache) => cache.root.join(key),
            None => self
                .blobs
                .local_path(&key)
                .unwrap_or_else(|| self.root.join(key)),
        }
    }

    /// Makes the files readable at [`Store::path`]: downloads the ones a remote backend's
    /// cache lacks (verifying each against its hash). Nothing to do for the data directory.
    ///
    /// # Errors
    /// When an object is missing, fails its hash, or cannot be fetched or written.
    pub async fn ensure(&self, files: &[(Kind, &str)]) -> io::Result<()> {
        let Some(cache) = &self.cache else {
            return Ok(());
        };
        for &(kind, sha) in files {
            let key = key(kind, sha);
            if cache.touch(&key) {
                continue;
            }
            let mut tmp = self.temp()?;
            self.blobs.fetch(&key, tmp.as_file_mut()).await?;
            let (tmp, got) = tokio::task::spawn_blocking(move || {
                let got = hash_file(tmp.path())?;
                Ok::<_, io::Error>((tmp, got))
            })
            .await
            .map_err(io::Error::other)??;
            if got != sha {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidData,
                    format!("object {key} has hash {got}, not its name"),
                ));
            }
            cache.adopt(&key, tmp.into_temp_path())?;
        }
        Ok(())
    }

    /// A new temporary file in `tmp/`.
    ///
    /// # Errors
    /// When it cannot be created.
    pub fn temp(&self) -> io::Result<NamedTempFile> {
        NamedTempFile::new_in(self.root.join("tmp"))
    }

    /// Copies `reader` into a temporary file, hashing it; fails with `InvalidData` past `limit`
    /// bytes.
    ///
    /// # Errors
    /// I/O errors, or `limit` exceeded.
    pub fn write_temp(&self, mut reader: impl Read, limit: u64) -> io::Result<TempUpload> {
        let mut file = self.temp()?;
        let mut hasher = Sha256::new();
        let mut buf = vec![0u8; 64 * 1024];
        let mut size = 0u64;
        loop {
            let n = reader.read(&mut buf)?;
            if n == 0 {
                break;
            }
            size += n as u64;
            if size > limit {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidData,
                    format!("larger than {limit} bytes"),
                ));
            }
            hasher.update(&buf[..n]);
            file.write_all(&buf[..n])?;
        }
        Ok(Self::finished(file, hasher, size))
    }

    /// A temporary file written and hashed by the caller (streamed uploads), closed.
    pub fn finished(file: NamedTempFile, hasher: Sha256, size: u64) -> TempUpload {
        TempUpload {
            file: file.into_temp_path(),
            sha256: hex::encode(hasher.finalize()),
            size,
        }
    }

    /// Stores a temporary file under its hash, durably (in the data directory: file and
    /// folder synced; in a bucket: acknowledged by it). With a remote backend the file is
    /// also kept in the local cache.
    ///
    /// # Errors
    /// I/O or object-store errors.
    pub async fn persist(&self, kind: Kind, upload: TempUpload) -> io::Result<()> {
        let key = key(kind, &upload.sha256);
        if let Some(local) = self.blobs.put(&key, upload.file).await?
            && let Some(cache) = &self.cache
        {
            cache.adopt(&key, local)?;
        }
        Ok(())
    }

    /// Stores bytes directly (demo data, tests).
    ///
    /// # Errors
    /// I/O errors.
    pub async fn put_bytes(&self, kind: Kind, bytes: &[u8]) -> io::Result<String> {
        let upload = self.write_temp(bytes, u64::MAX)?;
        let sha = upload.sha256.clone();
        self.persist(kind, upload).await?;
        Ok(sha)
    }

    /// Whether the file with this hash is stored (in the backend, not the cache).
    ///
    /// # Errors
    /// When the backend cannot be asked.
    pub async fn exists(&self, kind: Kind, sha256: &str) -> io::Result<bool> {
        self.blobs.exists(&key(kind, sha256)).await
    }
}

fn hash_file(path: &Path) -> io::Result<String> {
    let mut file = std::fs::File::open(path)?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        match io::Read::read(&mut file, &mut buf) {
            Ok(0) => break,
            Ok(n) => hasher.update(&buf[..n]),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(hex::encode(hasher.finalize()))
}

/// Local copies of remote objects, least recently used removed first past the limit. The
/// newest copy is never removed, so one file larger than the limit still works.
#[derive(Debug)]
struct Cache {
    root: PathBuf,
    limit: u64,
    index: Mutex<CacheIndex>,
}

#[derive(Debug)]
struct CacheIndex {
    /// Key to size, most recently used first.
    lru: lru::LruCache<String, u64>,
    bytes: u64,
}

impl Cache {
    /// Opens the cache folder, indexing the copies a previous run left (oldest first).
    fn open(root: PathBuf, limit: u64) -> io::Result<Self> {
        std::fs::create_dir_all(&root)?;
        let mut found = Vec::new();
        for folder in ["uploads", "gt"] {
            let Ok(shards) = std::fs::read_dir(root.join(folder)) else {
                continue;
            };
            for shard in shards.flatten() {
                for entry in std::fs::read_dir(shard.path())?.flatten() {
                    let meta = entry.metadata()?;
                    let name = entry.file_name().to_string_lossy().into_owned();
                    let key = format!("{folder}/{}/{name}", shard.file_name().to_string_lossy());
                    found.push((meta.modified().ok(), key, meta.len()));
                }
            }
        }
        found.sort();
        let mut index = CacheIndex {
            lru: lru::LruCache::unbounded(),
            bytes: 0,
        };
        for (_, key, size) in found {
            index.bytes += size;
            index.lru.put(key, size);
        }
        let cache = Self {
            root,
            limit,
            index: Mutex::new(index),
        };
        cache.evict(&mut cache.lock());
        Ok(cache)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, CacheIndex> {
        self.index
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Marks a copy used; false when there is none.
    fn touch(&self, key: &str) -> bool {
        let mut index = self.lock();
        if index.lru.get(key).is_some() {
            if self.root.join(key).exists() {
                return true;
            }
            // Removed behind our back: forget it.
            if let Some(size) = index.lru.pop(key) {
                index.bytes -= size;
            }
        }
        false
    }

    /// Moves a verified local file into the cache as the copy of `key`.
    fn adopt(&self, key: &str, file: TempPath) -> io::Result<()> {
        let dest = self.root.join(key);
        if let Some(parent) = dest.parent() {
            std::fs::create_dir_all(parent)?;
        }
        let size = std::fs::metadata(&file)?.len();
        file.persist(&dest).map_err(|e| e.error)?;
        let mut index = self.lock();
        index.bytes += size;
        if let Some(old) = index.lru.put(key.to_owned(), size) {
            index.bytes -= old;
        }
        self.evict(&mut index);
        Ok(())
    }

    fn evict(&self, index: &mut CacheIndex) {
        while index.bytes > self.limit && index.lru.len() > 1 {
            let Some((key, size)) = index.lru.pop_lru() else {
                break;
            };
            index.bytes -= size;
            let _ = std::fs::remove_file(self.root.join(&key));
        }
    }

    #[cfg(test)]
    fn bytes(&self) -> u64 {
        self.lock().bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A backend in memory, counting downloads.
    #[derive(Debug, Default)]
    struct Memory {
        objects: Mutex<std::collections::HashMap<String, Vec<u8>>>,
        fetches: std::sync::atomic::AtomicUsize,
    }

    impl BlobStore for Memory {
        fn put<'a>(
            &'a self,
            key: &'a str,
            file: TempPath,
        ) -> BoxFuture<'a, io::Result<Option<TempPath>>> {
            Box::pin(async move {
                let bytes = std::fs::read(&file)?;
                self.objects
                    .lock()
                    .expect("lock")
                    .insert(key.to_owned(), bytes);
                Ok(Some(file))
            })
        }
        fn fetch<'a>(
            &'a self,
            key: &'a str,
            dest: &'a mut std::fs::File,
        ) -> BoxFuture<'a, io::Result<()>> {
            Box::pin(async move {
                self.fetches
                    .fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let bytes = self
                    .objects
                    .lock()
                    .expect("lock")
                    .get(key)
                    .cloned()
                    .ok_or_else(|| io::Error::from(io::ErrorKind::NotFound))?;
                dest.write_all(&bytes)
            })
        }
        fn exists<'a>(&'a self, key: &'a str) -> BoxFuture<'a, io::Result<bool>> {
            Box::pin(async move { Ok(self.objects.lock().expect("lock").contains_key(key)) })
        }
        fn local_path(&self, _: &str) -> Option<PathBuf> {
            None
        }
        fn describe(&self) -> String {
            "memory".into()
        }
    }

    fn fetches(m: &Memory) -> usize {
        m.fetches.load(std::sync::atomic::Ordering::SeqCst)
    }

    #[tokio::test]
    async fn a_remote_store_downloads_once_verifies_hashes_and_keeps_its_cache_under_the_limit() {
        let dir = tempfile::tempdir().expect("dir");
        let blobs = Arc::new(Memory::default());
        // Room for two 100-byte files.
        let store = Store::remote(dir.path(), blobs.clone(), 250).expect("store");
        let a = store
            .put_bytes(Kind::Upload, &[b'a'; 100])
            .await
            .expect("a");
        assert!(store.exists(Kind::Upload, &a).await.expect("exists"));
        // The uploading process keeps its copy: no download.
        store.ensure(&[(Kind::Upload, &a)]).await.expect("ensure");
        assert_eq!(fetches(&blobs), 0);
        assert_eq!(
            std::fs::read(store.path(Kind::Upload, &a)).expect("read"),
            [b'a'; 100]
        );

        // Another process (empty cache) downloads it once.
        let other_dir = tempfile::tempdir().expect("dir");
        let other = Store::remote(other_dir.path(), blobs.clone(), 250).expect("store");
        other.ensure(&[(Kind::Upload, &a)]).await.expect("ensure");
        other.ensure(&[(Kind::Upload, &a)]).await.expect("ensure");
        assert_eq!(fetches(&blobs), 1);

        // Past the limit, the least recently used copy goes; it comes back on demand.
        let b = store
            .put_bytes(Kind::Upload, &[b'b'; 100])
            .await
            .expect("b");
        store.ensure(&[(Kind::Upload, &a)]).await.expect("touch a");
        let c = store
            .put_bytes(Kind::GroundTruth, &[b'c'; 100])
            .await
            .expect("c");
        let cache = store.cache.as_ref().expect("cache");
        assert_eq!(cache.bytes(), 200);
        assert!(
            !store.path(Kind::Upload, &b).exists(),
            "b was least recently used"
        );
        assert!(store.path(Kind::Upload, &a).exists());
        assert!(store.path(Kind::GroundTruth, &c).exists());
        store.ensure(&[(Kind::Upload, &b)]).await.expect("b again");
        assert_eq!(
            std::fs::read(store.path(Kind::Upload, &b)).expect("read"),
            [b'b'; 100]
        );

        // A reopened store finds its copies (and the limit) again.
        drop(store);
        let reopened = Store::remote(dir.path(), blobs.clone(), 250).expect("store");
        assert_eq!(reopened.cache.as_ref().expect("cache").bytes(), 200);

        // An object whose bytes do not match its name is refused, and not cached.
        let bad = "0".repeat(64);
        blobs
            .objects
            .lock()
            .expect("lock")
            .insert(key(Kind::Upload, &bad), b"tampered".to_vec());
        let e = other
            .ensure(&[(Kind::Upload, &bad)])
            .await
            .expect_err("hash mismatch");
        assert_eq!(e.kind(), io::ErrorKind::InvalidData);
        assert!(!other.path(Kind::Upload, &bad).exists());
        let missing = "1".repeat(64);
        let e = other
            .ensure(&[(Kind::Upload, &missing)])
            .await
            .expect_err("missing");
        assert_eq!(e.kind(), io::ErrorKind::NotFound);
    }
}
