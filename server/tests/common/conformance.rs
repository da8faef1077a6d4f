//! Every JSON answer of an API route that a test receives is checked against its operation's
//! response schema in the served OpenAPI document (`GET /api/openapi.json`): the documented
//! success status with its schema, any other status with the error envelope (`default`), so
//! that the document cannot drift from what the API sends. A mismatch fails the test that
//! received the answer, naming the operation and what differs.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use axum::http::{HeaderMap, Method, StatusCode, header};
use serde_json::Value;

/// The served document.
fn document() -> &'static Value {
    static DOC: OnceLock<Value> = OnceLock::new();
    DOC.get_or_init(slamboard_server::routes::openapi)
}

/// The documented path template of `path` (`/api/v1/tracks/{track}` for
/// `/api/v1/tracks/t`): the one with the most literal segments among those that match.
pub fn template(path: &str) -> Option<&'static str> {
    let segments: Vec<&str> = path.split('/').collect();
    document()["paths"]
        .as_object()?
        .keys()
        .filter_map(|t| {
            let parts: Vec<&str> = t.split('/').collect();
            if parts.len() != segments.len() {
                return None;
            }
            let mut literal = 0;
            for (p, s) in parts.iter().zip(&segments) {
                if p.starts_with('{') && p.ends_with('}') {
                    if s.is_empty() {
                        return None;
                    }
                } else if p == s {
                    literal += 1;
                } else {
                    return None;
                }
            }
            Some((literal, t.as_str()))
        })
        .max_by_key(|(literal, _)| *literal)
        .map(|(_, t)| t)
}

type Validators = Mutex<HashMap<(String, String, String), Arc<jsonschema::Validator>>>;

/// The validator of one response schema, with the document's components beside it so that
/// its `#/components/schemas/...` references resolve.
fn validator(
    template: &str,
    method: &str,
    key: &str,
    schema: &Value,
) -> Arc<jsonschema::Validator> {
    static CACHE: OnceLock<Validators> = OnceLock::new();
    let cache = CACHE.get_or_init(Validators::default);
    let id = (template.to_owned(), method.to_owned(), key.to_owned());
    if let Some(v) = cache
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .get(&id)
    {
        return Arc::clone(v);
    }
    let root = serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "components": document()["components"],
        "allOf": [schema],
    });
    let compiled =
        Arc::new(jsonschema::draft202012::new(&root).unwrap_or_else(|e| {
            panic!("{method} {template} {key}: the schema does not compile: {e}")
        }));
    cache
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .insert(id, Arc::clone(&compiled));
    compiled
}

/// Checks one answer; panics with what differs when it does not conform.
pub fn check(method: &Method, uri: &str, status: StatusCode, headers: &HeaderMap, body: &[u8]) {
    let path = uri.split('?').next().unwrap_or(uri);
    if !path.starts_with("/api/") {
        return;
    }
    let json = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|t| t.starts_with("application/json"));
    // A compressed answer is checked by the tests that decode it.
    if !json || headers.contains_key(header::CONTENT_ENCODING) {
        return;
    }
    let Some(template) = template(path) else {
        // No documented route has this shape: the fallback's 404, checked below as an error.
        assert!(
            status.is_client_error(),
            "{method} {path}: {status} from a path the document does not have"
        );
        return;
    };
    let method_key = method.as_str().to_lowercase();
    let Some(op) = document()["paths"][template].get(&method_key) else {
        // A method the route does not take: 405, no JSON schema of its own.
        return;
    };
    let responses = &op["responses"];
    let key = status.as_str();
    let schema = match responses.get(key) {
        Some(r) => &r["content"]["application/json"]["schema"],
        None => {
            assert!(
                !status.is_success(),
                "{method} {template}: answered {status}, but the document says it answers {} on success",
                responses
                    .as_object()
                    .map(|m| m
                        .keys()
                        .filter(|k| *k != "default")
                        .cloned()
                        .collect::<Vec<_>>()
                        .join(", "))
                    .unwrap_or_default()
            );
            &responses["default"]["content"]["application/json"]["schema"]
        }
    };
    assert!(
        !schema.is_null(),
        "{method} {template} {status}: the document gives no JSON schema for a JSON answer"
    );
    let instance: Value = serde_json::from_slice(body).unwrap_or_else(|e| {
        panic!("{method} {path} {status}: application/json that is not JSON ({e})")
    });
    let v = validator(template, &method_key, key, schema);
    let errors: Vec<String> = v
        .iter_errors(&instance)
        .take(5)
        .map(|e| format!("at {}: {e}", e.instance_path()))
        .collect();
    assert!(
        errors.is_empty(),
        "{method} {path} {status} does not match its schema in the OpenAPI document:\n  {}\nanswer: {}",
        errors.join("\n  "),
        String::from_utf8_lossy(&body[..body.len().min(2000)])
    );
}
