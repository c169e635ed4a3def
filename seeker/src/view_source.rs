//! The viewer's data from a run: the survivors with their design variables
//! and every metric, described with units and criterion senses, read either
//! from the run's job table ([`StoreSource`]) or from a running seeker over
//! its gRPC control service ([`SeekerSource`]).
//!
//! Used by `seeker start` (the page of the running run) and `seeker view`
//! (a finished or running run, from its database or from the seeker).

use std::collections::BTreeMap;

use crate::coordinator::client::{ClientError, ControlClient};
use crate::design::VARIABLES;
use crate::job::{Design, Metrics};
use crate::proto;
use crate::space::{Sense, Space, SpaceError, TestKind};
use crate::store::{AnyStore, Store};
use crate::viewer::{
    DesignValue, MetricInfo, RunStatus, Sense as ViewSense, Survivor, SurvivorSet, SurvivorSource,
    VariableInfo, ViewMeta, ViewerError,
};

/// How the viewer describes a run of `space`: the variables the space sets,
/// in the order tables show them; the criteria first, in the space's order
/// and with their senses, then every other metric of every test; each metric
/// with its unit.
pub fn view_meta(space: &Space) -> ViewMeta {
    let hybrid = space.powertrain == crate::simulate::PowertrainKind::Series;
    let senses: BTreeMap<&str, Sense> = space
        .criteria
        .iter()
        .map(|c| (c.metric.as_str(), c.sense))
        .collect();
    let mut metrics = vec![];
    for c in &space.criteria {
        metrics.push(MetricInfo {
            name: c.metric.clone(),
            unit: String::new(),
            sense: Some(match c.sense {
                Sense::Min => ViewSense::Min,
                Sense::Max => ViewSense::Max,
            }),
        });
    }
    for t in &space.tests {
        let accel = matches!(t.kind, TestKind::Accel { .. });
        for (name, unit) in crate::metrics::metric_units(accel, hybrid) {
            let full = format!("{}.{name}", t.name);
            if let Some(m) = metrics.iter_mut().find(|m| m.name == full) {
                m.unit = unit.to_string();
            } else if !senses.contains_key(full.as_str()) {
                metrics.push(MetricInfo {
                    name: full,
                    unit: unit.to_string(),
                    sense: None,
                });
            }
        }
    }
    let set = space.variables();
    let variables = VARIABLES
        .iter()
        .filter(|v| set.contains(v.name))
        .map(VariableInfo::from)
        .collect();
    ViewMeta {
        run: space.path.display().to_string(),
        status: RunStatus::Running,
        variables,
        metrics,
    }
}

/// One survivor in the order of `meta`'s variables and metrics.
fn survivor(meta: &ViewMeta, job_id: u64, design: &Design, metrics: &Metrics) -> Survivor {
    Survivor {
        id: job_id,
        // A variable a candidate does not set (the cell resistance of a NiMH
        // design) is not a number for it.
        design: meta
            .variables
            .iter()
            .map(|v| {
                design
                    .get(&v.name)
                    .map_or(DesignValue::Number(f64::NAN), DesignValue::from)
            })
            .collect(),
        metrics: meta
            .metrics
            .iter()
            .map(|m| metrics.get(&m.name).copied().unwrap_or(f64::NAN))
            .collect(),
    }
}

/// Survivors change only when results arrive, so the number of settled jobs
/// is a version of the surviving set.
fn settled(done: u64, rejected: u64, failed: u64) -> u64 {
    done + rejected + failed
}

/// A run's survivors as the viewer reads them.
#[derive(Debug, Clone)]
pub struct StoreSource {
    store: AnyStore,
    meta: ViewMeta,
}

impl StoreSource {
    /// The run of `space` in `store`.
    pub fn new(store: AnyStore, space: &Space) -> Self {
        Self {
            store,
            meta: view_meta(space),
        }
    }

    /// The run in `store`, described by the spec recorded with it.
    pub async fn from_run(store: AnyStore, db: &str) -> Result<Self, ViewSourceError> {
        let info = store
            .run_info()
            .await?
            .ok_or_else(|| crate::results::ResultsError::NoRun(db.to_string()))?;
        let space = space_from_spec(&info.meta.spec, db)?;
        Ok(Self::new(store, &space))
    }
}

fn unavailable(e: impl std::fmt::Display) -> ViewerError {
    ViewerError::Unavailable(e.to_string())
}

impl SurvivorSource for StoreSource {
    async fn meta(&self) -> Result<ViewMeta, ViewerError> {
        let counts = self.store.counts().await.map_err(unavailable)?;
        let info = self.store.run_info().await.map_err(unavailable)?;
        let mut meta = self.meta.clone();
        meta.status = match info {
            Some(i) if i.control == crate::store::RunControl::Cancelled => RunStatus::Stopped,
            Some(i) if i.enumeration_complete && counts.all_settled() => RunStatus::Finished,
            _ => RunStatus::Running,
        };
        Ok(meta)
    }

    async fn survivors(&self) -> Result<SurvivorSet, ViewerError> {
        let version = self.version().await?;
        let rows = self.store.survivors().await.map_err(unavailable)?;
        let survivors = rows
            .iter()
            .map(|r| survivor(&self.meta, r.job_id, &r.design, &r.metrics))
            .collect();
        Ok(SurvivorSet { version, survivors })
    }

    /// One small query: the settled jobs counted.
    async fn version(&self) -> Result<u64, ViewerError> {
        let c = self.store.counts().await.map_err(unavailable)?;
        Ok(settled(c.done, c.rejected, c.failed))
    }
}

