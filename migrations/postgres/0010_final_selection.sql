-- Final selection and after the deadline: `counted_entry = 'selected'` (a team's selected
-- submissions count, Kaggle's final selection) with `max_selected`; `post_challenge` tracks
-- accept submissions after `closes_at`, marked and ranked apart; `freeze_hours` stops the
-- public table changing in the last hours before the close.
ALTER TABLE tracks DROP CONSTRAINT tracks_counted_entry_check;
ALTER TABLE tracks ADD CONSTRAINT tracks_counted_entry_check
    CHECK (counted_entry IN ('best', 'latest', 'selected'));
ALTER TABLE tracks ADD COLUMN max_selected BIGINT NOT NULL DEFAULT 2 CHECK (max_selected >= 1);
ALTER TABLE tracks ADD COLUMN post_challenge BOOLEAN NOT NULL DEFAULT FALSE;
ALTER TABLE tracks ADD COLUMN freeze_hours DOUBLE PRECISION NOT NULL DEFAULT 0 CHECK (freeze_hours >= 0);
ALTER TABLE submissions ADD COLUMN selected BOOLEAN NOT NULL DEFAULT FALSE;
ALTER TABLE submissions ADD COLUMN post_challenge BOOLEAN NOT NULL DEFAULT FALSE;
