//! Organiser tools: sequences edited, reordered, retired, deleted and given a new ground
//! truth; tracks archived, cloned and deleted; users disabled and given the role; teams
//! disqualified; failed submissions retried; and the audit log each of them writes.

use axum::http::StatusCode;
use serde_json::{Value, json};

use crate::common::{BOUNDARY, Multipart, TestApp, data};

const FR1_EST: &str = "freiburg1_xyz-rgbdslam.txt";
const FR2_EST: &str = "fr2_desk_ORB.txt";

/// The audit log of a track, oldest first, as `(action, before, after)`.
async fn audit_of(app: &TestApp, org: &str, track: &str) -> Vec<(String, Value, Value)> {
    let r = app
        .get(&format!("/api/v1/audit?track={track}"), Some(org))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    let mut out: Vec<_> = r
        .json()
        .as_array()
        .expect("entries")
        .iter()
        .map(|e| {
            assert_eq!(e["track"], track);
            (
                e["action"].as_str().unwrap_or_default().to_owned(),
                e["before"].clone(),
                e["after"].clone(),
            )
        })
        .collect();
    out.reverse();
    out
}

fn actions(log: &[(String, Value, Value)]) -> Vec<&str> {
    log.iter().map(|(a, _, _)| a.as_str()).collect()
}

/// The slugs of a track's sequences as the reader sees them, in column order.
async fn slugs(app: &TestApp, token: Option<&str>) -> Vec<(String, bool)> {
    app.get("/api/v1/tracks/t", token).await.json()["sequences"]
        .as_array()
        .expect("sequences")
        .iter()
        .map(|s| {
            (
                s["slug"].as_str().unwrap_or_default().to_owned(),
                s["retired"].as_bool().unwrap_or(false),
            )
        })
        .collect()
}

