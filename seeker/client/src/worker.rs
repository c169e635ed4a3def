//! The worker's client loop, used by the `worker` binary (and by any
//! in-process workers the seeker runs): register, lease batches sized to keep
//! the evaluation threads busy, evaluate each job on a pool of OS threads (off
//! the async runtime), heartbeat the held leases, return results in batches,
//! ride out a seeker that is away with exponential backoff, and on shutdown
//! finish the jobs in hand and return their results before exiting.
//!
//! A worker may be given several seeker addresses: the owner of the run and
//! its standbys, all on the same database. It talks to one at a time, and
//! when that one does not answer, or answers UNAVAILABLE (a standby, or a
//! seeker that lost the run), it tries the next, so it follows the run to
//! whichever seeker owns it. Its registration and leases live in the shared
//! database, so the new owner honours them.
//!
//! Also the benchmark evaluator, `BenchEval`, a trivially cheap deterministic
//! function of the design used to measure the coordinator's throughput.

use std::collections::{HashMap, HashSet};
use std::future::Future;
use std::panic::AssertUnwindSafe;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;
use tonic::{Code, Response, Status};

use seeker_model::job::{Evaluate, JobSpec, Metrics};
use seeker_proto as proto;
use seeker_proto::token::{AttachToken, TokenError};
use seeker_proto::worker_service_client::WorkerServiceClient;

type Client = WorkerServiceClient<InterceptedService<Channel, AttachToken>>;

/// The longest one call to the seeker may take before it is retried. Every
/// call is small (a lease, a batch of results, a heartbeat); one that takes
/// this long has lost its connection.
const REQUEST_TIMEOUT: Duration = Duration::from_secs(15);

/// How often an HTTP/2 ping checks the connection, and how long its answer
/// may take before the connection is dropped and made anew.
const KEEPALIVE: Duration = Duration::from_secs(5);

/// How long a worker waits for an absent seeker before it gives up, by
/// default: long enough for a rolling restart of the seeker or a database
/// failover, short enough that a worker started against the wrong address
/// does not linger for the whole allocation.
pub const DEFAULT_MAX_OUTAGE: Duration = Duration::from_secs(600);

/// How long a stopped worker still tries to return the results it has
/// finished. Past it the worker leaves, and their jobs go back to the queue
/// when their leases expire: a stop asked for by SIGTERM must not wait on a
/// seeker that does not answer.
pub const STOP_GRACE: Duration = Duration::from_millis(500);

/// How a worker runs.
#[derive(Debug, Clone)]
pub struct WorkerOptions {
    /// The seekers of the run, e.g. `http://127.0.0.1:50051`: its owner
    /// and any standbys, in the order they are tried; at least one.
    pub seeker_urls: Vec<String>,
    /// The shared token, if the seeker requires one.
    pub token: Option<String>,
    /// The PEM certificate of the CA that signed the seeker's TLS
    /// certificate; required for an `https://` seeker URL.
    pub tls_ca_pem: Option<Vec<u8>>,
    /// The certificate and key presented to a seeker that requires client
    /// certificates (mutual TLS).
    pub tls_identity: Option<seeker_proto::transport::TlsIdentity>,
    /// Evaluation threads.
    pub threads: usize,
    /// The name the worker registers under.
    pub name: String,
    /// How many jobs to ask for per lease.
    pub lease_size: LeaseSize,
    /// The longest a finished result waits before being sent.
    pub flush_interval: Duration,
    /// How long the seeker may be unreachable before the worker gives up.
    pub max_outage: Duration,
    /// Once stopped, how long the worker still tries to return the results
    /// it finished before it leaves them to their leases' expiry.
    pub stop_grace: Duration,
    /// The key a seeker gives the workers it runs in its own process
    /// (`Coordinator::local_key`), so that the next seeker of the run can
    /// release their jobs when that process dies; `None` for every other.
    pub local_key: Option<String>,
}

impl WorkerOptions {
    /// Options with the defaults: leases sized to the measured evaluation
    /// time (see [`LeaseSize::adaptive`]), results sent within 50 ms, and
    /// ten minutes' patience with an absent seeker.
    pub fn new(seeker_url: impl Into<String>, threads: usize) -> Self {
        let threads = threads.max(1);
        Self {
            seeker_urls: vec![seeker_url.into()],
            token: None,
            tls_ca_pem: None,
            tls_identity: None,
            threads,
            name: default_name(),
            lease_size: LeaseSize::adaptive(),
            flush_interval: Duration::from_millis(50),
            max_outage: DEFAULT_MAX_OUTAGE,
            stop_grace: STOP_GRACE,
            local_key: None,
        }
    }
}

/// How many jobs a worker asks for per lease.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LeaseSize {
    /// Always this many; the worker leases again once no more than
    /// `threads` jobs remain in hand.
    Fixed(u32),
    /// As many as keep the threads busy for about `window`, from the mean
    /// evaluation time measured so far, between twice the threads (the first
    /// lease, before anything is measured) and `max`; the worker leases
    /// again once half a lease remains in hand, so a fast evaluator is not
    /// held up by the round trip. `window` is kept under a tenth of the
    /// seeker's lease TTL, so every job of a lease starts well inside it.
    Adaptive { window: Duration, max: u32 },
}

