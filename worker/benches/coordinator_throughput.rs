//! Coordinator-throughput benchmark: a seeker serving from a SQLite file and
//! `worker --bench-eval` processes on loopback, with the evaluation trivially
//! cheap so that what is measured is leasing, the RPCs and the database. It
//! prints the completion rate (target: at least 20,000 jobs/s on this 2-core
//! machine) and the CPU time of the seeker against that of the workers, plus
//! the rate of the streamed job insert that precedes the run.
//!
//! Knobs (environment): SEEKER_BENCH_JOBS (default 200000),
//! SEEKER_BENCH_WORKERS (default 2), SEEKER_BENCH_BATCH (jobs per lease,
//! default 1000; `adaptive` runs the workers with their default lease size,
//! sized to the measured evaluation time as real workers do), SEEKER_BENCH_DB (a postgres:// URL to measure PostgreSQL,
//! in a schema of its own that is dropped afterwards; default a SQLite file),
//! SEEKER_BENCH_FLOOD (default 0: clients in this process that register
//! and heartbeat in a tight loop with 1,024 made-up lease ids each while
//! the workers run, issue #27's flood; it prints how many of their
//! heartbeats were admitted and refused).

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use seeker_coordinator::{Coordinator, CoordinatorConfig, serve};
use seeker_model::job::{Design, DesignValue};
use seeker_model::spec::BENCH_METRICS;
use seeker_store::{AnyStore, PostgresStore, RunMeta, SqliteStore, Store};
use tokio::net::TcpListener;

fn knob(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// This process's CPU seconds: (own, waited-for children), from
/// /proc/self/stat (utime, stime, cutime, cstime in clock ticks).
fn cpu_seconds() -> Option<(f64, f64)> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime is field 14 overall.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let tick = 100.0; // USER_HZ on Linux.
    let get = |i: usize| fields.get(i).and_then(|f| f.parse::<f64>().ok());
    // rest[0] is field 3 (state), so field n is rest[n - 3].
    let own = (get(11)? + get(12)?) / tick;
    let children = (get(13)? + get(14)?) / tick;
    Some((own, children))
}

/// The peak resident memory of this process so far, in MiB (VmHWM).
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

fn design(i: u64) -> Design {
    // A design of the FMTV study's shape: six variables, one categorical.
    let mut d = Design::new();
    d.insert(
        "axle_ratio".into(),
        DesignValue::Number(9.0 + 0.4 * (i % 5) as f64),
    );
    d.insert(
        "engine_hp".into(),
        DesignValue::Number([305.0, 330.0, 355.0][(i % 3) as usize]),
    );
    d.insert(
        "storage".into(),
        DesignValue::Text(
            if i.is_multiple_of(2) {
                "ultracapacitor"
            } else {
                "nimh"
            }
            .into(),
        ),
    );
    d.insert("strings".into(), DesignValue::Number((1 + i % 3) as f64));
    d.insert("cell_resistance_ohm".into(), DesignValue::Number(7e-4));
    d.insert(
        "motor_peak_torque_nm".into(),
        DesignValue::Number([748.0, 844.0, 941.0][(i % 3) as usize]),
    );
    d
}

/// One client of the flood: registers, then heartbeats with 1,024 lease
/// ids of its own making until `flooding` is cleared; returns how many of
/// its heartbeats were admitted and how many refused.
async fn heartbeat_flood(
    url: String,
    i: u64,
    flooding: Arc<std::sync::atomic::AtomicBool>,
) -> (u64, u64) {
    use seeker_proto::worker_service_client::WorkerServiceClient;
    let mut c = WorkerServiceClient::connect(url).await.expect("connect");
    let worker_id = c
        .register(seeker_proto::RegisterRequest {
            name: format!("flood-{i}"),
            threads: 1,
            evaluator: Some(seeker_model::job::bench_identity()),
            local_key: String::new(),
        })
        .await
        .expect("register")
        .into_inner()
        .worker_id;
    // 64 bytes each, the most a lease id may have.
    let lease_ids: Vec<String> = (0..1024).map(|k| format!("flood-{i:04}-{k:053}")).collect();
    let (mut admitted, mut refused) = (0, 0);
    while flooding.load(std::sync::atomic::Ordering::Relaxed) {
        let beat = seeker_proto::HeartbeatRequest {
            worker_id,
            lease_ids: lease_ids.clone(),
        };
        match c.heartbeat(beat).await {
            Ok(_) => admitted += 1,
            Err(_) => refused += 1,
        }
    }
    (admitted, refused)
}

