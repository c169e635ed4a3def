//! The run's verdict and archive over the space: the constraints that
//! admit a result, the criteria's incremental Pareto archive, and its
//! rebuilding from the stored results when a run resumes.

use std::collections::BTreeSet;

use seeker_coordinator::{Admit, Archive, SurvivorChange};
use seeker_model::job::Metrics;
use seeker_model::space::{Sense, Space};
use seeker_store::{AnyStore, Store, Verdict};

use super::RunError;

/// The space's constraints as the coordinator's verdict.
pub(super) struct SpaceAdmit(pub(super) Vec<seeker_filter::Constraint>);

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
pub(super) struct SpaceArchive {
    archive: seeker_filter::Archive,
    metrics: Vec<String>,
}

impl SpaceArchive {
    pub(super) fn new(space: &Space) -> Result<Self, RunError> {
        let criteria = space
            .criteria
            .iter()
            .map(|c| match c.sense {
                Sense::Minimize => seeker_filter::Criterion::minimize(&c.metric),
                Sense::Maximize => seeker_filter::Criterion::maximize(&c.metric),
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

/// Offers every stored feasible result to a fresh archive, so that a
/// restarted run goes on from the survivors it had.
pub(super) async fn rebuild_archive(
    store: &AnyStore,
    archive: &mut SpaceArchive,
) -> Result<(), RunError> {
    let mut after = None;
    let mut offered = 0usize;
    loop {
        let page = store.results_page(after, 10_000).await?;
        let Some(last) = page.last() else { break };
        after = Some(last.job_id);
        let batch: Vec<(u64, Metrics)> = page
            .into_iter()
            .filter(|r| r.state == seeker_store::JobState::Done)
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
pub(super) async fn reconcile_survivors(
    store: &AnyStore,
    archive: &SpaceArchive,
) -> Result<(), RunError> {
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
