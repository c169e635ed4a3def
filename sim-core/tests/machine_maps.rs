//! Machines from the ADVISOR maps shipped in `data/components`: at scale 1
//! they reproduce the files' own loss tables, scaling is linear in torque
//! with the speed axis kept, bad maps are refused naming the field, and a
//! series hybrid on map machines still closes its energy balance.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod common;

use common::{SHARED_CYCLES, Trucks, fmtv, shared_cycle};
use sim_core::drive::drive;
use sim_core::machine::{Machine, MachineMapData};
use sim_core::spec::{ControllerKind, MachineMaps};

fn component(name: &str) -> toml::Table {
    let path = format!(
        "{}/../data/components/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    toml::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn map(name: &str) -> MachineMapData {
    component(name).try_into().expect("machine map parses")
}

fn numbers(v: &toml::Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_float().expect("float"))
        .collect()
}

/// The file's own `loss_power_map_w`, rows by speed (computed by the
/// converter from ADVISOR's MATLAB expressions, independently of sim-core).
fn file_losses(name: &str) -> Vec<Vec<f64>> {
    component(name)["loss_power_map_w"]
        .as_array()
        .expect("rows")
        .iter()
        .map(numbers)
        .collect()
}

fn close(a: f64, b: f64, rel: f64, abs: f64) -> bool {
    (a - b).abs() <= rel * b.abs() + abs
}

#[test]
fn motor_map_at_scale_one_reproduces_the_files_losses_at_its_grid_points() {
    let data = map("mc_ac187");
    // 657.99 N·m continuous times the overtorque factor 1.2.
    let peak = 657.994903992685 * 1.2;
    let m = Machine::traction_motor_from_map(&data, peak).unwrap();
    assert!((m.stack_scale() - 1.0).abs() < 1e-12);
    assert!(m.is_mapped());
    let want = file_losses("mc_ac187");
    for (i, w) in data.map_speed_radps.iter().enumerate() {
        for (j, t) in data.map_torque_nm.iter().enumerate() {
            let op = m.operate(*w, *t);
            let got = op.machine_loss_w + op.inverter_loss_w;
            // At standstill with no torque nothing is lost, by design.
            let expect = if *w == 0.0 && *t == 0.0 {
                0.0
            } else {
                want[i][j]
            };
            assert!(
                close(got, expect, 1e-9, 1e-6),
                "{w} rad/s, {t} N·m: {got} W, file {expect} W"
            );
            assert!((op.dc_power_w - (t * w + got)).abs() <= 1e-9 * op.dc_power_w.abs().max(1.0));
        }
    }
    // Envelope: 1.2 × the continuous curve, 15000 rpm maximum, and the
    // corner at 2714 rpm where the constant-torque region ends.
    assert!(close(m.peak_torque_nm(100.0), peak, 1e-12, 0.0));
    assert!(close(
        m.rated_torque_nm(628.318530717959),
        268.2,
        1e-12,
        0.0
    ));
    assert!(close(
        m.peak_torque_nm(628.318530717959),
        1.2 * 268.2,
        1e-12,
        0.0
    ));
    assert_eq!(m.peak_torque_nm(1571.0), 0.0);
    assert!(close(m.base_speed_radps(), 284.209415394757, 1e-12, 0.0));
    // The file: 187.008 kW continuous, 91 kg.
    assert!(close(m.rated_power_w(), 187_008.34699649, 1e-9, 0.0));
    assert!(close(m.mass_kg(), 91.0, 1e-12, 0.0));
}

#[test]
fn generator_map_at_scale_one_reproduces_the_files_losses_at_its_grid_points() {
    let data = map("gc_pm63");
    let g = Machine::generator_from_map(&data, 63_355.4518473941).unwrap();
    assert!((g.stack_scale() - 1.0).abs() < 1e-9);
    let want = file_losses("gc_pm63");
    for (i, w) in data.map_speed_radps.iter().enumerate() {
        for (j, t) in data.map_torque_nm.iter().enumerate() {
            // Generating: the shaft torque is minus the map's input torque.
            let op = g.operate(*w, -t);
            let got = op.machine_loss_w + op.inverter_loss_w;
            assert!(
                close(got, want[i][j], 1e-9, 1e-6),
                "{w} rad/s, {t} N·m: {got} W, file {} W",
                want[i][j]
            );
        }
    }
    // 157 N·m continuous, overtorque factor 1: peak equals continuous.
    assert!(close(g.peak_torque_nm(50.0), 157.0, 1e-12, 0.0));
    assert!(close(g.rated_torque_nm(50.0), 157.0, 1e-12, 0.0));
    // Between nodes the loss is bilinear: halfway between two torque
    // nodes at a node speed it is the mean of the two file values.
    let w = data.map_speed_radps[6];
    let l = g.machine_loss_w(w, -65.0);
    assert!(close(l, 0.5 * (want[6][6] + want[6][7]), 1e-12, 1e-9));
    // Electrical output at 3000 rpm, 60 N·m: T ω η with η = 1 - loss/(T ω).
    let p = g.generated_power_w(w, 60.0 * w);
    assert!(close(p, 60.0 * w - want[6][6], 1e-12, 1e-9));
}

