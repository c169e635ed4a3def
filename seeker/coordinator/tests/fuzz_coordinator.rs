//! Fuzzing of the coordinator's request handling, bounded in time so that
//! it runs in the normal `cargo test`: every RPC of the worker and control
//! services with arbitrary ids, lease ids, empty and huge strings, NaN and
//! infinite metric values, repeated fields past their bounds and right or
//! wrong tokens (layer a, typed requests through tonic), and arbitrary,
//! truncated and lying gRPC frames posted over HTTP/2 to the real port
//! (layer b, raw bytes). Each call has a timeout; the server must answer it
//! with a clear status (never INTERNAL for a typed request, never a message
//! past the length bound), stay up (a normal call succeeds afterwards) and
//! leave the job table consistent: every job once, one result per finished
//! job, and no lease left past its expiry.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};
use seeker_coordinator::error::MAX_STATUS_MESSAGE_BYTES;
use seeker_coordinator::{Coordinator, CoordinatorConfig, serve};
use seeker_model::job::{Design, DesignValue};
use seeker_model::spec::BENCH_METRICS;
use seeker_proto as proto;
use seeker_proto::control_service_client::ControlServiceClient;
use seeker_proto::worker_service_client::WorkerServiceClient;
use seeker_store::{RunMeta, SqliteStore, Store};
use tokio::net::TcpListener;
use tonic::transport::Channel;
use tonic::{Code, Request};

/// The jobs of the fuzzed run.
const JOBS: u64 = 400;

/// The token the fuzzed seeker requires.
const TOKEN: &str = "fuzz-token-7f3a";

/// How long any one call may take before the harness calls it a hang: far
/// past the few milliseconds a call takes, short enough to end the test.
const CALL_TIMEOUT: Duration = Duration::from_secs(10);

/// The longest status message accepted: the seeker's bound plus the marker
/// `clip` appends.
const MAX_MESSAGE: usize = MAX_STATUS_MESSAGE_BYTES + 64;

/// A lease time to live short enough that the harness can wait it out.
const LEASE_TTL: Duration = Duration::from_millis(400);

struct Server {
    addr: SocketAddr,
    core: Arc<Coordinator<SqliteStore>>,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<()>,
}

impl Server {
    async fn start() -> Self {
        let store = SqliteStore::open_in_memory().await.expect("store");
        let meta = RunMeta {
            space_digest: "fuzz".into(),
            spec: "{\"base\":\"fuzz\"}".into(),
            tests: vec!["grade_60pct".into()],
            metric_names: BENCH_METRICS.iter().map(|s| s.to_string()).collect(),
        };
        store.init_run(&meta, 0).await.expect("init run");
        store
            .insert_jobs((0..JOBS).map(|i| {
                let mut d = Design::new();
                d.insert("x".into(), DesignValue::Number(i as f64));
                (i, d)
            }))
            .await
            .expect("insert");
        store.set_enumeration_complete().await.expect("flag");
        let config = CoordinatorConfig {
            lease_ttl: LEASE_TTL,
            sweep_interval: Duration::from_millis(50),
            max_attempts: 3,
            max_lease_batch: 64,
            retry_after: Duration::from_millis(50),
            ..CoordinatorConfig::default()
        };
        let core = Arc::new(Coordinator::new(store, config).await.expect("coordinator"));
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let addr = listener.local_addr().expect("addr");
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn({
            let core = Arc::clone(&core);
            async move {
                serve(listener, core, Some(TOKEN.into()), async {
                    let _ = rx.await;
                })
                .await
                .expect("serve");
            }
        });
        Self {
            addr,
            core,
            stop: Some(tx),
            task,
        }
    }

    fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    async fn stop(mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        self.task.await.expect("server task");
    }
}

/// An id: an arbitrary number, or one the run has handed out (a worker or
/// a leased job), picked by index from what the harness has seen.
#[derive(Debug, Clone)]
enum Id {
    Raw(u64),
    Known(usize),
}

/// A string: arbitrary, empty, huge (of this many bytes), or a lease id the
/// run has handed out.
#[derive(Debug, Clone)]
enum Text {
    Raw(String),
    Huge(usize),
    Known(usize),
}

/// A metric name: one of the run's, arbitrary or huge.
#[derive(Debug, Clone)]
enum Name {
    Run(usize),
    Raw(String),
    Huge(usize),
}

