//! The coordinator over real gRPC on loopback port 0: lease, complete, expiry
//! and retry semantics, a stalled worker's late result, a job that always
//! fails, the token, malformed requests, run control, progress streaming,
//! health, reflection, the archive seam, reconnection and draining, and the
//! bounds on what a peer sends: lease ids, metric names, ids, the lease
//! holder and silent connections.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use seeker_client::worker::{LeaseSize, WorkerError, WorkerOptions, run_worker};
use seeker_coordinator::{Archive, Coordinator, CoordinatorConfig, SurvivorChange, serve};
use seeker_model::job::{Design, DesignValue, Evaluate, JobSpec, Metrics};
use seeker_model::spec::{BENCH_METRICS, BenchEval};
use seeker_proto as proto;
use seeker_proto::control_service_client::ControlServiceClient;
use seeker_proto::worker_service_client::WorkerServiceClient;
use seeker_store::{Counts, RunMeta, SqliteStore, Store};
use tokio::net::TcpListener;
use tonic::Code;
use tonic::transport::Channel;

struct Harness {
    addr: SocketAddr,
    core: Arc<Coordinator<SqliteStore>>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    server: tokio::task::JoinHandle<()>,
}

impl Harness {
    fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    async fn worker_client(&self) -> WorkerServiceClient<Channel> {
        WorkerServiceClient::connect(self.url())
            .await
            .expect("connect")
    }

    async fn control_client(&self) -> ControlServiceClient<Channel> {
        ControlServiceClient::connect(self.url())
            .await
            .expect("connect")
    }

    async fn status(&self) -> proto::StatusResponse {
        self.control_client()
            .await
            .status(proto::StatusRequest {})
            .await
            .expect("status")
            .into_inner()
    }

    async fn counts(&self) -> Counts {
        self.core.store().counts().await.expect("counts")
    }

    async fn stop(mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        self.server.await.expect("server task");
    }
}

fn design(i: u64) -> Design {
    let mut d = Design::new();
    d.insert("x".into(), DesignValue::Number(i as f64));
    d.insert("storage".into(), DesignValue::Text("nimh".into()));
    d
}

fn fast_config() -> CoordinatorConfig {
    CoordinatorConfig {
        lease_ttl: Duration::from_millis(400),
        sweep_interval: Duration::from_millis(50),
        max_attempts: 3,
        retry_after: Duration::from_millis(50),
        ..CoordinatorConfig::default()
    }
}

async fn prepare(n: u64) -> SqliteStore {
    let store = SqliteStore::open_in_memory().await.expect("store");
    let meta = RunMeta {
        space_digest: "test".into(),
        spec: "{\"base\":\"test\"}".into(),
        tests: vec!["grade_60pct".into()],
        metric_names: BENCH_METRICS.iter().map(|s| s.to_string()).collect(),
    };
    store.init_run(&meta, 0).await.expect("init run");
    store
        .insert_jobs((0..n).map(|i| (i, design(i))))
        .await
        .expect("insert");
    store.set_enumeration_complete().await.expect("flag");
    store
}

async fn start_with(core: Coordinator<SqliteStore>, token: Option<&str>) -> Harness {
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let core = Arc::new(core);
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn({
        let core = Arc::clone(&core);
        let token = token.map(str::to_string);
        async move {
            serve(listener, core, token, async {
                let _ = rx.await;
            })
            .await
            .expect("serve");
        }
    });
    Harness {
        addr,
        core,
        stop: Some(tx),
        server,
    }
}

async fn start(n: u64, config: CoordinatorConfig) -> Harness {
    let core = Coordinator::new(prepare(n).await, config)
        .await
        .expect("coordinator");
    start_with(core, None).await
}

fn bench_metrics(x: f64) -> HashMap<String, f64> {
    [("bench_sum".to_string(), x), ("bench_len".to_string(), 4.0)]
        .into_iter()
        .collect()
}

async fn register(c: &mut WorkerServiceClient<Channel>) -> u64 {
    c.register(proto::RegisterRequest {
        name: "t".into(),
        threads: 1,
        evaluator: None,
        local_key: String::new(),
    })
    .await
    .expect("register")
    .into_inner()
    .worker_id
}

async fn lease(
    c: &mut WorkerServiceClient<Channel>,
    worker_id: u64,
    max_jobs: u32,
) -> proto::LeaseResponse {
    c.lease(proto::LeaseRequest {
        worker_id,
        max_jobs,
    })
    .await
    .expect("lease")
    .into_inner()
}

fn result_for(job: &proto::Job, x: f64) -> proto::JobResult {
    proto::JobResult {
        job_id: job.job_id,
        lease_id: job.lease_id.clone(),
        metrics: bench_metrics(x),
    }
}

#[tokio::test]
async fn lease_and_complete_over_grpc() {
    let h = start(3, CoordinatorConfig::default()).await;
    let mut c = h.worker_client().await;
    let reg = c
        .register(proto::RegisterRequest {
            name: "w".into(),
            threads: 2,
            evaluator: None,
            local_key: String::new(),
        })
        .await
        .expect("register")
        .into_inner();
    assert_eq!(reg.lease_ttl_ms, 30_000);
    assert_eq!(reg.run_spec, "{\"base\":\"test\"}");
    let l = lease(&mut c, reg.worker_id, 10).await;
    assert_eq!(
        l.jobs.iter().map(|j| j.job_id).collect::<Vec<_>>(),
        vec![0, 1, 2]
    );
    assert_eq!(l.jobs[1].tests, vec!["grade_60pct".to_string()]);
    let spec = JobSpec::from_proto(&l.jobs[1]).expect("job");
    assert_eq!(spec.design, design(1));
    let results: Vec<_> = l
        .jobs
        .iter()
        .map(|j| result_for(j, j.job_id as f64))
        .collect();
    let done = c
        .complete(proto::CompleteRequest {
            worker_id: reg.worker_id,
            results,
        })
        .await
        .expect("complete")
        .into_inner();
    assert_eq!(done.accepted, 3);
    assert!(done.refused.is_empty());
    let mut ctl = h.control_client().await;
    let status = ctl
        .status(proto::StatusRequest {})
        .await
        .expect("status")
        .into_inner();
    assert_eq!(status.run_state, proto::RunState::Finished as i32);
    let counts = status.counts.expect("counts");
    assert_eq!((counts.done, counts.pending, counts.leased), (3, 0, 0));
    assert_eq!(status.workers.len(), 1);
    assert_eq!(status.workers[0].threads, 2);
    // 3 results recorded within the first seconds of the window: rate > 0.
    assert!(status.rate_per_s > 0.0, "{}", status.rate_per_s);
    // The run is over: a lease says so.
    let l = lease(&mut c, reg.worker_id, 10).await;
    assert!(l.jobs.is_empty());
    assert_eq!(l.run_state, proto::RunState::Finished as i32);
    h.stop().await;
}

