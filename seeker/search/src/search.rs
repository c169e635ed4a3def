//! The guided search: NSGA-II (Deb, Pratap, Agarwal and Meyarivan 2002)
//! with Deb's constrained domination, over a finite space of level vectors,
//! and `refine`, the same search with part of every generation spent on the
//! neighbours of the front found so far, chosen by the hypervolume a
//! surrogate predicts they add.
//!
//! A search runs in generations. [`Search::propose`] gives the next
//! generation's level vectors, [`Search::tell`] takes their evaluations.
//! Generation `g`'s proposals are a pure function of the configuration,
//! the domain and the evaluations of generations before `g`: the random
//! numbers of generation `g` come from stream `g` of the seed, and results
//! are taken in proposal order whatever order they arrive in. So a search
//! rebuilt by [`Search::replay`] from the stored results of its finished
//! generations proposes exactly what the uninterrupted one would.
//!
//! Every proposal is a valid point of the domain in its canonical form
//! ([`Domain::canonical`]), and no point is proposed twice in one search:
//! the budget counts distinct evaluations.

use std::collections::{HashMap, HashSet};

use crate::indicators::{Normalizer, contribution, contribution_bound};
use crate::rng::Rng;

/// The space a search moves in: variables with a finite number of ordered
/// levels each, and the caller's rule for which level vectors are points of
/// the space.
pub trait Domain {
    /// How many levels each variable has (each at least 1).
    fn level_counts(&self) -> &[u32];

    /// Whether variable `j`'s levels are ordered (numbers), so that a small
    /// step in level is a small change; unordered ones (categories) are
    /// crossed and mutated by picking levels, not by stepping.
    fn ordered(&self, j: usize) -> bool {
        let _ = j;
        true
    }

    /// The canonical form of a level vector (levels in range), or `None`
    /// when it is not a point of the space. Two vectors of the same point
    /// must have the same canonical form.
    fn canonical(&self, x: &[u32]) -> Option<Vec<u32>>;
}

/// Which search.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    /// NSGA-II: tournament, simulated binary crossover and polynomial
    /// mutation on levels, elitist non-dominated sorting with crowding.
    Nsga2,
    /// NSGA-II whose generations mostly step, one level at a time, from
    /// points of the front of everything evaluated so far, screened by a
    /// surrogate of what each step does: on a grid whose objectives change
    /// smoothly with the levels, the front's missing points are mostly
    /// next to its known ones.
    Refine,
}

impl Strategy {
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Nsga2 => "nsga2",
            Strategy::Refine => "refine",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "nsga2" => Some(Strategy::Nsga2),
            "refine" => Some(Strategy::Refine),
            _ => None,
        }
    }
}

/// The largest population a search accepts: a generation is one batch of
/// jobs, and more than this many at once is surely a typo.
pub const MAX_POPULATION: usize = 100_000;

/// The largest budget a search accepts.
pub const MAX_BUDGET: usize = 100_000_000;

/// A search's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    pub strategy: Strategy,
    /// Candidates per generation (and the size of the kept population).
    pub population: usize,
    /// Evaluations in all, the first generation's included.
    pub budget: usize,
    pub seed: u64,
}

/// A search that cannot go on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SearchError {
    #[error("population must be between 4 and {MAX_POPULATION}, got {0}")]
    Population(usize),
    #[error("budget must be between 1 and {MAX_BUDGET}, got {0}")]
    Budget(usize),
    #[error("the domain has no variables, or a variable without levels")]
    EmptyDomain,
    #[error("{0} results were told for a generation of {1} proposals")]
    ResultCount(usize, usize),
    #[error("a result was told for a point this generation did not propose")]
    NotProposed,
    #[error("a result has {got} objectives where earlier ones had {want}")]
    Objectives { got: usize, want: usize },
    #[error("results were told with no generation proposed")]
    NothingProposed,
}

/// One evaluated point: its objectives (all minimised) and its constraint
/// violation (0 when feasible, larger the worse).
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluated {
    pub x: Vec<u32>,
    pub objectives: Vec<f64>,
    pub violation: f64,
}

/// A member of the population, with what selection knows of it.
#[derive(Debug, Clone)]
struct Member {
    x: Vec<u32>,
    f: Vec<f64>,
    cv: f64,
    rank: usize,
    crowding: f64,
}

/// Tries at a child before it is replaced by a random point: a child may be
/// excluded or already evaluated.
const CHILD_TRIES: usize = 30;

/// Tries at a random unseen valid point before the generation is cut short.
const RANDOM_TRIES: usize = 2_000;

