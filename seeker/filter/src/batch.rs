//! The batch path: the non-dominated subset of a whole set at once, with the same semantics
//! as streaming the set through an [`crate::Archive`], but faster because the order of the
//! work can be chosen.

use crate::archive::{DominatorCache, augment};
use crate::criteria::Criteria;
use crate::error::FilterError;
use crate::tree::{KdTree, dominates_target};

/// Number of pivots of the pre-elimination pass.
const PIVOTS: usize = 4;

/// Returns the positions (ascending, i.e. in input order) of the candidates that no other
/// candidate of the set dominates.
///
/// `objectives` is row-major: candidate `i` has values `objectives[i*k..(i+1)*k]` for the
/// `k` criteria, in criterion order; `ids[i]` names it in errors.
///
/// The method, in three steps:
/// 1. One pass with a few pivots (the candidates of smallest coordinate sum seen so far)
///    drops every candidate a pivot dominates; on sets with few survivors this removes almost
///    everything at a few comparisons per candidate.
/// 2. The rest are sorted by coordinate sum, ties broken lexicographically. A dominator has a
///    sum no larger than what it dominates (floating-point addition is monotone) and, on equal
///    sums, comes first lexicographically, so every dominator precedes what it dominates.
/// 3. In that order each candidate is kept when no kept one dominates it; a kept candidate can
///    never be dominated later, so the k-d tree only grows and no eviction search is needed.
pub fn pareto_front(
    criteria: &Criteria,
    ids: &[u64],
    objectives: &[f64],
) -> Result<Vec<usize>, FilterError> {
    let kc = criteria.len();
    let n = ids.len();
    if objectives.len() != n * kc {
        return Err(FilterError::Shape {
            ids: n,
            criteria: kc,
            expected: n * kc,
            got: objectives.len(),
        });
    }
    // Points are stored with their coordinate sum as one more coordinate, as in the archive.
    let k = kc + 1;
    let mut q = vec![0.0; n * k];
    for (i, &id) in ids.iter().enumerate() {
        let p = &mut q[i * k..(i + 1) * k];
        criteria.to_min_form(id, &objectives[i * kc..(i + 1) * kc], &mut p[..kc])?;
        augment(p);
    }
    let mut eps = criteria.tolerances();
    let exact = eps.iter().all(|&e| e == 0.0);
    eps.push(0.0);
    let mut t = vec![0.0; k];
    let row = |i: usize| &q[i * k..(i + 1) * k];
    let sum = |p: &[f64]| p[kc];
    let shifted = |p: &[f64], t: &mut [f64]| {
        for ((t, x), e) in t.iter_mut().zip(p).zip(&eps) {
            *t = x - e;
        }
        augment(t);
    };

    // Step 1: pre-elimination by pivots. A dropped candidate is dominated by a member of the
    // set, and by transitivity by a survivor, so dropping it early changes no answer.
    let mut pivots: Vec<(usize, f64)> = Vec::with_capacity(PIVOTS);
    let mut cand: Vec<usize> = Vec::new();
    for i in 0..n {
        let p = row(i);
        let target: &[f64] = if exact {
            p
        } else {
            shifted(p, &mut t);
            &t
        };
        if pivots
            .iter()
            .any(|&(j, _)| dominates_target(row(j), target))
        {
            continue;
        }
        cand.push(i);
        let s = sum(p);
        if pivots.len() < PIVOTS {
            pivots.push((i, s));
        } else if let Some(worst) = pivots
            .iter_mut()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .filter(|w| s < w.1)
        {
            *worst = (i, s);
        }
    }
    // The final pivots are the strongest; a second look with them is cheap.
    cand.retain(|&i| {
        let p = row(i);
        let mut tt = vec![0.0; 0];
        let target: &[f64] = if exact {
            p
        } else {
            tt.resize(k, 0.0);
            shifted(p, &mut tt);
            &tt
        };
        !pivots
            .iter()
            .any(|&(j, _)| dominates_target(row(j), target))
    });

    // Step 2: order so that dominators come first. No value is NaN or -0 (see `to_min_form`),
    // so `total_cmp` is the numeric order here.
    let mut keyed: Vec<(f64, usize)> = cand.iter().map(|&i| (sum(row(i)), i)).collect();
    keyed.sort_unstable_by(|a, b| {
        a.0.total_cmp(&b.0).then_with(|| {
            row(a.1)
                .iter()
                .zip(row(b.1))
                .map(|(x, y)| x.total_cmp(y))
                .find(|o| o.is_ne())
                .unwrap_or(std::cmp::Ordering::Equal)
                .then(a.1.cmp(&b.1))
        })
    });

    // Step 3: grow the front.
    let mut tree = KdTree::new(k);
    let mut cache = DominatorCache::new(k);
    let mut found = vec![0.0; k];
    let mut keep = Vec::new();
    for &(_, i) in &keyed {
        let p = row(i);
        let target: &[f64] = if exact {
            p
        } else {
            shifted(p, &mut t);
            &t
        };
        if cache.hit(target) {
            continue;
        }
        if let Some(d) = tree.find_dominator(target, &mut found) {
            cache.push(d, &found);
            continue;
        }
        tree.insert(i as u64, p);
        keep.push(i);
    }
    keep.sort_unstable();
    Ok(keep)
}
