//! The incremental non-dominated archive ([`Archive`]) and the constrained [`Filter`] in front
//! of it: candidates stream in one at a time, each is checked against the hard constraints,
//! then accepted or rejected by dominance, and the ids it evicts are returned to the caller.

use std::collections::{BTreeMap, HashMap};

use crate::constraint::{Constraint, Violation};
use crate::criteria::{Criteria, Sense};
use crate::error::FilterError;
use crate::tree::{KdTree, dominates_target};

/// How many recent dominators are remembered and tried before the tree (see [`Archive`]);
/// 8 measured a little faster than 4 on a front of a few hundred points, and no slower on
/// large fronts, where the list rarely hits.
const CACHE: usize = 8;

/// What one insertion did to the archive.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Inserted {
    /// The candidate is now in the archive (no survivor dominates it).
    pub accepted: bool,
    /// Survivors the candidate dominates, removed from the archive (empty when not accepted).
    pub evicted: Vec<u64>,
}

/// A small move-to-front list of points that recently dominated a candidate.
///
/// On fronts of a few hundred points, most candidates are dominated by one of a handful of
/// strong survivors; trying those first rejects a candidate in a few comparisons.
#[derive(Debug)]
pub(crate) struct DominatorCache {
    k: usize,
    ids: Vec<u64>,
    coords: Vec<f64>,
}

impl DominatorCache {
    pub(crate) fn new(k: usize) -> Self {
        Self {
            k,
            ids: Vec::with_capacity(CACHE),
            coords: Vec::with_capacity(CACHE * k),
        }
    }

    /// Whether a cached point dominates the shifted target; a hit moves to the front. `K` is
    /// the number of criteria when known at compile time (the loops are then unrolled), or 0.
    #[inline]
    pub(crate) fn hit<const K: usize>(&mut self, t: &[f64]) -> bool {
        let k = if K == 0 { self.k } else { K };
        let t = &t[..k];
        for j in 0..self.ids.len() {
            if dominates_target(&self.coords[j * k..(j + 1) * k], t) {
                if j != 0 {
                    self.ids.swap(0, j);
                    for d in 0..k {
                        self.coords.swap(d, j * k + d);
                    }
                }
                return true;
            }
        }
        false
    }

    /// Remembers a dominator at the front, forgetting the oldest when full.
    pub(crate) fn push(&mut self, id: u64, p: &[f64]) {
        let k = self.k;
        if self.ids.len() == CACHE {
            self.ids.pop();
            self.coords.truncate((CACHE - 1) * k);
        }
        self.ids.insert(0, id);
        self.coords.splice(0..0, p.iter().copied());
    }

    /// Forgets evicted points, which are no longer survivors.
    pub(crate) fn forget(&mut self, evicted: &[u64]) {
        let k = self.k;
        let mut j = 0;
        while j < self.ids.len() {
            if evicted.contains(&self.ids[j]) {
                self.ids.remove(j);
                self.coords.drain(j * k..(j + 1) * k);
            } else {
                j += 1;
            }
        }
    }
}

/// An exact, incremental Pareto archive: after any sequence of insertions it holds exactly the
/// candidates that no inserted candidate dominates (under the criteria's ε, zero by default).
///
/// Memory is proportional to the number of survivors: rejected and evicted candidates are not
/// kept. Ids are the caller's (the coordinator's job ids); the archive does not check that they
/// are unique, and a repeated id is treated as another candidate.
#[derive(Debug)]
pub struct Archive {
    criteria: Criteria,
    /// Per criterion 1 (minimized) or -1 (maximized): the minimization form is `x * sign`.
    sign: Vec<f64>,
    eps: Vec<f64>,
    tree: KdTree,
    cache: DominatorCache,
    q: Vec<f64>,
    t: Vec<f64>,
    found: Vec<f64>,
}

impl Archive {
    pub fn new(criteria: Criteria) -> Self {
        let k = criteria.len();
        let eps = criteria.tolerances();
        let sign = criteria
            .iter()
            .map(|c| match c.sense {
                Sense::Minimize => 1.0,
                Sense::Maximize => -1.0,
            })
            .collect();
        Self {
            criteria,
            sign,
            eps,
            tree: KdTree::new(k),
            cache: DominatorCache::new(k),
            q: vec![0.0; k],
            t: vec![0.0; k],
            found: vec![0.0; k],
        }
    }

