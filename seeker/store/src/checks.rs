//! Spot checks in the store: the table of migration 0008, in which a result
//! chosen for a check waits for a second evaluation by another worker (and,
//! when the two differ, a third by a worker that is neither), is leased
//! like a job, and is closed with a verdict. Comparison is of the metrics'
//! stored text: both sides are serialized by the same `serde_json` (shortest
//! round-trip form of each `f64`, names in order), so equal text is equal
//! bits. Which results are checked and what a conviction does to the run
//! are the coordinator's rules (`coordinator/src/checks.rs`).

use std::future::Future;

use sqlx::Row;

use super::{
    AnyStore, Lease, LeasedJob, PostgresStore, SqliteStore, StoreResult, id_from_db, id_to_db,
    new_lease_id, parse_design, to_json,
};
use seeker_model::job::Metrics;

/// Why a result is checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CheckReason {
    /// Drawn at the run's check share.
    Sample,
    /// It entered the surviving set.
    Front,
}

impl CheckReason {
    fn as_str(self) -> &'static str {
        match self {
            Self::Sample => "sample",
            Self::Front => "front",
        }
    }
}

/// What one check evaluation decided.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CheckOutcome {
    /// The second evaluation equals the first, bit for bit: closed.
    Agreed,
    /// The second differs from the first: a third is wanted.
    Disputed {
        /// The worker whose result is checked.
        first_worker: u64,
        /// The worker that disagreed.
        second_worker: u64,
    },
    /// The third evaluation equals one of the two: the other worker's
    /// result was wrong.
    Convicted {
        /// The worker whose result the third contradicts.
        liar: u64,
        /// What happened, for the operator.
        note: String,
    },
    /// Three evaluations, three answers: closed, with no one convicted.
    Unresolved {
        /// What happened, for the operator.
        note: String,
    },
    /// The check is not held under this lease by this worker (it expired
    /// and went to another, or the result checked was withdrawn).
    Refused,
}

/// The checks of a run, for `status` and the viewer (whose funnel carries
/// it as JSON).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct CheckSummary {
    /// Checks chosen so far (open and closed).
    pub chosen: u64,
    /// Closed with the two evaluations equal.
    pub agreed: u64,
    /// Waiting for an evaluation or out on a lease.
    pub open: u64,
    /// Of the open ones, waiting for a third opinion after a mismatch.
    pub disputed: u64,
    /// Closed with a worker convicted.
    pub convicted: u64,
    /// Closed with three different answers.
    pub unresolved: u64,
    /// Closed without a second evaluation.
    pub unchecked: u64,
    /// The notes of the convictions and unresolved checks, newest first, at
    /// most [`MAX_CHECK_NOTES`].
    pub notes: Vec<String>,
}

/// How many notes a summary carries.
pub const MAX_CHECK_NOTES: usize = 20;

