//! The store methods whose SQL is the same text on both backends, and the
//! readers of the rows they return, written once. SQLite reads `$N` as the
//! N-th parameter as PostgreSQL does, so these bodies differ between the
//! backends only in the pool's type (or row type), which each macro call
//! takes from where it is written. What
//! differs (leasing, completion, counts, enumeration, the survivors'
//! updates) stays in `sqlite.rs` and `postgres.rs`, beside its dialect.

use super::{JobState, Verdict};

/// The job state a verdict leaves its job in.
pub(crate) fn verdict_state(verdict: Verdict) -> &'static str {
    match verdict {
        Verdict::Done => JobState::Done.as_str(),
        Verdict::Rejected => JobState::Rejected.as_str(),
    }
}

/// The readers of the run's row and of a stored result's, for a backend's
/// row type, and the run's columns they read.
macro_rules! row_readers {
    ($row:ty) => {
        fn run_info_from_row(row: &$row) -> StoreResult<RunInfo> {
            Ok(RunInfo {
                meta: RunMeta {
                    space_digest: row.try_get("space_digest")?,
                    spec: row.try_get("spec")?,
                    tests: parse_names(&row.try_get::<String, _>("tests")?)?,
                    metric_names: parse_names(&row.try_get::<String, _>("metric_names")?)?,
                },
                control: RunControl::parse(&row.try_get::<String, _>("state")?)?,
                enumeration_complete: row.try_get("enumeration_complete")?,
            })
        }

        fn stored_result_from_row(row: &$row) -> StoreResult<StoredResult> {
            Ok(StoredResult {
                job_id: id_from_db(row.try_get("id")?)?,
                design: parse_design(&row.try_get::<String, _>("design")?)?,
                state: JobState::parse(&row.try_get::<String, _>("state")?)?,
                metrics: parse_metrics(&row.try_get::<String, _>("metrics")?)?,
            })
        }

        const RUN_COLUMNS: &str = "SELECT space_digest, spec, tests, metric_names, state, enumeration_complete FROM run WHERE id = 1";
    };
}

