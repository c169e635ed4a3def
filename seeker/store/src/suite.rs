//! The store test suite: every test is a generic function over `Store`, run
//! once against an in-memory SQLite database and once against the real
//! PostgreSQL server, each test in its own freshly created schema so that
//! parallel tests never see each other's rows.
//!
//! PostgreSQL is taken from `SEEKER_TEST_POSTGRES_URL`, else
//! `postgres://postgres@127.0.0.1:5432/test`. If it cannot be reached the
//! PostgreSQL tests fail, saying so: CI starts the server, so an unreachable
//! one is a defect to see, not a reason to pass.

use std::collections::BTreeSet;

use sqlx::Connection;
use sqlx::postgres::PgConnection;

use super::*;
use seeker_model::job::DesignValue;

const DEFAULT_PG_URL: &str = "postgres://postgres@127.0.0.1:5432/test";

pub(crate) fn design(i: u64) -> Design {
    let mut d = Design::new();
    // Exactly representable values, so equality after a JSON round trip is
    // exact: 9.0 + 0.5 i.
    d.insert(
        "axle_ratio".into(),
        DesignValue::Number(9.0 + 0.5 * i as f64),
    );
    d.insert(
        "storage".into(),
        DesignValue::Text(
            if i.is_multiple_of(2) {
                "ultracapacitor"
            } else {
                "nimh"
            }
            .into(),
        ),
    );
    d
}

pub(crate) fn metrics(i: u64) -> Metrics {
    let mut m = Metrics::new();
    m.insert("fuel_l".into(), 10.0 + i as f64);
    m.insert("mass_kg".into(), 1500.0);
    m
}

fn meta() -> RunMeta {
    RunMeta {
        space_digest: "digest-a".into(),
        spec: "{\"base\":\"fmtv\"}".into(),
        tests: vec!["grade_60pct".into(), "accel_0_30mph".into()],
        metric_names: vec!["fuel_l".into(), "mass_kg".into()],
    }
}

pub(crate) async fn setup<S: Store>(s: &S, n: u64) {
    s.init_run(&meta(), 0).await.expect("init run");
    let inserted = s
        .insert_jobs((0..n).map(|i| (i, design(i))))
        .await
        .expect("insert jobs");
    assert_eq!(inserted, n);
}

pub(crate) fn completion(job_id: u64, lease_id: &str) -> Completion {
    Completion {
        job_id,
        lease_id: lease_id.to_string(),
        metrics: metrics(job_id),
        verdict: Verdict::Done,
    }
}

async fn all_results<S: Store>(s: &S) -> Vec<StoredResult> {
    s.results_page(None, 1_000_000).await.expect("results")
}

pub(super) async fn init_run_is_idempotent_and_refuses_another_space<S: Store>(s: &S) {
    assert_eq!(s.run_info().await.expect("run info"), None);
    let first = s.init_run(&meta(), 5).await.expect("init");
    assert_eq!(first.meta, meta());
    assert_eq!(first.control, RunControl::Running);
    assert!(!first.enumeration_complete);
    // A restart presenting the same space gets the stored run back.
    let again = s.init_run(&meta(), 6).await.expect("re-init");
    assert_eq!(again, first);
    let mut other = meta();
    other.space_digest = "digest-b".into();
    match s.init_run(&other, 7).await {
        Err(StoreError::RunMismatch { found, expected }) => {
            assert_eq!(found, "digest-a");
            assert_eq!(expected, "digest-b");
        }
        other => panic!("expected a mismatch, got {other:?}"),
    }
}

pub(super) async fn run_control_and_enumeration_flag<S: Store>(s: &S) {
    assert!(matches!(
        s.set_run_control(RunControl::Paused).await,
        Err(StoreError::NoRun)
    ));
    s.init_run(&meta(), 0).await.expect("init");
    s.set_run_control(RunControl::Paused).await.expect("pause");
    assert_eq!(
        s.run_info().await.expect("info").expect("run").control,
        RunControl::Paused
    );
    s.set_run_control(RunControl::Cancelled)
        .await
        .expect("cancel");
    s.set_enumeration_complete().await.expect("flag");
    let info = s.run_info().await.expect("info").expect("run");
    assert_eq!(info.control, RunControl::Cancelled);
    assert!(info.enumeration_complete);
}

pub(super) async fn insert_jobs_streams_chunks_and_skips_existing_ids<S: Store>(s: &S) {
    // 2,500 rows span three insert chunks of 1,000.
    setup(s, 2500).await;
    assert_eq!(
        s.counts().await.expect("counts"),
        Counts {
            pending: 2500,
            ..Counts::default()
        }
    );
    // Replaying the enumeration after a restart adds only the 500 new ids.
    let again = s
        .insert_jobs((0..3000).map(|i| (i, design(i))))
        .await
        .expect("replay");
    assert_eq!(again, 500);
    assert_eq!(s.counts().await.expect("counts").total(), 3000);
}

pub(super) async fn a_non_finite_design_value_is_refused<S: Store>(s: &S) {
    s.init_run(&meta(), 0).await.expect("init");
    let mut bad = design(1);
    bad.insert("axle_ratio".into(), DesignValue::Number(f64::NAN));
    let err = s
        .insert_jobs([(0, design(0)), (1, bad)])
        .await
        .expect_err("NaN refused");
    assert!(
        matches!(&err, StoreError::InvalidDesign(m) if m.contains("axle_ratio")),
        "{err}"
    );
    // The chunk holding it was not written.
    assert_eq!(s.counts().await.expect("counts").total(), 0);
}

