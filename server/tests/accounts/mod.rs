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

// ---- e-mail: verification, reset, deletion (through a real SMTP server) ----

use crate::common::{Mail, smtp};

/// The one mail to `to` whose subject contains `subject`.
fn the_mail(to: &str, subject: &str) -> Mail {
    let mails: Vec<Mail> = smtp()
        .mails_to(to)
        .into_iter()
        .filter(|m| m.subject.contains(subject))
        .collect();
    assert_eq!(mails.len(), 1, "mails to {to} about '{subject}': {mails:?}");
    mails.into_iter().next().expect("one")
}

/// Registers `user` with `email` and team `team`, confirms the address through the mailed
/// link; returns the API token.
async fn verified(app: &TestApp, user: &str, email: &str, team: &str) -> String {
    let r = app
        .register(user, json!({"email": email, "team": team}))
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    app.send_mail().await;
    let link = the_mail(email, "confirm your e-mail address")
        .link("/verify/")
        .expect("a verification link");
    assert_eq!(app.get(&link, None).await.status, StatusCode::OK);
    app.token(user, "a-long-password").await
}

#[tokio::test]
async fn an_address_is_confirmed_by_its_mailed_link_once_and_a_changed_one_again_within_a_day() {
    let app = TestApp::with_mail().await;
    let r = app
        .register("vera", json!({"email": "vera@example.org", "team": "Vega"}))
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    let t = app.token("vera", "a-long-password").await;
    let account = app.get("/api/v1/account", Some(&t)).await.json();
    assert_eq!(account["email"], "vera@example.org");
    assert_eq!(account["email_verified"], false);
    assert_eq!(account["mail_enabled"], true);
    assert_eq!(app.send_mail().await, 1);
    let mail = the_mail("vera@example.org", "confirm your e-mail address");
    assert_eq!(mail.from, "board@example.org");
    assert!(mail.body.contains("Hello vera"), "{}", mail.body);
    let link = mail.link("/verify/").expect("a link");
    assert!(link.starts_with("/verify/lnk_"), "{link}");
    // The link's secret is stored only as its hash, and the sent mail's body is cleared.
    let secret = link.trim_start_matches("/verify/");
    assert_eq!(
        app.scalar(&format!(
            "SELECT COUNT(*) FROM account_links WHERE token_hash = '{secret}'"
        ))
        .await,
        0
    );
    assert_eq!(
        app.scalar("SELECT COUNT(*) FROM mail_outbox WHERE body <> '' OR sent_at IS NULL")
            .await,
        0
    );
    let page = app.get(&link, None).await;
    assert_eq!(page.status, StatusCode::OK);
    assert!(
        page.text().contains("vera@example.org is confirmed"),
        "{}",
        page.text()
    );
    let account = app.get("/api/v1/account", Some(&t)).await.json();
    assert_eq!(account["email_verified"], true);
    let again = app.get(&link, None).await;
    assert_eq!(again.status, StatusCode::GONE, "a link works once");
    // A new address asks for the current password: a stolen session or token alone cannot
    // move the account to its thief's address (and then reset the password).
    let patch = |token: &str, body: serde_json::Value| {
        let (app, token) = (&app, token.to_owned());
        async move {
            app.json("PATCH", "/api/v1/account", Some(&token), body)
                .await
        }
    };
    let r = patch(&t, json!({"email": "vera@lab.example.org"})).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert!(r.text().contains("current_password"), "{}", r.text());
    let r = patch(
        &t,
        json!({"email": "vera@lab.example.org", "current_password": "wrong-password"}),
    )
    .await;
    assert_eq!(r.status, StatusCode::UNAUTHORIZED, "{}", r.text());
    // With it, the new address waits for its own link (24 h); the account keeps the old
    // confirmed one meanwhile, the old one is told, and every other session and token ends.
    let elsewhere = app.token("vera", "a-long-password").await;
    let r = patch(
        &t,
        json!({"email": "vera@lab.example.org", "current_password": "a-long-password"}),
    )
    .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    let changed = r.json();
    assert_eq!(changed["email"], "vera@example.org", "{changed}");
    assert_eq!(changed["email_verified"], true);
    assert_eq!(changed["pending_email"], "vera@lab.example.org");
    assert_eq!(
        app.get("/api/v1/account", Some(&elsewhere)).await.status,
        StatusCode::UNAUTHORIZED,
        "the other token ended"
    );
    assert_eq!(
        app.get("/api/v1/account", Some(&t)).await.status,
        StatusCode::OK
    );
    app.send_mail().await;
    let told = the_mail("vera@example.org", "your account's address");
    assert!(
        told.body.contains("vera@lab.example.org") && told.body.contains("reset your password"),
        "{}",
        told.body
    );
    let link = the_mail("vera@lab.example.org", "confirm")
        .link("/verify/")
        .expect("a link");
    app.clock.advance(24 * 3_600_000 + 60_000);
    let late = app.get(&link, None).await;
    assert_eq!(late.status, StatusCode::GONE);
    assert!(late.text().contains("expired"), "{}", late.text());
    let account = app.get("/api/v1/account", Some(&t)).await.json();
    assert_eq!(
        account["email"], "vera@example.org",
        "the change lapsed: {account}"
    );
    assert_eq!(account["email_verified"], true);
    assert_eq!(account["pending_email"], serde_json::Value::Null);
    // Addresses are one per account whatever their case; an address another account uses
    // gets the same answer as a free one (nothing tells who is registered), and the mail to
    // it says that nothing changed.
    app.register("walt", json!({"email": "walt@example.org"}))
        .await;
    app.send_mail().await;
    let free = patch(
        &t,
        json!({"email": "vera@free.example.org", "current_password": "a-long-password"}),
    )
    .await;
    let taken = patch(
        &t,
        json!({"email": "WALT@example.org", "current_password": "a-long-password"}),
    )
    .await;
    assert_eq!(taken.status, free.status, "{}", taken.text());
    let (mut free, mut taken) = (free.json(), taken.json());
    assert_eq!(free["pending_email"], "vera@free.example.org");
    assert_eq!(taken["pending_email"], "WALT@example.org");
    free["pending_email"] = serde_json::Value::Null;
    taken["pending_email"] = serde_json::Value::Null;
    assert_eq!(free, taken, "the same answer for a taken address");
    app.send_mail().await;
    let notice = the_mail("walt@example.org", "already has an account");
    assert!(
        notice.link("/verify/").is_none(),
        "no link to the taken address"
    );
    assert!(notice.body.contains("nothing changed"), "{}", notice.body);
    assert_eq!(
        app.get("/api/v1/account", Some(&t)).await.json()["email"],
        "vera@example.org",
        "the taken address never becomes this account's"
    );
    let bad = app
        .json(
            "PATCH",
            "/api/v1/account",
            Some(&t),
            json!({"email": "not an address"}),
        )
        .await;
    assert_eq!(bad.status, StatusCode::UNPROCESSABLE_ENTITY);
    let dup = app
        .register("wendy", json!({"email": "Walt@Example.org"}))
        .await;
    assert_eq!(dup.status, StatusCode::CONFLICT, "{}", dup.text());
}