    pub fn criteria(&self) -> &Criteria {
        &self.criteria
    }

    /// Number of survivors.
    pub fn len(&self) -> usize {
        self.tree.len()
    }

    pub fn is_empty(&self) -> bool {
        self.tree.len() == 0
    }

    /// Offers a candidate with one objective value per criterion, in criterion order.
    ///
    /// It is accepted when no survivor dominates it; then every survivor it dominates is
    /// evicted. A NaN or infinite value, or a wrong count, is an error and changes nothing.
    pub fn insert(&mut self, id: u64, objectives: &[f64]) -> Result<Inserted, FilterError> {
        match self.q.len() {
            2 => self.insert_k::<2>(id, objectives),
            3 => self.insert_k::<3>(id, objectives),
            4 => self.insert_k::<4>(id, objectives),
            5 => self.insert_k::<5>(id, objectives),
            6 => self.insert_k::<6>(id, objectives),
            7 => self.insert_k::<7>(id, objectives),
            8 => self.insert_k::<8>(id, objectives),
            _ => self.insert_any(id, objectives),
        }
    }

    /// [`Archive::insert`] with `K` criteria known at compile time: the candidate and its
    /// target live in local arrays (registers, mostly), and the small loops are unrolled.
    fn insert_k<const K: usize>(
        &mut self,
        id: u64,
        objectives: &[f64],
    ) -> Result<Inserted, FilterError> {
        let mut q = [0.0; K];
        let mut t = [0.0; K];
        // The minimization form of `to_min_form` (negation is exact, `+ 0.0` turns -0 into
        // +0) and the shifted target `q - eps` (equal to `q` when `eps` is 0). `x * 0` is 0
        // for a finite value and NaN otherwise. A wrong count or a non-finite value goes to
        // `to_min_form` for its error.
        let mut ok = objectives.len() == K;
        if ok {
            let (sign, eps) = (&self.sign[..K], &self.eps[..K]);
            let mut nonfinite = 0.0;
            for d in 0..K {
                let x = objectives[d];
                nonfinite += x * 0.0;
                q[d] = x * sign[d] + 0.0;
                t[d] = q[d] - eps[d];
            }
            ok = nonfinite == 0.0;
        }
        if !ok {
            self.criteria.to_min_form(id, objectives, &mut q)?;
            for d in 0..K {
                t[d] = q[d] - self.eps[d];
            }
        }
        Ok(self.place::<K>(id, &q, &t))
    }

    /// [`Archive::insert`] for any number of criteria.
    fn insert_any(&mut self, id: u64, objectives: &[f64]) -> Result<Inserted, FilterError> {
        let mut q = std::mem::take(&mut self.q);
        let mut t = std::mem::take(&mut self.t);
        let out = self.criteria.to_min_form(id, objectives, &mut q).map(|()| {
            for ((t, q), e) in t.iter_mut().zip(&q).zip(&self.eps) {
                *t = q - e;
            }
            self.place::<0>(id, &q, &t)
        });
        self.q = q;
        self.t = t;
        out
    }

    /// Offers the validated candidate `q` (minimization form) with its target `t = q - eps`:
    /// rejected when a survivor dominates `t`, else stored after evicting what it dominates.
    /// `K` as in [`DominatorCache::hit`].
    #[inline(always)]
    fn place<const K: usize>(&mut self, id: u64, q: &[f64], t: &[f64]) -> Inserted {
        if self.cache.hit::<K>(t) {
            return Inserted::default();
        }
        if let Some(dominator) = self.tree.find_dominator(t, &mut self.found) {
            self.cache.push(dominator, &self.found);
            return Inserted::default();
        }
        let mut evicted = Vec::new();
        self.tree.remove_dominated(q, &self.eps, &mut evicted);
        if !evicted.is_empty() {
            self.cache.forget(&evicted);
        }
        self.tree.insert(id, q);
        Inserted {
            accepted: true,
            evicted,
        }
    }

    /// Calls `f(id, objectives)` for every survivor, objectives in the caller's signs and
    /// criterion order; the order of survivors is unspecified.
    pub fn for_each(&self, mut f: impl FnMut(u64, &[f64])) {
        let mut buf = Vec::with_capacity(self.criteria.len());
        self.tree.for_each(|id, p| {
            buf.clear();
            buf.extend(self.criteria.to_caller_form(p));
            f(id, &buf);
        });
    }

