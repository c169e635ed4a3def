//! End to end on loopback with real processes: `seeker start` with its own
//! workers, with remote `worker` processes one of which is killed, with
//! the seeker itself killed and restarted, and with the seeker stopped and
//! started again under running remote workers (a rolling restart). Every run
//! must record each job
//! once and end with exactly the survivors of an uninterrupted run, which
//! are checked against a brute-force Pareto front of the evaluator's own
//! results.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use common::{
    FINER_JOBS, WORKER, expected_survivors, finish_and_check, free_port, seeker_bin, settled,
    wait_until_settled, write_finer_space, write_space,
};

/// The read commands' arguments for a run on its space's default database.
fn on(space: &Path) -> [&str; 2] {
    ["--space", space.to_str().unwrap()]
}

/// Starts `seeker start`; its standard error is appended to `seeker.log`
/// beside the space, where a failing test's run can be read afterwards.
fn start(space: &Path, port: u16, local_workers: usize) -> Child {
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log_path(space))
        .unwrap();
    Command::new(seeker_bin())
        .args(["start", "--space", space.to_str().unwrap(), "--quiet"])
        .args([
            "--listen",
            &format!("127.0.0.1:{port}"),
            "--http",
            "127.0.0.1:0",
        ])
        .args(["--local-workers", &local_workers.to_string()])
        .env("RUST_LOG", "info,seeker_coordinator=debug")
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap()
}

fn log_path(space: &Path) -> PathBuf {
    space.with_file_name("seeker.log")
}