#[tokio::test]
async fn sequences_are_edited_reordered_retired_and_deleted_each_with_an_audit_entry() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    app.submit(&alice, "t", &[("fr1", FR1_EST), ("fr2", FR2_EST)], "a")
        .await;
    app.drain().await;

    let edit = |body: Value, token: String| {
        let app = &app;
        async move {
            app.json(
                "PATCH",
                "/api/v1/tracks/t/sequences/fr2",
                Some(&token),
                body,
            )
            .await
        }
    };
    let r = edit(json!({"name": "Desk"}), alice.clone()).await;
    assert_eq!(r.status, StatusCode::FORBIDDEN);
    let r = edit(json!({"name": "Desk", "position": 1}), org.clone()).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(
        (r.json()["name"].clone(), r.json()["position"].clone()),
        (json!("Desk"), json!(1))
    );
    assert_eq!(
        slugs(&app, None).await,
        vec![("fr2".into(), false), ("fr1".into(), false)]
    );
    let lb = app
        .get("/api/v1/tracks/t/leaderboard?format=csv", None)
        .await
        .text();
    let header = lb.lines().next().unwrap_or_default().to_owned();
    assert!(
        header
            .find("fr2")
            .is_some_and(|a| header.find("fr1").is_some_and(|b| a < b)),
        "the columns follow the new order: {header}"
    );
    let r = edit(json!({"position": 3}), org.clone()).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    let r = edit(json!({"colour": "red"}), org.clone()).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());

    // A sequence with results cannot be deleted; retired, it leaves ranking and uploads.
    let r = app
        .json(
            "DELETE",
            "/api/v1/tracks/t/sequences/fr1",
            Some(&org),
            json!({}),
        )
        .await;
    assert_eq!(r.status, StatusCode::CONFLICT, "{}", r.text());
    assert!(r.error().1.contains("retire"), "{}", r.text());
    let r = app
        .json(
            "PATCH",
            "/api/v1/tracks/t/sequences/fr1",
            Some(&org),
            json!({"retired": true}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(slugs(&app, None).await, vec![("fr2".into(), false)]);
    assert_eq!(
        slugs(&app, Some(&org)).await,
        vec![("fr2".into(), false), ("fr1".into(), true)]
    );
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    let row = &lb["rows"][0];
    assert!(row["sequences"].get("fr1").is_none(), "{row}");
    assert_eq!(row["complete"], true, "fr2 alone is complete: {row}");
    let r = app.submit(&alice, "t", &[("fr1", FR1_EST)], "b").await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert!(r.error().1.contains("fr1"), "{}", r.text());

    // A sequence without results is deleted; its slug is free again.
    let r = app
        .add_sequence(&org, "t", "spare", "mixed", "freiburg1_xyz-groundtruth.txt")
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    let r = app
        .json(
            "DELETE",
            "/api/v1/tracks/t/sequences/spare",
            Some(&alice),
            json!({}),
        )
        .await;
    assert_eq!(r.status, StatusCode::FORBIDDEN);
    let r = app
        .json(
            "DELETE",
            "/api/v1/tracks/t/sequences/spare",
            Some(&org),
            json!({}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(
        slugs(&app, Some(&org)).await,
        vec![("fr2".into(), false), ("fr1".into(), true)]
    );
    let r = app
        .json(
            "DELETE",
            "/api/v1/tracks/t/sequences/spare",
            Some(&org),
            json!({}),
        )
        .await;
    assert_eq!(r.status, StatusCode::NOT_FOUND);

    let log = audit_of(&app, &org, "t").await;
    assert_eq!(
        actions(&log),
        vec![
            "track.create",
            "sequence.create",
            "sequence.create",
            "sequence.update",
            "sequence.retire",
            "sequence.create",
            "sequence.delete",
        ]
    );
    assert_eq!(log[3].1, json!({"name": "fr2", "position": 2}));
    assert_eq!(log[3].2, json!({"name": "Desk", "position": 1}));
    assert_eq!(
        (&log[4].1, &log[4].2),
        (&json!({"retired": false}), &json!({"retired": true}))
    );
    assert_eq!(log[6].2, Value::Null);
    assert_eq!(log[6].1["slug"], "spare");
    // Participants cannot read the log.
    assert_eq!(
        app.get("/api/v1/audit", Some(&alice)).await.status,
        StatusCode::FORBIDDEN
    );
}

#[tokio::test]
async fn nobody_can_change_or_delete_an_audit_entry_not_even_with_sql() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let before = app.count("audit_log").await;
    assert!(before >= 3, "{before}");
    async fn run(db: &slamboard_server::db::Db, sql: &'static str) -> Result<u64, sqlx::Error> {
        slamboard_server::dual!(db, sqlx::query(sql), execute)
    }
    for sql in [
        "UPDATE audit_log SET actor = 'someone else'",
        "DELETE FROM audit_log",
    ] {
        let e = run(&app.state.db, sql).await.expect_err(sql);
        assert!(e.to_string().contains("append-only"), "{sql}: {e}");
    }
    assert_eq!(app.count("audit_log").await, before);
    assert_eq!(
        app.text("SELECT actor FROM audit_log WHERE action = 'track.create'")
            .await,
        "org"
    );
}

/// The fr1_xyz ground truth with every position scaled by `k` (an SE(3) alignment cannot
/// undo a scale, so the ATE changes).
fn scaled_ground_truth(k: f64) -> Vec<u8> {
    let text = std::fs::read_to_string(data("freiburg1_xyz-groundtruth.txt")).expect("GT");
    let mut out = String::new();
    for line in text.lines() {
        if line.starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let f: Vec<f64> = line
            .split_whitespace()
            .map(|v| v.parse().expect("number"))
            .collect();
        out.push_str(&format!(
            "{:.4} {} {} {} {} {} {} {}\n",
            f[0],
            f[1] * k,
            f[2] * k,
            f[3] * k,
            f[4],
            f[5],
            f[6],
            f[7]
        ));
    }
    out.into_bytes()
}

#[tokio::test]
async fn a_replaced_ground_truth_rescores_the_track_and_keeps_the_old_result_in_the_history() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let id = app.submit(&alice, "t", &[("fr1", FR1_EST)], "a").await.id();
    app.drain().await;
    let first = app.submission(&id, &org).await["sequences"]["fr1"]["ate"]
        .as_f64()
        .expect("ate");
    let put = |token: String, body: Vec<u8>| {
        let app = &app;
        async move {
            let form = Multipart::default().file("file", "fr1.txt", &body);
            app.raw(
                "PUT",
                "/api/v1/tracks/t/sequences/fr1/ground-truth",
                Some(&token),
                &format!("multipart/form-data; boundary={BOUNDARY}"),
                form.finish(),
            )
            .await
        }
    };
    let r = put(alice.clone(), scaled_ground_truth(1.5)).await;
    assert_eq!(r.status, StatusCode::FORBIDDEN);
    let r = put(org.clone(), b"1.0 0 0\n".to_vec()).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    assert!(r.error().1.contains("fr1.txt"), "{}", r.text());
    let r = put(org.clone(), scaled_ground_truth(1.5)).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(r.json()["rescoring"], 1);
    assert_eq!(app.submission(&id, &alice).await["status"], "queued");
    app.drain().await;
    let after = app.submission(&id, &org).await;
    let second = after["sequences"]["fr1"]["ate"].as_f64().expect("ate");
    assert!(
        (second - first).abs() > 1e-3,
        "scored against the new file: {first} then {second}"
    );
    let history = after["history"].as_array().expect("history");
    assert_eq!(history.len(), 2, "{after}");
    assert_eq!(history[0]["current"], true);
    assert_eq!(history[1]["sequences"]["fr1"]["ate"].as_f64(), Some(first));
    let log = audit_of(&app, &org, "t").await;
    let (action, before, after) = log.iter().rev().nth(1).expect("entries").clone();
    assert_eq!(action, "sequence.replace_ground_truth");
    assert_ne!(before["gt_sha256"], after["gt_sha256"]);
    assert!(before["gt_sha256"].as_str().is_some_and(|s| s.len() == 64));
    assert_eq!(log.last().map(|l| l.0.as_str()), Some("track.rescore"));
}

#[tokio::test]
async fn an_archived_track_is_read_only_and_a_track_is_cloned_or_deleted() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({"daily_limit": 3, "overview": "Read me."}))
        .await;
    let (alice, _) = app.team("alice", "Alpha").await;
    app.submit(&alice, "t", &[("fr1", FR1_EST)], "a").await;
    app.drain().await;
    let patch = |body: Value| app.json("PATCH", "/api/v1/tracks/t", Some(&org), body);
    let r = patch(json!({"archived": true})).await;
    assert_eq!(
        (r.status, r.json()["archived"].clone()),
        (StatusCode::OK, json!(true))
    );
    let r = app.submit(&alice, "t", &[("fr1", FR1_EST)], "b").await;
    assert_eq!(r.status, StatusCode::CONFLICT, "{}", r.text());
    assert!(r.error().1.contains("archived"), "{}", r.text());
    for r in [
        patch(json!({"name": "Renamed"})).await,
        app.json("POST", "/api/v1/tracks/t/rescore", Some(&org), json!({}))
            .await,
        app.json(
            "PATCH",
            "/api/v1/tracks/t/sequences/fr1",
            Some(&org),
            json!({"name": "x"}),
        )
        .await,
    ] {
        assert_eq!(r.status, StatusCode::CONFLICT, "{}", r.text());
    }
    // Still public, with its table.
    assert_eq!(app.get("/tracks/t", None).await.status, StatusCode::OK);
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(lb["rows"].as_array().map(Vec::len), Some(1));
    let r = patch(json!({"archived": false})).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(
        app.submit(&alice, "t", &[("fr1", FR1_EST)], "c")
            .await
            .status,
        StatusCode::ACCEPTED
    );

    // A clone has the settings, is hidden, and has no sequences.
    let clone = |body: Value, token: &String| {
        let (app, token) = (&app, token.clone());
        async move {
            app.json("POST", "/api/v1/tracks/t/clone", Some(&token), body)
                .await
        }
    };
    assert_eq!(
        clone(json!({"slug": "t2", "name": "Second"}), &alice)
            .await
            .status,
        StatusCode::FORBIDDEN
    );
    let r = clone(json!({"slug": "t2", "name": "Second"}), &org).await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    let c = r.json();
    assert_eq!(
        (
            &c["name"],
            &c["visibility"],
            &c["daily_limit"],
            &c["overview"]
        ),
        (
            &json!("Second"),
            &json!("hidden"),
            &json!(3),
            &json!("Read me.")
        )
    );
    assert_eq!(c["sequences"], json!([]));
    assert_eq!(
        app.get("/api/v1/tracks/t2", None).await.status,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        clone(json!({"slug": "t2", "name": "Again"}), &org)
            .await
            .status,
        StatusCode::CONFLICT
    );

    // A track with submissions is kept; one without goes, with its sequences.
    let r = app
        .json("DELETE", "/api/v1/tracks/t", Some(&org), json!({}))
        .await;
    assert_eq!(r.status, StatusCode::CONFLICT, "{}", r.text());
    let r = app
        .add_sequence(&org, "t2", "s", "mixed", "freiburg1_xyz-groundtruth.txt")
        .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    assert_eq!(
        app.json("DELETE", "/api/v1/tracks/t2", Some(&alice), json!({}))
            .await
            .status,
        StatusCode::FORBIDDEN
    );
    let r = app
        .json("DELETE", "/api/v1/tracks/t2", Some(&org), json!({}))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(
        app.get("/api/v1/tracks/t2", Some(&org)).await.status,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        app.scalar("SELECT COUNT(*) FROM sequences WHERE slug = 's'")
            .await,
        0
    );
    let log = audit_of(&app, &org, "t2").await;
    assert_eq!(
        actions(&log),
        vec!["track.clone", "sequence.create", "track.delete"]
    );
    let log = audit_of(&app, &org, "t").await;
    let archive = log
        .iter()
        .find(|(a, b, _)| a == "track.update" && b.get("archived").is_some())
        .expect("the archiving is recorded");
    assert_eq!(
        (&archive.1["archived"], &archive.2["archived"]),
        (&json!(false), &json!(true))
    );
}

