-- Accounts, teams and e-mail: an address per user (verified by a link; unique whatever its
-- case), deleted (anonymised) users, notification choices with the key of their unsubscribe
-- links, team captains (for existing teams the earliest member) and renames awaiting an
-- organiser, single-use account links (verification, password reset; stored as SHA-256), the
-- outbox of mail to send (a mail is kept until the SMTP server takes it; its body is cleared
-- then), and the deadline reminders already sent.
ALTER TABLE users ADD COLUMN email TEXT;
ALTER TABLE users ADD COLUMN email_verified_at INTEGER;
ALTER TABLE users ADD COLUMN deleted_at INTEGER;
ALTER TABLE users ADD COLUMN notify_results INTEGER NOT NULL DEFAULT 0;
ALTER TABLE users ADD COLUMN notify_deadlines INTEGER NOT NULL DEFAULT 0;
ALTER TABLE users ADD COLUMN notify_announcements INTEGER NOT NULL DEFAULT 0;
ALTER TABLE users ADD COLUMN notify_key TEXT;
CREATE UNIQUE INDEX users_email ON users (lower(email)) WHERE email IS NOT NULL;
CREATE UNIQUE INDEX users_notify_key ON users (notify_key) WHERE notify_key IS NOT NULL;

ALTER TABLE teams ADD COLUMN captain_id INTEGER REFERENCES users (id);
ALTER TABLE teams ADD COLUMN pending_name TEXT;
UPDATE teams SET captain_id = (
    SELECT m.user_id FROM team_members m WHERE m.team_id = teams.id
    ORDER BY m.joined_at, m.user_id LIMIT 1
);

CREATE TABLE account_links (
    token_hash TEXT    PRIMARY KEY,
    user_id    INTEGER NOT NULL REFERENCES users (id),
    purpose    TEXT    NOT NULL,
    email      TEXT,
    created_at INTEGER NOT NULL,
    expires_at INTEGER NOT NULL,
    used_at    INTEGER
);
CREATE INDEX account_links_user ON account_links (user_id);

CREATE TABLE mail_outbox (
    id              INTEGER PRIMARY KEY,
    recipient       TEXT    NOT NULL,
    subject         TEXT    NOT NULL,
    body            TEXT    NOT NULL,
    unsubscribe     TEXT,
    created_at      INTEGER NOT NULL,
    next_attempt_at INTEGER NOT NULL,
    attempts        INTEGER NOT NULL DEFAULT 0,
    sent_at         INTEGER,
    last_error      TEXT
);
CREATE INDEX mail_outbox_due ON mail_outbox (next_attempt_at) WHERE sent_at IS NULL;

CREATE TABLE deadline_notices (
    track_id  INTEGER NOT NULL REFERENCES tracks (id),
    closes_at INTEGER NOT NULL,
    sent_at   INTEGER NOT NULL,
    PRIMARY KEY (track_id, closes_at)
);
