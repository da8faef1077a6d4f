-- Teams run their own part: what a team (or an organiser) changed on a submission after its
-- upload (its metadata, its withdrawal and return), each with who, when and the fields before
-- and after, shown to organisers and the team as the submission's history; and where each
-- sequence's sensor data can be downloaded (a link the organisers set, on the data page).
CREATE TABLE submission_edits (
    id            INTEGER PRIMARY KEY,
    submission_id TEXT    NOT NULL REFERENCES submissions (id),
    at            INTEGER NOT NULL,
    user_id       INTEGER REFERENCES users (id),
    actor         TEXT    NOT NULL,
    organiser     INTEGER NOT NULL DEFAULT 0,
    action        TEXT    NOT NULL CHECK (action IN ('metadata', 'withdrawn', 'restored')),
    changes       TEXT    NOT NULL
);
CREATE INDEX submission_edits_by_submission ON submission_edits (submission_id, id);
ALTER TABLE sequences ADD COLUMN data_url TEXT NOT NULL DEFAULT '';