/// The authorization a call carries.
#[derive(Debug, Clone)]
enum Auth {
    Good,
    Missing,
    Wrong(&'static str),
}

#[derive(Debug, Clone)]
struct FuzzResult {
    /// Some(i): the job and lease of the i-th lease the harness holds,
    /// else `job` and `lease`.
    held: Option<usize>,
    job: Id,
    lease: Text,
    metrics: Vec<(Name, f64)>,
}

#[derive(Debug, Clone)]
enum Call {
    Register {
        name: Text,
        threads: u32,
    },
    Lease {
        worker: Id,
        max_jobs: u32,
    },
    Heartbeat {
        worker: Id,
        leases: Vec<Text>,
        repeat: usize,
    },
    Complete {
        worker: Id,
        /// Send as the worker holding the first held result's lease.
        as_holder: bool,
        results: Vec<FuzzResult>,
        repeat: usize,
    },
    /// A well-formed result for a held lease, sent by its holder, so that
    /// the fuzzed run also records results.
    GoodComplete {
        held: usize,
        values: (f64, f64),
    },
    ReportFailure {
        worker: Id,
        held: Option<usize>,
        job: Id,
        lease: Text,
        error: Text,
    },
    Status,
    Watch {
        interval_ms: u32,
    },
    Survivors {
        after: Option<u64>,
        limit: u32,
    },
    Results {
        after: Option<u64>,
        limit: u32,
    },
    Spec,
    Pause,
    Resume,
}

fn id() -> impl Strategy<Value = Id> {
    prop_oneof![
        3 => (0usize..64).prop_map(Id::Known),
        1 => any::<u64>().prop_map(Id::Raw),
        1 => prop_oneof![Just(0u64), Just(i64::MAX as u64), Just(i64::MAX as u64 + 1), Just(u64::MAX)]
            .prop_map(Id::Raw),
    ]
}

fn text() -> impl Strategy<Value = Text> {
    prop_oneof![
        3 => (0usize..64).prop_map(Text::Known),
        2 => ".{0,80}".prop_map(Text::Raw),
        1 => Just(Text::Raw(String::new())),
        1 => prop_oneof![Just(65usize), Just(4096), Just(1 << 20), Just(5 << 20)].prop_map(Text::Huge),
    ]
}

fn name() -> impl Strategy<Value = Name> {
    prop_oneof![
        6 => (0usize..BENCH_METRICS.len()).prop_map(Name::Run),
        2 => ".{0,40}".prop_map(Name::Raw),
        1 => prop_oneof![Just(257usize), Just(1 << 20)].prop_map(Name::Huge),
    ]
}

fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -1e6f64..1e6,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => any::<f64>(),
        1 => prop_oneof![Just(f64::MAX), Just(f64::MIN_POSITIVE), Just(-0.0)],
    ]
}

fn result() -> impl Strategy<Value = FuzzResult> {
    (
        prop::option::weighted(0.7, 0usize..64),
        id(),
        text(),
        prop::collection::vec((name(), value()), 0..5),
    )
        .prop_map(|(held, job, lease, metrics)| FuzzResult {
            held,
            job,
            lease,
            metrics,
        })
}

fn repeat() -> impl Strategy<Value = usize> {
    prop_oneof![8 => Just(1usize), 1 => Just(0usize), 1 => Just(1100usize), 1 => Just(10_001usize)]
}

fn call() -> impl Strategy<Value = Call> {
    prop_oneof![
        2 => (text(), prop_oneof![Just(0u32), 1u32..64, Just(65_537), Just(u32::MAX)])
            .prop_map(|(name, threads)| Call::Register { name, threads }),
        4 => (id(), prop_oneof![Just(0u32), 1u32..16, Just(u32::MAX)])
            .prop_map(|(worker, max_jobs)| Call::Lease { worker, max_jobs }),
        2 => (id(), prop::collection::vec(text(), 0..4), repeat())
            .prop_map(|(worker, leases, repeat)| Call::Heartbeat { worker, leases, repeat }),
        5 => (id(), any::<bool>(), prop::collection::vec(result(), 0..4), repeat())
            .prop_map(|(worker, as_holder, results, repeat)| Call::Complete { worker, as_holder, results, repeat }),
        3 => (0usize..64, (-1e6f64..1e6, -1e6f64..1e6))
            .prop_map(|(held, values)| Call::GoodComplete { held, values }),
        2 => (id(), prop::option::weighted(0.7, 0usize..64), id(), text(), text())
            .prop_map(|(worker, held, job, lease, error)| Call::ReportFailure { worker, held, job, lease, error }),
        1 => Just(Call::Status),
        1 => any::<u32>().prop_map(|interval_ms| Call::Watch { interval_ms: interval_ms % 300 }),
        1 => (prop::option::of(any::<u64>()), any::<u32>())
            .prop_map(|(after, limit)| Call::Survivors { after, limit }),
        1 => (prop::option::of(any::<u64>()), any::<u32>())
            .prop_map(|(after, limit)| Call::Results { after, limit }),
        1 => Just(Call::Spec),
        1 => Just(Call::Pause),
        2 => Just(Call::Resume),
    ]
}

fn auth() -> impl Strategy<Value = Auth> {
    prop_oneof![
        12 => Just(Auth::Good),
        1 => Just(Auth::Missing),
        1 => prop_oneof![
            Just("Bearer wrong"),
            Just("Bearer"),
            Just(""),
            Just("Basic Zm9vOmJhcg=="),
            Just("Bearer fuzz-token-7f3"),
        ]
        .prop_map(Auth::Wrong),
    ]
}