/// Crossover probability per pair, and the distribution indices of the
/// simulated binary crossover and the polynomial mutation (pymoo's and
/// Deb's defaults).
const CROSSOVER_P: f64 = 0.9;
const SBX_ETA: f64 = 15.0;
const PM_ETA: f64 = 20.0;

/// The share of a `refine` generation spent next to the front (after the
/// first, random one). Measured on the FMTV space: with the surrogate's
/// screening, 0.95 found 97.5 % of the exhaustive hypervolume with 5 % of
/// the evaluations where 0.5 found 96.5 %; without it, 0.95 found 95.5 %.
/// With the present screening (seeds 1 to 5), 0.95 finds 99.0 % and 1.0
/// finds 98.5 %: the few NSGA-II children still find what no step reaches.
const REFINE_SHARE: f64 = 0.95;

/// How many neighbours `refine` draws per one it proposes, for its
/// surrogate to choose from. Measured on the FMTV space at 5 % of the
/// evaluations (means of seeds 1 to 5, with the slack ranking, the local
/// effects and the base drawn by crowding): 8 found 98.8 % of the
/// exhaustive hypervolume, 16 found 99.0 %, 32 found 98.8 %.
const SCREEN_POOL: usize = 16;

/// Of the neighbours predicted to stand out of the front, how many times
/// the share wanted (the farthest out by [`slack`] first) `refine` chooses
/// among by the hypervolume their predictions would add. Measured on the
/// FMTV space at 5 % of the evaluations: ranked by slack alone, seeds 1 to
/// 10 found 98.90 % of the exhaustive hypervolume; chosen by contribution
/// among 6 times the share, 99.15 % (each seed better). Among 3, 4 and 8
/// times, 99.0 %; among all of them, 99.0 %: the slack's first cut keeps
/// out predictions whose large boxes are mostly the surrogate's error.
const HV_SCREEN: usize = 6;

/// How many front members a predicted contribution counts, the largest
/// boxes first (more only where the front crowds around a prediction).
/// Measured on the FMTV space: among the limiting members of 90,000
/// contributions over a run of 20 % of the evaluations, the median was 11,
/// the 99th percentile 117 and the largest 2,630, which alone took 1.8 s.
/// Capped at 128, seeds 1 to 5 find the same hypervolume at 5 % of the
/// evaluations as uncapped (99.13 % against 99.12 %); at 64, 99.02 %.
const MAX_LIMITING: usize = 128;

/// A search in progress.
pub struct Search<'d, D: Domain + ?Sized> {
    cfg: Config,
    domain: &'d D,
    counts: Vec<u32>,
    generation: u64,
    evaluations: usize,
    pending: Option<Vec<Vec<u32>>>,
    seen: HashSet<Vec<u32>>,
    /// Every result told, in proposal order, and where each point is.
    history: Vec<Evaluated>,
    at: HashMap<Vec<u32>, usize>,
    /// `refine`'s surrogate: for every step (variable, from level, to
    /// level), the pairs of evaluated feasible points it was measured
    /// between, as indices into `history` (from, to).
    effects: HashMap<(usize, u32, u32), Vec<(usize, usize)>>,
    population: Vec<Member>,
    /// The feasible non-dominated points of everything evaluated.
    front: Vec<Evaluated>,
    objectives: Option<usize>,
    exhausted: bool,
}

impl<'d, D: Domain + ?Sized> Search<'d, D> {
    pub fn new(cfg: Config, domain: &'d D) -> Result<Self, SearchError> {
        if !(4..=MAX_POPULATION).contains(&cfg.population) {
            return Err(SearchError::Population(cfg.population));
        }
        if !(1..=MAX_BUDGET).contains(&cfg.budget) {
            return Err(SearchError::Budget(cfg.budget));
        }
        let counts = domain.level_counts().to_vec();
        if counts.is_empty() || counts.contains(&0) {
            return Err(SearchError::EmptyDomain);
        }
        Ok(Self {
            cfg,
            domain,
            counts,
            generation: 0,
            evaluations: 0,
            pending: None,
            seen: HashSet::new(),
            history: vec![],
            at: HashMap::new(),
            effects: HashMap::new(),
            population: vec![],
            front: vec![],
            objectives: None,
            exhausted: false,
        })
    }

    /// A search fed the results of its finished generations, in order:
    /// the state the uninterrupted search had after them.
    pub fn replay(
        cfg: Config,
        domain: &'d D,
        history: &[Vec<Evaluated>],
    ) -> Result<Self, SearchError> {
        let mut s = Self::new(cfg, domain)?;
        for results in history {
            s.propose();
            s.tell(results)?;
        }
        Ok(s)
    }