impl LeaseSize {
    /// Half a second of work per lease, at most 1,000 jobs (the coordinator
    /// benchmark's batch, where a lease's database work is amortized). Half
    /// a second, so that a worker told to stop finishes the jobs in hand
    /// (at most one and a half leases' worth) within about a second.
    pub fn adaptive() -> Self {
        Self::Adaptive {
            window: Duration::from_millis(500),
            max: 1000,
        }
    }

    /// Jobs to ask for, for `threads` threads, with `mean_eval_s` the mean
    /// evaluation time measured so far (if any) and `ttl` the seeker's lease
    /// TTL.
    pub fn jobs(self, threads: usize, mean_eval_s: Option<f64>, ttl: Duration) -> u32 {
        let floor = u32::try_from(2 * threads.max(1)).unwrap_or(u32::MAX);
        match self {
            Self::Fixed(n) => n.max(1),
            Self::Adaptive { window, max } => {
                let window = window.min(ttl / 10).as_secs_f64();
                let n = match mean_eval_s {
                    Some(t) if t > 0.0 => window * threads.max(1) as f64 / t,
                    Some(_) => f64::from(max),
                    None => 0.0,
                };
                // f64 to u32 saturates; NaN (impossible here) would give 0.
                (n as u32).clamp(floor.min(max.max(1)), max.max(1))
            }
        }
    }

    /// Jobs in hand at or below which the worker leases again.
    fn low_water(self, threads: usize, jobs: u32) -> usize {
        match self {
            Self::Fixed(_) => threads.max(1),
            Self::Adaptive { .. } => threads
                .max(1)
                .max(usize::try_from(jobs / 2).unwrap_or(usize::MAX)),
        }
    }
}

/// `host:pid`, the host from `HOSTNAME` or `/etc/hostname`, so that
/// `seeker status` tells the machines of a cluster apart.
fn default_name() -> String {
    format!("{}:{}", seeker_model::host::host_name(), std::process::id())
}

/// The longest wait between two rounds over several seekers: a standby
/// takes a run over within seconds, and the workers should find it soon
/// after.
const MAX_FAILOVER_BACKOFF: Duration = Duration::from_secs(1);

/// What a worker did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WorkerSummary {
    /// Jobs evaluated successfully.
    pub evaluated: u64,
    /// Jobs whose evaluation failed (reported to the seeker).
    pub failed: u64,
    /// Results the seeker accepted.
    pub accepted: u64,
    /// Results the seeker refused (their lease had been lost).
    pub refused: u64,
    /// Jobs skipped because their lease was lost before they started.
    pub skipped: u64,
}

/// Why a worker stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    /// The seeker URL is not usable.
    #[error("invalid seeker url `{url}`: {reason}")]
    BadUrl {
        /// The URL.
        url: String,
        /// Why.
        reason: String,
    },
    /// The token cannot be sent.
    #[error(transparent)]
    Token(#[from] TokenError),
    /// The seeker refused the worker's credentials.
    #[error("the seeker refused this worker's token: {0}")]
    Unauthenticated(String),
    /// The TLS handshake with the seeker failed.
    #[error("tls with the seeker at {url} failed: {hint} ({reason})")]
    Tls {
        /// The seeker.
        url: String,
        /// What to check.
        hint: &'static str,
        /// The handshake's error.
        reason: String,
    },
    /// The seeker stayed unreachable for longer than allowed.
    #[error("the seeker at {url} was unreachable for {secs} s while trying to {what}: {last}")]
    Unreachable {
        /// The seeker.
        url: String,
        /// How long.
        secs: u64,
        /// What the worker was doing.
        what: String,
        /// The last error.
        last: String,
    },
    /// The seeker answered with an error the worker cannot recover from.
    #[error("the seeker refused to {what}: {status}")]
    Refused {
        /// What the worker was doing.
        what: String,
        /// The status code.
        code: Code,
        /// The status, code and message.
        status: String,
    },
    /// The run evaluates with another evaluator than this worker's (a
    /// bench worker at a real run, or a build of other model code).
    #[error("the seeker refused this worker: {0}")]
    OtherEvaluator(String),
    /// The seeker quarantined this worker: its results do not fit the run
    /// (the wrong evaluator or space), so it gets no more jobs.
    #[error("the seeker quarantined this worker: {0}")]
    Quarantined(String),
    /// The run's spec cannot be evaluated here.
    #[error("cannot evaluate this run: {0}")]
    Spec(String),
    /// The evaluation pool broke down.
    #[error("the evaluation threads stopped unexpectedly")]
    PoolGone,
    /// The stop signal came while a call was waiting on the seeker; never
    /// returned by [`run_worker`], which ends cleanly on it.
    #[error("stopped before the seeker answered")]
    Stopped,
}

/// One finished evaluation.
struct Finished {
    job_id: u64,
    lease_id: String,
    outcome: Outcome,
    /// How long the evaluation took.
    eval_s: f64,
}

enum Outcome {
    Metrics(Metrics),
    Failed(String),
    Skipped,
}

/// Runs the evaluator on `threads` OS threads fed from a channel, so that
/// blocking simulation never runs on the async runtime's threads.
struct Pool {
    jobs: Option<std::sync::mpsc::Sender<JobSpec>>,
    handles: Vec<std::thread::JoinHandle<()>>,
}