pub(super) async fn lease_takes_lowest_pending_ids_once<S: Store>(s: &S) {
    setup(s, 10).await;
    let w = s.register_worker("w", 4, 0).await.expect("worker");
    let a = s.lease(w, 4, 1000, 30_000).await.expect("lease a");
    assert_eq!(a.expires_ms, 31_000);
    assert_eq!(
        a.jobs.iter().map(|j| j.job_id).collect::<Vec<_>>(),
        vec![0, 1, 2, 3]
    );
    assert_eq!(a.jobs[3].design, design(3));
    let b = s.lease(w, 4, 1000, 30_000).await.expect("lease b");
    assert_eq!(
        b.jobs.iter().map(|j| j.job_id).collect::<Vec<_>>(),
        vec![4, 5, 6, 7]
    );
    assert_ne!(a.lease_id, b.lease_id);
    let c = s.lease(w, 4, 1000, 30_000).await.expect("lease c");
    assert_eq!(
        c.jobs.iter().map(|j| j.job_id).collect::<Vec<_>>(),
        vec![8, 9]
    );
    let d = s.lease(w, 4, 1000, 30_000).await.expect("lease d");
    assert!(d.jobs.is_empty());
    assert_eq!(
        s.counts().await.expect("counts"),
        Counts {
            leased: 10,
            ..Counts::default()
        }
    );
}

pub(super) async fn complete_records_once_and_refuses_stale_leases<S: Store>(s: &S) {
    setup(s, 3).await;
    let w = s.register_worker("w", 1, 0).await.expect("worker");
    let lease = s.lease(w, 2, 0, 10_000).await.expect("lease");
    // A wrong lease id and an unknown job change nothing.
    let bad = s
        .complete(
            w,
            &[
                completion(0, "not-a-lease"),
                completion(99, &lease.lease_id),
            ],
            10,
        )
        .await
        .expect("complete");
    assert!(bad.accepted.is_empty());
    assert_eq!(
        bad.refused,
        vec![
            (
                0,
                Refusal::NotLeased {
                    state: JobState::Leased
                }
            ),
            (99, Refusal::UnknownJob)
        ]
    );
    // Job 2 is pending, not leased by anyone.
    let pending = s
        .complete(w, &[completion(2, &lease.lease_id)], 10)
        .await
        .expect("complete");
    assert_eq!(
        pending.refused,
        vec![(
            2,
            Refusal::NotLeased {
                state: JobState::Pending
            }
        )]
    );
    assert!(all_results(s).await.is_empty());
    assert_eq!(
        s.counts().await.expect("counts"),
        Counts {
            pending: 1,
            leased: 2,
            ..Counts::default()
        }
    );

    let mut rejected = completion(1, &lease.lease_id);
    rejected.verdict = Verdict::Rejected;
    let ok = s
        .complete(w, &[completion(0, &lease.lease_id), rejected], 20)
        .await
        .expect("complete");
    assert_eq!(ok.accepted, vec![0, 1]);
    assert!(ok.refused.is_empty());
    // The same results again (a retried RPC) are refused: recorded once.
    let dup = s
        .complete(w, &[completion(0, &lease.lease_id)], 30)
        .await
        .expect("complete");
    assert_eq!(
        dup.refused,
        vec![(
            0,
            Refusal::NotLeased {
                state: JobState::Done
            }
        )]
    );
    let results = all_results(s).await;
    assert_eq!(results.len(), 2);
    assert_eq!(results[0].job_id, 0);
    assert_eq!(results[0].state, JobState::Done);
    assert_eq!(results[0].metrics, metrics(0));
    assert_eq!(results[0].design, design(0));
    assert_eq!(results[1].state, JobState::Rejected);
    assert_eq!(
        s.counts().await.expect("counts"),
        Counts {
            pending: 1,
            done: 1,
            rejected: 1,
            ..Counts::default()
        }
    );
}

pub(super) async fn a_job_twice_in_one_batch_is_recorded_once<S: Store>(s: &S) {
    setup(s, 2).await;
    let w = s.register_worker("w", 1, 0).await.expect("worker");
    let lease = s.lease(w, 2, 0, 10_000).await.expect("lease");
    let mut second = completion(0, &lease.lease_id);
    second.metrics.insert("fuel_l".into(), 99.0);
    let outcome = s
        .complete(
            w,
            &[
                completion(0, &lease.lease_id),
                second,
                completion(1, &lease.lease_id),
            ],
            1,
        )
        .await
        .expect("complete");
    assert_eq!(outcome.accepted, vec![0, 1]);
    assert_eq!(
        outcome.refused,
        vec![(
            0,
            Refusal::NotLeased {
                state: JobState::Done
            }
        )]
    );
    let results = all_results(s).await;
    assert_eq!(results.len(), 2);
    // The first result for job 0 is the one kept: fuel 10 + 0 = 10 l.
    assert_eq!(results[0].metrics, metrics(0));
}