    /// Generations told so far.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Distinct points proposed so far (evaluated, or pending).
    pub fn evaluations(&self) -> usize {
        self.evaluations + self.pending.as_ref().map_or(0, Vec::len)
    }

    /// True when the budget is spent or the space has no unseen points left.
    pub fn finished(&self) -> bool {
        self.pending.is_none() && (self.evaluations >= self.cfg.budget || self.exhausted)
    }

    /// The feasible non-dominated points of everything evaluated so far.
    pub fn front(&self) -> &[Evaluated] {
        &self.front
    }

    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The next generation's proposals (the same again until they are
    /// told); empty when the search is finished.
    pub fn propose(&mut self) -> Vec<Vec<u32>> {
        if let Some(p) = &self.pending {
            return p.clone();
        }
        if self.finished() {
            return vec![];
        }
        let want = self.cfg.population.min(self.cfg.budget - self.evaluations);
        let mut rng = Rng::new(self.cfg.seed, self.generation);
        let mut out: Vec<Vec<u32>> = Vec::with_capacity(want);
        let mut this_gen: HashSet<Vec<u32>> = HashSet::new();
        let refine_n = if self.cfg.strategy == Strategy::Refine && !self.front.is_empty() {
            (REFINE_SHARE * want as f64).round() as usize
        } else {
            0
        };
        if refine_n > 0 {
            for c in self.screened_neighbours(&mut rng, refine_n) {
                this_gen.insert(c.clone());
                out.push(c);
            }
        }
        while out.len() < want {
            let mut child = None;
            if !self.population.is_empty() {
                for _ in 0..CHILD_TRIES {
                    if child.is_some() {
                        break;
                    }
                    let x = self.offspring(&mut rng);
                    if let Some(c) = self.domain.canonical(&x)
                        && !self.seen.contains(&c)
                        && !this_gen.contains(&c)
                    {
                        child = Some(c);
                        break;
                    }
                }
            }
            if child.is_none() {
                for _ in 0..RANDOM_TRIES {
                    let x = self.random_point(&mut rng);
                    if let Some(c) = self.domain.canonical(&x)
                        && !self.seen.contains(&c)
                        && !this_gen.contains(&c)
                    {
                        child = Some(c);
                        break;
                    }
                }
            }
            match child {
                Some(c) => {
                    this_gen.insert(c.clone());
                    out.push(c);
                }
                None => {
                    // No unseen valid point found by chance: the space is
                    // (close to) used up.
                    self.exhausted = true;
                    break;
                }
            }
        }
        if out.is_empty() {
            self.exhausted = true;
            return vec![];
        }
        self.pending = Some(out.clone());
        out
    }

    /// Takes the evaluations of the pending generation, in any order.
    pub fn tell(&mut self, results: &[Evaluated]) -> Result<(), SearchError> {
        let Some(pending) = self.pending.as_ref() else {
            return Err(SearchError::NothingProposed);
        };
        if results.len() != pending.len() {
            return Err(SearchError::ResultCount(results.len(), pending.len()));
        }
        let position: HashMap<&[u32], usize> = pending
            .iter()
            .enumerate()
            .map(|(i, x)| (x.as_slice(), i))
            .collect();
        let mut ordered: Vec<Option<Evaluated>> = vec![None; pending.len()];
        for r in results {
            let &i = position
                .get(r.x.as_slice())
                .ok_or(SearchError::NotProposed)?;
            if ordered[i].is_some() {
                return Err(SearchError::NotProposed);
            }
            let want = *self.objectives.get_or_insert(r.objectives.len());
            if r.objectives.len() != want {
                return Err(SearchError::Objectives {
                    got: r.objectives.len(),
                    want,
                });
            }
            ordered[i] = Some(sanitized(r));
        }
        let results: Vec<Evaluated> = ordered.into_iter().flatten().collect();
        let pending = self.pending.take().unwrap_or_default();
        self.evaluations += pending.len();
        self.seen.extend(pending);
        for r in &results {
            if r.violation == 0.0 {
                insert_front(&mut self.front, r);
            }
            self.at.insert(r.x.clone(), self.history.len());
            self.history.push(r.clone());
            if self.cfg.strategy == Strategy::Refine {
                self.measure_steps(self.history.len() - 1);
            }
        }
        let mut pool: Vec<Member> = std::mem::take(&mut self.population);
        pool.extend(results.into_iter().map(|r| Member {
            x: r.x,
            f: r.objectives,
            cv: r.violation,
            rank: 0,
            crowding: 0.0,
        }));
        self.population = select(pool, self.cfg.population);
        self.generation += 1;
        Ok(())
    }

