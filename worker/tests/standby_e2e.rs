//! Run ownership end to end, with real processes: a second `seeker start`
//! on a run that another seeker owns is refused with a message naming the
//! owner; and on PostgreSQL a standby (`--standby`) takes the run over when
//! the owner is killed with SIGKILL mid-run, within the owner lease and a
//! few seconds, while workers given both addresses follow the run to it.
//! The run must end with every job recorded once and the survivors of an
//! uninterrupted run. And an owner stalled past its lease (SIGSTOP) is
//! fenced out: the standby takes over, and the old owner, let go on, writes
//! nothing more and stops with an error.
//!
//! The two seekers of the takeover test play two hosts (`HOSTNAME`), so
//! that the standby cannot see the owner's process die and must wait for
//! its lease to lapse, as it would on another machine.
//!
//! The PostgreSQL test needs the server at 127.0.0.1:5432 (user postgres,
//! database test, as CI starts it; `SEEKER_TEST_POSTGRES_URL` names
//! another); it fails without it under `CI=true` and is skipped, saying
//! so, elsewhere.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{
    FINER_JOBS, Reaped, WORKER, expected_survivors, free_port, read_back, seeker_bin, settled,
    wait, wait_until_settled, write_finer_space,
};

/// The seekers' owner lease: the default.
const OWNER_LEASE: Duration = Duration::from_secs(10);

/// How long after the owner's death the standby may take to serve: the
/// lease, a tenth of it for the standby's next try, and the resume (the
/// archive rebuilt from the stored results, the port handed over).
const TAKEOVER_LIMIT: Duration = Duration::from_secs(15);

const DEFAULT_PG_URL: &str = "postgres://postgres@127.0.0.1:5432/test";

/// A database of its own on the PostgreSQL server, dropped at the end.
struct Db {
    admin_url: String,
    name: String,
    rt: tokio::runtime::Runtime,
}

impl Db {
    /// A fresh database for the test `tag`, or `None` (after saying why)
    /// when the server cannot be reached outside CI.
    fn create(tag: &str) -> Option<Db> {
        let admin_url =
            std::env::var("SEEKER_TEST_POSTGRES_URL").unwrap_or_else(|_| DEFAULT_PG_URL.into());
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let name = format!("seeker_{tag}_{}", std::process::id());
        let db = Db {
            admin_url,
            name,
            rt,
        };
        if let Err(e) = db.admin(&format!("DROP DATABASE IF EXISTS {} WITH (FORCE)", db.name)) {
            let why = format!("PostgreSQL at {} is unreachable: {e}", db.admin_url);
            if std::env::var("CI").is_ok_and(|v| v == "true") {
                panic!("{why}; CI must start it");
            }
            eprintln!("skipped: {why}");
            return None;
        }
        db.admin(&format!("CREATE DATABASE {}", db.name)).unwrap();
        Some(db)
    }

    fn admin(&self, sql: &str) -> Result<(), sqlx::Error> {
        self.rt.block_on(async {
            use sqlx::Connection;
            let mut c = tokio::time::timeout(
                Duration::from_secs(10),
                sqlx::PgConnection::connect(&self.admin_url),
            )
            .await
            .map_err(|_| sqlx::Error::PoolTimedOut)??;
            sqlx::query(sqlx::AssertSqlSafe(sql.to_string()))
                .execute(&mut c)
                .await?;
            Ok(())
        })
    }

    fn url(&self) -> String {
        match self.admin_url.rfind('/') {
            Some(i) => format!("{}/{}", &self.admin_url[..i], self.name),
            None => panic!(
                "the PostgreSQL URL must name a database: {}",
                self.admin_url
            ),
        }
    }

    /// The run's owner row: host, epoch and when its lease lapses.
    fn owner(&self) -> (String, i64, i64) {
        let url = self.url();
        self.rt.block_on(async {
            use sqlx::Connection;
            let mut c = sqlx::PgConnection::connect(&url).await.unwrap();
            sqlx::query_as("SELECT host, epoch, expires_ms FROM run_owner WHERE id = 1")
                .fetch_one(&mut c)
                .await
                .unwrap()
        })
    }
}

impl Drop for Db {
    fn drop(&mut self) {
        let _ = self.admin(&format!(
            "DROP DATABASE IF EXISTS {} WITH (FORCE)",
            self.name
        ));
    }
}

/// `seeker start` of `space` on `db` as host `host` with `extra`
/// arguments, its standard error appended to `HOST-PORT.log` beside the
/// space.
fn seeker(space: &Path, db: &str, port: u16, host: &str, extra: &[&str]) -> Reaped {
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(space.with_file_name(format!("{host}-{port}.log")))
        .unwrap();
    Reaped(
        Command::new(seeker_bin())
            .args(["start", "--space", space.to_str().unwrap(), "--db", db])
            .args(["--listen", &format!("127.0.0.1:{port}")])
            .args(["--http", "127.0.0.1:0"])
            .args(extra)
            .env("HOSTNAME", host)
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap(),
    )
}

