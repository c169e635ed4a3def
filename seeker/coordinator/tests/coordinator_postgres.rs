//! The coordinator over gRPC with the PostgreSQL store: a stalled worker's
//! lease is swept and its late result refused, an always-failing job ends
//! failed after three attempts, two workers finish the run with every job
//! recorded once, and the store's checks of the lease holder and of id
//! ranges reach clients as the right codes. Runs in a schema of its own on the server named by
//! SEEKER_TEST_POSTGRES_URL (default postgres://postgres@127.0.0.1:5432/test)
//! and fails, saying so, if that server is unreachable.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::sync::Arc;
use std::time::Duration;

use seeker_client::worker::{LeaseSize, WorkerOptions, run_worker};
use seeker_coordinator::{Coordinator, CoordinatorConfig, serve};
use seeker_model::job::{Design, DesignValue, Evaluate, JobSpec, Metrics};
use seeker_model::spec::{BENCH_METRICS, BenchEval};
use seeker_proto as proto;
use seeker_proto::worker_service_client::WorkerServiceClient;
use seeker_store::{Counts, PostgresStore, RunMeta, Store};
use sqlx::Connection;
use tokio::net::TcpListener;
use tonic::Code;

/// Fails every job with x = 7.
struct FailsOnSeven;

impl Evaluate for FailsOnSeven {
    fn identity(&self) -> seeker_model::job::Identity {
        seeker_model::job::bench_identity()
    }

    fn evaluate(&self, job: &JobSpec) -> Result<Metrics, String> {
        if job.design.get("x") == Some(&DesignValue::Number(7.0)) {
            return Err("regenerative braking map out of range".into());
        }
        BenchEval.evaluate(job)
    }
}

