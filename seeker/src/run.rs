//! `seeker start`: one run of a design space on the embedded default — the
//! job table in SQLite beside the space, workers in this process on every
//! core, the gRPC port open for more workers and for `seeker status` — or on
//! PostgreSQL with remote workers only.
//!
//! A run is assembled here from the parts: the space is checked and its
//! files recorded into the bundle every worker receives; the candidates are
//! enumerated into the job table in chunks; the coordinator applies the
//! space's constraints and offers every accepted batch to the incremental
//! Pareto archive, whose changes it persists; local workers lease, evaluate
//! and complete over gRPC like any other. Restarting on the same database
//! resumes: the archive is rebuilt from the stored results, enumeration
//! continues where it stopped, and expired leases go back to the queue.
//!
//! A run has one owner at a time (`store::owner`): a start takes the run's
//! owner row before it writes anything, renews its lease while it runs and
//! releases it when it exits. A second start on the same run is refused,
//! naming the owner, unless it is a standby (`--standby`): that one serves
//! its port as NOT_SERVING until the owner's lease lapses, then takes the
//! run over and resumes it as a restart would. A start that finds its run
//! taken over stops.

use std::collections::BTreeSet;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use tokio::net::TcpListener;

use crate::coordinator::{
    Admit, Archive, Coordinator, CoordinatorConfig, SeekerError, SurvivorChange,
};
use crate::evaluate::{Evaluator, SetupError};
use crate::files::{Bundle, Disk, Files, Kind, Recording};
use crate::job::{Design, Evaluate, JobSpec, Metrics};
use crate::space::{Sense, Space, SpaceError};
use crate::store::{
    Acquired, AnyStore, Fence, OwnerClaim, Ownership, RunMeta, Store, StoreError, Verdict,
};
use crate::worker::{WorkerOptions, run_worker};

/// How long a finished run keeps serving before it exits: a few of the
/// workers' polling intervals.
const FINISH_GRACE: Duration = Duration::from_secs(2);

/// How many candidates go into the job table per insert.
const ENUMERATION_CHUNK: usize = 10_000;

/// The run owner's lease by default: long enough to ride out a slow
/// database moment, short enough that a standby takes a dead owner's run
/// over within about this long.
pub const DEFAULT_OWNER_LEASE: Duration = Duration::from_secs(10);

/// How many renewals the owner makes per lease: a renewal every 2.5 s of a
/// 10 s lease, so that three can fail in a row before the lease lapses.
const RENEWALS_PER_LEASE: u32 = 4;

/// How long the standby server may take to close its connections when the
/// standby takes over; past it they are dropped.
const STANDBY_CLOSE: Duration = Duration::from_secs(2);

/// What a worker needs to evaluate a run's jobs: the space and every file it
/// names, so that a worker on another machine needs no shared files.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunSpec {
    pub space_path: PathBuf,
    pub space_text: String,
    pub files: Bundle,
}

impl RunSpec {
    /// Reads the space and all its files, checking everything a worker will
    /// need, and returns the spec with an evaluator built from it.
    pub fn prepare(space_path: &Path) -> Result<(RunSpec, Space, Evaluator), RunError> {
        let space_text = Disk
            .read(space_path, Kind::SPACE)
            .map_err(|e| RunError::Setup(SetupError::Input(e)))?;
        let space = Space::parse(space_path, &space_text)?;
        let recording = Recording::new(Disk);
        let evaluator = Evaluator::from_files(&space, &recording)?;
        Ok((
            RunSpec {
                space_path: space_path.to_path_buf(),
                space_text,
                files: recording.into_bundle(),
            },
            space,
            evaluator,
        ))
    }

    /// The space and evaluator a worker builds from a spec it received.
    pub fn evaluator(&self) -> Result<(Space, Evaluator), RunError> {
        let space = Space::parse(&self.space_path, &self.space_text)?;
        let evaluator = Evaluator::from_files(&space, &self.files)?;
        Ok((space, evaluator))
    }
}

/// Why a run could not start or finish.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Space(#[from] SpaceError),
    #[error(transparent)]
    Setup(#[from] SetupError),
    #[error("the job table: {0}")]
    Store(#[from] StoreError),
    #[error(transparent)]
    Coordinator(#[from] SeekerError),
    #[error("cannot listen on {addr}: {error}")]
    Listen {
        addr: SocketAddr,
        error: std::io::Error,
    },
    #[error(
        "the database holds a run of another space (or another version of its files); use a new --db or delete {0}"
    )]
    OtherRun(String),
    #[error(transparent)]
    Token(#[from] crate::coordinator::auth::TokenError),
    #[error("the grpc server stopped: {0}")]
    Serve(String),
    #[error("{0}")]
    Criteria(String),
    #[error("cannot encode the run's spec: {0}")]
    Encode(String),
    /// A space past the candidate limit, refused before anything is written.
    #[error(
        "{}: the space has {candidates} candidates, more than the {max} allowed; \
         raise --max-candidates to run it, or search it instead of enumerating it: \
         add [search] with strategy = \"refine\" (or \"nsga2\") and a budget of evaluations",
        space.display()
    )]
    TooManyCandidates {
        space: PathBuf,
        candidates: u64,
        max: u64,
    },
    /// The background enumeration's task stopped without finishing.
    #[error("the enumeration of the space into the job table stopped: {0}")]
    Enumeration(String),
    /// The guided search cannot go on.
    #[error("the search: {0}")]
    Search(String),
    #[error("the lease ttl must be between 1 s and 1 h, not {0:?}")]
    LeaseTtl(Duration),
    #[error("the owner lease must be between 1 s and 10 min, not {0:?}")]
    OwnerLease(Duration),
    /// Another seeker owns the run: two would each keep an archive and
    /// write the same survivors.
    #[error(
        "the run in {db} is owned by {owner}; stop that seeker first, or start this one with --standby to take the run over when the owner's lease lapses"
    )]
    Owned { db: String, owner: String },
    /// The run passed to another seeker while this one served it.
    #[error("this seeker lost the run and stops: {0}")]
    OwnershipLost(String),
    #[error(
        "local workers cannot run beside a tls listener: give --local-workers 0 and start workers with --tls-ca"
    )]
    LocalWorkersWithTls,
    /// The TLS files cannot be served (checked before the job table opens).
    #[error(transparent)]
    Tls(crate::coordinator::ServeError),
    /// A non-loopback address without a token: anyone who reaches it could
    /// lease jobs, send results, cancel the run or read it.
    #[error(
        "refusing to serve {flag} {addr} without a token: anyone who can reach it could send results or cancel the run; \
         set one with --token-file or SEEKER_TOKEN, listen on a loopback address, or pass --insecure-no-token"
    )]
    Exposed {
        flag: &'static str,
        addr: SocketAddr,
    },
}