#[tokio::test]
async fn a_disabled_user_loses_tokens_and_sessions_at_once_and_people_are_searchable() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let (bob, _) = app.team("bob", "Beta_1").await;
    app.submit(&alice, "t", &[("fr1", FR1_EST)], "a").await;
    let cookie = app.login_cookie("alice", "a-long-password").await;
    assert_eq!(
        app.get_with_cookie("/team", &cookie).await.status,
        StatusCode::OK
    );

    let users = app.get("/api/v1/users?q=ALI", Some(&org)).await.json();
    let rows = users.as_array().expect("users");
    assert_eq!(rows.len(), 1, "{users}");
    assert_eq!(
        (
            &rows[0]["username"],
            &rows[0]["team"],
            &rows[0]["submissions"]
        ),
        (&json!("alice"), &json!("Alpha"), &json!(1))
    );
    assert!(rows[0].get("password_hash").is_none());
    let alice_id = rows[0]["id"].as_i64().expect("id");
    // `_` is a character, not a wildcard: "l_h" matches no name (as a wildcard: "Alpha").
    let teams = app.get("/api/v1/teams?q=l_h", Some(&org)).await.json();
    assert_eq!(teams, json!([]));
    let teams = app.get("/api/v1/teams?q=beta_", Some(&org)).await.json();
    assert_eq!(teams.as_array().map(Vec::len), Some(1), "{teams}");
    assert_eq!(
        (&teams[0]["members"], &teams[0]["submissions"]),
        (&json!(1), &json!(0))
    );
    let by_member = app.get("/api/v1/teams?q=alic", Some(&org)).await.json();
    assert_eq!(by_member[0]["name"], "Alpha", "{by_member}");
    assert_eq!(
        app.get("/api/v1/users", Some(&bob)).await.status,
        StatusCode::FORBIDDEN
    );

    let patch = |id: i64, body: Value, token: String| {
        let app = &app;
        async move {
            app.json("PATCH", &format!("/api/v1/users/{id}"), Some(&token), body)
                .await
        }
    };
    assert_eq!(
        patch(alice_id, json!({"disabled": true}), bob.clone())
            .await
            .status,
        StatusCode::FORBIDDEN
    );
    let r = patch(alice_id, json!({"disabled": true}), org.clone()).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert!(r.json()["disabled_at"].is_i64());
    assert_eq!(
        app.get("/api/v1/team", Some(&alice)).await.status,
        StatusCode::UNAUTHORIZED
    );
    let page = app.get_with_cookie("/team", &cookie).await;
    assert_ne!(page.status, StatusCode::OK, "the session ended");
    let r = app.try_token("alice", "a-long-password").await;
    assert_eq!(r.status, StatusCode::UNAUTHORIZED);
    assert!(r.error().1.contains("disabled"), "{}", r.text());
    let r = app.try_token("alice", "wrong-password").await;
    assert!(
        !r.error().1.contains("disabled"),
        "a wrong password learns nothing: {}",
        r.text()
    );
    assert_eq!(app.count("submissions").await, 1, "the submission stays");
    let r = patch(alice_id, json!({"disabled": false}), org.clone()).await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    let again = app.token("alice", "a-long-password").await;
    assert_eq!(
        app.get("/api/v1/team", Some(&again)).await.status,
        StatusCode::OK
    );

    // The organiser role: given, and never taken from oneself.
    let bob_id = app
        .scalar("SELECT id FROM users WHERE username = 'bob'")
        .await;
    assert_eq!(
        app.get("/api/v1/queue", Some(&bob)).await.status,
        StatusCode::FORBIDDEN
    );
    let r = patch(bob_id, json!({"organiser": true}), org.clone()).await;
    assert_eq!(
        (r.status, r.json()["is_organiser"].clone()),
        (StatusCode::OK, json!(true))
    );
    assert_eq!(
        app.get("/api/v1/queue", Some(&bob)).await.status,
        StatusCode::OK
    );
    let org_id = app
        .scalar("SELECT id FROM users WHERE username = 'org'")
        .await;
    for body in [json!({"disabled": true}), json!({"organiser": false})] {
        assert_eq!(
            patch(org_id, body, org.clone()).await.status,
            StatusCode::CONFLICT
        );
    }
    assert_eq!(
        patch(9999, json!({"disabled": true}), org.clone())
            .await
            .status,
        StatusCode::NOT_FOUND
    );
    let log = app.get("/api/v1/audit", Some(&org)).await.json();
    let users: Vec<_> = log
        .as_array()
        .expect("log")
        .iter()
        .filter(|e| e["action"].as_str().is_some_and(|a| a.starts_with("user.")))
        .map(|e| {
            (
                e["action"].as_str().unwrap_or_default(),
                e["target"].as_str().unwrap_or_default(),
                e["actor"].as_str().unwrap_or_default(),
            )
        })
        .collect();
    assert_eq!(
        users,
        vec![
            ("user.update", &*format!("bob ({bob_id})"), "org"),
            ("user.enable", &*format!("alice ({alice_id})"), "org"),
            ("user.disable", &*format!("alice ({alice_id})"), "org"),
            (
                "user.create_organiser",
                &*format!("org ({org_id})"),
                "(slamboard admin)"
            ),
        ]
    );
}