#[tokio::test]
async fn stalled_worker_late_result_is_refused_and_the_job_done_once() {
    let h = start(1, fast_config()).await;
    let mut stalled = h.worker_client().await;
    let sid = register(&mut stalled).await;
    let l = lease(&mut stalled, sid, 1).await;
    assert_eq!(l.jobs.len(), 1);
    let stale_job = l.jobs[0].clone();
    // The stalled worker neither heartbeats nor completes. A real worker
    // joins; once the 400 ms lease is swept it takes the job and completes it.
    let opts = WorkerOptions::new(h.url(), 1);
    let summary = tokio::time::timeout(
        Duration::from_secs(20),
        run_worker(opts, Arc::new(BenchEval), std::future::pending()),
    )
    .await
    .expect("worker finishes the run")
    .expect("worker ok");
    assert_eq!(summary.evaluated, 1);
    assert_eq!(summary.accepted, 1);
    // Now the stalled worker wakes up with a different (wrong) answer.
    let late = stalled
        .complete(proto::CompleteRequest {
            worker_id: sid,
            results: vec![result_for(&stale_job, -1.0)],
        })
        .await
        .expect_err("late result must be refused");
    assert_eq!(late.code(), Code::FailedPrecondition);
    assert!(late.message().contains("job 0"), "{}", late.message());
    assert!(late.message().contains("lease"), "{}", late.message());
    let results = h
        .core
        .store()
        .results_page(None, 100)
        .await
        .expect("results");
    assert_eq!(results.len(), 1, "the job is recorded exactly once");
    // BenchEval's bench_sum for design(0) is 0.0 (x = 0), not the stale -1.0.
    assert_eq!(results[0].metrics.get("bench_sum"), Some(&0.0));
    assert_eq!(
        h.counts().await,
        Counts {
            done: 1,
            ..Counts::default()
        }
    );
    h.stop().await;
}

/// Fails every job whose design has x = 2, evaluates the others as BenchEval.
struct FailsOnTwo {
    attempts: AtomicU64,
}

impl Evaluate for FailsOnTwo {
    fn identity(&self) -> seeker_model::job::Identity {
        seeker_model::job::bench_identity()
    }

    fn evaluate(&self, job: &JobSpec) -> Result<Metrics, String> {
        if job.design.get("x") == Some(&DesignValue::Number(2.0)) {
            self.attempts.fetch_add(1, Ordering::SeqCst);
            return Err("the vehicle cannot start the 60 % grade: solver diverged".into());
        }
        BenchEval.evaluate(job)
    }
}

#[tokio::test]
async fn a_job_that_always_fails_ends_failed_and_the_run_completes() {
    let h = start(5, fast_config()).await;
    let evaluator = Arc::new(FailsOnTwo {
        attempts: AtomicU64::new(0),
    });
    let opts = WorkerOptions::new(h.url(), 2);
    let summary = tokio::time::timeout(
        Duration::from_secs(20),
        run_worker(
            opts,
            Arc::clone(&evaluator) as Arc<dyn Evaluate>,
            std::future::pending(),
        ),
    )
    .await
    .expect("the run completes")
    .expect("worker ok");
    // max_attempts = 3: the job is tried three times, then failed for good.
    assert_eq!(evaluator.attempts.load(Ordering::SeqCst), 3);
    assert_eq!(summary.failed, 3);
    assert_eq!(summary.evaluated, 4);
    assert_eq!(
        h.counts().await,
        Counts {
            done: 4,
            failed: 1,
            ..Counts::default()
        }
    );
    let failed = h.core.store().failed_jobs().await.expect("failed");
    assert_eq!(failed.len(), 1);
    assert_eq!(failed[0].job_id, 2);
    assert_eq!(failed[0].attempts, 3);
    assert!(
        failed[0].last_error.contains("solver diverged"),
        "{}",
        failed[0].last_error
    );
    let status = h.status().await;
    assert_eq!(status.run_state, proto::RunState::Finished as i32);
    h.stop().await;
}

#[tokio::test]
async fn wrong_token_is_unauthenticated_and_changes_nothing() {
    let core = Coordinator::new(prepare(2).await, CoordinatorConfig::default())
        .await
        .expect("core");
    let h = start_with(core, Some("s3cret")).await;
    let channel = Channel::from_shared(h.url())
        .expect("url")
        .connect()
        .await
        .expect("connect");
    for token in [None, Some("Bearer wrong"), Some("s3cret")] {
        let mut c = WorkerServiceClient::with_interceptor(
            channel.clone(),
            move |mut r: tonic::Request<()>| {
                if let Some(t) = token {
                    r.metadata_mut()
                        .insert("authorization", t.parse().expect("ascii"));
                }
                Ok(r)
            },
        );
        let err = c
            .register(proto::RegisterRequest {
                name: "intruder".into(),
                threads: 1,
                evaluator: None,
                local_key: String::new(),
            })
            .await
            .expect_err("must be refused");
        assert_eq!(err.code(), Code::Unauthenticated, "token {token:?}");
        let err = c
            .lease(proto::LeaseRequest {
                worker_id: 1,
                max_jobs: 5,
            })
            .await
            .expect_err("refused");
        assert_eq!(err.code(), Code::Unauthenticated);
        let err = c
            .complete(proto::CompleteRequest {
                worker_id: 1,
                results: vec![proto::JobResult {
                    job_id: 0,
                    lease_id: "x".into(),
                    metrics: bench_metrics(1.0),
                }],
            })
            .await
            .expect_err("refused");
        assert_eq!(err.code(), Code::Unauthenticated);
        let mut ctl = ControlServiceClient::with_interceptor(
            channel.clone(),
            move |mut r: tonic::Request<()>| {
                if let Some(t) = token {
                    r.metadata_mut()
                        .insert("authorization", t.parse().expect("ascii"));
                }
                Ok(r)
            },
        );
        let err = ctl
            .cancel(proto::CancelRequest {})
            .await
            .expect_err("refused");
        assert_eq!(err.code(), Code::Unauthenticated);
    }
    assert!(h.core.store().workers().await.expect("workers").is_empty());
    assert_eq!(
        h.counts().await,
        Counts {
            pending: 2,
            ..Counts::default()
        }
    );
    assert_eq!(
        h.core
            .store()
            .run_info()
            .await
            .expect("info")
            .expect("run")
            .control,
        seeker_store::RunControl::Running
    );

    // With the right token the real worker finishes the run.
    let mut opts = WorkerOptions::new(h.url(), 1);
    opts.token = Some("s3cret".into());
    let summary = tokio::time::timeout(
        Duration::from_secs(20),
        run_worker(opts, Arc::new(BenchEval), std::future::pending()),
    )
    .await
    .expect("finishes")
    .expect("ok");
    assert_eq!(summary.accepted, 2);
    // And a worker with the wrong token stops with a clear error.
    let mut opts = WorkerOptions::new(h.url(), 1);
    opts.token = Some("wrong".into());
    let err = run_worker(opts, Arc::new(BenchEval), std::future::pending())
        .await
        .expect_err("refused");
    assert!(
        err.to_string().contains("refused this worker's token"),
        "{err}"
    );
    h.stop().await;
}

