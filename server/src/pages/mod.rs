//! Server-rendered web pages (SPEC 6): templates in `web/templates`, a stylesheet and one
//! small script in `web/static` (compiled into the binary; nothing from a CDN, no build step).
//! Handlers are thin and call the same services as the API.
//!
//! Browser sessions: a random cookie (`HttpOnly`, `SameSite=Lax`, `Secure` when the public URL
//! is https), stored server-side as its hash, rotated at every login and expiring after
//! [`SESSION_IDLE_MS`] without use. State-changing requests from another site are refused
//! (Fetch Metadata, then `Origin`), and no GET changes state.

pub mod account;
pub mod admin;
pub mod challenge;
pub mod compare;
pub mod membership;
pub mod organise;
pub mod plots;
pub mod public;
pub mod team;

use std::sync::OnceLock;

use axum::Router;
use axum::extract::{DefaultBodyLimit, FromRequestParts, Request, State};
use axum::http::request::Parts;
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{Html, IntoResponse, Redirect, Response};
use axum::routing::{MethodRouter, get, post};
use minijinja::Environment;
use serde::Serialize;

use crate::auth::hash_secret;
use crate::db::teams::TeamRow;
use crate::db::users::UserRow;
use crate::db::{sessions, teams, users};
use crate::error::ApiError;
use crate::state::AppState;

/// Name of the session cookie.
pub const SESSION_COOKIE: &str = "slamboard_session";
/// A session unused for this long (12 hours) has expired.
pub const SESSION_IDLE_MS: i64 = 12 * 3600 * 1000;

static TEMPLATES: OnceLock<Environment<'static>> = OnceLock::new();

fn templates() -> &'static Environment<'static> {
    TEMPLATES.get_or_init(|| {
        let mut env = Environment::new();
        env.set_auto_escape_callback(|_| minijinja::AutoEscape::Html);
        for (name, source) in [
            (
                "base.html",
                include_str!("../../../web/templates/base.html"),
            ),
            (
                "home.html",
                include_str!("../../../web/templates/home.html"),
            ),
            (
                "compare.html",
                include_str!("../../../web/templates/compare.html"),
            ),
            (
                "text.html",
                include_str!("../../../web/templates/text.html"),
            ),
            (
                "track.html",
                include_str!("../../../web/templates/track.html"),
            ),
            (
                "entry.html",
                include_str!("../../../web/templates/entry.html"),
            ),
            (
                "login.html",
                include_str!("../../../web/templates/login.html"),
            ),
            (
                "register.html",
                include_str!("../../../web/templates/register.html"),
            ),
            (
                "team.html",
                include_str!("../../../web/templates/team.html"),
            ),
            (
                "submit.html",
                include_str!("../../../web/templates/submit.html"),
            ),
            (
                "submissions.html",
                include_str!("../../../web/templates/submissions.html"),
            ),
            (
                "standing.html",
                include_str!("../../../web/templates/standing.html"),
            ),
            (
                "submission.html",
                include_str!("../../../web/templates/submission.html"),
            ),
            (
                "admin.html",
                include_str!("../../../web/templates/admin.html"),
            ),
            (
                "admin_track.html",
                include_str!("../../../web/templates/admin_track.html"),
            ),
            (
                "queue.html",
                include_str!("../../../web/templates/queue.html"),
            ),
            (
                "people.html",
                include_str!("../../../web/templates/people.html"),
            ),
            (
                "audit.html",
                include_str!("../../../web/templates/audit.html"),
            ),
            (
                "error.html",
                include_str!("../../../web/templates/error.html"),
            ),
            (
                "account_link.html",
                include_str!("../../../web/templates/account_link.html"),
            ),
            (
                "docs.html",
                include_str!("../../../web/templates/docs.html"),
            ),
            (
                "book.html",
                include_str!("../../../web/templates/book.html"),
            ),
            (
                "data.html",
                include_str!("../../../web/templates/data.html"),
            ),
            (
                "stats.html",
                include_str!("../../../web/templates/stats.html"),
            ),
            (
                "admin_team.html",
                include_str!("../../../web/templates/admin_team.html"),
            ),
            (
                "announcement.html",
                include_str!("../../../web/templates/announcement.html"),
            ),
            (
                "announcements.html",
                include_str!("../../../web/templates/announcements.html"),
            ),
            (
                "challenge_nav.html",
                include_str!("../../../web/templates/challenge_nav.html"),
            ),
        ] {
            env.add_template(name, source)
                .unwrap_or_else(|e| panic!("template {name} is valid: {e}"));
        }
        env.add_filter("when", when);
        env.add_filter("team_label", team_label);
        env.add_filter("metric", metric);
        env.add_test("past", past);
        // Asset URLs are built from our own names and hex digits: nothing to escape.
        env.add_function("asset", |name: &str| {
            minijinja::Value::from_safe_string(asset_url(name))
        });
        env
    })
}

