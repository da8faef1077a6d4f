-- Evaluator workers that reach the server over HTTP only (`slamboard worker --server URL`).
-- A worker token is stored as the SHA-256 of its secret, like an API token; `prefix` is its
-- recognisable start, shown in lists. A job claimed through the worker API records the token
-- that holds it: the worker may read only that job's files, and only while it holds it.
CREATE TABLE worker_tokens (
    id           INTEGER PRIMARY KEY,
    name         TEXT    NOT NULL,
    token_hash   TEXT    NOT NULL UNIQUE,
    prefix       TEXT    NOT NULL,
    created_by   INTEGER REFERENCES users (id),
    created_at   INTEGER NOT NULL,
    last_used_at INTEGER,
    revoked_at   INTEGER
);

ALTER TABLE jobs ADD COLUMN worker_token_id INTEGER REFERENCES worker_tokens (id);
