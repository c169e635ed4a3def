//! The viewer's data from a run: the survivors with their design variables
//! and every metric, described with units and criterion senses, read either
//! from the run's job table ([`StoreSource`]) or from a running seeker over
//! its gRPC control service ([`SeekerSource`]).
//!
//! Used by `seeker start` (the page of the running run) and `seeker view`
//! (a finished or running run, from its database or from the seeker).

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::{
    ConstraintCount, DesignValue, Funnel, MetricInfo, RunStatus, Survivor, SurvivorSet,
    SurvivorSource, VariableInfo, ViewMeta, ViewerError,
};
use seeker_client::control::{ClientError, ControlClient};
use seeker_model::job::{Design, Metrics};
use seeker_model::space::{Sense, Space, SpaceError, TestKind};
use seeker_model::spec::space_from_spec;
use seeker_proto as proto;
use seeker_store::{AnyStore, Store, SurvivorsVersion};

/// How the viewer describes a run of `space`: the variables the space sets,
/// in the order tables show them; the criteria first, in the space's order
/// and with their senses, then every other metric of every test; each metric
/// with its unit.
pub fn view_meta(space: &Space) -> ViewMeta {
    let hybrid = space.powertrain == seeker_model::design::PowertrainKind::Series;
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
            sense: Some(c.sense),
        });
    }
    for t in &space.tests {
        let accel = matches!(t.kind, TestKind::Accel { .. });
        for (name, unit) in seeker_model::metrics::metric_units(accel, hybrid) {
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
    let variables = space
        .variables_in_order()
        .into_iter()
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
                    .map_or(DesignValue::Number(f64::NAN), Clone::clone)
            })
            .collect(),
        metrics: meta
            .metrics
            .iter()
            .map(|m| metrics.get(&m.name).copied().unwrap_or(f64::NAN))
            .collect(),
    }
}

/// The version of a set of survivors read from a seeker: a digest (FNV-1a)
/// of its job ids in order, cut to 53 bits so that the page's script, whose
/// numbers are doubles, reads it exactly. A survivor's design and metrics
/// never change once written, so the ids name the whole set. The seeker's
/// settled count is no such version: its results are written before the
/// survivor change they cause, and a set read between the two writes would
/// carry the new count for good.
fn ids_version<'a>(ids: impl Iterator<Item = &'a u64>) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for id in ids {
        for b in id.to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h & ((1 << 53) - 1)
}

/// How often at most the rejected results are read again to count them by
/// constraint: reading them is a scan of every result, so a page polling
/// every 2 s must not cause one each time.
const RECOUNT_EVERY: Duration = Duration::from_secs(10);

/// The rejected designs counted by the constraints they violate, for the
/// funnel: recounted only when the number of rejected jobs has changed, at
/// most every [`RECOUNT_EVERY`], and by one poll at a time.
#[derive(Debug)]
struct Tally {
    constraints: Vec<seeker_model::space::Constraint>,
    state: tokio::sync::Mutex<TallyState>,
}

#[derive(Debug, Default)]
struct TallyState {
    /// The rejected count and the time of the last count, if any.
    counted: Option<(u64, Instant)>,
    failed: Vec<u64>,
}

impl Tally {
    fn new(space: &Space) -> Arc<Self> {
        Arc::new(Self {
            constraints: space.constraints.clone(),
            state: tokio::sync::Mutex::new(TallyState {
                counted: None,
                failed: vec![0; space.constraints.len()],
            }),
        })
    }

    /// The counts, after `recount` (which gives the metrics of every
    /// rejected result) when they are due; between recounts the last counts.
    /// Once the run is `settled` nothing changes any more, so a changed
    /// count is recounted at once.
    async fn counts<F, Fut>(
        &self,
        rejected: u64,
        settled: bool,
        recount: F,
    ) -> Result<Vec<ConstraintCount>, ViewerError>
    where
        F: FnOnce() -> Fut,
        Fut: Future<Output = Result<Vec<Metrics>, ViewerError>>,
    {
        let mut st = self.state.lock().await;
        let due = match st.counted {
            None => true,
            Some((n, at)) => n != rejected && (settled || at.elapsed() >= RECOUNT_EVERY),
        };
        if due && !self.constraints.is_empty() {
            let mut failed = vec![0; self.constraints.len()];
            for metrics in recount().await? {
                for (k, c) in self.constraints.iter().enumerate() {
                    if !metrics.get(&c.metric).is_some_and(|v| c.holds(*v)) {
                        failed[k] += 1;
                    }
                }
            }
            st.failed = failed;
            st.counted = Some((rejected, Instant::now()));
        }
        Ok(self
            .constraints
            .iter()
            .zip(&st.failed)
            .map(|(c, n)| ConstraintCount {
                constraint: c.to_string(),
                failed: *n,
            })
            .collect())
    }
}