/// The template test `past`: whether a time (milliseconds or RFC 3339) is before the page's
/// `now_ms` ("Closed 2026-12-20 12:00 UTC (4 days ago)", not "Closes ...").
fn past(state: &minijinja::State, value: minijinja::Value) -> bool {
    let ms = value.as_i64().or_else(|| {
        value
            .as_str()
            .and_then(|s| crate::clock::parse_rfc3339(s).ok())
    });
    let now = state.lookup("now_ms").and_then(|v| v.as_i64());
    matches!((ms, now), (Some(ms), Some(now)) if ms <= now)
}

/// The template filter `metric`: a score as every page shows one, with three decimals
/// (`0.080`, never `0.08` or `0.46954897287383174`), and "—" for none. Numbers rounded for
/// an `aggregate` track (SPEC 7) keep their three decimals; a `full` track's are rounded here
/// only for display, as the leaderboard's cells are.
fn metric(value: minijinja::Value) -> String {
    f64::try_from(value).map_or_else(|_| "—".to_owned(), |v| format!("{v:.3}"))
}

/// The template filter `team_label`: a team's name as a heading or link says it, `Team Delta`
/// for the team "Delta", and a name that already says so as it is ("Team Delta", not
/// "Team Team Delta").
pub fn team_label(name: &str) -> String {
    let says_team = name
        .get(..5)
        .is_some_and(|head| head.eq_ignore_ascii_case("team "));
    if says_team {
        name.to_owned()
    } else {
        format!("Team {name}")
    }
}

/// The template filter `when`: a time (milliseconds or RFC 3339) in the one form the pages
/// use, `2026-12-31 23:59 UTC`, in a `<time>` element, followed by how far it is from the
/// page's `now_ms` (`(in 3 days)`). Anything else is shown as it is.
fn when(state: &minijinja::State, value: minijinja::Value) -> minijinja::Value {
    let ms = value.as_i64().or_else(|| {
        value
            .as_str()
            .and_then(|s| crate::clock::parse_rfc3339(s).ok())
    });
    let Some(ms) = ms else {
        return value;
    };
    let now = state.lookup("now_ms").and_then(|v| v.as_i64());
    let rel = now.map_or_else(String::new, |now| {
        format!(
            " <span class=\"rel\">({})</span>",
            crate::clock::relative(ms, now)
        )
    });
    minijinja::Value::from_safe_string(format!(
        "<time datetime=\"{}\">{}</time>{rel}",
        crate::clock::rfc3339(ms),
        crate::clock::human_utc(ms)
    ))
}

/// Renders a template with `ctx` (plus the caller, for the navigation bar).
///
/// # Errors
/// A template error (a programming error, logged as a 500).
pub fn render(name: &str, user: &PageUser, ctx: impl Serialize) -> Result<Html<String>, PageError> {
    let tpl = templates()
        .get_template(name)
        .map_err(|e| PageError(ApiError::internal(e)))?;
    let nav = minijinja::context! {
        username => user.user.as_ref().map(|u| u.username.clone()),
        organiser => user.is_organiser(),
        team => user.team.as_ref().map(|t| t.name.clone()),
    };
    let html = tpl
        .render(minijinja::context! { nav => nav, now_ms => user.now, ..minijinja::Value::from_serialize(&ctx) })
        .map_err(|e| PageError(ApiError::internal(e)))?;
    Ok(Html(html))
}

/// An error shown as a page (404 for what the caller may not see, 403 for a missing role).
#[derive(Debug)]
pub struct PageError(pub ApiError);

impl From<ApiError> for PageError {
    fn from(e: ApiError) -> Self {
        Self(e)
    }
}

impl From<sqlx::Error> for PageError {
    /// As the API classifies it: a database out of reach or busy is a 503, not a 500.
    fn from(e: sqlx::Error) -> Self {
        Self(ApiError::from(e))
    }
}

impl crate::cache::MayServeStale for PageError {
    fn may_serve_stale(&self) -> bool {
        self.0.is_unavailable()
    }
}