/// The `Store` methods both backends share, for their `impl Store` blocks.
macro_rules! same_sql_store_methods {
    () => {
    async fn init_run(&self, meta: &RunMeta, now_ms: i64) -> StoreResult<RunInfo> {
        let mut tx = self.pool.begin().await?;
        let existing = sqlx::query(RUN_COLUMNS).fetch_optional(&mut *tx).await?;
        let info = match existing {
            Some(row) => {
                let info = run_info_from_row(&row)?;
                if info.meta.space_digest != meta.space_digest {
                    return Err(StoreError::RunMismatch {
                        found: info.meta.space_digest,
                        expected: meta.space_digest.clone(),
                    });
                }
                info
            }
            None => {
                sqlx::query(
                    "INSERT INTO run (id, space_digest, spec, tests, metric_names, created_ms) \
                     VALUES (1, $1, $2, $3, $4, $5)",
                )
                .bind(&meta.space_digest)
                .bind(&meta.spec)
                .bind(to_json(&meta.tests)?)
                .bind(to_json(&meta.metric_names)?)
                .bind(now_ms)
                .execute(&mut *tx)
                .await?;
                RunInfo {
                    meta: meta.clone(),
                    control: RunControl::Running,
                    enumeration_complete: false,
                }
            }
        };
        tx.commit().await?;
        Ok(info)
    }

    async fn run_info(&self) -> StoreResult<Option<RunInfo>> {
        let row = sqlx::query(RUN_COLUMNS).fetch_optional(&self.pool).await?;
        row.as_ref().map(run_info_from_row).transpose()
    }

    async fn run_evaluator(&self) -> StoreResult<Option<String>> {
        let v: Option<Option<String>> = sqlx::query_scalar("SELECT evaluator FROM run WHERE id = 1")
            .fetch_optional(&self.pool)
            .await?;
        Ok(v.flatten())
    }

    async fn record_run_evaluator(&self, evaluator: &str) -> StoreResult<()> {
        let done = sqlx::query("UPDATE run SET evaluator = COALESCE(evaluator, $1) WHERE id = 1")
            .bind(evaluator)
            .execute(&self.pool)
            .await?;
        if done.rows_affected() == 0 {
            return Err(StoreError::NoRun);
        }
        Ok(())
    }

    async fn set_run_control(&self, control: RunControl) -> StoreResult<()> {
        let done = sqlx::query("UPDATE run SET state = $1 WHERE id = 1")
            .bind(control.as_str())
            .execute(&self.pool)
            .await?;
        if done.rows_affected() == 0 {
            return Err(StoreError::NoRun);
        }
        Ok(())
    }

    async fn worker_exists(&self, worker_id: u64) -> StoreResult<bool> {
        let Ok(id) = i64::try_from(worker_id) else {
            return Ok(false);
        };
        let found: Option<i64> = sqlx::query_scalar("SELECT id FROM workers WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.pool)
            .await?;
        Ok(found.is_some())
    }

    async fn heartbeat(
        &self,
        worker_id: u64,
        lease_ids: &[String],
        now_ms: i64,
        ttl_ms: i64,
    ) -> StoreResult<Vec<String>> {
        let worker = id_to_db(worker_id)?;
        let expires_ms = now_ms.saturating_add(ttl_ms);
        let mut tx = self.pool.begin().await?;
        sqlx::query("UPDATE workers SET last_heartbeat_ms = $1 WHERE id = $2")
            .bind(now_ms)
            .bind(worker)
            .execute(&mut *tx)
            .await?;
        let mut lost = Vec::new();
        for lease_id in lease_ids {
            let done = sqlx::query(
                "UPDATE jobs SET lease_expiry_ms = $1 WHERE state = 'leased' AND lease_id = $2 AND worker_id = $3",
            )
            .bind(expires_ms)
            .bind(lease_id)
            .bind(worker)
            .execute(&mut *tx)
            .await?;
            if done.rows_affected() > 0 {
                continue;
            }
            // A spot check's lease (`checks.rs`) is held in its own table.
            let check = sqlx::query(
                "UPDATE spot_checks SET lease_expiry_ms = $1 \
                 WHERE lease_id = $2 AND checker = $3 AND stage <> 'closed'",
            )
            .bind(expires_ms)
            .bind(lease_id)
            .bind(worker)
            .execute(&mut *tx)
            .await?;
            if check.rows_affected() == 0 {
                lost.push(lease_id.clone());
            }
        }
        tx.commit().await?;
        Ok(lost)
    }

    async fn survivors(&self) -> StoreResult<Vec<StoredResult>> {
        let rows = sqlx::query(
            "SELECT j.id, j.design, j.state, r.metrics FROM survivors s \
             JOIN jobs j ON j.id = s.job_id JOIN results r ON r.job_id = s.job_id ORDER BY j.id",
        )
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(stored_result_from_row).collect()
    }

    async fn survivor_count(&self) -> StoreResult<u64> {
        let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM survivors")
            .fetch_one(&self.pool)
            .await?;
        id_from_db(n)
    }

    async fn results_page(&self, after: Option<u64>, limit: u32) -> StoreResult<Vec<StoredResult>> {
        let after = match after {
            Some(id) => id_to_db(id)?,
            None => -1,
        };
        let rows = sqlx::query(
            "SELECT j.id, j.design, j.state, r.metrics FROM results r JOIN jobs j ON j.id = r.job_id \
             WHERE r.job_id > $1 ORDER BY r.job_id LIMIT $2",
        )
        .bind(after)
        .bind(i64::from(limit))
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(stored_result_from_row).collect()
    }
    };
}

/// Completing a batch one job at a time (the path a batch takes when one of
/// its rows is refused), with the backend's fence check.
macro_rules! complete_row_by_row {
    ($fence_check:path) => {
        /// Records results one statement pair at a time, in order.
        async fn complete_row_by_row(
            &self,
            worker: i64,
            completions: &[Completion],
            now_ms: i64,
        ) -> StoreResult<CompleteOutcome> {
            let mut outcome = CompleteOutcome::default();
            let mut tx = self.pool.begin().await?;
            $fence_check(&self.fence, &mut tx).await?;
            for c in completions {
                let id = id_to_db(c.job_id)?;
                let done = sqlx::query(
                    "UPDATE jobs SET state = $1, lease_expiry_ms = NULL \
                 WHERE id = $2 AND state = 'leased' AND lease_id = $3 AND worker_id = $4",
                )
                .bind(verdict_state(c.verdict))
                .bind(id)
                .bind(&c.lease_id)
                .bind(worker)
                .execute(&mut *tx)
                .await?;
                if done.rows_affected() == 1 {
                    sqlx::query(
                        "INSERT INTO results (job_id, metrics, recorded_ms) VALUES ($1, $2, $3)",
                    )
                    .bind(id)
                    .bind(to_json(&c.metrics)?)
                    .bind(now_ms)
                    .execute(&mut *tx)
                    .await?;
                    outcome.accepted.push(c.job_id);
                } else {
                    let refusal = self.refusal(&mut tx, id, &c.lease_id, worker).await?;
                    outcome.refused.push((c.job_id, refusal));
                }
            }
            tx.commit().await?;
            Ok(outcome)
        }
    };
}

pub(crate) use {complete_row_by_row, row_readers, same_sql_store_methods};
