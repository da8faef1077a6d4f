-- Rank significance (SPEC 3.9): the level below which a track's rank differences are
-- significant (the Wilcoxon signed-rank test between entries); 0 turns the rank bounds off.
ALTER TABLE tracks ADD COLUMN significance_alpha REAL NOT NULL DEFAULT 0.05
    CHECK (significance_alpha >= 0 AND significance_alpha < 1);
