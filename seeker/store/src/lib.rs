//! The run's database: every SQL statement of the seeker lives under this
//! module, behind the `Store` trait, with one implementation for SQLite (the
//! embedded default) and one for PostgreSQL. Migrations for each backend are
//! in `migrations/sqlite/` and `migrations/postgres/` at the repository root
//! and are applied when a store is opened.
//!
//! One database holds one run. Times are milliseconds since the Unix epoch,
//! passed in by the caller so that lease expiry can be tested without sleeping.
//!
//! Lease semantics, the same in both backends:
//! - `lease` moves up to `max` *pending* jobs, lowest id first, to `leased`
//!   under one new lease id with expiry `now + ttl`.
//! - `expire_leases` moves every leased job whose expiry has passed back to
//!   `pending`, counting the lost lease as a failed attempt, or to `failed`
//!   once the attempts are used up. An expired lease is counted as an attempt
//!   because a candidate that crashes or hangs its worker every time must not
//!   circulate for ever. The coordinator's sweeper settles them through
//!   [`Expiry`] instead, charging only by the rule of failures (a lease lost
//!   by a worker that failed the job before, while another present worker
//!   has not, or by a quarantined worker, is not charged).
//! - A completion, failure report or heartbeat is honoured while the job is
//!   still `leased` under the quoted lease id, *even if the expiry has passed
//!   but the sweeper has not yet run*: nobody else holds the job then, so
//!   accepting the result is safe and saves the work. Once the job has been
//!   swept or leased again the old lease is stale and is refused, changing
//!   nothing. A result is recorded at most once per job: a job leaves `leased`
//!   only once per lease, and the results table is unique on the job id.

mod checks;
mod expiry;
mod isolation;
pub mod owner;
mod paging;
mod postgres;
mod shared;
mod sqlite;

use std::future::Future;

pub use checks::{CheckOutcome, CheckReason, CheckSummary, MAX_CHECK_NOTES, SpotChecks};
pub use expiry::{ExpiredLease, Expiry, ExpiryDecision};
pub use isolation::{Isolation, QuarantinedWorker, present_workers};
pub use owner::{Acquired, Fence, Owner, OwnerClaim, Ownership};
pub use paging::Paging;
pub use postgres::PostgresStore;
pub use sqlite::SqliteStore;

use seeker_model::job::{Design, Metrics};

/// Rows per multi-row insert when enumerating jobs; well under SQLite's
/// 32,766 bound variables and PostgreSQL's 65,535.
pub const INSERT_CHUNK_ROWS: usize = 1000;

/// What can go wrong in the store. The messages may name database internals,
/// so they are for the seeker's log, never for a remote client.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The database refused or failed a statement or a connection.
    #[error("database error: {0}")]
    Database(#[from] sqlx::Error),
    /// A migration could not be applied.
    #[error("database migration failed: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    /// A row holds something this version of the seeker cannot read.
    #[error("corrupt row: {0}")]
    Corrupt(String),
    /// A caller named an id no row can have.
    #[error("id {0} is out of range: ids are at most {MAX_ID}")]
    IdOutOfRange(u64),
    /// The database holds a run of another space than the one being started.
    #[error("the database holds a run of another space (digest {found}, expected {expected})")]
    RunMismatch {
        /// The digest in the database.
        found: String,
        /// The digest of the space being started.
        expected: String,
    },
    /// A design that cannot be stored.
    #[error("invalid design: {0}")]
    InvalidDesign(String),
    /// A schema name that is not a plain lowercase identifier.
    #[error(
        "invalid schema name `{0}`: use lowercase letters, digits and underscores, starting with a letter"
    )]
    InvalidName(String),
    /// No run has been initialised in this database.
    #[error("the database holds no run")]
    NoRun,
    /// A write by a seeker whose ownership of the run has passed to another
    /// (see `owner.rs`): nothing was written.
    #[error(
        "this seeker no longer owns the run: its ownership (epoch {epoch}) has passed to another seeker"
    )]
    Fenced {
        /// The epoch this seeker held.
        epoch: u64,
    },
    /// The tables are not (all) there: a seeker is still creating them, or
    /// another version of the seeker made the file.
    #[error(
        "the database's tables are not those of this seeker version ({found} of {expected} migrations applied): it is still being created, or was made by another version"
    )]
    NotReady {
        /// Migrations recorded in the file.
        found: u64,
        /// Migrations this build has.
        expected: u64,
    },
    /// The database server cannot be reached or has no such database: what
    /// is wrong and what to do, in one line.
    #[error("{0}")]
    Unreachable(String),
}

