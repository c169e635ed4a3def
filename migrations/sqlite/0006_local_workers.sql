-- A seeker's own local workers: `local_of` is the key of the seeker
-- process a worker runs inside (NULL for every other worker). They die with
-- that process, so the seeker that takes the run over next puts the jobs
-- they held back in the queue at once and without charging an attempt,
-- instead of waiting for their leases to run out and charging each job
-- (issue #27).

ALTER TABLE workers ADD COLUMN local_of TEXT;
