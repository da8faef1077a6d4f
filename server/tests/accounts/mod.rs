//! Account self-service: changing the password (the current one asked; every other session
//! and token ends) and logging out everywhere.

use axum::http::StatusCode;
use serde_json::json;

use crate::common::TestApp;

const NEW: &str = "a-different-passphrase-of-77";

/// Whether a signed-in page still opens with this cookie.
async fn signed_in(app: &TestApp, cookie: &str) -> bool {
    app.get_with_cookie("/team", cookie).await.status == StatusCode::OK
}

#[tokio::test]
async fn a_password_change_asks_for_the_current_one_and_ends_every_other_session() {
    let app = TestApp::new().await;
    let (t1, _) = app.team("alice", "Alpha").await;
    let t2 = app.token("alice", "a-long-password").await;
    let c1 = app.login_cookie("alice", "a-long-password").await;
    let change = |token: &str, current: &str, new: &str| {
        let (app, token) = (&app, token.to_owned());
        let body = json!({"current_password": current, "new_password": new});
        async move {
            app.json("POST", "/api/v1/account/password", Some(&token), body)
                .await
        }
    };
    let r = change(&t1, "not-the-password", NEW).await;
    assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", r.text());
    assert!(
        r.error().1.contains("current password is wrong"),
        "{}",
        r.text()
    );
    let r = change(&t1, "a-long-password", "short").await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert_eq!(
        change("slb_not-a-token", "a-long-password", NEW)
            .await
            .status,
        StatusCode::UNAUTHORIZED
    );
    assert!(signed_in(&app, &c1).await, "nothing changed yet");
    let r = change(&t1, "a-long-password", NEW).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(r.json(), json!({"sessions_ended": 1, "tokens_revoked": 1}));
    assert_eq!(
        app.get("/api/v1/team", Some(&t1)).await.status,
        StatusCode::OK,
        "this token stays"
    );
    assert_eq!(
        app.get("/api/v1/team", Some(&t2)).await.status,
        StatusCode::UNAUTHORIZED
    );
    assert!(!signed_in(&app, &c1).await, "the browser session ended");
    let old = app.try_token("alice", "a-long-password").await;
    assert_eq!(old.status, StatusCode::UNAUTHORIZED);
    app.token("alice", NEW).await;

    // The page: this browser stays signed in, the other one is signed out.
    let here = app.login_cookie("alice", NEW).await;
    let there = app.login_cookie("alice", NEW).await;
    let r = app
        .with_headers(
            "POST",
            "/account/password",
            &[("cookie", here.clone())],
            Some("application/x-www-form-urlencoded"),
            format!("current_password={NEW}&new_password=yet-another-passphrase-9").into_bytes(),
        )
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    let page = app.get_with_cookie("/team", &here).await;
    assert_eq!(page.status, StatusCode::OK);
    assert!(
        page.text().contains(
            "Password changed; signed out elsewhere (1 other session, 2 tokens revoked)."
        ),
        "{}",
        page.text()
    );
    assert!(!signed_in(&app, &there).await);
    app.token("alice", "yet-another-passphrase-9").await;
}

#[tokio::test]
async fn logging_out_everywhere_ends_every_session_and_token_the_callers_too() {
    let app = TestApp::new().await;
    let (t1, _) = app.team("bob", "Beta").await;
    let t2 = app.token("bob", "a-long-password").await;
    let cookie = app.login_cookie("bob", "a-long-password").await;
    let r = app
        .json(
            "POST",
            "/api/v1/account/logout-everywhere",
            Some(&t1),
            json!({}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(r.json(), json!({"sessions_ended": 1, "tokens_revoked": 2}));
    for t in [&t1, &t2] {
        assert_eq!(
            app.get("/api/v1/team", Some(t)).await.status,
            StatusCode::UNAUTHORIZED
        );
    }
    assert!(!signed_in(&app, &cookie).await);
    let token = app.token("bob", "a-long-password").await;
    let cookie = app.login_cookie("bob", "a-long-password").await;
    let r = app
        .with_headers(
            "POST",
            "/account/logout-everywhere",
            &[("cookie", cookie.clone())],
            None,
            Vec::new(),
        )
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER);
    assert_eq!(r.headers["location"], "/login");
    assert!(
        r.headers["set-cookie"]
            .to_str()
            .unwrap_or_default()
            .contains("Max-Age=0"),
        "the cookie is cleared"
    );
    assert!(!signed_in(&app, &cookie).await);
    assert_eq!(
        app.get("/api/v1/team", Some(&token)).await.status,
        StatusCode::UNAUTHORIZED
    );
}