/// Runs a space's evaluator on a worker's jobs.
pub struct SpaceEval(pub Evaluator);

impl Evaluate for SpaceEval {
    fn evaluate(&self, job: &JobSpec) -> Result<Metrics, String> {
        let design: Vec<(&str, crate::design::Value)> = job
            .design
            .iter()
            .map(|(k, v)| (k.as_str(), v.clone()))
            .collect();
        self.0.evaluate(&design)
    }
}

/// The space's constraints as the coordinator's verdict.
struct SpaceAdmit(Vec<seeker_filter::Constraint>);

impl Admit for SpaceAdmit {
    fn verdict(&self, metrics: &Metrics) -> Verdict {
        let ok = self
            .0
            .iter()
            .all(|c| metrics.get(&c.metric).is_some_and(|v| c.holds(*v)));
        if ok { Verdict::Done } else { Verdict::Rejected }
    }
}

/// The space's criteria over seeker-filter's incremental archive.
struct SpaceArchive {
    archive: seeker_filter::Archive,
    metrics: Vec<String>,
}

impl SpaceArchive {
    fn new(space: &Space) -> Result<Self, RunError> {
        let criteria = space
            .criteria
            .iter()
            .map(|c| match c.sense {
                Sense::Min => seeker_filter::Criterion::minimize(&c.metric),
                Sense::Max => seeker_filter::Criterion::maximize(&c.metric),
            })
            .collect();
        let criteria = seeker_filter::Criteria::new(criteria)
            .map_err(|e| RunError::Criteria(format!("{}: {e}", space.path.display())))?;
        Ok(Self {
            archive: seeker_filter::Archive::new(criteria),
            metrics: space.criteria.iter().map(|c| c.metric.clone()).collect(),
        })
    }
}

impl Archive for SpaceArchive {
    fn offer(&mut self, batch: &[(u64, Metrics)]) -> SurvivorChange {
        let mut entered = BTreeSet::new();
        let mut left = BTreeSet::new();
        for (id, m) in batch {
            // The coordinator has checked that every result carries the
            // space's metrics and that they are finite.
            let objectives: Option<Vec<f64>> =
                self.metrics.iter().map(|n| m.get(n).copied()).collect();
            let Some(objectives) = objectives else {
                continue;
            };
            let Ok(ins) = self.archive.insert(*id, &objectives) else {
                continue;
            };
            if ins.accepted {
                entered.insert(*id);
            }
            for e in ins.evicted {
                // A candidate that entered and left within this batch was
                // never persisted.
                if !entered.remove(&e) {
                    left.insert(e);
                }
            }
        }
        SurvivorChange {
            insert: entered.into_iter().collect(),
            delete: left.into_iter().collect(),
        }
    }
}

/// A validated `seeker start` request.
#[derive(Debug, Clone)]
pub struct StartConfig {
    pub space: PathBuf,
    /// `sqlite://PATH` or `postgres://...`; default: a SQLite file beside the
    /// space.
    pub db: Option<String>,
    pub listen: SocketAddr,
    /// Where to serve the viewer while the run goes on; none if `None`.
    pub http: Option<SocketAddr>,
    pub local_workers: usize,
    pub token_file: Option<PathBuf>,
    /// Serve gRPC over TLS (and require client certificates under mutual
    /// TLS); plaintext when `None`. Local workers cannot run beside it.
    pub tls: Option<crate::tls::ServerTls>,
    /// Serve a non-loopback address without a token all the same.
    pub insecure_no_token: bool,
    /// How progress is reported.
    pub progress: Progress,
    /// How long a lease lasts without a heartbeat before its jobs go back to
    /// the queue.
    pub lease_ttl: Duration,
    /// Wait for the run's owner to go away and take the run over, instead
    /// of refusing to start.
    pub standby: bool,
    /// The lease on the run's ownership, renewed a few times within it: a
    /// standby takes over within about this long of the owner's death.
    pub owner_lease: Duration,
    /// The most candidates a space may have ([`DEFAULT_MAX_CANDIDATES`]
    /// unless raised): a bigger one is refused before anything is written.
    pub max_candidates: u64,
}

/// The default limit on a space's candidates: ten million rows are some
/// 2.7 GB of job table (at the 265 bytes a row a 1.1-million-row table took
/// in issue #15) and 16 CPU hours of FMTV simulation (at the README's
/// 5.77 ms a candidate): big, but not the months a typing slip can ask for.
pub const DEFAULT_MAX_CANDIDATES: u64 = 10_000_000;

/// How `seeker start` reports its progress.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// Nothing.
    Off,
    /// One line on standard error, rewritten every second: for a terminal.
    Line,
    /// A plain line on standard error every ten seconds: for a file or a
    /// pipe, where a rewritten line would pile up carriage returns.
    Lines,
    /// A log event every ten seconds: for a log collector reading JSON logs,
    /// where a rewritten line would be noise.
    Log,
}

