//! The coordinator: the run's rules over the store, shared by the gRPC
//! services. It validates what workers send, leases jobs, sweeps expired
//! leases, enforces the attempts limit, applies the constraint verdict and
//! hands every accepted batch to the incremental archive (the Pareto filter)
//! whose changes it persists as the surviving set.
//!
//! `Admit` (constraints) and `Archive` (the incremental Pareto filter) are the
//! seams through which the space's constraints and the `seeker-filter` crate
//! plug in; by default every result is admitted and no archive is kept.
//!
//! Putting a run together:
//!
//! ```no_run
//! # async fn run() -> Result<(), Box<dyn std::error::Error>> {
//! use std::sync::Arc;
//! use seeker_coordinator::{Coordinator, CoordinatorConfig, now_ms, serve};
//! use seeker_model::job::{Design, DesignValue};
//! use seeker_store::{AnyStore, RunMeta, Store};
//!
//! let store = AnyStore::open("fmtv-space.db").await?;
//! let meta = RunMeta {
//!     space_digest: "sha256 of the space file".into(),
//!     spec: "the resolved space, for the workers' evaluator".into(),
//!     tests: vec!["grade_60pct".into()],
//!     metric_names: vec!["fuel_onroad_l_per_100km".into()],
//! };
//! store.init_run(&meta, now_ms()).await?;
//! // A lazy enumeration: (job id, design) in a stable order, so a restart
//! // can replay it and only the missing ids are added.
//! let designs = (0..1_000_000u64).map(|i| {
//!     let mut d = Design::new();
//!     d.insert("axle_ratio".into(), DesignValue::Number(9.0 + 0.4 * (i % 5) as f64));
//!     (i, d)
//! });
//! store.insert_jobs(designs).await?;
//! let core = Arc::new(Coordinator::new(store, CoordinatorConfig::default()).await?);
//! core.mark_enumeration_complete().await?;
//! let listener = tokio::net::TcpListener::bind("0.0.0.0:50051").await?;
//! serve(listener, core, None, async {
//!     let _ = tokio::signal::ctrl_c().await;
//! })
//! .await?;
//! # Ok(())
//! # }
//! ```

pub mod auth;
mod checks;
pub mod error;
mod expiry;
mod heartbeat_budget;
mod idle;
pub mod pages;
mod quarantine;
mod refused;
pub mod server;
mod services;
pub mod standby;

use std::collections::{BTreeSet, HashSet, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, RwLock};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

pub use checks::{CheckPolicy, spot_check_status};
pub use error::SeekerError;
pub use server::{ServeError, ServeOptions, check_tls, serve, serve_with};

use seeker_model::job::{Metrics, design_to_proto};
use seeker_proto as proto;
use seeker_store::{
    Completion, Counts, ExpireOutcome, FailureOutcome, RunControl, Store, StoreError, Verdict,
};

/// How long a failure message from a worker may be, in characters; longer
/// ones are cut so a runaway message cannot bloat the table.
const MAX_ERROR_CHARS: usize = 4000;

/// The most leases one heartbeat may name: each is a statement on the
/// store's connection, and a worker holds one per lease call in flight, a
/// handful.
pub const MAX_HEARTBEAT_LEASES: usize = 1024;

/// How many leases a heartbeat may name before the seeker counts what the
/// worker holds: an honest worker holds one lease per lease call in flight
/// (two or three), and names a few more only when some were just lost.
pub const FREE_HEARTBEAT_LEASES: usize = 16;

/// The longest lease id accepted, in bytes: the seeker's own are UUIDs of
/// 36 characters, so a longer one cannot be a lease and would only be
/// carried into statements and echoed back.
pub const MAX_LEASE_ID_BYTES: usize = 64;

/// The longest metric name accepted, in bytes; the space's are a test name
/// and a metric name, some 40 characters.
pub const MAX_METRIC_NAME_BYTES: usize = 256;

/// The most metrics one result may carry when the space names none to check
/// them against; a space's tests produce about 60.
pub const MAX_METRICS_PER_RESULT: usize = 1024;

/// The most evaluation threads a worker may declare: past any machine's
/// cores, and the number the lease size is computed from.
pub const MAX_WORKER_THREADS: u32 = 65_536;

/// The longest worker name kept, in characters; longer ones are cut.
const MAX_WORKER_NAME_CHARS: usize = 200;

/// The window over which the completion rate is measured.
const RATE_WINDOW: Duration = Duration::from_secs(10);

/// The coordinator's tunables.
#[derive(Debug, Clone)]
pub struct CoordinatorConfig {
    /// A lease's time to live; workers heartbeat well within it.
    pub lease_ttl: Duration,
    /// How often expired leases are swept back into the queue.
    pub sweep_interval: Duration,
    /// Failed attempts (failure reports and expired leases) after which a job
    /// is failed for good.
    pub max_attempts: u32,
    /// The most jobs handed out by one lease.
    pub max_lease_batch: u32,
    /// The most results accepted in one completion.
    pub max_complete_batch: usize,
    /// What a worker is told to wait when nothing is pending.
    pub retry_after: Duration,
    /// How long a connection may send nothing before it is closed; the
    /// server pings every third of it, so only a silent peer reaches it.
    pub idle_timeout: Duration,
    /// Which results are evaluated a second time by another worker
    /// (`checks.rs`).
    pub spot_checks: CheckPolicy,
}

