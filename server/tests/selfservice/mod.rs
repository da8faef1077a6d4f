//! What teams and organisers do themselves: a submission's description edited and its history,
//! withdrawal until the close, the team's own files as a zip, the data page and its links, the
//! discussion link, an announcement's own page, the statistics and the Markdown preview.

use std::io::Read;

use axum::http::StatusCode;
use serde_json::json;

use crate::common::{T0, TestApp};

const FR1_EST: &str = "freiburg1_xyz-rgbdslam.txt";

const DAY: i64 = 86_400_000;

/// What the self-service tests start from: a track closing two days after `T0`, teams Alpha
/// and Beta, and Alpha's scored submission named `method`.
struct Started {
    app: TestApp,
    org: String,
    track: String,
    a: String,
    b: String,
    id: String,
}

async fn started(method: &str) -> Started {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let closes = slamboard_server::clock::rfc3339(T0 + 2 * DAY);
    let track = app.standard_track(&org, json!({"closes_at": closes})).await;
    let (a, _) = app.team("alice", "Alpha").await;
    let (b, _) = app.team("bob", "Beta").await;
    let id = app
        .submit(&a, &track, &[("fr1", FR1_EST)], method)
        .await
        .id();
    app.drain().await;
    Started {
        app,
        org,
        track,
        a,
        b,
        id,
    }
}

#[tokio::test]
async fn a_team_edits_its_description_until_the_close_and_the_table_and_history_show_it() {
    let Started {
        app,
        org,
        track,
        a,
        b,
        id,
    } = started("First name").await;
    let path = format!("/api/v1/submissions/{id}/metadata");
    let edit = app
        .json(
            "PATCH",
            &path,
            Some(&a),
            json!({"method": "  Better name ", "paper_url": "https://arxiv.org/abs/1"}),
        )
        .await;
    assert_eq!(edit.status, StatusCode::OK, "{}", edit.text());
    assert_eq!(edit.json()["method"], "Better name");
    // The table shows the new text at once.
    let lb = app
        .get(&format!("/api/v1/tracks/{track}/leaderboard"), None)
        .await
        .json();
    assert_eq!(lb["rows"][0]["method"], "Better name", "{lb}");
    // The history: who, what, before and after; organisers see it, and the team too.
    let sub = app.submission(&id, &a).await;
    let edits = sub["edits"].as_array().expect("edits");
    assert_eq!(edits.len(), 1, "{sub}");
    assert_eq!(edits[0]["by"], "alice");
    assert_eq!(edits[0]["organiser"], false);
    assert_eq!(edits[0]["before"]["method"], "First name");
    assert_eq!(edits[0]["after"]["paper_url"], "https://arxiv.org/abs/1");
    assert_eq!(app.submission(&id, &org).await["edits"], sub["edits"]);
    // A team's edit is not an organiser action: the audit log has none.
    let audit = app.get("/api/v1/audit", Some(&org)).await.json();
    assert!(
        !audit.to_string().contains("submission.metadata"),
        "{audit}"
    );
    // Refused: another team's (404), a bad link or an empty name (422), unknown fields.
    assert_eq!(
        app.json("PATCH", &path, Some(&b), json!({"method": "x"}))
            .await
            .status,
        StatusCode::NOT_FOUND
    );
    let bad = app
        .json(
            "PATCH",
            &path,
            Some(&a),
            json!({"code_url": "javascript:alert(1)"}),
        )
        .await;
    assert_eq!(
        bad.status,
        StatusCode::UNPROCESSABLE_ENTITY,
        "{}",
        bad.text()
    );
    assert!(bad.text().contains("code_url"));
    let empty = app
        .json("PATCH", &path, Some(&a), json!({"method": " "}))
        .await;
    assert_eq!(empty.status, StatusCode::UNPROCESSABLE_ENTITY);
    let long = app
        .json(
            "PATCH",
            &path,
            Some(&a),
            json!({"sensors": "x".repeat(501)}),
        )
        .await;
    assert_eq!(long.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        long.text()
            .contains("sensors must be at most 500 characters")
    );
    // An organiser's edit is audited, and in the history as an organiser's.
    let moderated = app
        .json(
            "PATCH",
            &path,
            Some(&org),
            json!({"description": "Edited by the organisers."}),
        )
        .await;
    assert_eq!(moderated.status, StatusCode::OK, "{}", moderated.text());
    let audit = app.get("/api/v1/audit", Some(&org)).await.json();
    assert!(audit.to_string().contains("submission.metadata"), "{audit}");
    let edits = app.submission(&id, &a).await["edits"].clone();
    assert_eq!(edits[1]["organiser"], true);
    // After the close the team's texts are final; organisers may still moderate.
    app.clock.set(T0 + 3 * DAY);
    let late = app
        .json("PATCH", &path, Some(&a), json!({"method": "Too late"}))
        .await;
    assert_eq!(late.status, StatusCode::CONFLICT);
    assert!(late.text().contains("closed"), "{}", late.text());
    assert_eq!(
        app.json("PATCH", &path, Some(&org), json!({"method": "Moderated"}))
            .await
            .status,
        StatusCode::OK
    );
}