/// The default database of a space: `NAME.db` beside `NAME.toml`.
pub fn default_db(space: &Path) -> String {
    let stem = space
        .file_stem()
        .map_or("space".into(), |s| s.to_string_lossy().into_owned());
    let dir = space.parent().unwrap_or(Path::new("."));
    format!("sqlite://{}", dir.join(format!("{stem}.db")).display())
}

impl RunSpec {
    /// The run's identity: SHA-256 over the space's text and every file it
    /// names, each path taken relative to the space's folder. A restart can
    /// so tell its own run from another's, and a space folder that was
    /// moved or named by another path is still the same run, while a
    /// changed file is not.
    pub fn digest(&self) -> String {
        use sha2::Digest as _;
        let base = self.space_path.parent().unwrap_or(Path::new(""));
        let mut h = sha2::Sha256::new();
        // Each part is length-prefixed, so no two different lists of parts
        // hash the same bytes.
        let mut part = |bytes: &[u8]| {
            h.update((bytes.len() as u64).to_le_bytes());
            h.update(bytes);
        };
        part(self.space_text.as_bytes());
        for (name, content) in self.files.relative_to(base) {
            part(name.as_bytes());
            part(content.as_bytes());
        }
        let bytes = h.finalize();
        let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
        format!("sha256:{hex}")
    }
}

/// The identity runs were stored under before `RunSpec::digest`: FNV-1a
/// over the spec's JSON, paths included. Still accepted, so that a run
/// begun by an older seeker resumes from the same command.
fn legacy_digest(spec_json: &str) -> String {
    format!("fnv1a64:{:016x}", fnv1a(spec_json, 0xcbf2_9ce4_8422_2325))
}

/// What a finished run reports.
#[derive(Debug, Clone)]
pub struct RunSummary {
    pub db: String,
    /// False when the shutdown signal stopped the run before every job was
    /// settled; starting again on the same database resumes it.
    pub finished: bool,
    /// True when a Cancel call ended the run: it stays cancelled.
    pub cancelled: bool,
    pub total: u64,
    pub done: u64,
    pub rejected: u64,
    pub failed: u64,
    /// How many designs survive. A count, not the results: the survivors
    /// can be many, and `survivors` and `export` read them when asked.
    pub survivors: u64,
    pub elapsed: Duration,
}

/// Every metric name a space's results carry: each test's metrics, named
/// `test.metric`.
pub fn result_metric_names(space: &Space) -> Vec<String> {
    let hybrid = space.powertrain == crate::simulate::PowertrainKind::Series;
    let mut names = vec![];
    for t in &space.tests {
        let accel = matches!(t.kind, crate::space::TestKind::Accel { .. });
        for m in crate::metrics::metric_names(accel, hybrid) {
            names.push(format!("{}.{m}", t.name));
        }
    }
    names.sort();
    names
}

/// Refuses to serve gRPC or the viewer on a non-loopback address without a
/// token, unless `--insecure-no-token` says to.
pub fn check_exposure(cfg: &StartConfig, has_token: bool) -> Result<(), RunError> {
    if has_token || cfg.insecure_no_token {
        return Ok(());
    }
    let served = [("--listen", Some(cfg.listen)), ("--http", cfg.http)];
    for (flag, addr) in served {
        if let Some(addr) = addr
            && !addr.ip().is_loopback()
        {
            return Err(RunError::Exposed { flag, addr });
        }
    }
    Ok(())
}

