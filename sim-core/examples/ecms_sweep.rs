//! How the ECMS's default parameters were chosen: a grid over the penalty's
//! slopes, the rest position and kinetic share of the target, the bands of
//! its hysteresis and the horizon, scored by the worst and the mean excess
//! of charge-corrected fuel over the dynamic-programming optimum on the four
//! urban public cycles, with the example FMTV (`examples/fmtv.toml`). One
//! parameter set for every cycle: no per-cycle tuning. The optimum starts
//! from the SOE the ECMS rests at, so it is solved once per rest position.
//! Run with `cargo run --release -p sim-core --example ecms_sweep`.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a developer's example over the repository's own data"
)]

mod public_cycles;

use public_cycles::cycle;
use sim_core::Engine;
use sim_core::control::EcmsParams;
use sim_core::cycle::Cycle;
use sim_core::drive::drive;
use sim_core::optimal::{DpGrid, optimal_drive};
use sim_core::spec::{ControllerKind, TruckSpec};

const CYCLES: [&str; 4] = ["uddshdv", "manhattan", "cbdtruck", "epa_ph2_transient"];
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
    let cycles: Vec<Cycle> = CYCLES.iter().map(|n| cycle(n)).collect();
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
        let optimum: Vec<(f64, u32)> = cycles
            .iter()
            .map(|c| {
                let (_, out) = optimal_drive(&vehicle, &reference, c, DpGrid::DEFAULT, false);
                let h = out.metrics.hybrid.as_ref().unwrap();
                (h.equivalent_fuel_kg, h.genset_starts)
            })
            .collect();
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
    // The defaults are the first set that keeps every cycle within J2711's
    // 1 % and starts the genset at most twice as often as the optimum.
    if let Some(chosen) = rows
        .iter()
        .find(|r| r.worst_cs <= 1.0 && r.start_ratio <= 2.0)
    {
        println!(
            "chosen (least worst excess, charge-sustaining, at most twice the optimum's starts): {:?}\n",
            chosen.ecms
        );
    }
    println!(
        "| worst over DP | mean over DP | worst net storage, % of fuel | starts | most starts over DP's | penalty_linear | penalty_cubic | kinetic_share | rest_position | soe_band_up | soe_band_down | coast_horizon_s |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in rows.iter().take(15) {
        let e = &r.ecms;
        println!(
            "| {:+.1} % | {:+.1} % | {:.2} | {:?} | {:.2} | {} | {} | {} | {} | {} | {} | {} |",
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
            e.coast_horizon_s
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
