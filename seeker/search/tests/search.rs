//! The search's promises: proposals are valid, canonical and never
//! repeated; a search replayed from the results of its finished
//! generations proposes what the uninterrupted one does; and on a problem
//! with a known front it finds most of its hypervolume within a small
//! share of the evaluations.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::collections::HashSet;

use seeker_search::indicators::{Normalizer, hypervolume};
use seeker_search::table::{Table, dtlz2_grid};
use seeker_search::{Config, Domain, Evaluated, Search, Strategy};

/// A space shaped like a seeker space: two ordered variables, a two-armed
/// branch whose second arm has a variable of its own (level 0 when the
/// first arm is picked), a categorical variable and an exclusion.
struct Branchy;

impl Domain for Branchy {
    fn level_counts(&self) -> &[u32] {
        &[7, 5, 2, 4, 3]
    }

    fn ordered(&self, j: usize) -> bool {
        j != 4
    }

    fn canonical(&self, x: &[u32]) -> Option<Vec<u32>> {
        let mut c = x.to_vec();
        if c[2] == 0 {
            c[3] = 0;
        }
        // Excluded: the first variable at 6 with the category 2.
        if c[0] == 6 && c[4] == 2 {
            return None;
        }
        Some(c)
    }
}

fn valid(x: &[u32]) -> bool {
    let counts = Branchy.level_counts();
    x.len() == counts.len()
        && x.iter().zip(counts).all(|(l, n)| l < n)
        && !(x[0] == 6 && x[4] == 2)
        && (x[2] == 1 || x[3] == 0)
}

fn evaluate(x: &[u32]) -> Evaluated {
    let a = x[0] as f64 / 6.0;
    let b = x[1] as f64 / 4.0;
    let c = x[3] as f64 / 3.0 + x[4] as f64 * 0.1;
    Evaluated {
        x: x.to_vec(),
        objectives: vec![a + 0.2 * c, 1.0 - a + b * b + 0.1 * x[2] as f64],
        // Infeasible when b and c are both high.
        violation: (b + c - 1.5).max(0.0),
    }
}

fn config(strategy: Strategy, budget: usize, seed: u64) -> Config {
    Config {
        strategy,
        population: 12,
        budget,
        seed,
    }
}

/// Runs a search to its end on `eval`, returning every generation's
/// results in proposal order.
fn run<D: Domain>(
    cfg: Config,
    domain: &D,
    eval: impl Fn(&[u32]) -> Evaluated,
) -> (Vec<Vec<Evaluated>>, Vec<Vec<f64>>) {
    let mut s = Search::new(cfg, domain).unwrap();
    let mut history = vec![];
    loop {
        let p = s.propose();
        if p.is_empty() {
            break;
        }
        let results: Vec<Evaluated> = p.iter().map(|x| eval(x)).collect();
        s.tell(&results).unwrap();
        history.push(results);
    }
    let front = s.front().iter().map(|e| e.objectives.clone()).collect();
    (history, front)
}

#[test]
fn proposals_are_valid_canonical_and_never_repeated() {
    // 7 x 5 x (4 + 1) x 3 = 525 level vectors, less 5 x 5 excluded: 500
    // points. A budget above that ends when the space is used up.
    for strategy in [Strategy::Nsga2, Strategy::Refine] {
        let (history, _) = run(config(strategy, 10_000, 3), &Branchy, evaluate);
        let mut seen = HashSet::new();
        for r in history.iter().flatten() {
            assert!(valid(&r.x), "{:?} is not a point of the space", r.x);
            assert!(seen.insert(r.x.clone()), "{:?} proposed twice", r.x);
        }
        // The random fallback finds nearly every point before giving up.
        assert!(seen.len() >= 450, "{strategy:?}: {} points", seen.len());
        assert!(seen.len() <= 500);
    }
}

#[test]
fn the_budget_is_never_exceeded() {
    let (history, _) = run(config(Strategy::Refine, 50, 1), &Branchy, evaluate);
    let sizes: Vec<usize> = history.iter().map(Vec::len).collect();
    // Four generations of 12 and a last one of 2.
    assert_eq!(sizes, [12, 12, 12, 12, 2]);
}

