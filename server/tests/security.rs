//! Security rules of SPEC 7: the route x role matrix (every API route and page against
//! anonymous, team A, team B and an organiser), ground-truth privacy, sessions, cross-site
//! posts, headers, upload hardening (zip bombs, zip-slip, symlinks, sizes, slow bodies) and
//! rate limits.

mod common;

use axum::http::StatusCode;
use common::{BOUNDARY, Multipart, TestApp, data};
use serde_json::{Value, json};

const ROLES: [&str; 4] = ["anon", "B", "A", "org"];

type BodyFn = Box<dyn Fn(&str) -> (Option<String>, Vec<u8>)>;

struct Row {
    method: &'static str,
    template: &'static str,
    path: String,
    page: bool,
    body: BodyFn,
    /// Expected status for anonymous, team B, team A (the owner), organiser, in that order.
    expect: [u16; 4],
}

fn none() -> BodyFn {
    Box::new(|_| (None, Vec::new()))
}

fn json_body(v: serde_json::Value) -> BodyFn {
    Box::new(move |_| (Some("application/json".into()), v.to_string().into_bytes()))
}

fn json_per_role(f: fn(&str) -> serde_json::Value) -> BodyFn {
    Box::new(move |role| {
        (
            Some("application/json".into()),
            f(role).to_string().into_bytes(),
        )
    })
}

fn form(f: fn(&str) -> String) -> BodyFn {
    Box::new(move |role| {
        (
            Some("application/x-www-form-urlencoded".into()),
            f(role).into_bytes(),
        )
    })
}

fn multipart(f: fn(&str) -> Multipart) -> BodyFn {
    Box::new(move |role| {
        (
            Some(format!("multipart/form-data; boundary={BOUNDARY}")),
            f(role).finish(),
        )
    })
}

const TINY_EST: &[u8] = b"1305031102.1758 0 0 0 0 0 0 1\n1305031102.2 0.1 0 0 0 0 0 1\n1305031102.3 0.2 0.1 0 0 0 0 1\n";

fn gt_form(role: &str) -> Multipart {
    let gt = std::fs::read(data("freiburg1_xyz-groundtruth.txt")).expect("gt");
    Multipart::default()
        .text("slug", &format!("extra-{}", role.to_lowercase()))
        .file("file", "gt.txt", &gt)
}

fn est_form(_: &str) -> Multipart {
    Multipart::default().file("file", "fr1.txt", TINY_EST)
}

fn row(
    method: &'static str,
    template: &'static str,
    path: impl Into<String>,
    page: bool,
    body: BodyFn,
    expect: [u16; 4],
) -> Row {
    Row {
        method,
        template,
        path: path.into(),
        page,
        body,
        expect,
    }
}

