//! Server configuration: one clap struct, every field also settable through `SLAMBOARD_*`.

use std::path::PathBuf;

/// Whether new users may register.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Registration {
    Open,
    Closed,
}

/// Whether `serve` and `worker` apply pending migrations at start-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Migrate {
    /// Apply them (several replicas starting together apply each once).
    Auto,
    /// Leave the schema alone (run `slamboard migrate` first).
    Skip,
}

/// Log output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    Text,
    Json,
}

/// The public address of a deployment, `scheme://host[:port]` (no path): the one source for
/// absolute links, the session cookie's `Secure` flag, HSTS and the `Origin` that form posts
/// must carry. Without one (the default), the server behaves as it does on localhost: links
/// use the listening address, the cookie is `Secure` unless the request's host is local, no
/// HSTS, and a form's `Origin` must name the request's own host.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PublicUrl {
    origin: String,
    https: bool,
}

impl PublicUrl {
    /// Parses `http://host[:port]` or `https://host[:port]`, with an optional trailing `/`.
    ///
    /// # Errors
    /// A message saying what is expected.
    pub fn parse(text: &str) -> Result<Self, String> {
        let bad = || {
            format!(
                "public URL must be http:// or https:// followed by a host and optional port, with no path (got '{text}')"
            )
        };
        let trimmed = text.strip_suffix('/').unwrap_or(text);
        let (https, rest) = if let Some(r) = trimmed.strip_prefix("https://") {
            (true, r)
        } else if let Some(r) = trimmed.strip_prefix("http://") {
            (false, r)
        } else {
            return Err(bad());
        };
        let ok = !rest.is_empty()
            && rest
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b".-:[]".contains(&b));
        if !ok {
            return Err(bad());
        }
        Ok(Self {
            origin: format!(
                "{}://{}",
                if https { "https" } else { "http" },
                rest.to_ascii_lowercase()
            ),
            https,
        })
    }

    /// `scheme://host[:port]`, as browsers send it in `Origin`.
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// True for an `https://` address: cookies are `Secure` and HSTS is sent.
    pub fn is_https(&self) -> bool {
        self.https
    }

    /// The absolute link to `path` (which starts with `/`).
    pub fn link(&self, path: &str) -> String {
        format!("{}{path}", self.origin)
    }
}

/// Where the files live: `fs` (the data directory) or `s3://BUCKET[/PREFIX]`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum StoreUrl {
    #[default]
    Fs,
    S3 {
        bucket: String,
        prefix: String,
    },
}

impl StoreUrl {
    /// Parses `fs` or `s3://BUCKET[/PREFIX]`.
    ///
    /// # Errors
    /// A message saying what is expected.
    pub fn parse(text: &str) -> Result<Self, String> {
        if text == "fs" {
            return Ok(Self::Fs);
        }
        let bad = || format!("store must be 'fs' or 's3://BUCKET[/PREFIX]' (got '{text}')");
        let rest = text.strip_prefix("s3://").ok_or_else(bad)?;
        let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
        let bucket_ok = (3..=63).contains(&bucket.len())
            && bucket
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'.');
        if !bucket_ok {
            return Err(bad());
        }
        Ok(Self::S3 {
            bucket: bucket.to_owned(),
            prefix: prefix.trim_matches('/').to_owned(),
        })
    }
}