/// Runs `cfg` to the end, or until `shutdown` completes: then it stops
/// leasing, lets its local workers return the jobs in hand, and returns with
/// `finished` false. The job table keeps everything, so remote workers ride
/// out the pause and a new `start` on the same database picks up the run.
pub async fn start(
    cfg: &StartConfig,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<RunSummary, RunError> {
    let started = Instant::now();
    tokio::pin!(shutdown);
    if cfg.lease_ttl < Duration::from_secs(1) || cfg.lease_ttl > Duration::from_secs(3600) {
        return Err(RunError::LeaseTtl(cfg.lease_ttl));
    }
    if cfg.owner_lease < Duration::from_secs(1) || cfg.owner_lease > Duration::from_secs(600) {
        return Err(RunError::OwnerLease(cfg.owner_lease));
    }
    // Local workers dial the seeker in plaintext over loopback; beside a
    // TLS listener they would need a certificate for that name and, under
    // mutual TLS, one of their own.
    if cfg.tls.is_some() && cfg.local_workers > 0 {
        return Err(RunError::LocalWorkersWithTls);
    }
    let serve_options = crate::coordinator::ServeOptions {
        token: None,
        tls: cfg.tls.as_ref().map(|t| t.identity.clone()),
        client_ca_pem: cfg.tls.as_ref().and_then(|t| t.client_ca_pem.clone()),
    };
    crate::coordinator::check_tls(&serve_options).map_err(RunError::Tls)?;
    // The token first, so that an exposed address is refused before
    // anything is read or written.
    let token = crate::coordinator::auth::load_token(cfg.token_file.as_deref())?;
    check_exposure(cfg, token.is_some())?;
    let (spec, space, evaluator) = RunSpec::prepare(&cfg.space)?;
    let guided = match &space.search {
        crate::space::SearchSettings::Guided(c) => Some(c.clone()),
        crate::space::SearchSettings::Grid => None,
    };
    let search_progress = crate::search_run::SharedProgress::default();
    // A guided search puts its budget in the table, not the whole space.
    let planned = guided.as_ref().map_or(space.size(), |c| c.budget as u64);
    if planned > cfg.max_candidates {
        return Err(RunError::TooManyCandidates {
            space: cfg.space.clone(),
            candidates: space.size(),
            max: cfg.max_candidates,
        });
    }
    let spec_json = serde_json::to_string(&spec).map_err(|e| RunError::Encode(e.to_string()))?;
    let db = cfg.db.clone().unwrap_or_else(|| default_db(&cfg.space));
    let store = AnyStore::open(&db).await?;
    let meta = RunMeta {
        space_digest: spec.digest(),
        spec: spec_json,
        tests: space.tests.iter().map(|t| t.name.clone()).collect(),
        metric_names: result_metric_names(&space),
    };
    // Another run's database is refused before its owner row is touched.
    if let Some(info) = store.run_info().await?
        && info.meta.space_digest != meta.space_digest
        && info.meta.space_digest != legacy_digest(&meta.spec)
    {
        return Err(RunError::OtherRun(db.clone()));
    }
    let claim = OwnerClaim::of_this_process(cfg.listen.to_string());
    let (fence, standby_listener) =
        match claim_run(cfg, &store, &claim, &db, &serve_options, &mut shutdown).await? {
            Claim::Owner { fence, listener } => (fence, listener),
            Claim::Stopped => {
                let counts = store.counts().await?;
                return Ok(RunSummary {
                    db,
                    finished: false,
                    total: counts.total(),
                    done: counts.done,
                    rejected: counts.rejected,
                    failed: counts.failed,
                    survivors: store.survivor_count().await?,
                    elapsed: started.elapsed(),
                    cancelled: false,
                });
            }
        };
    let (renewal, mut lost) = keep_ownership(store.clone(), fence.clone(), cfg.owner_lease);
    let info = match store.run_info().await? {
        Some(info)
            if info.meta.space_digest != meta.space_digest
                && info.meta.space_digest != legacy_digest(&meta.spec) =>
        {
            return Err(RunError::OtherRun(db.clone()));
        }
        Some(info) => info,
        None => store.init_run(&meta, crate::coordinator::now_ms()).await?,
    };
    // A space of one chunk takes a moment to write, and is whole in the
    // table before the port opens, so that its first status shows it all;
    // a bigger one is enumerated in the background once the port is open.
    let enumerate_later =
        !info.enumeration_complete && (guided.is_some() || space.size() > ENUMERATION_CHUNK as u64);
    if !info.enumeration_complete && !enumerate_later {
        enumerate(&store, &space).await?;
    }

    let mut archive = SpaceArchive::new(&space)?;
    rebuild_archive(&store, &mut archive).await?;
    reconcile_survivors(&store, &archive).await?;
    // Expired leases are swept at least twice per TTL, so a lost worker's
    // jobs wait at most one and a half TTLs before going back to the queue.
    let defaults = CoordinatorConfig::default();
    let config = CoordinatorConfig {
        lease_ttl: cfg.lease_ttl,
        sweep_interval: defaults.sweep_interval.min(cfg.lease_ttl / 2),
        ..defaults
    };
    let core = Coordinator::new(store.clone(), config)
        .await?
        .with_admit(SpaceAdmit(space.constraints.clone()))
        .with_archive(archive);
    core.set_candidates(planned);
    if !info.enumeration_complete && !enumerate_later {
        core.mark_enumeration_complete().await?;
    }
    let core = Arc::new(core);

    let listener = match standby_listener {
        Some(listener) => listener,
        None => TcpListener::bind(cfg.listen)
            .await
            .map_err(|error| RunError::Listen {
                addr: cfg.listen,
                error,
            })?,
    };
    let addr = listener.local_addr().map_err(|error| RunError::Listen {
        addr: cfg.listen,
        error,
    })?;
    // The local workers stop first and the servers after them, so that the
    // results of the jobs the workers hold still have a seeker to go to.
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let (workers_stop_tx, workers_stop_rx) = tokio::sync::watch::channel(false);
    let stopped = |mut rx: tokio::sync::watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|s| *s).await;
    };
    let serve_options = crate::coordinator::ServeOptions {
        token: token.clone(),
        ..serve_options
    };
    let mut server = tokio::spawn(crate::coordinator::serve_with(
        listener,
        Arc::clone(&core),
        serve_options,
        stopped(stop_rx.clone()),
    ));
    let viewer = match cfg.http {
        Some(http) => {
            let listener = TcpListener::bind(http)
                .await
                .map_err(|error| RunError::Listen { addr: http, error })?;
            let at = listener
                .local_addr()
                .map_err(|error| RunError::Listen { addr: http, error })?;
            let mut source = crate::view_source::StoreSource::new(store.clone(), &space);
            if guided.is_some() {
                source = source.with_search(Arc::clone(&search_progress));
            }
            let app = crate::viewer::router(source, token.clone())
                .merge(metrics_route(Arc::clone(&core)));
            let shutdown = stopped(stop_rx.clone());
            let task = tokio::spawn(async move {
                axum::serve(listener, app)
                    .with_graceful_shutdown(shutdown)
                    .await
            });
            Some((at, task))
        }
        None => None,
    };
    let scheme = if cfg.tls.is_some() { "https" } else { "http" };
    let viewer_at = viewer.as_ref().map(|(at, _)| format!("http://{at}/"));
    match cfg.progress {
        Progress::Line | Progress::Lines => {
            eprintln!("seeker: {} candidates, job table {db}", space.size());
            eprintln!("seeker: workers connect to {scheme}://{addr}");
            if let Some(at) = &viewer_at {
                eprintln!("seeker: viewer at {at}");
            }
        }
        Progress::Log => tracing::info!(
            candidates = space.size(),
            db = %db,
            grpc = %format!("{scheme}://{addr}"),
            viewer = viewer_at.as_deref().unwrap_or("none"),
            lease_ttl_s = cfg.lease_ttl.as_secs_f64(),
            "run started"
        ),
        Progress::Off => {}
    }

    // A big space is enumerated once the ports are open, so that the
    // seeker answers (and `status` shows how far it got) while it writes
    // what may be millions of rows; workers lease the jobs as they arrive.
    // A guided search proposes its generations into the table in the
    // enumeration's place (`search_run`).
    if guided.is_some() {
        core.set_search_progress(Arc::clone(&search_progress));
    }
    let mut enumeration = enumerate_later.then(|| {
        let core = Arc::clone(&core);
        let space = space.clone();
        let search = guided.clone();
        let progress = Arc::clone(&search_progress);
        tokio::spawn(async move {
            match search {
                Some(c) => crate::search_run::drive(core, space, c, progress).await?,
                None => {
                    enumerate(core.store(), &space).await?;
                    core.mark_enumeration_complete().await?;
                }
            }
            Ok::<(), RunError>(())
        })
    });

    let mut workers = vec![];
    if cfg.local_workers > 0 {
        let eval: Arc<dyn Evaluate> = Arc::new(SpaceEval(evaluator));
        let mut opts = WorkerOptions::new(format!("http://{addr}"), cfg.local_workers);
        opts.token = token.clone();
        opts.name = "local".into();
        workers.push(tokio::spawn(run_worker(
            opts,
            eval,
            stopped(workers_stop_rx.clone()),
        )));
    }

    let mut last_print: Option<Instant> = None;
    let every = match cfg.progress {
        Progress::Log | Progress::Lines => Duration::from_secs(10),
        _ => Duration::from_secs(1),
    };
    // The rate counts only what this start settles: after a resume, the
    // jobs settled before it were not done in this process's time.
    let rate = Rate::new(&core.store().counts().await?);
    let mut finished = true;
    let mut cancelled = false;
    loop {
        let counts = core.store().counts().await?;
        if counts.all_settled() && core.is_enumeration_complete() {
            break;
        }
        // A cancelled run leases nothing for good: waiting on would only
        // keep the process alive for a run that cannot go on.
        if core.is_cancelled() {
            finished = false;
            cancelled = true;
            break;
        }
        if cfg.progress != Progress::Off && last_print.is_none_or(|t| t.elapsed() >= every) {
            let survivors = core.store().survivor_count().await.unwrap_or(0);
            report_progress(cfg.progress, &counts, survivors, &rate);
            last_print = Some(Instant::now());
        }
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(200)) => {}
            _ = &mut shutdown => {
                finished = false;
                break;
            }
            // Another seeker has the run now: every write this one tries is
            // refused, so it stops at once and leaves the run to the owner.
            Ok(why) = &mut lost => {
                let _ = workers_stop_tx.send(true);
                let _ = stop_tx.send(true);
                return Err(RunError::OwnershipLost(why));
            }
            done = async {
                match enumeration.as_mut() {
                    Some(task) => task.await,
                    None => std::future::pending().await,
                }
            }, if enumeration.is_some() => {
                enumeration = None;
                let failure = match done {
                    Ok(Ok(())) => None,
                    Ok(Err(e)) => Some(e),
                    Err(e) => Some(RunError::Enumeration(e.to_string())),
                };
                if let Some(e) = failure {
                    let _ = workers_stop_tx.send(true);
                    let _ = stop_tx.send(true);
                    return Err(e);
                }
            }
            // The server stopping by itself (it failed) leaves no way for
            // the run to go on.
            outcome = &mut server => {
                let _ = workers_stop_tx.send(true);
                let _ = stop_tx.send(true);
                return Err(RunError::Serve(match outcome {
                    Ok(Ok(())) => "it stopped before the run finished".into(),
                    Ok(Err(e)) => e.to_string(),
                    Err(e) => e.to_string(),
                }));
            }
        }
    }
    // Keep answering for a moment, so that remote workers asking for more
    // work hear that the run has finished and leave, instead of finding the
    // seeker gone and waiting for it to come back. Cancelled, they hear
    // that the run is over alike. An enumeration cut short goes on from
    // where it was at the next start.
    if let Some(task) = enumeration.take() {
        task.abort();
    }
    if finished || cancelled {
        tokio::time::sleep(FINISH_GRACE).await;
    } else {
        match cfg.progress {
            Progress::Line => {
                eprintln!();
                eprintln!("seeker: stopping: the local workers return the jobs in hand");
            }
            Progress::Lines => {
                eprintln!("seeker: stopping: the local workers return the jobs in hand")
            }
            Progress::Log | Progress::Off => {
                tracing::info!("stopping: the local workers return the jobs in hand")
            }
        }
    }
    let _ = workers_stop_tx.send(true);
    for w in workers {
        match w.await {
            Ok(Ok(_)) => {}
            Ok(Err(e)) => tracing::warn!(error = %e, "a local worker stopped with an error"),
            Err(e) => tracing::warn!(error = %e, "a local worker panicked"),
        }
    }
    let _ = stop_tx.send(true);
    if let Some((_, task)) = viewer {
        let _ = task.await;
    }
    match server.await {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return Err(RunError::Serve(e.to_string())),
        Err(e) => return Err(RunError::Serve(e.to_string())),
    }
    let counts = core.store().counts().await?;
    if cfg.progress != Progress::Off {
        let survivors = core.store().survivor_count().await.unwrap_or(0);
        report_progress(cfg.progress, &counts, survivors, &rate);
        if cfg.progress == Progress::Line {
            eprintln!();
        }
    }
    // Released on a clean exit, so that the next start need not wait for
    // the lease to lapse.
    renewal.abort();
    if let Err(e) = store.release_ownership(&fence).await {
        tracing::warn!(error = %e, "could not release the run's ownership; its lease lapses by itself");
    }
    Ok(RunSummary {
        db,
        finished,
        cancelled,
        total: counts.total(),
        done: counts.done,
        rejected: counts.rejected,
        failed: counts.failed,
        survivors: core.store().survivor_count().await?,
        elapsed: started.elapsed(),
    })
}