#[tokio::test]
async fn every_route_answers_each_role_as_the_matrix_says() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    app.create_track(
        &org,
        json!({"slug": "h", "name": "Hidden", "visibility": "hidden"}),
    )
    .await;
    for slug in ["gone", "gone-page"] {
        app.create_track(&org, json!({"slug": slug, "name": "To delete"}))
            .await;
    }
    let (a, _) = app.team("alice", "Alpha").await;
    let (b, _) = app.team("bob", "Beta").await;
    let sa = app
        .submit(&a, &track, &[("fr1", "freiburg1_xyz-rgbdslam.txt")], "a")
        .await
        .id();
    let sb = app
        .submit(&b, &track, &[("fr1", "freiburg1_xyz-rgbdslam.txt")], "b")
        .await
        .id();
    // Spare tokens of A, to be revoked by the API and page rows.
    app.token("alice", "a-long-password").await;
    app.token("alice", "a-long-password").await;
    let ids: Vec<i64> = app
        .get("/api/v1/tokens", Some(&a))
        .await
        .json()
        .as_array()
        .expect("tokens")
        .iter()
        .filter_map(|t| t["id"].as_i64())
        .collect();
    let (tok_api, tok_page) = (ids[0], ids[1]);
    let worker_token = app.worker_token(&org, json!({"name": "matrix"})).await;
    let spare_worker = app
        .json(
            "POST",
            "/api/v1/worker-tokens",
            Some(&org),
            json!({"name": "spare"}),
        )
        .await
        .json()["id"]
        .as_i64()
        .expect("id");
    let spare_page = app
        .json(
            "POST",
            "/api/v1/worker-tokens",
            Some(&org),
            json!({"name": "spare-page"}),
        )
        .await
        .json()["id"]
        .as_i64()
        .expect("id");
    let announcement = async || {
        app.json(
            "POST",
            "/api/v1/announcements",
            Some(&org),
            json!({"title": "t", "body": "b"}),
        )
        .await
        .json()["id"]
            .as_i64()
            .expect("announcement id")
    };
    let (api_news, page_news) = (announcement().await, announcement().await);
    let shown_news = announcement().await;
    let lease = || json_body(json!({"submission_id": "0".repeat(24), "lease_token": 1}));
    let bearer = [None, Some(b.clone()), Some(a.clone()), Some(org.clone())];
    let cookies = [
        None,
        Some(app.login_cookie("bob", "a-long-password").await),
        Some(app.login_cookie("alice", "a-long-password").await),
        Some(app.login_cookie("org", "organiser-password").await),
    ];
    let rows = vec![
        // ---- API ----
        row(
            "GET",
            "/healthz",
            "/healthz",
            false,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/readyz",
            "/readyz",
            false,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/api/openapi.json",
            "/api/openapi.json",
            false,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/api/v1/tracks",
            "/api/v1/tracks",
            false,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "POST",
            "/api/v1/tracks",
            "/api/v1/tracks",
            false,
            json_per_role(|r| json!({"slug": format!("new-{}", r.to_lowercase()), "name": "N"})),
            [401, 403, 403, 201],
        ),
        row(
            "GET",
            "/api/v1/tracks/{track}",
            "/api/v1/tracks/t",
            false,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/api/v1/tracks/{track}",
            "/api/v1/tracks/h",
            false,
            none(),
            [404, 404, 404, 200],
        ),
        row(
            "PATCH",
            "/api/v1/tracks/{track}",
            "/api/v1/tracks/t",
            false,
            json_body(json!({"description": "edited"})),
            [401, 403, 403, 200],
        ),
        row(
            "GET",
            "/api/v1/tracks/{track}/leaderboard",
            "/api/v1/tracks/t/leaderboard",
            false,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/api/v1/tracks/{track}/leaderboard",
            "/api/v1/tracks/h/leaderboard",
            false,
            none(),
            [404, 404, 404, 200],
        ),
        row(
            "POST",
            "/api/v1/tracks/{track}/sequences",
            "/api/v1/tracks/t/sequences",
            false,
            multipart(gt_form),
            [401, 403, 403, 201],
        ),
        row(
            "POST",
            "/api/v1/tracks/{track}/submissions",
            "/api/v1/tracks/t/submissions",
            false,
            multipart(est_form),
            [401, 202, 202, 403],
        ),
        row(
            "POST",
            "/api/v1/tracks/{track}/submissions",
            "/api/v1/tracks/h/submissions",
            false,
            multipart(est_form),
            [401, 404, 404, 403],
        ),
        row(
            "GET",
            "/api/v1/tracks/{track}/submissions",
            "/api/v1/tracks/t/submissions",
            false,
            none(),
            [401, 403, 403, 200],
        ),
        row(
            "POST",
            "/api/v1/tracks/{track}/rescore",
            "/api/v1/tracks/t/rescore",
            false,
            none(),
            [401, 403, 403, 202],
        ),
        row(
            "POST",
            "/api/v1/register",
            "/api/v1/register",
            false,
            json_per_role(
                |r| json!({"username": format!("new-{}", r.to_lowercase()), "password": "a-long-password", "team": format!("T-{r}")}),
            ),
            [201, 201, 201, 201],
        ),
        row(
            "POST",
            "/api/v1/tokens",
            "/api/v1/tokens",
            false,
            json_body(json!({"username": "alice", "password": "a-long-password"})),
            [201, 201, 201, 201],
        ),
        row(
            "GET",
            "/api/v1/tokens",
            "/api/v1/tokens",
            false,
            none(),
            [401, 200, 200, 200],
        ),
        row(
            "DELETE",
            "/api/v1/tokens/{id}",
            format!("/api/v1/tokens/{tok_api}"),
            false,
            none(),
            [401, 404, 200, 404],
        ),
        row(
            "GET",
            "/api/v1/team",
            "/api/v1/team",
            false,
            none(),
            [401, 200, 200, 403],
        ),
        row(
            "GET",
            "/api/v1/submissions",
            "/api/v1/submissions",
            false,
            none(),
            [401, 200, 200, 403],
        ),
        row(
            "GET",
            "/api/v1/submissions/{id}",
            format!("/api/v1/submissions/{sa}"),
            false,
            none(),
            [401, 404, 200, 200],
        ),
        row(
            "PATCH",
            "/api/v1/submissions/{id}",
            format!("/api/v1/submissions/{sa}"),
            false,
            json_body(json!({"flagged": true})),
            [401, 403, 403, 200],
        ),
        row(
            "PATCH",
            "/api/v1/submissions/{id}",
            format!("/api/v1/submissions/{sa}"),
            false,
            json_body(json!({"selected": true})),
            [401, 404, 409, 403],
        ),
        row(
            "PATCH",
            "/api/v1/submissions/{id}/metadata",
            format!("/api/v1/submissions/{sa}/metadata"),
            false,
            json_body(json!({"description": "Edited"})),
            [401, 404, 200, 200],
        ),
        row(
            "POST",
            "/api/v1/submissions/{id}/withdrawal",
            format!("/api/v1/submissions/{sa}/withdrawal"),
            false,
            json_body(json!({"withdrawn": false})),
            [401, 404, 200, 403],
        ),
        row(
            "GET",
            "/api/v1/submissions/{id}/files.zip",
            format!("/api/v1/submissions/{sa}/files.zip"),
            false,
            none(),
            [401, 404, 200, 200],
        ),
        row(
            "GET",
            "/api/v1/stats",
            "/api/v1/stats",
            false,
            none(),
            [401, 403, 403, 200],
        ),
        row(
            "POST",
            "/api/v1/submissions/{id}/cancel",
            format!("/api/v1/submissions/{sa}/cancel"),
            false,
            none(),
            [401, 404, 200, 409],
        ),
        row(
            "GET",
            "/api/v1/queue",
            "/api/v1/queue",
            false,
            none(),
            [401, 403, 403, 200],
        ),
        row(
            "POST",
            "/api/v1/worker-tokens",
            "/api/v1/worker-tokens",
            false,
            json_body(json!({"name": "w"})),
            [401, 403, 403, 201],
        ),
        row(
            "GET",
            "/api/v1/workers",
            "/api/v1/workers",
            false,
            none(),
            [401, 403, 403, 200],
        ),
        row(
            "GET",
            "/api/v1/worker-tokens",
            "/api/v1/worker-tokens",
            false,
            none(),
            [401, 403, 403, 200],
        ),
        row(
            "GET",
            "/api/v1/challenge",
            "/api/v1/challenge",
            false,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "PATCH",
            "/api/v1/challenge",
            "/api/v1/challenge",
            false,
            json_body(json!({"name": "Matrix challenge"})),
            [401, 403, 403, 200],
        ),
        row(
            "GET",
            "/api/v1/announcements",
            "/api/v1/announcements",
            false,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "POST",
            "/api/v1/announcements",
            "/api/v1/announcements",
            false,
            json_body(json!({"title": "News", "body": "*text*"})),
            [401, 403, 403, 201],
        ),
        row(
            "DELETE",
            "/api/v1/announcements/{id}",
            format!("/api/v1/announcements/{api_news}"),
            false,
            none(),
            [401, 403, 403, 200],
        ),
        row(
            "GET",
            "/api/v1/tracks/{track}/compare",
            format!("/api/v1/tracks/t/compare?entries={sa},{sb}"),
            false,
            none(),
            [404, 404, 404, 404],
        ),
        row(
            "GET",
            "/api/v1/tracks/{track}/compare",
            format!("/api/v1/tracks/h/compare?entries={sa},{sb}"),
            false,
            none(),
            [404, 404, 404, 404],
        ),
        row(
            "GET",
            "/api/v1/tracks/{track}/compare",
            format!("/api/v1/tracks/t/compare?entries={sa}"),
            false,
            none(),
            [400, 400, 400, 400],
        ),
        row(
            "POST",
            "/api/v1/tracks/{track}/accept-rules",
            "/api/v1/tracks/t/accept-rules",
            false,
            none(),
            [401, 200, 200, 403],
        ),
        row(
            "POST",
            "/api/v1/tracks/{track}/accept-rules",
            "/api/v1/tracks/h/accept-rules",
            false,
            none(),
            [401, 404, 404, 403],
        ),
        row(
            "GET",
            "/api/v1/tracks/{track}/rules-acceptances",
            "/api/v1/tracks/t/rules-acceptances",
            false,
            none(),
            [401, 403, 403, 200],
        ),
        row(
            "DELETE",
            "/api/v1/worker-tokens/{id}",
            format!("/api/v1/worker-tokens/{spare_worker}"),
            false,
            none(),
            [401, 403, 403, 200],
        ),
        // The worker API: worker tokens only (people's tokens are 403; see the worker column
        // below).
        row(
            "POST",
            "/api/v1/worker/claim",
            "/api/v1/worker/claim",
            false,
            none(),
            [401, 403, 403, 403],
        ),
        row(
            "POST",
            "/api/v1/worker/heartbeat",
            "/api/v1/worker/heartbeat",
            false,
            lease(),
            [401, 403, 403, 403],
        ),
        row(
            "POST",
            "/api/v1/worker/complete",
            "/api/v1/worker/complete",
            false,
            json_body(
                json!({"submission_id": "0".repeat(24), "lease_token": 1, "outcome": {"failed": "x"}}),
            ),
            [401, 403, 403, 403],
        ),
        row(
            "POST",
            "/api/v1/worker/release",
            "/api/v1/worker/release",
            false,
            lease(),
            [401, 403, 403, 403],
        ),
        row(
            "GET",
            "/api/v1/worker/files/{sha256}",
            format!("/api/v1/worker/files/{}", "0".repeat(64)),
            false,
            none(),
            [401, 403, 403, 403],
        ),
        // ---- pages (session cookie; 303 to /login when anonymous) ----
        row("GET", "/", "/", true, none(), [200, 200, 200, 200]),
        row(
            "GET",
            "/tracks/{track}",
            "/tracks/t",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/tracks/{track}",
            "/tracks/h",
            true,
            none(),
            [404, 404, 404, 200],
        ),
        // A queued submission is no entry yet (api.rs shows a ranked one to everybody).
        row(
            "GET",
            "/tracks/{track}/entries/{id}",
            format!("/tracks/t/entries/{sa}"),
            true,
            none(),
            [404, 404, 404, 404],
        ),
        // Queued submissions are no entries to compare either; a wrong count is a 400.
        row(
            "GET",
            "/tracks/{track}/compare",
            format!("/tracks/t/compare?entries={sa},{sb}"),
            true,
            none(),
            [404, 404, 404, 404],
        ),
        row(
            "GET",
            "/tracks/{track}/compare",
            format!("/tracks/h/compare?entries={sa},{sb}"),
            true,
            none(),
            [404, 404, 404, 404],
        ),
        row(
            "GET",
            "/tracks/{track}/compare",
            format!("/tracks/t/compare?entries={sa}"),
            true,
            none(),
            [400, 400, 400, 400],
        ),
        row(
            "GET",
            "/tracks/{track}/sample.zip",
            "/tracks/t/sample.zip",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/tracks/{track}/sample.zip",
            "/tracks/h/sample.zip",
            true,
            none(),
            [404, 404, 404, 200],
        ),
        row(
            "GET",
            "/tracks/{track}/submit",
            "/tracks/t/submit",
            true,
            none(),
            [303, 200, 200, 403],
        ),
        row(
            "POST",
            "/tracks/{track}/submit",
            "/tracks/t/submit",
            true,
            multipart(est_form),
            [303, 303, 303, 403],
        ),
        row(
            "GET",
            "/register",
            "/register",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/login",
            "/login",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "POST",
            "/login",
            "/login",
            true,
            form(|_| "username=alice&password=wrong-password".into()),
            [401, 401, 401, 401],
        ),
        row("GET", "/team", "/team", true, none(), [303, 200, 200, 200]),
        row(
            "POST",
            "/team/tokens",
            "/team/tokens",
            true,
            none(),
            [303, 303, 303, 303],
        ),
        row(
            "POST",
            "/team/tokens/{id}/revoke",
            format!("/team/tokens/{tok_page}/revoke"),
            true,
            none(),
            [303, 404, 303, 404],
        ),
        row(
            "GET",
            "/submissions",
            "/submissions",
            true,
            none(),
            [303, 200, 200, 403],
        ),
        row(
            "GET",
            "/submissions/{id}",
            format!("/submissions/{sb}"),
            true,
            none(),
            [303, 200, 404, 200],
        ),
        row(
            "POST",
            "/submissions/{id}/cancel",
            format!("/submissions/{sb}/cancel"),
            true,
            none(),
            [303, 303, 404, 409],
        ),
        row(
            "GET",
            "/submissions/{id}/files.zip",
            format!("/submissions/{sa}/files.zip"),
            true,
            none(),
            [303, 404, 200, 200],
        ),
        row(
            "POST",
            "/submissions/{id}/metadata",
            format!("/submissions/{sa}/metadata"),
            true,
            form(|_| "description=Edited".into()),
            [303, 404, 303, 303],
        ),
        row(
            "GET",
            "/tracks/{track}/data",
            "/tracks/t/data",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/tracks/{track}/data",
            "/tracks/h/data",
            true,
            none(),
            [404, 404, 404, 200],
        ),
        row(
            "GET",
            "/announcements/{id}",
            format!("/announcements/{shown_news}"),
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/admin/stats",
            "/admin/stats",
            true,
            none(),
            [303, 403, 403, 200],
        ),
        row(
            "GET",
            "/admin/tracks/{track}/stats",
            "/admin/tracks/t/stats",
            true,
            none(),
            [303, 403, 403, 200],
        ),
        row(
            "GET",
            "/admin/teams/{id}",
            "/admin/teams/99999",
            true,
            none(),
            [303, 403, 403, 404],
        ),
        row(
            "POST",
            "/admin/markdown-preview",
            "/admin/markdown-preview",
            true,
            form(|_| "text=**x**".into()),
            [303, 403, 403, 200],
        ),
        row(
            "GET",
            "/admin",
            "/admin",
            true,
            none(),
            [303, 403, 403, 200],
        ),
        row(
            "GET",
            "/rules",
            "/rules",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/evaluation",
            "/evaluation",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/announcements",
            "/announcements",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/announcements.atom",
            "/announcements.atom",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "POST",
            "/submissions/{id}/withdraw",
            format!("/submissions/{sa}/withdraw"),
            true,
            form(|_| "withdrawn=false".to_owned()),
            [303, 404, 303, 403],
        ),
        row(
            "POST",
            "/submissions/{id}/select",
            format!("/submissions/{sa}/select"),
            true,
            form(|_| "selected=true".to_owned()),
            [303, 404, 409, 403],
        ),
        row(
            "POST",
            "/tracks/{track}/accept-rules",
            "/tracks/t/accept-rules",
            true,
            form(|_| "accept=yes".to_owned()),
            [303, 303, 303, 403],
        ),
        row(
            "POST",
            "/admin/challenge",
            "/admin/challenge",
            true,
            form(|r| format!("name=Page+{r}")),
            [303, 403, 403, 303],
        ),
        row(
            "POST",
            "/admin/announcements",
            "/admin/announcements",
            true,
            form(|r| format!("title=From+{r}&body=x")),
            [303, 403, 403, 303],
        ),
        row(
            "POST",
            "/admin/announcements/{id}/delete",
            format!("/admin/announcements/{page_news}/delete"),
            true,
            none(),
            [303, 403, 403, 303],
        ),
        row(
            "POST",
            "/admin/tracks",
            "/admin/tracks",
            true,
            form(|r| format!("slug=page-{}&name=Page", r.to_lowercase())),
            [303, 403, 403, 303],
        ),
        row(
            "GET",
            "/admin/tracks/{track}",
            "/admin/tracks/t",
            true,
            none(),
            [303, 403, 403, 200],
        ),
        row(
            "GET",
            "/admin/tracks/{track}/submissions.zip",
            "/admin/tracks/t/submissions.zip",
            true,
            none(),
            [303, 403, 403, 200],
        ),
        row(
            "POST",
            "/admin/tracks/{track}",
            "/admin/tracks/t",
            true,
            form(|_| "description=from+the+page".into()),
            [303, 403, 403, 303],
        ),
        row(
            "POST",
            "/admin/tracks/{track}/sequences",
            "/admin/tracks/t/sequences",
            true,
            multipart(|r| gt_form(&format!("page{r}"))),
            [303, 403, 403, 303],
        ),
        row(
            "POST",
            "/admin/tracks/{track}/rescore",
            "/admin/tracks/t/rescore",
            true,
            none(),
            [303, 403, 403, 303],
        ),
        row(
            "POST",
            "/admin/submissions/{id}/flags",
            format!("/admin/submissions/{sa}/flags"),
            true,
            form(|_| "flagged=on".into()),
            [303, 403, 403, 303],
        ),
        row(
            "POST",
            "/admin/worker-tokens",
            "/admin/worker-tokens",
            true,
            form(|_| "name=page-worker".into()),
            [303, 403, 403, 303],
        ),
        row(
            "POST",
            "/admin/worker-tokens/{id}/revoke",
            format!("/admin/worker-tokens/{spare_page}/revoke"),
            true,
            none(),
            [303, 403, 403, 303],
        ),
        row(
            "GET",
            "/favicon.ico",
            "/favicon.ico",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/static/{*path}",
            "/static/style.css",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/static/{*path}",
            slamboard_server::pages::asset_url("swagger-ui/swagger-ui-bundle.js"),
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/static/{*path}",
            "/static/../Cargo.toml",
            true,
            none(),
            [404, 404, 404, 404],
        ),
        row("GET", "/book", "/book", true, none(), [308, 308, 308, 308]),
        row(
            "GET",
            "/book/",
            "/book/",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/book/{*path}",
            "/book/participants/formats.html",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/book/{*path}",
            "/book/screenshots/admin.png",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/book/{*path}",
            "/book/../SECURITY.md",
            true,
            none(),
            [404, 404, 404, 404],
        ),
        row(
            "GET",
            "/book/{*path}",
            "/book/participants/none.html",
            true,
            none(),
            [404, 404, 404, 404],
        ),
        row(
            "GET",
            "/api/docs",
            "/api/docs",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "POST",
            "/api/v1/account/password",
            "/api/v1/account/password",
            false,
            json_body(json!({"current_password": "x", "new_password": "short"})),
            [401, 422, 422, 422],
        ),
        row(
            "POST",
            "/account/password",
            "/account/password",
            true,
            form(|_| "current_password=x&new_password=short".into()),
            [303, 422, 422, 422],
        ),
        // ---- accounts, links and teams ----
        row(
            "GET",
            "/api/v1/account",
            "/api/v1/account",
            false,
            none(),
            [401, 200, 200, 200],
        ),
        row(
            "PATCH",
            "/api/v1/account",
            "/api/v1/account",
            false,
            json_body(
                json!({"notifications": {"results": false, "deadlines": false, "announcements": false}}),
            ),
            [401, 200, 200, 200],
        ),
        row(
            "POST",
            "/api/v1/account/delete",
            "/api/v1/account/delete",
            false,
            json_body(json!({"password": "not-the-password"})),
            [401, 401, 401, 401],
        ),
        row(
            "POST",
            "/api/v1/account/verify",
            "/api/v1/account/verify",
            false,
            json_body(json!({"token": "lnk_nope"})),
            [404, 404, 404, 404],
        ),
        row(
            "POST",
            "/api/v1/account/password-reset",
            "/api/v1/account/password-reset",
            false,
            json_body(json!({"login": "nobody-at-all"})),
            [202, 202, 202, 202],
        ),
        row(
            "POST",
            "/api/v1/account/password-reset/confirm",
            "/api/v1/account/password-reset/confirm",
            false,
            json_body(json!({"token": "lnk_nope", "new_password": "a-fresh-passphrase-42"})),
            [404, 404, 404, 404],
        ),
        row(
            "PATCH",
            "/api/v1/team",
            "/api/v1/team",
            false,
            json_body(json!({"name": ""})),
            [401, 422, 422, 403],
        ),
        row(
            "POST",
            "/api/v1/team/join",
            "/api/v1/team/join",
            false,
            json_body(json!({"invite": "inv_nope"})),
            [401, 409, 409, 403],
        ),
        row(
            "POST",
            "/api/v1/team/captain",
            "/api/v1/team/captain",
            false,
            json_body(json!({"username": "nobody-at-all"})),
            [401, 404, 404, 403],
        ),
        row(
            "DELETE",
            "/api/v1/team/members/{username}",
            "/api/v1/team/members/nobody-at-all",
            false,
            none(),
            [401, 404, 404, 403],
        ),
        row(
            "POST",
            "/api/v1/team/invite",
            "/api/v1/team/invite",
            false,
            none(),
            [401, 200, 200, 403],
        ),
        row(
            "POST",
            "/api/v1/users/{id}/links",
            "/api/v1/users/99999/links",
            false,
            json_body(json!({"purpose": "reset"})),
            [401, 403, 403, 404],
        ),
        row(
            "POST",
            "/api/v1/teams/{id}/name",
            "/api/v1/teams/99999/name",
            false,
            json_body(json!({"approve": true})),
            [401, 403, 403, 404],
        ),
        row(
            "GET",
            "/verify/{token}",
            "/verify/lnk_nope",
            true,
            none(),
            [404, 404, 404, 404],
        ),
        row(
            "GET",
            "/reset",
            "/reset",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "POST",
            "/reset",
            "/reset",
            true,
            form(|_| "login=nobody-at-all".into()),
            [200, 200, 200, 200],
        ),
        row(
            "GET",
            "/reset/{token}",
            "/reset/lnk_nope",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "POST",
            "/reset/{token}",
            "/reset/lnk_nope",
            true,
            form(|_| "new_password=a-fresh-passphrase-42".into()),
            [404, 404, 404, 404],
        ),
        row(
            "GET",
            "/join/{code}",
            "/join/inv_nope",
            true,
            none(),
            [403, 403, 403, 403],
        ),
        row(
            "POST",
            "/join/{code}",
            "/join/inv_nope",
            true,
            none(),
            [303, 409, 409, 403],
        ),
        row(
            "GET",
            "/unsubscribe/{key}/{what}",
            "/unsubscribe/nokey/results",
            true,
            none(),
            [200, 200, 200, 200],
        ),
        row(
            "POST",
            "/unsubscribe/{key}/{what}",
            "/unsubscribe/nokey/results",
            true,
            none(),
            [404, 404, 404, 404],
        ),
        row(
            "POST",
            "/account",
            "/account",
            true,
            form(|_| "email=".into()),
            [303, 303, 303, 303],
        ),
        row(
            "POST",
            "/account/confirmation",
            "/account/confirmation",
            true,
            none(),
            [303, 409, 409, 409],
        ),
        row(
            "POST",
            "/account/delete",
            "/account/delete",
            true,
            form(|_| "password=not-the-password".into()),
            [303, 403, 403, 403],
        ),
        row(
            "POST",
            "/team/join",
            "/team/join",
            true,
            form(|_| "invite=inv_nope".into()),
            [303, 409, 409, 403],
        ),
        row(
            "POST",
            "/team/captain",
            "/team/captain",
            true,
            form(|_| "username=nobody-at-all".into()),
            [303, 404, 404, 403],
        ),
        row(
            "POST",
            "/team/members/{username}/remove",
            "/team/members/nobody-at-all/remove",
            true,
            none(),
            [303, 404, 404, 403],
        ),
        row(
            "POST",
            "/team/rename",
            "/team/rename",
            true,
            form(|_| "name=".into()),
            [303, 422, 422, 403],
        ),
        row(
            "POST",
            "/team/invite",
            "/team/invite",
            true,
            none(),
            [303, 303, 303, 403],
        ),
        row(
            "POST",
            "/admin/users/{id}/links",
            "/admin/users/99999/links",
            true,
            form(|_| "purpose=reset".into()),
            [303, 403, 403, 404],
        ),
        row(
            "POST",
            "/admin/teams/{id}/name",
            "/admin/teams/99999/name",
            true,
            form(|_| "approve=true".into()),
            [303, 403, 403, 404],
        ),
        row(
            "POST",
            "/admin/teams/{id}/rename",
            "/admin/teams/99999/rename",
            true,
            form(|_| "name=Renamed".into()),
            [303, 403, 403, 404],
        ),
        row(
            "POST",
            "/admin/teams/{id}/members/{username}/remove",
            "/admin/teams/99999/members/alice/remove",
            true,
            none(),
            [303, 403, 403, 404],
        ),
        // ---- organiser tools (a team member gets 403 on each) ----
        row(
            "PATCH",
            "/api/v1/tracks/{track}/sequences/{slug}",
            "/api/v1/tracks/t/sequences/fr2",
            false,
            json_body(json!({"description": "edited"})),
            [401, 403, 403, 200],
        ),
        row(
            "DELETE",
            "/api/v1/tracks/{track}/sequences/{slug}",
            "/api/v1/tracks/t/sequences/nope",
            false,
            none(),
            [401, 403, 403, 404],
        ),
        row(
            "PUT",
            "/api/v1/tracks/{track}/sequences/{slug}/ground-truth",
            "/api/v1/tracks/t/sequences/nope/ground-truth",
            false,
            multipart(est_form),
            [401, 403, 403, 404],
        ),
        row(
            "POST",
            "/api/v1/tracks/{track}/clone",
            "/api/v1/tracks/t/clone",
            false,
            json_body(json!({"slug": "t-copy", "name": "Copy"})),
            [401, 403, 403, 201],
        ),
        row(
            "DELETE",
            "/api/v1/tracks/{track}",
            "/api/v1/tracks/gone",
            false,
            none(),
            [401, 403, 403, 200],
        ),
        row(
            "POST",
            "/api/v1/tracks/{track}/disqualifications",
            "/api/v1/tracks/t/disqualifications",
            false,
            json_body(json!({"team": "Beta", "reason": "matrix"})),
            [401, 403, 403, 201],
        ),
        row(
            "GET",
            "/api/v1/tracks/{track}/disqualifications",
            "/api/v1/tracks/t/disqualifications",
            false,
            none(),
            [401, 403, 403, 200],
        ),
        row(
            "DELETE",
            "/api/v1/tracks/{track}/disqualifications/{team}",
            "/api/v1/tracks/t/disqualifications/Beta",
            false,
            none(),
            [401, 403, 403, 200],
        ),
        row(
            "POST",
            "/api/v1/submissions/{id}/retry",
            format!("/api/v1/submissions/{sa}/retry"),
            false,
            none(),
            [401, 403, 403, 409],
        ),
        row(
            "GET",
            "/api/v1/users",
            "/api/v1/users?q=a",
            false,
            none(),
            [401, 403, 403, 200],
        ),
        row(
            "PATCH",
            "/api/v1/users/{id}",
            "/api/v1/users/99999",
            false,
            json_body(json!({"disabled": false})),
            [401, 403, 403, 404],
        ),
        row(
            "GET",
            "/api/v1/teams",
            "/api/v1/teams",
            false,
            none(),
            [401, 403, 403, 200],
        ),
        row(
            "GET",
            "/api/v1/audit",
            "/api/v1/audit?track=t",
            false,
            none(),
            [401, 403, 403, 200],
        ),
        row(
            "GET",
            "/api/v1/tracks/{track}/submissions.zip",
            "/api/v1/tracks/t/submissions.zip",
            false,
            none(),
            [401, 403, 403, 200],
        ),
        row(
            "GET",
            "/admin/queue",
            "/admin/queue?state=queued&track=t",
            true,
            none(),
            [303, 403, 403, 200],
        ),
        row(
            "POST",
            "/admin/submissions/{id}/retry",
            format!("/admin/submissions/{sa}/retry"),
            true,
            none(),
            [303, 403, 403, 409],
        ),
        row(
            "GET",
            "/admin/people",
            "/admin/people?q=a",
            true,
            none(),
            [303, 403, 403, 200],
        ),
        row(
            "POST",
            "/admin/users/{id}",
            "/admin/users/99999",
            true,
            form(|_| "disabled=false".into()),
            [303, 403, 403, 404],
        ),
        row(
            "POST",
            "/admin/tracks/{track}/sequences/{slug}",
            "/admin/tracks/t/sequences/fr2",
            true,
            form(|_| "category=geometric".into()),
            [303, 403, 403, 303],
        ),
        row(
            "POST",
            "/admin/tracks/{track}/sequences/{slug}/delete",
            "/admin/tracks/t/sequences/nope/delete",
            true,
            none(),
            [303, 403, 403, 404],
        ),
        row(
            "POST",
            "/admin/tracks/{track}/sequences/{slug}/ground-truth",
            "/admin/tracks/t/sequences/nope/ground-truth",
            true,
            multipart(est_form),
            [303, 403, 403, 404],
        ),
        row(
            "POST",
            "/admin/tracks/{track}/archive",
            "/admin/tracks/t/archive",
            true,
            form(|_| "archived=false".into()),
            [303, 403, 403, 303],
        ),
        row(
            "POST",
            "/admin/tracks/{track}/clone",
            "/admin/tracks/t/clone",
            true,
            form(|_| "slug=t-page-copy&name=Copy".into()),
            [303, 403, 403, 303],
        ),
        row(
            "POST",
            "/admin/tracks/{track}/delete",
            "/admin/tracks/gone-page/delete",
            true,
            none(),
            [303, 403, 403, 303],
        ),
        row(
            "POST",
            "/admin/tracks/{track}/disqualifications",
            "/admin/tracks/t/disqualifications",
            true,
            form(|_| "team=Beta&reason=page".into()),
            [303, 403, 403, 303],
        ),
        row(
            "POST",
            "/admin/tracks/{track}/disqualifications/{team}/delete",
            "/admin/tracks/t/disqualifications/Beta/delete",
            true,
            none(),
            [303, 403, 403, 303],
        ),
        row(
            "GET",
            "/admin/audit",
            "/admin/audit",
            true,
            none(),
            [303, 403, 403, 200],
        ),
        // Leaving the team: after every row that needs one (the page first, then the API,
        // which then finds no team).
        row(
            "POST",
            "/team/leave",
            "/team/leave",
            true,
            none(),
            [303, 303, 303, 403],
        ),
        row(
            "POST",
            "/api/v1/team/leave",
            "/api/v1/team/leave",
            false,
            none(),
            [401, 403, 403, 403],
        ),
        // Ending every session and token of a caller: after every row that uses them (the
        // page row then finds its session gone, like a visitor's).
        row(
            "POST",
            "/api/v1/account/logout-everywhere",
            "/api/v1/account/logout-everywhere",
            false,
            none(),
            [401, 200, 200, 200],
        ),
        row(
            "POST",
            "/account/logout-everywhere",
            "/account/logout-everywhere",
            true,
            none(),
            [303, 303, 303, 303],
        ),
        // Registering (like logging in) replaces the browser's session: these two come last.
        row(
            "POST",
            "/register",
            "/register",
            true,
            form(|r| {
                format!(
                    "username=page-{}&password=a-long-password&team=P-{r}",
                    r.to_lowercase()
                )
            }),
            [303, 303, 303, 303],
        ),
        row(
            "POST",
            "/logout",
            "/logout",
            true,
            none(),
            [303, 303, 303, 303],
        ),
    ];
    // A route missing from the table fails the test.
    let mut missing = Vec::new();
    let api = slamboard_server::routes::catalog()
        .into_iter()
        .map(|(d, _)| (d.method, d.path));
    let pages = slamboard_server::pages::catalog()
        .into_iter()
        .map(|(m, p, _, _)| (m, p));
    for (method, path) in api.chain(pages) {
        if !rows
            .iter()
            .any(|r| r.method == method && r.template == path)
        {
            missing.push(format!("{method} {path}"));
        }
    }
    assert!(
        missing.is_empty(),
        "routes missing from the matrix: {missing:?}"
    );
    let mut wrong = Vec::new();
    for r in &rows {
        for (i, role) in ROLES.iter().enumerate() {
            let mut headers: Vec<(&str, String)> = Vec::new();
            if r.page {
                if let Some(c) = &cookies[i] {
                    headers.push(("cookie", c.clone()));
                }
            } else if let Some(t) = &bearer[i] {
                headers.push(("authorization", format!("Bearer {t}")));
            }
            let (ct, body) = (r.body)(role);
            let reply = app
                .with_headers(r.method, &r.path, &headers, ct.as_deref(), body)
                .await;
            if reply.status.as_u16() != r.expect[i] {
                wrong.push(format!(
                    "{} {} as {role}: {} (expected {}) {}",
                    r.method,
                    r.path,
                    reply.status.as_u16(),
                    r.expect[i],
                    reply.text().chars().take(120).collect::<String>()
                ));
            }
            for h in [
                "content-security-policy",
                "x-content-type-options",
                "x-frame-options",
                "referrer-policy",
            ] {
                if !reply.headers.contains_key(h) {
                    wrong.push(format!("{} {} as {role}: no {h} header", r.method, r.path));
                }
            }
        }
    }
    // The worker column: a worker token opens the worker API and nothing else. Every worker
    // route accepts it; on every other route it is no credential (401, or what anonymous
    // callers get; a page, which reads cookies only, answers as to anonymous). Only the
    // repeatable rows: GETs and the worker routes.
    let worker_header = [("authorization", format!("Bearer {worker_token}"))];
    for r in rows
        .iter()
        .filter(|r| r.method == "GET" || r.template.starts_with("/api/v1/worker/"))
    {
        let (ct, body) = (r.body)("worker");
        let got = app
            .with_headers(r.method, &r.path, &worker_header, ct.as_deref(), body)
            .await
            .status
            .as_u16();
        let anonymous = r.expect[0];
        let ok = if r.template.starts_with("/api/v1/worker/") {
            ![401, 403].contains(&got)
        } else if r.page {
            got == anonymous
        } else {
            got == 401 || got == anonymous
        };
        if !ok {
            wrong.push(format!(
                "{} {} with a worker token: {got} (anonymous: {anonymous})",
                r.method, r.path
            ));
        }
    }
    assert!(
        wrong.is_empty(),
        "{} cells differ:\n{}",
        wrong.len(),
        wrong.join("\n")
    );
}