/// Shorthand for store results.
pub type StoreResult<T> = Result<T, StoreError>;

/// The state of a job in the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JobState {
    /// Waiting to be leased.
    Pending,
    /// Held by a worker under a lease.
    Leased,
    /// Evaluated; its result is stored.
    Done,
    /// Failed on every attempt; its last error is stored.
    Failed,
    /// Evaluated, but its result violates a constraint of the space.
    Rejected,
}

impl JobState {
    /// The name stored in the `state` column.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Pending => "pending",
            Self::Leased => "leased",
            Self::Done => "done",
            Self::Failed => "failed",
            Self::Rejected => "rejected",
        }
    }

    /// Parses a `state` column.
    pub fn parse(s: &str) -> StoreResult<Self> {
        Ok(match s {
            "pending" => Self::Pending,
            "leased" => Self::Leased,
            "done" => Self::Done,
            "failed" => Self::Failed,
            "rejected" => Self::Rejected,
            other => return Err(StoreError::Corrupt(format!("unknown job state `{other}`"))),
        })
    }
}

/// The run state an operator controls; "finished" is derived from the counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunControl {
    /// Jobs are leased.
    Running,
    /// No new leases; outstanding ones may still complete.
    Paused,
    /// No new leases, for good.
    Cancelled,
}

impl RunControl {
    /// The name stored in the `run.state` column.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Running => "running",
            Self::Paused => "paused",
            Self::Cancelled => "cancelled",
        }
    }

    /// Parses a `run.state` column.
    pub fn parse(s: &str) -> StoreResult<Self> {
        Ok(match s {
            "running" => Self::Running,
            "paused" => Self::Paused,
            "cancelled" => Self::Cancelled,
            other => return Err(StoreError::Corrupt(format!("unknown run state `{other}`"))),
        })
    }
}

/// What describes a run, stored once when it starts.
#[derive(Debug, Clone, PartialEq)]
pub struct RunMeta {
    /// A digest of the space the run was started from; a restart on the same
    /// database must present the same digest.
    pub space_digest: String,
    /// The run's specification handed to each worker at registration
    /// (opaque to the coordinator).
    pub spec: String,
    /// The tests every job runs, in order.
    pub tests: Vec<String>,
    /// The metrics every result must carry, exactly; empty accepts any set.
    pub metric_names: Vec<String>,
}

/// A run's stored description with its current control state.
#[derive(Debug, Clone, PartialEq)]
pub struct RunInfo {
    /// What was stored at the start.
    pub meta: RunMeta,
    /// Running, paused or cancelled.
    pub control: RunControl,
    /// Whether every candidate of the space is in the job table.
    pub enumeration_complete: bool,
}

/// One job handed out by `lease`.
#[derive(Debug, Clone, PartialEq)]
pub struct LeasedJob {
    /// The job's id.
    pub job_id: u64,
    /// Its design.
    pub design: Design,
}

/// A batch of jobs leased together under one lease id.
#[derive(Debug, Clone, PartialEq)]
pub struct Lease {
    /// The lease id, quoted back on completion, failure and heartbeat.
    pub lease_id: String,
    /// When the lease expires unless extended, ms since the epoch.
    pub expires_ms: i64,
    /// The jobs, in ascending id order; empty when nothing was pending.
    pub jobs: Vec<LeasedJob>,
}

/// Whether an accepted result counts towards the run or was rejected by a
/// constraint of the space.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Satisfies the constraints: goes on to the Pareto filter.
    Done,
    /// Violates a constraint: stored but never a survivor.
    Rejected,
}

/// One result to record.
#[derive(Debug, Clone, PartialEq)]
pub struct Completion {
    /// The job.
    pub job_id: u64,
    /// The lease the worker held it under.
    pub lease_id: String,
    /// Its metrics.
    pub metrics: Metrics,
    /// Constraint verdict, decided by the coordinator before storing.
    pub verdict: Verdict,
}

/// Why a completion or failure report was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refusal {
    /// There is no such job.
    UnknownJob,
    /// The job is leased, but to another worker than the caller.
    OtherWorker,
    /// The job is not leased under the quoted lease: it was swept back to the
    /// queue, leased again, or already finished.
    NotLeased {
        /// The job's current state.
        state: JobState,
    },
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::UnknownJob => write!(f, "no such job"),
            Self::OtherWorker => write!(f, "the job is leased to another worker"),
            Self::NotLeased { state } => write!(
                f,
                "the job is not held under this lease (it is now {}): the lease expired or was superseded",
                state.as_str()
            ),
        }
    }
}