/// Where the files live (`serve`, `worker` and the commands that open the data).
#[derive(Debug, Clone, clap::Args)]
pub struct StoreArgs {
    /// File store: `fs` (the data directory) or `s3://BUCKET[/PREFIX]`, credentials from the
    /// standard `AWS_*` variables.
    #[arg(long = "store", env = "SLAMBOARD_STORE", default_value = "fs", value_parser = StoreUrl::parse, global = true)]
    pub url: StoreUrl,
    /// Endpoint of an S3-compatible server (`http://127.0.0.1:3900`); AWS when unset.
    #[arg(long, env = "SLAMBOARD_S3_ENDPOINT", global = true)]
    pub s3_endpoint: Option<String>,
    /// Region of the bucket (`AWS_REGION` otherwise).
    #[arg(long, env = "SLAMBOARD_S3_REGION", global = true)]
    pub s3_region: Option<String>,
    /// Allow a plain-HTTP S3 endpoint.
    #[arg(long, env = "SLAMBOARD_S3_ALLOW_HTTP", global = true)]
    pub s3_allow_http: bool,
    /// Longest time of one request to the S3 server, retries included, seconds (connecting
    /// takes at most a third of it): a store that hangs fails an upload with a 503 after
    /// this, and a job's files are fetched again later.
    #[arg(long, env = "SLAMBOARD_S3_TIMEOUT_S", default_value_t = 15, value_parser = clap::value_parser!(u64).range(1..), global = true)]
    pub s3_timeout_s: u64,
    /// Largest size of the local copies of a bucket's files, MiB (least recently used out).
    #[arg(
        long,
        env = "SLAMBOARD_CACHE_LIMIT_MB",
        default_value_t = 2048,
        global = true
    )]
    pub cache_limit_mb: u64,
}

impl StoreArgs {
    /// Opens the store, with `data_dir` for uploads in progress (and the cache).
    ///
    /// # Errors
    /// A message naming what is wrong (folders, options, a build without S3).
    pub fn open(&self, data_dir: &std::path::Path) -> Result<crate::store::Store, String> {
        match &self.url {
            StoreUrl::Fs => crate::store::Store::open(data_dir)
                .map_err(|e| format!("data directory {}: {e}", data_dir.display())),
            #[cfg(feature = "s3")]
            StoreUrl::S3 { bucket, prefix } => {
                let blobs = crate::store::s3::S3Blobs::new(crate::store::s3::S3Options {
                    bucket: bucket.clone(),
                    prefix: prefix.clone(),
                    endpoint: self.s3_endpoint.clone(),
                    region: self.s3_region.clone(),
                    allow_http: self.s3_allow_http,
                    timeout: std::time::Duration::from_secs(self.s3_timeout_s),
                })?;
                crate::store::Store::remote(
                    data_dir,
                    std::sync::Arc::new(blobs),
                    self.cache_limit_mb.saturating_mul(1024 * 1024),
                )
                .map_err(|e| format!("data directory {}: {e}", data_dir.display()))
            }
            #[cfg(not(feature = "s3"))]
            StoreUrl::S3 { .. } => {
                Err("this build has no S3 support (built without the `s3` feature)".into())
            }
        }
    }
}

/// Where the data is and how to reach it: the database, the files and their limits. The one
/// set of options of every subcommand that opens the data (`serve`, `worker`, `admin ...`,
/// `backup`, `migrate`), flattened into each, so that they all read the same database and
/// store from the same flags and `SLAMBOARD_*` variables. They are global: in `admin
/// worker-token create --name N --database-url URL` they may come after the subcommand.
#[derive(Debug, Clone, clap::Args)]
pub struct DataArgs {
    /// Data directory: the SQLite database and the files (`--store fs`), or this process's
    /// scratch space and cache (PostgreSQL with an S3 store).
    #[arg(
        long,
        env = "SLAMBOARD_DATA_DIR",
        default_value = "./slamboard-data",
        global = true
    )]
    pub data_dir: PathBuf,
    /// A `postgres://` URL selects PostgreSQL (TLS as libpq: `?sslmode=verify-full&sslrootcert=ca.pem`);
    /// empty means the SQLite file in the data directory.
    #[arg(
        long,
        env = "SLAMBOARD_DATABASE_URL",
        default_value = "",
        hide_env_values = true,
        global = true
    )]
    pub database_url: String,
    /// Most pooled database connections.
    #[arg(long, env = "SLAMBOARD_DB_MAX_CONNECTIONS", default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..), global = true)]
    pub db_max_connections: u32,
    /// Apply pending database migrations at start-up.
    #[arg(
        long,
        env = "SLAMBOARD_MIGRATE",
        value_enum,
        default_value = "auto",
        global = true
    )]
    pub migrate: Migrate,
    /// How long a database statement waits for another writer, milliseconds.
    #[arg(
        long,
        env = "SLAMBOARD_BUSY_TIMEOUT_MS",
        default_value_t = 10_000,
        global = true
    )]
    pub busy_timeout_ms: u64,
    /// Seconds after which a database connection is replaced by a new one. A connection
    /// opened while the data directory was read-only stays read-only, so this bounds how
    /// long writes fail (503, try again) once the disk is writable again.
    #[arg(
        long,
        env = "SLAMBOARD_DB_CONNECTION_LIFETIME_S",
        default_value_t = 60,
        global = true
    )]
    pub db_connection_lifetime_s: u64,
    #[command(flatten)]
    pub store: StoreArgs,
}