impl IntoResponse for PageError {
    fn into_response(self) -> Response {
        let (status, _) = self.0.status_and_code();
        if status.is_server_error() {
            tracing::error!(error = %self.0, "page failed");
        }
        if status == StatusCode::UNAUTHORIZED {
            return Redirect::to("/login").into_response();
        }
        let title = match status {
            StatusCode::NOT_FOUND => "Not found",
            StatusCode::FORBIDDEN => "Not allowed",
            s if s.is_server_error() => "Something went wrong",
            _ => "That did not work",
        };
        let page = ErrorPage {
            status: status.as_u16(),
            title,
            message: self.0.public_message(),
        };
        let mut response = (status, page.render(&PageUser::default())).into_response();
        // [`with_caller_nav`] renders it again for a signed-in caller.
        response.extensions_mut().insert(page);
        response
    }
}

/// An error page's content, kept with its response so that it can be drawn again with the
/// caller's navigation.
#[derive(Debug, Clone)]
struct ErrorPage {
    status: u16,
    title: &'static str,
    message: String,
}

impl ErrorPage {
    fn render(&self, user: &PageUser) -> Html<String> {
        render(
            "error.html",
            user,
            minijinja::context! { status => self.status, title => self.title, message => self.message },
        )
        .unwrap_or_else(|_| Html(format!("{} {}", self.status, self.title)))
    }
}

/// Middleware: an error page answered to a request with a session cookie is drawn with that
/// user's navigation (a signed-in user who opens a missing page is still signed in). Error
/// pages are built where the caller is not always known (the fallback, extractors); this
/// looks the session up only for them.
pub async fn with_caller_nav(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let headers = session_cookie(req.headers())
        .is_some()
        .then(|| req.headers().clone());
    let mut response = next.run(req).await;
    let (Some(headers), Some(page)) = (headers, response.extensions_mut().remove::<ErrorPage>())
    else {
        return response;
    };
    let (mut parts, ()) = axum::http::Request::new(()).into_parts();
    parts.headers = headers;
    let Ok(user) = PageUser::from_request_parts(&mut parts, &state).await else {
        return response;
    };
    if user.user.is_none() {
        return response;
    }
    let status = response.status();
    let mut again = (status, page.render(&user)).into_response();
    for (name, value) in response.headers() {
        if name != header::CONTENT_LENGTH && name != header::CONTENT_TYPE {
            again.headers_mut().insert(name.clone(), value.clone());
        }
    }
    again
}

/// Result of a page handler.
pub type PageResult<T = Response> = Result<T, PageError>;

/// The browser's user, from the session cookie (anonymous without one).
#[derive(Debug, Clone, Default)]
pub struct PageUser {
    pub user: Option<UserRow>,
    pub team: Option<TeamRow>,
    /// The SHA-256 of the session's cookie, for a signed-in user.
    pub session: Option<String>,
    /// The time of the request (ms), for relative times on the page.
    pub now: i64,
}

/// How long a one-time message waits for its page, milliseconds.
const FLASH_MS: i64 = 5 * 60_000;

impl PageUser {
    /// Leaves `value` (a token shown once, say) for the page a form post redirects to
    /// (post-redirect-get: reloading that page shows it no more and creates nothing).
    ///
    /// # Errors
    /// Database errors.
    pub async fn stash(&self, state: &AppState, kind: &str, value: &str) -> Result<(), PageError> {
        if let Some(session) = &self.session {
            sessions::set_flash(&state.db, session, &format!("{kind}:{value}"), state.now())
                .await?;
        }
        Ok(())
    }

    /// The value stashed as `kind` for this page, once; anything else stashed is dropped.
    ///
    /// # Errors
    /// Database errors.
    pub async fn take_stash(
        &self,
        state: &AppState,
        kind: &str,
    ) -> Result<Option<String>, PageError> {
        Ok(self
            .take_any_stash(state)
            .await?
            .and_then(|(k, v)| (k == kind).then_some(v)))
    }

    /// Whatever was stashed for this page, once, as `(kind, value)`.
    ///
    /// # Errors
    /// Database errors.
    pub async fn take_any_stash(
        &self,
        state: &AppState,
    ) -> Result<Option<(String, String)>, PageError> {
        let Some(session) = &self.session else {
            return Ok(None);
        };
        let flash = sessions::take_flash(&state.db, session, state.now() - FLASH_MS).await?;
        Ok(flash.and_then(|f| f.split_once(':').map(|(k, v)| (k.to_owned(), v.to_owned()))))
    }
}

