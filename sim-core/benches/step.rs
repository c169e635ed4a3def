//! Speed of the simulator: microseconds per simulated second (one step is
//! one second on these cycles) for the conventional truck and the ECMS
//! series hybrid over a 3,600 s cycle, single thread, the hybrid once with
//! the analytic machines and once with the ADVISOR machine maps of
//! `data/components` (MC_AC187, GC_PM63) scaled to the example's sizes. Run with
//! `cargo bench -p sim-core`; it prints the figures docs/performance.md quotes.
//!
//! The 3,600 s cycle is the public UDDS-HDV, Manhattan, CBD truck and EPA
//! transient cycles of the repository's `data/cycles` back to back, cut at
//! 3,600 s. The same cycle resampled to 10 Hz gives the cost per simulated
//! second at the rate of logged data, and the hybrid's fuel and distance
//! missed at both rates (issue #26: at 10 Hz the genset could not start).

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::hint::black_box;
use std::time::Instant;

use sim_core::Engine;
use sim_core::cycle::Cycle;
use sim_core::drive::drive;
use sim_core::machine::MachineMapData;
use sim_core::spec::{ControllerKind, MachineMaps, TruckSpec};
use sim_core::terrain::terrain_by_name;

fn long_cycle() -> Cycle {
    let (mut t, mut v, mut g) = (vec![], vec![], vec![]);
    let mut offset = 0.0;
    for name in ["uddshdv", "manhattan", "cbdtruck", "epa_ph2_transient"] {
        let path = format!("{}/../data/cycles/{name}.csv", env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let mut last = 0.0;
        for (i, line) in text.lines().skip(1).enumerate() {
            let f: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            // The first sample of each later cycle repeats the stop that
            // ended the one before.
            if i == 0 && !t.is_empty() {
                continue;
            }
            if offset + f[0] > 3600.0 {
                break;
            }
            t.push(offset + f[0]);
            v.push(f[1]);
            g.push(f[2]);
            last = f[0];
        }
        offset += last;
    }
    Cycle::new(t, v, g, terrain_by_name("hard_road").unwrap()).unwrap()
}

fn machine_map(name: &str) -> MachineMapData {
    let path = format!(
        "{}/../data/components/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    toml::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// Median wall time of `runs` calls of `f`, after a warm-up.
fn median_s(runs: usize, mut f: impl FnMut()) -> f64 {
    for _ in 0..3 {
        f();
    }
    let mut times: Vec<f64> = (0..runs)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[runs / 2]
}

fn main() {
    // `cargo bench` passes `--bench`; `cargo test --benches` passes nothing
    // and only wants to know the bench runs.
    let quick = !std::env::args().any(|a| a == "--bench");
    let runs = if quick { 1 } else { 41 };
    let spec: TruckSpec = toml::from_str(include_str!("../../examples/fmtv.toml")).unwrap();
    let engine = Engine::default_diesel();
    let vehicle = spec.vehicle(&engine).unwrap();
    let conventional = spec.conventional(&engine).unwrap();
    let series = spec
        .series(&engine, &vehicle, ControllerKind::Ecms)
        .unwrap();
    let mut mapped_spec = spec.clone();
    mapped_spec.series.motor_map_file = Some("mc_ac187.toml".into());
    mapped_spec.series.generator_map_file = Some("gc_pm63.toml".into());
    let maps = MachineMaps {
        motor: Some(machine_map("mc_ac187")),
        generator: Some(machine_map("gc_pm63")),
    };
    let mapped = mapped_spec
        .series_with_maps(&engine, &maps, &vehicle, ControllerKind::Ecms)
        .unwrap();
    let cycle = long_cycle();
    let steps = (cycle.len() - 1) as f64;
    println!("cycle: {} steps over {} s", steps, cycle.duration_s());

    let conv_s = median_s(runs, || {
        black_box(drive(&vehicle, &conventional, (), black_box(&cycle), false));
    });
    let series_s = median_s(runs, || {
        let state = series.initial_state(0.0);
        black_box(drive(&vehicle, &series, state, black_box(&cycle), false));
    });
    let mapped_s = median_s(runs, || {
        let state = mapped.initial_state(0.0);
        black_box(drive(&vehicle, &mapped, state, black_box(&cycle), false));
    });
    // The same cycle sampled at 10 Hz: the cost per simulated second, and
    // whether the run is the same drive (fuel and distance missed).
    let fine = cycle.resampled(10).unwrap();
    let fine_runs = runs.div_ceil(4);
    let per_sim_s = |secs: f64| secs / fine.duration_s() * 1e6;
    let conv_fine_s = median_s(fine_runs, || {
        black_box(drive(&vehicle, &conventional, (), black_box(&fine), false));
    });
    let series_fine_s = median_s(fine_runs, || {
        let state = series.initial_state(0.0);
        black_box(drive(&vehicle, &series, state, black_box(&fine), false));
    });
    let series_fine = drive(&vehicle, &series, series.initial_state(0.0), &fine, false);
    let series_coarse = drive(&vehicle, &series, series.initial_state(0.0), &cycle, false);
    let build_s = median_s(runs, || {
        black_box(
            spec.series(&engine, &vehicle, ControllerKind::Ecms)
                .unwrap(),
        );
    });
    println!(
        "conventional truck:         {:.3} us per simulated second ({:.2} ms per cycle)",
        conv_s / steps * 1e6,
        conv_s * 1e3
    );
    println!(
        "series hybrid with ECMS:    {:.3} us per simulated second ({:.2} ms per cycle)",
        series_s / steps * 1e6,
        series_s * 1e3
    );
    println!(
        "series hybrid, map machines: {:.3} us per simulated second ({:.2} ms per cycle)",
        mapped_s / steps * 1e6,
        mapped_s * 1e3
    );
    println!(
        "at 10 Hz: conventional {:.3} us, series hybrid with ECMS {:.3} us per simulated second",
        per_sim_s(conv_fine_s),
        per_sim_s(series_fine_s)
    );
    for (hz, out) in [(1, &series_coarse), (10, &series_fine)] {
        println!(
            "  hybrid at {hz:2} Hz: {:.3} kg fuel, {:.2} % of the distance missed",
            out.metrics.fuel_kg, out.metrics.distance_error_pct
        );
    }
    println!(
        "building a hybrid design (genset optimum included): {:.3} ms",
        build_s * 1e3
    );
}