/// The store's part of spot checks; every method is atomic.
pub trait SpotChecks: Send + Sync + 'static {
    /// Chooses results `first_worker` has just returned for a check; a job
    /// already checked (or being checked) keeps its row. Fenced.
    fn add_checks(
        &self,
        first_worker: u64,
        jobs: &[(u64, CheckReason)],
        now_ms: i64,
    ) -> impl Future<Output = StoreResult<u64>> + Send;

    /// Leases up to `max` open checks `worker_id` may make (not of its own
    /// result, not one it has disputed), lowest job id first, under one new
    /// lease id.
    fn lease_checks(
        &self,
        worker_id: u64,
        max: u32,
        now_ms: i64,
        ttl_ms: i64,
    ) -> impl Future<Output = StoreResult<Lease>> + Send;

    /// Records a check evaluation of `job_id` by `worker_id` and decides
    /// what it means (see [`CheckOutcome`]).
    fn complete_check(
        &self,
        worker_id: u64,
        job_id: u64,
        lease_id: &str,
        metrics: &Metrics,
    ) -> impl Future<Output = StoreResult<CheckOutcome>> + Send;

    /// A check evaluation that failed: the check is open again, or closed
    /// as unchecked once `max_attempts` have failed. False when the check
    /// is not held so.
    fn fail_check(
        &self,
        worker_id: u64,
        job_id: u64,
        lease_id: &str,
        error: &str,
        max_attempts: u32,
    ) -> impl Future<Output = StoreResult<bool>> + Send;

    /// Extends `worker_id`'s check lease `lease_id`; false when it holds
    /// no check.
    fn extend_check_lease(
        &self,
        worker_id: u64,
        lease_id: &str,
        expires_ms: i64,
    ) -> impl Future<Output = StoreResult<bool>> + Send;

    /// Opens again every check whose lease has expired; returns how many.
    fn expire_check_leases(&self, now_ms: i64) -> impl Future<Output = StoreResult<u64>> + Send;

    /// Opens again every leased check: called by a seeker that has just
    /// taken the run, since only the seeker that leased a check knows its
    /// lease is a check's. Fenced.
    fn release_check_leases(&self) -> impl Future<Output = StoreResult<u64>> + Send;

    /// Closes as unchecked every open, unleased check that none of
    /// `present` may make; returns how many.
    fn waive_checks(&self, present: &[u64]) -> impl Future<Output = StoreResult<u64>> + Send;

    /// Open checks (waiting or leased).
    fn open_checks(&self) -> impl Future<Output = StoreResult<u64>> + Send;

    /// Withdraws every result `worker_id` returned, so that each is
    /// evaluated again: the results and survivors go, the jobs are pending
    /// with no attempt charged, the checks of its results are dropped (a
    /// conviction's record stays), and the checks it agreed with or disputed
    /// are opened again. Returns the jobs withdrawn. Fenced.
    fn withdraw_results_of(
        &self,
        worker_id: u64,
    ) -> impl Future<Output = StoreResult<Vec<u64>>> + Send;

    /// The checks so far.
    fn check_summary(&self) -> impl Future<Output = StoreResult<CheckSummary>> + Send;
}