impl PageUser {
    /// A visitor without a session, at `now`.
    pub fn anonymous(now: i64) -> Self {
        Self {
            now,
            ..Self::default()
        }
    }

    /// True for organisers.
    pub fn is_organiser(&self) -> bool {
        self.user.as_ref().is_some_and(|u| u.is_organiser)
    }

    /// The user, or a redirect to the login page.
    ///
    /// # Errors
    /// Unauthorized (rendered as a redirect to `/login`).
    pub fn require(&self) -> Result<&UserRow, PageError> {
        self.user
            .as_ref()
            .ok_or_else(|| PageError(ApiError::Unauthorized("log in first".into())))
    }

    /// The user and team, or an error page.
    ///
    /// # Errors
    /// Unauthorized, or 403 when not in a team.
    pub fn require_team(&self) -> Result<crate::auth::TeamMember, PageError> {
        let user = self.require()?.clone();
        let team = self
            .team
            .clone()
            .ok_or_else(|| PageError(ApiError::Forbidden("you are not in a team".into())))?;
        Ok(crate::auth::TeamMember { user, team })
    }

    /// The organiser, or a 403 page.
    ///
    /// # Errors
    /// Unauthorized, or 403 without the role.
    pub fn require_organiser(&self) -> Result<&UserRow, PageError> {
        let user = self.require()?;
        if user.is_organiser {
            Ok(user)
        } else {
            Err(PageError(ApiError::Forbidden(
                "this page is for organisers".into(),
            )))
        }
    }
}

fn session_cookie(headers: &HeaderMap) -> Option<String> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .find_map(|kv| {
            let (k, v) = kv.trim().split_once('=')?;
            (k == SESSION_COOKIE).then(|| v.to_owned())
        })
}

/// The query string parsed into `T` for a page ([`crate::routes::QueryParams`]): a
/// malformed one (`?page=x`) is the 400 page.
#[derive(Debug)]
pub struct PageQuery<T>(pub T);

impl<T: serde::de::DeserializeOwned, S: Send + Sync> FromRequestParts<S> for PageQuery<T> {
    type Rejection = PageError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, PageError> {
        let crate::routes::QueryParams(v) =
            crate::routes::QueryParams::<T>::from_request_parts(parts, state).await?;
        Ok(Self(v))
    }
}

/// The path's parameters parsed into `T` for a page ([`crate::routes::PathParams`]): one that
/// does not parse is the 400 page.
#[derive(Debug)]
pub struct PagePath<T>(pub T);

impl<T: serde::de::DeserializeOwned + Send, S: Send + Sync> FromRequestParts<S> for PagePath<T> {
    type Rejection = PageError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, PageError> {
        let crate::routes::PathParams(v) =
            crate::routes::PathParams::<T>::from_request_parts(parts, state).await?;
        Ok(Self(v))
    }
}

impl FromRequestParts<AppState> for PageUser {
    type Rejection = PageError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, PageError> {
        let now = state.now();
        let Some(secret) = session_cookie(&parts.headers) else {
            return Ok(Self::anonymous(now));
        };
        let session = hash_secret(&secret);
        let Some(user_id) = sessions::touch(
            &state.db,
            &session,
            now - SESSION_IDLE_MS,
            now - state.config.session_lifetime_ms(),
            now,
        )
        .await?
        else {
            return Ok(Self::anonymous(now));
        };
        // A disabled account's sessions are deleted with it; this is the second lock.
        let user = users::by_id(&state.db, user_id)
            .await?
            .filter(|u| u.disabled_at.is_none());
        let team = match &user {
            Some(u) => teams::of_user(&state.db, u.id).await?,
            None => None,
        };
        Ok(Self {
            user,
            team,
            session: Some(session),
            now,
        })
    }
}

/// Starts a session for `user_id` (a fresh id: sessions rotate at login) and returns its
/// `Set-Cookie` value.
///
/// # Errors
/// Database errors.
pub async fn start_session(
    state: &AppState,
    headers: &HeaderMap,
    user_id: i64,
) -> Result<HeaderValue, PageError> {
    if let Some(old) = session_cookie(headers) {
        sessions::delete(&state.db, &hash_secret(&old)).await?;
    }
    let secret = crate::auth::random_secret("");
    sessions::insert(&state.db, &hash_secret(&secret), user_id, state.now()).await?;
    // Secure follows the public address, never the request's Host (which a client or a
    // proxy chooses): without an https public URL the server speaks plain HTTP, where a
    // Secure cookie would never come back.
    let secure = if state
        .config
        .public_url
        .as_ref()
        .is_some_and(crate::config::PublicUrl::is_https)
    {
        "; Secure"
    } else {
        ""
    };
    HeaderValue::from_str(&format!(
        "{SESSION_COOKIE}={secret}; Path=/; HttpOnly; SameSite=Lax; Max-Age=43200{secure}"
    ))
    .map_err(|e| PageError(ApiError::internal(e)))
}

