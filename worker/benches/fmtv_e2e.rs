//! The paper's FMTV design space end to end: `seeker start` serving remote
//! workers only, two `worker` processes of one thread each, on loopback.
//! Prints the wall time and each process's CPU time, so the seeker's own
//! share can be compared with the workers'. Run with
//! `cargo bench -p worker --bench fmtv_e2e` (it needs the seeker binary:
//! `cargo build --release -p seeker` first).

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod proc_stats;

use proc_stats::cpu_s;

const WORKER: &str = env!("CARGO_BIN_EXE_worker");

fn main() {
    if !std::env::args().any(|a| a == "--bench") {
        // `cargo test --benches` only checks that the bench builds.
        return;
    }
    let seeker = Path::new(WORKER).with_file_name("seeker");
    assert!(
        seeker.exists(),
        "build the seeker first: cargo build --release -p seeker"
    );
    let dir = std::env::temp_dir().join(format!("seeker-fmtv-e2e-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let examples = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../examples"));
    for entry in std::fs::read_dir(&examples).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            std::fs::copy(&p, dir.join(p.file_name().unwrap())).unwrap();
        }
    }
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let started = Instant::now();
    let mut s: Child = Command::new(&seeker)
        .args([
            "start",
            "--space",
            dir.join("fmtv-space.toml").to_str().unwrap(),
            "--quiet",
        ])
        .args([
            "--listen",
            &format!("127.0.0.1:{port}"),
            "--http",
            "127.0.0.1:0",
            "--local-workers",
            "0",
        ])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut workers: Vec<Child> = (0..2)
        .map(|_| {
            Command::new(WORKER)
                .args([
                    "--seeker",
                    &format!("http://127.0.0.1:{port}"),
                    "--threads",
                    "1",
                ])
                .stderr(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut last = [0.0f64; 3];
    loop {
        for (i, pid) in std::iter::once(s.id())
            .chain(workers.iter().map(Child::id))
            .enumerate()
        {
            if let Some(c) = cpu_s(pid) {
                last[i] = c;
            }
        }
        if s.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let wall = started.elapsed().as_secs_f64();
    for w in &mut workers {
        let _ = w.wait();
    }
    let out = s.wait_with_output().unwrap();
    let summary = String::from_utf8_lossy(&out.stdout)
        .lines()
        .last()
        .unwrap_or("")
        .to_string();
    let workers_cpu = last[1] + last[2];
    println!("FMTV space end to end: {wall:.1} s wall; {summary}");
    println!(
        "CPU: seeker {:.2} s, workers {:.2} s ({:.2} + {:.2}); the seeker's share is {:.1} % of the workers'",
        last[0],
        workers_cpu,
        last[1],
        last[2],
        100.0 * last[0] / workers_cpu.max(1e-9)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
