//! The SQL of worker isolation and of paged survivors on PostgreSQL: a
//! quarantine hands the worker's leased jobs back uncharged, an uncharged
//! requeue needs the lease, `retry-failed` clears a failed job, and
//! survivors come a page at a time after a cursor. Runs in a schema of its
//! own on the server named by SEEKER_TEST_POSTGRES_URL (default
//! postgres://postgres@127.0.0.1:5432/test) and fails, saying so, if that
//! server is unreachable.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use seeker_model::job::{Design, DesignValue, Metrics};
use seeker_store::{
    Completion, Counts, FailureOutcome, Isolation, Paging, PostgresStore, RunMeta, Store, Verdict,
};

#[tokio::test]
async fn isolation_and_paging_hold_on_postgres() {
    let url = std::env::var("SEEKER_TEST_POSTGRES_URL")
        .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/test".to_string());
    let schema = format!("seeker_iso_{}", uuid::Uuid::new_v4().simple());
    let store = match PostgresStore::connect_in_schema(&url, &schema).await {
        Ok(s) => s,
        Err(e) => {
            panic!("PostgreSQL at {url} is unreachable or unusable ({e}); this test needs it")
        }
    };
    let meta = RunMeta {
        space_digest: "pg-iso".into(),
        spec: String::new(),
        tests: vec![],
        metric_names: vec!["m".into()],
    };
    store.init_run(&meta, 0).await.expect("init");
    store
        .insert_jobs((0..10).map(|i| {
            let mut d = Design::new();
            d.insert("x".into(), DesignValue::Number(i as f64));
            (i, d)
        }))
        .await
        .expect("insert");
    let bad = store.register_worker("bad", 1, 0).await.expect("register");
    let good = store.register_worker("good", 1, 0).await.expect("register");

    // A quarantine hands back every job leased to the worker, uncharged.
    let lease = store.lease(bad, 4, 0, 60_000).await.expect("lease");
    assert_eq!(lease.jobs.len(), 4);
    let released = store
        .quarantine_worker(bad, "wrong metrics", 5)
        .await
        .expect("quarantine");
    assert_eq!(released, 4);
    // A second quarantine keeps the first reason.
    store
        .quarantine_worker(bad, "again", 6)
        .await
        .expect("quarantine");
    let q = store.quarantined_workers().await.expect("quarantined");
    assert_eq!(q.len(), 1);
    assert_eq!(
        (q[0].worker_id, q[0].reason.as_str(), q[0].since_ms),
        (bad, "wrong metrics", 5)
    );
    assert_eq!(
        store.counts().await.expect("counts"),
        Counts {
            pending: 10,
            ..Counts::default()
        }
    );

    // An uncharged requeue needs the lease; with it, no attempt is used.
    let lease = store.lease(good, 1, 0, 60_000).await.expect("lease");
    let job = lease.jobs[0].job_id;
    assert!(
        !store
            .requeue_uncharged(good, job, "not-the-lease", "e")
            .await
            .expect("requeue")
    );
    assert!(
        store
            .requeue_uncharged(good, job, &lease.lease_id, "e")
            .await
            .expect("requeue")
    );
    store.record_failer(job, good).await.expect("failer");
    store.record_failer(job, good).await.expect("failer twice");
    assert_eq!(store.job_failers(job).await.expect("failers"), vec![good]);

    // Failed for good, then back with a clean slate.
    let lease = store.lease(good, 1, 0, 60_000).await.expect("lease");
    assert_eq!(lease.jobs[0].job_id, job);
    assert_eq!(
        store
            .report_failure(good, job, &lease.lease_id, "boom", 1)
            .await
            .expect("report"),
        FailureOutcome::Failed
    );
    assert_eq!(store.failed_jobs().await.expect("failed")[0].attempts, 1);
    assert_eq!(store.retry_failed().await.expect("retry"), 1);
    assert!(store.job_failers(job).await.expect("failers").is_empty());
    assert_eq!(store.counts().await.expect("counts").pending, 10);

    // Every job done and a survivor, read in pages of three.
    let lease = store.lease(good, 10, 0, 60_000).await.expect("lease");
    let completions: Vec<Completion> = lease
        .jobs
        .iter()
        .map(|j| Completion {
            job_id: j.job_id,
            lease_id: lease.lease_id.clone(),
            metrics: [("m".to_string(), j.job_id as f64)]
                .into_iter()
                .collect::<Metrics>(),
            verdict: Verdict::Done,
        })
        .collect();
    let done = store
        .complete(good, &completions, 1)
        .await
        .expect("complete");
    store
        .update_survivors(&done.accepted, &[])
        .await
        .expect("survivors");
    let mut after = None;
    let mut seen = vec![];
    loop {
        let page = store.survivors_page(after, 3).await.expect("page");
        let Some(last) = page.last() else { break };
        assert!(page.len() <= 3);
        after = Some(last.job_id);
        seen.extend(page.iter().map(|r| r.job_id));
    }
    assert_eq!(seen, (0..10).collect::<Vec<_>>());
}
