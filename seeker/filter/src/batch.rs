//! The batch path: the non-dominated subset of a whole set at once, with the same semantics
//! as streaming the set through an [`crate::Archive`], but faster because the whole set is
//! known and the order of the work can be chosen.

use crate::archive::DominatorCache;
use crate::criteria::{Criteria, Sense};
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
    let shift = |p: &[f64], t: &mut [f64]| {
        for ((t, x), e) in t.iter_mut().zip(p).zip(&eps) {
            *t = x - e;
        }
    };
    let mut t = vec![0.0; k];

    // Step 1: validation, minimization form and pre-elimination by pivots in one pass; only
    // the candidates that pass are copied. A dropped candidate is dominated by a member of the
    // set, and by transitivity by a survivor, so dropping it early changes no answer.
    let (cand_pos, cand) = match k {
        2 => pre_eliminate::<2>(criteria, ids, objectives)?,
        3 => pre_eliminate::<3>(criteria, ids, objectives)?,
        4 => pre_eliminate::<4>(criteria, ids, objectives)?,
        5 => pre_eliminate::<5>(criteria, ids, objectives)?,
        6 => pre_eliminate::<6>(criteria, ids, objectives)?,
        7 => pre_eliminate::<7>(criteria, ids, objectives)?,
        8 => pre_eliminate::<8>(criteria, ids, objectives)?,
        _ => pre_eliminate_any(criteria, ids, objectives)?,
    };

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
        if cache.hit::<0>(target) {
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

/// Step 1 of [`pareto_front`] for `K` criteria known at compile time, which keeps the point,
/// its target and the pivots in registers: the same pivots, the same order and the same
/// answer as [`pre_eliminate_any`], in a loop the compiler unrolls. Unused pivot slots are
/// +inf, which dominates nothing.
fn pre_eliminate<const K: usize>(
    criteria: &Criteria,
    ids: &[u64],
    objectives: &[f64],
) -> Result<(Vec<usize>, Vec<f64>), FilterError> {
    let n = ids.len();
    let mut sign = [1.0; K];
    let mut eps = [0.0; K];
    for (d, c) in criteria.iter().enumerate().take(K) {
        if c.sense == Sense::Maximize {
            sign[d] = -1.0;
        }
        eps[d] = c.tolerance;
    }
    let exact = eps.iter().all(|&e| e == 0.0);
    // The minimization form of `to_min_form` (negation is exact, and `+ 0.0` turns -0 into
    // +0), with a flag that every value is finite; a bad row is then handed to `to_min_form`
    // for the error that names it.
    let load = |row: &[f64]| -> ([f64; K], bool) {
        let mut p = [0.0; K];
        // `x * 0` is 0 for a finite value and NaN otherwise; in floating point, unlike
        // `is_finite`, it stays in vector registers.
        let mut nonfinite = 0.0;
        for d in 0..K {
            nonfinite += row[d] * 0.0;
            p[d] = row[d] * sign[d] + 0.0;
        }
        (p, nonfinite == 0.0)
    };
    let target = |p: &[f64; K]| -> [f64; K] {
        if exact {
            *p
        } else {
            let mut t = *p;
            for (t, e) in t.iter_mut().zip(&eps) {
                *t -= e;
            }
            t
        }
    };
    let mut pivots = [[f64::INFINITY; K]; PIVOTS];
    let mut pivot_sums = [f64::INFINITY; PIVOTS];
    // Replaces the pivot of largest sum when `p`'s is smaller, as `offer_pivot` does.
    fn offer<const K: usize>(pivots: &mut [[f64; K]], sums: &mut [f64], p: &[f64; K]) {
        let s = p.iter().fold(0.0, |s, x| s + x);
        let mut w = 0;
        for j in 1..sums.len() {
            if sums[j] > sums[w] {
                w = j;
            }
        }
        if s < sums[w] {
            sums[w] = s;
            pivots[w] = *p;
        }
    }
    let stride = (n / SAMPLE).max(1);
    for i in (0..n).step_by(stride) {
        let (p, ok) = load(&objectives[i * K..(i + 1) * K]);
        if ok {
            offer(&mut pivots, &mut pivot_sums, &p);
        }
    }
    let mut cand_pos: Vec<usize> = Vec::new();
    let mut cand: Vec<f64> = Vec::new();
    let mut scratch = [0.0; K];
    let mut last = 0;
    for (i, row) in objectives.chunks_exact(K).enumerate() {
        let (p, ok) = load(row);
        if !ok {
            criteria.to_min_form(ids[i], row, &mut scratch)?;
        }
        let t = target(&p);
        // The pivot that last hit is tried first, alone: it catches most candidates.
        if dominates_target(&pivots[last], &t) {
            continue;
        }
        if let Some(j) = pivots.iter().position(|v| dominates_target(v, &t)) {
            last = j;
            continue;
        }
        cand_pos.push(i);
        cand.extend_from_slice(&p);
        offer(&mut pivots, &mut pivot_sums, &p);
    }
    let mut kept = 0;
    for j in 0..cand_pos.len() {
        let mut p = [0.0; K];
        p.copy_from_slice(&cand[j * K..(j + 1) * K]);
        let t = target(&p);
        if !pivots.iter().any(|v| dominates_target(v, &t)) {
            cand_pos[kept] = cand_pos[j];
            cand[kept * K..(kept + 1) * K].copy_from_slice(&p);
            kept += 1;
        }
    }
    cand_pos.truncate(kept);
    cand.truncate(kept * K);
    Ok((cand_pos, cand))
}

/// Step 1 of [`pareto_front`] for any number of criteria: the positions of the candidates no
/// pivot dominates and their minimization-form rows.
fn pre_eliminate_any(
    criteria: &Criteria,
    ids: &[u64],
    objectives: &[f64],
) -> Result<(Vec<usize>, Vec<f64>), FilterError> {
    let k = criteria.len();
    let n = ids.len();
    let eps = criteria.tolerances();
    let exact = eps.iter().all(|&e| e == 0.0);
    let sum = |p: &[f64]| p.iter().fold(0.0, |s, x| s + x);
    let shift = |p: &[f64], t: &mut [f64]| {
        for ((t, x), e) in t.iter_mut().zip(p).zip(&eps) {
            *t = x - e;
        }
    };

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
    Ok((cand_pos, cand))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_non_finite_value_in_input_order_is_the_error() {
        // Row 1 has an infinity and row 3 a NaN; the error must name row 1 (id 11) and its
        // criterion, whether the row was a pivot candidate or not, both in the unrolled path
        // (4 criteria) and in the general one (11 criteria).
        for k in [4usize, 11] {
            let names: Vec<String> = (0..k).map(|i| format!("c{i}")).collect();
            let c = Criteria::parse_list(
                &names
                    .iter()
                    .map(|n| format!("{n}:max"))
                    .collect::<Vec<_>>()
                    .join(","),
            )
            .unwrap();
            let mut pts = vec![1.0; 5 * k];
            pts[k + 2] = f64::INFINITY;
            pts[3 * k] = f64::NAN;
            let ids = [10, 11, 12, 13, 14];
            match pareto_front(&c, &ids, &pts) {
                Err(FilterError::NonFinite { id, criterion, .. }) => {
                    assert_eq!((id, criterion.as_str()), (11, "c2"), "k = {k}");
                }
                other => panic!("k = {k}: expected a non-finite error, got {other:?}"),
            }
            // With the bad values fixed, the five equal rows all survive (none dominates).
            pts[k + 2] = 1.0;
            pts[3 * k] = 1.0;
            assert_eq!(pareto_front(&c, &ids, &pts).unwrap(), vec![0, 1, 2, 3, 4]);
        }
    }
}
