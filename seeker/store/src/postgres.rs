//! The PostgreSQL store: a connection pool over one database (or one schema,
//! through the connection's `search_path`). Leasing locks the rows it takes
//! with `FOR UPDATE SKIP LOCKED`, so concurrent leases never hand out the same
//! job and never wait on each other.

use std::collections::HashSet;
use std::str::FromStr;

use sqlx::postgres::{PgConnectOptions, PgPoolOptions};
use sqlx::{Connection, PgPool, Postgres, QueryBuilder, Row};

use super::shared::verdict_state;
use super::{
    CompleteOutcome, Completion, Counts, ExpireOutcome, FailedJob, FailureOutcome,
    INSERT_CHUNK_ROWS, JobState, Lease, LeasedJob, Refusal, RunControl, RunInfo, RunMeta, Store,
    StoreError, StoreResult, StoredResult, WorkerRow, design_json, id_from_db, id_to_db,
    new_lease_id, parse_design, parse_metrics, parse_names, to_json,
};
use seeker_model::job::Design;

/// The migrations, embedded at compile time.
static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../../migrations/postgres");

/// Connections in the pool: enough for the gRPC handlers and the sweeper to
/// overlap without starving the server of connections.
const POOL_SIZE: u32 = 8;

/// How long the first connection may take before the server is said not to
/// answer: a server on the same network answers in milliseconds.
const FIRST_CONNECT_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(5);

/// The first connection's failure, said with what to do where that is
/// known: a missing database (SQLSTATE 3D000) gets the `createdb` that
/// makes it, a refused connection the address that refused it.
fn connect_error(options: &PgConnectOptions, e: sqlx::Error) -> StoreError {
    let (host, port) = (options.get_host(), options.get_port());
    if let sqlx::Error::Database(db) = &e
        && db.code().as_deref() == Some("3D000")
    {
        let name = options.get_database().unwrap_or("");
        return StoreError::Unreachable(format!(
            "the PostgreSQL server at {host}:{port} has no database {name:?}; create it with \
             `createdb -h {host} -p {port} -U {} {name}` or name another in the URL",
            options.get_username()
        ));
    }
    if let sqlx::Error::Io(io) = &e {
        return StoreError::Unreachable(format!(
            "cannot connect to the PostgreSQL server at {host}:{port}: {io}; is it running, \
             and is that its address?"
        ));
    }
    StoreError::Database(e)
}

/// The advisory lock under which one reader at a time folds the counts
/// ledger (an arbitrary key, "SEEKCNT" in ASCII).
const COUNTS_FOLD_LOCK: i64 = 0x0053_4545_4b43_4e54;

/// A run's database in PostgreSQL.
#[derive(Debug, Clone)]
pub struct PostgresStore {
    pub(super) pool: PgPool,
    /// The owner's token this store's writes are checked against, once it
    /// has taken the run (`owner.rs`).
    pub(super) fence: super::owner::FenceCell,
}

impl PostgresStore {
    super::shared::complete_row_by_row!(super::owner::check_fence_postgres);

    /// Connects to `url` (`postgres://user@host:port/db`) and applies the
    /// migrations.
    pub async fn connect(url: &str) -> StoreResult<Self> {
        Self::connect_with(PgConnectOptions::from_str(url)?).await
    }

    /// Connects with prepared options (e.g. a `search_path` that confines the
    /// run to one schema) and applies the migrations.
    pub async fn connect_with(options: PgConnectOptions) -> StoreResult<Self> {
        let options = options.options([(
            "idle_in_transaction_session_timeout",
            super::owner::STALLED_TRANSACTION_TIMEOUT,
        )]);
        // One connection first, within a bound: the pool would retry a
        // server that is down for its whole 30 s acquire timeout and then
        // say only that it timed out, where this says why at once.
        match tokio::time::timeout(
            FIRST_CONNECT_TIMEOUT,
            sqlx::PgConnection::connect_with(&options),
        )
        .await
        {
            Ok(Ok(first)) => {
                let _ = first.close().await;
            }
            Ok(Err(e)) => return Err(connect_error(&options, e)),
            Err(_) => {
                return Err(StoreError::Unreachable(format!(
                    "the PostgreSQL server at {}:{} did not answer within {} s",
                    options.get_host(),
                    options.get_port(),
                    FIRST_CONNECT_TIMEOUT.as_secs()
                )));
            }
        }
        let pool = PgPoolOptions::new()
            .max_connections(POOL_SIZE)
            .connect_with(options)
            .await?;
        MIGRATOR.run(&pool).await?;
        Ok(Self {
            pool,
            fence: super::owner::FenceCell::default(),
        })
    }

