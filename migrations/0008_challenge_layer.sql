-- The challenge around the tracks: each track's Markdown texts and whether its rules must be
-- accepted before an upload; who accepted a track's rules for a team, and when; the
-- organisers' announcements (optionally for one track). The challenge's own texts and its
-- timeline live in `settings` (challenge_name, challenge_overview, ..., challenge_timeline).
ALTER TABLE tracks ADD COLUMN overview TEXT NOT NULL DEFAULT '';
ALTER TABLE tracks ADD COLUMN rules TEXT NOT NULL DEFAULT '';
ALTER TABLE tracks ADD COLUMN evaluation TEXT NOT NULL DEFAULT '';
ALTER TABLE tracks ADD COLUMN submission_text TEXT NOT NULL DEFAULT '';
ALTER TABLE tracks ADD COLUMN require_rules INTEGER NOT NULL DEFAULT 0;

CREATE TABLE rules_acceptances (
    team_id     INTEGER NOT NULL REFERENCES teams (id),
    track_id    INTEGER NOT NULL REFERENCES tracks (id),
    user_id     INTEGER NOT NULL REFERENCES users (id),
    accepted_at INTEGER NOT NULL,
    PRIMARY KEY (team_id, track_id)
);

CREATE TABLE announcements (
    id         INTEGER PRIMARY KEY,
    track_id   INTEGER REFERENCES tracks (id),
    title      TEXT    NOT NULL,
    body       TEXT    NOT NULL,
    created_by INTEGER REFERENCES users (id),
    created_at INTEGER NOT NULL
);
CREATE INDEX announcements_by_time ON announcements (created_at);
