//! The challenge's pages: `/rules`, `/evaluation`, `/announcements` and its Atom feed, and the
//! rules acceptance of the submit page. The home page (in `public`) shows the overview,
//! timeline and announcements.

use axum::extract::{Path, State};
use axum::http::{HeaderMap, header};
use axum::response::IntoResponse;

use super::{PageResult, PageUser, render, see_other};
use crate::challenge;
use crate::db::{announcements, tracks};
use crate::error::ApiError;
use crate::markdown;
use crate::state::AppState;
use crate::tracks::visible_track;

/// Announcements for a page: title, date, the body as sanitised HTML, the track.
pub async fn for_page(
    state: &AppState,
    track_id: Option<i64>,
    organiser: bool,
    limit: i64,
) -> Result<Vec<minijinja::Value>, ApiError> {
    Ok(announcements::list(&state.db, track_id, organiser, limit)
        .await?
        .into_iter()
        .map(|a| {
            minijinja::context! {
                id => a.id, title => a.title, at => a.created_at, track => a.track_slug,
                html => minijinja::Value::from_safe_string(markdown::render(&a.body)),
            }
        })
        .collect())
}

/// The visible tracks with one of their texts rendered (those that have it).
async fn track_texts(
    state: &AppState,
    organiser: bool,
    pick: impl Fn(&crate::db::tracks::TrackRow) -> Vec<(&'static str, String)>,
) -> Result<Vec<minijinja::Value>, ApiError> {
    Ok(tracks::list(&state.db, organiser)
        .await?
        .iter()
        .filter_map(|t| {
            let sections: Vec<_> = pick(t)
                .into_iter()
                .filter(|(_, text)| !text.trim().is_empty())
                .map(|(title, text)| minijinja::context! { title => title, html => minijinja::Value::from_safe_string(markdown::render(&text)) })
                .collect();
            (!sections.is_empty() || t.require_rules).then(|| {
                minijinja::context! { slug => t.slug, name => t.name, require_rules => t.require_rules, sections => sections }
            })
        })
        .collect())
}

/// `GET /rules`: the challenge's rules, then each track's.
pub async fn rules(State(state): State<AppState>, user: PageUser) -> PageResult {
    let c = challenge::get(&state).await?;
    let tracks = track_texts(&state, user.is_organiser(), |t| {
        vec![("Rules", t.rules.clone())]
    })
    .await?;
    let ctx = minijinja::context! {
        page => "rules", title => "Rules", challenge => c.name, discussion_url => c.discussion_url,
        sections => [minijinja::context! { title => "", html => minijinja::Value::from_safe_string(markdown::render(&c.rules)) }],
        empty => c.rules.trim().is_empty(),
        tracks => tracks,
    };
    Ok(render("text.html", &user, ctx)?.into_response())
}

/// `GET /evaluation`: how entries are evaluated and how to submit, for the challenge and each
/// track.
pub async fn evaluation(
    State(state): State<AppState>,
    user: PageUser,
    headers: HeaderMap,
) -> PageResult {
    let c = challenge::get(&state).await?;
    let tracks = track_texts(&state, user.is_organiser(), |t| {
        vec![
            ("Evaluation", t.evaluation.clone()),
            ("How to submit", t.submission_text.clone()),
        ]
    })
    .await?;
    let sections: Vec<_> = [("", &c.evaluation), ("How to submit", &c.submission)]
        .into_iter()
        .filter(|(_, text)| !text.trim().is_empty())
        .map(|(title, text)| minijinja::context! { title => title, html => minijinja::Value::from_safe_string(markdown::render(text)) })
        .collect();
    let ctx = minijinja::context! {
        page => "evaluation", title => "Evaluation", challenge => c.name, site => site(&state, &headers),
        discussion_url => c.discussion_url,
        empty => sections.is_empty(),
        sections => sections,
        tracks => tracks.into_iter().collect::<Vec<_>>(),
    };
    Ok(render("text.html", &user, ctx)?.into_response())
}

/// The site's address for absolute links: the public URL, else this request's host.
pub(crate) fn site(state: &AppState, headers: &HeaderMap) -> String {
    match &state.config.public_url {
        Some(u) => u.origin().to_owned(),
        None => format!(
            "http://{}",
            headers
                .get(header::HOST)
                .and_then(|v| v.to_str().ok())
                .filter(|h| h
                    .bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b".-:[]".contains(&b)))
                .unwrap_or("localhost")
        ),
    }
}

/// How many announcements `/announcements` and its feed show: the newest.
const ANNOUNCEMENTS_SHOWN: i64 = 50;