#[tokio::test]
async fn cross_site_form_posts_are_refused_and_same_site_ones_accepted() {
    let app = TestApp::new().await;
    app.team("alice", "Alpha").await;
    let body = b"username=alice&password=a-long-password".to_vec();
    let ct = Some("application/x-www-form-urlencoded");
    let cross = app
        .with_headers(
            "POST",
            "/login",
            &[("sec-fetch-site", "cross-site".into())],
            ct,
            body.clone(),
        )
        .await;
    assert_eq!(cross.status, StatusCode::FORBIDDEN);
    assert!(cross.text().contains("cross-site"), "{}", cross.text());
    let evil = app
        .with_headers(
            "POST",
            "/login",
            &[
                ("origin", "https://evil.example".into()),
                ("host", "localhost".into()),
            ],
            ct,
            body.clone(),
        )
        .await;
    assert_eq!(evil.status, StatusCode::FORBIDDEN);
    let same = app
        .with_headers(
            "POST",
            "/login",
            &[
                ("sec-fetch-site", "same-origin".into()),
                ("origin", "http://localhost".into()),
                ("host", "localhost".into()),
            ],
            ct,
            body,
        )
        .await;
    assert_eq!(same.status, StatusCode::SEE_OTHER);
}

#[tokio::test]
async fn the_public_url_decides_the_secure_cookie_hsts_and_the_accepted_origin() {
    let app = TestApp::with_config(|c| {
        c.public_url = Some(
            slamboard_server::config::PublicUrl::parse("https://board.example.org")
                .expect("a public URL"),
        );
    })
    .await;
    app.team("alice", "Alpha").await;
    let ct = Some("application/x-www-form-urlencoded");
    let body = b"username=alice&password=a-long-password".to_vec();
    // Behind a TLS proxy the app sees a local Host; the cookie is Secure all the same.
    let ok = app
        .with_headers(
            "POST",
            "/login",
            &[
                ("origin", "https://board.example.org".into()),
                ("host", "127.0.0.1:8080".into()),
            ],
            ct,
            body.clone(),
        )
        .await;
    assert_eq!(ok.status, StatusCode::SEE_OTHER, "{}", ok.text());
    let cookie = ok.headers["set-cookie"].to_str().expect("ascii");
    assert!(cookie.contains("; Secure"), "{cookie}");
    assert_eq!(
        ok.headers
            .get("strict-transport-security")
            .and_then(|v| v.to_str().ok()),
        Some("max-age=31536000")
    );
    // An Origin that merely matches the Host is not the public origin.
    let local_origin = app
        .with_headers(
            "POST",
            "/login",
            &[
                ("origin", "http://127.0.0.1:8080".into()),
                ("host", "127.0.0.1:8080".into()),
            ],
            ct,
            body,
        )
        .await;
    assert_eq!(local_origin.status, StatusCode::FORBIDDEN);
    // Without a public URL there is no HSTS (a localhost deployment must not pin it).
    let plain = TestApp::new().await;
    let home = plain.get("/", None).await;
    assert!(!home.headers.contains_key("strict-transport-security"));
}

