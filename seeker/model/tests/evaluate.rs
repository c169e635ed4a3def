//! A candidate evaluated as a worker does gives the same metrics as
//! `seeker simulate` of the same design, named `test.metric`.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::path::PathBuf;

use seeker_model::design::PowertrainKind;
use seeker_model::design::Value;
use seeker_model::evaluate::Evaluator;
use seeker_model::simulate::{SimulateConfig, TestSpec, simulate};
use seeker_model::space::Space;
use sim_core::spec::ControllerKind;

fn root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

fn space() -> Space {
    let cycle = root().join("data/cycles/cbdtruck.csv");
    let text = format!(
        r#"
vehicle = "{vehicle}"
powertrain = "series"

[variables]
axle_ratio = [9.8, 10.6]
motor_peak_torque_nm = [748, 941]

[[tests]]
name = "grade60"
kind = "accel"
grade_pct = 60

[[tests]]
name = "cbd"
kind = "cycle"
cycle = "{cycle}"

[objectives]
criteria = ["cbd.fuel_gal:min", "grade60.top_speed_mph:max"]
constraints = ["grade60.can_move == 1"]
"#,
        vehicle = root().join("examples/fmtv.toml").display(),
        cycle = cycle.display()
    );
    Space::parse(&root().join("space.toml"), &text).expect("the space parses")
}

#[test]
fn evaluation_matches_simulate_for_the_same_design() {
    let space = space();
    let eval = Evaluator::new(&space).unwrap();
    let candidate = space.candidate(3).unwrap();
    let metrics = eval.evaluate(&candidate.design).unwrap();
    let design: Vec<(String, Value)> = candidate
        .design
        .iter()
        .map(|(n, v)| (n.to_string(), v.clone()))
        .collect();
    assert_eq!(design[0], ("axle_ratio".to_string(), Value::Number(10.6)));

    let by_hand = simulate(&SimulateConfig {
        vehicle: root().join("examples/fmtv.toml"),
        powertrain: PowertrainKind::Series,
        test: TestSpec::Cycle(root().join("data/cycles/cbdtruck.csv")),
        terrain: "hard_road".into(),
        design: design.clone(),
        inflation_pressure_pa: None,
        controller: ControllerKind::Ecms,
        optimal: None,
        trace: None,
        json: true,
    })
    .unwrap();
    for m in &by_hand.metrics {
        let key = format!("cbd.{}", m.name);
        assert_eq!(metrics.get(&key), Some(&m.value), "{key}");
    }
    assert_eq!(metrics.get("grade60.can_move"), Some(&1.0));
    assert!(
        metrics
            .keys()
            .all(|k| k.starts_with("cbd.") || k.starts_with("grade60."))
    );
}

#[test]
fn an_invalid_design_value_is_an_error_not_a_panic() {
    let eval = Evaluator::new(&space()).unwrap();
    let err = eval
        .evaluate(&[("motor_peak_torque_nm", Value::Number(-5.0))])
        .unwrap_err();
    assert!(err.contains("motor_peak_torque_nm"), "{err}");
}

#[test]
fn the_example_space_builds_its_mission_cycles_and_evaluates() {
    let space = Space::load(&root().join("examples/fmtv-space.toml")).unwrap();
    // 5 axle ratios x 3 motors x 3 strings x 3 engines x (2 + 1) storages.
    assert_eq!(space.size(), 405);
    let eval = Evaluator::new(&space).unwrap();
    let c = space.candidate(0).unwrap();
    let m = eval.evaluate(&c.design).unwrap();
    for criterion in &space.criteria {
        assert!(
            m.get(&criterion.metric).is_some_and(|v| v.is_finite()),
            "{} missing from {m:?}",
            criterion.metric
        );
    }
    // Both mission cycles last what the space asks.
    assert_eq!(m["on_road.duration_s"], 1800.0);
    assert_eq!(m["off_road.duration_s"], 1800.0);
}