#[tokio::test]
async fn a_team_withdraws_and_restores_until_the_close_and_downloads_its_own_files() {
    let Started {
        app,
        org,
        track,
        a,
        b,
        id,
    } = started("Mine").await;
    let path = format!("/api/v1/submissions/{id}/withdrawal");
    let board = format!("/api/v1/tracks/{track}/leaderboard");
    let rows = async |app: &TestApp| {
        app.get(&board, None).await.json()["rows"]
            .as_array()
            .map_or(0, Vec::len)
    };
    assert_eq!(rows(&app).await, 1);
    let w = app
        .json("POST", &path, Some(&a), json!({"withdrawn": true}))
        .await;
    assert_eq!(w.status, StatusCode::OK, "{}", w.text());
    assert_eq!(w.json()["withdrawn"], true);
    assert_eq!(rows(&app).await, 0, "withdrawn: no row");
    let listed = app
        .get(&format!("/api/v1/tracks/{track}/submissions"), Some(&org))
        .await
        .json();
    assert_eq!(listed[0]["withdrawn"], true, "organisers see it: {listed}");
    assert_eq!(
        app.json("POST", &path, Some(&b), json!({"withdrawn": false}))
            .await
            .status,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        app.json("POST", &path, Some(&a), json!({"withdrawn": false}))
            .await
            .status,
        StatusCode::OK
    );
    assert_eq!(rows(&app).await, 1, "back");
    let edits = app.submission(&id, &org).await["edits"].clone();
    assert_eq!(edits[0]["action"], "withdrawn", "{edits}");
    assert_eq!(edits[1]["action"], "restored");
    // Its own files, as uploaded, named by sequence.
    let zip = app
        .get(&format!("/api/v1/submissions/{id}/files.zip"), Some(&a))
        .await;
    assert_eq!(zip.status, StatusCode::OK);
    assert_eq!(zip.headers["content-type"], "application/zip");
    assert!(
        zip.headers["content-disposition"]
            .to_str()
            .unwrap_or("")
            .contains(&format!("{track}-{id}.zip"))
    );
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(zip.body.clone())).expect("a zip");
    assert_eq!(archive.len(), 1);
    let mut entry = archive.by_name("fr1.txt").expect("fr1.txt");
    let mut body = Vec::new();
    entry.read_to_end(&mut body).expect("read");
    assert_eq!(
        body,
        std::fs::read(crate::common::data(FR1_EST)).expect("the estimate")
    );
    assert_eq!(
        app.get(&format!("/api/v1/submissions/{id}/files.zip"), Some(&b))
            .await
            .status,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        app.get(&format!("/api/v1/submissions/{id}/files.zip"), Some(&org))
            .await
            .status,
        StatusCode::OK
    );
    // After the close the place on the table is final.
    app.clock.set(T0 + 3 * DAY);
    let late = app
        .json("POST", &path, Some(&a), json!({"withdrawn": true}))
        .await;
    assert_eq!(late.status, StatusCode::CONFLICT, "{}", late.text());
}