/// Ends the session of this request; returns the clearing `Set-Cookie` value.
///
/// # Errors
/// Database errors.
pub async fn end_session(state: &AppState, headers: &HeaderMap) -> Result<HeaderValue, PageError> {
    if let Some(old) = session_cookie(headers) {
        sessions::delete(&state.db, &hash_secret(&old)).await?;
    }
    Ok(HeaderValue::from_static(
        "slamboard_session=; Path=/; HttpOnly; SameSite=Lax; Max-Age=0",
    ))
}

/// Refuses state-changing requests that come from another site: `Sec-Fetch-Site` must be
/// `same-origin` or `none` when sent, and `Origin`, when sent, must be the public URL's
/// origin (or, without one, name this request's host).
async fn same_origin_only(State(state): State<AppState>, req: Request, next: Next) -> Response {
    if req.method() != Method::GET && req.method() != Method::HEAD {
        let h = req.headers();
        let site = h.get("sec-fetch-site").and_then(|v| v.to_str().ok());
        let cross_site = site.is_some_and(|s| s != "same-origin" && s != "none");
        let host = h
            .get(header::HOST)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("");
        let bad_origin = h
            .get(header::ORIGIN)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|o| match &state.config.public_url {
                Some(u) => !o.eq_ignore_ascii_case(u.origin()),
                // Without a public URL the server is plain HTTP: scheme and host must match.
                None => !o.eq_ignore_ascii_case(&format!("http://{host}")),
            });
        if cross_site || bad_origin {
            return PageError(ApiError::Forbidden(
                "cross-site form posts are refused".into(),
            ))
            .into_response();
        }
    }
    next.run(req).await
}

/// A file under `/static/`, compiled into the binary: its plain name and its content type.
struct Asset {
    name: &'static str,
    content_type: &'static str,
    body: &'static str,
}

/// Every static file. Pages link them by content-hashed name ([`asset_url`]), served with a
/// year's `immutable` cache lifetime; the plain names stay served with an hour's.
const ASSETS: [Asset; 5] = [
    Asset {
        name: "style.css",
        content_type: "text/css; charset=utf-8",
        body: include_str!("../../../web/static/style.css"),
    },
    Asset {
        name: "app.js",
        content_type: "text/javascript; charset=utf-8",
        body: include_str!("../../../web/static/app.js"),
    },
    Asset {
        name: "docs.js",
        content_type: "text/javascript; charset=utf-8",
        body: include_str!("../../../web/static/docs.js"),
    },
    // Swagger UI's bundle and style, vendored from npm (`web/static/swagger-ui/VERSION`).
    Asset {
        name: "swagger-ui/swagger-ui-bundle.js",
        content_type: "text/javascript; charset=utf-8",
        body: include_str!("../../../web/static/swagger-ui/swagger-ui-bundle.js"),
    },
    Asset {
        name: "swagger-ui/swagger-ui.css",
        content_type: "text/css; charset=utf-8",
        body: include_str!("../../../web/static/swagger-ui/swagger-ui.css"),
    },
];

/// `style.css` -> `style.0123456789.css`: the first 10 hex digits of the SHA-256 of the body
/// before the extension.
fn hashed_name(a: &Asset) -> String {
    use sha2::Digest;
    let digest = hex::encode(sha2::Sha256::digest(a.body.as_bytes()));
    match a.name.rsplit_once('.') {
        Some((stem, ext)) => format!("{stem}.{}.{ext}", &digest[..10]),
        None => format!("{}.{}", a.name, &digest[..10]),
    }
}

/// Hashed name to asset, computed once.
fn hashed_assets() -> &'static std::collections::HashMap<String, &'static Asset> {
    static HASHED: OnceLock<std::collections::HashMap<String, &'static Asset>> = OnceLock::new();
    HASHED.get_or_init(|| ASSETS.iter().map(|a| (hashed_name(a), a)).collect())
}