pub(super) async fn expired_lease_is_swept_and_its_late_result_refused<S: Store>(s: &S) {
    setup(s, 2).await;
    let w = s.register_worker("w", 1, 0).await.expect("worker");
    let lease = s.lease(w, 2, 0, 1000).await.expect("lease");
    // Not yet expired at 999 (expiry is 1000; the sweep takes expiry < now).
    assert_eq!(
        s.expire_leases(999, 3).await.expect("sweep"),
        ExpireOutcome::default()
    );
    // Past expiry but not yet swept: nobody else holds job 0, so its result
    // is accepted (the documented policy).
    let late_unswept = s
        .complete(w, &[completion(0, &lease.lease_id)], 1500)
        .await
        .expect("complete");
    assert_eq!(late_unswept.accepted, vec![0]);
    // The sweep puts job 1 back in the queue, counting one attempt.
    assert_eq!(
        s.expire_leases(2000, 3).await.expect("sweep"),
        ExpireOutcome {
            requeued: 1,
            failed: 0
        }
    );
    assert_eq!(
        s.counts().await.expect("counts"),
        Counts {
            pending: 1,
            done: 1,
            ..Counts::default()
        }
    );
    // The stalled worker's result for job 1 is now refused and changes nothing.
    let stale = s
        .complete(w, &[completion(1, &lease.lease_id)], 2100)
        .await
        .expect("complete");
    assert_eq!(
        stale.refused,
        vec![(
            1,
            Refusal::NotLeased {
                state: JobState::Pending
            }
        )]
    );
    assert_eq!(all_results(s).await.len(), 1);
    // Another worker leases it again and completes it; the first worker's
    // result stays refused.
    let w2 = s.register_worker("w2", 1, 0).await.expect("worker");
    let again = s.lease(w2, 5, 2200, 1000).await.expect("lease");
    assert_eq!(
        again.jobs.iter().map(|j| j.job_id).collect::<Vec<_>>(),
        vec![1]
    );
    let stale = s
        .complete(w, &[completion(1, &lease.lease_id)], 2300)
        .await
        .expect("complete");
    assert_eq!(
        stale.refused,
        vec![(
            1,
            Refusal::NotLeased {
                state: JobState::Leased
            }
        )]
    );
    let ok = s
        .complete(w2, &[completion(1, &again.lease_id)], 2300)
        .await
        .expect("complete");
    assert_eq!(ok.accepted, vec![1]);
    let results = all_results(s).await;
    assert_eq!(
        results.iter().map(|r| r.job_id).collect::<Vec<_>>(),
        vec![0, 1]
    );
}

pub(super) async fn heartbeat_extends_only_current_leases<S: Store>(s: &S) {
    setup(s, 2).await;
    let w = s.register_worker("w", 1, 0).await.expect("worker");
    let other = s.register_worker("other", 1, 0).await.expect("worker");
    let lease = s.lease(w, 1, 0, 1000).await.expect("lease");
    let lost = s
        .heartbeat(w, &[lease.lease_id.clone(), "gone".to_string()], 900, 1000)
        .await
        .expect("heartbeat");
    assert_eq!(lost, vec!["gone".to_string()]);
    // Extended to 1900: a sweep at 1500 leaves it alone.
    assert_eq!(
        s.expire_leases(1500, 3).await.expect("sweep"),
        ExpireOutcome::default()
    );
    // Another worker cannot extend a lease it does not hold.
    let lost = s
        .heartbeat(other, std::slice::from_ref(&lease.lease_id), 1800, 10_000)
        .await
        .expect("hb");
    assert_eq!(lost, vec![lease.lease_id.clone()]);
    assert_eq!(
        s.expire_leases(2000, 3).await.expect("sweep"),
        ExpireOutcome {
            requeued: 1,
            failed: 0
        }
    );
    let workers = s.workers().await.expect("workers");
    assert_eq!(workers.len(), 2);
    assert_eq!(workers[0].name, "w");
    assert_eq!(workers[0].threads, 1);
    assert_eq!(workers[0].last_heartbeat_ms, 900);
    assert_eq!(workers[1].last_heartbeat_ms, 1800);
    assert!(s.worker_exists(w).await.expect("exists"));
    assert!(!s.worker_exists(12345).await.expect("exists"));
}

/// A worker that quotes another worker's lease, in a completion (batched
/// or one by one) or a failure report, is refused and changes nothing; the
/// holder then completes the job.
pub(super) async fn only_the_lease_holder_completes_or_fails_a_job<S: Store>(s: &S) {
    setup(s, 2).await;
    let w = s.register_worker("w", 1, 0).await.expect("worker");
    let intruder = s.register_worker("intruder", 1, 0).await.expect("worker");
    let lease = s.lease(w, 2, 0, 10_000).await.expect("lease");
    let batch = s
        .complete(intruder, &[completion(0, &lease.lease_id)], 10)
        .await
        .expect("complete");
    assert_eq!(batch.refused, vec![(0, Refusal::OtherWorker)]);
    assert!(batch.accepted.is_empty());
    // Twice the same job takes the row-by-row path.
    let rows = s
        .complete(
            intruder,
            &[
                completion(1, &lease.lease_id),
                completion(1, &lease.lease_id),
            ],
            10,
        )
        .await
        .expect("complete");
    assert!(rows.accepted.is_empty());
    assert_eq!(rows.refused[0], (1, Refusal::OtherWorker));
    assert_eq!(
        s.report_failure(intruder, 0, &lease.lease_id, "e", 3)
            .await
            .expect("report"),
        FailureOutcome::Refused(Refusal::OtherWorker)
    );
    assert_eq!(
        s.counts().await.expect("counts"),
        Counts {
            leased: 2,
            ..Counts::default()
        }
    );
    let ok = s
        .complete(
            w,
            &[
                completion(0, &lease.lease_id),
                completion(1, &lease.lease_id),
            ],
            20,
        )
        .await
        .expect("complete");
    assert_eq!(ok.accepted, vec![0, 1]);
}

