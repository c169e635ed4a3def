//! The indicators a search is judged by, all for minimised objectives:
//! the exact hypervolume (WFG, While, Bradstreet and Barone 2012, with its
//! base case a two-objective sweep), the inverted generational distance
//! (IGD) and the share of a true front recovered.
//!
//! The benchmark compares a search's front with the exhaustive one; since
//! objectives come in different units they are first normalised by the
//! true front's ideal and nadir points ([`Normalizer`]).

/// True when `a` is no worse than `b` everywhere and better somewhere.
pub fn dominates(a: &[f64], b: &[f64]) -> bool {
    let mut better = false;
    for (x, y) in a.iter().zip(b) {
        if x > y {
            return false;
        }
        if x < y {
            better = true;
        }
    }
    better
}

/// The non-dominated points of `points`, duplicates kept once, in their
/// first order.
pub fn nondominated(points: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut out: Vec<Vec<f64>> = vec![];
    for p in points {
        if out.iter().any(|q| dominates(q, p) || q == p) {
            continue;
        }
        out.retain(|q| !dominates(p, q));
        out.push(p.clone());
    }
    out
}

/// The exact hypervolume that `points` dominate up to `reference`. Points
/// that do not strictly dominate the reference in every objective add
/// nothing. Exact for any number of objectives; its cost grows steeply
/// with the number of objectives, which is why the benchmarks stay at six
/// or fewer.
pub fn hypervolume(points: &[Vec<f64>], reference: &[f64]) -> f64 {
    let d = reference.len();
    let inside: Vec<Vec<f64>> = points
        .iter()
        .filter(|p| p.len() == d && p.iter().zip(reference).all(|(x, r)| x < r))
        .cloned()
        .collect();
    if d == 0 || inside.is_empty() {
        return 0.0;
    }
    wfg(nondominated(&inside), reference)
}

/// The hypervolume `p` adds to what `set` dominates up to `reference`, its
/// exclusive contribution: its own box less the part of that box the set
/// already covers, which is the hypervolume of the set limited to the box
/// (each member raised component-wise to `p`). 0 when a member dominates
/// or equals `p`, or when `p` is not inside the reference.
///
/// At most `max_limiting` of the set's non-dominated limited members, the
/// largest boxes, are counted: beyond that the value is an upper bound (the
/// box less the part the largest cover) and the exact cost, which grows
/// steeply with their number, stays bounded.
pub fn contribution(p: &[f64], set: &[Vec<f64>], reference: &[f64], max_limiting: usize) -> f64 {
    let own = clipped_box(p, reference);
    if own <= 0.0 {
        return 0.0;
    }
    let d = p.len();
    // The limited set, flat, with each box's volume. Taken largest box
    // first, a point can never dominate one taken before it (dominating
    // inside the reference means a strictly larger box), so the filter for
    // the non-dominated ones only tests each point against those kept, and
    // the large boxes kept first reject most points at their first test.
    let mut flat: Vec<f64> = Vec::with_capacity(set.len() * d);
    let mut boxes: Vec<(f64, usize)> = Vec::with_capacity(set.len());
    for q in set.iter().filter(|q| q.len() == d) {
        let at = flat.len();
        flat.extend(q.iter().zip(p).map(|(a, b)| a.max(*b)));
        let v = clipped_box(&flat[at..], reference);
        if v > 0.0 {
            boxes.push((v, at));
        } else {
            flat.truncate(at);
        }
    }
    boxes.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut kept: Vec<usize> = vec![];
    for &(_, at) in &boxes {
        let r = &flat[at..at + d];
        let covered = kept
            .iter()
            .any(|&k| flat[k..k + d].iter().zip(r).all(|(a, b)| a <= b));
        if !covered {
            kept.push(at);
        }
    }
    kept.truncate(max_limiting);
    if kept.is_empty() {
        return own;
    }
    let limited: Vec<Vec<f64>> = kept.iter().map(|&k| flat[k..k + d].to_vec()).collect();
    (own - wfg(limited, reference)).max(0.0)
}

/// An upper bound of [`contribution`] in one pass over the set: `p`'s box
/// less the largest single limited box, since the set covers at least
/// that much of it.
pub fn contribution_bound(p: &[f64], set: &[Vec<f64>], reference: &[f64]) -> f64 {
    let own = clipped_box(p, reference);
    if own <= 0.0 {
        return 0.0;
    }
    let covered = set
        .iter()
        .map(|q| {
            // The box of `q` raised component-wise to `p`: the part of
            // `p`'s box that `q`'s covers.
            q.iter()
                .zip(p)
                .zip(reference)
                .map(|((a, b), r)| (r - a.max(*b)).max(0.0))
                .product::<f64>()
        })
        .fold(0.0, f64::max);
    (own - covered).max(0.0)
}