impl Default for CoordinatorConfig {
    fn default() -> Self {
        Self {
            lease_ttl: Duration::from_secs(30),
            sweep_interval: Duration::from_secs(5),
            max_attempts: 3,
            max_lease_batch: 4096,
            max_complete_batch: 10_000,
            retry_after: Duration::from_millis(500),
            // Well past a worker's heartbeat interval (a third of the lease
            // lifetime of 30 s) and the server's pings (20 s).
            idle_timeout: Duration::from_secs(60),
            spot_checks: CheckPolicy::default(),
        }
    }
}

/// Decides whether a result satisfies the space's constraints.
pub trait Admit: Send + Sync + 'static {
    /// The verdict on one result.
    fn verdict(&self, metrics: &Metrics) -> Verdict;
}

/// Admits every result: the behaviour when the space has no constraints.
#[derive(Debug, Clone, Copy, Default)]
pub struct AdmitAll;

impl Admit for AdmitAll {
    fn verdict(&self, _metrics: &Metrics) -> Verdict {
        Verdict::Done
    }
}

/// A change of the surviving set.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SurvivorChange {
    /// Jobs that entered the set.
    pub insert: Vec<u64>,
    /// Jobs that left it.
    pub delete: Vec<u64>,
}

/// The incremental Pareto archive: offered every batch of newly accepted,
/// feasible results as it arrives, it answers how the surviving set changed.
/// Batches are offered one at a time, in the order their changes are
/// persisted. After a restart the caller rebuilds it from the stored results
/// (`Store::results_page`) before serving.
pub trait Archive: Send + 'static {
    /// Offers a batch of `(job id, metrics)`.
    fn offer(&mut self, batch: &[(u64, Metrics)]) -> SurvivorChange;

    /// Empties the archive, for a rebuild from the stored results.
    fn reset(&mut self);

    /// The job ids of the archive's members.
    fn members(&self) -> Vec<u64>;
}

/// Completions counted over the recent window, for the rate in `Status`.
#[derive(Debug)]
struct RateWindow {
    started: Instant,
    events: VecDeque<(Instant, u64)>,
}

impl RateWindow {
    fn record(&mut self, now: Instant, n: u64) {
        self.events.push_back((now, n));
        self.prune(now);
    }

    fn prune(&mut self, now: Instant) {
        while let Some((t, _)) = self.events.front() {
            if now.duration_since(*t) > RATE_WINDOW {
                self.events.pop_front();
            } else {
                break;
            }
        }
    }

    fn rate_per_s(&mut self, now: Instant) -> f64 {
        self.prune(now);
        let span = now
            .duration_since(self.started)
            .min(RATE_WINDOW)
            .as_secs_f64();
        if span <= 0.0 {
            return 0.0;
        }
        self.events.iter().map(|(_, n)| *n as f64).sum::<f64>() / span
    }
}

/// Refuses an id past what the store can hold: a caller's mistake, so
/// `INVALID_ARGUMENT`, found before the store would see it.
fn check_id(what: &str, id: u64) -> Result<(), SeekerError> {
    if id > seeker_store::MAX_ID {
        return Err(SeekerError::InvalidArgument(format!(
            "{what} id {id} is out of range: ids are at most {}",
            seeker_store::MAX_ID
        )));
    }
    Ok(())
}

/// Refuses an empty lease id or one longer than any the seeker hands out;
/// `whose` says which part of the request carried it.
fn check_lease_id(lease_id: &str, whose: &str) -> Result<(), SeekerError> {
    if lease_id.is_empty() {
        return Err(SeekerError::InvalidArgument(format!(
            "{whose} has no lease id"
        )));
    }
    if lease_id.len() > MAX_LEASE_ID_BYTES {
        return Err(SeekerError::InvalidArgument(format!(
            "{whose} names a lease id of {} bytes; lease ids are at most {MAX_LEASE_ID_BYTES}",
            lease_id.len()
        )));
    }
    Ok(())
}

/// Milliseconds since the Unix epoch.
pub fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// The coordinator of one run.
pub struct Coordinator<S: Store> {
    store: S,
    config: CoordinatorConfig,
    spec: String,
    tests: Vec<String>,
    metric_names: BTreeSet<String>,
    control: Mutex<RunControl>,
    enumeration_complete: std::sync::atomic::AtomicBool,
    /// The space's candidates, for the enumeration's progress in `Status`;
    /// 0 when the caller did not say.
    candidates: AtomicU64,
    /// A guided search's progress, for `Status`; none for a grid.
    search: Mutex<Option<seeker_model::search_progress::SharedProgress>>,
    known_workers: RwLock<HashSet<u64>>,
    /// The evaluator the run admits, when the caller said
    /// ([`Coordinator::with_evaluator`]); `None` admits any.
    evaluator: Option<seeker_model::job::Identity>,
    /// Each worker's budget of heartbeats.
    heartbeats: Mutex<heartbeat_budget::HeartbeatBudget>,
    /// The key this coordinator gives its own local workers (a fresh
    /// UUID), recorded with them so that the next seeker of the run can
    /// release what they held when this process dies.
    local_key: String,
    /// Registrations refused for their evaluator, by worker name and
    /// reason, for `Status`.
    refused: Mutex<refused::RefusedWorkers>,
    /// The quarantined workers and why, kept with the quarantine table,
    /// and the workers whose results have fitted the run's metrics.
    quarantined: quarantine::QuarantineCache,
    /// The spot-check leases this coordinator handed out.
    check_leases: checks::CheckLeases,
    /// Completions being recorded now: a completion settles its jobs before
    /// it chooses their checks, so the run is not over while one is.
    completing: AtomicU64,
    admit: Box<dyn Admit>,
    archive: Option<tokio::sync::Mutex<Box<dyn Archive>>>,
    rate: Mutex<RateWindow>,
    /// Counters since this process started, for the metrics endpoint.
    completions_total: AtomicU64,
    lease_expiries_total: AtomicU64,
    retries_total: AtomicU64,
}

