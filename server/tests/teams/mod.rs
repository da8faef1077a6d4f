//! Teams after registration: joining with a code or an invitation link, the captain's tools
//! (remove, rename with and without approval, a new code, handing the role on), leaving, the
//! size limit; and the notifications mailed to those who asked for them.

use axum::http::StatusCode;
use serde_json::json;

use crate::common::{TestApp, smtp};

#[tokio::test]
async fn a_captain_manages_the_team_and_a_removed_member_loses_it_at_once() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (cap, code) = app.team("cap", "Crew").await;
    // An account without a team, which joins later.
    let r = app.register("mate", json!({})).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    assert_eq!(r.json()["team"], serde_json::Value::Null);
    let mate = app.token("mate", "a-long-password").await;
    assert_eq!(
        app.get("/api/v1/team", Some(&mate)).await.status,
        StatusCode::FORBIDDEN
    );
    let join = |token: &str, code: &str| {
        let (app, token, body) = (&app, token.to_owned(), json!({"invite": code}));
        async move {
            app.json("POST", "/api/v1/team/join", Some(&token), body)
                .await
        }
    };
    assert_eq!(join(&mate, "inv_wrong").await.status, StatusCode::FORBIDDEN);
    let joined = join(&mate, &code).await;
    assert_eq!(joined.status, StatusCode::OK, "{}", joined.text());
    assert_eq!(joined.json()["members"], json!(["cap", "mate"]));
    assert_eq!(
        joined.json()["captain"],
        "cap",
        "the creator is the captain"
    );
    assert_eq!(
        join(&mate, &code).await.status,
        StatusCode::CONFLICT,
        "already in a team"
    );
    let cookie = app.login_cookie("mate", "a-long-password").await;
    assert!(
        app.get_with_cookie("/team", &cookie)
            .await
            .text()
            .contains("Team Crew")
    );
    // Only the captain manages.
    let not_captain = app
        .json("DELETE", "/api/v1/team/members/cap", Some(&mate), json!({}))
        .await;
    assert_eq!(not_captain.status, StatusCode::FORBIDDEN);
    assert!(not_captain.text().contains("only the team's captain"));
    assert_eq!(
        app.json("POST", "/api/v1/team/invite", Some(&mate), json!({}))
            .await
            .status,
        StatusCode::FORBIDDEN
    );
    // Removed: the member's token and browser session lose the team with the next request.
    let removed = app
        .json("DELETE", "/api/v1/team/members/mate", Some(&cap), json!({}))
        .await;
    assert_eq!(removed.status, StatusCode::OK, "{}", removed.text());
    assert_eq!(removed.json()["members"], json!(["cap"]));
    assert_eq!(
        app.get("/api/v1/team", Some(&mate)).await.status,
        StatusCode::FORBIDDEN
    );
    // The code the removed member knew no longer lets them back in (it was replaced).
    assert_eq!(
        join(&mate, &code).await.status,
        StatusCode::FORBIDDEN,
        "a removed member cannot rejoin with the old code"
    );
    let code = removed.json()["invite"]
        .as_str()
        .expect("the new code")
        .to_owned();
    let upload = crate::common::Multipart::default().file(
        "file",
        "fr1.txt",
        &std::fs::read(crate::common::data("freiburg1_xyz-rgbdslam.txt")).expect("est"),
    );
    let refused = app
        .multipart(
            &format!("/api/v1/tracks/{track}/submissions"),
            Some(&mate),
            upload,
            &[],
        )
        .await;
    assert_eq!(refused.status, StatusCode::FORBIDDEN);
    assert!(
        app.get_with_cookie("/team", &cookie)
            .await
            .text()
            .contains("You are not in a team")
    );
    // A new code: the old one is refused at once, the new one works.
    let rotated = app
        .json("POST", "/api/v1/team/invite", Some(&cap), json!({}))
        .await
        .json();
    let new_code = rotated["invite"].as_str().expect("code").to_owned();
    assert_ne!(new_code, code);
    assert_eq!(join(&mate, &code).await.status, StatusCode::FORBIDDEN);
    assert_eq!(
        app.register("late", json!({"invite": code})).await.status,
        StatusCode::FORBIDDEN
    );
    // The invitation link: the page of a signed-out visitor offers registration with the
    // code; a signed-in user without a team joins with its button.
    let page = app.get(&format!("/join/{new_code}"), None).await;
    assert_eq!(page.status, StatusCode::OK);
    assert!(
        page.text().contains(&format!("register?invite={new_code}")),
        "{}",
        page.text()
    );
    assert_eq!(
        app.get(&format!("/join/{code}"), None).await.status,
        StatusCode::FORBIDDEN
    );
    let by_link = app
        .post_form(&format!("/join/{new_code}"), Some(&cookie), "")
        .await;
    assert_eq!(by_link.status, StatusCode::SEE_OTHER);
    assert_eq!(
        app.get("/api/v1/team", Some(&mate)).await.json()["members"],
        json!(["cap", "mate"])
    );
    // The organiser's limit: a third member is refused, at registration too.
    let set = app
        .json(
            "PATCH",
            "/api/v1/challenge",
            Some(&org),
            json!({"max_team_size": 2}),
        )
        .await;
    assert_eq!(set.status, StatusCode::OK, "{}", set.text());
    assert_eq!(set.json()["max_team_size"], 2);
    let full = app.register("third", json!({"invite": new_code})).await;
    assert_eq!(full.status, StatusCode::CONFLICT, "{}", full.text());
    assert!(full.text().contains("at most 2 members"));
    app.register("fourth", json!({})).await;
    let fourth = app.token("fourth", "a-long-password").await;
    assert_eq!(join(&fourth, &new_code).await.status, StatusCode::CONFLICT);
    app.json(
        "PATCH",
        "/api/v1/challenge",
        Some(&org),
        json!({"max_team_size": 0}),
    )
    .await;
    assert_eq!(join(&fourth, &new_code).await.status, StatusCode::OK);
}

