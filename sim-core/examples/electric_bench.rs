//! Measures the per-call cost of the electric hot-loop functions
//! (`Machine::operate`, `Ress::step`) and prints figures; run with
//! `cargo run --release -p sim-core --example electric_bench`.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a developer's example over the repository's own data"
)]

use std::hint::black_box;
use std::time::Instant;

use sim_core::machine::Machine;
use sim_core::ress::{NimhCell, Ress, UltracapCell};

const N: usize = 10_000_000;

fn per_call_ns(label: &str, mut f: impl FnMut(usize) -> f64) {
    let start = Instant::now();
    let mut acc = 0.0;
    for i in 0..N {
        acc += f(i);
    }
    let ns = start.elapsed().as_secs_f64() * 1e9 / N as f64;
    println!(
        "{label:<32} {ns:7.2} ns/call   (checksum {:.3e})",
        black_box(acc)
    );
}

fn main() {
    let motor = Machine::traction_motor(748.0).expect("valid motor");
    let generator = Machine::generator(285_000.0).expect("valid generator");
    per_call_ns("Machine::operate (motor)", |i| {
        let w = black_box(10.0 + (i % 600) as f64);
        let t = black_box(-700.0 + (i % 1400) as f64);
        motor.operate(w, t).dc_power_w
    });
    per_call_ns("Machine::operate (generator)", |i| {
        let w = black_box(63.0 + (i % 150) as f64);
        generator.operate(w, black_box(-2000.0)).dc_power_w
    });
    let uc = Ress::ultracapacitor(UltracapCell::default(), 250, 3).expect("valid pack");
    let mut e = uc.stored_at_soe(0.6);
    per_call_ns("Ress::step (ultracapacitor)", |i| {
        let p = black_box(if i % 2 == 0 { 2e5 } else { -2e5 });
        let s = uc.step(e, p, 1.0);
        e = s.stored_after_j;
        s.loss_w
    });
    let nimh = Ress::nimh(NimhCell::default(), 300, 2).expect("valid pack");
    let mut e = nimh.stored_at_soe(0.5);
    per_call_ns("Ress::step (NiMH)", |i| {
        let p = black_box(if i % 2 == 0 { 5e4 } else { -5e4 });
        let s = nimh.step(e, p, 1.0);
        e = s.stored_after_j;
        s.loss_w
    });
}