/// What `lease` returns: the jobs and what to tell the worker.
#[derive(Debug, Clone, PartialEq)]
pub struct LeaseReply {
    /// The jobs, wire form.
    pub jobs: Vec<proto::Job>,
    /// The run's state.
    pub run_state: proto::RunState,
    /// How long to wait before asking again when `jobs` is empty.
    pub retry_after_ms: u32,
}

/// Counts a completion in flight for as long as it lives, whichever way
/// the completion ends.
struct InFlight<'a>(&'a AtomicU64);

impl<'a> InFlight<'a> {
    fn enter(n: &'a AtomicU64) -> Self {
        n.fetch_add(1, Ordering::SeqCst);
        Self(n)
    }
}

impl Drop for InFlight<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // A poisoned lock only means another handler panicked mid-update of a
    // counter or cache; the data is still usable.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// A run's state from what the job table says: cancelled, finished once
/// every candidate is enumerated and settled, else paused or running.
pub fn run_state(
    control: RunControl,
    enumeration_complete: bool,
    counts: Option<&Counts>,
) -> proto::RunState {
    match control {
        RunControl::Cancelled => proto::RunState::Cancelled,
        _ if enumeration_complete && counts.is_some_and(Counts::all_settled) => {
            proto::RunState::Finished
        }
        RunControl::Paused => proto::RunState::Paused,
        RunControl::Running => proto::RunState::Running,
    }
}

impl<S: Store> Coordinator<S> {
    /// A coordinator over the run stored in `store`.
    pub async fn new(store: S, config: CoordinatorConfig) -> Result<Self, SeekerError> {
        let info = store.run_info().await?.ok_or(SeekerError::NoRun)?;
        if config.max_attempts == 0 {
            return Err(SeekerError::InvalidArgument(
                "max_attempts must be at least 1".into(),
            ));
        }
        let core = Self {
            store,
            spec: info.meta.spec,
            tests: info.meta.tests,
            metric_names: info.meta.metric_names.into_iter().collect(),
            control: Mutex::new(info.control),
            enumeration_complete: std::sync::atomic::AtomicBool::new(info.enumeration_complete),
            candidates: AtomicU64::new(0),
            search: Mutex::new(None),
            known_workers: RwLock::new(HashSet::new()),
            evaluator: None,
            local_key: uuid::Uuid::new_v4().to_string(),
            heartbeats: Mutex::new(heartbeat_budget::HeartbeatBudget::new(config.lease_ttl)),
            refused: Mutex::new(refused::RefusedWorkers::default()),
            quarantined: quarantine::QuarantineCache::default(),
            check_leases: checks::CheckLeases::default(),
            completing: AtomicU64::new(0),
            admit: Box::new(AdmitAll),
            archive: None,
            rate: Mutex::new(RateWindow {
                started: Instant::now(),
                events: VecDeque::new(),
            }),
            completions_total: AtomicU64::new(0),
            lease_expiries_total: AtomicU64::new(0),
            retries_total: AtomicU64::new(0),
            config,
        };
        core.load_quarantine().await?;
        Ok(core)
    }

    /// Admits only workers that declare `evaluator` at registration: the
    /// run's own (the simulator of this build, or the bench evaluator of a
    /// run that asked for it). Without it any worker is admitted, which
    /// only tests of the coordinator alone rely on.
    pub fn with_evaluator(mut self, evaluator: seeker_model::job::Identity) -> Self {
        self.evaluator = Some(evaluator);
        self
    }

    /// The key to give this process's own local workers
    /// (`WorkerOptions::local_key`).
    pub fn local_key(&self) -> &str {
        &self.local_key
    }

    /// Puts back in the queue, uncharged, every job that the local workers
    /// of an earlier seeker process of this run held: they died with it
    /// (a crash, a SIGKILL, a lost run), so their leases would only run
    /// out and charge each job an attempt for the seeker's fault. Called
    /// once the run is this process's, before serving; returns how many.
    pub async fn release_dead_local_leases(&self) -> Result<u64, SeekerError> {
        let n = self
            .store
            .release_dead_local_leases(&self.local_key)
            .await?;
        if n > 0 {
            tracing::info!(
                jobs = n,
                "put back the jobs an earlier seeker's own workers held, no attempt charged"
            );
        }
        // Only the seeker that leased a check knows its lease is a check's.
        let checks = self.store.release_check_leases().await?;
        if checks > 0 {
            tracing::info!(
                checks,
                "opened again the spot checks an earlier seeker had leased"
            );
        }
        Ok(n)
    }

