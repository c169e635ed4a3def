//! The FMTV example against the paper and against physics computed apart
//! from the simulator: the mass trade-off of its Figs. 13-15 (engine mass
//! follows the design's engine, the stock truck stays the stock truck), the
//! engine rating of its Table 2, the torque converter and engine inertia of
//! the conventional truck, wheel slip on soil, and an independent
//! recomputation of the wheel force from the trace.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod common;

use common::{SHARED_CYCLES, Trucks, fmtv, shared_cycle};
use sim_core::Engine;
use sim_core::bekker;
use sim_core::cycle::Cycle;
use sim_core::drive::drive;
use sim_core::engine::SPECIFIC_MASS_KGPW;
use sim_core::spec::ControllerKind;
use sim_core::terrain::{Traction, terrain_by_name};
use sim_core::vehicle::GRAVITY_MPS2;

const W_PER_HP: f64 = 745.699_871_582_270_2;

#[test]
fn engine_power_reaches_vehicle_mass_and_the_mass_increase() {
    let cycle = common::shared_cycle("cbdtruck");
    let mut last: Option<(f64, f64, f64)> = None;
    let stock = Trucks::new(fmtv());
    let stock_mass = stock.vehicle.stock_powertrain_mass_kg();
    for hp in [305.0, 330.0, 355.0] {
        let mut spec = fmtv();
        // What `engine_hp` sets: the design's engines, never `[engine]`.
        spec.series.engine_power_w = hp * W_PER_HP;
        spec.conventional.engine_power_w = Some(hp * W_PER_HP);
        let t = Trucks::new(spec);
        // The stock reference does not move with the design.
        assert_eq!(t.vehicle.stock_powertrain_mass_kg(), stock_mass);
        let pt = t.series(sim_core::spec::ControllerKind::Ecms);
        let m = drive(&t.vehicle, &pt, pt.initial_state(0.0), &cycle, false).metrics;
        let vehicle_mass = t.vehicle.mass_kg(m.powertrain_mass_kg);
        println!(
            "{hp} hp: powertrain {:.1} kg, increase {:.1} kg, vehicle {:.1} kg",
            m.powertrain_mass_kg, m.powertrain_mass_increase_kg, vehicle_mass
        );
        if let Some((pm, inc, vm)) = last {
            // 25 hp at 4.2 kg/kW is 78.3 kg of engine, every bit of it.
            let step = 25.0 * W_PER_HP * SPECIFIC_MASS_KGPW;
            assert!((m.powertrain_mass_kg - pm - step).abs() < 0.5, "{hp} hp");
            assert!(m.powertrain_mass_increase_kg > inc + step - 0.5, "{hp} hp");
            assert!(vehicle_mass > vm + step - 0.5, "{hp} hp");
        }
        last = Some((
            m.powertrain_mass_kg,
            m.powertrain_mass_increase_kg,
            vehicle_mass,
        ));
        // The conventional truck of the same design carries its own engine.
        let conv = t.conventional();
        let c = drive(&t.vehicle, &conv, (), &cycle, false).metrics;
        let expected = (hp - 330.0) * W_PER_HP * SPECIFIC_MASS_KGPW;
        assert!(
            (c.powertrain_mass_increase_kg - expected).abs() < 1.0,
            "{hp} hp conventional: increase {} kg, expected {expected} kg",
            c.powertrain_mass_increase_kg
        );
    }
}

#[test]
fn the_example_engine_makes_table_2s_power_and_torque() {
    let t = Trucks::new(fmtv());
    let e = t.conventional().engine().clone();
    assert!(
        (e.max_power_w() - 246_000.0).abs() < 1.0,
        "{} W",
        e.max_power_w()
    );
    assert!(
        (e.peak_torque_nm() - 1128.0).abs() < 0.5,
        "{} N m",
        e.peak_torque_nm()
    );
    // A design's engine keeps the rated torque-to-power ratio.
    let mut spec = fmtv();
    spec.conventional.engine_power_w = Some(355.0 * W_PER_HP);
    let big = Trucks::new(spec).conventional().engine().clone();
    let ratio = big.peak_torque_nm() / big.max_power_w();
    assert!((ratio - 1128.0 / 246_000.0).abs() < 1e-6, "{ratio}");
}

#[test]
fn a_rated_torque_above_the_curve_is_refused_by_name() {
    let mut spec = fmtv();
    spec.engine.max_torque_nm = Some(5000.0);
    let e = spec.conventional(&Engine::default_diesel()).unwrap_err();
    assert_eq!(e.field, "engine.max_torque_nm");
}