/// A run's survivors as the viewer reads them.
#[derive(Debug, Clone)]
pub struct StoreSource {
    store: AnyStore,
    meta: ViewMeta,
    tally: Arc<Tally>,
    search: Option<seeker_model::search_progress::SharedProgress>,
}

impl StoreSource {
    /// The run of `space` in `store`.
    pub fn new(store: AnyStore, space: &Space) -> Self {
        Self {
            store,
            meta: view_meta(space),
            tally: Tally::new(space),
            search: None,
        }
    }

    /// Shows a guided search's progress with the funnel.
    pub fn with_search(mut self, progress: seeker_model::search_progress::SharedProgress) -> Self {
        self.search = Some(progress);
        self
    }

    /// The metrics of every rejected result, a page at a time.
    async fn rejected_metrics(&self) -> Result<Vec<Metrics>, ViewerError> {
        let mut out = vec![];
        let mut after = None;
        loop {
            let page = self
                .store
                .results_page(after, 10_000)
                .await
                .map_err(unavailable)?;
            let Some(last) = page.last() else { break };
            after = Some(last.job_id);
            out.extend(
                page.into_iter()
                    .filter(|r| r.state == seeker_store::JobState::Rejected)
                    .map(|r| r.metrics),
            );
        }
        Ok(out)
    }

    /// The run in `store`, described by the spec recorded with it.
    pub async fn from_run(store: AnyStore, db: &str) -> Result<Self, ViewSourceError> {
        let info = store
            .run_info()
            .await?
            .ok_or_else(|| ViewSourceError::NoRun(db.to_string()))?;
        let space = space_from_spec(&info.meta.spec, db)?;
        Ok(Self::new(store, &space))
    }
}

fn unavailable(e: impl std::fmt::Display) -> ViewerError {
    ViewerError::Unavailable(e.to_string())
}

impl StoreSource {
    /// The run's state, its jobs counted, and whether it is all enumerated.
    async fn state(&self) -> Result<(RunStatus, seeker_store::Counts, bool), ViewerError> {
        // The run's row before the counts: its enumeration flag is set only
        // after the last job is inserted, so counts read after it hold every
        // job, where counts read first could miss a last chunk and make the
        // run look finished.
        let info = self.store.run_info().await.map_err(unavailable)?;
        let counts = self.store.counts().await.map_err(unavailable)?;
        let complete = info.as_ref().is_some_and(|i| i.enumeration_complete);
        let status = match info {
            Some(i) if i.control == seeker_store::RunControl::Cancelled => RunStatus::Stopped,
            Some(i) if i.enumeration_complete && counts.all_settled() => RunStatus::Finished,
            _ => RunStatus::Running,
        };
        Ok((status, counts, complete))
    }
}

impl SurvivorSource for StoreSource {
    async fn meta(&self) -> Result<ViewMeta, ViewerError> {
        let (status, _, _) = self.state().await?;
        let mut meta = self.meta.clone();
        meta.status = status;
        Ok(meta)
    }

    async fn funnel(&self) -> Result<Funnel, ViewerError> {
        let (status, c, complete) = self.state().await?;
        let front = self.store.survivor_count().await.map_err(unavailable)?;
        let constraints = self
            .tally
            .counts(c.rejected, status != RunStatus::Running, || {
                self.rejected_metrics()
            })
            .await?;
        Ok(Funnel {
            status: Some(status),
            total: c.total(),
            enumeration_complete: complete,
            pending: c.pending,
            running: c.leased,
            evaluated: c.done + c.rejected,
            errors: c.failed,
            rejected: c.rejected,
            constraints,
            dominated: c.done.saturating_sub(front),
            front,
            checks: Some(
                seeker_store::SpotChecks::check_summary(&self.store)
                    .await
                    .map_err(unavailable)?,
            ),
            search: self.search.as_ref().and_then(|p| {
                p.lock()
                    .ok()
                    .map(|p| (&seeker_model::search_progress::status(&p)).into())
            }),
        })
    }

    /// The survivors and the store's version of exactly that set, read in
    /// one transaction.
    async fn survivors(&self) -> Result<SurvivorSet, ViewerError> {
        let read = self
            .store
            .versioned_survivors()
            .await
            .map_err(unavailable)?;
        let survivors = read
            .survivors
            .iter()
            .map(|r| survivor(&self.meta, r.job_id, &r.design, &r.metrics))
            .collect();
        Ok(SurvivorSet {
            version: read.version,
            survivors,
        })
    }

    /// One row: the counter every change of the surviving set increments.
    async fn version(&self) -> Result<u64, ViewerError> {
        self.store.survivors_version().await.map_err(unavailable)
    }
}

/// The spot checks of a seeker's status, as the store counts them.
fn checks_from_proto(c: &proto::SpotCheckStatus) -> seeker_store::CheckSummary {
    seeker_store::CheckSummary {
        chosen: c.chosen,
        agreed: c.agreed,
        open: c.open,
        disputed: c.disputed,
        convicted: c.convicted,
        unresolved: c.unresolved,
        unchecked: c.unchecked,
        notes: c.notes.clone(),
    }
}