    fn random_point(&self, rng: &mut Rng) -> Vec<u32> {
        self.counts
            .iter()
            .map(|&n| rng.below(n as u64) as u32)
            .collect()
    }

    /// Binary tournament: the lower rank, then the larger crowding
    /// distance, then the first drawn.
    fn tournament(&self, rng: &mut Rng) -> &Member {
        let n = self.population.len() as u64;
        let a = &self.population[rng.below(n) as usize];
        let b = &self.population[rng.below(n) as usize];
        if b.rank < a.rank || (b.rank == a.rank && b.crowding > a.crowding) {
            b
        } else {
            a
        }
    }

    /// One child of two tournament winners: simulated binary crossover on
    /// ordered levels (uniform on unordered ones), then polynomial mutation.
    fn offspring(&self, rng: &mut Rng) -> Vec<u32> {
        let p1 = self.tournament(rng).x.clone();
        let p2 = self.tournament(rng).x.clone();
        let nv = self.counts.len();
        let mut child: Vec<f64> = p1.iter().map(|&l| l as f64).collect();
        if rng.chance(CROSSOVER_P) {
            for j in 0..nv {
                if !rng.chance(0.5) || p1[j] == p2[j] {
                    continue;
                }
                if !self.domain.ordered(j) {
                    child[j] = p2[j] as f64;
                    continue;
                }
                let hi = (self.counts[j] - 1) as f64;
                let (y1, y2) = (p1[j].min(p2[j]) as f64, p1[j].max(p2[j]) as f64);
                let (c1, c2) = sbx_pair(rng, y1, y2, 0.0, hi);
                child[j] = if rng.chance(0.5) { c1 } else { c2 };
            }
        }
        let pm = 1.0 / nv as f64;
        for (j, c) in child.iter_mut().enumerate() {
            if self.counts[j] < 2 || !rng.chance(pm) {
                continue;
            }
            if !self.domain.ordered(j) {
                *c = rng.below(self.counts[j] as u64) as f64;
                continue;
            }
            // On levels widened by half a level each side, so that the
            // end levels are as likely as the inner ones after rounding.
            let hi = self.counts[j] as f64 - 0.5;
            *c = polynomial_mutation(rng, *c, -0.5, hi);
        }
        child
            .iter()
            .zip(&self.counts)
            .map(|(c, &n)| (c.round().max(0.0) as u32).min(n - 1))
            .collect()
    }

    /// An unseen point next to one of the front: one variable a level up
    /// or down (a category: another level), drawn among all such points of
    /// a front member, with the member, the variable and the levels it
    /// went from and to; `None` when the members drawn have no unseen
    /// neighbour left. The member is the winner of a binary tournament on
    /// its crowding distance in the front (`spread`), so that sparse parts
    /// of the front, where a new point adds the most hypervolume, are
    /// stepped from more often.
    fn neighbour(
        &self,
        rng: &mut Rng,
        taken: &HashSet<Vec<u32>>,
        spread: &[f64],
    ) -> Option<(Vec<u32>, usize, usize, u32, u32)> {
        let n = self.front.len() as u64;
        for _ in 0..CHILD_TRIES {
            let (a, c) = (rng.below(n) as usize, rng.below(n) as usize);
            let b = if spread[c] > spread[a] { c } else { a };
            let base = &self.front[b].x;
            let mut options: Vec<(Vec<u32>, usize, u32)> = vec![];
            for (j, &n) in self.counts.iter().enumerate() {
                for l in self.steps(j, base[j], n) {
                    let mut x = base.clone();
                    x[j] = l;
                    if let Some(c) = self.domain.canonical(&x)
                        && !self.seen.contains(&c)
                        && !taken.contains(&c)
                        && !options.iter().any(|o| o.0 == c)
                    {
                        options.push((c, j, l));
                    }
                }
            }
            if !options.is_empty() {
                let k = rng.below(options.len() as u64) as usize;
                let (c, j, l) = options.swap_remove(k);
                return Some((c, b, j, base[j], l));
            }
        }
        None
    }

    /// The levels one step from `level`: a level up or down when ordered,
    /// every other level when not.
    fn steps(&self, j: usize, level: u32, n: u32) -> Vec<u32> {
        if self.domain.ordered(j) {
            [level.checked_sub(1), Some(level + 1).filter(|l| *l < n)]
                .into_iter()
                .flatten()
                .collect()
        } else {
            (0..n).filter(|l| *l != level).collect()
        }
    }