/// The box between a point and the reference, 0 where the point is not
/// below the reference.
fn clipped_box(p: &[f64], reference: &[f64]) -> f64 {
    p.iter()
        .zip(reference)
        .map(|(x, r)| (r - x).max(0.0))
        .product()
}

/// The hypervolume of the box between one point and the reference.
fn box_volume(p: &[f64], reference: &[f64]) -> f64 {
    p.iter().zip(reference).map(|(x, r)| r - x).product()
}

/// WFG on a non-dominated set, all points inside the reference. Sorted by
/// the last objective from worst to best, each point's limit set against
/// the points after it shares its last coordinate, so the exclusive
/// contribution is a slab of the (d-1)-dimensional exclusive contribution:
/// the recursion loses one dimension per level.
fn wfg(mut pts: Vec<Vec<f64>>, reference: &[f64]) -> f64 {
    let d = reference.len();
    match (d, pts.len()) {
        (_, 0) => return 0.0,
        (_, 1) => return box_volume(&pts[0], reference),
        (1, _) => {
            return reference[0] - pts.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min);
        }
        (2, _) => return sweep2(pts, reference),
        _ => {}
    }
    pts.sort_by(|a, b| b[d - 1].total_cmp(&a[d - 1]));
    let sub_ref = &reference[..d - 1];
    let mut total = 0.0;
    for k in 0..pts.len() {
        let p = &pts[k];
        let height = reference[d - 1] - p[d - 1];
        if height <= 0.0 {
            continue;
        }
        let head = &p[..d - 1];
        let limit: Vec<Vec<f64>> = pts[k + 1..]
            .iter()
            .map(|q| {
                head.iter()
                    .zip(&q[..d - 1])
                    .map(|(a, b)| a.max(*b))
                    .collect()
            })
            .collect();
        let excl = box_volume(head, sub_ref) - wfg(nondominated(&limit), sub_ref);
        total += height * excl;
    }
    total
}

/// Two objectives: sort by the first and add the strips.
fn sweep2(mut pts: Vec<Vec<f64>>, reference: &[f64]) -> f64 {
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let mut area = 0.0;
    let mut best_y = reference[1];
    for p in &pts {
        if p[1] < best_y {
            area += (reference[0] - p[0]) * (best_y - p[1]);
            best_y = p[1];
        }
    }
    area
}

/// Scales objectives so that a true front's ideal point is 0 and its nadir
/// point 1 in every objective.
#[derive(Debug, Clone, PartialEq)]
pub struct Normalizer {
    pub ideal: Vec<f64>,
    pub nadir: Vec<f64>,
}

impl Normalizer {
    /// The ideal and nadir of a front (its per-objective minima and maxima).
    pub fn of_front(front: &[Vec<f64>]) -> Option<Self> {
        let d = front.first()?.len();
        let mut ideal = vec![f64::INFINITY; d];
        let mut nadir = vec![f64::NEG_INFINITY; d];
        for p in front {
            for j in 0..d {
                ideal[j] = ideal[j].min(p[j]);
                nadir[j] = nadir[j].max(p[j]);
            }
        }
        Some(Self { ideal, nadir })
    }

    /// One point, scaled; an objective the front does not spread over is
    /// scaled by 1.
    pub fn apply(&self, p: &[f64]) -> Vec<f64> {
        p.iter()
            .enumerate()
            .map(|(j, x)| {
                let span = self.nadir[j] - self.ideal[j];
                (x - self.ideal[j]) / if span > 0.0 { span } else { 1.0 }
            })
            .collect()
    }

    pub fn apply_all(&self, ps: &[Vec<f64>]) -> Vec<Vec<f64>> {
        ps.iter().map(|p| self.apply(p)).collect()
    }
}

/// The inverted generational distance: the mean, over the true front's
/// points, of the Euclidean distance to the nearest found point. Infinite
/// when nothing was found.
pub fn igd(found: &[Vec<f64>], truth: &[Vec<f64>]) -> f64 {
    if truth.is_empty() {
        return 0.0;
    }
    let mut sum = 0.0;
    for t in truth {
        let nearest = found
            .iter()
            .map(|f| f.iter().zip(t).map(|(a, b)| (a - b) * (a - b)).sum::<f64>())
            .fold(f64::INFINITY, f64::min);
        sum += nearest.sqrt();
    }
    sum / truth.len() as f64
}