#[tokio::test]
async fn renames_wait_for_approval_where_asked_and_a_team_outlives_its_members() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (cap, code) = app.team("cap", "Crew").await;
    app.register("mate", json!({"invite": code})).await;
    let mate = app.token("mate", "a-long-password").await;
    app.team("other", "Others").await;
    app.submit(
        &cap,
        &track,
        &[("fr1", "freiburg1_xyz-rgbdslam.txt")],
        "CrewSLAM",
    )
    .await;
    app.drain().await;
    let rename = |token: &str, name: &str| {
        let (app, token, body) = (&app, token.to_owned(), json!({"name": name}));
        async move { app.json("PATCH", "/api/v1/team", Some(&token), body).await }
    };
    assert_eq!(rename(&mate, "Mates").await.status, StatusCode::FORBIDDEN);
    assert_eq!(
        rename(&cap, "others").await.status,
        StatusCode::CONFLICT,
        "another team's name"
    );
    let r = rename(&cap, "Crew Two").await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(r.json()["name"], "Crew Two");
    let path = format!("/api/v1/tracks/{track}/leaderboard");
    let board = || async { app.get(&path, None).await.json()["rows"][0]["team"].clone() };
    assert_eq!(board().await, "Crew Two");
    // With approval asked: the name waits, the board keeps the old one until an organiser
    // approves.
    app.json(
        "PATCH",
        "/api/v1/challenge",
        Some(&org),
        json!({"approve_team_names": true}),
    )
    .await;
    let waiting = rename(&cap, "Crew Three").await.json();
    assert_eq!(waiting["name"], "Crew Two");
    assert_eq!(waiting["pending_name"], "Crew Three");
    assert_eq!(board().await, "Crew Two");
    let id = app.get("/api/v1/teams?q=Crew", Some(&org)).await.json()[0]["id"]
        .as_i64()
        .expect("id");
    let people = app.login_cookie("org", "organiser-password").await;
    assert!(
        app.get_with_cookie("/admin/people", &people)
            .await
            .text()
            .contains("Crew Three")
    );
    let review = app
        .json(
            "POST",
            &format!("/api/v1/teams/{id}/name"),
            Some(&org),
            json!({"approve": true}),
        )
        .await;
    assert_eq!(review.status, StatusCode::OK, "{}", review.text());
    assert_eq!(review.json()["name"], "Crew Three");
    assert_eq!(board().await, "Crew Three");
    let audit = app.get("/api/v1/audit", Some(&org)).await.text();
    assert!(audit.contains("team.rename"), "{audit}");
    // A team created at registration waits for approval too: its entry is shown under a
    // neutral name until an organiser approves the one asked for.
    let r = app.register("dee", json!({"team": "Delta Force"})).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    let shown = r.json()["team"].as_str().expect("team").to_owned();
    assert!(shown.starts_with("New team "), "{shown}");
    let dee = app.token("dee", "a-long-password").await;
    let team = app.get("/api/v1/team", Some(&dee)).await.json();
    assert_eq!(team["pending_name"], "Delta Force", "{team}");
    app.submit(
        &dee,
        &track,
        &[("fr1", "freiburg1_xyz-rgbdslam_drift.txt")],
        "DeltaSLAM",
    )
    .await;
    app.drain().await;
    let public = app.get(&path, None).await.text();
    assert!(!public.contains("Delta Force"), "{public}");
    assert!(public.contains(&shown), "{public}");
    let dee_id = app.get("/api/v1/teams?q=dee", Some(&org)).await.json()[0]["id"]
        .as_i64()
        .expect("id");
    let review = app
        .json(
            "POST",
            &format!("/api/v1/teams/{dee_id}/name"),
            Some(&org),
            json!({"approve": true}),
        )
        .await;
    assert_eq!(review.status, StatusCode::OK, "{}", review.text());
    assert!(app.get(&path, None).await.text().contains("Delta Force"));
    let none = app
        .json(
            "POST",
            &format!("/api/v1/teams/{id}/name"),
            Some(&org),
            json!({"approve": true}),
        )
        .await;
    assert_eq!(none.status, StatusCode::NOT_FOUND);
    // The captaincy handed on; the captain leaves; then the last member: the entry stays.
    let handed = app
        .json(
            "POST",
            "/api/v1/team/captain",
            Some(&cap),
            json!({"username": "mate"}),
        )
        .await;
    assert_eq!(handed.json()["captain"], "mate");
    assert_eq!(
        app.json("POST", "/api/v1/team/invite", Some(&cap), json!({}))
            .await
            .status,
        StatusCode::FORBIDDEN,
        "no longer the captain"
    );
    let left = app
        .json("POST", "/api/v1/team/leave", Some(&cap), json!({}))
        .await;
    assert_eq!(left.status, StatusCode::OK, "{}", left.text());
    assert_eq!(
        app.get("/api/v1/team", Some(&mate)).await.json()["members"],
        json!(["mate"])
    );
    app.json("POST", "/api/v1/team/leave", Some(&mate), json!({}))
        .await;
    assert_eq!(
        board().await,
        "Crew Three",
        "a team without members keeps its entry"
    );
    let teams = app.get("/api/v1/teams?q=Crew", Some(&org)).await.json();
    assert_eq!(teams[0]["members"], 0);
}

