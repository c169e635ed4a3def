-- The Seeker's job table and results for SQLite: one run per database file.
-- Ids are the enumeration index of each candidate; times are ms since the epoch.

CREATE TABLE run (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    space_digest TEXT NOT NULL,
    spec TEXT NOT NULL,
    tests TEXT NOT NULL,
    metric_names TEXT NOT NULL,
    state TEXT NOT NULL DEFAULT 'running' CHECK (state IN ('running', 'paused', 'cancelled')),
    enumeration_complete INTEGER NOT NULL DEFAULT 0,
    created_ms INTEGER NOT NULL
);

CREATE TABLE workers (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    name TEXT NOT NULL,
    threads INTEGER NOT NULL,
    registered_ms INTEGER NOT NULL,
    last_heartbeat_ms INTEGER NOT NULL
);

CREATE TABLE jobs (
    id INTEGER PRIMARY KEY,
    design TEXT NOT NULL,
    state TEXT NOT NULL DEFAULT 'pending'
        CHECK (state IN ('pending', 'leased', 'done', 'failed', 'rejected')),
    attempts INTEGER NOT NULL DEFAULT 0,
    lease_id TEXT,
    lease_expiry_ms INTEGER,
    worker_id INTEGER,
    last_error TEXT
);

-- Leasing takes the lowest pending ids; the sweeper finds expired leases;
-- completion and heartbeat find a lease's jobs.
CREATE INDEX jobs_pending ON jobs (id) WHERE state = 'pending';
CREATE INDEX jobs_leased_expiry ON jobs (lease_expiry_ms) WHERE state = 'leased';
CREATE INDEX jobs_leased_lease ON jobs (lease_id) WHERE state = 'leased';

CREATE TABLE results (
    job_id INTEGER NOT NULL UNIQUE REFERENCES jobs (id),
    metrics TEXT NOT NULL,
    recorded_ms INTEGER NOT NULL
);

CREATE TABLE survivors (
    job_id INTEGER PRIMARY KEY REFERENCES jobs (id)
);
