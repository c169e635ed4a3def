//! Expired leases, settled one by one so that the coordinator can apply the
//! rule of failures to them (`coordinator/expiry.rs`): an expired lease is
//! charged to its job as an attempt only when the worker that held it had
//! not failed the job before, or every present worker has, and never when
//! that worker is quarantined. The store reads the expired leases with the
//! workers that have failed each job, and settles each one as the
//! coordinator decides, in one transaction that first checks the fence.
//! A lease extended or settled since it was read is left alone.
//!
//! `Store::expire_leases`, which charges every expired lease, stays for the
//! store's own tests of the lease semantics.

use std::collections::HashMap;
use std::future::Future;

use sqlx::Row;

use super::{
    AnyStore, ExpireOutcome, PostgresStore, SqliteStore, StoreResult, id_from_db, id_to_db,
};

/// A leased job whose lease had expired when it was read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExpiredLease {
    /// The job.
    pub job_id: u64,
    /// The worker that held it (always set for a leased job).
    pub worker_id: Option<u64>,
    /// The lease.
    pub lease_id: String,
    /// The workers that have failed the job before, by id.
    pub failers: Vec<u64>,
}

/// What to do with one expired lease.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExpiryDecision {
    /// The job.
    pub job_id: u64,
    /// The lease that expired; a job no longer held under it is left alone.
    pub lease_id: String,
    /// Whether the lost lease counts as one of the job's attempts.
    pub charge: bool,
    /// The worker to record among the job's failers, if any.
    pub failer: Option<u64>,
    /// The job's last error.
    pub error: String,
}

/// The store's part of the expiry rule; every method is atomic.
pub trait Expiry: Send + Sync + 'static {
    /// At most `limit` leased jobs whose lease expired before `now_ms`,
    /// lowest id first, with the workers that have failed each.
    fn expired_leases(
        &self,
        now_ms: i64,
        limit: u32,
    ) -> impl Future<Output = StoreResult<Vec<ExpiredLease>>> + Send;

    /// Settles expired leases as decided: each job still leased under its
    /// lease with the expiry passed goes back to pending, charged or not,
    /// or to failed once a charge uses up `max_attempts`, and its failer is
    /// recorded. Fails with `Fenced` when the store no longer owns the run.
    fn settle_expired(
        &self,
        decisions: &[ExpiryDecision],
        now_ms: i64,
        max_attempts: u32,
    ) -> impl Future<Output = StoreResult<ExpireOutcome>> + Send;
}

const EXPIRED_SQL: &str = "SELECT id, worker_id, lease_id FROM jobs \
     WHERE state = 'leased' AND lease_expiry_ms < $1 ORDER BY id LIMIT $2";

const FAILERS_SQL: &str = "SELECT job_id, worker_id FROM job_failures WHERE job_id IN \
     (SELECT id FROM jobs WHERE state = 'leased' AND lease_expiry_ms < $1 ORDER BY id LIMIT $2)";

const CHARGE_SQL: &str = "UPDATE jobs SET \
         state = CASE WHEN attempts + 1 >= $1 THEN 'failed' ELSE 'pending' END, \
         attempts = attempts + 1, last_error = $2, lease_id = NULL, lease_expiry_ms = NULL \
     WHERE id = $3 AND state = 'leased' AND lease_id = $4 AND lease_expiry_ms < $5 \
     RETURNING state";

const UNCHARGED_SQL: &str = "UPDATE jobs SET \
         state = 'pending', last_error = $1, lease_id = NULL, lease_expiry_ms = NULL \
     WHERE id = $2 AND state = 'leased' AND lease_id = $3 AND lease_expiry_ms < $4 \
     RETURNING state";

const FAILER_SQL: &str = "INSERT INTO job_failures (job_id, worker_id) VALUES ($1, $2) \
     ON CONFLICT (job_id, worker_id) DO NOTHING";

/// The leases and their failers as the two reads returned them.
fn assemble(
    leases: Vec<(i64, Option<i64>, Option<String>)>,
    failers: Vec<(i64, i64)>,
) -> StoreResult<Vec<ExpiredLease>> {
    let mut by_job: HashMap<i64, Vec<u64>> = HashMap::new();
    for (job, worker) in failers {
        by_job.entry(job).or_default().push(id_from_db(worker)?);
    }
    leases
        .into_iter()
        .map(|(job, worker, lease)| {
            let mut failers = by_job.remove(&job).unwrap_or_default();
            failers.sort_unstable();
            Ok(ExpiredLease {
                job_id: id_from_db(job)?,
                worker_id: worker.map(id_from_db).transpose()?,
                lease_id: lease.unwrap_or_default(),
                failers,
            })
        })
        .collect()
}