#[tokio::test]
async fn a_reset_link_sets_a_new_password_once_within_the_hour_and_ends_every_session() {
    let app = TestApp::with_mail().await;
    let t = verified(&app, "rita", "rita@example.org", "Rho").await;
    let cookie = app.login_cookie("rita", "a-long-password").await;
    let ask = |login: &str| {
        let (app, body) = (&app, json!({"login": login}));
        async move {
            app.json("POST", "/api/v1/account/password-reset", None, body)
                .await
        }
    };
    let started = std::time::Instant::now();
    let known = ask("RITA@example.org").await;
    let known_took = started.elapsed();
    let started = std::time::Instant::now();
    let unknown = ask("nobody-here").await;
    let unknown_took = started.elapsed();
    // Nor does its time: an unknown login waits as long as a known one's write.
    for took in [known_took, unknown_took] {
        assert!(
            took >= slamboard_server::auth::email::RESET_ANSWER_AFTER,
            "answered after {took:?}"
        );
    }
    assert_eq!(known.status, StatusCode::ACCEPTED);
    assert_eq!(unknown.status, StatusCode::ACCEPTED);
    assert_eq!(known.text(), unknown.text(), "the answer tells nothing");
    assert_eq!(app.send_mail().await, 1, "one mail: the known account's");
    let mail = the_mail("rita@example.org", "reset your password");
    assert!(
        mail.body.contains("works once, for one hour"),
        "{}",
        mail.body
    );
    let link = mail.link("/reset/").expect("a reset link");
    let token = link.trim_start_matches("/reset/").to_owned();
    let form = app.get(&link, None).await;
    assert_eq!(form.status, StatusCode::OK);
    assert!(form.text().contains("name=\"new_password\""));
    let confirm = |token: &str, password: &str| {
        let (app, body) = (&app, json!({"token": token, "new_password": password}));
        async move {
            app.json("POST", "/api/v1/account/password-reset/confirm", None, body)
                .await
        }
    };
    // A weak password is refused without using the link up.
    assert_eq!(
        confirm(&token, "password1").await.status,
        StatusCode::UNPROCESSABLE_ENTITY
    );
    let done = confirm(&token, NEW).await;
    assert_eq!(done.status, StatusCode::OK, "{}", done.text());
    assert_eq!(done.json()["tokens_revoked"], 1);
    assert_eq!(done.json()["sessions_ended"], 1);
    assert_eq!(
        app.get("/api/v1/account", Some(&t)).await.status,
        StatusCode::UNAUTHORIZED
    );
    assert!(!signed_in(&app, &cookie).await);
    assert_eq!(
        app.try_token("rita", "a-long-password").await.status,
        StatusCode::UNAUTHORIZED
    );
    app.token("rita", NEW).await;
    let reused = confirm(&token, "yet-another-passphrase-9").await;
    assert_eq!(reused.status, StatusCode::GONE, "{}", reused.text());
    // Through the pages: a second link, opened after the hour, is refused.
    let page = app.post_form("/reset", None, "login=rita").await;
    assert_eq!(page.status, StatusCode::OK);
    app.send_mail().await;
    let second = smtp()
        .mails_to("rita@example.org")
        .into_iter()
        .filter_map(|m| m.link("/reset/"))
        .find(|l| l != &link)
        .expect("a second reset link");
    app.clock.advance(3_600_000 + 1_000);
    let late = app
        .post_form(&second, None, "new_password=yet-another-passphrase-9")
        .await;
    assert_eq!(late.status, StatusCode::GONE);
    assert!(late.text().contains("expired"), "{}", late.text());
    app.token("rita", NEW).await;
    // An address never confirmed gets no reset mail.
    app.register("ugo", json!({"email": "ugo@example.org"}))
        .await;
    app.send_mail().await;
    ask("ugo").await;
    app.send_mail().await;
    assert!(
        smtp()
            .mails_to("ugo@example.org")
            .iter()
            .all(|m| !m.subject.contains("reset")),
        "no reset mail to an unconfirmed address"
    );
}