impl Pool {
    fn start(
        threads: usize,
        evaluator: Arc<dyn Evaluate>,
        lost: Arc<Mutex<HashSet<String>>>,
        done: tokio::sync::mpsc::UnboundedSender<Finished>,
    ) -> Self {
        let (tx, rx) = std::sync::mpsc::channel::<JobSpec>();
        let rx = Arc::new(Mutex::new(rx));
        let handles = (0..threads)
            .map(|_| {
                let rx = Arc::clone(&rx);
                let evaluator = Arc::clone(&evaluator);
                let lost = Arc::clone(&lost);
                let done = done.clone();
                std::thread::spawn(move || {
                    loop {
                        let next = rx.lock().unwrap_or_else(|e| e.into_inner()).recv();
                        let Ok(job) = next else { return };
                        let skip = lost
                            .lock()
                            .unwrap_or_else(|e| e.into_inner())
                            .contains(&job.lease_id);
                        let started = Instant::now();
                        let outcome = if skip {
                            Outcome::Skipped
                        } else {
                            evaluate_guarded(evaluator.as_ref(), &job)
                        };
                        let finished = Finished {
                            job_id: job.job_id,
                            lease_id: job.lease_id,
                            outcome,
                            eval_s: started.elapsed().as_secs_f64(),
                        };
                        if done.send(finished).is_err() {
                            return;
                        }
                    }
                })
            })
            .collect();
        Self {
            jobs: Some(tx),
            handles,
        }
    }

    fn submit(&self, job: JobSpec) -> Result<(), WorkerError> {
        self.jobs
            .as_ref()
            .ok_or(WorkerError::PoolGone)?
            .send(job)
            .map_err(|_| WorkerError::PoolGone)
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        self.jobs.take();
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}

/// Evaluates, turning a panic or a non-finite metric into a failure so that
/// one bad candidate cannot take the worker down or poison a batch.
fn evaluate_guarded(evaluator: &dyn Evaluate, job: &JobSpec) -> Outcome {
    match std::panic::catch_unwind(AssertUnwindSafe(|| evaluator.evaluate(job))) {
        Ok(Ok(metrics)) => match metrics.iter().find(|(_, v)| !v.is_finite()) {
            Some((name, v)) => Outcome::Failed(format!(
                "the evaluator produced a non-finite metric `{name}` = {v}"
            )),
            None => Outcome::Metrics(metrics),
        },
        Ok(Err(msg)) => Outcome::Failed(msg),
        Err(_) => Outcome::Failed("the evaluator panicked".to_string()),
    }
}

/// Whether a status means "the seeker is not there right now" or is
/// failing on its side (a database restarting): worth retrying with backoff
/// rather than stopping a whole fleet of workers.
fn transient(status: &Status) -> bool {
    matches!(
        status.code(),
        Code::Unavailable
            | Code::Unknown
            | Code::DeadlineExceeded
            | Code::Cancelled
            | Code::Internal
    )
}

/// The seekers a worker may talk to, and which one it talks to now; shared
/// with the heartbeat task, so that both follow the run to the same seeker.
struct Seekers {
    urls: Vec<String>,
    clients: Vec<Client>,
    current: std::sync::atomic::AtomicUsize,
}

impl Seekers {
    /// The index and client of the seeker in use.
    fn current(&self) -> (usize, Client) {
        let i = self.current.load(std::sync::atomic::Ordering::SeqCst) % self.clients.len();
        (i, self.clients[i].clone())
    }

    /// Moves on from seeker `from` to the next one, unless another task has
    /// moved on already; returns the seeker now in use.
    fn next_after(&self, from: usize) -> usize {
        let next = (from + 1) % self.clients.len();
        match self.current.compare_exchange(
            from,
            next,
            std::sync::atomic::Ordering::SeqCst,
            std::sync::atomic::Ordering::SeqCst,
        ) {
            Ok(_) => next,
            Err(now) => now % self.clients.len(),
        }
    }

    /// Every address, for messages about all of them.
    fn all(&self) -> String {
        self.urls.join(", ")
    }
}

/// The connection to the seekers with the worker's identity.
struct Session {
    seekers: Arc<Seekers>,
    /// The run's spec from the last registration.
    run_spec: String,
    name: String,
    threads: u32,
    /// What the worker declares it evaluates with at every registration.
    identity: seeker_model::job::Identity,
    /// The key of the seeker this worker runs inside, or empty.
    local_key: String,
    worker_id: u64,
    ttl: Duration,
    max_outage: Duration,
    stop_grace: Duration,
    /// When the worker was told to stop, once it has been.
    stop: StopRx,
    /// The seeker that answered last, to log when the worker follows the
    /// run to another.
    answered: Option<usize>,
}

/// When the worker was told to stop: `None` until it is.
type StopRx = tokio::sync::watch::Receiver<Option<Instant>>;

/// What a call does when the worker is told to stop while it waits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum OnStop {
    /// Give up at once: a registration is not worth waiting for.
    Abandon,
    /// Keep trying for the stop grace: the call returns finished work.
    Finish,
}

