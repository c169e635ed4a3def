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
//! run over and resumes it as a restart would. With `--http` a standby
//! serves the viewer meanwhile, read from the database and marked as a
//! standby's (`standby_view.rs`), and hands its socket to the owner's
//! viewer at the takeover. A start that finds its run taken over stops.

use std::future::Future;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::net::TcpListener;

use seeker_client::worker::{WorkerError, WorkerOptions, WorkerSummary, run_worker};
use seeker_coordinator::{Coordinator, CoordinatorConfig, SeekerError};
use seeker_model::evaluate::SetupError;
use seeker_model::job::{Design, Evaluate};
use seeker_model::space::{Space, SpaceError};
use seeker_model::spec::{
    RunSpec, SpaceBenchEval, SpaceEval, SpecError, default_db, legacy_digest, result_metric_names,
};
use seeker_store::{AnyStore, OwnerClaim, Ownership, RunInfo, RunMeta, Store, StoreError};

mod archive;
mod ownership;
mod progress;

use archive::{SpaceAdmit, SpaceArchive};
use ownership::{Claim, StandbyView, claim_run, keep_ownership};
use progress::Reporter;

/// How long a finished run keeps serving before it exits: a few of the
/// workers' polling intervals.
const FINISH_GRACE: Duration = Duration::from_secs(2);

/// How many candidates go into the job table per insert.
const ENUMERATION_CHUNK: usize = 10_000;

