//! A study at scale, end to end: a finer-gridded FMTV space (the variables
//! of `examples/fmtv-space.toml`, about 100,000 candidates:
//! `examples/fmtv-study-100k.toml`, run from a temporary copy of
//! `examples/`) run by `seeker start` with
//! remote workers only, and one `worker` process with two evaluation threads
//! on loopback: enumeration into the job table, leasing, the simulations,
//! the constraints, the incremental Pareto filter and the stored survivors.
//! It prints candidates per second, the wall time, the CPU of the seeker and
//! of the worker (and the seeker's share of the worker's), the peak resident
//! memory of each, the database's size and the survivors.
//!
//! Run with `cargo build --release -p seeker` and then
//! `cargo bench -p worker --bench study_scale`. Knobs (environment):
//! - `STUDY_DB=postgres://postgres@127.0.0.1:5432/test`: run on PostgreSQL,
//!   in a database of its own created for the run and dropped after it (the
//!   URL names the server and a database to connect to for that); default a
//!   SQLite file.
//! - `STUDY_SIZE=1000000`: a space ten times finer in the axle ratio;
//!   `STUDY_SIZE=small` (or `cargo test --benches`, which only checks that
//!   the bench builds) a 3,150-candidate space for a quick check.
//! - `STUDY_EVAL=bench`: workers run `--bench-eval` (every metric of the
//!   space from a hash of the design, no simulation), to measure the
//!   seeker's memory and throughput at a million candidates in minutes.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod proc_stats;

use proc_stats::{cpu_s, peak_rss_mib};

const WORKER: &str = env!("CARGO_BIN_EXE_worker");

/// The space: `examples/fmtv-study-100k.toml` (41 axle ratios from 9.0 to
/// 10.6, 8 motor torques, 3 string counts, 3 string lengths, 7 engine and
/// generator pairs, 4 cell resistances for ultracapacitors and NiMH
/// besides), with its axle-ratio and motor lines replaced for the other
/// sizes: axles x motors x 3 x 3 x 7 x (4 + 1) candidates.
fn space_text(study: &str, axles: u32, motors: &[f64]) -> String {
    let step = 1.6 / f64::from(axles - 1);
    let motor_list: Vec<String> = motors.iter().map(|m| format!("{m}")).collect();
    let mut replaced = (false, false);
    let text: Vec<String> = study
        .lines()
        .map(|line| {
            if line.starts_with("axle_ratio = ") {
                replaced.0 = true;
                format!(
                    "axle_ratio = {{ start = 9.0, stop = {}, step = {step} }}",
                    10.6 + step / 2.0
                )
            } else if line.starts_with("motor_peak_torque_nm = ") {
                replaced.1 = true;
                format!("motor_peak_torque_nm = [{}]", motor_list.join(", "))
            } else {
                line.to_string()
            }
        })
        .collect();
    assert!(
        replaced == (true, true),
        "fmtv-study-100k.toml must keep its axle_ratio and motor_peak_torque_nm lines"
    );
    text.join("\n") + "\n"
}

/// Creates a fresh PostgreSQL database `name` on the server of `url` and
/// returns its URL.
fn create_pg_database(url: &str, name: &str) -> String {
    run_sql(url, &format!("CREATE DATABASE {name}"));
    match url.rfind('/') {
        Some(i) => format!("{}/{name}", &url[..i]),
        None => panic!("STUDY_DB must name a database: {url}"),
    }
}

fn run_sql(url: &str, sql: &str) {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    rt.block_on(async {
        use sqlx::Connection;
        let mut c = sqlx::PgConnection::connect(url)
            .await
            .unwrap_or_else(|e| panic!("cannot connect to {url}: {e}"));
        sqlx::query(sqlx::AssertSqlSafe(sql.to_string()))
            .execute(&mut c)
            .await
            .unwrap_or_else(|e| panic!("{sql}: {e}"));
    });
}

fn pg_database_size_mib(url: &str, name: &str) -> f64 {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    rt.block_on(async {
        use sqlx::Connection;
        let mut c = sqlx::PgConnection::connect(url).await.expect("connect");
        let bytes: i64 = sqlx::query_scalar("SELECT pg_database_size($1)")
            .bind(name)
            .fetch_one(&mut c)
            .await
            .expect("database size");
        bytes as f64 / (1024.0 * 1024.0)
    })
}

fn sqlite_size_mib(path: &Path) -> f64 {
    ["", "-wal"]
        .iter()
        .map(|s| {
            let mut p = path.as_os_str().to_owned();
            p.push(s);
            std::fs::metadata(&p).map_or(0, |m| m.len())
        })
        .sum::<u64>() as f64
        / (1024.0 * 1024.0)
}

