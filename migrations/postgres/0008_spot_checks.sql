-- Spot checks (issue #27): a result chosen for a check is evaluated again
-- by another worker, and the two must agree bit for bit (the simulator is
-- deterministic). One row per checked job. `stage` says which opinion is
-- wanted: 'second' from any worker but the first, 'third' (after the
-- second disagreed) from a worker that is neither, 'closed' once decided.
-- A check is leased like a job (`lease_id`, `lease_expiry_ms`,
-- `checker`), but in its own table, so that the job table's states and
-- counts stay those of the candidates. `verdict`: 'agreed', 'convicted'
-- (the third opinion named the worker that lied; `note` says which),
-- 'unresolved' (three different answers), or 'unchecked' (no other worker
-- was there to make it, or its evaluations kept failing). The rules are
-- the coordinator's (seeker/coordinator/src/checks.rs).

CREATE TABLE spot_checks (
    job_id BIGINT PRIMARY KEY REFERENCES jobs (id),
    reason TEXT NOT NULL CHECK (reason IN ('sample', 'front')),
    first_worker BIGINT NOT NULL,
    stage TEXT NOT NULL DEFAULT 'second' CHECK (stage IN ('second', 'third', 'closed')),
    lease_id TEXT,
    lease_expiry_ms BIGINT,
    checker BIGINT,
    attempts INTEGER NOT NULL DEFAULT 0,
    second_worker BIGINT,
    second_metrics TEXT,
    verdict TEXT CHECK (verdict IN ('agreed', 'convicted', 'unresolved', 'unchecked')),
    note TEXT,
    created_ms BIGINT NOT NULL
);

CREATE INDEX spot_checks_open ON spot_checks (job_id) WHERE stage <> 'closed';
CREATE INDEX spot_checks_lease ON spot_checks (lease_id) WHERE lease_id IS NOT NULL;
