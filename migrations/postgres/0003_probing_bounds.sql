-- The PostgreSQL twin of ../0003_probing_bounds.sql.

-- Bounds on what a team can learn about hidden ground truth from its scores (SECURITY.md,
-- "What a submission reveals").
--
-- `min_coverage`: a sequence is scored only when the estimate covers at least this share of
-- it (SPEC 3.6's coverage); new tracks get 0.5 from the application, tracks that exist keep
-- scoring as before (0: no floor).
ALTER TABLE tracks ADD COLUMN min_coverage DOUBLE PRECISION NOT NULL DEFAULT 0 CHECK (min_coverage >= 0 AND min_coverage <= 1);

-- A failed result's message comes in two forms: `error`, which holds no number derived from
-- the ground truth (what teams and visitors read on `aggregate` tracks), and
-- `error_detail`, the full diagnosis for organisers and `full` tracks (NULL: the same as
-- `error`).
ALTER TABLE results ADD COLUMN error_detail TEXT;
