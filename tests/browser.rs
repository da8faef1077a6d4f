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
    let http = slamboard_server::outbound::client();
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
    track_with_settings(app, slamboard_server::tracks::TrackSettings::default()).await;
}

/// [`track_with_ground_truth`], with `settings` for everything but its slug and name.
async fn track_with_settings(app: &App, settings: slamboard_server::tracks::TrackSettings) {
    use slamboard_server::tracks::{NewSequence, TrackSettings, add_ground_truth, create_track};
    let t = create_track(
        &app.state,
        &slamboard_server::audit::Actor::command_line("test"),
        TrackSettings {
            slug: Some("t".into()),
            name: Some("Test track".into()),
            ..settings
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
            split: slamboard_server::domain::Split::Public,
        };
        add_ground_truth(
            &app.state,
            &slamboard_server::audit::Actor::command_line("test"),
            &t,
            new,
        )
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
    let heading = if team.starts_with("Team ") {
        team.to_owned()
    } else {
        format!("Team {team}")
    };
    b.wait_for_text("h1", &heading, Duration::from_secs(10))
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
        // The table comes sorted by rank (marked); a click on the rank reverses it.
        b.goto(&format!("{}/tracks/lidar", app.base)).await?;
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
        // A visitor finds how to take part, the sequences' names and lengths in the page, the
        // API reference and where the command-line client comes from.
        b.goto(&format!("{}/tracks/lidar", app.base)).await?;
        let take = b.text_of("#take-part").await?;
        ensure(
            take.contains("register") && take.contains("command-line client"),
            format!("take part: {take}"),
        )?;
        ensure(
            b.find_all("#take-part a[href='/register']").await?.len() == 1,
            "a register link",
        )?;
        let seqs = b.text_of("#sequences-table").await?;
        ensure(
            seqs.contains("long-corridor") && seqs.contains("Length (m)"),
            format!("sequences listed: {seqs}"),
        )?;
        ensure(
            b.find_all("footer a[href='/api/docs']").await?.len() == 1,
            "the API reference is linked from every page",
        )?;
        b.click("footer a[href='/evaluation#tools']").await?;
        let tools = b
            .wait_for_text("#tools", "cargo install", Duration::from_secs(10))
            .await?;
        ensure(
            tools.contains("slamboard submit --server http://localhost:"),
            format!("the client's command names this site: {tools}"),
        )?;
        b.goto(&app.base).await?;
        // The cards' deadline is the timeline's "Final submissions".
        let closes = b.text_of(".card .deadline").await?;
        let final_at = b.text_of("ol.timeline li:nth-child(3) .when").await?;
        let day = final_at.split(' ').next().unwrap_or_default().to_owned();
        ensure(
            b.text_of("ol.timeline li:nth-child(3)")
                .await?
                .contains("Final submissions")
                && closes.starts_with("Closes ")
                && !day.is_empty()
                && closes.contains(&day),
            format!("the tracks close when the timeline says: {closes} / {final_at}"),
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
        b.type_into("#sensors_other", "RGB-D camera").await?;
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
async fn a_team_edits_and_withdraws_its_entry_and_an_organiser_reads_stats_team_and_preview() {
    run("self_service", false, async |b, app| {
        track_with_ground_truth(app).await;
        let base = &app.base;
        register(b, base, "alice", "Alpha").await?;
        let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
        let est = dir.path().join("fr1.txt");
        std::fs::copy(real_data("freiburg1_xyz-rgbdslam.txt"), &est).map_err(|e| e.to_string())?;
        b.goto(&format!("{base}/tracks/t/submit")).await?;
        b.type_into("#file", &est.display().to_string()).await?;
        b.type_into("#method", "First-Name").await?;
        b.click("#submit-button").await?;
        b.wait_for_text("#status", "done", Duration::from_secs(60)).await?;
        let page = b.url().await?;
        // A refused edit: the reason at the top and in the form, what was typed kept.
        b.click("#edit summary").await?;
        b.number("document.querySelector('#edit-method').value = 'Typed-Name'; document.querySelector('#edit-paper_url').type = 'text'; document.querySelector('#edit-paper_url').value = 'ftp://x'; return 1;").await?;
        b.click_and_load("#save-edit").await?;
        ensure(b.text_of("#page-error").await?.contains("paper_url"), "the reason is said")?;
        ensure(b.value_of("#edit-method").await? == "Typed-Name", "what was typed is kept")?;
        let mut problems = check_refused(b, "#page-error", "refused edit").await?;
        // The edit saved: the page, the table and the history say so.
        b.number("document.querySelector('#edit-paper_url').value = 'https://arxiv.org/abs/2401.1'; return 1;").await?;
        b.click_and_load("#save-edit").await?;
        ensure(b.text_of("#notice").await?.starts_with("Saved"), "saved")?;
        ensure(b.text_of("h1").await?.starts_with("Typed-Name"), "the new name")?;
        let history = b.text_of("#edits").await?;
        ensure(history.contains("alice") && history.contains("method"), format!("history: {history}"))?;
        problems.extend(check_page(b, "the edited submission").await?);
        // Withdrawn: no row; back: the row again.
        b.click("#withdraw summary").await?;
        b.click_and_load("#withdraw button.danger").await?;
        b.goto(&format!("{base}/tracks/t")).await?;
        ensure(b.find_all("#leaderboard tbody tr").await?.is_empty(), "withdrawn: no row")?;
        b.goto(&page).await?;
        b.click_and_load("#restore").await?;
        b.goto(&format!("{base}/tracks/t")).await?;
        let row = b.text_of("#leaderboard tbody tr").await?;
        ensure(row.contains("Typed-Name"), format!("the table shows the new text: {row}"))?;
        // The download of the team's own files answers a zip to the browser's session.
        b.goto(&page).await?;
        let zip = b.strings_async("const done = arguments[arguments.length - 1]; fetch(document.querySelector('#download-files').href).then(r => done(JSON.stringify([String(r.status), r.headers.get('content-type') || '']))).catch(e => done(JSON.stringify(['failed', String(e)])));").await?;
        ensure(zip == ["200", "application/zip"], format!("the download answers {zip:?}"))?;
        // The data page, reached from the track page.
        b.goto(&format!("{base}/tracks/t")).await?;
        b.click_and_load("#data-link").await?;
        ensure(b.text_of("#data-sequences").await?.contains("fr1.txt"), "the expected file")?;
        problems.extend(check_page(b, "the data page").await?);
        // The organiser: statistics, the team's page, a picker and the live preview.
        b.click_and_load("form[action='/logout'] button").await?;
        login(b, base, "org", "organiser-password").await?;
        b.goto(&format!("{base}/admin")).await?;
        b.click_and_load("#stats-link").await?;
        ensure(b.text_of("#stat-submissions").await?.starts_with("1 "), "one submission")?;
        problems.extend(check_page(b, "the statistics").await?);
        b.goto(&format!("{base}/admin/people")).await?;
        b.click_and_load("#teams a").await?;
        ensure(b.text_of("#team-members").await?.contains("alice"), "the members")?;
        ensure(b.text_of("#team-submissions").await?.contains("Typed-Name"), "its submissions")?;
        problems.extend(check_page(b, "the team's page").await?);
        b.goto(&format!("{base}/admin/tracks/t")).await?;
        let kind = b.strings("return JSON.stringify([document.querySelector('#closes_at').type]);").await?;
        ensure(kind == ["datetime-local"], format!("a picker: {kind:?}"))?;
        b.type_into("#overview", "A **bold** start").await?;
        let preview = b.wait_for_text("#overview-preview strong", "bold", Duration::from_secs(10)).await?;
        ensure(preview == "bold", "the preview renders the Markdown")?;
        problems.extend(check_page(b, "the track settings with a preview").await?);
        ensure(problems.is_empty(), problems.join("\n"))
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
        // The message links to the book's table of file errors, which has this one.
        b.click_and_load("#formats-help").await?;
        let table = b
            .wait_for_text("#errors-a-file-can-get", "Errors a file can get", Duration::from_secs(10))
            .await?;
        ensure(!table.is_empty(), "the anchor")?;
        let seen = b.number("const r = document.querySelector('#errors-a-file-can-get').getBoundingClientRect(); return r.top > -4 && r.bottom < window.innerHeight / 2 ? 1 : 0;").await?;
        ensure(seen == 1.0, "the book opens at the errors' heading")?;
        ensure(
            b.text_of("#book-chapter").await?.contains("expected 8 fields (timestamp tx ty tz qx qy qz qw)"),
            "the chapter lists the message the upload got",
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
async fn the_book_is_served_from_the_binary_and_reads_at_every_width() {
    run("book", false, async |b, app| {
        b.goto(&app.base).await?;
        b.click_and_load("footer a[href='/book']").await?;
        ensure(b.text_of("h1").await? == "slamboard", "the book's first chapter")?;
        let mut problems = check_page(b, "the book's introduction").await?;
        // Its contents list every chapter; the widest table and the pictures hold too.
        let chapters = b.find_all("#book-contents li a").await?.len();
        ensure(chapters >= 35, format!("{chapters} chapters in the contents"))?;
        for (path, what) in [
            ("/book/reference/configuration.html", "the configuration reference"),
            ("/book/organisers/walkthrough.html", "the organisers' walkthrough"),
        ] {
            b.goto(&format!("{}{path}", app.base)).await?;
            problems.extend(check_page(b, what).await?);
        }
        let broken = b
            .number("return Array.from(document.querySelectorAll('#book-chapter img')).filter((i) => !i.complete || i.naturalWidth === 0).length;")
            .await?;
        let shown = b.find_all("#book-chapter img").await?.len();
        ensure(shown >= 3 && broken == 0.0, format!("{broken} of {shown} pictures did not load"))?;
        ensure(problems.is_empty(), problems.join("\n"))?;
        // The pager walks on, and a chapter that does not exist is the site's 404.
        b.click_and_load("a[rel='next']").await?;
        ensure(
            b.text_of("h1").await? == "The challenge's texts, rules and announcements",
            "the next chapter",
        )?;
        b.goto(&format!("{}/book/none.html", app.base)).await?;
        ensure(b.text_of("main").await?.contains("no such chapter"), "a 404 page")
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_organiser_creates_a_track_uploads_ground_truth_and_sees_it_public() {
    run("organiser", false, async |b, app| {
        login(b, &app.base, "org", "organiser-password").await?;
        b.goto(&format!("{}/admin", app.base)).await?;
        keep_screenshot(b, "admin").await?;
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
        // The page opens at its top, where it says what failed.
        let top = b.text_of("#page-error").await?;
        ensure(top.contains("bad_gt.txt:2"), format!("the top of the page says it: {top}"))?;
        let refused = check_refused(b, "#page-error", "organiser, refused ground truth").await?;
        ensure(refused.is_empty(), refused.join("\n"))?;
        keep_screenshot(b, "admin-refused-ground-truth").await?;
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
        b.number("document.querySelector('#sequences').scrollIntoView(); return 1;")
            .await?;
        keep_screenshot(b, "admin-track").await?;
        // A refused replacement: the track's page with the reason at its top and in the
        // sequence's opened form, not an error page.
        b.click("#new-gt-cave-1 summary").await?;
        b.type_into("#gt-cave-1", &bad.display().to_string()).await?;
        b.click("#new-gt-cave-1 button.danger").await?;
        b.wait_for_text("#page-error", "bad_gt.txt:2", Duration::from_secs(10)).await?;
        ensure(b.text_of("#gt-error").await?.contains("bad_gt.txt:2"), "the reason in the form too")?;
        let refused = check_refused(b, "#page-error", "organiser, refused replacement").await?;
        ensure(refused.is_empty(), refused.join("\n"))?;
        // The page's "download all submissions" works with the browser's session.
        let zip = b.strings_async("const done = arguments[arguments.length - 1]; fetch(document.querySelector('#download-all').href).then(r => done(JSON.stringify([String(r.status), r.headers.get('content-type') || '']))).catch(e => done(JSON.stringify(['failed', String(e)])));").await?;
        ensure(zip == ["200", "application/zip"], format!("the download answers {zip:?}"))?;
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
        let http = slamboard_server::outbound::client();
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

/// Waits (up to 60 s) until the demo's LiDAR table has its five rows, and leaves it open.
async fn demo_ranked(b: &Browser, base: &str) -> Result<(), String> {
    let started = Instant::now();
    loop {
        b.goto(&format!("{base}/tracks/lidar")).await?;
        if b.find_all("#leaderboard tbody tr").await?.len() == 5 {
            return Ok(());
        }
        ensure(
            started.elapsed() < Duration::from_secs(60),
            "the demo was not ranked within 60 s",
        )?;
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
}

/// Saves the page as `target/book-screenshots/NAME.png` on every run: CI builds the book with
/// these in place of the committed pictures, so a picture the book shows that no test makes
/// any more is a broken link there. With `SLAMBOARD_SCREENSHOTS=1` it also replaces the
/// committed `docs/src/screenshots/NAME.png` (the README's, and the book the server compiles
/// in).
async fn keep_screenshot(b: &Browser, name: &str) -> Result<(), String> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let fresh = root.join("target/book-screenshots");
    std::fs::create_dir_all(&fresh).map_err(|e| e.to_string())?;
    b.screenshot(&fresh.join(format!("{name}.png"))).await?;
    if std::env::var_os("SLAMBOARD_SCREENSHOTS").is_some() {
        b.screenshot(
            &root
                .join("docs/src/screenshots")
                .join(format!("{name}.png")),
        )
        .await?;
    }
    Ok(())
}

/// Whether the page at `path` fits a phone's width: nothing wider than the viewport (wide
/// tables scroll inside their own box). The page is also kept as `phone-NAME.png`
/// ([`keep_screenshot`]).
async fn fits_a_phone(b: &Browser, base: &str, path: &str, name: &str) -> Result<(), String> {
    b.goto(&format!("{base}{path}")).await?;
    let viewport = b
        .number("return document.documentElement.clientWidth;")
        .await?;
    let page = b
        .number("return Math.max(document.documentElement.scrollWidth, document.body.scrollWidth);")
        .await?;
    keep_screenshot(b, &format!("phone-{name}")).await?;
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

/// The F1 figures' text size in CSS px as drawn (13 view-box units scaled to the figure).
const F1_TEXT_PX: &str = "const s = document.querySelector('#f1-position'); return s.getBoundingClientRect().width / 520 * 13;";

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_leaderboard_marks_the_best_sorts_best_first_and_links_entry_pages_and_exports() {
    run("leaderboard_details", true, async |b, app| {
        let base = &app.base;
        demo_ranked(b, base).await?;
        keep_screenshot(b, "leaderboard").await?;
        // At 1280 px the whole table fits its column: nothing is cut or scrolls.
        let over = b.number("const w = document.querySelector('#leaderboard').closest('.table-wrap'); return w.scrollWidth - w.clientWidth;").await?;
        ensure(over <= 0.0, format!("the leaderboard is {over} px wider than its column at 1280 px"))?;
        // Every sequence column and the average have their best value in bold.
        let columns = b.find_all("#leaderboard thead tr:nth-child(2) th").await?.len();
        let bold = b.number("return new Set(Array.from(document.querySelectorAll('#leaderboard td.best strong')).map(s => s.closest('td').cellIndex)).size;").await?;
        ensure(bold as usize == columns + 1, format!("{bold} columns with a bold best value, {columns} sequences"))?;
        let weight = b.number("return parseInt(getComputedStyle(document.querySelector('#leaderboard td.best strong')).fontWeight);").await?;
        ensure(weight >= 700.0, format!("bold is bold: {weight}"))?;
        let caption = b.text_of("#leaderboard caption").await?;
        let averaging = b.text_of("#averaging").await?;
        ensure(
            caption.contains("lower is better") && averaging.contains("counts that sequence as 0 in Rp and Rr and leaves it out of the ATE average"),
            format!("the table explains its order and the averaging: {caption} / {averaging}"),
        )?;
        ensure(b.text_of("#last-updated").await?.starts_with("Last updated 20"), "last updated")?;
        let first = b.text_of("#leaderboard tbody tr td.submitted").await?;
        ensure(
            first.starts_with("20") && first.len() >= 10 && first.contains("1 entry"),
            format!("date and entry count: {first}"),
        )?;
        // Sorting an ATE column puts the lowest first on the first click, with its arrow.
        b.click("#leaderboard thead tr:nth-child(2) th[data-col='3']").await?;
        let sorted = b.number("const v = Array.from(document.querySelectorAll('#leaderboard tbody tr')).map(r => parseFloat(r.cells[3].dataset.value)).filter(x => !isNaN(x)); return v.every((x, i) => i == 0 || v[i - 1] <= x) ? 1 : 0;").await?;
        ensure(sorted == 1.0, "lowest ATE first")?;
        let arrow = b.number("return getComputedStyle(document.querySelector('#leaderboard th[aria-sort=ascending]'), '::after').content.includes('▲') ? 1 : 0;").await?;
        ensure(arrow == 1.0, "the sorted column shows its arrow")?;
        // On the R_p view the highest comes first.
        b.goto(&format!("{base}/tracks/lidar?metric=r_p")).await?;
        b.click("#leaderboard thead tr:nth-child(2) th[data-col='2']").await?;
        let desc = b.number("const v = Array.from(document.querySelectorAll('#leaderboard tbody tr')).map(r => parseFloat(r.cells[2].dataset.value)).filter(x => !isNaN(x)); return v.every((x, i) => i == 0 || v[i - 1] >= x) ? 1 : 0;").await?;
        ensure(desc == 1.0, "highest R_p first")?;
        // The exports are dated attachments named after the track.
        b.goto(&format!("{base}/tracks/lidar")).await?;
        let http = slamboard_server::outbound::client();
        for (text, ext) in [("CSV", "csv"), ("JSON", "json"), ("LaTeX", "tex")] {
            let link = b.find(&format!("nav.switch a[href*='leaderboard']:nth-of-type({})", match ext { "csv" => 4, "json" => 5, _ => 6 })).await?;
            let label = link.text().await.map_err(|e| e.to_string())?;
            ensure(label == text, format!("the {ext} link: {label}"))?;
            let href = link.prop("href").await.map_err(|e| e.to_string())?.unwrap_or_default();
            let r = http.get(&href).send().await.map_err(|e| e.to_string())?;
            let disposition = r.headers().get("content-disposition").and_then(|v| v.to_str().ok()).unwrap_or("").to_owned();
            ensure(
                disposition.starts_with("attachment; filename=\"lidar-leaderboard-20") && disposition.ends_with(&format!(".{ext}\"")),
                format!("{href}: {disposition}"),
            )?;
            let body = r.text().await.map_err(|e| e.to_string())?;
            ensure(body.contains("SuperOdom"), format!("{ext} holds the rows"))?;
            if ext == "tex" {
                ensure(body.contains(r"\multicolumn{2}{c|}{geometric}") && body.contains(r"\textbf{"), format!("category row and bold best: {body}"))?;
            }
        }
        // The row's entry page.
        b.click("#leaderboard tbody tr:first-child summary").await?;
        b.click("#leaderboard tbody tr:first-child a.entry-link").await?;
        b.wait_for_text("h1", "SuperOdom", Duration::from_secs(10)).await?;
        ensure(b.text_of("#entry-rank").await?.starts_with("Rank 1"), "the entry page gives the rank")?;
        let table = b.text_of("#entry-sequences").await?;
        ensure(table.contains("long-corridor") && table.contains("geometric"), format!("per-sequence numbers: {table}"))?;
        ensure(b.text_of("#method").await?.contains("LiDAR-visual-inertial"), "Table-2 metadata")?;
        ensure(b.find_all("#f1-position g.series").await?.len() == 1, "its F1 curves")?;
        keep_screenshot(b, "entry").await?;
        let entry = b.url().await?;
        // On a phone: the F1 figures' text stays at least 11 px and the method column readable.
        b.set_size(390, 844).await?;
        b.goto(&format!("{base}/tracks/lidar")).await?;
        let px = b.number(F1_TEXT_PX).await?;
        ensure(px >= 11.0, format!("F1 figure text is {px:.1} px on a phone"))?;
        let method = b.number("return document.querySelector('#leaderboard td.method').getBoundingClientRect().width;").await?;
        ensure(method >= 140.0, format!("the method column is {method} px wide"))?;
        let sticky = b.number("return getComputedStyle(document.querySelector('#leaderboard td.method')).position == 'sticky' ? 1 : 0;").await?;
        ensure(sticky == 1.0, "the method column stays in view while the table scrolls")?;
        fits_a_phone(b, base, "/tracks/lidar", "leaderboard").await?;
        fits_a_phone(b, base, entry.trim_start_matches(base.as_str()), "entry").await
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_visitor_ticks_two_entries_compares_them_and_follows_the_leader_s_progress() {
    run("compare", true, async |b, app| {
        let base = &app.base;
        demo_ranked(b, base).await?;
        let sequences = b.find_all("#leaderboard thead tr:nth-child(2) th").await?.len();
        // The leader's progress, with its points as a table behind a disclosure.
        ensure(b.find_all("#progress-leader path.step").await?.len() == 1, "the leader's progress line")?;
        let points = b.find_all("#progress-table tbody tr").await?.len();
        ensure(points >= 1, "the progress table has the leader's changes")?;
        // (The table is folded: its text as the page holds it.)
        let last_change = b
            .strings("return JSON.stringify([document.querySelector('#progress-table tbody tr:last-child').textContent]);")
            .await?
            .concat();
        let leader = b.text_of("#leaderboard tbody tr:first-child td.method summary").await?;
        ensure(
            leader.split_whitespace().next().is_some_and(|m| last_change.contains(m)),
            format!("the last change of leader is the table's first row: {last_change} / {leader}"),
        )?;
        // Tick the first and the third rows, then compare.
        let ids = b.strings("return JSON.stringify([1, 3].map(i => document.querySelector(`#leaderboard tbody tr:nth-child(${i})`).dataset.submission));").await?;
        b.click("#leaderboard tbody tr:nth-child(1) input[name=entries]").await?;
        b.click("#leaderboard tbody tr:nth-child(3) input[name=entries]").await?;
        b.click_and_load("#compare button").await?;
        b.wait_for_text("h1", "Compare 2 entries", Duration::from_secs(10)).await?;
        let url = b.url().await?;
        ensure(ids.iter().all(|id| url.contains(id.as_str())), format!("the URL names both entries: {url}"))?;
        keep_screenshot(b, "compare").await?;
        let entries = b.strings("return JSON.stringify(Array.from(document.querySelectorAll('#compare-entries tbody tr')).map(r => r.dataset.submission));").await?;
        ensure(entries == ids, format!("the entries in the order ticked: {entries:?} / {ids:?}"))?;
        // Each sequence a row, in the leaderboard's column order, each with its best in bold and
        // the second entry's difference to the first.
        let rows = b.find_all("#compare-ate tbody tr").await?.len();
        ensure(rows == sequences, format!("{rows} rows for {sequences} sequences"))?;
        let bold = b.number("return Array.from(document.querySelectorAll('#compare-ate tbody tr')).filter(r => r.querySelector('td.best strong')).length;").await?;
        ensure(bold as usize == sequences, format!("a best value in {bold} of {sequences} rows"))?;
        let differences = b.number(r"return Array.from(document.querySelectorAll('#compare-ate tbody tr td:nth-child(3) .difference')).filter(d => /^\([+-]\d+\.\d{3}\)$/.test(d.textContent.trim())).length;").await?;
        ensure(differences as usize == sequences, format!("{differences} signed differences"))?;
        let pair = b.text_of("#compare-pairs tbody tr").await?;
        ensure(pair.contains(" vs ") && pair.contains(&format!("({sequences})")), format!("the pair's test: {pair}"))?;
        // The curves of both entries overlaid on each sequence's figures.
        let figures = b.find_all("#compare-f1 svg[id^='f1-position-']").await?.len();
        ensure(figures == sequences, format!("{figures} position figures for {sequences} sequences"))?;
        let series = b.number("return document.querySelector(\"#compare-f1 svg[id^='f1-position-']\").querySelectorAll('g.series').length;").await?;
        ensure(series == 2.0, format!("both entries' curves on the first figure: {series}"))?;
        ensure(b.find_all("#compare-trajectories").await?.is_empty(), "no ground truth on an aggregate track")?;
        // On a phone the page fits, its figure text stays readable and the tables scroll.
        b.set_size(390, 844).await?;
        let compare = url.trim_start_matches(base.as_str()).to_owned();
        fits_a_phone(b, base, &compare, "compare").await?;
        let px = b.number("const s = document.querySelector('#compare-f1 svg.f1'); return s.getBoundingClientRect().width / 520 * 13;").await?;
        ensure(px >= 11.0, format!("the compare figures' text is {px:.1} px on a phone"))?;
        fits_a_phone(b, base, "/tracks/lidar", "leaderboard").await?;
        let px = b.number("const s = document.querySelector('#progress-leader'); return s.getBoundingClientRect().width / 400 * 13;").await?;
        ensure(px >= 11.0, format!("the progress figure's text is {px:.1} px on a phone"))?;
        let problems: Vec<String> = b.layout_problems().await?;
        ensure(problems.is_empty(), format!("the track page on a phone: {problems:?}"))?;
        b.goto(&format!("{base}{compare}")).await?;
        let problems: Vec<String> = b.layout_problems().await?;
        ensure(problems.is_empty(), format!("the compare page on a phone: {problems:?}"))?;
        b.set_size(1280, 900).await?;
        b.goto(&format!("{base}{compare}")).await?;
        let problems: Vec<String> = b.layout_problems().await?;
        ensure(problems.is_empty(), format!("the compare page at 1280 px: {problems:?}"))
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_team_sees_its_deadline_quota_choices_numbers_and_row_and_gets_notices_and_confirm_steps()
{
    run("team_flow", false, async |b, app| {
        use slamboard_server::tracks::TrackSettings;
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_err(|e| e.to_string())?
            .as_millis() as i64;
        let closes = slamboard_server::clock::rfc3339(now + 3 * 86_400_000 + 3_600_000);
        track_with_settings(
            app,
            TrackSettings {
                diagnostics: Some(slamboard_server::domain::Diagnostics::Full),
                daily_limit: Some(Some(1)),
                closes_at: Some(Some(closes)),
                ..TrackSettings::default()
            },
        )
        .await;
        let base = &app.base;
        register(b, base, "carol", "Gamma").await?;
        b.goto(&format!("{base}/tracks/t/submit")).await?;
        let deadline = b.text_of("#deadline").await?;
        ensure(deadline.contains("UTC (in 3 days)"), format!("deadline with relative time: {deadline}"))?;
        ensure(b.text_of("#quota").await?.contains("Submissions left today (UTC): 1."), "quota")?;
        ensure(b.text_of("label[for=hardware]").await?.contains("(optional; e.g."), "optional fields are marked, with examples")?;
        let choices = b.find_all("#odometry_type option").await?.len();
        ensure(choices >= 8, format!("odometry type is a choice ({choices} options)"))?;
        ensure(b.find_all("#upload-progress progress").await?.len() == 1, "a progress bar waits for the upload")?;
        b.click("#odometry_type option[value='Visual-inertial']").await?;
        b.click("#sensors input[name=sensor_2]").await?;
        b.type_into("#sensors_other", "UWB").await?;
        b.type_into("#description", "Stereo VIO with a learned front end.").await?;
        let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
        let file = dir.path().join("fr1.txt");
        std::fs::copy(real_data("freiburg1_xyz-rgbdslam.txt"), &file).map_err(|e| e.to_string())?;
        b.type_into("#file", &file.display().to_string()).await?;
        b.type_into("#method", "GammaVIO").await?;
        b.click("#submit-button").await?;
        b.wait_for_text("#status", "done", Duration::from_secs(60)).await?;
        // Every number of the report (a full track), the plots, the method.
        let details = b.text_of("#details").await?;
        ensure(details.contains("fr1") && details.contains("se3") && details.contains("0.013470"), format!("details: {details}"))?;
        let matched = b.text_of("#details td.matched").await?;
        ensure(matched.parse::<usize>().is_ok_and(|n| n > 500), format!("matched poses: {matched}"))?;
        ensure(b.find_all("#errors-fr1 polyline.error-curve").await?.len() == 1, "the error-over-time plot")?;
        keep_screenshot(b, "submission").await?;
        let method = b.text_of("#method").await?;
        ensure(method.contains("Stereo VIO with a learned front end.") && method.contains("Visual-inertial") && method.contains("RGB camera, UWB"), format!("method: {method}"))?;
        let standing = b.text_of("#standing").await?;
        ensure(standing.contains("counted, rank 1"), format!("what became of the entry: {standing}"))?;
        b.goto(&format!("{base}/submissions")).await?;
        let listed = b.text_of("main table").await?;
        ensure(listed.contains("GammaVIO") && listed.contains("0.013"), format!("/submissions lists the scores: {listed}"))?;
        // With three decimals, as the submission's page and the table show them.
        let numbers = b.number(r"const c = Array.from(document.querySelectorAll('main table tbody td')).map(td => td.textContent.trim()).filter(t => /^\d+\.\d+\*?$/.test(t)); return c.length > 0 && c.every(t => /^\d+\.\d{3}\*?$/.test(t)) ? c.length : -c.length;").await?;
        ensure(numbers >= 3.0, format!("every score on /submissions has three decimals ({numbers})"))?;
        // The team's progress: a dot for its scored submission, the best so far, and the
        // same as a table; its text readable on a phone.
        ensure(b.find_all("#progress-t circle").await?.len() == 1, "a dot per scored submission")?;
        ensure(b.find_all("#progress-t path.step").await?.len() == 1, "the best-so-far line")?;
        b.click("#progress-t-data summary").await?;
        let row = b.text_of("#progress-t-table tbody tr").await?;
        ensure(row.contains("0.013") && row.contains("GammaVIO"), format!("the progress table: {row}"))?;
        b.set_size(390, 844).await?;
        fits_a_phone(b, base, "/submissions", "submissions").await?;
        let px = b.number("const s = document.querySelector('#progress-t'); return s.getBoundingClientRect().width / 400 * 13;").await?;
        ensure(px >= 11.0, format!("the progress figure's text is {px:.1} px on a phone"))?;
        let problems: Vec<String> = b.layout_problems().await?;
        ensure(problems.is_empty(), format!("/submissions on a phone: {problems:?}"))?;
        b.set_size(1280, 900).await?;
        // The quota is used up: the form says so and is disabled before anything is typed.
        b.goto(&format!("{base}/tracks/t/submit")).await?;
        ensure(b.text_of("#used-up").await?.contains("used today's submissions"), "the form says the quota is used")?;
        let disabled = b.number("return document.querySelector('#submit-fields').disabled ? 1 : 0;").await?;
        ensure(disabled == 1.0, "and is disabled")?;
        // The track page: its own row highlighted, a running countdown.
        b.goto(&format!("{base}/tracks/t")).await?;
        let mine = b.text_of("#leaderboard tr.mine").await?;
        ensure(mine.contains("GammaVIO") && mine.contains("your team"), format!("own row: {mine}"))?;
        let bg = b.number("const c = getComputedStyle(document.querySelector('#leaderboard tr.mine')).backgroundColor; return c == 'rgba(0, 0, 0, 0)' ? 0 : 1;").await?;
        ensure(bg == 1.0, "the own row has a background")?;
        let before = b.text_of("#countdown strong").await?;
        ensure(before.starts_with("3 d 0"), format!("countdown: {before}"))?;
        tokio::time::sleep(Duration::from_millis(1500)).await;
        let after = b.text_of("#countdown strong").await?;
        ensure(after != before, format!("the countdown runs: {before} then {after}"))?;
        // Revoking a token asks first, then says so.
        b.goto(&format!("{base}/team")).await?;
        b.click("form[action='/team/tokens'] button").await?;
        b.wait_for_text("#new-token", "slb_", Duration::from_secs(10)).await?;
        let hidden_yes = b.number("const d = document.querySelector('#tokens details.confirm'); return d.open ? 1 : 0;").await?;
        ensure(hidden_yes == 0.0, "the revoke button is behind a confirm step")?;
        b.click("#tokens details.confirm summary").await?;
        b.click("#tokens details.confirm button.danger").await?;
        b.wait_for_text("#notice", "Token revoked.", Duration::from_secs(10)).await?;
        // An organiser: "saved", and a rescore that asks and then counts.
        login(b, base, "org", "organiser-password").await?;
        b.goto(&format!("{base}/admin/tracks/t")).await?;
        b.click("#settings-form button[type=submit]").await?;
        b.wait_for_text("#notice", "Saved.", Duration::from_secs(10)).await?;
        // A refused save: the message spans the form and is in view, each input stays
        // readable (the layout check), what was typed is kept.
        b.type_into("#dt", "not-a-number").await?;
        b.click("#settings-form button[type=submit]").await?;
        b.wait_for_text("#form-error", "Not saved", Duration::from_secs(10)).await?;
        ensure(b.value_of("#dt").await? == "not-a-number", "the typed value is kept")?;
        let refused = check_refused(b, "#form-error", "track settings, refused save").await?;
        ensure(refused.is_empty(), refused.join("\n"))?;
        let spans = b.number("const f = document.querySelector('#settings-form').getBoundingClientRect(); const e = document.querySelector('#form-error').getBoundingClientRect(); return e.width / f.width;").await?;
        ensure(spans > 0.95, format!("the message spans the form ({spans:.2} of its width)"))?;
        b.goto(&format!("{base}/admin/tracks/t")).await?;
        b.click("#rescore summary").await?;
        let yes = b.text_of("#rescore-confirm").await?;
        ensure(yes == "Yes, rescore 1 submission", format!("the confirm button counts: {yes}"))?;
        let primary = b.number("return document.querySelector('#rescore-confirm').classList.contains('danger') ? 1 : 0;").await?;
        ensure(primary == 1.0, "the destructive button is marked")?;
        b.click("#rescore-confirm").await?;
        b.wait_for_text("#notice", "Rescore queued (1 submission).", Duration::from_secs(10)).await.map(|_| ())
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_challenge_pages_show_overview_timeline_rules_evaluation_and_announcements() {
    run("challenge", true, async |b, app| {
        let base = &app.base;
        b.goto(base).await?;
        ensure(
            b.text_of("h1")
                .await?
                .contains("SubT-MRS-style SLAM challenge"),
            "the challenge's name",
        )?;
        let overview = b.text_of("#overview").await?;
        ensure(
            overview.contains("Multi-modal fusion") && b.find_all("#overview li").await?.len() == 3,
            format!("the overview, rendered: {overview}"),
        )?;
        let events = b.find_all("#timeline li").await?.len();
        ensure(events == 4, format!("{events} timeline events"))?;
        ensure(
            b.find_all("#timeline li.past").await?.len() == 2,
            "two of them past",
        )?;
        let next = b.text_of("#countdown").await?;
        ensure(
            next.starts_with("Next: Final submissions") && next.contains("(in 2"),
            format!("countdown: {next}"),
        )?;
        ensure(
            b.text_of("#announcements")
                .await?
                .contains("The demo challenge is open"),
            "the announcement",
        )?;
        keep_screenshot(b, "home").await?;
        b.click("header nav a[href='/rules']").await?;
        b.wait_for_text("h1", "Rules", Duration::from_secs(10))
            .await?;
        ensure(
            b.text_of("#challenge-text")
                .await?
                .contains("One account per person"),
            "the rules",
        )?;
        b.click("header nav a[href='/evaluation']").await?;
        b.wait_for_text("h1", "Evaluation", Duration::from_secs(10))
            .await?;
        let evaluation = b.text_of("#challenge-text").await?;
        ensure(
            evaluation.contains("Rₚ and Rᵣ")
                && !evaluation.contains("R_p")
                && !evaluation.contains("e^-10")
                && evaluation.contains("How to submit")
                && evaluation.contains("slamboard submit"),
            format!("evaluation and how to submit: {evaluation}"),
        )?;
        // The command's words break between each other, never inside ("--wait" whole).
        for w in WIDTHS {
            b.set_size(w, 900).await?;
            let whole = b.number("const s = Array.from(document.querySelectorAll('#challenge-text code span')).find(s => s.textContent === '--wait'); return s ? s.getClientRects().length : -1;").await?;
            ensure(whole == 1.0, format!("--wait is drawn in {whole} pieces at {w} px"))?;
        }
        b.set_size(1280, 1600).await?;
        // An organiser posts an announcement for one track; it shows there and on the home page.
        login(b, base, "org", "organiser-password").await?;
        b.goto(&format!("{base}/admin")).await?;
        b.type_into("#announcement-title", "Cave 01 replaced")
            .await?;
        b.type_into(
            "#announcement-body",
            "The ground truth of **cave-01** was fixed.",
        )
        .await?;
        b.click("#announcement-track option[value='lidar']").await?;
        b.click("#post-announcement").await?;
        b.wait_for_text("#notice", "posted", Duration::from_secs(10))
            .await?;
        b.goto(&format!("{base}/tracks/lidar")).await?;
        let news = b.text_of("#announcements").await?;
        ensure(
            news.contains("Cave 01 replaced")
                && news.contains("The ground truth of cave-01 was fixed."),
            format!("track news: {news}"),
        )?;
        b.goto(&format!("{base}/tracks/visual")).await?;
        ensure(
            !b.text_of("main").await?.contains("Cave 01 replaced"),
            "another track's page does not show it",
        )?;
        // On a phone: every challenge page fits.
        b.set_size(390, 844).await?;
        for (path, name) in [
            ("/", "home"),
            ("/rules", "rules"),
            ("/evaluation", "evaluation"),
        ] {
            fits_a_phone(b, base, path, name).await?;
        }
        Ok(())
    })
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_organiser_retires_a_sequence_and_disables_a_user_behind_confirm_steps_and_sees_the_audit_log()
 {
    run("organiser_tools", false, async |b: &Browser, app: &App| {
        track_with_ground_truth(app).await;
        let base = &app.base;
        register(b, base, "carol", "Gamma").await?;
        login(b, base, "org", "organiser-password").await?;
        b.goto(&format!("{base}/admin/tracks/t")).await?;
        let open = b.number("return document.querySelector(\"tr[data-sequence='fr2'] details.retire\").open ? 1 : 0;").await?;
        ensure(open == 0.0, "retiring is behind a confirm step")?;
        b.click("tr[data-sequence='fr2'] details.retire summary").await?;
        b.click("tr[data-sequence='fr2'] details.retire button.danger").await?;
        b.wait_for_text("#notice", "Sequence fr2 retired", Duration::from_secs(10)).await?;
        b.goto(&format!("{base}/tracks/t?as=visitor")).await?;
        let listed = b.number("return document.body.innerText.includes('fr2') ? 1 : 0;").await?;
        ensure(listed == 0.0, "a visitor no longer sees the retired sequence")?;
        b.goto(&format!("{base}/admin/people?q=car")).await?;
        let summaries = b.find_all("tr[data-user='carol'] details.confirm").await?;
        ensure(summaries.len() == 3, format!("reset link, make organiser and disable: {}", summaries.len()))?;
        let reset = b.number("const d = document.querySelector(\"tr[data-user='carol'] details.reset-link\"); return d && !d.open && !d.querySelector('button').classList.contains('danger') ? 1 : 0;").await?;
        ensure(reset == 1.0, "a reset link is made behind a confirm step, not by a primary button")?;
        b.click("tr[data-user='carol'] td:last-child details.confirm summary").await?;
        b.click("tr[data-user='carol'] td:last-child details.confirm button.danger").await?;
        b.wait_for_text("#notice", "carol disabled", Duration::from_secs(10)).await?;
        // The teams table lists members and submissions, and renames or removes behind steps.
        let team = b.text_of("tr[data-team='Gamma']").await?;
        ensure(team.contains("carol") && team.contains("captain"), format!("the team's row names its members: {team}"))?;
        b.click("tr[data-team='Gamma'] details.rename-team summary").await?;
        b.type_into("tr[data-team='Gamma'] details.rename-team input[name=name]", "Gamma Prime").await?;
        b.click("tr[data-team='Gamma'] details.rename-team button").await?;
        b.wait_for_text("#notice", "The team is now called Gamma Prime.", Duration::from_secs(10)).await?;
        b.click("tr[data-team='Gamma Prime'] details.remove-member summary").await?;
        b.click("tr[data-team='Gamma Prime'] details.remove-member button.danger").await?;
        b.wait_for_text("#notice", "carol is no longer in the team", Duration::from_secs(10)).await?;
        ensure(b.text_of("tr[data-team='Gamma Prime']").await?.contains("no member"), "the team is empty now")?;
        b.goto(&format!("{base}/admin/audit")).await?;
        let rows = b.number("return document.querySelectorAll('#audit tr[data-action=\"sequence.retire\"], #audit tr[data-action=\"user.disable\"], #audit tr[data-action=\"team.rename\"], #audit tr[data-action=\"team.remove_member\"]').length;").await?;
        ensure(rows == 4.0, format!("the four actions are in the audit log: {rows}"))?;
        let renamed = b.text_of("#audit tr[data-action='team.rename'] ul.changes").await?;
        ensure(renamed.contains("name: Gamma → Gamma Prime"), format!("the change, field by field: {renamed}")).map(|_| ())
    })
    .await;
}

#[tokio::test]
async fn a_captain_invites_by_link_removes_a_member_behind_a_confirm_step_and_replaces_the_code() {
    run("team_captain", false, async |b: &Browser, app: &App| {
        let base = &app.base;
        register(b, base, "cap", "Crew").await?;
        let shown = b.text_of("#invite-link").await?;
        // Without --public-url the link is on the listening address; opened on the browser's.
        let at = shown
            .find("/join/inv_")
            .ok_or(format!("the invitation link: {shown}"))?;
        let link = format!("{base}{}", &shown[at..]);
        // An account without a team joins through the link.
        b.goto(&format!("{base}/register")).await?;
        b.type_into("#username", "mate").await?;
        b.type_into("#password", "a-long-password").await?;
        b.click("form.form button[type=submit]").await?;
        b.wait_for_text("h1", "Your account", Duration::from_secs(10))
            .await?;
        b.goto(&link).await?;
        b.wait_for_text("h1", "Join team Crew", Duration::from_secs(10))
            .await?;
        b.click("#link-submit").await?;
        b.wait_for_text("#notice", "You joined team Crew.", Duration::from_secs(10))
            .await?;
        // The captain removes the member behind a confirm step.
        login(b, base, "cap", "a-long-password").await?;
        b.goto(&format!("{base}/team")).await?;
        let open = b
            .number("return document.querySelector('#members details.remove-member').open ? 1 : 0;")
            .await?;
        ensure(open == 0.0, "removing is behind a confirm step")?;
        b.click("#members details.remove-member summary").await?;
        b.click("#members details.remove-member button.danger")
            .await?;
        b.wait_for_text(
            "#notice",
            "mate is no longer in the team.",
            Duration::from_secs(10),
        )
        .await?;
        let members = b.text_of("#members").await?;
        ensure(
            !members.contains("mate") && members.contains("captain"),
            format!("members: {members}"),
        )?;
        // A new code: the page shows a new link, and the old one is refused.
        b.click("#rotate-invite summary").await?;
        b.click("#rotate-invite button.danger").await?;
        b.wait_for_text(
            "#notice",
            "the old one no longer works",
            Duration::from_secs(10),
        )
        .await?;
        let fresh = b.text_of("#invite-link").await?;
        ensure(fresh != shown, "a new link")?;
        b.goto(&link).await?;
        b.wait_for_text("main", "not valid", Duration::from_secs(10))
            .await
            .map(|_| ())
    })
    .await;
}

/// The widths the layout check sees each page at: a laptop, a tablet, a phone.
const WIDTHS: [u32; 3] = [1280, 768, 390];

/// Sets the window to `width` and waits for the page to have answered it (its resize handlers
/// run and a frame drawn: two animation frames, at most half a second), as a person sees it.
async fn resize(b: &Browser, width: u32) -> Result<(), String> {
    b.set_size(width, 900).await?;
    b.strings_async("const done = arguments[arguments.length - 1]; const t = setTimeout(() => done('[]'), 500); requestAnimationFrame(() => requestAnimationFrame(() => { clearTimeout(t); done('[]'); }));")
        .await
        .map(|_| ())
}

/// Runs the layout check at each of [`WIDTHS`] and axe at the widest and narrowest on the page
/// open now; answers what it found, each line naming the width.
async fn check_page(b: &Browser, what: &str) -> Result<Vec<String>, String> {
    let mut found = Vec::new();
    for w in WIDTHS {
        resize(b, w).await?;
        let before = found.len();
        for p in b.layout_problems().await? {
            found.push(format!("{what} at {w} px: {p}"));
        }
        if w != 768 {
            for v in b.axe_violations().await? {
                found.push(format!("{what} at {w} px: axe {v}"));
            }
        }
        if found.len() > before {
            // The page as it failed, for the reader of the test's output.
            let file: String = format!("layout {what} {w}")
                .chars()
                .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
                .collect();
            b.screenshot(&screenshot_path(&file)).await?;
        }
    }
    b.set_size(1280, 900).await?;
    Ok(found)
}

/// Whether the message matched by `css` is in the window (a person sees it without
/// scrolling) at each of [`WIDTHS`], the page loaded at that width.
async fn message_in_view(b: &Browser, css: &str, what: &str) -> Result<Vec<String>, String> {
    let mut found = Vec::new();
    let script = format!(
        "const e = document.querySelector({css:?}); if (!e) return -1; const r = e.getBoundingClientRect(); return r.height > 0 && r.top >= 0 && r.top < window.innerHeight ? 1 : 0;"
    );
    let width = b.number("return window.innerWidth;").await?;
    let seen = b.number(&script).await?;
    if seen != 1.0 {
        found.push(format!(
            "{what} at {width} px: the message {css} is {}",
            if seen < 0.0 { "missing" } else { "out of view" }
        ));
    }
    Ok(found)
}

/// The page routes the layout walk checks: the GET routes of `pages::catalog()`, as patterns.
fn page_patterns() -> Vec<(&'static str, String)> {
    slamboard_server::pages::catalog()
        .into_iter()
        .filter(|(method, ..)| *method == "GET")
        .map(|(_, path, ..)| {
            let mut re = String::from("^");
            for seg in path.split('/').skip(1) {
                re.push('/');
                if seg.starts_with("{*") {
                    re.push_str(".+");
                } else if seg.starts_with('{') {
                    re.push_str("[^/]+");
                } else {
                    re.push_str(&seg.replace('.', "\\."));
                }
            }
            re.push('$');
            (path, re)
        })
        .collect()
}

/// Walks the site as the signed-in user of `b` (or a visitor) from `starts`: every same-origin
/// link whose path is a page route is followed, at most three links of each route; each HTML
/// page is checked by [`check_page`]. Answers the problems and the routes it saw.
async fn walk(
    b: &Browser,
    base: &str,
    role: &str,
    starts: &[String],
) -> Result<(Vec<String>, std::collections::BTreeSet<&'static str>), String> {
    let patterns = page_patterns();
    let regexes: Vec<String> = patterns.iter().map(|(_, r)| r.clone()).collect();
    let mut queue: std::collections::VecDeque<String> = starts.iter().cloned().collect();
    let mut seen: std::collections::BTreeSet<String> = queue.iter().cloned().collect();
    let mut per_route: std::collections::BTreeMap<&'static str, usize> = Default::default();
    let mut routes = std::collections::BTreeSet::new();
    let mut found = Vec::new();
    let links_script = format!(
        "const res = {regexes:?}.map((r) => new RegExp(r)); return JSON.stringify(Array.from(document.querySelectorAll('a[href]')).map((a) => new URL(a.href, location.href)).filter((u) => u.origin === location.origin && !u.pathname.startsWith('/api/v1') && !u.pathname.startsWith('/static/')).map((u) => {{ const i = res.findIndex((r) => r.test(u.pathname)); return i < 0 ? null : i + ' ' + u.pathname + u.search; }}).filter((x) => x));"
    );
    while let Some(path) = queue.pop_front() {
        b.goto(&format!("{base}{path}")).await?;
        let html = b
            .number("return document.contentType === 'text/html' && !!document.querySelector('main, #swagger-ui') ? 1 : 0;")
            .await?;
        if html == 1.0 {
            found.extend(check_page(b, &format!("{role} {path}")).await?);
        }
        for link in b.strings(&links_script).await? {
            let Some((i, target)) = link.split_once(' ') else {
                continue;
            };
            let route = patterns[i.parse::<usize>().map_err(|e| e.to_string())?].0;
            if route.ends_with(".atom")
                || route.ends_with(".zip")
                || route.contains("{*")
                || route == "/favicon.ico"
            {
                continue;
            }
            let target = target.split('#').next().unwrap_or(target).to_owned();
            let n = per_route.entry(route).or_default();
            if *n < 3 && seen.insert(target.clone()) {
                *n += 1;
                routes.insert(route);
                queue.push_back(target);
            }
        }
    }
    for s in starts {
        let path = s.split('?').next().unwrap_or(s);
        if let Some((route, _)) = patterns
            .iter()
            .find(|(route, _)| route_matches(route, path))
        {
            routes.insert(route);
        }
    }
    Ok((found, routes))
}

/// Whether `path` is one of `route`'s paths (a `{name}` segment is any one segment, a
/// `{*name}` the rest).
fn route_matches(route: &str, path: &str) -> bool {
    let want: Vec<&str> = route.split('/').collect();
    let got: Vec<&str> = path.split('/').collect();
    if want.last().is_some_and(|w| w.starts_with("{*")) {
        return got.len() >= want.len()
            && want
                .iter()
                .zip(&got)
                .all(|(w, g)| w.starts_with('{') || w == g);
    }
    want.len() == got.len()
        && want
            .iter()
            .zip(&got)
            .all(|(w, g)| (w.starts_with('{') && !g.is_empty()) || w == g)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_page_passes_the_layout_and_axe_checks_at_three_widths_for_every_role() {
    run("layout", true, async |b, app| {
        track_with_ground_truth(app).await;
        let base = &app.base;
        // The demo's tables are ranked before the walk.
        let started = Instant::now();
        while b.goto(&format!("{base}/tracks/lidar")).await.is_ok()
            && b.find_all("#leaderboard tbody tr").await?.len() < 5
        {
            ensure(
                started.elapsed() < Duration::from_secs(60),
                "the demo was not ranked within 60 s",
            )?;
            tokio::time::sleep(Duration::from_millis(500)).await;
        }
        let mut found = Vec::new();
        let mut routes = std::collections::BTreeSet::new();
        // A visitor, with the pages reached only from mail (a bad token shows its error page).
        let visitor_starts: Vec<String> = [
            "/",
            "/tracks/t",
            "/verify/no-such-token",
            "/reset/no-such-token",
            "/join/no-such-code",
            "/unsubscribe/no-such-key/all",
            "/no-such-page",
            "/api/docs",
        ]
        .map(String::from)
        .to_vec();
        let (f, r) = walk(b, base, "visitor", &visitor_starts).await?;
        found.extend(f);
        routes.extend(r);
        // A team with a scored submission.
        register(b, base, "walker", "Walkers").await?;
        b.goto(&format!("{base}/tracks/t/submit")).await?;
        let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
        let file = dir.path().join("fr1.txt");
        std::fs::copy(real_data("freiburg1_xyz-rgbdslam.txt"), &file).map_err(|e| e.to_string())?;
        b.type_into("#file", &file.display().to_string()).await?;
        b.type_into("#method", "Walking-odometry").await?;
        b.click("#submit-button").await?;
        b.wait_for_text("#status", "done", Duration::from_secs(60))
            .await?;
        let (f, r) = walk(
            b,
            base,
            "team",
            &[
                "/team".to_owned(),
                "/submissions".to_owned(),
                "/".to_owned(),
            ],
        )
        .await?;
        found.extend(f);
        routes.extend(r);
        // The organiser.
        login(b, base, "org", "organiser-password").await?;
        let (f, r) = walk(b, base, "organiser", &["/admin".to_owned(), "/".to_owned()]).await?;
        found.extend(f);
        routes.extend(r);
        // A submission's rows come in its leaderboard's column order, under the track's name.
        b.goto(&format!("{base}/tracks/lidar")).await?;
        let columns = b.strings("return JSON.stringify(Array.from(document.querySelectorAll('#leaderboard thead tr:nth-child(2) th')).map(th => th.textContent.trim()));").await?;
        let entry = b.strings("return JSON.stringify([document.querySelector('#leaderboard a.entry-link').getAttribute('href').split('/').pop()]);").await?;
        b.goto(&format!("{base}/submissions/{}", entry[0])).await?;
        let rows = b.strings("return JSON.stringify(Array.from(document.querySelectorAll('#results tbody th')).map(th => th.textContent.trim()));").await?;
        ensure(rows == columns, format!("submission rows {rows:?}, leaderboard columns {columns:?}"))?;
        ensure(b.text_of("h1").await?.ends_with("on LiDAR-inertial"), "the heading names the track")?;
        // Every HTML page route was seen by some role.
        let missed: Vec<_> = page_patterns()
            .into_iter()
            .map(|(p, _)| p)
            .filter(|p| {
                !routes.contains(p)
                    && !p.ends_with(".atom")
                    && !p.ends_with(".zip")
                    && !p.contains("{*")
                    && *p != "/favicon.ico"
            })
            .collect();
        ensure(
            missed.is_empty(),
            format!("the walk reached no link to {missed:?} (it saw {routes:?}): start it there"),
        )?;
        // One line per problem, with the pages and widths it was seen on.
        let mut grouped: std::collections::BTreeMap<String, Vec<String>> = Default::default();
        for f in &found {
            let (at, what) = f.split_once(": ").unwrap_or(("", f));
            grouped
                .entry(what.to_owned())
                .or_default()
                .push(at.to_owned());
        }
        let lines: Vec<String> = grouped
            .iter()
            .map(|(what, at)| {
                format!(
                    "{what}\n    on {}{}",
                    at[..at.len().min(4)].join(", "),
                    if at.len() > 4 {
                        format!(" and {} more", at.len() - 4)
                    } else {
                        String::new()
                    }
                )
            })
            .collect();
        ensure(
            found.is_empty(),
            format!("{} problems:\n{}", grouped.len(), lines.join("\n")),
        )
    })
    .await;
}

/// The layout check and axe on the page shown now, and its message `css` in view at each of
/// [`WIDTHS`]; the problems found, each naming `what`.
async fn check_refused(b: &Browser, css: &str, what: &str) -> Result<Vec<String>, String> {
    let mut found = check_page(b, what).await?;
    for w in WIDTHS {
        resize(b, w).await?;
        b.number("window.scrollTo(0, 0); return 0;").await?;
        found.extend(message_in_view(b, css, what).await?);
    }
    b.set_size(1280, 900).await?;
    Ok(found)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refused_team_forms_stay_on_the_team_page_with_the_reason_in_view_and_what_was_typed() {
    run("team_refused", false, async |b, app| {
        let base = &app.base;
        let mut found = Vec::new();
        // A team whose name says "Team" is labelled once.
        register(b, base, "rival", "Team Delta").await?;
        ensure(
            b.text_of("h1").await? == "Team Delta",
            "the heading says Team once",
        )?;
        ensure(
            b.text_of("nav a[href='/team']").await? == "Team Delta",
            "so does the navigation",
        )?;
        b.click_and_load("nav form[action='/logout'] button")
            .await?;
        b.wait_for_text("header nav", "Log in", Duration::from_secs(10))
            .await?;
        // Registration refuses a common password in sentences, and the label says what counts.
        b.goto(&format!("{base}/register")).await?;
        ensure(
            b.text_of("label[for=password]")
                .await?
                .contains("not easy to guess"),
            "the label names both rules",
        )?;
        b.type_into("#username", "dora").await?;
        b.type_into("#password", "password12").await?;
        b.type_into("#team", "Explorers").await?;
        b.click_and_load("form.form button[type=submit]").await?;
        let message = b
            .wait_for_text("p.error", "too easy to guess", Duration::from_secs(10))
            .await?;
        ensure(
            message.contains("too easy to guess") && !message.contains(".."),
            format!("the refusal: {message}"),
        )?;
        ensure(
            b.value_of("#team").await? == "Explorers",
            "the team name is kept",
        )?;
        found.extend(check_refused(b, "p.error", "register, weak password").await?);
        register(b, base, "dora", "Explorers").await?;
        // A wrong current password: still signed in, on the team page, told why.
        b.type_into("#current-password", "not-my-password").await?;
        b.type_into("#new-password", "violet-harbour-quietly-47")
            .await?;
        b.click_and_load("#change-password").await?;
        b.wait_for_text("#form-error", "Not done", Duration::from_secs(10))
            .await?;
        ensure(
            b.text_of("h1").await? == "Team Explorers",
            "still the team page",
        )?;
        ensure(
            b.text_of("nav form[action='/logout'] button")
                .await?
                .contains("dora"),
            "still signed in",
        )?;
        ensure(
            b.find_all("#password-error").await?.len() == 1,
            "the reason beside the form too",
        )?;
        found.extend(check_refused(b, "#form-error", "team, wrong current password").await?);
        // A weak new password.
        b.type_into("#current-password", "a-long-password").await?;
        b.type_into("#new-password", "password12").await?;
        b.click_and_load("#change-password").await?;
        let top = b
            .wait_for_text("#form-error", "Not done", Duration::from_secs(10))
            .await?;
        ensure(
            top.contains("too easy to guess"),
            format!("weak password: {top}"),
        )?;
        found.extend(check_refused(b, "#form-error", "team, weak new password").await?);
        // A taken team name: refused, the typed name kept.
        b.type_into("#team-name", "Team Delta").await?;
        b.click_and_load("#rename-form button").await?;
        b.wait_for_text("#form-error", "Not done", Duration::from_secs(10))
            .await?;
        ensure(
            b.value_of("#team-name").await? == "Team Delta",
            "the typed name is kept",
        )?;
        ensure(
            b.text_of("#form-error")
                .await?
                .contains("what you typed is kept"),
            "and the page says so",
        )?;
        found.extend(check_refused(b, "#form-error", "team, taken name").await?);
        // Without a team: the account page is linked, and a bad code is refused there.
        b.click("#leave-team summary").await?;
        b.click_and_load("#leave-team button").await?;
        b.wait_for_text("h1", "Your account", Duration::from_secs(10))
            .await?;
        ensure(
            b.text_of("nav a[href='/team']").await? == "Your account",
            "a user without a team has a link to the account page",
        )?;
        b.type_into("#join-invite", "no-such-code").await?;
        b.click_and_load("#join-form button").await?;
        b.wait_for_text("#form-error", "Not done", Duration::from_secs(10))
            .await?;
        ensure(
            b.value_of("#join-invite").await? == "no-such-code",
            "the typed code is kept",
        )?;
        found.extend(check_refused(b, "#form-error", "account, bad join code").await?);
        ensure(found.is_empty(), found.join("\n"))
    })
    .await;
}