/// One body for both backends, as in `isolation.rs`.
macro_rules! checks_for {
    ($store:ty, $check_fence:path) => {
        impl SpotChecks for $store {
            async fn add_checks(
                &self,
                first_worker: u64,
                jobs: &[(u64, CheckReason)],
                now_ms: i64,
            ) -> StoreResult<u64> {
                if jobs.is_empty() {
                    return Ok(0);
                }
                let worker = id_to_db(first_worker)?;
                let mut tx = self.pool.begin().await?;
                $check_fence(&self.fence, &mut tx).await?;
                let mut added = 0;
                for (job, reason) in jobs {
                    let done = sqlx::query(
                        "INSERT INTO spot_checks (job_id, reason, first_worker, created_ms) \
                         VALUES ($1, $2, $3, $4) ON CONFLICT (job_id) DO NOTHING",
                    )
                    .bind(id_to_db(*job)?)
                    .bind(reason.as_str())
                    .bind(worker)
                    .bind(now_ms)
                    .execute(&mut *tx)
                    .await?;
                    added += done.rows_affected();
                }
                tx.commit().await?;
                Ok(added)
            }

            async fn lease_checks(
                &self,
                worker_id: u64,
                max: u32,
                now_ms: i64,
                ttl_ms: i64,
            ) -> StoreResult<Lease> {
                let worker = id_to_db(worker_id)?;
                let lease_id = new_lease_id();
                let expires_ms = now_ms.saturating_add(ttl_ms);
                let candidates: Vec<i64> = sqlx::query_scalar(
                    "SELECT job_id FROM spot_checks WHERE stage <> 'closed' AND lease_id IS NULL \
                     AND first_worker <> $1 AND (second_worker IS NULL OR second_worker <> $1) \
                     ORDER BY job_id LIMIT $2",
                )
                .bind(worker)
                .bind(i64::from(max))
                .fetch_all(&self.pool)
                .await?;
                let mut jobs = Vec::with_capacity(candidates.len());
                for job in candidates {
                    // Conditional, so that two seekers' or two leases'
                    // races take a check once.
                    let taken = sqlx::query(
                        "UPDATE spot_checks SET lease_id = $1, lease_expiry_ms = $2, checker = $3 \
                         WHERE job_id = $4 AND lease_id IS NULL AND stage <> 'closed'",
                    )
                    .bind(&lease_id)
                    .bind(expires_ms)
                    .bind(worker)
                    .bind(job)
                    .execute(&self.pool)
                    .await?;
                    if taken.rows_affected() == 1 {
                        let design: String =
                            sqlx::query_scalar("SELECT design FROM jobs WHERE id = $1")
                                .bind(job)
                                .fetch_one(&self.pool)
                                .await?;
                        jobs.push(LeasedJob {
                            job_id: id_from_db(job)?,
                            design: parse_design(&design)?,
                        });
                    }
                }
                Ok(Lease {
                    lease_id,
                    expires_ms,
                    jobs,
                })
            }

            async fn complete_check(
                &self,
                worker_id: u64,
                job_id: u64,
                lease_id: &str,
                metrics: &Metrics,
            ) -> StoreResult<CheckOutcome> {
                let worker = id_to_db(worker_id)?;
                let job = id_to_db(job_id)?;
                let mine = to_json(metrics)?;
                let mut tx = self.pool.begin().await?;
                let row = sqlx::query(
                    "SELECT c.stage, c.first_worker, c.second_worker, c.second_metrics, r.metrics \
                     FROM spot_checks c JOIN results r ON r.job_id = c.job_id \
                     WHERE c.job_id = $1 AND c.lease_id = $2 AND c.checker = $3 AND c.stage <> 'closed'",
                )
                .bind(job)
                .bind(lease_id)
                .bind(worker)
                .fetch_optional(&mut *tx)
                .await?;
                let Some(row) = row else {
                    return Ok(CheckOutcome::Refused);
                };
                let stage: String = row.try_get("stage")?;
                let first_worker = id_from_db(row.try_get("first_worker")?)?;
                let first: String = row.try_get("metrics")?;
                let (outcome, verdict, note) = if stage == "second" {
                    if mine == first {
                        (CheckOutcome::Agreed, Some("agreed"), None)
                    } else {
                        (
                            CheckOutcome::Disputed {
                                first_worker,
                                second_worker: worker_id,
                            },
                            None,
                            None,
                        )
                    }
                } else {
                    let second_worker =
                        id_from_db(row.try_get::<Option<i64>, _>("second_worker")?.unwrap_or(-1))?;
                    let second: String =
                        row.try_get::<Option<String>, _>("second_metrics")?.unwrap_or_default();
                    if mine == first {
                        let note = format!(
                            "job {job_id}: worker {second_worker}'s result differed from worker \
                             {first_worker}'s, and worker {worker_id}'s agreed with worker {first_worker}"
                        );
                        (
                            CheckOutcome::Convicted {
                                liar: second_worker,
                                note: note.clone(),
                            },
                            Some("convicted"),
                            Some(note),
                        )
                    } else if mine == second {
                        let note = format!(
                            "job {job_id}: worker {first_worker}'s result differed from worker \
                             {second_worker}'s, and worker {worker_id}'s agreed with worker {second_worker}"
                        );
                        (
                            CheckOutcome::Convicted {
                                liar: first_worker,
                                note: note.clone(),
                            },
                            Some("convicted"),
                            Some(note),
                        )
                    } else {
                        let note = format!(
                            "job {job_id}: workers {first_worker}, {second_worker} and {worker_id} \
                             gave three different results"
                        );
                        (
                            CheckOutcome::Unresolved { note: note.clone() },
                            Some("unresolved"),
                            Some(note),
                        )
                    }
                };
                let done = match verdict {
                    Some(verdict) => {
                        sqlx::query(
                            "UPDATE spot_checks SET stage = 'closed', verdict = $1, note = $2, \
                             lease_id = NULL, lease_expiry_ms = NULL, \
                             second_worker = COALESCE(second_worker, $3) \
                             WHERE job_id = $4 AND lease_id = $5 AND checker = $3",
                        )
                        .bind(verdict)
                        .bind(note)
                        .bind(worker)
                        .bind(job)
                        .bind(lease_id)
                        .execute(&mut *tx)
                        .await?
                    }
                    None => {
                        sqlx::query(
                            "UPDATE spot_checks SET stage = 'third', second_worker = $1, \
                             second_metrics = $2, lease_id = NULL, lease_expiry_ms = NULL, \
                             checker = NULL, attempts = 0 \
                             WHERE job_id = $3 AND lease_id = $4 AND checker = $1",
                        )
                        .bind(worker)
                        .bind(&mine)
                        .bind(job)
                        .bind(lease_id)
                        .execute(&mut *tx)
                        .await?
                    }
                };
                if done.rows_affected() == 0 {
                    return Ok(CheckOutcome::Refused);
                }
                tx.commit().await?;
                Ok(outcome)
            }

            async fn fail_check(
                &self,
                worker_id: u64,
                job_id: u64,
                lease_id: &str,
                error: &str,
                max_attempts: u32,
            ) -> StoreResult<bool> {
                let note = format!(
                    "job {job_id}: the check's evaluations kept failing, the last on worker \
                     {worker_id}: {error}"
                );
                let done = sqlx::query(
                    "UPDATE spot_checks SET attempts = attempts + 1, lease_id = NULL, \
                     lease_expiry_ms = NULL, checker = NULL, \
                     stage = CASE WHEN attempts + 1 >= $1 THEN 'closed' ELSE stage END, \
                     verdict = CASE WHEN attempts + 1 >= $1 THEN 'unchecked' ELSE verdict END, \
                     note = CASE WHEN attempts + 1 >= $1 THEN $2 ELSE note END \
                     WHERE job_id = $3 AND lease_id = $4 AND checker = $5 AND stage <> 'closed'",
                )
                .bind(i64::from(max_attempts))
                .bind(note)
                .bind(id_to_db(job_id)?)
                .bind(lease_id)
                .bind(id_to_db(worker_id)?)
                .execute(&self.pool)
                .await?;
                Ok(done.rows_affected() == 1)
            }

            async fn extend_check_lease(
                &self,
                worker_id: u64,
                lease_id: &str,
                expires_ms: i64,
            ) -> StoreResult<bool> {
                let done = sqlx::query(
                    "UPDATE spot_checks SET lease_expiry_ms = $1 \
                     WHERE lease_id = $2 AND checker = $3 AND stage <> 'closed'",
                )
                .bind(expires_ms)
                .bind(lease_id)
                .bind(id_to_db(worker_id)?)
                .execute(&self.pool)
                .await?;
                Ok(done.rows_affected() > 0)
            }

            async fn expire_check_leases(&self, now_ms: i64) -> StoreResult<u64> {
                let done = sqlx::query(
                    "UPDATE spot_checks SET lease_id = NULL, lease_expiry_ms = NULL, checker = NULL \
                     WHERE lease_id IS NOT NULL AND lease_expiry_ms < $1",
                )
                .bind(now_ms)
                .execute(&self.pool)
                .await?;
                Ok(done.rows_affected())
            }

            async fn release_check_leases(&self) -> StoreResult<u64> {
                let mut tx = self.pool.begin().await?;
                $check_fence(&self.fence, &mut tx).await?;
                let done = sqlx::query(
                    "UPDATE spot_checks SET lease_id = NULL, lease_expiry_ms = NULL, checker = NULL \
                     WHERE lease_id IS NOT NULL",
                )
                .execute(&mut *tx)
                .await?;
                tx.commit().await?;
                Ok(done.rows_affected())
            }

            async fn waive_checks(&self, present: &[u64]) -> StoreResult<u64> {
                let rows = sqlx::query(
                    "SELECT job_id, first_worker, second_worker FROM spot_checks \
                     WHERE stage <> 'closed' AND lease_id IS NULL",
                )
                .fetch_all(&self.pool)
                .await?;
                let mut waived = 0;
                for row in rows {
                    let job: i64 = row.try_get("job_id")?;
                    let first = id_from_db(row.try_get("first_worker")?)?;
                    let second = row
                        .try_get::<Option<i64>, _>("second_worker")?
                        .map(id_from_db)
                        .transpose()?;
                    if present.iter().any(|w| *w != first && Some(*w) != second) {
                        continue;
                    }
                    let note = match second {
                        None => format!(
                            "job {job}: no worker but worker {first}, whose result it is, was present to check it"
                        ),
                        Some(s) => format!(
                            "job {job}: workers {first} and {s} disagreed, and no third worker was present to decide"
                        ),
                    };
                    let verdict = if second.is_some() { "unresolved" } else { "unchecked" };
                    let done = sqlx::query(
                        "UPDATE spot_checks SET stage = 'closed', verdict = $1, note = $2 \
                         WHERE job_id = $3 AND stage <> 'closed' AND lease_id IS NULL",
                    )
                    .bind(verdict)
                    .bind(note)
                    .bind(job)
                    .execute(&self.pool)
                    .await?;
                    waived += done.rows_affected();
                }
                Ok(waived)
            }

            async fn open_checks(&self) -> StoreResult<u64> {
                let n: i64 =
                    sqlx::query_scalar("SELECT COUNT(*) FROM spot_checks WHERE stage <> 'closed'")
                        .fetch_one(&self.pool)
                        .await?;
                id_from_db(n)
            }

            async fn withdraw_results_of(&self, worker_id: u64) -> StoreResult<Vec<u64>> {
                let worker = id_to_db(worker_id)?;
                let mut tx = self.pool.begin().await?;
                $check_fence(&self.fence, &mut tx).await?;
                let ids: Vec<i64> = sqlx::query_scalar(
                    "SELECT id FROM jobs WHERE worker_id = $1 AND state IN ('done', 'rejected') ORDER BY id",
                )
                .bind(worker)
                .fetch_all(&mut *tx)
                .await?;
                let statements: [&'static str; 6] = [
                    "DELETE FROM survivors WHERE job_id IN \
                     (SELECT id FROM jobs WHERE worker_id = $1 AND state IN ('done', 'rejected'))",
                    "DELETE FROM results WHERE job_id IN \
                     (SELECT id FROM jobs WHERE worker_id = $1 AND state IN ('done', 'rejected'))",
                    "DELETE FROM spot_checks WHERE first_worker = $1 \
                     AND (verdict IS NULL OR verdict <> 'convicted')",
                    // Its agreement vouched for nothing, and its dispute of
                    // another's result accused no one.
                    "UPDATE spot_checks SET stage = 'second', verdict = NULL, note = NULL, \
                     second_worker = NULL, second_metrics = NULL, checker = NULL, \
                     lease_id = NULL, lease_expiry_ms = NULL, attempts = 0 \
                     WHERE second_worker = $1 AND (stage = 'third' OR verdict = 'agreed')",
                    "UPDATE spot_checks SET checker = NULL, lease_id = NULL, lease_expiry_ms = NULL \
                     WHERE checker = $1 AND stage <> 'closed'",
                    "UPDATE jobs SET state = 'pending', lease_id = NULL, lease_expiry_ms = NULL, \
                     worker_id = NULL, attempts = 0, last_error = NULL \
                     WHERE worker_id = $1 AND state IN ('done', 'rejected')",
                ];
                for statement in statements {
                    sqlx::query(statement).bind(worker).execute(&mut *tx).await?;
                }
                tx.commit().await?;
                ids.into_iter().map(id_from_db).collect()
            }

            async fn check_summary(&self) -> StoreResult<CheckSummary> {
                let rows = sqlx::query(
                    "SELECT stage, verdict, COUNT(*) AS n FROM spot_checks GROUP BY stage, verdict",
                )
                .fetch_all(&self.pool)
                .await?;
                let mut s = CheckSummary::default();
                for row in rows {
                    let n = id_from_db(row.try_get("n")?)?;
                    let stage: String = row.try_get("stage")?;
                    let verdict: Option<String> = row.try_get("verdict")?;
                    s.chosen += n;
                    match (stage.as_str(), verdict.as_deref()) {
                        ("third", _) => {
                            s.open += n;
                            s.disputed += n;
                        }
                        (_, Some("agreed")) => s.agreed += n,
                        (_, Some("convicted")) => s.convicted += n,
                        (_, Some("unresolved")) => s.unresolved += n,
                        (_, Some("unchecked")) => s.unchecked += n,
                        _ => s.open += n,
                    }
                }
                s.notes = sqlx::query_scalar(
                    "SELECT note FROM spot_checks WHERE verdict IN ('convicted', 'unresolved') \
                     AND note IS NOT NULL ORDER BY job_id DESC LIMIT $1",
                )
                .bind(MAX_CHECK_NOTES as i64)
                .fetch_all(&self.pool)
                .await?;
                Ok(s)
            }
        }
    };
}

