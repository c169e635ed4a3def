//! The forward-facing path: acceleration tests, saturation of a trace the
//! powertrain cannot follow, and the force limits it must respect.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod common;

use common::{Trucks, fmtv, road, shared_cycle};
use sim_core::accel::{AccelTest, accelerate};
use sim_core::drive::{
    SATURATED_SPEED_TOL_MPS, SaturationMemory, StepContext, advance, advance_from, drive, try_step,
};
use sim_core::powertrain::Powertrain;
use sim_core::spec::{ControllerKind, StorageType};

#[test]
fn conventional_top_speed_is_the_governed_engine_speed_in_top_gear() {
    let t = Trucks::new(fmtv());
    let pt = t.conventional();
    let a = accelerate(&t.vehicle, &pt, (), &AccelTest::on(road(), 0.0));
    // 2600 rpm governed (272.27 rad/s) through 0.783 * 7.8 = 6.1074 on a
    // 0.59 m wheel: 26.30 m/s, 58.8 mph. The engine still has power to
    // spare there, so the governor, not the road load, sets the top speed.
    let governed = pt.engine().max_speed_radps();
    // The default map's 2000 rpm at 147 mm stroke, at 113.08 mm.
    assert!((governed - 2000.0 * 0.147 / 0.11308 * std::f64::consts::PI / 30.0).abs() < 1e-9);
    let expected = governed * 0.59 / (0.783 * 7.8);
    assert!(
        (a.top_speed_mps - expected).abs() < 1e-3,
        "{} vs {expected}",
        a.top_speed_mps
    );
    assert!(a.can_move);
    let t30 = a.time_0_30mph_s.expect("reaches 30 mph");
    let t50 = a.time_0_50mph_s.expect("reaches 50 mph");
    assert!(t30 > 5.0 && t30 < t50, "0-30 {t30} s, 0-50 {t50} s");
    // In 10 s from rest the truck cannot have gone farther than at a
    // constant 0.8 g (the traction limit) nor less than at 0.1 g.
    assert!(a.distance_10s_m < 0.5 * 0.8 * 9.80665 * 100.0);
    assert!(a.distance_10s_m > 0.5 * 0.1 * 9.80665 * 100.0);
}

#[test]
fn hybrid_top_speed_balances_the_gensets_sustained_force_against_road_load() {
    let t = Trucks::new(fmtv());
    let pt = t.series(ControllerKind::Ecms);
    let a = accelerate(
        &t.vehicle,
        &pt,
        pt.initial_state(0.0),
        &AccelTest::on(road(), 0.0),
    );
    let v = a.top_speed_mps;
    let m = t.vehicle.mass_kg(pt.mass_kg());
    let contact = t.vehicle.contact(&road(), m, 0.0);
    let load = t.vehicle.steady_force_n(m, v, 0.0, &contact);
    let force = pt.sustained_wheel_force_n(v);
    // At the top speed the sustained force just meets the road load, or
    // the motors are at their maximum speed.
    let motor_limited =
        v * pt.params().axle_ratio / 0.59 >= pt.params().motor.max_speed_radps() * (1.0 - 1e-6);
    assert!(
        motor_limited || (force - load).abs() < 1e-3 * load,
        "force {force} N, load {load} N at {v} m/s"
    );
    assert!(v > 20.0, "the hybrid should exceed 45 mph, got {v} m/s");
}

#[test]
fn sixty_percent_grade_separates_strong_designs_from_weak_ones() {
    let grade = AccelTest::on(road(), 0.6);
    let t = Trucks::new(fmtv());
    let conventional = accelerate(&t.vehicle, &t.conventional(), (), &grade);
    assert!(conventional.can_move);
    let base = t.series(ControllerKind::Ecms);
    assert!(accelerate(&t.vehicle, &base, base.initial_state(0.0), &grade).can_move);

    let mut weak = fmtv();
    weak.series.axle_ratio = 9.0;
    let w = Trucks::new(weak);
    let pt = w.series(ControllerKind::Ecms);
    let a = accelerate(&w.vehicle, &pt, pt.initial_state(0.0), &grade);
    assert!(!a.can_move, "748 N m at 9.0 should not climb 60 %: {a:?}");
    assert_eq!(a.top_speed_mps, 0.0);
    assert!(a.time_0_30mph_s.is_none());
}

