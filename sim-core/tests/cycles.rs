//! Attainable limits and generated cycles on the FMTV example truck: the
//! limits against their definitions and hand arithmetic, and every generated
//! cycle against the limits, the mission shares and its target.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod common;

use std::collections::HashMap;

use common::{Trucks, fmtv_at, shared_micro_trips};
use sim_core::accel::{AccelTest, accelerate};
use sim_core::attainable::{Attainable, COMFORT_DECEL_MPS2};
use sim_core::drive::drive;
use sim_core::mission::{BuildError, BuiltCycle, CycleKind, MissionProfile, Target, build_cycle};
use sim_core::powertrain::Powertrain;
use sim_core::spec::ControllerKind;
use sim_core::terrain::terrain_by_name;
use sim_core::vehicle::{GRAVITY_MPS2, Vehicle};

/// The mud-sand-snow setting of the FMTV's central tire inflation, about
/// 15 psi: the truck moves on every Table 1 terrain.
const SOFT_PA: f64 = 100_000.0;
/// The highway setting of examples/fmtv.toml, about 60 psi.
const HIGHWAY_PA: f64 = 414_000.0;

#[test]
fn pavement_traction_is_exactly_mu_w_and_the_limit_the_lower_of_two() {
    let trucks = Trucks::new(fmtv_at(HIGHWAY_PA));
    let pt = trucks.conventional();
    let road = terrain_by_name("hard_road").unwrap();
    let att = Attainable::new(&trucks.vehicle, &pt, &road, 0.0);
    // All six wheels driven: μ W × 6/6 = 0.8 × m g.
    let w = att.mass_kg() * GRAVITY_MPS2;
    assert_eq!(att.traction_limited_force_n(), 0.8 * w);
    for v in [0.0, 2.0, 5.0, 10.0, 20.0, 25.0] {
        let power = pt.sustained_wheel_force_n(v);
        assert_eq!(att.max_force_n(v), (0.8 * w).min(power));
    }
    // From rest the truck is traction-limited (first gear through the
    // converter gives far more than 0.8 W): a = (0.8 − 0.0238) m g / m_eq.
    assert!(pt.sustained_wheel_force_n(0.0) > 0.8 * w);
    let a0 = (0.8 - 0.0238) * w / att.equivalent_mass_kg();
    assert!((att.max_accel_mps2(0.0) - a0).abs() < 1e-9);
    // The stock truck weighs curb plus payload, 11 280 + 4536 = 15 816 kg;
    // its wheels add 200 / 0.59² = 574.55 kg of equivalent mass, so
    // a = 0.7762 × 9.80665 × 15 816 / 16 390.55 = 7.345 m/s².
    assert!((att.mass_kg() - 15_816.0).abs() < 1e-9);
    assert!(
        (att.max_accel_mps2(0.0) - 7.345).abs() < 0.001,
        "{}",
        att.max_accel_mps2(0.0)
    );
    // On a 6x4 only two thirds of the weight drives.
    let mut spec = fmtv_at(HIGHWAY_PA);
    spec.vehicle.tires.driven = 4;
    let t4 = Trucks::new(spec);
    let pt4 = t4.conventional();
    let att4 = Attainable::new(&t4.vehicle, &pt4, &road, 0.0);
    assert_eq!(att4.traction_limited_force_n(), 0.8 * w * 4.0 / 6.0);
}

