//! Reading a run back: where its results are (the space's default
//! database, any database URL, or a running seeker over gRPC), its status,
//! its criteria and the viewer's source for it. `export` writes its rows.

use std::path::PathBuf;

use seeker_client::control::ControlClient;
use seeker_model::job::{Design, Metrics};
use seeker_model::space::Space;
use seeker_store::{AnyStore, Store, StoreError};
use seeker_viewer::source::{RunView, SeekerSource, StoreSource, ViewSourceError};

/// Where a run's results are read from.
#[derive(Debug, Clone)]
pub enum RunSource {
    /// A space file: its default database, beside it.
    Space(PathBuf),
    /// A database URL (`sqlite://PATH`, `postgres://...`).
    Db(String),
    /// A running seeker's gRPC address, with the token if one is needed and
    /// the TLS settings for an `https://` one.
    Seeker {
        url: String,
        token: Option<String>,
        tls: seeker_proto::transport::ClientTls,
    },
}

/// One result as the read commands show it.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub job_id: u64,
    /// `done`, `rejected` (by a constraint) or `survivor`.
    pub state: String,
    pub design: Design,
    pub metrics: Metrics,
}

#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    #[error("the database: {0}")]
    Store(#[from] StoreError),
    #[error(transparent)]
    Client(#[from] seeker_client::control::ClientError),
    #[error("{0} holds no run")]
    NoRun(String),
    /// A `--space` that names no file, and no run's database beside it.
    #[error("the space file {0} does not exist; give the one the run was started with")]
    NoSpace(String),
    #[error("a survivor from the seeker has a malformed design: {0}")]
    Malformed(String),
    #[error("{0}")]
    Spec(String),
    #[error(transparent)]
    View(#[from] ViewSourceError),
    /// Writing the rows out: a reader that went away is one (`main` ends
    /// quietly on a closed pipe).
    #[error("writing the rows: {0}")]
    Write(#[from] std::io::Error),
}

/// Where a read command reads: a run's database, opened, with its URL, or
/// a running seeker to ask.
pub(crate) enum Opened<'a> {
    Store(AnyStore, String),
    Seeker {
        url: &'a str,
        token: Option<&'a str>,
        tls: &'a seeker_proto::transport::ClientTls,
    },
}

pub(crate) async fn open(source: &RunSource) -> Result<Opened<'_>, ResultsError> {
    let url = match source {
        RunSource::Space(p) => space_db(p)?,
        RunSource::Db(u) => u.clone(),
        RunSource::Seeker { url, token, tls } => {
            return Ok(Opened::Seeker {
                url,
                token: token.as_deref(),
                tls,
            });
        }
    };
    Ok(Opened::Store(open_db(&url).await?, url))
}

/// The database beside the space `p`; a space file that is missing is
/// said to be, unless its database is there all the same.
fn space_db(p: &std::path::Path) -> Result<String, ResultsError> {
    let url = seeker_model::spec::default_db(p);
    let db_missing = url
        .strip_prefix("sqlite://")
        .is_some_and(|path| !std::path::Path::new(path).exists());
    if db_missing && !p.exists() {
        return Err(ResultsError::NoSpace(p.display().to_string()));
    }
    Ok(url)
}

/// Opens the database at `url`, which must hold a run.
pub async fn open_db(url: &str) -> Result<AnyStore, ResultsError> {
    // Opening a SQLite file that does not exist would create an empty one.
    if let Some(path) = url.strip_prefix("sqlite://")
        && !std::path::Path::new(path).exists()
    {
        return Err(ResultsError::NoRun(path.to_string()));
    }
    let store = AnyStore::open_existing(url).await?;
    if store.run_info().await?.is_none() {
        return Err(ResultsError::NoRun(url.to_string()));
    }
    Ok(store)
}

/// A run's status: from a running seeker over gRPC (`live` true), or from
/// its database alone, which tells counts, survivors and state but no rate.
pub async fn status(
    source: &RunSource,
) -> Result<(seeker_proto::StatusResponse, bool), ResultsError> {
    let (store, url) = match open(source).await? {
        Opened::Store(store, url) => (store, url),
        Opened::Seeker { url, token, tls } => {
            let s = ControlClient::connect_with(url, token, tls)
                .await?
                .status()
                .await?;
            return Ok((s, true));
        }
    };
    let info = store.run_info().await?.ok_or(ResultsError::NoRun(url))?;
    let counts = store.counts().await?;
    let state =
        seeker_coordinator::run_state(info.control, info.enumeration_complete, Some(&counts));
    let workers = store.workers().await?;
    let quarantined = seeker_store::Isolation::quarantined_workers(&store).await?;
    Ok((
        seeker_proto::StatusResponse {
            run_state: state as i32,
            counts: Some(seeker_proto::Counts {
                pending: counts.pending,
                leased: counts.leased,
                done: counts.done,
                failed: counts.failed,
                rejected: counts.rejected,
            }),
            survivors: store.survivor_count().await?,
            rate_per_s: 0.0,
            workers: workers
                .into_iter()
                .map(|w| seeker_proto::WorkerInfo {
                    worker_id: w.worker_id,
                    name: w.name,
                    threads: w.threads,
                    last_heartbeat_ms: w.last_heartbeat_ms,
                    quarantine_reason: quarantined
                        .iter()
                        .find(|q| q.worker_id == w.worker_id)
                        .map(|q| q.reason.clone())
                        .unwrap_or_default(),
                })
                .collect(),
            enumeration_complete: info.enumeration_complete,
            candidates: 0,
            search: None,
            // Kept by the seeker that refused them, not in the database.
            refused_workers: Vec::new(),
            // The policy is the running seeker's and is not stored.
            checks: Some(seeker_coordinator::spot_check_status(
                seeker_store::SpotChecks::check_summary(&store).await?,
                None,
            )),
        },
        false,
    ))
}

/// The names of the run's criteria (`test.metric`), in the space's order:
/// the columns a table of survivors shows beside the design variables. They
/// come from the spec recorded with the run (or served by the seeker), so
/// they are the run's even if the space file changed since.
pub async fn criteria(source: &RunSource) -> Result<Vec<String>, ResultsError> {
    let (spec, origin) = match open(source).await? {
        Opened::Store(store, url) => {
            let info = store
                .run_info()
                .await?
                .ok_or_else(|| ResultsError::NoRun(url.clone()))?;
            (info.meta.spec, url)
        }
        Opened::Seeker { url, token, tls } => {
            let client = ControlClient::connect_with(url, token, tls).await?;
            (client.spec().await?, url.to_string())
        }
    };
    let space = seeker_model::spec::space_from_spec(&spec, &origin)
        .map_err(|e| ResultsError::Spec(e.to_string()))?;
    Ok(space.criteria.iter().map(|c| c.metric.clone()).collect())
}

/// Opens the viewer's source for a run: for a space, its default database described by the
/// space file; for a database, the run it holds described by the spec
/// recorded with it; for a seeker, its control service. Returns the
/// source and what it reads, for the operator.
pub async fn open_view(source: &RunSource) -> Result<(RunView, String), ResultsError> {
    match source {
        RunSource::Space(path) => {
            let space = Space::load(path).map_err(|e| ResultsError::Spec(e.to_string()))?;
            let db = seeker_model::spec::default_db(path);
            let store = open_db(&db).await?;
            Ok((RunView::Store(StoreSource::new(store, &space)), db))
        }
        RunSource::Db(db) => {
            let store = open_db(db).await?;
            let view = StoreSource::from_run(store, db).await?;
            Ok((RunView::Store(view), db.clone()))
        }
        RunSource::Seeker { url, token, tls } => {
            let client = ControlClient::connect_with(url, token.as_deref(), tls).await?;
            let view = SeekerSource::from_client(client).await?;
            Ok((
                RunView::Seeker(Box::new(view)),
                format!("the seeker at {url}"),
            ))
        }
    }
}