/// The outcome of recording a batch of results.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CompleteOutcome {
    /// The jobs whose results were recorded, in the order given.
    pub accepted: Vec<u64>,
    /// The jobs whose results were refused, with why; nothing changed for them.
    pub refused: Vec<(u64, Refusal)>,
}

/// The outcome of a failure report.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FailureOutcome {
    /// Back in the queue for another attempt.
    Requeued,
    /// Attempts used up: failed for good with the reported error.
    Failed,
    /// The report was refused (stale lease or unknown job); nothing changed.
    Refused(Refusal),
}

/// What one sweep of expired leases did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ExpireOutcome {
    /// Jobs returned to the queue.
    pub requeued: u64,
    /// Jobs whose attempts were used up.
    pub failed: u64,
}

/// Jobs by state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Waiting to be leased.
    pub pending: u64,
    /// Held by workers.
    pub leased: u64,
    /// Evaluated and feasible.
    pub done: u64,
    /// Failed for good.
    pub failed: u64,
    /// Evaluated but infeasible.
    pub rejected: u64,
}

impl Counts {
    /// All jobs in the table.
    pub fn total(&self) -> u64 {
        self.pending + self.leased + self.done + self.failed + self.rejected
    }

    /// Jobs with an outcome: done, rejected by a constraint, or failed.
    pub fn settled(&self) -> u64 {
        self.done + self.rejected + self.failed
    }

    /// Whether no job is waiting or in flight.
    pub fn all_settled(&self) -> bool {
        self.pending == 0 && self.leased == 0
    }
}

/// A registered worker.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WorkerRow {
    /// Its id.
    pub worker_id: u64,
    /// Its name.
    pub name: String,
    /// How many jobs it runs at once.
    pub threads: u32,
    /// Its last heartbeat (or registration), ms since the epoch.
    pub last_heartbeat_ms: i64,
}

/// A stored result with its job's design.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredResult {
    /// The job.
    pub job_id: u64,
    /// Its design.
    pub design: Design,
    /// Done or rejected.
    pub state: JobState,
    /// Its metrics.
    pub metrics: Metrics,
}

/// A job that failed for good.
#[derive(Debug, Clone, PartialEq)]
pub struct FailedJob {
    /// The job.
    pub job_id: u64,
    /// Its design.
    pub design: Design,
    /// How many attempts it used.
    pub attempts: u32,
    /// The last error reported.
    pub last_error: String,
}