#[test]
fn per_gear_forces_follow_the_papers_formula() {
    let trucks = Trucks::new(fmtv_at(HIGHWAY_PA));
    let pt = trucks.conventional();
    let road = terrain_by_name("hard_road").unwrap();
    let att = Attainable::new(&trucks.vehicle, &pt, &road, 0.0);
    // At rest only first gear works, through the converter at its stall
    // ratio: the engine runs up to where the converter absorbs all it can
    // give, (T_max(ω) − P_acc/ω) = (ω/K)² with K = 5.612 rad/s per √(N·m)
    // (examples/fmtv.toml), and the wheels get 2.2 times that torque ×
    // 6.93 × 7.8 × 0.95 × 0.93 / 0.59.
    let e = pt.engine();
    let surplus = |w: f64| e.max_torque_nm(w) - 8000.0 / w - (w / 5.612).powi(2);
    let (mut lo, mut hi) = (e.idle_speed_radps(), e.max_speed_radps());
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if surplus(mid) > 0.0 {
            lo = mid
        } else {
            hi = mid
        }
    }
    // The engine stalls the converter near 1800 rpm, the sizing of K.
    assert!(
        (lo * 30.0 / std::f64::consts::PI - 1800.0).abs() < 60.0,
        "{lo} rad/s"
    );
    let f1 = (lo / 5.612).powi(2) * 2.2 * 6.93 * 7.8 * 0.95 * 0.93 / 0.59;
    let gears = att.gear_forces_n(0.0);
    assert_eq!(gears.len(), 7);
    assert!((gears[0].unwrap() - f1).abs() < 1e-6 * f1);
    assert!(gears[1..].iter().all(Option::is_none));
    // At every speed the power limit is the best gear.
    for v in [1.0, 4.0, 8.0, 12.0, 18.0, 24.0] {
        let best = att
            .gear_forces_n(v)
            .into_iter()
            .flatten()
            .fold(0.0, f64::max);
        assert_eq!(best, att.power_limited_force_n(v));
        // 7th gear at 24 m/s: ω_e = 24/0.59 × 0.783 × 7.8 = 248.4 rad/s,
        // below the 2600 rpm (272.3 rad/s) governor, so it is available.
    }
    assert!(att.gear_forces_n(24.0)[6].is_some());
    // The hybrid: per motor gear, the best of which is its sustained force.
    let hybrid = trucks.series(ControllerKind::Ecms);
    let att = Attainable::new(&trucks.vehicle, &hybrid, &road, 0.0);
    for v in [0.5, 5.0, 15.0, 25.0] {
        let g = att.gear_forces_n(v);
        assert_eq!(g.len(), 2);
        let best = g.into_iter().flatten().fold(0.0, f64::max);
        assert!((best - hybrid.sustained_wheel_force_n(v)).abs() < 1e-9 * best.max(1.0));
    }
}

#[test]
fn top_speed_agrees_with_the_acceleration_test_and_vanishes_there() {
    let trucks = Trucks::new(fmtv_at(SOFT_PA));
    let pt = trucks.conventional();
    for (terrain, grade) in [
        ("hard_road", 0.0),
        ("hard_road", 0.1),
        ("secondary_mud", 0.0),
    ] {
        let t = terrain_by_name(terrain).unwrap();
        let att = Attainable::new(&trucks.vehicle, &pt, &t, grade);
        let top = att.top_speed_mps();
        let accel = accelerate(&trucks.vehicle, &pt, (), &AccelTest::on(t.clone(), grade));
        assert!(
            (top - accel.top_speed_mps).abs() < 1e-6,
            "{terrain} {grade}: {top} vs {accel:?}"
        );
        // Just below the top speed full power still gains speed, just above
        // it cannot hold it: either the resistance catches up with the force
        // there, or the engine reaches its governor in top gear.
        assert!(att.max_accel_mps2(top - 1e-6) >= -1e-6, "{terrain} {grade}");
        assert!(att.max_accel_mps2(top + 1e-3) < 0.0, "{terrain} {grade}");
    }
    // The FMTV's rated top speed is 58 mph (25.9 m/s); the model gives 26.3.
    let road = terrain_by_name("hard_road").unwrap();
    let top = Attainable::new(&trucks.vehicle, &pt, &road, 0.0).top_speed_mps();
    assert!((top - 26.3).abs() < 0.2, "{top}");
    // The acceleration curve falls from the traction limit at rest to a
    // little at the top speed, where the governor in 7th gear ends it: 272.3
    // rad/s × 0.59 m / (0.783 × 7.8) = 26.3 m/s.
    let curve = Attainable::new(&trucks.vehicle, &pt, &road, 0.0).curve(top, 1.0);
    assert_eq!(curve.len(), 28);
    assert_eq!(curve[27].speed_mps, top);
    assert!(curve[0].max_accel_mps2 > 7.0);
    assert!(curve[27].max_accel_mps2 >= 0.0 && curve[27].max_accel_mps2 < 0.2);
    assert!(curve[27].power_limited_force_n < curve[27].traction_limited_force_n);
    let governed = 272.3 * 0.59 / (0.783 * 7.8);
    assert!((top - governed).abs() < 0.05, "{top} vs {governed}");
}

