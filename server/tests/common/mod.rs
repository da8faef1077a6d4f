//! Test harness: a fresh data directory, a manual clock and the real router, driven
//! in-process with `oneshot`.

#![allow(dead_code, reason = "each test binary uses a part of the harness")]

use std::path::PathBuf;
use std::sync::Arc;

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use http_body_util::BodyExt;
use serde_json::Value;
use slamboard_server::clock::ManualClock;
use slamboard_server::config::ServeConfig;
use slamboard_server::queue::Worker;
use slamboard_server::state::AppState;
use tower::ServiceExt;

pub mod conformance;

/// 2026-03-01T12:00:00Z.
pub const T0: i64 = 1_772_366_400_000;

pub fn data(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/real");
    assert!(
        dir.is_dir(),
        "the real test data must be at {}",
        dir.display()
    );
    dir.join(name)
}

pub struct TestApp {
    pub state: AppState,
    pub clock: Arc<ManualClock>,
    _dir: tempfile::TempDir,
}

/// A response: status, headers, body bytes.
pub struct Reply {
    pub status: StatusCode,
    pub headers: axum::http::HeaderMap,
    pub body: Vec<u8>,
}

impl Reply {
    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("JSON body expected ({e}): {}", self.text()))
    }
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }
    /// The `id` of what the request created (a submission, say).
    pub fn id(&self) -> String {
        self.json()["id"]
            .as_str()
            .map(str::to_owned)
            .unwrap_or_else(|| panic!("an id expected: {}", self.text()))
    }
    /// The error envelope's code and message.
    pub fn error(&self) -> (String, String) {
        let v = self.json();
        (
            v["error"]["code"].as_str().unwrap_or_default().to_owned(),
            v["error"]["message"]
                .as_str()
                .unwrap_or_default()
                .to_owned(),
        )
    }
}

/// A multipart body under construction.
#[derive(Default)]
pub struct Multipart {
    parts: Vec<u8>,
}

pub const BOUNDARY: &str = "slamboard-test-boundary-7f3a";

impl Multipart {
    pub fn text(mut self, name: &str, value: &str) -> Self {
        self.parts.extend(
            format!(
                "--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"{name}\"\r\n\r\n{value}\r\n"
            )
            .as_bytes(),
        );
        self
    }
    pub fn file(mut self, name: &str, file_name: &str, bytes: &[u8]) -> Self {
        self.parts.extend(
            format!("--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"{name}\"; filename=\"{file_name}\"\r\nContent-Type: application/octet-stream\r\n\r\n")
                .as_bytes(),
        );
        self.parts.extend(bytes);
        self.parts.extend(b"\r\n");
        self
    }
    pub fn finish(mut self) -> Vec<u8> {
        self.parts.extend(format!("--{BOUNDARY}--\r\n").as_bytes());
        self.parts
    }
}

/// The app served on a real socket of 127.0.0.1 until this is dropped.
pub struct Served {
    pub addr: std::net::SocketAddr,
    _stop: tokio::sync::oneshot::Sender<()>,
}

impl Served {
    pub fn base(&self) -> String {
        format!("http://{}", self.addr)
    }
}

/// The PostgreSQL server the tests run on, when `SLAMBOARD_TEST_ENGINE=postgres`
/// (`SLAMBOARD_TEST_DATABASE_URL` names it; without it those runs fail, never skip). Other
/// runs use a SQLite file.
pub fn postgres_for_tests() -> Option<String> {
    match std::env::var("SLAMBOARD_TEST_ENGINE").as_deref() {
        Ok("postgres") => Some(std::env::var("SLAMBOARD_TEST_DATABASE_URL").expect(
            "SLAMBOARD_TEST_ENGINE=postgres needs SLAMBOARD_TEST_DATABASE_URL (postgres://...)",
        )),
        Ok("sqlite") | Err(_) => None,
        Ok(other) => panic!("SLAMBOARD_TEST_ENGINE must be sqlite or postgres, not {other}"),
    }
}