/// The run's database. Every method is atomic: it either happens whole or
/// changes nothing. Worker isolation's part is in [`Isolation`], paged
/// reads in [`Paging`], the expiry rule's in [`Expiry`], spot checks' in
/// [`SpotChecks`].
pub trait Store: Isolation + Paging + Expiry + SpotChecks + Send + Sync + 'static {
    /// Stores the run's description if the database holds no run yet, and
    /// returns the stored run. A database holding a run with another
    /// `space_digest` is refused with `RunMismatch`.
    fn init_run(
        &self,
        meta: &RunMeta,
        now_ms: i64,
    ) -> impl Future<Output = StoreResult<RunInfo>> + Send;

    /// The stored run, if any.
    fn run_info(&self) -> impl Future<Output = StoreResult<Option<RunInfo>>> + Send;

    /// The evaluator the run's results are computed by, once recorded
    /// (migration 0007; only a migrated database has it, so only `seeker
    /// start` asks).
    fn run_evaluator(&self) -> impl Future<Output = StoreResult<Option<String>>> + Send;

    /// Records the run's evaluator if none is recorded yet; an evaluator
    /// already recorded is kept.
    fn record_run_evaluator(&self, evaluator: &str)
    -> impl Future<Output = StoreResult<()>> + Send;

    /// Sets the run's control state.
    fn set_run_control(&self, control: RunControl) -> impl Future<Output = StoreResult<()>> + Send;

    /// Records that every candidate is in the job table.
    fn set_enumeration_complete(&self) -> impl Future<Output = StoreResult<()>> + Send;

    /// Inserts jobs as `(id, design)` from a streamed enumeration, in chunks
    /// of `INSERT_CHUNK_ROWS`, holding one chunk in memory at a time. Ids that
    /// already exist are skipped, so an enumeration interrupted by a restart
    /// can simply be replayed. Returns how many rows were new.
    fn insert_jobs<I>(&self, jobs: I) -> impl Future<Output = StoreResult<u64>> + Send
    where
        I: IntoIterator<Item = (u64, Design)> + Send,
        I::IntoIter: Send;

    /// Registers a worker and returns its id.
    fn register_worker(
        &self,
        name: &str,
        threads: u32,
        now_ms: i64,
    ) -> impl Future<Output = StoreResult<u64>> + Send;

    /// Whether a worker id is registered.
    fn worker_exists(&self, worker_id: u64) -> impl Future<Output = StoreResult<bool>> + Send;

    /// Leases up to `max` pending jobs to `worker_id`, lowest ids first.
    fn lease(
        &self,
        worker_id: u64,
        max: u32,
        now_ms: i64,
        ttl_ms: i64,
    ) -> impl Future<Output = StoreResult<Lease>> + Send;

    /// Extends every lease in `lease_ids` that is still current to
    /// `now + ttl`, records the worker's heartbeat, and returns the lease ids
    /// that hold no leased job any more.
    fn heartbeat(
        &self,
        worker_id: u64,
        lease_ids: &[String],
        now_ms: i64,
        ttl_ms: i64,
    ) -> impl Future<Output = StoreResult<Vec<String>>> + Send;

    /// Returns expired leases to the queue (see the module comment).
    fn expire_leases(
        &self,
        now_ms: i64,
        max_attempts: u32,
    ) -> impl Future<Output = StoreResult<ExpireOutcome>> + Send;

    /// Records a batch of results in one transaction; each is accepted only
    /// if its job is leased under its lease id to `worker_id`.
    fn complete(
        &self,
        worker_id: u64,
        completions: &[Completion],
        now_ms: i64,
    ) -> impl Future<Output = StoreResult<CompleteOutcome>> + Send;

    /// Records a failed attempt of a job leased to `worker_id`: back to
    /// pending, or failed for good once `max_attempts` attempts have failed.
    fn report_failure(
        &self,
        worker_id: u64,
        job_id: u64,
        lease_id: &str,
        error: &str,
        max_attempts: u32,
    ) -> impl Future<Output = StoreResult<FailureOutcome>> + Send;

    /// Jobs by state.
    fn counts(&self) -> impl Future<Output = StoreResult<Counts>> + Send;

    /// The registered workers, by id.
    fn workers(&self) -> impl Future<Output = StoreResult<Vec<WorkerRow>>> + Send;

    /// Applies a change of the surviving set: adds `insert`, removes `delete`.
    fn update_survivors(
        &self,
        insert: &[u64],
        delete: &[u64],
    ) -> impl Future<Output = StoreResult<()>> + Send;

    /// The survivors with their designs and metrics, by job id.
    fn survivors(&self) -> impl Future<Output = StoreResult<Vec<StoredResult>>> + Send;

    /// How many survivors there are.
    fn survivor_count(&self) -> impl Future<Output = StoreResult<u64>> + Send;

    /// One page of all stored results with job id greater than `after`, by
    /// job id, at most `limit` rows: the way to export every result without
    /// holding them all in memory.
    fn results_page(
        &self,
        after: Option<u64>,
        limit: u32,
    ) -> impl Future<Output = StoreResult<Vec<StoredResult>>> + Send;

    /// The jobs that failed for good, by job id.
    fn failed_jobs(&self) -> impl Future<Output = StoreResult<Vec<FailedJob>>> + Send;
}

/// The largest id either database stores: ids are signed 64-bit there.
pub const MAX_ID: u64 = i64::MAX as u64;

/// Converts a job or worker id to the signed integer both databases store.
/// An id past that range comes from a caller, not from the database, so it
/// is [`StoreError::IdOutOfRange`], not corruption.
pub(crate) fn id_to_db(id: u64) -> StoreResult<i64> {
    i64::try_from(id).map_err(|_| StoreError::IdOutOfRange(id))
}

/// Converts a stored id back.
pub(crate) fn id_from_db(id: i64) -> StoreResult<u64> {
    u64::try_from(id).map_err(|_| StoreError::Corrupt(format!("negative id {id}")))
}

/// Parses a stored design.
pub(crate) fn parse_design(json: &str) -> StoreResult<Design> {
    serde_json::from_str(json).map_err(|e| StoreError::Corrupt(format!("design json: {e}")))
}

/// Parses stored metrics.
pub(crate) fn parse_metrics(json: &str) -> StoreResult<Metrics> {
    serde_json::from_str(json).map_err(|e| StoreError::Corrupt(format!("metrics json: {e}")))
}