/// What the harness has learnt of the run: registered workers and leases
/// held, as (worker, job, lease id).
#[derive(Default)]
struct Seen {
    workers: Vec<u64>,
    leases: Vec<(u64, u64, String)>,
}

impl Seen {
    fn worker(&self, id: &Id) -> u64 {
        match id {
            Id::Raw(n) => *n,
            Id::Known(i) if self.workers.is_empty() => *i as u64,
            Id::Known(i) => self.workers[i % self.workers.len()],
        }
    }

    fn job(&self, id: &Id) -> u64 {
        match id {
            Id::Raw(n) => *n,
            Id::Known(i) if self.leases.is_empty() => *i as u64,
            Id::Known(i) => self.leases[i % self.leases.len()].1,
        }
    }

    fn held(&self, i: usize) -> Option<&(u64, u64, String)> {
        (!self.leases.is_empty()).then(|| &self.leases[i % self.leases.len()])
    }

    fn text(&self, t: &Text) -> String {
        match t {
            Text::Raw(s) => s.clone(),
            Text::Huge(n) => "L".repeat(*n),
            Text::Known(i) if self.leases.is_empty() => format!("no-lease-{i}"),
            Text::Known(i) => self.leases[i % self.leases.len()].2.clone(),
        }
    }

    fn remember_worker(&mut self, id: u64) {
        self.workers.push(id);
        if self.workers.len() > 32 {
            self.workers.remove(0);
        }
    }

    fn remember_leases(&mut self, worker: u64, jobs: &[proto::Job]) {
        for j in jobs {
            self.leases.push((worker, j.job_id, j.lease_id.clone()));
        }
        let over = self.leases.len().saturating_sub(128);
        self.leases.drain(..over);
    }
}

fn metric_name(n: &Name) -> String {
    match n {
        Name::Run(i) => BENCH_METRICS[i % BENCH_METRICS.len()].to_string(),
        Name::Raw(s) => s.clone(),
        Name::Huge(n) => "m".repeat(*n),
    }
}

fn request<T>(message: T, auth: &Auth) -> Request<T> {
    let mut request = Request::new(message);
    let value = match auth {
        Auth::Good => Some(format!("Bearer {TOKEN}")),
        Auth::Missing => None,
        Auth::Wrong(v) => Some((*v).to_string()),
    };
    if let Some(v) = value {
        request
            .metadata_mut()
            .insert("authorization", v.parse().expect("ascii metadata"));
    }
    request
}

/// What a refused typed call may be answered with: the caller's mistake or
/// the run's state, never a fault of the seeker.
const CLEAR_CODES: [Code; 7] = [
    Code::InvalidArgument,
    Code::OutOfRange,
    Code::NotFound,
    Code::FailedPrecondition,
    Code::PermissionDenied,
    Code::Unauthenticated,
    Code::ResourceExhausted,
];

/// How the typed calls were answered: `what ok` or `what CODE`, counted.
static TALLY: std::sync::Mutex<std::collections::BTreeMap<String, u32>> =
    std::sync::Mutex::new(std::collections::BTreeMap::new());

fn tally(key: String) {
    *TALLY
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .entry(key)
        .or_default() += 1;
}

/// Checks how a call ended: in time, and if refused, with a clear code, a
/// bounded message, and UNAUTHENTICATED exactly when the token is wrong.
fn judge<T>(
    what: &str,
    auth: &Auth,
    outcome: Result<Result<T, tonic::Status>, tokio::time::error::Elapsed>,
) -> Result<Option<T>, TestCaseError> {
    let Ok(outcome) = outcome else {
        return Err(TestCaseError::fail(format!(
            "{what} did not answer within {CALL_TIMEOUT:?}"
        )));
    };
    match outcome {
        Ok(reply) => {
            tally(format!("{what} ok"));
            prop_assert!(
                matches!(auth, Auth::Good),
                "{what} succeeded without the token ({auth:?})"
            );
            Ok(Some(reply))
        }
        Err(status) => {
            tally(format!("{what} {:?}", status.code()));
            prop_assert!(
                CLEAR_CODES.contains(&status.code()),
                "{what} was answered {:?}: {}",
                status.code(),
                status.message()
            );
            prop_assert!(
                status.message().len() <= MAX_MESSAGE,
                "{what}: a status message of {} bytes",
                status.message().len()
            );
            prop_assert_eq!(
                status.code() == Code::Unauthenticated,
                !matches!(auth, Auth::Good),
                "{} with {:?} was answered {:?}: {}",
                what,
                auth,
                status.code(),
                status.message()
            );
            Ok(None)
        }
    }
}

/// `f` within the call timeout.
fn t<F: std::future::Future>(f: F) -> tokio::time::Timeout<F> {
    tokio::time::timeout(CALL_TIMEOUT, f)
}

/// The most bytes a repeated field is grown to: past the 16 MiB message
/// limit, so that the limit is tried, and no further, so that the harness
/// does not run out of memory.
const MAX_REPEATED_BYTES: usize = 24 << 20;