    /// `refine`'s share of a generation: neighbours of the front, screened
    /// by a surrogate. Every evaluated pair of feasible points one step
    /// apart measures what that step (variable, from level, to level) does
    /// to the objectives; a neighbour is predicted as its front member plus
    /// the mean effect of its step measured nearest to that member (the
    /// pairs whose starting point differs from it in the fewest variables),
    /// since what a step does depends on where it is taken. Of a pool of
    /// `SCREEN_POOL` times the share, those predicted to be non-dominated
    /// by the front go first: of them the `HV_SCREEN` times the share
    /// farthest out of the front (by [`slack`]) in the greedy order of the
    /// hypervolume their predictions add ([`by_contribution`]), then the
    /// rest by slack; then those whose step was never measured, in the
    /// order drawn, then the rest.
    fn screened_neighbours(&self, rng: &mut Rng, want: usize) -> Vec<Vec<u32>> {
        let scale = front_scale(&self.front);
        let spread = front_crowding(&self.front);
        let mut pool: Vec<Screened> = vec![];
        let mut taken: HashSet<Vec<u32>> = HashSet::new();
        for _ in 0..SCREEN_POOL * want {
            let Some((c, b, j, from, to)) = self.neighbour(rng, &taken, &spread) else {
                break;
            };
            let base = &self.front[b];
            let (priority, out, predicted) = match self.local_effect(&base.x, (j, from, to)) {
                Some(effect) => {
                    let predicted: Vec<f64> = base
                        .objectives
                        .iter()
                        .zip(&effect)
                        .map(|(f, d)| f + d)
                        .collect();
                    // The slack's sign says whether the front dominates the
                    // prediction (below 0) or not (above); only at 0, where
                    // a member may equal it, is dominance looked up.
                    let s = slack(&self.front, &predicted, &scale);
                    let dominated = s < 0.0
                        || (s == 0.0
                            && self
                                .front
                                .iter()
                                .any(|q| dominates(&q.objectives, &predicted)));
                    if dominated {
                        (2, 0.0, predicted)
                    } else {
                        (0, s, predicted)
                    }
                }
                None => (1, 0.0, vec![]),
            };
            taken.insert(c.clone());
            pool.push(Screened {
                priority,
                slack: out,
                x: c,
                predicted,
            });
        }
        // A stable sort: by priority, within the first the larger slack
        // first; otherwise the order drawn.
        pool.sort_by(|a, b| {
            a.priority
                .cmp(&b.priority)
                .then(b.slack.total_cmp(&a.slack))
        });
        let standing_out = pool.iter().take_while(|p| p.priority == 0).count();
        let k = standing_out.min(HV_SCREEN * want);
        let predictions: Vec<&[f64]> = pool[..k].iter().map(|p| p.predicted.as_slice()).collect();
        let order = by_contribution(&self.front, &predictions, want);
        let mut head: Vec<Option<Screened>> = pool.drain(..k).map(Some).collect();
        let mut out: Vec<Vec<u32>> = order
            .into_iter()
            .filter_map(|i| head[i].take())
            .map(|p| p.x)
            .collect();
        out.extend(pool.into_iter().map(|p| p.x));
        out.truncate(want);
        out
    }

    /// The mean change of the objectives the step `key` made in the pairs
    /// whose starting point is nearest `x` (fewest variables different);
    /// `None` when the step was never measured.
    fn local_effect(&self, x: &[u32], key: (usize, u32, u32)) -> Option<Vec<f64>> {
        let pairs = self.effects.get(&key)?;
        let distance = |i: usize| {
            self.history[i]
                .x
                .iter()
                .zip(x)
                .filter(|(a, b)| a != b)
                .count()
        };
        let distances: Vec<usize> = pairs.iter().map(|&(from, _)| distance(from)).collect();
        let nearest = *distances.iter().min()?;
        let mut sum = vec![0.0; self.history[pairs[0].0].objectives.len()];
        let mut n = 0usize;
        for (&(from, to), &d) in pairs.iter().zip(&distances) {
            if d != nearest {
                continue;
            }
            let (p, q) = (&self.history[from], &self.history[to]);
            for ((s, a), b) in sum.iter_mut().zip(&q.objectives).zip(&p.objectives) {
                *s += a - b;
            }
            n += 1;
        }
        Some(sum.into_iter().map(|s| s / n as f64).collect())
    }

