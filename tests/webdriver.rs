//! The browser of slamboard's browser tests: Debian's `chromedriver` and headless `chromium`,
//! both started here on a free port with a fresh profile, driven through fantoccini (a
//! maintained W3C WebDriver client). The methods below are the few steps the tests repeat,
//! with errors as text so a failing step names its selector.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::elements::Element;
use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::json;

/// A browser session (and the chromedriver process behind it).
pub struct Browser {
    client: Client,
    driver: Child,
    _profile: tempfile::TempDir,
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

fn text_error(what: &str) -> impl Fn(fantoccini::error::CmdError) -> String + '_ {
    move |e| format!("{what}: {e}")
}

impl Browser {
    /// Starts chromedriver and a headless Chromium with a fresh profile.
    ///
    /// # Panics
    /// When chromedriver or chromium is missing: browser tests must not pass without a browser.
    pub async fn start() -> Self {
        let port = free_port();
        let driver = Command::new("chromedriver")
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromedriver must be installed (apt-get install chromium chromium-driver); .ci/run installs it");
        let profile = tempfile::tempdir().expect("profile dir");
        let args = [
            "--headless".to_owned(),
            "--no-sandbox".to_owned(),
            "--disable-gpu".to_owned(),
            "--disable-background-networking".to_owned(),
            "--disable-component-update".to_owned(),
            "--disable-sync".to_owned(),
            "--no-first-run".to_owned(),
            "--window-size=1280,1600".to_owned(),
            format!("--user-data-dir={}", profile.path().display()),
        ];
        let mut caps = serde_json::Map::new();
        caps.insert(
            "goog:chromeOptions".into(),
            json!({"binary": "/usr/bin/chromium", "args": args}),
        );
        let url = format!("http://127.0.0.1:{port}");
        let started = Instant::now();
        // chromedriver takes a moment to listen; a refused connection is retried.
        let client = loop {
            let connector = hyper_util::client::legacy::connect::HttpConnector::new();
            match ClientBuilder::new(connector)
                .capabilities(caps.clone())
                .connect(&url)
                .await
            {
                Ok(c) => break c,
                Err(e) => {
                    assert!(
                        started.elapsed() < Duration::from_secs(20),
                        "no browser session within 20 s: {e}"
                    );
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            }
        };
        Self {
            client,
            driver,
            _profile: profile,
        }
    }

    /// Opens `url`.
    pub async fn goto(&self, url: &str) -> Result<(), String> {
        self.client.goto(url).await.map_err(text_error(url))
    }

    /// The current URL.
    pub async fn url(&self) -> Result<String, String> {
        Ok(self
            .client
            .current_url()
            .await
            .map_err(text_error("url"))?
            .to_string())
    }

    /// The page title.
    pub async fn title(&self) -> Result<String, String> {
        self.client.title().await.map_err(text_error("title"))
    }

    /// Elements matching a CSS selector.
    pub async fn find_all(&self, css: &str) -> Result<Vec<Element>, String> {
        self.client
            .find_all(Locator::Css(css))
            .await
            .map_err(text_error(css))
    }

    /// The first element matching `css`.
    pub async fn find(&self, css: &str) -> Result<Element, String> {
        self.client
            .find(Locator::Css(css))
            .await
            .map_err(|e| format!("no element matches '{css}': {e}"))
    }

    /// Text of the first element matching `css`.
    pub async fn text_of(&self, css: &str) -> Result<String, String> {
        self.find(css).await?.text().await.map_err(text_error(css))
    }

    /// Clicks the first element matching `css`.
    pub async fn click(&self, css: &str) -> Result<(), String> {
        self.find(css).await?.click().await.map_err(text_error(css))
    }

    /// Clicks the first element matching `css` and waits until the page it leads to has
    /// loaded (a form's answer), so that what is read next is not the page before.
    pub async fn click_and_load(&self, css: &str) -> Result<(), String> {
        self.client
            .execute("window.__slamboard_before = true; return 0;", Vec::new())
            .await
            .map_err(text_error("mark the page"))?;
        self.click(css).await?;
        let started = Instant::now();
        loop {
            let v = self
                .client
                .execute(
                    "return window.__slamboard_before !== true && document.readyState === 'complete' ? 1 : 0;",
                    Vec::new(),
                )
                .await;
            if v.is_ok_and(|v| v == json!(1)) {
                return Ok(());
            }
            if started.elapsed() > Duration::from_secs(20) {
                return Err(format!("clicking '{css}' loaded no new page within 20 s"));
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// Types into an input, replacing its text (for a file input: the file's absolute path).
    pub async fn type_into(&self, css: &str, text: &str) -> Result<(), String> {
        let e = self.find(css).await?;
        // A file input cannot be cleared; it has nothing to clear either.
        let _ = e.clear().await;
        e.send_keys(text).await.map_err(text_error(css))
    }

    /// The value property of an input.
    pub async fn value_of(&self, css: &str) -> Result<String, String> {
        Ok(self
            .find(css)
            .await?
            .prop("value")
            .await
            .map_err(text_error(css))?
            .unwrap_or_default())
    }

    /// Waits until `css` has text containing `needle` (pages may refresh themselves).
    pub async fn wait_for_text(
        &self,
        css: &str,
        needle: &str,
        timeout: Duration,
    ) -> Result<String, String> {
        let started = Instant::now();
        loop {
            if let Ok(t) = self.text_of(css).await
                && t.contains(needle)
            {
                return Ok(t);
            }
            if started.elapsed() > timeout {
                return Err(format!(
                    "'{css}' did not show '{needle}' within {timeout:?}"
                ));
            }
            tokio::time::sleep(Duration::from_millis(250)).await;
        }
    }

    /// Resizes the window (headless: the viewport) to `width` x `height` CSS pixels.
    pub async fn set_size(&self, width: u32, height: u32) -> Result<(), String> {
        self.client
            .set_window_size(width, height)
            .await
            .map_err(text_error("window size"))
    }

    /// Runs `script` (a function body that returns a number) in the page.
    pub async fn number(&self, script: &str) -> Result<f64, String> {
        let v = self
            .client
            .execute(script, Vec::new())
            .await
            .map_err(text_error(script))?;
        v.as_f64()
            .ok_or_else(|| format!("{script} returned {v}, not a number"))
    }

    /// Runs `script` (a function body that returns a JSON text of a list of strings).
    pub async fn strings(&self, script: &str) -> Result<Vec<String>, String> {
        let v = self
            .client
            .execute(script, Vec::new())
            .await
            .map_err(text_error("script"))?;
        let text = v
            .as_str()
            .ok_or_else(|| format!("the script returned {v}, not a text"))?;
        serde_json::from_str(text).map_err(|e| format!("the script returned {text}: {e}"))
    }

    /// Runs `script` (a function body whose last argument is the callback to call with a
    /// JSON text of a list of strings) and waits for its answer.
    pub async fn strings_async(&self, script: &str) -> Result<Vec<String>, String> {
        let v = self
            .client
            .execute_async(script, Vec::new())
            .await
            .map_err(text_error("async script"))?;
        let text = v
            .as_str()
            .ok_or_else(|| format!("the script returned {v}, not a text"))?;
        serde_json::from_str(text).map_err(|e| format!("the script returned {text}: {e}"))
    }

    /// What the layout check (`tests/layout.js`) finds wrong with the page as shown now.
    pub async fn layout_problems(&self) -> Result<Vec<String>, String> {
        self.strings(include_str!("layout.js")).await
    }

    /// axe-core's serious and critical violations on the page (axe vendored from npm in
    /// `tests/vendor/axe-core`, injected into the page once).
    pub async fn axe_violations(&self) -> Result<Vec<String>, String> {
        let loaded = self
            .client
            .execute("return typeof window.axe === 'object';", Vec::new())
            .await
            .map_err(text_error("axe"))?;
        if loaded != json!(true) {
            self.client
                .execute(include_str!("vendor/axe-core/axe.min.js"), Vec::new())
                .await
                .map_err(text_error("loading axe"))?;
        }
        self.strings_async(AXE_RUN).await
    }

    /// Saves a PNG screenshot of the page to `path`.
    pub async fn screenshot(&self, path: &Path) -> Result<(), String> {
        let png = self
            .client
            .screenshot()
            .await
            .map_err(text_error("screenshot"))?;
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
        }
        std::fs::write(path, png).map_err(|e| e.to_string())
    }

    /// Ends the session and the driver.
    pub async fn quit(mut self) {
        let _ = self.client.clone().close().await;
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.driver.kill();
    }
}

/// Runs axe on the document and answers its serious and critical violations, one line each.
const AXE_RUN: &str = r"
const done = arguments[arguments.length - 1];
axe.run(document, { resultTypes: ['violations'] })
  .then((r) => done(JSON.stringify(r.violations
    .filter((v) => v.impact === 'serious' || v.impact === 'critical')
    .map((v) => `${v.id} (${v.impact}): ${v.help}; at ${v.nodes.slice(0, 3).map((n) => n.target.join(' ')).join(', ')}`))))
  .catch((e) => done(JSON.stringify([`axe did not run: ${e}`])));
";

/// Where failure screenshots go: `tests/screenshots/NAME.png`.
pub fn screenshot_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("screenshots")
        .join(format!("{name}.png"))
}
