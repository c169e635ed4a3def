-- Worker isolation: the workers the coordinator has quarantined (their
-- results did not fit the run's metrics), and which workers have failed
-- which job, so that a failure counts against a job only when another
-- worker fails it too. Numbered 0005 to leave 0003 and 0004 to other work.

CREATE TABLE worker_quarantine (
    worker_id BIGINT PRIMARY KEY REFERENCES workers (id),
    reason TEXT NOT NULL,
    since_ms BIGINT NOT NULL
);

CREATE TABLE job_failures (
    job_id BIGINT NOT NULL REFERENCES jobs (id),
    worker_id BIGINT NOT NULL,
    PRIMARY KEY (job_id, worker_id)
);
