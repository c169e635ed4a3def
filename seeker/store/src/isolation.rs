//! Worker isolation in the store: the quarantine of workers whose results
//! do not fit the run's metrics, the record of which workers failed which
//! job (so that a failure counts against a job only when another worker
//! fails it too), and the re-queueing of failed jobs by `seeker
//! retry-failed`, and the release of the jobs a dead seeker's own local
//! workers held. The tables are those of migrations 0005 and 0006; the
//! rules that use them are the coordinator's (`coordinator/quarantine.rs`).

use std::future::Future;

use sqlx::Row;

use super::{AnyStore, PostgresStore, SqliteStore, StoreResult, WorkerRow, id_from_db, id_to_db};

/// A worker the coordinator has quarantined.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct QuarantinedWorker {
    /// The worker.
    pub worker_id: u64,
    /// Why, for the operator.
    pub reason: String,
    /// When, ms since the epoch.
    pub since_ms: i64,
}

/// The store's part of worker isolation; every method is atomic.
pub trait Isolation: Send + Sync + 'static {
    /// Quarantines `worker_id` (a second quarantine keeps the first reason)
    /// and returns every job leased to it to the queue without charging an
    /// attempt: the fault is the worker's, not the jobs'. The spot checks it
    /// holds are opened again. Returns how many jobs went back.
    fn quarantine_worker(
        &self,
        worker_id: u64,
        reason: &str,
        now_ms: i64,
    ) -> impl Future<Output = StoreResult<u64>> + Send;

    /// The quarantined workers, by id.
    fn quarantined_workers(
        &self,
    ) -> impl Future<Output = StoreResult<Vec<QuarantinedWorker>>> + Send;

    /// The workers that have failed `job_id` so far, by id.
    fn job_failers(&self, job_id: u64) -> impl Future<Output = StoreResult<Vec<u64>>> + Send;

    /// Records that `worker_id` failed `job_id`.
    fn record_failer(
        &self,
        job_id: u64,
        worker_id: u64,
    ) -> impl Future<Output = StoreResult<()>> + Send;

    /// Puts a job leased to `worker_id` under `lease_id` back in the queue
    /// with `error` as its last error and no attempt charged; false (and
    /// nothing changed) when the job is not held so.
    fn requeue_uncharged(
        &self,
        worker_id: u64,
        job_id: u64,
        lease_id: &str,
        error: &str,
    ) -> impl Future<Output = StoreResult<bool>> + Send;

    /// Puts every failed job back in the queue with its attempts and its
    /// record of failing workers cleared; returns how many.
    fn retry_failed(&self) -> impl Future<Output = StoreResult<u64>> + Send;

    /// Records that `worker_id` is a local worker of the seeker process
    /// whose key is `seeker_key`: it lives and dies with that process.
    fn mark_local(
        &self,
        worker_id: u64,
        seeker_key: &str,
    ) -> impl Future<Output = StoreResult<()>> + Send;

    /// How many leases `worker_id` holds now: of jobs and of spot checks.
    fn held_leases(&self, worker_id: u64) -> impl Future<Output = StoreResult<u64>> + Send;

    /// Puts every job leased to a local worker of another seeker process
    /// than `seeker_key` back in the queue with no attempt charged, and
    /// returns how many. Called by a seeker that has just taken the run:
    /// the seekers before it are dead or deposed (and a deposed one stops
    /// its workers), so their local workers will never return those jobs,
    /// and waiting for the leases to run out would charge each job for the
    /// seeker's crash. Fenced: a seeker that has lost the run changes
    /// nothing.
    fn release_dead_local_leases(
        &self,
        seeker_key: &str,
    ) -> impl Future<Output = StoreResult<u64>> + Send;
}

/// The workers of `workers` that count as present at `now_ms`: heard from
/// within two lease lifetimes and not quarantined.
pub fn present_workers(
    workers: &[WorkerRow],
    quarantined: &[QuarantinedWorker],
    now_ms: i64,
    ttl_ms: i64,
) -> Vec<u64> {
    workers
        .iter()
        .filter(|w| now_ms.saturating_sub(w.last_heartbeat_ms) <= ttl_ms.saturating_mul(2))
        .filter(|w| !quarantined.iter().any(|q| q.worker_id == w.worker_id))
        .map(|w| w.worker_id)
        .collect()
}