#[test]
fn scaling_by_two_doubles_torque_limits_and_losses_at_the_same_speed() {
    let data = map("mc_ac187");
    let a = Machine::traction_motor_from_map(&data, 789.593884791222).unwrap();
    let b = Machine::traction_motor_from_map(&data, 2.0 * 789.593884791222).unwrap();
    assert!((b.stack_scale() - 2.0).abs() < 1e-12);
    for w in [0.0, 80.0, 200.0, 300.0, 555.0, 1000.0, 1500.0] {
        assert!(close(
            b.peak_torque_nm(w),
            2.0 * a.peak_torque_nm(w),
            1e-12,
            0.0
        ));
        assert!(close(
            b.rated_torque_nm(w),
            2.0 * a.rated_torque_nm(w),
            1e-12,
            0.0
        ));
        for frac in [-1.0, -0.37, 0.05, 0.5, 0.93] {
            let t = frac * a.peak_torque_nm(w);
            assert!(
                close(
                    b.total_loss_w(w, 2.0 * t),
                    2.0 * a.total_loss_w(w, t),
                    1e-12,
                    1e-9
                ),
                "{w} rad/s, {t} N·m"
            );
        }
    }
    assert!(close(b.mass_kg(), 2.0 * a.mass_kg(), 1e-12, 0.0));
    assert!(close(b.inertia_kgm2(), 2.0 * a.inertia_kgm2(), 1e-12, 0.0));
    // The file's inertia is 0 (unknown): the analytic family's
    // 0.18 kg·m² per 748 N·m applies to the scaled peak torque.
    assert!(close(
        a.inertia_kgm2(),
        0.18 / 748.0 * 789.593884791222,
        1e-12,
        0.0
    ));

    let g = map("gc_pm63");
    let g1 = Machine::generator_from_map(&g, 63_355.4518473941).unwrap();
    let g2 = Machine::generator_from_map(&g, 2.0 * 63_355.4518473941).unwrap();
    assert!(close(
        g2.rated_power_w(),
        2.0 * 63_355.4518473941,
        1e-9,
        0.0
    ));
    for w in [100.0, 272.0, 400.0] {
        assert!(close(
            g2.peak_torque_nm(w),
            2.0 * g1.peak_torque_nm(w),
            1e-12,
            0.0
        ));
        assert!(close(
            g2.total_loss_w(w, -150.0),
            2.0 * g1.total_loss_w(w, -75.0),
            1e-12,
            1e-9
        ));
    }
    // The speed axis is kept: the 5500 rpm maximum does not move.
    assert_eq!(g2.max_speed_radps(), g1.max_speed_radps());
}

#[test]
fn a_non_monotonic_or_nan_map_is_refused_naming_the_field() {
    let good = map("mc_ac187");
    let mut bad = good.clone();
    bad.map_speed_radps[3] = bad.map_speed_radps[2];
    let e = Machine::traction_motor_from_map(&bad, 800.0).unwrap_err();
    assert_eq!(e.field, "map_speed_radps[3]");
    let mut bad = good.clone();
    bad.efficiency_map[4][7] = f64::NAN;
    let e = Machine::traction_motor_from_map(&bad, 800.0).unwrap_err();
    assert_eq!(e.field, "efficiency_map[4][7]");
    let mut bad = good.clone();
    bad.efficiency_map[2][2] = 1.2;
    let e = Machine::traction_motor_from_map(&bad, 800.0).unwrap_err();
    assert_eq!(e.field, "efficiency_map[2][2]");
    assert!(e.reason.contains("(0, 1]"), "{}", e.reason);
    let mut bad = good.clone();
    bad.max_torque_nm[1] = f64::INFINITY;
    let e = Machine::traction_motor_from_map(&bad, 800.0).unwrap_err();
    assert_eq!(e.field, "max_torque_nm[1]");
    let mut bad = map("gc_pm63");
    bad.map_torque_nm[0] = -10.0;
    let e = Machine::generator_from_map(&bad, 1e5).unwrap_err();
    assert_eq!(e.field, "map_torque_nm[0]");

    // Inside a vehicle the field carries the key that named the map.
    let t = Trucks::new(fmtv());
    let mut spec = t.spec.clone();
    spec.series.motor_map_file = Some("mc.toml".into());
    let mut bad = good.clone();
    bad.map_torque_nm[5] = f64::NAN;
    let maps = MachineMaps {
        motor: Some(bad),
        generator: None,
    };
    let e = spec
        .series_with_maps(&t.engine, &maps, &t.vehicle, ControllerKind::Ecms)
        .unwrap_err();
    assert_eq!(e.field, "series.motor_map_file.map_torque_nm[5]");
    // A named map that was not loaded is refused, never replaced by the
    // analytic model.
    let e = spec
        .series(&t.engine, &t.vehicle, ControllerKind::Ecms)
        .unwrap_err();
    assert_eq!(e.field, "series.motor_map_file");
}

#[test]
fn energy_balance_closes_with_map_machines_on_every_shared_cycle() {
    let t = Trucks::new(fmtv());
    let mut spec = t.spec.clone();
    spec.series.motor_map_file = Some("mc_ac187.toml".into());
    spec.series.generator_map_file = Some("gc_pm63.toml".into());
    let maps = MachineMaps {
        motor: Some(map("mc_ac187")),
        generator: Some(map("gc_pm63")),
    };
    for controller in [ControllerKind::Ecms, ControllerKind::Thermostat] {
        let pt = spec
            .series_with_maps(&t.engine, &maps, &t.vehicle, controller)
            .expect("series builds on maps");
        for name in SHARED_CYCLES {
            let cycle = shared_cycle(name);
            let out = drive(
                &t.vehicle,
                &pt,
                pt.initial_state(cycle.speed_mps()[0]),
                &cycle,
                false,
            );
            let l = &out.ledger;
            let rel = l.residual_j().abs() / l.fuel_j;
            assert!(
                rel < 1e-9,
                "{controller:?} {name}: residual {rel:e} of fuel energy"
            );
            assert!(l.fuel_j > 0.0 && l.wheel_j > 0.0);
            assert!(l.motor_loss_j > 0.0 && l.generator_loss_j > 0.0);
            // The maps include their controllers: no separate inverter loss.
            assert_eq!(l.inverter_loss_j, 0.0, "{controller:?} {name}");
        }
    }
}