#[tokio::test]
async fn a_disqualified_team_has_no_entry_and_sees_why() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let (bob, _) = app.team("bob", "Beta").await;
    let a = app.submit(&alice, "t", &[("fr1", FR1_EST)], "a").await.id();
    let b = app.submit(&bob, "t", &[("fr1", FR1_EST)], "b").await.id();
    app.drain().await;
    let teams = |lb: Value| -> Vec<String> {
        lb["rows"]
            .as_array()
            .expect("rows")
            .iter()
            .map(|r| r["team"].as_str().unwrap_or_default().to_owned())
            .collect()
    };
    assert_eq!(
        teams(app.get("/api/v1/tracks/t/leaderboard", None).await.json()).len(),
        2
    );
    let dq = |token: &String, body: Value| {
        let (app, token) = (&app, token.clone());
        async move {
            app.json(
                "POST",
                "/api/v1/tracks/t/disqualifications",
                Some(&token),
                body,
            )
            .await
        }
    };
    assert_eq!(
        dq(&bob, json!({"team": "Alpha", "reason": "x"}))
            .await
            .status,
        StatusCode::FORBIDDEN
    );
    assert_eq!(
        dq(&org, json!({"team": "Nobody", "reason": "x"}))
            .await
            .status,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        dq(&org, json!({"team": "Alpha", "reason": " "}))
            .await
            .status,
        StatusCode::UNPROCESSABLE_ENTITY
    );
    let r = dq(
        &org,
        json!({"team": "alpha", "reason": "used the ground truth"}),
    )
    .await;
    assert_eq!(r.status, StatusCode::CREATED, "{}", r.text());
    assert_eq!(
        teams(app.get("/api/v1/tracks/t/leaderboard", None).await.json()),
        vec!["Beta".to_owned()]
    );
    assert_eq!(
        app.submission(&a, &alice).await["disqualified"],
        "used the ground truth"
    );
    assert_eq!(app.submission(&b, &bob).await["disqualified"], Value::Null);
    let cookie = app.login_cookie("alice", "a-long-password").await;
    let page = app
        .get_with_cookie(&format!("/submissions/{a}"), &cookie)
        .await
        .text();
    assert!(
        page.contains("id=\"disqualified\"") && page.contains("used the ground truth"),
        "the team sees why: {page}"
    );
    let list = app
        .get("/api/v1/tracks/t/disqualifications", Some(&org))
        .await
        .json();
    assert_eq!(list[0]["team"], "Alpha", "{list}");
    let r = app
        .json(
            "DELETE",
            "/api/v1/tracks/t/disqualifications/Alpha",
            Some(&org),
            json!({}),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(
        teams(app.get("/api/v1/tracks/t/leaderboard", None).await.json()).len(),
        2
    );
    let log = audit_of(&app, &org, "t").await;
    let n = log.len();
    assert_eq!(
        actions(&log[n - 2..]),
        vec!["team.disqualify", "team.requalify"]
    );
    assert_eq!(log[n - 2].2, json!({"reason": "used the ground truth"}));
}

