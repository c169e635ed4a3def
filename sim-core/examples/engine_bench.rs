//! Bench binary for the engine's per-step functions: prints nanoseconds per
//! call of `fuel_rate_kgps` and `max_torque_nm` for the Willans default and a
//! tabulated map, and the figures of the default engine. Run with
//! `cargo run --release -p sim-core --example engine_bench`.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a developer's example over the repository's own data"
)]

use std::hint::black_box;
use std::time::Instant;

use sim_core::{Engine, EngineMapData};

const FC_CI246: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../data/components/fc_ci246.toml"
));

/// Operating points spread over and beyond the map, so that every branch
/// (cut-off, clamping, interpolation cells) is exercised.
fn points(n: usize) -> Vec<(f64, f64)> {
    let mut x: u64 = 0x2545_f491_4f6c_dd1d;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let a = (x >> 11) as f64 / (1u64 << 53) as f64;
            let b = ((x >> 3) & 0xffff) as f64 / 65536.0;
            (40.0 + 190.0 * a, -300.0 + 2200.0 * b)
        })
        .collect()
}

fn time_ns(label: &str, pts: &[(f64, f64)], f: impl Fn(f64, f64) -> f64) {
    let reps = 200;
    let start = Instant::now();
    let mut acc = 0.0;
    for _ in 0..reps {
        for &(w, t) in pts {
            acc += f(black_box(w), black_box(t));
        }
    }
    let ns = start.elapsed().as_nanos() as f64 / (reps * pts.len()) as f64;
    black_box(acc);
    println!("{label:<40} {ns:7.2} ns/call");
}

fn main() {
    let data: EngineMapData = toml::from_str(FC_CI246).expect("fc_ci246.toml parses");
    let willans = Engine::default_diesel();
    let table = Engine::from_map_data(&data).expect("fc_ci246 loads");
    let pts = points(10_000);
    for (name, e) in [("willans default", &willans), ("fc_ci246 table", &table)] {
        time_ns(&format!("{name}: fuel_rate_kgps"), &pts, |w, t| {
            e.fuel_rate_kgps(w, t)
        });
        time_ns(&format!("{name}: max_torque_nm"), &pts, |w, _| {
            e.max_torque_nm(w)
        });
        time_ns(
            &format!("{name}: closed_throttle_torque_nm"),
            &pts,
            |w, _| e.closed_throttle_torque_nm(w),
        );
    }
    for (name, e) in [("willans default", &willans), ("fc_ci246 table", &table)] {
        println!(
            "{name}: {:.2} kW at {:.0} rpm, idle fuel {:.3} g/s, full-load fuel at 1700 rpm {:.2} g/s, mass {:.1} kg, inertia {:.3} kg·m², stroke {:.4} m",
            e.max_power_w() / 1e3,
            e.speed_at_max_power_radps() * 30.0 / std::f64::consts::PI,
            e.fuel_rate_kgps(e.idle_speed_radps(), 0.0) * 1e3,
            {
                let w = 1700.0 * std::f64::consts::PI / 30.0;
                e.fuel_rate_kgps(w, e.max_torque_nm(w)) * 1e3
            },
            e.mass_kg(),
            e.inertia_kgm2(),
            e.stroke_m(),
        );
    }
}