/// The run owner's lease by default: long enough to ride out a slow
/// database moment, short enough that a standby takes a dead owner's run
/// over within about this long.
pub const DEFAULT_OWNER_LEASE: Duration = Duration::from_secs(10);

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
    /// A port that cannot be bound, named with the flag that sets it.
    #[error("{}", listen_text(flag, *addr, error))]
    Listen {
        flag: &'static str,
        addr: SocketAddr,
        error: std::io::Error,
    },
    #[error(
        "the database holds a run of another space (or another version of its files); use a new --db or delete {0}"
    )]
    OtherRun(String),
    #[error(
        "the run in {db} was evaluated by {stored}; this seeker evaluates by {ours}, and one front must not mix two models' results: resume it with the seeker that started it, or start afresh with another --db"
    )]
    OtherEvaluator {
        db: String,
        stored: String,
        ours: String,
    },
    #[error(transparent)]
    Token(#[from] seeker_proto::token::TokenError),
    #[error(transparent)]
    Spec(SpecError),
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
    #[error(transparent)]
    Search(#[from] crate::search_run::SearchError),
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
    Tls(seeker_coordinator::ServeError),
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

impl From<SpecError> for RunError {
    fn from(e: SpecError) -> Self {
        match e {
            SpecError::Space(e) => RunError::Space(e),
            SpecError::Setup(e) => RunError::Setup(e),
            e @ SpecError::Unreadable { .. } => RunError::Spec(e),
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
    pub tls: Option<seeker_proto::transport::ServerTls>,
    /// Serve a non-loopback address without a token all the same.
    pub insecure_no_token: bool,
    /// Serve `/metrics` without the token even when one is set, for a
    /// scraper that cannot send it.
    pub metrics_without_token: bool,
    /// Evaluate with the bench evaluator (every metric invented, for
    /// benchmarks of the seeker's machinery), in the local workers and on
    /// every remote one: the run then admits only `worker --bench-eval`,
    /// and a real run never admits it.
    pub bench_eval: bool,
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
    /// Which results are evaluated again by another worker.
    pub spot_checks: seeker_coordinator::CheckPolicy,
    /// The most candidates a space may have ([`DEFAULT_MAX_CANDIDATES`]
    /// unless raised): a bigger one is refused before anything is written.
    pub max_candidates: u64,
}

/// How long the seeker's own workers, once stopped, try to return their
/// last results.
const LOCAL_STOP_GRACE: Duration = Duration::from_secs(10);

/// The default limit on a space's candidates: ten million rows are some
/// 2.7 GB of job table (at the 265 bytes a row a 1.1-million-row table took
/// in issue #15) and 16 CPU hours of FMTV simulation (at docs/performance.md's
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
    /// For a guided search, what it searched: `total` counts only the
    /// candidates it proposed.
    pub search: Option<SearchSummary>,
    /// The spot checks of the run so far.
    pub checks: seeker_store::CheckSummary,
}

/// What a guided search searched, for its final line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SearchSummary {
    /// `refine` or `nsga2`.
    pub strategy: String,
    /// The evaluations it was allowed.
    pub budget: u64,
    /// The space's candidates, after its exclusions when they are counted.
    pub space: u64,
}

/// Why `addr`, given with `flag`, cannot be listened on, and what to do
/// about a port that is taken: another address, or port 0 for any free
/// one (the address taken is printed).
pub fn listen_text(flag: &str, addr: SocketAddr, error: &std::io::Error) -> String {
    match error.kind() {
        std::io::ErrorKind::AddrInUse => format!(
            "cannot listen on {addr} ({flag}): another process is using that port; \
             give another address with {flag} ADDR, or port 0 for any free one ({flag} {}:0)",
            addr.ip()
        ),
        std::io::ErrorKind::AddrNotAvailable => format!(
            "cannot listen on {addr} ({flag}): this machine has no such address; \
             give one of its own with {flag} ADDR, e.g. {flag} 127.0.0.1:{}",
            addr.port()
        ),
        _ => format!("cannot listen on {addr} ({flag}): {error}"),
    }
}

/// The ports of a start, bound before the job table is opened: a port that
/// is taken then leaves nothing written, not a run that reads `running`
/// with nothing serving it.
pub(crate) struct Ports {
    /// gRPC, `--listen`; taken by a standby's server or the coordinator's.
    pub(crate) grpc: Option<TcpListener>,
    /// The viewer, `--http`, when it is served.
    pub(crate) http: Option<TcpListener>,
}

impl Ports {
    async fn bind(cfg: &StartConfig) -> Result<Self, RunError> {
        let grpc = bind("--listen", cfg.listen).await?;
        let http = match cfg.http {
            Some(addr) => Some(bind("--http", addr).await?),
            None => None,
        };
        Ok(Self {
            grpc: Some(grpc),
            http,
        })
    }
}

/// What a start refused a port says: that its run is owned already, when
/// the port is taken most likely by that owner (a second `start` of the
/// same run), and else the port's own error. Read only: the database is
/// not created to find out.
async fn owner_instead(cfg: &StartConfig, e: RunError) -> RunError {
    let in_use = matches!(&e, RunError::Listen { error, .. } if error.kind() == std::io::ErrorKind::AddrInUse);
    if !in_use || cfg.standby {
        return e;
    }
    let db = cfg.db.clone().unwrap_or_else(|| default_db(&cfg.space));
    // A database that does not answer soon is not worth the wait: the
    // port's error is true either way.
    let Ok(Ok(store)) =
        tokio::time::timeout(Duration::from_secs(3), AnyStore::open_existing(&db)).await
    else {
        return e;
    };
    let now = seeker_coordinator::now_ms();
    match store.owner().await {
        Ok(Some(owner)) if !owner.lapsed(now) && !owner.process_gone() => RunError::Owned {
            db,
            owner: owner.describe(now),
        },
        _ => e,
    }
}

/// Binds `addr`, given with `flag`.
pub(crate) async fn bind(flag: &'static str, addr: SocketAddr) -> Result<TcpListener, RunError> {
    TcpListener::bind(addr)
        .await
        .map_err(|error| RunError::Listen { flag, addr, error })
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
    shutdown: impl Future<Output = ()>,
) -> Result<RunSummary, RunError> {
    let started = Instant::now();
    tokio::pin!(shutdown);
    let Prepared {
        space,
        evaluator,
        meta,
        token,
        serve_options,
        guided,
        planned,
    } = prepare(cfg)?;
    let search_summary = guided.as_ref().map(|c| SearchSummary {
        strategy: c.strategy.name().to_string(),
        budget: c.budget as u64,
        space: space.stated_size(),
    });
    let mut ports = match Ports::bind(cfg).await {
        Ok(ports) => ports,
        Err(e) => return Err(owner_instead(cfg, e).await),
    };
    let search_progress = seeker_model::search_progress::SharedProgress::default();
    let db = cfg.db.clone().unwrap_or_else(|| default_db(&cfg.space));
    let store = AnyStore::open(&db).await?;
    let view = StandbyView {
        options: &serve_options,
        db: &db,
        space: &space,
        token: token.clone(),
    };
    // The evaluator the run admits is the local workers' own: this build's
    // simulator, or its bench evaluator under `--evaluator bench`.
    let identity = evaluator.identity();
    check_evaluator(&store, &db, &identity).await?;
    let (fence, standby_listener, standby_viewer) =
        match claim(cfg, &store, &db, &meta, &view, &mut ports, &mut shutdown).await? {
            // A standby hands on the sockets it served while it waited.
            Claim::Owner {
                fence,
                listener,
                viewer,
            } => (
                fence,
                listener.or(ports.grpc.take()),
                viewer.or(ports.http.take()),
            ),
            Claim::Stopped => return stopped_waiting(&store, db, started).await,
        };
    let (renewal, lost) = keep_ownership(store.clone(), fence.clone(), cfg.owner_lease);
    let info = init_run(&store, &meta, &db).await?;
    // A run begun before its evaluator was recorded takes this one's.
    store
        .record_run_evaluator(&identity_text(&identity))
        .await?;
    // A space of one chunk takes a moment to write, and is whole in the
    // table before the port opens, so that its first status shows it all;
    // a bigger one is enumerated in the background once the port is open.
    // A guided search proposes its generations into the table in the
    // enumeration's place (`search_run`), always once the port is open.
    let enumerate_later =
        !info.enumeration_complete && (guided.is_some() || space.size() > ENUMERATION_CHUNK as u64);
    let core = coordinator(
        cfg,
        &store,
        &space,
        &info,
        (enumerate_later, planned),
        identity,
    )
    .await?;
    if guided.is_some() {
        core.set_search_progress(Arc::clone(&search_progress));
    }
    let serve_options = seeker_coordinator::ServeOptions {
        token: token.clone(),
        ..serve_options
    };
    let search_view = guided.is_some().then(|| Arc::clone(&search_progress));
    let mut running = serve(
        cfg,
        (standby_listener, standby_viewer),
        core,
        (&space, search_view),
        serve_options,
        lost,
    )
    .await?;
    announce_start(cfg, &space, &db, &running);
    if enumerate_later {
        running.enumeration = Some(spawn_enumeration(
            &running.core,
            &space,
            guided,
            search_progress,
        ));
    }
    running.start_local_workers(cfg, evaluator, token);

    // The rate counts only what this start settles: after a resume, the
    // jobs settled before it were not done in this process's time.
    let mut progress = Reporter::new(cfg.progress, &running.core.store().counts().await?, planned);
    let ending = running.wait(&mut progress, &mut shutdown).await?;
    let core = running.finish(&progress, ending).await?;
    let (over, counts) = core.finished().await?;
    // A signal that came as the last jobs settled (or while the local
    // workers returned them) stopped nothing: the run is over, and says so
    // rather than offering to resume it.
    let ending = match ending {
        Ending::Stopped if over => Ending::Finished,
        other => other,
    };
    if cfg.progress != Progress::Off {
        let survivors = core.store().survivor_count().await.unwrap_or(0);
        progress.finish(&counts, survivors, ending == Ending::Finished);
    }
    // Released on a clean exit, so that the next start need not wait for
    // the lease to lapse.
    renewal.abort();
    if let Err(e) = store.release_ownership(&fence).await {
        tracing::warn!(error = %e, "could not release the run's ownership; its lease lapses by itself");
    }
    Ok(RunSummary {
        db,
        finished: ending == Ending::Finished,
        cancelled: ending == Ending::Cancelled,
        total: counts.total(),
        done: counts.done,
        rejected: counts.rejected,
        failed: counts.failed,
        survivors: core.store().survivor_count().await?,
        elapsed: started.elapsed(),
        search: search_summary,
        checks: seeker_store::SpotChecks::check_summary(core.store()).await?,
    })
}

/// What the checks of a start make ready before the job table is opened.
struct Prepared {
    space: Space,
    evaluator: Arc<dyn Evaluate>,
    meta: RunMeta,
    token: Option<String>,
    serve_options: seeker_coordinator::ServeOptions,
    /// The guided search's settings, or `None` for the whole grid.
    guided: Option<seeker_search::Config>,
    /// How many candidates the run puts in the table: the space's, or the
    /// search's budget.
    planned: u64,
}

/// Checks `cfg` and reads the space before anything is written: the
/// lease limits, TLS beside local workers, the TLS files, the token
/// against the addresses served, then the space and its size.
fn prepare(cfg: &StartConfig) -> Result<Prepared, RunError> {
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
    let serve_options = seeker_coordinator::ServeOptions {
        token: None,
        tls: cfg.tls.as_ref().map(|t| t.identity.clone()),
        client_ca_pem: cfg.tls.as_ref().and_then(|t| t.client_ca_pem.clone()),
    };
    seeker_coordinator::check_tls(&serve_options).map_err(RunError::Tls)?;
    // The token first, so that an exposed address is refused before
    // anything is read or written.
    let token = seeker_proto::token::load_token(cfg.token_file.as_deref())?;
    check_exposure(cfg, token.is_some())?;
    let (spec, space, simulator) = RunSpec::prepare(&cfg.space)?;
    let evaluator: Arc<dyn Evaluate> = if cfg.bench_eval {
        Arc::new(SpaceBenchEval::new(&space))
    } else {
        Arc::new(SpaceEval(simulator))
    };
    let guided = match &space.search {
        seeker_model::space::SearchSettings::Guided(c) => Some(c.clone()),
        seeker_model::space::SearchSettings::Grid => None,
    };
    // A guided search puts its budget in the table, not the whole space;
    // a grid the candidates its exclusions leave, where they are counted.
    // A budget past the space's size is spent when every candidate is
    // evaluated: the progress counts to the space's size then, and the
    // user is told why.
    let planned = guided.as_ref().map_or(space.stated_size(), |c| {
        (c.budget as u64).min(space.stated_size())
    });
    if let Some(c) = &guided
        && c.budget as u64 > space.stated_size()
    {
        let text = format!(
            "the search's budget of {} is more than the space's {} candidates; it ends when it has evaluated every one it can reach",
            c.budget,
            space.stated_size()
        );
        match cfg.progress {
            Progress::Line | Progress::Lines => crate::say!("seeker: {text}"),
            Progress::Log | Progress::Off => tracing::warn!("{text}"),
        }
    }
    if guided.as_ref().map_or(space.size(), |c| c.budget as u64) > cfg.max_candidates {
        return Err(RunError::TooManyCandidates {
            space: cfg.space.clone(),
            candidates: space.size(),
            max: cfg.max_candidates,
        });
    }
    let spec_json = serde_json::to_string(&spec).map_err(|e| RunError::Encode(e.to_string()))?;
    let meta = RunMeta {
        space_digest: spec.digest(),
        spec: spec_json,
        tests: space.tests.iter().map(|t| t.name.clone()).collect(),
        metric_names: result_metric_names(&space),
    };
    Ok(Prepared {
        space,
        evaluator,
        meta,
        token,
        serve_options,
        guided,
        planned,
    })
}

/// Whether the database holds a run of another space than `meta`'s (or of
/// the same space under the digest of an older seeker).
fn is_other_run(info: &RunInfo, meta: &RunMeta) -> bool {
    info.meta.space_digest != meta.space_digest
        && info.meta.space_digest != legacy_digest(&meta.spec)
}

/// Claims the run in `store` for this process, refusing another run's
/// database before its owner row is touched.
async fn claim(
    cfg: &StartConfig,
    store: &AnyStore,
    db: &str,
    meta: &RunMeta,
    view: &StandbyView<'_>,
    ports: &mut Ports,
    shutdown: &mut (impl Future<Output = ()> + Unpin),
) -> Result<Claim, RunError> {
    if let Some(info) = store.run_info().await?
        && is_other_run(&info, meta)
    {
        return Err(RunError::OtherRun(db.to_string()));
    }
    // The address bound, so that with port 0 a standby's refusals name the
    // port the workers can dial.
    let address = ports
        .grpc
        .as_ref()
        .and_then(|l| l.local_addr().ok())
        .unwrap_or(cfg.listen);
    let owner = OwnerClaim::of_this_process(address.to_string());
    claim_run(cfg, store, &owner, db, view, ports, shutdown).await
}

/// The summary of a standby stopped before it took the run over.
async fn stopped_waiting(
    store: &AnyStore,
    db: String,
    started: Instant,
) -> Result<RunSummary, RunError> {
    let counts = store.counts().await?;
    Ok(RunSummary {
        db,
        finished: false,
        total: counts.total(),
        done: counts.done,
        rejected: counts.rejected,
        failed: counts.failed,
        survivors: store.survivor_count().await?,
        elapsed: started.elapsed(),
        cancelled: false,
        search: None,
        checks: seeker_store::SpotChecks::check_summary(store).await?,
    })
}

/// The run's record in the job table, written on the first start; checked
/// again once owned, since another start may have written it meanwhile.
async fn init_run(store: &AnyStore, meta: &RunMeta, db: &str) -> Result<RunInfo, RunError> {
    match store.run_info().await? {
        Some(info) if is_other_run(&info, meta) => Err(RunError::OtherRun(db.to_string())),
        Some(info) => Ok(info),
        None => Ok(store.init_run(meta, seeker_coordinator::now_ms()).await?),
    }
}

/// An evaluator as the run records it: `KIND (MODEL)`.
fn identity_text(e: &seeker_model::job::Identity) -> String {
    format!("{} ({})", e.kind, e.model)
}

/// Refuses a run whose results another evaluator computed, before its
/// owner row is touched: one front must not mix two models' results.
async fn check_evaluator(
    store: &AnyStore,
    db: &str,
    identity: &seeker_model::job::Identity,
) -> Result<(), RunError> {
    let ours = identity_text(identity);
    match store.run_evaluator().await? {
        Some(stored) if stored != ours => Err(RunError::OtherEvaluator {
            db: db.to_string(),
            stored,
            ours,
        }),
        _ => Ok(()),
    }
}

/// The coordinator of the run: the space's verdict and its archive rebuilt
/// from the stored results, over a job table that holds the whole space
/// unless `enumerate_later`.
async fn coordinator(
    cfg: &StartConfig,
    store: &AnyStore,
    space: &Space,
    info: &RunInfo,
    (enumerate_later, planned): (bool, u64),
    identity: seeker_model::job::Identity,
) -> Result<Arc<Coordinator<AnyStore>>, RunError> {
    let enumerate_now = !info.enumeration_complete && !enumerate_later;
    if enumerate_now {
        enumerate(store, space).await?;
    }
    let archive = SpaceArchive::new(space)?;
    // Expired leases are swept at least twice per TTL, so a lost worker's
    // jobs wait at most one and a half TTLs before going back to the queue.
    let defaults = CoordinatorConfig::default();
    let config = CoordinatorConfig {
        lease_ttl: cfg.lease_ttl,
        sweep_interval: defaults.sweep_interval.min(cfg.lease_ttl / 2),
        spot_checks: cfg.spot_checks,
        ..defaults
    };
    let core = Coordinator::new(store.clone(), config)
        .await?
        .with_evaluator(identity)
        .with_admit(SpaceAdmit(space.constraints.clone()))
        .with_archive(archive);
    core.rebuild_front().await?;
    // The run is this process's now: what the dead seeker's own workers
    // held goes back at once, and its crash costs the jobs no attempt.
    let released = core.release_dead_local_leases().await?;
    if released > 0 && matches!(cfg.progress, Progress::Line | Progress::Lines) {
        crate::say!(
            "seeker: {released} jobs the previous seeker's own workers held are pending again, no attempt charged"
        );
    }
    core.set_candidates(planned);
    if enumerate_now {
        core.mark_enumeration_complete().await?;
    }
    Ok(Arc::new(core))
}

/// The stop signals of a run. The local workers stop first and the servers
/// after them, so that the results of the jobs the workers hold still have
/// a seeker to go to.
struct Stops {
    servers: tokio::sync::watch::Sender<bool>,
    workers: tokio::sync::watch::Sender<bool>,
}

impl Stops {
    fn new() -> Self {
        Self {
            servers: tokio::sync::watch::channel(false).0,
            workers: tokio::sync::watch::channel(false).0,
        }
    }

    /// Stops everything at once, for a run that cannot go on.
    fn all(&self) {
        self.workers.send_replace(true);
        self.servers.send_replace(true);
    }
}

/// A future that completes once `stop` is sent (or dropped).
fn stopped(stop: &tokio::sync::watch::Sender<bool>) -> impl Future<Output = ()> + Send + 'static {
    let mut rx = stop.subscribe();
    async move {
        let _ = rx.wait_for(|s| *s).await;
    }
}

/// How the wait for the run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ending {
    /// Every job is settled.
    Finished,
    /// A Cancel call ended the run.
    Cancelled,
    /// The shutdown signal stopped it; the next start resumes.
    Stopped,
}