pub(super) async fn failures_requeue_until_attempts_run_out<S: Store>(s: &S) {
    setup(s, 1).await;
    let w = s.register_worker("w", 1, 0).await.expect("worker");
    for attempt in 1..=3u32 {
        let lease = s.lease(w, 1, 0, 1000).await.expect("lease");
        assert_eq!(
            lease.jobs.len(),
            1,
            "attempt {attempt} must find the job pending"
        );
        let outcome = s
            .report_failure(
                w,
                0,
                &lease.lease_id,
                &format!("solver diverged #{attempt}"),
                3,
            )
            .await
            .expect("report");
        let expected = if attempt < 3 {
            FailureOutcome::Requeued
        } else {
            FailureOutcome::Failed
        };
        assert_eq!(outcome, expected);
        // The same report again is stale.
        let again = s
            .report_failure(w, 0, &lease.lease_id, "again", 3)
            .await
            .expect("report");
        assert!(
            matches!(again, FailureOutcome::Refused(Refusal::NotLeased { .. })),
            "{again:?}"
        );
    }
    assert!(s.lease(w, 1, 0, 1000).await.expect("lease").jobs.is_empty());
    assert_eq!(
        s.counts().await.expect("counts"),
        Counts {
            failed: 1,
            ..Counts::default()
        }
    );
    let failed = s.failed_jobs().await.expect("failed");
    assert_eq!(failed.len(), 1);
    assert_eq!(failed[0].attempts, 3);
    assert_eq!(failed[0].last_error, "solver diverged #3");
    assert_eq!(failed[0].design, design(0));
    assert_eq!(
        s.report_failure(w, 7, "x", "e", 3).await.expect("report"),
        FailureOutcome::Refused(Refusal::UnknownJob)
    );
}

/// A run's evaluator is recorded once; a later record keeps the first.
pub(super) async fn the_first_recorded_evaluator_is_kept<S: Store>(s: &S) {
    assert!(matches!(
        s.record_run_evaluator("sim-core: a").await,
        Err(StoreError::NoRun)
    ));
    setup(s, 1).await;
    assert_eq!(s.run_evaluator().await.expect("read"), None);
    s.record_run_evaluator("sim-core: a").await.expect("record");
    s.record_run_evaluator("bench: b")
        .await
        .expect("record again");
    assert_eq!(
        s.run_evaluator().await.expect("read").as_deref(),
        Some("sim-core: a")
    );
}

/// The jobs a dead seeker's own workers held go back at once, uncharged;
/// a remote worker's and the new seeker's own workers' stay leased.
pub(super) async fn a_dead_seekers_local_leases_are_released_uncharged<S: Store>(s: &S) {
    setup(s, 9).await;
    let dead = s.register_worker("local", 2, 0).await.expect("worker");
    s.mark_local(dead, "seeker-a").await.expect("mark");
    let remote = s.register_worker("remote", 2, 0).await.expect("worker");
    let mine = s.register_worker("local", 2, 0).await.expect("worker");
    s.mark_local(mine, "seeker-b").await.expect("mark");
    for w in [dead, remote, mine] {
        assert_eq!(s.lease(w, 3, 0, 1000).await.expect("lease").jobs.len(), 3);
    }
    assert_eq!(
        s.release_dead_local_leases("seeker-b")
            .await
            .expect("release"),
        3
    );
    let c = s.counts().await.expect("counts");
    assert_eq!((c.pending, c.leased), (3, 6));
    // Released, not expired: nothing charged, and a second call finds
    // nothing more.
    assert_eq!(s.expire_leases(500, 3).await.expect("sweep").requeued, 0);
    assert_eq!(
        s.release_dead_local_leases("seeker-b")
            .await
            .expect("release"),
        0
    );
    let again = s.lease(remote, 9, 600, 1000).await.expect("lease");
    assert_eq!(
        again.jobs.iter().map(|j| j.job_id).collect::<Vec<_>>(),
        [0, 1, 2],
        "the dead workers' jobs are pending again"
    );
    // Expired now, every job is charged once: the release charged none.
    s.expire_leases(5000, 1).await.expect("sweep");
    let failed = s.failed_jobs().await.expect("failed");
    assert_eq!(failed.len(), 9);
    assert!(failed.iter().all(|f| f.attempts == 1), "{failed:?}");
}