/// Serializes a design for the job table, refusing a non-finite number (JSON
/// has none, so it would be stored as null and the job could never be read).
pub(crate) fn design_json(job_id: u64, design: &Design) -> StoreResult<String> {
    if let Some((name, value)) = design
        .iter()
        .find(|(_, v)| matches!(v, seeker_model::job::DesignValue::Number(x) if !x.is_finite()))
    {
        return Err(StoreError::InvalidDesign(format!(
            "job {job_id}: design variable `{name}` is {value:?}, not a finite number"
        )));
    }
    to_json(design)
}

/// Serializes a value that cannot fail to serialize (maps of strings and
/// numbers); a failure would be a bug, reported as corrupt data, not a panic.
pub(crate) fn to_json<T: serde::Serialize>(value: &T) -> StoreResult<String> {
    serde_json::to_string(value).map_err(|e| StoreError::Corrupt(format!("serializing: {e}")))
}

/// Parses a stored list of names.
pub(crate) fn parse_names(json: &str) -> StoreResult<Vec<String>> {
    serde_json::from_str(json).map_err(|e| StoreError::Corrupt(format!("name list json: {e}")))
}

/// A fresh lease id.
pub(crate) fn new_lease_id() -> String {
    uuid::Uuid::new_v4().to_string()
}

/// Either backend, chosen at run time from a database URL.
#[derive(Debug, Clone)]
pub enum AnyStore {
    /// A SQLite file (or memory).
    Sqlite(SqliteStore),
    /// A PostgreSQL database.
    Postgres(PostgresStore),
}

impl AnyStore {
    /// Opens `url`: `postgres://…`/`postgresql://…` for PostgreSQL,
    /// `sqlite:PATH` or a plain file path for SQLite (created if missing).
    /// Opens the database of a run that already exists, for reading: a
    /// SQLite file is neither created nor migrated, so that `seeker export`
    /// or `view` run while a seeker starts cannot race its migrations (SQLite
    /// migrations take no lock). PostgreSQL's migrations hold an advisory
    /// lock, so there opening is the same as [`AnyStore::open`].
    pub async fn open_existing(url: &str) -> StoreResult<Self> {
        match sqlite_path(url) {
            None => Ok(Self::Postgres(PostgresStore::connect(url).await?)),
            Some(path) => Ok(Self::Sqlite(
                SqliteStore::open_existing(std::path::Path::new(path)).await?,
            )),
        }
    }

    pub async fn open(url: &str) -> StoreResult<Self> {
        match sqlite_path(url) {
            None => Ok(Self::Postgres(PostgresStore::connect(url).await?)),
            Some(path) => Ok(Self::Sqlite(
                SqliteStore::open(std::path::Path::new(path)).await?,
            )),
        }
    }
}

/// The file of a SQLite URL (a bare path counts as one), or `None` for
/// PostgreSQL.
fn sqlite_path(url: &str) -> Option<&str> {
    if url.starts_with("postgres://") || url.starts_with("postgresql://") {
        None
    } else {
        Some(
            url.strip_prefix("sqlite://")
                .or_else(|| url.strip_prefix("sqlite:"))
                .unwrap_or(url),
        )
    }
}

/// Dispatches a call to whichever backend `self` is.
macro_rules! dispatch {
    ($self:ident, $s:ident => $call:expr) => {
        match $self {
            AnyStore::Sqlite($s) => $call.await,
            AnyStore::Postgres($s) => $call.await,
        }
    };
}