    /// Uses `admit` for the constraint verdict.
    pub fn with_admit(mut self, admit: impl Admit) -> Self {
        self.admit = Box::new(admit);
        self
    }

    /// Offers every accepted, feasible batch to `archive` and persists its
    /// changes as the surviving set.
    pub fn with_archive(mut self, archive: impl Archive) -> Self {
        self.archive = Some(tokio::sync::Mutex::new(Box::new(archive)));
        self
    }

    /// The store.
    pub fn store(&self) -> &S {
        &self.store
    }

    /// The configuration.
    pub fn config(&self) -> &CoordinatorConfig {
        &self.config
    }

    /// The run's spec, as workers receive it at registration.
    pub fn spec(&self) -> &str {
        &self.spec
    }

    /// Records, after the enumerator has inserted every job, that the run can
    /// finish once they are all settled.
    pub async fn mark_enumeration_complete(&self) -> Result<(), SeekerError> {
        self.store.set_enumeration_complete().await?;
        self.enumeration_complete
            .store(true, std::sync::atomic::Ordering::SeqCst);
        Ok(())
    }

    fn ttl_ms(&self) -> i64 {
        i64::try_from(self.config.lease_ttl.as_millis()).unwrap_or(i64::MAX)
    }

    fn control(&self) -> RunControl {
        *lock(&self.control)
    }

    /// Tells `Status` how many candidates the space has, so that it can
    /// show how far the enumeration is.
    pub fn set_candidates(&self, candidates: u64) {
        self.candidates.store(candidates, Ordering::Relaxed);
    }

    /// Tells `Status` where a guided search reports its progress.
    pub fn set_search_progress(&self, progress: seeker_model::search_progress::SharedProgress) {
        *lock(&self.search) = Some(progress);
    }

    /// Whether the run has been cancelled (by a Cancel call, now or in an
    /// earlier start); a cancelled run stays cancelled.
    pub fn is_cancelled(&self) -> bool {
        self.control() == RunControl::Cancelled
    }

    async fn check_worker(&self, worker_id: u64) -> Result<(), SeekerError> {
        check_id("worker", worker_id)?;
        self.refuse_quarantined(worker_id)?;
        if self
            .known_workers
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .contains(&worker_id)
        {
            return Ok(());
        }
        // After a restart the workers are in the table but not the cache.
        if self.store.worker_exists(worker_id).await? {
            self.known_workers
                .write()
                .unwrap_or_else(|e| e.into_inner())
                .insert(worker_id);
            Ok(())
        } else {
            Err(SeekerError::UnknownWorker(worker_id))
        }
    }

    /// Picks up an enumeration finished through the store directly rather
    /// than through `mark_enumeration_complete`; once set the flag never
    /// clears, so the read stops then.
    async fn refresh_enumeration_flag(&self) -> Result<(), SeekerError> {
        use std::sync::atomic::Ordering;
        if !self.enumeration_complete.load(Ordering::SeqCst)
            && self
                .store
                .run_info()
                .await?
                .is_some_and(|r| r.enumeration_complete)
        {
            self.enumeration_complete.store(true, Ordering::SeqCst);
        }
        Ok(())
    }

    /// The enumeration flag, then the counts, in that order. The flag is
    /// set only after the last job is inserted, so counts read after a set
    /// flag hold every job; counts read before it could miss the last
    /// chunk and, beside a flag read after, make a run look finished while
    /// that chunk waits. Everything that decides from both reads them here.
    pub async fn flag_then_counts(&self) -> Result<(bool, Counts), SeekerError> {
        self.refresh_enumeration_flag().await?;
        let complete = self.enumeration_complete.load(Ordering::SeqCst);
        let counts = self.store.counts().await?;
        Ok((complete, counts))
    }

    /// Whether the run is over (every candidate enumerated and settled,
    /// every spot check closed), with the counts it was decided from.
    pub async fn finished(&self) -> Result<(bool, Counts), SeekerError> {
        let (complete, counts) = self.flag_then_counts().await?;
        // In this order: every completion that settled a job counted above
        // entered before its commit, so once none is in flight, its checks
        // are in the table the next read sees.
        let over = complete
            && counts.all_settled()
            && self.completing.load(Ordering::SeqCst) == 0
            && self.checks_closed(&counts).await?;
        Ok((over, counts))
    }

    fn derive_state(&self, counts: Option<&Counts>) -> proto::RunState {
        run_state(
            self.control(),
            self.enumeration_complete
                .load(std::sync::atomic::Ordering::SeqCst),
            counts,
        )
    }