/// Why the viewer cannot read a run.
#[derive(Debug, thiserror::Error)]
pub enum ViewSourceError {
    /// The database holds no run.
    #[error("{0} holds no run")]
    NoRun(String),
    #[error(transparent)]
    Spec(#[from] seeker_model::spec::SpecError),
    #[error(transparent)]
    Client(#[from] ClientError),
    #[error("the database: {0}")]
    Store(#[from] seeker_store::StoreError),
    #[error("the space: {0}")]
    Space(#[from] SpaceError),
}

/// A running seeker's survivors, read over its control service: the run's
/// description from its spec (the `Spec` RPC), the survivors from
/// `Survivors` (and the version from the ids it lists), the status from
/// `Status`.
#[derive(Debug, Clone)]
pub struct SeekerSource {
    client: ControlClient,
    meta: ViewMeta,
    tally: Arc<Tally>,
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
            tally: Tally::new(&space),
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

    /// The metrics of every rejected result, through the `Results` call.
    async fn rejected_metrics(&self) -> Result<Vec<Metrics>, ViewerError> {
        let all = self.client.results().await.map_err(unavailable)?;
        Ok(all
            .into_iter()
            .filter(|r| r.state == seeker_store::JobState::Rejected.as_str())
            .map(|r| r.metrics.into_iter().collect())
            .collect())
    }
}

fn run_status(s: &proto::StatusResponse) -> RunStatus {
    match proto::RunState::try_from(s.run_state) {
        Ok(proto::RunState::Cancelled) => RunStatus::Stopped,
        Ok(proto::RunState::Finished) => RunStatus::Finished,
        _ => RunStatus::Running,
    }
}

impl SurvivorSource for SeekerSource {
    async fn meta(&self) -> Result<ViewMeta, ViewerError> {
        let status = self.status().await?;
        let mut meta = self.meta.clone();
        meta.status = run_status(&status);
        Ok(meta)
    }

    async fn funnel(&self) -> Result<Funnel, ViewerError> {
        let status = self.status().await?;
        let c = status.counts.unwrap_or_default();
        let settled = run_status(&status) != RunStatus::Running;
        let constraints = self
            .tally
            .counts(c.rejected, settled, || self.rejected_metrics())
            .await?;
        let front = status.survivors;
        Ok(Funnel {
            status: Some(run_status(&status)),
            total: c.pending + c.leased + c.done + c.rejected + c.failed,
            enumeration_complete: status.enumeration_complete,
            pending: c.pending,
            running: c.leased,
            evaluated: c.done + c.rejected,
            errors: c.failed,
            rejected: c.rejected,
            constraints,
            dominated: c.done.saturating_sub(front),
            front,
            search: status.search.as_ref().map(Into::into),
            checks: status.checks.as_ref().map(checks_from_proto),
        })
    }

    async fn survivors(&self) -> Result<SurvivorSet, ViewerError> {
        let reply = self.client.survivors().await.map_err(unavailable)?;
        let mut survivors = Vec::with_capacity(reply.survivors.len());
        for s in &reply.survivors {
            let design = seeker_model::job::design_from_proto(&s.design).map_err(|e| {
                ViewerError::Inconsistent(format!(
                    "survivor {} from the seeker at {}: {e}",
                    s.job_id,
                    self.client.url()
                ))
            })?;
            let metrics: Metrics = s.metrics.iter().map(|(k, v)| (k.clone(), *v)).collect();
            survivors.push(survivor(&self.meta, s.job_id, &design, &metrics));
        }
        let version = ids_version(reply.survivors.iter().map(|s| &s.job_id));
        Ok(SurvivorSet { version, survivors })
    }

    /// One `Survivors` call: the control service carries no version of the
    /// set, and only the set itself cannot go stale (see `ids_version`).
    async fn version(&self) -> Result<u64, ViewerError> {
        let reply = self.client.survivors().await.map_err(unavailable)?;
        Ok(ids_version(reply.survivors.iter().map(|s| &s.job_id)))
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

    async fn funnel(&self) -> Result<Funnel, ViewerError> {
        match self {
            RunView::Store(s) => s.funnel().await,
            RunView::Seeker(s) => s.funnel().await,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::ids_version;

    #[test]
    fn the_ids_version_tells_sets_apart_and_fits_a_double() {
        let a = ids_version([1u64, 2, 3].iter());
        assert_eq!(a, ids_version([1u64, 2, 3].iter()));
        assert_ne!(a, ids_version([1u64, 2].iter()));
        assert_ne!(a, ids_version([1u64, 3, 2].iter()));
        assert_ne!(ids_version([].iter()), ids_version([0u64].iter()));
        for v in [a, ids_version([u64::MAX].iter())] {
            assert!(v < 1 << 53, "{v}");
        }
    }
}
