-- no-transaction
-- Final selection and after the deadline: `counted_entry = 'selected'` (a team's selected
-- submissions count, Kaggle's final selection) with `max_selected`; `post_challenge` tracks
-- accept submissions after `closes_at`, marked and ranked apart; `freeze_hours` stops the
-- public table changing in the last hours before the close. SQLite cannot alter a CHECK, so
-- `tracks` is rebuilt (the documented procedure: foreign keys off, outside a transaction,
-- then the copy in one transaction).
PRAGMA foreign_keys = OFF;
BEGIN;
CREATE TABLE tracks_new (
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
    counted_entry          TEXT    NOT NULL DEFAULT 'best' CHECK (counted_entry IN ('best', 'latest', 'selected')),
    diagnostics            TEXT    NOT NULL DEFAULT 'aggregate' CHECK (diagnostics IN ('aggregate', 'full')),
    averaging              TEXT    NOT NULL DEFAULT 'mean' CHECK (averaging IN ('mean', 'length_weighted')),
    align                  TEXT    NOT NULL DEFAULT 'se3' CHECK (align IN ('se3', 'sim3', 'none')),
    max_diff               REAL    NOT NULL DEFAULT 0.01,
    dt                     REAL    NOT NULL DEFAULT 0.2,
    gap_max                REAL    NOT NULL DEFAULT 1.0,
    max_poses              INTEGER NOT NULL DEFAULT 2000000,
    created_at             INTEGER NOT NULL,
    min_coverage           REAL    NOT NULL DEFAULT 0 CHECK (min_coverage >= 0 AND min_coverage <= 1),
    robustness_mode        TEXT    NOT NULL DEFAULT 'spec'
        CHECK (robustness_mode IN ('spec', 'rm-head', 'rm-dec2024', 'rm-superloc')),
    overview               TEXT    NOT NULL DEFAULT '',
    rules                  TEXT    NOT NULL DEFAULT '',
    evaluation             TEXT    NOT NULL DEFAULT '',
    submission_text        TEXT    NOT NULL DEFAULT '',
    require_rules          INTEGER NOT NULL DEFAULT 0,
    reveal_at              INTEGER,
    final_ranking          TEXT    NOT NULL DEFAULT 'all' CHECK (final_ranking IN ('all', 'private')),
    max_selected           INTEGER NOT NULL DEFAULT 2 CHECK (max_selected >= 1),
    post_challenge         INTEGER NOT NULL DEFAULT 0,
    freeze_hours           REAL    NOT NULL DEFAULT 0 CHECK (freeze_hours >= 0)
);
INSERT INTO tracks_new (id, slug, name, description, modality, opens_at, closes_at, visibility,
    leaderboard_visibility, daily_limit, total_limit, primary_metric, counted_entry, diagnostics,
    averaging, align, max_diff, dt, gap_max, max_poses, created_at, min_coverage, robustness_mode,
    overview, rules, evaluation, submission_text, require_rules, reveal_at, final_ranking)
SELECT id, slug, name, description, modality, opens_at, closes_at, visibility,
    leaderboard_visibility, daily_limit, total_limit, primary_metric, counted_entry, diagnostics,
    averaging, align, max_diff, dt, gap_max, max_poses, created_at, min_coverage, robustness_mode,
    overview, rules, evaluation, submission_text, require_rules, reveal_at, final_ranking
FROM tracks;
DROP TABLE tracks;
ALTER TABLE tracks_new RENAME TO tracks;
ALTER TABLE submissions ADD COLUMN selected INTEGER NOT NULL DEFAULT 0;
ALTER TABLE submissions ADD COLUMN post_challenge INTEGER NOT NULL DEFAULT 0;
COMMIT;
PRAGMA foreign_keys = ON;
