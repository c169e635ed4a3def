//! The filter against a brute-force O(n²) oracle: random sets of several families (uniform,
//! correlated, on a simplex, with duplicates, with ties) in 2 to 8 criteria (and 11, the
//! general code path), mixed senses, with and without ε; the incremental archive in several
//! insertion orders and the batch path must keep exactly the oracle's survivors. Property
//! tests check the defining invariants.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use proptest::prelude::*;
use seeker_filter::{Archive, Criteria, Criterion, Filter, Offer, Sense, pareto_front};

/// splitmix64, so every failing case is reproducible from its seed.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// The oracle's dominance, written from the definition in minimization form:
/// a dominates b when a[i] <= b[i] - eps[i] for all i and < for one.
fn dominates(criteria: &Criteria, a: &[f64], b: &[f64]) -> bool {
    let mut strict = false;
    for ((c, &x), &y) in criteria.iter().zip(a).zip(b) {
        let (x, y) = match c.sense {
            Sense::Minimize => (x, y),
            Sense::Maximize => (-x, -y),
        };
        let y = y - c.tolerance;
        if x > y {
            return false;
        }
        strict |= x < y;
    }
    strict
}

fn oracle(criteria: &Criteria, pts: &[Vec<f64>]) -> Vec<u64> {
    (0..pts.len())
        .filter(|&i| !pts.iter().any(|p| dominates(criteria, p, &pts[i])))
        .map(|i| i as u64)
        .collect()
}

fn family(rng: &mut Rng, kind: usize, n: usize, k: usize) -> Vec<Vec<f64>> {
    let mut pts: Vec<Vec<f64>> = Vec::with_capacity(n);
    for _ in 0..n {
        let p: Vec<f64> = match kind {
            // Uniform in the unit cube.
            0 => (0..k).map(|_| rng.unit()).collect(),
            // Correlated: a common level plus small noise, so most points are dominated.
            1 => {
                let base = rng.unit();
                (0..k).map(|_| base + 0.1 * rng.unit()).collect()
            }
            // Exactly on a simplex (anti-correlated): almost every point survives.
            2 => {
                let e: Vec<f64> = (0..k).map(|_| -(1.0 - rng.unit()).ln()).collect();
                let s: f64 = e.iter().sum();
                e.iter().map(|x| x / s).collect()
            }
            // Ties: values on a coarse grid, so equal coordinates and equal vectors abound.
            3 => (0..k).map(|_| rng.below(4) as f64).collect(),
            // Duplicates: copies of earlier points mixed with fresh simplex points.
            _ => {
                if !pts.is_empty() && rng.below(2) == 0 {
                    pts[rng.below(pts.len())].clone()
                } else {
                    let e: Vec<f64> = (0..k).map(|_| 0.5 + rng.unit()).collect();
                    let s: f64 = e.iter().sum();
                    e.iter().map(|x| x / s).collect()
                }
            }
        };
        pts.push(p);
    }
    pts
}

fn random_criteria(rng: &mut Rng, k: usize, eps: bool) -> Criteria {
    Criteria::new(
        (0..k)
            .map(|i| {
                let c = if rng.below(2) == 0 {
                    Criterion::minimize(format!("c{i}"))
                } else {
                    Criterion::maximize(format!("c{i}"))
                };
                if eps {
                    c.with_tolerance(0.05 * rng.unit())
                } else {
                    c
                }
            })
            .collect(),
    )
    .unwrap()
}

fn archive_ids(criteria: &Criteria, pts: &[Vec<f64>], order: &[usize]) -> Vec<u64> {
    let mut a = Archive::new(criteria.clone());
    for &i in order {
        let r = a.insert(i as u64, &pts[i]).unwrap();
        assert!(r.accepted || r.evicted.is_empty());
    }
    a.ids()
}

fn batch_ids(criteria: &Criteria, pts: &[Vec<f64>]) -> Vec<u64> {
    let ids: Vec<u64> = (0..pts.len() as u64).collect();
    let flat: Vec<f64> = pts.iter().flatten().copied().collect();
    pareto_front(criteria, &ids, &flat)
        .unwrap()
        .into_iter()
        .map(|i| i as u64)
        .collect()
}

fn check_against_oracle(eps: bool) {
    let mut rng = Rng(if eps { 99 } else { 7 });
    // 2 to 8 criteria run the loops specialized at compile time; 11 runs the general ones.
    for k in (2..=8).chain([11]) {
        for kind in 0..5 {
            for &n in &[1usize, 30, 600] {
                let criteria = random_criteria(&mut rng, k, eps);
                let pts = family(&mut rng, kind, n, k);
                let want = oracle(&criteria, &pts);
                let forward: Vec<usize> = (0..n).collect();
                let reverse: Vec<usize> = (0..n).rev().collect();
                let mut shuffled = forward.clone();
                for i in (1..n).rev() {
                    shuffled.swap(i, rng.below(i + 1));
                }
                // Sorted by the first criterion, the order that unbalances naive trees.
                let mut sorted = forward.clone();
                sorted.sort_by(|&a, &b| pts[a][0].total_cmp(&pts[b][0]));
                for order in [&forward, &reverse, &shuffled, &sorted] {
                    assert_eq!(
                        archive_ids(&criteria, &pts, order),
                        want,
                        "k={k} family={kind} n={n} eps={eps}"
                    );
                }
                assert_eq!(
                    batch_ids(&criteria, &pts),
                    want,
                    "batch k={k} family={kind}"
                );
            }
        }
    }
}

