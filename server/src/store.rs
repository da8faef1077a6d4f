//! Content-addressed file store in the data directory: `uploads/` for submitted trajectories,
//! `gt/` for ground truth (never served by any route), `tmp/` for uploads in progress.
//! Files are named by their SHA-256; user file names never reach the filesystem.

use std::fs::{self, File};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};
use tempfile::{NamedTempFile, TempPath};

/// What a stored file is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Upload,
    GroundTruth,
}

/// The file store.
#[derive(Debug, Clone)]
pub struct Store {
    root: PathBuf,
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
    /// Opens the store under `data_dir`, creating its folders.
    ///
    /// # Errors
    /// When the folders cannot be created.
    pub fn open(data_dir: &Path) -> io::Result<Self> {
        let root = data_dir.to_path_buf();
        for sub in ["uploads", "gt", "tmp"] {
            fs::create_dir_all(root.join(sub))?;
        }
        Ok(Self { root })
    }

    /// Removes what is left in `tmp/`: uploads that never completed (a crash mid-request),
    /// to which nothing refers. Only the server calls it, at start-up, before it accepts.
    ///
    /// # Errors
    /// When `tmp/` cannot be read.
    pub fn clear_tmp(&self) -> io::Result<usize> {
        let mut n = 0;
        for entry in fs::read_dir(self.root.join("tmp"))?.flatten() {
            if fs::remove_file(entry.path()).is_ok() {
                n += 1;
            }
        }
        Ok(n)
    }

    fn dir(&self, kind: Kind) -> PathBuf {
        self.root.join(match kind {
            Kind::Upload => "uploads",
            Kind::GroundTruth => "gt",
        })
    }

    /// Where the file with this hash lives.
    pub fn path(&self, kind: Kind, sha256: &str) -> PathBuf {
        self.dir(kind)
            .join(&sha256[..2.min(sha256.len())])
            .join(sha256)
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

    /// Moves a temporary file into the store under its hash, durably (file and folder
    /// synced). A file already there is kept: same hash, same content.
    ///
    /// # Errors
    /// I/O errors.
    pub fn persist(&self, kind: Kind, upload: TempUpload) -> io::Result<PathBuf> {
        let dest = self.path(kind, &upload.sha256);
        if dest.exists() {
            return Ok(dest);
        }
        let parent = dest
            .parent()
            .ok_or_else(|| io::Error::other("store path has a parent"))?;
        fs::create_dir_all(parent)?;
        // fsync applies to the file, whichever descriptor asks.
        File::open(&upload.file)?.sync_all()?;
        upload.file.persist(&dest).map_err(|e| e.error)?;
        File::open(parent)?.sync_all()?;
        Ok(dest)
    }

    /// Stores bytes directly (demo data, tests).
    ///
    /// # Errors
    /// I/O errors.
    pub fn put_bytes(&self, kind: Kind, bytes: &[u8]) -> io::Result<String> {
        let upload = self.write_temp(bytes, u64::MAX)?;
        let sha = upload.sha256.clone();
        self.persist(kind, upload)?;
        Ok(sha)
    }
}
