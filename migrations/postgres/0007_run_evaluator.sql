-- The evaluator a run's results are computed by (its kind and model, as a
-- worker declares them), recorded by the first `seeker start` that knows
-- it, so that a resume by a seeker of another build is refused instead of
-- mixing two models' results in one front (issue #27). NULL for a run
-- begun before it was recorded, until its next start records it.

ALTER TABLE run ADD COLUMN evaluator TEXT;