#[test]
fn central_tire_inflation_decides_mobility_through_the_limits() {
    // Clayey soil at 55 % moisture (the mud road) under the loaded FMTV.
    let mud = terrain_by_name("secondary_mud").unwrap();
    let high = Trucks::new(fmtv_at(HIGHWAY_PA));
    let pt = high.conventional();
    let att = Attainable::new(&high.vehicle, &pt, &mud, 0.0);
    assert!(att.immobilized());
    assert_eq!(att.traction_limited_force_n(), 0.0);
    assert_eq!(att.max_accel_mps2(0.0), 0.0);
    assert_eq!(att.max_decel_mps2(), 0.0);
    assert_eq!(att.top_speed_mps(), 0.0);
    let low = Trucks::new(fmtv_at(SOFT_PA));
    let pt = low.conventional();
    let att = Attainable::new(&low.vehicle, &pt, &mud, 0.0);
    assert!(!att.immobilized());
    assert!(att.max_accel_mps2(0.0) > 1.0);
    assert!(att.top_speed_mps() > 10.0);
    // Braking there is traction-limited below the comfort cap.
    let braking = att.traction_limited_force_n() / att.equivalent_mass_kg();
    assert!(braking < COMFORT_DECEL_MPS2);
    assert_eq!(att.max_decel_mps2(), braking);
}

/// Checks every step of a built cycle against the exact limits of its
/// terrain at its grade, and returns the largest violation found (which
/// must be none).
fn assert_attainable<P: Powertrain>(vehicle: &Vehicle, pt: &P, built: &BuiltCycle) {
    let c = &built.cycle;
    let (t, v, g, ti) = (c.time_s(), c.speed_mps(), c.grade(), c.terrain_index());
    let mut tops: HashMap<(u16, u64), f64> = HashMap::new();
    for k in 0..c.len() - 1 {
        let terrain = &c.terrains()[ti[k] as usize];
        let grade = 0.5 * (g[k] + g[k + 1]);
        let att = Attainable::new(vehicle, pt, terrain, grade);
        let top = *tops
            .entry((ti[k], grade.to_bits()))
            .or_insert_with(|| att.top_speed_mps());
        let at = |what: &str| {
            format!(
                "{what} at t = {} s on {} at {:.2} %",
                t[k],
                terrain.name,
                grade * 100.0
            )
        };
        assert!(
            v[k].max(v[k + 1]) <= top + 1e-9,
            "{}: {} > {top}",
            at("speed"),
            v[k].max(v[k + 1])
        );
        let a = (v[k + 1] - v[k]) / (t[k + 1] - t[k]);
        if a > 0.0 {
            let limit = att.max_accel_mps2(0.5 * (v[k] + v[k + 1]));
            assert!(a <= limit + 1e-9, "{}: {a} > {limit}", at("acceleration"));
        } else {
            assert!(-a <= att.max_decel_mps2() + 1e-9, "{}: {a}", at("braking"));
        }
    }
}