type ViewerTask = tokio::task::JoinHandle<std::io::Result<()>>;

/// A run being served: what the wait watches and the finish stops.
struct Running {
    core: Arc<Coordinator<AnyStore>>,
    /// The gRPC address workers dial.
    addr: SocketAddr,
    server: tokio::task::JoinHandle<Result<(), seeker_coordinator::ServeError>>,
    /// The viewer's address and task, when it is served.
    viewer: Option<(SocketAddr, ViewerTask)>,
    /// The background enumeration of a big space, until it ends.
    enumeration: Option<tokio::task::JoinHandle<Result<(), RunError>>>,
    workers: Vec<tokio::task::JoinHandle<Result<WorkerSummary, WorkerError>>>,
    stops: Stops,
    /// Why this seeker lost the run, should it.
    lost: tokio::sync::oneshot::Receiver<String>,
}

/// Serves gRPC and the viewer with `/metrics` on the sockets bound at the
/// start (`Ports`) or handed on by a standby, binding only what is missing.
async fn serve(
    cfg: &StartConfig,
    (standby_listener, standby_viewer): (Option<TcpListener>, Option<TcpListener>),
    core: Arc<Coordinator<AnyStore>>,
    (space, search): (
        &Space,
        Option<seeker_model::search_progress::SharedProgress>,
    ),
    serve_options: seeker_coordinator::ServeOptions,
    lost: tokio::sync::oneshot::Receiver<String>,
) -> Result<Running, RunError> {
    let listen_error = |error| RunError::Listen {
        flag: "--listen",
        addr: cfg.listen,
        error,
    };
    let listener = match standby_listener {
        Some(listener) => listener,
        None => bind("--listen", cfg.listen).await?,
    };
    let addr = listener.local_addr().map_err(listen_error)?;
    let stops = Stops::new();
    let token = serve_options.token.clone();
    let server = tokio::spawn(seeker_coordinator::serve_with(
        listener,
        Arc::clone(&core),
        serve_options,
        stopped(&stops.servers),
    ));
    let viewer = match cfg.http {
        Some(http) => Some(
            serve_viewer(
                http,
                standby_viewer,
                &core,
                (space, search),
                (token, cfg.metrics_without_token),
                &stops,
            )
            .await?,
        ),
        None => None,
    };
    Ok(Running {
        core,
        addr,
        server,
        viewer,
        enumeration: None,
        workers: vec![],
        stops,
        lost,
    })
}

