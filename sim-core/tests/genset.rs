//! The genset's speed changes on the FMTV example: a speed-up is the
//! engine's work within its full load, every joule of it accounted for, a
//! level out of the engine's reach within a step is refused, and a genset
//! trimmed to what a full store can take burns its map's fuel.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod common;

use common::{Trucks, fmtv};
use sim_core::control::Decision;
use sim_core::series::SeriesState;
use sim_core::spec::ControllerKind;

fn running_at(level: u16, stored_j: f64) -> SeriesState {
    SeriesState {
        stored_j,
        genset_on: true,
        genset_level: level,
        since_switch_s: f64::INFINITY,
        spin_up_left_s: 0.0,
        spin_up_from: 0,
        soe_shortfall_s: 0.0,
    }
}

#[test]
fn a_speed_up_is_carried_by_the_engine_within_full_load() {
    let t = Trucks::new(fmtv());
    let pt = t.series(ControllerKind::Ecms);
    let engine = &pt.params().engine;
    let points = pt.genset().points();
    let top = points.len() - 1;
    let from = running_at(0, pt.initial_state(0.0).stored_j);
    let lhv = engine.fuel_lhv_jpkg();
    let j = pt.dynamics().inertia_kgm2;
    let mut seen_full_load = false;
    for dt in [0.5, 1.0, 2.0] {
        for i in 1..=top {
            let Some(g) = pt.genset_step(&from, Decision::On(i), dt) else {
                continue;
            };
            let w = points[i].engine_speed_radps;
            let w0 = points[0].engine_speed_radps;
            if w <= w0 {
                continue;
            }
            // The shaft's kinetic gain, all of it from the engine: the bus
            // pays nothing for a running genset's speed-up. It is paid at
            // the rate of the speed-up's own duration where the step is
            // shorter.
            let spin_up_s = pt.dynamics().params.spin_up_time_s;
            let gain_w = 0.5 * j * (w * w - w0 * w0) / dt.max(spin_up_s);
            assert!((g.transition.kinetic_increase_w - gain_w).abs() < 1e-6 * gain_w);
            assert!((g.ramp_kinetic_w - gain_w).abs() < 1e-6 * gain_w);
            assert_eq!(g.transition.bus_draw_w, 0.0);
            // Torque within the engine's full load.
            let torque = g.point.engine_torque_nm + g.ramp_torque_nm;
            assert!(
                torque <= engine.max_torque_nm(w) * (1.0 + 1e-12),
                "{torque} N m"
            );
            // The engine's shaft work is the generator's input, the
            // accessories' and the speed-up's; its fuel is that plus its loss.
            let shaft_w = torque * w;
            let gen_in_w =
                g.point.electric_power_w + g.point.generator_loss_w + g.point.inverter_loss_w;
            let acc_w = pt.params().mechanical_accessory_power_w;
            assert!(
                (shaft_w - (gen_in_w + acc_w + g.ramp_kinetic_w)).abs() < 1e-6 * shaft_w,
                "level {i} at {dt} s"
            );
            let fuel_w = (g.point.fuel_rate_kgps + g.ramp_fuel_rate_kgps) * lhv;
            let loss_w = g.point.engine_loss_w + g.ramp_fuel_rate_kgps * lhv - g.ramp_kinetic_w;
            assert!((fuel_w - (shaft_w + loss_w)).abs() < 1e-6 * fuel_w);
            // Where the speed-up takes the engine past full load, the
            // generator gives less than the level.
            if g.point.electric_power_w < points[i].electric_power_w * (1.0 - 1e-9) {
                seen_full_load = true;
                assert!((torque - engine.max_torque_nm(w)).abs() < 1e-9 * torque);
            }
        }
    }
    assert!(seen_full_load, "no speed-up reached full load");
}

