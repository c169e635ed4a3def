//! Property test over random valid designs: whatever the design, nothing
//! panics and every metric is a finite number.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod common;

use common::{Trucks, fmtv, road, shared_cycle};
use proptest::prelude::*;
use sim_core::accel::{AccelTest, accelerate};
use sim_core::cycle::Cycle;
use sim_core::drive::{CycleMetrics, drive};
use sim_core::spec::{ControllerKind, StorageType};

fn assert_finite(m: &CycleMetrics) {
    let mut values = vec![
        m.duration_s,
        m.distance_m,
        m.demanded_distance_m,
        m.fuel_kg,
        m.fuel_volume_m3,
        m.fuel_rate_m3ps,
        m.recovery_potential_pct,
        m.max_speed_error_mps,
        m.rms_speed_error_mps,
        m.distance_error_pct,
        m.saturated_time_pct,
        m.powertrain_mass_kg,
        m.powertrain_mass_increase_kg,
    ];
    if let Some(h) = &m.hybrid {
        values.extend([
            h.net_electricity_j,
            h.equivalent_fuel_kg,
            h.equivalent_fuel_volume_m3,
            h.equivalent_fuel_rate_m3ps,
            h.recovered_pct,
            h.soe_range_used_pct,
            h.soe_initial,
            h.soe_final,
            h.tmtsf,
            h.motor_over_rated_time_pct,
            h.genset_starts as f64,
            h.genset_start_fuel_kg,
        ]);
    }
    for (i, v) in values.iter().enumerate() {
        assert!(v.is_finite(), "metric {i} is {v} in {m:?}");
    }
}

/// The first five minutes of the CBD truck cycle: stops, launches and
/// braking, short enough for many cases in a debug build.
fn short_cycle() -> Cycle {
    let c = shared_cycle("cbdtruck");
    let n = 300;
    Cycle::new(
        c.time_s()[..n].to_vec(),
        c.speed_mps()[..n].to_vec(),
        c.grade()[..n].iter().map(|g| g * 100.0).collect(),
        road(),
    )
    .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn any_valid_design_simulates_to_finite_metrics(
        axle_ratio in 6.0..13.0f64,
        engine_kw in 120.0..400.0f64,
        generator_kw in 100.0..400.0f64,
        nimh in any::<bool>(),
        parallel in 1u32..4,
        series in 150u32..320,
        resistance in 3e-4..2e-3f64,
        motor_nm in 400.0..1200.0f64,
        payload in 0.0..7000.0f64,
        thermostat in any::<bool>(),
        grade in 0.0..0.7f64,
    ) {
        let mut spec = fmtv();
        spec.series.axle_ratio = axle_ratio;
        spec.conventional.final_drive_ratio = axle_ratio;
        spec.series.engine_power_w = engine_kw * 1e3;
        spec.conventional.engine_power_w = Some(engine_kw * 1e3);
        spec.series.generator_power_w = generator_kw * 1e3;
        spec.series.storage_type = if nimh { StorageType::Nimh } else { StorageType::Ultracapacitor };
        spec.series.storage_parallel = parallel;
        spec.series.storage_series = series;
        spec.series.cell_resistance_ohm = resistance;
        spec.series.motor_peak_torque_nm = motor_nm;
        spec.vehicle.payload_kg = payload;
        let t = Trucks::new(spec);
        let controller = if thermostat { ControllerKind::Thermostat } else { ControllerKind::Ecms };
        let cycle = short_cycle();

        let conv = t.conventional();
        let out = drive(&t.vehicle, &conv, (), &cycle, false);
        assert_finite(&out.metrics);
        prop_assert!(out.ledger.residual_j().abs() <= 1e-9 * out.ledger.fuel_j.max(1.0));

        let pt = t.series(controller);
        let out = drive(&t.vehicle, &pt, pt.initial_state(0.0), &cycle, false);
        assert_finite(&out.metrics);
        prop_assert!(out.ledger.residual_j().abs() <= 1e-9 * out.ledger.fuel_j.max(1.0));
        let h = out.metrics.hybrid.as_ref().unwrap();
        let (lo, hi) = pt.ress().soe_limits();
        prop_assert!(h.soe_final >= lo - 1e-9 && h.soe_final <= hi + 1e-9);

        let test = AccelTest { duration_s: 30.0, dt_s: 0.5, ..AccelTest::on(road(), grade) };
        let a = accelerate(&t.vehicle, &pt, pt.initial_state(0.0), &test);
        prop_assert!(a.top_speed_mps.is_finite() && a.distance_10s_m.is_finite());
        prop_assert!(a.time_0_30mph_s.is_none_or(f64::is_finite));
        prop_assert_eq!(a.can_move, a.top_speed_mps > 0.0);
    }
}
