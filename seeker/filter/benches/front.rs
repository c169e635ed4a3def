//! Speed benchmark of the Filter: generates, with a fixed seed, points in 4 minimized criteria
//! in three families (uniform in the unit cube, a simplex with noise, exactly on a simplex),
//! streams each through the incremental archive one point at a time, runs the batch path on
//! the same points, and prints seconds and survivors per family.
//!
//! Environment: `FILTER_BENCH_N` (points per family, default 1,000,000) and
//! `FILTER_BENCH_WRITE=DIR` to also write each family as `DIR/<family>.npy` (little-endian
//! f64, n x 4) for `bench/compare.py`, which times the Python libraries on the same points;
//! `FILTER_BENCH_FAMILIES=uniform,simplex` to run only some families and
//! `FILTER_BENCH_NOISE` to change the noise of the noisy simplex.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::io::Write;
use std::time::Instant;

use seeker_filter::{Archive, Criteria, Criterion, pareto_front};

const K: usize = 4;
const SEED: u64 = 0x5EE6_E7F1_17E2_2026;
/// Half-width of the noise added to simplex points; chosen so that about 18 % of 1,000,000
/// points survive.
const NOISE: f64 = 0.019;

/// splitmix64: tiny, fast and fully reproducible across platforms and crate versions.
struct SplitMix(u64);

impl SplitMix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1) with 53 random bits.
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in (0, 1], safe for a logarithm.
    fn unit_open(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// A point uniform on the simplex sum = 1 (a flat Dirichlet sample).
fn simplex(rng: &mut SplitMix, out: &mut [f64]) {
    let mut s = 0.0;
    for o in out.iter_mut() {
        *o = -rng.unit_open().ln();
        s += *o;
    }
    for o in out.iter_mut() {
        *o /= s;
    }
}

fn family(name: &str, n: usize, noise: f64) -> Vec<f64> {
    let mut rng = SplitMix(SEED ^ name.len() as u64);
    let mut pts = vec![0.0; n * K];
    for p in pts.chunks_exact_mut(K) {
        match name {
            "uniform" => p.iter_mut().for_each(|x| *x = rng.unit()),
            "noisy_simplex" => {
                simplex(&mut rng, p);
                p.iter_mut()
                    .for_each(|x| *x += noise * (2.0 * rng.unit() - 1.0));
            }
            _ => simplex(&mut rng, p),
        }
    }
    pts
}

fn write_npy(path: &std::path::Path, pts: &[f64], n: usize) -> std::io::Result<()> {
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({n}, {K}), }}");
    // The magic, version, header length and header are padded to a multiple of 64 bytes.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    f.write_all(b"\x93NUMPY\x01\x00")?;
    f.write_all(&(header.len() as u16).to_le_bytes())?;
    f.write_all(header.as_bytes())?;
    for x in pts {
        f.write_all(&x.to_le_bytes())?;
    }
    f.flush()
}

/// CPU time of this thread in seconds, from the kernel's scheduler statistics; the machine is
/// shared, so CPU time is reported beside wall time as the figure least disturbed by others.
fn cpu_s() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| {
            s.split_whitespace()
                .next()
                .and_then(|x| x.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

fn main() {
    let n: usize = std::env::var("FILTER_BENCH_N")
        .ok()
        .and_then(|s| s.replace('_', "").parse().ok())
        .unwrap_or(1_000_000);
    let noise: f64 = std::env::var("FILTER_BENCH_NOISE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(NOISE);
    let families: Vec<String> = std::env::var("FILTER_BENCH_FAMILIES")
        .map(|s| s.split(',').map(str::to_string).collect())
        .unwrap_or_else(|_| vec!["uniform".into(), "noisy_simplex".into(), "simplex".into()]);
    let write_dir = std::env::var_os("FILTER_BENCH_WRITE").map(std::path::PathBuf::from);
    let criteria = Criteria::new(
        (0..K)
            .map(|i| Criterion::minimize(format!("f{i}")))
            .collect(),
    )
    .expect("four named criteria are valid");
    let ids: Vec<u64> = (0..n as u64).collect();
    println!("{n} points per family, {K} minimized criteria, seed {SEED:#x}");
    println!(
        "{:<14} {:>10} {:>8} {:>14} {:>12} {:>10} {:>10}",
        "family", "survivors", "share", "incremental_s", "batch_s", "inc_cpu_s", "batch_cpu_s"
    );
    for name in families.iter().map(String::as_str) {
        let pts = family(name, n, noise);
        if let Some(dir) = &write_dir {
            let path = dir.join(format!("{name}.npy"));
            write_npy(&path, &pts, n).expect("the points file can be written");
        }
        let (start, cpu0) = (Instant::now(), cpu_s());
        let mut archive = Archive::new(criteria.clone());
        for (id, p) in pts.chunks_exact(K).enumerate() {
            archive
                .insert(id as u64, p)
                .expect("generated points are finite");
        }
        let (inc_s, inc_cpu) = (start.elapsed().as_secs_f64(), cpu_s() - cpu0);
        let (start, cpu0) = (Instant::now(), cpu_s());
        let front = pareto_front(&criteria, &ids, &pts).expect("generated points are finite");
        let (batch_s, batch_cpu) = (start.elapsed().as_secs_f64(), cpu_s() - cpu0);
        // Both paths must agree; a benchmark of a wrong answer is worthless.
        assert_eq!(
            archive.ids(),
            front.iter().map(|&i| i as u64).collect::<Vec<_>>()
        );
        println!(
            "{:<14} {:>10} {:>7.1}% {:>14.3} {:>12.3} {:>10.3} {:>10.3}",
            name,
            front.len(),
            100.0 * front.len() as f64 / n as f64,
            inc_s,
            batch_s,
            inc_cpu,
            batch_cpu
        );
    }
}
