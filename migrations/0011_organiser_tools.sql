-- Organiser tools: sequences in an organiser's order and retired ones (kept with their results,
-- left out of ranking), archived tracks (read-only, still public), disabled users, teams
-- disqualified on a track, and the audit log of organiser actions. The audit log is
-- append-only: triggers refuse every UPDATE and DELETE of it, whoever sends them.
ALTER TABLE sequences ADD COLUMN position INTEGER NOT NULL DEFAULT 0;
ALTER TABLE sequences ADD COLUMN retired INTEGER NOT NULL DEFAULT 0;
UPDATE sequences SET position = (
    SELECT COUNT(*) FROM sequences s2 WHERE s2.track_id = sequences.track_id AND s2.id <= sequences.id
);
ALTER TABLE tracks ADD COLUMN archived INTEGER NOT NULL DEFAULT 0;
ALTER TABLE users ADD COLUMN disabled_at INTEGER;

CREATE TABLE disqualifications (
    track_id   INTEGER NOT NULL REFERENCES tracks (id),
    team_id    INTEGER NOT NULL REFERENCES teams (id),
    reason     TEXT    NOT NULL,
    created_by INTEGER REFERENCES users (id),
    created_at INTEGER NOT NULL,
    PRIMARY KEY (track_id, team_id)
);

-- `actor` is the username at the time (`actor_id` NULL: the command line); `track` the
-- slug at the time (no reference, so that a deleted track's entries stay); `before` and
-- `after` JSON objects of the fields that changed.
CREATE TABLE audit_log (
    id        INTEGER PRIMARY KEY,
    at        INTEGER NOT NULL,
    actor_id  INTEGER REFERENCES users (id),
    actor     TEXT    NOT NULL,
    action    TEXT    NOT NULL,
    track     TEXT,
    target    TEXT    NOT NULL DEFAULT '',
    before    TEXT,
    after     TEXT
);
CREATE INDEX audit_log_by_track ON audit_log (track, id);
CREATE TRIGGER audit_log_no_update BEFORE UPDATE ON audit_log
BEGIN
    SELECT RAISE(ABORT, 'the audit log is append-only');
END;
CREATE TRIGGER audit_log_no_delete BEFORE DELETE ON audit_log
BEGIN
    SELECT RAISE(ABORT, 'the audit log is append-only');
END;