/// The test PostgreSQL for a test that needs one whatever the engine of the run: with `CI`
/// set, its absence fails the test; elsewhere the test says loudly that it skipped.
pub fn postgres_url_or_skip(test: &str) -> Option<String> {
    match std::env::var("SLAMBOARD_TEST_DATABASE_URL") {
        Ok(url) if !url.is_empty() => Some(url),
        _ if std::env::var_os("CI").is_some() => {
            panic!("{test} needs SLAMBOARD_TEST_DATABASE_URL in CI (.ci/run starts a PostgreSQL)")
        }
        _ => {
            eprintln!("SKIPPED {test}: set SLAMBOARD_TEST_DATABASE_URL=postgres://... to run it");
            None
        }
    }
}

/// A new, empty database on the server of `url`, for one test; its URL.
pub async fn fresh_database(url: &str) -> String {
    use sqlx::Connection;
    let mut admin = sqlx::PgConnection::connect(url)
        .await
        .expect("the test PostgreSQL answers");
    let name = format!("t_{:016x}", rand_u64());
    sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}")))
        .execute(&mut admin)
        .await
        .expect("create the test database");
    let _ = admin.close().await;
    with_database(url, &name)
}

/// `url` (`postgres://user@host:port/db?sslmode=...`) naming database `name` instead, with
/// its parameters (TLS) kept.
pub fn with_database(url: &str, name: &str) -> String {
    let (path, query) = url
        .split_once('?')
        .map_or((url, None), |(p, q)| (p, Some(q)));
    let base = path.rsplit_once('/').map_or(path, |(b, _)| b);
    match query {
        Some(q) => format!("{base}/{name}?{q}"),
        None => format!("{base}/{name}"),
    }
}

/// The database name of a `postgres://` URL.
pub fn database_name(url: &str) -> &str {
    let path = url.split_once('?').map_or(url, |(p, _)| p);
    path.rsplit('/').next().unwrap_or(path)
}

fn rand_u64() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u128(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos()),
    );
    h.finish()
}

impl TestApp {
    /// Serves this app's state over TCP (for what only a socket shows: timeouts, connection
    /// limits, a client program).
    pub async fn serve_tcp(&self) -> Served {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let addr = listener.local_addr().expect("addr");
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let state = self.state.clone();
        tokio::spawn(async move {
            let _ = slamboard_server::serve_state(state, listener, async {
                let _ = rx.await;
            })
            .await;
        });
        Served { addr, _stop: tx }
    }

    pub async fn new() -> Self {
        Self::with_config(|_| {}).await
    }

    pub async fn with_config(f: impl FnOnce(&mut ServeConfig)) -> Self {
        let dir = tempfile::tempdir().expect("temp dir");
        let mut config = ServeConfig::for_data_dir(dir.path().to_path_buf());
        if let Some(url) = postgres_for_tests() {
            config.data.database_url = fresh_database(&url).await;
        }
        f(&mut config);
        let clock = ManualClock::at(T0);
        let state = AppState::open(config, clock.clone())
            .await
            .expect("state opens");
        Self {
            state,
            clock,
            _dir: dir,
        }
    }

    pub fn worker(&self) -> Worker {
        Worker::new(self.state.clone(), "test-worker")
    }

    pub async fn send(&self, req: Request<Body>) -> Reply {
        let (method, uri) = (req.method().clone(), req.uri().to_string());
        let resp = slamboard_server::router(self.state.clone())
            .oneshot(req)
            .await
            .expect("the router answers");
        let status = resp.status();
        let headers = resp.headers().clone();
        let body = resp
            .into_body()
            .collect()
            .await
            .expect("body")
            .to_bytes()
            .to_vec();
        conformance::check(&method, &uri, status, &headers, &body);
        Reply {
            status,
            headers,
            body,
        }
    }