#[test]
fn incremental_and_batch_match_the_oracle_exactly() {
    check_against_oracle(false);
}

#[test]
fn epsilon_dominance_matches_the_oracle_exactly() {
    check_against_oracle(true);
}

#[test]
fn a_large_front_with_many_evictions_matches_the_oracle() {
    // 3000 points of a simplex are all non-dominated; then 3000 points below them evict
    // every one (each lower point x/2 dominates x), which exercises the tree's removal and
    // rebuild paths on a front of thousands.
    let mut rng = Rng(3);
    let criteria = random_criteria(&mut rng, 4, false);
    let criteria = Criteria::new(
        criteria
            .iter()
            .map(|c| Criterion::minimize(c.name.clone()))
            .collect(),
    )
    .unwrap();
    let mut pts = family(&mut rng, 2, 3000, 4);
    let lower: Vec<Vec<f64>> = pts
        .iter()
        .map(|p| p.iter().map(|x| x * 0.5).collect())
        .collect();
    pts.extend(lower);
    let want = oracle(&criteria, &pts);
    assert_eq!(want, (3000..6000).collect::<Vec<u64>>());
    let order: Vec<usize> = (0..pts.len()).collect();
    assert_eq!(archive_ids(&criteria, &pts, &order), want);
    assert_eq!(batch_ids(&criteria, &pts), want);
}

fn point_strategy() -> impl Strategy<Value = (Vec<bool>, Vec<Vec<f64>>, Vec<bool>)> {
    (2usize..=5).prop_flat_map(|k| {
        (
            prop::collection::vec(any::<bool>(), k),
            // Small integers make ties and duplicates frequent.
            prop::collection::vec(
                prop::collection::vec((0u8..6).prop_map(f64::from), k),
                0..80,
            ),
            prop::collection::vec(any::<bool>(), 80),
        )
    })
}

proptest! {
    #[test]
    fn survivors_are_mutually_non_dominated_and_cover_the_discarded(
        (senses, pts, feasible) in point_strategy()
    ) {
        let k = senses.len();
        let criteria = Criteria::new(
            senses.iter().enumerate().map(|(i, &max)| if max {
                Criterion::maximize(format!("c{i}"))
            } else {
                Criterion::minimize(format!("c{i}"))
            }).collect(),
        ).unwrap();
        let names: Vec<String> = criteria.iter().map(|c| c.name.clone()).collect();
        let mut filter = Filter::new(criteria.clone(), vec!["ok==1".parse().unwrap()]);
        let mut failed = vec![false; pts.len()];
        for (i, p) in pts.iter().enumerate() {
            let mut m: Vec<(&str, f64)> = names.iter().map(String::as_str).zip(p.iter().copied()).collect();
            m.push(("ok", if feasible[i] { 1.0 } else { 0.0 }));
            match filter.offer(i as u64, m.as_slice()).unwrap() {
                Offer::Rejected(_) => failed[i] = true,
                Offer::Inserted(r) => {
                    // An evicted point was a survivor, and the newcomer dominates it.
                    for e in r.evicted {
                        prop_assert!(dominates(&criteria, p, &pts[e as usize]));
                    }
                }
            }
        }
        let survivors = filter.archive().ids();
        for &a in &survivors {
            prop_assert!(!failed[a as usize]);
            for &b in &survivors {
                prop_assert!(!dominates(&criteria, &pts[a as usize], &pts[b as usize]));
            }
        }
        for i in 0..pts.len() {
            if !survivors.contains(&(i as u64)) {
                prop_assert!(
                    failed[i] || survivors.iter().any(|&s| dominates(&criteria, &pts[s as usize], &pts[i])),
                    "point {} discarded without reason", i
                );
            }
        }
        prop_assert_eq!(filter.rejected() as usize, failed.iter().filter(|f| **f).count());
        prop_assert_eq!(filter.archive().len(), survivors.len());
        let _ = k;
    }

    #[test]
    fn batch_equals_incremental(pts in prop::collection::vec(prop::collection::vec(-3i8..3, 3), 0..120)) {
        let criteria = Criteria::parse_list("a:min,b:max,c:min").unwrap();
        let pts: Vec<Vec<f64>> = pts.iter().map(|p| p.iter().map(|&x| f64::from(x)).collect()).collect();
        let order: Vec<usize> = (0..pts.len()).collect();
        prop_assert_eq!(archive_ids(&criteria, &pts, &order), batch_ids(&criteria, &pts));
    }
}