/// How a start came out of claiming its run.
enum Claim {
    /// It owns the run under `fence`; a standby also hands over the socket
    /// it has been serving, so that the port never closes.
    Owner {
        fence: Fence,
        listener: Option<TcpListener>,
    },
    /// It was stopped while it waited as a standby.
    Stopped,
}

/// Milliseconds of a duration, for the store's times.
fn ms(d: Duration) -> i64 {
    i64::try_from(d.as_millis()).unwrap_or(i64::MAX)
}

/// Says `text` the way the start reports its progress.
fn announce(progress: Progress, text: &str) {
    match progress {
        Progress::Line | Progress::Lines => eprintln!("seeker: {text}"),
        Progress::Log => tracing::info!("{text}"),
        Progress::Off => {}
    }
}

/// A standby's server while it waits: the socket it keeps, and how to stop
/// the server that answers on it.
struct Standby {
    socket: std::net::TcpListener,
    refusal: crate::coordinator::standby::Refusal,
    stop: tokio::sync::watch::Sender<bool>,
    task: tokio::task::JoinHandle<Result<(), crate::coordinator::ServeError>>,
}

impl Standby {
    /// Binds `cfg.listen` and serves the standby's answers on it. The
    /// socket is kept beside the server's copy, so that the coordinator
    /// serves on the very same one after the takeover: no moment in which
    /// the port is closed or could be taken by another process.
    async fn start(
        cfg: &StartConfig,
        options: &crate::coordinator::ServeOptions,
        owner_address: &str,
    ) -> Result<Self, RunError> {
        let listen_error = |error| RunError::Listen {
            addr: cfg.listen,
            error,
        };
        let socket = TcpListener::bind(cfg.listen)
            .await
            .map_err(listen_error)?
            .into_std()
            .map_err(listen_error)?;
        let serving = TcpListener::from_std(socket.try_clone().map_err(listen_error)?)
            .map_err(listen_error)?;
        let refusal = Arc::new(std::sync::RwLock::new(
            crate::coordinator::standby::refusal_text(owner_address),
        ));
        let (stop, mut stop_rx) = tokio::sync::watch::channel(false);
        let task = tokio::spawn(crate::coordinator::standby::serve_standby(
            serving,
            options.clone(),
            CoordinatorConfig::default().idle_timeout,
            Arc::clone(&refusal),
            async move {
                let _ = stop_rx.wait_for(|s| *s).await;
            },
        ));
        Ok(Self {
            socket,
            refusal,
            stop,
            task,
        })
    }