#[tokio::test]
async fn session_cookies_are_httponly_samesite_not_secure_by_host_rotated_and_expire() {
    let app = TestApp::new().await;
    app.team("alice", "Alpha").await;
    let login = |host: &'static str, cookie: Option<String>| {
        let app = &app;
        async move {
            let mut h = vec![("host", host.to_owned())];
            if let Some(c) = cookie {
                h.push(("cookie", c));
            }
            app.with_headers(
                "POST",
                "/login",
                &h,
                Some("application/x-www-form-urlencoded"),
                b"username=alice&password=a-long-password".to_vec(),
            )
            .await
        }
    };
    let local = login("localhost:8080", None).await;
    let set = local.headers["set-cookie"]
        .to_str()
        .expect("ascii")
        .to_owned();
    assert!(
        set.contains("HttpOnly") && set.contains("SameSite=Lax") && !set.contains("Secure"),
        "{set}"
    );
    // The Host header does not decide Secure (the public URL does: see
    // the_public_url_decides_the_secure_cookie_hsts_and_the_accepted_origin).
    let remote = login("slam.example.org", None).await;
    assert!(
        !remote.headers["set-cookie"]
            .to_str()
            .expect("ascii")
            .contains("Secure"),
        "no Secure flag from a Host header on a plain-HTTP server"
    );
    let first = set.split(';').next().expect("pair").to_owned();
    assert_eq!(
        app.get_with_cookie("/team", &first).await.status,
        StatusCode::OK
    );
    // A second login rotates the session: the old cookie stops working.
    let again = login("localhost", Some(first.clone())).await;
    let second = again.headers["set-cookie"]
        .to_str()
        .expect("ascii")
        .split(';')
        .next()
        .expect("pair")
        .to_owned();
    assert_ne!(first, second);
    assert_eq!(
        app.get_with_cookie("/team", &first).await.status,
        StatusCode::SEE_OTHER
    );
    assert_eq!(
        app.get_with_cookie("/team", &second).await.status,
        StatusCode::OK
    );
    // 12 idle hours end it.
    app.clock.advance(12 * 3600 * 1000 + 1000);
    assert_eq!(
        app.get_with_cookie("/team", &second).await.status,
        StatusCode::SEE_OTHER
    );
    // Logging out ends it at once.
    let third = app.login_cookie("alice", "a-long-password").await;
    app.with_headers(
        "POST",
        "/logout",
        &[("cookie", third.clone())],
        None,
        Vec::new(),
    )
    .await;
    assert_eq!(
        app.get_with_cookie("/team", &third).await.status,
        StatusCode::SEE_OTHER
    );
    // A session in daily use still ends 7 days after its login.
    let busy = app.login_cookie("alice", "a-long-password").await;
    for _ in 0..15 {
        app.clock.advance(11 * 3600 * 1000);
        assert_eq!(
            app.get_with_cookie("/team", &busy).await.status,
            StatusCode::OK
        );
    }
    app.clock.advance(11 * 3600 * 1000);
    assert_eq!(
        app.get_with_cookie("/team", &busy).await.status,
        StatusCode::SEE_OTHER,
        "7 days (168 h) after its login it is over, though used every 11 h (now 176 h)"
    );
}

