//! A missed trace is never a saving (issue #26): a hybrid whose traction
//! motor is too small to follow the trace drives less and so burns less per
//! cycle, which on fuel per cycle put it on the front. On the example
//! spaces' criterion (charge-corrected fuel per distance driven) behind
//! their trace-following constraint it cannot reach the front.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test fails"
)]

use std::collections::BTreeMap;
use std::path::PathBuf;

use seeker_filter::{Criteria, Criterion, Filter};
use seeker_model::evaluate::Evaluator;
use seeker_model::space::Space;

fn root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

/// A fifth of the example's 748 N m: the truck cannot hold UDDS-HDV's
/// accelerations and falls behind.
const TINY_MOTOR_NM: f64 = 150.0;

/// Two designs on UDDS-HDV, named `on_road` so that the example space's
/// own constraints on its `on_road` mission apply to it unchanged.
fn space() -> Space {
    let text = format!(
        r#"
vehicle = "{vehicle}"
powertrain = "series"

[variables]
motor_peak_torque_nm = [{TINY_MOTOR_NM}, 748]

[[tests]]
name = "on_road"
kind = "cycle"
cycle = "{cycle}"

[objectives]
criteria = ["on_road.equivalent_fuel_gal_per_100mi:min", "on_road.powertrain_mass_increase_kg:min"]
"#,
        vehicle = root().join("examples/fmtv.toml").display(),
        cycle = root().join("data/cycles/uddshdv.csv").display(),
    );
    Space::parse(&root().join("space.toml"), &text).expect("the space parses")
}

/// Candidates on the front of `criteria` (all minimized) behind
/// `constraints`, by index into `results`.
fn front(
    results: &[BTreeMap<String, f64>],
    criteria: &[&str],
    constraints: &[seeker_filter::Constraint],
) -> Vec<u64> {
    let criteria = Criteria::new(criteria.iter().map(|c| Criterion::minimize(*c)).collect())
        .expect("criteria");
    let mut filter = Filter::new(criteria, constraints.to_vec());
    for (id, m) in results.iter().enumerate() {
        filter.offer(id as u64, m).expect("finite metrics");
    }
    let mut ids = filter.archive().ids();
    ids.sort_unstable();
    ids
}

#[test]
fn a_design_that_stalls_cannot_reach_the_front_on_fuel() {
    let space = space();
    let eval = Evaluator::new(&space).unwrap();
    let results: Vec<_> = (0..space.size())
        .map(|i| eval.evaluate(&space.candidate(i).unwrap().design).unwrap())
        .collect();
    let (tiny, stock) = (&results[0], &results[1]);
    for (what, m) in [("tiny motor", tiny), ("stock motor", stock)] {
        println!(
            "{what}: distance error {:.2} %, {:.4} gal charge-corrected, {:.3} gal/100 mi",
            m["on_road.distance_error_pct"],
            m["on_road.equivalent_fuel_gal"],
            m["on_road.equivalent_fuel_gal_per_100mi"],
        );
    }
    // The tiny motor misses the trace, the example's does not.
    assert!(tiny["on_road.distance_error_pct"] > 5.0, "{tiny:?}");
    assert!(stock["on_road.distance_error_pct"] < 1.0, "{stock:?}");
    // Per cycle, the design that drove less looks better: the old
    // criterion alone puts it, and only it, on the front.
    assert!(tiny["on_road.equivalent_fuel_gal"] < stock["on_road.equivalent_fuel_gal"]);
    assert_eq!(front(&results, &["on_road.equivalent_fuel_gal"], &[]), [0]);

    // Per mile the shortfall is charged at the trip's own rate, which takes
    // most of the flattery away; not all of it, since a truck that drives
    // slower also loses less to drag and brakes per mile (on UDDS-HDV the
    // tiny motor's 28 % advantage per cycle is 9 % per mile). The constraint
    // on following the trace is what closes the rest.
    let advantage = |metric: &str| 1.0 - tiny[metric] / stock[metric];
    let per_cycle = advantage("on_road.equivalent_fuel_gal");
    let per_mile = advantage("on_road.equivalent_fuel_gal_per_100mi");
    assert!(per_mile < 0.5 * per_cycle, "{per_mile} against {per_cycle}");

    // The example spaces' constraint on following the trace, as the
    // example space itself states it.
    let example = Space::load(&root().join("examples/fmtv-space.toml")).unwrap();
    let trace: Vec<_> = example
        .constraints
        .iter()
        .filter(|c| c.metric.ends_with(".distance_error_pct"))
        .cloned()
        .collect();
    assert_eq!(trace.len(), 2, "{:?}", example.constraints);
    let on_road: Vec<_> = trace
        .iter()
        .filter(|c| c.metric.starts_with("on_road."))
        .cloned()
        .collect();
    assert!(!on_road.is_empty());
    // On the example's criterion behind the example's constraint, the
    // stalled design is not on the front, on fuel alone or beside mass
    // (where its lighter motor would otherwise earn it a place).
    assert_eq!(
        front(
            &results,
            &["on_road.equivalent_fuel_gal_per_100mi"],
            &on_road
        ),
        [1]
    );
    assert_eq!(
        front(
            &results,
            &[
                "on_road.equivalent_fuel_gal_per_100mi",
                "on_road.powertrain_mass_increase_kg"
            ],
            &on_road
        ),
        [1]
    );
    // Every example space carries the criterion and the constraint.
    for name in ["fmtv-space.toml", "fmtv-study-100k.toml"] {
        let s = Space::load(&root().join("examples").join(name)).unwrap();
        for test in ["on_road", "off_road"] {
            assert!(
                s.criteria
                    .iter()
                    .any(|c| c.metric == format!("{test}.equivalent_fuel_gal_per_100mi")),
                "{name}: {:?}",
                s.criteria
            );
            assert!(
                !s.criteria
                    .iter()
                    .any(|c| c.metric == format!("{test}.equivalent_fuel_gal")),
                "{name} still judges fuel per mission"
            );
            assert!(
                s.constraints
                    .iter()
                    .any(|c| c.metric == format!("{test}.distance_error_pct")),
                "{name}: {:?}",
                s.constraints
            );
        }
    }
}
