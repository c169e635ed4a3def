//! A run whose space asks for a guided search (`[search]` with
//! `strategy = "nsga2"` or `"refine"`): instead of enumerating every
//! candidate, the seeker proposes one generation of candidates at a time
//! into the same job table, waits until workers have settled them all,
//! tells the search their results and proposes the next, until the budget
//! is spent.
//!
//! Resuming needs no state of its own: a generation's proposals are a pure
//! function of the seed and the results of the generations before it
//! (`seeker-search`), so a restarted seeker replays the search from the
//! start, finds every proposal of the finished generations already settled
//! in the table (inserting a job that is there changes nothing), and goes
//! on at the first generation whose jobs are not all settled, with the same
//! proposals the killed seeker made. Every job is recorded once, and the
//! archive and survivors are the coordinator's as in any run.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;

use seeker_search::indicators::{Normalizer, hypervolume};
use seeker_search::{Config, Domain, Evaluated, Search};

use seeker_coordinator::Coordinator;
use seeker_model::job::{Design, Metrics};
use seeker_model::search_progress::SharedProgress;
use seeker_model::space::{SearchEncoding, Sense, Space};
use seeker_store::{AnyStore, JobState, Store};

/// Why a guided search could not go on. `run` folds it into its own
/// error; it lives here so that the driver needs nothing of the run.
#[derive(Debug, thiserror::Error)]
pub enum SearchError {
    #[error("the job table: {0}")]
    Store(#[from] seeker_store::StoreError),
    #[error(transparent)]
    Coordinator(#[from] seeker_coordinator::SeekerError),
    #[error("the search: {0}")]
    Search(String),
}

/// How often the driver looks whether a generation is settled.
const POLL: Duration = Duration::from_millis(200);

/// The space's candidates as the search's domain: a level vector is a point
/// when it decodes to a candidate that no exclusion removes.
pub struct SpaceDomain<'a> {
    encoding: SearchEncoding<'a>,
}

impl<'a> SpaceDomain<'a> {
    pub fn new(space: &'a Space) -> Self {
        Self {
            encoding: space.search_encoding(),
        }
    }

    /// The candidate number of a canonical level vector.
    pub fn index_of(&self, x: &[u32]) -> Option<u64> {
        self.encoding.index_of(x)
    }
}

impl Domain for SpaceDomain<'_> {
    fn level_counts(&self) -> &[u32] {
        self.encoding.level_counts()
    }

    fn ordered(&self, j: usize) -> bool {
        self.encoding.ordered(j)
    }

    fn canonical(&self, x: &[u32]) -> Option<Vec<u32>> {
        let mut c = x.to_vec();
        self.encoding.canonicalize(&mut c);
        self.encoding.index_of(&c).map(|_| c)
    }
}

/// A candidate's objectives for the search: its criteria, maxima negated,
/// or `None` when one is missing.
pub fn objectives(space: &Space, metrics: &Metrics) -> Option<Vec<f64>> {
    space
        .criteria
        .iter()
        .map(|c| {
            metrics.get(&c.metric).map(|v| match c.sense {
                Sense::Minimize => *v,
                Sense::Maximize => -*v,
            })
        })
        .collect()
}

/// How many of the space's constraints a candidate breaks.
pub fn violation(space: &Space, metrics: &Metrics) -> f64 {
    space
        .constraints
        .iter()
        .filter(|k| !metrics.get(&k.metric).is_some_and(|v| k.holds(*v)))
        .count() as f64
}

/// The largest front whose hypervolume is computed after a generation: the
/// exact computation grows steeply with the front on six objectives (9,042
/// points took 9 to 34 s), and a progress figure must not hold up the
/// search.
const HV_MAX_POINTS: usize = 2_000;

/// The most hypervolume points `Status` carries; the history is thinned
/// to between this and twice this many.
const HV_POINTS: usize = 500;