#[tokio::test]
async fn a_failed_submission_is_retried_by_an_organiser() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let id = app.submit(&alice, "t", &[("fr1", FR1_EST)], "a").await.id();
    let w = app.worker();
    let fail = async || {
        for _ in 1..=3 {
            w.claim().await.expect("claim").expect("job");
            app.clock.advance(31_000); // the worker dies each time
        }
        assert!(w.claim().await.expect("claim").is_none());
        assert_eq!(app.submission(&id, &alice).await["status"], "failed");
    };
    fail().await;
    let path = format!("/api/v1/submissions/{id}/retry");
    let retry = |token: &String| {
        let (app, path, token) = (&app, &path, token.clone());
        async move { app.json("POST", path, Some(&token), json!({})).await }
    };
    assert_eq!(retry(&alice).await.status, StatusCode::FORBIDDEN);
    let r = retry(&org).await;
    assert_eq!(
        (r.status, r.json()["status"].clone()),
        (StatusCode::ACCEPTED, json!("queued"))
    );
    fail().await;
    // The queue page shows whose job failed, with a retry; the API filters the same way.
    let cookie = app.login_cookie("org", "organiser-password").await;
    let page = app
        .get_with_cookie("/admin/queue?state=failed&track=t", &cookie)
        .await;
    assert_eq!(page.status, StatusCode::OK, "{}", page.text());
    let html = page.text();
    assert!(
        html.contains("<td>Alpha</td><td>t</td><td>a</td><td>failed</td><td>3</td>"),
        "{html}"
    );
    assert!(
        html.contains(&format!("action=\"/admin/submissions/{id}/retry\"")),
        "{html}"
    );
    assert!(html.contains("http-equiv=\"refresh\""), "{html}");
    let none = app
        .get_with_cookie("/admin/queue?state=running", &cookie)
        .await
        .text();
    assert!(!none.contains(&format!("/submissions/{id}\"")), "{none}");
    let api = app
        .get("/api/v1/queue?state=failed", Some(&org))
        .await
        .json();
    assert_eq!(
        (
            &api["jobs"][0]["team"],
            &api["jobs"][0]["method"],
            &api["jobs"][0]["attempts"]
        ),
        (&json!("Alpha"), &json!("a"), &json!(3)),
        "{api}"
    );
    let queued = app
        .get("/api/v1/queue?state=queued", Some(&org))
        .await
        .json();
    assert_eq!(queued["jobs"], json!([]));
    let r = app
        .with_headers(
            "POST",
            &format!("/admin/submissions/{id}/retry"),
            &[("cookie", cookie.clone())],
            None,
            Vec::new(),
        )
        .await;
    assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    assert_eq!(app.submission(&id, &alice).await["status"], "queued");
    assert_eq!(app.drain().await, 1);
    assert_eq!(app.submission(&id, &alice).await["status"], "done");
    let r = retry(&org).await;
    assert_eq!(
        r.status,
        StatusCode::CONFLICT,
        "only failed ones: {}",
        r.text()
    );
    let log = audit_of(&app, &org, "t").await;
    assert_eq!(log.last().map(|l| l.0.as_str()), Some("submission.retry"));
    assert_eq!(
        log.last().map(|l| l.1["status"].clone()),
        Some(json!("failed"))
    );
}

#[tokio::test]
async fn the_audit_page_lists_the_entries_for_organisers_only() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    app.json(
        "PATCH",
        "/api/v1/tracks/t",
        Some(&org),
        json!({"description": "Now with <b>markup</b>"}),
    )
    .await;
    app.team("alice", "Alpha").await;
    let cookie = app.login_cookie("org", "organiser-password").await;
    let page = app.get_with_cookie("/admin/audit?track=t", &cookie).await;
    assert_eq!(page.status, StatusCode::OK, "{}", page.text());
    let html = page.text();
    assert!(html.contains("data-action=\"track.update\""), "{html}");
    assert!(html.contains("data-action=\"track.create\""), "{html}");
    assert!(!html.contains("<b>markup</b>"), "escaped: {html}");
    assert!(html.contains("&lt;b&gt;markup"), "{html}");
    let member = app.login_cookie("alice", "a-long-password").await;
    assert_eq!(
        app.get_with_cookie("/admin/audit", &member).await.status,
        StatusCode::FORBIDDEN
    );
}