/// One body for both backends: the statements are the same text (SQLite reads
/// `$N` as PostgreSQL does), so only the store type differs.
macro_rules! isolation_for {
    ($store:ty, $check_fence:path) => {
        impl Isolation for $store {
            async fn quarantine_worker(
                &self,
                worker_id: u64,
                reason: &str,
                now_ms: i64,
            ) -> StoreResult<u64> {
                let worker = id_to_db(worker_id)?;
                let mut tx = self.pool.begin().await?;
                sqlx::query(
                    "INSERT INTO worker_quarantine (worker_id, reason, since_ms) VALUES ($1, $2, $3) \
                     ON CONFLICT (worker_id) DO NOTHING",
                )
                .bind(worker)
                .bind(reason)
                .bind(now_ms)
                .execute(&mut *tx)
                .await?;
                let released = sqlx::query(
                    "UPDATE jobs SET state = 'pending', lease_id = NULL, lease_expiry_ms = NULL \
                     WHERE state = 'leased' AND worker_id = $1",
                )
                .bind(worker)
                .execute(&mut *tx)
                .await?;
                sqlx::query(
                    "UPDATE spot_checks SET checker = NULL, lease_id = NULL, lease_expiry_ms = NULL \
                     WHERE checker = $1 AND stage <> 'closed'",
                )
                .bind(worker)
                .execute(&mut *tx)
                .await?;
                tx.commit().await?;
                Ok(released.rows_affected())
            }

            async fn quarantined_workers(&self) -> StoreResult<Vec<QuarantinedWorker>> {
                let rows = sqlx::query(
                    "SELECT worker_id, reason, since_ms FROM worker_quarantine ORDER BY worker_id",
                )
                .fetch_all(&self.pool)
                .await?;
                rows.iter()
                    .map(|row| {
                        Ok(QuarantinedWorker {
                            worker_id: id_from_db(row.try_get("worker_id")?)?,
                            reason: row.try_get("reason")?,
                            since_ms: row.try_get("since_ms")?,
                        })
                    })
                    .collect()
            }

            async fn job_failers(&self, job_id: u64) -> StoreResult<Vec<u64>> {
                let ids: Vec<i64> = sqlx::query_scalar(
                    "SELECT worker_id FROM job_failures WHERE job_id = $1 ORDER BY worker_id",
                )
                .bind(id_to_db(job_id)?)
                .fetch_all(&self.pool)
                .await?;
                ids.into_iter().map(id_from_db).collect()
            }

            async fn record_failer(&self, job_id: u64, worker_id: u64) -> StoreResult<()> {
                sqlx::query(
                    "INSERT INTO job_failures (job_id, worker_id) VALUES ($1, $2) \
                     ON CONFLICT (job_id, worker_id) DO NOTHING",
                )
                .bind(id_to_db(job_id)?)
                .bind(id_to_db(worker_id)?)
                .execute(&self.pool)
                .await?;
                Ok(())
            }

            async fn requeue_uncharged(
                &self,
                worker_id: u64,
                job_id: u64,
                lease_id: &str,
                error: &str,
            ) -> StoreResult<bool> {
                let done = sqlx::query(
                    "UPDATE jobs SET state = 'pending', last_error = $1, lease_id = NULL, \
                     lease_expiry_ms = NULL \
                     WHERE id = $2 AND state = 'leased' AND lease_id = $3 AND worker_id = $4",
                )
                .bind(error)
                .bind(id_to_db(job_id)?)
                .bind(lease_id)
                .bind(id_to_db(worker_id)?)
                .execute(&self.pool)
                .await?;
                Ok(done.rows_affected() == 1)
            }

            async fn retry_failed(&self) -> StoreResult<u64> {
                let mut tx = self.pool.begin().await?;
                sqlx::query(
                    "DELETE FROM job_failures WHERE job_id IN (SELECT id FROM jobs WHERE state = 'failed')",
                )
                .execute(&mut *tx)
                .await?;
                let done = sqlx::query(
                    "UPDATE jobs SET state = 'pending', attempts = 0, last_error = NULL, \
                     lease_id = NULL, lease_expiry_ms = NULL WHERE state = 'failed'",
                )
                .execute(&mut *tx)
                .await?;
                tx.commit().await?;
                Ok(done.rows_affected())
            }

            async fn mark_local(&self, worker_id: u64, seeker_key: &str) -> StoreResult<()> {
                sqlx::query("UPDATE workers SET local_of = $1 WHERE id = $2")
                    .bind(seeker_key)
                    .bind(id_to_db(worker_id)?)
                    .execute(&self.pool)
                    .await?;
                Ok(())
            }

            async fn held_leases(&self, worker_id: u64) -> StoreResult<u64> {
                let n: i64 = sqlx::query_scalar(
                    "SELECT (SELECT COUNT(DISTINCT lease_id) FROM jobs \
                       WHERE state = 'leased' AND worker_id = $1) \
                     + (SELECT COUNT(DISTINCT lease_id) FROM spot_checks \
                       WHERE lease_id IS NOT NULL AND checker = $1)",
                )
                .bind(id_to_db(worker_id)?)
                .fetch_one(&self.pool)
                .await?;
                id_from_db(n)
            }

            async fn release_dead_local_leases(&self, seeker_key: &str) -> StoreResult<u64> {
                let mut tx = self.pool.begin().await?;
                $check_fence(&self.fence, &mut tx).await?;
                let released = sqlx::query(
                    "UPDATE jobs SET state = 'pending', lease_id = NULL, lease_expiry_ms = NULL \
                     WHERE state = 'leased' AND worker_id IN \
                       (SELECT id FROM workers WHERE local_of IS NOT NULL AND local_of <> $1)",
                )
                .bind(seeker_key)
                .execute(&mut *tx)
                .await?;
                tx.commit().await?;
                Ok(released.rows_affected())
            }
        }
    };
}