/// Serves the viewer and `/metrics` on `http` until the servers stop.
async fn serve_viewer(
    http: SocketAddr,
    standby_viewer: Option<TcpListener>,
    core: &Arc<Coordinator<AnyStore>>,
    (space, search): (
        &Space,
        Option<seeker_model::search_progress::SharedProgress>,
    ),
    (token, metrics_open): (Option<String>, bool),
    stops: &Stops,
) -> Result<(SocketAddr, ViewerTask), RunError> {
    // A standby that took the run over hands its viewer's socket on, so
    // that the viewer's port never closes either.
    let listener = match standby_viewer {
        Some(listener) => listener,
        None => bind("--http", http).await?,
    };
    let at = listener.local_addr().map_err(|error| RunError::Listen {
        flag: "--http",
        addr: http,
        error,
    })?;
    let mut source = seeker_viewer::source::StoreSource::new(core.store().clone(), space);
    if let Some(search) = search {
        source = source.with_search(search);
    }
    // `/metrics` tells the run's counts and workers: behind the token when
    // there is one, unless it was asked to stay open for a scraper.
    let metrics_token = token.clone().filter(|_| !metrics_open);
    let app = seeker_viewer::router(source, token)
        .merge(metrics_route(Arc::clone(core), metrics_token))
        .merge(crate::standby_view::role_route(None));
    let shutdown = stopped(&stops.servers);
    let task = tokio::spawn(async move {
        axum::serve(listener, app)
            .with_graceful_shutdown(shutdown)
            .await
    });
    Ok((at, task))
}