/// Every metric of `a` equals `b`'s bit for bit (`==` would let 0.0 and
/// -0.0 pass and fail on NaN).
fn assert_bitwise_equal(
    a: &std::collections::BTreeMap<String, f64>,
    b: &std::collections::BTreeMap<String, f64>,
    what: &str,
) {
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "{what}"
    );
    for (k, v) in a {
        assert_eq!(
            v.to_bits(),
            b[k].to_bits(),
            "{what}: {k}: {v} against {}",
            b[k]
        );
    }
}

/// Designs that share an engine and generator share one genset line; what
/// each gets must be exactly what a fresh evaluator, building everything
/// for that design alone, computes. The off-road acceleration test runs
/// the saturated steps' search on slipping ground, from the memory of the
/// steps before: a design evaluated after others must get what it gets
/// alone there too.
#[test]
fn shared_genset_lines_give_what_each_design_computes_alone() {
    let cycle = root().join("data/cycles/cbdtruck.csv");
    let text = format!(
        r#"
vehicle = "{vehicle}"
powertrain = "series"

[variables]
axle_ratio = [9.4, 10.2]
storage_type = ["ultracapacitor", "nimh"]

[[coupled]]
engine_hp = [305, 355]
generator_kw = [265, 305]

[[tests]]
name = "grade60"
kind = "accel"
grade_pct = 60

[[tests]]
name = "cbd"
kind = "cycle"
cycle = "{cycle}"

[[tests]]
name = "offroad_accel"
kind = "accel"
terrain = "level_cross_country"
inflation_kpa = 100

[objectives]
criteria = ["cbd.fuel_gal:min", "grade60.top_speed_mph:max"]
"#,
        vehicle = root().join("examples/fmtv.toml").display(),
        cycle = cycle.display()
    );
    let space = Space::parse(&root().join("space.toml"), &text).expect("the space parses");
    assert_eq!(space.size(), 8);
    let shared = Evaluator::new(&space).unwrap();
    let together: Vec<_> = space
        .candidates()
        .map(|c| shared.evaluate(&c.design).unwrap())
        .collect();
    // Two engine and generator pairs: two lines for eight designs.
    assert_eq!(shared.genset_lines_built(), 2);
    for (c, got) in space.candidates().zip(&together) {
        let alone = Evaluator::new(&space).unwrap().evaluate(&c.design).unwrap();
        assert_bitwise_equal(got, &alone, &format!("candidate {}", c.index));
        // Profiling counts calls and changes nothing.
        let profiled = shared.profile(&c.design, false).unwrap();
        assert_bitwise_equal(&profiled.metrics, &alone, "profile");
        // The former way of running the tests (every feasibility check a
        // full step, acceleration runs solved to their end) gives the same.
        let baseline = shared.profile(&c.design, true).unwrap();
        assert_bitwise_equal(&baseline.metrics, &alone, "baseline");
        assert_eq!(baseline.tests[0].solved_steps, baseline.tests[0].time_steps);
        assert_eq!(baseline.tests[0].feasibility_calls, 0);
        assert_eq!(profiled.tests.len(), 3);
        // The cycle's steps are its intervals; each runs the step solver
        // at least once.
        let cbd = &profiled.tests[1];
        assert_eq!(cbd.time_steps as f64, alone["cbd.duration_s"]);
        assert!(cbd.step_calls >= cbd.time_steps, "{cbd:?}");
        // Every step of the timed run off-road is saturated; a good first
        // guess keeps its search to a few solves and checks a step.
        let offroad = &profiled.tests[2];
        assert!(
            offroad.step_calls + offroad.feasibility_calls <= 8 * offroad.solved_steps,
            "{offroad:?}"
        );
        assert!(alone["offroad_accel.distance_10s_m"] > 0.0);
    }
}