#[test]
fn converter_efficiency_never_exceeds_one_on_any_step_of_any_public_cycle() {
    let t = Trucks::new(fmtv());
    let pt = t.conventional();
    let mut launches = 0;
    for name in SHARED_CYCLES {
        let out = drive(&t.vehicle, &pt, (), &shared_cycle(name), true);
        let (mut slipping, mut locked) = (0, 0);
        for r in &out.trace {
            let p = &r.powers;
            // Converter loss is pump power less turbine power: never
            // negative means the efficiency is never above 1.
            assert!(
                p.converter_loss_w >= -1e-9 * p.wheel_power_w.abs().max(1.0),
                "{name} at {} s: converter loss {} W",
                r.time_s,
                p.converter_loss_w
            );
            if p.converter_loss_w > 0.0 {
                slipping += 1;
            } else if p.gear >= 2 && p.wheel_power_w > 0.0 {
                locked += 1;
            }
        }
        println!("{name}: {slipping} steps slipping, {locked} locked under power");
        // Every cycle runs locked; those with stops also launch slipping
        // (the 55 mph cycle has none).
        assert!(locked > 0, "{name}: the converter never locked");
        launches += usize::from(slipping > 0);
    }
    assert!(launches >= 4, "only {launches} cycles slipped on launch");
}

#[test]
fn locked_engine_inertia_is_reflected_by_the_square_of_the_overall_ratio() {
    let t = Trucks::new(fmtv());
    let pt = t.conventional();
    let j = pt.engine().inertia_kgm2();
    // 4.2 kg/kW x 246 kW = 1033.2 kg of engine, x 0.003125 m^2 = 3.229 kg m^2.
    assert!((j - 246.0 * 4.2 * 0.003_125).abs() < 1e-6, "{j}");
    let (force, speed, accel) = (8000.0, 12.0, 0.5);
    let steady = pt.solve(force, speed).unwrap();
    let moving = pt.solve_accelerating(force, speed, accel).unwrap();
    assert_eq!(steady.gear, moving.gear);
    let ratio = [6.93, 4.185, 2.2237, 1.691, 1.2, 0.9, 0.783][usize::from(moving.gear) - 1] * 7.8;
    // Locked: the engine's angular acceleration is a/r x ratio, and the
    // torque it takes is J times that.
    let extra = j * accel / 0.59 * ratio;
    assert!(
        (moving.engine_torque_nm - steady.engine_torque_nm - extra).abs() < 1e-9,
        "{} - {} vs {extra}",
        moving.engine_torque_nm,
        steady.engine_torque_nm
    );
    // Seen from the wheels it weighs J ratio^2 / r^2: in first gear
    // (54.05) that is the 27 t.
    let first = j * (6.93f64 * 7.8).powi(2) / 0.59f64.powi(2);
    assert!((first - 27_100.0).abs() < 200.0, "{first}");
    assert!((moving.engine_inertia_w - extra * moving.engine_speed_radps).abs() < 1e-6);
}

#[test]
fn the_converter_slips_on_launch_and_creeps_at_idle() {
    let t = Trucks::new(fmtv());
    let pt = t.conventional();
    // Pulling away hard at 1 m/s: first gear, the converter slipping with
    // the engine above idle and a loss of pump less turbine power.
    let launch = pt.solve(30_000.0, 1.0).unwrap();
    assert_eq!(launch.gear, 1);
    assert!(launch.engine_speed_radps > pt.engine().idle_speed_radps() * 1.2);
    assert!(launch.converter_loss_w > 0.0);
    // Barely moving with little force: the engine idles and the converter
    // gives more than is asked, which the brakes hold.
    let creep = pt.solve(200.0, 0.2).unwrap();
    assert_eq!(creep.engine_speed_radps, pt.engine().idle_speed_radps());
    assert!(creep.brake_power_w > 0.0);
    let sinks = creep.wheel_power_w
        + creep.brake_power_w
        + creep.engine_loss_w
        + creep.converter_loss_w
        + creep.driveline_loss_w
        + creep.accessory_power_w
        + creep.engine_inertia_w;
    assert!((sinks - creep.fuel_power_w).abs() < 1e-6 * creep.fuel_power_w);
}