#[tokio::test]
async fn the_submissions_zip_holds_every_file_the_metadata_and_the_results() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let (bob, _) = app.team("bob", "Beta").await;
    let fr1 = std::fs::read(data(FR1_EST)).expect("estimate");
    let fr2 = std::fs::read(data(FR2_EST)).expect("estimate");
    let form = Multipart::default()
        .text("method", "=SUM(A1), \"quoted\"")
        .file("file", "../../evil name.txt", &fr1)
        .file("file", "fr2.txt", &fr2);
    // The first file's name gives no sequence: it is refused; sent under its slug instead.
    let r = app
        .multipart("/api/v1/tracks/t/submissions", Some(&alice), form, &[])
        .await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.text());
    let form = Multipart::default()
        .text("method", "=SUM(A1), \"quoted\"")
        .file("file", "fr1.txt", &fr1)
        .file("file", "fr2.txt", &fr2);
    let a = app
        .multipart("/api/v1/tracks/t/submissions", Some(&alice), form, &[])
        .await
        .id();
    let b = app.submit(&bob, "t", &[("fr1", FR1_EST)], "b").await.id();
    app.drain().await;

    assert_eq!(
        app.get("/api/v1/tracks/t/submissions.zip", Some(&alice))
            .await
            .status,
        StatusCode::FORBIDDEN
    );
    let r = app
        .get("/api/v1/tracks/t/submissions.zip", Some(&org))
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    assert_eq!(r.headers["content-type"], "application/zip");
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(r.body)).expect("a zip");
    let mut names: Vec<String> = zip.file_names().map(str::to_owned).collect();
    names.sort();
    let mut expected = vec![
        "results.json".to_owned(),
        "submissions.csv".to_owned(),
        format!("files/{a}/fr1.txt"),
        format!("files/{a}/fr2.txt"),
        format!("files/{b}/fr1.txt"),
    ];
    expected.sort();
    assert_eq!(names, expected);
    let read = |zip: &mut zip::ZipArchive<std::io::Cursor<Vec<u8>>>, name: &str| {
        let mut out = Vec::new();
        std::io::Read::read_to_end(&mut zip.by_name(name).expect(name), &mut out).expect(name);
        out
    };
    assert_eq!(read(&mut zip, &format!("files/{a}/fr1.txt")), fr1);
    assert_eq!(read(&mut zip, &format!("files/{a}/fr2.txt")), fr2);
    let csv = String::from_utf8(read(&mut zip, "submissions.csv")).expect("utf-8");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 3, "{csv}");
    assert!(
        lines[0].starts_with("id,team,status,error,created_at"),
        "{csv}"
    );
    assert!(lines[0].contains(",method,"), "{csv}");
    let alpha = lines
        .iter()
        .find(|l| l.contains("Alpha"))
        .expect("Alpha's line");
    assert!(alpha.starts_with(&format!("{a},Alpha,done,")), "{alpha}");
    // Quoted, and defused for spreadsheets.
    assert!(alpha.contains("\"'=SUM(A1), \"\"quoted\"\"\""), "{alpha}");
    let results: Value =
        serde_json::from_slice(&read(&mut zip, "results.json")).expect("results JSON");
    let shown = app.submission(&a, &org).await;
    assert_eq!(
        results[&a]["sequences"]["fr2"]["ate"],
        shown["sequences"]["fr2"]["ate"]
    );
    assert!(
        results[&a]["sequences"]["fr1"]["report"]["ate"]["rmse"].is_f64(),
        "{results}"
    );
    assert_eq!(results[&b]["team"], "Beta");

    // The listing: search, state, pages.
    let list = |q: &str| {
        let (app, org, path) = (
            &app,
            org.clone(),
            format!("/api/v1/tracks/t/submissions{q}"),
        );
        async move { app.get(&path, Some(&org)).await }
    };
    let r = list("?q=ALP").await;
    assert_eq!(r.json().as_array().map(Vec::len), Some(1), "{}", r.text());
    assert_eq!(r.json()[0]["id"], a.as_str());
    let r = list("?status=done").await;
    assert_eq!(r.headers["x-total-count"], "2");
    assert_eq!(list("?status=queued").await.json(), json!([]));
    assert_eq!(list("?status=").await.headers["x-total-count"], "2");
    assert_eq!(list("?page=2").await.json(), json!([]));
    assert_eq!(
        list("?page=0").await.status,
        StatusCode::UNPROCESSABLE_ENTITY
    );
    assert_eq!(list(&format!("?q={b}")).await.json()[0]["team"], "Beta");
}