/// The conventional truck too: its acceleration test through the evaluator
/// (which wraps the powertrain in its own, for a shared top-speed scan)
/// gives what `seeker simulate` gives, for every design of a small space.
#[test]
fn a_conventional_acceleration_test_through_the_evaluator_matches_simulate() {
    let text = format!(
        r#"
vehicle = "{vehicle}"
powertrain = "conventional"

[variables]
engine_hp = [305, 355]

[[tests]]
name = "accel"
kind = "accel"

[objectives]
criteria = ["accel.time_0_30mph_s:min", "accel.top_speed_mph:max"]
"#,
        vehicle = root().join("examples/fmtv.toml").display(),
    );
    let space = Space::parse(&root().join("space.toml"), &text).expect("the space parses");
    assert_eq!(space.size(), 2);
    let eval = Evaluator::new(&space).unwrap();
    for i in 0..space.size() {
        let candidate = space.candidate(i).unwrap();
        let metrics = eval.evaluate(&candidate.design).unwrap();
        let design: Vec<(String, Value)> = candidate
            .design
            .iter()
            .map(|(n, v)| (n.to_string(), v.clone()))
            .collect();
        let by_hand = simulate(&SimulateConfig {
            vehicle: root().join("examples/fmtv.toml"),
            powertrain: PowertrainKind::Conventional,
            test: TestSpec::Accel { grade_pct: 0.0 },
            terrain: "hard_road".into(),
            design,
            inflation_pressure_pa: None,
            controller: ControllerKind::Ecms,
            optimal: None,
            trace: None,
            json: true,
        })
        .unwrap();
        assert!(!by_hand.metrics.is_empty());
        for m in &by_hand.metrics {
            let key = format!("accel.{}", m.name);
            assert_eq!(metrics.get(&key), Some(&m.value), "candidate {i}: {key}");
        }
    }
}

#[test]
fn the_study_scale_space_has_its_103320_candidates() {
    let space = Space::load(&root().join("examples/fmtv-study-100k.toml")).unwrap();
    // 41 axle ratios x 8 motors x 3 strings x 3 string lengths x 7 engines
    // x (4 + 1) storages.
    assert_eq!(space.size(), 103_320);
    // The axle ratios run from 9.0 to 10.6 with the last one included.
    let axles: Vec<f64> = space
        .candidates()
        .filter_map(|c| {
            c.design
                .iter()
                .find(|(k, _)| *k == "axle_ratio")
                .and_then(|(_, v)| match v {
                    Value::Number(a) => Some(*a),
                    _ => None,
                })
        })
        .collect();
    assert_eq!(axles.len(), 103_320);
    let (lo, hi) = axles
        .iter()
        .fold((f64::MAX, f64::MIN), |(lo, hi), a| (lo.min(*a), hi.max(*a)));
    assert!(
        (lo - 9.0).abs() < 1e-9 && (hi - 10.6).abs() < 1e-9,
        "{lo} {hi}"
    );
}

/// `simulate --inflation-kpa` (issue #26): the pressure a `seeker cycle`
/// was built with. The file's own pressure changes nothing; a lower one
/// cross-country sinks the tires less, so the truck goes further in the
/// first 10 s (measured 2026-12-25: 41.1 m at 170 kPa, 21.3 m at 414 kPa).
#[test]
fn simulate_takes_the_tire_pressure_a_cycle_was_built_with() {
    let accel_off_road = |inflation_pressure_pa| {
        let report = simulate(&SimulateConfig {
            vehicle: root().join("examples/fmtv.toml"),
            powertrain: PowertrainKind::Conventional,
            test: TestSpec::Accel { grade_pct: 0.0 },
            terrain: "level_cross_country".into(),
            design: vec![],
            inflation_pressure_pa,
            controller: ControllerKind::Ecms,
            optimal: None,
            trace: None,
            json: true,
        })
        .unwrap();
        report
            .metrics
            .iter()
            .find(|m| m.name == "distance_10s_m")
            .map(|m| m.value)
            .unwrap()
    };
    let file = accel_off_road(None);
    assert_eq!(accel_off_road(Some(414_000.0)), file);
    let soft = accel_off_road(Some(170_000.0));
    assert!(
        soft > 1.5 * file,
        "{soft} m at 170 kPa, {file} m at 414 kPa"
    );
}