#[tokio::test]
async fn malformed_and_wrong_lease_requests_get_clear_statuses_and_change_nothing() {
    let h = start(3, CoordinatorConfig::default()).await;
    let mut c = h.worker_client().await;
    let err = c
        .register(proto::RegisterRequest {
            name: "w".into(),
            threads: 0,
            evaluator: None,
            local_key: String::new(),
        })
        .await
        .expect_err("threads 0");
    assert_eq!(err.code(), Code::InvalidArgument);
    assert!(err.message().contains("threads"), "{}", err.message());
    let err = c
        .register(proto::RegisterRequest {
            name: "w".into(),
            threads: u32::MAX,
            evaluator: None,
            local_key: String::new(),
        })
        .await
        .expect_err("threads u32::MAX");
    assert_eq!(err.code(), Code::InvalidArgument);
    assert_eq!(
        err.message(),
        "threads must be at most 65536, got 4294967295"
    );
    let w = register(&mut c).await;
    let err = c
        .lease(proto::LeaseRequest {
            worker_id: w,
            max_jobs: 0,
        })
        .await
        .expect_err("max 0");
    assert_eq!(err.code(), Code::InvalidArgument);
    let err = c
        .lease(proto::LeaseRequest {
            worker_id: 999,
            max_jobs: 1,
        })
        .await
        .expect_err("unknown worker");
    assert_eq!(err.code(), Code::NotFound);
    assert_eq!(err.message(), "unknown worker id 999: register first");

    let l = lease(&mut c, w, 2).await;
    let (j0, j1) = (&l.jobs[0], &l.jobs[1]);
    let before = h.counts().await;
    assert_eq!(
        before,
        Counts {
            pending: 1,
            leased: 2,
            ..Counts::default()
        }
    );

    let mut cases: Vec<(Vec<proto::JobResult>, Code, &str)> = Vec::new();
    cases.push((vec![], Code::InvalidArgument, "at least one result"));
    let mut nan = result_for(j0, 1.0);
    nan.metrics.insert("bench_sum".into(), f64::NAN);
    // A good result beside a malformed one: the batch is refused whole.
    cases.push((
        vec![result_for(j1, 1.0), nan],
        Code::InvalidArgument,
        "not a finite number",
    ));
    let mut extra = result_for(j0, 1.0);
    extra.metrics.insert("fuel_gal".into(), 3.0);
    cases.push((vec![extra], Code::InvalidArgument, "does not define"));
    let mut missing = result_for(j0, 1.0);
    missing.metrics.remove("bench_len");
    cases.push((
        vec![missing],
        Code::InvalidArgument,
        "lacks metric `bench_len`",
    ));
    cases.push((
        vec![result_for(j0, 1.0), result_for(j0, 2.0)],
        Code::InvalidArgument,
        "appears twice",
    ));
    let mut no_lease = result_for(j0, 1.0);
    no_lease.lease_id.clear();
    cases.push((vec![no_lease], Code::InvalidArgument, "no lease id"));
    let mut wrong_lease = result_for(j0, 1.0);
    wrong_lease.lease_id = "00000000-0000-0000-0000-000000000000".into();
    cases.push((
        vec![wrong_lease],
        Code::FailedPrecondition,
        "not held under this lease",
    ));
    // Job 2 is pending: nobody leases it.
    let not_leased = proto::JobResult {
        job_id: 2,
        lease_id: j0.lease_id.clone(),
        metrics: bench_metrics(1.0),
    };
    cases.push((
        vec![not_leased],
        Code::FailedPrecondition,
        "it is now pending",
    ));
    let unknown = proto::JobResult {
        job_id: 77,
        lease_id: j0.lease_id.clone(),
        metrics: bench_metrics(1.0),
    };
    cases.push((vec![unknown], Code::FailedPrecondition, "no such job"));

    for (results, code, needle) in cases {
        let err = c
            .complete(proto::CompleteRequest {
                worker_id: w,
                results,
            })
            .await
            .expect_err("must be refused");
        assert_eq!(err.code(), code, "{}", err.message());
        assert!(
            err.message().contains(needle),
            "expected `{needle}` in `{}`",
            err.message()
        );
        assert_eq!(
            h.counts().await,
            before,
            "a refused request changes nothing"
        );
        assert!(
            h.core
                .store()
                .results_page(None, 10)
                .await
                .expect("results")
                .is_empty()
        );
    }

    let err = c
        .report_failure(proto::ReportFailureRequest {
            worker_id: w,
            job_id: 2,
            lease_id: j0.lease_id.clone(),
            error: "x".into(),
        })
        .await
        .expect_err("not leased");
    assert_eq!(err.code(), Code::FailedPrecondition);
    assert_eq!(h.counts().await, before);

    // A mixed batch: the current result is kept, the stale one reported.
    let stale = proto::JobResult {
        job_id: 2,
        lease_id: j0.lease_id.clone(),
        metrics: bench_metrics(1.0),
    };
    let reply = c
        .complete(proto::CompleteRequest {
            worker_id: w,
            results: vec![result_for(j0, 5.0), stale],
        })
        .await
        .expect("partly accepted")
        .into_inner();
    assert_eq!(reply.accepted, 1);
    assert_eq!(reply.refused.len(), 1);
    assert_eq!(reply.refused[0].job_id, 2);
    assert_eq!(
        h.counts().await,
        Counts {
            pending: 1,
            leased: 1,
            done: 1,
            ..Counts::default()
        }
    );
    h.stop().await;
}

#[tokio::test]
async fn pause_resume_and_cancel_steer_leasing() {
    let h = start(4, CoordinatorConfig::default()).await;
    let mut c = h.worker_client().await;
    let mut ctl = h.control_client().await;
    let w = register(&mut c).await;
    ctl.pause(proto::PauseRequest {}).await.expect("pause");
    let l = lease(&mut c, w, 2).await;
    assert!(l.jobs.is_empty());
    assert_eq!(l.run_state, proto::RunState::Paused as i32);
    assert!(l.retry_after_ms > 0);
    ctl.resume(proto::ResumeRequest {}).await.expect("resume");
    assert_eq!(lease(&mut c, w, 2).await.jobs.len(), 2);
    ctl.cancel(proto::CancelRequest {}).await.expect("cancel");
    let l = lease(&mut c, w, 2).await;
    assert!(l.jobs.is_empty());
    assert_eq!(l.run_state, proto::RunState::Cancelled as i32);
    let err = ctl
        .resume(proto::ResumeRequest {})
        .await
        .expect_err("cancelled for good");
    assert_eq!(err.code(), Code::FailedPrecondition);
    let status = ctl
        .status(proto::StatusRequest {})
        .await
        .expect("status")
        .into_inner();
    assert_eq!(status.run_state, proto::RunState::Cancelled as i32);
    h.stop().await;
}

#[tokio::test]
async fn progress_streams_until_the_run_finishes() {
    let h = start(2, CoordinatorConfig::default()).await;
    let mut ctl = h.control_client().await;
    let mut stream = ctl
        .watch_progress(proto::WatchProgressRequest { interval_ms: 100 })
        .await
        .expect("watch")
        .into_inner();
    let first = stream
        .message()
        .await
        .expect("message")
        .expect("first update");
    assert_eq!(first.run_state, proto::RunState::Running as i32);
    assert_eq!(first.counts.expect("counts").pending, 2);
    let opts = WorkerOptions::new(h.url(), 1);
    run_worker(opts, Arc::new(BenchEval), std::future::pending())
        .await
        .expect("worker");
    let mut last = first;
    while let Some(update) = tokio::time::timeout(Duration::from_secs(5), stream.message())
        .await
        .expect("updates keep coming")
        .expect("stream ok")
    {
        last = update;
    }
    assert_eq!(last.run_state, proto::RunState::Finished as i32);
    assert_eq!(last.counts.expect("counts").done, 2);
    h.stop().await;
}