#[tokio::test]
async fn the_organiser_pages_edit_retire_disqualify_archive_clone_delete_and_disable() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    app.submit(&alice, "t", &[("fr1", FR1_EST), ("fr2", FR2_EST)], "a")
        .await;
    app.drain().await;
    let cookie = app.login_cookie("org", "organiser-password").await;
    let member = app.login_cookie("alice", "a-long-password").await;
    let post = |path: &str, body: &str, who: &str| {
        let (app, path, body, who) = (&app, path.to_owned(), body.to_owned(), who.to_owned());
        async move {
            app.with_headers(
                "POST",
                &path,
                &[("cookie", who)],
                Some("application/x-www-form-urlencoded"),
                body.into_bytes(),
            )
            .await
        }
    };
    let see_other = |r: &crate::common::Reply| {
        assert_eq!(r.status, StatusCode::SEE_OTHER, "{}", r.text());
    };
    assert_eq!(
        post("/admin/tracks/t/archive", "archived=true", &member)
            .await
            .status,
        StatusCode::FORBIDDEN
    );
    see_other(
        &post(
            "/admin/tracks/t/sequences/fr2",
            "name=Desk&position=1",
            &cookie,
        )
        .await,
    );
    let page = app.get_with_cookie("/admin/tracks/t", &cookie).await.text();
    let (a, b) = (
        page.find("data-sequence=\"fr2\"").expect("fr2 row"),
        page.find("data-sequence=\"fr1\"").expect("fr1 row"),
    );
    assert!(a < b, "fr2 is the first column now");
    assert!(page.contains("Sequence fr2 saved."), "the notice");
    let found = app
        .get_with_cookie("/admin/tracks/t?q=ALP&status=", &cookie)
        .await
        .text();
    assert!(
        found.contains("id=\"submission-count\">1 of 1 submission<"),
        "{found}"
    );
    let none = app
        .get_with_cookie("/admin/tracks/t?q=zzz&status=done", &cookie)
        .await
        .text();
    assert!(
        none.contains("id=\"submission-count\">0 of 1 submission<"),
        "{none}"
    );
    see_other(&post("/admin/tracks/t/sequences/fr1", "retired=true", &cookie).await);
    assert_eq!(slugs(&app, None).await, vec![("fr2".into(), false)]);
    let r = post("/admin/tracks/t/sequences/fr1/delete", "", &cookie).await;
    assert_eq!(r.status, StatusCode::CONFLICT, "it has results");
    see_other(&post("/admin/tracks/t/sequences/fr1", "retired=false", &cookie).await);
    assert_eq!(slugs(&app, None).await.len(), 2);

    // A new ground truth through the page's upload form.
    let form = Multipart::default().file("file", "gt.txt", &scaled_ground_truth(2.0));
    let r = app
        .with_headers(
            "POST",
            "/admin/tracks/t/sequences/fr1/ground-truth",
            &[("cookie", cookie.clone())],
            Some(&format!("multipart/form-data; boundary={BOUNDARY}")),
            form.finish(),
        )
        .await;
    see_other(&r);
    let page = app.get_with_cookie("/admin/tracks/t", &cookie).await.text();
    assert!(page.contains("rescore queued (1 submission)"), "{page}");
    app.drain().await;

    see_other(
        &post(
            "/admin/tracks/t/disqualifications",
            "team=Alpha&reason=shared+the+GT",
            &cookie,
        )
        .await,
    );
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(lb["rows"], json!([]));
    let page = app.get_with_cookie("/admin/tracks/t", &cookie).await.text();
    assert!(page.contains("<td>shared the GT</td>"), "{page}");
    see_other(
        &post(
            "/admin/tracks/t/disqualifications/Alpha/delete",
            "",
            &cookie,
        )
        .await,
    );
    let lb = app.get("/api/v1/tracks/t/leaderboard", None).await.json();
    assert_eq!(lb["rows"].as_array().map(Vec::len), Some(1));

    see_other(&post("/admin/tracks/t/archive", "archived=true", &cookie).await);
    let page = app.get_with_cookie("/admin/tracks/t", &cookie).await.text();
    assert!(
        page.contains("id=\"archived\"") && page.contains("id=\"unarchive\""),
        "{page}"
    );
    assert!(
        !page.contains("Edit…"),
        "no edit forms on an archived track"
    );
    see_other(&post("/admin/tracks/t/archive", "archived=false", &cookie).await);

    let r = post("/admin/tracks/t/clone", "slug=t3&name=Third", &cookie).await;
    see_other(&r);
    assert_eq!(r.headers["location"], "/admin/tracks/t3");
    // The preview shows a hidden track as the public will see it; nobody else gets it.
    let preview = app.get_with_cookie("/tracks/t3?as=visitor", &cookie).await;
    assert_eq!(preview.status, StatusCode::OK);
    assert!(preview.text().contains("Third"));
    assert!(
        !preview.text().contains("href=\"/admin\""),
        "rendered as for a visitor"
    );
    assert_eq!(
        app.get("/tracks/t3?as=visitor", None).await.status,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        app.get_with_cookie("/tracks/t3?as=visitor", &member)
            .await
            .status,
        StatusCode::NOT_FOUND
    );
    see_other(&post("/admin/tracks/t3/delete", "", &cookie).await);
    assert_eq!(
        app.get("/api/v1/tracks/t3", Some(&org)).await.status,
        StatusCode::NOT_FOUND
    );

    let people = app.get_with_cookie("/admin/people?q=ali", &cookie).await;
    assert_eq!(people.status, StatusCode::OK);
    let html = people.text();
    assert!(
        html.contains("data-user=\"alice\"") && !html.contains("data-user=\"org\""),
        "{html}"
    );
    let id = app
        .scalar("SELECT id FROM users WHERE username = 'alice'")
        .await;
    see_other(&post(&format!("/admin/users/{id}"), "disabled=true", &cookie).await);
    assert_eq!(
        app.get("/api/v1/team", Some(&alice)).await.status,
        StatusCode::UNAUTHORIZED
    );
    let log = app.get("/api/v1/audit?limit=500", Some(&org)).await.json();
    let names: Vec<&str> = log
        .as_array()
        .expect("log")
        .iter()
        .filter_map(|e| e["action"].as_str())
        .collect();
    for action in [
        "sequence.update",
        "sequence.retire",
        "sequence.unretire",
        "sequence.replace_ground_truth",
        "team.disqualify",
        "team.requalify",
        "track.clone",
        "track.delete",
        "user.disable",
    ] {
        assert!(names.contains(&action), "{action} in {names:?}");
    }
}