/// Proposes, waits and tells until the budget is spent; then marks the
/// run's "enumeration" complete, so that the run ends when its last jobs
/// settle.
pub async fn drive(
    core: Arc<Coordinator<AnyStore>>,
    space: Space,
    cfg: Config,
    progress: SharedProgress,
) -> Result<(), SearchError> {
    let domain = SpaceDomain::new(&space);
    let mut search =
        Search::new(cfg.clone(), &domain).map_err(|e| SearchError::Search(e.to_string()))?;
    if let Ok(mut p) = progress.lock() {
        p.strategy = cfg.strategy.name().into();
        p.budget = cfg.budget as u64;
    }
    let mut scale: Option<Normalizer> = None;
    loop {
        let proposals = search.propose();
        if proposals.is_empty() {
            break;
        }
        let mut ids = Vec::with_capacity(proposals.len());
        let mut jobs: Vec<(u64, Design)> = Vec::with_capacity(proposals.len());
        for x in &proposals {
            let candidate = domain
                .index_of(x)
                .and_then(|i| space.candidate(i))
                .ok_or_else(|| SearchError::Search("a proposal is not a candidate".into()))?;
            ids.push(candidate.index);
            jobs.push((
                candidate.index,
                candidate
                    .design
                    .into_iter()
                    .map(|(n, v)| (n.to_string(), v))
                    .collect(),
            ));
        }
        if let Ok(mut p) = progress.lock() {
            p.proposed = search.evaluations() as u64;
        }
        core.store().insert_jobs(jobs).await?;
        // Only this generation's jobs can be unsettled: the earlier ones
        // settled before it was proposed.
        loop {
            let counts = core.store().counts().await?;
            if counts.pending == 0 && counts.leased == 0 {
                break;
            }
            if core.is_cancelled() {
                return Ok(());
            }
            tokio::time::sleep(POLL).await;
        }
        let settled = settled_results(core.store()).await?;
        let results: Vec<Evaluated> = proposals
            .iter()
            .zip(&ids)
            .map(|(x, id)| {
                let (objectives, violation) = match settled.get(id) {
                    Some(m) => match objectives(&space, m) {
                        Some(f) => (f, violation(&space, m)),
                        None => (vec![f64::INFINITY; space.criteria.len()], f64::INFINITY),
                    },
                    // Failed for good: no metrics, infinitely infeasible.
                    None => (vec![f64::INFINITY; space.criteria.len()], f64::INFINITY),
                };
                Evaluated {
                    x: x.clone(),
                    objectives,
                    violation,
                }
            })
            .collect();
        if scale.is_none() {
            let feasible: Vec<Vec<f64>> = results
                .iter()
                .filter(|r| r.violation == 0.0)
                .map(|r| r.objectives.clone())
                .collect();
            scale = Normalizer::of_front(&feasible);
        }
        search
            .tell(&results)
            .map_err(|e| SearchError::Search(e.to_string()))?;
        // The exact hypervolume on six objectives can take a while: off the
        // runtime's threads, and not at all past a front of HV_MAX_POINTS.
        let hv = match &scale {
            Some(n) if search.front().len() <= HV_MAX_POINTS => {
                let front: Vec<Vec<f64>> = search
                    .front()
                    .iter()
                    .map(|e| n.apply(&e.objectives))
                    .collect();
                let reference = vec![1.1; space.criteria.len()];
                tokio::task::spawn_blocking(move || hypervolume(&front, &reference))
                    .await
                    .ok()
            }
            _ => None,
        };
        if let Ok(mut p) = progress.lock() {
            p.generations = search.generation();
            if let Some(hv) = hv {
                p.hypervolume.push((search.evaluations() as u64, hv));
            }
            if p.hypervolume.len() > 2 * HV_POINTS {
                // Every other point goes, the last one kept: an even
                // thinning that bounds the history whatever the budget.
                let last = p.hypervolume.last().copied();
                let kept: Vec<(u64, f64)> = p.hypervolume.iter().copied().step_by(2).collect();
                p.hypervolume = kept;
                if let Some(l) = last
                    && p.hypervolume.last() != Some(&l)
                {
                    p.hypervolume.push(l);
                }
            }
        }
    }
    core.mark_enumeration_complete().await?;
    if let Ok(mut p) = progress.lock() {
        p.finished = true;
    }
    Ok(())
}

