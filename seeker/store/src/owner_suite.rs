//! Tests of the owner row (`owner.rs`) on both backends: two stores opened
//! on the same database play two seekers. Each test runs on a SQLite file
//! of its own (an in-memory database cannot be opened twice) and on a fresh
//! schema of the real PostgreSQL server, which must be reachable (see
//! `suite.rs`).

use sqlx::Connection;
use sqlx::postgres::PgConnection;

use super::*;
use seeker_model::job::DesignValue;

const DEFAULT_PG_URL: &str = "postgres://postgres@127.0.0.1:5432/test";

/// A lease of 10 s, the seeker's default.
const LEASE_MS: i64 = 10_000;

fn claim(name: &str) -> OwnerClaim {
    OwnerClaim {
        owner_id: format!("{name}-{}", uuid::Uuid::new_v4()),
        host: format!("host-{name}"),
        pid: 4242,
        // Another machine's: never judged alive or dead from here.
        process_ns: format!("elsewhere-{name}"),
        address: format!("{name}.example:50051"),
    }
}

fn owned(a: Acquired) -> Fence {
    match a {
        Acquired::Owned(f) => f,
        Acquired::Held(o) => panic!("expected to own the run, held by {o:?}"),
    }
}

fn held(a: Acquired) -> Owner {
    match a {
        Acquired::Held(o) => o,
        Acquired::Owned(f) => panic!("expected a refusal, took the run as {f:?}"),
    }
}

/// The first seeker takes a free run; a second is refused, told who holds
/// it, until the lease lapses; then it takes the run with the next epoch,
/// and the first can no longer renew.
async fn take_refuse_lapse_takeover<S: Store + Ownership>(a: &S, b: &S) {
    assert_eq!(a.owner().await.expect("owner"), None);
    let (ca, cb) = (claim("a"), claim("b"));
    let fa = owned(
        a.acquire_ownership(&ca, 1_000, LEASE_MS, None)
            .await
            .expect("take"),
    );
    assert_eq!(fa.epoch, 1);
    // A renewal moves the lapse to 4,000 + 10,000.
    assert!(
        a.renew_ownership(&fa, 4_000, LEASE_MS)
            .await
            .expect("renew")
    );
    let o = held(
        b.acquire_ownership(&cb, 13_999, LEASE_MS, None)
            .await
            .expect("refuse"),
    );
    assert_eq!(o.claim, ca);
    assert_eq!(
        (o.epoch, o.since_ms, o.renewed_ms, o.expires_ms),
        (1, 1_000, 4_000, 14_000)
    );
    let text = o.describe(13_999);
    assert!(
        text.contains("host-a") && text.contains("pid 4242"),
        "{text}"
    );
    assert!(text.contains("a.example:50051"), "{text}");
    assert!(text.contains("1970-01-01 00:00:01 UTC"), "{text}");
    // At the lapse the run is free.
    let fb = owned(
        b.acquire_ownership(&cb, 14_000, LEASE_MS, None)
            .await
            .expect("take over"),
    );
    assert_eq!(fb.epoch, 2);
    assert!(
        !a.renew_ownership(&fa, 14_001, LEASE_MS)
            .await
            .expect("renew")
    );
    // The deposed seeker cannot take it back while the new lease runs.
    let o = held(
        a.acquire_ownership(&ca, 15_000, LEASE_MS, None)
            .await
            .expect("refuse"),
    );
    assert_eq!(
        (o.claim.owner_id.as_str(), o.epoch),
        (cb.owner_id.as_str(), 2)
    );
}