    /// The survivors as `(id, objectives)`, sorted by id.
    pub fn survivors(&self) -> Vec<(u64, Vec<f64>)> {
        let mut out = Vec::with_capacity(self.len());
        self.for_each(|id, p| out.push((id, p.to_vec())));
        out.sort_by_key(|(id, _)| *id);
        out
    }

    /// The survivors' ids, sorted.
    pub fn ids(&self) -> Vec<u64> {
        let mut out = Vec::with_capacity(self.len());
        self.tree.for_each(|id, _| out.push(id));
        out.sort_unstable();
        out
    }

    #[cfg(test)]
    pub(crate) fn check_invariants(&self) {
        self.tree.check_invariants();
    }

    #[cfg(test)]
    pub(crate) fn storage(&self) -> (usize, usize) {
        self.tree.storage()
    }
}

/// Named metrics of a candidate, looked up by the [`Filter`] for constraints and criteria.
pub trait Metrics {
    fn metric(&self, name: &str) -> Option<f64>;
}

impl Metrics for HashMap<String, f64> {
    fn metric(&self, name: &str) -> Option<f64> {
        self.get(name).copied()
    }
}

impl Metrics for BTreeMap<String, f64> {
    fn metric(&self, name: &str) -> Option<f64> {
        self.get(name).copied()
    }
}

impl Metrics for [(&str, f64)] {
    fn metric(&self, name: &str) -> Option<f64> {
        self.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
    }
}

/// What the [`Filter`] did with a candidate.
#[derive(Debug, Clone, PartialEq)]
pub enum Offer {
    /// It failed a hard constraint and never reached the archive.
    Rejected(Violation),
    /// It passed the constraints and was offered to the archive.
    Inserted(Inserted),
}

/// Hard constraints in front of an [`Archive`]: the first failed constraint rejects a
/// candidate with its reason; the others are judged by dominance.
#[derive(Debug)]
pub struct Filter {
    constraints: Vec<Constraint>,
    archive: Archive,
    objectives: Vec<f64>,
    read: u64,
    rejected: u64,
}

impl Filter {
    pub fn new(criteria: Criteria, constraints: Vec<Constraint>) -> Self {
        let k = criteria.len();
        Self {
            constraints,
            archive: Archive::new(criteria),
            objectives: vec![0.0; k],
            read: 0,
            rejected: 0,
        }
    }

