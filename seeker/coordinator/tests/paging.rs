//! Paged reads at scale: 100,000 survivors of 60 metrics, far past what
//! one 16 MiB message holds, read page by page through the coordinator
//! (every page bounded, every survivor once, in job order); and 8,000 of
//! them (past the 4,800 at which the unpaged reply once failed) read whole
//! through the control client over gRPC, as `survivors --seeker`,
//! `export --seeker` and `view --seeker` read them.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::sync::Arc;
use std::time::{Duration, Instant};

use prost::Message;
use seeker_client::control::ControlClient;
use seeker_coordinator::pages::{MAX_PAGE_BYTES, MAX_PAGE_ROWS};
use seeker_coordinator::{Coordinator, CoordinatorConfig, serve};
use seeker_model::job::{Design, DesignValue, Metrics};
use seeker_store::{Completion, RunMeta, SqliteStore, Store, Verdict};
use tokio::net::TcpListener;

const N: u64 = 100_000;
const METRICS: usize = 60;

/// The run's metric names, about as long as a space's `test.metric`.
fn metric_names() -> Vec<String> {
    (0..METRICS)
        .map(|i| format!("test_{:02}.metric_value_{i:02}", i % 7))
        .collect()
}

/// `n` jobs, each done with 60 metrics and each a survivor.
async fn prepare(n: u64) -> SqliteStore {
    let store = SqliteStore::open_in_memory().await.expect("store");
    let names = metric_names();
    let meta = RunMeta {
        space_digest: "paging".into(),
        spec: String::new(),
        tests: vec![],
        metric_names: names.clone(),
    };
    store.init_run(&meta, 0).await.expect("init run");
    store
        .insert_jobs((0..n).map(|i| {
            let mut d = Design::new();
            d.insert("axle_ratio".into(), DesignValue::Number(i as f64 * 1e-3));
            d.insert("storage_type".into(), DesignValue::Text("nimh".into()));
            (i, d)
        }))
        .await
        .expect("insert");
    store.set_enumeration_complete().await.expect("flag");
    let worker = store.register_worker("w", 1, 0).await.expect("register");
    let ttl = 3_600_000;
    loop {
        let lease = store.lease(worker, 10_000, 0, ttl).await.expect("lease");
        if lease.jobs.is_empty() {
            break;
        }
        let completions: Vec<Completion> = lease
            .jobs
            .iter()
            .map(|j| Completion {
                job_id: j.job_id,
                lease_id: lease.lease_id.clone(),
                metrics: names
                    .iter()
                    .enumerate()
                    .map(|(k, n)| (n.clone(), j.job_id as f64 + k as f64 / 7.0))
                    .collect::<Metrics>(),
                verdict: Verdict::Done,
            })
            .collect();
        let outcome = store
            .complete(worker, &completions, 1)
            .await
            .expect("complete");
        assert_eq!(outcome.accepted.len(), completions.len());
        let ids: Vec<u64> = outcome.accepted;
        store.update_survivors(&ids, &[]).await.expect("survivors");
    }
    assert_eq!(store.survivor_count().await.expect("count"), n);
    store
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_hundred_thousand_survivors_of_sixty_metrics_are_read_in_bounded_pages() {
    let started = Instant::now();
    let store = prepare(N).await;
    eprintln!("prepared {N} survivors in {:?}", started.elapsed());
    let core = Arc::new(
        Coordinator::new(store, CoordinatorConfig::default())
            .await
            .expect("coordinator"),
    );

    // Page by page through the coordinator, as the Survivors RPC serves.
    let started = Instant::now();
    let mut after = None;
    let mut next = 0u64;
    let mut pages = 0usize;
    let mut total_bytes = 0usize;
    loop {
        let page = core.survivors(after, 0).await.expect("page");
        let bytes = page.encoded_len();
        assert!(bytes <= MAX_PAGE_BYTES, "a page of {bytes} bytes");
        assert!(page.survivors.len() <= MAX_PAGE_ROWS as usize);
        total_bytes += bytes;
        pages += 1;
        for s in &page.survivors {
            assert_eq!(s.job_id, next, "survivors out of order or missing");
            assert_eq!(s.metrics.len(), METRICS);
            next += 1;
        }
        match (page.more, page.survivors.last()) {
            (true, Some(last)) => after = Some(last.job_id),
            _ => break,
        }
    }
    assert_eq!(next, N);
    eprintln!(
        "{pages} pages, {:.1} MiB in all, read in {:?}",
        total_bytes as f64 / (1024.0 * 1024.0),
        started.elapsed()
    );
    // What one unpaged message would have had to carry.
    assert!(total_bytes > 16 * 1024 * 1024, "{total_bytes} bytes");
    // A page asked for with a small limit holds that many; one past the
    // last survivor is empty and says so.
    let small = core.survivors(Some(41), 7).await.expect("page");
    assert_eq!(
        small.survivors.iter().map(|s| s.job_id).collect::<Vec<_>>(),
        (42..49).collect::<Vec<_>>()
    );
    assert!(small.more);
    let past = core.survivors(Some(N - 1), 0).await.expect("page");
    assert!(past.survivors.is_empty() && !past.more);
    // Results page the same way, within the same bounds.
    let results = core.results(None, 100_000).await.expect("page");
    assert!(results.encoded_len() <= MAX_PAGE_BYTES);
    assert!(results.more && results.results.len() <= MAX_PAGE_ROWS as usize);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_control_client_reads_every_survivor_page_by_page() {
    let n = 8_000;
    let core = Arc::new(
        Coordinator::new(prepare(n).await, CoordinatorConfig::default())
            .await
            .expect("coordinator"),
    );
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(serve(listener, Arc::clone(&core), None, async {
        let _ = rx.await;
    }));
    let started = Instant::now();
    let client = ControlClient::connect(&format!("http://{addr}"), None, None)
        .await
        .expect("connect");
    let all = tokio::time::timeout(Duration::from_secs(300), client.survivors())
        .await
        .expect("in time")
        .expect("survivors");
    assert_eq!(all.survivors.len() as u64, n);
    assert!(
        all.encoded_len() > 16 * 1024 * 1024,
        "{}",
        all.encoded_len()
    );
    assert!(
        all.survivors
            .iter()
            .enumerate()
            .all(|(i, s)| s.job_id == i as u64)
    );
    eprintln!("{n} survivors over gRPC in {:?}", started.elapsed());
    drop(client);
    let _ = tx.send(());
    server.await.expect("server task").expect("serve");
}