    /// Stops the standby's server and returns the socket for the
    /// coordinator's.
    async fn hand_over(self, addr: SocketAddr) -> Result<TcpListener, RunError> {
        let _ = self.stop.send(true);
        let mut task = self.task;
        if tokio::time::timeout(STANDBY_CLOSE, &mut task)
            .await
            .is_err()
        {
            task.abort();
        }
        self.socket
            .set_nonblocking(true)
            .and_then(|()| TcpListener::from_std(self.socket))
            .map_err(|error| RunError::Listen { addr, error })
    }
}

/// Takes the run's ownership for `claim`: at once if the run is free, its
/// owner's lease has lapsed or its owner is a process of this machine that
/// has died; else refuses, naming the owner, or as a standby serves
/// NOT_SERVING and tries again every tenth of the lease until the run is
/// free or `shutdown` completes.
async fn claim_run(
    cfg: &StartConfig,
    store: &AnyStore,
    claim: &OwnerClaim,
    db: &str,
    options: &crate::coordinator::ServeOptions,
    shutdown: &mut (impl std::future::Future<Output = ()> + Unpin),
) -> Result<Claim, RunError> {
    let lease_ms = ms(cfg.owner_lease);
    let poll = (cfg.owner_lease / 10).clamp(Duration::from_millis(100), Duration::from_secs(1));
    let mut standby: Option<Standby> = None;
    let mut waited_for: Option<crate::store::Owner> = None;
    let fence = loop {
        let now = crate::coordinator::now_ms();
        let mut owner = match store.acquire_ownership(claim, now, lease_ms, None).await {
            Ok(Acquired::Owned(fence)) => break fence,
            Ok(Acquired::Held(owner)) => owner,
            // A standby outlasts a database that is briefly away or locked
            // (on SQLite, by an owner stalled inside a write): it is
            // waiting anyway.
            Err(e) if standby.is_some() => {
                tracing::warn!(error = %e, "the standby could not read the run's owner; trying again");
                tokio::select! {
                    _ = tokio::time::sleep(poll) => continue,
                    _ = &mut *shutdown => {
                        if let Some(s) = standby {
                            let _ = s.hand_over(cfg.listen).await;
                        }
                        return Ok(Claim::Stopped);
                    }
                }
            }
            Err(e) => return Err(e.into()),
        };
        if owner.process_gone() {
            match store
                .acquire_ownership(claim, now, lease_ms, Some(&owner.fence()))
                .await?
            {
                Acquired::Owned(fence) => {
                    announce(
                        cfg.progress,
                        &format!(
                            "took the run over from {}, whose process is gone",
                            owner.describe(now)
                        ),
                    );
                    break fence;
                }
                Acquired::Held(other) => owner = other,
            }
        }
        if !cfg.standby {
            return Err(RunError::Owned {
                db: db.to_string(),
                owner: owner.describe(now),
            });
        }
        match &standby {
            None => standby = Some(Standby::start(cfg, options, &owner.claim.address).await?),
            Some(s) => {
                *s.refusal.write().unwrap_or_else(|e| e.into_inner()) =
                    crate::coordinator::standby::refusal_text(&owner.claim.address);
            }
        }
        if waited_for
            .as_ref()
            .is_none_or(|w| w.fence() != owner.fence())
        {
            announce(
                cfg.progress,
                &format!(
                    "standby on {}: the run is owned by {}; taking it over when that lease lapses",
                    cfg.listen,
                    owner.describe(now)
                ),
            );
        }
        // Try again right after the lease would lapse, if that is sooner.
        let lapse = Duration::from_millis(u64::try_from(owner.expires_ms - now).unwrap_or(0));
        let wait = poll.min(lapse + Duration::from_millis(20));
        waited_for = Some(owner);
        tokio::select! {
            _ = tokio::time::sleep(wait) => {}
            _ = &mut *shutdown => {
                if let Some(s) = standby {
                    let _ = s.hand_over(cfg.listen).await;
                }
                return Ok(Claim::Stopped);
            }
        }
    };
    if let Some(previous) = &waited_for {
        announce(
            cfg.progress,
            &format!(
                "took the run over (epoch {}) from {}",
                fence.epoch,
                previous.describe(crate::coordinator::now_ms())
            ),
        );
    }
    let listener = match standby {
        Some(s) => Some(s.hand_over(cfg.listen).await?),
        None => None,
    };
    Ok(Claim::Owner { fence, listener })
}

