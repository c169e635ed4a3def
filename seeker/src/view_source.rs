//! The viewer's data from a run's job table: the survivors with their design
//! variables and every metric, described with units and criterion senses.
//!
//! Used by `seeker start` (the page of the running run) and `seeker view`
//! (a finished or running run, from its database).

use std::collections::BTreeMap;

use crate::design::VARIABLES;
use crate::space::{Sense, Space, TestKind};
use crate::store::{AnyStore, Store};
use crate::viewer::{
    DesignValue, MetricInfo, RunStatus, Sense as ViewSense, Survivor, SurvivorSet, SurvivorSource,
    VariableInfo, ViewMeta, ViewerError,
};

/// A run's survivors as the viewer reads them.
#[derive(Debug, Clone)]
pub struct StoreSource {
    store: AnyStore,
    meta: ViewMeta,
}

impl StoreSource {
    pub fn new(store: AnyStore, space: &Space) -> Self {
        let hybrid = space.powertrain == crate::simulate::PowertrainKind::Series;
        let senses: BTreeMap<&str, Sense> = space
            .criteria
            .iter()
            .map(|c| (c.metric.as_str(), c.sense))
            .collect();
        let mut metrics = vec![];
        // Criteria first, in the space's order, then the other metrics.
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
        Self {
            store,
            meta: ViewMeta {
                run: space.path.display().to_string(),
                status: RunStatus::Running,
                variables,
                metrics,
            },
        }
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
            .into_iter()
            .map(|r| Survivor {
                id: r.job_id,
                // A variable a candidate does not set (the cell resistance of
                // a NiMH design) is not a number for it.
                design: self
                    .meta
                    .variables
                    .iter()
                    .map(|v| {
                        r.design
                            .get(&v.name)
                            .map_or(DesignValue::Number(f64::NAN), DesignValue::from)
                    })
                    .collect(),
                metrics: self
                    .meta
                    .metrics
                    .iter()
                    .map(|m| r.metrics.get(&m.name).copied().unwrap_or(f64::NAN))
                    .collect(),
            })
            .collect();
        Ok(SurvivorSet { version, survivors })
    }

    /// Survivors change only when results arrive, so the number of settled
    /// jobs is a version that costs one small query.
    async fn version(&self) -> Result<u64, ViewerError> {
        let c = self.store.counts().await.map_err(unavailable)?;
        Ok(c.done + c.rejected + c.failed)
    }
}