impl DataArgs {
    /// True when the data directory holds nothing shared: PostgreSQL and an S3 store, where
    /// it is only a process's scratch space.
    pub fn dir_is_scratch(&self) -> bool {
        !self.database_url.is_empty() && self.store.url != StoreUrl::Fs
    }

    /// How to open the database.
    pub fn db_options(&self) -> crate::db::Options {
        crate::db::Options {
            url: (!self.database_url.is_empty()).then(|| self.database_url.clone()),
            path: self.db_path(),
            busy_timeout: std::time::Duration::from_millis(self.busy_timeout_ms),
            lifetime: std::time::Duration::from_secs(self.db_connection_lifetime_s.max(1)),
            max_connections: self.db_max_connections,
            migrate: self.migrate == Migrate::Auto,
        }
    }

    /// Path of the SQLite database file.
    pub fn db_path(&self) -> PathBuf {
        self.data_dir.join("slamboard.db")
    }

    /// The server's configuration with these data options and the defaults otherwise, for
    /// the commands that open the data without serving it.
    pub fn serve_config(&self) -> ServeConfig {
        let mut config = ServeConfig::for_data_dir(self.data_dir.clone());
        config.data = self.clone();
        config
    }
}

/// Options of `slamboard serve` (and, for the worker part, `slamboard worker`).
#[derive(Debug, Clone, clap::Args)]
pub struct ServeConfig {
    /// Address to listen on.
    #[arg(long, env = "SLAMBOARD_BIND", default_value = "127.0.0.1:8080")]
    pub bind: String,
    #[command(flatten)]
    pub data: DataArgs,
    /// Take the client address from `X-Forwarded-For` only when the connection comes from one
    /// of these ranges (`10.0.0.0/8,127.0.0.1/32`): the load balancers. Unset: the header is
    /// ignored and the socket address is the client.
    #[arg(long, env = "SLAMBOARD_TRUSTED_PROXIES", value_delimiter = ',', value_parser = parse_cidr)]
    pub trusted_proxies: Vec<ipnet::IpNet>,
    /// Seed the demo challenge on first start.
    #[arg(long, env = "SLAMBOARD_DEMO")]
    pub demo: bool,
    /// Whether registration is open.
    #[arg(
        long,
        env = "SLAMBOARD_REGISTRATION",
        value_enum,
        default_value = "open"
    )]
    pub registration: Registration,
    /// Largest upload body (submissions, ground truth), MiB.
    #[arg(long, env = "SLAMBOARD_UPLOAD_LIMIT_MB", default_value_t = 256)]
    pub upload_limit_mb: u64,
    /// Largest unpacked size of a zip upload, MiB.
    #[arg(long, env = "SLAMBOARD_UNZIP_LIMIT_MB", default_value_t = 1024)]
    pub unzip_limit_mb: u64,
    /// Time limit of one evaluation job, seconds.
    #[arg(long, env = "SLAMBOARD_JOB_TIMEOUT_S", default_value_t = 600)]
    pub job_timeout_s: u64,
    /// Lease of a claimed job, seconds (renewed by heartbeats at a third of it).
    #[arg(long, env = "SLAMBOARD_LEASE_S", default_value_t = 30)]
    pub lease_s: u64,
    /// Run an evaluator worker inside the server (turn off when workers run apart).
    #[arg(long, env = "SLAMBOARD_IN_PROCESS_WORKER", default_value_t = true, action = clap::ArgAction::Set)]
    pub in_process_worker: bool,
    /// A request body that sends nothing for this long is cut off, seconds.
    #[arg(long, env = "SLAMBOARD_BODY_IDLE_TIMEOUT_S", default_value_t = 30)]
    pub body_idle_timeout_s: u64,
    /// Longest time for one request (uploads included), seconds.
    #[arg(long, env = "SLAMBOARD_REQUEST_TIMEOUT_S", default_value_t = 900)]
    pub request_timeout_s: u64,
    /// A request head must arrive within this many seconds of the connection's start (or of
    /// its first byte after an idle spell), or the connection is closed.
    #[arg(long, env = "SLAMBOARD_HEADER_READ_TIMEOUT_S", default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..))]
    pub header_read_timeout_s: u64,
    /// A kept-alive connection quiet for this many seconds between requests is closed.
    #[arg(long, env = "SLAMBOARD_IDLE_TIMEOUT_S", default_value_t = 60, value_parser = clap::value_parser!(u64).range(1..))]
    pub idle_timeout_s: u64,
    /// Most open HTTP connections; at the cap a new connection closes the least recently
    /// active idle or half-sent one.
    #[arg(long, env = "SLAMBOARD_HTTP_MAX_CONNECTIONS", default_value_t = 1000, value_parser = clap::value_parser!(u64).range(1..))]
    pub http_max_connections: u64,
    /// While the database is out of reach, the leaderboards (JSON, CSV, LaTeX, the public
    /// page) built before the outage are served for up to this many seconds after their
    /// build, marked stale (`Warning: 110`, a note on the page); 0: a 503 at once.
    #[arg(long, env = "SLAMBOARD_STALE_IF_ERROR_S", default_value_t = 300)]
    pub stale_if_error_s: u64,
    /// Log format.
    #[arg(long, env = "SLAMBOARD_LOG_FORMAT", value_enum, default_value = "text")]
    pub log_format: LogFormat,
    /// The site's public address, e.g. `https://board.example.org`: absolute links, the
    /// cookie `Secure` flag, HSTS and the expected `Origin` of form posts come from it.
    /// Unset: the behaviour suits localhost (links use the listening address).
    #[arg(long, env = "SLAMBOARD_PUBLIC_URL", value_parser = PublicUrl::parse)]
    pub public_url: Option<PublicUrl>,
    /// A browser session ends this many days after its login, however active (besides the
    /// 12 h idle limit).
    #[arg(long, env = "SLAMBOARD_SESSION_LIFETIME_DAYS", default_value_t = 7)]
    pub session_lifetime_days: u64,
    /// SMTP server for mail (verification, password reset, notifications):
    /// `smtp://user:pass@host:587` (STARTTLS; `?tls=none` for a local server without TLS) or
    /// `smtps://user:pass@host:465` (TLS). Unset: mail is off, and organisers hand out the
    /// links instead.
    #[arg(long, env = "SLAMBOARD_SMTP_URL", hide_env_values = true)]
    pub smtp_url: Option<String>,
    /// The sender of mail, e.g. `SLAM Challenge <board@example.org>`.
    #[arg(long, env = "SLAMBOARD_MAIL_FROM")]
    pub mail_from: Option<String>,
    /// Registrations per client address and hour (a workshop behind one NAT needs more).
    #[arg(long, env = "SLAMBOARD_REGISTRATION_LIMIT_PER_HOUR", default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..))]
    pub registration_limit_per_hour: u32,
}

