//! Worker isolation through the coordinator: a worker whose results do not
//! fit the run's metrics is quarantined (its jobs go back uncharged, it gets
//! no more leases, `Status` says why, a restarted coordinator remembers),
//! a good worker then finishes the run; a failure counts against a job only
//! when another worker fails it too; `retry-failed` re-queues failed jobs.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use seeker_client::worker::{LeaseSize, WorkerError, WorkerOptions, run_worker};
use seeker_coordinator::{Coordinator, CoordinatorConfig, SeekerError, serve};
use seeker_model::job::{Design, DesignValue, Evaluate, JobSpec, Metrics};
use seeker_model::spec::BenchEval;
use seeker_proto as proto;
use seeker_proto::control_service_client::ControlServiceClient;
use seeker_store::{Counts, Isolation, RunMeta, SqliteStore, Store};
use tokio::net::TcpListener;

/// The metrics of the stand-in space every test's run declares.
const METRICS: [&str; 2] = ["fuel_l_per_100km", "range_km"];

/// Evaluates the stand-in space: its two metrics from the design's `x`.
struct SpaceEval;

impl Evaluate for SpaceEval {
    fn identity(&self) -> seeker_model::job::Identity {
        seeker_model::job::bench_identity()
    }

    fn evaluate(&self, job: &JobSpec) -> Result<Metrics, String> {
        let x = match job.design.get("x") {
            Some(DesignValue::Number(x)) => *x,
            _ => return Err("no x".into()),
        };
        Ok([
            ("fuel_l_per_100km".to_string(), 30.0 + x),
            ("range_km".to_string(), 500.0 - x),
        ]
        .into_iter()
        .collect())
    }
}

async fn prepare(n: u64) -> SqliteStore {
    let store = SqliteStore::open_in_memory().await.expect("store");
    let meta = RunMeta {
        space_digest: "isolate".into(),
        spec: String::new(),
        tests: vec!["cycle".into()],
        metric_names: METRICS.iter().map(|s| s.to_string()).collect(),
    };
    store.init_run(&meta, 0).await.expect("init run");
    store
        .insert_jobs((0..n).map(|i| {
            let mut d = Design::new();
            d.insert("x".into(), DesignValue::Number(i as f64));
            (i, d)
        }))
        .await
        .expect("insert");
    store.set_enumeration_complete().await.expect("flag");
    store
}

fn config() -> CoordinatorConfig {
    CoordinatorConfig {
        lease_ttl: Duration::from_secs(30),
        sweep_interval: Duration::from_millis(50),
        max_attempts: 3,
        retry_after: Duration::from_millis(50),
        ..CoordinatorConfig::default()
    }
}

/// Serves `core` on a loopback port until the returned sender fires.
async fn serve_on_loopback(
    core: Arc<Coordinator<SqliteStore>>,
) -> (SocketAddr, tokio::sync::oneshot::Sender<()>) {
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(async move {
        serve(listener, core, None, async {
            let _ = rx.await;
        })
        .await
        .expect("serve");
    });
    (addr, tx)
}

fn worker_opts(url: &str, name: &str) -> WorkerOptions {
    let mut opts = WorkerOptions::new(url, 2);
    opts.name = name.into();
    opts.lease_size = LeaseSize::Fixed(16);
    opts.max_outage = Duration::from_secs(5);
    opts
}