#[tokio::test]
async fn a_run_on_postgres_survives_a_stalled_worker_and_a_failing_job() {
    let url = std::env::var("SEEKER_TEST_POSTGRES_URL")
        .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/test".to_string());
    let schema = format!("seeker_it_{}", uuid::Uuid::new_v4().simple());
    let store = match PostgresStore::connect_in_schema(&url, &schema).await {
        Ok(s) => s,
        Err(e) => {
            panic!("PostgreSQL at {url} is unreachable or unusable ({e}); this test needs it")
        }
    };
    let n = 400;
    let meta = RunMeta {
        space_digest: "pg".into(),
        spec: String::new(),
        tests: vec![],
        metric_names: BENCH_METRICS.iter().map(|s| s.to_string()).collect(),
    };
    store.init_run(&meta, 0).await.expect("init");
    store
        .insert_jobs((0..n).map(|i| {
            let mut d = Design::new();
            d.insert("x".into(), DesignValue::Number(i as f64));
            (i, d)
        }))
        .await
        .expect("insert");
    store.set_enumeration_complete().await.expect("flag");
    let config = CoordinatorConfig {
        lease_ttl: Duration::from_millis(500),
        sweep_interval: Duration::from_millis(50),
        retry_after: Duration::from_millis(50),
        ..CoordinatorConfig::default()
    };
    let core = Arc::new(Coordinator::new(store.clone(), config).await.expect("core"));
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let url_grpc = format!("http://{}", listener.local_addr().expect("addr"));
    let (stop, rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(serve(listener, Arc::clone(&core), None, async {
        let _ = rx.await;
    }));

    // A worker leases the first three jobs and stalls.
    let mut stalled = WorkerServiceClient::connect(url_grpc.clone())
        .await
        .expect("connect");
    let sid = stalled
        .register(proto::RegisterRequest {
            name: "stalled".into(),
            threads: 1,
            evaluator: None,
            local_key: String::new(),
        })
        .await
        .expect("register")
        .into_inner()
        .worker_id;
    let held = stalled
        .lease(proto::LeaseRequest {
            worker_id: sid,
            max_jobs: 3,
        })
        .await
        .expect("lease")
        .into_inner();
    assert_eq!(
        held.jobs.iter().map(|j| j.job_id).collect::<Vec<_>>(),
        vec![0, 1, 2]
    );

    let workers: Vec<_> = (0..2)
        .map(|_| {
            let mut opts = WorkerOptions::new(url_grpc.clone(), 2);
            opts.lease_size = LeaseSize::Fixed(16);
            tokio::spawn(run_worker(
                opts,
                Arc::new(FailsOnSeven),
                std::future::pending(),
            ))
        })
        .collect();
    for w in workers {
        tokio::time::timeout(Duration::from_secs(60), w)
            .await
            .expect("the run finishes")
            .expect("task")
            .expect("worker ok");
    }
    let late = stalled
        .complete(proto::CompleteRequest {
            worker_id: sid,
            results: vec![proto::JobResult {
                job_id: 0,
                lease_id: held.jobs[0].lease_id.clone(),
                metrics: [
                    ("bench_sum".to_string(), -1.0),
                    ("bench_len".to_string(), 0.0),
                ]
                .into_iter()
                .collect(),
            }],
        })
        .await
        .expect_err("the late result is refused");
    assert_eq!(late.code(), Code::FailedPrecondition);

    assert_eq!(
        store.counts().await.expect("counts"),
        Counts {
            done: n - 1,
            failed: 1,
            ..Counts::default()
        }
    );
    let failed = store.failed_jobs().await.expect("failed");
    assert_eq!((failed[0].job_id, failed[0].attempts), (7, 3));
    let results = store.results_page(None, 10_000).await.expect("results");
    assert_eq!(results.len() as u64, n - 1, "one result per done job");
    // BenchEval's bench_sum is x: job 0's is 0.0, not the stalled worker's -1.
    assert_eq!(results[0].metrics.get("bench_sum"), Some(&0.0));

    let _ = stop.send(());
    server.await.expect("task").expect("serve");
    store.close().await;
    let mut admin = sqlx::PgConnection::connect(&url).await.expect("reconnect");
    sqlx::query(sqlx::AssertSqlSafe(format!("DROP SCHEMA {schema} CASCADE")))
        .execute(&mut admin)
        .await
        .expect("drop schema");
}

/// On PostgreSQL too: another worker quoting a lease is refused by Complete
/// and ReportFailure, and ids past the database's range are
/// INVALID_ARGUMENT, not a database fault.
#[tokio::test]
async fn on_postgres_only_the_lease_holder_completes_and_big_ids_are_invalid() {
    let url = std::env::var("SEEKER_TEST_POSTGRES_URL")
        .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/test".to_string());
    let schema = format!("seeker_it_{}", uuid::Uuid::new_v4().simple());
    let store = match PostgresStore::connect_in_schema(&url, &schema).await {
        Ok(s) => s,
        Err(e) => {
            panic!("PostgreSQL at {url} is unreachable or unusable ({e}); this test needs it")
        }
    };
    let meta = RunMeta {
        space_digest: "pg".into(),
        spec: String::new(),
        tests: vec![],
        metric_names: BENCH_METRICS.iter().map(|s| s.to_string()).collect(),
    };
    store.init_run(&meta, 0).await.expect("init");
    store
        .insert_jobs((0..2u64).map(|i| {
            let mut d = Design::new();
            d.insert("x".into(), DesignValue::Number(i as f64));
            (i, d)
        }))
        .await
        .expect("insert");
    store.set_enumeration_complete().await.expect("flag");
    let core = Arc::new(
        Coordinator::new(store.clone(), CoordinatorConfig::default())
            .await
            .expect("core"),
    );
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let url_grpc = format!("http://{}", listener.local_addr().expect("addr"));
    let (stop, rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(serve(listener, Arc::clone(&core), None, async {
        let _ = rx.await;
    }));
    let mut c = WorkerServiceClient::connect(url_grpc)
        .await
        .expect("connect");
    let mut ids = vec![];
    for name in ["holder", "intruder"] {
        let reply = c
            .register(proto::RegisterRequest {
                name: name.into(),
                threads: 1,
                evaluator: None,
                local_key: String::new(),
            })
            .await
            .expect("register");
        ids.push(reply.into_inner().worker_id);
    }
    let (holder, intruder) = (ids[0], ids[1]);
    let held = c
        .lease(proto::LeaseRequest {
            worker_id: holder,
            max_jobs: 1,
        })
        .await
        .expect("lease")
        .into_inner();
    let job = &held.jobs[0];
    let result = |job_id: u64| proto::JobResult {
        job_id,
        lease_id: job.lease_id.clone(),
        metrics: [
            ("bench_sum".to_string(), 1.0),
            ("bench_len".to_string(), 4.0),
        ]
        .into_iter()
        .collect(),
    };
    let err = c
        .complete(proto::CompleteRequest {
            worker_id: intruder,
            results: vec![result(job.job_id)],
        })
        .await
        .expect_err("refused");
    assert_eq!(err.code(), Code::FailedPrecondition);
    assert!(
        err.message().contains("leased to another worker"),
        "{}",
        err.message()
    );
    let err = c
        .report_failure(proto::ReportFailureRequest {
            worker_id: intruder,
            job_id: job.job_id,
            lease_id: job.lease_id.clone(),
            error: "e".into(),
        })
        .await
        .expect_err("refused");
    assert_eq!(err.code(), Code::FailedPrecondition);
    let err = c
        .complete(proto::CompleteRequest {
            worker_id: holder,
            results: vec![result(u64::MAX)],
        })
        .await
        .expect_err("refused");
    assert_eq!(err.code(), Code::InvalidArgument, "{}", err.message());
    assert_eq!(
        store.counts().await.expect("counts"),
        Counts {
            pending: 1,
            leased: 1,
            ..Counts::default()
        }
    );
    // The control service's paging reaches the store's range check.
    let err = core
        .results(Some(u64::MAX), 10)
        .await
        .map_err(tonic::Status::from)
        .expect_err("refused");
    assert_eq!(err.code(), Code::InvalidArgument, "{}", err.message());
    let ok = c
        .complete(proto::CompleteRequest {
            worker_id: holder,
            results: vec![result(job.job_id)],
        })
        .await
        .expect("the holder completes")
        .into_inner();
    assert_eq!(ok.accepted, 1);

    let _ = stop.send(());
    server.await.expect("task").expect("serve");
    store.close().await;
    let mut admin = sqlx::PgConnection::connect(&url).await.expect("reconnect");
    sqlx::query(sqlx::AssertSqlSafe(format!("DROP SCHEMA {schema} CASCADE")))
        .execute(&mut admin)
        .await
        .expect("drop schema");
}