    /// Registers a worker: its id, the lease TTL in ms and the run's spec.
    pub async fn register(
        &self,
        name: &str,
        threads: u32,
        evaluator: Option<&seeker_model::job::Identity>,
        local_key: &str,
    ) -> Result<(u64, u32, String), SeekerError> {
        if threads == 0 {
            return Err(SeekerError::InvalidArgument(
                "threads must be at least 1".into(),
            ));
        }
        if threads > MAX_WORKER_THREADS {
            return Err(SeekerError::InvalidArgument(format!(
                "threads must be at most {MAX_WORKER_THREADS}, got {threads}"
            )));
        }
        let name = if name.trim().is_empty() {
            "unnamed"
        } else {
            name.trim()
        };
        let name: String = name.chars().take(MAX_WORKER_NAME_CHARS).collect();
        // Before the worker is written: a refused worker holds no id.
        if let Some(run) = &self.evaluator
            && let Some(reason) = seeker_model::job::identity_difference(run, evaluator)
        {
            tracing::warn!(name = %name, %reason, "worker refused");
            lock(&self.refused).record(&name, &reason, now_ms());
            return Err(SeekerError::OtherEvaluator(reason));
        }
        let id = self.store.register_worker(&name, threads, now_ms()).await?;
        // Constant-time: the key is what tells this process's own workers
        // from any other.
        if !local_key.is_empty()
            && bool::from(subtle::ConstantTimeEq::ct_eq(
                local_key.as_bytes(),
                self.local_key.as_bytes(),
            ))
        {
            self.store.mark_local(id, &self.local_key).await?;
        }
        self.known_workers
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .insert(id);
        tracing::info!(worker_id = id, name = %name, threads, "worker registered");
        let ttl = u32::try_from(self.config.lease_ttl.as_millis()).unwrap_or(u32::MAX);
        Ok((id, ttl, self.spec.clone()))
    }

    /// Leases up to `max_jobs` (capped by the configuration) to a worker.
    pub async fn lease(&self, worker_id: u64, max_jobs: u32) -> Result<LeaseReply, SeekerError> {
        if max_jobs == 0 {
            return Err(SeekerError::InvalidArgument(
                "max_jobs must be at least 1".into(),
            ));
        }
        self.check_worker(worker_id).await?;
        let retry_after_ms = u32::try_from(self.config.retry_after.as_millis()).unwrap_or(u32::MAX);
        if self.control() != RunControl::Running {
            return Ok(LeaseReply {
                jobs: Vec::new(),
                run_state: self.derive_state(None),
                retry_after_ms,
            });
        }
        let max = max_jobs.min(self.config.max_lease_batch);
        // Checks first: they are few, and a run waits for them at its end.
        let mut jobs = self.lease_checks(worker_id, max).await?;
        let rest = max.saturating_sub(u32::try_from(jobs.len()).unwrap_or(u32::MAX));
        if rest > 0 {
            let lease = self
                .store
                .lease(worker_id, rest, now_ms(), self.ttl_ms())
                .await?;
            jobs.extend(lease.jobs.iter().map(|j| proto::Job {
                job_id: j.job_id,
                lease_id: lease.lease_id.clone(),
                design: design_to_proto(&j.design),
                tests: self.tests.clone(),
            }));
        }
        self.release_if_quarantined(worker_id).await?;
        if jobs.is_empty() {
            // Only now is it worth counting: the run may be over.
            let (over, counts) = self.finished().await?;
            return Ok(LeaseReply {
                jobs: Vec::new(),
                run_state: run_state(self.control(), over, Some(&counts)),
                retry_after_ms,
            });
        }
        Ok(LeaseReply {
            jobs,
            run_state: proto::RunState::Running,
            retry_after_ms: 0,
        })
    }

    /// Extends a worker's leases; returns the lost ones and the run state.
    pub async fn heartbeat(
        &self,
        worker_id: u64,
        lease_ids: &[String],
    ) -> Result<(Vec<String>, proto::RunState), SeekerError> {
        if lease_ids.len() > MAX_HEARTBEAT_LEASES {
            return Err(SeekerError::InvalidArgument(format!(
                "a heartbeat may name at most {MAX_HEARTBEAT_LEASES} leases, this one names {}",
                lease_ids.len()
            )));
        }
        for id in lease_ids {
            check_lease_id(id, "a heartbeat")?;
        }
        self.check_worker(worker_id).await?;
        // Before the database: a flood costs a map lookup, not a statement.
        let admitted = {
            let mut budget = lock(&self.heartbeats);
            let interval = budget.interval();
            budget
                .admit(worker_id, Instant::now())
                .map_err(|wait| (interval, wait))
        };
        if let Err((interval, wait)) = admitted {
            // The refusal waits until the next heartbeat would be admitted
            // (at most the budget's interval): a client that heartbeats in
            // a loop, awaiting each answer, then sends one a few seconds
            // instead of hundreds a second, each a message to decode.
            tokio::time::sleep(wait.min(interval)).await;
            return Err(SeekerError::TooFrequent(format!(
                "worker {worker_id} heartbeats more often than once every {:.1} s (with a burst of {}); this one was held {:.1} s and refused",
                interval.as_secs_f64(),
                heartbeat_budget::HEARTBEAT_BURST,
                wait.min(interval).as_secs_f64()
            )));
        }
        // Each named lease is a statement: past a few, the worker must hold
        // about as many as it names, which one count tells.
        if lease_ids.len() > FREE_HEARTBEAT_LEASES {
            let held = self.store.held_leases(worker_id).await?;
            let allowed = usize::try_from(held)
                .unwrap_or(usize::MAX)
                .saturating_add(FREE_HEARTBEAT_LEASES);
            if lease_ids.len() > allowed {
                return Err(SeekerError::InvalidArgument(format!(
                    "a heartbeat of worker {worker_id} names {} leases, and it holds {held}:                      a heartbeat names the leases its worker holds (at most {FREE_HEARTBEAT_LEASES} more)",
                    lease_ids.len()
                )));
            }
        }
        let lost = self
            .store
            .heartbeat(worker_id, lease_ids, now_ms(), self.ttl_ms())
            .await?;
        Ok((lost, self.derive_state(None)))
    }

