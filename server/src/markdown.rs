//! The challenge's and tracks' Markdown texts as HTML: CommonMark (tables, strikethrough,
//! footnotes) through pulldown-cmark, raw HTML dropped before rendering, and the result
//! cleaned by ammonia's allow-list (no script or style, no event attributes, links only to
//! `http`, `https` and `mailto`, each `rel="nofollow noopener noreferrer"`). Organisers write
//! these texts, but an organiser's account can be stolen and pages are read by everyone.

use pulldown_cmark::{Event, Options, Parser};

use crate::error::{ApiError, ApiResult};

/// Longest text, in characters (a long rules page is a few thousand words).
pub const MAX_CHARS: usize = 50_000;

/// Refuses a text longer than [`MAX_CHARS`].
///
/// # Errors
/// 422 naming the field.
pub fn check_length(field: &str, text: &str) -> ApiResult<()> {
    if text.chars().count() > MAX_CHARS {
        return Err(ApiError::Unprocessable(format!(
            "{field} must be at most {MAX_CHARS} characters"
        )));
    }
    Ok(())
}

/// An inline code span whose words do not break inside (a command's `--wait` stays whole):
/// each run of non-blanks in a `<span>` that the stylesheet keeps on one line, so that a long
/// command wraps between its words only. The words stay text events (escaped by the writer);
/// a copy gives the same text.
fn code_events(code: &str) -> Vec<Event<'static>> {
    let mut events = vec![Event::InlineHtml("<code>".into())];
    for (i, word) in code.split(' ').enumerate() {
        if i > 0 {
            events.push(Event::Text(" ".into()));
        }
        if !word.is_empty() {
            events.push(Event::InlineHtml("<span>".into()));
            events.push(Event::Text(word.to_owned().into()));
            events.push(Event::InlineHtml("</span>".into()));
        }
    }
    events.push(Event::InlineHtml("</code>".into()));
    events
}

/// Markdown to sanitised HTML.
pub fn render(markdown: &str) -> String {
    let options =
        Options::ENABLE_TABLES | Options::ENABLE_STRIKETHROUGH | Options::ENABLE_FOOTNOTES;
    // Raw HTML blocks and inline tags are left out altogether: the texts are Markdown.
    let events = Parser::new_ext(markdown, options)
        .filter(|e| !matches!(e, Event::Html(_) | Event::InlineHtml(_)))
        .flat_map(|e| match e {
            Event::Code(code) => code_events(&code),
            e => vec![e],
        });
    let mut html = String::with_capacity(markdown.len() * 3 / 2);
    pulldown_cmark::html::push_html(&mut html, events);
    ammonia::Builder::default()
        .url_schemes(["http", "https", "mailto"].into_iter().collect())
        .link_rel(Some("nofollow noopener noreferrer"))
        .clean(&html)
        .to_string()
}

#[cfg(test)]
mod tests {
    use super::render;

    #[test]
    fn a_code_span_keeps_its_words_whole_and_its_text_escaped() {
        let html = render("Run `slamboard submit --wait a<b.zip` now.");
        assert!(
            html.contains("<code><span>slamboard</span> <span>submit</span> <span>--wait</span> <span>a&lt;b.zip</span></code>"),
            "{html}"
        );
    }

    #[test]
    fn markdown_renders_and_scripts_event_attributes_and_script_links_do_not() {
        let html = render(
            "# Rules\n\n- one **bold** [paper](https://arxiv.org/abs/1)\n\n| a | b |\n|---|---|\n| 1 | 2 |\n",
        );
        assert!(html.contains("<h1>Rules</h1>"), "{html}");
        assert!(html.contains("<strong>bold</strong>"));
        assert!(
            html.contains(
                r#"<a href="https://arxiv.org/abs/1" rel="nofollow noopener noreferrer">paper</a>"#
            ),
            "{html}"
        );
        assert!(
            html.contains("<table>") && html.contains("<td>2</td>"),
            "{html}"
        );
        for attack in [
            "<script>alert(1)</script>",
            "<img src=x onerror=alert(1)>",
            "<a href=\"javascript:alert(1)\">x</a>",
            "[click](javascript:alert(1))",
            "[click](JaVaScRiPt:alert(1))",
            "<div onclick=\"alert(1)\">hi</div>",
            "<iframe src=\"https://evil.example\"></iframe>",
            "<style>body{display:none}</style>",
            "![x](javascript:alert(1))",
            "<svg onload=alert(1)>",
        ] {
            let out = render(attack).to_ascii_lowercase();
            for bad in [
                "<script",
                "onerror",
                "onclick",
                "onload",
                "javascript:",
                "<iframe",
                "<style",
                "<svg",
                "<img src=\"x\"",
            ] {
                assert!(!out.contains(bad), "{attack} gave {out}");
            }
        }
        // Raw HTML is removed, not shown.
        let raw = render("before <b onclick=x>bold</b> after\n\n<div>block</div>\n");
        assert!(
            !raw.contains("<b") && !raw.contains("<div") && !raw.contains("&lt;"),
            "{raw}"
        );
        assert!(raw.contains("before") && raw.contains("after"), "{raw}");
    }
}