/// The URL pages use for static file `name` (its content-hashed name), for the template
/// function `asset`.
pub fn asset_url(name: &str) -> String {
    hashed_assets()
        .iter()
        .find(|(_, a)| a.name == name)
        .map_or_else(
            || format!("/static/{name}"),
            |(h, _)| format!("/static/{h}"),
        )
}

/// `GET /static/{*path}`: a static file by hashed name (cached for a year, `immutable`: a new
/// body has a new name) or plain name (cached for an hour).
async fn static_asset(axum::extract::Path(path): axum::extract::Path<String>) -> Response {
    let (asset, lifetime) = match hashed_assets().get(&path) {
        Some(a) => (Some(*a), "public, max-age=31536000, immutable"),
        None => (
            ASSETS.iter().find(|a| a.name == path),
            "public, max-age=3600",
        ),
    };
    match asset {
        Some(a) => (
            [
                (header::CONTENT_TYPE, a.content_type),
                (header::CACHE_CONTROL, lifetime),
            ],
            a.body,
        )
            .into_response(),
        None => not_found(axum::http::Uri::from_static("/static/")).await,
    }
}

/// `GET /book`: to the book's first chapter.
async fn book_root() -> Response {
    axum::response::Redirect::permanent("/book/").into_response()
}

/// `GET /book/` and `GET /book/{*path}`: a chapter of the book compiled into the binary
/// ([`crate::book`]), or one of its pictures.
async fn book_page(user: PageUser, path: Option<axum::extract::Path<String>>) -> PageResult {
    let path = path.map(|p| p.0).unwrap_or_default();
    if let Some((kind, body)) = crate::book::file(&path) {
        return Ok((
            [
                (header::CONTENT_TYPE, kind),
                (header::CACHE_CONTROL, "public, max-age=3600"),
            ],
            body,
        )
            .into_response());
    }
    let chapter = crate::book::chapter(&path)
        .ok_or_else(|| ApiError::NotFound("the book has no such chapter".into()))?;
    let ctx = minijinja::context! {
        chapter => minijinja::context! { title => chapter.title, href => chapter.href },
        html => minijinja::Value::from_safe_string(chapter.html),
        chapter_previous => chapter.previous,
        chapter_next => chapter.next,
        contents => crate::book::contents(),
    };
    Ok(render("book.html", &user, ctx)?.into_response())
}

async fn api_docs(user: PageUser) -> PageResult {
    Ok(render("docs.html", &user, minijinja::context! {})?.into_response())
}

/// The site's icon: a trajectory and its estimate (32 x 32, PNG inside an ICO).
async fn favicon() -> impl IntoResponse {
    (
        [
            (header::CONTENT_TYPE, "image/x-icon"),
            (header::CACHE_CONTROL, "public, max-age=86400"),
        ],
        include_bytes!("../../../web/static/favicon.ico").as_slice(),
    )
}

/// The 404 of unknown paths: JSON under `/api/`, a page elsewhere.
pub async fn not_found(uri: axum::http::Uri) -> Response {
    if uri.path().starts_with("/api/") {
        crate::routes::not_found().await.into_response()
    } else {
        PageError(ApiError::NotFound("there is no such page".into())).into_response()
    }
}