    fn builder(method: &str, path: &str, token: Option<&str>) -> axum::http::request::Builder {
        let mut b = Request::builder().method(method).uri(path);
        if let Some(t) = token {
            b = b.header(header::AUTHORIZATION, format!("Bearer {t}"));
        }
        b
    }

    pub async fn get(&self, path: &str, token: Option<&str>) -> Reply {
        self.send(
            Self::builder("GET", path, token)
                .body(Body::empty())
                .expect("request"),
        )
        .await
    }

    /// `GET /api/v1/submissions/{id}` as `token` sees it, as JSON.
    pub async fn submission(&self, id: &str, token: &str) -> Value {
        self.get(&format!("/api/v1/submissions/{id}"), Some(token))
            .await
            .json()
    }

    /// A new worker token made by the organiser `org` (`body`: its name, tracks): the secret.
    pub async fn worker_token(&self, org: &str, body: Value) -> String {
        let r = self
            .json("POST", "/api/v1/worker-tokens", Some(org), body)
            .await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
        let token = r.json()["token"].as_str().expect("token").to_owned();
        assert!(token.starts_with("slbw_"), "{token}");
        token
    }

    pub async fn json(&self, method: &str, path: &str, token: Option<&str>, body: Value) -> Reply {
        let req = Self::builder(method, path, token)
            .header(header::CONTENT_TYPE, "application/json")
            .body(Body::from(body.to_string()))
            .expect("request");
        self.send(req).await
    }

    pub async fn raw(
        &self,
        method: &str,
        path: &str,
        token: Option<&str>,
        content_type: &str,
        body: Vec<u8>,
    ) -> Reply {
        let req = Self::builder(method, path, token)
            .header(header::CONTENT_TYPE, content_type)
            .body(Body::from(body))
            .expect("request");
        self.send(req).await
    }

    pub async fn multipart(
        &self,
        path: &str,
        token: Option<&str>,
        form: Multipart,
        extra: &[(&str, &str)],
    ) -> Reply {
        let mut b = Self::builder("POST", path, token).header(
            header::CONTENT_TYPE,
            format!("multipart/form-data; boundary={BOUNDARY}"),
        );
        for (k, v) in extra {
            b = b.header(*k, *v);
        }
        self.send(b.body(Body::from(form.finish())).expect("request"))
            .await
    }

    /// An organiser's API token.
    pub async fn organiser(&self) -> String {
        slamboard_server::cli::create_organiser(&self.state, "org", "organiser-password".into())
            .await
            .expect("organiser created");
        self.token("org", "organiser-password").await
    }

    /// `POST /api/v1/tokens` with this username and password, whatever it answers.
    pub async fn try_token(&self, user: &str, password: &str) -> Reply {
        self.json(
            "POST",
            "/api/v1/tokens",
            None,
            serde_json::json!({"username": user, "password": password}),
        )
        .await
    }

    pub async fn token(&self, user: &str, password: &str) -> String {
        let r = self.try_token(user, password).await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
        r.json()["token"].as_str().expect("token").to_owned()
    }

    /// Registers `user` creating team `team`; returns the token and the invitation code.
    pub async fn team(&self, user: &str, team: &str) -> (String, String) {
        let r = self
            .json(
                "POST",
                "/api/v1/register",
                None,
                serde_json::json!({"username": user, "password": "a-long-password", "team": team}),
            )
            .await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
        let invite = r.json()["invite"].as_str().expect("invite").to_owned();
        (self.token(user, "a-long-password").await, invite)
    }

    pub async fn create_track(&self, org: &str, body: Value) -> Reply {
        self.json("POST", "/api/v1/tracks", Some(org), body).await
    }