/// `items` one after another `n` times, or as many times as fit in
/// [`MAX_REPEATED_BYTES`] (of `size` bytes each) if that is fewer.
fn repeated<T: Clone>(items: &[T], n: usize, size: impl Fn(&T) -> usize) -> Vec<T> {
    let once: usize = items.iter().map(size).sum::<usize>().max(1);
    let n = n.min(MAX_REPEATED_BYTES / once).max(n.min(1));
    items
        .iter()
        .cloned()
        .cycle()
        .take(items.len() * n)
        .collect()
}

/// Sends one fuzzed call and checks its answer.
async fn send(
    call: &Call,
    auth: &Auth,
    seen: &mut Seen,
    worker: &mut WorkerServiceClient<Channel>,
    control: &mut ControlServiceClient<Channel>,
) -> Result<(), TestCaseError> {
    match call {
        Call::Register { name, threads } => {
            let m = proto::RegisterRequest {
                name: seen.text(name),
                threads: *threads,
                evaluator: None,
                local_key: String::new(),
            };
            let reply = judge("register", auth, t(worker.register(request(m, auth))).await)?;
            if let Some(r) = reply {
                let r = r.into_inner();
                prop_assert!((1..=64).contains(threads));
                prop_assert_eq!(r.lease_ttl_ms, LEASE_TTL.as_millis() as u32);
                seen.remember_worker(r.worker_id);
            }
        }
        Call::Lease {
            worker: w,
            max_jobs,
        } => {
            let worker_id = seen.worker(w);
            let m = proto::LeaseRequest {
                worker_id,
                max_jobs: *max_jobs,
            };
            if let Some(r) = judge("lease", auth, t(worker.lease(request(m, auth))).await)? {
                let r = r.into_inner();
                prop_assert!(r.jobs.len() as u64 <= u64::from((*max_jobs).min(64)));
                prop_assert!(
                    r.jobs
                        .iter()
                        .all(|j| j.job_id < JOBS && !j.lease_id.is_empty())
                );
                seen.remember_leases(worker_id, &r.jobs);
            }
        }
        Call::Heartbeat {
            worker: w,
            leases,
            repeat,
        } => {
            let lease_ids: Vec<String> = leases.iter().map(|l| seen.text(l)).collect();
            let lease_ids = repeated(&lease_ids, *repeat, |l| l.len() + 2);
            let m = proto::HeartbeatRequest {
                worker_id: seen.worker(w),
                lease_ids: lease_ids.clone(),
            };
            if let Some(r) = judge(
                "heartbeat",
                auth,
                t(worker.heartbeat(request(m, auth))).await,
            )? {
                let r = r.into_inner();
                prop_assert!(r.lost_lease_ids.iter().all(|l| lease_ids.contains(l)));
            }
        }
        Call::Complete {
            worker: w,
            as_holder,
            results,
            repeat,
        } => {
            let mut worker_id = seen.worker(w);
            let mut wire = Vec::new();
            for r in results {
                let (job_id, lease_id) = match r.held.and_then(|i| seen.held(i)) {
                    Some((holder, job, lease)) => {
                        if *as_holder && wire.is_empty() {
                            worker_id = *holder;
                        }
                        (*job, lease.clone())
                    }
                    None => (seen.job(&r.job), seen.text(&r.lease)),
                };
                wire.push(proto::JobResult {
                    job_id,
                    lease_id,
                    metrics: r
                        .metrics
                        .iter()
                        .map(|(n, v)| (metric_name(n), *v))
                        .collect(),
                });
            }
            let results = repeated(&wire, *repeat, |r| prost::Message::encoded_len(r) + 3);
            let sent = results.len();
            let m = proto::CompleteRequest { worker_id, results };
            if let Some(r) = judge("complete", auth, t(worker.complete(request(m, auth))).await)? {
                let r = r.into_inner();
                prop_assert!(r.accepted >= 1, "a successful completion accepts a result");
                prop_assert_eq!(r.accepted as usize + r.refused.len(), sent);
                prop_assert!(r.refused.iter().all(|f| f.reason.len() <= MAX_MESSAGE));
            }
        }
        Call::GoodComplete { held, values } => {
            let Some((holder, job_id, lease_id)) = seen.held(*held).cloned() else {
                return Ok(());
            };
            let m = proto::CompleteRequest {
                worker_id: holder,
                results: vec![proto::JobResult {
                    job_id,
                    lease_id,
                    metrics: [
                        (BENCH_METRICS[0].to_string(), values.0),
                        (BENCH_METRICS[1].to_string(), values.1),
                    ]
                    .into_iter()
                    .collect(),
                }],
            };
            if let Some(r) = judge(
                "good complete",
                auth,
                t(worker.complete(request(m, auth))).await,
            )? {
                prop_assert_eq!(r.into_inner().accepted, 1);
            }
        }
        Call::ReportFailure {
            worker: w,
            held,
            job,
            lease,
            error,
        } => {
            let (worker_id, job_id, lease_id) = match held.and_then(|i| seen.held(i)) {
                Some((holder, job, lease)) => (*holder, *job, lease.clone()),
                None => (seen.worker(w), seen.job(job), seen.text(lease)),
            };
            let m = proto::ReportFailureRequest {
                worker_id,
                job_id,
                lease_id,
                error: seen.text(error),
            };
            judge(
                "report_failure",
                auth,
                t(worker.report_failure(request(m, auth))).await,
            )?;
        }
        Call::Status => {
            if let Some(r) = judge(
                "status",
                auth,
                t(control.status(request(proto::StatusRequest {}, auth))).await,
            )? {
                let c = r.into_inner().counts.expect("counts");
                prop_assert_eq!(c.pending + c.leased + c.done + c.failed + c.rejected, JOBS);
            }
        }
        Call::Watch { interval_ms } => {
            let m = proto::WatchProgressRequest {
                interval_ms: *interval_ms,
            };
            if let Some(r) = judge(
                "watch_progress",
                auth,
                t(control.watch_progress(request(m, auth))).await,
            )? {
                let mut stream = r.into_inner();
                let first = tokio::time::timeout(CALL_TIMEOUT, stream.message()).await;
                let first = judge("the first progress update", auth, first)?;
                prop_assert!(
                    first.flatten().is_some(),
                    "a progress stream sends an update"
                );
            }
        }
        Call::Survivors { after, limit } => {
            let m = proto::SurvivorsRequest {
                after_job_id: after.unwrap_or(0),
                has_after: after.is_some(),
                limit: *limit,
            };
            judge(
                "survivors",
                auth,
                t(control.survivors(request(m, auth))).await,
            )?;
        }
        Call::Results { after, limit } => {
            let m = proto::ResultsRequest {
                after_job_id: after.unwrap_or(0),
                has_after: after.is_some(),
                limit: *limit,
            };
            if let Some(r) = judge("results", auth, t(control.results(request(m, auth))).await)? {
                let r = r.into_inner();
                prop_assert!(r.results.len() <= 1000);
                prop_assert!(r.results.windows(2).all(|w| w[0].job_id < w[1].job_id));
                if let Some(a) = after {
                    prop_assert!(r.results.iter().all(|x| x.job_id > *a));
                }
            }
        }
        Call::Spec => {
            if let Some(r) = judge(
                "spec",
                auth,
                t(control.spec(request(proto::SpecRequest {}, auth))).await,
            )? {
                prop_assert_eq!(r.into_inner().run_spec, "{\"base\":\"fuzz\"}");
            }
        }
        Call::Pause => {
            judge(
                "pause",
                auth,
                t(control.pause(request(proto::PauseRequest {}, auth))).await,
            )?;
        }
        Call::Resume => {
            judge(
                "resume",
                auth,
                t(control.resume(request(proto::ResumeRequest {}, auth))).await,
            )?;
        }
    }
    Ok(())
}