    /// Checks a batch of results before anything is stored: any defect
    /// refuses the whole batch.
    fn validate(&self, results: &[proto::JobResult]) -> Result<(), SeekerError> {
        if results.is_empty() {
            return Err(SeekerError::InvalidArgument(
                "a completion must carry at least one result".into(),
            ));
        }
        if results.len() > self.config.max_complete_batch {
            return Err(SeekerError::InvalidArgument(format!(
                "a completion may carry at most {} results, this one has {}",
                self.config.max_complete_batch,
                results.len()
            )));
        }
        let mut seen = HashSet::with_capacity(results.len());
        for r in results {
            let id = r.job_id;
            check_id("job", id)?;
            if !seen.insert(id) {
                return Err(SeekerError::InvalidArgument(format!(
                    "job {id} appears twice in one completion"
                )));
            }
            check_lease_id(&r.lease_id, &format!("the result for job {id}"))?;
            if r.metrics.is_empty() {
                return Err(SeekerError::InvalidArgument(format!(
                    "the result for job {id} has no metrics"
                )));
            }
            // A space's own metric names bound a result already (any other
            // name is refused below); without them, a count does.
            if self.metric_names.is_empty() && r.metrics.len() > MAX_METRICS_PER_RESULT {
                return Err(SeekerError::InvalidArgument(format!(
                    "the result for job {id} has {} metrics; at most {MAX_METRICS_PER_RESULT} are accepted",
                    r.metrics.len()
                )));
            }
            for (name, value) in &r.metrics {
                if name.len() > MAX_METRIC_NAME_BYTES {
                    return Err(SeekerError::InvalidArgument(format!(
                        "the result for job {id} has a metric name of {} bytes, more than the \
                         {MAX_METRIC_NAME_BYTES} accepted: `{}`",
                        name.len(),
                        error::clip(name, 64)
                    )));
                }
                if !value.is_finite() {
                    return Err(SeekerError::InvalidArgument(format!(
                        "the result for job {id}: metric `{name}` is {value}, not a finite number"
                    )));
                }
                if !self.metric_names.is_empty() && !self.metric_names.contains(name) {
                    return Err(SeekerError::InvalidArgument(format!(
                        "the result for job {id} has metric `{name}`, which the space does not define"
                    )));
                }
            }
            if let Some(missing) = self
                .metric_names
                .iter()
                .find(|m| !r.metrics.contains_key(*m))
            {
                return Err(SeekerError::InvalidArgument(format!(
                    "the result for job {id} lacks metric `{missing}`"
                )));
            }
        }
        Ok(())
    }

    /// Records a batch of results. A malformed batch is refused whole; a
    /// well-formed one has each result accepted if its lease is current. If
    /// none is accepted the call fails with `NotLeased` (and changed nothing).
    pub async fn complete(
        &self,
        worker_id: u64,
        results: &[proto::JobResult],
    ) -> Result<proto::CompleteResponse, SeekerError> {
        let _in_flight = InFlight::enter(&self.completing);
        self.check_worker(worker_id).await?;
        if let Some(reason) = self.misfit(worker_id, results) {
            return Err(self.quarantine(worker_id, reason).await);
        }
        self.validate(results)?;
        let (checks, results): (Vec<&proto::JobResult>, Vec<&proto::JobResult>) = results
            .iter()
            .partition(|r| self.is_check_lease(&r.lease_id));
        let (checked, mut check_refusals) = if checks.is_empty() {
            (0, Vec::new())
        } else {
            self.complete_checks(worker_id, &checks).await?
        };
        if results.is_empty() {
            if let (0, Some(first)) = (checked, check_refusals.first()) {
                return Err(SeekerError::NotLeased(format!(
                    "the result for job {} was refused: {}",
                    first.job_id, first.reason
                )));
            }
            return Ok(proto::CompleteResponse {
                accepted: checked,
                refused: check_refusals,
            });
        }
        let completions: Vec<Completion> = results
            .iter()
            .map(|r| {
                let metrics: Metrics = r.metrics.iter().map(|(k, v)| (k.clone(), *v)).collect();
                Completion {
                    job_id: r.job_id,
                    lease_id: r.lease_id.clone(),
                    verdict: self.admit.verdict(&metrics),
                    metrics,
                }
            })
            .collect();
        let outcome = self
            .store
            .complete(worker_id, &completions, now_ms())
            .await?;
        if let (true, 0, Some((id, why))) = (
            outcome.accepted.is_empty(),
            checked,
            outcome.refused.first(),
        ) {
            let more = outcome.refused.len() - 1;
            let tail = if more > 0 {
                format!(" (and {more} more results refused)")
            } else {
                String::new()
            };
            return Err(SeekerError::NotLeased(format!(
                "the result for job {id} was refused: {why}{tail}"
            )));
        }
        lock(&self.rate).record(Instant::now(), outcome.accepted.len() as u64);
        self.completions_total
            .fetch_add(outcome.accepted.len() as u64, Ordering::Relaxed);
        let mut entered = Vec::new();
        if let Some(archive) = &self.archive {
            let accepted: HashSet<u64> = outcome.accepted.iter().copied().collect();
            let batch: Vec<(u64, Metrics)> = completions
                .into_iter()
                .filter(|c| c.verdict == Verdict::Done && accepted.contains(&c.job_id))
                .map(|c| (c.job_id, c.metrics))
                .collect();
            // Held across the store update so the persisted set follows
            // the archive's changes in the order they were made.
            let mut archive = archive.lock().await;
            if let Err(quarantined) = self.refuse_quarantined(worker_id) {
                // Convicted while this completion was stored: a rebuild
                // after the withdrawal may have run already, so these
                // results are withdrawn here and never offered.
                drop(archive);
                self.withdraw(worker_id).await?;
                return Err(quarantined);
            }
            if !batch.is_empty() {
                let change = archive.offer(&batch);
                tracing::debug!(offered = ?batch.iter().map(|(id, _)| *id).collect::<Vec<_>>(), insert = ?change.insert, delete = ?change.delete, "archive change");
                if !change.insert.is_empty() || !change.delete.is_empty() {
                    self.store
                        .update_survivors(&change.insert, &change.delete)
                        .await?;
                }
                entered = change.insert;
            }
        }
        self.choose_checks(worker_id, &outcome.accepted, &entered)
            .await?;
        check_refusals.extend(outcome.refused.iter().map(|(id, why)| proto::Refusal {
            job_id: *id,
            reason: why.to_string(),
        }));
        Ok(proto::CompleteResponse {
            accepted: u32::try_from(outcome.accepted.len())
                .unwrap_or(u32::MAX)
                .saturating_add(checked),
            refused: check_refusals,
        })
    }