    /// Uploads a GT file from the real data as sequence `slug`.
    pub async fn add_sequence(
        &self,
        org: &str,
        track: &str,
        slug: &str,
        category: &str,
        gt_file: &str,
    ) -> Reply {
        let bytes = std::fs::read(data(gt_file)).expect("GT file");
        let form = Multipart::default()
            .text("slug", slug)
            .text("name", slug)
            .text("category", category)
            .file("file", gt_file, &bytes);
        self.multipart(
            &format!("/api/v1/tracks/{track}/sequences"),
            Some(org),
            form,
            &[],
        )
        .await
    }

    /// A track `t` with sequences `fr1` (fr1_xyz GT) and `fr2` (fr2_desk GT).
    pub async fn standard_track(&self, org: &str, extra: Value) -> String {
        let mut body = serde_json::json!({"slug": "t", "name": "Test track"});
        if let (Some(b), Some(e)) = (body.as_object_mut(), extra.as_object()) {
            for (k, v) in e {
                b.insert(k.clone(), v.clone());
            }
        }
        let r = self.create_track(org, body).await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
        let r = self
            .add_sequence(
                org,
                "t",
                "fr1",
                "geometric",
                "freiburg1_xyz-groundtruth.txt",
            )
            .await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
        let r = self
            .add_sequence(org, "t", "fr2", "visual", "fr2_desk_groundtruth.txt")
            .await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
        "t".into()
    }

    /// Submits real estimates as `(sequence, file)` pairs.
    pub async fn submit(
        &self,
        token: &str,
        track: &str,
        files: &[(&str, &str)],
        method: &str,
    ) -> Reply {
        let mut form = Multipart::default().text("method", method);
        for (slug, file) in files {
            let bytes = std::fs::read(data(file)).expect("estimate file");
            form = form.file("file", &format!("{slug}.txt"), &bytes);
        }
        self.multipart(
            &format!("/api/v1/tracks/{track}/submissions"),
            Some(token),
            form,
            &[],
        )
        .await
    }

    /// Runs the worker until the queue is empty; returns how many jobs it processed.
    pub async fn drain(&self) -> usize {
        let w = self.worker();
        let mut n = 0;
        while w.process_next().await.expect("queue works").is_some() {
            n += 1;
        }
        n
    }

    pub async fn count(&self, table: &str) -> i64 {
        // The table name is one of the test's own literals.
        self.scalar(&format!("SELECT COUNT(*) FROM {table}")).await
    }

    /// One BIGINT from the test's own SQL, on either engine.
    pub async fn scalar(&self, sql: &str) -> i64 {
        async fn run(db: &slamboard_server::db::Db, sql: &str) -> Result<i64, sqlx::Error> {
            slamboard_server::dual!(
                db,
                sqlx::query_scalar(sqlx::AssertSqlSafe(sql.to_owned())),
                fetch_one
            )
        }
        run(&self.state.db, sql).await.expect(sql)
    }

    /// One TEXT from the test's own SQL, on either engine.
    pub async fn text(&self, sql: &str) -> String {
        async fn run(db: &slamboard_server::db::Db, sql: &str) -> Result<String, sqlx::Error> {
            slamboard_server::dual!(
                db,
                sqlx::query_scalar(sqlx::AssertSqlSafe(sql.to_owned())),
                fetch_one
            )
        }
        run(&self.state.db, sql).await.expect(sql)
    }

    /// Runs the test's own statement, on either engine; the number of rows it changed.
    pub async fn exec(&self, sql: &str) -> u64 {
        async fn run(db: &slamboard_server::db::Db, sql: &str) -> Result<u64, sqlx::Error> {
            slamboard_server::dual!(
                db,
                sqlx::query(sqlx::AssertSqlSafe(sql.to_owned())),
                execute
            )
        }
        run(&self.state.db, sql).await.expect(sql)
    }
}

