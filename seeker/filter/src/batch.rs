//! The batch path: the non-dominated subset of a whole set at once, with the same semantics
//! as streaming the set through an [`crate::Archive`], but faster because the whole set is
//! known and the order of the work can be chosen.

use crate::archive::DominatorCache;
use crate::criteria::Criteria;
use crate::error::FilterError;
use crate::static_tree::StaticTree;
use crate::tree::dominates_target;

/// Number of pivots of the pre-elimination pass.
const PIVOTS: usize = 4;
/// Size of the sample that seeds the pivots.
const SAMPLE: usize = 1024;

/// Makes `p` (with coordinate sum `s`) a pivot if there is room or it beats the pivot of
/// largest sum; a small sum is a cheap proxy for "dominates much".
fn offer_pivot(pivots: &mut Vec<f64>, sums: &mut Vec<f64>, p: &[f64], s: f64, k: usize) {
    if sums.len() < PIVOTS {
        sums.push(s);
        pivots.extend_from_slice(p);
    } else if let Some((w, _)) = sums
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .filter(|(_, ws)| s < **ws)
    {
        sums[w] = s;
        pivots[w * k..(w + 1) * k].copy_from_slice(p);
    }
}

/// Returns the positions (ascending, i.e. in input order) of the candidates that no other
/// candidate of the set dominates.
///
/// `objectives` is row-major: candidate `i` has values `objectives[i*k..(i+1)*k]` for the
/// `k` criteria, in criterion order; `ids[i]` names it in errors.
///
/// The method, in two steps:
/// 1. One pass with a few pivots (the candidates of smallest coordinate sum seen so far)
///    drops every candidate a pivot dominates, and the final pivots look once more at what
///    passed; on sets with few survivors this removes almost everything at a few comparisons
///    per candidate.
/// 2. A static k-d tree is built over the rest, and each is kept when no point of the tree
///    dominates it. The candidates are queried in the tree's leaf order, so consecutive
///    queries are close in space and reuse the cached nodes; this is what makes the batch path
///    faster than streaming, where the order is the caller's.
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
    // Seed the pivots from an evenly spaced sample, so they are strong from the first
    // candidate on instead of only after a long stretch of the input. A sample point with a
    // bad value is skipped here; the main pass reports it in input order.
    let stride = (n / SAMPLE).max(1);
    for i in (0..n).step_by(stride) {
        if criteria
            .to_min_form(ids[i], &objectives[i * k..(i + 1) * k], &mut p)
            .is_ok()
        {
            offer_pivot(&mut pivots, &mut pivot_sums, &p, sum(&p), k);
        }
    }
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
        offer_pivot(&mut pivots, &mut pivot_sums, &p, sum(&p), k);
    }
    // The final pivots are the strongest, so they get a second, cheap look at the candidates.
    let mut kept = 0;
    for j in 0..cand_pos.len() {
        let r = &cand[j * k..(j + 1) * k];
        let target: &[f64] = if exact {
            r
        } else {
            shift(r, &mut t);
            &t
        };
        if !pivots.chunks_exact(k).any(|v| dominates_target(v, target)) {
            cand_pos[kept] = cand_pos[j];
            cand.copy_within(j * k..(j + 1) * k, kept * k);
            kept += 1;
        }
    }
    cand_pos.truncate(kept);
    cand.truncate(kept * k);

    // Step 2: one static tree over all remaining candidates; each is kept when no point of the
    // tree dominates it (the definition itself, so no order is needed for correctness).
    // Candidates are queried in the tree's own leaf order: neighbours in that order are
    // neighbours in space, so each query finds the nodes it needs already in cache.
    let tree = StaticTree::build(k, &cand);
    let mut cache = DominatorCache::new(k);
    let mut found = vec![0.0; k];
    let mut keep = Vec::new();
    for pos in 0..tree.len() {
        let (r, j) = tree.point(pos);
        let target: &[f64] = if exact {
            r
        } else {
            shift(r, &mut t);
            &t
        };
        if cache.hit(target) {
            continue;
        }
        if tree.dominated(target, &mut found) {
            cache.push(u64::MAX, &found);
            continue;
        }
        keep.push(cand_pos[j as usize]);
    }
    keep.sort_unstable();
    Ok(keep)
}