/// The share of the true front's points that `found` holds exactly.
pub fn recovered_share(found: &[Vec<f64>], truth: &[Vec<f64>]) -> f64 {
    if truth.is_empty() {
        return 1.0;
    }
    let mut keys: Vec<Vec<u64>> = found
        .iter()
        .map(|p| p.iter().map(|x| x.to_bits()).collect())
        .collect();
    keys.sort_unstable();
    let hits = truth
        .iter()
        .filter(|t| {
            let k: Vec<u64> = t.iter().map(|x| x.to_bits()).collect();
            keys.binary_search(&k).is_ok()
        })
        .count();
    hits as f64 / truth.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// The hypervolume by inclusion and exclusion over every subset: the
    /// union of boxes is the alternating sum of the volumes of their
    /// intersections, and boxes anchored at the reference intersect in the
    /// box of their component-wise maximum.
    fn inclusion_exclusion(points: &[Vec<f64>], reference: &[f64]) -> f64 {
        let n = points.len();
        let mut total = 0.0;
        for mask in 1u32..(1 << n) {
            let mut corner = vec![f64::NEG_INFINITY; reference.len()];
            for (i, p) in points.iter().enumerate() {
                if mask & (1 << i) != 0 {
                    for (c, x) in corner.iter_mut().zip(p) {
                        *c = c.max(*x);
                    }
                }
            }
            let v: f64 = corner
                .iter()
                .zip(reference)
                .map(|(c, r)| (r - c).max(0.0))
                .product();
            total += if mask.count_ones() % 2 == 1 { v } else { -v };
        }
        total
    }

    fn random_points(rng: &mut Rng, n: usize, d: usize) -> Vec<Vec<f64>> {
        (0..n)
            .map(|_| (0..d).map(|_| rng.unit()).collect())
            .collect()
    }

    #[test]
    fn two_objective_staircase_has_its_closed_form_area() {
        // Points (i/n, 1 - i/n) for i = 1..n-1 on the line x + y = 1, the
        // reference (1, 1): the staircase's area is (n-1)/(2n) below it.
        let n = 10;
        let pts: Vec<Vec<f64>> = (1..n)
            .map(|i| vec![i as f64 / n as f64, 1.0 - i as f64 / n as f64])
            .collect();
        let hv = hypervolume(&pts, &[1.0, 1.0]);
        // Point i adds a strip 1/n high and 1 - i/n wide: the sum is
        // (n - 1) n / 2 / n^2.
        let expected = (n as f64 - 1.0) / (2.0 * n as f64);
        assert!((hv - expected).abs() < 1e-12, "{hv} {expected}");
    }

    #[test]
    fn three_objective_cases_have_their_closed_forms() {
        // One point: its box.
        let hv = hypervolume(&[vec![0.5, 0.25, 0.0]], &[1.0, 1.0, 1.0]);
        assert!((hv - 0.5 * 0.75).abs() < 1e-15);
        // The three unit-axis corners of a unit cube with the reference at
        // (1, 1, 1): three slabs of volume 1 x 1 x ... overlapping. Points
        // (0,1-a,1-a) etc. with a = 0.5: each box is 1 x 0.5 x 0.5 = 0.25,
        // pairwise intersections 0.5^3 = 0.125, the triple 0.125.
        let pts = vec![
            vec![0.0, 0.5, 0.5],
            vec![0.5, 0.0, 0.5],
            vec![0.5, 0.5, 0.0],
        ];
        let hv = hypervolume(&pts, &[1.0, 1.0, 1.0]);
        assert!(
            (hv - (3.0 * 0.25 - 3.0 * 0.125 + 0.125)).abs() < 1e-15,
            "{hv}"
        );
        // Dominated and out-of-reference points change nothing.
        let mut more = pts.clone();
        more.push(vec![0.6, 0.6, 0.6]);
        more.push(vec![0.0, 0.0, 1.5]);
        assert_eq!(hypervolume(&more, &[1.0, 1.0, 1.0]), hv);
    }

    #[test]
    fn wfg_matches_inclusion_exclusion_on_random_sets_of_two_to_six_objectives() {
        let mut rng = Rng::new(11, 0);
        for d in 2..=6 {
            for n in [1, 2, 5, 9, 13] {
                let pts = random_points(&mut rng, n, d);
                let reference = vec![1.0; d];
                let nd = nondominated(&pts);
                let want = inclusion_exclusion(&nd, &reference);
                let got = hypervolume(&pts, &reference);
                assert!(
                    (got - want).abs() < 1e-12 * want.max(1.0),
                    "d {d} n {n}: {got} against {want}"
                );
            }
        }
    }

    #[test]
    fn wfg_matches_monte_carlo_on_a_large_four_objective_front() {
        // 300 points on the unit sphere's positive orthant (all mutually
        // non-dominated) against 200,000 uniform samples of the unit box:
        // the sampled share has a standard deviation below 0.0012.
        let mut rng = Rng::new(5, 1);
        let pts: Vec<Vec<f64>> = (0..300)
            .map(|_| {
                let v: Vec<f64> = (0..4).map(|_| rng.unit() + 1e-9).collect();
                let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
                v.iter().map(|x| x / norm).collect()
            })
            .collect();
        let reference = vec![1.0; 4];
        let hv = hypervolume(&pts, &reference);
        let samples = 200_000;
        let mut hits = 0u32;
        for _ in 0..samples {
            let s: Vec<f64> = (0..4).map(|_| rng.unit()).collect();
            if pts.iter().any(|p| p.iter().zip(&s).all(|(a, b)| a <= b)) {
                hits += 1;
            }
        }
        let mc = hits as f64 / samples as f64;
        assert!((hv - mc).abs() < 0.004, "wfg {hv} against monte carlo {mc}");
    }

    #[test]
    fn a_contribution_is_the_hypervolume_a_point_adds_and_its_bound_holds() {
        let mut rng = Rng::new(23, 0);
        for d in 2..=6 {
            for n in [0, 1, 4, 12, 40] {
                let set = random_points(&mut rng, n, d);
                let reference = vec![1.1; d];
                for _ in 0..5 {
                    let p: Vec<f64> = (0..d).map(|_| rng.unit()).collect();
                    let mut with = set.clone();
                    with.push(p.clone());
                    let want = hypervolume(&with, &reference) - hypervolume(&set, &reference);
                    let got = contribution(&p, &set, &reference, usize::MAX);
                    assert!(
                        (got - want).abs() < 1e-12,
                        "d {d} n {n}: {got} against {want}"
                    );
                    let bound = contribution_bound(&p, &set, &reference);
                    assert!(
                        bound >= got - 1e-12,
                        "d {d} n {n}: bound {bound} below {got}"
                    );
                    // Capped, it lies between the two; at one member it is
                    // the bound.
                    let capped = contribution(&p, &set, &reference, 3);
                    assert!(capped >= got - 1e-12 && capped <= bound + 1e-12);
                    let one = contribution(&p, &set, &reference, 1);
                    assert!(
                        (one - bound).abs() < 1e-12,
                        "d {d} n {n}: {one} against {bound}"
                    );
                }
            }
        }
        // Closed forms: alone, a point adds its box; beside (0, 1) with the
        // reference (2, 2), the point (1, 0) adds the 1 x 1 square right of
        // it and below the first's box; a dominated or equal point adds
        // nothing, and so does one outside the reference.
        let reference = [2.0, 2.0];
        let all = usize::MAX;
        assert!((contribution(&[0.5, 1.0], &[], &reference, all) - 1.5).abs() < 1e-15);
        let set = [vec![0.0, 1.0]];
        assert!((contribution(&[1.0, 0.0], &set, &reference, all) - 1.0).abs() < 1e-15);
        assert!((contribution_bound(&[1.0, 0.0], &set, &reference) - 1.0).abs() < 1e-15);
        assert_eq!(contribution(&[0.5, 1.5], &set, &reference, all), 0.0);
        assert_eq!(contribution(&[0.0, 1.0], &set, &reference, all), 0.0);
        assert_eq!(contribution(&[3.0, 0.0], &set, &reference, all), 0.0);
    }

    #[test]
    fn igd_and_share_on_a_known_front() {
        let truth = vec![vec![0.0, 1.0], vec![0.5, 0.5], vec![1.0, 0.0]];
        assert_eq!(igd(&truth, &truth), 0.0);
        assert_eq!(recovered_share(&truth, &truth), 1.0);
        // Found: the first point exactly, the others each 0.1 away.
        let found = vec![vec![0.0, 1.0], vec![0.5, 0.6], vec![1.1, 0.0]];
        assert!((igd(&found, &truth) - 0.2 / 3.0).abs() < 1e-12);
        assert!((recovered_share(&found, &truth) - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(igd(&[], &truth), f64::INFINITY);
    }

    #[test]
    fn the_normalizer_maps_the_front_to_the_unit_box() {
        let front = vec![vec![2.0, 30.0], vec![4.0, 10.0]];
        let n = Normalizer::of_front(&front).unwrap();
        assert_eq!(n.apply_all(&front), vec![vec![0.0, 1.0], vec![1.0, 0.0]]);
        assert_eq!(n.apply(&[3.0, 20.0]), vec![0.5, 0.5]);
    }
}
