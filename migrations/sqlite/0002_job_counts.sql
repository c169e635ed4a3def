-- Jobs by state, kept current inside each transaction that changes a job's
-- state, so that status and progress read five rows instead of scanning the
-- job table: with one connection to the file, a scan of a million jobs would
-- stall every lease and completion behind it. Inserts are counted by the
-- store's insert path (one update per chunk rather than a trigger per row).

CREATE TABLE job_counts (
    state TEXT PRIMARY KEY,
    n INTEGER NOT NULL
) WITHOUT ROWID;

INSERT INTO job_counts (state, n)
SELECT s.state, (SELECT COUNT(*) FROM jobs WHERE jobs.state = s.state)
FROM (SELECT 'pending' AS state UNION ALL SELECT 'leased' UNION ALL SELECT 'done'
      UNION ALL SELECT 'failed' UNION ALL SELECT 'rejected') AS s;

CREATE TRIGGER jobs_count_state AFTER UPDATE OF state ON jobs
WHEN OLD.state <> NEW.state
BEGIN
    UPDATE job_counts SET n = n - 1 WHERE state = OLD.state;
    UPDATE job_counts SET n = n + 1 WHERE state = NEW.state;
END;
