//! Outbound HTTP(S): the TLS provider of the process and the one way its HTTP clients (the
//! command line, remote workers, the S3 client) are built.
//!
//! TLS is rustls on ring with the system's CA certificates (reqwest's rustls-platform-verifier).
//! reqwest is built without a provider of its own, so one must be installed before a client
//! is built; [`client_builder`] does so.

/// Makes rustls on ring the process's TLS provider; a provider installed earlier is kept.
/// rustls deprecates ring's provider for lacking post-quantum key exchange (aws-lc has it);
/// ring is kept for its small build (aws-lc is a large C library).
pub fn install_tls() {
    #[allow(deprecated)]
    let _ = rustls::crypto::ring::default_provider().install_default();
}

/// A client builder with the TLS provider installed.
pub fn client_builder() -> reqwest::ClientBuilder {
    install_tls();
    reqwest::Client::builder()
}

/// A client with reqwest's defaults (no timeouts), for tests and the callers that set a
/// timeout on each request.
///
/// # Panics
/// When the TLS configuration cannot be built (the system's certificates cannot be read).
pub fn client() -> reqwest::Client {
    client_builder()
        .build()
        .expect("an HTTP client with the system's certificates")
}

/// The message of `e` with its causes, as `error sending request: connection refused`:
/// reqwest's own message names the request only, the reason is in its sources.
pub fn describe(e: &(dyn std::error::Error + 'static)) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut next = Some(e);
    while let Some(err) = next {
        let text = err.to_string();
        // Each layer tends to repeat the one below it; keep what is new.
        if !parts.iter().any(|p| p.contains(&text)) {
            parts.push(text);
        }
        next = err.source();
    }
    parts.join(": ")
}

#[cfg(test)]
mod tests {
    #[tokio::test]
    async fn a_refused_connection_names_its_cause() {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map(|a| a.port())
            .expect("a free port");
        let e = super::client()
            .get(format!("http://127.0.0.1:{port}/"))
            .send()
            .await
            .expect_err("nothing listens there");
        let text = super::describe(&e);
        assert!(text.contains("Connection refused"), "{text}");
        assert!(text.contains("error sending request"), "{text}");
    }
}