#[test]
fn an_underpowered_truck_misses_the_trace_and_never_exceeds_its_force_limit() {
    let mut spec = fmtv();
    spec.conventional.engine_power_w = Some(60_000.0);
    let t = Trucks::new(spec);
    let pt = t.conventional();
    let cycle = shared_cycle("uddshdv");
    let out = drive(&t.vehicle, &pt, (), &cycle, true);
    let m = &out.metrics;
    assert!(
        m.max_speed_error_mps > 2.0,
        "max error {} m/s",
        m.max_speed_error_mps
    );
    assert!(m.rms_speed_error_mps > 0.1);
    assert!(m.distance_error_pct > 1.0);
    let traction = 0.8
        * t.vehicle
            .normal_force_n(t.vehicle.mass_kg(pt.mass_kg()), 0.0);
    let mut v0 = cycle.speed_mps()[0];
    for row in &out.trace {
        let v_mean = 0.5 * (v0 + row.speed_mps);
        let limit = traction.min(pt.max_wheel_force_n(v_mean));
        assert!(
            row.wheel_force_n <= limit * (1.0 + 1e-9) + 1e-9,
            "t = {} s: force {} N above limit {limit} N",
            row.time_s,
            row.wheel_force_n
        );
        assert!(row.speed_mps <= row.speed_demand_mps + 1e-12);
        v0 = row.speed_mps;
    }
    // The achieved trace is a result, and its energy still balances.
    assert!(out.ledger.residual_j().abs() < 1e-9 * out.ledger.fuel_j);
}

#[test]
fn bad_parameters_are_refused_naming_the_field() {
    let t = Trucks::new(fmtv());
    let mut spec = fmtv();
    spec.vehicle.curb_mass_kg = -5.0;
    assert_eq!(
        spec.vehicle(&t.engine).unwrap_err().field,
        "vehicle.curb_mass_kg"
    );

    let mut spec = fmtv();
    spec.series.storage_series = 0;
    let e = spec
        .series(&t.engine, &t.vehicle, ControllerKind::Ecms)
        .unwrap_err();
    assert!(e.field.starts_with("series.storage"), "{e}");

    let mut spec = fmtv();
    spec.conventional.gear_ratios = vec![6.93, 7.0];
    assert_eq!(
        spec.conventional(&t.engine).unwrap_err().field,
        "conventional.gear_ratios[1]"
    );

    let e =
        sim_core::cycle::Cycle::new(vec![0.0, 1.0], vec![0.0, f64::NAN], vec![0.0, 0.0], road())
            .unwrap_err();
    assert_eq!(e.field, "cycle.speed_mps[1]");
}

/// 0-30 mph time of an FMTV series design with 305 hp, 265 kW and one
/// string of cells, on the road.
fn small_design_time_0_30mph_s(axle_ratio: f64, storage: StorageType) -> Option<f64> {
    let mut spec = fmtv();
    spec.series.axle_ratio = axle_ratio;
    spec.series.engine_power_w = 305.0 * 745.699_872;
    spec.series.generator_power_w = 265_000.0;
    spec.series.storage_type = storage;
    spec.series.storage_parallel = 1;
    let t = Trucks::new(spec);
    let pt = t.series(ControllerKind::Ecms);
    let a = accelerate(
        &t.vehicle,
        &pt,
        pt.initial_state(0.0),
        &AccelTest::on(road(), 0.0),
    );
    assert!(a.time_0_50mph_s.is_some(), "{a:?}");
    a.time_0_30mph_s
}

/// The smallest designs of the FMTV study must reach 30 mph on the road:
/// the genset's shaft speeds up on the engine's spare torque, not on a
/// storage that the run has drawn down. When every speed-up was charged to
/// the bus within one 0.1 s step, the ultracapacitor design stalled below
/// 30 mph once its storage ran low. The NiMH pack, whose 250 cells give
/// about 30 kW, must not be kept from starting the genset by the
/// half-second step's cranking power (40 kW): the test starts with the
/// engine running, as a standing start is made.
#[test]
fn a_small_store_does_not_stall_the_hybrid_below_30_mph() {
    for (axle, storage) in [(9.0, StorageType::Ultracapacitor), (9.8, StorageType::Nimh)] {
        let t30 = small_design_time_0_30mph_s(axle, storage).expect("reaches 30 mph");
        // The stock truck takes about 10 s (Table 1's FMTV reaches 30 mph in
        // 11.6 s); a 305 hp hybrid with three 748 N m motors is no slower
        // than twice that.
        assert!(t30 > 2.0 && t30 < 20.0, "{storage:?}: 0-30 mph in {t30} s");
    }
}

