//! How the ECMS's default parameters were chosen: a grid over the penalty's
//! slopes, the recovered share and the horizon, scored by the worst and the
//! mean excess of charge-corrected fuel over the dynamic-programming
//! optimum on the four urban public cycles, with the example FMTV
//! (`examples/fmtv.toml`). One parameter set for every cycle: no per-cycle
//! tuning. Run with `cargo run --release -p sim-core --example ecms_sweep`.

mod public_cycles;

use public_cycles::cycle;
use sim_core::Engine;
use sim_core::control::EcmsParams;
use sim_core::cycle::Cycle;
use sim_core::drive::drive;
use sim_core::optimal::{DpGrid, optimal_drive};
use sim_core::spec::{ControllerKind, TruckSpec};

const CYCLES: [&str; 4] = ["uddshdv", "manhattan", "cbdtruck", "epa_ph2_transient"];

fn main() {
    let base: TruckSpec = toml::from_str(include_str!("../../examples/fmtv.toml")).unwrap();
    let engine = Engine::default_diesel();
    let vehicle = base.vehicle(&engine).unwrap();
    let cycles: Vec<Cycle> = CYCLES.iter().map(|n| cycle(n)).collect();
    let reference = base
        .series(&engine, &vehicle, ControllerKind::Ecms)
        .unwrap();
    let optimum: Vec<f64> = cycles
        .iter()
        .map(|c| {
            let (_, out) = optimal_drive(&vehicle, &reference, c, DpGrid::DEFAULT, false);
            out.metrics.hybrid.as_ref().unwrap().equivalent_fuel_kg
        })
        .collect();
    let d = EcmsParams::default();
    let mut rows = vec![];
    for penalty_linear in [1.0, 2.0, 4.0] {
        for penalty_cubic in [1.0, 2.0, 4.0, 8.0] {
            for recovered_share in [0.0, 0.3] {
                for coast_horizon_s in [5.0, 10.0] {
                    for rest_position in [0.6, 0.7] {
                        let ecms = EcmsParams {
                            penalty_linear,
                            penalty_cubic,
                            recovered_share,
                            coast_horizon_s,
                            rest_position,
                            ..d.clone()
                        };
                        let mut spec = base.clone();
                        spec.ecms = ecms.clone();
                        let pt = spec
                            .series(&engine, &vehicle, ControllerKind::Ecms)
                            .unwrap();
                        let mut excess = vec![];
                        let mut worst_cs: f64 = 0.0;
                        let mut starts = vec![];
                        for (c, dp) in cycles.iter().zip(&optimum) {
                            let out =
                                drive(&vehicle, &pt, pt.initial_state(c.speed_mps()[0]), c, false);
                            let h = out.metrics.hybrid.as_ref().unwrap();
                            excess.push(100.0 * (h.equivalent_fuel_kg / dp - 1.0));
                            worst_cs = worst_cs
                                .max((100.0 * h.net_electricity_j / out.ledger.fuel_j).abs());
                            starts.push(h.genset_starts);
                        }
                        let worst = excess.iter().cloned().fold(f64::MIN, f64::max);
                        let mean = excess.iter().sum::<f64>() / excess.len() as f64;
                        rows.push((worst, mean, worst_cs, starts, ecms));
                    }
                }
            }
        }
    }
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    // The defaults are the first set that keeps every cycle within J2711's
    // 1 %.
    if let Some(chosen) = rows.iter().find(|r| r.2 <= 1.0) {
        println!(
            "chosen (least worst excess, charge-sustaining): {:?}\n",
            chosen.4
        );
    }
    println!(
        "| worst over DP | mean over DP | worst net storage, % of fuel | starts | penalty_linear | penalty_cubic | recovered_share | coast_horizon_s | rest_position |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (worst, mean, cs, starts, e) in rows.iter().take(15) {
        println!(
            "| {worst:+.1} % | {mean:+.1} % | {cs:.2} | {starts:?} | {} | {} | {} | {} | {} |",
            e.penalty_linear,
            e.penalty_cubic,
            e.recovered_share,
            e.coast_horizon_s,
            e.rest_position
        );
    }
}
