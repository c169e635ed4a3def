//! `seeker retry-failed`: puts the failed jobs of a run back in the queue,
//! on the run's database, with their attempts and record of failing
//! workers cleared. It works beside a running seeker too (its workers lease
//! the jobs again, since the coordinator leases from the table); a finished
//! run's seeker has exited, so `seeker start` with the same arguments then
//! evaluates them.

use crate::results::{ResultsError, open_db};
use seeker_store::Isolation;

/// Re-queues every failed job of the run at `url`; returns how many.
pub async fn retry_failed(url: &str) -> Result<u64, ResultsError> {
    let store = open_db(url).await?;
    Ok(store.retry_failed().await?)
}