fn main() {
    let bench = std::env::args().any(|a| a == "--bench");
    if !bench {
        // `cargo test --benches` only checks that the bench builds.
        return;
    }
    let seeker = Path::new(WORKER).with_file_name("seeker");
    assert!(
        seeker.exists(),
        "build the seeker first: cargo build --release -p seeker"
    );
    let size = std::env::var("STUDY_SIZE").unwrap_or_default();
    let bench_eval = std::env::var("STUDY_EVAL").is_ok_and(|v| v == "bench");
    let motors_8 = [748.0, 776.0, 803.0, 831.0, 858.0, 886.0, 913.0, 941.0];
    let (axles, motors): (u32, &[f64]) = match size.as_str() {
        "small" => (5, &[748.0, 941.0]),
        "1000000" => (410, &motors_8),
        _ => (41, &motors_8),
    };
    let dir = std::env::temp_dir().join(format!("seeker-study-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let examples = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../examples"));
    for entry in std::fs::read_dir(&examples).expect("examples") {
        let p = entry.expect("entry").path();
        if p.extension().is_some_and(|e| e == "toml") {
            std::fs::copy(&p, dir.join(p.file_name().expect("name"))).expect("copy");
        }
    }
    let space_path = dir.join("study-space.toml");
    let study = std::fs::read_to_string(examples.join("fmtv-study-100k.toml"))
        .expect("examples/fmtv-study-100k.toml");
    let text = if axles == 41 && motors == motors_8 {
        study
    } else {
        space_text(&study, axles, motors)
    };
    std::fs::write(&space_path, text).expect("write the space");
    let candidates = u64::from(axles) * motors.len() as u64 * 3 * 3 * 7 * 5;

    let pg = std::env::var("STUDY_DB")
        .ok()
        .filter(|u| u.starts_with("postgres"));
    let pg_name = format!("seeker_study_{}", std::process::id());
    let sqlite_path = dir.join("study.db");
    let (db_url, backend) = match &pg {
        Some(url) => (create_pg_database(url, &pg_name), "PostgreSQL"),
        None => (format!("sqlite://{}", sqlite_path.display()), "SQLite"),
    };
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .expect("a free port")
        .local_addr()
        .expect("addr")
        .port();
    println!(
        "study: {candidates} candidates ({axles} axle ratios x {} motors x 3 x 3 x 7 x 5) on {backend}, {} evaluator, one worker process with 2 threads",
        motors.len(),
        if bench_eval {
            "benchmark"
        } else {
            "simulating"
        }
    );
    // The seeker prints every survivor at the end: to a file, since a pipe
    // read only after it exits would fill and stall it.
    let stdout_path = dir.join("seeker-stdout.txt");
    let stdout = std::fs::File::create(&stdout_path).expect("seeker stdout file");
    let started = Instant::now();
    let mut s: Child = Command::new(&seeker)
        .args([
            "start",
            "--space",
            space_path.to_str().expect("path"),
            "--quiet",
        ])
        .args(["--db", &db_url])
        .args(["--listen", &format!("127.0.0.1:{port}")])
        .args(["--http", "127.0.0.1:0", "--local-workers", "0"])
        .args(["--evaluator", if bench_eval { "bench" } else { "sim-core" }])
        .stdout(stdout)
        .spawn()
        .expect("start the seeker");
    let mut worker_cmd = Command::new(WORKER);
    worker_cmd.args([
        "--seeker",
        &format!("http://127.0.0.1:{port}"),
        "--threads",
        "2",
    ]);
    if bench_eval {
        worker_cmd.arg("--bench-eval");
    }
    let mut worker = worker_cmd
        .stderr(Stdio::null())
        .spawn()
        .expect("start the worker");
    // CPU and peak memory are read while the processes live; the last
    // reading before each exits is kept.
    let (mut seeker_cpu, mut worker_cpu, mut seeker_rss, mut worker_rss) = (0.0, 0.0, 0.0, 0.0);
    let mut rss_at_20s: Option<f64> = None;
    loop {
        if let Some(c) = cpu_s(s.id()) {
            seeker_cpu = c;
        }
        if let Some(m) = peak_rss_mib(s.id()) {
            seeker_rss = m;
        }
        if let Some(c) = cpu_s(worker.id()) {
            worker_cpu = c;
        }
        if let Some(m) = peak_rss_mib(worker.id()) {
            worker_rss = m;
        }
        if rss_at_20s.is_none() && started.elapsed() > Duration::from_secs(20) {
            rss_at_20s = Some(seeker_rss);
        }
        if s.try_wait().expect("seeker status").is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let wall = started.elapsed().as_secs_f64();
    let _ = worker.wait();
    let status = s.wait().expect("seeker status");
    assert!(status.success(), "the seeker failed");
    let out = std::fs::read_to_string(&stdout_path).expect("seeker output");
    // The run's own line ("N candidates: ... survivors (... s)"), not the
    // hints for the next commands that follow it.
    let summary = out
        .lines()
        .find(|l| l.contains(" candidates: "))
        .unwrap_or("")
        .to_string();
    let db_mib = match &pg {
        Some(url) => pg_database_size_mib(url, &pg_name),
        None => sqlite_size_mib(&sqlite_path),
    };
    println!("seeker: {summary}");
    println!(
        "throughput: {:.0} candidates/s, {wall:.1} s in all (enumeration included)",
        candidates as f64 / wall
    );
    println!(
        "cpu: seeker {seeker_cpu:.1} s, worker {worker_cpu:.1} s ({:.2} ms a candidate); seeker share {:.1} % of the worker's{}",
        1e3 * worker_cpu / candidates as f64,
        100.0 * seeker_cpu / worker_cpu.max(1e-9),
        if pg.is_some() {
            " (the PostgreSQL server's own CPU is not counted)"
        } else {
            ""
        }
    );
    println!(
        "memory: peak resident seeker {seeker_rss:.1} MiB (after 20 s: {}), worker {worker_rss:.1} MiB",
        rss_at_20s.map_or("-".to_string(), |m| format!("{m:.1} MiB"))
    );
    println!("database: {db_mib:.1} MiB");
    if let Some(url) = &pg {
        run_sql(url, &format!("DROP DATABASE {pg_name} WITH (FORCE)"));
    }
    let _ = std::fs::remove_dir_all(&dir);
}