/// The metrics of every evaluated job (done or rejected), by job id.
async fn settled_results(store: &AnyStore) -> Result<BTreeMap<u64, Metrics>, SearchError> {
    let mut out = BTreeMap::new();
    let mut after = None;
    loop {
        let page = store.results_page(after, 10_000).await?;
        let Some(last) = page.last() else { break };
        after = Some(last.job_id);
        for r in page {
            if matches!(r.state, JobState::Done | JobState::Rejected) {
                out.insert(r.job_id, r.metrics);
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use seeker_model::design::Value;

    const SPACE: &str = r#"
vehicle = "fmtv.toml"
powertrain = "series"
[variables]
axle_ratio = { start = 9.0, stop = 10.6, step = 0.4 }
storage_parallel = { start = 1, stop = 3, step = 1 }
storage_type = ["ultracapacitor", "nimh"]
[[coupled]]
engine_hp = [305, 330, 355]
generator_kw = [265, 285, 305]
[branch.storage_type.ultracapacitor]
cell_resistance_ohm = [7e-4, 1e-3]
[[exclude]]
storage_type = "nimh"
storage_parallel = 1
[[tests]]
name = "accel"
kind = "accel"
[objectives]
criteria = ["accel.time_0_30mph_s:min"]
"#;

    #[test]
    fn every_proposal_is_a_candidate_that_keeps_the_spaces_rules() {
        let space = Space::parse(std::path::Path::new("space.toml"), SPACE).unwrap();
        let domain = SpaceDomain::new(&space);
        for strategy in [
            seeker_search::Strategy::Nsga2,
            seeker_search::Strategy::Refine,
        ] {
            let cfg = Config {
                strategy,
                population: 10,
                budget: 1_000,
                seed: 4,
            };
            let mut search = Search::new(cfg, &domain).unwrap();
            let mut seen = std::collections::BTreeSet::new();
            loop {
                let proposals = search.propose();
                if proposals.is_empty() {
                    break;
                }
                let mut results = vec![];
                for x in &proposals {
                    let index = domain.index_of(x).expect("a candidate number");
                    let c = space.candidate(index).expect("not excluded");
                    assert!(seen.insert(index), "candidate {index} proposed twice");
                    let get = |n: &str| {
                        c.design
                            .iter()
                            .find(|(k, _)| *k == n)
                            .map(|(_, v)| v.clone())
                    };
                    let pair = (get("engine_hp"), get("generator_kw"));
                    assert!(
                        [(305.0, 265.0), (330.0, 285.0), (355.0, 305.0)]
                            .iter()
                            .any(|(e, g)| {
                                pair == (Some(Value::Number(*e)), Some(Value::Number(*g)))
                            }),
                        "{pair:?}"
                    );
                    let nimh = get("storage_type") == Some(Value::Text("nimh".into()));
                    assert_eq!(get("cell_resistance_ohm").is_some(), !nimh);
                    assert!(!(nimh && get("storage_parallel") == Some(Value::Number(1.0))));
                    // A made-up criterion: lower axle ratios and more
                    // strings are better, NiMH breaks a constraint.
                    let ratio = match get("axle_ratio") {
                        Some(Value::Number(r)) => r,
                        _ => panic!("no axle ratio"),
                    };
                    results.push(Evaluated {
                        x: x.clone(),
                        objectives: vec![ratio, -(index as f64)],
                        violation: if nimh { 1.0 } else { 0.0 },
                    });
                }
                search.tell(&results).unwrap();
            }
            // 5 x 3 x 3 x (2 + 1) = 135 numbers, less 15 excluded: the
            // search ends when all 120 candidates are used up.
            assert!(seen.len() > 100 && seen.len() <= 120, "{}", seen.len());
            assert!(search.front().iter().all(|e| e.violation == 0.0));
        }
    }

    #[test]
    fn status_carries_and_renders_the_search() {
        use seeker_client::control::render_search as render;
        use seeker_model::search_progress::{SearchProgress, status};
        let p = SearchProgress {
            strategy: "refine".into(),
            budget: 5000,
            proposed: 1200,
            generations: 11,
            hypervolume: vec![(100, 0.5), (1100, 0.81234)],
            finished: false,
        };
        let s = status(&p);
        assert_eq!(s.hypervolume.len(), 2);
        assert_eq!(s.hypervolume[1].evaluations, 1100);
        assert_eq!(
            render(&s),
            "search: refine, 1200 of 5000 evaluations proposed, 11 generations, \
             hypervolume 0.8123 after 1100 evaluations (first generation's scale)"
        );
        // The viewer's funnel carries it as the page reads it.
        let funnel = seeker_viewer::Funnel {
            search: Some((&s).into()),
            ..Default::default()
        };
        assert_eq!(
            serde_json::to_value(&funnel).unwrap()["search"],
            serde_json::json!({
                "strategy": "refine",
                "budget": 5000,
                "proposed": 1200,
                "generations": 11,
                "hypervolume": [[100.0, 0.5], [1100.0, 0.81234]],
            })
        );
    }
}