pub(super) async fn expired_leases_count_as_attempts<S: Store>(s: &S) {
    setup(s, 1).await;
    let w = s.register_worker("w", 1, 0).await.expect("worker");
    s.lease(w, 1, 0, 100).await.expect("lease");
    assert_eq!(
        s.expire_leases(200, 2).await.expect("sweep"),
        ExpireOutcome {
            requeued: 1,
            failed: 0
        }
    );
    s.lease(w, 1, 300, 100).await.expect("lease");
    assert_eq!(
        s.expire_leases(500, 2).await.expect("sweep"),
        ExpireOutcome {
            requeued: 0,
            failed: 1
        }
    );
    let failed = s.failed_jobs().await.expect("failed");
    assert_eq!(failed[0].attempts, 2);
    assert!(
        failed[0].last_error.contains("lease expired"),
        "{}",
        failed[0].last_error
    );
}

pub(super) async fn survivors_follow_the_archive<S: Store>(s: &S) {
    setup(s, 3).await;
    let w = s.register_worker("w", 1, 0).await.expect("worker");
    let lease = s.lease(w, 3, 0, 1000).await.expect("lease");
    let all: Vec<_> = (0..3).map(|i| completion(i, &lease.lease_id)).collect();
    s.complete(w, &all, 1).await.expect("complete");
    s.update_survivors(&[0, 1, 2], &[])
        .await
        .expect("survivors");
    s.update_survivors(&[2], &[1]).await.expect("survivors");
    let survivors = s.survivors().await.expect("survivors");
    assert_eq!(
        survivors.iter().map(|r| r.job_id).collect::<Vec<_>>(),
        vec![0, 2]
    );
    assert_eq!(survivors[1].design, design(2));
    assert_eq!(survivors[1].metrics, metrics(2));
    assert_eq!(s.survivor_count().await.expect("count"), 2);
}

/// One statement each way: a batch of thousands of ids, with repeats and
/// ids already present, lands whole, and a delete of ids not present is no
/// error.
pub(super) async fn survivors_change_in_large_batches<S: Store>(s: &S) {
    let n = 3_000u64;
    setup(s, n).await;
    let w = s.register_worker("w", 1, 0).await.expect("worker");
    let lease = s.lease(w, n as u32, 0, 1000).await.expect("lease");
    let all: Vec<_> = (0..n).map(|i| completion(i, &lease.lease_id)).collect();
    s.complete(w, &all, 1).await.expect("complete");
    let evens: Vec<u64> = (0..n).step_by(2).collect();
    s.update_survivors(&evens, &[]).await.expect("insert evens");
    // Every id again, evens repeated, and a delete of what is not there.
    let mut every: Vec<u64> = (0..n).collect();
    every.extend(&evens);
    s.update_survivors(&every, &[n + 7, n + 8])
        .await
        .expect("insert all");
    assert_eq!(s.survivor_count().await.expect("count"), n);
    let multiples_of_3: Vec<u64> = (0..n).step_by(3).collect();
    s.update_survivors(&[], &multiples_of_3)
        .await
        .expect("delete");
    let left: Vec<u64> = s
        .survivors()
        .await
        .expect("survivors")
        .iter()
        .map(|r| r.job_id)
        .collect();
    assert_eq!(left, (0..n).filter(|i| i % 3 != 0).collect::<Vec<_>>());
    s.update_survivors(&[], &[]).await.expect("nothing");
    assert_eq!(s.survivor_count().await.expect("count"), n - n.div_ceil(3));
}

pub(super) async fn results_page_through_every_result<S: Store>(s: &S) {
    setup(s, 5).await;
    let w = s.register_worker("w", 1, 0).await.expect("worker");
    let lease = s.lease(w, 5, 0, 1000).await.expect("lease");
    let all: Vec<_> = (0..5).map(|i| completion(i, &lease.lease_id)).collect();
    s.complete(w, &all, 1).await.expect("complete");
    let mut seen = Vec::new();
    let mut after = None;
    let mut pages = 0;
    loop {
        let page = s.results_page(after, 2).await.expect("page");
        if page.is_empty() {
            break;
        }
        pages += 1;
        after = page.last().map(|r| r.job_id);
        seen.extend(page.into_iter().map(|r| r.job_id));
    }
    // 5 results in pages of 2: 2 + 2 + 1.
    assert_eq!(pages, 3);
    assert_eq!(seen, vec![0, 1, 2, 3, 4]);
}

/// Metrics come back from the store bit for bit: the archive rebuilt from
/// them on a restart compares them with fresh results, and a value one ulp
/// off turns a tie into a win (927.8303187872527 was read back as
/// ...528 by serde_json's default float parser, which let a dominated
/// design into the survivors after a restart).
pub(super) async fn metrics_round_trip_bit_for_bit<S: Store>(s: &S) {
    setup(s, 1).await;
    let w = s.register_worker("w", 1, 0).await.expect("worker");
    let lease = s.lease(w, 1, 0, 1000).await.expect("lease");
    let values = [
        927.8303187872527,
        1.581167627046979,
        5.093905028524432,
        0.1 + 0.2,
        f64::MIN_POSITIVE,
        f64::MAX,
        -1.0e-300,
        std::f64::consts::PI,
    ];
    let mut m = Metrics::new();
    for (i, v) in values.iter().enumerate() {
        m.insert(format!("m{i}"), *v);
    }
    let c = Completion {
        job_id: 0,
        lease_id: lease.lease_id.clone(),
        metrics: m.clone(),
        verdict: Verdict::Done,
    };
    s.complete(w, &[c], 1).await.expect("complete");
    let back = &all_results(s).await[0].metrics;
    for (name, v) in &m {
        assert_eq!(
            back[name].to_bits(),
            v.to_bits(),
            "{name}: {v:?} came back as {:?}",
            back[name]
        );
    }
}