    /// Records a failed attempt; true when the job is now failed for good.
    pub async fn report_failure(
        &self,
        worker_id: u64,
        job_id: u64,
        lease_id: &str,
        error: &str,
    ) -> Result<bool, SeekerError> {
        self.check_worker(worker_id).await?;
        check_id("job", job_id)?;
        check_lease_id(lease_id, &format!("the failure report for job {job_id}"))?;
        let error: String = if error.trim().is_empty() {
            "the worker reported a failure without a message".to_string()
        } else {
            error.chars().take(MAX_ERROR_CHARS).collect()
        };
        if self.is_check_lease(lease_id) {
            // A check that fails where the result it checks succeeded: open
            // again for another worker, or unchecked after the attempts.
            if self
                .store
                .fail_check(
                    worker_id,
                    job_id,
                    lease_id,
                    &error,
                    self.config.max_attempts,
                )
                .await?
            {
                return Ok(false);
            }
            return Err(SeekerError::NotLeased(format!(
                "the failure report for job {job_id} was refused: the check is not held under this lease"
            )));
        }
        match self
            .record_failure(worker_id, job_id, lease_id, &error)
            .await?
        {
            FailureOutcome::Requeued => {
                self.retries_total.fetch_add(1, Ordering::Relaxed);
                Ok(false)
            }
            FailureOutcome::Failed => Ok(true),
            FailureOutcome::Refused(why) => Err(SeekerError::NotLeased(format!(
                "the failure report for job {job_id} was refused: {why}"
            ))),
        }
    }

    /// Returns expired leases to the queue (or fails jobs out of attempts),
    /// charging attempts by the rule of failures (`expiry.rs`).
    pub async fn sweep(&self) -> Result<ExpireOutcome, StoreError> {
        let outcome = self.expire_by_rule(now_ms()).await?;
        let checks = self.store.expire_check_leases(now_ms()).await?;
        if checks > 0 {
            tracing::info!(checks, "spot checks whose lease expired are open again");
        }
        self.lease_expiries_total
            .fetch_add(outcome.requeued + outcome.failed, Ordering::Relaxed);
        self.retries_total
            .fetch_add(outcome.requeued, Ordering::Relaxed);
        if outcome != ExpireOutcome::default() {
            tracing::info!(
                requeued = outcome.requeued,
                failed = outcome.failed,
                "swept expired leases"
            );
        }
        Ok(outcome)
    }