/// Stops a seeker with SIGTERM, as Docker, Kubernetes and Slurm do, checks
/// that it exits cleanly with the status of a stopped run (3, which tells a
/// script it is not finished), and returns what its runs have logged.
fn stop(seeker: &mut Child, space: &Path) -> String {
    let status = Command::new("kill")
        .args(["-TERM", &seeker.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let status = common::wait(seeker, Duration::from_secs(60));
    let log = log_of(space);
    assert_eq!(
        status.code(),
        Some(3),
        "a stopped seeker exits with the status of a resumable run: {log}"
    );
    log
}

/// What the seeker runs of `space` have written to standard error so far.
fn log_of(space: &Path) -> String {
    std::fs::read_to_string(log_path(space)).unwrap_or_default()
}

fn worker(port: u16) -> Child {
    Command::new(WORKER)
        .args([
            "--seeker",
            &format!("http://127.0.0.1:{port}"),
            "--threads",
            "1",
            "--batch",
            "2",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

#[test]
fn runs_with_local_workers_remote_workers_and_restarts_agree() {
    let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("start-e2e-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let expected = expected_survivors(&write_space(&base.join("probe")));
    assert!(
        expected.len() > 3,
        "a front of {} is too small to tell runs apart",
        expected.len()
    );

    // 1. The embedded default: local workers only.
    let space = write_space(&base.join("local"));
    let mut s = start(&space, free_port(), 2);
    finish_and_check(&mut s, &mut [], &on(&space), &expected, 72);

    // 2. Remote workers only; one is killed with SIGKILL mid-run.
    let space = write_space(&base.join("remote"));
    let port = free_port();
    let mut s = start(&space, port, 0);
    let mut victim = worker(port);
    let mut others = vec![worker(port), worker(port)];
    wait_until_settled(&on(&space), 5);
    // A running seeker answers the read commands over gRPC too.
    let url = format!("http://127.0.0.1:{port}");
    let out = Command::new(seeker_bin())
        .args(["export", "--all", "--seeker", &url, "--format", "csv"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let mut seen = std::collections::BTreeSet::new();
    for line in text.lines().skip(1) {
        let mut f = line.split(',');
        let id: u64 = f.next().unwrap().parse().unwrap();
        assert!(id < 72 && seen.insert(id), "job {id} out of range or twice");
        assert!(["done", "rejected", "survivor"].contains(&f.next().unwrap()));
    }
    assert!(seen.len() >= 5);
    victim.kill().unwrap();
    let _ = victim.wait();
    finish_and_check(&mut s, &mut others, &on(&space), &expected, 72);

    // 3. The seeker killed with SIGKILL mid-run and started again on the
    // same database: on the finer space, which outlasts the kill (the 72
    // candidates could all settle before it).
    let space = write_finer_space(&base.join("restart"));
    let expected = expected_survivors(&space);
    let port = free_port();
    let mut s = start(&space, port, 1);
    wait_until_settled(&on(&space), 10);
    s.kill().unwrap();
    let _ = s.wait();
    let before = settled(&on(&space));
    assert!(
        (before as u64) < FINER_JOBS,
        "the run finished before it could be interrupted"
    );
    // The dead seeker's own worker held jobs under leases of 30 s; the
    // restart puts them back at once and charges none of them (issue #27).
    let held = JobTable::open(&space).count("SELECT COUNT(*) FROM jobs WHERE state = 'leased'");
    assert!(held > 0, "the killed seeker's worker held no job");
    let mut s = start(&space, port, 2);
    finish_and_check(&mut s, &mut [], &on(&space), &expected, FINER_JOBS);
    let table = JobTable::open(&space);
    assert_eq!(
        table.count("SELECT COALESCE(SUM(attempts), 0) FROM jobs"),
        0,
        "the seeker's crash was charged to its jobs"
    );
    assert!(
        log_of(&space).contains("put back the jobs an earlier seeker's own workers held"),
        "{}",
        log_of(&space)
    );
}

/// Rolling restart: the seeker is stopped with SIGTERM (as Docker,
/// Kubernetes and Slurm stop it) while remote workers run, and started again
/// on the same database. The workers wait for it, reconnect by themselves
/// and the run completes with the same answer as an uninterrupted one.
#[test]
fn remote_workers_ride_out_a_rolling_restart_of_the_seeker() {
    let base =
        PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("rolling-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    // The finer space, which outlasts the stop.
    let space = write_finer_space(&base.join("run"));
    let expected = expected_survivors(&space);
    let port = free_port();
    let mut s = start(&space, port, 0);
    let mut workers = vec![worker(port), worker(port)];
    wait_until_settled(&on(&space), 8);

    let stderr = stop(&mut s, &space);
    assert!(
        stderr.contains("the same command resumes the run"),
        "the seeker says how to resume: {stderr}"
    );
    let paused = settled(&on(&space));
    assert!(
        (paused as u64) < FINER_JOBS,
        "the run finished before the seeker was stopped"
    );
    // The workers neither exit nor give up while the seeker is away.
    std::thread::sleep(Duration::from_secs(2));
    for w in &mut workers {
        assert!(
            w.try_wait().unwrap().is_none(),
            "a worker left while the seeker was away"
        );
    }
    assert_eq!(
        settled(&on(&space)),
        paused,
        "nothing is recorded without a seeker"
    );

    let mut s = start(&space, port, 0);
    finish_and_check(&mut s, &mut workers, &on(&space), &expected, FINER_JOBS);
}

/// The job table of a run on its space's default database, for checks the
/// read commands do not show (leases, the survivors table itself).
struct JobTable {
    rt: tokio::runtime::Runtime,
    pool: sqlx::SqlitePool,
}

impl JobTable {
    fn open(space: &Path) -> JobTable {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let url = format!("sqlite://{}", space.with_extension("db").display());
        let pool = rt.block_on(sqlx::SqlitePool::connect(&url)).unwrap();
        JobTable { rt, pool }
    }

    fn count(&self, query: &'static str) -> i64 {
        let row: (i64,) = self
            .rt
            .block_on(sqlx::query_as(query).fetch_one(&self.pool))
            .unwrap();
        row.0
    }

    fn execute(&self, query: &'static str) {
        self.rt
            .block_on(sqlx::query(query).execute(&self.pool))
            .unwrap();
    }
}

/// SIGTERM to a seeker with its own workers: they finish the jobs in hand
/// and return them before the seeker stops listening, so no lease is left
/// and nothing waits for a seeker that is gone. Run again, it resumes to the
/// uninterrupted answer; and a survivors table that disagrees with the
/// results (as a seeker killed between the two writes would leave it) is
/// corrected from the results when the seeker starts.
#[test]
fn a_stopped_run_keeps_its_results_and_a_restart_mends_the_survivors() {
    let base =
        PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("stopped-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    // Large enough that the local workers cannot finish it in the moment
    // between the first results and the stop.
    let space = write_finer_space(&base.join("run"));
    let expected = expected_survivors(&space);

    let mut s = start(&space, free_port(), 2);
    wait_until_settled(&on(&space), 8);
    let asked = std::time::Instant::now();
    let stderr = stop(&mut s, &space);
    assert!(
        asked.elapsed() < Duration::from_secs(20),
        "stopping took {:?}: {stderr}",
        asked.elapsed()
    );
    assert!(
        !stderr.contains("unreachable"),
        "a local worker was left without a seeker: {stderr}"
    );
    let table = JobTable::open(&space);
    assert_eq!(
        table.count("SELECT count(*) FROM jobs WHERE state = 'leased'"),
        0,
        "every job in hand was returned: {stderr}"
    );
    let settled_at_stop =
        table.count("SELECT count(*) FROM jobs WHERE state IN ('done', 'rejected', 'failed')");
    assert!(
        settled_at_stop < FINER_JOBS as i64,
        "the run finished before it was stopped"
    );

    let mut s = start(&space, free_port(), 2);
    finish_and_check(&mut s, &mut [], &on(&space), &expected, FINER_JOBS);

    // Spoil the survivors table: every feasible result a survivor.
    table.execute("DELETE FROM survivors");
    table.execute("INSERT INTO survivors (job_id) SELECT id FROM jobs WHERE state = 'done'");
    let spoiled = table.count("SELECT count(*) FROM survivors");
    assert!(
        spoiled as usize > expected.len(),
        "the spoiled table must differ from the front"
    );
    let mut s = start(&space, free_port(), 1);
    finish_and_check(&mut s, &mut [], &on(&space), &expected, FINER_JOBS);
}