#[tokio::test]
async fn the_origin_check_compares_the_scheme_and_the_data_is_private_to_its_owner() {
    let app = TestApp::new().await;
    app.team("alice", "Alpha").await;
    let post = |origin: &'static str| {
        let app = &app;
        async move {
            app.with_headers(
                "POST",
                "/login",
                &[("origin", origin.into()), ("host", "localhost:8080".into())],
                Some("application/x-www-form-urlencoded"),
                b"username=alice&password=a-long-password".to_vec(),
            )
            .await
            .status
        }
    };
    assert_eq!(
        post("https://localhost:8080").await,
        StatusCode::FORBIDDEN,
        "another scheme"
    );
    assert_eq!(post("http://localhost:8080").await, StatusCode::SEE_OTHER);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = |p: &std::path::Path| {
            std::fs::metadata(p).expect("exists").permissions().mode() & 0o777
        };
        let dir = &app.state.config.data.data_dir;
        assert_eq!(mode(dir), 0o700, "the data directory");
        // A SQLite database is a file of the data directory (PostgreSQL keeps its own).
        if app.state.db.engine() == slamboard_server::db::Engine::Sqlite {
            assert_eq!(mode(&dir.join("slamboard.db")), 0o600, "the database");
        }
    }
}

#[tokio::test]
async fn tokens_work_only_in_the_authorization_header() {
    let app = TestApp::new().await;
    let (token, _) = app.team("alice", "Alpha").await;
    assert_eq!(
        app.get(&format!("/api/v1/team?token={token}"), None)
            .await
            .status,
        StatusCode::UNAUTHORIZED
    );
    assert_eq!(
        app.get_with_cookie("/api/v1/team", &format!("token={token}"))
            .await
            .status,
        StatusCode::UNAUTHORIZED
    );
    assert_eq!(
        app.get("/api/v1/team", Some(&token)).await.status,
        StatusCode::OK
    );
}

fn zip_of(entries: &[(&str, &[u8])], method: zip::CompressionMethod) -> Vec<u8> {
    common::zip_with(entries, method)
}

async fn upload_zip(app: &TestApp, token: &str, bytes: &[u8]) -> common::Reply {
    app.multipart(
        "/api/v1/tracks/t/submissions",
        Some(token),
        Multipart::default().file("file", "up.zip", bytes),
        &[],
    )
    .await
}

#[tokio::test]
async fn zip_bombs_symlinks_and_too_many_entries_are_refused_and_paths_ignored() {
    let app = TestApp::with_config(|c| c.unzip_limit_mb = 1).await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    // A bomb: 20 MB of one byte packs to a few KB.
    let bomb = zip_of(
        &[("fr1.txt", &vec![b'1'; 20 << 20])],
        zip::CompressionMethod::Deflated,
    );
    assert!(bomb.len() < 100_000);
    let r = upload_zip(&app, &token, &bomb).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert!(
        r.error().1.contains("more than 200 times its packed size"),
        "{}",
        r.text()
    );
    // Stored (not compressed) but over the unpacked limit of 1 MiB.
    let big = zip_of(
        &[("fr1.txt", &vec![b'#'; 3 << 20])],
        zip::CompressionMethod::Stored,
    );
    assert_eq!(
        upload_zip(&app, &token, &big).await.status,
        StatusCode::PAYLOAD_TOO_LARGE
    );
    // A symbolic link entry.
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    zip.add_symlink(
        "fr1.txt",
        "/etc/passwd",
        zip::write::SimpleFileOptions::default(),
    )
    .expect("symlink");
    let r = upload_zip(&app, &token, &zip.finish().expect("zip").into_inner()).await;
    assert!(r.error().1.contains("symbolic link"), "{}", r.text());
    // Too many entries.
    let names: Vec<String> = (0..501).map(|i| format!("x{i}.txt")).collect();
    let many: Vec<(&str, &[u8])> = names.iter().map(|n| (n.as_str(), &b"#"[..])).collect();
    let r = upload_zip(&app, &token, &zip_of(&many, zip::CompressionMethod::Stored)).await;
    assert!(r.error().1.contains("501 entries"), "{}", r.text());
    // Zip-slip names: the path is ignored, only the stem names the sequence.
    let est = std::fs::read(data("freiburg1_xyz-rgbdslam.txt")).expect("est");
    let slip = zip_of(
        &[("../../../../tmp/fr1.txt", &est)],
        zip::CompressionMethod::Deflated,
    );
    let r = upload_zip(&app, &token, &slip).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text());
    assert!(
        !std::path::Path::new("/tmp/fr1.txt").exists(),
        "nothing is written where an entry path points"
    );
    assert_eq!(app.count("submissions").await, 1);
}

#[tokio::test]
async fn a_zip_entry_that_inflates_past_its_declared_size_is_refused_and_stores_nothing() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    // 2 MB of digits (poorly compressible, so the ratio check passes), whose local and
    // central headers are then made to declare 100,000 bytes.
    let mut state = 12_345u64;
    let content: Vec<u8> = (0..2_000_000)
        .map(|i| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1);
            if i % 80 == 79 {
                b'\n'
            } else {
                b'0' + (state >> 60) as u8 % 10
            }
        })
        .collect();
    let mut zip = zip_of(&[("fr1.txt", &content)], zip::CompressionMethod::Deflated);
    let declared = 100_000u32.to_le_bytes();
    let local = zip
        .windows(4)
        .position(|w| w == b"PK\x03\x04")
        .expect("local header");
    zip[local + 22..local + 26].copy_from_slice(&declared);
    let central = zip
        .windows(4)
        .position(|w| w == b"PK\x01\x02")
        .expect("central header");
    zip[central + 24..central + 28].copy_from_slice(&declared);
    let r = upload_zip(&app, &token, &zip).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert!(
        r.error()
            .1
            .contains("more than the 100000 bytes its header declares"),
        "{}",
        r.text()
    );
    assert_eq!(app.count("submissions").await, 0);
    let tmp = app.state.config.data.data_dir.join("tmp");
    let left = std::fs::read_dir(&tmp).map_or(0, |d| d.count());
    assert_eq!(left, 0, "no temporary file is left behind");
}

#[tokio::test]
async fn a_trajectory_file_of_comments_past_its_byte_bound_is_refused() {
    // A track of at most 10 poses per file: 10 * 512 bytes + 1 MiB.
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let patched = app
        .json(
            "PATCH",
            "/api/v1/tracks/t",
            Some(&org),
            json!({"max_poses": 10}),
        )
        .await;
    assert_eq!(patched.status, StatusCode::OK, "{}", patched.text());
    let (token, _) = app.team("alice", "Alpha").await;
    let mut file = TINY_EST.to_vec();
    let comment = format!("# {}\n", "x".repeat(1000));
    while file.len() <= (10 * 512 + (1 << 20)) as usize {
        file.extend_from_slice(comment.as_bytes());
    }
    let r = app
        .multipart(
            "/api/v1/tracks/t/submissions",
            Some(&token),
            Multipart::default().file("file", "fr1.txt", &file),
            &[],
        )
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert!(r.error().1.contains("comments included"), "{}", r.text());
    assert_eq!(app.count("submissions").await, 0);
}

#[tokio::test]
async fn an_upload_of_thousands_of_parts_is_a_413_and_stores_nothing() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let mut body = Multipart::default();
    for i in 0..2_000 {
        body = body.file("file", &format!("x{i}.txt"), b"#");
    }
    let r = app
        .multipart("/api/v1/tracks/t/submissions", Some(&token), body, &[])
        .await;
    assert_eq!(r.status, StatusCode::PAYLOAD_TOO_LARGE, "{}", r.text());
    assert!(r.error().1.contains("more than 600 parts"), "{}", r.text());
    assert_eq!(app.count("submissions").await, 0);
    let tmp = app.state.config.data.data_dir.join("tmp");
    assert_eq!(std::fs::read_dir(&tmp).map_or(0, |d| d.count()), 0);
    // Within the cap, an upload with many text parts is accepted as before.
    let est = std::fs::read(data("freiburg1_xyz-rgbdslam.txt")).expect("est");
    let mut body = Multipart::default().file("file", "fr1.txt", &est);
    for i in 0..20 {
        body = body.text(&format!("extra{i}"), "x");
    }
    let r = app
        .multipart("/api/v1/tracks/t/submissions", Some(&token), body, &[])
        .await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text());
}

#[tokio::test]
async fn an_upload_to_a_closed_track_is_refused_before_its_body_is_read() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({"closes_at": "2020-01-01T00:00:00Z"}))
        .await;
    let (token, _) = app.team("alice", "Alpha").await;
    // A body that never arrives: only a check made before reading it can answer.
    let body = axum::body::Body::from_stream(futures_util::stream::pending::<
        Result<bytes::Bytes, std::io::Error>,
    >());
    let req = axum::http::Request::builder()
        .method("POST")
        .uri("/api/v1/tracks/t/submissions")
        .header("authorization", format!("Bearer {token}"))
        .header(
            "content-type",
            format!("multipart/form-data; boundary={}", common::BOUNDARY),
        )
        .body(body)
        .expect("request");
    let r = tokio::time::timeout(std::time::Duration::from_secs(5), app.send(req))
        .await
        .expect("answered without the body");
    assert_eq!(r.status, StatusCode::CONFLICT, "{}", r.text());
    assert!(r.error().1.contains("closed"), "{}", r.text());
}