#[tokio::test]
async fn health_and_reflection_answer_generic_clients() {
    let h = start(1, CoordinatorConfig::default()).await;
    let channel = Channel::from_shared(h.url())
        .expect("url")
        .connect()
        .await
        .expect("connect");
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel.clone());
    let reply = health
        .check(tonic_health::pb::HealthCheckRequest {
            service: "seeker.v1.WorkerService".into(),
        })
        .await
        .expect("health")
        .into_inner();
    assert_eq!(
        reply.status,
        tonic_health::pb::health_check_response::ServingStatus::Serving as i32
    );

    use tonic_reflection::pb::v1::ServerReflectionRequest;
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;
    let mut reflection = ServerReflectionClient::new(channel);
    let request = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut replies = reflection
        .server_reflection_info(tokio_stream::iter(vec![request]))
        .await
        .expect("reflection")
        .into_inner();
    let reply = replies.message().await.expect("reply").expect("one reply");
    let Some(MessageResponse::ListServicesResponse(list)) = reply.message_response else {
        panic!("expected a service list, got {:?}", reply.message_response);
    };
    let names: Vec<_> = list.service.into_iter().map(|s| s.name).collect();
    for expected in [
        "seeker.v1.WorkerService",
        "seeker.v1.ControlService",
        "grpc.health.v1.Health",
    ] {
        assert!(
            names.iter().any(|n| n == expected),
            "{expected} missing from {names:?}"
        );
    }
    h.stop().await;
}

/// A one-objective archive for the test: keeps the result with the smallest
/// `bench_sum` (ties: lowest job id).
struct KeepMin {
    best: Option<(u64, f64)>,
}

impl Archive for KeepMin {
    fn offer(&mut self, batch: &[(u64, Metrics)]) -> SurvivorChange {
        let mut change = SurvivorChange::default();
        for (id, m) in batch {
            let v = m.get("bench_sum").copied().unwrap_or(f64::INFINITY);
            if self
                .best
                .is_none_or(|(bid, bv)| v < bv || (v == bv && *id < bid))
            {
                if let Some((old, _)) = self.best {
                    change.delete.push(old);
                    change.insert.retain(|x| *x != old);
                }
                change.insert.push(*id);
                self.best = Some((*id, v));
            }
        }
        change.delete.retain(|d| !change.insert.contains(d));
        change
    }

    fn reset(&mut self) {
        self.best = None;
    }

    fn members(&self) -> Vec<u64> {
        self.best.map(|(id, _)| id).into_iter().collect()
    }
}

#[tokio::test]
async fn accepted_batches_reach_the_archive_and_survivors_persist() {
    let core = Coordinator::new(prepare(6).await, CoordinatorConfig::default())
        .await
        .expect("core")
        .with_archive(KeepMin { best: None });
    let h = start_with(core, None).await;
    let mut c = h.worker_client().await;
    let w = register(&mut c).await;
    let l = lease(&mut c, w, 6).await;
    // Two batches; the minimum of x over jobs 0..6 is job 0 (x = 0), which
    // arrives in the second batch and displaces job 3 (x = 3).
    let first: Vec<_> = l.jobs[3..]
        .iter()
        .map(|j| result_for(j, j.job_id as f64))
        .collect();
    c.complete(proto::CompleteRequest {
        worker_id: w,
        results: first,
    })
    .await
    .expect("complete");
    let mut ctl = h.control_client().await;
    let s = ctl
        .survivors(proto::SurvivorsRequest::default())
        .await
        .expect("survivors")
        .into_inner();
    assert_eq!(
        s.survivors.iter().map(|s| s.job_id).collect::<Vec<_>>(),
        vec![3]
    );
    let second: Vec<_> = l.jobs[..3]
        .iter()
        .map(|j| result_for(j, j.job_id as f64))
        .collect();
    c.complete(proto::CompleteRequest {
        worker_id: w,
        results: second,
    })
    .await
    .expect("complete");
    let s = ctl
        .survivors(proto::SurvivorsRequest::default())
        .await
        .expect("survivors")
        .into_inner();
    assert_eq!(s.survivors.len(), 1);
    assert_eq!(s.survivors[0].job_id, 0);
    assert_eq!(s.survivors[0].metrics.get("bench_sum"), Some(&0.0));
    let design = seeker_model::job::design_from_proto(&s.survivors[0].design).expect("design");
    assert_eq!(design, self::design(0));
    h.stop().await;
}

#[tokio::test]
async fn worker_waits_for_an_absent_seeker_and_finishes_when_it_comes() {
    let path = std::env::temp_dir().join(format!("seeker-reconnect-{}.db", std::process::id()));
    let _ = std::fs::remove_file(&path);
    // Reserve a port, free it, and point the worker at it before any seeker
    // listens there.
    let port = TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind")
        .local_addr()
        .expect("addr")
        .port();
    let url = format!("http://127.0.0.1:{port}");
    let worker = tokio::spawn(run_worker(
        WorkerOptions::new(url, 2),
        Arc::new(BenchEval),
        std::future::pending(),
    ));
    tokio::time::sleep(Duration::from_millis(700)).await;
    assert!(!worker.is_finished(), "the worker must keep retrying");

    let store = SqliteStore::open(&path).await.expect("store");
    let meta = RunMeta {
        space_digest: "r".into(),
        spec: String::new(),
        tests: vec![],
        metric_names: BENCH_METRICS.iter().map(|s| s.to_string()).collect(),
    };
    store.init_run(&meta, 0).await.expect("init");
    store
        .insert_jobs((0..20).map(|i| (i, design(i))))
        .await
        .expect("insert");
    store.set_enumeration_complete().await.expect("flag");
    let core = Arc::new(
        Coordinator::new(store, CoordinatorConfig::default())
            .await
            .expect("core"),
    );
    let listener = TcpListener::bind(("127.0.0.1", port))
        .await
        .expect("rebind the reserved port");
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(serve(listener, Arc::clone(&core), None, async {
        let _ = rx.await;
    }));
    let summary = tokio::time::timeout(Duration::from_secs(30), worker)
        .await
        .expect("the worker finishes once the seeker is up")
        .expect("task")
        .expect("worker ok");
    assert_eq!(summary.accepted, 20);
    assert_eq!(
        core.store().counts().await.expect("counts"),
        Counts {
            done: 20,
            ..Counts::default()
        }
    );
    let _ = tx.send(());
    server.await.expect("task").expect("serve");
    for suffix in ["", "-wal", "-shm"] {
        let mut p = path.clone().into_os_string();
        p.push(suffix);
        let _ = std::fs::remove_file(p);
    }
}

/// Takes 20 ms a job, so a shutdown lands with jobs in hand.
struct Slow;

impl Evaluate for Slow {
    fn identity(&self) -> seeker_model::job::Identity {
        seeker_model::job::bench_identity()
    }

    fn evaluate(&self, job: &JobSpec) -> Result<Metrics, String> {
        std::thread::sleep(Duration::from_millis(20));
        BenchEval.evaluate(job)
    }
}