/// The space's candidates for people: after its exclusions, with the count
/// before them where they removed some, or before them where they were not
/// counted (a space past `COUNT_EXCLUSIONS_UP_TO`).
fn candidates_text(space: &Space) -> String {
    match space.admitted() {
        Some(n) if n == space.size() => format!("{n} candidates"),
        Some(n) => format!("{n} candidates ({} before exclusions)", space.size()),
        None => format!("{} candidates before exclusions", space.size()),
    }
}

/// Says where the run is served, the way the start reports its progress.
fn announce_start(cfg: &StartConfig, space: &Space, db: &str, running: &Running) {
    let scheme = if cfg.tls.is_some() { "https" } else { "http" };
    let addr = running.addr;
    let viewer_at = running
        .viewer
        .as_ref()
        .map(|(at, _)| format!("http://{at}/"));
    match cfg.progress {
        Progress::Line | Progress::Lines => {
            crate::say!("seeker: {}, job table {db}", candidates_text(space));
            crate::say!("seeker: workers connect to {scheme}://{addr}");
            if let Some(at) = &viewer_at {
                crate::say!("seeker: viewer at {at}");
            }
        }
        Progress::Log => tracing::info!(
            candidates = space.stated_size(),
            before_exclusions = space.size(),
            db = %db,
            grpc = %format!("{scheme}://{addr}"),
            viewer = viewer_at.as_deref().unwrap_or("none"),
            lease_ttl_s = cfg.lease_ttl.as_secs_f64(),
            "run started"
        ),
        Progress::Off => {}
    }
}

