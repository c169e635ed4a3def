//! A run across three hosts on one machine. The test makes two network
//! namespaces, each joined to this one by a veth pair with its own /24: this
//! namespace is the seeker's host (with PostgreSQL on its loopback), each
//! namespace a worker host that reaches the seeker only over its link. In
//! the middle of the run one worker host's link is taken down long enough
//! for the seeker to expire its leases (and for the worker to find its
//! connection dead), then brought back up; the run is paused for the end of
//! the cut so that work is left however fast the other worker is. The run must
//! finish with every job recorded exactly once and the survivors of an
//! uninterrupted single-process evaluation, and the cut-off worker must
//! rejoin by itself and complete jobs again.
//!
//! It needs root (for `ip netns` and veth) and the local PostgreSQL, so it
//! is `#[ignore]`d in a plain `cargo test` (listed as ignored, with the
//! reason) and run by CI, as root, with `cargo test -- --ignored`; run that
//! way without root it fails.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use common::{
    Reaped, WORKER, expected_survivors, free_port, read_back, seeker_bin, wait, write_finer_space,
};

/// The seeker's lease TTL for this run: short, so that the cut need not be
/// long, but many times a heartbeat's round trip.
const LEASE_TTL_S: u64 = 2;

const JOBS: u64 = common::FINER_JOBS;

/// How long the link stays down: past the TTL, and past the worker's
/// keep-alive ping and its timeout (5 s each), so that the worker finds its
/// connection dead and has to make a new one when the link is back.
const CUT: Duration = Duration::from_secs(14);

fn running_as_root() -> bool {
    // The effective uid is the second field of the `Uid:` line.
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("Uid:"))
                .and_then(|l| l.split_whitespace().nth(2).map(|u| u == "0"))
        })
        .unwrap_or(false)
}