#[tokio::test]
async fn shutdown_finishes_the_jobs_in_hand_and_returns_them() {
    let h = start(200, CoordinatorConfig::default()).await;
    let mut opts = WorkerOptions::new(h.url(), 2);
    opts.lease_size = LeaseSize::Fixed(6);
    // Stop once the first results have landed, so the worker surely holds
    // jobs when it is told, however loaded the machine is. The watching runs
    // in its own task: a future that the worker polls only now and then must
    // not hold the store's single connection between polls.
    let core = Arc::clone(&h.core);
    let (tell, told) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(async move {
        while core.store().counts().await.expect("counts").done == 0 {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        let _ = tell.send(());
    });
    let first_results = async move {
        let _ = told.await;
    };
    let summary = tokio::time::timeout(
        Duration::from_secs(30),
        run_worker(opts, Arc::new(Slow), first_results),
    )
    .await
    .expect("the worker drains and exits")
    .expect("worker");
    let counts = h.counts().await;
    // Every job the worker leased came back: none is left leased, and what it
    // evaluated is exactly what was recorded.
    assert_eq!(counts.leased, 0, "{counts:?}");
    assert!(counts.done > 0 && counts.pending > 0, "{counts:?}");
    assert_eq!(counts.done, summary.accepted);
    assert_eq!(summary.evaluated, summary.accepted);
    h.stop().await;
}

#[tokio::test]
async fn status_client_fetches_and_renders_a_running_seeker() {
    let core = Coordinator::new(prepare(4).await, CoordinatorConfig::default())
        .await
        .expect("core");
    let h = start_with(core, Some("tok")).await;
    let mut c = WorkerServiceClient::with_interceptor(
        Channel::from_shared(h.url())
            .expect("url")
            .connect()
            .await
            .expect("connect"),
        |mut r: tonic::Request<()>| {
            r.metadata_mut()
                .insert("authorization", "Bearer tok".parse().expect("ascii"));
            Ok(r)
        },
    );
    let w = c
        .register(proto::RegisterRequest {
            name: "node-a".into(),
            threads: 3,
            evaluator: None,
            local_key: String::new(),
        })
        .await
        .expect("register")
        .into_inner()
        .worker_id;
    c.lease(proto::LeaseRequest {
        worker_id: w,
        max_jobs: 1,
    })
    .await
    .expect("lease");
    let err = seeker_client::control::fetch_status(&h.url(), Some("nope"), None)
        .await
        .expect_err("wrong token");
    assert!(err.to_string().contains("invalid token"), "{err}");
    let status = seeker_client::control::fetch_status(&h.url(), Some("tok"), None)
        .await
        .expect("status");
    let text = seeker_client::control::render_status(&status, seeker_coordinator::now_ms(), true);
    assert!(
        text.contains("jobs: 0 / 4 settled: 0 done, 0 rejected, 0 failed, 1 leased, 3 pending"),
        "{text}"
    );
    assert!(text.contains("node-a (3 threads)"), "{text}");
    let err = seeker_client::control::fetch_status("http://127.0.0.1:9", None, None)
        .await
        .expect_err("nobody");
    assert!(err.to_string().contains("cannot reach the seeker"), "{err}");
    h.stop().await;
}

#[tokio::test]
async fn worker_rides_out_a_seeker_restart_on_the_same_database() {
    let path = std::env::temp_dir().join(format!("seeker-restart-{}.db", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let n = 1000;
    {
        let store = SqliteStore::open(&path).await.expect("store");
        let meta = RunMeta {
            space_digest: "restart".into(),
            spec: String::new(),
            tests: vec![],
            metric_names: BENCH_METRICS.iter().map(|s| s.to_string()).collect(),
        };
        store.init_run(&meta, 0).await.expect("init");
        store
            .insert_jobs((0..n).map(|i| (i, design(i))))
            .await
            .expect("insert");
        store.set_enumeration_complete().await.expect("flag");
    }
    let serve_once = |port: u16| {
        let path = path.clone();
        async move {
            let store = SqliteStore::open(&path).await.expect("reopen");
            let core = Arc::new(Coordinator::new(store, fast_config()).await.expect("core"));
            let listener = TcpListener::bind(("127.0.0.1", port)).await.expect("bind");
            let port = listener.local_addr().expect("addr").port();
            let (tx, rx) = tokio::sync::oneshot::channel::<()>();
            let server = tokio::spawn(serve(listener, Arc::clone(&core), None, async {
                let _ = rx.await;
            }));
            (core, port, tx, server)
        }
    };
    let (core, port, stop, server) = serve_once(0).await;
    let mut opts = WorkerOptions::new(format!("http://127.0.0.1:{port}"), 1);
    opts.lease_size = LeaseSize::Fixed(10);
    let worker = tokio::spawn(run_worker(opts, Arc::new(Slowish), std::future::pending()));
    // Let some work land, then take the seeker away mid-run.
    loop {
        if core.store().counts().await.expect("counts").done >= 50 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let _ = stop.send(());
    server.await.expect("task").expect("serve");
    drop(core);
    tokio::time::sleep(Duration::from_millis(300)).await;
    let (core, _, stop, server) = serve_once(port).await;
    let summary = tokio::time::timeout(Duration::from_secs(60), worker)
        .await
        .expect("the worker finishes after the restart")
        .expect("task")
        .expect("worker ok");
    let counts = core.store().counts().await.expect("counts");
    assert_eq!(
        counts,
        Counts {
            done: n,
            ..Counts::default()
        }
    );
    let results = core
        .store()
        .results_page(None, 1_000_000)
        .await
        .expect("results");
    assert_eq!(results.len() as u64, n, "no result lost or duplicated");
    // Whatever the worker sent while the seeker was away was retried, not lost.
    assert_eq!(summary.accepted + summary.refused, summary.evaluated);
    let _ = stop.send(());
    server.await.expect("task").expect("serve");
    for suffix in ["", "-wal", "-shm"] {
        let mut p = path.clone().into_os_string();
        p.push(suffix);
        let _ = std::fs::remove_file(p);
    }
}

/// Takes 1 ms a job, so a run of a thousand spans the restart.
struct Slowish;

impl Evaluate for Slowish {
    fn identity(&self) -> seeker_model::job::Identity {
        seeker_model::job::bench_identity()
    }

    fn evaluate(&self, job: &JobSpec) -> Result<Metrics, String> {
        std::thread::sleep(Duration::from_millis(1));
        BenchEval.evaluate(job)
    }
}

/// Adds a metric the space does not define to job 5's result.
struct ExtraMetricOnFive;

impl Evaluate for ExtraMetricOnFive {
    fn identity(&self) -> seeker_model::job::Identity {
        seeker_model::job::bench_identity()
    }

    fn evaluate(&self, job: &JobSpec) -> Result<Metrics, String> {
        let mut m = BenchEval.evaluate(job)?;
        if job.job_id == 5 {
            m.insert("fuel_gal".into(), 1.0);
        }
        Ok(m)
    }
}

#[tokio::test]
async fn one_malformed_result_does_not_sink_its_batch() {
    let h = start(12, fast_config()).await;
    let mut opts = WorkerOptions::new(h.url(), 1);
    // One lease and one flush hold all twelve results together.
    opts.lease_size = LeaseSize::Fixed(12);
    opts.flush_interval = Duration::from_secs(5);
    let summary = tokio::time::timeout(
        Duration::from_secs(30),
        run_worker(opts, Arc::new(ExtraMetricOnFive), std::future::pending()),
    )
    .await
    .expect("the run completes")
    .expect("worker ok");
    // The eleven good results land; job 5's is refused on each of its three
    // attempts and reported as that job's failure.
    assert_eq!(summary.accepted, 11);
    assert_eq!(
        h.counts().await,
        Counts {
            done: 11,
            failed: 1,
            ..Counts::default()
        }
    );
    let failed = h.core.store().failed_jobs().await.expect("failed");
    assert_eq!((failed[0].job_id, failed[0].attempts), (5, 3));
    assert!(
        failed[0].last_error.contains("does not define"),
        "{}",
        failed[0].last_error
    );
    h.stop().await;
}

#[tokio::test]
async fn an_enumeration_finished_through_the_store_still_finishes_the_run() {
    let store = SqliteStore::open_in_memory().await.expect("store");
    let meta = RunMeta {
        space_digest: "late".into(),
        spec: String::new(),
        tests: vec![],
        metric_names: vec![],
    };
    store.init_run(&meta, 0).await.expect("init");
    store
        .insert_jobs((0..2).map(|i| (i, design(i))))
        .await
        .expect("insert");
    let core = Coordinator::new(store, CoordinatorConfig::default())
        .await
        .expect("core");
    let h = start_with(core, None).await;
    let mut c = h.worker_client().await;
    let w = register(&mut c).await;
    let l = lease(&mut c, w, 5).await;
    let results: Vec<_> = l.jobs.iter().map(|j| result_for(j, 0.0)).collect();
    c.complete(proto::CompleteRequest {
        worker_id: w,
        results,
    })
    .await
    .expect("complete");
    // All settled but the enumeration is not known to be complete: running.
    assert_eq!(
        lease(&mut c, w, 5).await.run_state,
        proto::RunState::Running as i32
    );
    // The enumerator marks it on the store, not the coordinator.
    h.core
        .store()
        .set_enumeration_complete()
        .await
        .expect("flag");
    assert_eq!(
        lease(&mut c, w, 5).await.run_state,
        proto::RunState::Finished as i32
    );
    h.stop().await;
}

#[tokio::test]
async fn health_answers_without_the_token_and_reflection_does_not() {
    let core = Coordinator::new(prepare(1).await, CoordinatorConfig::default())
        .await
        .expect("core");
    let h = start_with(core, Some("s3cret")).await;
    let channel = Channel::from_shared(h.url())
        .expect("url")
        .connect()
        .await
        .expect("connect");
    // Orchestrators' probes send no token.
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel.clone());
    let reply = health
        .check(tonic_health::pb::HealthCheckRequest {
            service: String::new(),
        })
        .await
        .expect("health without a token")
        .into_inner();
    assert_eq!(
        reply.status,
        tonic_health::pb::health_check_response::ServingStatus::Serving as i32
    );
    let mut control = ControlServiceClient::new(channel.clone());
    let err = control
        .status(proto::StatusRequest {})
        .await
        .expect_err("status needs the token");
    assert_eq!(err.code(), tonic::Code::Unauthenticated);
    h.stop().await;
}

/// The value of a line `name value` (or `name{labels} value`) of a
/// Prometheus text page.
fn prom(text: &str, series: &str) -> f64 {
    text.lines()
        .find_map(|l| l.strip_prefix(series).and_then(|r| r.strip_prefix(' ')))
        .unwrap_or_else(|| panic!("{series} missing from\n{text}"))
        .parse()
        .expect("a number")
}

#[tokio::test]
async fn the_metrics_page_agrees_with_the_database() {
    let h = start(5, CoordinatorConfig::default()).await;
    let mut c = h.worker_client().await;
    let w = register(&mut c).await;
    let l = lease(&mut c, w, 5).await;
    c.complete(proto::CompleteRequest {
        worker_id: w,
        results: l.jobs[..3].iter().map(|j| result_for(j, 1.0)).collect(),
    })
    .await
    .expect("complete");
    c.report_failure(proto::ReportFailureRequest {
        worker_id: w,
        job_id: l.jobs[3].job_id,
        lease_id: l.jobs[3].lease_id.clone(),
        error: "boom".into(),
    })
    .await
    .expect("failure report");
    let text = h.core.prometheus().await.expect("metrics");
    let counts = h.counts().await;
    assert_eq!(
        prom(&text, "seeker_jobs{state=\"done\"}"),
        counts.done as f64
    );
    assert_eq!(
        prom(&text, "seeker_jobs{state=\"pending\"}"),
        counts.pending as f64
    );
    assert_eq!(
        prom(&text, "seeker_jobs{state=\"leased\"}"),
        counts.leased as f64
    );
    assert_eq!((counts.done, counts.pending, counts.leased), (3, 1, 1));
    assert_eq!(prom(&text, "seeker_completions_total"), 3.0);
    // The failed attempt went back to the queue: one retry, no expiry yet.
    assert_eq!(prom(&text, "seeker_retries_total"), 1.0);
    assert_eq!(prom(&text, "seeker_lease_expiries_total"), 0.0);
    assert_eq!(prom(&text, "seeker_connected_workers"), 1.0);
    assert_eq!(
        prom(&text, "seeker_archive_size"),
        h.core.store().survivor_count().await.expect("count") as f64
    );
    h.stop().await;
}

/// Heartbeats are bounded in how many lease ids they name and how long
/// each is, so one call cannot cost thousands of statements; the refusal
/// changes nothing.
#[tokio::test]
async fn heartbeat_lease_ids_are_bounded_in_count_and_length() {
    let h = start(3, CoordinatorConfig::default()).await;
    let mut c = h.worker_client().await;
    let w = register(&mut c).await;
    let l = lease(&mut c, w, 1).await;
    let before = h.counts().await;
    let beat = |lease_ids: Vec<String>| proto::HeartbeatRequest {
        worker_id: w,
        lease_ids,
    };
    let many = vec![l.jobs[0].lease_id.clone(); seeker_coordinator::MAX_HEARTBEAT_LEASES + 1];
    let err = c.heartbeat(beat(many)).await.expect_err("too many");
    assert_eq!(err.code(), Code::InvalidArgument);
    assert!(
        err.message().contains("at most 1024 leases"),
        "{}",
        err.message()
    );
    let err = c
        .heartbeat(beat(vec!["x".repeat(1_000_000)]))
        .await
        .expect_err("too long");
    assert_eq!(err.code(), Code::InvalidArgument);
    assert_eq!(
        err.message(),
        "a heartbeat names a lease id of 1000000 bytes; lease ids are at most 64"
    );
    // The bound leaves a worker's real heartbeat alone.
    let ok = c
        .heartbeat(beat(vec![l.jobs[0].lease_id.clone()]))
        .await
        .expect("heartbeat")
        .into_inner();
    assert!(ok.lost_lease_ids.is_empty());
    assert_eq!(h.counts().await, before);
    h.stop().await;
}

/// A 5 MB metric name is refused without being echoed back: the status is
/// a short message, not megabytes.
#[tokio::test]
async fn a_huge_metric_name_is_refused_with_a_short_message() {
    let h = start(3, CoordinatorConfig::default()).await;
    let mut c = h.worker_client().await;
    let w = register(&mut c).await;
    let l = lease(&mut c, w, 1).await;
    let mut r = result_for(&l.jobs[0], 1.0);
    r.metrics.remove("bench_len");
    r.metrics.insert("m".repeat(5_000_000), 1.0);
    let err = c
        .complete(proto::CompleteRequest {
            worker_id: w,
            results: vec![r],
        })
        .await
        .expect_err("refused");
    assert_eq!(err.code(), Code::InvalidArgument);
    assert!(
        err.message().len() <= seeker_coordinator::error::MAX_STATUS_MESSAGE_BYTES,
        "{} bytes",
        err.message().len()
    );
    assert!(
        err.message().contains("metric name of 5000000 bytes"),
        "{}",
        err.message()
    );
    assert!(
        err.message().contains("more bytes cut"),
        "{}",
        err.message()
    );
    // A long lease id in a completion or failure report is refused alike.
    let mut r = result_for(&l.jobs[0], 1.0);
    r.lease_id = "l".repeat(65);
    let err = c
        .complete(proto::CompleteRequest {
            worker_id: w,
            results: vec![r],
        })
        .await
        .expect_err("refused");
    assert_eq!(err.code(), Code::InvalidArgument);
    assert!(
        err.message().contains("lease id of 65 bytes"),
        "{}",
        err.message()
    );
    let err = c
        .report_failure(proto::ReportFailureRequest {
            worker_id: w,
            job_id: l.jobs[0].job_id,
            lease_id: "l".repeat(65),
            error: "e".into(),
        })
        .await
        .expect_err("refused");
    assert_eq!(err.code(), Code::InvalidArgument);
    assert_eq!(
        h.counts().await,
        Counts {
            pending: 2,
            leased: 1,
            ..Counts::default()
        }
    );
    h.stop().await;
}

/// Ids past what the database stores are the caller's mistake:
/// INVALID_ARGUMENT, never INTERNAL or "unknown worker".
#[tokio::test]
async fn out_of_range_ids_are_invalid_argument() {
    let h = start(3, CoordinatorConfig::default()).await;
    let mut c = h.worker_client().await;
    let w = register(&mut c).await;
    let l = lease(&mut c, w, 1).await;
    let err = c
        .lease(proto::LeaseRequest {
            worker_id: u64::MAX,
            max_jobs: 1,
        })
        .await
        .expect_err("refused");
    assert_eq!(err.code(), Code::InvalidArgument, "{}", err.message());
    assert!(
        err.message()
            .contains("worker id 18446744073709551615 is out of range")
    );
    let mut r = result_for(&l.jobs[0], 1.0);
    r.job_id = u64::MAX;
    let err = c
        .complete(proto::CompleteRequest {
            worker_id: w,
            results: vec![r],
        })
        .await
        .expect_err("refused");
    assert_eq!(err.code(), Code::InvalidArgument, "{}", err.message());
    assert!(
        err.message()
            .contains("job id 18446744073709551615 is out of range")
    );
    let err = c
        .report_failure(proto::ReportFailureRequest {
            worker_id: w,
            job_id: u64::MAX,
            lease_id: l.jobs[0].lease_id.clone(),
            error: "e".into(),
        })
        .await
        .expect_err("refused");
    assert_eq!(err.code(), Code::InvalidArgument, "{}", err.message());
    // The control service's paging reaches the store, whose range error
    // takes the same code through the one mapping.
    let err = h
        .control_client()
        .await
        .results(proto::ResultsRequest {
            has_after: true,
            after_job_id: u64::MAX,
            limit: 10,
        })
        .await
        .expect_err("refused");
    assert_eq!(err.code(), Code::InvalidArgument, "{}", err.message());
    assert!(err.message().contains("out of range"), "{}", err.message());
    h.stop().await;
}

/// Complete and ReportFailure check that the caller holds the lease, as
/// heartbeat does: another worker quoting the lease id changes nothing.
#[tokio::test]
async fn only_the_lease_holder_completes_or_fails_a_job() {
    let h = start(3, CoordinatorConfig::default()).await;
    let mut c = h.worker_client().await;
    let holder = register(&mut c).await;
    let intruder = register(&mut c).await;
    let l = lease(&mut c, holder, 1).await;
    let before = h.counts().await;
    let err = c
        .complete(proto::CompleteRequest {
            worker_id: intruder,
            results: vec![result_for(&l.jobs[0], 1.0)],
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
            job_id: l.jobs[0].job_id,
            lease_id: l.jobs[0].lease_id.clone(),
            error: "e".into(),
        })
        .await
        .expect_err("refused");
    assert_eq!(err.code(), Code::FailedPrecondition);
    assert!(
        err.message().contains("leased to another worker"),
        "{}",
        err.message()
    );
    assert_eq!(h.counts().await, before);
    let ok = c
        .complete(proto::CompleteRequest {
            worker_id: holder,
            results: vec![result_for(&l.jobs[0], 1.0)],
        })
        .await
        .expect("the holder completes")
        .into_inner();
    assert_eq!(ok.accepted, 1);
    h.stop().await;
}

fn idle_config(idle: Duration) -> CoordinatorConfig {
    CoordinatorConfig {
        idle_timeout: idle,
        ..CoordinatorConfig::default()
    }
}

/// A TCP connection that never sends a byte is closed once the idle
/// timeout has passed, before any token check could see it.
#[tokio::test]
async fn a_silent_connection_is_closed_after_the_idle_timeout() {
    use tokio::io::AsyncReadExt;
    let idle = Duration::from_millis(500);
    let h = start(1, idle_config(idle)).await;
    let started = std::time::Instant::now();
    let mut raw = tokio::net::TcpStream::connect(h.addr)
        .await
        .expect("connect");
    // The server may send its HTTP/2 settings; read until it closes.
    let closed = tokio::time::timeout(Duration::from_secs(10), async {
        let mut buf = [0u8; 256];
        loop {
            match raw.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(_) => {}
            }
        }
    })
    .await;
    assert!(
        closed.is_ok(),
        "a silent connection is still open after 10 s"
    );
    let after = started.elapsed();
    assert!(
        after >= Duration::from_millis(400),
        "closed after {after:?}, before the timeout"
    );
    h.stop().await;
}

/// A client that only receives (a progress stream slower than the idle
/// timeout) stays connected: the server's pings give it something to send.
#[tokio::test]
async fn a_quiet_progress_stream_outlives_the_idle_timeout() {
    let h = start(1, idle_config(Duration::from_millis(600))).await;
    let mut ctl = h.control_client().await;
    let mut stream = ctl
        .watch_progress(proto::WatchProgressRequest { interval_ms: 1500 })
        .await
        .expect("watch")
        .into_inner();
    for k in 0..3 {
        let status = tokio::time::timeout(Duration::from_secs(10), stream.message())
            .await
            .expect("in time")
            .unwrap_or_else(|e| panic!("update {k}: {e}"));
        assert!(status.is_some(), "the stream ended at update {k}");
    }
    // The server drains open streams before it stops.
    drop(stream);
    drop(ctl);
    h.stop().await;
}

/// A worker of another evaluator than the run's is refused before it holds
/// an id (issue #27): a bench worker at a real run, a build of other model
/// code, an older build that does not say; each refusal is in `Status`,
/// and a worker of the run's own evaluator works on, through the client.
#[tokio::test]
async fn only_the_runs_own_evaluator_registers_and_each_refusal_is_in_status() {
    use seeker_model::job::{Identity, bench_identity, simulator_identity};
    let core = Coordinator::new(prepare(3).await, fast_config())
        .await
        .expect("coordinator")
        .with_evaluator(bench_identity());
    let h = start_with(core, None).await;
    let mut c = h.worker_client().await;
    let attempt = |name: &str, evaluator: Option<Identity>| proto::RegisterRequest {
        name: name.into(),
        threads: 1,
        evaluator,
        local_key: String::new(),
    };
    let other_build = Identity {
        model: "seeker-model 0.1.0 with sim-core fnv1a64:0000000000000000".into(),
        ..bench_identity()
    };
    let cases = [
        ("old", None, "does not say what it evaluates with"),
        (
            "sim",
            Some(simulator_identity()),
            "this run admits only bench workers",
        ),
        ("other", Some(other_build), "fnv1a64:0000000000000000"),
    ];
    for (name, evaluator, says) in cases {
        let e = c.register(attempt(name, evaluator)).await.unwrap_err();
        assert_eq!(e.code(), Code::FailedPrecondition, "{name}: {e:?}");
        assert!(e.message().contains(says), "{name}: {}", e.message());
    }
    // None of them was written as a worker.
    let status = h.status().await;
    assert!(status.workers.is_empty(), "{:?}", status.workers);
    let mut refused: Vec<(&str, u64)> = status
        .refused_workers
        .iter()
        .map(|r| (r.name.as_str(), r.times))
        .collect();
    refused.sort_unstable();
    assert_eq!(refused, [("old", 1), ("other", 1), ("sim", 1)]);

    // The real evaluator's worker client is refused for good, not retried.
    let mut opts = WorkerOptions::new(h.url(), 1);
    opts.max_outage = Duration::from_secs(5);
    let err = run_worker(opts.clone(), Arc::new(RealNamed), std::future::pending())
        .await
        .unwrap_err();
    assert!(
        matches!(&err, WorkerError::OtherEvaluator(m) if m.contains("--bench-eval")),
        "{err}"
    );
    // The bench worker the run asked for settles every job.
    let summary = run_worker(opts, Arc::new(BenchEval), std::future::pending())
        .await
        .expect("bench worker");
    assert_eq!(summary.accepted, 3);
    assert_eq!(h.counts().await.done, 3);
    h.stop().await;
}

/// The benchmark evaluator under the simulator's name: what a worker of
/// the real evaluator declares.
struct RealNamed;

impl Evaluate for RealNamed {
    fn identity(&self) -> seeker_model::job::Identity {
        seeker_model::job::simulator_identity()
    }

    fn evaluate(&self, job: &JobSpec) -> Result<Metrics, String> {
        BenchEval.evaluate(job)
    }
}

/// Only a worker that presents the serving coordinator's own key is taken
/// for its local worker; when that process is gone, the next coordinator of
/// the run puts back what its local workers held, uncharged, and leaves a
/// remote worker's leases (one that sent a wrong key among them) alone.
#[tokio::test]
async fn the_next_seeker_releases_what_the_dead_ones_local_workers_held() {
    let store = prepare(8).await;
    let first = Coordinator::new(store.clone(), fast_config())
        .await
        .expect("coordinator");
    let key = first.local_key().to_string();
    let (local, _, _) = first
        .register("local", 1, None, &key)
        .await
        .expect("register");
    let (forger, _, _) = first
        .register("remote", 1, None, "not-the-key")
        .await
        .expect("register");
    for w in [local, forger] {
        assert_eq!(first.lease(w, 3).await.expect("lease").jobs.len(), 3);
    }
    // Its own start found nothing of its own to release.
    assert_eq!(first.release_dead_local_leases().await.expect("release"), 0);
    drop(first);

    let next = Coordinator::new(store.clone(), fast_config())
        .await
        .expect("coordinator");
    assert_ne!(next.local_key(), key);
    assert_eq!(next.release_dead_local_leases().await.expect("release"), 3);
    let c = store.counts().await.expect("counts");
    assert_eq!((c.pending, c.leased), (5, 3));
    assert!(
        store.failed_jobs().await.expect("failed").is_empty(),
        "nothing failed"
    );
}

/// A worker that heartbeats in a tight loop is held to its budget (a burst
/// of five, then one every tenth of the lease lifetime) before the
/// database is asked; its leases stay current, another worker's budget is
/// its own, and a heartbeat on an honest schedule always goes through.
#[tokio::test]
async fn a_heartbeat_names_no_more_leases_than_its_worker_holds() {
    let h = start(4, fast_config()).await;
    let mut c = h.worker_client().await;
    let w = register(&mut c).await;
    let held = lease(&mut c, w, 2).await;
    let real = held.jobs[0].lease_id.clone();
    let fake = |n: usize| (0..n).map(|i| format!("fake-{i}")).collect::<Vec<_>>();
    // A few lost ones beside the real lease: answered, the fakes lost.
    let mut ids = fake(16);
    ids.push(real.clone());
    let reply = c
        .heartbeat(proto::HeartbeatRequest {
            worker_id: w,
            lease_ids: ids,
        })
        .await
        .expect("within the allowance")
        .into_inner();
    assert_eq!(reply.lost_lease_ids, fake(16));
    // Past the lease it holds and the allowance: refused, nothing extended.
    let mut ids = fake(17);
    ids.push(real);
    let e = c
        .heartbeat(proto::HeartbeatRequest {
            worker_id: w,
            lease_ids: ids,
        })
        .await
        .expect_err("past the allowance");
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    assert!(
        e.message().contains(&format!(
            "a heartbeat of worker {w} names 18 leases, and it holds 1"
        )),
        "{}",
        e.message()
    );
    h.stop().await;
}

#[tokio::test]
async fn heartbeats_past_the_budget_are_refused_without_touching_the_leases() {
    let config = CoordinatorConfig {
        lease_ttl: Duration::from_secs(2),
        ..fast_config()
    };
    let h = start(4, config).await;
    let mut c = h.worker_client().await;
    let flooder = register(&mut c).await;
    let honest = register(&mut c).await;
    let held = lease(&mut c, flooder, 2).await;
    let ids: Vec<String> = held.jobs.iter().map(|j| j.lease_id.clone()).collect();
    let beat = |worker_id: u64, lease_ids: Vec<String>| proto::HeartbeatRequest {
        worker_id,
        lease_ids,
    };
    // A client looping on its answers for one second.
    let (mut admitted, mut refused) = (0u32, 0u32);
    let flood_started = std::time::Instant::now();
    while flood_started.elapsed() < Duration::from_secs(1) {
        match c.heartbeat(beat(flooder, ids.clone())).await {
            Ok(r) => {
                assert!(r.into_inner().lost_lease_ids.is_empty());
                admitted += 1;
            }
            Err(e) => {
                assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
                assert!(
                    e.message().contains(
                        "more often than once every 0.2 s (with a burst of 5); this one was held"
                    ),
                    "{}",
                    e.message()
                );
                refused += 1;
            }
        }
    }
    let took = flood_started.elapsed().as_secs_f64();
    // The burst, then one each 0.2 s, and no sooner (a slow machine only
    // makes fewer calls).
    assert!(
        admitted >= 5 && f64::from(admitted) <= 5.0 + (took / 0.2).ceil(),
        "{admitted} admitted in {took} s"
    );
    assert!(
        f64::from(admitted - 5) <= 1.0 + took / 0.2,
        "{admitted} admitted in {took} s"
    );
    // Each refusal is held until the next would be admitted, so the loop
    // made a few calls, not hundreds: at most about two per interval.
    assert!(refused > 0, "nothing refused in {took} s");
    assert!(
        admitted + refused <= 5 + 2 * ((took / 0.2).ceil() as u32) + 2,
        "{admitted} admitted and {refused} refused in {took} s"
    );
    // The other worker is not held to the flooder's budget.
    c.heartbeat(beat(honest, Vec::new()))
        .await
        .expect("another worker's heartbeat");
    // The flooder's leases are as they were, and on an honest schedule (a
    // third of the lease lifetime) its heartbeats go through again.
    assert_eq!(h.counts().await.leased, 2);
    for _ in 0..3 {
        tokio::time::sleep(Duration::from_millis(700)).await;
        let r = c
            .heartbeat(beat(flooder, ids.clone()))
            .await
            .expect("a heartbeat on schedule");
        assert!(r.into_inner().lost_lease_ids.is_empty());
    }
    h.stop().await;
}