    /// Adds the steps between a newly told point and its evaluated
    /// neighbours to the surrogate, both ways. Told in proposal order, so
    /// the pairs' order, and with it every mean, is reproducible.
    fn measure_steps(&mut self, i: usize) {
        let p = &self.history[i];
        if p.violation != 0.0 {
            return;
        }
        let mut found = vec![];
        for (j, &n) in self.counts.iter().enumerate() {
            for l in self.steps(j, p.x[j], n) {
                let mut x = p.x.clone();
                x[j] = l;
                let Some(c) = self.domain.canonical(&x) else {
                    continue;
                };
                let Some(&k) = self.at.get(&c) else {
                    continue;
                };
                if k == i || self.history[k].violation != 0.0 {
                    continue;
                }
                found.push(((j, p.x[j], l), (i, k)));
                found.push(((j, l, p.x[j]), (k, i)));
            }
        }
        for (key, pair) in found {
            self.effects.entry(key).or_default().push(pair);
        }
    }
}

/// A neighbour `refine` drew, with what its surrogate said of it: 0 when
/// predicted to stand out of the front (by `slack`), 1 when its step was
/// never measured, 2 when predicted dominated.
struct Screened {
    priority: u8,
    slack: f64,
    x: Vec<u32>,
    predicted: Vec<f64>,
}

/// The order to propose predicted points in: greedily, each the one whose
/// prediction adds the most hypervolume to the front and to the picks
/// before it, `want` of them, then the rest in their given order. The
/// objectives are scaled by the front's ideal and nadir ([`Normalizer`]),
/// with the reference at 1.1, where the benchmark puts it for the true
/// front. Lazy: a contribution only shrinks as picks are added, so a value
/// computed earlier (at first, [`contribution_bound`]) bounds it, and only
/// the candidate with the largest bound is computed again. Ties go to the
/// earlier candidate, so the order depends on the inputs alone.
fn by_contribution(front: &[Evaluated], predicted: &[&[f64]], want: usize) -> Vec<usize> {
    let objectives: Vec<Vec<f64>> = front.iter().map(|q| q.objectives.clone()).collect();
    let Some(norm) = Normalizer::of_front(&objectives) else {
        return (0..predicted.len()).collect();
    };
    let d = norm.ideal.len();
    let reference = vec![1.1; d];
    let mut set = norm.apply_all(&objectives);
    let points: Vec<Vec<f64>> = predicted.iter().map(|p| norm.apply(p)).collect();
    // (bound, exact): the largest value known to be at least the
    // contribution, and whether it is the contribution to the present set.
    let mut known: Vec<Option<(f64, bool)>> = points
        .iter()
        .map(|p| Some((contribution_bound(p, &set, &reference), false)))
        .collect();
    let mut order = Vec::with_capacity(points.len());
    while order.len() < want {
        let mut top: Option<(usize, f64, bool)> = None;
        for (i, k) in known.iter().enumerate() {
            if let Some((v, exact)) = *k
                && top.is_none_or(|t| v > t.1)
            {
                top = Some((i, v, exact));
            }
        }
        let Some((i, _, exact)) = top else {
            break;
        };
        if exact {
            known[i] = None;
            set.push(points[i].clone());
            order.push(i);
            // Every other contribution may have shrunk: what was exact is
            // a bound now.
            for (_, e) in known.iter_mut().flatten() {
                *e = false;
            }
        } else {
            let v = contribution(&points[i], &set, &reference, MAX_LIMITING);
            known[i] = Some((v, true));
        }
    }
    order.extend((0..points.len()).filter(|i| known[*i].is_some()));
    order
}

/// A result with non-finite objectives or a violation that is not a
/// number >= 0 is treated as infinitely infeasible.
fn sanitized(r: &Evaluated) -> Evaluated {
    let ok = r.objectives.iter().all(|f| f.is_finite()) && r.violation >= 0.0;
    Evaluated {
        x: r.x.clone(),
        objectives: r.objectives.clone(),
        violation: if ok { r.violation } else { f64::INFINITY },
    }
}

/// Pareto dominance of objective vectors, minimised.
fn dominates(a: &[f64], b: &[f64]) -> bool {
    crate::indicators::dominates(a, b)
}

/// Deb's constrained domination: a feasible point beats an infeasible
/// one, two infeasible ones compare by violation, two feasible ones by
/// Pareto dominance.
fn constrained_dominates(a: &Member, b: &Member) -> bool {
    match (a.cv == 0.0, b.cv == 0.0) {
        (true, false) => true,
        (false, true) => false,
        (false, false) => a.cv < b.cv,
        (true, true) => dominates(&a.f, &b.f),
    }
}

/// The crowding distance of each member of a front, in its order (the
/// extremes of each objective infinite), as NSGA-II's selection has it.
fn front_crowding(front: &[Evaluated]) -> Vec<f64> {
    let mut members: Vec<Member> = front
        .iter()
        .map(|q| Member {
            x: vec![],
            f: q.objectives.clone(),
            cv: 0.0,
            rank: 0,
            crowding: 0.0,
        })
        .collect();
    crowding(&mut members);
    members.iter().map(|m| m.crowding).collect()
}