/// Renews the run's ownership `RENEWALS_PER_LEASE` times per lease until
/// it is lost: to another seeker (the renewal finds the row taken over), or
/// by the lease lapsing while the database cannot be reached. The receiver
/// hears why, once.
fn keep_ownership(
    store: AnyStore,
    fence: Fence,
    lease: Duration,
) -> (
    tokio::task::JoinHandle<()>,
    tokio::sync::oneshot::Receiver<String>,
) {
    let (tx, rx) = tokio::sync::oneshot::channel();
    let task = tokio::spawn(async move {
        let mut ticker = tokio::time::interval(lease / RENEWALS_PER_LEASE);
        ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut renewed = Instant::now();
        loop {
            ticker.tick().await;
            let now = crate::coordinator::now_ms();
            let why = match store.renew_ownership(&fence, now, ms(lease)).await {
                Ok(true) => {
                    renewed = Instant::now();
                    continue;
                }
                Ok(false) => match store.owner().await {
                    Ok(Some(owner)) => format!("it is now owned by {}", owner.describe(now)),
                    _ => "another seeker has taken it over".to_string(),
                },
                Err(e) if renewed.elapsed() >= lease => {
                    format!("its ownership lapsed while the database could not be reached ({e})")
                }
                Err(e) => {
                    tracing::warn!(error = %e, "renewing the run's ownership failed; trying again");
                    continue;
                }
            };
            tracing::error!(reason = %why, "this seeker lost the run");
            let _ = tx.send(why);
            return;
        }
    });
    (task, rx)
}

/// `GET /metrics`: the coordinator's counters for Prometheus. Like gRPC
/// health it needs no token, since scrapers are configured per target and it
/// tells only counts.
pub fn metrics_route(core: Arc<Coordinator<AnyStore>>) -> axum::Router {
    axum::Router::new().route(
        "/metrics",
        axum::routing::get(move || {
            let core = Arc::clone(&core);
            async move {
                match core.prometheus().await {
                    Ok(text) => (
                        axum::http::StatusCode::OK,
                        [(
                            axum::http::header::CONTENT_TYPE,
                            "text/plain; version=0.0.4",
                        )],
                        text,
                    ),
                    Err(e) => (
                        axum::http::StatusCode::SERVICE_UNAVAILABLE,
                        [(axum::http::header::CONTENT_TYPE, "text/plain")],
                        format!("{e}\n"),
                    ),
                }
            }
        }),
    )
}

/// Jobs per second since this start, counting only the jobs it settled.
struct Rate {
    settled_at_start: u64,
    since: Instant,
}

impl Rate {
    fn new(counts: &crate::store::Counts) -> Self {
        Self {
            settled_at_start: counts.settled(),
            since: Instant::now(),
        }
    }

    /// The rate at `now`, once there is one: at least a job settled by this
    /// start, and a second of it gone by.
    fn per_s(&self, counts: &crate::store::Counts, now: Instant) -> Option<f64> {
        let elapsed = now.saturating_duration_since(self.since).as_secs_f64();
        let settled = counts.settled().saturating_sub(self.settled_at_start);
        (settled > 0 && elapsed >= 1.0).then(|| settled as f64 / elapsed)
    }
}

fn report_progress(style: Progress, c: &crate::store::Counts, survivors: u64, rate: &Rate) {
    let settled = c.settled();
    let total = c.total();
    let per_s = rate.per_s(c, Instant::now());
    let left = total.saturating_sub(settled);
    let eta_s = per_s.filter(|_| left > 0).map(|r| left as f64 / r);
    let percent = 100.0 * settled as f64 / total.max(1) as f64;
    let speed = match (per_s, eta_s) {
        (Some(r), Some(eta)) => format!("{r:.1} jobs/s, ETA {}", duration_text(eta)),
        (Some(r), None) => format!("{r:.1} jobs/s"),
        (None, _) => "measuring the rate".to_string(),
    };
    let text = format!(
        "{settled}/{total} jobs ({percent:.0} %), {speed}, {survivors} survivors, {} rejected, {} failed",
        c.rejected, c.failed
    );
    match style {
        Progress::Line => eprint!("\r{text}   "),
        Progress::Lines => eprintln!("seeker: {text}"),
        Progress::Log => tracing::info!(
            settled,
            total,
            pending = c.pending,
            leased = c.leased,
            done = c.done,
            rejected = c.rejected,
            failed = c.failed,
            survivors,
            rate_per_s = per_s,
            eta_s,
            "progress"
        ),
        Progress::Off => {}
    }
}

/// A duration for people: `42 s`, `7 min 5 s`, `3 h 20 min`.
fn duration_text(s: f64) -> String {
    let s = s.round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {} s", s / 60, s % 60),
        _ => format!("{} h {} min", s / 3600, (s % 3600) / 60),
    }
}

/// Puts every candidate of the space in the job table, in chunks. Inserting
/// a job that is already there changes nothing, so an enumeration cut short
/// by a crash simply runs again.
pub async fn enumerate(store: &AnyStore, space: &Space) -> Result<(), RunError> {
    let mut chunk: Vec<(u64, Design)> = Vec::with_capacity(ENUMERATION_CHUNK);
    for c in space.candidates() {
        let design: Design = c
            .design
            .into_iter()
            .map(|(n, v)| (n.to_string(), v))
            .collect();
        chunk.push((c.index, design));
        if chunk.len() == ENUMERATION_CHUNK {
            store.insert_jobs(std::mem::take(&mut chunk)).await?;
        }
    }
    if !chunk.is_empty() {
        store.insert_jobs(chunk).await?;
    }
    Ok(())
}