/// Shares of each terrain by time and by distance, from the samples.
fn shares(built: &BuiltCycle) -> (Vec<f64>, Vec<f64>) {
    let c = &built.cycle;
    let n = c.terrains().len();
    let (mut time, mut dist) = (vec![0.0; n], vec![0.0; n]);
    for k in 0..c.len() - 1 {
        let dt = c.time_s()[k + 1] - c.time_s()[k];
        let j = c.terrain_index()[k] as usize;
        time[j] += dt;
        dist[j] += 0.5 * (c.speed_mps()[k] + c.speed_mps()[k + 1]) * dt;
    }
    let (tt, dd) = (c.duration_s(), c.distance_m());
    (
        time.iter().map(|x| x / tt).collect(),
        dist.iter().map(|x| x / dd).collect(),
    )
}

fn assert_meets_mission(built: &BuiltCycle, profile: &MissionProfile, target: Target) {
    let (by_time, by_distance) = shares(built);
    let got = match target {
        Target::DurationS(d) => {
            assert!(
                (built.cycle.duration_s() - d).abs() < 1e-6 * d,
                "{}",
                built.cycle.duration_s()
            );
            by_time
        }
        Target::DistanceM(x) => {
            assert!(
                (built.cycle.distance_m() - x).abs() < 1e-6 * x,
                "{}",
                built.cycle.distance_m()
            );
            by_distance
        }
    };
    for (seg, share) in profile.segments().iter().zip(got) {
        assert!(
            (share - seg.share).abs() <= 0.01,
            "{}: {share} vs {}",
            seg.terrain.name,
            seg.share
        );
    }
    for s in &built.segments {
        assert!(s.share >= 0.0 && s.max_speed_mps <= s.attainable_top_speed_mps + 1e-9);
    }
}

#[test]
fn linear_cycles_are_attainable_and_meet_the_mission() {
    let trucks = Trucks::new(fmtv_at(SOFT_PA));
    let pt = trucks.conventional();
    let profile = MissionProfile::table1();
    for target in [
        Target::DurationS(3600.0),
        Target::DistanceM(20_000.0),
        Target::DurationS(300.0),
    ] {
        let built = build_cycle(&trucks.vehicle, &pt, &profile, target, CycleKind::Linear).unwrap();
        assert_meets_mission(&built, &profile, target);
        assert_attainable(&trucks.vehicle, &pt, &built);
        // Each segment opens with the paper's five seconds of idle.
        for (j, _) in profile.segments().iter().enumerate() {
            let c = &built.cycle;
            let k0 = c
                .terrain_index()
                .iter()
                .position(|&x| x as usize == j)
                .unwrap();
            let k5 = (k0..c.len())
                .find(|&k| c.time_s()[k] - c.time_s()[k0] >= 5.0 - 1e-9)
                .unwrap();
            assert!(c.speed_mps()[k0..=k5].iter().all(|&v| v == 0.0));
        }
    }
    // The hilly segment follows its terrain's profile by distance: it
    // climbs and descends.
    let built = build_cycle(
        &trucks.vehicle,
        &pt,
        &profile,
        Target::DistanceM(20_000.0),
        CycleKind::Linear,
    )
    .unwrap();
    let hilly: Vec<f64> = built
        .cycle
        .grade()
        .iter()
        .zip(built.cycle.terrain_index())
        .filter(|(_, j)| **j == 5)
        .map(|(g, _)| *g)
        .collect();
    assert!(hilly.iter().any(|&g| g > 0.15) && hilly.iter().any(|&g| g < -0.15));
}

#[test]
fn linear_cycles_hold_for_the_hybrid_limits_too() {
    let trucks = Trucks::new(fmtv_at(SOFT_PA));
    let pt = trucks.series(ControllerKind::Ecms);
    let profile = MissionProfile::table1();
    let target = Target::DurationS(2400.0);
    let built = build_cycle(&trucks.vehicle, &pt, &profile, target, CycleKind::Linear).unwrap();
    assert_meets_mission(&built, &profile, target);
    assert_attainable(&trucks.vehicle, &pt, &built);
}