#[tokio::test]
async fn notifications_reach_only_those_who_asked_and_each_stops_by_its_link() {
    let app = TestApp::with_mail().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let r = app
        .register("nina", json!({"team": "Nu", "email": "nina@example.org"}))
        .await;
    let code = r.json()["invite"].as_str().expect("code").to_owned();
    app.register("otto", json!({"invite": code, "email": "otto@example.org"}))
        .await;
    app.send_mail().await;
    for who in ["nina@example.org", "otto@example.org"] {
        let link = smtp().mails_to(who)[0].link("/verify/").expect("link");
        assert_eq!(app.get(&link, None).await.status, StatusCode::OK);
    }
    let nina = app.token("nina", "a-long-password").await;
    let all = json!({"notifications": {"results": true, "deadlines": true, "announcements": true}});
    let r = app.json("PATCH", "/api/v1/account", Some(&nina), all).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    let id = app
        .submit(
            &nina,
            &track,
            &[("fr1", "freiburg1_xyz-rgbdslam.txt")],
            "NuSLAM",
        )
        .await
        .id();
    app.drain().await;
    app.send_mail().await;
    let scored: Vec<_> = smtp()
        .mails_to("nina@example.org")
        .into_iter()
        .filter(|m| m.subject.contains("is scored"))
        .collect();
    assert_eq!(scored.len(), 1, "{scored:?}");
    let mail = &scored[0];
    assert!(
        mail.body.contains(&format!("/submissions/{id}")),
        "{}",
        mail.body
    );
    assert!(
        !mail.body.to_lowercase().contains("ate"),
        "no results in the mail: {}",
        mail.body
    );
    let off = mail.link("/unsubscribe/").expect("an unsubscribe link");
    assert!(off.ends_with("/results"), "{off}");
    let header = mail
        .headers
        .get("List-Unsubscribe")
        .and_then(|v| v.as_str())
        .unwrap_or_default();
    assert!(header.contains(&off), "List-Unsubscribe: {header}");
    assert!(
        smtp()
            .mails_to("otto@example.org")
            .iter()
            .all(|m| !m.subject.contains("scored")),
        "a teammate who did not ask gets nothing"
    );
    // An announcement, and a deadline within 24 h (reminded once).
    app.json(
        "POST",
        "/api/v1/announcements",
        Some(&org),
        json!({"title": "Ground truth fixed", "body": "Sequence fr1 was rescored."}),
    )
    .await;
    let closes = slamboard_server::clock::rfc3339(app.state.now() + 23 * 3_600_000);
    let r = app
        .json(
            "PATCH",
            &format!("/api/v1/tracks/{track}"),
            Some(&org),
            json!({"closes_at": closes}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(
        slamboard_server::notify::deadline_reminders(&app.state)
            .await
            .expect("ok"),
        1
    );
    assert_eq!(
        slamboard_server::notify::deadline_reminders(&app.state)
            .await
            .expect("ok"),
        0
    );
    app.send_mail().await;
    let nina_mail = smtp().mails_to("nina@example.org");
    assert!(nina_mail.iter().any(
        |m| m.subject == "Ground truth fixed" && m.body.contains("Sequence fr1 was rescored.")
    ));
    assert!(
        nina_mail
            .iter()
            .any(|m| m.subject.contains("closes in about 23 h"))
    );
    assert!(
        smtp().mails_to("otto@example.org").len() == 1,
        "otto: only his confirmation"
    );
    // The unsubscribe link: a page with a button (a scanner's visit changes nothing), then off.
    let page = app.get(&off, None).await;
    assert_eq!(page.status, StatusCode::OK);
    let account = app.get("/api/v1/account", Some(&nina)).await.json();
    assert_eq!(account["notifications"]["results"], true);
    let done = app.post_form(&off, None, "").await;
    assert_eq!(done.status, StatusCode::OK);
    assert!(done.text().contains("are off"));
    let account = app.get("/api/v1/account", Some(&nina)).await.json();
    assert_eq!(
        account["notifications"],
        json!({"results": false, "deadlines": true, "announcements": true})
    );
    app.submit(
        &nina,
        &track,
        &[("fr1", "freiburg1_xyz-rgbdslam.txt")],
        "NuSLAM2",
    )
    .await;
    app.drain().await;
    app.send_mail().await;
    let scored = smtp()
        .mails_to("nina@example.org")
        .into_iter()
        .filter(|m| m.subject.contains("is scored"))
        .count();
    assert_eq!(scored, 1, "no result mail once turned off");
    assert_eq!(
        app.get("/unsubscribe/nokey/results", None).await.status,
        StatusCode::OK
    );
    assert_eq!(
        app.post_form("/unsubscribe/nokey/results", None, "")
            .await
            .status,
        StatusCode::NOT_FOUND
    );
}

#[tokio::test]
async fn teams_made_before_captains_get_their_earliest_member_as_captain() {
    use sqlx::Executor;
    let dir = tempfile::tempdir().expect("dir");
    let url = format!("sqlite://{}?mode=rwc", dir.path().join("old.db").display());
    let pool = sqlx::SqlitePool::connect(&url).await.expect("sqlite");
    let all = &slamboard_server::db::MIGRATOR;
    // The migrations before 0012, from the repository's folder (public sqlx API).
    let old = tempfile::tempdir().expect("dir");
    let source = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../migrations");
    for entry in std::fs::read_dir(&source).expect("migrations") {
        let path = entry.expect("entry").path();
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default()
            .to_owned();
        if name.ends_with(".sql") && name.as_str() < "0012" {
            std::fs::copy(&path, old.path().join(&name)).expect("copy");
        }
    }
    let before = sqlx::migrate::Migrator::new(old.path())
        .await
        .expect("migrator");
    before.run(&pool).await.expect("the schema before 0012");
    pool.execute(
        "INSERT INTO users (id, username, password_hash, created_at) VALUES (1, 'late', 'x', 5), (2, 'first', 'x', 1), (3, 'second', 'x', 2); \
         INSERT INTO teams (id, name, invite_code, created_at) VALUES (1, 'Old', 'inv_a', 1), (2, 'Empty', 'inv_b', 1); \
         INSERT INTO team_members (team_id, user_id, joined_at) VALUES (1, 1, 30), (1, 2, 10), (1, 3, 20);",
    )
    .await
    .expect("an old challenge's teams");
    all.run(&pool).await.expect("0012 applies");
    let captains: Vec<(String, Option<i64>)> =
        sqlx::query_as("SELECT name, captain_id FROM teams ORDER BY id")
            .fetch_all(&pool)
            .await
            .expect("teams");
    assert_eq!(
        captains,
        vec![("Old".to_owned(), Some(2)), ("Empty".to_owned(), None)],
        "the earliest member (by joining time) captains; a team without members has none"
    );
}

#[tokio::test]
async fn the_pages_set_the_account_rules_the_address_notifications_and_a_waiting_name() {
    let app = TestApp::with_mail().await;
    app.organiser().await;
    let org = app.login_cookie("org", "organiser-password").await;
    let saved = app
        .post_form(
            "/admin/challenge",
            Some(&org),
            "name=Workshop&account_rules=1&require_email=on&approve_team_names=on&max_team_size=3",
        )
        .await;
    assert_eq!(saved.status, StatusCode::SEE_OTHER, "{}", saved.text());
    let c = app.get("/api/v1/challenge", None).await.json();
    assert_eq!(
        (
            c["require_email"].clone(),
            c["max_team_size"].clone(),
            c["approve_team_names"].clone()
        ),
        (json!(true), json!(3), json!(true))
    );
    let admin = app.get_with_cookie("/admin", &org).await.text();
    assert!(
        admin.contains("id=\"require-email\" checked"),
        "the form shows the rules"
    );
    // Registration now needs an address, on the page too.
    let page = app.get("/register", None).await.text();
    assert!(page.contains("type=\"email\" autocomplete=\"email\" required"));
    let refused = app.register("pia", json!({"team": "Pi"})).await;
    assert_eq!(refused.status, StatusCode::UNPROCESSABLE_ENTITY);
    let r = app
        .post_form(
            "/register",
            None,
            "username=pia&password=a-long-password&team=Pi&email=pia%40example.org",
        )
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    let cookie = r
        .headers
        .get("set-cookie")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .expect("a session")
        .to_owned();
    // The account form: a new address (mailed), the notification boxes.
    let saved = app
        .post_form(
            "/account",
            Some(&cookie),
            "email=pia%40lab.example.org&current_password=a-long-password&notify_results=on",
        )
        .await;
    assert_eq!(saved.status, StatusCode::SEE_OTHER);
    let team_page = app.get_with_cookie("/team", &cookie).await.text();
    assert!(
        team_page.contains("A confirmation link was mailed to pia@lab.example.org"),
        "{team_page}"
    );
    assert!(team_page.contains("id=\"notify-results\" checked"));
    assert!(!team_page.contains("id=\"notify-deadlines\" checked"));
    assert!(team_page.contains("not confirmed yet"));
    assert!(
        team_page.contains("id=\"pending-email\"") && team_page.contains("pia@lab.example.org"),
        "the new address waits for its link"
    );
    app.send_mail().await;
    assert_eq!(smtp().mails_to("pia@lab.example.org").len(), 1);
    // A rename through the page waits for the organiser's approval on the people page.
    let renamed = app
        .post_form("/team/rename", Some(&cookie), "name=Pi+Squared")
        .await;
    assert_eq!(renamed.status, StatusCode::SEE_OTHER);
    let team_page = app.get_with_cookie("/team", &cookie).await.text();
    assert!(
        team_page.contains("waits for the organisers"),
        "{team_page}"
    );
    assert!(team_page.contains("id=\"pending-name\""));
    let people = app.get_with_cookie("/admin/people", &org).await.text();
    assert!(people.contains("Pi Squared"));
    // (Pi itself waited for approval since the registration: the rename replaced it.)
    let id = app
        .scalar("SELECT id FROM teams WHERE pending_name = 'Pi Squared'")
        .await;
    let approved = app
        .post_form(
            &format!("/admin/teams/{id}/name"),
            Some(&org),
            "approve=true",
        )
        .await;
    assert_eq!(approved.status, StatusCode::SEE_OTHER);
    assert!(
        app.get_with_cookie("/team", &cookie)
            .await
            .text()
            .contains("Team Pi Squared")
    );
}

#[tokio::test]
async fn a_failed_submission_is_mailed_as_failed_and_a_rescore_mails_nobody() {
    let app = TestApp::with_mail().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let r = app
        .register("fay", json!({"team": "Phi", "email": "fay@example.org"}))
        .await;
    assert_eq!(r.status, StatusCode::CREATED);
    app.send_mail().await;
    let link = smtp().mails_to("fay@example.org")[0]
        .link("/verify/")
        .expect("link");
    app.get(&link, None).await;
    let fay = app.token("fay", "a-long-password").await;
    let on =
        json!({"notifications": {"results": true, "deadlines": false, "announcements": false}});
    app.json("PATCH", "/api/v1/account", Some(&fay), on).await;
    // Three poses cover too little of the sequence: the submission fails.
    let tiny = b"1305031102.1758 0 0 0 0 0 0 1\n1305031102.2 0.1 0 0 0 0 0 1\n1305031102.3 0.2 0.1 0 0 0 0 1\n";
    let form = crate::common::Multipart::default().file("file", "fr1.txt", tiny);
    let id = app
        .multipart(
            &format!("/api/v1/tracks/{track}/submissions"),
            Some(&fay),
            form,
            &[],
        )
        .await
        .id();
    app.drain().await;
    assert_eq!(app.submission(&id, &fay).await["status"], "failed");
    app.submit(
        &fay,
        &track,
        &[("fr1", "freiburg1_xyz-rgbdslam.txt")],
        "PhiSLAM",
    )
    .await;
    app.drain().await;
    app.send_mail().await;
    let subjects = || {
        let mut s: Vec<String> = smtp()
            .mails_to("fay@example.org")
            .into_iter()
            .map(|m| m.subject)
            .filter(|s| s.starts_with("Submission"))
            .collect();
        s.sort();
        s
    };
    let got = subjects();
    assert_eq!(got.len(), 2, "{got:?}");
    assert!(got.iter().any(|s| s.ends_with("failed")), "{got:?}");
    assert!(got.iter().any(|s| s.ends_with("is scored")), "{got:?}");
    // An organiser's rescore scores both again: no new mail.
    let r = app
        .json(
            "POST",
            &format!("/api/v1/tracks/{track}/rescore"),
            Some(&org),
            json!({}),
        )
        .await;
    assert!(r.status.is_success(), "{}", r.text());
    app.drain().await;
    app.send_mail().await;
    assert_eq!(subjects().len(), 2);
}