#[tokio::test]
async fn a_worker_of_another_space_is_quarantined_and_a_good_one_finishes_the_run() {
    let n = 200;
    let core = Arc::new(
        Coordinator::new(prepare(n).await, config())
            .await
            .expect("coordinator"),
    );
    let (addr, stop) = serve_on_loopback(Arc::clone(&core)).await;
    let url = format!("http://{addr}");

    // The benchmark evaluator returns bench_sum and bench_len, not the
    // run's metrics: the misconfigured worker of the issue.
    let bad = tokio::time::timeout(
        Duration::from_secs(30),
        run_worker(
            worker_opts(&url, "bad"),
            Arc::new(BenchEval),
            std::future::pending(),
        ),
    )
    .await
    .expect("the bad worker stops by itself");
    match &bad {
        Err(WorkerError::Quarantined(msg)) => {
            assert!(msg.contains("bench_"), "{msg}");
            assert!(msg.contains("is quarantined"), "{msg}");
        }
        other => panic!("the bad worker must stop quarantined, not {other:?}"),
    }
    // Its jobs are back in the queue and none is charged an attempt.
    assert_eq!(
        core.store().counts().await.expect("counts"),
        Counts {
            pending: n,
            ..Counts::default()
        }
    );
    assert!(core.store().failed_jobs().await.expect("failed").is_empty());

    let status = ControlServiceClient::connect(url.clone())
        .await
        .expect("connect")
        .status(proto::StatusRequest {})
        .await
        .expect("status")
        .into_inner();
    let bad_info = status
        .workers
        .iter()
        .find(|w| w.name == "bad")
        .expect("the bad worker is listed");
    assert!(
        bad_info.quarantine_reason.contains("bench_")
            && bad_info.quarantine_reason.contains("another space"),
        "{}",
        bad_info.quarantine_reason
    );
    // It gets no more jobs, and neither heartbeat nor failure report of it
    // is taken.
    let bad_id = bad_info.worker_id;
    assert!(matches!(
        core.lease(bad_id, 4).await,
        Err(SeekerError::Quarantined { .. })
    ));
    assert!(matches!(
        core.report_failure(bad_id, 0, "lease", "boom").await,
        Err(SeekerError::Quarantined { .. })
    ));

    let good = tokio::time::timeout(
        Duration::from_secs(60),
        run_worker(
            worker_opts(&url, "good"),
            Arc::new(SpaceEval),
            std::future::pending(),
        ),
    )
    .await
    .expect("the run completes")
    .expect("the good worker ends cleanly");
    assert_eq!(good.accepted, n);
    assert_eq!(
        core.store().counts().await.expect("counts"),
        Counts {
            done: n,
            ..Counts::default()
        }
    );

    // A coordinator started again on the same database remembers.
    let again = Coordinator::new(core.store().clone(), config())
        .await
        .expect("coordinator");
    assert!(matches!(
        again.lease(bad_id, 4).await,
        Err(SeekerError::Quarantined { .. })
    ));
    let _ = stop.send(());
}

/// One odd result among fitting ones is that job's failure, as before; the
/// worker is not quarantined for it.
struct OddResultOnThree;

impl Evaluate for OddResultOnThree {
    fn identity(&self) -> seeker_model::job::Identity {
        seeker_model::job::bench_identity()
    }

    fn evaluate(&self, job: &JobSpec) -> Result<Metrics, String> {
        let mut m = SpaceEval.evaluate(job)?;
        if job.job_id == 3 {
            m.insert("fuel_gal".into(), 1.0);
        }
        Ok(m)
    }
}

#[tokio::test]
async fn one_odd_result_of_a_fitting_worker_does_not_quarantine_it() {
    let core = Arc::new(
        Coordinator::new(prepare(8).await, config())
            .await
            .expect("coordinator"),
    );
    let (addr, stop) = serve_on_loopback(Arc::clone(&core)).await;
    let summary = tokio::time::timeout(
        Duration::from_secs(30),
        run_worker(
            worker_opts(&format!("http://{addr}"), "odd"),
            Arc::new(OddResultOnThree),
            std::future::pending(),
        ),
    )
    .await
    .expect("the run completes")
    .expect("the worker is not quarantined");
    assert_eq!(summary.accepted, 7);
    let failed = core.store().failed_jobs().await.expect("failed");
    assert_eq!((failed.len(), failed[0].job_id), (1, 3));
    assert!(
        core.store()
            .quarantined_workers()
            .await
            .expect("quarantine")
            .is_empty()
    );
    let _ = stop.send(());
}

/// Leases the run's one job to `worker` and reports it failed; true when
/// it is now failed for good.
async fn lease_and_fail(core: &Coordinator<SqliteStore>, worker: u64) -> bool {
    let reply = core.lease(worker, 1).await.expect("lease");
    let job = reply.jobs.first().expect("the job is pending");
    core.report_failure(worker, job.job_id, &job.lease_id, "solver diverged")
        .await
        .expect("report")
}

