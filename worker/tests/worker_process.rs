//! The `worker` binary as a real process against an in-process seeker on a
//! loopback port: it refuses to start without an evaluator, three of them
//! finish a run with every job recorded exactly once even when one is killed
//! with SIGKILL, and SIGTERM makes one return every job it holds before it
//! exits. SIGTERM and SIGINT each stop a worker within a second, with exit
//! status 0, in every state: registering with a seeker that does not
//! answer, retrying one that is not there, leasing from a run with nothing
//! to lease, retrying a lease after the seeker went away, and evaluating.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use seeker_coordinator::{Coordinator, CoordinatorConfig, serve};
use seeker_model::job::{Design, DesignValue};
use seeker_model::spec::BENCH_METRICS;
use seeker_store::{Counts, RunMeta, SqliteStore, Store};
use tokio::net::TcpListener;

const WORKER: &str = env!("CARGO_BIN_EXE_worker");

struct Seeker {
    url: String,
    core: Arc<Coordinator<SqliteStore>>,
    stop: tokio::sync::oneshot::Sender<()>,
    server: tokio::task::JoinHandle<()>,
}

async fn start_seeker(n: u64, lease_ttl: Duration) -> Seeker {
    start_seeker_with(n, lease_ttl, true).await
}

/// A seeker of `n` jobs; with `complete` false the run is still being
/// enumerated, so that a worker finding no job waits and leases again.
async fn start_seeker_with(n: u64, lease_ttl: Duration, complete: bool) -> Seeker {
    let store = SqliteStore::open_in_memory().await.expect("store");
    let meta = RunMeta {
        space_digest: "p".into(),
        spec: String::new(),
        tests: vec![],
        metric_names: BENCH_METRICS.iter().map(|s| s.to_string()).collect(),
    };
    store.init_run(&meta, 0).await.expect("init");
    store
        .insert_jobs((0..n).map(|i| {
            let mut d = Design::new();
            d.insert("x".into(), DesignValue::Number(i as f64));
            (i, d)
        }))
        .await
        .expect("insert");
    if complete {
        store.set_enumeration_complete().await.expect("flag");
    }
    let config = CoordinatorConfig {
        lease_ttl,
        sweep_interval: Duration::from_millis(100),
        retry_after: Duration::from_millis(50),
        ..CoordinatorConfig::default()
    };
    let core = Arc::new(Coordinator::new(store, config).await.expect("core"));
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let url = format!("http://{}", listener.local_addr().expect("addr"));
    let (stop, rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn({
        let core = Arc::clone(&core);
        async move {
            serve(listener, core, None, async {
                let _ = rx.await;
            })
            .await
            .expect("serve");
        }
    });
    Seeker {
        url,
        core,
        stop,
        server,
    }
}

fn spawn_worker(url: &str, extra: &[&str]) -> Child {
    Command::new(WORKER)
        .args(["--seeker", url, "--threads", "1"])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn worker")
}

async fn wait_exit(mut child: Child, limit: Duration) -> (std::process::ExitStatus, String) {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait().expect("try_wait") {
            let mut stderr = String::new();
            if let Some(mut e) = child.stderr.take() {
                use std::io::Read;
                let _ = e.read_to_string(&mut stderr);
            }
            return (status, stderr);
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("worker did not exit within {limit:?}");
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test]
async fn refuses_a_run_whose_spec_it_cannot_evaluate() {
    // This run's spec is empty, not a design space: a worker without
    // --bench-eval must say so and leave, not invent results.
    let s = start_seeker(5, Duration::from_secs(5)).await;
    let child = spawn_worker(&s.url, &[]);
    let (status, stderr) = wait_exit(child, Duration::from_secs(20)).await;
    assert!(!status.success());
    assert!(stderr.contains("cannot evaluate this run"), "{stderr}");
    let c = s.core.store().counts().await.expect("counts");
    assert_eq!((c.pending, c.done), (5, 0));
    let _ = s.stop.send(());
    let _ = s.server.await;
}

#[tokio::test]
async fn three_workers_finish_a_run_exactly_once_despite_a_sigkill() {
    let n = 3000;
    let s = start_seeker(n, Duration::from_millis(600)).await;
    let workers: Vec<Child> = (0..3)
        .map(|_| spawn_worker(&s.url, &["--bench-eval", "--batch", "20"]))
        .collect();
    let mut workers = workers.into_iter();
    let mut victim = workers.next().expect("victim");
    // Kill one worker as soon as it has something in flight or done.
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let c = s.core.store().counts().await.expect("counts");
        if c.leased + c.done > 0 || Instant::now() > deadline {
            break;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    victim.kill().expect("SIGKILL");
    let _ = victim.wait();
    for w in workers {
        let (status, stderr) = wait_exit(w, Duration::from_secs(120)).await;
        assert!(status.success(), "{stderr}");
    }
    let counts = s.core.store().counts().await.expect("counts");
    assert_eq!(
        counts,
        Counts {
            done: n,
            ..Counts::default()
        }
    );
    // Exactly once: one result per job, and each is BenchEval's x.
    let mut after = None;
    let mut seen = 0u64;
    loop {
        let page = s
            .core
            .store()
            .results_page(after, 1000)
            .await
            .expect("page");
        let Some(last) = page.last() else { break };
        after = Some(last.job_id);
        for r in &page {
            assert_eq!(r.metrics.get("bench_sum"), Some(&(r.job_id as f64)));
        }
        seen += page.len() as u64;
    }
    assert_eq!(seen, n);
    let _ = s.stop.send(());
    s.server.await.expect("server");
}

#[tokio::test]
async fn a_signal_makes_an_evaluating_worker_return_every_job_in_hand_before_exit() {
    for signal in ["TERM", "INT"] {
        // Large enough that the run cannot finish before the signal lands.
        let s = start_seeker(200_000, Duration::from_secs(30)).await;
        let child = spawn_worker(&s.url, &["--bench-eval", "--batch", "200"]);
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let c = s.core.store().counts().await.expect("counts");
            if c.done > 0 {
                break;
            }
            assert!(
                Instant::now() < deadline,
                "the worker never completed a job"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let stopped = stop_with(child, signal).await;
        assert_stopped_promptly("evaluating", signal, &stopped);
        let stderr = &stopped.1;
        let counts = s.core.store().counts().await.expect("counts");
        // Nothing left leased (so nothing waits for a 30 s expiry), work
        // remains.
        assert_eq!(counts.leased, 0, "SIG{signal}: {counts:?}");
        assert!(counts.pending > 0, "SIG{signal}: {counts:?}");
        assert!(
            stderr.contains(&format!("accepted {}", counts.done)),
            "SIG{signal}: {stderr}"
        );
        let _ = s.stop.send(());
        s.server.await.expect("server");
    }
}

/// Sends `signal` (`TERM` or `INT`) to `child`.
fn send(child: &Child, signal: &str) {
    let status = Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(status.success(), "kill -{signal}");
}

/// Sends `signal` and waits for the worker to exit: its status, its
/// standard error, and how long it took after the signal.
async fn stop_with(child: Child, signal: &str) -> (std::process::ExitStatus, String, Duration) {
    send(&child, signal);
    let sent = Instant::now();
    let (status, stderr) = wait_exit(child, Duration::from_secs(30)).await;
    (status, stderr, sent.elapsed())
}

/// The promise of `worker --help`: stopped within a second, exit status 0.
fn assert_stopped_promptly(
    state: &str,
    signal: &str,
    (status, stderr, took): &(std::process::ExitStatus, String, Duration),
) {
    assert!(
        status.success(),
        "{state}, SIG{signal}: {status:?} {stderr}"
    );
    assert!(
        *took < Duration::from_secs(1),
        "{state}, SIG{signal}: exited {took:?} after the signal: {stderr}"
    );
}

/// An address nothing listens on.
fn closed_url() -> String {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let url = format!("http://{}", l.local_addr().expect("addr"));
    drop(l);
    url
}

#[tokio::test]
async fn a_signal_stops_a_worker_retrying_an_absent_seeker_at_once() {
    for signal in ["TERM", "INT"] {
        let url = closed_url();
        let child = spawn_worker(&url, &["--bench-eval"]);
        // Long enough for a few refused attempts and a backoff in progress.
        tokio::time::sleep(Duration::from_millis(1500)).await;
        let stopped = stop_with(child, signal).await;
        assert_stopped_promptly("retrying", signal, &stopped);
        // The retry line says where, and when the worker will give up.
        let stderr = &stopped.1;
        assert!(
            stderr.contains(&format!("the seeker at {url} does not answer")),
            "{stderr}"
        );
        assert!(stderr.contains("giving up in 9 min 5"), "{stderr}");
    }
}

#[tokio::test]
async fn a_signal_stops_a_worker_whose_registration_gets_no_answer() {
    // A port that takes connections and never answers them: the
    // registration waits on its call, not in a backoff.
    let silent = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let url = format!("http://{}", silent.local_addr().expect("addr"));
    let held = std::thread::spawn(move || {
        let mut conns = vec![];
        for conn in silent.incoming().take(4) {
            conns.push(conn);
        }
        conns
    });
    for signal in ["TERM", "INT"] {
        let child = spawn_worker(&url, &["--bench-eval"]);
        tokio::time::sleep(Duration::from_millis(1500)).await;
        let stopped = stop_with(child, signal).await;
        assert_stopped_promptly("registering", signal, &stopped);
        assert!(!stopped.1.contains("registered"), "{}", stopped.1);
    }
    drop(held);
}

#[tokio::test]
async fn a_signal_stops_a_worker_leasing_from_a_run_with_nothing_to_lease() {
    // Nothing in the table yet and the enumeration not over: the worker
    // leases again and again.
    let s = start_seeker_with(0, Duration::from_secs(30), false).await;
    for signal in ["TERM", "INT"] {
        let child = spawn_worker(&s.url, &["--bench-eval"]);
        tokio::time::sleep(Duration::from_millis(1500)).await;
        let stopped = stop_with(child, signal).await;
        assert_stopped_promptly("leasing", signal, &stopped);
        assert!(stopped.1.contains("registered"), "{}", stopped.1);
    }
    let _ = s.stop.send(());
    s.server.await.expect("server");
}

#[tokio::test]
async fn a_signal_stops_a_worker_retrying_a_lease_after_the_seeker_left() {
    for signal in ["TERM", "INT"] {
        let s = start_seeker_with(0, Duration::from_secs(30), false).await;
        let child = spawn_worker(&s.url, &["--bench-eval"]);
        tokio::time::sleep(Duration::from_millis(1000)).await;
        let _ = s.stop.send(());
        s.server.await.expect("server");
        // The seeker is gone: the worker retries its lease with backoff.
        tokio::time::sleep(Duration::from_millis(1500)).await;
        let stopped = stop_with(child, signal).await;
        assert_stopped_promptly("retrying a lease", signal, &stopped);
        let stderr = &stopped.1;
        assert!(stderr.contains("registered"), "{stderr}");
        assert!(
            stderr.contains("lease jobs") && stderr.contains("does not answer"),
            "{stderr}"
        );
    }
}

#[tokio::test]
async fn an_error_is_one_line_with_each_cause_once_and_no_backtrace() {
    let missing = std::env::temp_dir().join(format!("no-such-token-{}", std::process::id()));
    let out = Command::new(WORKER)
        .args(["--seeker", &closed_url(), "--token-file"])
        .arg(&missing)
        .env("RUST_BACKTRACE", "1")
        .output()
        .expect("worker");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    // The seeker's style: `error: what: why`, not anyhow's `Error:` and
    // `Caused by:` with a backtrace.
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with(&format!(
            "error: cannot read --token-file {}",
            missing.display()
        )),
        "{stderr}"
    );
    assert_eq!(stderr.matches("os error 2").count(), 1, "{stderr}");
}
