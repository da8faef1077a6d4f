//! The book (`docs/src`, which CI builds with mdBook and checks) compiled into the binary, so that
//! every deployment serves it at `/book/` and the pages can link into it with nothing loaded
//! from elsewhere. The chapters are rendered from the same Markdown as mdBook renders, at the
//! same paths (`participants/formats.md` is `/book/participants/formats.html`) and with the
//! same heading ids (mdBook's rule: [`heading_id`]), so a link into the book works in both.
//! Tests check that every chapter of `SUMMARY.md` is here and that every link and anchor of
//! the served book resolves.

use std::collections::HashSet;
use std::sync::OnceLock;

use pulldown_cmark::{CowStr, Event, HeadingLevel, Options, Parser, Tag, TagEnd};

macro_rules! embedded {
    ($($path:literal),* $(,)?) => {
        &[$(($path, include_str!(concat!("../../docs/src/", $path)))),*]
    };
}

/// Every chapter, by its path under `docs/src` (the list `SUMMARY.md` gives, tested).
static CHAPTERS: &[(&str, &str)] = embedded![
    "SUMMARY.md",
    "introduction.md",
    "introduction/demo.md",
    "participants/index.md",
    "participants/accounts.md",
    "participants/formats.md",
    "participants/cli.md",
    "participants/pages.md",
    "participants/selection.md",
    "organisers/walkthrough.md",
    "organisers/challenge.md",
    "organisers/split.md",
    "organisers/audit.md",
    "operators/one-machine.md",
    "operators/postgres.md",
    "operators/scale-out.md",
    "operators/workers.md",
    "operators/containers.md",
    "operators/backups.md",
    "operators/monitoring.md",
    "operators/reliability.md",
    "operators/security.md",
    "operators/troubleshooting.md",
    "evaluation/index.md",
    "evaluation/metrics.md",
    "evaluation/compat.md",
    "evaluation/significance.md",
    "evaluation/cli.md",
    "evaluation/python.md",
    "reference/cli.md",
    "reference/configuration.md",
    "reference/api.md",
    "reference/metrics.md",
    "reference/choices.md",
    "reference/amendments.md",
    "developers.md",
    "benchmarks/index.md",
    "benchmarks/scale.md",
    "benchmarks/history.md",
];

/// The files outside `docs/src` that chapters include (`{{#include ...}}`), by their path
/// in the repository.
static INCLUDED: &[(&str, &str)] = &[
    ("SECURITY.md", include_str!("../../SECURITY.md")),
    ("python/README.md", include_str!("../../python/README.md")),
];

/// The pictures the chapters show, by their path under `docs/src`, with their type. The
/// screenshots are made by the browser tests.
static FILES: &[(&str, &str, &[u8])] = &[
    (
        "screenshots/leaderboard.png",
        "image/png",
        include_bytes!("../../docs/src/screenshots/leaderboard.png"),
    ),
    (
        "screenshots/submission.png",
        "image/png",
        include_bytes!("../../docs/src/screenshots/submission.png"),
    ),
    (
        "screenshots/phone-register.png",
        "image/png",
        include_bytes!("../../docs/src/screenshots/phone-register.png"),
    ),
    (
        "screenshots/phone-submit.png",
        "image/png",
        include_bytes!("../../docs/src/screenshots/phone-submit.png"),
    ),
    (
        "screenshots/admin.png",
        "image/png",
        include_bytes!("../../docs/src/screenshots/admin.png"),
    ),
    (
        "screenshots/admin-refused-ground-truth.png",
        "image/png",
        include_bytes!("../../docs/src/screenshots/admin-refused-ground-truth.png"),
    ),
    (
        "screenshots/admin-track.png",
        "image/png",
        include_bytes!("../../docs/src/screenshots/admin-track.png"),
    ),
    (
        "benchmarks/scale.svg",
        "image/svg+xml",
        include_bytes!("../../docs/src/benchmarks/scale.svg"),
    ),
];

/// A chapter of the table of contents: its title and its page's path (`x/y.html`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Entry {
    pub title: String,
    pub href: String,
}

/// A part of the table of contents (the first has no title).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Part {
    pub title: String,
    pub chapters: Vec<Entry>,
}

