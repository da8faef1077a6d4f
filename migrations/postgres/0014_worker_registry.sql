-- Workers an operator can see and steer: a worker token may be limited to some tracks (a
-- comma-separated list of slugs; '' for every track), and every worker, database or HTTP,
-- reports itself in `workers` at each claim, heartbeat and completion (name, kind, version,
-- tracks, start, last contact, the job in hand).
ALTER TABLE worker_tokens ADD COLUMN tracks TEXT NOT NULL DEFAULT '';
CREATE TABLE workers (
    name            TEXT    PRIMARY KEY,
    kind            TEXT    NOT NULL CHECK (kind IN ('database', 'http')),
    version         TEXT    NOT NULL,
    tracks          TEXT    NOT NULL DEFAULT '',
    started_at      BIGINT  NOT NULL,
    last_contact_at BIGINT  NOT NULL,
    job             TEXT
);