/// Adds the state a settled job moved to (or none) to `outcome`.
fn count(outcome: &mut ExpireOutcome, state: Option<&str>) {
    match state {
        Some("failed") => outcome.failed += 1,
        Some(_) => outcome.requeued += 1,
        None => {}
    }
}

/// One body for both backends: the statements are the same text (SQLite
/// reads `$N` as PostgreSQL does); the store type, its fence check and the
/// integer type of the attempts column are what differ.
macro_rules! expiry_for {
    ($store:ty, $fence_check:path, $attempts:expr) => {
        impl Expiry for $store {
            async fn expired_leases(
                &self,
                now_ms: i64,
                limit: u32,
            ) -> StoreResult<Vec<ExpiredLease>> {
                let rows = sqlx::query(EXPIRED_SQL)
                    .bind(now_ms)
                    .bind(i64::from(limit))
                    .fetch_all(&self.pool)
                    .await?;
                let leases = rows
                    .iter()
                    .map(|r| {
                        Ok((
                            r.try_get("id")?,
                            r.try_get("worker_id")?,
                            r.try_get("lease_id")?,
                        ))
                    })
                    .collect::<StoreResult<Vec<_>>>()?;
                let failers: Vec<(i64, i64)> = sqlx::query_as(FAILERS_SQL)
                    .bind(now_ms)
                    .bind(i64::from(limit))
                    .fetch_all(&self.pool)
                    .await?;
                assemble(leases, failers)
            }

            async fn settle_expired(
                &self,
                decisions: &[ExpiryDecision],
                now_ms: i64,
                max_attempts: u32,
            ) -> StoreResult<ExpireOutcome> {
                let mut outcome = ExpireOutcome::default();
                if decisions.is_empty() {
                    return Ok(outcome);
                }
                let mut tx = self.pool.begin().await?;
                $fence_check(&self.fence, &mut tx).await?;
                for d in decisions {
                    let job = id_to_db(d.job_id)?;
                    let state: Option<String> = if d.charge {
                        sqlx::query_scalar(CHARGE_SQL)
                            .bind($attempts(max_attempts.max(1)))
                            .bind(&d.error)
                            .bind(job)
                            .bind(&d.lease_id)
                            .bind(now_ms)
                            .fetch_optional(&mut *tx)
                            .await?
                    } else {
                        sqlx::query_scalar(UNCHARGED_SQL)
                            .bind(&d.error)
                            .bind(job)
                            .bind(&d.lease_id)
                            .bind(now_ms)
                            .fetch_optional(&mut *tx)
                            .await?
                    };
                    if let (Some(_), Some(worker)) = (&state, d.failer) {
                        sqlx::query(FAILER_SQL)
                            .bind(job)
                            .bind(id_to_db(worker)?)
                            .execute(&mut *tx)
                            .await?;
                    }
                    count(&mut outcome, state.as_deref());
                }
                tx.commit().await?;
                Ok(outcome)
            }
        }
    };
}

expiry_for!(SqliteStore, super::owner::check_fence_sqlite, i64::from);
expiry_for!(
    PostgresStore,
    super::owner::check_fence_postgres,
    |n: u32| i32::try_from(n).unwrap_or(i32::MAX)
);

impl Expiry for AnyStore {
    async fn expired_leases(&self, now_ms: i64, limit: u32) -> StoreResult<Vec<ExpiredLease>> {
        match self {
            AnyStore::Sqlite(s) => s.expired_leases(now_ms, limit).await,
            AnyStore::Postgres(s) => s.expired_leases(now_ms, limit).await,
        }
    }

    async fn settle_expired(
        &self,
        decisions: &[ExpiryDecision],
        now_ms: i64,
        max_attempts: u32,
    ) -> StoreResult<ExpireOutcome> {
        match self {
            AnyStore::Sqlite(s) => s.settle_expired(decisions, now_ms, max_attempts).await,
            AnyStore::Postgres(s) => s.settle_expired(decisions, now_ms, max_attempts).await,
        }
    }
}