impl ServeConfig {
    /// The defaults of `slamboard serve --data-dir DATA_DIR --bind 127.0.0.1:0`, from clap's own
    /// definitions (so they are written once) with every `SLAMBOARD_*` variable ignored:
    /// for tests and for the commands that open the data without serving it.
    pub fn for_data_dir(data_dir: PathBuf) -> Self {
        use clap::{Args, FromArgMatches};
        let command = Self::augment_args(clap::Command::new("serve"))
            .mut_args(|a| a.env(None))
            .no_binary_name(true);
        let matches = command
            .try_get_matches_from(["--bind", "127.0.0.1:0"])
            .expect("every option of serve has a default");
        let mut config =
            Self::from_arg_matches(&matches).expect("the defaults parse into ServeConfig");
        config.data.data_dir = data_dir;
        config
    }

    /// The absolute session lifetime, milliseconds.
    pub fn session_lifetime_ms(&self) -> i64 {
        i64::try_from(self.session_lifetime_days.saturating_mul(86_400_000)).unwrap_or(i64::MAX)
    }

    /// The base of absolute links: the public URL, or the listening address `addr`.
    pub fn base_url(&self, addr: std::net::SocketAddr) -> String {
        self.public_url
            .as_ref()
            .map_or_else(|| format!("http://{addr}"), |u| u.origin().to_owned())
    }