/// Completes once the worker is told to stop, and for `Finish` once the
/// grace has passed after both the stop and `since` (when the call began):
/// a call made after the stop (the last results, evaluated after it) gets
/// its whole grace; never if the stop can no longer come.
async fn stop_cutoff(mut stop: StopRx, on_stop: OnStop, grace: Duration, since: Instant) {
    let Ok(at) = stop.wait_for(Option::is_some).await.map(|t| *t) else {
        return std::future::pending().await;
    };
    if on_stop == OnStop::Finish
        && let Some(at) = at
    {
        tokio::time::sleep_until((at.max(since) + grace).into()).await;
    }
}

/// A duration for a person: `1.6 s`, `9 min 52 s`.
fn duration_text(d: Duration) -> String {
    let s = d.as_secs();
    if s < 60 {
        format!("{:.1} s", d.as_secs_f64())
    } else {
        format!("{} min {} s", s / 60, s % 60)
    }
}

/// A client for the seeker at `url`.
fn client_for(url: &str, opts: &WorkerOptions) -> Result<Client, WorkerError> {
    let endpoint = seeker_proto::transport::tls_endpoint(
        url,
        opts.tls_ca_pem.as_deref(),
        opts.tls_identity.as_ref(),
    )
    .map_err(|reason| WorkerError::BadUrl {
        url: url.to_string(),
        reason,
    })?
    .connect_timeout(Duration::from_secs(5))
    // A seeker behind a link that went down answers nothing, not
    // even a reset: without a deadline a call would wait on TCP
    // retransmissions for many minutes, and without pings the dead
    // connection would be reused after the link is back.
    .timeout(REQUEST_TIMEOUT)
    .http2_keep_alive_interval(KEEPALIVE)
    .keep_alive_timeout(KEEPALIVE)
    .keep_alive_while_idle(true)
    .tcp_nodelay(true);
    // A lazy channel reconnects by itself on the next call after the
    // seeker comes back.
    let channel = endpoint.connect_lazy();
    Ok(
        WorkerServiceClient::with_interceptor(channel, AttachToken::new(opts.token.as_deref())?)
            .max_decoding_message_size(16 * 1024 * 1024)
            .max_encoding_message_size(16 * 1024 * 1024),
    )
}

impl Session {
    async fn connect(
        opts: &WorkerOptions,
        identity: seeker_model::job::Identity,
        stop: StopRx,
    ) -> Result<Self, WorkerError> {
        if opts.seeker_urls.is_empty() {
            return Err(WorkerError::BadUrl {
                url: String::new(),
                reason: "no seeker address given".into(),
            });
        }
        let clients = opts
            .seeker_urls
            .iter()
            .map(|url| client_for(url, opts))
            .collect::<Result<Vec<_>, _>>()?;
        let mut session = Self {
            seekers: Arc::new(Seekers {
                urls: opts.seeker_urls.clone(),
                clients,
                current: std::sync::atomic::AtomicUsize::new(0),
            }),
            name: opts.name.clone(),
            threads: u32::try_from(opts.threads).unwrap_or(u32::MAX),
            identity,
            local_key: opts.local_key.clone().unwrap_or_default(),
            worker_id: 0,
            run_spec: String::new(),
            ttl: Duration::from_secs(30),
            max_outage: opts.max_outage,
            stop_grace: opts.stop_grace,
            stop,
            answered: None,
        };
        session.register().await?;
        Ok(session)
    }

    async fn register(&mut self) -> Result<(), WorkerError> {
        let req = proto::RegisterRequest {
            name: self.name.clone(),
            threads: self.threads,
            evaluator: Some(self.identity.clone()),
            local_key: self.local_key.clone(),
        };
        let reply = self
            .call("register", |mut c, _| {
                let req = req.clone();
                async move { c.register(req).await }
            })
            .await?;
        self.worker_id = reply.worker_id;
        self.run_spec = reply.run_spec;
        self.ttl = Duration::from_millis(u64::from(reply.lease_ttl_ms.max(100)));
        tracing::info!(worker_id = self.worker_id, "registered with the seeker");
        Ok(())
    }