/// Why the viewer cannot read a run.
#[derive(Debug, thiserror::Error)]
pub enum ViewSourceError {
    #[error(transparent)]
    Open(#[from] crate::results::ResultsError),
    #[error(transparent)]
    Client(#[from] ClientError),
    #[error("the database: {0}")]
    Store(#[from] crate::store::StoreError),
    #[error("the space: {0}")]
    Space(#[from] SpaceError),
    #[error("the run spec from {origin} is not readable: {reason}")]
    Spec { origin: String, reason: String },
}

/// The space a run's spec (as `seeker start` records it and workers receive
/// it) describes; `origin` says where the spec came from, for errors.
pub fn space_from_spec(text: &str, origin: &str) -> Result<Space, ViewSourceError> {
    let spec: crate::run::RunSpec =
        serde_json::from_str(text).map_err(|e| ViewSourceError::Spec {
            origin: origin.to_string(),
            reason: e.to_string(),
        })?;
    Space::parse(&spec.space_path, &spec.space_text).map_err(|e| ViewSourceError::Spec {
        origin: origin.to_string(),
        reason: e.to_string(),
    })
}

/// A running seeker's survivors, read over its control service: the run's
/// description from its spec (the `Spec` RPC), the survivors from
/// `Survivors`, the status and the version from `Status`.
#[derive(Debug, Clone)]
pub struct SeekerSource {
    client: ControlClient,
    meta: ViewMeta,
}

impl SeekerSource {
    /// Connects to the seeker at `url` (over TLS trusting `ca_pem` when
    /// given) and reads the run's description. Fails when the seeker cannot
    /// be reached, refuses the token, or serves a run spec that is not a
    /// space's.
    pub async fn connect(
        url: &str,
        token: Option<&str>,
        ca_pem: Option<&[u8]>,
    ) -> Result<Self, ViewSourceError> {
        let client = ControlClient::connect(url, token, ca_pem).await?;
        Self::from_client(client).await
    }

    /// Reads the run's description through `client`.
    pub async fn from_client(client: ControlClient) -> Result<Self, ViewSourceError> {
        let text = client.spec().await?;
        let space = space_from_spec(&text, &format!("the seeker at {}", client.url()))?;
        Ok(Self {
            client,
            meta: view_meta(&space),
        })
    }

    /// The run as the viewer describes it, with the status it had when the
    /// source was made.
    pub fn view_meta(&self) -> &ViewMeta {
        &self.meta
    }

    async fn status(&self) -> Result<proto::StatusResponse, ViewerError> {
        self.client.status().await.map_err(unavailable)
    }
}

fn status_version(s: &proto::StatusResponse) -> u64 {
    let c = s.counts.unwrap_or_default();
    settled(c.done, c.rejected, c.failed)
}

impl SurvivorSource for SeekerSource {
    async fn meta(&self) -> Result<ViewMeta, ViewerError> {
        let status = self.status().await?;
        let mut meta = self.meta.clone();
        meta.status = match proto::RunState::try_from(status.run_state) {
            Ok(proto::RunState::Cancelled) => RunStatus::Stopped,
            Ok(proto::RunState::Finished) => RunStatus::Finished,
            _ => RunStatus::Running,
        };
        Ok(meta)
    }

    async fn survivors(&self) -> Result<SurvivorSet, ViewerError> {
        // The version is read first: a result arriving in between gives a
        // newer set under an older version, which the next poll replaces.
        let version = status_version(&self.status().await?);
        let reply = self.client.survivors().await.map_err(unavailable)?;
        let mut survivors = Vec::with_capacity(reply.survivors.len());
        for s in &reply.survivors {
            let design = crate::job::design_from_proto(&s.design).map_err(|e| {
                ViewerError::Inconsistent(format!(
                    "survivor {} from the seeker at {}: {e}",
                    s.job_id,
                    self.client.url()
                ))
            })?;
            let metrics: Metrics = s.metrics.iter().map(|(k, v)| (k.clone(), *v)).collect();
            survivors.push(survivor(&self.meta, s.job_id, &design, &metrics));
        }
        Ok(SurvivorSet { version, survivors })
    }

    /// One `Status` call: the settled jobs counted.
    async fn version(&self) -> Result<u64, ViewerError> {
        Ok(status_version(&self.status().await?))
    }
}

/// The viewer's source for a run wherever it is read from: the job table of
/// a space or database, or a running seeker.
#[derive(Debug, Clone)]
pub enum RunView {
    Store(StoreSource),
    /// Boxed: the gRPC client is several times the size of a store handle.
    Seeker(Box<SeekerSource>),
}

impl RunView {
    /// Opens the run: for a space, its default database described by the
    /// space file; for a database, the run it holds described by the spec
    /// recorded with it; for a seeker, its control service. Returns the
    /// source and what it reads, for the operator.
    pub async fn open(
        source: &crate::results::RunSource,
    ) -> Result<(Self, String), ViewSourceError> {
        use crate::results::RunSource;
        match source {
            RunSource::Space(path) => {
                let space = Space::load(path)?;
                let db = crate::run::default_db(path);
                let store = crate::results::open_db(&db).await?;
                Ok((RunView::Store(StoreSource::new(store, &space)), db))
            }
            RunSource::Db(db) => {
                let store = crate::results::open_db(db).await?;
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
}

impl SurvivorSource for RunView {
    async fn meta(&self) -> Result<ViewMeta, ViewerError> {
        match self {
            RunView::Store(s) => s.meta().await,
            RunView::Seeker(s) => s.meta().await,
        }
    }

    async fn survivors(&self) -> Result<SurvivorSet, ViewerError> {
        match self {
            RunView::Store(s) => s.survivors().await,
            RunView::Seeker(s) => s.survivors().await,
        }
    }

    async fn version(&self) -> Result<u64, ViewerError> {
        match self {
            RunView::Store(s) => s.version().await,
            RunView::Seeker(s) => s.version().await,
        }
    }
}
