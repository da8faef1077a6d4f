-- A team withdraws one of its own submissions from the leaderboard (a tried sample, a wrong
-- upload), and may put it back; apart from `hidden`, which only organisers set and clear.
ALTER TABLE submissions ADD COLUMN withdrawn INTEGER NOT NULL DEFAULT 0;