/// A rendered chapter.
#[derive(Debug, Clone)]
pub struct Chapter {
    /// The page's path under `/book/` (`participants/formats.html`).
    pub href: String,
    pub title: String,
    /// The chapter's HTML: the book's own text, trusted, not sanitised.
    pub html: String,
    /// The chapters before and after it in the table of contents.
    pub previous: Option<Entry>,
    pub next: Option<Entry>,
}

/// `x/y.md` as its page's path, `x/y.html`.
fn html_path(md: &str) -> String {
    match md.strip_suffix(".md") {
        Some(stem) => format!("{stem}.html"),
        None => md.to_owned(),
    }
}

fn chapter_source(path: &str) -> Option<&'static str> {
    CHAPTERS
        .iter()
        .find(|(p, _)| *p == path)
        .map(|(_, text)| *text)
}

/// The table of contents, from `SUMMARY.md`: `# Part` lines start a part, `[Title](x.md)`
/// lines (as list items or not) are chapters.
pub fn contents() -> &'static [Part] {
    static PARTS: OnceLock<Vec<Part>> = OnceLock::new();
    PARTS.get_or_init(|| {
        let mut parts = vec![Part {
            title: String::new(),
            chapters: Vec::new(),
        }];
        for line in chapter_source("SUMMARY.md").unwrap_or_default().lines() {
            let line = line.trim();
            if let Some(title) = line.strip_prefix("# ") {
                if title != "Summary" {
                    parts.push(Part {
                        title: title.to_owned(),
                        chapters: Vec::new(),
                    });
                }
                continue;
            }
            let item = line.trim_start_matches("- ");
            if let Some((title, rest)) = item.strip_prefix('[').and_then(|r| r.split_once("]("))
                && let Some(target) = rest.strip_suffix(')')
                && let Some(part) = parts.last_mut()
            {
                part.chapters.push(Entry {
                    title: title.to_owned(),
                    href: html_path(target),
                });
            }
        }
        parts
    })
}

/// mdBook's heading id: the text trimmed and lower-cased, letters, digits, `_` and `-` kept,
/// white space made `-`, everything else dropped.
pub fn heading_id(text: &str) -> String {
    text.trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| {
            if c.is_alphanumeric() || c == '_' || c == '-' {
                Some(c)
            } else if c.is_whitespace() {
                Some('-')
            } else {
                None
            }
        })
        .collect()
}

/// `dir/rel` with `.` and `..` resolved (`None` when it climbs above the root).
fn join(dir: &str, rel: &str) -> Option<String> {
    let mut parts: Vec<&str> = dir.split('/').filter(|p| !p.is_empty()).collect();
    for p in rel.split('/') {
        match p {
            "" | "." => {}
            ".." => {
                parts.pop()?;
            }
            p => parts.push(p),
        }
    }
    Some(parts.join("/"))
}

/// The chapter's text with its `{{#include PATH}}` and `{{#include PATH:FROM:}}` lines
/// replaced by the files they name (from line FROM on).
fn expand_includes(path: &str, text: &str) -> String {
    let dir = format!("docs/src/{}", path.rsplit_once('/').map_or("", |(d, _)| d));
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        let include = line
            .trim()
            .strip_prefix("{{#include ")
            .and_then(|r| r.strip_suffix("}}"));
        let Some(spec) = include else {
            out.push_str(line);
            out.push('\n');
            continue;
        };
        let (file, from) = match spec.split_once(':') {
            Some((file, range)) => (
                file,
                range
                    .trim_end_matches(':')
                    .parse::<usize>()
                    .unwrap_or(1)
                    .max(1),
            ),
            None => (spec, 1),
        };
        let body = join(&dir, file)
            .and_then(|target| INCLUDED.iter().find(|(p, _)| *p == target))
            .map(|(_, body)| *body);
        match body {
            Some(body) => {
                for l in body.lines().skip(from - 1) {
                    out.push_str(l);
                    out.push('\n');
                }
            }
            None => {
                out.push_str("(missing include: ");
                out.push_str(file);
                out.push_str(")\n");
            }
        }
    }
    out
}