pub(super) async fn concurrent_leases_are_disjoint<S: Store + Clone>(s: &S) {
    setup(s, 400).await;
    let w = s.register_worker("w", 8, 0).await.expect("worker");
    let mut tasks = Vec::new();
    for _ in 0..8 {
        let s = s.clone();
        tasks.push(tokio::spawn(async move {
            let mut ids = Vec::new();
            loop {
                let lease = s.lease(w, 30, 0, 10_000).await.expect("lease");
                if lease.jobs.is_empty() {
                    return ids;
                }
                ids.extend(lease.jobs.into_iter().map(|j| j.job_id));
            }
        }));
    }
    let mut all = Vec::new();
    for t in tasks {
        all.extend(t.await.expect("task"));
    }
    let unique: BTreeSet<_> = all.iter().copied().collect();
    assert_eq!(all.len(), 400, "every job leased exactly once");
    assert_eq!(unique.len(), 400);
}

/// Counts straight from the job table, for checking the maintained ones.
pub(super) trait Recount {
    fn recount(&self) -> impl std::future::Future<Output = Counts> + Send;
}

fn counts_from_rows(rows: Vec<(String, i64)>) -> Counts {
    let mut c = Counts::default();
    for (state, n) in rows {
        let n = u64::try_from(n).expect("a count");
        match JobState::parse(&state).expect("state") {
            JobState::Pending => c.pending = n,
            JobState::Leased => c.leased = n,
            JobState::Done => c.done = n,
            JobState::Failed => c.failed = n,
            JobState::Rejected => c.rejected = n,
        }
    }
    c
}

impl Recount for SqliteStore {
    async fn recount(&self) -> Counts {
        counts_from_rows(
            sqlx::query_as("SELECT state, COUNT(*) FROM jobs GROUP BY state")
                .fetch_all(&self.pool)
                .await
                .expect("recount"),
        )
    }
}

impl Recount for PostgresStore {
    async fn recount(&self) -> Counts {
        counts_from_rows(
            sqlx::query_as("SELECT state, COUNT(*) FROM jobs GROUP BY state")
                .fetch_all(&self.pool)
                .await
                .expect("recount"),
        )
    }
}

/// The maintained counts equal a full count of the job table through every
/// kind of state change: replayed inserts, leases, completions and
/// rejections, failures that retry and that give up, leases that expire
/// (killed workers) and results refused afterwards, and all of it from
/// concurrent workers while another task keeps reading the counts (which on
/// PostgreSQL folds the ledger under the writers).
pub(super) async fn maintained_counts_match_a_recount<S: Store + Recount + Clone>(s: &S) {
    setup(s, 50).await;
    // Replayed inserts must not be counted twice.
    s.insert_jobs((0..60).map(|i| (i, design(i))))
        .await
        .expect("replay");
    let w = s.register_worker("w", 1, 0).await.expect("worker");
    let a = s.lease(w, 20, 0, 100).await.expect("lease");
    let done: Vec<_> = a.jobs[..8]
        .iter()
        .map(|j| completion(j.job_id, &a.lease_id))
        .collect();
    s.complete(w, &done, 1).await.expect("complete");
    let mut rejected = completion(a.jobs[8].job_id, &a.lease_id);
    rejected.verdict = Verdict::Rejected;
    s.complete(w, &[rejected], 1).await.expect("complete");
    s.report_failure(w, a.jobs[9].job_id, &a.lease_id, "e", 1)
        .await
        .expect("fail");
    assert_eq!(s.counts().await.expect("counts"), s.recount().await);
    // The worker is killed: its ten other jobs expire and go back.
    s.expire_leases(1000, 3).await.expect("sweep");
    // Its late result is refused and changes nothing.
    let late = s
        .complete(w, &[completion(a.jobs[10].job_id, &a.lease_id)], 1001)
        .await
        .expect("late complete");
    assert!(late.accepted.is_empty());
    let b = s.lease(w, 5, 2000, 100).await.expect("lease");
    assert_eq!(b.jobs.len(), 5);
    // 60 jobs: 8 done, 1 rejected, 1 failed (max 1 attempt), 5 leased, and
    // 60 - 15 = 45 pending (the 10 swept back among them).
    let expected = Counts {
        pending: 45,
        leased: 5,
        done: 8,
        failed: 1,
        rejected: 1,
    };
    assert_eq!(s.recount().await, expected);
    assert_eq!(s.counts().await.expect("counts"), expected);

    // Concurrent workers: each leases, completes half its jobs (some as
    // rejections), fails one for a retry, and is killed holding the rest.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let reader = {
        let (s, stop) = (s.clone(), stop.clone());
        tokio::spawn(async move {
            let mut reads = 0u32;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let c = s.counts().await.expect("counts");
                assert_eq!(c.total(), 60, "a read mid-run lost or doubled jobs: {c:?}");
                reads += 1;
                tokio::task::yield_now().await;
            }
            reads
        })
    };
    let mut tasks = Vec::new();
    for k in 0..4u64 {
        let s = s.clone();
        tasks.push(tokio::spawn(async move {
            let w = s.register_worker("w", 1, 0).await.expect("worker");
            for round in 0..3i64 {
                let now = 3000 + 1000 * round;
                let lease = s.lease(w, 4, now, 100).await.expect("lease");
                let Some((first, rest)) = lease.jobs.split_first() else {
                    break;
                };
                s.report_failure(w, first.job_id, &lease.lease_id, "retry", 3)
                    .await
                    .expect("fail");
                let finished: Vec<_> = rest
                    .iter()
                    .take(2)
                    .map(|j| {
                        let mut c = completion(j.job_id, &lease.lease_id);
                        if (j.job_id + k).is_multiple_of(3) {
                            c.verdict = Verdict::Rejected;
                        }
                        c
                    })
                    .collect();
                s.complete(w, &finished, now + 1).await.expect("complete");
            }
        }));
    }
    for t in tasks {
        t.await.expect("worker task");
    }
    s.expire_leases(1_000_000, 3).await.expect("sweep");
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    assert!(reader.await.expect("reader") > 0);
    let recount = s.recount().await;
    assert_eq!(recount.total(), 60);
    assert!(recount.done + recount.rejected > 9, "{recount:?}");
    assert_eq!(s.counts().await.expect("counts"), recount);
    // A second read (nothing left to fold) agrees too.
    assert_eq!(s.counts().await.expect("counts"), recount);
}