#[tokio::test]
async fn mail_the_smtp_server_refuses_stays_queued_for_a_later_attempt() {
    let closed = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("port")
        .port();
    let app = TestApp::with_config(|c| {
        c.smtp_url = Some(format!("smtp://127.0.0.1:{closed}?tls=none"));
        c.mail_from = Some("board@example.org".into());
    })
    .await;
    app.register("kim", json!({"email": "kim@example.org"}))
        .await;
    assert_eq!(app.send_mail().await, 0);
    assert_eq!(
        app.scalar("SELECT COUNT(*) FROM mail_outbox WHERE sent_at IS NULL AND attempts = 1 AND body LIKE '%/verify/lnk_%' AND last_error IS NOT NULL")
            .await,
        1,
        "kept, with its error, for the next attempt"
    );
    assert_eq!(app.send_mail().await, 0, "not due again at once");
    app.clock.advance(31_000);
    assert_eq!(app.send_mail().await, 0);
    assert_eq!(
        app.scalar("SELECT attempts FROM mail_outbox").await,
        2,
        "tried again after 30 s"
    );
}

#[tokio::test]
async fn with_mail_off_organisers_make_the_links_and_nothing_is_queued() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.register(
        "lina",
        json!({"email": "lina@example.org", "team": "Lambda"}),
    )
    .await;
    let t = app.token("lina", "a-long-password").await;
    assert_eq!(
        app.get("/api/v1/account", Some(&t)).await.json()["mail_enabled"],
        false
    );
    let id = app.get("/api/v1/users?q=lina", Some(&org)).await.json()[0]["id"]
        .as_i64()
        .expect("id");
    let make = |purpose: &str| {
        let (app, org, body) = (&app, org.clone(), json!({"purpose": purpose}));
        async move {
            app.json(
                "POST",
                &format!("/api/v1/users/{id}/links"),
                Some(&org),
                body,
            )
            .await
        }
    };
    let v = make("verify").await;
    assert_eq!(v.status, StatusCode::CREATED, "{}", v.text());
    let url = v.json()["url"].as_str().expect("url").to_owned();
    let path = &url[url.find("/verify/").expect("path")..];
    assert_eq!(app.get(path, None).await.status, StatusCode::OK);
    assert_eq!(
        app.get("/api/v1/account", Some(&t)).await.json()["email_verified"],
        true
    );
    let r = make("reset").await.json();
    let url = r["url"].as_str().expect("url");
    let token = &url[url.find("/reset/").expect("path") + 7..];
    let done = app
        .json(
            "POST",
            "/api/v1/account/password-reset/confirm",
            None,
            json!({"token": token, "new_password": NEW}),
        )
        .await;
    assert_eq!(done.status, StatusCode::OK, "{}", done.text());
    app.token("lina", NEW).await;
    assert_eq!(make("other").await.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(app.count("mail_outbox").await, 0);
    let page = app.get("/reset", None).await.text();
    assert!(
        page.contains("ask the organisers for a reset link"),
        "{page}"
    );
    let audit = app.get("/api/v1/audit", Some(&org)).await.text();
    assert!(audit.contains("user.reset_link") && audit.contains("user.verify_link"));
    assert!(
        !audit.contains(token),
        "the audit log never holds a link's secret"
    );
}

