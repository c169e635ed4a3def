-- The Seeker's job table and results for PostgreSQL: one run per database
-- (or schema). Ids are the enumeration index of each candidate; times are ms
-- since the epoch. Designs and metrics are JSON text, as in SQLite, so both
-- backends return them byte for byte as written.

CREATE TABLE run (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    space_digest TEXT NOT NULL,
    spec TEXT NOT NULL,
    tests TEXT NOT NULL,
    metric_names TEXT NOT NULL,
    state TEXT NOT NULL DEFAULT 'running' CHECK (state IN ('running', 'paused', 'cancelled')),
    enumeration_complete BOOLEAN NOT NULL DEFAULT FALSE,
    created_ms BIGINT NOT NULL
);

CREATE TABLE workers (
    id BIGSERIAL PRIMARY KEY,
    name TEXT NOT NULL,
    threads INTEGER NOT NULL,
    registered_ms BIGINT NOT NULL,
    last_heartbeat_ms BIGINT NOT NULL
);

CREATE TABLE jobs (
    id BIGINT PRIMARY KEY,
    design TEXT NOT NULL,
    state TEXT NOT NULL DEFAULT 'pending'
        CHECK (state IN ('pending', 'leased', 'done', 'failed', 'rejected')),
    attempts INTEGER NOT NULL DEFAULT 0,
    lease_id TEXT,
    lease_expiry_ms BIGINT,
    worker_id BIGINT,
    last_error TEXT
);

CREATE INDEX jobs_pending ON jobs (id) WHERE state = 'pending';
CREATE INDEX jobs_leased_expiry ON jobs (lease_expiry_ms) WHERE state = 'leased';
CREATE INDEX jobs_leased_lease ON jobs (lease_id) WHERE state = 'leased';

CREATE TABLE results (
    job_id BIGINT NOT NULL UNIQUE REFERENCES jobs (id),
    metrics TEXT NOT NULL,
    recorded_ms BIGINT NOT NULL
);

CREATE TABLE survivors (
    job_id BIGINT PRIMARY KEY REFERENCES jobs (id)
);