    /// The run's metrics in the Prometheus text format: jobs by state, the
    /// archive's size and connected workers from the database (with the
    /// time the query took), completions, lease expiries and retries counted
    /// by this process since it started, and the recent completion rate.
    pub async fn prometheus(&self) -> Result<String, SeekerError> {
        let started = Instant::now();
        let counts = self.store.counts().await?;
        let db_latency = started.elapsed().as_secs_f64();
        let survivors = self.store.survivor_count().await?;
        let workers = self.store.workers().await?;
        let now = now_ms();
        let ttl = self.ttl_ms();
        let connected = workers
            .iter()
            .filter(|w| now.saturating_sub(w.last_heartbeat_ms) <= 2 * ttl)
            .count();
        let rate = lock(&self.rate).rate_per_s(Instant::now());
        let mut out = String::new();
        let mut metric = |name: &str, kind: &str, help: &str, lines: &[(String, f64)]| {
            out.push_str(&format!("# HELP {name} {help}\n# TYPE {name} {kind}\n"));
            for (labels, v) in lines {
                out.push_str(&format!("{name}{labels} {v}\n"));
            }
        };
        metric(
            "seeker_jobs",
            "gauge",
            "Jobs in the table by state.",
            &[
                ("pending", counts.pending),
                ("leased", counts.leased),
                ("done", counts.done),
                ("rejected", counts.rejected),
                ("failed", counts.failed),
            ]
            .map(|(s, n)| (format!("{{state=\"{s}\"}}"), n as f64)),
        );
        metric(
            "seeker_completions_total",
            "counter",
            "Results accepted by this seeker process.",
            &[(
                String::new(),
                self.completions_total.load(Ordering::Relaxed) as f64,
            )],
        );
        metric(
            "seeker_completions_per_second",
            "gauge",
            "Results accepted per second over the recent window.",
            &[(String::new(), rate)],
        );
        metric(
            "seeker_lease_expiries_total",
            "counter",
            "Leased jobs whose lease ran out, swept by this process.",
            &[(
                String::new(),
                self.lease_expiries_total.load(Ordering::Relaxed) as f64,
            )],
        );
        metric(
            "seeker_retries_total",
            "counter",
            "Jobs put back in the queue after a failure or an expired lease.",
            &[(
                String::new(),
                self.retries_total.load(Ordering::Relaxed) as f64,
            )],
        );
        metric(
            "seeker_connected_workers",
            "gauge",
            "Workers heard from within two lease lifetimes.",
            &[(String::new(), connected as f64)],
        );
        metric(
            "seeker_archive_size",
            "gauge",
            "Candidates in the surviving (Pareto) set.",
            &[(String::new(), survivors as f64)],
        );
        metric(
            "seeker_db_latency_seconds",
            "gauge",
            "Time the job-count query took.",
            &[(String::new(), db_latency)],
        );
        Ok(out)
    }

    /// The run's status.
    pub async fn status(&self) -> Result<proto::StatusResponse, SeekerError> {
        let (complete, counts) = self.flag_then_counts().await?;
        let over = complete && self.checks_closed(&counts).await?;
        let checks = self.check_status().await?;
        let survivors = self.store.survivor_count().await?;
        let workers = self.store.workers().await?;
        let rate = lock(&self.rate).rate_per_s(Instant::now());
        let mut quarantined = self.quarantine_reasons();
        Ok(proto::StatusResponse {
            run_state: run_state(self.control(), over, Some(&counts)) as i32,
            counts: Some(proto::Counts {
                pending: counts.pending,
                leased: counts.leased,
                done: counts.done,
                failed: counts.failed,
                rejected: counts.rejected,
            }),
            survivors,
            rate_per_s: rate,
            workers: workers
                .into_iter()
                .map(|w| proto::WorkerInfo {
                    worker_id: w.worker_id,
                    name: w.name,
                    threads: w.threads,
                    last_heartbeat_ms: w.last_heartbeat_ms,
                    quarantine_reason: quarantined.remove(&w.worker_id).unwrap_or_default(),
                })
                .collect(),
            enumeration_complete: complete,
            candidates: self.candidates.load(Ordering::Relaxed),
            search: lock(&self.search)
                .as_ref()
                .map(|p| seeker_model::search_progress::status(&lock(p))),
            refused_workers: lock(&self.refused).list(),
            checks: Some(checks),
        })
    }

    /// A page of the survivors after `after` (see [`pages`] for its bounds).
    pub async fn survivors(
        &self,
        after: Option<u64>,
        limit: u32,
    ) -> Result<proto::SurvivorsResponse, SeekerError> {
        let fetch = pages::rows(limit);
        let rows = self.store.survivors_page(after, fetch).await?;
        let (survivors, more) = pages::fill(rows, fetch, |r| proto::Survivor {
            job_id: r.job_id,
            design: design_to_proto(&r.design),
            metrics: r.metrics.into_iter().collect(),
        });
        Ok(proto::SurvivorsResponse { survivors, more })
    }

    /// A page of every recorded result after `after` (see [`pages`] for its
    /// bounds).
    pub async fn results(
        &self,
        after: Option<u64>,
        limit: u32,
    ) -> Result<proto::ResultsResponse, SeekerError> {
        let fetch = pages::rows(limit);
        let rows = self.store.results_page(after, fetch).await?;
        let (results, more) = pages::fill(rows, fetch, |r| proto::StoredResult {
            job_id: r.job_id,
            design: design_to_proto(&r.design),
            metrics: r.metrics.into_iter().collect(),
            state: r.state.as_str().to_string(),
        });
        Ok(proto::ResultsResponse { results, more })
    }

    /// Pauses, resumes or cancels the run. A cancelled run stays cancelled.
    pub async fn set_control(&self, control: RunControl) -> Result<(), SeekerError> {
        let current = self.control();
        if current == RunControl::Cancelled && control != RunControl::Cancelled {
            return Err(SeekerError::RunState(
                "the run is cancelled and cannot be paused or resumed".into(),
            ));
        }
        self.store.set_run_control(control).await?;
        *lock(&self.control) = control;
        Ok(())
    }
}
