//! Reading multipart uploads: file fields are streamed to temporary files in the store
//! (never to a path named by the user), text fields are collected with a size limit.

use std::collections::HashMap;
use std::io::Write;

use axum::extract::Multipart;
use axum::extract::multipart::{Field, MultipartError};
use axum::http::StatusCode;

use sha2::{Digest, Sha256};

use crate::error::ApiError;
use crate::store::{Store, TempUpload};
use crate::upload::IncomingFile;

/// Largest text field.
pub const MAX_TEXT_FIELD: usize = 16 * 1024;
/// Most parts in one body: a zip's 500 entries arrive as one part, files sent one per part
/// are one per sequence, and the metadata is a dozen fields.
pub const MAX_PARTS: usize = 600;

/// A parsed multipart body.
#[derive(Debug, Default)]
pub struct Form {
    /// Files by field name, in order.
    pub files: Vec<(String, IncomingFile)>,
    pub text: HashMap<String, String>,
}

impl Form {
    /// A text field, trimmed; empty when absent.
    pub fn text(&self, name: &str) -> String {
        self.text
            .get(name)
            .map(|s| s.trim().to_owned())
            .unwrap_or_default()
    }

    /// Takes the files of field `name`.
    pub fn take_files(&mut self, name: &str) -> Vec<IncomingFile> {
        let (matching, rest): (Vec<_>, Vec<_>) = std::mem::take(&mut self.files)
            .into_iter()
            .partition(|(n, _)| n == name);
        self.files = rest;
        matching.into_iter().map(|(_, f)| f).collect()
    }
}

fn multipart_error(e: &MultipartError) -> ApiError {
    let text = e.body_text();
    if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
        ApiError::PayloadTooLarge("the upload is larger than this server accepts".into())
    } else if text.contains("timed out") || text.contains("timeout") {
        ApiError::BadRequest("the upload stalled: no data arrived within the body timeout".into())
    } else {
        ApiError::BadRequest(format!("malformed multipart body: {}", e.body_text()))
    }
}

/// Streams one file part to a temporary file, hashing it on the way; the file is closed
/// when the part ends, so a request's parts hold no descriptors.
async fn save_file(store: &Store, mut field: Field<'_>) -> Result<TempUpload, ApiError> {
    let tmp = store.temp().map_err(crate::error::storage_error)?;
    let mut writer = std::io::BufWriter::new(tmp.reopen().map_err(crate::error::storage_error)?);
    let mut hasher = Sha256::new();
    let mut size = 0u64;
    while let Some(chunk) = field.chunk().await.map_err(|e| multipart_error(&e))? {
        hasher.update(&chunk);
        size += chunk.len() as u64;
        writer
            .write_all(&chunk)
            .map_err(crate::error::storage_error)?;
    }
    writer.flush().map_err(crate::error::storage_error)?;
    drop(writer);
    Ok(Store::finished(tmp, hasher, size))
}

/// Reads every field. Any field with a file name is a file; the rest are text.
///
/// # Errors
/// 413 over the route's body limit or [`MAX_PARTS`] parts, 400 for a malformed body or
/// non-UTF-8 text, 422 for a text field over [`MAX_TEXT_FIELD`] (found while it is read, not
/// after buffering it whole).
pub async fn read(store: &Store, mut multipart: Multipart) -> Result<Form, ApiError> {
    let mut form = Form::default();
    let mut parts = 0usize;
    while let Some(mut field) = multipart
        .next_field()
        .await
        .map_err(|e| multipart_error(&e))?
    {
        parts += 1;
        if parts > MAX_PARTS {
            return Err(ApiError::PayloadTooLarge(format!(
                "the upload has more than {MAX_PARTS} parts"
            )));
        }
        let name = field.name().unwrap_or_default().to_owned();
        if let Some(file_name) = field.file_name().map(str::to_owned) {
            let upload = save_file(store, field).await?;
            // A browser sends an empty, unnamed part for a file input left empty.
            if file_name.is_empty() && upload.size == 0 {
                continue;
            }
            form.files.push((
                name,
                IncomingFile {
                    name: file_name,
                    upload,
                },
            ));
        } else {
            let mut bytes = Vec::new();
            while let Some(chunk) = field.chunk().await.map_err(|e| multipart_error(&e))? {
                if bytes.len() + chunk.len() > MAX_TEXT_FIELD {
                    return Err(ApiError::Unprocessable(format!(
                        "field '{name}' is longer than {MAX_TEXT_FIELD} bytes"
                    )));
                }
                bytes.extend_from_slice(&chunk);
            }
            let text = String::from_utf8(bytes)
                .map_err(|_| ApiError::BadRequest(format!("field '{name}' is not UTF-8 text")))?;
            form.text.insert(name, text);
        }
    }
    Ok(form)
}

/// The multipart extractor, with its rejections (no or bad boundary, wrong content type) in
/// the JSON error envelope.
#[derive(Debug)]
pub struct Upload(pub Multipart);

/// Reads what is left of a multipart body and drops it (within the route's body limits):
/// for an answer decided before the body is needed (an `Idempotency-Key` seen before). A
/// server that answers and closes while the client still sends makes a balancer streaming
/// the body (nginx with `proxy_request_buffering off`) fail the exchange with a 502, or the
/// client see a reset instead of the answer; read to its end, the body is no such hazard. A
/// body that breaks off or is refused on the way ends the reading, not the answer.
pub async fn drain(mut body: Multipart) {
    while let Ok(Some(mut field)) = body.next_field().await {
        while let Ok(Some(_)) = field.chunk().await {}
    }
}

impl<S: Send + Sync> axum::extract::FromRequest<S> for Upload {
    type Rejection = ApiError;

    async fn from_request(req: axum::extract::Request, state: &S) -> Result<Self, ApiError> {
        Multipart::from_request(req, state)
            .await
            .map(Self)
            .map_err(|r| {
                ApiError::BadRequest(format!(
                    "send the upload as multipart/form-data: {}",
                    r.body_text()
                ))
            })
    }
}