/// Checks the job table after a harness: every job once, one stored result
/// per done or rejected job and none for another, and, once a lease
/// lifetime and a few sweeps have passed with nobody heartbeating, no lease
/// left.
async fn check_table(server: &Server) {
    tokio::time::sleep(LEASE_TTL + Duration::from_millis(400)).await;
    let store = server.core.store();
    let counts = store.counts().await.expect("counts");
    assert_eq!(
        counts.pending + counts.leased + counts.done + counts.failed + counts.rejected,
        JOBS,
        "{counts:?}"
    );
    assert_eq!(counts.leased, 0, "a lease outlived its expiry: {counts:?}");
    let mut ids = Vec::new();
    let mut after = None;
    loop {
        let page = store.results_page(after, 500).await.expect("results");
        let Some(last) = page.last() else { break };
        after = Some(last.job_id);
        ids.extend(page.iter().map(|r| r.job_id));
    }
    let mut unique = ids.clone();
    unique.dedup();
    assert_eq!(unique.len(), ids.len(), "a job was recorded twice");
    assert!(ids.windows(2).all(|w| w[0] < w[1]));
    assert_eq!(
        ids.len() as u64,
        counts.done + counts.rejected,
        "{counts:?}"
    );
}

/// A normal call answers: the server is up and serving after the harness.
async fn assert_serving(server: &Server) {
    let mut control = ControlServiceClient::connect(server.url())
        .await
        .expect("connect after the harness");
    let status = tokio::time::timeout(
        CALL_TIMEOUT,
        control.status(request(proto::StatusRequest {}, &Auth::Good)),
    )
    .await
    .expect("status answers in time after the harness")
    .expect("status succeeds after the harness")
    .into_inner();
    let c = status.counts.expect("counts");
    assert_eq!(c.pending + c.leased + c.done + c.failed + c.rejected, JOBS);
}

