//! The README's benchmark table of the series hybrid's energy management:
//! for every public cycle in `data/cycles`, the fuel of the conventional
//! truck, and the fuel, charge-corrected fuel, genset starts and SOE swing of
//! the thermostat, the ECMS and the dynamic-programming optimum, on the
//! example FMTV (`examples/fmtv.toml`). Run with
//! `cargo run --release -p sim-core --example hybrid_table`.

use sim_core::Engine;
use sim_core::cycle::Cycle;
use sim_core::drive::{DriveOutcome, drive};
use sim_core::optimal::{DpGrid, optimal_drive};
use sim_core::spec::{ControllerKind, TruckSpec};
use sim_core::terrain::terrain_by_name;

const CYCLES: [&str; 5] = [
    "uddshdv",
    "manhattan",
    "cbdtruck",
    "epa_ph2_transient",
    "epa_ph2_urban_55mph",
];

fn cycle(name: &str) -> Cycle {
    let path = format!("{}/../data/cycles/{name}.csv", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let (mut t, mut v, mut g) = (vec![], vec![], vec![]);
    for line in text.lines().skip(1) {
        let f: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        t.push(f[0]);
        v.push(f[1]);
        g.push(f[2]);
    }
    Cycle::new(t, v, g, terrain_by_name("hard_road").unwrap()).unwrap()
}

fn row(out: &DriveOutcome) -> String {
    let h = out.metrics.hybrid.as_ref().unwrap();
    let fuel_j = out.ledger.fuel_j;
    format!(
        "{:.3} kg ({:.3} eq), {} starts, net storage {:+.2} % of fuel",
        out.metrics.fuel_kg,
        h.equivalent_fuel_kg,
        h.genset_starts,
        100.0 * h.net_electricity_j / fuel_j
    )
}

fn main() {
    let spec: TruckSpec = toml::from_str(include_str!("../../examples/fmtv.toml")).unwrap();
    let skip_dp = std::env::var("SKIP_DP").is_ok();
    let engine = Engine::default_diesel();
    let vehicle = spec.vehicle(&engine).unwrap();
    let conventional = spec.conventional(&engine).unwrap();
    let ecms = spec.series(&engine, &vehicle, ControllerKind::Ecms).unwrap();
    let thermostat = spec
        .series(&engine, &vehicle, ControllerKind::Thermostat)
        .unwrap();
    for name in CYCLES {
        let c = cycle(name);
        let conv = drive(&vehicle, &conventional, (), &c, false);
        let e = drive(&vehicle, &ecms, ecms.initial_state(c.speed_mps()[0]), &c, false);
        let t = drive(
            &vehicle,
            &thermostat,
            thermostat.initial_state(c.speed_mps()[0]),
            &c,
            false,
        );
        let started = std::time::Instant::now();
        println!("{name}: conventional {:.3} kg", conv.metrics.fuel_kg);
        if !skip_dp {
        let (policy, dp) = optimal_drive(&vehicle, &ecms, &c, DpGrid::DEFAULT, false);
        let dp_s = started.elapsed().as_secs_f64();
        println!("  dp         {} ({} points x {} speed classes, {dp_s:.1} s)", row(&dp), policy.grid().soe_points, policy.speed_classes());
        }
        println!("  thermostat {}", row(&t));
        println!("  ecms       {}", row(&e));
    }
}