#[test]
fn real_world_cycles_are_attainable_deterministic_and_seeded() {
    let trucks = Trucks::new(fmtv_at(SOFT_PA));
    let pt = trucks.conventional();
    let profile = MissionProfile::table1();
    let trips = shared_micro_trips();
    // cbdtruck, manhattan, uddshdv and the EPA transient stop often; the
    // EPA 55 mph cycle never stops and gives none.
    assert!(trips.len() > 40, "{}", trips.len());
    assert!(
        trips
            .iter()
            .all(|t| !t.source.starts_with("epa_ph2_urban_55mph"))
    );
    let mut speeds = vec![];
    for seed in [1_u64, 2, 3] {
        for target in [Target::DurationS(3600.0), Target::DistanceM(25_000.0)] {
            let kind = CycleKind::RealWorld {
                trips: &trips,
                seed,
            };
            let built = build_cycle(&trucks.vehicle, &pt, &profile, target, kind).unwrap();
            assert_meets_mission(&built, &profile, target);
            assert_attainable(&trucks.vehicle, &pt, &built);
            let used: usize = built.segments.iter().map(|s| s.micro_trips_used).sum();
            assert!(used > 10, "{used}");
            let again = build_cycle(&trucks.vehicle, &pt, &profile, target, kind).unwrap();
            assert_eq!(again.cycle.speed_mps(), built.cycle.speed_mps());
            assert_eq!(again.segments, built.segments);
            if matches!(target, Target::DurationS(_)) {
                speeds.push(built.cycle.speed_mps().to_vec());
            }
        }
    }
    assert_ne!(speeds[0], speeds[1]);
    assert_ne!(speeds[1], speeds[2]);
}

#[test]
fn generated_cycles_drive_for_both_powertrains() {
    let trucks = Trucks::new(fmtv_at(SOFT_PA));
    let conv = trucks.conventional();
    let hybrid = trucks.series(ControllerKind::Ecms);
    let profile = MissionProfile::table1();
    let trips = shared_micro_trips();
    let target = Target::DurationS(1800.0);
    for kind in [
        CycleKind::Linear,
        CycleKind::RealWorld {
            trips: &trips,
            seed: 7,
        },
    ] {
        let built = build_cycle(&trucks.vehicle, &conv, &profile, target, kind).unwrap();
        let c = &built.cycle;
        let runs = [
            drive(&trucks.vehicle, &conv, (), c, false).metrics,
            drive(
                &trucks.vehicle,
                &hybrid,
                hybrid.initial_state(0.0),
                c,
                false,
            )
            .metrics,
        ];
        for m in runs {
            for x in [
                m.fuel_kg,
                m.distance_m,
                m.rms_speed_error_mps,
                m.max_speed_error_mps,
                m.fuel_rate_m3ps,
            ] {
                assert!(x.is_finite(), "{m:?}");
            }
            assert!(m.fuel_kg > 0.0);
            // The cycle is within the truck's limits, so it is followed:
            // the distance falls short by less than 1 %.
            assert!(m.distance_error_pct < 1.0, "{m:?}");
        }
    }
}

#[test]
fn immobilized_terrains_stand_still_or_refuse_a_distance() {
    let trucks = Trucks::new(fmtv_at(HIGHWAY_PA));
    let pt = trucks.conventional();
    let profile = MissionProfile::table1();
    // By time: the mud segment is spent standing, stuck.
    let target = Target::DurationS(1200.0);
    let built = build_cycle(&trucks.vehicle, &pt, &profile, target, CycleKind::Linear).unwrap();
    let mud = &built.segments[3];
    assert!(mud.immobilized && mud.distance_m == 0.0 && mud.max_speed_mps == 0.0);
    assert_meets_mission(&built, &profile, target);
    // By distance there is no cycle.
    let err = build_cycle(
        &trucks.vehicle,
        &pt,
        &profile,
        Target::DistanceM(10_000.0),
        CycleKind::Linear,
    )
    .unwrap_err();
    assert!(
        matches!(&err, BuildError::Immobilized { terrain, .. } if terrain == "secondary_mud"),
        "{err}"
    );
    // And a real-world cycle needs micro-trips.
    let err = build_cycle(
        &trucks.vehicle,
        &pt,
        &profile,
        target,
        CycleKind::RealWorld {
            trips: &[],
            seed: 1,
        },
    )
    .unwrap_err();
    assert_eq!(err, BuildError::NoMicroTrips);
}