    /// The registration limit per client address.
    pub fn registration_limit(&self) -> crate::ratelimit::Limit {
        crate::ratelimit::Limit {
            max: self.registration_limit_per_hour,
            ..crate::ratelimit::REGISTER
        }
    }

    /// How to open the database.
    pub fn db_options(&self) -> crate::db::Options {
        self.data.db_options()
    }

    /// The connection limits of the HTTP server.
    pub fn connection_limits(&self) -> crate::http::Limits {
        crate::http::Limits {
            header_read: std::time::Duration::from_secs(self.header_read_timeout_s),
            idle: std::time::Duration::from_secs(self.idle_timeout_s),
            max_connections: usize::try_from(self.http_max_connections).unwrap_or(usize::MAX),
        }
    }

    /// Largest upload body, bytes.
    pub fn upload_limit(&self) -> u64 {
        self.upload_limit_mb * 1024 * 1024
    }

    /// Largest unpacked zip, bytes.
    pub fn unzip_limit(&self) -> u64 {
        self.unzip_limit_mb * 1024 * 1024
    }
}

/// Parses `10.0.0.0/8` or a single address (`10.1.2.3`, as `/32` or `/128`).
///
/// # Errors
/// A message saying what is expected.
pub fn parse_cidr(text: &str) -> Result<ipnet::IpNet, String> {
    let text = text.trim();
    text.parse::<ipnet::IpNet>()
        .or_else(|_| text.parse::<std::net::IpAddr>().map(ipnet::IpNet::from))
        .map_err(|_| format!("'{text}' is not an address range like 10.0.0.0/8 or an address"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_public_url_is_an_origin_and_anything_else_is_refused_with_the_form_expected() {
        let u = PublicUrl::parse("https://Board.Example.org/").expect("valid");
        assert_eq!(u.origin(), "https://board.example.org");
        assert!(u.is_https());
        assert_eq!(u.link("/tracks/t"), "https://board.example.org/tracks/t");
        let local = PublicUrl::parse("http://127.0.0.1:8080").expect("valid");
        assert!(!local.is_https());
        for bad in [
            "board.example.org",
            "ftp://x",
            "https://",
            "https://x/path",
            "https://x?q",
        ] {
            let e = PublicUrl::parse(bad).expect_err(bad);
            assert!(e.contains("no path"), "{e}");
        }
    }

    #[test]
    fn store_urls_and_proxy_ranges_parse_and_bad_ones_say_what_is_expected() {
        assert_eq!(StoreUrl::parse("fs"), Ok(StoreUrl::Fs));
        assert_eq!(
            StoreUrl::parse("s3://slamboard-data/prod/"),
            Ok(StoreUrl::S3 {
                bucket: "slamboard-data".into(),
                prefix: "prod".into()
            })
        );
        for bad in ["s3://", "s3://A_B", "file:///x", "S3://bucket"] {
            let e = StoreUrl::parse(bad).expect_err(bad);
            assert!(e.contains("s3://BUCKET"), "{e}");
        }
        assert_eq!(parse_cidr("10.0.0.0/8").expect("range").prefix_len(), 8);
        assert_eq!(parse_cidr("127.0.0.1").expect("address").prefix_len(), 32);
        assert!(
            parse_cidr("::1")
                .expect("v6")
                .contains(&"::1".parse::<std::net::IpAddr>().expect("ip"))
        );
        assert!(
            parse_cidr("10.0.0.0/33")
                .expect_err("bad")
                .contains("address range")
        );
    }
}