#[tokio::test]
async fn a_failure_counts_against_a_job_only_when_another_worker_fails_it() {
    let core = Coordinator::new(prepare(1).await, config())
        .await
        .expect("coordinator");
    let (a, _, _) = core.register("a", 1, None, "").await.expect("register");
    let (b, _, _) = core.register("b", 1, None, "").await.expect("register");
    // Worker a fails the job five times: one attempt is charged, the job
    // stays in the queue for another worker.
    for _ in 0..5 {
        assert!(!lease_and_fail(&core, a).await);
    }
    assert!(core.store().failed_jobs().await.expect("failed").is_empty());
    assert_eq!(core.store().job_failers(0).await.expect("failers"), vec![a]);
    // Worker b fails it too: the second attempt.
    assert!(!lease_and_fail(&core, b).await);
    // Now every worker present has failed it, so a's next failure counts:
    // the third attempt, and the job is failed for good.
    assert!(lease_and_fail(&core, a).await);
    let failed = core.store().failed_jobs().await.expect("failed");
    assert_eq!((failed[0].job_id, failed[0].attempts), (0, 3));

    // `seeker retry-failed` puts it back with a clean slate.
    assert_eq!(core.store().retry_failed().await.expect("retry"), 1);
    assert_eq!(
        core.store().counts().await.expect("counts"),
        Counts {
            pending: 1,
            ..Counts::default()
        }
    );
    assert!(
        core.store()
            .job_failers(0)
            .await
            .expect("failers")
            .is_empty()
    );
    // A quarantined worker is not present: b alone failing it again is
    // charged straight away, as if b were the only worker.
    core.store()
        .quarantine_worker(a, "test", 0)
        .await
        .expect("quarantine");
    let again = Coordinator::new(core.store().clone(), config())
        .await
        .expect("coordinator");
    assert!(!lease_and_fail(&again, b).await);
    assert!(!lease_and_fail(&again, b).await);
    assert!(lease_and_fail(&again, b).await);
    let attempts: HashMap<u64, u32> = again
        .store()
        .failed_jobs()
        .await
        .expect("failed")
        .into_iter()
        .map(|f| (f.job_id, f.attempts))
        .collect();
    assert_eq!(attempts.get(&0), Some(&3));
}

#[tokio::test]
async fn retry_failed_requeues_the_failed_jobs_of_a_run_on_its_database() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("retry-failed-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("run.db");
    let store = SqliteStore::open(&path).await.expect("store");
    let meta = RunMeta {
        space_digest: "retry".into(),
        spec: String::new(),
        tests: vec![],
        metric_names: METRICS.iter().map(|s| s.to_string()).collect(),
    };
    store.init_run(&meta, 0).await.expect("init run");
    store
        .insert_jobs((0..3).map(|i| {
            let mut d = Design::new();
            d.insert("x".into(), DesignValue::Number(i as f64));
            (i, d)
        }))
        .await
        .expect("insert");
    let core = Coordinator::new(store.clone(), config())
        .await
        .expect("coordinator");
    let (w, _, _) = core.register("only", 1, None, "").await.expect("register");
    // The one worker fails job 0 three times: failed for good.
    for _ in 0..2 {
        assert!(!lease_and_fail(&core, w).await);
    }
    assert!(lease_and_fail(&core, w).await);
    assert_eq!(core.store().counts().await.expect("counts").failed, 1);

    let retry = || {
        std::process::Command::new(env!("CARGO_BIN_EXE_seeker"))
            .args(["retry-failed", "--db"])
            .arg(format!("sqlite://{}", path.display()))
            .output()
            .expect("run seeker retry-failed")
    };
    let out = retry();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.starts_with("re-queued 1 failed job in sqlite://"),
        "{stdout}"
    );
    assert_eq!(
        core.store().counts().await.expect("counts"),
        Counts {
            pending: 3,
            ..Counts::default()
        }
    );
    // The job starts over: three more attempts before it fails again.
    assert!(!lease_and_fail(&core, w).await);
    assert_eq!(core.store().counts().await.expect("counts").failed, 0);
    // Nothing failed, nothing to do.
    let out = retry();
    assert!(out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stdout).starts_with("no failed jobs in sqlite://"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    // Neither a space nor a database: a usage error.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_seeker"))
        .arg("retry-failed")
        .output()
        .expect("run seeker");
    assert_eq!(out.status.code(), Some(2));
}
