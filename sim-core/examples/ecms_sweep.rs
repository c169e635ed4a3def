//! How the ECMS's default parameters were chosen: a grid over the penalty's
//! slopes, the rest position and kinetic share of the target, the bands of
//! its hysteresis and the horizon, scored by the worst and the mean excess
//! of charge-corrected fuel over the dynamic-programming optimum on the
//! tuning set of urban public cycles (`public_cycles::TUNING`), with the
//! example FMTV (`examples/fmtv.toml`); then the adaptive part's gain and
//! limit, with the rest at their chosen values. One parameter set for every
//! cycle: no per-cycle tuning, and no look at the test set, which
//! `hybrid_table` reports. The optimum starts from the SOE the ECMS rests
//! at, so it is solved once per rest position.
//! Run with `cargo run --release -p sim-core --example ecms_sweep`.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a developer's example over the repository's own data"
)]

mod public_cycles;

use public_cycles::{TUNING, cycle};
use sim_core::Engine;
use sim_core::control::EcmsParams;
use sim_core::cycle::Cycle;
use sim_core::drive::drive;
use sim_core::optimal::{DpGrid, optimal_drive};
use sim_core::spec::{ControllerKind, TruckSpec};

const REST_POSITIONS: [f64; 3] = [0.8, 0.9, 1.0];

struct Row {
    worst: f64,
    mean: f64,
    worst_cs: f64,
    starts: Vec<u32>,
    /// The largest ratio of the ECMS's starts to the optimum's.
    start_ratio: f64,
    ecms: EcmsParams,
}

fn main() {
    let base: TruckSpec = toml::from_str(include_str!("../../examples/fmtv.toml")).unwrap();
    let engine = Engine::default_diesel();
    let vehicle = base.vehicle(&engine).unwrap();
    let cycles: Vec<Cycle> = TUNING.iter().map(|n| cycle(n)).collect();
    let d = EcmsParams::default();
    let mut rows = vec![];
    for rest_position in REST_POSITIONS {
        let mut spec = base.clone();
        spec.ecms = EcmsParams {
            rest_position,
            ..d.clone()
        };
        let reference = spec
            .series(&engine, &vehicle, ControllerKind::Ecms)
            .unwrap();
        // Fuel and starts of the optimum from this rest position.
        let optimum = optimum_of(&vehicle, &reference, &cycles);
        for penalty_linear in [0.5, 1.0, 2.0] {
            for penalty_cubic in [1.0, 2.0, 4.0] {
                for kinetic_share in [0.25, 0.5, 0.75] {
                    for soe_band_up in [0.1, 0.15, 0.2, 0.25] {
                        for soe_band_down in [0.0, 0.05, 0.1, 0.15] {
                            for coast_horizon_s in [5.0, 10.0] {
                                let ecms = EcmsParams {
                                    penalty_linear,
                                    penalty_cubic,
                                    kinetic_share,
                                    rest_position,
                                    soe_band_up,
                                    soe_band_down,
                                    coast_horizon_s,
                                    ..d.clone()
                                };
                                rows.push(score(&base, &engine, &vehicle, &cycles, &optimum, ecms));
                            }
                        }
                    }
                }
            }
        }
    }
    rows.sort_by(|a, b| a.worst.total_cmp(&b.worst));
    let Some(chosen) = choose(&rows, &base, &engine, &vehicle, &cycles) else {
        println!(
            "no set is charge-sustaining with at most twice the optimum's starts at every sampling rate"
        );
        print_rows(&rows);
        return;
    };
    println!(
        "chosen (least worst excess, charge-sustaining, at most twice the optimum's starts, the same at 10, 5, 2 and 1 Hz): {:?}\n",
        chosen.ecms
    );
    print_rows(&rows);
    // The adaptive part, on the chosen set: its gain (0 among them, so
    // that it is kept only if it does better on the tuning set) and limit.
    let chosen = chosen.ecms.clone();
    let mut spec = base.clone();
    spec.ecms = chosen.clone();
    let reference = spec
        .series(&engine, &vehicle, ControllerKind::Ecms)
        .unwrap();
    let optimum = optimum_of(&vehicle, &reference, &cycles);
    let mut adaptive = vec![];
    for adapt_gain_per_s in [0.0, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.03] {
        // Without a gain the limit bounds nothing: one row, the default's.
        let limits: &[f64] = if adapt_gain_per_s == 0.0 {
            &[0.5]
        } else {
            &[0.25, 0.5]
        };
        for &adapt_limit in limits {
            let ecms = EcmsParams {
                adapt_gain_per_s,
                adapt_limit,
                ..chosen.clone()
            };
            adaptive.push(score(&base, &engine, &vehicle, &cycles, &optimum, ecms));
        }
    }
    adaptive.sort_by(|a, b| a.worst.total_cmp(&b.worst));
    if let Some(a) = choose(&adaptive, &base, &engine, &vehicle, &cycles) {
        println!(
            "\nadaptive part chosen: adapt_gain_per_s {}, adapt_limit {}\n",
            a.ecms.adapt_gain_per_s, a.ecms.adapt_limit
        );
    }
    print_rows(&adaptive);
}

