-- Robustness compatibility modes (the official Robustness_Metric scripts' numbers, COMPAT.md):
-- a track's mode, and the mode of each scoring, so that rows scored under different modes are
-- never ranked together. Everything scored before has SPEC 3.6's numbers.
ALTER TABLE tracks ADD COLUMN robustness_mode TEXT NOT NULL DEFAULT 'spec'
    CHECK (robustness_mode IN ('spec', 'rm-head', 'rm-dec2024', 'rm-superloc'));
ALTER TABLE scorings ADD COLUMN robustness_mode TEXT NOT NULL DEFAULT 'spec';
