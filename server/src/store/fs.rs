//! The data directory as the file store: `uploads/` and `gt/` beside the database.

use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};

use futures_util::future::BoxFuture;
use tempfile::TempPath;

use super::BlobStore;

/// Files in the data directory, written durably: the file synced, renamed into place, and its
/// folder synced, so an acknowledged upload survives a power cut.
#[derive(Debug)]
pub struct FsBlobs {
    root: PathBuf,
}

impl FsBlobs {
    /// Opens (creating) `uploads/` and `gt/` under `root`.
    ///
    /// # Errors
    /// When the folders cannot be created.
    pub fn open(root: &Path) -> io::Result<Self> {
        for sub in ["uploads", "gt"] {
            std::fs::create_dir_all(root.join(sub))?;
        }
        Ok(Self {
            root: root.to_path_buf(),
        })
    }

    fn persist(dest: &Path, file: TempPath) -> io::Result<()> {
        if dest.exists() {
            // Same hash, same content.
            return Ok(());
        }
        let parent = dest
            .parent()
            .ok_or_else(|| io::Error::other("store path has a parent"))?;
        std::fs::create_dir_all(parent)?;
        // fsync applies to the file, whichever descriptor asks.
        File::open(&file)?.sync_all()?;
        file.persist(dest).map_err(|e| e.error)?;
        File::open(parent)?.sync_all()
    }
}

impl BlobStore for FsBlobs {
    fn put<'a>(
        &'a self,
        key: &'a str,
        file: TempPath,
    ) -> BoxFuture<'a, io::Result<Option<TempPath>>> {
        let dest = self.root.join(key);
        Box::pin(async move {
            tokio::task::spawn_blocking(move || Self::persist(&dest, file))
                .await
                .map_err(io::Error::other)??;
            Ok(None)
        })
    }

    fn fetch<'a>(&'a self, key: &'a str, dest: &'a mut File) -> BoxFuture<'a, io::Result<()>> {
        Box::pin(async move {
            let mut src = File::open(self.root.join(key))?;
            io::copy(&mut src, dest).map(drop)
        })
    }

    fn exists<'a>(&'a self, key: &'a str) -> BoxFuture<'a, io::Result<bool>> {
        Box::pin(async move { Ok(self.root.join(key).exists()) })
    }

    fn local_path(&self, key: &str) -> Option<PathBuf> {
        Some(self.root.join(key))
    }

    fn describe(&self) -> String {
        "fs".into()
    }
}