    /// Checks the constraints, then offers the candidate's criteria metrics to the archive.
    ///
    /// A missing metric, or a NaN or infinite one (constraint metric or objective), is an error
    /// naming the candidate and the metric; the candidate then counts as neither read nor
    /// rejected.
    pub fn offer<M: Metrics + ?Sized>(
        &mut self,
        id: u64,
        metrics: &M,
    ) -> Result<Offer, FilterError> {
        let lookup = |name: &str| -> Result<f64, FilterError> {
            let v = metrics
                .metric(name)
                .ok_or_else(|| FilterError::MissingMetric {
                    id,
                    metric: name.to_string(),
                })?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(FilterError::NonFinite {
                    id,
                    criterion: name.to_string(),
                    value: v,
                })
            }
        };
        // Every metric is validated before any decision, so that a bad candidate is reported
        // whether or not an earlier constraint would have rejected it.
        let mut violation = None;
        for c in &self.constraints {
            let v = lookup(&c.metric)?;
            if violation.is_none() {
                violation = c.check(v).err();
            }
        }
        for (o, c) in self.objectives.iter_mut().zip(self.archive.criteria.iter()) {
            *o = lookup(&c.name)?;
        }
        self.read += 1;
        if let Some(v) = violation {
            self.rejected += 1;
            return Ok(Offer::Rejected(v));
        }
        let objectives = std::mem::take(&mut self.objectives);
        let result = self.archive.insert(id, &objectives);
        self.objectives = objectives;
        result.map(Offer::Inserted)
    }

    pub fn archive(&self) -> &Archive {
        &self.archive
    }

    /// Candidates offered without error.
    pub fn read(&self) -> u64 {
        self.read
    }

    /// Candidates rejected by a constraint.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Criterion;

    fn crit2() -> Criteria {
        Criteria::new(vec![
            Criterion::minimize("fuel_gal"),
            Criterion::maximize("top_speed_mph"),
        ])
        .unwrap()
    }

    #[test]
    fn accepts_evicts_and_rejects() {
        let mut a = Archive::new(crit2());
        assert_eq!(
            a.insert(1, &[10.0, 60.0]).unwrap(),
            Inserted {
                accepted: true,
                evicted: vec![]
            }
        );
        // Less fuel, same speed: dominates 1.
        assert_eq!(a.insert(2, &[9.0, 60.0]).unwrap().evicted, vec![1]);
        // More fuel and slower: dominated by 2.
        assert!(!a.insert(3, &[9.5, 59.0]).unwrap().accepted);
        // Identical to 2: neither dominates, both kept.
        assert!(a.insert(4, &[9.0, 60.0]).unwrap().accepted);
        // A trade-off: more fuel but faster.
        assert!(a.insert(5, &[12.0, 70.0]).unwrap().accepted);
        assert_eq!(a.ids(), vec![2, 4, 5]);
        assert_eq!(a.survivors()[2], (5, vec![12.0, 70.0]));
        a.check_invariants();
    }

    #[test]
    fn non_finite_objective_is_an_error_naming_candidate_and_criterion() {
        let mut a = Archive::new(crit2());
        let e = a.insert(42, &[f64::INFINITY, 1.0]).unwrap_err();
        assert_eq!(
            e,
            FilterError::NonFinite {
                id: 42,
                criterion: "fuel_gal".into(),
                value: f64::INFINITY
            }
        );
        // A wrong count is an error too, longer or shorter, and a NaN in the second
        // criterion is named as such; none of them changes the archive.
        assert_eq!(
            a.insert(43, &[1.0, 2.0, 3.0]).unwrap_err(),
            FilterError::WrongArity {
                id: 43,
                expected: 2,
                got: 3
            }
        );
        assert!(matches!(
            a.insert(44, &[1.0]).unwrap_err(),
            FilterError::WrongArity { got: 1, .. }
        ));
        assert!(matches!(
            a.insert(45, &[1.0, f64::NAN]).unwrap_err(),
            FilterError::NonFinite { id: 45, ref criterion, .. } if criterion == "top_speed_mph"
        ));
        assert!(a.is_empty());
    }

    #[test]
    fn epsilon_keeps_nearly_optimal_designs() {
        // With a 0.5 gal tolerance on fuel and 1 mph on speed, B = (10.3 gal, 59.5 mph) is
        // dominated by A = (10 gal, 60 mph) only by 0.3 gal and 0.5 mph, less than the
        // tolerances, so it stays; C = (11 gal, 58 mph) is worse by 1 gal and 2 mph and goes.
        let c = Criteria::new(vec![
            Criterion::minimize("fuel_gal").with_tolerance(0.5),
            Criterion::maximize("top_speed_mph").with_tolerance(1.0),
        ])
        .unwrap();
        let mut a = Archive::new(c);
        assert!(a.insert(1, &[10.0, 60.0]).unwrap().accepted);
        assert!(a.insert(2, &[10.3, 59.5]).unwrap().accepted);
        assert!(!a.insert(3, &[11.0, 58.0]).unwrap().accepted);
        assert_eq!(a.ids(), vec![1, 2]);
        // Without tolerance B is dominated.
        let mut b = Archive::new(crit2());
        b.insert(1, &[10.0, 60.0]).unwrap();
        assert!(!b.insert(2, &[10.3, 59.5]).unwrap().accepted);
    }

    #[test]
    fn filter_rejects_on_constraints_before_dominance() {
        let cons = vec!["can_move_60pct==1".parse().unwrap()];
        let mut f = Filter::new(crit2(), cons);
        let good: &[(&str, f64)] = &[
            ("fuel_gal", 10.0),
            ("top_speed_mph", 60.0),
            ("can_move_60pct", 1.0),
        ];
        // Better in both criteria but immobile on the 60 % grade: rejected, never archived.
        let stuck: &[(&str, f64)] = &[
            ("fuel_gal", 5.0),
            ("top_speed_mph", 70.0),
            ("can_move_60pct", 0.0),
        ];
        assert!(matches!(f.offer(1, good).unwrap(), Offer::Inserted(_)));
        match f.offer(2, stuck).unwrap() {
            Offer::Rejected(v) => assert_eq!(v.actual, 0.0),
            other => panic!("expected a rejection, got {other:?}"),
        }
        assert_eq!(f.archive().ids(), vec![1]);
        assert_eq!((f.read(), f.rejected()), (2, 1));
        let missing: &[(&str, f64)] = &[("fuel_gal", 1.0), ("top_speed_mph", 1.0)];
        assert_eq!(
            f.offer(3, missing).unwrap_err(),
            FilterError::MissingMetric {
                id: 3,
                metric: "can_move_60pct".into()
            }
        );
    }

    #[test]
    fn tree_boxes_and_sizes_stay_consistent_through_evictions_and_rebuilds() {
        // 2000 points on the line x + y = 1 (all mutually non-dominated), inserted in sorted
        // order (the worst case for balance), then each point moved by 1e-4 towards the origin
        // in both criteria. The points are 5e-4 apart, so the moved one dominates exactly its
        // original (|x' - x| <= 1e-4 is needed); 2000 removals trigger the global rebuild.
        let c = Criteria::parse_list("x:min,y:min").unwrap();
        let mut a = Archive::new(c);
        let n = 2000;
        for i in 0..n {
            let x = i as f64 / n as f64;
            assert!(a.insert(i, &[x, 1.0 - x]).unwrap().accepted);
        }
        a.check_invariants();
        assert_eq!(a.len(), n as usize);
        let mut evicted = 0;
        for i in 0..n {
            let x = i as f64 / n as f64;
            let r = a.insert(n + i, &[x - 1e-4, 1.0 - x - 1e-4]).unwrap();
            assert!(r.accepted);
            assert_eq!(r.evicted, vec![i]);
            evicted += r.evicted.len();
            if i % 97 == 0 {
                a.check_invariants();
            }
        }
        a.check_invariants();
        assert_eq!(evicted, n as usize);
        assert_eq!(a.ids(), (n..2 * n).collect::<Vec<u64>>());
    }

    #[test]
    fn memory_follows_the_front_not_the_candidates_seen() {
        // Blocks of 1000 points on a line x + y = c with c falling block by block: each block
        // is a front of 1000 that evicts the whole previous block. After 100 blocks (100,000
        // candidates) the archive must hold storage for about one block, not for all of them.
        let c = Criteria::parse_list("x:min,y:min").unwrap();
        let mut a = Archive::new(c);
        let mut peak = (0, 0);
        for b in 0..100u64 {
            let level = 1000.0 - b as f64;
            for i in 0..1000u64 {
                let x = i as f64 / 1000.0;
                a.insert(b * 1000 + i, &[x + level, 1.0 - x + level])
                    .unwrap();
            }
            assert_eq!(a.len(), 1000);
            let (nodes, leaves) = a.storage();
            peak = (peak.0.max(nodes), peak.1.max(leaves));
        }
        a.check_invariants();
        // A front of 1000 fills about 46 leaves (of up to 32 points) and 91 nodes, as measured;
        // the bound allows four times that for the garbage kept until the next rebuild, while
        // storage that grew with the candidates seen would be 100 times larger.
        assert!(peak.1 < 200, "leaf slots {peak:?}");
        assert!(peak.0 < 400, "nodes {peak:?}");
    }

    #[test]
    fn sum_bounds_stay_exact_when_coordinate_sums_overflow() {
        // The nodes prune with bounds on coordinate sums. With values near f64::MAX those sums
        // overflow to +-inf or become NaN (inf - inf), and a pruning rule that trusted them
        // would lose dominators. 600 points drawn from {-1.5e308, -1e308, -1, 0, 1, 1e308,
        // 1.5e308} in 4 criteria (many overflowing sums, many ties and duplicates), in
        // minimization form for both senses, with and without a tolerance that makes q - eps
        // overflow to -inf: the archive and the batch path must keep exactly what the
        // definition keeps, checked pairwise.
        const V: [f64; 7] = [-1.5e308, -1e308, -1.0, 0.0, 1.0, 1e308, 1.5e308];
        let mut state = 0x1234_5678_u64;
        let mut next = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 33) as usize
        };
        let pts: Vec<Vec<f64>> = (0..600)
            .map(|_| (0..4).map(|_| V[next() % V.len()]).collect())
            .collect();
        for eps in [0.0, 1e308] {
            let c = Criteria::new(vec![
                Criterion::minimize("a").with_tolerance(eps),
                Criterion::maximize("b"),
                Criterion::minimize("c"),
                Criterion::maximize("d"),
            ])
            .unwrap();
            // The definition, in minimization form: x dominates y when x[i] <= y[i] - eps[i]
            // everywhere and < somewhere.
            let tol = c.tolerances();
            let min_form = |p: &[f64]| -> Vec<f64> {
                let mut out = vec![0.0; 4];
                c.to_min_form(0, p, &mut out).unwrap();
                out
            };
            let m: Vec<Vec<f64>> = pts.iter().map(|p| min_form(p)).collect();
            let dom = |x: &[f64], y: &[f64]| {
                let mut strict = false;
                for i in 0..4 {
                    let t = y[i] - tol[i];
                    if x[i] > t {
                        return false;
                    }
                    strict |= x[i] < t;
                }
                strict
            };
            let expected: Vec<u64> = (0..m.len())
                .filter(|&i| !m.iter().any(|x| dom(x, &m[i])))
                .map(|i| i as u64)
                .collect();
            assert!(!expected.is_empty() && expected.len() < pts.len());
            let mut a = Archive::new(c.clone());
            for (i, p) in pts.iter().enumerate() {
                a.insert(i as u64, p).unwrap();
            }
            a.check_invariants();
            assert_eq!(a.ids(), expected, "incremental, eps {eps:e}");
            let ids: Vec<u64> = (0..pts.len() as u64).collect();
            let flat: Vec<f64> = pts.iter().flatten().copied().collect();
            let batch: Vec<u64> = crate::pareto_front(&c, &ids, &flat)
                .unwrap()
                .into_iter()
                .map(|i| i as u64)
                .collect();
            assert_eq!(batch, expected, "batch, eps {eps:e}");
        }
    }

    #[test]
    fn sum_bounds_see_one_ulp_dominance_on_a_simplex() {
        // On an exact simplex no point dominates another and all coordinate sums are 1 up to
        // rounding, which is where the sum bounds prune hardest. Mixed in: for every third
        // point a copy one ulp lower in one criterion (it dominates the original, with a sum
        // that may round to the same value) and for every fifth one a copy one ulp lower in
        // one criterion and one ulp higher in another (incomparable with it). The archive, in
        // input and reverse order, and the batch path must keep exactly what the definition
        // keeps, checked pairwise.
        let k = 4;
        let mut state = 0x5EED_u64;
        let mut unit = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((state >> 11) as f64 + 1.0) / (1u64 << 53) as f64
        };
        let mut pts: Vec<Vec<f64>> = Vec::new();
        for i in 0..1500 {
            let e: Vec<f64> = (0..k).map(|_| -unit().ln()).collect();
            let s: f64 = e.iter().sum();
            let p: Vec<f64> = e.iter().map(|x| x / s).collect();
            if i % 3 == 0 {
                let mut d = p.clone();
                d[i % k] = d[i % k].next_down();
                pts.push(d);
            }
            if i % 5 == 0 {
                let mut d = p.clone();
                d[i % k] = d[i % k].next_down();
                d[(i + 1) % k] = d[(i + 1) % k].next_up();
                pts.push(d);
            }
            pts.push(p);
        }
        let dom = |x: &[f64], y: &[f64]| {
            x.iter().zip(y).all(|(a, b)| a <= b) && x.iter().zip(y).any(|(a, b)| a < b)
        };
        let expected: Vec<u64> = (0..pts.len())
            .filter(|&i| !pts.iter().any(|x| dom(x, &pts[i])))
            .map(|i| i as u64)
            .collect();
        // Dominated: the 500 originals with a one-ulp-lower copy, and for the 100 points with
        // both copies (every fifteenth) also the mixed copy, which the lower copy dominates
        // (equal in one criterion, one ulp lower in the other).
        assert_eq!(pts.len() - expected.len(), 600);
        let c = Criteria::parse_list("a:min,b:min,c:min,d:min").unwrap();
        for reverse in [false, true] {
            let mut a = Archive::new(c.clone());
            let order: Vec<usize> = if reverse {
                (0..pts.len()).rev().collect()
            } else {
                (0..pts.len()).collect()
            };
            for i in order {
                a.insert(i as u64, &pts[i]).unwrap();
            }
            a.check_invariants();
            assert_eq!(a.ids(), expected, "incremental, reverse {reverse}");
        }
        let ids: Vec<u64> = (0..pts.len() as u64).collect();
        let flat: Vec<f64> = pts.iter().flatten().copied().collect();
        let batch: Vec<u64> = crate::pareto_front(&c, &ids, &flat)
            .unwrap()
            .into_iter()
            .map(|i| i as u64)
            .collect();
        assert_eq!(batch, expected, "batch");
    }
}
