//! The named metrics a test produces, in the units users read, with stable
//! snake_case names that carry their unit (`fuel_gal`, `top_speed_mph`).
//!
//! These names are the vocabulary shared by `seeker simulate --json`, the
//! criteria and constraints of a design space, and every export.

use sim_core::accel::AccelMetrics;
use sim_core::drive::{CycleMetrics, HybridMetrics};

use crate::units::{gal, gal_per_h, kwh, mi, mph};

/// The least distance a fuel per distance is taken over, m. A truck that
/// never moved is charged its fuel as if it had driven one metre, so that the
/// figure stays finite (a result's metrics must be) and enormous; a stall
/// that burns nothing at all is left to the trace-following constraint that
/// every example space carries (`distance_error_pct`).
pub const MIN_FUEL_DISTANCE_M: f64 = 1.0;

/// Fuel per 100 miles driven, gal: what a missed trace cannot flatter. A
/// truck that falls behind burns less per cycle because it drives less, but
/// not less per mile; the shortfall is charged at the trip's own rate.
fn gal_per_100mi(volume_m3: f64, distance_m: f64) -> f64 {
    100.0 * gal(volume_m3) / mi(distance_m.max(MIN_FUEL_DISTANCE_M))
}

/// One metric: name (with unit suffix), value, unit label for tables.
#[derive(Debug, Clone, PartialEq)]
pub struct Metric {
    pub name: &'static str,
    pub value: f64,
    pub unit: &'static str,
}

fn m(name: &'static str, value: f64, unit: &'static str) -> Metric {
    Metric { name, value, unit }
}

/// Metrics of a driving-cycle test. Hybrid-only metrics appear only for a
/// hybrid.
pub fn cycle_metrics(c: &CycleMetrics) -> Vec<Metric> {
    let mut out = vec![
        m("fuel_gal", gal(c.fuel_volume_m3), "gal"),
        m("fuel_gal_per_h", gal_per_h(c.fuel_rate_m3ps), "gal/h"),
        m(
            "fuel_gal_per_100mi",
            gal_per_100mi(c.fuel_volume_m3, c.distance_m),
            "gal/100 mi",
        ),
        m("recovery_potential_pct", c.recovery_potential_pct, "%"),
        m("max_speed_error_mph", mph(c.max_speed_error_mps), "mph"),
        m("rms_speed_error_mph", mph(c.rms_speed_error_mps), "mph"),
        m("distance_error_pct", c.distance_error_pct, "%"),
        m("saturated_time_pct", c.saturated_time_pct, "%"),
        m("powertrain_mass_kg", c.powertrain_mass_kg, "kg"),
        m(
            "powertrain_mass_increase_kg",
            c.powertrain_mass_increase_kg,
            "kg",
        ),
        m("distance_mi", mi(c.distance_m), "mi"),
        m("demanded_distance_mi", mi(c.demanded_distance_m), "mi"),
        m("duration_s", c.duration_s, "s"),
    ];
    // Slip on soil.
    out.push(m("immobilized_time_pct", c.immobilized_time_pct, "%"));
    if let Some(h) = &c.hybrid {
        out.extend([
            m("net_electricity_kwh", kwh(h.net_electricity_j), "kWh"),
            m(
                "equivalent_fuel_gal",
                gal(h.equivalent_fuel_volume_m3),
                "gal",
            ),
            // The study criterion of every example space (issue #26): the
            // charge-corrected fuel per distance driven.
            m(
                "equivalent_fuel_gal_per_100mi",
                gal_per_100mi(h.equivalent_fuel_volume_m3, c.distance_m),
                "gal/100 mi",
            ),
            m(
                "equivalent_gal_per_h",
                gal_per_h(h.equivalent_fuel_rate_m3ps),
                "gal/h",
            ),
            m("energy_recovered_pct", h.recovered_pct, "%"),
            m("soe_range_used_pct", h.soe_range_used_pct, "%"),
            m("tmtsf", h.tmtsf, "-"),
            m(
                "motor_over_rated_time_pct",
                h.motor_over_rated_time_pct,
                "%",
            ),
            m("soe_initial", h.soe_initial, "-"),
            m("soe_final", h.soe_final, "-"),
        ]);
        // Genset transients (issue #12).
        out.extend([
            m("genset_starts", h.genset_starts as f64, "-"),
            m("genset_start_fuel_kg", h.genset_start_fuel_kg, "kg"),
        ]);
    }
    out
}