checks_for!(SqliteStore, super::owner::check_fence_sqlite);
checks_for!(PostgresStore, super::owner::check_fence_postgres);

/// Dispatches a call to whichever backend `self` is.
macro_rules! either {
    ($self:ident, $s:ident => $call:expr) => {
        match $self {
            AnyStore::Sqlite($s) => $call.await,
            AnyStore::Postgres($s) => $call.await,
        }
    };
}

impl SpotChecks for AnyStore {
    async fn add_checks(
        &self,
        first_worker: u64,
        jobs: &[(u64, CheckReason)],
        now_ms: i64,
    ) -> StoreResult<u64> {
        either!(self, s => s.add_checks(first_worker, jobs, now_ms))
    }
    async fn lease_checks(
        &self,
        worker_id: u64,
        max: u32,
        now_ms: i64,
        ttl_ms: i64,
    ) -> StoreResult<Lease> {
        either!(self, s => s.lease_checks(worker_id, max, now_ms, ttl_ms))
    }
    async fn complete_check(
        &self,
        worker_id: u64,
        job_id: u64,
        lease_id: &str,
        metrics: &Metrics,
    ) -> StoreResult<CheckOutcome> {
        either!(self, s => s.complete_check(worker_id, job_id, lease_id, metrics))
    }
    async fn fail_check(
        &self,
        worker_id: u64,
        job_id: u64,
        lease_id: &str,
        error: &str,
        max_attempts: u32,
    ) -> StoreResult<bool> {
        either!(self, s => s.fail_check(worker_id, job_id, lease_id, error, max_attempts))
    }
    async fn extend_check_lease(
        &self,
        worker_id: u64,
        lease_id: &str,
        expires_ms: i64,
    ) -> StoreResult<bool> {
        either!(self, s => s.extend_check_lease(worker_id, lease_id, expires_ms))
    }
    async fn expire_check_leases(&self, now_ms: i64) -> StoreResult<u64> {
        either!(self, s => s.expire_check_leases(now_ms))
    }
    async fn release_check_leases(&self) -> StoreResult<u64> {
        either!(self, s => s.release_check_leases())
    }
    async fn waive_checks(&self, present: &[u64]) -> StoreResult<u64> {
        either!(self, s => s.waive_checks(present))
    }
    async fn open_checks(&self) -> StoreResult<u64> {
        either!(self, s => s.open_checks())
    }
    async fn withdraw_results_of(&self, worker_id: u64) -> StoreResult<Vec<u64>> {
        either!(self, s => s.withdraw_results_of(worker_id))
    }
    async fn check_summary(&self) -> StoreResult<CheckSummary> {
        either!(self, s => s.check_summary())
    }
}