#[tokio::test]
async fn oversized_bodies_are_a_413_on_upload_and_small_routes() {
    let app = TestApp::with_config(|c| c.upload_limit_mb = 2).await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let big = vec![b'#'; 3 << 20];
    let r = app
        .multipart(
            "/api/v1/tracks/t/submissions",
            Some(&token),
            Multipart::default().file("file", "fr1.txt", &big),
            &[],
        )
        .await;
    assert_eq!(r.status, StatusCode::PAYLOAD_TOO_LARGE, "{}", r.text());
    assert_eq!(r.error().0, "payload_too_large");
    let huge_json = json!({"username": "x".repeat(100_000), "password": "p"});
    let r = app.json("POST", "/api/v1/tokens", None, huge_json).await;
    assert_eq!(
        r.status,
        StatusCode::PAYLOAD_TOO_LARGE,
        "small routes take 64 KiB at most: {}",
        r.text()
    );
    assert_eq!(app.count("submissions").await, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_upload_body_is_cut_off() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let app = TestApp::with_config(|c| c.body_idle_timeout_s = 1).await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let served = app.serve_tcp().await;
    let addr = served.addr;
    let mut sock = tokio::net::TcpStream::connect(addr).await.expect("connect");
    let head = format!(
        "POST /api/v1/tracks/t/submissions HTTP/1.1\r\nHost: localhost\r\nAuthorization: Bearer {token}\r\nContent-Type: multipart/form-data; boundary={BOUNDARY}\r\nContent-Length: 100000\r\n\r\n--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"file\"; filename=\"fr1.txt\"\r\n\r\n1 0 0 0"
    );
    sock.write_all(head.as_bytes()).await.expect("write");
    let started = std::time::Instant::now();
    let mut buf = vec![0u8; 4096];
    let n = tokio::time::timeout(std::time::Duration::from_secs(10), sock.read(&mut buf))
        .await
        .expect("an answer within 10 s")
        .expect("read");
    let reply = String::from_utf8_lossy(&buf[..n]);
    assert!(
        reply.starts_with("HTTP/1.1 400") || reply.starts_with("HTTP/1.1 408"),
        "{reply}"
    );
    assert!(started.elapsed() < std::time::Duration::from_secs(5));
    assert_eq!(app.count("submissions").await, 0);
}

/// Whether the server has closed `sock` (it reads EOF or a reset without waiting).
fn closed_by_server(sock: &std::net::TcpStream) -> bool {
    use std::io::Read;
    sock.set_nonblocking(true).expect("nonblocking");
    let mut byte = [0u8; 1];
    match (&*sock).read(&mut byte) {
        Ok(0) => true,
        Ok(_) => false,
        Err(e) => e.kind() != std::io::ErrorKind::WouldBlock,
    }
}

/// Sends `request` on a new connection and reads the answer to its end (the request says
/// `Connection: close`).
fn exchange(addr: std::net::SocketAddr, request: &[u8]) -> String {
    use std::io::{Read, Write};
    let mut sock = std::net::TcpStream::connect(addr).expect("connect");
    sock.set_read_timeout(Some(std::time::Duration::from_secs(10)))
        .expect("timeout");
    sock.write_all(request).expect("write");
    let mut reply = Vec::new();
    sock.read_to_end(&mut reply).expect("an answer");
    String::from_utf8_lossy(&reply).into_owned()
}

/// A connection that completed one request and stays open (keep-alive).
fn kept_alive(addr: std::net::SocketAddr) -> std::net::TcpStream {
    use std::io::{Read, Write};
    let mut sock = std::net::TcpStream::connect(addr).expect("connect");
    sock.write_all(b"GET /healthz HTTP/1.1\r\nHost: localhost\r\n\r\n")
        .expect("write");
    let mut reply = [0u8; 1024];
    let n = sock.read(&mut reply).expect("read");
    assert!(reply[..n].starts_with(b"HTTP/1.1 200"));
    sock
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idle_and_half_sent_connections_past_the_cap_leave_room_and_time_out() {
    use std::io::Write;
    use std::thread::sleep;
    use std::time::{Duration, Instant};
    const CAP: usize = 16;
    let app = TestApp::with_config(|c| {
        c.header_read_timeout_s = 1;
        c.idle_timeout_s = 3;
        c.http_max_connections = CAP as u64;
    })
    .await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let served = app.serve_tcp().await;
    let addr = served.addr;
    let estimate = std::fs::read(data("freiburg1_xyz-groundtruth.txt")).expect("estimate");
    tokio::task::spawn_blocking(move || {
        // An attacker holds more connections than the cap: idle ones and ones that never
        // finish their request head.
        let idle: Vec<_> = (0..2 * CAP).map(|_| kept_alive(addr)).collect();
        let half: Vec<_> = (0..2 * CAP)
            .map(|_| {
                let mut sock = std::net::TcpStream::connect(addr).expect("connect");
                sock.write_all(b"GET /healthz HTTP/1.1\r\nHost: loc")
                    .expect("write");
                sock
            })
            .collect();
        let started = Instant::now();
        let health = exchange(
            addr,
            b"GET /healthz HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n",
        );
        assert!(health.starts_with("HTTP/1.1 200"), "{health}");
        assert!(started.elapsed() < Duration::from_secs(1));
        let body = Multipart::default()
            .file("file", "fr1.txt", &estimate)
            .text("method_name", "Ours")
            .finish();
        let mut upload = format!(
            "POST /api/v1/tracks/t/submissions HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\nAuthorization: Bearer {token}\r\nContent-Type: multipart/form-data; boundary={BOUNDARY}\r\nContent-Length: {}\r\n\r\n",
            body.len()
        )
        .into_bytes();
        upload.extend(&body);
        let reply = exchange(addr, &upload);
        assert!(reply.starts_with("HTTP/1.1 202"), "{reply}");
        // Room was made by closing the least recently active connections: at most the cap
        // of the attacker's stay open.
        sleep(Duration::from_millis(200));
        let open = idle
            .iter()
            .chain(&half)
            .filter(|s| !closed_by_server(s))
            .count();
        assert!(open <= CAP, "{open} of the attacker's connections still open");
        // A request head that never completes is cut off after the header timeout.
        sleep(Duration::from_millis(1500));
        assert!(half.iter().all(closed_by_server), "half-sent heads still open");
        drop((idle, half));
        // A kept-alive connection outlives the header timeout, and is closed after the idle
        // timeout.
        let quiet: Vec<_> = (0..4).map(|_| kept_alive(addr)).collect();
        sleep(Duration::from_millis(1800));
        assert!(!quiet.iter().any(closed_by_server), "closed before the idle timeout");
        sleep(Duration::from_millis(2000));
        assert!(quiet.iter().all(closed_by_server), "idle connections still open");
    })
    .await
    .expect("the client side");
    assert_eq!(app.count("submissions").await, 1);
}

#[tokio::test]
async fn password_checks_wait_for_a_hashing_slot_and_a_saturated_server_answers_503() {
    let app = TestApp::new().await;
    app.team("alice", "Alpha").await;
    let login = || {
        app.json(
            "POST",
            "/api/v1/tokens",
            None,
            json!({"username": "nobody-at-all", "password": "a-made-up-password"}),
        )
    };
    // Every slot busy (a flood of logins in progress): the next check waits a second, then
    // gets a 503 that says to retry, instead of running one more 19 MiB hash.
    let held = app.state.hashing.take_all().await.expect("slots");
    let started = std::time::Instant::now();
    let r = login().await;
    assert_eq!(r.status, StatusCode::SERVICE_UNAVAILABLE, "{}", r.text());
    assert!(r.headers.contains_key("retry-after"));
    assert!(started.elapsed() < std::time::Duration::from_secs(3));
    assert_eq!(
        app.get("/healthz", None).await.status,
        StatusCode::OK,
        "the rest of the server answers meanwhile"
    );
    drop(held);
    assert_eq!(login().await.status, StatusCode::UNAUTHORIZED);
}

#[tokio::test]
async fn look_alike_names_invisible_characters_weak_passwords_and_script_links_are_refused() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (token, _) = app.team("alice", "Alpha").await;
    let register = |user: &str, password: &str, team: &str| {
        app.json(
            "POST",
            "/api/v1/register",
            None,
            json!({"username": user, "password": password, "team": team}),
        )
    };
    let r = register("bob", "a-long-password", "\u{0410}lpha").await;
    assert_eq!(r.status, StatusCode::CONFLICT, "{}", r.text());
    assert!(
        r.error()
            .1
            .contains("looks too much like the existing team 'Alpha'"),
        "{}",
        r.text()
    );
    let r = register("carol", "a-long-password", "Be\u{200B}ta").await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert!(r.error().1.contains("U+200B"), "{}", r.text());
    let r = register("aIice", "a-long-password", "Gamma").await;
    assert_eq!(r.status, StatusCode::CONFLICT, "{}", r.text());
    let r = register("dave", "password123", "Delta").await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert!(r.error().1.contains("too easy to guess"), "{}", r.text());
    let r = register("erin", "qwertyuiop1", "Epsilon").await;
    assert_eq!(
        r.status,
        StatusCode::UNPROCESSABLE_ENTITY,
        "a keyboard walk: {}",
        r.text()
    );
    assert_eq!(
        register("frank", "a-long-password", "Ｚｅｔａ")
            .await
            .json()["team"],
        "Zeta",
        "team names are stored in NFKC"
    );
    let r = app
        .multipart(
            "/api/v1/tracks/t/submissions",
            Some(&token),
            Multipart::default()
                .text("paper_url", "javascript:alert(1)")
                .file("file", "fr1.txt", TINY_EST),
            &[],
        )
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert!(r.error().1.contains("paper_url"), "{}", r.text());
    assert_eq!(app.count("submissions").await, 0);
}

#[tokio::test]
async fn failed_logins_are_limited_per_client_across_usernames() {
    let app = TestApp::new().await;
    let attempt = |i: usize| {
        app.json(
            "POST",
            "/api/v1/tokens",
            None,
            json!({"username": format!("guess{i}"), "password": "a-made-up-password"}),
        )
    };
    for i in 0..60 {
        assert_eq!(
            attempt(i).await.status,
            StatusCode::UNAUTHORIZED,
            "attempt {i}"
        );
    }
    let over = attempt(60).await;
    assert_eq!(
        over.status,
        StatusCode::TOO_MANY_REQUESTS,
        "{}",
        over.text()
    );
    assert!(
        over.error().1.contains("from your address"),
        "{}",
        over.text()
    );
}

#[tokio::test]
async fn login_registration_and_upload_are_rate_limited_with_retry_after() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    // No quota: the rate limit is what stops the 21st upload.
    app.standard_track(&org, json!({"daily_limit": null, "total_limit": null}))
        .await;
    let (token, _) = app.team("alice", "Alpha").await;
    // team() logged alice in once; 19 more attempts use up the 20 of the window.
    for _ in 0..19 {
        let r = app
            .json(
                "POST",
                "/api/v1/tokens",
                None,
                json!({"username": "alice", "password": "wrong-password"}),
            )
            .await;
        assert_eq!(r.status, StatusCode::UNAUTHORIZED);
    }
    // The 21st attempt is refused, even with the right password.
    let over = app
        .json(
            "POST",
            "/api/v1/tokens",
            None,
            json!({"username": "alice", "password": "a-long-password"}),
        )
        .await;
    assert_eq!(
        over.status,
        StatusCode::TOO_MANY_REQUESTS,
        "{}",
        over.text()
    );
    let retry: u64 = over.headers["retry-after"]
        .to_str()
        .expect("ascii")
        .parse()
        .expect("seconds");
    assert_eq!(
        retry, 15,
        "20 per 5 minutes: after the 20, one attempt comes back every 15 s"
    );
    app.clock.advance(15_000);
    let attempt = || {
        app.json(
            "POST",
            "/api/v1/tokens",
            None,
            json!({"username": "alice", "password": "wrong-password"}),
        )
    };
    assert_eq!(
        attempt().await.status,
        StatusCode::UNAUTHORIZED,
        "one is back"
    );
    assert_eq!(
        attempt().await.status,
        StatusCode::TOO_MANY_REQUESTS,
        "and only one"
    );
    assert_eq!(
        app.json(
            "POST",
            "/api/v1/tokens",
            None,
            json!({"username": "org", "password": "organiser-password"})
        )
        .await
        .status,
        StatusCode::CREATED,
        "another user is not affected"
    );
    app.clock.advance(301_000);
    assert_eq!(
        app.json(
            "POST",
            "/api/v1/tokens",
            None,
            json!({"username": "alice", "password": "a-long-password"})
        )
        .await
        .status,
        StatusCode::CREATED
    );
    for i in 0..9 {
        let r = app.json("POST", "/api/v1/register", None, json!({"username": format!("user{i}"), "password": "a-long-password", "team": format!("T{i}")})).await;
        assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    }
    let r = app
        .json(
            "POST",
            "/api/v1/register",
            None,
            json!({"username": "user10", "password": "a-long-password", "team": "T10"}),
        )
        .await;
    assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS);
    for _ in 0..20 {
        let r = app
            .multipart(
                "/api/v1/tracks/t/submissions",
                Some(&token),
                Multipart::default().file("file", "fr1.txt", TINY_EST),
                &[],
            )
            .await;
        assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text());
    }
    let r = app
        .multipart(
            "/api/v1/tracks/t/submissions",
            Some(&token),
            Multipart::default().file("file", "fr1.txt", TINY_EST),
            &[],
        )
        .await;
    assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS);
    assert!(r.headers.contains_key("retry-after"));
    assert_eq!(app.count("submissions").await, 20);
}

