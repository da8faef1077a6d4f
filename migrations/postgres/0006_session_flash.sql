-- A one-time message of a web session: what a form post leaves for the page it redirects to
-- (post-redirect-get), such as a new token that is shown once. Read and cleared by that page;
-- ignored once older than a few minutes.
ALTER TABLE sessions ADD COLUMN flash TEXT;
ALTER TABLE sessions ADD COLUMN flash_at BIGINT;