/// Runs a command and fails the test with its standard error if it fails.
fn run(program: &str, args: &[&str]) -> String {
    let out = Command::new(program)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {program}: {e}"));
    assert!(
        out.status.success(),
        "{program} {} failed: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr).trim()
    );
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

/// One worker host: a namespace, and the veth pair joining it to the
/// seeker's host.
struct Host {
    ns: String,
    /// The seeker's end of the link, in this namespace.
    near_if: String,
    /// The seeker's address on this link.
    seeker_ip: String,
}

/// The hosts of the test; removed when dropped, so a failing test leaves no
/// namespaces behind. Removing a namespace removes the veth end inside it,
/// and with it the peer.
struct Net {
    hosts: Vec<Host>,
}

impl Net {
    fn create(count: usize) -> Net {
        let pid = std::process::id();
        let mut net = Net { hosts: vec![] };
        for i in 0..count {
            // Interface names have at most 15 characters.
            let ns = format!("seeker-e2e-{pid}-{i}");
            let near_if = format!("skn{i}{}", pid % 100_000);
            let far_if = format!("skf{i}{}", pid % 100_000);
            let octet = (pid % 100) * 2 + i as u32 + 20;
            let seeker_ip = format!("10.213.{octet}.1");
            let worker_ip = format!("10.213.{octet}.2");
            run("ip", &["netns", "add", &ns]);
            net.hosts.push(Host {
                ns: ns.clone(),
                near_if: near_if.clone(),
                seeker_ip: seeker_ip.clone(),
            });
            run(
                "ip",
                &[
                    "link", "add", &near_if, "type", "veth", "peer", "name", &far_if,
                ],
            );
            run("ip", &["link", "set", &far_if, "netns", &ns]);
            run(
                "ip",
                &["addr", "add", &format!("{seeker_ip}/24"), "dev", &near_if],
            );
            run("ip", &["link", "set", &near_if, "up"]);
            run(
                "ip",
                &[
                    "-n",
                    &ns,
                    "addr",
                    "add",
                    &format!("{worker_ip}/24"),
                    "dev",
                    &far_if,
                ],
            );
            run("ip", &["-n", &ns, "link", "set", &far_if, "up"]);
            run("ip", &["-n", &ns, "link", "set", "lo", "up"]);
        }
        net
    }

    /// Takes host `i`'s link down at the seeker's end: the cable is cut,
    /// and neither side hears anything from the other.
    fn cut(&self, i: usize) {
        run("ip", &["link", "set", &self.hosts[i].near_if, "down"]);
    }

    fn restore(&self, i: usize) {
        run("ip", &["link", "set", &self.hosts[i].near_if, "up"]);
    }
}

impl Drop for Net {
    fn drop(&mut self) {
        for h in &self.hosts {
            let _ = Command::new("ip").args(["netns", "del", &h.ns]).status();
            // The veth may be left if the namespace never received its end.
            let _ = Command::new("ip")
                .args(["link", "del", &h.near_if])
                .stderr(Stdio::null())
                .status();
        }
    }
}

/// A database of its own on the local PostgreSQL, dropped at the end.
struct Db {
    name: String,
}

impl Db {
    fn create() -> Db {
        let name = format!("seeker_netns_{}", std::process::id());
        psql("test", &format!("DROP DATABASE IF EXISTS {name}"));
        psql("test", &format!("CREATE DATABASE {name}"));
        Db { name }
    }

    fn url(&self) -> String {
        format!("postgres://postgres@127.0.0.1:5432/{}", self.name)
    }

    fn query(&self, sql: &str) -> String {
        psql(&self.name, sql)
    }

    /// A count, or `None` while the query cannot run yet (the seeker has not
    /// made its tables).
    fn try_count(&self, sql: &str) -> Option<u64> {
        let out = Command::new("psql")
            .args([
                "-h",
                "127.0.0.1",
                "-U",
                "postgres",
                "-d",
                &self.name,
                "-At",
                "-c",
                sql,
            ])
            .output()
            .ok()?;
        if !out.status.success() {
            return None;
        }
        String::from_utf8_lossy(&out.stdout).trim().parse().ok()
    }

    fn count(&self, sql: &str) -> u64 {
        let text = self.query(sql);
        text.parse()
            .unwrap_or_else(|_| panic!("`{sql}` gave `{text}`, not a count"))
    }
}

impl Drop for Db {
    fn drop(&mut self) {
        let _ = Command::new("psql")
            .args(["-h", "127.0.0.1", "-U", "postgres", "-d", "test", "-c"])
            .arg(format!(
                "DROP DATABASE IF EXISTS {} WITH (FORCE)",
                self.name
            ))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status();
    }
}

fn psql(db: &str, sql: &str) -> String {
    run(
        "psql",
        &[
            "-h",
            "127.0.0.1",
            "-U",
            "postgres",
            "-d",
            db,
            "-v",
            "ON_ERROR_STOP=1",
            "-At",
            "-c",
            sql,
        ],
    )
}

/// Jobs settled by the worker registered as `name` (under any of its ids,
/// should it have registered again).
fn settled_by(db: &Db, name: &str) -> u64 {
    db.count(&format!(
        "SELECT count(*) FROM jobs j JOIN workers w ON w.id = j.worker_id \
         WHERE w.name = '{name}' AND j.state IN ('done', 'rejected', 'failed')"
    ))
}

fn leased_by(db: &Db, name: &str) -> u64 {
    db.count(&format!(
        "SELECT count(*) FROM jobs j JOIN workers w ON w.id = j.worker_id \
         WHERE w.name = '{name}' AND j.state = 'leased'"
    ))
}

fn settled(db: &Db) -> u64 {
    db.count("SELECT count(*) FROM jobs WHERE state IN ('done', 'rejected', 'failed')")
}

fn now_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_millis() as u64
}

