//! A stalled owner holding SQLite's write lock, with real processes: an
//! owner `seeker start` is stopped with SIGSTOP and the run's database is
//! held in a write transaction (`BEGIN IMMEDIATE` on another connection,
//! as the owner would hold it were it stopped inside a write), while a
//! standby waits with a 2 s owner lease. The standby must not take the
//! run while the lock is held, say why once the lease has lapsed, keep
//! serving its viewer from the database (WAL readers do not wait for the
//! writer), and take the run over as soon as the lock is let go; the owner,
//! let go on, must find itself deposed and stop with exit status 1.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod cli_common;

use std::io::{Read as _, Write as _};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use sqlx::Connection as _;

const SEEKER: &str = env!("CARGO_BIN_EXE_seeker");

/// The owner lease of both seekers: short, so the test waits little.
const OWNER_LEASE_S: &str = "2";

/// How long the lock is held past the lease: past the store's 10 s busy
/// timeout, so that the standby's write has timed out at least once.
const HOLD_PAST_LEASE: Duration = Duration::from_secs(13);

struct Reaped(Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .args(["-CONT", &self.0.id().to_string()])
            .stderr(Stdio::null())
            .status();
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

fn seeker(space: &Path, db: &str, port: u16, http: u16, log: &Path, standby: bool) -> Reaped {
    let log = std::fs::File::create(log).expect("log");
    let mut cmd = Command::new(SEEKER);
    cmd.args(["start", "--space", space.to_str().unwrap(), "--db", db])
        .args(["--listen", &format!("127.0.0.1:{port}")])
        .args(["--http", &format!("127.0.0.1:{http}")])
        .args(["--local-workers", "0", "--owner-lease", OWNER_LEASE_S])
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(log);
    if standby {
        cmd.arg("--standby");
    }
    Reaped(cmd.spawn().expect("seeker start"))
}

/// The exit status of `seeker health` at `port`: 0 serving, 4 not serving,
/// 5 no answer.
fn health(port: u16) -> Option<i32> {
    Command::new(SEEKER)
        .args(["health", "--addr", &format!("127.0.0.1:{port}")])
        .args(["--timeout", "2"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .expect("seeker health")
        .code()
}

fn wait_for_health(port: u16, code: i32, limit: Duration) -> Duration {
    let since = Instant::now();
    while health(port) != Some(code) {
        assert!(
            since.elapsed() < limit,
            "the seeker at {port} did not reach health {code} within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    since.elapsed()
}

/// The body of `GET path` at `addr` if it answers 200.
fn get(addr: SocketAddr, path: &str) -> Option<String> {
    let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(2)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    write!(s, "GET {path} HTTP/1.0\r\nHost: {addr}\r\n\r\n").ok()?;
    let mut text = String::new();
    s.read_to_string(&mut text).ok()?;
    let (head, body) = text.split_once("\r\n\r\n")?;
    head.split(' ')
        .nth(1)
        .is_some_and(|code| code == "200")
        .then(|| body.to_string())
}

fn signal(child: &Reaped, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.0.id().to_string()])
        .status()
        .expect("kill")
        .success();
    assert!(ok, "kill {sig}");
}

#[test]
fn a_standby_waits_out_a_stalled_sqlite_writer_and_takes_over_when_it_lets_go() {
    let dir =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("stalled-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let space = cli_common::write_space(&dir);
    let db_path = dir.join("run.db");
    let db = format!("sqlite://{}", db_path.display());
    let (owner_port, owner_http) = (free_port(), free_port());
    let owner = seeker(
        &space,
        &db,
        owner_port,
        owner_http,
        &dir.join("owner.log"),
        false,
    );
    wait_for_health(owner_port, 0, Duration::from_secs(60));
    let (standby_port, standby_http) = (free_port(), free_port());
    let standby_log = dir.join("standby.log");
    let mut standby = seeker(&space, &db, standby_port, standby_http, &standby_log, true);
    wait_for_health(standby_port, 4, Duration::from_secs(30));

    // The owner stops, and the database's write lock is held as a write
    // transaction of a stopped owner would hold it.
    signal(&owner, "-STOP");
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    let mut lock = rt.block_on(async {
        let options = sqlx::sqlite::SqliteConnectOptions::new()
            .filename(&db_path)
            .busy_timeout(Duration::from_secs(10));
        let mut conn = sqlx::SqliteConnection::connect_with(&options)
            .await
            .expect("open the run's database");
        sqlx::query("BEGIN IMMEDIATE")
            .execute(&mut conn)
            .await
            .expect("take the write lock");
        conn
    });
    let locked = Instant::now();

    // Past the lease and a busy timeout, the standby still waits, says why,
    // and its viewer still reads the run.
    let standby_viewer: SocketAddr = format!("127.0.0.1:{standby_http}").parse().unwrap();
    let lease = Duration::from_secs(OWNER_LEASE_S.parse().unwrap());
    while locked.elapsed() < lease + HOLD_PAST_LEASE {
        assert_eq!(
            health(standby_port),
            Some(4),
            "the standby took the run while it was locked"
        );
        std::thread::sleep(Duration::from_millis(500));
    }
    let log = std::fs::read_to_string(&standby_log).expect("standby log");
    assert!(
        log.contains("but its database cannot be written") && log.contains("database is locked"),
        "{log}"
    );
    let funnel = get(standby_viewer, "/api/funnel").expect("the standby's viewer reads");
    assert!(funnel.contains("\"total\":2"), "{funnel}");

    // Let go: the standby takes over at once.
    rt.block_on(async {
        sqlx::query("ROLLBACK")
            .execute(&mut lock)
            .await
            .expect("release the write lock");
        lock.close().await.expect("close");
    });
    let took = wait_for_health(standby_port, 0, Duration::from_secs(15));
    println!("the standby served {took:?} after the write lock was let go");

    // The owner, let go on, finds the run taken and stops with an error.
    signal(&owner, "-CONT");
    let mut owner = owner;
    let since = Instant::now();
    let status = loop {
        if let Some(status) = owner.0.try_wait().expect("wait") {
            break status;
        }
        assert!(
            since.elapsed() < Duration::from_secs(20),
            "the deposed owner did not stop"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    assert_eq!(status.code(), Some(1));
    let log = std::fs::read_to_string(dir.join("owner.log")).expect("owner log");
    assert!(log.contains("lost the run"), "{log}");

    signal(&standby, "-TERM");
    let status = standby.0.wait().expect("standby exit");
    assert_eq!(
        status.code(),
        Some(3),
        "a start stopped before the run finished"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