#[tokio::test]
async fn a_deleted_account_is_anonymised_and_its_team_keeps_the_submissions() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let r = app
        .register(
            "dora",
            json!({"team": "Delta", "email": "dora@example.org"}),
        )
        .await;
    let invite = r.json()["invite"].as_str().expect("invite").to_owned();
    let dora = app.token("dora", "a-long-password").await;
    app.register("dan", json!({"invite": invite})).await;
    let dan = app.token("dan", "a-long-password").await;
    app.submit(
        &dora,
        &track,
        &[("fr1", "freiburg1_xyz-rgbdslam.txt")],
        "DoraSLAM",
    )
    .await;
    app.drain().await;
    let delete = |password: &str| {
        let (app, t, body) = (&app, dora.clone(), json!({"password": password}));
        async move {
            app.json("POST", "/api/v1/account/delete", Some(&t), body)
                .await
        }
    };
    assert_eq!(
        delete("wrong-password-1").await.status,
        StatusCode::UNAUTHORIZED
    );
    let gone = delete("a-long-password").await;
    assert_eq!(gone.status, StatusCode::OK, "{}", gone.text());
    let name = gone.json()["username"].as_str().expect("name").to_owned();
    assert!(name.starts_with("deleted-"), "{name}");
    assert_eq!(
        app.get("/api/v1/account", Some(&dora)).await.status,
        StatusCode::UNAUTHORIZED
    );
    assert_eq!(
        app.try_token("dora", "a-long-password").await.status,
        StatusCode::UNAUTHORIZED
    );
    assert_eq!(
        app.try_token(&name, "a-long-password").await.status,
        StatusCode::UNAUTHORIZED
    );
    let row = app
        .get(&format!("/api/v1/users?q={name}"), Some(&org))
        .await
        .json();
    assert_eq!(row[0]["email"], serde_json::Value::Null);
    assert_eq!(row[0]["team"], serde_json::Value::Null);
    assert_eq!(
        row[0]["submissions"], 1,
        "the submission still points at the row"
    );
    let team = app.get("/api/v1/team", Some(&dan)).await.json();
    assert_eq!(team["members"], json!(["dan"]));
    assert_eq!(team["captain"], "dan", "the captaincy passed on");
    let board = app
        .get(&format!("/api/v1/tracks/{track}/leaderboard"), None)
        .await
        .json();
    assert_eq!(board["rows"][0]["team"], "Delta");
    // The address is free again; the deleted- names are kept.
    let again = app
        .register("dora2", json!({"email": "dora@example.org"}))
        .await;
    assert_eq!(again.status, StatusCode::CREATED, "{}", again.text());
    let reserved = app.register("deleted-999", json!({})).await;
    assert_eq!(reserved.status, StatusCode::UNPROCESSABLE_ENTITY);
}

#[tokio::test]
async fn the_registration_limit_per_client_is_the_organisers_setting() {
    let app = TestApp::with_config(|c| c.registration_limit_per_hour = 12).await;
    for i in 0..12 {
        let r = app.register(&format!("ws-{i}"), json!({})).await;
        assert_eq!(
            r.status,
            StatusCode::CREATED,
            "registration {i}: {}",
            r.text()
        );
    }
    let over = app.register("ws-12", json!({})).await;
    assert_eq!(over.status, StatusCode::TOO_MANY_REQUESTS);
    assert!(over.headers.contains_key("retry-after"));
}

