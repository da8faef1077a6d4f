//! Names that people choose (team names, usernames): normalised to NFKC, refused when they
//! hold invisible or direction-changing characters, and compared by their Unicode confusable
//! skeleton (UTS #39, the unicode-security crate), so that "Alpha" and "Аlpha" (Cyrillic А)
//! or "alice" and "aIice" cannot both exist and be mistaken for each other on a leaderboard.

use unicode_normalization::UnicodeNormalization;
use unicode_properties::{GeneralCategory, UnicodeGeneralCategory};

use crate::error::ApiError;

/// The NFKC form of a team name, trimmed.
///
/// # Errors
/// 422 when it is empty or over 64 characters, or holds a control or format character
/// (zero-width characters, bidi controls, soft hyphens, ...).
pub fn team_name(raw: &str) -> Result<String, ApiError> {
    let name: String = raw.nfkc().collect::<String>().trim().to_owned();
    if name.is_empty() || name.chars().count() > 64 {
        return Err(ApiError::Unprocessable(
            "team must be 1 to 64 printable characters".into(),
        ));
    }
    if let Some(c) = name
        .chars()
        .find(|c| c.is_control() || matches!(c.general_category(), GeneralCategory::Format))
    {
        return Err(ApiError::Unprocessable(format!(
            "team names may not hold invisible or direction-changing characters (U+{:04X})",
            u32::from(c)
        )));
    }
    Ok(name)
}

/// The confusable skeletons of a name, of its letters as written and of them in lower case
/// (each then case-folded): two names that share one look alike ("aIice" and "alice" share
/// the first, "ΑLPHA" and "alpha" the second).
///
/// Spaces and punctuation do not count: "Bravo.", "B r a v o" and "B-r-a-v-o" look like
/// "Bravo" on a leaderboard, so each is refused beside it (and "Team A" beside "TeamA").
/// Letters, digits and symbols (`+`, `#`, emoji) count.
pub fn skeletons(name: &str) -> [String; 2] {
    let bare: String = name
        .chars()
        .filter(|c| {
            !c.is_whitespace()
                && !matches!(
                    c.general_category(),
                    GeneralCategory::ConnectorPunctuation
                        | GeneralCategory::DashPunctuation
                        | GeneralCategory::OpenPunctuation
                        | GeneralCategory::ClosePunctuation
                        | GeneralCategory::InitialPunctuation
                        | GeneralCategory::FinalPunctuation
                        | GeneralCategory::OtherPunctuation
                        | GeneralCategory::SpaceSeparator
                        | GeneralCategory::LineSeparator
                        | GeneralCategory::ParagraphSeparator
                )
        })
        .collect();
    let of = |s: &str| {
        unicode_security::confusable_detection::skeleton(s)
            .collect::<String>()
            .to_lowercase()
    };
    [of(&bare), of(&bare.to_lowercase())]
}

/// The first of `existing` that looks like `name` without being it (ignoring case).
pub fn confusable_with<'a>(
    name: &str,
    existing: impl IntoIterator<Item = &'a str>,
) -> Option<&'a str> {
    let [a, b] = skeletons(name);
    existing.into_iter().find(|e| {
        let [c, d] = skeletons(e);
        e.to_lowercase() != name.to_lowercase() && (a == c || b == d)
    })
}

/// Checks a link given as metadata (`paper_url`, `code_url`): empty, or `http://` / `https://`.
///
/// # Errors
/// 422 naming the field.
pub fn check_link(field: &str, value: &str) -> Result<(), ApiError> {
    // Parsed as a browser would (url::Url): an http(s) link with a host; and written without
    // whitespace, control or format characters (U+202E, U+200B...), which the parser would
    // accept or escape but which make a link read as another on a page.
    let parsed = url::Url::parse(value).ok();
    let lower = value.to_ascii_lowercase();
    let ok = value.is_empty()
        || ((lower.starts_with("https://") || lower.starts_with("http://"))
            && value.len() <= 2048
            && parsed.is_some_and(|u| {
                matches!(u.scheme(), "http" | "https")
                    && u.host_str().is_some_and(|h| !h.is_empty())
            })
            && !value.chars().any(|c| {
                c.is_whitespace()
                    || c.is_control()
                    || matches!(c.general_category(), GeneralCategory::Format)
            }));
    if ok {
        Ok(())
    } else {
        Err(ApiError::Unprocessable(format!(
            "{field} must be an http:// or https:// link"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_alike_names_are_found_and_invisible_characters_refused() {
        assert_eq!(
            team_name("  Ｔｅａｍ  ").expect("valid"),
            "Team",
            "NFKC, trimmed"
        );
        for bad in [
            "Al\u{200B}pha",
            "Alpha\u{202E}",
            "\u{2066}x",
            "so\u{00AD}ft",
        ] {
            assert!(team_name(bad).is_err(), "{bad:?}");
        }
        assert_eq!(
            confusable_with("\u{0410}lpha", ["Alpha", "Beta"]),
            Some("Alpha")
        );
        assert_eq!(confusable_with("aIice", ["alice"]), Some("alice"));
        assert_eq!(
            confusable_with("ALPHA", ["alpha"]),
            None,
            "the same name, other case"
        );
        assert_eq!(confusable_with("Gamma", ["Alpha", "Beta"]), None);
        for near in ["Bravo.", "B r a v o", "B-r-a-v-o", "bravo!", "«Bravo»"] {
            assert_eq!(confusable_with(near, ["Bravo"]), Some("Bravo"), "{near}");
        }
        assert_eq!(
            confusable_with("Bravo+", ["Bravo"]),
            None,
            "a symbol counts"
        );
        assert_eq!(confusable_with("Bravo2", ["Bravo"]), None);
        assert!(check_link("paper_url", "https://arxiv.org/abs/1").is_ok());
        assert!(check_link("paper_url", "").is_ok());
        for bad in [
            "javascript:alert(1)",
            "ftp://x",
            "data:text/html,x",
            "https://x y",
            "https://",
            "https://example.org/\u{202E}fdp.exe",
            "https://exa\u{200B}mple.org/",
        ] {
            assert!(check_link("code_url", bad).is_err(), "{bad}");
        }
    }
}