/// Enumerates a big space once the ports are open, so that the seeker
/// answers (and `status` shows how far it got) while it writes what may be
/// millions of rows; workers lease the jobs as they arrive.
/// A guided search (`guided`) proposes its generations in the
/// enumeration's place.
fn spawn_enumeration(
    core: &Arc<Coordinator<AnyStore>>,
    space: &Space,
    guided: Option<seeker_search::Config>,
    progress: seeker_model::search_progress::SharedProgress,
) -> tokio::task::JoinHandle<Result<(), RunError>> {
    let core = Arc::clone(core);
    let space = space.clone();
    tokio::spawn(async move {
        match guided {
            Some(c) => crate::search_run::drive(core, space, c, progress).await?,
            None => {
                enumerate(core.store(), &space).await?;
                core.mark_enumeration_complete().await?;
            }
        }
        Ok::<(), RunError>(())
    })
}

impl Running {
    /// Starts the local workers, which lease over gRPC like any other.
    fn start_local_workers(
        &mut self,
        cfg: &StartConfig,
        eval: Arc<dyn Evaluate>,
        token: Option<String>,
    ) {
        if cfg.local_workers == 0 {
            return;
        }
        let mut opts = WorkerOptions::new(format!("http://{}", self.addr), cfg.local_workers);
        opts.token = token;
        opts.name = "local".into();
        opts.local_key = Some(self.core.local_key().to_string());
        // The seeker waits for its own workers before it stops listening,
        // so they may take as long as a loaded database needs to take
        // their last results (a remote worker gives up sooner: its seeker
        // may be gone).
        opts.stop_grace = LOCAL_STOP_GRACE;
        self.workers.push(tokio::spawn(run_worker(
            opts,
            eval,
            stopped(&self.stops.workers),
        )));
    }