/// The grid a dynamic-programming optimum was solved on, as metrics of the
/// `seeker simulate --controller dp` report.
pub fn dp_grid_metrics(soe_points: usize, speed_classes: usize) -> Vec<Metric> {
    vec![
        m("dp_soe_points", soe_points as f64, "-"),
        m("dp_genset_speed_classes", speed_classes as f64, "-"),
    ]
}

/// Metrics of an acceleration test. A speed the truck does not reach within
/// the test gets the test's duration as its time, which is what is known of
/// it (a lower bound: it takes at least that long), and `reached_*` is 0, so
/// every result carries the same metrics and a constraint such as
/// `accel.reached_30mph == 1` can rule such designs out.
pub fn accel_metrics(a: &AccelMetrics) -> Vec<Metric> {
    vec![
        m("top_speed_mph", mph(a.top_speed_mps), "mph"),
        m("distance_10s_m", a.distance_10s_m, "m"),
        m("can_move", if a.can_move { 1.0 } else { 0.0 }, "-"),
        m(
            "reached_30mph",
            a.time_0_30mph_s.is_some() as u8 as f64,
            "-",
        ),
        m(
            "reached_50mph",
            a.time_0_50mph_s.is_some() as u8 as f64,
            "-",
        ),
        m(
            "time_0_30mph_s",
            a.time_0_30mph_s.unwrap_or(a.test_duration_s),
            "s",
        ),
        m(
            "time_0_50mph_s",
            a.time_0_50mph_s.unwrap_or(a.test_duration_s),
            "s",
        ),
    ]
}

/// Names of the metrics a test produces: an acceleration test or a cycle,
/// with the hybrid-only ones for a hybrid.
pub fn metric_names(accel: bool, hybrid: bool) -> Vec<&'static str> {
    metric_units(accel, hybrid)
        .into_iter()
        .map(|(n, _)| n)
        .collect()
}

/// Names and units of the metrics a test produces, derived from the
/// functions above (on a blank result) so that they can never disagree.
pub fn metric_units(accel: bool, hybrid: bool) -> Vec<(&'static str, &'static str)> {
    let list = if accel {
        accel_metrics(&AccelMetrics {
            top_speed_mps: 0.0,
            time_0_30mph_s: Some(0.0),
            time_0_50mph_s: Some(0.0),
            distance_10s_m: 0.0,
            can_move: false,
            test_duration_s: 0.0,
            steps: 0,
            steps_solved: 0,
        })
    } else {
        cycle_metrics(&CycleMetrics {
            duration_s: 0.0,
            distance_m: 0.0,
            demanded_distance_m: 0.0,
            fuel_kg: 0.0,
            fuel_volume_m3: 0.0,
            fuel_rate_m3ps: 0.0,
            recovery_potential_pct: 0.0,
            max_speed_error_mps: 0.0,
            rms_speed_error_mps: 0.0,
            distance_error_pct: 0.0,
            saturated_time_pct: 0.0,
            immobilized_time_pct: 0.0,
            powertrain_mass_kg: 0.0,
            powertrain_mass_increase_kg: 0.0,
            hybrid: hybrid.then_some(HybridMetrics {
                net_electricity_j: 0.0,
                equivalent_fuel_kg: 0.0,
                equivalent_fuel_volume_m3: 0.0,
                equivalent_fuel_rate_m3ps: 0.0,
                recovered_pct: 0.0,
                soe_range_used_pct: 0.0,
                soe_initial: 0.0,
                soe_final: 0.0,
                tmtsf: 0.0,
                motor_over_rated_time_pct: 0.0,
                genset_starts: 0,
                genset_start_fuel_kg: 0.0,
            }),
        })
    };
    list.into_iter().map(|m| (m.name, m.unit)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::units::{M_PER_MI, M3_PER_GAL};

    #[test]
    fn fuel_per_distance_charges_a_shortfall_at_the_trips_rate() {
        // 10 gal over 50 mi is 20 gal per 100 mi.
        let whole = gal_per_100mi(10.0 * M3_PER_GAL, 50.0 * M_PER_MI);
        assert!((whole - 20.0).abs() < 1e-12, "{whole}");
        // The truck that drove 40 % of it at the same rate burned 40 % of
        // the fuel: less per cycle, the same per mile.
        let short = gal_per_100mi(4.0 * M3_PER_GAL, 20.0 * M_PER_MI);
        assert!((short - whole).abs() < 1e-12, "{short}");
        // One that never moved is charged over a metre: finite, and far
        // worse than any truck that drove.
        let stalled = gal_per_100mi(0.1 * M3_PER_GAL, 0.0);
        assert!(stalled.is_finite() && stalled > 100.0 * whole, "{stalled}");
    }
}