/// A link of a chapter as mdBook writes it: `x.md#a` becomes `x.html#a`; absolute URLs and
/// anchors stay.
fn rewrite_link(dest: &str) -> String {
    if dest.contains("://") || dest.starts_with("mailto:") || dest.starts_with('#') {
        return dest.to_owned();
    }
    let (file, fragment) = dest
        .split_once('#')
        .map_or((dest, None), |(f, a)| (f, Some(a)));
    let file = html_path(file);
    match fragment {
        Some(a) => format!("{file}#{a}"),
        None => file,
    }
}

/// Renders a chapter's Markdown: headings get mdBook's ids (unique within the page), links to
/// chapters point at their pages, and tables sit in the site's sideways-scrolling box.
fn render(path: &str, markdown: &str) -> (String, String) {
    let text = expand_includes(path, markdown);
    let options =
        Options::ENABLE_TABLES | Options::ENABLE_STRIKETHROUGH | Options::ENABLE_FOOTNOTES;
    let events: Vec<Event<'_>> = Parser::new_ext(&text, options).collect();
    let mut used = HashSet::new();
    let mut page_title = String::new();
    let mut out: Vec<Event<'_>> = Vec::with_capacity(events.len());
    let mut i = 0;
    while i < events.len() {
        match &events[i] {
            Event::Start(Tag::Heading { level, .. }) => {
                let level = *level;
                let end = events[i..]
                    .iter()
                    .position(|e| matches!(e, Event::End(TagEnd::Heading(_))))
                    .map_or(events.len(), |p| i + p);
                let inner = &events[i + 1..end];
                let plain: String = inner
                    .iter()
                    .filter_map(|e| match e {
                        Event::Text(t) | Event::Code(t) => Some(t.as_ref()),
                        _ => None,
                    })
                    .collect();
                if level == HeadingLevel::H1 && page_title.is_empty() {
                    page_title.clone_from(&plain);
                }
                let id = unique_id(&heading_id(&plain), &mut used);
                let mut inner_html = String::new();
                pulldown_cmark::html::push_html(&mut inner_html, inner.iter().cloned());
                out.push(Event::Html(CowStr::from(format!(
                    "<{level} id=\"{id}\"><a class=\"header\" href=\"#{id}\">{inner_html}</a></{level}>\n"
                ))));
                i = end + 1;
                continue;
            }
            Event::Start(Tag::Link {
                link_type,
                dest_url,
                title,
                id,
            }) => out.push(Event::Start(Tag::Link {
                link_type: *link_type,
                dest_url: rewrite_link(dest_url).into(),
                title: title.clone(),
                id: id.clone(),
            })),
            Event::Start(Tag::Table(_)) => {
                out.push(Event::Html("<div class=\"table-wrap\">".into()));
                out.push(events[i].clone());
            }
            Event::End(TagEnd::Table) => {
                out.push(events[i].clone());
                out.push(Event::Html("</div>".into()));
            }
            e => out.push(e.clone()),
        }
        i += 1;
    }
    let mut html = String::with_capacity(text.len() * 3 / 2);
    pulldown_cmark::html::push_html(&mut html, out.into_iter());
    (page_title, html)
}

fn unique_id(id: &str, used: &mut HashSet<String>) -> String {
    if used.insert(id.to_owned()) {
        return id.to_owned();
    }
    (1..)
        .map(|n| format!("{id}-{n}"))
        .find(|candidate| used.insert(candidate.clone()))
        .unwrap_or_default()
}

/// The chapter at `href` (`participants/formats.html`; `""` and `index.html` are the first
/// chapter, as in mdBook's output), rendered.
pub fn chapter(href: &str) -> Option<Chapter> {
    let entries: Vec<&Entry> = contents().iter().flat_map(|p| &p.chapters).collect();
    let href = if href.is_empty() || href == "index.html" {
        entries.first()?.href.as_str()
    } else {
        href
    };
    let at = entries.iter().position(|e| e.href == href)?;
    let md = format!("{}.md", href.strip_suffix(".html")?);
    let (title, html) = render(&md, chapter_source(&md)?);
    Some(Chapter {
        href: href.to_owned(),
        title: if title.is_empty() {
            entries[at].title.clone()
        } else {
            title
        },
        html,
        previous: at.checked_sub(1).map(|p| entries[p].clone()),
        next: entries.get(at + 1).map(|e| (*e).clone()),
    })
}

