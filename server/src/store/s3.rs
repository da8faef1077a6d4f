//! An S3 bucket (AWS, Garage, MinIO, Ceph RGW...) as the file store, through `object_store`.
//!
//! Credentials come from the standard `AWS_*` variables (`AWS_ACCESS_KEY_ID`,
//! `AWS_SECRET_ACCESS_KEY`, `AWS_SESSION_TOKEN`, `AWS_REGION`...). Requests retry a few times
//! within 15 s, then fail: an upload is then answered 503 ("cannot store files"), a job is
//! given back to the queue. No object gets a public or pre-signed URL: ground truth is read
//! by the processes' own credentials only.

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
use tokio::io::AsyncWriteExt;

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
}

/// Makes rustls on ring the process's TLS provider (an S3 client needs one); a provider
/// installed earlier is kept. rustls deprecates ring's provider for lacking post-quantum key
/// exchange (aws-lc has it); ring is kept for its small build (aws-lc is a large C library).
pub fn install_tls() {
    #[allow(deprecated)]
    let _ = rustls::crypto::ring::default_provider().install_default();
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
        install_tls();
        let mut builder = AmazonS3Builder::from_env()
            .with_bucket_name(&options.bucket)
            .with_allow_http(options.allow_http)
            .with_retry(RetryConfig {
                max_retries: 3,
                retry_timeout: Duration::from_secs(15),
                ..RetryConfig::default()
            })
            .with_client_options(
                ClientOptions::new()
                    .with_allow_http(options.allow_http)
                    .with_connect_timeout(Duration::from_secs(5))
                    .with_timeout(Duration::from_secs(120)),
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
        let mut src = tokio::fs::File::open(file).await?;
        // Multipart past 10 MiB, one request below.
        let mut dest =
            object_store::buffered::BufWriter::new(Arc::clone(&self.store), path.clone());
        let copied = tokio::io::copy(&mut src, &mut dest).await;
        let done = match copied {
            Ok(_) => dest.shutdown().await,
            Err(e) => Err(e),
        };
        if done.is_err() {
            let _ = dest.abort().await;
        }
        done
    }
}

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
            match self.store.head(&self.path(key)).await {
                Ok(_) => Ok(true),
                Err(object_store::Error::NotFound { .. }) => Ok(false),
                Err(e) => Err(e.into()),
            }
        })
    }

    fn local_path(&self, _: &str) -> Option<PathBuf> {
        None
    }

    fn describe(&self) -> String {
        if self.options.prefix.is_empty() {
            format!("s3://{}", self.options.bucket)
        } else {
            format!("s3://{}/{}", self.options.bucket, self.options.prefix)
        }
    }
}
