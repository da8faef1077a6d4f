-- The public/private split of a track's sequences (Kaggle's public and private leaderboard):
-- until the track's reveal time only the public sequences are shown and ranked; afterwards the
-- final leaderboard ranks on all sequences or on the private ones only.
ALTER TABLE sequences ADD COLUMN split TEXT NOT NULL DEFAULT 'public'
    CHECK (split IN ('public', 'private'));
ALTER TABLE tracks ADD COLUMN reveal_at INTEGER;
ALTER TABLE tracks ADD COLUMN final_ranking TEXT NOT NULL DEFAULT 'all'
    CHECK (final_ranking IN ('all', 'private'));