    /// Calls the seeker, retrying with exponential backoff (100 ms doubling
    /// to 5 s) while it is unreachable, and registering again if the seeker no
    /// longer knows this worker (a new database). With several seekers, one
    /// that is unreachable or answers UNAVAILABLE is left for the next at
    /// once, and the backoff (to at most 1 s) comes after each round.
    ///
    /// Told to stop, a registration gives up at once
    /// (`WorkerError::Stopped`), and any other call keeps trying only for
    /// the stop grace.
    async fn call<T, F, Fut>(&mut self, what: &str, mut f: F) -> Result<T, WorkerError>
    where
        F: FnMut(Client, u64) -> Fut,
        Fut: Future<Output = Result<Response<T>, Status>>,
    {
        // A registration holds nothing; a lease in flight may hand this
        // worker jobs, which it then returns rather than leaving them
        // leased until they expire.
        let on_stop = match what {
            "register" => OnStop::Abandon,
            _ => OnStop::Finish,
        };
        let started = Instant::now();
        let mut backoff = Duration::from_millis(100);
        let many = self.seekers.urls.len() > 1;
        let max_backoff = if many {
            MAX_FAILOVER_BACKOFF
        } else {
            Duration::from_secs(5)
        };
        let mut misses = 0usize;
        let mut reregistered = false;
        let mut failed_before = false;
        loop {
            let (at, client) = self.seekers.current();
            let url = self.seekers.urls[at].clone();
            let outcome = tokio::select! {
                outcome = f(client, self.worker_id) => outcome,
                () = stop_cutoff(self.stop.clone(), on_stop, self.stop_grace, started) => {
                    return Err(WorkerError::Stopped);
                }
            };
            // Any answer, even a refusal (a lease lost while away), means
            // the seeker is reachable again.
            if !matches!(&outcome, Err(s) if transient(s)) {
                if failed_before {
                    failed_before = false;
                    tracing::info!(%what, seeker = %url, after_s = started.elapsed().as_secs_f64(), "the seeker answers again");
                }
                if many && self.answered.is_some_and(|a| a != at) {
                    tracing::info!(seeker = %url, "following the run to this seeker");
                }
                self.answered = Some(at);
            }
            // A certificate the other side will not accept stays
            // unacceptable: retrying for the whole outage allowance would
            // only hide the reason.
            if let Err(s) = &outcome {
                let reason = seeker_proto::transport::status_text(s);
                if let Some(failure) = seeker_proto::transport::TlsFailure::classify(&reason) {
                    return Err(WorkerError::Tls {
                        url,
                        hint: failure.hint(),
                        reason,
                    });
                }
            }
            match outcome {
                Ok(r) => return Ok(r.into_inner()),
                Err(s) if transient(&s) => {
                    if started.elapsed() >= self.max_outage {
                        return Err(WorkerError::Unreachable {
                            url: self.seekers.all(),
                            secs: started.elapsed().as_secs(),
                            what: what.to_string(),
                            last: s.message().to_string(),
                        });
                    }
                    failed_before = true;
                    misses += 1;
                    if many {
                        let next = self.seekers.next_after(at);
                        tracing::warn!(%what, seeker = %url, error = %s.message(), next = %self.seekers.urls[next], "seeker unavailable; trying the next");
                        // A round over every seeker before waiting.
                        if !misses.is_multiple_of(self.seekers.urls.len()) {
                            continue;
                        }
                    } else {
                        let left = self.max_outage.saturating_sub(started.elapsed());
                        tracing::warn!(
                            %what,
                            seeker = %url,
                            error = %s.message(),
                            "the seeker at {url} does not answer; retrying in {}, giving up in {} (after {} without an answer)",
                            duration_text(backoff),
                            duration_text(left),
                            duration_text(self.max_outage),
                        );
                    }
                    tokio::select! {
                        () = tokio::time::sleep(backoff) => {}
                        () = stop_cutoff(self.stop.clone(), on_stop, self.stop_grace, started) => {
                            return Err(WorkerError::Stopped);
                        }
                    }
                    backoff = (backoff * 2).min(max_backoff);
                }
                Err(s) if s.code() == Code::Unauthenticated => {
                    return Err(WorkerError::Unauthenticated(s.message().to_string()));
                }
                // Quarantine is for good: retrying, or turning the refused
                // results into failure reports, would only churn the jobs.
                Err(s) if s.code() == Code::PermissionDenied => {
                    return Err(WorkerError::Quarantined(s.message().to_string()));
                }
                // A run refuses a worker that evaluates with another
                // evaluator for as long as both run.
                Err(s) if s.code() == Code::FailedPrecondition && what == "register" => {
                    return Err(WorkerError::OtherEvaluator(s.message().to_string()));
                }
                Err(s) if s.code() == Code::NotFound && what != "register" && !reregistered => {
                    reregistered = true;
                    Box::pin(self.register()).await?;
                }
                Err(s) => {
                    return Err(WorkerError::Refused {
                        what: what.to_string(),
                        code: s.code(),
                        status: format!("{s}"),
                    });
                }
            }
        }
    }
}

/// The leases the worker holds, with how many of their jobs are unfinished;
/// shared with the heartbeat task.
type Held = Arc<Mutex<HashMap<String, usize>>>;

fn release(held: &Held, lease_id: &str) {
    let mut h = held.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(n) = h.get_mut(lease_id) {
        *n = n.saturating_sub(1);
        if *n == 0 {
            h.remove(lease_id);
        }
    }
}

