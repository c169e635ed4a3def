//! The batch path: the non-dominated subset of a whole set at once, with the same semantics
//! as streaming the set through an [`crate::Archive`], but faster because the order of the
//! work can be chosen.

use crate::archive::DominatorCache;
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
    let k = criteria.len();
    let n = ids.len();
    if objectives.len() != n * k {
        return Err(FilterError::Shape {
            ids: n,
            criteria: k,
            expected: n * k,
            got: objectives.len(),
        });
    }
    let eps = criteria.tolerances();
    let exact = eps.iter().all(|&e| e == 0.0);
    let sum = |p: &[f64]| p.iter().fold(0.0, |s, x| s + x);
    let shift = |p: &[f64], t: &mut [f64]| {
        for ((t, x), e) in t.iter_mut().zip(p).zip(&eps) {
            *t = x - e;
        }
    };

    // Step 1: validation, minimization form and pre-elimination by pivots in one pass; only
    // the candidates that pass are copied. A dropped candidate is dominated by a member of the
    // set, and by transitivity by a survivor, so dropping it early changes no answer.
    let mut p = vec![0.0; k];
    let mut t = vec![0.0; k];
    let mut pivots: Vec<f64> = Vec::with_capacity(PIVOTS * k);
    let mut pivot_sums: Vec<f64> = Vec::with_capacity(PIVOTS);
    let mut cand_pos: Vec<usize> = Vec::new();
    let mut cand: Vec<f64> = Vec::new();
    for (i, &id) in ids.iter().enumerate() {
        criteria.to_min_form(id, &objectives[i * k..(i + 1) * k], &mut p)?;
        let target: &[f64] = if exact {
            &p
        } else {
            shift(&p, &mut t);
            &t
        };
        if pivots.chunks_exact(k).any(|v| dominates_target(v, target)) {
            continue;
        }
        cand_pos.push(i);
        cand.extend_from_slice(&p);
        let s = sum(&p);
        if pivot_sums.len() < PIVOTS {
            pivot_sums.push(s);
            pivots.extend_from_slice(&p);
        } else if let Some((w, _)) = pivot_sums
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .filter(|(_, ws)| s < **ws)
        {
            pivot_sums[w] = s;
            pivots[w * k..(w + 1) * k].copy_from_slice(&p);
        }
    }
    let row = |j: usize| &cand[j * k..(j + 1) * k];

    // Step 2: the final pivots are the strongest, so they get a second look at the candidates
    // (cheap), then the rest is ordered so that dominators come first. No value is NaN or -0
    // (see `to_min_form`), so `total_cmp` is the numeric order here.
    let mut keyed: Vec<(f64, u32)> = Vec::with_capacity(cand_pos.len());
    for j in 0..cand_pos.len() {
        let r = row(j);
        let target: &[f64] = if exact {
            r
        } else {
            shift(r, &mut t);
            &t
        };
        if !pivots.chunks_exact(k).any(|v| dominates_target(v, target)) {
            keyed.push((sum(r), j as u32));
        }
    }
    keyed.sort_unstable_by(|a, b| {
        a.0.total_cmp(&b.0).then_with(|| {
            row(a.1 as usize)
                .iter()
                .zip(row(b.1 as usize))
                .map(|(x, y)| x.total_cmp(y))
                .find(|o| o.is_ne())
                .unwrap_or(std::cmp::Ordering::Equal)
        })
    });

    // Step 3: grow the front.
    let mut tree = KdTree::new(k);
    let mut cache = DominatorCache::new(k);
    let mut found = vec![0.0; k];
    let mut keep = Vec::new();
    for &(_, j) in &keyed {
        let r = row(j as usize);
        let target: &[f64] = if exact {
            r
        } else {
            shift(r, &mut t);
            &t
        };
        if cache.hit(target) {
            continue;
        }
        if let Some(d) = tree.find_dominator(target, &mut found) {
            cache.push(d, &found);
            continue;
        }
        tree.insert(u64::from(j), r);
        keep.push(cand_pos[j as usize]);
    }
    keep.sort_unstable();
    Ok(keep)
}