    /// Waits for every job to settle, a Cancel call or `shutdown`,
    /// reporting progress meanwhile. Losing the run, a failed enumeration
    /// or a stopped server stop everything and end the run with an error.
    async fn wait(
        &mut self,
        progress: &mut Reporter,
        shutdown: &mut (impl Future<Output = ()> + Unpin),
    ) -> Result<Ending, RunError> {
        loop {
            let (over, counts) = self.core.finished().await?;
            if over {
                return Ok(Ending::Finished);
            }
            // A cancelled run leases nothing for good: waiting on would only
            // keep the process alive for a run that cannot go on.
            if self.core.is_cancelled() {
                return Ok(Ending::Cancelled);
            }
            if progress.due() {
                let survivors = self.core.store().survivor_count().await.unwrap_or(0);
                progress.report(&counts, survivors);
            }
            tokio::select! {
                _ = tokio::time::sleep(Duration::from_millis(200)) => {}
                _ = &mut *shutdown => return Ok(Ending::Stopped),
                // Another seeker has the run now: every write this one tries
                // is refused, so it stops at once and leaves the run to the
                // owner.
                Ok(why) = &mut self.lost => {
                    self.stops.all();
                    return Err(RunError::OwnershipLost(why));
                }
                done = async {
                    match self.enumeration.as_mut() {
                        Some(task) => task.await,
                        None => std::future::pending().await,
                    }
                }, if self.enumeration.is_some() => {
                    self.enumeration = None;
                    let failure = match done {
                        Ok(Ok(())) => None,
                        Ok(Err(e)) => Some(e),
                        Err(e) => Some(RunError::Enumeration(e.to_string())),
                    };
                    if let Some(e) = failure {
                        self.stops.all();
                        return Err(e);
                    }
                }
                // The server stopping by itself (it failed) leaves no way for
                // the run to go on.
                outcome = &mut self.server => {
                    self.stops.all();
                    return Err(RunError::Serve(match outcome {
                        Ok(Ok(())) => "it stopped before the run finished".into(),
                        Ok(Err(e)) => e.to_string(),
                        Err(e) => e.to_string(),
                    }));
                }
            }
        }
    }