/// The reference for a saturated step: 60 halvings of `[0, v_demand]` on
/// whether the step to a trial speed can be delivered, a bracket of about
/// 2e-17 m/s around the highest deliverable end speed.
fn reference_saturated_speed<P: Powertrain>(
    pt: &P,
    ctx: &StepContext<'_>,
    state: &P::State,
    v0_mps: f64,
    v_demand_mps: f64,
    dt_s: f64,
) -> (f64, f64) {
    let (mut lo, mut hi) = (0.0, v_demand_mps);
    assert!(try_step(pt, ctx, state, v0_mps, lo, dt_s).is_some());
    assert!(try_step(pt, ctx, state, v0_mps, hi, dt_s).is_none());
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if try_step(pt, ctx, state, v0_mps, mid, dt_s).is_some() {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (lo, hi)
}

/// Full power from `v0_mps` for six 0.1 s steps on `terrain` and `grade`,
/// as an acceleration test runs: each step's saturated speed, found from
/// the memory of the steps before (and for the first, also without it), is
/// deliverable, never above the reference boundary and at most
/// `SATURATED_SPEED_TOL_MPS` below it. Where the force limit is exact
/// (`limit_bounds`: the series hybrid's motors, not the conventional
/// truck's torque converter, whose slip the limit does not model) the
/// step's force is within the limit it reports.
fn check_saturated_steps<P: Powertrain>(
    limit_bounds: bool,
    vehicle: &sim_core::vehicle::Vehicle,
    pt: &P,
    state: P::State,
    terrain: &sim_core::terrain::Terrain,
    grade: f64,
    v0_mps: f64,
) {
    let dt = 0.1;
    let mass = vehicle.mass_kg(pt.mass_kg());
    let ctx = StepContext {
        vehicle,
        mass_kg: mass,
        equivalent_mass_kg: vehicle.equivalent_mass_kg(mass, pt.reflected_inertia_kgm2()),
        grade,
        contact: vehicle.contact(terrain, mass, grade),
    };
    let (mut v, mut state) = (v0_mps, state);
    let mut memory = SaturationMemory::default();
    for k in 0..6 {
        let v_demand = v + 20.0 * dt;
        let (lo, hi) = reference_saturated_speed(pt, &ctx, &state, v, v_demand, dt);
        let with_memory = advance_from(pt, &ctx, &state, v, v_demand, dt, &memory);
        let mut steps = vec![with_memory];
        if k == 0 {
            steps.push(advance(pt, &ctx, &state, v, v_demand, dt));
        }
        for step in &steps {
            let reached = step.speed_next_mps;
            let at = format!("step {k} from {v} m/s at grade {grade} on {}", terrain.name);
            assert!(step.saturated, "{at}");
            assert!(
                reached <= hi && reached >= lo - SATURATED_SPEED_TOL_MPS,
                "{at}: {reached} m/s against [{lo}, {hi}]"
            );
            let (force, _, _) = try_step(pt, &ctx, &state, v, reached, dt)
                .expect("the speed reached is deliverable");
            assert_eq!(force.to_bits(), step.wheel_force_n.to_bits());
            // The reported limit is the force at the boundary: the step's
            // own force is within what a micrometre per second more asks.
            assert!(
                !limit_bounds || step.wheel_force_n <= step.force_limit_n + 1.0,
                "{at}: {} N against a limit of {} N",
                step.wheel_force_n,
                step.force_limit_n
            );
        }
        memory.record(v, &with_memory);
        v = with_memory.speed_next_mps;
        state = with_memory.state;
    }
}

#[test]
fn a_saturated_step_ends_within_its_tolerance_of_the_exact_boundary() {
    let t = Trucks::new(fmtv());
    let series = t.series(ControllerKind::Ecms);
    let soil = sim_core::terrain::terrain_by_name("level_cross_country").expect("built-in");
    for v0 in [0.5, 4.0, 12.0, 20.0] {
        check_saturated_steps(
            true,
            &t.vehicle,
            &series,
            series.initial_state(v0),
            &road(),
            0.0,
            v0,
        );
        check_saturated_steps(
            true,
            &t.vehicle,
            &series,
            series.initial_state(v0),
            &soil,
            0.0,
            v0,
        );
    }
    // A storage run down to its floor: the genset's decisions, not the
    // motors' limit, then bound the step.
    let mut low = series.initial_state(10.0);
    low.stored_j = series.ress().stored_at_soe(series.ress().soe_limits().0);
    check_saturated_steps(true, &t.vehicle, &series, low, &road(), 0.0, 10.0);
    for v0 in [0.5, 2.0] {
        check_saturated_steps(
            true,
            &t.vehicle,
            &series,
            series.initial_state(v0),
            &road(),
            0.6,
            v0,
        );
    }
    let conventional = t.conventional();
    for v0 in [0.5, 4.0, 12.0, 20.0] {
        check_saturated_steps(false, &t.vehicle, &conventional, (), &road(), 0.0, v0);
        check_saturated_steps(false, &t.vehicle, &conventional, (), &soil, 0.0, v0);
    }
}