#[tokio::test]
async fn nobody_can_make_the_server_mail_an_address_at_will() {
    let app = TestApp::with_mail().await;
    let t = verified(&app, "mona", "mona@example.org", "Mu").await;
    // Reset mails to one account: three an hour, whoever asks; the answer never changes.
    let body = json!({"login": "mona"});
    let first = app
        .json("POST", "/api/v1/account/password-reset", None, body.clone())
        .await;
    for _ in 0..4 {
        let r = app
            .json("POST", "/api/v1/account/password-reset", None, body.clone())
            .await;
        assert_eq!((r.status, r.text()), (first.status, first.text()));
    }
    app.send_mail().await;
    let resets = smtp()
        .mails_to("mona@example.org")
        .iter()
        .filter(|m| m.subject.contains("reset"))
        .count();
    assert_eq!(resets, 3);
    // Address changes (each mails a link): five an hour per account.
    for i in 0..5 {
        let r = app
            .json(
                "PATCH",
                "/api/v1/account",
                Some(&t),
                json!({"email": format!("m{i}@example.org"), "current_password": "a-long-password"}),
            )
            .await;
        assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    }
    let over = app
        .json(
            "PATCH",
            "/api/v1/account",
            Some(&t),
            json!({"email": "m5@example.org", "current_password": "a-long-password"}),
        )
        .await;
    assert_eq!(over.status, StatusCode::TOO_MANY_REQUESTS);
    // Notification choices alone are not limited.
    let n = json!({"notifications": {"results": true, "deadlines": false, "announcements": false}});
    assert_eq!(
        app.json("PATCH", "/api/v1/account", Some(&t), n)
            .await
            .status,
        StatusCode::OK
    );
}

#[tokio::test]
async fn a_lost_confirmation_mail_is_sent_again_from_the_account_page_a_few_times_an_hour() {
    let app = TestApp::with_mail().await;
    let r = app
        .register(
            "wren",
            json!({"email": "wren@example.org", "team": "Wrens"}),
        )
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    assert_eq!(app.send_mail().await, 1);
    let first = the_mail("wren@example.org", "confirm your e-mail address")
        .link("/verify/")
        .expect("a link");
    let cookie = app.login_cookie("wren", "a-long-password").await;
    let page = app.get_with_cookie("/team", &cookie).await.text();
    assert!(page.contains("Send the confirmation mail again"), "{page}");
    let headers = [("cookie", cookie.clone())];
    let resend = || {
        app.with_headers(
            "POST",
            "/account/confirmation",
            &headers,
            Some("application/x-www-form-urlencoded"),
            Vec::new(),
        )
    };
    let again = resend().await;
    assert_eq!(again.status, StatusCode::SEE_OTHER, "{}", again.text());
    assert_eq!(app.send_mail().await, 1);
    let mails = smtp().mails_to("wren@example.org");
    assert_eq!(mails.len(), 2, "{mails:?}");
    let second = mails
        .iter()
        .filter_map(|m| m.link("/verify/"))
        .find(|l| *l != first)
        .expect("a second, new link");
    // The new link confirms; the first was replaced by it.
    assert_eq!(app.get(&first, None).await.status, StatusCode::GONE);
    // Three an hour: the fourth is refused on the page, and no mail goes.
    assert_eq!(resend().await.status, StatusCode::SEE_OTHER);
    assert_eq!(resend().await.status, StatusCode::SEE_OTHER);
    let over = resend().await;
    assert_eq!(
        over.status,
        StatusCode::TOO_MANY_REQUESTS,
        "{}",
        over.text()
    );
    assert!(
        over.text().contains("confirmation mails"),
        "{}",
        over.text()
    );
    assert_eq!(app.send_mail().await, 2);
    // Of the two new links only the newer works (each replaced the one before).
    let newer: Vec<String> = smtp()
        .mails_to("wren@example.org")
        .iter()
        .filter_map(|m| m.link("/verify/"))
        .filter(|l| *l != first && *l != second)
        .collect();
    assert_eq!(newer.len(), 2, "{newer:?}");
    assert_eq!(app.get(&second, None).await.status, StatusCode::GONE);
    let mut answers = Vec::new();
    for link in &newer {
        answers.push(app.get(link, None).await.status.as_u16());
    }
    answers.sort_unstable();
    assert_eq!(answers, [200, 410]);
    // Confirmed: nothing to send again, and the page says why.
    let done = resend().await;
    assert_eq!(done.status, StatusCode::CONFLICT);
    assert!(
        done.text().contains("your address is confirmed already"),
        "{}",
        done.text()
    );
}