mod random_targets {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

        /// Any target from a minute to two hours, or 200 m to 40 km, any
        /// seed, either kind: attainable, on target, shares within 1 %.
        #[test]
        fn any_target_and_seed_gives_an_attainable_cycle(
            by_time in any::<bool>(),
            amount in 0.0_f64..1.0,
            seed in any::<u64>(),
            real in any::<bool>(),
        ) {
            let trucks = Trucks::new(fmtv_at(SOFT_PA));
            let pt = trucks.conventional();
            let profile = MissionProfile::table1();
            let trips = shared_micro_trips();
            let target = if by_time {
                Target::DurationS(60.0 + amount * 7140.0)
            } else {
                Target::DistanceM(200.0 + amount * 39_800.0)
            };
            let kind = if real {
                CycleKind::RealWorld { trips: &trips, seed }
            } else {
                CycleKind::Linear
            };
            let built = build_cycle(&trucks.vehicle, &pt, &profile, target, kind).unwrap();
            assert_meets_mission(&built, &profile, target);
            assert_attainable(&trucks.vehicle, &pt, &built);
        }
    }
}

#[test]
fn absurd_targets_are_refused_not_attempted() {
    let trucks = Trucks::new(fmtv_at(SOFT_PA));
    let pt = trucks.conventional();
    let profile = MissionProfile::table1();
    for target in [
        Target::DurationS(f64::NAN),
        Target::DurationS(0.0),
        Target::DurationS(2e6),
        Target::DistanceM(-1.0),
        Target::DistanceM(f64::INFINITY),
    ] {
        let err =
            build_cycle(&trucks.vehicle, &pt, &profile, target, CycleKind::Linear).unwrap_err();
        assert!(matches!(err, BuildError::Param(_)), "{target:?}: {err}");
    }
    // 2e10 m: the hard-road fifth alone, 4e9 m at a cruise of 23.4 m/s,
    // would take 1.7e8 s, far beyond the 1e6 s bound.
    let err = build_cycle(
        &trucks.vehicle,
        &pt,
        &profile,
        Target::DistanceM(2e10),
        CycleKind::Linear,
    )
    .unwrap_err();
    assert!(matches!(err, BuildError::TooLong { .. }), "{err}");
}

#[test]
fn the_example_mission_file_is_table1() {
    let file: MissionProfile = toml::from_str(include_str!("../../examples/mission.toml"))
        .expect("examples/mission.toml parses and validates");
    let table1 = MissionProfile::table1();
    assert_eq!(file.segments().len(), 6);
    for (a, b) in file.segments().iter().zip(table1.segments()) {
        assert_eq!(a.terrain, b.terrain);
        // 0.1666667 against 1/6: 3.3e-8 apart.
        assert!((a.share - b.share).abs() < 1e-7, "{} {}", a.share, b.share);
    }
    // A mission file with a field the format does not have is refused.
    let bad = "[[segment]]\nterrain = \"hard_road\"\nshare = 1.0\nspeed = 3\n";
    assert!(toml::from_str::<MissionProfile>(bad).is_err());
}

/// Short distance targets leave filler pieces of almost no length; the cycle
/// must still have strictly increasing times (a property-test failure once
/// found a repeated time at 205.7 m).
#[test]
fn short_distance_targets_never_repeat_a_time() {
    let trucks = Trucks::new(fmtv_at(SOFT_PA));
    let pt = trucks.conventional();
    let profile = MissionProfile::table1();
    for i in 0..400 {
        let target = Target::DistanceM(200.0 + 0.0371 * f64::from(i));
        let built = build_cycle(&trucks.vehicle, &pt, &profile, target, CycleKind::Linear)
            .unwrap_or_else(|e| panic!("{target:?}: {e:?}"));
        assert_meets_mission(&built, &profile, target);
    }
}