impl Store for AnyStore {
    async fn init_run(&self, meta: &RunMeta, now_ms: i64) -> StoreResult<RunInfo> {
        dispatch!(self, s => s.init_run(meta, now_ms))
    }
    async fn run_info(&self) -> StoreResult<Option<RunInfo>> {
        dispatch!(self, s => s.run_info())
    }
    async fn run_evaluator(&self) -> StoreResult<Option<String>> {
        dispatch!(self, s => s.run_evaluator())
    }
    async fn record_run_evaluator(&self, evaluator: &str) -> StoreResult<()> {
        dispatch!(self, s => s.record_run_evaluator(evaluator))
    }
    async fn set_run_control(&self, control: RunControl) -> StoreResult<()> {
        dispatch!(self, s => s.set_run_control(control))
    }
    async fn set_enumeration_complete(&self) -> StoreResult<()> {
        dispatch!(self, s => s.set_enumeration_complete())
    }
    async fn insert_jobs<I>(&self, jobs: I) -> StoreResult<u64>
    where
        I: IntoIterator<Item = (u64, Design)> + Send,
        I::IntoIter: Send,
    {
        dispatch!(self, s => s.insert_jobs(jobs))
    }
    async fn register_worker(&self, name: &str, threads: u32, now_ms: i64) -> StoreResult<u64> {
        dispatch!(self, s => s.register_worker(name, threads, now_ms))
    }
    async fn worker_exists(&self, worker_id: u64) -> StoreResult<bool> {
        dispatch!(self, s => s.worker_exists(worker_id))
    }
    async fn lease(
        &self,
        worker_id: u64,
        max: u32,
        now_ms: i64,
        ttl_ms: i64,
    ) -> StoreResult<Lease> {
        dispatch!(self, s => s.lease(worker_id, max, now_ms, ttl_ms))
    }
    async fn heartbeat(
        &self,
        worker_id: u64,
        lease_ids: &[String],
        now_ms: i64,
        ttl_ms: i64,
    ) -> StoreResult<Vec<String>> {
        dispatch!(self, s => s.heartbeat(worker_id, lease_ids, now_ms, ttl_ms))
    }
    async fn expire_leases(&self, now_ms: i64, max_attempts: u32) -> StoreResult<ExpireOutcome> {
        dispatch!(self, s => s.expire_leases(now_ms, max_attempts))
    }
    async fn complete(
        &self,
        worker_id: u64,
        completions: &[Completion],
        now_ms: i64,
    ) -> StoreResult<CompleteOutcome> {
        dispatch!(self, s => s.complete(worker_id, completions, now_ms))
    }
    async fn report_failure(
        &self,
        worker_id: u64,
        job_id: u64,
        lease_id: &str,
        error: &str,
        max_attempts: u32,
    ) -> StoreResult<FailureOutcome> {
        dispatch!(self, s => s.report_failure(worker_id, job_id, lease_id, error, max_attempts))
    }
    async fn counts(&self) -> StoreResult<Counts> {
        dispatch!(self, s => s.counts())
    }
    async fn workers(&self) -> StoreResult<Vec<WorkerRow>> {
        dispatch!(self, s => s.workers())
    }
    async fn update_survivors(&self, insert: &[u64], delete: &[u64]) -> StoreResult<()> {
        dispatch!(self, s => s.update_survivors(insert, delete))
    }
    async fn survivors(&self) -> StoreResult<Vec<StoredResult>> {
        dispatch!(self, s => s.survivors())
    }
    async fn survivor_count(&self) -> StoreResult<u64> {
        dispatch!(self, s => s.survivor_count())
    }
    async fn results_page(&self, after: Option<u64>, limit: u32) -> StoreResult<Vec<StoredResult>> {
        dispatch!(self, s => s.results_page(after, limit))
    }
    async fn failed_jobs(&self) -> StoreResult<Vec<FailedJob>> {
        dispatch!(self, s => s.failed_jobs())
    }
}

/// The survivors with the version of their set, read in one transaction.
#[derive(Debug, Clone, PartialEq)]
pub struct VersionedSurvivors {
    /// Incremented by every change of the surviving set (migration 0004).
    pub version: u64,
    /// The survivors, by job id, as [`Store::survivors`] gives them.
    pub survivors: Vec<StoredResult>,
}

/// The version of the surviving set: a counter the database increments in
/// the transaction of every change of the survivors table, so that a reader
/// (the viewer) can tell whether the set it holds is current. The settled
/// count is no such version: a result is written before the survivor change
/// it causes, and a set read between the two writes would be labelled with
/// the new count for good.
pub trait SurvivorsVersion: Store {
    /// The current version alone: one row.
    fn survivors_version(&self) -> impl Future<Output = StoreResult<u64>> + Send;

    /// The survivors and the version of exactly that set, read in one
    /// transaction.
    fn versioned_survivors(&self) -> impl Future<Output = StoreResult<VersionedSurvivors>> + Send;
}

impl SurvivorsVersion for AnyStore {
    async fn survivors_version(&self) -> StoreResult<u64> {
        dispatch!(self, s => s.survivors_version())
    }
    async fn versioned_survivors(&self) -> StoreResult<VersionedSurvivors> {
        dispatch!(self, s => s.versioned_survivors())
    }
}

#[cfg(test)]
mod suite;

#[cfg(test)]
mod checks_suite;

#[cfg(test)]
mod owner_suite;
