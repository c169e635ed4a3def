-- The run's owner: the one seeker that may serve the run and write its
-- results and survivors. A seeker takes the row when it is free or its lease
-- has lapsed (`expires_ms` passed; a clean exit sets it to 0), renews the
-- lease while it runs, and every takeover adds one to `epoch`, the fencing
-- token its writes are checked against (seeker/src/store/owner.rs). The row
-- is never deleted, so the epoch only grows.

CREATE TABLE run_owner (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    owner_id TEXT NOT NULL,
    host TEXT NOT NULL,
    pid BIGINT NOT NULL,
    -- The boot and process namespace of the owner's kernel: a seeker on the
    -- same kernel can tell for sure whether the owner's process still exists.
    process_ns TEXT NOT NULL,
    address TEXT NOT NULL,
    epoch BIGINT NOT NULL,
    since_ms BIGINT NOT NULL,
    renewed_ms BIGINT NOT NULL,
    expires_ms BIGINT NOT NULL
);
