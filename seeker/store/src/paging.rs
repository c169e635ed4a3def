//! Paged reads of the surviving set: a page of survivors after a job id, by
//! job id, so that a client can read any number of them in bounded
//! messages (the `Survivors` RPC's cursor) without the store holding them
//! all in memory at once.

use std::future::Future;

use sqlx::Row;

use super::{
    AnyStore, JobState, PostgresStore, SqliteStore, StoreResult, StoredResult, id_from_db,
    id_to_db, parse_design, parse_metrics,
};

/// The store's paged reads; `Store` requires them.
pub trait Paging: Send + Sync + 'static {
    /// At most `limit` survivors with job id greater than `after` (from the
    /// first when `None`), by job id, with their designs and metrics.
    fn survivors_page(
        &self,
        after: Option<u64>,
        limit: u32,
    ) -> impl Future<Output = StoreResult<Vec<StoredResult>>> + Send;
}

/// The cursor as the databases compare it: every id is at least 0.
fn after_db(after: Option<u64>) -> StoreResult<i64> {
    match after {
        Some(id) => id_to_db(id),
        None => Ok(-1),
    }
}

/// A survivor's row: the job's id, design and state, and its metrics.
fn survivor_from<R>(row: &R) -> StoreResult<StoredResult>
where
    R: Row,
    for<'c> &'c str: sqlx::ColumnIndex<R>,
    for<'r> i64: sqlx::Decode<'r, R::Database> + sqlx::Type<R::Database>,
    for<'r> String: sqlx::Decode<'r, R::Database> + sqlx::Type<R::Database>,
{
    Ok(StoredResult {
        job_id: id_from_db(row.try_get("id")?)?,
        design: parse_design(&row.try_get::<String, _>("design")?)?,
        state: JobState::parse(&row.try_get::<String, _>("state")?)?,
        metrics: parse_metrics(&row.try_get::<String, _>("metrics")?)?,
    })
}

impl Paging for SqliteStore {
    async fn survivors_page(
        &self,
        after: Option<u64>,
        limit: u32,
    ) -> StoreResult<Vec<StoredResult>> {
        let rows = sqlx::query(
            "SELECT j.id, j.design, j.state, r.metrics FROM survivors s \
             JOIN jobs j ON j.id = s.job_id JOIN results r ON r.job_id = s.job_id \
             WHERE s.job_id > ?1 ORDER BY s.job_id LIMIT ?2",
        )
        .bind(after_db(after)?)
        .bind(i64::from(limit))
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(survivor_from).collect()
    }
}

impl Paging for PostgresStore {
    async fn survivors_page(
        &self,
        after: Option<u64>,
        limit: u32,
    ) -> StoreResult<Vec<StoredResult>> {
        let rows = sqlx::query(
            "SELECT j.id, j.design, j.state, r.metrics FROM survivors s \
             JOIN jobs j ON j.id = s.job_id JOIN results r ON r.job_id = s.job_id \
             WHERE s.job_id > $1 ORDER BY s.job_id LIMIT $2",
        )
        .bind(after_db(after)?)
        .bind(i64::from(limit))
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(survivor_from).collect()
    }
}

impl Paging for AnyStore {
    async fn survivors_page(
        &self,
        after: Option<u64>,
        limit: u32,
    ) -> StoreResult<Vec<StoredResult>> {
        match self {
            AnyStore::Sqlite(s) => s.survivors_page(after, limit).await,
            AnyStore::Postgres(s) => s.survivors_page(after, limit).await,
        }
    }
}
