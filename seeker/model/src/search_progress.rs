//! How a guided search stands, shared between the seeker's driver
//! (`search_run`), the coordinator's `Status` and the viewer's funnel: the
//! strategy, the budget, what has been proposed, and the hypervolume of the
//! front found after each generation.

use std::sync::{Arc, Mutex};

/// How the search stands, for status and the viewer.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SearchProgress {
    pub strategy: String,
    pub budget: u64,
    /// Distinct candidates proposed so far.
    pub proposed: u64,
    pub generations: u64,
    /// After each finished generation: the evaluations spent and the
    /// hypervolume of the front found, in the objectives scaled by the
    /// first generation's feasible range (0 at its best, 1 at its worst,
    /// the reference at 1.1), so that the values of one run compare. Not
    /// computed once the front has more than `HV_MAX_POINTS` points.
    pub hypervolume: Vec<(u64, f64)>,
    pub finished: bool,
}

/// Shared between the driver and whoever reports on it.
pub type SharedProgress = Arc<Mutex<SearchProgress>>;

/// The progress as `Status` sends it.
pub fn status(p: &SearchProgress) -> seeker_proto::SearchStatus {
    seeker_proto::SearchStatus {
        strategy: p.strategy.clone(),
        budget: p.budget,
        proposed: p.proposed,
        generations: p.generations,
        hypervolume: p
            .hypervolume
            .iter()
            .map(
                |&(evaluations, hypervolume)| seeker_proto::HypervolumePoint {
                    evaluations,
                    hypervolume,
                },
            )
            .collect(),
    }
}
