//! The SQLite store: a single file in WAL mode behind a pool of exactly one
//! connection, so there is one writer and every statement is serialized. That
//! is what SQLite wants (concurrent writers only contend for its file lock),
//! and it makes each single-statement lease atomic by construction.
//!
//! The price: a store future that has taken the connection holds it until it
//! is polled to completion, so a store call must not be left pending inside
//! a `select!` or a rarely polled future; run such watching in its own task.

use std::collections::HashSet;
use std::path::Path;
use std::str::FromStr;
use std::time::Duration;

use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{QueryBuilder, Row, Sqlite, SqlitePool};

use super::shared::verdict_state;
use super::{
    CompleteOutcome, Completion, Counts, ExpireOutcome, FailedJob, FailureOutcome,
    INSERT_CHUNK_ROWS, JobState, Lease, LeasedJob, Refusal, RunControl, RunInfo, RunMeta, Store,
    StoreError, StoreResult, StoredResult, WorkerRow, design_json, id_from_db, id_to_db,
    new_lease_id, parse_design, parse_metrics, parse_names, to_json,
};
use seeker_model::job::Design;

/// The migrations, embedded at compile time.
static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../../migrations/sqlite");

/// A run's database in a SQLite file.
#[derive(Debug, Clone)]
pub struct SqliteStore {
    pub(super) pool: SqlitePool,
    /// The owner's token this store's writes are checked against, once it
    /// has taken the run (`owner.rs`).
    pub(super) fence: super::owner::FenceCell,
}

/// How a database file is opened, by the seeker and by readers alike.
fn file_options(path: &Path) -> SqliteConnectOptions {
    SqliteConnectOptions::new()
        .filename(path)
        .journal_mode(SqliteJournalMode::Wal)
        // In WAL mode NORMAL loses no committed transaction on a process
        // crash, only possibly the last ones on a power cut, and avoids an
        // fsync per commit.
        .synchronous(SqliteSynchronous::Normal)
        .busy_timeout(Duration::from_secs(10))
        .foreign_keys(true)
}

impl SqliteStore {
    super::shared::complete_row_by_row!(super::owner::check_fence_sqlite);

    /// Opens (creating if missing) the database file at `path` and applies the
    /// migrations.
    pub async fn open(path: &Path) -> StoreResult<Self> {
        let options = file_options(path).create_if_missing(true);
        let store = Self::with_options(options).await?;
        MIGRATOR.run(&store.pool).await?;
        Ok(store)
    }

    /// Opens an existing database file whose tables are all there, without
    /// creating or migrating anything.
    pub async fn open_existing(path: &Path) -> StoreResult<Self> {
        let store = Self::with_options(file_options(path)).await?;
        let expected = MIGRATOR.iter().count() as u64;
        // Before the first migration the bookkeeping table itself is absent.
        let found: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM sqlite_master WHERE type = 'table' AND name = '_sqlx_migrations'",
        )
        .fetch_one(&store.pool)
        .await?;
        let found = if found == 0 {
            0
        } else {
            sqlx::query_scalar::<_, i64>("SELECT COUNT(*) FROM _sqlx_migrations WHERE success")
                .fetch_one(&store.pool)
                .await?
        };
        let found = u64::try_from(found).unwrap_or(0);
        if found != expected {
            return Err(StoreError::NotReady { found, expected });
        }
        Ok(store)
    }

    /// A private in-memory database, for tests.
    pub async fn open_in_memory() -> StoreResult<Self> {
        let options = SqliteConnectOptions::from_str("sqlite::memory:")?.foreign_keys(true);
        let store = Self::with_options(options).await?;
        MIGRATOR.run(&store.pool).await?;
        Ok(store)
    }

    async fn with_options(options: SqliteConnectOptions) -> StoreResult<Self> {
        // One connection that is never closed: the single writer, and for an
        // in-memory database the only copy of the data.
        let pool = SqlitePoolOptions::new()
            .max_connections(1)
            .min_connections(1)
            .idle_timeout(None)
            .max_lifetime(None)
            .connect_with(options)
            .await?;
        Ok(Self {
            pool,
            fence: super::owner::FenceCell::default(),
        })
    }

    /// Why a completion or failure for `job_id` under `lease_id` from
    /// `worker` did not match a lease: another worker quoting the current
    /// lease is told so, anything else hears the job's state.
    async fn refusal(
        &self,
        executor: &mut sqlx::SqliteConnection,
        job_id: i64,
        lease_id: &str,
        worker: i64,
    ) -> StoreResult<Refusal> {
        let row: Option<(String, Option<String>, Option<i64>)> =
            sqlx::query_as("SELECT state, lease_id, worker_id FROM jobs WHERE id = $1")
                .bind(job_id)
                .fetch_optional(&mut *executor)
                .await?;
        Ok(match row {
            None => Refusal::UnknownJob,
            Some((s, lease, holder)) => {
                let state = JobState::parse(&s)?;
                if state == JobState::Leased
                    && lease.as_deref() == Some(lease_id)
                    && holder != Some(worker)
                {
                    Refusal::OtherWorker
                } else {
                    Refusal::NotLeased { state }
                }
            }
        })
    }
}

