//! The misconfigured worker of issue #15 with real processes: a `seeker
//! start` of the FMTV example space (405 candidates), a worker whose
//! evaluator reports the wrong metrics (the plain benchmark evaluator's
//! `bench_sum` and `bench_len`, which once failed every job of the run in
//! 32 s), and a `worker --bench-eval` process beside it. The bad worker
//! must be quarantined with its jobs back in the queue uncharged, and the
//! good one must finish the run with every job done.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod common;

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::Duration;

use common::{Reaped, WORKER, copy_fmtv_space, free_port, seeker_bin, wait};
use seeker_client::worker::{LeaseSize, WorkerError, WorkerOptions, run_worker};
use seeker_model::spec::BenchEval;

#[test]
fn a_worker_of_the_wrong_metrics_is_quarantined_and_a_good_one_finishes_the_run() {
    let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("isolate-e2e-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let space = copy_fmtv_space(&base);
    let port = free_port();
    let url = format!("http://127.0.0.1:{port}");
    let log = std::fs::File::create(base.join("seeker.log")).unwrap();
    let mut seeker = Reaped(
        Command::new(seeker_bin())
            .args(["start", "--space", space.to_str().unwrap(), "--quiet"])
            // A bench run, so that both workers are admitted and the bad
            // one is told apart by its results alone.
            .args(["--evaluator", "bench"])
            .args(["--listen", &format!("127.0.0.1:{port}")])
            .args(["--http", "127.0.0.1:0", "--local-workers", "0"])
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap(),
    );

    // The bad worker first, so that it holds leases when it is found out;
    // it waits for the seeker to come up by itself.
    let rt = tokio::runtime::Runtime::new().unwrap();
    let mut opts = WorkerOptions::new(url.clone(), 2);
    opts.name = "bad".into();
    opts.lease_size = LeaseSize::Fixed(32);
    opts.max_outage = Duration::from_secs(60);
    let bad = rt.block_on(async {
        tokio::time::timeout(
            Duration::from_secs(120),
            run_worker(opts, Arc::new(BenchEval), std::future::pending()),
        )
        .await
    });
    let log_text = || std::fs::read_to_string(base.join("seeker.log")).unwrap_or_default();
    match bad {
        Ok(Err(WorkerError::Quarantined(msg))) => assert!(msg.contains("bench_"), "{msg}"),
        other => panic!(
            "the bad worker must stop quarantined, not {other:?}; seeker log: {}",
            log_text()
        ),
    }

    let status = |args: &[&str]| {
        let out = Command::new(seeker_bin())
            .arg("status")
            .args(args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    // Live: nothing failed, nothing held, and the reason is shown.
    let live = status(&["--seeker", &url]);
    assert!(live.contains(" 0 failed, 0 leased, 405 pending"), "{live}");
    assert!(
        live.contains("bad (2 threads)") && live.contains("quarantined: its result for job"),
        "{live}"
    );

    let mut good = Reaped(
        Command::new(WORKER)
            .args(["--seeker", &url, "--bench-eval", "--threads", "2"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    assert!(
        wait(&mut seeker, Duration::from_secs(300)).success(),
        "the seeker failed: {}",
        log_text()
    );
    assert!(wait(&mut good, Duration::from_secs(60)).success());

    // From the database afterwards: every job done or rejected by a
    // constraint, none failed, none charged an attempt, and the quarantine
    // kept with its reason.
    let json: serde_json::Value =
        serde_json::from_str(&status(&["--space", space.to_str().unwrap(), "--json"])).unwrap();
    assert_eq!(json["state"], "finished", "{json}");
    assert_eq!(json["failed"], 0, "{json}");
    assert_eq!(
        json["done"].as_u64().unwrap() + json["rejected"].as_u64().unwrap(),
        405,
        "{json}"
    );
    let workers = json["workers"].as_array().unwrap();
    let bad = workers.iter().find(|w| w["name"] == "bad").unwrap();
    assert!(
        bad["quarantine_reason"]
            .as_str()
            .is_some_and(|r| r.contains("bench_")),
        "{json}"
    );
    assert!(
        workers
            .iter()
            .filter(|w| w["name"] != "bad")
            .all(|w| w["quarantine_reason"].is_null()),
        "{json}"
    );
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let charged: i64 = rt.block_on(async {
        let url = format!("sqlite://{}", space.with_extension("db").display());
        let pool = sqlx::SqlitePool::connect(&url).await.unwrap();
        sqlx::query_scalar("SELECT COALESCE(SUM(attempts), 0) FROM jobs")
            .fetch_one(&pool)
            .await
            .unwrap()
    });
    assert_eq!(
        charged, 0,
        "attempts were charged for the bad worker's jobs"
    );
}

/// Issue #27's bench worker at a real run, as processes: `worker
/// --bench-eval` beside a `seeker start` of the FMTV space is refused at
/// registration with what to do, writes nothing, and `status` lists it;
/// the run's own workers are untouched.
#[test]
fn a_bench_worker_is_refused_by_a_real_run_and_listed_in_status() {
    let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("refuse-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let space = copy_fmtv_space(&base);
    let port = free_port();
    let url = format!("http://127.0.0.1:{port}");
    let mut seeker = Reaped(
        Command::new(seeker_bin())
            .args(["start", "--space", space.to_str().unwrap(), "--quiet"])
            .args(["--listen", &format!("127.0.0.1:{port}")])
            .args(["--http", "127.0.0.1:0", "--local-workers", "0"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let bench = Command::new(WORKER)
        .args(["--seeker", &url, "--bench-eval", "--threads", "1"])
        .args(["--max-outage", "60"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&bench.stderr);
    assert!(!bench.status.success(), "{stderr}");
    assert!(
        stderr.contains("the seeker refused this worker") && stderr.contains("--evaluator bench"),
        "{stderr}"
    );
    let out = Command::new(seeker_bin())
        .args(["status", "--seeker", &url])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("workers: 0\n"), "{text}");
    assert!(
        text.contains("refused at registration (another evaluator than the run's): 1 time\n"),
        "{text}"
    );
    // Nothing was computed: every candidate still waits for a real worker.
    assert!(text.contains(" 0 done,"), "{text}");
    let _ = Command::new("kill")
        .args(["-TERM", &seeker.id().to_string()])
        .status();
    wait(&mut seeker, Duration::from_secs(60));
}