#[test]
fn a_level_beyond_the_engines_reach_in_a_speed_up_is_refused() {
    // A speed-up that must be over in 0.1 s.
    let mut spec = fmtv();
    spec.genset.spin_up_time_s = 0.1;
    let t = Trucks::new(spec);
    let pt = t.series(ControllerKind::Ecms);
    let points = pt.genset().points();
    let top = points.len() - 1;
    let from = running_at(0, pt.initial_state(0.0).stored_j);
    // From the slowest level to the fastest in 0.1 s, the shaft's kinetic
    // gain is far beyond what the engine's full-load torque can give it.
    let (w0, w) = (points[0].engine_speed_radps, points[top].engine_speed_radps);
    let gain_w = 0.5 * pt.dynamics().inertia_kgm2 * (w * w - w0 * w0) / 0.1;
    assert!(gain_w / w > pt.params().engine.max_torque_nm(w));
    assert_eq!(pt.genset_step(&from, Decision::On(top), 0.1), None);
    // Given the default second, the same speed-up is open in a step of
    // 0.1 s, which carries a tenth of it: the level a step can reach does
    // not depend on the step's length.
    let t1 = Trucks::new(fmtv());
    let pt1 = t1.series(ControllerKind::Ecms);
    let one_s = pt1
        .genset_step(&from, Decision::On(top), 1.0)
        .expect("open in a second");
    let tenth = pt1
        .genset_step(&from, Decision::On(top), 0.1)
        .expect("open in a tenth of a second");
    assert_eq!(tenth, one_s);
    // Slowing down is always possible: the generator returns the energy.
    let fast = running_at(top as u16, from.stored_j);
    let g = pt
        .genset_step(&fast, Decision::On(0), 0.1)
        .expect("slowing down");
    assert!(g.transition.bus_draw_w < 0.0);
    assert_eq!(g.ramp_kinetic_w, 0.0);
}

/// A running genset whose output the storage cannot take (full, and the
/// motors regenerating) is trimmed at its shaft speed: it gives the bus
/// nothing, and its engine still burns what its map says turning its own
/// pumps at that speed (issue #26). Its fuel used to be scaled down with its
/// output, to nothing: an engine running for free.
#[test]
fn a_trimmed_genset_burns_its_maps_fuel_at_the_lower_torque() {
    let t = Trucks::new(fmtv());
    let pt = t.series(ControllerKind::Ecms);
    let points = pt.genset().points();
    let top = points.len() - 1;
    let (_, hi) = pt.ress().soe_limits();
    let full = running_at(top as u16, pt.ress().stored_at_soe(hi));
    let (powers, after) = pt
        .step_deciding(&full, -20_000.0, 10.0, 1.0, |_, _, _, _| Decision::On(top))
        .expect("a surplus is trimmed, not refused");
    let w = points[top].engine_speed_radps;
    let engine = &pt.params().engine;
    let pumps_w = pt.params().mechanical_accessory_power_w;
    // What the bus took from the genset: nothing (the generator's own loss
    // at no torque at most).
    assert!(powers.genset_power_w <= 1e-6, "{} W", powers.genset_power_w);
    assert!(powers.genset_power_w > -0.02 * points[top].electric_power_w);
    // The engine's fuel is its map's at the torque it still carries, at
    // least the pumps' alone, and far from nothing.
    let idle_kgps = engine.fuel_rate_kgps(w, pumps_w / w);
    assert!(
        powers.fuel_rate_kgps >= idle_kgps * (1.0 - 1e-9),
        "{} kg/s against {idle_kgps} kg/s for the pumps alone",
        powers.fuel_rate_kgps
    );
    assert!(
        (powers.fuel_rate_kgps - engine.fuel_rate_kgps(w, powers.engine_torque_nm)).abs() < 1e-12,
        "{} kg/s at {} N m",
        powers.fuel_rate_kgps,
        powers.engine_torque_nm
    );
    println!(
        "trimmed: {} kg/s, pumps alone {idle_kgps} kg/s, full output {} kg/s",
        powers.fuel_rate_kgps, points[top].fuel_rate_kgps
    );
    assert!(idle_kgps > 0.02 * points[top].fuel_rate_kgps);
    assert!(
        (powers.accessory_power_w - pt.params().electric_accessory_power_w - pumps_w).abs() < 1e-9
    );
    assert!(after.genset_on);
}
