-- slamboard schema. Times are INTEGER milliseconds since the Unix epoch, UTC.

CREATE TABLE settings (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);

CREATE TABLE users (
    id            INTEGER PRIMARY KEY,
    username      TEXT    NOT NULL UNIQUE,
    password_hash TEXT    NOT NULL,
    is_organiser  INTEGER NOT NULL DEFAULT 0,
    created_at    INTEGER NOT NULL
);

CREATE TABLE teams (
    id          INTEGER PRIMARY KEY,
    name        TEXT    NOT NULL UNIQUE COLLATE NOCASE,
    invite_code TEXT    NOT NULL,
    created_at  INTEGER NOT NULL
);

-- A user belongs to at most one team (UNIQUE user_id).
CREATE TABLE team_members (
    team_id   INTEGER NOT NULL REFERENCES teams (id),
    user_id   INTEGER NOT NULL UNIQUE REFERENCES users (id),
    joined_at INTEGER NOT NULL,
    PRIMARY KEY (team_id, user_id)
);

CREATE TABLE api_tokens (
    id           INTEGER PRIMARY KEY,
    user_id      INTEGER NOT NULL REFERENCES users (id),
    token_hash   TEXT    NOT NULL UNIQUE,
    prefix       TEXT    NOT NULL,
    created_at   INTEGER NOT NULL,
    last_used_at INTEGER,
    revoked_at   INTEGER
);

CREATE TABLE tracks (
    id                     INTEGER PRIMARY KEY,
    slug                   TEXT    NOT NULL UNIQUE,
    name                   TEXT    NOT NULL,
    description            TEXT    NOT NULL DEFAULT '',
    modality               TEXT    NOT NULL DEFAULT '',
    opens_at               INTEGER,
    closes_at              INTEGER,
    visibility             TEXT    NOT NULL DEFAULT 'public' CHECK (visibility IN ('public', 'hidden')),
    leaderboard_visibility TEXT    NOT NULL DEFAULT 'public' CHECK (leaderboard_visibility IN ('public', 'hidden')),
    daily_limit            INTEGER,
    total_limit            INTEGER,
    primary_metric         TEXT    NOT NULL DEFAULT 'ate' CHECK (primary_metric IN ('ate', 'r_p', 'r_r')),
    counted_entry          TEXT    NOT NULL DEFAULT 'best' CHECK (counted_entry IN ('best', 'latest')),
    diagnostics            TEXT    NOT NULL DEFAULT 'aggregate' CHECK (diagnostics IN ('aggregate', 'full')),
    averaging              TEXT    NOT NULL DEFAULT 'mean' CHECK (averaging IN ('mean', 'length_weighted')),
    align                  TEXT    NOT NULL DEFAULT 'se3' CHECK (align IN ('se3', 'sim3', 'none')),
    max_diff               REAL    NOT NULL DEFAULT 0.01,
    dt                     REAL    NOT NULL DEFAULT 0.2,
    gap_max                REAL    NOT NULL DEFAULT 1.0,
    max_poses              INTEGER NOT NULL DEFAULT 2000000,
    created_at             INTEGER NOT NULL
);

CREATE TABLE sequences (
    id           INTEGER PRIMARY KEY,
    track_id     INTEGER NOT NULL REFERENCES tracks (id),
    slug         TEXT    NOT NULL,
    name         TEXT    NOT NULL,
    category     TEXT    NOT NULL DEFAULT '',
    description  TEXT    NOT NULL DEFAULT '',
    gt_format    TEXT    NOT NULL,
    gt_sha256    TEXT    NOT NULL,
    times_sha256 TEXT,
    poses        INTEGER NOT NULL,
    duration_s   REAL,
    length_m     REAL    NOT NULL,
    created_at   INTEGER NOT NULL,
    UNIQUE (track_id, slug)
);

CREATE TABLE submissions (
    id                TEXT    PRIMARY KEY,
    track_id          INTEGER NOT NULL REFERENCES tracks (id),
    team_id           INTEGER NOT NULL REFERENCES teams (id),
    user_id           INTEGER NOT NULL REFERENCES users (id),
    method            TEXT    NOT NULL,
    description       TEXT    NOT NULL DEFAULT '',
    paper_url         TEXT    NOT NULL DEFAULT '',
    code_url          TEXT    NOT NULL DEFAULT '',
    odometry_type     TEXT    NOT NULL DEFAULT '',
    sensors           TEXT    NOT NULL DEFAULT '',
    hardware          TEXT    NOT NULL DEFAULT '',
    runtime_ms        TEXT    NOT NULL DEFAULT '',
    cpu_gpu           TEXT    NOT NULL DEFAULT '',
    ram               TEXT    NOT NULL DEFAULT '',
    status            TEXT    NOT NULL CHECK (status IN ('queued', 'running', 'done', 'failed', 'cancelled')),
    error             TEXT,
    hidden            INTEGER NOT NULL DEFAULT 0,
    baseline          INTEGER NOT NULL DEFAULT 0,
    flagged           INTEGER NOT NULL DEFAULT 0,
    idempotency_key   TEXT,
    created_at        INTEGER NOT NULL,
    started_at        INTEGER,
    finished_at       INTEGER,
    evaluator_version TEXT,
    UNIQUE (team_id, idempotency_key)
);
CREATE INDEX submissions_by_track ON submissions (track_id, status);
CREATE INDEX submissions_by_team ON submissions (team_id, created_at);

-- The uploaded file of each sequence of a submission (content-addressed in the file store).
CREATE TABLE submission_files (
    submission_id TEXT    NOT NULL REFERENCES submissions (id),
    sequence_id   INTEGER NOT NULL REFERENCES sequences (id),
    file_name     TEXT    NOT NULL,
    format        TEXT    NOT NULL,
    sha256        TEXT    NOT NULL,
    PRIMARY KEY (submission_id, sequence_id)
);

-- One result per (submission, sequence) that had a file: the metrics or the error.
CREATE TABLE results (
    submission_id     TEXT    NOT NULL REFERENCES submissions (id),
    sequence_id       INTEGER NOT NULL REFERENCES sequences (id),
    status            TEXT    NOT NULL CHECK (status IN ('done', 'failed')),
    error             TEXT,
    ate               REAL,
    r_p               REAL,
    r_r               REAL,
    report            TEXT,
    params            TEXT    NOT NULL,
    evaluator_version TEXT    NOT NULL,
    created_at        INTEGER NOT NULL,
    PRIMARY KEY (submission_id, sequence_id)
);

-- The durable queue: one job per submission. `lease_token` is the fencing token: it grows at
-- every claim, and a completion must carry the current one.
CREATE TABLE jobs (
    submission_id    TEXT    PRIMARY KEY REFERENCES submissions (id),
    state            TEXT    NOT NULL CHECK (state IN ('queued', 'running', 'done', 'failed', 'cancelled')),
    attempts         INTEGER NOT NULL DEFAULT 0,
    lease_token      INTEGER NOT NULL DEFAULT 0,
    lease_expires_at INTEGER,
    worker           TEXT,
    last_error       TEXT,
    enqueued_at      INTEGER NOT NULL,
    started_at       INTEGER,
    finished_at      INTEGER
);
CREATE INDEX jobs_by_state ON jobs (state, enqueued_at);

-- Web sessions (server-side), for the browser pages.
CREATE TABLE sessions (
    id_hash     TEXT    PRIMARY KEY,
    user_id     INTEGER NOT NULL REFERENCES users (id),
    created_at  INTEGER NOT NULL,
    last_seen_at INTEGER NOT NULL
);