/// Every page route: `(method, path, takes an upload, handler)`. The router is built from
/// this table, and the route x role test checks that each entry has its expected answers.
pub fn catalog() -> Vec<(&'static str, &'static str, bool, MethodRouter<AppState>)> {
    vec![
        ("GET", "/", false, get(public::home)),
        ("GET", "/tracks/{track}", false, get(public::track)),
        ("GET", "/rules", false, get(challenge::rules)),
        ("GET", "/evaluation", false, get(challenge::evaluation)),
        (
            "GET",
            "/announcements",
            false,
            get(challenge::announcements_page),
        ),
        ("GET", "/announcements.atom", false, get(challenge::feed)),
        (
            "GET",
            "/announcements/{id}",
            false,
            get(challenge::announcement_page),
        ),
        (
            "POST",
            "/tracks/{track}/accept-rules",
            false,
            post(challenge::accept),
        ),
        (
            "GET",
            "/tracks/{track}/entries/{id}",
            false,
            get(public::entry),
        ),
        ("GET", "/tracks/{track}/compare", false, get(compare::page)),
        ("GET", "/tracks/{track}/data", false, get(public::data)),
        (
            "GET",
            "/tracks/{track}/sample.zip",
            false,
            get(public::sample),
        ),
        (
            "GET",
            "/tracks/{track}/submit",
            false,
            get(team::submit_form),
        ),
        ("POST", "/tracks/{track}/submit", true, post(team::submit)),
        ("GET", "/register", false, get(account::register_form)),
        ("POST", "/register", false, post(account::register)),
        ("GET", "/login", false, get(account::login_form)),
        ("POST", "/login", false, post(account::login)),
        ("POST", "/logout", false, post(account::logout)),
        ("GET", "/team", false, get(account::team)),
        ("GET", "/verify/{token}", false, get(membership::verify)),
        ("GET", "/reset", false, get(membership::reset_form)),
        ("POST", "/reset", false, post(membership::request_reset)),
        (
            "GET",
            "/reset/{token}",
            false,
            get(membership::reset_link_form),
        ),
        ("POST", "/reset/{token}", false, post(membership::reset)),
        ("GET", "/join/{code}", false, get(membership::join_page)),
        ("POST", "/join/{code}", false, post(membership::join)),
        (
            "GET",
            "/unsubscribe/{key}/{what}",
            false,
            get(membership::unsubscribe_form),
        ),
        (
            "POST",
            "/unsubscribe/{key}/{what}",
            false,
            post(membership::unsubscribe),
        ),
        ("POST", "/account", false, post(membership::update_account)),
        (
            "POST",
            "/account/confirmation",
            false,
            post(membership::resend_confirmation),
        ),
        (
            "POST",
            "/account/delete",
            false,
            post(membership::delete_account),
        ),
        ("POST", "/team/join", false, post(membership::join_form)),
        ("POST", "/team/leave", false, post(membership::leave)),
        (
            "POST",
            "/team/captain",
            false,
            post(membership::transfer_captain),
        ),
        (
            "POST",
            "/team/members/{username}/remove",
            false,
            post(membership::remove_member),
        ),
        ("POST", "/team/rename", false, post(membership::rename)),
        (
            "POST",
            "/team/invite",
            false,
            post(membership::rotate_invite),
        ),
        (
            "POST",
            "/admin/users/{id}/links",
            false,
            post(membership::make_link),
        ),
        (
            "POST",
            "/admin/teams/{id}/rename",
            false,
            post(membership::organiser_rename),
        ),
        (
            "POST",
            "/admin/teams/{id}/members/{username}/remove",
            false,
            post(membership::organiser_remove_member),
        ),
        (
            "POST",
            "/admin/teams/{id}/name",
            false,
            post(membership::review_rename),
        ),
        ("POST", "/team/tokens", false, post(account::create_token)),
        (
            "POST",
            "/account/password",
            false,
            post(account::change_password),
        ),
        (
            "POST",
            "/account/logout-everywhere",
            false,
            post(account::log_out_everywhere),
        ),
        (
            "POST",
            "/team/tokens/{id}/revoke",
            false,
            post(account::revoke_token),
        ),
        ("GET", "/submissions", false, get(team::submissions)),
        ("GET", "/submissions/{id}", false, get(team::submission)),
        (
            "POST",
            "/submissions/{id}/metadata",
            false,
            post(team::edit_submission),
        ),
        (
            "GET",
            "/submissions/{id}/files.zip",
            false,
            get(team::files_zip),
        ),
        (
            "POST",
            "/submissions/{id}/cancel",
            false,
            post(team::cancel),
        ),
        (
            "POST",
            "/submissions/{id}/withdraw",
            false,
            post(team::withdraw),
        ),
        (
            "POST",
            "/submissions/{id}/select",
            false,
            post(team::select),
        ),
        ("GET", "/admin", false, get(admin::index)),
        ("GET", "/admin/audit", false, get(admin::audit)),
        ("GET", "/admin/stats", false, get(admin::stats_page)),
        (
            "GET",
            "/admin/tracks/{track}/stats",
            false,
            get(admin::stats_page),
        ),
        ("GET", "/admin/teams/{id}", false, get(admin::team_page)),
        ("GET", "/admin/queue", false, get(admin::queue)),
        ("GET", "/admin/people", false, get(organise::people)),
        (
            "POST",
            "/admin/users/{id}",
            false,
            post(organise::update_user),
        ),
        (
            "POST",
            "/admin/tracks/{track}/sequences/{slug}",
            false,
            post(organise::edit_sequence),
        ),
        (
            "POST",
            "/admin/tracks/{track}/sequences/{slug}/delete",
            false,
            post(organise::delete_sequence),
        ),
        (
            "POST",
            "/admin/tracks/{track}/sequences/{slug}/ground-truth",
            true,
            post(organise::replace_ground_truth),
        ),
        (
            "POST",
            "/admin/tracks/{track}/archive",
            false,
            post(organise::archive),
        ),
        (
            "POST",
            "/admin/tracks/{track}/clone",
            false,
            post(organise::clone),
        ),
        (
            "POST",
            "/admin/tracks/{track}/delete",
            false,
            post(organise::delete_track),
        ),
        (
            "POST",
            "/admin/tracks/{track}/disqualifications",
            false,
            post(organise::disqualify),
        ),
        (
            "POST",
            "/admin/tracks/{track}/disqualifications/{team}/delete",
            false,
            post(organise::requalify),
        ),
        (
            "POST",
            "/admin/submissions/{id}/retry",
            false,
            post(admin::retry),
        ),
        ("POST", "/admin/tracks", false, post(admin::create_track)),
        (
            "POST",
            "/admin/challenge",
            false,
            post(admin::update_challenge),
        ),
        ("POST", "/admin/announcements", false, post(admin::announce)),
        (
            "POST",
            "/admin/announcements/{id}/delete",
            false,
            post(admin::delete_announcement),
        ),
        ("GET", "/admin/tracks/{track}", false, get(admin::track)),
        (
            "GET",
            "/admin/tracks/{track}/submissions.zip",
            false,
            get(admin::track_zip),
        ),
        (
            "POST",
            "/admin/tracks/{track}",
            false,
            post(admin::update_track),
        ),
        (
            "POST",
            "/admin/tracks/{track}/sequences",
            true,
            post(admin::add_sequence),
        ),
        (
            "POST",
            "/admin/tracks/{track}/rescore",
            false,
            post(admin::rescore),
        ),
        (
            "POST",
            "/admin/submissions/{id}/flags",
            false,
            post(admin::set_flags),
        ),
        (
            "POST",
            "/admin/worker-tokens",
            false,
            post(admin::create_worker_token),
        ),
        (
            "POST",
            "/admin/worker-tokens/{id}/revoke",
            false,
            post(admin::revoke_worker_token),
        ),
        ("GET", "/favicon.ico", false, get(favicon)),
        ("GET", "/static/{*path}", false, get(static_asset)),
        (
            "POST",
            "/admin/markdown-preview",
            false,
            post(admin::markdown_preview),
        ),
        ("GET", "/book", false, get(book_root)),
        ("GET", "/book/", false, get(book_page)),
        ("GET", "/book/{*path}", false, get(book_page)),
        ("GET", "/api/docs", false, get(api_docs)),
    ]
}

