//! Browser tests in real headless Chromium (Debian's chromium and chromium-driver), against
//! the app on a random port. A failing test saves a screenshot of its page to
//! `tests/screenshots/`. The tests run one at a time (one browser on the 2-core machine).

mod webdriver;

use std::io::Write;
use std::sync::Arc;
use std::time::{Duration, Instant};

use slamboard_server::clock::SystemClock;
use slamboard_server::config::ServeConfig;
use slamboard_server::state::AppState;
use slamboard_tests::real_data;
use webdriver::{Browser, screenshot_path};

static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

struct App {
    base: String,
    state: AppState,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    _dir: tempfile::TempDir,
}

impl Drop for App {
    fn drop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
    }
}

async fn app(demo: bool) -> App {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut config = ServeConfig::for_data_dir(dir.path().to_path_buf());
    config.demo = demo;
    let state = AppState::open(config, Arc::new(SystemClock))
        .await
        .expect("state");
    slamboard_server::cli::create_organiser(&state, "org", "organiser-password".into())
        .await
        .expect("organiser");
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let base = format!(
        "http://localhost:{}",
        listener.local_addr().expect("addr").port()
    );
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let serving = state.clone();
    tokio::spawn(async move {
        let _ = slamboard_server::serve_state(serving, listener, async {
            let _ = rx.await;
        })
        .await;
    });
    let http = reqwest::Client::new();
    let started = Instant::now();
    while !http
        .get(format!("{base}/healthz"))
        .send()
        .await
        .is_ok_and(|r| r.status().is_success())
    {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "server did not start"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    App {
        base,
        state,
        stop: Some(tx),
        _dir: dir,
    }
}

/// A track `t` ("Test track", public) with the real fr1/xyz and fr2/desk ground truths.
async fn track_with_ground_truth(app: &App) {
    use slamboard_server::tracks::{NewSequence, TrackSettings, add_ground_truth, create_track};
    let t = create_track(
        &app.state,
        TrackSettings {
            slug: Some("t".into()),
            name: Some("Test track".into()),
            ..TrackSettings::default()
        },
    )
    .await
    .expect("track");
    for (slug, file) in [
        ("fr1", "freiburg1_xyz-groundtruth.txt"),
        ("fr2", "fr2_desk_groundtruth.txt"),
    ] {
        let upload = app
            .state
            .store
            .write_temp(
                std::fs::read(real_data(file)).expect("gt").as_slice(),
                u64::MAX,
            )
            .expect("temp");
        let new = NewSequence {
            slug: slug.into(),
            name: String::new(),
            category: "geometric".into(),
            description: String::new(),
            format: slamboard_evaluator::formats::Format::Auto,
            gt: slamboard_server::upload::IncomingFile {
                name: file.into(),
                upload,
            },
            times: None,
        };
        add_ground_truth(&app.state, &t, new)
            .await
            .expect("gt accepted");
    }
}

async fn run(
    name: &str,
    demo: bool,
    steps: impl AsyncFnOnce(&Browser, &App) -> Result<(), String>,
) {
    let _guard = ONE_AT_A_TIME.lock().await;
    let app = app(demo).await;
    let browser = Browser::start().await;
    let result = steps(&browser, &app).await;
    if let Err(e) = result {
        let path = screenshot_path(name);
        let saved = browser.screenshot(&path).await;
        let page = browser.url().await.unwrap_or_default();
        browser.quit().await;
        panic!(
            "{name}: {e}\n(page {page}; screenshot {}: {saved:?})",
            path.display()
        );
    }
    browser.quit().await;
}

fn ensure(cond: bool, msg: impl Into<String>) -> Result<(), String> {
    if cond { Ok(()) } else { Err(msg.into()) }
}

async fn register(b: &Browser, base: &str, user: &str, team: &str) -> Result<(), String> {
    b.goto(&format!("{base}/register")).await?;
    b.type_into("#username", user).await?;
    b.type_into("#password", "a-long-password").await?;
    b.type_into("#team", team).await?;
    b.click("form.form button[type=submit]").await?;
    b.wait_for_text("h1", &format!("Team {team}"), Duration::from_secs(10))
        .await
        .map(|_| ())
}

async fn login(b: &Browser, base: &str, user: &str, password: &str) -> Result<(), String> {
    b.goto(&format!("{base}/login")).await?;
    b.type_into("#username", user).await?;
    b.type_into("#password", password).await?;
    b.click("form.form button[type=submit]").await?;
    let started = Instant::now();
    while b.url().await?.ends_with("/login") {
        ensure(
            started.elapsed() < Duration::from_secs(10),
            "login did not leave the login page",
        )?;
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_api_docs_page_shows_every_operation_in_the_vendored_swagger_ui() {
    run("api-docs", false, async |b, app| {
        b.goto(&format!("{}/api/docs", app.base)).await?;
        let routes = slamboard_server::routes::catalog().len();
        let started = Instant::now();
        loop {
            let shown = b.find_all(".opblock").await?.len();
            if shown == routes {
                break;
            }
            ensure(
                started.elapsed() < Duration::from_secs(20),
                format!("Swagger UI shows {shown} of the {routes} operations"),
            )?;
            tokio::time::sleep(Duration::from_millis(250)).await;
        }
        let title = b.text_of(".swagger-ui .info .title").await?;
        ensure(
            title.contains("slamboard API"),
            format!("the document's title: {title}"),
        )?;
        // A schema from the document is rendered (the models section lists them).
        ensure(
            b.find_all(".swagger-ui .models").await?.len() == 1,
            "the schemas (models) are listed",
        )
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_demo_shows_ranked_rows_and_both_curve_figures() {
    run("demo", true, async |b, app| {
        // The demo is evaluated in the background; wait for every baseline to be ranked.
        let started = Instant::now();
        loop {
            b.goto(&format!("{}/tracks/lidar", app.base)).await?;
            if b.find_all("#leaderboard tbody tr").await?.len() == 5 {
                break;
            }
            ensure(
                started.elapsed() < Duration::from_secs(60),
                "the demo's 5 baselines were not ranked within 60 s",
            )?;
            tokio::time::sleep(Duration::from_millis(500)).await;
        }
        let first = b.text_of("#leaderboard tbody tr").await?;
        ensure(
            first.split_whitespace().next() == Some("1") && first.contains("SuperOdom"),
            format!("the best baseline ranks first: {first}"),
        )?;
        let last = b.text_of("#leaderboard tbody tr:last-child").await?;
        ensure(
            last.contains("HalfSLAM*"),
            format!("the incomplete baseline is marked with *: {last}"),
        )?;
        ensure(
            b.find_all("#leaderboard th.group").await?.len() == 3,
            "sequences are grouped under their 3 categories",
        )?;
        for fig in ["#f1-position", "#f1-rotation"] {
            let curves = b.find_all(&format!("{fig} polyline.curve")).await?.len();
            ensure(
                curves == 5,
                format!("{fig} draws the 5 top entries, found {curves}"),
            )?;
        }
        // The metric switch re-orders by robustness.
        b.click("nav.switch a[href='?metric=r_p']").await?;
        b.wait_for_text(
            "#leaderboard caption",
            "per sequence",
            Duration::from_secs(5),
        )
        .await?;
        ensure(
            b.url().await?.ends_with("metric=r_p"),
            "the switch shows R_p",
        )?;
        // Sorting by a column (the script) puts the worst ATE rank first when clicked twice.
        b.goto(&format!("{}/tracks/lidar", app.base)).await?;
        b.click("th[data-col='0']").await?;
        b.click("th[data-col='0']").await?;
        let top = b.text_of("#leaderboard tbody tr").await?;
        ensure(
            top.split_whitespace().next() == Some("5"),
            format!("descending sort by rank: {top}"),
        )?;
        b.goto(&app.base).await?;
        let home = b.text_of("main").await?;
        ensure(
            home.contains("LiDAR-inertial")
                && home.contains("Visual-inertial")
                && home.contains("Multi-modal fusion"),
            "home lists the 3 tracks",
        )?;
        ensure(
            home.contains("No deadline"),
            "deadlines (or their absence) are shown",
        )
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_new_team_registers_uploads_a_zip_and_sees_its_row_ranked() {
    run("register_and_submit", false, async |b, app| {
        track_with_ground_truth(app).await;
        register(b, &app.base, "alice", "Alpha").await?;
        let invite = b.text_of("#invite").await?;
        ensure(
            invite.starts_with("inv_"),
            "the team page shows the invitation code",
        )?;
        b.click("form[action='/team/tokens'] button").await?;
        let token = b
            .wait_for_text("#new-token", "slb_", Duration::from_secs(10))
            .await?;
        ensure(token.starts_with("slb_"), "a new API token is shown once")?;
        let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
        let zip_path = dir.path().join("results.zip");
        let mut zip =
            zip::ZipWriter::new(std::fs::File::create(&zip_path).map_err(|e| e.to_string())?);
        for (name, file) in [
            ("fr1.txt", "freiburg1_xyz-rgbdslam.txt"),
            ("fr2.txt", "fr2_desk_ORB.txt"),
        ] {
            zip.start_file(name, zip::write::SimpleFileOptions::default())
                .map_err(|e| e.to_string())?;
            zip.write_all(&std::fs::read(real_data(file)).map_err(|e| e.to_string())?)
                .map_err(|e| e.to_string())?;
        }
        zip.finish().map_err(|e| e.to_string())?;
        b.goto(&format!("{}/tracks/t/submit", app.base)).await?;
        ensure(
            b.text_of("#quota")
                .await?
                .contains("Submissions left today (UTC): 5."),
            "the quota is shown",
        )?;
        b.type_into("#file", &zip_path.display().to_string())
            .await?;
        b.type_into("#method", "Browser-SLAM").await?;
        b.type_into("#sensors", "RGB-D camera").await?;
        b.click("#submit-button").await?;
        let status = b
            .wait_for_text("#status", "done", Duration::from_secs(60))
            .await?;
        ensure(status == "done", format!("status: {status}"))?;
        let results = b.text_of("#results").await?;
        ensure(
            results.contains("fr1") && results.contains("0.013"),
            format!("fr1's ATE (evo: 0.013470) is shown: {results}"),
        )?;
        ensure(
            b.find_all("#f1-position polyline.curve").await?.len() == 1,
            "the submission's F1 curves are drawn",
        )?;
        b.goto(&format!("{}/tracks/t", app.base)).await?;
        let row = b.text_of("#leaderboard tbody tr").await?;
        ensure(
            row.split_whitespace().next() == Some("1")
                && row.contains("Browser-SLAM")
                && row.contains("Alpha"),
            format!("ranked row: {row}"),
        )
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bad_file_shows_the_error_with_its_line_and_keeps_the_form() {
    run("bad_file", false, async |b, app| {
        track_with_ground_truth(app).await;
        register(b, &app.base, "bob", "Beta").await?;
        let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
        let bad = dir.path().join("fr1.txt");
        std::fs::write(
            &bad,
            "1305031102.1 0 0 0 0 0 0 1\n1305031102.2 0 0 0 0 0 0 1\n1305031102.3 0 0 0 0 0 1\n",
        )
        .map_err(|e| e.to_string())?;
        b.goto(&format!("{}/tracks/t/submit", app.base)).await?;
        b.type_into("#file", &bad.display().to_string()).await?;
        b.type_into("#method", "Typed-Method").await?;
        b.click("#submit-button").await?;
        let error = b
            .wait_for_text("#upload-error", "fr1.txt:3:", Duration::from_secs(10))
            .await?;
        ensure(
            error.contains("expected 8 fields"),
            format!("the message says what is wrong: {error}"),
        )?;
        ensure(
            b.value_of("#method").await? == "Typed-Method",
            "the form keeps what was typed",
        )?;
        b.goto(&format!("{}/submissions", app.base)).await?;
        ensure(
            b.text_of("main").await?.contains("None yet"),
            "nothing was stored",
        )
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_organiser_creates_a_track_uploads_ground_truth_and_sees_it_public() {
    run("organiser", false, async |b, app| {
        login(b, &app.base, "org", "organiser-password").await?;
        b.goto(&format!("{}/admin", app.base)).await?;
        b.type_into("#slug", "caves").await?;
        b.type_into("#name", "Cave track").await?;
        b.type_into("#modality", "lidar").await?;
        b.click("#visibility option[value='public']").await?;
        b.click("#create-track").await?;
        b.wait_for_text("h1", "Cave track", Duration::from_secs(10))
            .await?;
        // A bad ground truth is refused with its line.
        let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
        let bad = dir.path().join("bad_gt.txt");
        std::fs::write(&bad, "0 0 0 0 0 0 0 1\n1 0 0 nan 0 0 0 1\n").map_err(|e| e.to_string())?;
        b.type_into("#seq-slug", "cave-1").await?;
        b.type_into("#seq-file", &bad.display().to_string()).await?;
        b.click("#upload-gt").await?;
        b.wait_for_text(
            "#sequence-error",
            "bad_gt.txt:2: field 4 (tz) is not finite",
            Duration::from_secs(10),
        )
        .await?;
        ensure(
            b.value_of("#seq-slug").await? == "cave-1",
            "the refused form keeps what was typed",
        )?;
        b.type_into("#seq-category", "geometric").await?;
        let gt = real_data("fr2_desk_groundtruth.txt")
            .canonicalize()
            .map_err(|e| e.to_string())?;
        b.type_into("#seq-file", &gt.display().to_string()).await?;
        b.click("#upload-gt").await?;
        let table = b
            .wait_for_text("#sequences", "cave-1", Duration::from_secs(20))
            .await?;
        ensure(
            table.contains("20957"),
            format!("the GT's pose count is shown: {table}"),
        )?;
        b.goto(&format!("{}/tracks/caves", app.base)).await?;
        ensure(
            b.text_of("h1").await? == "Cave track",
            "the public page shows the new track",
        )?;
        ensure(
            b.find_all("#no-entries").await?.len() == 1,
            "with no entries yet",
        )?;
        b.goto(&app.base).await?;
        ensure(
            b.text_of("main").await?.contains("Cave track"),
            "the home page lists it",
        )
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn another_team_s_submission_url_is_a_404_page() {
    run("other_team_404", false, async |b, app| {
        track_with_ground_truth(app).await;
        // Team Alpha submits through the API.
        let http = reqwest::Client::new();
        let base = &app.base;
        http.post(format!("{base}/api/v1/register"))
            .json(&serde_json::json!({"username": "alice", "password": "a-long-password", "team": "Alpha"}))
            .send()
            .await
            .map_err(|e| e.to_string())?;
        let token: serde_json::Value = http
            .post(format!("{base}/api/v1/tokens"))
            .json(&serde_json::json!({"username": "alice", "password": "a-long-password"}))
            .send()
            .await
            .map_err(|e| e.to_string())?
            .json()
            .await
            .map_err(|e| e.to_string())?;
        let form = reqwest::multipart::Form::new()
            .part("file", reqwest::multipart::Part::bytes(std::fs::read(real_data("freiburg1_xyz-rgbdslam.txt")).map_err(|e| e.to_string())?).file_name("fr1.txt"));
        let sub: serde_json::Value = http
            .post(format!("{base}/api/v1/tracks/t/submissions"))
            .bearer_auth(token["token"].as_str().unwrap_or_default())
            .multipart(form)
            .send()
            .await
            .map_err(|e| e.to_string())?
            .json()
            .await
            .map_err(|e| e.to_string())?;
        let id = sub["id"].as_str().ok_or("no id")?.to_owned();
        // Team Beta, in the browser, tries its URL.
        register(b, base, "bob", "Beta").await?;
        b.goto(&format!("{base}/submissions/{id}")).await?;
        ensure(b.title().await?.starts_with("404"), "the page title says 404")?;
        ensure(b.text_of("h1").await? == "404 · Not found", "another team's submission is a 404 page")?;
        b.goto(&format!("{base}/admin")).await?;
        ensure(b.text_of("h1").await? == "403 · Not allowed", "organiser pages are 403 for a team member")
    })
    .await;
}

/// Whether the page at `path` fits a phone's width: nothing wider than the viewport (wide
/// tables scroll inside their own box). With `SLAMBOARD_SCREENSHOTS=1` the page is also saved
/// to `docs/screenshots/phone-NAME.png`.
async fn fits_a_phone(b: &Browser, base: &str, path: &str, name: &str) -> Result<(), String> {
    b.goto(&format!("{base}{path}")).await?;
    let viewport = b
        .number("return document.documentElement.clientWidth;")
        .await?;
    let page = b
        .number("return Math.max(document.documentElement.scrollWidth, document.body.scrollWidth);")
        .await?;
    if std::env::var_os("SLAMBOARD_SCREENSHOTS").is_some() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/screenshots");
        b.screenshot(&dir.join(format!("phone-{name}.png"))).await?;
    }
    ensure(
        page <= viewport,
        format!("{path} is {page} px wide on a {viewport} px phone"),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_page_fits_a_phone_and_wide_tables_scroll_in_their_own_box() {
    run("phone", true, async |b, app| {
        track_with_ground_truth(app).await;
        b.set_size(390, 844).await?;
        let base = &app.base;
        for (path, name) in [("/", "home"), ("/tracks/lidar", "leaderboard"), ("/tracks/t", "track"), ("/login", "login"), ("/register", "register")] {
            fits_a_phone(b, base, path, name).await?;
        }
        ensure(b.number("return window.innerWidth;").await? <= 400.0, "the viewport is a phone's")?;
        // A team with a scored submission.
        register(b, base, "phone-user", "Pocket").await?;
        b.click("form[action='/team/tokens'] button").await?;
        b.wait_for_text("#new-token", "slb_", Duration::from_secs(10)).await?;
        fits_a_phone(b, base, "/team", "team").await?;
        b.goto(&format!("{base}/tracks/t/submit")).await?;
        fits_a_phone(b, base, "/tracks/t/submit", "submit").await?;
        let est = real_data("freiburg1_xyz-rgbdslam.txt");
        let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
        let file = dir.path().join("fr1.txt");
        std::fs::copy(&est, &file).map_err(|e| e.to_string())?;
        b.type_into("#file", &file.display().to_string()).await?;
        b.type_into("#method", "A-method-with-a-rather-long-name-that-must-wrap-on-phones").await?;
        b.click("#submit-button").await?;
        b.wait_for_text("#status", "done", Duration::from_secs(60)).await?;
        let submission = b.url().await?;
        let path = submission.trim_start_matches(base.as_str()).to_owned();
        fits_a_phone(b, base, &path, "submission").await?;
        fits_a_phone(b, base, "/submissions", "submissions").await?;
        fits_a_phone(b, base, "/no-such-page", "not-found").await?;
        // The organiser's pages.
        login(b, base, "org", "organiser-password").await?;
        fits_a_phone(b, base, "/admin", "admin").await?;
        fits_a_phone(b, base, "/admin/tracks/t", "admin-track").await?;
        // A wide table (the demo leaderboard's sequence columns) scrolls inside its box,
        // which says so.
        b.goto(&format!("{base}/tracks/lidar")).await?;
        let inner = b
            .number("const w = document.querySelector('#leaderboard').closest('.table-wrap'); return w.scrollWidth - w.clientWidth;")
            .await?;
        let hint = b
            .number("const w = document.querySelector('#leaderboard').closest('.table-wrap'); return getComputedStyle(w, '::before').content.length;")
            .await?;
        ensure(
            inner > 0.0 && hint > 2.0,
            format!("the leaderboard scrolls in its box ({inner} px more) with a hint"),
        )
    })
    .await;
}