#[tokio::test]
async fn the_data_page_lists_each_sequence_with_its_link_at_the_tracks_precision() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app
        .standard_track(
            &org,
            json!({"visibility": "public", "diagnostics": "aggregate"}),
        )
        .await;
    let set = app
        .json(
            "PATCH",
            &format!("/api/v1/tracks/{track}/sequences/fr1"),
            Some(&org),
            json!({"data_url": "https://data.example.org/fr1.bag"}),
        )
        .await;
    assert_eq!(set.status, StatusCode::OK, "{}", set.text());
    let bad = app
        .json(
            "PATCH",
            &format!("/api/v1/tracks/{track}/sequences/fr2"),
            Some(&org),
            json!({"data_url": "ftp://x"}),
        )
        .await;
    assert_eq!(bad.status, StatusCode::UNPROCESSABLE_ENTITY);
    let listed = app
        .get(&format!("/api/v1/tracks/{track}"), None)
        .await
        .json();
    assert_eq!(
        listed["sequences"][0]["data_url"], "https://data.example.org/fr1.bag",
        "{listed}"
    );
    assert_eq!(listed["sequences"][1]["data_url"], "");
    let page = app.get(&format!("/tracks/{track}/data"), None).await;
    assert_eq!(page.status, StatusCode::OK);
    // Attribute values as a browser reads them (the templates write `/` as `&#x2f;`).
    let html = page.text().replace("&#x2f;", "/");
    assert!(
        html.contains(r#"href="https://data.example.org/fr1.bag""#),
        "{html}"
    );
    assert!(html.contains("TUM fr1.txt, or EuRoC CSV fr1.csv"));
    assert!(
        html.contains(&format!(
            "slamboard validate --server http://localhost --track {track}"
        )),
        "{html}"
    );
    assert!(html.contains(&format!("/tracks/{track}/sample.zip")));
    // Whole metres and seconds on an aggregate track: no decimal of a ground-truth value.
    let row = html
        .split(r#"id="data-fr1""#)
        .nth(1)
        .and_then(|r| r.split("</tr>").next())
        .unwrap_or("");
    for cell in row.split("<td>").skip(3).take(2) {
        let number = cell.split(' ').next().unwrap_or("");
        assert!(
            number.chars().all(|c| c.is_ascii_digit()),
            "whole units on an aggregate track: {cell}"
        );
    }
    // The track page links to it; an unknown track is a 404.
    assert!(
        app.get(&format!("/tracks/{track}"), None)
            .await
            .text()
            .contains(&format!("/tracks/{track}/data"))
    );
    assert_eq!(
        app.get("/tracks/none/data", None).await.status,
        StatusCode::NOT_FOUND
    );
}

#[tokio::test]
async fn the_discussion_link_and_each_announcements_own_page() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let set = app
        .json(
            "PATCH",
            "/api/v1/challenge",
            Some(&org),
            json!({"discussion_url": "https://forum.example.org/c/slam"}),
        )
        .await;
    assert_eq!(set.status, StatusCode::OK, "{}", set.text());
    assert_eq!(
        set.json()["discussion_url"],
        "https://forum.example.org/c/slam"
    );
    for bad in ["javascript:alert(1)", "mailto:", "forum"] {
        let r = app
            .json(
                "PATCH",
                "/api/v1/challenge",
                Some(&org),
                json!({"discussion_url": bad}),
            )
            .await;
        assert_eq!(
            r.status,
            StatusCode::UNPROCESSABLE_ENTITY,
            "{bad}: {}",
            r.text()
        );
    }
    assert_eq!(
        app.json(
            "PATCH",
            "/api/v1/challenge",
            Some(&org),
            json!({"discussion_url": "mailto:slam@example.org"})
        )
        .await
        .status,
        StatusCode::OK
    );
    for page in ["/", "/rules", "/evaluation", "/announcements"] {
        assert!(
            app.get(page, None)
                .await
                .text()
                .replace("&#x2f;", "/")
                .contains(r#"href="mailto:slam@example.org""#),
            "{page}"
        );
    }
    let posted = app
        .json(
            "POST",
            "/api/v1/announcements",
            Some(&org),
            json!({"title": "Deadline moved", "body": "To **Friday**."}),
        )
        .await;
    assert_eq!(posted.status, StatusCode::CREATED, "{}", posted.text());
    let id = posted.json()["id"].as_i64().expect("id");
    let page = app.get(&format!("/announcements/{id}"), None).await;
    assert_eq!(page.status, StatusCode::OK);
    assert!(page.text().contains("<strong>Friday</strong>"));
    assert!(
        app.get("/announcements", None)
            .await
            .text()
            .contains(&format!(r#"href="/announcements/{id}""#))
    );
    assert!(
        app.get("/announcements.atom", None)
            .await
            .text()
            .contains(&format!("/announcements/{id}"))
    );
    assert_eq!(
        app.get("/announcements/999999", None).await.status,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        app.get("/announcements/abc", None).await.status,
        StatusCode::NOT_FOUND
    );
    // A hidden track's announcement has no page for visitors.
    app.standard_track(&org, json!({"visibility": "hidden"}))
        .await;
    let hidden = app
        .json(
            "POST",
            "/api/v1/announcements",
            Some(&org),
            json!({"title": "Internal", "body": "x", "track": "t"}),
        )
        .await;
    let hid = hidden.json()["id"].as_i64().expect("id");
    assert_eq!(
        app.get(&format!("/announcements/{hid}"), None).await.status,
        StatusCode::NOT_FOUND
    );
}

#[tokio::test]
async fn statistics_count_people_submissions_failures_and_times() {
    let app = TestApp::new().await;
    let org = app.organiser().await;
    let track = app.standard_track(&org, json!({})).await;
    let (a, _) = app.team("alice", "Alpha").await;
    let (_b, _) = app.team("bob", "Beta").await;
    app.submit(&a, &track, &[("fr1", FR1_EST)], "one")
        .await
        .id();
    app.clock.advance(4_000);
    app.drain().await;
    let s = app.get("/api/v1/stats", Some(&org)).await;
    assert_eq!(s.status, StatusCode::OK, "{}", s.text());
    let s = s.json();
    assert_eq!(s["users"], 3, "two participants and the organiser: {s}");
    assert_eq!(s["teams"], 2);
    assert_eq!(s["submissions"], 1);
    assert_eq!(s["done"], 1);
    assert_eq!(s["failure_rate"], 0.0);
    assert_eq!(s["median_queue_wait_s"], 4.0, "{s}");
    assert_eq!(s["days"].as_array().map(Vec::len), Some(30));
    assert_eq!(s["days"][29]["submissions"], 1);
    assert_eq!(s["days"][29]["active_teams"], 1);
    let t = app
        .get(&format!("/api/v1/stats?track={track}"), Some(&org))
        .await
        .json();
    assert_eq!(t["track"], "t");
    assert_eq!(
        (t["users"].as_i64(), t["teams"].as_i64()),
        (Some(1), Some(1)),
        "who submitted to it"
    );
    assert_eq!(
        app.get("/api/v1/stats", Some(&a)).await.status,
        StatusCode::FORBIDDEN
    );
    let cookie = app.login_cookie("org", "organiser-password").await;
    let page = app.get_with_cookie("/admin/stats", &cookie).await;
    assert_eq!(page.status, StatusCode::OK);
    assert!(page.text().contains(r#"id="submissions-per-day""#));
}

#[tokio::test]
async fn the_markdown_preview_is_the_published_pages_sanitiser_for_organisers_only() {
    let app = TestApp::new().await;
    app.organiser().await;
    let cookie = app.login_cookie("org", "organiser-password").await;
    let body =
        "text=%2A%2Abold%2A%2A+%3Cscript%3Ealert(1)%3C%2Fscript%3E+%5Bx%5D(javascript%3Aalert(1))";
    let r = app
        .post_form("/admin/markdown-preview", Some(&cookie), body)
        .await;
    assert_eq!(r.status, StatusCode::OK, "{}", r.text());
    let html = r.text();
    assert!(html.contains("<strong>bold</strong>"), "{html}");
    assert!(
        !html.contains("<script") && !html.contains("javascript:"),
        "{html}"
    );
    assert_eq!(
        html,
        slamboard_server::markdown::render(
            "**bold** <script>alert(1)</script> [x](javascript:alert(1))"
        )
    );
    let (_, _) = app.team("alice", "Alpha").await;
    let team = app.login_cookie("alice", "a-long-password").await;
    assert_eq!(
        app.post_form("/admin/markdown-preview", Some(&team), "text=x")
            .await
            .status,
        StatusCode::FORBIDDEN
    );
}