/// A picture of the book at `path` (`screenshots/admin.png`): its type and bytes.
pub fn file(path: &str) -> Option<(&'static str, &'static [u8])> {
    FILES
        .iter()
        .find(|(p, _, _)| *p == path)
        .map(|(_, kind, body)| (*kind, *body))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_chapter_of_the_summary_is_compiled_in_and_nothing_else() {
        let listed: Vec<String> = contents()
            .iter()
            .flat_map(|p| &p.chapters)
            .map(|e| format!("{}.md", e.href.trim_end_matches(".html")))
            .collect();
        let compiled: Vec<&str> = CHAPTERS
            .iter()
            .map(|(p, _)| *p)
            .filter(|p| *p != "SUMMARY.md")
            .collect();
        assert_eq!(
            listed, compiled,
            "server/src/book.rs's CHAPTERS must be SUMMARY.md's chapters, in order"
        );
        assert!(contents().len() >= 6, "parts: {:?}", contents().len());
    }

    #[test]
    fn headings_get_mdbooks_ids() {
        assert_eq!(heading_id("Errors a file can get"), "errors-a-file-can-get");
        assert_eq!(heading_id(" `slamboard serve` "), "slamboard-serve");
        assert_eq!(heading_id("ATE, RPE, R_p and R_r"), "ate-rpe-r_p-and-r_r");
        let (_, html) = render("x.md", "# A\n\n## Same\n\n## Same\n");
        assert!(
            html.contains("<h2 id=\"same\">") && html.contains("<h2 id=\"same-1\">"),
            "{html}"
        );
    }

    #[test]
    fn includes_are_expanded_from_the_repository() {
        let security = chapter("operators/security.html").expect("the chapter");
        assert!(security.html.contains("Threat model"), "{}", security.html);
        assert!(!security.html.contains("{{#include"));
        let python = chapter("evaluation/python.html").expect("the chapter");
        assert!(python.html.contains("read_trajectory"));
    }

    /// Every link of every served chapter to another chapter, an anchor or a picture resolves,
    /// as CI's check of the mdBook output checks that build.
    #[test]
    fn every_link_and_anchor_of_the_served_book_resolves() {
        let entries: Vec<String> = contents()
            .iter()
            .flat_map(|p| &p.chapters)
            .map(|e| e.href.clone())
            .collect();
        let pages: Vec<Chapter> = entries.iter().filter_map(|h| chapter(h)).collect();
        assert_eq!(pages.len(), entries.len());
        let ids_of = |page: &Chapter| -> HashSet<String> {
            page.html
                .split(" id=\"")
                .skip(1)
                .filter_map(|s| s.split('"').next())
                .map(str::to_owned)
                .collect()
        };
        let mut broken = Vec::new();
        let mut checked = 0;
        for page in &pages {
            let dir = page.href.rsplit_once('/').map_or("", |(d, _)| d);
            for attr in ["href=\"", "src=\""] {
                for link in page
                    .html
                    .split(attr)
                    .skip(1)
                    .filter_map(|s| s.split('"').next())
                {
                    if link.contains("://") || link.starts_with("mailto:") {
                        continue;
                    }
                    checked += 1;
                    let (name, fragment) = link
                        .split_once('#')
                        .map_or((link, None), |(f, a)| (f, Some(a)));
                    let target = if name.is_empty() {
                        Some(page.href.clone())
                    } else {
                        join(dir, name)
                    };
                    let Some(target) = target else {
                        broken.push(format!("{}: {link}: above the book", page.href));
                        continue;
                    };
                    if let Some(p) = pages.iter().find(|p| p.href == target) {
                        if let Some(a) = fragment
                            && !ids_of(p).contains(a)
                        {
                            broken.push(format!("{}: {link}: no id '{a}'", page.href));
                        }
                    } else if file(&target).is_none() {
                        broken.push(format!("{}: {link}: no such chapter or picture", page.href));
                    }
                }
            }
        }
        assert!(checked > 100, "{checked}");
        assert!(broken.is_empty(), "{}", broken.join("\n"));
    }
}
