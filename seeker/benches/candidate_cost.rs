//! What one FMTV candidate costs, and where it goes: for the paper's space
//! (`examples/fmtv-space.toml`) it times making the evaluator (files read,
//! mission cycles built), then, for a few candidates, each test's time
//! steps, calls of the powertrain's step solver and force limits, and time;
//! and last the CPU time of evaluating every candidate of the space once on
//! one thread, the figure docs/performance.md quotes per candidate. Run with
//! `cargo bench -p seeker --bench candidate_cost`.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::path::Path;
use std::time::Instant;

use seeker_model::design::Value;
use seeker_model::evaluate::{CandidateProfile, Evaluator};
use seeker_model::space::Space;

/// CPU seconds (user + system) of this process, from /proc.
fn cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").expect("/proc/self/stat");
    let rest = &stat[stat.rfind(')').expect("stat line") + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().expect("utime") + f[12].parse::<f64>().expect("stime");
    ticks / 100.0
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

fn design_text(design: &[(&'static str, Value)]) -> String {
    design
        .iter()
        .map(|(n, v)| match v {
            Value::Number(x) => format!("{n}={x}"),
            Value::Text(t) => format!("{n}={t}"),
        })
        .collect::<Vec<_>>()
        .join(",")
}

fn main() {
    let quick = !std::env::args().any(|a| a == "--bench");
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/fmtv-space.toml"
    ));
    let space = Space::load(path).expect("the example space");
    let started = Instant::now();
    let evaluator = Evaluator::new(&space).expect("the example evaluator");
    println!(
        "evaluator (vehicle, maps, two mission cycles built): {:.1} ms",
        1e3 * started.elapsed().as_secs_f64()
    );

    let n = space.size();
    // The first candidate, one from the middle and the last: an
    // ultracapacitor and a NiMH design, small and large.
    let picks = [0, n / 2, n - 1];
    let runs = if quick { 1 } else { 15 };
    for &index in &picks {
        let c = space.candidate(index).expect("a candidate of the space");
        let design = c.design;
        let expected = evaluator.evaluate(&design).expect("evaluates");
        println!();
        println!("candidate {index}: {}", design_text(&design));
        for baseline in [true, false] {
            let profiles: Vec<CandidateProfile> = (0..runs)
                .map(|_| evaluator.profile(&design, baseline).expect("profiles"))
                .collect();
            for p in &profiles {
                assert!(
                    p.metrics.len() == expected.len()
                        && p.metrics
                            .iter()
                            .all(|(k, v)| expected[k].to_bits() == v.to_bits()),
                    "profiling must not change the metrics"
                );
            }
            println!(
                "  {}",
                if baseline {
                    "as before (feasibility by full step solves, acceleration runs solved to the end):"
                } else {
                    "now:"
                }
            );
            let build = median(profiles.iter().map(|p| p.build_s).collect());
            println!(
                "    build (components; the genset line is shared once built): {:.3} ms",
                1e3 * build
            );
            println!(
                "    {:<14} {:>6} {:>7} {:>7} {:>9} {:>8} {:>9} {:>8} {:>8}",
                "test",
                "steps",
                "solved",
                "steps/",
                "step",
                "limits",
                "top-speed",
                "feasible",
                "ms"
            );
            println!(
                "    {:<14} {:>6} {:>7} {:>7} {:>9} {:>8} {:>9} {:>8} {:>8}",
                "", "", "", "solve", "calls", "calls", "calls", "checks", ""
            );
            let mut total = build;
            for (k, t) in profiles[0].tests.iter().enumerate() {
                let ms = 1e3 * median(profiles.iter().map(|p| p.tests[k].time_s).collect());
                total += ms / 1e3;
                println!(
                    "    {:<14} {:>6} {:>7} {:>7.1} {:>9} {:>8} {:>9} {:>8} {:>8.3}",
                    t.name,
                    t.time_steps,
                    t.solved_steps,
                    t.step_calls as f64 / t.solved_steps.max(1) as f64,
                    t.step_calls,
                    t.max_force_calls,
                    t.sustained_force_calls,
                    t.feasibility_calls,
                    ms
                );
            }
            println!("    whole candidate: {:.3} ms", 1e3 * total);
        }
    }

    // Every candidate once, one thread: the CPU a worker spends on the
    // space's simulations.
    let limit = if quick { 10 } else { n };
    let cpu0 = cpu_s();
    let wall0 = Instant::now();
    let mut ok = 0u64;
    for index in 0..limit {
        let c = space.candidate(index).expect("a candidate of the space");
        if std::hint::black_box(evaluator.evaluate(&c.design)).is_ok() {
            ok += 1;
        }
    }
    let wall = wall0.elapsed().as_secs_f64();
    let cpu = cpu_s() - cpu0;
    println!();
    println!(
        "all {limit} candidates, one thread: {wall:.2} s wall, {cpu:.2} s CPU, {:.2} ms CPU a candidate ({ok} evaluated)",
        1e3 * cpu / limit as f64
    );
}
