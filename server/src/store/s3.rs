//! An S3 bucket (AWS, Garage, MinIO, Ceph RGW...) as the file store, through `object_store`.
//!
//! Credentials come from the standard `AWS_*` variables (`AWS_ACCESS_KEY_ID`,
//! `AWS_SECRET_ACCESS_KEY`, `AWS_SESSION_TOKEN`, `AWS_REGION`...). Every request is bounded
//! by `--s3-timeout-s` (T, 15 s by default): connecting and each read wait at most T/4, retries
//! start only within T/2, and a question that must answer at once (does an object exist, is
//! the bucket there) is cut off at T. A store that refuses, fails or hangs is then an error,
//! never a panic: an upload is answered 503 ("cannot store files"), a job is given back to the
//! queue. At start-up `serve` and `worker` list the bucket once ([`S3Blobs::check`]) and
//! refuse to start, naming the bucket and the error, when that fails. No object gets a public
//! or pre-signed URL: ground truth is read by the processes' own credentials only.

use std::fs::File;
use std::io::{self, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use futures_util::StreamExt;
use futures_util::future::BoxFuture;
use object_store::aws::AmazonS3Builder;
use object_store::path::Path as ObjectPath;
use object_store::{ClientOptions, ObjectStore, ObjectStoreExt, RetryConfig};
use tempfile::TempPath;

use super::BlobStore;

/// Where the bucket is, from `--store s3://BUCKET[/PREFIX]` and the `--s3-*` options.
#[derive(Debug, Clone, Default)]
pub struct S3Options {
    pub bucket: String,
    /// Folder inside the bucket ("" for its root).
    pub prefix: String,
    /// `http(s)://host:port` of an S3-compatible server; AWS itself when `None`.
    pub endpoint: Option<String>,
    pub region: Option<String>,
    /// Allow plain `http://` endpoints (test servers, a private network).
    pub allow_http: bool,
    /// The bound of one request, retries included (`--s3-timeout-s`).
    pub timeout: Duration,
}

/// Files in an S3 bucket.
#[derive(Debug)]
pub struct S3Blobs {
    store: Arc<dyn ObjectStore>,
    options: S3Options,
}

impl S3Blobs {
    /// Builds the client (no request is sent yet).
    ///
    /// # Errors
    /// A message naming what is wrong with the options or the credentials.
    pub fn new(options: S3Options) -> Result<Self, String> {
        crate::outbound::install_tls();
        let mut builder = AmazonS3Builder::from_env()
            .with_bucket_name(&options.bucket)
            .with_allow_http(options.allow_http)
            .with_retry(RetryConfig {
                max_retries: 3,
                retry_timeout: options.timeout / 2,
                ..RetryConfig::default()
            })
            .with_client_options(
                ClientOptions::new()
                    .with_allow_http(options.allow_http)
                    .with_connect_timeout(options.timeout / 4)
                    .with_read_timeout(options.timeout / 4)
                    // A large file moves in parts of 10 MiB; a part that takes this long
                    // is given up (and retried).
                    .with_timeout(Duration::from_secs(300)),
            );
        if let Some(endpoint) = &options.endpoint {
            builder = builder
                .with_endpoint(endpoint)
                .with_virtual_hosted_style_request(false);
        }
        if let Some(region) = &options.region {
            builder = builder.with_region(region);
        }
        let store = builder
            .build()
            .map_err(|e| format!("S3 store s3://{}: {e}", options.bucket))?;
        Ok(Self {
            store: Arc::new(store),
            options,
        })
    }

    fn path(&self, key: &str) -> ObjectPath {
        if self.options.prefix.is_empty() {
            ObjectPath::from(key)
        } else {
            ObjectPath::from(format!("{}/{key}", self.options.prefix))
        }
    }

    async fn upload(&self, path: &ObjectPath, file: &TempPath) -> io::Result<()> {
        let size = tokio::fs::metadata(file).await?.len();
        if size <= PART {
            let bytes = tokio::fs::read(file).await?;
            self.store.put(path, bytes.into()).await?;
            return Ok(());
        }
        // Multipart past one part; a failed upload is aborted (its parts deleted), and a
        // failed abort leaves parts that the bucket's lifecycle rule removes: an error either
        // way, never a panic.
        let upload = self.store.put_multipart(path).await?;
        let mut writer = object_store::WriteMultipart::new_with_chunk_size(
            upload,
            usize::try_from(PART).unwrap_or(usize::MAX),
        );
        let sent = async {
            let mut src = tokio::fs::File::open(file).await?;
            let mut buf = vec![0; 1 << 20];
            loop {
                let n = tokio::io::AsyncReadExt::read(&mut src, &mut buf).await?;
                if n == 0 {
                    return Ok::<_, io::Error>(());
                }
                writer.wait_for_capacity(2).await?;
                writer.write(&buf[..n]);
            }
        }
        .await;
        match sent {
            Ok(()) => {
                writer.finish().await?;
                Ok(())
            }
            Err(e) => {
                if let Err(abort) = writer.abort().await {
                    tracing::warn!(error = %abort, key = %path, "cannot abort a failed multipart upload");
                }
                Err(e)
            }
        }
    }

    /// The bound of a question that must be answered at once.
    async fn bounded<T>(
        &self,
        what: impl std::future::Future<Output = object_store::Result<T>>,
    ) -> io::Result<T> {
        match tokio::time::timeout(self.options.timeout, what).await {
            Ok(done) => done.map_err(io::Error::other),
            Err(_) => Err(io::Error::new(
                io::ErrorKind::TimedOut,
                format!(
                    "{} did not answer within {} s",
                    self.describe(),
                    self.options.timeout.as_secs()
                ),
            )),
        }
    }

    /// Lists the prefix's first level once: an error names the bucket and what S3 said (no
    /// such bucket, bad credentials, no answer).
    ///
    /// # Errors
    /// That error.
    pub async fn check(&self) -> io::Result<()> {
        let prefix = (!self.options.prefix.is_empty())
            .then(|| ObjectPath::from(self.options.prefix.as_str()));
        self.bounded(self.store.list_with_delimiter(prefix.as_ref()))
            .await
            .map(drop)
            .map_err(|e| io::Error::new(e.kind(), format!("{}: {e}", self.describe())))
    }
}

/// Files up to this size go in one request; larger ones in parts of this size.
const PART: u64 = 10 * 1024 * 1024;

impl BlobStore for S3Blobs {
    fn put<'a>(
        &'a self,
        key: &'a str,
        file: TempPath,
    ) -> BoxFuture<'a, io::Result<Option<TempPath>>> {
        Box::pin(async move {
            let path = self.path(key);
            // Same key, same bytes: an object already there is not sent again.
            if !self.exists(key).await? {
                self.upload(&path, &file).await?;
            }
            Ok(Some(file))
        })
    }

    fn fetch<'a>(&'a self, key: &'a str, dest: &'a mut File) -> BoxFuture<'a, io::Result<()>> {
        Box::pin(async move {
            let mut stream = self.store.get(&self.path(key)).await?.into_stream();
            while let Some(chunk) = stream.next().await {
                dest.write_all(&chunk?)?;
            }
            dest.flush()
        })
    }

    fn exists<'a>(&'a self, key: &'a str) -> BoxFuture<'a, io::Result<bool>> {
        Box::pin(async move {
            let path = self.path(key);
            let asked = async {
                match self.store.head(&path).await {
                    Ok(_) => Ok(true),
                    Err(object_store::Error::NotFound { .. }) => Ok(false),
                    Err(e) => Err(e),
                }
            };
            self.bounded(asked).await
        })
    }

    fn local_path(&self, _: &str) -> Option<PathBuf> {
        None
    }

    fn check(&self) -> BoxFuture<'_, io::Result<()>> {
        Box::pin(S3Blobs::check(self))
    }

    fn describe(&self) -> String {
        if self.options.prefix.is_empty() {
            format!("s3://{}", self.options.bucket)
        } else {
            format!("s3://{}/{}", self.options.bucket, self.options.prefix)
        }
    }
}