impl TestApp {
    /// Logs in through the login page; returns the `Cookie` header value of the session.
    pub async fn login_cookie(&self, user: &str, password: &str) -> String {
        let body = format!("username={user}&password={password}");
        let r = self
            .raw(
                "POST",
                "/login",
                None,
                "application/x-www-form-urlencoded",
                body.into_bytes(),
            )
            .await;
        assert_eq!(r.status, StatusCode::SEE_OTHER, "login: {}", r.text());
        let cookie = r
            .headers
            .get(header::SET_COOKIE)
            .and_then(|v| v.to_str().ok())
            .expect("a session cookie")
            .to_owned();
        cookie.split(';').next().unwrap_or_default().to_owned()
    }

    /// Sends a request with extra headers.
    pub async fn with_headers(
        &self,
        method: &str,
        path: &str,
        headers: &[(&str, String)],
        content_type: Option<&str>,
        body: Vec<u8>,
    ) -> Reply {
        let mut b = Request::builder().method(method).uri(path);
        for (k, v) in headers {
            b = b.header(*k, v.as_str());
        }
        if let Some(ct) = content_type {
            b = b.header(header::CONTENT_TYPE, ct);
        }
        self.send(b.body(Body::from(body)).expect("request")).await
    }
}

impl TestApp {
    /// A GET with a `Cookie` header.
    pub async fn get_with_cookie(&self, path: &str, cookie: &str) -> Reply {
        self.with_headers(
            "GET",
            path,
            &[("cookie", cookie.to_owned())],
            None,
            Vec::new(),
        )
        .await
    }
}

/// A zip archive of `(name, bytes)` entries, with the given compression.
pub fn zip_with(entries: &[(&str, &[u8])], method: zip::CompressionMethod) -> Vec<u8> {
    use std::io::Write;
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    for (name, bytes) in entries {
        zip.start_file(
            *name,
            zip::write::SimpleFileOptions::default().compression_method(method),
        )
        .expect("entry");
        zip.write_all(bytes).expect("write");
    }
    zip.finish().expect("zip").into_inner()
}

/// A real SMTP server (Python's aiosmtpd) for this test process, started at first use: each
/// mail it takes is written, decoded, as a JSON file in its directory. The Python comes from
/// `SLAMBOARD_TEST_SMTP_PYTHON` (`.ci/run` sets it), else `python3`; without aiosmtpd the
/// mail tests fail, never skip. It stops when this process ends (its stdin closes).
pub struct Smtp {
    pub port: u16,
    pub dir: tempfile::TempDir,
    _child: std::sync::Mutex<std::process::Child>,
}

const SMTP_SERVER: &str = r#"
import email, email.policy, json, os, sys, uuid
from aiosmtpd.controller import Controller

class Store:
    async def handle_DATA(self, server, session, envelope):
        m = email.message_from_bytes(envelope.content, policy=email.policy.default)
        part = m.get_body(preferencelist=("plain",))
        rec = {"to": envelope.rcpt_tos, "from": envelope.mail_from, "subject": str(m["subject"]),
               "body": part.get_content() if part else "", "headers": {k: str(v) for k, v in m.items()}}
        name = os.path.join(sys.argv[1], uuid.uuid4().hex)
        with open(name + ".tmp", "w") as f:
            json.dump(rec, f)
        os.rename(name + ".tmp", name + ".json")
        return "250 OK"

c = Controller(Store(), hostname="127.0.0.1", port=int(sys.argv[2]))
c.start()
print("ready", flush=True)
sys.stdin.read()
c.stop()
"#;

/// One mail as the SMTP server took it.
#[derive(Debug, Clone)]
pub struct Mail {
    pub to: Vec<String>,
    pub from: String,
    pub subject: String,
    pub body: String,
    pub headers: serde_json::Map<String, Value>,
}

impl Mail {
    /// The first link in the body that starts with `base` + `path_prefix`, as its path.
    pub fn link(&self, path_prefix: &str) -> Option<String> {
        self.body.split_whitespace().find_map(|w| {
            let at = w.find(path_prefix)?;
            w.starts_with("http").then(|| w[at..].to_owned())
        })
    }
}