#[tokio::test]
async fn flags_the_challenge_announcements_and_worker_tokens_are_audited_with_their_changes() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    app.standard_track(&org, json!({})).await;
    let (alice, _) = app.team("alice", "Alpha").await;
    let id = app.submit(&alice, "t", &[("fr1", FR1_EST)], "a").await.id();
    app.drain().await;
    let ok = |r: crate::common::Reply| {
        assert!(r.status.is_success(), "{}", r.text());
        r
    };
    ok(app
        .json(
            "PATCH",
            &format!("/api/v1/submissions/{id}"),
            Some(&org),
            json!({"baseline": true}),
        )
        .await);
    ok(app
        .json(
            "PATCH",
            "/api/v1/challenge",
            Some(&org),
            json!({"name": "Cave Challenge"}),
        )
        .await);
    let news = ok(app
        .json(
            "POST",
            "/api/v1/announcements",
            Some(&org),
            json!({"title": "Hello", "body": "First.", "track": "t"}),
        )
        .await)
    .json()["id"]
        .as_i64()
        .expect("id");
    ok(app
        .json(
            "DELETE",
            &format!("/api/v1/announcements/{news}"),
            Some(&org),
            json!({}),
        )
        .await);
    let worker = ok(app
        .json(
            "POST",
            "/api/v1/worker-tokens",
            Some(&org),
            json!({"name": "gpu-1"}),
        )
        .await)
    .json();
    let secret = worker["token"].as_str().expect("token").to_owned();
    ok(app
        .json(
            "DELETE",
            &format!("/api/v1/worker-tokens/{}", worker["id"]),
            Some(&org),
            json!({}),
        )
        .await);
    let log = app.get("/api/v1/audit", Some(&org)).await;
    let entries = log.json();
    let find = |action: &str| -> Value {
        entries
            .as_array()
            .expect("log")
            .iter()
            .find(|e| e["action"] == action)
            .unwrap_or_else(|| panic!("{action} in {entries}"))
            .clone()
    };
    let flags = find("submission.flags");
    assert_eq!(
        (&flags["track"], &flags["target"]),
        (&json!("t"), &json!(id))
    );
    assert_eq!(
        (&flags["before"], &flags["after"]),
        (&json!({"baseline": false}), &json!({"baseline": true}))
    );
    let challenge = find("challenge.update");
    assert_eq!(
        challenge["after"],
        json!({"name": "Cave Challenge"}),
        "{challenge}"
    );
    assert_eq!(find("announcement.create")["after"]["title"], "Hello");
    let gone = find("announcement.delete");
    assert_eq!(
        (&gone["track"], &gone["before"]["body"]),
        (&json!("t"), &json!("First."))
    );
    assert_eq!(find("worker_token.create")["after"]["name"], "gpu-1");
    find("worker_token.revoke");
    assert!(!log.text().contains(&secret), "never the secret");
    assert!(
        entries
            .as_array()
            .expect("log")
            .iter()
            .all(|e| e["actor"] == "org" || e["actor"] == "(slamboard admin)")
    );
    // Entries name the account, not only its name: a deleted organiser's name can be
    // registered again, and the log still tells the two accounts apart.
    let org_id = app
        .scalar("SELECT id FROM users WHERE username = 'org'")
        .await;
    assert_eq!(flags["actor_id"], org_id, "{flags}");
    slamboard_server::cli::create_organiser(&app.state, "chief", "organiser-password-2".into())
        .await
        .expect("a second organiser");
    let chief = app.token("chief", "organiser-password-2").await;
    let deleted = app
        .json(
            "POST",
            "/api/v1/account/delete",
            Some(&org),
            json!({"password": "organiser-password"}),
        )
        .await;
    assert!(deleted.status.is_success(), "{}", deleted.text());
    assert_eq!(
        app.register("org", json!({})).await.status,
        StatusCode::CREATED
    );
    let new_org = app
        .scalar("SELECT id FROM users WHERE username = 'org'")
        .await;
    assert_ne!(new_org, org_id);
    let again = app.get("/api/v1/audit", Some(&chief)).await.json();
    let flags = again
        .as_array()
        .expect("log")
        .iter()
        .find(|e| e["action"] == "submission.flags")
        .expect("the entry")
        .clone();
    assert_eq!(
        (&flags["actor"], &flags["actor_id"]),
        (&json!("org"), &json!(org_id))
    );
    let cookie = app.login_cookie("chief", "organiser-password-2").await;
    let page = app.get_with_cookie("/admin/audit", &cookie).await.text();
    assert!(page.contains(&format!("(account {org_id})")), "{page}");
}