/// One result in the JSON array a batch completion binds as a single
/// parameter: job id, lease id, new state, metrics as JSON text.
#[derive(serde::Serialize)]
struct BatchRow<'a> {
    j: i64,
    l: &'a str,
    s: &'static str,
    m: String,
}

super::shared::row_readers!(sqlx::sqlite::SqliteRow);

impl Store for SqliteStore {
    super::shared::same_sql_store_methods!();

    async fn set_enumeration_complete(&self) -> StoreResult<()> {
        let done = sqlx::query("UPDATE run SET enumeration_complete = 1 WHERE id = 1")
            .execute(&self.pool)
            .await?;
        if done.rows_affected() == 0 {
            return Err(StoreError::NoRun);
        }
        Ok(())
    }

    async fn insert_jobs<I>(&self, jobs: I) -> StoreResult<u64>
    where
        I: IntoIterator<Item = (u64, Design)> + Send,
        I::IntoIter: Send,
    {
        let mut inserted = 0;
        let mut chunk: Vec<(i64, String)> = Vec::with_capacity(INSERT_CHUNK_ROWS);
        let mut iter = jobs.into_iter();
        loop {
            chunk.clear();
            for (id, design) in iter.by_ref().take(INSERT_CHUNK_ROWS) {
                chunk.push((id_to_db(id)?, design_json(id, &design)?));
            }
            if chunk.is_empty() {
                break;
            }
            let mut builder: QueryBuilder<Sqlite> =
                QueryBuilder::new("INSERT INTO jobs (id, design) ");
            builder.push_values(chunk.drain(..), |mut b, (id, design)| {
                b.push_bind(id).push_bind(design);
            });
            builder.push(" ON CONFLICT (id) DO NOTHING");
            let mut tx = self.pool.begin().await?;
            let added = builder.build().execute(&mut *tx).await?.rows_affected();
            sqlx::query("UPDATE job_counts SET n = n + $1 WHERE state = 'pending'")
                .bind(i64::try_from(added).unwrap_or(i64::MAX))
                .execute(&mut *tx)
                .await?;
            tx.commit().await?;
            inserted += added;
        }
        Ok(inserted)
    }

    async fn register_worker(&self, name: &str, threads: u32, now_ms: i64) -> StoreResult<u64> {
        let id: i64 = sqlx::query_scalar(
            "INSERT INTO workers (name, threads, registered_ms, last_heartbeat_ms) VALUES ($1, $2, $3, $3) RETURNING id",
        )
        .bind(name)
        .bind(i64::from(threads))
        .bind(now_ms)
        .fetch_one(&self.pool)
        .await?;
        id_from_db(id)
    }

    async fn lease(
        &self,
        worker_id: u64,
        max: u32,
        now_ms: i64,
        ttl_ms: i64,
    ) -> StoreResult<Lease> {
        let lease_id = new_lease_id();
        let expires_ms = now_ms.saturating_add(ttl_ms);
        // One statement, so atomic: no other statement runs on the single
        // connection between the SELECT and the UPDATE.
        let rows = sqlx::query(
            "UPDATE jobs SET state = 'leased', lease_id = $1, lease_expiry_ms = $2, worker_id = $3 \
             WHERE id IN (SELECT id FROM jobs WHERE state = 'pending' ORDER BY id LIMIT $4) \
             RETURNING id, design",
        )
        .bind(&lease_id)
        .bind(expires_ms)
        .bind(id_to_db(worker_id)?)
        .bind(i64::from(max))
        .fetch_all(&self.pool)
        .await?;
        let mut jobs = rows
            .iter()
            .map(|row| {
                Ok(LeasedJob {
                    job_id: id_from_db(row.try_get("id")?)?,
                    design: parse_design(&row.try_get::<String, _>("design")?)?,
                })
            })
            .collect::<StoreResult<Vec<_>>>()?;
        jobs.sort_by_key(|j| j.job_id);
        Ok(Lease {
            lease_id,
            expires_ms,
            jobs,
        })
    }