fn main() {
    let jobs = knob("SEEKER_BENCH_JOBS", 200_000);
    let workers = knob("SEEKER_BENCH_WORKERS", 2);
    // None: the worker's own adaptive lease size.
    let batch = match std::env::var("SEEKER_BENCH_BATCH").ok().as_deref() {
        Some("adaptive") => None,
        _ => Some(knob("SEEKER_BENCH_BATCH", 1000)),
    };
    let batch_label = batch.map_or("adaptive".to_string(), |b| b.to_string());
    let flood = knob("SEEKER_BENCH_FLOOD", 0);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .expect("runtime");
    runtime.block_on(async move {
        let path = std::env::temp_dir().join(format!("seeker-bench-{}.db", std::process::id()));
        let pg_url = std::env::var("SEEKER_BENCH_DB").ok().filter(|u| u.starts_with("postgres"));
        let schema = format!("seeker_bench_{}", std::process::id());
        let (store, backend) = match &pg_url {
            Some(url) => (
                AnyStore::Postgres(PostgresStore::connect_in_schema(url, &schema).await.expect("open postgres")),
                "PostgreSQL",
            ),
            None => (AnyStore::Sqlite(SqliteStore::open(&path).await.expect("open sqlite")), "SQLite"),
        };
        let meta = RunMeta {
            space_digest: "bench".into(),
            spec: String::new(),
            tests: vec!["bench".into()],
            metric_names: BENCH_METRICS.iter().map(|s| s.to_string()).collect(),
        };
        store.init_run(&meta, 0).await.expect("init");
        let t = Instant::now();
        store.insert_jobs((0..jobs).map(|i| (i, design(i)))).await.expect("insert");
        let insert_s = t.elapsed().as_secs_f64();
        store.set_enumeration_complete().await.expect("flag");
        println!(
            "insert: {jobs} jobs streamed into {backend} in {insert_s:.2} s ({:.0} jobs/s)",
            jobs as f64 / insert_s
        );
        if let Some(mib) = peak_rss_mib() {
            println!("memory: peak resident {mib:.0} MiB after the insert");
        }
        let t = Instant::now();
        let counts = store.counts().await.expect("counts");
        println!(
            "counts: {} pending read in {:.2} ms",
            counts.pending,
            t.elapsed().as_secs_f64() * 1e3
        );

        let core = Arc::new(
            Coordinator::new(store, CoordinatorConfig { max_lease_batch: 10_000, ..CoordinatorConfig::default() })
                .await
                .expect("core"),
        );
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let url = format!("http://{}", listener.local_addr().expect("addr"));
        let (stop, rx) = tokio::sync::oneshot::channel::<()>();
        let server = tokio::spawn(serve(listener, Arc::clone(&core), None, async {
            let _ = rx.await;
        }));

        let flooding = Arc::new(std::sync::atomic::AtomicBool::new(true));
        let flooders: Vec<_> = (0..flood)
            .map(|i| tokio::spawn(heartbeat_flood(url.clone(), i, Arc::clone(&flooding))))
            .collect();
        let cpu_before = cpu_seconds();
        let t = Instant::now();
        let children: Vec<_> = (0..workers)
            .map(|_| {
                let mut cmd = Command::new(env!("CARGO_BIN_EXE_worker"));
                cmd.args(["--seeker", &url, "--bench-eval", "--threads", "1"]);
                if let Some(b) = batch {
                    cmd.args(["--batch", &b.to_string()]);
                }
                cmd
                    .stdout(Stdio::null())
                    .stderr(Stdio::null())
                    .spawn()
                    .expect("spawn worker")
            })
            .collect();
        for mut c in children {
            let status = tokio::task::spawn_blocking(move || c.wait()).await.expect("join").expect("wait");
            assert!(status.success(), "a worker failed");
        }
        let run_s = t.elapsed().as_secs_f64();
        let cpu_after = cpu_seconds();
        flooding.store(false, std::sync::atomic::Ordering::Relaxed);
        let (mut admitted, mut refused) = (0u64, 0u64);
        for f in flooders {
            let (a, r) = f.await.expect("join flooder");
            admitted += a;
            refused += r;
        }
        let counts = core.store().counts().await.expect("counts");
        assert_eq!(counts.done, jobs, "every job must be done: {counts:?}");
        println!(
            "throughput: {jobs} jobs completed through gRPC into {backend} by {workers} worker processes \
             (lease batch {batch_label}) in {run_s:.2} s = {:.0} jobs/s (target >= 20000 on SQLite)",
            jobs as f64 / run_s
        );
        if flood > 0 {
            println!(
                "flood: {flood} clients heartbeating 1024 made-up lease ids each in a tight loop: \
                 {admitted} heartbeats admitted, {refused} refused ({:.0} calls/s)",
                (admitted + refused) as f64 / run_s
            );
        }
        if let Some(mib) = peak_rss_mib() {
            println!("memory: peak resident {mib:.0} MiB after the run (seeker and bench harness)");
        }
        if let (Some((own0, ch0)), Some((own1, ch1))) = (cpu_before, cpu_after) {
            println!(
                "cpu: seeker {:.2} s, workers {:.2} s (seeker share {:.0} %)",
                own1 - own0,
                ch1 - ch0,
                100.0 * (own1 - own0) / ((own1 - own0) + (ch1 - ch0)).max(1e-9)
            );
        }
        let _ = stop.send(());
        server.await.expect("join").expect("serve");
        tokio::time::sleep(Duration::from_millis(10)).await;
        if let (Some(url), AnyStore::Postgres(pg)) = (&pg_url, core.store()) {
            use sqlx::Connection;
            pg.close().await;
            let mut admin = sqlx::PgConnection::connect(url).await.expect("reconnect");
            sqlx::query(sqlx::AssertSqlSafe(format!("DROP SCHEMA {schema} CASCADE")))
                .execute(&mut admin)
                .await
                .expect("drop bench schema");
        }
        for suffix in ["", "-wal", "-shm"] {
            let mut p = path.clone().into_os_string();
            p.push(suffix);
            let _ = std::fs::remove_file(p);
        }
    });
}
