//! Enumerating a 1,000,000-candidate design space into a SQLite job table:
//! the wall time and the process's peak resident memory. Run with
//! `cargo bench -p seeker --bench enumerate`; targets: at most 10 s and
//! 200 MB.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::time::Instant;

use seeker_model::space::Space;
use seeker_store::{AnyStore, RunMeta, Store};

/// Peak resident set size of this process, from Linux's /proc.
fn peak_rss_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn main() {
    let quick = !std::env::args().any(|a| a == "--bench");
    let dir = std::env::temp_dir().join(format!("seeker-enumerate-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let vehicle = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/fmtv.toml");
    // 100 axle ratios x 10 motors x 10 string counts x 10 engine/generator
    // pairs x 10 cell resistances = 1,000,000 (10,000 in a quick check).
    let axles = if quick { 1 } else { 100 };
    let text = format!(
        r#"
vehicle = "{vehicle}"
powertrain = "series"

[variables]
axle_ratio = {{ start = 8.0, stop = {stop}, step = 0.03 }}
motor_peak_torque_nm = {{ start = 700, stop = 1150, step = 50 }}
storage_parallel = {{ start = 1, stop = 10, step = 1 }}
storage_type = ["ultracapacitor"]

[[coupled]]
engine_hp = [280, 290, 300, 310, 320, 330, 340, 350, 360, 370]
generator_kw = [240, 250, 260, 270, 280, 290, 300, 310, 320, 330]

[branch.storage_type.ultracapacitor]
cell_resistance_ohm = {{ start = 5e-4, stop = 1.4e-3, step = 1e-4 }}

[[tests]]
name = "grade60"
kind = "accel"
grade_pct = 60

[objectives]
criteria = ["grade60.top_speed_mph:max"]
"#,
        stop = 8.0 + 0.03 * (axles as f64 - 1.0) + 0.001,
    );
    let space_path = dir.join("space.toml");
    std::fs::write(&space_path, &text).unwrap();
    let space = Space::load(&space_path).unwrap();
    let expected = if quick { 10_000 } else { 1_000_000 };
    assert_eq!(space.size(), expected);

    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    let db = format!("sqlite://{}", dir.join("jobs.db").display());
    let started = Instant::now();
    runtime.block_on(async {
        let store = AnyStore::open(&db).await.unwrap();
        store
            .init_run(
                &RunMeta {
                    space_digest: "bench".into(),
                    spec: String::new(),
                    tests: vec!["grade60".into()],
                    metric_names: vec![],
                },
                0,
            )
            .await
            .unwrap();
        seeker::run::enumerate(&store, &space).await.unwrap();
        let counts = store.counts().await.unwrap();
        assert_eq!(counts.pending, expected);
    });
    let secs = started.elapsed().as_secs_f64();
    println!(
        "enumerated {expected} candidates into SQLite in {secs:.2} s ({:.0} per s); peak resident memory {:.1} MB",
        expected as f64 / secs,
        peak_rss_mb().unwrap_or(f64::NAN)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