#[tokio::test]
async fn the_leaderboard_page_sort_keys_carry_no_more_digits_than_the_shown_numbers() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    app.submit(
        &alice,
        &track,
        &[("fr1", "freiburg1_xyz-rgbdslam.txt")],
        "a",
    )
    .await;
    app.drain().await;
    for metric in ["ate", "r_p", "r_r"] {
        let page = app
            .get(&format!("/tracks/t?metric={metric}"), None)
            .await
            .text();
        let keys: Vec<&str> = page
            .split("data-value=\"")
            .skip(1)
            .filter_map(|rest| rest.split('"').next())
            .collect();
        assert!(!keys.is_empty(), "the table has sort keys");
        for key in keys {
            let decimals = key.split_once('.').map_or(0, |(_, d)| d.len());
            assert!(
                decimals <= 3,
                "{metric}: a sort key with {decimals} decimals ({key}) on an aggregate track"
            );
        }
    }
}

/// The longest run of decimals of any number in `text`, with the number.
fn most_decimals(text: &str) -> (usize, String) {
    let b = text.as_bytes();
    let mut best = (0, String::new());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'.' && i > 0 && b[i - 1].is_ascii_digit() {
            let end = (i + 1..b.len())
                .find(|&j| !b[j].is_ascii_digit())
                .unwrap_or(b.len());
            if end - i - 1 > best.0 {
                let start = (0..i)
                    .rev()
                    .find(|&j| !b[j].is_ascii_digit())
                    .map_or(0, |j| j + 1);
                best = (end - i - 1, text[start..end].to_owned());
            }
            i = end;
        } else {
            i += 1;
        }
    }
    best
}

/// The F1 values of every curve drawn in an F1 figure of `page` (SVG polylines of class
/// `curve`; y = 20 + (1 - F1) * 240 as `pages::plots` draws it).
fn drawn_f1(page: &str) -> Vec<f64> {
    page.split("<polyline class=\"curve\"")
        .skip(1)
        .filter_map(|rest| rest.split("points=\"").nth(1)?.split('"').next())
        .flat_map(|points| {
            points
                .split(' ')
                .filter_map(|p| p.split_once(',')?.1.parse::<f64>().ok())
                .map(|y| 1.0 - (y - 20.0) / 240.0)
                .collect::<Vec<_>>()
        })
        .collect()
}

#[tokio::test]
async fn no_participant_facing_response_carries_ground_truth_values_or_more_than_the_shown_precision()
 {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let id = app
        .submit(
            &alice,
            &track,
            &[
                ("fr1", "freiburg1_xyz-rgbdslam.txt"),
                ("fr2", "fr2_desk_ORB.txt"),
            ],
            "a",
        )
        .await
        .id();
    // One sequence that fails, for its error message.
    let bad = app
        .multipart(
            "/api/v1/tracks/t/submissions",
            Some(&alice),
            Multipart::default().file(
                "file",
                "fr1.txt",
                b"1.0 0 0 0 0 0 0 1\n2.0 1 0 0 0 0 0 1\n3.0 1 1 0 0 0 0 1\n",
            ),
            &[],
        )
        .await;
    let bad_id = bad.id();
    // A second team's entry, to compare with.
    let (bob, _) = app.team("bob", "Beta").await;
    let other = app
        .submit(
            &bob,
            &track,
            &[("fr1", "freiburg1_xyz-rgbdslam_drift.txt")],
            "b",
        )
        .await
        .id();
    app.drain().await;
    let cookie = app.login_cookie("alice", "a-long-password").await;
    // Stamps and coordinates of both fixture GTs, as written in the files.
    let mut needles = Vec::new();
    for file in ["freiburg1_xyz-groundtruth.txt", "fr2_desk_groundtruth.txt"] {
        let text = std::fs::read_to_string(data(file)).expect("gt");
        for line in text.lines().filter(|l| !l.starts_with('#')).step_by(97) {
            // At least 7 characters (stamps, negative or two-digit coordinates with their 4
            // decimals), so that no unrelated number matches by chance.
            needles.extend(
                line.split_whitespace()
                    .take(4)
                    .filter(|v| v.len() >= 7)
                    .map(str::to_owned),
            );
        }
    }
    assert!(needles.len() > 300, "{}", needles.len());
    let mut responses = vec![
        app.get(&format!("/api/v1/submissions/{id}"), Some(&alice))
            .await
            .text(),
        app.get(&format!("/api/v1/submissions/{bad_id}"), Some(&alice))
            .await
            .text(),
        app.get("/api/v1/submissions", Some(&alice)).await.text(),
        app.get("/api/v1/tracks", None).await.text(),
        app.get("/api/v1/tracks/t", Some(&alice)).await.text(),
        app.get("/api/v1/tracks/t/leaderboard", None).await.text(),
        app.get("/api/v1/tracks/t/leaderboard?format=csv", None)
            .await
            .text(),
        app.get("/api/v1/tracks/t/leaderboard?format=latex", None)
            .await
            .text(),
        app.get(
            "/api/v1/tracks/t/leaderboard?format=latex&rank_ub=true",
            None,
        )
        .await
        .text(),
        app.get(
            &format!("/api/v1/tracks/t/compare?entries={id},{other}"),
            None,
        )
        .await
        .text(),
        app.get(
            &format!("/api/v1/tracks/t/compare?entries={other},{id}&format=csv"),
            None,
        )
        .await
        .text(),
    ];
    for page in [
        "/",
        "/tracks/t",
        "/tracks/t?metric=r_p",
        "/tracks/t?metric=r_r",
        "/tracks/t/submit",
        "/tracks/t/data",
        "/submissions",
        &format!("/submissions/{id}"),
        &format!("/submissions/{bad_id}"),
        &format!("/tracks/t/entries/{id}"),
        &format!("/tracks/t/compare?entries={id},{other}"),
    ] {
        let r = app.get_with_cookie(page, &cookie).await;
        assert_eq!(r.status, StatusCode::OK, "{page}");
        responses.push(r.text());
    }
    let refused = app
        .multipart(
            "/api/v1/tracks/t/submissions",
            Some(&alice),
            Multipart::default().file("file", "fr2.txt", b"1305031102 0 0 0 x 0 0 1\n"),
            &[],
        )
        .await;
    responses.push(refused.text());
    // Every number a team or visitor reads has at most the shown 3 decimals (SPEC 7).
    for text in &responses {
        let (decimals, number) = most_decimals(text);
        assert!(
            decimals <= 3,
            "{number} ({decimals} decimals) in a participant-facing response:\n{}",
            text.chars().take(400).collect::<String>()
        );
    }
    // The F1 curves are drawn at 2 decimals, on the leaderboard and the team's own page.
    for page in [
        "/tracks/t",
        &format!("/submissions/{id}"),
        &format!("/tracks/t/entries/{id}"),
        &format!("/tracks/t/compare?entries={id},{other}"),
    ] {
        let drawn = drawn_f1(&app.get_with_cookie(page, &cookie).await.text());
        assert!(drawn.len() >= 10, "{page}: curves are drawn");
        for f in drawn {
            assert!(
                (f * 100.0 - (f * 100.0).round()).abs() < 0.03,
                "{page}: a curve point at F1 {f} is finer than 2 decimals"
            );
        }
    }
    // Metrics are public too (timings there are not GT-derived, so only the values check).
    responses.push(app.get("/metrics", None).await.text());
    for text in &responses {
        for n in &needles {
            assert!(
                !text.contains(n.as_str()),
                "ground-truth value {n} appears in a participant-facing response:\n{}",
                text.chars().take(400).collect::<String>()
            );
        }
    }
    // The checks have teeth: the organiser's full report and page carry full precision.
    let full = app
        .get(&format!("/api/v1/submissions/{id}"), Some(&org))
        .await
        .text();
    assert!(full.contains("\"report\":{") && most_decimals(&full).0 > 3);
    let org_cookie = app.login_cookie("org", "organiser-password").await;
    let drawn = drawn_f1(
        &app.get_with_cookie(&format!("/submissions/{id}"), &org_cookie)
            .await
            .text(),
    );
    assert!(
        drawn
            .iter()
            .any(|f| (f * 100.0 - (f * 100.0).round()).abs() >= 0.03),
        "an organiser sees the curves at full precision"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_hidden_track_or_leaderboard_is_never_served_from_the_cache_under_load() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    let app = Arc::new(TestApp::new().await);
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    for (user, team) in [("alice", "Alpha"), ("bob", "Beta"), ("carol", "Gamma")] {
        let (token, _) = app.team(user, team).await;
        let r = app
            .submit(
                &token,
                "t",
                &[
                    ("fr1", "freiburg1_xyz-rgbdslam.txt"),
                    ("fr2", "fr2_desk_ORB.txt"),
                ],
                team,
            )
            .await;
        assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text());
    }
    app.drain().await;
    // The epoch is odd while a hiding change is committed and not yet undone: a request that
    // starts and ends in the same odd epoch must not get the table. Each state lasts until the
    // readers have made enough reads in it (bounded in time), so a slow machine still overlaps
    // both states instead of failing on a fixed window.
    let epoch = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let hidden_count = Arc::new(AtomicU64::new(0));
    let served_count = Arc::new(AtomicU64::new(0));
    let paths = [
        "/api/v1/tracks/t/leaderboard",
        "/api/v1/tracks/t/leaderboard?format=csv",
        "/api/v1/tracks/t/leaderboard?format=latex",
        "/tracks/t",
    ];
    let mut readers = Vec::new();
    for i in 0..6 {
        let (app, epoch, stop) = (Arc::clone(&app), Arc::clone(&epoch), Arc::clone(&stop));
        let (hidden_count, served_count) = (Arc::clone(&hidden_count), Arc::clone(&served_count));
        readers.push(tokio::spawn(async move {
            let mut leaks = Vec::new();
            let mut k = i;
            while !stop.load(Ordering::SeqCst) {
                let path = paths[k % paths.len()];
                k += 1;
                let before = epoch.load(Ordering::SeqCst);
                let reply = app.get(path, None).await;
                let after = epoch.load(Ordering::SeqCst);
                // The track page of a hidden leaderboard is still a page, without the table.
                let table = reply.status == StatusCode::OK
                    && (path != "/tracks/t" || reply.text().contains("id=\"leaderboard\""));
                if before == after && before % 2 == 1 {
                    hidden_count.fetch_add(1, Ordering::SeqCst);
                    if table {
                        leaks.push(format!("{path} in epoch {before}"));
                    }
                } else if before == after && table {
                    served_count.fetch_add(1, Ordering::SeqCst);
                }
                // A cached answer never waits: let the organiser's task run.
                tokio::task::yield_now().await;
            }
            leaks
        }));
    }
    let patch = |body: Value| {
        let (app, org) = (Arc::clone(&app), org.clone());
        async move {
            let r = app
                .json("PATCH", "/api/v1/tracks/t", Some(&org), body)
                .await;
            assert_eq!(r.status, StatusCode::OK, "{}", r.text());
        }
    };
    // Waits until `count` has grown by `reads` (at least 100 ms, at most 10 s).
    let reads_in_state = |count: Arc<AtomicU64>, reads: u64| async move {
        let start = count.load(Ordering::SeqCst);
        let began = std::time::Instant::now();
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
        while count.load(Ordering::SeqCst) < start + reads
            && began.elapsed() < std::time::Duration::from_secs(10)
        {
            tokio::time::sleep(std::time::Duration::from_millis(10)).await;
        }
    };
    for round in 0..6 {
        reads_in_state(Arc::clone(&served_count), 25).await;
        let field = if round % 2 == 0 {
            "leaderboard_visibility"
        } else {
            "visibility"
        };
        patch(json!({ field: "hidden" })).await;
        epoch.fetch_add(1, Ordering::SeqCst);
        reads_in_state(Arc::clone(&hidden_count), 25).await;
        epoch.fetch_add(1, Ordering::SeqCst);
        patch(json!({ field: "public" })).await;
    }
    stop.store(true, Ordering::SeqCst);
    let mut leaks = Vec::new();
    for r in readers {
        leaks.extend(r.await.expect("reader"));
    }
    let hidden_reads = hidden_count.load(Ordering::SeqCst);
    let served = served_count.load(Ordering::SeqCst);
    assert!(
        hidden_reads > 100 && served > 100,
        "the load must overlap both states: {hidden_reads} hidden reads, {served} served"
    );
    assert!(
        leaks.is_empty(),
        "served while hidden ({} of {hidden_reads}): {:?}",
        leaks.len(),
        &leaks[..leaks.len().min(5)]
    );
}