/// Every page route, with the body limit of its kind, refusing cross-site posts.
pub fn router(state: &AppState) -> Router<AppState> {
    let upload_limit = usize::try_from(state.config.upload_limit()).unwrap_or(usize::MAX);
    catalog()
        .into_iter()
        .fold(Router::new(), |router, (_, path, upload, handler)| {
            let limit = if upload {
                upload_limit
            } else {
                crate::routes::SMALL_BODY_LIMIT
            };
            router.route(path, handler.layer(DefaultBodyLimit::max(limit)))
        })
        .layer(middleware::from_fn_with_state(
            state.clone(),
            same_origin_only,
        ))
}

/// Redirect after a successful form post (303, so the browser GETs the target).
pub fn see_other(to: &str) -> Response {
    Redirect::to(to).into_response()
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_metric_has_three_decimals_everywhere() {
        use minijinja::Value;
        assert_eq!(super::metric(Value::from(0.08)), "0.080");
        assert_eq!(
            super::metric(Value::from(0.469_548_972_873_831_74)),
            "0.470"
        );
        assert_eq!(super::metric(Value::from(2_i64)), "2.000");
        assert_eq!(super::metric(Value::from(())), "—");
        assert_eq!(super::metric(Value::UNDEFINED), "—");
    }

    #[test]
    fn a_team_is_labelled_team_once() {
        assert_eq!(super::team_label("Delta"), "Team Delta");
        assert_eq!(super::team_label("Team Delta"), "Team Delta");
        assert_eq!(super::team_label("team rocket"), "team rocket");
        assert_eq!(super::team_label("Teamwork"), "Team Teamwork");
        assert_eq!(super::team_label("Té"), "Team Té");
    }
}