/// A PostgreSQL store confined to a schema created for one test.
pub(crate) struct PgTestDb {
    pub(crate) store: PostgresStore,
    schema: String,
    url: String,
}

impl PgTestDb {
    /// Creates a fresh schema and a store in it; panics, naming the server,
    /// if PostgreSQL cannot be reached.
    pub(crate) async fn create() -> Self {
        let url = std::env::var("SEEKER_TEST_POSTGRES_URL")
            .unwrap_or_else(|_| DEFAULT_PG_URL.to_string());
        let admin = match tokio::time::timeout(
            std::time::Duration::from_secs(10),
            PgConnection::connect(&url),
        )
        .await
        {
            Ok(Ok(c)) => c,
            Ok(Err(e)) => panic!(
                "PostgreSQL at {url} is unreachable ({e}); the store tests need it: start it (.ci/run does) or set SEEKER_TEST_POSTGRES_URL"
            ),
            Err(_) => {
                panic!("PostgreSQL at {url} did not answer within 10 s; the store tests need it")
            }
        };
        admin.close().await.expect("close the probe connection");
        let schema = format!("seeker_test_{}", uuid::Uuid::new_v4().simple());
        let store = PostgresStore::connect_in_schema(&url, &schema)
            .await
            .expect("open postgres store");
        Self { store, schema, url }
    }

    /// Drops the test's schema.
    pub(crate) async fn drop_schema(self) {
        self.store.close().await;
        let mut admin = PgConnection::connect(&self.url)
            .await
            .expect("reconnect to drop the schema");
        sqlx::query(sqlx::AssertSqlSafe(format!(
            "DROP SCHEMA {} CASCADE",
            self.schema
        )))
        .execute(&mut admin)
        .await
        .expect("drop test schema");
    }
}

macro_rules! suite {
    ($($name:ident),* $(,)?) => {
        mod sqlite_memory {
            $(
                #[tokio::test]
                async fn $name() {
                    let store = crate::SqliteStore::open_in_memory().await.expect("open sqlite");
                    super::$name(&store).await;
                }
            )*
        }
        mod postgres_server {
            $(
                #[tokio::test]
                async fn $name() {
                    let db = super::PgTestDb::create().await;
                    super::$name(&db.store).await;
                    db.drop_schema().await;
                }
            )*
        }
    };
}

pub(crate) use suite;

suite!(
    init_run_is_idempotent_and_refuses_another_space,
    run_control_and_enumeration_flag,
    insert_jobs_streams_chunks_and_skips_existing_ids,
    lease_takes_lowest_pending_ids_once,
    a_non_finite_design_value_is_refused,
    complete_records_once_and_refuses_stale_leases,
    a_job_twice_in_one_batch_is_recorded_once,
    expired_lease_is_swept_and_its_late_result_refused,
    heartbeat_extends_only_current_leases,
    only_the_lease_holder_completes_or_fails_a_job,
    failures_requeue_until_attempts_run_out,
    expired_leases_count_as_attempts,
    survivors_follow_the_archive,
    survivors_change_in_large_batches,
    results_page_through_every_result,
    metrics_round_trip_bit_for_bit,
    concurrent_leases_are_disjoint,
    maintained_counts_match_a_recount,
    a_dead_seekers_local_leases_are_released_uncharged,
    the_first_recorded_evaluator_is_kept,
);