/// A team's view of a submission with what differs between any two submissions (id, times)
/// and the estimate's own span (its own stamps, echoed to help) taken out.
fn probe_view(mut v: Value) -> Value {
    for k in ["id", "created_at", "finished_at", "metadata"] {
        v[k] = Value::Null;
    }
    if let Some(seqs) = v["sequences"].as_object_mut() {
        for s in seqs.values_mut() {
            if let Some(e) = s["error"].as_str() {
                s["error"] = Value::from(e.split("; the estimate spans").next().unwrap_or(e));
            }
        }
    }
    v
}

#[tokio::test]
async fn probing_the_hidden_ground_truth_with_tiny_estimates_learns_nothing() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    // Default settings: the probing bounds are the defaults.
    let track = app.standard_track(&org, json!({})).await;
    let (mallory, _) = app.team("mallory", "Probe").await;
    let gt = std::fs::read_to_string(data("freiburg1_xyz-groundtruth.txt")).expect("gt");
    let stamps: Vec<&str> = gt
        .lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    // The attack: 3 poses at true GT stamps, at positions the attacker chooses; the ATE of
    // the best fit would tell the distances between GT positions. Then 3 poses just before
    // the GT's start, to find its first stamp from how many matched.
    let at = |rows: &[(&str, [f64; 3])]| -> String {
        rows.iter()
            .map(|(t, p)| format!("{t} {} {} {} 0 0 0 1\n", p[0], p[1], p[2]))
            .collect()
    };
    let probes = [
        at(&[
            (stamps[100], [0.0, 0.0, 0.0]),
            (stamps[1500], [1.0, 0.0, 0.0]),
            (stamps[2900], [0.0, 1.0, 0.0]),
        ]),
        at(&[
            (stamps[100], [0.0, 0.0, 0.0]),
            (stamps[1500], [0.3, 0.0, 0.0]),
            (stamps[2900], [0.0, 0.7, 0.2]),
        ]),
        at(&[
            (stamps[0], [0.0, 0.0, 0.0]),
            (stamps[1], [0.1, 0.0, 0.0]),
            (stamps[2], [0.0, 0.1, 0.0]),
        ]),
        {
            let first: f64 = stamps[0].parse().expect("stamp");
            at(&[
                (&format!("{:.4}", first - 0.5), [0.0, 0.0, 0.0]),
                (&format!("{:.4}", first - 0.4), [0.1, 0.0, 0.0]),
                (&format!("{:.4}", first - 0.3), [0.0, 0.1, 0.0]),
            ])
        },
    ];
    let mut views = Vec::new();
    for probe in &probes {
        let r = app
            .multipart(
                &format!("/api/v1/tracks/{track}/submissions"),
                Some(&mallory),
                Multipart::default().file("file", "fr1.txt", probe.as_bytes()),
                &[],
            )
            .await;
        assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text());
        let id = r.id();
        app.drain().await;
        let seen = app.submission(&id, &mallory).await;
        assert_eq!(
            seen["status"], "failed",
            "a 3-pose probe is not scored: {seen}"
        );
        let page = app
            .get_with_cookie(
                &format!("/submissions/{id}"),
                &app.login_cookie("mallory", "a-long-password").await,
            )
            .await
            .text();
        assert!(page.contains("does not cover enough"), "{page}");
        views.push(probe_view(seen));
    }
    // Every probe got the same answer: matched or not, wherever its poses were.
    for v in &views[1..] {
        assert_eq!(v, &views[0], "two probes were told apart");
    }
    // Each probe cost an attempt: the fifth of the day is the last.
    let r = app
        .submit(
            &mallory,
            &track,
            &[("fr1", "freiburg1_xyz-rgbdslam.txt")],
            "real",
        )
        .await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text());
    let real = r.id();
    let r = app
        .submit(
            &mallory,
            &track,
            &[("fr1", "freiburg1_xyz-rgbdslam.txt")],
            "more",
        )
        .await;
    assert_eq!(r.status, StatusCode::TOO_MANY_REQUESTS, "{}", r.text());
    // A real 30 Hz estimate of the 100 Hz GT is scored; its numbers have the shown precision.
    app.drain().await;
    let seen = app.submission(&real, &mallory).await;
    assert_eq!(seen["sequences"]["fr1"]["status"], "done", "{seen}");
    let ate = seen["sequences"]["fr1"]["ate"].as_f64().expect("ate");
    assert_eq!(ate, (ate * 1000.0).round() / 1000.0);
}

#[tokio::test]
async fn an_estimate_covering_too_little_of_its_sequence_fails_and_the_floor_is_a_setting() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({"daily_limit": null})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let est = std::fs::read_to_string(data("freiburg1_xyz-rgbdslam.txt")).expect("estimate");
    let poses: Vec<&str> = est.lines().filter(|l| !l.starts_with('#')).collect();
    // The first 40% of a real estimate: accurate where it exists, but most of the sequence
    // is missing.
    let part: String = poses[..poses.len() * 2 / 5].join("\n");
    let send = async |body: &str| {
        let r = app
            .multipart(
                &format!("/api/v1/tracks/{track}/submissions"),
                Some(&alice),
                Multipart::default().file("file", "fr1.txt", body.as_bytes()),
                &[],
            )
            .await;
        assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.text());
        let id = r.id();
        app.drain().await;
        id
    };
    let short = send(&part).await;
    let seen = app.submission(&short, &alice).await;
    let err = seen["sequences"]["fr1"]["error"].as_str().expect("failed");
    assert!(err.contains("needs 50% of it"), "{err}");
    assert!(
        !err.contains("coverage 0."),
        "no coverage value for a team: {err}"
    );
    let detail = app.submission(&short, &org).await;
    let detail = detail["sequences"]["fr1"]["error"]
        .as_str()
        .expect("failed");
    assert!(
        detail.contains("below the track's min_coverage 0.5"),
        "{detail}"
    );
    assert!(
        app.get_with_cookie(
            &format!("/tracks/{track}/submit"),
            &app.login_cookie("alice", "a-long-password").await
        )
        .await
        .text()
        .contains("covers at least 50% of it"),
        "the submit page states the floor"
    );
    // An organiser lowers the floor (0-1, checked); the same estimate is then scored.
    let r = app
        .json(
            "PATCH",
            &format!("/api/v1/tracks/{track}"),
            Some(&org),
            json!({"min_coverage": 1.5}),
        )
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    let r = app
        .json(
            "PATCH",
            &format!("/api/v1/tracks/{track}"),
            Some(&org),
            json!({"min_coverage": 0.3}),
        )
        .await;
    assert_eq!(r.json()["min_coverage"], 0.3);
    let id = send(&part).await;
    assert_eq!(
        app.submission(&id, &alice).await["sequences"]["fr1"]["status"],
        "done"
    );
}