/// How many fuzzed calls a run sends: `SEEKER_FUZZ_CASES` or 300, a few
/// seconds on a loaded machine.
fn cases(default: u32) -> u32 {
    std::env::var("SEEKER_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

#[test]
fn typed_requests_get_a_clear_answer_and_leave_the_table_consistent() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let server = rt.block_on(Server::start());
    let (mut worker, mut control) = rt.block_on(async {
        (
            WorkerServiceClient::connect(server.url())
                .await
                .expect("connect")
                .max_decoding_message_size(64 << 20)
                .max_encoding_message_size(64 << 20),
            ControlServiceClient::connect(server.url())
                .await
                .expect("connect"),
        )
    });
    let mut seen = Seen::default();
    // A few well-formed workers and leases first, so that the fuzzed calls
    // often name real ids and leases.
    rt.block_on(async {
        for _ in 0..3 {
            let r = worker
                .register(request(
                    proto::RegisterRequest {
                        name: "seed".into(),
                        threads: 2,
                        evaluator: None,
                        local_key: String::new(),
                    },
                    &Auth::Good,
                ))
                .await
                .expect("register")
                .into_inner();
            seen.remember_worker(r.worker_id);
            let l = worker
                .lease(request(
                    proto::LeaseRequest {
                        worker_id: r.worker_id,
                        max_jobs: 4,
                    },
                    &Auth::Good,
                ))
                .await
                .expect("lease")
                .into_inner();
            seen.remember_leases(r.worker_id, &l.jobs);
        }
    });
    let cases = cases(300);
    let mut runner = TestRunner::new(Config {
        cases,
        // Shrinking would re-run a failing case against a changed run;
        // the failing call is printed whole instead.
        max_shrink_iters: 0,
        failure_persistence: None,
        ..Config::default()
    });
    let seen = std::cell::RefCell::new(seen);
    let sent = std::cell::Cell::new(0u32);
    let outcome = runner.run(&(call(), auth()), |(call, auth)| {
        sent.set(sent.get() + 1);
        rt.block_on(send(
            &call,
            &auth,
            &mut seen.borrow_mut(),
            &mut worker.clone(),
            &mut control.clone(),
        ))
    });
    if let Err(e) = outcome {
        panic!("after {} calls: {e}", sent.get());
    }
    assert_eq!(sent.get(), cases);
    println!(
        "typed calls answered: {:?}",
        TALLY.lock().unwrap_or_else(|e| e.into_inner())
    );

    // A message past the 16 MiB limit is refused by size, not read.
    let huge = proto::ReportFailureRequest {
        worker_id: seen.borrow().workers[0],
        job_id: 0,
        lease_id: "x".into(),
        error: "e".repeat(17 << 20),
    };
    let status = rt
        .block_on(async { t(worker.report_failure(request(huge, &Auth::Good))).await })
        .expect("a huge message is answered in time")
        .expect_err("a huge message is refused");
    assert_eq!(status.code(), Code::OutOfRange, "{}", status.message());

    // Cancel is for good: a resume is then refused, by state.
    rt.block_on(async {
        control
            .cancel(request(proto::CancelRequest {}, &Auth::Good))
            .await
            .expect("cancel");
        let refused = control
            .resume(request(proto::ResumeRequest {}, &Auth::Good))
            .await
            .expect_err("a cancelled run cannot resume");
        assert_eq!(refused.code(), Code::FailedPrecondition);
        assert_serving(&server).await;
        check_table(&server).await;
    });
    rt.block_on(server.stop());
}

/// Every RPC path of the seeker's services (but Cancel, which would end the
/// fuzzed run for good), health checking, reflection and paths served by
/// nothing.
const PATHS: [&str; 16] = [
    "/seeker.v1.WorkerService/Register",
    "/seeker.v1.WorkerService/Lease",
    "/seeker.v1.WorkerService/Heartbeat",
    "/seeker.v1.WorkerService/Complete",
    "/seeker.v1.WorkerService/ReportFailure",
    "/seeker.v1.ControlService/Status",
    "/seeker.v1.ControlService/WatchProgress",
    "/seeker.v1.ControlService/Survivors",
    "/seeker.v1.ControlService/Results",
    "/seeker.v1.ControlService/Spec",
    "/seeker.v1.ControlService/Pause",
    "/seeker.v1.ControlService/Resume",
    "/grpc.health.v1.Health/Check",
    "/grpc.reflection.v1.ServerReflection/ServerReflectionInfo",
    "/seeker.v1.WorkerService/NoSuchMethod",
    "/",
];

/// One gRPC frame as sent: the compressed flag, the length the prefix
/// declares (true or a lie) and the bytes that follow.
#[derive(Debug, Clone)]
struct Frame {
    flag: u8,
    declared: Option<u32>,
    payload: Vec<u8>,
}

#[derive(Debug, Clone)]
enum Body {
    /// Bytes that need not be a frame at all.
    Bytes(Vec<u8>),
    /// Frames, each perhaps lying about its length or flag.
    Frames(Vec<Frame>),
    /// A well-formed request of the path's service cut after this many
    /// bytes of its frame.
    Truncated(usize),
}

#[derive(Debug, Clone)]
struct RawCall {
    path: &'static str,
    content_type: Option<&'static str>,
    good_token: bool,
    body: Body,
}

fn frame() -> impl Strategy<Value = Frame> {
    (
        prop_oneof![4 => Just(0u8), 2 => Just(1u8), 1 => any::<u8>()],
        prop_oneof![
            3 => Just(None),
            1 => Just(Some(0u32)),
            1 => Just(Some(u32::MAX)),
            1 => Just(Some(17 << 20)),
            2 => (0u32..512).prop_map(Some),
        ],
        prop::collection::vec(any::<u8>(), 0..200),
    )
        .prop_map(|(flag, declared, payload)| Frame {
            flag,
            declared,
            payload,
        })
}

fn raw_call() -> impl Strategy<Value = RawCall> {
    (
        prop::sample::select(PATHS.to_vec()),
        prop_oneof![
            8 => Just(Some("application/grpc")),
            1 => Just(Some("application/grpc+proto")),
            1 => Just(Some("application/json")),
            1 => Just(None),
        ],
        prop::bool::weighted(0.9),
        prop_oneof![
            1 => prop::collection::vec(any::<u8>(), 0..64).prop_map(Body::Bytes),
            3 => prop::collection::vec(frame(), 0..3).prop_map(Body::Frames),
            2 => (0usize..40).prop_map(Body::Truncated),
        ],
    )
        .prop_map(|(path, content_type, good_token, body)| RawCall {
            path,
            content_type,
            good_token,
            body,
        })
}

/// A well-formed request message for `path`, encoded, naming worker 1.
fn valid_message(path: &str) -> Vec<u8> {
    use prost::Message as _;
    let method = path.rsplit('/').next().unwrap_or("");
    match method {
        "Register" => proto::RegisterRequest {
            name: "raw".into(),
            threads: 1,
            evaluator: None,
            local_key: String::new(),
        }
        .encode_to_vec(),
        "Lease" => proto::LeaseRequest {
            worker_id: 1,
            max_jobs: 2,
        }
        .encode_to_vec(),
        "Heartbeat" => proto::HeartbeatRequest {
            worker_id: 1,
            lease_ids: vec!["00000000-0000-0000-0000-000000000000".into()],
        }
        .encode_to_vec(),
        "Complete" => proto::CompleteRequest {
            worker_id: 1,
            results: vec![proto::JobResult {
                job_id: 3,
                lease_id: "00000000-0000-0000-0000-000000000000".into(),
                metrics: BENCH_METRICS.iter().map(|m| (m.to_string(), 1.0)).collect(),
            }],
        }
        .encode_to_vec(),
        "ReportFailure" => proto::ReportFailureRequest {
            worker_id: 1,
            job_id: 3,
            lease_id: "00000000-0000-0000-0000-000000000000".into(),
            error: "raw".into(),
        }
        .encode_to_vec(),
        "Survivors" => proto::SurvivorsRequest {
            after_job_id: 5,
            has_after: true,
            limit: 10,
        }
        .encode_to_vec(),
        _ => Vec::new(),
    }
}

fn frame_bytes(f: &Frame) -> Vec<u8> {
    let len = f
        .declared
        .unwrap_or(u32::try_from(f.payload.len()).unwrap_or(u32::MAX));
    let mut out = vec![f.flag];
    out.extend_from_slice(&len.to_be_bytes());
    out.extend_from_slice(&f.payload);
    out
}

fn body_bytes(call: &RawCall) -> Vec<u8> {
    match &call.body {
        Body::Bytes(b) => b.clone(),
        Body::Frames(frames) => frames.iter().flat_map(frame_bytes).collect(),
        Body::Truncated(cut) => {
            let mut whole = frame_bytes(&Frame {
                flag: 0,
                declared: None,
                payload: valid_message(call.path),
            });
            whole.truncate(*cut);
            whole
        }
    }
}

/// `%XX` escapes of a `grpc-message` decoded (the rest kept as it is).
fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%'
            && i + 2 < b.len()
            && let Ok(v) = u8::from_str_radix(&s[i + 1..i + 3], 16)
        {
            out.push(v);
            i += 3;
            continue;
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// The openings of what tonic itself answers INTERNAL with, as the gRPC
/// status-code rules ask for a body that is not a well-formed frame or
/// protobuf message: never the seeker's own fault.
const TRANSPORT_INTERNAL: [&str; 4] = [
    "failed to decode Protobuf message",
    "Unexpected EOF decoding stream",
    "protocol error:",
    "Missing request message",
];

/// How a raw call was answered: the HTTP status and the gRPC status and
/// message, from the headers (a trailers-only answer) or the trailers.
async fn post_raw(addr: SocketAddr, call: &RawCall) -> Result<(u16, Option<i32>, String), String> {
    use http_body_util::{BodyExt as _, Full};
    use hyper::body::Bytes;
    use hyper_util::rt::{TokioExecutor, TokioIo};

    let tcp = tokio::net::TcpStream::connect(addr)
        .await
        .map_err(|e| format!("connect: {e}"))?;
    let (mut sender, conn) =
        hyper::client::conn::http2::handshake(TokioExecutor::new(), TokioIo::new(tcp))
            .await
            .map_err(|e| format!("handshake: {e}"))?;
    let conn = tokio::spawn(conn);
    let mut builder = hyper::Request::builder()
        .method("POST")
        .uri(format!("http://{addr}{}", call.path))
        .header("te", "trailers");
    if let Some(ct) = call.content_type {
        builder = builder.header("content-type", ct);
    }
    if call.good_token {
        builder = builder.header("authorization", format!("Bearer {TOKEN}"));
    }
    let request = builder
        .body(Full::new(Bytes::from(body_bytes(call))))
        .map_err(|e| format!("request: {e}"))?;
    let response = sender
        .send_request(request)
        .await
        .map_err(|e| format!("send: {e}"))?;
    let http = response.status().as_u16();
    let headers = response.headers().clone();
    // A progress stream goes on: one update is enough of an answer.
    let body = if call.path.ends_with("/WatchProgress") && headers.get("grpc-status").is_none() {
        None
    } else {
        Some(
            response
                .into_body()
                .collect()
                .await
                .map_err(|e| format!("body: {e}"))?,
        )
    };
    conn.abort();
    let trailers = body.as_ref().and_then(|b| b.trailers().cloned());
    let field = |name: &str| {
        headers
            .get(name)
            .or_else(|| trailers.as_ref().and_then(|t| t.get(name)))
            .and_then(|v| v.to_str().ok())
            .map(str::to_string)
    };
    let code = field("grpc-status").and_then(|s| s.parse::<i32>().ok());
    let message = percent_decode(&field("grpc-message").unwrap_or_default());
    let code = if call.path.ends_with("/WatchProgress") && body.is_none() {
        // A stream that opened: the call was accepted.
        Some(0)
    } else {
        code
    };
    Ok((http, code, message))
}

#[test]
fn raw_frames_get_a_status_and_the_server_stays_up() {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let server = rt.block_on(Server::start());
    let cases = cases(300);
    let mut runner = TestRunner::new(Config {
        cases,
        max_shrink_iters: 0,
        failure_persistence: None,
        ..Config::default()
    });
    let codes = std::cell::RefCell::new(std::collections::BTreeMap::<i32, u32>::new());
    let outcome = runner.run(&raw_call(), |call| {
        let answer = rt
            .block_on(async { t(post_raw(server.addr, &call)).await })
            .map_err(|_| TestCaseError::fail(format!("no answer within {CALL_TIMEOUT:?}")))?
            .map_err(TestCaseError::fail)?;
        let (http, code, message) = answer;
        prop_assert!(http < 500, "HTTP {http} for {call:?}");
        if http != 200 {
            // Not a gRPC request at all (a content type tonic does not
            // serve): refused by HTTP, which is an answer.
            prop_assert!(
                call.content_type
                    .is_none_or(|c| !c.starts_with("application/grpc")),
                "HTTP {http} for a gRPC request {call:?}"
            );
            *codes.borrow_mut().entry(-i32::from(http)).or_default() += 1;
            return Ok(());
        }
        let Some(code) = code else {
            return Err(TestCaseError::fail(format!("no grpc-status for {call:?}")));
        };
        prop_assert!((0..=16).contains(&code), "grpc-status {code}");
        prop_assert!(
            message.len() <= MAX_MESSAGE,
            "a message of {} bytes",
            message.len()
        );
        if !call.good_token && call.path != "/grpc.health.v1.Health/Check" && code != 12 {
            prop_assert_eq!(
                code,
                Code::Unauthenticated as i32,
                "{:?}: {}",
                call,
                message
            );
        }
        if code == Code::Internal as i32 {
            prop_assert!(
                TRANSPORT_INTERNAL.iter().any(|p| message.starts_with(p)),
                "the seeker answered INTERNAL: {message} for {call:?}"
            );
        }
        *codes.borrow_mut().entry(code).or_default() += 1;
        Ok(())
    });
    if let Err(e) = outcome {
        panic!("{e}");
    }
    println!(
        "raw calls answered, by grpc-status (negative: HTTP status): {:?}",
        codes.borrow()
    );
    rt.block_on(async {
        // Up and serving: a real worker registers and leases.
        let mut worker = WorkerServiceClient::connect(server.url())
            .await
            .expect("connect after the raw harness");
        let r = worker
            .register(request(
                proto::RegisterRequest {
                    name: "after".into(),
                    threads: 1,
                    evaluator: None,
                    local_key: String::new(),
                },
                &Auth::Good,
            ))
            .await
            .expect("register after the raw harness")
            .into_inner();
        let mut control = ControlServiceClient::connect(server.url())
            .await
            .expect("connect");
        control
            .resume(request(proto::ResumeRequest {}, &Auth::Good))
            .await
            .expect("resume");
        let lease = worker
            .lease(request(
                proto::LeaseRequest {
                    worker_id: r.worker_id,
                    max_jobs: 2,
                },
                &Auth::Good,
            ))
            .await
            .expect("lease after the raw harness")
            .into_inner();
        assert_eq!(lease.jobs.len(), 2);
        assert_serving(&server).await;
        check_table(&server).await;
    });
    rt.block_on(server.stop());
}