fn wait_for(what: &str, limit: Duration, mut ok: impl FnMut() -> bool) {
    let deadline = Instant::now() + limit;
    while !ok() {
        assert!(
            Instant::now() < deadline,
            "{what} did not happen within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The value of a counter on the seeker's /metrics page.
fn metric(http_port: u16, name: &str) -> Option<f64> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(("127.0.0.1", http_port)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    write!(
        s,
        "GET /metrics HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n"
    )
    .ok()?;
    let mut text = String::new();
    s.read_to_string(&mut text).ok()?;
    text.lines()
        .find(|l| l.split_whitespace().next() == Some(name))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
}

/// Pauses or resumes the run over the seeker's control service.
fn set_paused(port: u16, paused: bool) {
    use seeker_proto::control_service_client::ControlServiceClient;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let mut c = ControlServiceClient::connect(format!("http://127.0.0.1:{port}"))
            .await
            .unwrap();
        if paused {
            c.pause(seeker_proto::PauseRequest {}).await.unwrap();
        } else {
            c.resume(seeker_proto::ResumeRequest {}).await.unwrap();
        }
    });
}

fn log_file(dir: &Path, name: &str) -> std::fs::File {
    std::fs::File::create(dir.join(name)).unwrap()
}

fn start_seeker(space: &Path, db: &Db, port: u16, http_port: u16, dir: &Path) -> Reaped {
    Reaped(
        Command::new(seeker_bin())
            .args(["start", "--space", space.to_str().unwrap(), "--quiet"])
            .args(["--db", &db.url(), "--local-workers", "0"])
            .args(["--listen", &format!("0.0.0.0:{port}")])
            // The namespaces' network is private to this test, so the
            // seeker serves it without a token, as it must be told to.
            .arg("--insecure-no-token")
            .args(["--http", &format!("127.0.0.1:{http_port}")])
            .args(["--lease-ttl", &LEASE_TTL_S.to_string()])
            .args(["--log-format", "json"])
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(log_file(dir, "seeker.log"))
            .spawn()
            .unwrap(),
    )
}

fn start_worker(host: &Host, name: &str, port: u16, dir: &Path) -> Reaped {
    Reaped(
        Command::new("ip")
            .args(["netns", "exec", &host.ns, WORKER])
            .args(["--seeker", &format!("http://{}:{port}", host.seeker_ip)])
            .args(["--threads", "1", "--batch", "2", "--name", name])
            .args(["--log-format", "json"])
            .stdout(Stdio::null())
            .stderr(log_file(dir, &format!("{name}.log")))
            .spawn()
            .unwrap(),
    )
}

/// Ignored in a plain `cargo test`, so that a user who is not root sees it
/// listed as ignored with its reason instead of a quiet pass; CI runs it
/// with `cargo test -- --ignored` as root, and there it fails if it cannot.
#[test]
#[ignore = "needs root (network namespaces and veth pairs); CI runs it with --ignored"]
fn a_worker_host_cut_off_mid_run_loses_its_leases_then_rejoins() {
    assert!(
        running_as_root(),
        "the multi-host test makes network namespaces and veth pairs, which needs root"
    );
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("netns-e2e-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    // So that the run outlasts the cut with work to spare.
    let space = write_finer_space(&dir.join("run"));
    assert_eq!(
        seeker_model::space::Space::load(&space).unwrap().size(),
        JOBS
    );
    let net = Net::create(2);
    let db = Db::create();

    let port = free_port();
    let http_port = free_port();
    let mut seeker = start_seeker(&space, &db, port, http_port, &dir);
    let mut steady = start_worker(&net.hosts[0], "host-a", port, &dir);
    let mut cut_off = start_worker(&net.hosts[1], "host-b", port, &dir);

    wait_for("the job table filled", Duration::from_secs(60), || {
        db.try_count("SELECT count(*) FROM jobs") == Some(JOBS)
    });
    // Cut host-b while it holds a lease, so that there is a lease to
    // expire: its jobs take milliseconds, and between two leases it may
    // hold none.
    wait_for(
        "both workers completing jobs, host-b holding a lease",
        Duration::from_secs(120),
        || {
            settled_by(&db, "host-a") >= 2
                && settled_by(&db, "host-b") >= 2
                && leased_by(&db, "host-b") > 0
        },
    );

    // Host-b may finish the lease it held between the check above and the
    // link going down, and then no lease of it is left to expire: the cut
    // is made again until one is caught behind it. A completion sent just
    // before the cut has a moment to land before the count.
    let mut tries = 1;
    loop {
        net.cut(1);
        std::thread::sleep(Duration::from_millis(300));
        if leased_by(&db, "host-b") > 0 {
            break;
        }
        assert!(
            tries < 5,
            "host-b held no lease behind the cut in {tries} tries"
        );
        tries += 1;
        net.restore(1);
        wait_for(
            "host-b holding a lease again",
            Duration::from_secs(60),
            || leased_by(&db, "host-b") > 0,
        );
    }
    let cut_at = Instant::now();
    let at_cut = settled(&db);
    let b_at_cut = settled_by(&db, "host-b");
    // Host-a carries on alone while the seeker hears nothing from host-b.
    wait_for(
        "host-a working on while host-b is cut off",
        Duration::from_secs(60),
        || settled(&db) >= at_cut + 2,
    );
    // The run is paused for the rest of the cut, so that however fast
    // host-a is, work is left for host-b to come back to. Paused before
    // host-b's leases are seen to expire, because a fast host-a could
    // otherwise finish the run between two polls of the expiry, and the
    // seeker that answers them would be gone.
    set_paused(port, true);
    // Host-b's leases expire and go back to the queue.
    wait_for("host-b's leases expiring", Duration::from_secs(60), || {
        leased_by(&db, "host-b") == 0
            && metric(http_port, "seeker_lease_expiries_total").is_some_and(|v| v >= 1.0)
    });
    let left = JOBS - settled(&db);
    assert!(
        left >= 30,
        "only {left} jobs were left at the pause; the run is too short to see host-b rejoin"
    );
    std::thread::sleep(CUT.saturating_sub(cut_at.elapsed()));
    assert_eq!(
        settled_by(&db, "host-b"),
        b_at_cut,
        "a cut-off worker completed a job"
    );
    eprintln!(
        "link of host-b restored after {:.1} s with {left} of {JOBS} jobs left",
        cut_at.elapsed().as_secs_f64()
    );

    let restored_ms = now_ms();
    net.restore(1);
    // host-b is heard from again before the run goes on.
    wait_for("host-b heartbeating again", Duration::from_secs(60), || {
        db.count(&format!(
            "SELECT count(*) FROM workers WHERE name = 'host-b' AND last_heartbeat_ms > {restored_ms}"
        )) >= 1
    });
    set_paused(port, false);

    assert!(
        wait(&mut seeker, Duration::from_secs(300)).success(),
        "the seeker failed; see {}",
        dir.join("seeker.log").display()
    );
    for w in [&mut steady, &mut cut_off] {
        assert!(
            wait(w, Duration::from_secs(60)).success(),
            "a worker did not finish; see the logs in {}",
            dir.display()
        );
    }

    // host-b came back by itself and completed jobs after the link did.
    let after = db.count(&format!(
        "SELECT count(*) FROM results r JOIN jobs j ON j.id = r.job_id \
         JOIN workers w ON w.id = j.worker_id \
         WHERE w.name = 'host-b' AND r.recorded_ms > {restored_ms}"
    ));
    assert!(
        after >= 1,
        "host-b completed nothing after its link came back; see {}",
        dir.join("host-b.log").display()
    );
    // ...over a new connection: it noticed the old one was dead and said so
    // in its log when the seeker answered again.
    let log = std::fs::read_to_string(dir.join("host-b.log")).unwrap();
    let events: Vec<serde_json::Value> = log
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    // Registration may also have waited for the seeker to listen; only the
    // calls of the run itself count here.
    let said = |prefix: &str, and: &str| {
        events.iter().any(|e| {
            e["fields"]["message"]
                .as_str()
                .is_some_and(|m| m.starts_with(prefix) && m.contains(and))
                && e["fields"]["what"] != "register"
        })
    };
    assert!(
        said("the seeker at http://", "does not answer; retrying in")
            && said("the seeker answers again", ""),
        "host-b never found its connection dead and came back: {log}"
    );

    let url = db.url();
    let (survivors, all) = read_back(&["--db", &url]);
    assert_eq!(
        all,
        (0..JOBS).collect::<Vec<u64>>(),
        "every job recorded exactly once"
    );
    assert_eq!(db.count("SELECT count(*) FROM results"), JOBS);
    assert_eq!(survivors, expected_survivors(&space));
    drop(net);
}