/// The wheel force recomputed from the trace and the vehicle file alone:
/// mass, drag, rolling resistance, grade and rotating inertia, with the
/// closed forms of a road-load model, not the simulator's own.
#[test]
fn an_independent_road_load_matches_the_simulators_tractive_power_on_every_step() {
    let spec = fmtv();
    let t = Trucks::new(fmtv());
    let v = &spec.vehicle;
    let crr = terrain_by_name("hard_road")
        .unwrap()
        .rolling_resistance_coeff;
    // The stock conventional truck weighs its curb mass plus payload.
    let mass = v.curb_mass_kg + v.payload_kg;
    let eq_mass = mass + v.rotating_inertia_kgm2 / (v.wheel_radius_m * v.wheel_radius_m);
    let pt = t.conventional();
    for name in SHARED_CYCLES {
        let cycle = shared_cycle(name);
        let out = drive(&t.vehicle, &pt, (), &cycle, true);
        let times = cycle.time_s();
        let mut speed = cycle.speed_mps()[0];
        let (mut ours, mut theirs) = (0.0, 0.0);
        for (k, r) in out.trace.iter().enumerate() {
            let dt = times[k + 1] - times[k];
            let (v0, v1) = (speed, r.speed_mps);
            let mean = 0.5 * (v0 + v1);
            let accel = (v1 - v0) / dt;
            let theta = r.grade.atan();
            let rolling = if mean > 0.0 || accel > 0.0 {
                crr * mass * GRAVITY_MPS2 * theta.cos()
            } else {
                0.0
            };
            let force = eq_mass * accel
                + mass * GRAVITY_MPS2 * theta.sin()
                + 0.5 * v.air_density_kgpm3 * v.drag_coefficient * v.frontal_area_m2 * mean * mean
                + rolling;
            let power = force * mean;
            let sim = r.powers.wheel_power_w + r.powers.slip_loss_w;
            assert!(
                (power - sim).abs() <= 1e-6 * power.abs().max(1000.0),
                "{name} at {} s: {power} W recomputed, {sim} W simulated",
                r.time_s
            );
            ours += power * dt;
            theirs += sim * dt;
            speed = v1;
        }
        let rel = (ours - out.ledger.wheel_j).abs() / ours.abs().max(1.0);
        println!(
            "{name}: wheel energy {ours:.0} J recomputed, {:.0} J in the ledger",
            out.ledger.wheel_j
        );
        assert!(rel < 1e-9 && (theirs - ours).abs() < 1e-6 * ours.abs().max(1.0));
    }
}

fn soil_cycle(terrain: &str, speed_mps: f64, grade_pct: f64) -> Cycle {
    let t: Vec<f64> = (0..=120).map(f64::from).collect();
    let v: Vec<f64> = t
        .iter()
        .map(|s| {
            if *s < 5.0 {
                0.0
            } else {
                (0.5 * (s - 5.0)).min(speed_mps)
            }
        })
        .collect();
    let g = vec![grade_pct / 100.0; t.len()];
    Cycle::new(t, v, g, terrain_by_name(terrain).unwrap()).unwrap()
}

#[test]
fn on_soil_the_wheels_slip_to_the_janosi_hanamoto_thrust_and_the_balance_closes() {
    let t = Trucks::new(fmtv());
    let terrain = terrain_by_name("level_cross_country").unwrap();
    let Traction::Soil(soil) = &terrain.traction else {
        panic!("cross-country terrain is a soil");
    };
    let m = t.vehicle.mass_kg(t.conventional().mass_kg());
    let contact = t.vehicle.contact(&terrain, m, 0.0);
    // The slip found for a thrust gives that thrust by Wong's eq. 2.56,
    // evaluated here on one wheel with bekker's own function.
    let wheel = match t.vehicle.running_gear() {
        sim_core::terrain::RunningGear::Wheels(w) => w.clone(),
        _ => unreachable!(),
    };
    let per = bekker::wheel_on_soil(soil, &wheel.wheel(), m * GRAVITY_MPS2 / 6.0);
    for share in [0.1, 0.4, 0.8] {
        let thrust = share * contact.thrust_limit_n();
        let slip = contact.slip_for_thrust(thrust).unwrap();
        let direct = 6.0 * per.thrust_n(soil, slip);
        assert!(
            (direct - thrust).abs() < 1e-6 * thrust,
            "{share}: {direct} vs {thrust} at slip {slip}"
        );
    }
    assert!(
        contact
            .slip_for_thrust(1.01 * contact.thrust_limit_n())
            .is_none()
    );

    for (name, pt_out) in [
        (
            "conventional",
            drive(
                &t.vehicle,
                &t.conventional(),
                (),
                &soil_cycle("level_cross_country", 10.0, 0.0),
                true,
            ),
        ),
        ("ecms", {
            let pt = t.series(ControllerKind::Ecms);
            drive(
                &t.vehicle,
                &pt,
                pt.initial_state(0.0),
                &soil_cycle("level_cross_country", 10.0, 0.0),
                true,
            )
        }),
    ] {
        let l = &pt_out.ledger;
        println!(
            "{name} on soil: slip loss {:.0} J, wheel {:.0} J",
            l.slip_loss_j, l.wheel_j
        );
        assert!(l.slip_loss_j > 0.0, "{name}: no slip loss");
        assert!(
            l.residual_j().abs() < 1e-9 * l.fuel_j,
            "{name}: residual {}",
            l.residual_j()
        );
        assert_eq!(pt_out.metrics.immobilized_time_pct, 0.0);
        // Slip loss is thrust times slip speed, step by step.
        for r in &pt_out.trace {
            assert!(r.powers.slip_loss_w >= 0.0);
        }
    }
}