#[test]
fn a_replayed_search_proposes_what_the_uninterrupted_one_does() {
    for strategy in [Strategy::Nsga2, Strategy::Refine] {
        let cfg = config(strategy, 120, 77);
        let (history, front) = run(cfg.clone(), &Branchy, evaluate);
        assert_eq!(history.len(), 10);
        // Stopped after every generation k, rebuilt from the results of
        // generations < k told in a shuffled order, the search proposes
        // generation k exactly.
        for k in 0..history.len() {
            let told: Vec<Vec<Evaluated>> = history[..k]
                .iter()
                .map(|g| g.iter().rev().cloned().collect())
                .collect();
            let mut s = Search::replay(cfg.clone(), &Branchy, &told).unwrap();
            let next: Vec<Vec<u32>> = history[k].iter().map(|r| r.x.clone()).collect();
            assert_eq!(s.propose(), next, "{strategy:?}, generation {k}");
        }
        let (_, again) = run(cfg.clone(), &Branchy, evaluate);
        assert_eq!(again, front);
        // Another seed searches differently.
        let (other, _) = run(config(strategy, 120, 78), &Branchy, evaluate);
        assert_ne!(other[0], history[0]);
    }
}

#[test]
fn results_that_do_not_match_the_proposals_are_refused() {
    let mut s = Search::new(config(Strategy::Nsga2, 100, 1), &Branchy).unwrap();
    assert!(s.tell(&[]).is_err(), "nothing proposed yet");
    let p = s.propose();
    let mut results: Vec<Evaluated> = p.iter().map(|x| evaluate(x)).collect();
    assert_eq!(
        s.tell(&results[1..]).unwrap_err().to_string(),
        "11 results were told for a generation of 12 proposals"
    );
    results[0].x = vec![9, 9, 9, 9, 9];
    assert_eq!(
        s.tell(&results).unwrap_err().to_string(),
        "a result was told for a point this generation did not propose"
    );
    // Proposing again before telling gives the same generation.
    assert_eq!(s.propose(), p);
    assert!(Search::new(config(Strategy::Nsga2, 0, 1), &Branchy).is_err());
}

#[test]
fn failed_evaluations_count_as_infeasible_and_stay_off_the_front() {
    let eval = |x: &[u32]| {
        let mut e = evaluate(x);
        if x[0] == 0 {
            e.objectives[0] = f64::NAN;
        }
        e
    };
    let (history, _) = run(config(Strategy::Refine, 200, 5), &Branchy, eval);
    let mut s = Search::replay(config(Strategy::Refine, 200, 5), &Branchy, &history).unwrap();
    assert!(s.propose().is_empty());
    assert!(s.front().iter().all(|e| e.x[0] != 0));
    assert!(!s.front().is_empty());
}

/// The share of the exhaustive front's hypervolume a search found, in the
/// front's normalised objectives with the reference at 1.1.
fn hv_ratio(table: &Table, found: &[Vec<f64>]) -> f64 {
    let truth = table.true_front();
    let norm = Normalizer::of_front(&truth).unwrap();
    let reference = vec![1.1; truth[0].len()];
    hypervolume(&norm.apply_all(found), &reference)
        / hypervolume(&norm.apply_all(&truth), &reference)
}

#[test]
fn refine_finds_most_of_a_known_front_with_five_percent_of_the_evaluations() {
    let table = dtlz2_grid();
    let budget = table.rows.len() / 20;
    let lookup = |x: &[u32]| table.lookup(x).unwrap().clone();
    let (history, front) = run(
        Config {
            strategy: Strategy::Refine,
            population: 100,
            budget,
            seed: 1,
        },
        &table,
        lookup,
    );
    assert_eq!(history.iter().map(Vec::len).sum::<usize>(), budget);
    let ratio = hv_ratio(&table, &front);
    assert!(ratio > 0.99, "refine found {ratio} of the hypervolume");
}
