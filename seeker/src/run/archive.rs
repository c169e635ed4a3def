//! The run's verdict and archive over the space: the constraints that
//! admit a result and the criteria's incremental Pareto archive (which the
//! coordinator rebuilds from the stored results when a run resumes).

use std::collections::BTreeSet;

use seeker_coordinator::{Admit, Archive, SurvivorChange};
use seeker_model::job::Metrics;
use seeker_model::space::{Sense, Space};
use seeker_store::Verdict;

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

    fn reset(&mut self) {
        self.archive = seeker_filter::Archive::new(self.archive.criteria().clone());
    }

    fn members(&self) -> Vec<u64> {
        self.archive.ids()
    }
}