isolation_for!(SqliteStore, super::owner::check_fence_sqlite);
isolation_for!(PostgresStore, super::owner::check_fence_postgres);

/// Dispatches a call to whichever backend `self` is.
macro_rules! either {
    ($self:ident, $s:ident => $call:expr) => {
        match $self {
            AnyStore::Sqlite($s) => $call.await,
            AnyStore::Postgres($s) => $call.await,
        }
    };
}

impl Isolation for AnyStore {
    async fn quarantine_worker(
        &self,
        worker_id: u64,
        reason: &str,
        now_ms: i64,
    ) -> StoreResult<u64> {
        either!(self, s => s.quarantine_worker(worker_id, reason, now_ms))
    }
    async fn quarantined_workers(&self) -> StoreResult<Vec<QuarantinedWorker>> {
        either!(self, s => s.quarantined_workers())
    }
    async fn job_failers(&self, job_id: u64) -> StoreResult<Vec<u64>> {
        either!(self, s => s.job_failers(job_id))
    }
    async fn record_failer(&self, job_id: u64, worker_id: u64) -> StoreResult<()> {
        either!(self, s => s.record_failer(job_id, worker_id))
    }
    async fn requeue_uncharged(
        &self,
        worker_id: u64,
        job_id: u64,
        lease_id: &str,
        error: &str,
    ) -> StoreResult<bool> {
        either!(self, s => s.requeue_uncharged(worker_id, job_id, lease_id, error))
    }
    async fn retry_failed(&self) -> StoreResult<u64> {
        either!(self, s => s.retry_failed())
    }
    async fn mark_local(&self, worker_id: u64, seeker_key: &str) -> StoreResult<()> {
        either!(self, s => s.mark_local(worker_id, seeker_key))
    }
    async fn held_leases(&self, worker_id: u64) -> StoreResult<u64> {
        either!(self, s => s.held_leases(worker_id))
    }
    async fn release_dead_local_leases(&self, seeker_key: &str) -> StoreResult<u64> {
        either!(self, s => s.release_dead_local_leases(seeker_key))
    }
}
