-- Rate limits shared by every process of a deployment (used on PostgreSQL; SQLite deployments
-- run one server process and keep their limits in memory). One row per key: the GCRA
-- "theoretical arrival time" of the key's next event, milliseconds since the epoch. A row
-- whose time has passed is the same as no row, and is deleted now and then.
CREATE TABLE rate_limits (
    key TEXT PRIMARY KEY,
    tat_ms INTEGER NOT NULL
);