/// A released run is free at once, and the epoch still grows.
async fn release_frees_the_run_at_once<S: Store + Ownership>(a: &S, b: &S) {
    let (ca, cb) = (claim("a"), claim("b"));
    let fa = owned(
        a.acquire_ownership(&ca, 0, LEASE_MS, None)
            .await
            .expect("take"),
    );
    assert!(a.release_ownership(&fa).await.expect("release"));
    let o = a.owner().await.expect("owner").expect("row");
    assert_eq!(o.expires_ms, 0);
    assert!(o.describe(5).contains("released"), "{}", o.describe(5));
    let fb = owned(
        b.acquire_ownership(&cb, 1, LEASE_MS, None)
            .await
            .expect("take"),
    );
    assert_eq!(fb.epoch, 2);
    // Releasing a token that is no longer the owner's changes nothing.
    assert!(!a.release_ownership(&fa).await.expect("stale release"));
    assert_eq!(a.owner().await.expect("owner").expect("row").epoch, 2);
}

/// An owner named by its exact token (one the caller found dead) is
/// replaced before its lease lapses; a stale token replaces nothing.
async fn a_named_dead_owner_is_replaced_and_a_stale_name_is_not<S: Store + Ownership>(
    a: &S,
    b: &S,
) {
    let (ca, cb) = (claim("a"), claim("b"));
    let fa = owned(
        a.acquire_ownership(&ca, 0, LEASE_MS, None)
            .await
            .expect("take"),
    );
    let stale = Fence {
        owner_id: fa.owner_id.clone(),
        epoch: fa.epoch + 1,
    };
    held(
        b.acquire_ownership(&cb, 1, LEASE_MS, Some(&stale))
            .await
            .expect("refuse"),
    );
    let fb = owned(
        b.acquire_ownership(&cb, 2, LEASE_MS, Some(&fa))
            .await
            .expect("replace"),
    );
    assert_eq!(fb.epoch, 2);
}

/// After a takeover the deposed seeker's writes of results and survivors
/// are refused and change nothing; the new owner records the same lease's
/// results, which are still current.
async fn a_deposed_owner_cannot_write_results_or_survivors<S: Store + Ownership>(a: &S, b: &S) {
    let meta = RunMeta {
        space_digest: "digest-a".into(),
        spec: "{}".into(),
        tests: vec!["t".into()],
        metric_names: vec!["fuel_l".into()],
    };
    a.init_run(&meta, 0).await.expect("init");
    let design = |i: u64| -> Design {
        [(
            "axle_ratio".to_string(),
            DesignValue::Number(9.0 + i as f64),
        )]
        .into_iter()
        .collect()
    };
    a.insert_jobs((0..4).map(|i| (i, design(i))))
        .await
        .expect("jobs");
    let fa = owned(
        a.acquire_ownership(&claim("a"), 0, LEASE_MS, None)
            .await
            .expect("take"),
    );
    let w = a.register_worker("w", 1, 0).await.expect("worker");
    let lease = a.lease(w, 4, 0, 60_000).await.expect("lease");
    let result = |job_id: u64| Completion {
        job_id,
        lease_id: lease.lease_id.clone(),
        metrics: [("fuel_l".to_string(), 1.0 + job_id as f64)]
            .into_iter()
            .collect(),
        verdict: Verdict::Done,
    };
    // While it owns the run its writes go through.
    let done = a.complete(w, &[result(0)], 1).await.expect("complete");
    assert_eq!(done.accepted, vec![0]);
    a.update_survivors(&[0], &[]).await.expect("survivors");

    owned(
        b.acquire_ownership(&claim("b"), LEASE_MS, LEASE_MS, None)
            .await
            .expect("take over"),
    );
    match a.complete(w, &[result(1)], LEASE_MS + 1).await {
        Err(StoreError::Fenced { epoch }) => assert_eq!(epoch, fa.epoch),
        other => panic!("a deposed owner recorded a result: {other:?}"),
    }
    // Twice the same job takes the row-by-row path: fenced the same.
    assert!(matches!(
        a.complete(w, &[result(2), result(2)], LEASE_MS + 1).await,
        Err(StoreError::Fenced { .. })
    ));
    assert!(matches!(
        a.update_survivors(&[1], &[0]).await,
        Err(StoreError::Fenced { .. })
    ));
    let ids = |rows: Vec<StoredResult>| rows.iter().map(|r| r.job_id).collect::<Vec<_>>();
    assert_eq!(
        ids(b.results_page(None, 100).await.expect("results")),
        vec![0]
    );
    assert_eq!(ids(b.survivors().await.expect("survivors")), vec![0]);

    let done = b
        .complete(w, &[result(1), result(2)], LEASE_MS + 2)
        .await
        .expect("complete");
    assert_eq!(done.accepted, vec![1, 2]);
    b.update_survivors(&[1, 2], &[0]).await.expect("survivors");
    assert_eq!(ids(b.survivors().await.expect("survivors")), vec![1, 2]);
}

