//! Expired leases follow the rule of failures, on SQLite and PostgreSQL:
//! a lease that runs out is charged to its job only the first time it runs
//! out on a worker, or when every present worker has lost or failed the job
//! already. A worker that keeps losing one job while another worker is
//! present therefore cannot use up its attempts; a job that every worker
//! loses still fails once its attempts are used. The coordinator's sweep is
//! called directly, after real lease lifetimes have passed.
//!
//! The PostgreSQL half needs the server at 127.0.0.1:5432 (user postgres,
//! database test; `SEEKER_TEST_POSTGRES_URL` names another): it fails
//! without it under `CI=true` and is skipped, saying so, elsewhere.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::time::Duration;

use seeker_coordinator::{Coordinator, CoordinatorConfig};
use seeker_model::job::{Design, DesignValue};
use seeker_store::{Counts, ExpireOutcome, PostgresStore, RunMeta, SqliteStore, Store};

const TTL: Duration = Duration::from_millis(300);

fn config() -> CoordinatorConfig {
    CoordinatorConfig {
        lease_ttl: TTL,
        max_attempts: 3,
        ..CoordinatorConfig::default()
    }
}

async fn prepare<S: Store>(store: &S) {
    let meta = RunMeta {
        space_digest: "expiry".into(),
        spec: String::new(),
        tests: vec![],
        metric_names: vec!["m".into()],
    };
    store.init_run(&meta, 0).await.expect("init");
    let mut d = Design::new();
    d.insert("x".into(), DesignValue::Number(1.0));
    store.insert_jobs([(0, d)]).await.expect("insert");
    store.set_enumeration_complete().await.expect("flag");
}

/// `worker` leases the run's one job and loses it: the lease runs out
/// while both workers stay present, and the sweep settles it.
async fn lose<S: Store>(core: &Coordinator<S>, worker: u64, present: [u64; 2]) -> ExpireOutcome {
    let lease = core.lease(worker, 1).await.expect("lease");
    assert_eq!(
        lease.jobs.len(),
        1,
        "the job is pending for worker {worker}"
    );
    tokio::time::sleep(TTL + Duration::from_millis(60)).await;
    for w in present {
        core.heartbeat(w, &[]).await.expect("heartbeat");
    }
    core.sweep().await.expect("sweep")
}

async fn expiry_follows_the_rule_of_failures<S: Store>(store: S) {
    prepare(&store).await;
    let core = Coordinator::new(store, config())
        .await
        .expect("coordinator");
    let (a, _, _) = core.register("a", 1, None, "").await.expect("register");
    let (b, _, _) = core.register("b", 1, None, "").await.expect("register");
    let requeued = ExpireOutcome {
        requeued: 1,
        failed: 0,
    };
    // A's first loss of the job is charged; its next three are not, while
    // B, present, has not lost it: before the rule the third loss failed
    // the job for good.
    for _ in 0..4 {
        assert_eq!(lose(&core, a, [a, b]).await, requeued);
    }
    let pending = Counts {
        pending: 1,
        ..Counts::default()
    };
    assert_eq!(core.store().counts().await.expect("counts"), pending);
    assert!(core.store().failed_jobs().await.expect("failed").is_empty());
    // B's first loss is charged (the second attempt); then every present
    // worker has lost it, so A's next loss is charged too: the third
    // attempt, and the job fails.
    assert_eq!(lose(&core, b, [a, b]).await, requeued);
    assert_eq!(
        lose(&core, a, [a, b]).await,
        ExpireOutcome {
            requeued: 0,
            failed: 1,
        }
    );
    let failed = core.store().failed_jobs().await.expect("failed");
    assert_eq!(failed.len(), 1);
    assert_eq!(failed[0].attempts, 3);
    assert_eq!(
        failed[0].last_error,
        "the lease expired before the worker returned a result"
    );
}

/// A worker alone in the run is charged every loss, so that its run ends.
async fn a_lone_worker_is_charged_every_loss<S: Store>(store: S) {
    prepare(&store).await;
    let core = Coordinator::new(store, config())
        .await
        .expect("coordinator");
    let (a, _, _) = core.register("a", 1, None, "").await.expect("register");
    for expected in [(1, 0), (1, 0), (0, 1)] {
        assert_eq!(
            lose(&core, a, [a, a]).await,
            ExpireOutcome {
                requeued: expected.0,
                failed: expected.1,
            }
        );
    }
    assert_eq!(
        core.store().failed_jobs().await.expect("failed")[0].attempts,
        3
    );
}

#[tokio::test]
async fn expiry_follows_the_rule_of_failures_on_sqlite() {
    expiry_follows_the_rule_of_failures(SqliteStore::open_in_memory().await.expect("store")).await;
    a_lone_worker_is_charged_every_loss(SqliteStore::open_in_memory().await.expect("store")).await;
}

/// A store in a fresh schema of the test server, or `None` (said) when it
/// cannot be reached outside CI.
async fn postgres(tag: &str) -> Option<PostgresStore> {
    let url = std::env::var("SEEKER_TEST_POSTGRES_URL")
        .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/test".to_string());
    let schema = format!("seeker_{tag}_{}", uuid::Uuid::new_v4().simple());
    match PostgresStore::connect_in_schema(&url, &schema).await {
        Ok(s) => Some(s),
        Err(e) if std::env::var("CI").is_ok_and(|v| v == "true") => {
            panic!("PostgreSQL at {url} is unreachable ({e}); this test needs it under CI")
        }
        Err(e) => {
            eprintln!("SKIPPED: PostgreSQL at {url} is unreachable ({e})");
            None
        }
    }
}

#[tokio::test]
async fn expiry_follows_the_rule_of_failures_on_postgres() {
    let Some(store) = postgres("expiry").await else {
        return;
    };
    expiry_follows_the_rule_of_failures(store).await;
    let Some(store) = postgres("expiry_lone").await else {
        return;
    };
    a_lone_worker_is_charged_every_loss(store).await;
}