    async fn expire_leases(&self, now_ms: i64, max_attempts: u32) -> StoreResult<ExpireOutcome> {
        let states: Vec<String> = sqlx::query_scalar(
            "UPDATE jobs SET \
                 state = CASE WHEN attempts + 1 >= $2 THEN 'failed' ELSE 'pending' END, \
                 attempts = attempts + 1, \
                 last_error = 'the lease expired before the worker returned a result', \
                 lease_id = NULL, lease_expiry_ms = NULL \
             WHERE state = 'leased' AND lease_expiry_ms < $1 \
             RETURNING state",
        )
        .bind(now_ms)
        .bind(i64::from(max_attempts.max(1)))
        .fetch_all(&self.pool)
        .await?;
        let failed = states.iter().filter(|s| s.as_str() == "failed").count() as u64;
        Ok(ExpireOutcome {
            requeued: states.len() as u64 - failed,
            failed,
        })
    }

    async fn complete(
        &self,
        worker_id: u64,
        completions: &[Completion],
        now_ms: i64,
    ) -> StoreResult<CompleteOutcome> {
        let worker = id_to_db(worker_id)?;
        let mut seen = HashSet::with_capacity(completions.len());
        if !completions.iter().all(|c| seen.insert(c.job_id)) {
            // The set-based statements below cannot tell which of two
            // results for one job came first; take them one by one.
            return self.complete_row_by_row(worker, completions, now_ms).await;
        }
        let rows = completions
            .iter()
            .map(|c| {
                Ok(BatchRow {
                    j: id_to_db(c.job_id)?,
                    l: &c.lease_id,
                    s: verdict_state(c.verdict),
                    m: to_json(&c.metrics)?,
                })
            })
            .collect::<StoreResult<Vec<_>>>()?;
        let batch = to_json(&rows)?;
        let mut tx = self.pool.begin().await?;
        super::owner::check_fence_sqlite(&self.fence, &mut tx).await?;
        // The whole batch in two statements: one statement per result costs a
        // round trip to SQLite's thread each, which dominated the seeker's CPU.
        let accepted: Vec<i64> = sqlx::query_scalar(
            "UPDATE jobs SET state = b.value ->> '$.s', lease_expiry_ms = NULL \
             FROM json_each($1) AS b \
             WHERE jobs.id = b.value ->> '$.j' AND jobs.state = 'leased' \
               AND jobs.lease_id = b.value ->> '$.l' AND jobs.worker_id = $2 \
             RETURNING jobs.id",
        )
        .bind(&batch)
        .bind(worker)
        .fetch_all(&mut *tx)
        .await?;
        let accepted: HashSet<i64> = accepted.into_iter().collect();
        if !accepted.is_empty() {
            let ids: Vec<i64> = accepted.iter().copied().collect();
            let inserted = sqlx::query(
                "INSERT INTO results (job_id, metrics, recorded_ms) \
                 SELECT b.value ->> '$.j', b.value ->> '$.m', $2 FROM json_each($1) AS b \
                 WHERE b.value ->> '$.j' IN (SELECT value FROM json_each($3))",
            )
            .bind(&batch)
            .bind(now_ms)
            .bind(to_json(&ids)?)
            .execute(&mut *tx)
            .await?;
            if inserted.rows_affected() != accepted.len() as u64 {
                return Err(StoreError::Corrupt(format!(
                    "{} jobs were completed but {} results recorded",
                    accepted.len(),
                    inserted.rows_affected()
                )));
            }
        }
        let mut outcome = CompleteOutcome::default();
        for row in &rows {
            if accepted.contains(&row.j) {
                outcome.accepted.push(id_from_db(row.j)?);
            } else {
                let refusal = self.refusal(&mut tx, row.j, row.l, worker).await?;
                outcome.refused.push((id_from_db(row.j)?, refusal));
            }
        }
        tx.commit().await?;
        Ok(outcome)
    }

    async fn report_failure(
        &self,
        worker_id: u64,
        job_id: u64,
        lease_id: &str,
        error: &str,
        max_attempts: u32,
    ) -> StoreResult<FailureOutcome> {
        let id = id_to_db(job_id)?;
        let worker = id_to_db(worker_id)?;
        let mut tx = self.pool.begin().await?;
        let state: Option<String> = sqlx::query_scalar(
            "UPDATE jobs SET \
                 attempts = attempts + 1, last_error = $1, \
                 state = CASE WHEN attempts + 1 >= $2 THEN 'failed' ELSE 'pending' END, \
                 lease_id = NULL, lease_expiry_ms = NULL \
             WHERE id = $3 AND state = 'leased' AND lease_id = $4 AND worker_id = $5 \
             RETURNING state",
        )
        .bind(error)
        .bind(i64::from(max_attempts.max(1)))
        .bind(id)
        .bind(lease_id)
        .bind(worker)
        .fetch_optional(&mut *tx)
        .await?;
        let outcome = match state.as_deref() {
            Some("failed") => FailureOutcome::Failed,
            Some(_) => FailureOutcome::Requeued,
            None => FailureOutcome::Refused(self.refusal(&mut tx, id, lease_id, worker).await?),
        };
        tx.commit().await?;
        Ok(outcome)
    }