/// Runs a worker until the run is over or `shutdown` completes (then the jobs
/// in hand are finished and their results returned first).
pub async fn run_worker(
    opts: WorkerOptions,
    evaluator: Arc<dyn Evaluate>,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<WorkerSummary, WorkerError> {
    let identity = evaluator.identity();
    run_worker_for_spec(opts, identity, move |_| Ok(evaluator), shutdown).await
}

/// Like [`run_worker`], with the evaluator made from the run's spec that the
/// seeker hands out at registration: how a worker on another machine learns
/// what to evaluate.
///
/// `shutdown` is watched in every state: registering or waiting for an
/// absent seeker, the worker leaves at once; leasing or evaluating, it
/// stops leasing, finishes the jobs in hand (about half a second of work
/// with the adaptive lease) and returns them, trying for at most the stop
/// grace where the seeker does not answer.
///
/// `identity` is what the worker declares at registration; the evaluator
/// made from the spec must be that one.
pub async fn run_worker_for_spec(
    opts: WorkerOptions,
    identity: seeker_model::job::Identity,
    make_evaluator: impl FnOnce(&str) -> Result<Arc<dyn Evaluate>, String>,
    shutdown: impl Future<Output = ()> + Send,
) -> Result<WorkerSummary, WorkerError> {
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(None);
    let work = work(opts, identity, make_evaluator, stop_rx);
    tokio::pin!(work);
    tokio::pin!(shutdown);
    let mut told = false;
    loop {
        tokio::select! {
            outcome = &mut work => return outcome,
            () = &mut shutdown, if !told => {
                told = true;
                stop_tx.send_replace(Some(Instant::now()));
            }
        }
    }
}

/// The worker's life from registration to its last result, stopping when
/// `stop` says so.
async fn work(
    opts: WorkerOptions,
    identity: seeker_model::job::Identity,
    make_evaluator: impl FnOnce(&str) -> Result<Arc<dyn Evaluate>, String>,
    stop: StopRx,
) -> Result<WorkerSummary, WorkerError> {
    let mut session = match Session::connect(&opts, identity.clone(), stop.clone()).await {
        Ok(session) => session,
        Err(WorkerError::Stopped) => {
            tracing::info!("stopped before the seeker answered a registration");
            return Ok(WorkerSummary::default());
        }
        Err(e) => return Err(e),
    };
    let mut stop_watch = stop;
    let evaluator = make_evaluator(&session.run_spec).map_err(WorkerError::Spec)?;
    let made = evaluator.identity();
    if made != identity {
        return Err(WorkerError::Spec(format!(
            "the evaluator made from the run's spec is {} ({}), not the {} ({}) this worker registered as",
            made.kind, made.model, identity.kind, identity.model
        )));
    }
    let held: Held = Arc::new(Mutex::new(HashMap::new()));
    let lost: Arc<Mutex<HashSet<String>>> = Arc::new(Mutex::new(HashSet::new()));
    let (done_tx, mut done_rx) = tokio::sync::mpsc::unbounded_channel();
    let pool = Pool::start(opts.threads.max(1), evaluator, Arc::clone(&lost), done_tx);
    let heartbeat = spawn_heartbeat(&session, Arc::clone(&held), Arc::clone(&lost));

    let mut summary = WorkerSummary::default();
    let mut results: Vec<proto::JobResult> = Vec::new();
    let mut failures: Vec<proto::ReportFailureRequest> = Vec::new();
    let mut oldest_unsent: Option<Instant> = None;
    let mut outstanding = 0usize;
    let mut run_over = false;
    let mut draining = false;
    let mut next_lease_at = Instant::now();
    // The mean evaluation time, an exponential average over the jobs
    // evaluated so far (skipped ones excluded).
    let mut mean_eval_s: Option<f64> = None;
    let threads = opts.threads.max(1);
    let mut batch = opts.lease_size.jobs(threads, None, session.ttl);

    let outcome: Result<(), WorkerError> = async {
        loop {
            let low_water = opts.lease_size.low_water(threads, batch);
            if !draining && !run_over && outstanding <= low_water && Instant::now() >= next_lease_at
            {
                batch = opts.lease_size.jobs(threads, mean_eval_s, session.ttl);
                let max_jobs = batch;
                let reply = session
                    .call("lease jobs", |mut c, id| async move {
                        c.lease(proto::LeaseRequest {
                            worker_id: id,
                            max_jobs,
                        })
                        .await
                    })
                    .await;
                let reply = match reply {
                    Ok(reply) => reply,
                    Err(WorkerError::Stopped) => {
                        draining = true;
                        continue;
                    }
                    Err(e) => return Err(e),
                };
                let state = proto::RunState::try_from(reply.run_state)
                    .unwrap_or(proto::RunState::Unspecified);
                if reply.jobs.is_empty() {
                    if matches!(
                        state,
                        proto::RunState::Finished | proto::RunState::Cancelled
                    ) {
                        run_over = true;
                    } else {
                        next_lease_at = Instant::now()
                            + Duration::from_millis(u64::from(reply.retry_after_ms.max(50)));
                    }
                }
                for job in &reply.jobs {
                    match JobSpec::from_proto(job) {
                        Ok(spec) => {
                            *held
                                .lock()
                                .unwrap_or_else(|e| e.into_inner())
                                .entry(spec.lease_id.clone())
                                .or_insert(0) += 1;
                            pool.submit(spec)?;
                            outstanding += 1;
                        }
                        Err(msg) => failures.push(proto::ReportFailureRequest {
                            worker_id: session.worker_id,
                            job_id: job.job_id,
                            lease_id: job.lease_id.clone(),
                            error: format!("malformed job from the seeker: {msg}"),
                        }),
                    }
                }
            }
            if (draining || run_over)
                && outstanding == 0
                && results.is_empty()
                && failures.is_empty()
            {
                return Ok(());
            }

            let flush_deadline = oldest_unsent.map(|t| t + opts.flush_interval);
            let wake = match (
                flush_deadline,
                outstanding <= low_water && !draining && !run_over,
            ) {
                (Some(f), true) => f.min(next_lease_at),
                (Some(f), false) => f,
                (None, true) => next_lease_at,
                (None, false) => Instant::now() + Duration::from_secs(1),
            };
            tokio::select! {
                finished = done_rx.recv() => {
                    let Some(first) = finished else { return Err(WorkerError::PoolGone) };
                    // Take everything already finished, not just one.
                    let mut finished = vec![first];
                    while let Ok(more) = done_rx.try_recv() {
                        finished.push(more);
                    }
                    for f in finished {
                        outstanding -= 1;
                        release(&held, &f.lease_id);
                        if !matches!(f.outcome, Outcome::Skipped) {
                            mean_eval_s = Some(match mean_eval_s {
                                None => f.eval_s,
                                Some(m) => 0.9 * m + 0.1 * f.eval_s,
                            });
                        }
                        match f.outcome {
                            Outcome::Metrics(metrics) => {
                                summary.evaluated += 1;
                                results.push(proto::JobResult {
                                    job_id: f.job_id,
                                    lease_id: f.lease_id,
                                    metrics: metrics.into_iter().collect(),
                                });
                            }
                            Outcome::Failed(error) => {
                                summary.failed += 1;
                                failures.push(proto::ReportFailureRequest {
                                    worker_id: session.worker_id,
                                    job_id: f.job_id,
                                    lease_id: f.lease_id,
                                    error,
                                });
                            }
                            Outcome::Skipped => summary.skipped += 1,
                        }
                    }
                    if oldest_unsent.is_none() && (!results.is_empty() || !failures.is_empty()) {
                        oldest_unsent = Some(Instant::now());
                    }
                }
                _ = tokio::time::sleep_until(wake.into()) => {}
                _ = stop_watch.wait_for(Option::is_some), if !draining => {
                    tracing::info!(outstanding, "shutting down: finishing the jobs in hand");
                    draining = true;
                }
            }

            let due = oldest_unsent.is_some_and(|t| t.elapsed() >= opts.flush_interval);
            let flush_max = usize::try_from(batch.max(1)).unwrap_or(usize::MAX);
            if results.len() >= flush_max || due || outstanding == 0 || draining {
                match flush(&mut session, &mut results, &mut failures, &mut summary).await {
                    Ok(()) => {}
                    Err(WorkerError::Stopped) => {
                        tracing::warn!(
                            outstanding,
                            "stopping: the seeker did not take the finished results within {}; \
                             their jobs go back to the queue when their leases expire",
                            duration_text(opts.stop_grace)
                        );
                        return Ok(());
                    }
                    Err(e) => return Err(e),
                }
                oldest_unsent = None;
            }
        }
    }
    .await;
    heartbeat.abort();
    // Jobs still queued for the threads are not started: the worker is
    // leaving (stopped or failed), and their leases expire back to the queue.
    {
        let mut l = lost.lock().unwrap_or_else(|e| e.into_inner());
        l.extend(
            held.lock()
                .unwrap_or_else(|e| e.into_inner())
                .keys()
                .cloned(),
        );
    }
    drop(pool);
    outcome.map(|()| summary)
}

/// Sends the buffered results and failure reports.
async fn flush(
    session: &mut Session,
    results: &mut Vec<proto::JobResult>,
    failures: &mut Vec<proto::ReportFailureRequest>,
    summary: &mut WorkerSummary,
) -> Result<(), WorkerError> {
    if !results.is_empty() {
        let batch = std::mem::take(results);
        match send_results(session, batch.clone()).await {
            Ok(reply) => {
                summary.accepted += u64::from(reply.accepted);
                summary.refused += reply.refused.len() as u64;
            }
            Err(WorkerError::Refused {
                code: Code::FailedPrecondition,
                ..
            }) => {
                summary.refused += batch.len() as u64;
            }
            Err(WorkerError::Refused { .. }) if batch.len() > 1 => {
                // The batch was malformed as a whole (e.g. a metric the space
                // does not define): send each result alone so the good ones
                // land and each bad one is reported as that job's failure.
                for r in batch {
                    let (job_id, lease_id) = (r.job_id, r.lease_id.clone());
                    match send_results(session, vec![r]).await {
                        Ok(reply) => summary.accepted += u64::from(reply.accepted),
                        Err(WorkerError::Refused { code, status, .. }) => {
                            if code == Code::FailedPrecondition {
                                summary.refused += 1;
                            } else {
                                failures.push(proto::ReportFailureRequest {
                                    worker_id: session.worker_id,
                                    job_id,
                                    lease_id,
                                    error: format!("the seeker refused the result: {status}"),
                                });
                            }
                        }
                        Err(e) => return Err(e),
                    }
                }
            }
            Err(WorkerError::Refused { status, .. }) => {
                if let Some(r) = batch.into_iter().next() {
                    failures.push(proto::ReportFailureRequest {
                        worker_id: session.worker_id,
                        job_id: r.job_id,
                        lease_id: r.lease_id,
                        error: format!("the seeker refused the result: {status}"),
                    });
                }
            }
            Err(e) => return Err(e),
        }
    }
    for report in std::mem::take(failures) {
        let outcome = session
            .call("report a failure", |mut c, id| {
                let mut req = report.clone();
                req.worker_id = id;
                async move { c.report_failure(req).await }
            })
            .await;
        match outcome {
            Ok(_) => {}
            // A stale lease: the job is someone else's now.
            Err(WorkerError::Refused { .. }) => summary.refused += 1,
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

async fn send_results(
    session: &mut Session,
    batch: Vec<proto::JobResult>,
) -> Result<proto::CompleteResponse, WorkerError> {
    session
        .call("return results", |mut c, id| {
            let req = proto::CompleteRequest {
                worker_id: id,
                results: batch.clone(),
            };
            async move { c.complete(req).await }
        })
        .await
}

/// Heartbeats the held leases every third of the TTL; leases the seeker says
/// are lost are marked so their queued jobs are skipped.
fn spawn_heartbeat(
    session: &Session,
    held: Held,
    lost: Arc<Mutex<HashSet<String>>>,
) -> tokio::task::JoinHandle<()> {
    let seekers = Arc::clone(&session.seekers);
    let worker_id = session.worker_id;
    let period = (session.ttl / 3).max(Duration::from_millis(20));
    tokio::spawn(async move {
        let mut ticker = tokio::time::interval(period);
        ticker.tick().await;
        loop {
            ticker.tick().await;
            let lease_ids: Vec<String> = held
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .keys()
                .cloned()
                .collect();
            let (at, mut client) = seekers.current();
            match client
                .heartbeat(proto::HeartbeatRequest {
                    worker_id,
                    lease_ids,
                })
                .await
            {
                Ok(reply) => {
                    let reply = reply.into_inner();
                    if !reply.lost_lease_ids.is_empty() {
                        tracing::warn!(
                            count = reply.lost_lease_ids.len(),
                            "leases lost; skipping their queued jobs"
                        );
                        let mut l = lost.lock().unwrap_or_else(|e| e.into_inner());
                        l.extend(reply.lost_lease_ids);
                    }
                }
                Err(s) => {
                    tracing::warn!(seeker = %seekers.urls[at], error = %s.message(), "heartbeat failed");
                    // The next heartbeat goes to the next seeker, as the
                    // worker's other calls would.
                    if transient(&s) {
                        seekers.next_after(at);
                    }
                }
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use seeker_model::job::Design;

    #[test]
    fn adaptive_leases_follow_the_evaluation_time_within_bounds() {
        let size = LeaseSize::adaptive();
        let ttl = Duration::from_secs(30);
        // Nothing measured yet: twice the threads, as a slow evaluator needs.
        assert_eq!(size.jobs(2, None, ttl), 4);
        // 3 ms a job on 2 threads: half a second of work is about 333 jobs.
        assert_eq!(size.jobs(2, Some(0.003), ttl), 333);
        // A trivial evaluator is capped; a slow one keeps the floor.
        assert_eq!(size.jobs(2, Some(1e-7), ttl), 1000);
        assert_eq!(size.jobs(2, Some(30.0), ttl), 4);
        // A short TTL shortens the window to a tenth of it: 0.2 s here.
        assert_eq!(size.jobs(1, Some(0.001), Duration::from_secs(2)), 200);
        assert_eq!(size.low_water(2, 666), 333);
        assert_eq!(LeaseSize::Fixed(6).jobs(8, Some(1e-9), ttl), 6);
        assert_eq!(LeaseSize::Fixed(6).low_water(8, 6), 8);
    }

    #[tokio::test]
    async fn several_seekers_are_tried_in_turn_and_moved_on_from_once() {
        let urls: Vec<String> = (1..=3).map(|i| format!("http://127.0.0.1:{i}")).collect();
        let opts = WorkerOptions::new(urls[0].clone(), 1);
        let seekers = Seekers {
            clients: urls
                .iter()
                .map(|u| client_for(u, &opts).expect("client"))
                .collect(),
            urls,
            current: std::sync::atomic::AtomicUsize::new(0),
        };
        assert_eq!(seekers.current().0, 0);
        assert_eq!(seekers.next_after(0), 1);
        // The heartbeat task failing on the seeker already left does not
        // skip the one the worker has just moved to.
        assert_eq!(seekers.next_after(0), 1);
        assert_eq!(seekers.current().0, 1);
        assert_eq!(seekers.next_after(1), 2);
        assert_eq!(seekers.next_after(2), 0);
        assert_eq!(
            seekers.all(),
            "http://127.0.0.1:1, http://127.0.0.1:2, http://127.0.0.1:3"
        );
    }

    struct Panics;
    impl Evaluate for Panics {
        fn identity(&self) -> seeker_model::job::Identity {
            seeker_model::job::bench_identity()
        }

        fn evaluate(&self, _job: &JobSpec) -> Result<Metrics, String> {
            panic!("boom")
        }
    }

    struct NotFinite;
    impl Evaluate for NotFinite {
        fn identity(&self) -> seeker_model::job::Identity {
            seeker_model::job::bench_identity()
        }

        fn evaluate(&self, _job: &JobSpec) -> Result<Metrics, String> {
            Ok([("fuel_l".to_string(), f64::NAN)].into_iter().collect())
        }
    }

    #[test]
    fn panics_and_non_finite_metrics_become_failures() {
        let job = JobSpec {
            job_id: 1,
            lease_id: "l".into(),
            design: Design::new(),
            tests: vec![],
        };
        match evaluate_guarded(&Panics, &job) {
            Outcome::Failed(msg) => assert_eq!(msg, "the evaluator panicked"),
            _ => panic!("a panic must become a failure"),
        }
        match evaluate_guarded(&NotFinite, &job) {
            Outcome::Failed(msg) => assert!(msg.contains("fuel_l"), "{msg}"),
            _ => panic!("NaN must become a failure"),
        }
    }
}
