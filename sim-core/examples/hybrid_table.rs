//! The benchmark table of the series hybrid's energy management in
//! docs/validation.md:
//! for every public cycle in `data/cycles`, the fuel of the conventional
//! truck, and the fuel, charge-corrected fuel, genset starts and SOE swing of
//! the thermostat, the ECMS and the dynamic-programming optimum, on the
//! example FMTV (`examples/fmtv.toml`). Run with
//! `cargo run --release -p sim-core --example hybrid_table`.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a developer's example over the repository's own data"
)]

mod public_cycles;

use public_cycles::{OTHER, TEST_URBAN, TUNING, cycle};
use sim_core::Engine;
use sim_core::drive::{DriveOutcome, drive};
use sim_core::optimal::{DpGrid, optimal_drive};
use sim_core::spec::{ControllerKind, TruckSpec};

/// Charge-corrected fuel, starts and net storage energy over fuel energy
/// (SAE J2711's charge-sustaining measure).
fn hybrid(out: &DriveOutcome) -> (f64, u32, f64) {
    let h = out.metrics.hybrid.as_ref().expect("hybrid metrics");
    (
        h.equivalent_fuel_kg,
        h.genset_starts,
        100.0 * h.net_electricity_j / out.ledger.fuel_j,
    )
}

fn main() {
    let spec: TruckSpec = toml::from_str(include_str!("../../examples/fmtv.toml")).unwrap();
    let engine = Engine::default_diesel();
    let vehicle = spec.vehicle(&engine).unwrap();
    let conventional = spec.conventional(&engine).unwrap();
    let ecms = spec
        .series(&engine, &vehicle, ControllerKind::Ecms)
        .unwrap();
    let thermostat = spec
        .series(&engine, &vehicle, ControllerKind::Thermostat)
        .unwrap();
    println!(
        "| cycle | set | conventional kg | thermostat kg (starts) | ECMS kg (starts) | DP kg (starts) | ECMS over DP | ECMS net storage, % of fuel energy |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let mut dp_grid = None;
    let sets = [
        ("tuning", &TUNING[..]),
        ("test", &TEST_URBAN[..]),
        ("other", &OTHER[..]),
    ];
    for (set, name) in sets
        .iter()
        .flat_map(|(set, names)| names.iter().map(move |n| (*set, *n)))
    {
        let c = cycle(name);
        let conv = drive(&vehicle, &conventional, (), &c, false);
        let e = hybrid(&drive(
            &vehicle,
            &ecms,
            ecms.initial_state(c.speed_mps()[0]),
            &c,
            false,
        ));
        let t = hybrid(&drive(
            &vehicle,
            &thermostat,
            thermostat.initial_state(c.speed_mps()[0]),
            &c,
            false,
        ));
        let (policy, dp_out) = optimal_drive(&vehicle, &ecms, &c, DpGrid::DEFAULT, false);
        let dp = hybrid(&dp_out);
        dp_grid = Some((policy.grid().soe_points, policy.speed_classes()));
        println!(
            "| {name} | {set} | {:.3} | {:.3} ({}) | {:.3} ({}) | {:.3} ({}) | {:+.1} % | {:+.2} |",
            conv.metrics.fuel_kg,
            t.0,
            t.1,
            e.0,
            e.1,
            dp.0,
            dp.1,
            100.0 * (e.0 / dp.0 - 1.0),
            e.2
        );
    }
    if let Some((points, classes)) = dp_grid {
        println!(
            "\nDP grid: {points} points of stored energy across the SOE window x {classes} genset states (off and each shaft speed of the genset line)"
        );
    }
}