#[tokio::test]
async fn sqlite_file_is_wal_and_survives_reopening() {
    let path =
        std::env::temp_dir().join(format!("seeker-store-{}.db", uuid::Uuid::new_v4().simple()));
    {
        let s = SqliteStore::open(&path).await.expect("open");
        setup(&s, 3).await;
        let w = s.register_worker("w", 1, 0).await.expect("worker");
        let lease = s.lease(w, 1, 0, 1000).await.expect("lease");
        s.complete(w, &[completion(0, &lease.lease_id)], 1)
            .await
            .expect("complete");
        let mode: String = sqlx::query_scalar("PRAGMA journal_mode")
            .fetch_one(&s.pool)
            .await
            .expect("pragma");
        assert_eq!(mode, "wal");
        s.pool.close().await;
    }
    // Reopening applies no migration twice and finds the same rows.
    let s = SqliteStore::open(&path).await.expect("reopen");
    assert_eq!(
        s.counts().await.expect("counts"),
        Counts {
            pending: 2,
            done: 1,
            ..Counts::default()
        }
    );
    assert_eq!(s.init_run(&meta(), 9).await.expect("init").meta, meta());
    s.pool.close().await;
    for suffix in ["", "-wal", "-shm"] {
        let mut p = path.clone().into_os_string();
        p.push(suffix);
        let _ = std::fs::remove_file(p);
    }
}

/// A reader opens a SQLite run without creating or migrating it, so it
/// cannot race a starting seeker's migrations: a missing file stays missing,
/// a file whose tables are not made yet is refused, a made one reads.
#[tokio::test]
async fn sqlite_readers_neither_create_nor_migrate() {
    let path = std::env::temp_dir().join(format!(
        "seeker-reader-{}.db",
        uuid::Uuid::new_v4().simple()
    ));
    assert!(SqliteStore::open_existing(&path).await.is_err());
    assert!(!path.exists(), "a reader created {}", path.display());

    // A file with no tables yet, as a seeker leaves it before migrating.
    {
        let options = sqlx::sqlite::SqliteConnectOptions::new()
            .filename(&path)
            .create_if_missing(true);
        let mut c = sqlx::SqliteConnection::connect_with(&options)
            .await
            .expect("create");
        sqlx::query("CREATE TABLE unrelated (x INTEGER)")
            .execute(&mut c)
            .await
            .expect("table");
        c.close().await.expect("close");
    }
    match SqliteStore::open_existing(&path).await {
        Err(StoreError::NotReady { found: 0, expected }) => assert!(expected >= 1),
        other => panic!("expected NotReady, got {other:?}"),
    }
    let tables: i64 = {
        let options = sqlx::sqlite::SqliteConnectOptions::new().filename(&path);
        let mut c = sqlx::SqliteConnection::connect_with(&options)
            .await
            .expect("open");
        let n = sqlx::query_scalar("SELECT COUNT(*) FROM sqlite_master WHERE type = 'table'")
            .fetch_one(&mut c)
            .await
            .expect("count");
        c.close().await.expect("close");
        n
    };
    assert_eq!(tables, 1, "the reader migrated the file");

    let s = SqliteStore::open(&path).await.expect("open and migrate");
    setup(&s, 2).await;
    s.pool.close().await;
    let r = SqliteStore::open_existing(&path).await.expect("reader");
    assert_eq!(r.counts().await.expect("counts").pending, 2);
    r.pool.close().await;
    for suffix in ["", "-wal", "-shm"] {
        let mut p = path.clone().into_os_string();
        p.push(suffix);
        let _ = std::fs::remove_file(p);
    }
}

/// The survivors' version moves with every change of the surviving set and
/// with nothing else: not with a result, not with an insert that conflicted
/// or a delete that found no row.
async fn survivors_version_follows_every_change_of_the_set<S: Store + SurvivorsVersion>(s: &S) {
    setup(s, 4).await;
    assert_eq!(s.survivors_version().await.expect("version"), 0);
    let w = s.register_worker("w", 1, 0).await.expect("worker");
    let lease = s.lease(w, 4, 0, 1000).await.expect("lease");
    let all: Vec<_> = (0..4).map(|i| completion(i, &lease.lease_id)).collect();
    s.complete(w, &all, 1).await.expect("complete");
    let read = s.versioned_survivors().await.expect("read");
    assert_eq!((read.version, read.survivors.len()), (0, 0));

    s.update_survivors(&[0, 1], &[]).await.expect("insert");
    let v1 = s.survivors_version().await.expect("version");
    assert!(v1 > 0, "an insert moved nothing: {v1}");
    let read = s.versioned_survivors().await.expect("read");
    assert_eq!(read.version, v1);
    let ids = |r: &VersionedSurvivors| r.survivors.iter().map(|x| x.job_id).collect::<Vec<_>>();
    assert_eq!(ids(&read), vec![0, 1]);
    assert_eq!(read.survivors[1].metrics, metrics(1));

    s.update_survivors(&[1], &[3_000]).await.expect("no change");
    assert_eq!(s.survivors_version().await.expect("version"), v1);

    s.update_survivors(&[2], &[0]).await.expect("swap");
    let read = s.versioned_survivors().await.expect("read");
    assert!(read.version > v1, "{} after {v1}", read.version);
    assert_eq!(ids(&read), vec![1, 2]);
}

#[tokio::test]
async fn sqlite_survivors_version_follows_every_change_of_the_set() {
    let store = SqliteStore::open_in_memory().await.expect("open sqlite");
    survivors_version_follows_every_change_of_the_set(&store).await;
}

#[tokio::test]
async fn postgres_survivors_version_follows_every_change_of_the_set() {
    let db = PgTestDb::create().await;
    survivors_version_follows_every_change_of_the_set(&db.store).await;
    db.drop_schema().await;
}