pub fn smtp() -> &'static Smtp {
    static SMTP: std::sync::OnceLock<Smtp> = std::sync::OnceLock::new();
    SMTP.get_or_init(|| {
        use std::io::BufRead;
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let dir = tempfile::tempdir().expect("mail dir");
        let python =
            std::env::var("SLAMBOARD_TEST_SMTP_PYTHON").unwrap_or_else(|_| "python3".into());
        let mut child = std::process::Command::new(&python)
            .arg("-c")
            .arg(SMTP_SERVER)
            .arg(dir.path())
            .arg(port.to_string())
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("start the SMTP test server with {python}: {e}"));
        let mut line = String::new();
        let stdout = child.stdout.take().expect("stdout");
        std::io::BufReader::new(stdout)
            .read_line(&mut line)
            .expect("read");
        assert_eq!(
            line.trim(),
            "ready",
            "the SMTP test server did not start (is aiosmtpd installed for {python}?)"
        );
        Smtp {
            port,
            dir,
            _child: std::sync::Mutex::new(child),
        }
    })
}

impl Smtp {
    /// The `--smtp-url` of this server.
    pub fn url(&self) -> String {
        format!("smtp://127.0.0.1:{}?tls=none", self.port)
    }

    /// Every mail that arrived for `to`, in no particular order.
    pub fn mails_to(&self, to: &str) -> Vec<Mail> {
        let mut out = Vec::new();
        for entry in std::fs::read_dir(self.dir.path()).expect("mail dir") {
            let path = entry.expect("entry").path();
            if path.extension().and_then(|e| e.to_str()) != Some("json") {
                continue;
            }
            let v: Value =
                serde_json::from_slice(&std::fs::read(&path).expect("mail")).expect("json");
            let rcpt: Vec<String> = v["to"]
                .as_array()
                .expect("to")
                .iter()
                .filter_map(|t| t.as_str().map(str::to_owned))
                .collect();
            if rcpt.iter().any(|r| r.eq_ignore_ascii_case(to)) {
                out.push(Mail {
                    to: rcpt,
                    from: v["from"].as_str().unwrap_or_default().to_owned(),
                    subject: v["subject"].as_str().unwrap_or_default().to_owned(),
                    body: v["body"].as_str().unwrap_or_default().to_owned(),
                    headers: v["headers"].as_object().cloned().unwrap_or_default(),
                });
            }
        }
        out
    }
}

impl TestApp {
    /// An app whose mail goes to the test SMTP server.
    pub async fn with_mail() -> Self {
        let url = smtp().url();
        Self::with_config(|c| {
            c.smtp_url = Some(url);
            c.mail_from = Some("SLAM Board <board@example.org>".into());
        })
        .await
    }

    /// Sends the queued mail now (what the server's sender does every few seconds); returns
    /// how many the SMTP server took.
    pub async fn send_mail(&self) -> usize {
        slamboard_server::mail_queue::send_due(&self.state)
            .await
            .expect("mail sent")
    }
}

impl TestApp {
    /// A form post to a page, with a session cookie when given.
    pub async fn post_form(&self, path: &str, cookie: Option<&str>, body: &str) -> Reply {
        let mut headers = Vec::new();
        if let Some(c) = cookie {
            headers.push(("cookie", c.to_owned()));
        }
        self.with_headers(
            "POST",
            path,
            &headers,
            Some("application/x-www-form-urlencoded"),
            body.as_bytes().to_vec(),
        )
        .await
    }

    /// Registers `user` through the API with these extra fields; returns the reply.
    pub async fn register(&self, user: &str, extra: Value) -> Reply {
        let mut body = serde_json::json!({"username": user, "password": "a-long-password"});
        if let (Some(b), Some(e)) = (body.as_object_mut(), extra.as_object()) {
            b.extend(e.clone());
        }
        self.json("POST", "/api/v1/register", None, body).await
    }
}