/// `GET /announcements`: the newest announcements of the challenge and its public tracks, each
/// at its anchor `#a-<id>` (the feed's entries point there).
pub async fn announcements_page(State(state): State<AppState>, user: PageUser) -> PageResult {
    let c = challenge::get(&state).await?;
    let list = for_page(&state, None, false, ANNOUNCEMENTS_SHOWN).await?;
    let ctx = minijinja::context! { challenge => c.name, announcements => list, discussion_url => c.discussion_url };
    Ok(render("announcements.html", &user, ctx)?.into_response())
}

/// `GET /announcements/{id}`: one announcement on a page of its own (the feed's entries link
/// here); a hidden track's is a 404 except for organisers.
pub async fn announcement_page(
    State(state): State<AppState>,
    user: PageUser,
    axum::extract::Path(id): axum::extract::Path<String>,
) -> PageResult {
    let c = challenge::get(&state).await?;
    let not_found = || ApiError::NotFound("there is no such announcement".into());
    let id: i64 = id.parse().map_err(|_| not_found())?;
    let a = announcements::by_id(&state.db, id, user.is_organiser())
        .await?
        .ok_or_else(not_found)?;
    let ctx = minijinja::context! {
        challenge => c.name, discussion_url => c.discussion_url,
        a => minijinja::context! {
            id => a.id, title => a.title, at => a.created_at, track => a.track_slug,
            html => minijinja::Value::from_safe_string(markdown::render(&a.body)),
        },
    };
    Ok(render("announcement.html", &user, ctx)?.into_response())
}

/// `GET /announcements.atom`: the newest 50 announcements (of the challenge and the public
/// tracks) as an Atom feed, bodies as sanitised HTML. Each entry's id is its place on
/// `/announcements`, its link its own page `/announcements/{id}`; its author is the challenge's organisers; relative links in a body resolve
/// against the site (`xml:base`).
pub async fn feed(State(state): State<AppState>, headers: HeaderMap) -> PageResult {
    use atom_syndication::{Content, Entry, Feed, Link, Person, Text};
    let c = challenge::get(&state).await?;
    let base = site(&state, &headers);
    let rows = announcements::list(&state.db, None, false, ANNOUNCEMENTS_SHOWN).await?;
    let organisers = Person {
        name: format!("The organisers of {}", c.name),
        uri: Some(format!("{base}/")),
        ..Person::default()
    };
    let time = |ms: i64| {
        chrono::DateTime::from_timestamp_millis(ms)
            .unwrap_or_default()
            .fixed_offset()
    };
    let link = |href: String, rel: &str| {
        let mut l = Link::default();
        l.set_href(href);
        l.set_rel(rel);
        l
    };
    let entries: Vec<Entry> = rows
        .iter()
        .map(|a| {
            let mut e = Entry::default();
            // The id stays the entry's anchor on the announcements page (feed readers know
            // entries by it); the link is its own page.
            e.set_title(Text::plain(a.title.clone()));
            e.set_id(format!("{base}/announcements#a-{}", a.id));
            e.set_updated(time(a.created_at));
            e.set_published(Some(time(a.created_at)));
            let mut links = vec![link(format!("{base}/announcements/{}", a.id), "alternate")];
            if let Some(slug) = &a.track_slug {
                links.push(link(format!("{base}/tracks/{slug}"), "related"));
            }
            e.set_links(links);
            e.set_authors(vec![organisers.clone()]);
            let mut content = Content::default();
            content.set_base(Some(format!("{base}/")));
            content.set_content_type(Some("html".to_owned()));
            content.set_value(Some(markdown::render(&a.body)));
            e.set_content(Some(content));
            e
        })
        .collect();
    let mut f = Feed::default();
    f.set_title(Text::plain(format!("{}: announcements", c.name)));
    f.set_id(format!("{base}/announcements.atom"));
    f.set_updated(time(rows.first().map_or(0, |a| a.created_at)));
    f.set_links(vec![
        link(format!("{base}/announcements.atom"), "self"),
        link(format!("{base}/announcements"), "alternate"),
    ]);
    f.set_authors(vec![organisers]);
    f.set_entries(entries);
    Ok((
        [(header::CONTENT_TYPE, "application/atom+xml; charset=utf-8")],
        f.to_string(),
    )
        .into_response())
}

/// `POST /tracks/{track}/accept-rules`: the submit page's check box.
pub async fn accept(
    State(state): State<AppState>,
    user: PageUser,
    Path(slug): Path<String>,
    axum::Form(f): axum::Form<std::collections::HashMap<String, String>>,
) -> PageResult {
    let who = user.require_team()?;
    let track = visible_track(&state, &slug, who.user.is_organiser).await?;
    if f.get("accept").is_none_or(|v| v.is_empty()) {
        return Err(ApiError::Unprocessable("tick the box to accept the rules".into()).into());
    }
    challenge::accept_rules(&state, &who, &track).await?;
    user.stash(&state, "notice", "Rules accepted for your team.")
        .await?;
    Ok(see_other(&format!("/tracks/{slug}/submit")))
}