/// A worker given every seeker of `ports`, in that order.
fn worker(ports: &[u16]) -> Reaped {
    let seekers: Vec<String> = ports
        .iter()
        .map(|p| format!("http://127.0.0.1:{p}"))
        .collect();
    Reaped(
        Command::new(WORKER)
            .args(["--seeker", &seekers.join(",")])
            .args(["--threads", "1", "--batch", "2"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    )
}

/// The exit status of `seeker health` at `port`: 0 serving, 4 not serving,
/// 5 no answer.
fn health(port: u16) -> Option<i32> {
    Command::new(seeker_bin())
        .args(["health", "--addr", &format!("127.0.0.1:{port}")])
        .args(["--timeout", "2"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap()
        .code()
}

/// Waits until `seeker health` at `port` exits with `code`, and returns how
/// long that took.
fn wait_for_health(port: u16, code: i32, limit: Duration) -> Duration {
    let since = Instant::now();
    while health(port) != Some(code) {
        assert!(
            since.elapsed() < limit,
            "the seeker at port {port} did not reach health status {code} within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    since.elapsed()
}

/// A second `seeker start` on a run that a live seeker owns is refused:
/// the message names the owner's host, pid and address and says how to
/// stand by; the owner's run goes on and finishes as usual.
#[test]
fn a_second_start_on_an_owned_run_is_refused_naming_the_owner() {
    let base = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("refused-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let space = write_finer_space(&base.join("run"));
    let db = format!("sqlite://{}", space.with_extension("db").display());
    let owner_port = free_port();
    let mut owner = seeker(
        &space,
        &db,
        owner_port,
        "host-owner",
        &["--local-workers", "1"],
    );
    wait_for_health(owner_port, 0, Duration::from_secs(60));

    let second_port = free_port();
    let out = Command::new(seeker_bin())
        .args(["start", "--space", space.to_str().unwrap(), "--db", &db])
        .args(["--listen", &format!("127.0.0.1:{second_port}")])
        .args(["--http", "127.0.0.1:0", "--local-workers", "1", "--quiet"])
        .env("HOSTNAME", "host-second")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    for part in [
        "is owned by the seeker on host host-owner".to_string(),
        format!("pid {}", owner.id()),
        format!("serving 127.0.0.1:{owner_port}"),
        "--standby".to_string(),
    ] {
        assert!(stderr.contains(&part), "`{part}` missing from: {stderr}");
    }
    assert_eq!(
        health(second_port),
        Some(5),
        "a refused start must not serve"
    );
    assert!(
        owner.try_wait().unwrap().is_none(),
        "the owner stopped when a second start was refused"
    );
    assert!(
        wait(&mut owner, Duration::from_secs(300)).success(),
        "the owner's run failed"
    );
    assert_eq!(settled(&["--db", &db]) as u64, FINER_JOBS);
}

#[test]
fn a_standby_takes_over_a_killed_owner_and_the_run_ends_as_if_uninterrupted() {
    let Some(db) = Db::create("standby") else {
        return;
    };
    let base = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("standby-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let space = write_finer_space(&base.join("run"));
    let expected = expected_survivors(&space);
    let url = db.url();
    let source = ["--db", url.as_str()];

    let (a_port, b_port) = (free_port(), free_port());
    let mut a = seeker(&space, &url, a_port, "host-a", &["--local-workers", "0"]);
    wait_for_health(a_port, 0, Duration::from_secs(60));
    let mut b = seeker(
        &space,
        &url,
        b_port,
        "host-b",
        &["--local-workers", "0", "--standby"],
    );
    // The standby answers, but as not serving.
    wait_for_health(b_port, 4, Duration::from_secs(60));
    // One worker lists the standby first: it must find the owner by itself.
    let mut workers = vec![worker(&[a_port, b_port]), worker(&[b_port, a_port])];
    wait_until_settled(&source, 40);
    a.kill().unwrap();
    let _ = a.wait();
    let killed = Instant::now();
    let at_kill = settled(&source) as u64;
    assert!(
        at_kill < FINER_JOBS,
        "the run finished before its owner could be killed"
    );

    wait_for_health(b_port, 0, TAKEOVER_LIMIT);
    let takeover = killed.elapsed();
    eprintln!(
        "the standby served {:.1} s after the owner was killed (owner lease {} s); {at_kill} of {FINER_JOBS} jobs were settled then",
        takeover.as_secs_f64(),
        OWNER_LEASE.as_secs()
    );
    // On another host the owner's death is seen only through its lease: a
    // renewal every quarter of it leaves at least three quarters to run.
    assert!(
        takeover >= OWNER_LEASE * 3 / 4 - Duration::from_millis(500),
        "the standby took the run over after {takeover:?}, before the owner's lease could lapse"
    );
    assert!(
        wait(&mut b, Duration::from_secs(300)).success(),
        "the standby's run failed"
    );
    for w in &mut workers {
        assert!(
            wait(w, Duration::from_secs(60)).success(),
            "a worker did not leave when the run ended"
        );
    }
    let (survivors, all) = read_back(&source);
    assert_eq!(survivors, expected, "the survivors of an uninterrupted run");
    assert_eq!(
        all,
        (0..FINER_JOBS).collect::<Vec<u64>>(),
        "every job recorded exactly once"
    );
    let (host, epoch, expires_ms) = db.owner();
    assert_eq!(
        (host.as_str(), epoch),
        ("host-b", 2),
        "the standby owns the run"
    );
    assert_eq!(
        expires_ms, 0,
        "the standby released the run when it finished"
    );
    let log =
        std::fs::read_to_string(space.with_file_name(format!("host-b-{b_port}.log"))).unwrap();
    assert!(
        log.contains("took the run over (epoch 2) from the seeker on host host-a"),
        "the standby says whose run it took over: {log}"
    );
}

/// Fencing with real processes, on PostgreSQL: the owner is stopped
/// (SIGSTOP) past its lease, so that a standby on the same machine, which
/// sees the stopped process as alive, takes the run over only when the
/// lease lapses (or, if the owner stopped inside a transaction, when the
/// server ends that stalled session and frees its locks); then the old
/// owner is let go on (SIGCONT). Whatever it still had in hand is refused
/// by the fence, it finds the run taken at its next renewal and stops with
/// an error, and the run ends as an uninterrupted one.
#[test]
fn a_stalled_owner_is_fenced_out_and_stops_when_it_wakes() {
    let Some(pg) = Db::create("stalled") else {
        return;
    };
    let base = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("stalled-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let space = write_finer_space(&base.join("run"));
    let expected = expected_survivors(&space);
    let db = pg.url();
    let source = ["--db", db.as_str()];
    // A short lease, so that the stall need not be long.
    let lease = ["--owner-lease", "3", "--local-workers", "0"];
    let (a_port, b_port) = (free_port(), free_port());
    let mut a = seeker(&space, &db, a_port, "host-same", &lease);
    wait_for_health(a_port, 0, Duration::from_secs(60));
    let mut standby_args = lease.to_vec();
    standby_args.push("--standby");
    let mut b = seeker(&space, &db, b_port, "host-same", &standby_args);
    wait_for_health(b_port, 4, Duration::from_secs(60));
    let mut workers = vec![worker(&[a_port, b_port]), worker(&[a_port, b_port])];
    wait_until_settled(&source, 40);

    let signal = |name: &str, pid: u32| {
        let status = Command::new("kill")
            .args([name, &pid.to_string()])
            .status()
            .unwrap();
        assert!(status.success(), "kill {name} {pid}");
    };
    signal("-STOP", a.id());
    let stopped = Instant::now();
    // The lease, or the server's 30 s limit on a stalled transaction, and
    // a margin for the resume.
    wait_for_health(b_port, 0, Duration::from_secs(45));
    let takeover = stopped.elapsed();
    eprintln!(
        "the standby served {:.1} s after the owner was stopped (owner lease 3 s)",
        takeover.as_secs_f64()
    );
    assert!(
        takeover >= Duration::from_millis(2000),
        "the standby took the run from a live (stopped) owner after {takeover:?}, before its lease could lapse"
    );
    signal("-CONT", a.id());
    let status = wait(&mut a, Duration::from_secs(30));
    let log =
        std::fs::read_to_string(space.with_file_name(format!("host-same-{a_port}.log"))).unwrap();
    assert_eq!(
        status.code(),
        Some(1),
        "the deposed owner stops with an error: {log}"
    );
    // Its renewal finds the run taken; or, when it stopped inside a
    // transaction whose session the server has ended meanwhile, a call on
    // the dead connections may fail first.
    assert!(
        log.contains("this seeker lost the run and stops") || log.contains("error: the job table"),
        "the deposed owner says why it stopped: {log}"
    );

    assert!(
        wait(&mut b, Duration::from_secs(300)).success(),
        "the standby's run failed: {log}"
    );
    for w in &mut workers {
        assert!(
            wait(w, Duration::from_secs(60)).success(),
            "a worker did not leave when the run ended"
        );
    }
    let (survivors, all) = read_back(&source);
    assert_eq!(survivors, expected, "the survivors of an uninterrupted run");
    assert_eq!(
        all,
        (0..FINER_JOBS).collect::<Vec<u64>>(),
        "every job recorded exactly once"
    );
}
