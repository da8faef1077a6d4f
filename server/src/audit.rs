//! The audit log: every organiser action (settings, ground truths, rescoring, flags,
//! disqualifications, changes to users, the challenge's texts, announcements, worker tokens)
//! with who did it, when, and what changed (the fields before and after). The services that
//! make the changes record them here, so the API, the pages and `slamboard admin` all leave
//! the same entries; where the change is one transaction, its entry is written inside it.
//! Nobody can edit or delete an entry: the database refuses it (migration 0011's triggers),
//! and no route or command tries.

use serde::Serialize;
use serde_json::{Map, Value};

use crate::db::Ex;
use crate::db::audit::{self, AuditRow};
use crate::db::users::UserRow;

/// Who made a change: a user (the API or a page), or the command line on the server's own
/// machine (`slamboard admin`, the demo's seeding).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Actor {
    pub id: Option<i64>,
    pub name: String,
}

impl Actor {
    /// A signed-in user.
    pub fn user(u: &UserRow) -> Self {
        Self {
            id: Some(u.id),
            name: u.username.clone(),
        }
    }

    /// `slamboard admin` and the other commands run on the server's machine (`what` names it).
    pub fn command_line(what: &str) -> Self {
        Self {
            id: None,
            name: format!("({what})"),
        }
    }
}

/// One action to record: its name (`track.update`, `sequence.retire`, ...), the track's slug
/// where it concerns one, what it acted on (a slug, a submission or user id), and the fields
/// before and after (`Value::Null` for none: a creation has no before, a deletion no after).
#[derive(Debug, Clone)]
pub struct Action<'a> {
    pub action: &'static str,
    pub track: Option<&'a str>,
    pub target: String,
    pub before: Value,
    pub after: Value,
}

impl<'a> Action<'a> {
    /// An action on `target` with no fields yet.
    pub fn new(action: &'static str, track: Option<&'a str>, target: impl Into<String>) -> Self {
        Self {
            action,
            track,
            target: target.into(),
            before: Value::Null,
            after: Value::Null,
        }
    }

    /// Sets the fields before and after.
    #[must_use]
    pub fn change(mut self, before: Value, after: Value) -> Self {
        self.before = before;
        self.after = after;
        self
    }

    /// Sets the fields before and after to those of two states of one record that differ
    /// ([`diff`]).
    #[must_use]
    pub fn diff(self, before: &impl Serialize, after: &impl Serialize) -> Self {
        let (b, a) = diff(before, after);
        self.change(b, a)
    }
}

/// The top-level fields of two serialised states that differ, as two objects (`before`,
/// `after`) with the same keys.
pub fn diff(before: &impl Serialize, after: &impl Serialize) -> (Value, Value) {
    let as_map = |v: Value| match v {
        Value::Object(m) => m,
        other => Map::from_iter([("value".to_owned(), other)]),
    };
    let to_value = |v: Result<Value, serde_json::Error>| v.unwrap_or(Value::Null);
    let b = as_map(to_value(serde_json::to_value(before)));
    let a = as_map(to_value(serde_json::to_value(after)));
    let mut out_b = Map::new();
    let mut out_a = Map::new();
    for (k, bv) in &b {
        let av = a.get(k).cloned().unwrap_or(Value::Null);
        if *bv != av {
            out_b.insert(k.clone(), bv.clone());
            out_a.insert(k.clone(), av);
        }
    }
    for (k, av) in &a {
        if !b.contains_key(k) {
            out_b.insert(k.clone(), Value::Null);
            out_a.insert(k.clone(), av.clone());
        }
    }
    (Value::Object(out_b), Value::Object(out_a))
}

/// Appends `action` by `actor` at `now` (inside the change's transaction where there is one).
///
/// # Errors
/// Database errors.
pub async fn record(
    ex: impl Into<Ex<'_>>,
    actor: &Actor,
    now: i64,
    action: Action<'_>,
) -> Result<i64, sqlx::Error> {
    let json = |v: Value| (!v.is_null()).then(|| v.to_string());
    audit::insert(
        ex,
        &AuditRow {
            id: 0,
            at: now,
            actor_id: actor.id,
            actor: actor.name.clone(),
            action: action.action.to_owned(),
            track: action.track.map(str::to_owned),
            target: action.target,
            before: json(action.before),
            after: json(action.after),
        },
    )
    .await
}

/// Query of the audit log: one track's entries, older than an id, how many.
#[derive(Debug, Default, serde::Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct AuditQuery {
    /// Only this track's entries (its slug).
    pub track: Option<String>,
    /// Only entries older than this id (the last id of the previous page).
    pub before: Option<i64>,
    /// How many, at most 500 (50 by default).
    pub limit: Option<i64>,
}

/// One audit entry: who, when, what, and the fields before and after.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct AuditEntry {
    pub id: i64,
    pub at: String,
    /// The actor's username when the entry was written (`(slamboard admin)` for the command
    /// line). A deleted account's name can be registered again: `actor_id` tells accounts apart.
    pub actor: String,
    /// The actor's account, `null` for the command line.
    pub actor_id: Option<i64>,
    pub action: String,
    pub track: Option<String>,
    pub target: String,
    /// The fields before (`null` for a creation).
    #[schema(value_type = Option<Object>)]
    pub before: serde_json::Value,
    /// The fields after (`null` for a deletion).
    #[schema(value_type = Option<Object>)]
    pub after: serde_json::Value,
}

impl From<crate::db::audit::AuditRow> for AuditEntry {
    fn from(r: crate::db::audit::AuditRow) -> Self {
        let json = |t: Option<String>| {
            t.and_then(|t| serde_json::from_str(&t).ok())
                .unwrap_or(serde_json::Value::Null)
        };
        Self {
            id: r.id,
            at: crate::clock::rfc3339(r.at),
            actor: r.actor,
            actor_id: r.actor_id,
            action: r.action,
            track: r.track,
            target: r.target,
            before: json(r.before),
            after: json(r.after),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn a_diff_keeps_only_the_fields_that_changed() {
        let (b, a) = diff(
            &json!({"name": "A", "dt": 0.2, "kept": 1}),
            &json!({"name": "B", "dt": 0.2, "kept": 1, "new": true}),
        );
        assert_eq!(b, json!({"name": "A", "new": null}));
        assert_eq!(a, json!({"name": "B", "new": true}));
        let (b, a) = diff(&json!({"x": 1}), &json!({"x": 1}));
        assert_eq!((b, a), (json!({}), json!({})));
    }
}