/// Each objective's range over a front (1 where the front is flat in it),
/// so that objectives in different units can be compared.
fn front_scale(front: &[Evaluated]) -> Vec<f64> {
    let Some(first) = front.first() else {
        return vec![];
    };
    (0..first.objectives.len())
        .map(|k| {
            let (lo, hi) = front
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), q| {
                    (lo.min(q.objectives[k]), hi.max(q.objectives[k]))
                });
            if hi > lo { hi - lo } else { 1.0 }
        })
        .collect()
}

/// How far a point stands out of a front it is not dominated by: the
/// least amount, in objectives divided by `scale`, by which some member
/// would have to better every objective to dominate it (the additive
/// epsilon indicator of the front against the point). The farther out, the
/// more hypervolume the point would add.
fn slack(front: &[Evaluated], p: &[f64], scale: &[f64]) -> f64 {
    front
        .iter()
        .map(|q| {
            q.objectives
                .iter()
                .zip(p)
                .zip(scale)
                .map(|((a, b), s)| (a - b) / s)
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .fold(f64::INFINITY, f64::min)
}

/// Adds a feasible point to a non-dominated set, dropping what it dominates.
fn insert_front(front: &mut Vec<Evaluated>, r: &Evaluated) {
    if front
        .iter()
        .any(|q| dominates(&q.objectives, &r.objectives))
    {
        return;
    }
    front.retain(|q| !dominates(&r.objectives, &q.objectives));
    front.push(r.clone());
}

/// NSGA-II's environmental selection: fronts of constrained domination in
/// turn, the last one cut by crowding distance. Ties keep pool order, so
/// the result depends on the pool's order only.
fn select(pool: Vec<Member>, keep: usize) -> Vec<Member> {
    let fronts = sort_fronts(&pool);
    let mut slots: Vec<Option<Member>> = pool.into_iter().map(Some).collect();
    let mut out = Vec::with_capacity(keep);
    for (rank, front) in fronts.iter().enumerate() {
        if out.len() >= keep {
            break;
        }
        let mut members: Vec<Member> = front
            .iter()
            .filter_map(|&i| slots[i].take())
            .map(|mut m| {
                m.rank = rank;
                m
            })
            .collect();
        crowding(&mut members);
        if out.len() + members.len() > keep {
            // A stable sort, so equal distances keep pool order.
            members.sort_by(|a, b| b.crowding.total_cmp(&a.crowding));
            members.truncate(keep - out.len());
        }
        out.extend(members);
    }
    out
}

/// The fast non-dominated sort: fronts as lists of pool indices.
fn sort_fronts(pool: &[Member]) -> Vec<Vec<usize>> {
    let n = pool.len();
    let mut dominated_by: Vec<usize> = vec![0; n];
    let mut dominating: Vec<Vec<usize>> = vec![vec![]; n];
    for i in 0..n {
        for j in i + 1..n {
            if constrained_dominates(&pool[i], &pool[j]) {
                dominating[i].push(j);
                dominated_by[j] += 1;
            } else if constrained_dominates(&pool[j], &pool[i]) {
                dominating[j].push(i);
                dominated_by[i] += 1;
            }
        }
    }
    let mut fronts = vec![];
    let mut current: Vec<usize> = (0..n).filter(|&i| dominated_by[i] == 0).collect();
    while !current.is_empty() {
        let mut next = vec![];
        for &i in &current {
            for &j in &dominating[i] {
                dominated_by[j] -= 1;
                if dominated_by[j] == 0 {
                    next.push(j);
                }
            }
        }
        next.sort_unstable();
        fronts.push(current);
        current = next;
    }
    fronts
}

/// Crowding distances within one front; the extremes of every objective
/// get an infinite distance. An infeasible front is spread by violation
/// alone, which is equal within it, so its distances stay 0.
fn crowding(front: &mut [Member]) {
    let n = front.len();
    for m in front.iter_mut() {
        m.crowding = 0.0;
    }
    if n == 0 || front[0].cv != 0.0 {
        return;
    }
    let d = front[0].f.len();
    let mut order: Vec<usize> = (0..n).collect();
    for k in 0..d {
        order.sort_by(|&a, &b| front[a].f[k].total_cmp(&front[b].f[k]));
        let lo = front[order[0]].f[k];
        let hi = front[order[n - 1]].f[k];
        front[order[0]].crowding = f64::INFINITY;
        front[order[n - 1]].crowding = f64::INFINITY;
        if hi > lo {
            for w in 1..n.saturating_sub(1) {
                let gap = (front[order[w + 1]].f[k] - front[order[w - 1]].f[k]) / (hi - lo);
                front[order[w]].crowding += gap;
            }
        }
    }
}

/// Deb's simulated binary crossover of one variable, `y1 <= y2` within
/// `[lo, hi]`, bounded form.
fn sbx_pair(rng: &mut Rng, y1: f64, y2: f64, lo: f64, hi: f64) -> (f64, f64) {
    if y2 - y1 < 1e-14 {
        return (y1, y2);
    }
    let u = rng.unit();
    let spread = |beta: f64| {
        let alpha = 2.0 - beta.powf(-(SBX_ETA + 1.0));
        if u <= 1.0 / alpha {
            (u * alpha).powf(1.0 / (SBX_ETA + 1.0))
        } else {
            (1.0 / (2.0 - u * alpha)).powf(1.0 / (SBX_ETA + 1.0))
        }
    };
    let beta_lo = 1.0 + 2.0 * (y1 - lo) / (y2 - y1);
    let beta_hi = 1.0 + 2.0 * (hi - y2) / (y2 - y1);
    let c1 = 0.5 * ((y1 + y2) - spread(beta_lo) * (y2 - y1));
    let c2 = 0.5 * ((y1 + y2) + spread(beta_hi) * (y2 - y1));
    (c1.clamp(lo, hi), c2.clamp(lo, hi))
}

/// Deb's polynomial mutation of one variable within `[lo, hi]`.
fn polynomial_mutation(rng: &mut Rng, y: f64, lo: f64, hi: f64) -> f64 {
    let span = hi - lo;
    let d1 = (y - lo) / span;
    let d2 = (hi - y) / span;
    let u = rng.unit();
    let p = 1.0 / (PM_ETA + 1.0);
    let dq = if u < 0.5 {
        let v = 2.0 * u + (1.0 - 2.0 * u) * (1.0 - d1).powf(PM_ETA + 1.0);
        v.powf(p) - 1.0
    } else {
        let v = 2.0 * (1.0 - u) + 2.0 * (u - 0.5) * (1.0 - d2).powf(PM_ETA + 1.0);
        1.0 - v.powf(p)
    };
    (y + dq * span).clamp(lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(objectives: &[f64]) -> Evaluated {
        Evaluated {
            x: vec![],
            objectives: objectives.to_vec(),
            violation: 0.0,
        }
    }

    #[test]
    fn slack_is_the_additive_epsilon_of_the_front_against_the_point() {
        let front = [point(&[0.0, 1.0]), point(&[1.0, 0.0])];
        let unit = [1.0, 1.0];
        // Half a unit out of the knee of the front: either member must gain
        // half a unit in one objective to dominate it.
        assert!((slack(&front, &[0.5, 0.5], &unit) - 0.5).abs() < 1e-12);
        // Scaled: gaining in the second objective now costs four times as
        // much, 2 for the first member, so the second's half unit in the
        // first objective is the least.
        assert!((slack(&front, &[0.5, 0.5], &[1.0, 0.25]) - 0.5).abs() < 1e-12);
        assert!((slack(&front[..1], &[0.5, 0.5], &[1.0, 0.25]) - 2.0).abs() < 1e-12);
        // A dominated point has none: the first member beats it by 1.
        assert!((slack(&front, &[1.0, 2.0], &unit) + 1.0).abs() < 1e-12);
        assert!(slack(&front, &[0.0, 1.0], &unit).abs() < 1e-12);
    }

    #[test]
    fn the_front_scale_is_each_objectives_range_and_one_where_flat() {
        let front = [point(&[0.0, 3.0, 5.0]), point(&[2.0, -1.0, 5.0])];
        assert_eq!(front_scale(&front), vec![2.0, 4.0, 1.0]);
        assert!(front_scale(&[]).is_empty());
    }

    #[test]
    fn crowding_marks_the_extremes_infinite_and_the_crowded_middle_small() {
        let front = [
            point(&[0.0, 4.0]),
            point(&[1.0, 3.0]),
            point(&[1.1, 2.9]),
            point(&[4.0, 0.0]),
        ];
        let c = front_crowding(&front);
        assert!(c[0].is_infinite() && c[3].is_infinite());
        // (1.1 - 0) / 4 + (4 - 2.9) / 4 for the second, (4 - 1) / 4 twice
        // for the third.
        assert!((c[1] - (1.1 + 1.1) / 4.0).abs() < 1e-12);
        assert!((c[2] - 6.0 / 4.0).abs() < 1e-12);
    }
}