    async fn counts(&self) -> StoreResult<Counts> {
        // Kept by the trigger of migration 0002 and the insert path.
        let rows = sqlx::query("SELECT state, n FROM job_counts")
            .fetch_all(&self.pool)
            .await?;
        let mut counts = Counts::default();
        for row in &rows {
            let n = id_from_db(row.try_get("n")?)?;
            match JobState::parse(&row.try_get::<String, _>("state")?)? {
                JobState::Pending => counts.pending = n,
                JobState::Leased => counts.leased = n,
                JobState::Done => counts.done = n,
                JobState::Failed => counts.failed = n,
                JobState::Rejected => counts.rejected = n,
            }
        }
        Ok(counts)
    }

    async fn workers(&self) -> StoreResult<Vec<WorkerRow>> {
        let rows =
            sqlx::query("SELECT id, name, threads, last_heartbeat_ms FROM workers ORDER BY id")
                .fetch_all(&self.pool)
                .await?;
        rows.iter()
            .map(|row| {
                Ok(WorkerRow {
                    worker_id: id_from_db(row.try_get("id")?)?,
                    name: row.try_get("name")?,
                    threads: u32::try_from(row.try_get::<i64, _>("threads")?).unwrap_or(0),
                    last_heartbeat_ms: row.try_get("last_heartbeat_ms")?,
                })
            })
            .collect()
    }

    async fn update_survivors(&self, insert: &[u64], delete: &[u64]) -> StoreResult<()> {
        let mut tx = self.pool.begin().await?;
        super::owner::check_fence_sqlite(&self.fence, &mut tx).await?;
        // One statement each way whatever the number of ids: they travel as
        // one JSON array, which `json_each` unrolls.
        if !delete.is_empty() {
            sqlx::query("DELETE FROM survivors WHERE job_id IN (SELECT value FROM json_each($1))")
                .bind(ids_json(delete)?)
                .execute(&mut *tx)
                .await?;
        }
        if !insert.is_empty() {
            // `WHERE true` tells SQLite's parser that ON CONFLICT is the
            // upsert's, not a join's.
            sqlx::query(
                "INSERT INTO survivors (job_id) SELECT value FROM json_each($1) WHERE true \
                 ON CONFLICT (job_id) DO NOTHING",
            )
            .bind(ids_json(insert)?)
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(())
    }

    async fn failed_jobs(&self) -> StoreResult<Vec<FailedJob>> {
        let rows = sqlx::query(
            "SELECT id, design, attempts, last_error FROM jobs WHERE state = 'failed' ORDER BY id",
        )
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|row| {
                Ok(FailedJob {
                    job_id: id_from_db(row.try_get("id")?)?,
                    design: parse_design(&row.try_get::<String, _>("design")?)?,
                    attempts: u32::try_from(row.try_get::<i64, _>("attempts")?).unwrap_or(u32::MAX),
                    last_error: row
                        .try_get::<Option<String>, _>("last_error")?
                        .unwrap_or_default(),
                })
            })
            .collect()
    }
}

/// The version lives in `survivors_version` (migration 0004). The single
/// connection runs one transaction at a time, so the two reads of
/// `versioned_survivors` see the same state.
impl super::SurvivorsVersion for SqliteStore {
    async fn survivors_version(&self) -> StoreResult<u64> {
        let v: i64 = sqlx::query_scalar("SELECT v FROM survivors_version WHERE id = 1")
            .fetch_one(&self.pool)
            .await?;
        id_from_db(v)
    }

    async fn versioned_survivors(&self) -> StoreResult<super::VersionedSurvivors> {
        let mut tx = self.pool.begin().await?;
        let v: i64 = sqlx::query_scalar("SELECT v FROM survivors_version WHERE id = 1")
            .fetch_one(&mut *tx)
            .await?;
        let rows = sqlx::query(
            "SELECT j.id, j.design, j.state, r.metrics FROM survivors s \
             JOIN jobs j ON j.id = s.job_id JOIN results r ON r.job_id = s.job_id ORDER BY j.id",
        )
        .fetch_all(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(super::VersionedSurvivors {
            version: id_from_db(v)?,
            survivors: rows
                .iter()
                .map(stored_result_from_row)
                .collect::<StoreResult<_>>()?,
        })
    }
}

/// Job ids as a JSON array of database integers, each checked in range.
fn ids_json(ids: &[u64]) -> StoreResult<String> {
    let db: Vec<i64> = ids
        .iter()
        .map(|id| id_to_db(*id))
        .collect::<StoreResult<_>>()?;
    to_json(&db)
}