    /// Stops the run in order: the local workers return the jobs in hand,
    /// then the servers close. Finished or cancelled, it keeps answering
    /// for a moment first, so that remote workers asking for more work hear
    /// that the run is over and leave, instead of finding the seeker gone
    /// and waiting for it to come back. An enumeration cut short goes on
    /// from where it was at the next start.
    async fn finish(
        mut self,
        progress: &Reporter,
        ending: Ending,
    ) -> Result<Arc<Coordinator<AnyStore>>, RunError> {
        if let Some(task) = self.enumeration.take() {
            task.abort();
        }
        if ending == Ending::Stopped {
            progress.say("stopping: the local workers return the jobs in hand");
        } else {
            tokio::time::sleep(FINISH_GRACE).await;
        }
        self.stops.workers.send_replace(true);
        for w in self.workers {
            match w.await {
                Ok(Ok(_)) => {}
                Ok(Err(e)) => tracing::warn!(error = %e, "a local worker stopped with an error"),
                Err(e) => tracing::warn!(error = %e, "a local worker panicked"),
            }
        }
        self.stops.servers.send_replace(true);
        if let Some((_, task)) = self.viewer {
            let _ = task.await;
        }
        match self.server.await {
            Ok(Ok(())) => Ok(self.core),
            Ok(Err(e)) => Err(RunError::Serve(e.to_string())),
            Err(e) => Err(RunError::Serve(e.to_string())),
        }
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

/// `GET /metrics`: the coordinator's counters for Prometheus, behind
/// `token` when one is given (a scraper sends it as a bearer token:
/// Prometheus's `authorization` with a `credentials_file`).
pub fn metrics_route(core: Arc<Coordinator<AnyStore>>, token: Option<String>) -> axum::Router {
    let token: Option<Arc<str>> = token.map(Arc::from);
    axum::Router::new()
        .route(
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
        .layer(axum::middleware::from_fn(
            move |req: axum::extract::Request, next: axum::middleware::Next| {
                let token = token.clone();
                async move { seeker_viewer::check_token(token.as_deref(), req, next).await }
            },
        ))
}