/// The defaults are the first set (least worst excess) that keeps every
/// cycle within J2711's 1 % and starts the genset at most twice as often
/// as the optimum, and whose results do not depend on the sampling rate.
fn choose<'a>(
    rows: &'a [Row],
    base: &TruckSpec,
    engine: &Engine,
    vehicle: &sim_core::vehicle::Vehicle,
    cycles: &[Cycle],
) -> Option<&'a Row> {
    rows.iter()
        .filter(|r| r.worst_cs <= 1.0 && r.start_ratio <= 2.0)
        .find(|r| {
            let ok = rate_independent(base, engine, vehicle, cycles, &r.ecms);
            if !ok {
                println!(
                    "passed over, its results depend on the sampling rate: {:?}",
                    r.ecms
                );
            }
            ok
        })
}

/// Whether every cycle resampled to 10, 5, 2 and 1 Hz gives charge-corrected
/// fuel within 1 % and starts within one of each other, as
/// `sim-core/tests/sampling_rate.rs` asks. Checked only for the sets that
/// could be chosen, in order, since a 10 Hz cycle costs ten times the 1 Hz.
fn rate_independent(
    base: &TruckSpec,
    engine: &Engine,
    vehicle: &sim_core::vehicle::Vehicle,
    cycles: &[Cycle],
    ecms: &EcmsParams,
) -> bool {
    let mut spec = base.clone();
    spec.ecms = ecms.clone();
    let pt = spec.series(engine, vehicle, ControllerKind::Ecms).unwrap();
    cycles.iter().all(|c| {
        let runs: Vec<(f64, u32)> = [10, 5, 2, 1]
            .iter()
            .map(|&hz| {
                let c = c.resampled(hz).unwrap();
                let out = drive(vehicle, &pt, pt.initial_state(c.speed_mps()[0]), &c, false);
                let h = out.metrics.hybrid.as_ref().unwrap();
                (h.equivalent_fuel_kg, h.genset_starts)
            })
            .collect();
        let lo = runs.iter().map(|r| r.0).fold(f64::INFINITY, f64::min);
        let hi = runs.iter().map(|r| r.0).fold(0.0, f64::max);
        let s_lo = runs.iter().map(|r| r.1).min().unwrap_or(0);
        let s_hi = runs.iter().map(|r| r.1).max().unwrap_or(0);
        hi <= 1.01 * lo && s_hi - s_lo <= 1
    })
}

/// Fuel and starts of the optimum on each cycle.
fn optimum_of(
    vehicle: &sim_core::vehicle::Vehicle,
    reference: &sim_core::series::Series,
    cycles: &[Cycle],
) -> Vec<(f64, u32)> {
    cycles
        .iter()
        .map(|c| {
            let (_, out) = optimal_drive(vehicle, reference, c, DpGrid::DEFAULT, false);
            let h = out.metrics.hybrid.as_ref().unwrap();
            (h.equivalent_fuel_kg, h.genset_starts)
        })
        .collect()
}

fn print_rows(rows: &[Row]) {
    println!(
        "| worst over DP | mean over DP | worst net storage, % of fuel | starts | most starts over DP's | penalty_linear | penalty_cubic | kinetic_share | rest_position | soe_band_up | soe_band_down | coast_horizon_s | adapt_gain_per_s | adapt_limit |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in rows.iter().take(15) {
        let e = &r.ecms;
        println!(
            "| {:+.1} % | {:+.1} % | {:.2} | {:?} | {:.2} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.worst,
            r.mean,
            r.worst_cs,
            r.starts,
            r.start_ratio,
            e.penalty_linear,
            e.penalty_cubic,
            e.kinetic_share,
            e.rest_position,
            e.soe_band_up,
            e.soe_band_down,
            e.coast_horizon_s,
            e.adapt_gain_per_s,
            e.adapt_limit
        );
    }
}

/// Drives the four cycles with one parameter set and scores it against the
/// optimum.
fn score(
    base: &TruckSpec,
    engine: &Engine,
    vehicle: &sim_core::vehicle::Vehicle,
    cycles: &[Cycle],
    optimum: &[(f64, u32)],
    ecms: EcmsParams,
) -> Row {
    let mut spec = base.clone();
    spec.ecms = ecms.clone();
    let pt = spec.series(engine, vehicle, ControllerKind::Ecms).unwrap();
    let mut excess = vec![];
    let mut worst_cs: f64 = 0.0;
    let mut starts = vec![];
    let mut start_ratio: f64 = 0.0;
    for (c, (dp_kg, dp_starts)) in cycles.iter().zip(optimum) {
        let out = drive(vehicle, &pt, pt.initial_state(c.speed_mps()[0]), c, false);
        let h = out.metrics.hybrid.as_ref().unwrap();
        excess.push(100.0 * (h.equivalent_fuel_kg / dp_kg - 1.0));
        worst_cs = worst_cs.max((100.0 * h.net_electricity_j / out.ledger.fuel_j).abs());
        starts.push(h.genset_starts);
        start_ratio = start_ratio.max(h.genset_starts as f64 / f64::from((*dp_starts).max(1)));
    }
    Row {
        worst: excess.iter().cloned().fold(f64::MIN, f64::max),
        mean: excess.iter().sum::<f64>() / excess.len() as f64,
        worst_cs,
        starts,
        start_ratio,
        ecms,
    }
}