    /// Connects to `url` with the run confined to `schema` (created if
    /// missing), so several runs can share one database. The schema name is
    /// limited to lowercase ASCII letters, digits and underscores, at most 63
    /// characters, starting with a letter, because it is spliced into SQL.
    pub async fn connect_in_schema(url: &str, schema: &str) -> StoreResult<Self> {
        let valid = schema.len() <= 63
            && schema.starts_with(|c: char| c.is_ascii_lowercase())
            && schema
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_');
        if !valid {
            return Err(StoreError::InvalidName(schema.to_string()));
        }
        let options = PgConnectOptions::from_str(url)?;
        {
            use sqlx::Connection;
            let mut admin = sqlx::PgConnection::connect_with(&options).await?;
            sqlx::query(sqlx::AssertSqlSafe(format!(
                "CREATE SCHEMA IF NOT EXISTS {schema}"
            )))
            .execute(&mut admin)
            .await?;
            admin.close().await?;
        }
        Self::connect_with(options.options([("search_path", schema)])).await
    }

    /// Closes the pool's connections, waiting for those in use.
    pub async fn close(&self) {
        self.pool.close().await;
    }

    /// Why a completion or failure for `job_id` under `lease_id` from
    /// `worker` did not match a lease: another worker quoting the current
    /// lease is told so, anything else hears the job's state.
    async fn refusal(
        &self,
        executor: &mut sqlx::PgConnection,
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

super::shared::row_readers!(sqlx::postgres::PgRow);

impl Store for PostgresStore {
    super::shared::same_sql_store_methods!();

    async fn set_enumeration_complete(&self) -> StoreResult<()> {
        let done = sqlx::query("UPDATE run SET enumeration_complete = TRUE WHERE id = 1")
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
            let mut builder: QueryBuilder<Postgres> =
                QueryBuilder::new("INSERT INTO jobs (id, design) ");
            builder.push_values(chunk.drain(..), |mut b, (id, design)| {
                b.push_bind(id).push_bind(design);
            });
            builder.push(" ON CONFLICT (id) DO NOTHING");
            inserted += builder.build().execute(&self.pool).await?.rows_affected();
        }
        Ok(inserted)
    }

    async fn register_worker(&self, name: &str, threads: u32, now_ms: i64) -> StoreResult<u64> {
        let id: i64 = sqlx::query_scalar(
            "INSERT INTO workers (name, threads, registered_ms, last_heartbeat_ms) VALUES ($1, $2, $3, $3) RETURNING id",
        )
        .bind(name)
        .bind(i32::try_from(threads).unwrap_or(i32::MAX))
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
        // One statement; SKIP LOCKED makes concurrent leases take disjoint
        // rows instead of blocking on (or double-taking) each other's.
        let rows = sqlx::query(
            "UPDATE jobs SET state = 'leased', lease_id = $1, lease_expiry_ms = $2, worker_id = $3 \
             WHERE id IN (SELECT id FROM jobs WHERE state = 'pending' ORDER BY id LIMIT $4 FOR UPDATE SKIP LOCKED) \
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
        .bind(i32::try_from(max_attempts.max(1)).unwrap_or(i32::MAX))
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
        let ids = completions
            .iter()
            .map(|c| id_to_db(c.job_id))
            .collect::<StoreResult<Vec<_>>>()?;
        let leases: Vec<&str> = completions.iter().map(|c| c.lease_id.as_str()).collect();
        let states: Vec<&str> = completions
            .iter()
            .map(|c| verdict_state(c.verdict))
            .collect();
        let mut tx = self.pool.begin().await?;
        super::owner::check_fence_postgres(&self.fence, &mut tx).await?;
        // The whole batch in two statements, arrays bound as parameters: a
        // statement per result would cost a network round trip each.
        let accepted: Vec<i64> = sqlx::query_scalar(
            "UPDATE jobs SET state = b.state, lease_expiry_ms = NULL \
             FROM UNNEST($1::bigint[], $2::text[], $3::text[]) AS b(id, lease_id, state) \
             WHERE jobs.id = b.id AND jobs.state = 'leased' AND jobs.lease_id = b.lease_id \
               AND jobs.worker_id = $4 \
             RETURNING jobs.id",
        )
        .bind(&ids)
        .bind(&leases)
        .bind(&states)
        .bind(worker)
        .fetch_all(&mut *tx)
        .await?;
        let accepted: HashSet<i64> = accepted.into_iter().collect();
        if !accepted.is_empty() {
            let mut done_ids = Vec::with_capacity(accepted.len());
            let mut metrics = Vec::with_capacity(accepted.len());
            for (id, c) in ids.iter().zip(completions) {
                if accepted.contains(id) {
                    done_ids.push(*id);
                    metrics.push(to_json(&c.metrics)?);
                }
            }
            sqlx::query(
                "INSERT INTO results (job_id, metrics, recorded_ms) \
                 SELECT id, metrics, $3 FROM UNNEST($1::bigint[], $2::text[]) AS b(id, metrics)",
            )
            .bind(&done_ids)
            .bind(&metrics)
            .bind(now_ms)
            .execute(&mut *tx)
            .await?;
        }
        let mut outcome = CompleteOutcome::default();
        for (id, c) in ids.iter().zip(completions) {
            if accepted.contains(id) {
                outcome.accepted.push(c.job_id);
            } else {
                let refusal = self.refusal(&mut tx, *id, &c.lease_id, worker).await?;
                outcome.refused.push((c.job_id, refusal));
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
        .bind(i32::try_from(max_attempts.max(1)).unwrap_or(i32::MAX))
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
        // Fold the ledger of migration 0002 first, so that what is summed
        // below stays as short as the statements since the last read. One
        // reader folds at a time (the others skip it: their sum is exact
        // either way); folding moves rows between the two tables in one
        // transaction, so a reader's snapshot sees each delta exactly once.
        let mut tx = self.pool.begin().await?;
        let folding: bool = sqlx::query_scalar("SELECT pg_try_advisory_xact_lock($1)")
            .bind(COUNTS_FOLD_LOCK)
            .fetch_one(&mut *tx)
            .await?;
        if folding {
            sqlx::query(
                "WITH moved AS (DELETE FROM job_count_deltas RETURNING state, n),                       sums AS (SELECT state, SUM(n) AS n FROM moved GROUP BY state)                  UPDATE job_count_totals t SET n = t.n + sums.n FROM sums WHERE t.state = sums.state",
            )
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        let rows = sqlx::query(
            "SELECT t.state, (t.n + COALESCE(d.n, 0))::BIGINT AS n FROM job_count_totals t \
             LEFT JOIN (SELECT state, SUM(n) AS n FROM job_count_deltas GROUP BY state) d \
             ON d.state = t.state",
        )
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
                    threads: u32::try_from(row.try_get::<i32, _>("threads")?).unwrap_or(0),
                    last_heartbeat_ms: row.try_get("last_heartbeat_ms")?,
                })
            })
            .collect()
    }

    async fn update_survivors(&self, insert: &[u64], delete: &[u64]) -> StoreResult<()> {
        let mut tx = self.pool.begin().await?;
        super::owner::check_fence_postgres(&self.fence, &mut tx).await?;
        // One statement each way whatever the number of ids: they travel as
        // one BIGINT array.
        let ids = |ids: &[u64]| {
            ids.iter()
                .map(|id| id_to_db(*id))
                .collect::<StoreResult<Vec<i64>>>()
        };
        if !delete.is_empty() {
            sqlx::query("DELETE FROM survivors WHERE job_id = ANY($1)")
                .bind(ids(delete)?)
                .execute(&mut *tx)
                .await?;
        }
        if !insert.is_empty() {
            sqlx::query(
                "INSERT INTO survivors (job_id) SELECT UNNEST($1::BIGINT[]) \
                 ON CONFLICT (job_id) DO NOTHING",
            )
            .bind(ids(insert)?)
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
                    attempts: u32::try_from(row.try_get::<i32, _>("attempts")?).unwrap_or(u32::MAX),
                    last_error: row
                        .try_get::<Option<String>, _>("last_error")?
                        .unwrap_or_default(),
                })
            })
            .collect()
    }
}

/// The version lives in `survivors_version` (migration 0004). Under
/// PostgreSQL's default isolation each statement sees its own snapshot, so
/// `versioned_survivors` reads in a repeatable-read transaction: both of its
/// statements see the database as of its first one.
impl super::SurvivorsVersion for PostgresStore {
    async fn survivors_version(&self) -> StoreResult<u64> {
        let v: i64 = sqlx::query_scalar("SELECT v FROM survivors_version WHERE id = 1")
            .fetch_one(&self.pool)
            .await?;
        id_from_db(v)
    }

    async fn versioned_survivors(&self) -> StoreResult<super::VersionedSurvivors> {
        let mut tx = self.pool.begin().await?;
        sqlx::query("SET TRANSACTION ISOLATION LEVEL REPEATABLE READ, READ ONLY")
            .execute(&mut *tx)
            .await?;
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