/// Offers every stored feasible result to a fresh archive, so that a
/// restarted run goes on from the survivors it had.
async fn rebuild_archive(store: &AnyStore, archive: &mut SpaceArchive) -> Result<(), RunError> {
    let mut after = None;
    let mut offered = 0usize;
    loop {
        let page = store.results_page(after, 10_000).await?;
        let Some(last) = page.last() else { break };
        after = Some(last.job_id);
        let batch: Vec<(u64, Metrics)> = page
            .into_iter()
            .filter(|r| r.state == crate::store::JobState::Done)
            .map(|r| (r.job_id, r.metrics))
            .collect();
        offered += batch.len();
        archive.offer(&batch);
    }
    if offered > 0 {
        tracing::info!(
            results = offered,
            survivors = archive.archive.len(),
            "the archive is rebuilt from the stored results"
        );
    }
    Ok(())
}

/// Makes the stored survivors exactly the rebuilt archive's members. A
/// result and the survivor change it causes are two writes; a seeker killed
/// between them leaves the table behind the results, and since later
/// changes only name archive members, the difference would last. The
/// results are the truth and the archive is rebuilt from them, so the table
/// follows the archive.
async fn reconcile_survivors(store: &AnyStore, archive: &SpaceArchive) -> Result<(), RunError> {
    let front: BTreeSet<u64> = archive.archive.ids().into_iter().collect();
    let stored: BTreeSet<u64> = store.survivors().await?.iter().map(|r| r.job_id).collect();
    let insert: Vec<u64> = front.difference(&stored).copied().collect();
    let delete: Vec<u64> = stored.difference(&front).copied().collect();
    if !insert.is_empty() || !delete.is_empty() {
        tracing::warn!(
            added = insert.len(),
            removed = delete.len(),
            "the stored survivors disagreed with the stored results; corrected"
        );
        store.update_survivors(&insert, &delete).await?;
    }
    Ok(())
}

/// The evaluator a worker makes from the spec it received at registration.
pub fn evaluator_from_spec(spec: &str) -> Result<Arc<dyn Evaluate>, String> {
    let spec: RunSpec =
        serde_json::from_str(spec).map_err(|e| format!("the run's spec is not readable: {e}"))?;
    let (_, evaluator) = spec.evaluator().map_err(|e| e.to_string())?;
    Ok(Arc::new(SpaceEval(evaluator)))
}

/// The benchmark evaluator a `worker --bench-eval` makes from the spec it
/// received: [`crate::worker::BenchEval`] for a run without a space (the
/// coordinator benchmark's), [`SpaceBenchEval`] for a space's run.
pub fn bench_evaluator_from_spec(spec: &str) -> Result<Arc<dyn Evaluate>, String> {
    if spec.is_empty() {
        return Ok(Arc::new(crate::worker::BenchEval));
    }
    let spec: RunSpec =
        serde_json::from_str(spec).map_err(|e| format!("the run's spec is not readable: {e}"))?;
    let space = Space::parse(&spec.space_path, &spec.space_text).map_err(|e| e.to_string())?;
    Ok(Arc::new(SpaceBenchEval::new(&space)))
}

/// A benchmark evaluator for a space's run, never the default: it returns
/// every metric the space's tests declare, without simulating, so that the
/// seeker's whole path (constraints, the archive, the stored survivors) is
/// measured at a scale the simulator would take hours for. The flags
/// (`can_move`, `reached_30mph`, `reached_50mph`) are 1, so constraints on
/// them admit the candidate; every other metric is a pseudo-random value in
/// [0, 1) from a hash of the design and the metric's name.
#[derive(Debug, Clone)]
pub struct SpaceBenchEval {
    names: Vec<String>,
}

impl SpaceBenchEval {
    pub fn new(space: &Space) -> Self {
        Self {
            names: result_metric_names(space),
        }
    }
}

impl Evaluate for SpaceBenchEval {
    fn evaluate(&self, job: &JobSpec) -> Result<Metrics, String> {
        let design = serde_json::to_string(&job.design).map_err(|e| e.to_string())?;
        let flags = [".can_move", ".reached_30mph", ".reached_50mph"];
        Ok(self
            .names
            .iter()
            .map(|name| {
                let value = if flags.iter().any(|f| name.ends_with(f)) {
                    1.0
                } else {
                    let h = fnv1a(&design, fnv1a(name, 0xcbf2_9ce4_8422_2325));
                    // The top 53 bits, as a fraction.
                    (h >> 11) as f64 / (1u64 << 53) as f64
                };
                (name.clone(), value)
            })
            .collect())
    }
}

fn fnv1a(text: &str, seed: u64) -> u64 {
    let mut h = seed;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::Counts;

    fn counts(done: u64, pending: u64) -> Counts {
        Counts {
            done,
            pending,
            ..Counts::default()
        }
    }

    #[test]
    fn the_rate_counts_only_what_this_start_settled() {
        // A resumed run: 1,000 jobs settled before this start.
        let rate = Rate::new(&counts(1000, 500));
        let at = |s: u64| rate.since + Duration::from_secs(s);
        // Nothing settled since: no rate, however long it has been.
        assert_eq!(rate.per_s(&counts(1000, 500), at(30)), None);
        // Settled, but within the first second: no rate yet.
        assert_eq!(rate.per_s(&counts(1010, 490), rate.since), None);
        // 50 jobs in 10 s is 5 jobs/s, not 105.
        let r = rate.per_s(&counts(1050, 450), at(10)).unwrap();
        assert!((r - 5.0).abs() < 1e-9, "{r}");
    }

    #[test]
    fn durations_read_as_people_write_them() {
        assert_eq!(duration_text(42.4), "42 s");
        assert_eq!(duration_text(425.0), "7 min 5 s");
        assert_eq!(duration_text(12_000.0), "3 h 20 min");
    }
}
