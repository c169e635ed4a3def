//! End to end on loopback with real processes: `seeker start` with its own
//! workers, with remote `worker` processes one of which is killed, and with
//! the seeker itself killed and restarted. Every run must record each job
//! once and end with exactly the survivors of an uninterrupted run, which
//! are checked against a brute-force Pareto front of the evaluator's own
//! results.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use seeker::evaluate::Evaluator;
use seeker::space::{Sense, Space};

const WORKER: &str = env!("CARGO_BIN_EXE_worker");

/// The seeker binary sits beside the worker's in the target folder; a
/// workspace test run builds both.
fn seeker_bin() -> PathBuf {
    let bin = Path::new(WORKER).with_file_name(format!("seeker{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.exists(),
        "{} is missing: build it with cargo build -p seeker",
        bin.display()
    );
    bin
}

fn root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// A 72-candidate space with a gradability constraint and three criteria.
fn write_space(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    for f in ["fmtv.toml", "mission-onroad.toml"] {
        std::fs::copy(root().join("examples").join(f), dir.join(f)).unwrap();
    }
    let path = dir.join("space.toml");
    std::fs::write(
        &path,
        r#"
vehicle = "fmtv.toml"
powertrain = "series"

[variables]
axle_ratio = { start = 9.0, stop = 10.6, step = 0.8 }
motor_peak_torque_nm = [748, 941]
storage_parallel = [1, 3]
storage_type = ["ultracapacitor", "nimh"]

[[coupled]]
engine_hp = [305, 355]
generator_kw = [265, 305]

[branch.storage_type.ultracapacitor]
cell_resistance_ohm = [7e-4, 1e-3]

[[tests]]
name = "grade60"
kind = "accel"
grade_pct = 60

[[tests]]
name = "on_road"
kind = "mission"
mission = "mission-onroad.toml"
duration_s = 600

[objectives]
criteria = ["on_road.equivalent_fuel_gal:min", "grade60.top_speed_mph:max", "on_road.powertrain_mass_increase_kg:min"]
constraints = ["grade60.can_move == 1"]
"#,
    )
    .unwrap();
    path
}

/// The survivors computed without the seeker: every candidate evaluated in
/// this process, the constraint applied, then an O(n^2) dominance check.
fn expected_survivors(space_path: &Path) -> Vec<u64> {
    let space = Space::load(space_path).unwrap();
    let eval = Evaluator::new(&space).unwrap();
    let mut feasible = vec![];
    for c in space.candidates() {
        let m = eval.evaluate(&c.design).unwrap();
        if space.constraints.iter().all(|k| k.holds(m[&k.metric])) {
            let obj: Vec<f64> = space
                .criteria
                .iter()
                .map(|cr| match cr.sense {
                    Sense::Min => m[&cr.metric],
                    Sense::Max => -m[&cr.metric],
                })
                .collect();
            feasible.push((c.index, obj));
        }
    }
    let dominates = |a: &[f64], b: &[f64]| {
        a.iter().zip(b).all(|(x, y)| x <= y) && a.iter().zip(b).any(|(x, y)| x < y)
    };
    let mut out: Vec<u64> = feasible
        .iter()
        .filter(|(_, b)| !feasible.iter().any(|(_, a)| dominates(a, b)))
        .map(|(i, _)| *i)
        .collect();
    out.sort();
    out
}

/// Job ids of `seeker survivors --format csv`, and of `export --all` with
/// how many rows each job has.
fn read_back(space: &Path) -> (Vec<u64>, Vec<u64>) {
    let ids = |args: &[&str]| -> Vec<u64> {
        let out = Command::new(seeker_bin()).args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8(out.stdout).unwrap();
        let mut v: Vec<u64> = text
            .lines()
            .skip(1)
            .map(|l| l.split(',').next().unwrap().parse().unwrap())
            .collect();
        v.sort();
        v
    };
    let s = space.to_str().unwrap();
    (
        ids(&["survivors", "--space", s, "--format", "csv"]),
        ids(&["export", "--all", "--space", s, "--format", "csv"]),
    )
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn start(space: &Path, port: u16, local_workers: usize) -> Child {
    Command::new(seeker_bin())
        .args(["start", "--space", space.to_str().unwrap(), "--quiet"])
        .args([
            "--listen",
            &format!("127.0.0.1:{port}"),
            "--http",
            "127.0.0.1:0",
        ])
        .args(["--local-workers", &local_workers.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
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

fn wait(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("process did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Settled jobs so far, from the export (the database is SQLite in WAL
/// mode, so a reader does not disturb the run).
fn settled(space: &Path) -> usize {
    let out = Command::new(seeker_bin())
        .args([
            "export",
            "--all",
            "--space",
            space.to_str().unwrap(),
            "--format",
            "csv",
        ])
        .output()
        .unwrap();
    if !out.status.success() {
        return 0;
    }
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .count()
        .saturating_sub(1)
}

fn wait_until_settled(space: &Path, at_least: usize) {
    let deadline = Instant::now() + Duration::from_secs(120);
    while settled(space) < at_least {
        assert!(Instant::now() < deadline, "the run made no progress");
        std::thread::sleep(Duration::from_millis(100));
    }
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
    assert!(wait(&mut s, Duration::from_secs(300)).success());
    let (survivors, all) = read_back(&space);
    assert_eq!(survivors, expected);
    assert_eq!(
        all,
        (0..72).collect::<Vec<u64>>(),
        "every job recorded exactly once"
    );

    // 2. Remote workers only; one is killed with SIGKILL mid-run.
    let space = write_space(&base.join("remote"));
    let port = free_port();
    let mut s = start(&space, port, 0);
    let mut victim = worker(port);
    let mut others = vec![worker(port), worker(port)];
    wait_until_settled(&space, 5);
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
    assert!(wait(&mut s, Duration::from_secs(300)).success());
    for w in &mut others {
        assert!(
            wait(w, Duration::from_secs(60)).success(),
            "a worker did not leave when the run ended"
        );
    }
    let (survivors, all) = read_back(&space);
    assert_eq!(survivors, expected);
    assert_eq!(all, (0..72).collect::<Vec<u64>>());

    // 3. The seeker killed with SIGKILL mid-run and started again on the
    // same database.
    let space = write_space(&base.join("restart"));
    let port = free_port();
    let mut s = start(&space, port, 1);
    wait_until_settled(&space, 10);
    s.kill().unwrap();
    let _ = s.wait();
    let before = settled(&space);
    assert!(
        before < 72,
        "the run finished before it could be interrupted"
    );
    let mut s = start(&space, port, 2);
    assert!(wait(&mut s, Duration::from_secs(300)).success());
    let (survivors, all) = read_back(&space);
    assert_eq!(survivors, expected);
    assert_eq!(all, (0..72).collect::<Vec<u64>>());
}
