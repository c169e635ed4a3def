-- Jobs by state without scanning the job table. A single counter row per
-- state would serialize every lease and completion on its row lock, so the
-- counts are a ledger instead: each statement that inserts jobs or changes
-- their states appends one row per state it changed (its net change) to
-- job_count_deltas, in the same transaction, from a statement-level trigger
-- over the transition tables. Appending takes no lock another writer waits
-- on. Reading folds the deltas into job_count_totals (under an advisory
-- lock, see seeker/src/store/postgres.rs) and sums the two, so its cost
-- follows the number of state-changing statements since the last read,
-- never the number of jobs.

CREATE TABLE job_count_totals (
    state TEXT PRIMARY KEY,
    n BIGINT NOT NULL
);

CREATE TABLE job_count_deltas (
    state TEXT NOT NULL,
    n BIGINT NOT NULL
);

INSERT INTO job_count_totals (state, n)
SELECT s.state, (SELECT COUNT(*) FROM jobs WHERE jobs.state = s.state)
FROM unnest(ARRAY['pending', 'leased', 'done', 'failed', 'rejected']) AS s(state);

CREATE FUNCTION jobs_count_changes() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    IF TG_OP = 'INSERT' THEN
        INSERT INTO job_count_deltas (state, n)
        SELECT state, COUNT(*) FROM new_rows GROUP BY state;
    ELSIF TG_OP = 'DELETE' THEN
        INSERT INTO job_count_deltas (state, n)
        SELECT state, -COUNT(*) FROM old_rows GROUP BY state;
    ELSE
        INSERT INTO job_count_deltas (state, n)
        SELECT state, SUM(d) FROM (
            SELECT state, -1 AS d FROM old_rows
            UNION ALL
            SELECT state, 1 AS d FROM new_rows
        ) AS changes
        GROUP BY state
        HAVING SUM(d) <> 0;
    END IF;
    RETURN NULL;
END;
$$;

CREATE TRIGGER jobs_count_insert AFTER INSERT ON jobs
REFERENCING NEW TABLE AS new_rows
FOR EACH STATEMENT EXECUTE FUNCTION jobs_count_changes();

CREATE TRIGGER jobs_count_update AFTER UPDATE ON jobs
REFERENCING OLD TABLE AS old_rows NEW TABLE AS new_rows
FOR EACH STATEMENT EXECUTE FUNCTION jobs_count_changes();

CREATE TRIGGER jobs_count_delete AFTER DELETE ON jobs
REFERENCING OLD TABLE AS old_rows
FOR EACH STATEMENT EXECUTE FUNCTION jobs_count_changes();