/// Two seekers' stores on one SQLite file.
async fn sqlite_pair() -> (SqliteStore, SqliteStore, std::path::PathBuf) {
    let path =
        std::env::temp_dir().join(format!("seeker-owner-{}.db", uuid::Uuid::new_v4().simple()));
    let a = SqliteStore::open(&path).await.expect("open a");
    let b = SqliteStore::open(&path).await.expect("open b");
    (a, b, path)
}

async fn sqlite_done(a: SqliteStore, b: SqliteStore, path: std::path::PathBuf) {
    a.pool.close().await;
    b.pool.close().await;
    for suffix in ["", "-wal", "-shm"] {
        let mut p = path.clone().into_os_string();
        p.push(suffix);
        let _ = std::fs::remove_file(p);
    }
}

/// Two seekers' stores in one fresh PostgreSQL schema, and how to drop it.
async fn postgres_pair() -> (PostgresStore, PostgresStore, String, String) {
    let url =
        std::env::var("SEEKER_TEST_POSTGRES_URL").unwrap_or_else(|_| DEFAULT_PG_URL.to_string());
    match tokio::time::timeout(
        std::time::Duration::from_secs(10),
        PgConnection::connect(&url),
    )
    .await
    {
        Ok(Ok(c)) => c.close().await.expect("close the probe connection"),
        Ok(Err(e)) => panic!(
            "PostgreSQL at {url} is unreachable ({e}); the owner tests need it: start it (.ci/run does) or set SEEKER_TEST_POSTGRES_URL"
        ),
        Err(_) => panic!("PostgreSQL at {url} did not answer within 10 s; the owner tests need it"),
    }
    let schema = format!("seeker_owner_{}", uuid::Uuid::new_v4().simple());
    let a = PostgresStore::connect_in_schema(&url, &schema)
        .await
        .expect("open a");
    let b = PostgresStore::connect_in_schema(&url, &schema)
        .await
        .expect("open b");
    (a, b, schema, url)
}

async fn postgres_done(a: PostgresStore, b: PostgresStore, schema: String, url: String) {
    a.close().await;
    b.close().await;
    let mut admin = PgConnection::connect(&url).await.expect("reconnect");
    sqlx::query(sqlx::AssertSqlSafe(format!("DROP SCHEMA {schema} CASCADE")))
        .execute(&mut admin)
        .await
        .expect("drop test schema");
}

macro_rules! owner_suite {
    ($($name:ident),* $(,)?) => {
        mod sqlite_file {
            $(
                #[tokio::test]
                async fn $name() {
                    let (a, b, path) = super::sqlite_pair().await;
                    super::$name(&a, &b).await;
                    super::sqlite_done(a, b, path).await;
                }
            )*
        }
        mod postgres_server {
            $(
                #[tokio::test]
                async fn $name() {
                    let (a, b, schema, url) = super::postgres_pair().await;
                    super::$name(&a, &b).await;
                    super::postgres_done(a, b, schema, url).await;
                }
            )*
        }
    };
}

owner_suite!(
    take_refuse_lapse_takeover,
    release_frees_the_run_at_once,
    a_named_dead_owner_is_replaced_and_a_stale_name_is_not,
    a_deposed_owner_cannot_write_results_or_survivors,
);