#[test]
fn where_no_slip_gives_the_thrust_the_truck_is_reported_immobilized() {
    let t = Trucks::new(fmtv());
    // A 40 % climb in mud: the grade alone asks for more than the soil's
    // thrust at 100 % slip.
    let terrain = terrain_by_name("secondary_mud").unwrap();
    let m = t.vehicle.mass_kg(t.conventional().mass_kg());
    let contact = t.vehicle.contact(&terrain, m, 0.4);
    let grade_force = m * GRAVITY_MPS2 * 0.4f64.atan().sin();
    assert!(contact.thrust_limit_n() < grade_force + contact.motion_resistance_n);
    let out = drive(
        &t.vehicle,
        &t.conventional(),
        (),
        &soil_cycle("secondary_mud", 5.0, 40.0),
        false,
    );
    assert!(
        out.metrics.immobilized_time_pct > 90.0,
        "{}",
        out.metrics.immobilized_time_pct
    );
    assert!(out.metrics.distance_m < 1.0);
}

/// A vehicle at another tire pressure made from the stock mass of the
/// first is the vehicle built from scratch at that pressure, field for
/// field: the stock truck does not depend on the tires.
#[test]
fn a_vehicle_at_another_pressure_needs_no_new_stock_truck() {
    let t = Trucks::new(fmtv());
    let mut soft = t.spec.clone();
    soft.vehicle.tires.inflation_pressure_pa = 100_000.0;
    let from_scratch = soft.vehicle(&t.engine).unwrap();
    let reused = soft
        .vehicle_with_stock_mass(t.vehicle.stock_powertrain_mass_kg())
        .unwrap();
    assert_eq!(reused, from_scratch);
    assert_ne!(reused, t.vehicle, "the pressure changes the running gear");
}

/// An evaluator rates the file's engine once and passes the result as the
/// base engine of every design; that must give the very engines rating each
/// design from the bare base engine gives, bit for bit, and a file with
/// another rating must still be rated afresh.
#[test]
fn a_rated_engine_is_rated_once_and_builds_the_same_trucks() {
    let base = Engine::default_diesel();
    let spec = fmtv();
    let rated = spec.rated_engine(&base).expect("the example's rating");
    assert_eq!(spec.rated_engine(&rated).expect("rated again"), rated);
    assert_ne!(
        rated, base,
        "the example caps the torque: rating changes it"
    );
    for hp in [305.0, 355.0] {
        let mut design = fmtv();
        design.series.engine_power_w = hp * W_PER_HP;
        design.conventional.engine_power_w = Some(hp * W_PER_HP);
        let from_base = design.vehicle(&base).expect("vehicle");
        let from_rated = design.vehicle(&rated).expect("vehicle");
        assert_eq!(
            from_base.stock_powertrain_mass_kg().to_bits(),
            from_rated.stock_powertrain_mass_kg().to_bits()
        );
        let a = design
            .series(&base, &from_base, ControllerKind::Ecms)
            .expect("series");
        let b = design
            .series(&rated, &from_rated, ControllerKind::Ecms)
            .expect("series");
        assert_eq!(a.params().engine, b.params().engine);
        let (ca, cb) = (
            design.conventional(&base).expect("conventional"),
            design.conventional(&rated).expect("conventional"),
        );
        assert_eq!(ca.engine(), cb.engine());
    }
    // Another rated torque: the marked engine is not taken for its rating.
    let mut other = fmtv();
    other.engine.max_torque_nm = Some(1000.0);
    let again = other.rated_engine(&rated).expect("another rating");
    assert_ne!(again, rated);
    let ratio = again.peak_torque_nm() / again.max_power_w();
    let asked = 1000.0 / other.engine.max_power_w;
    assert!(
        (ratio / asked - 1.0).abs() < 1e-6,
        "{ratio} against {asked}"
    );
}
