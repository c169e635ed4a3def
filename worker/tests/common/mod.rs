//! Helpers shared by the end-to-end tests that run real `seeker` and
//! `worker` processes: the binaries, a small space with a known answer, the
//! brute-force front it must end with, and reading a run back through the
//! seeker's own commands.

// Each test file uses its own subset of these.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use seeker_model::evaluate::Evaluator;
use seeker_model::space::{Sense, Space};

pub const WORKER: &str = env!("CARGO_BIN_EXE_worker");

/// The seeker binary sits beside the worker's in the target folder; a
/// workspace test run builds both.
pub fn seeker_bin() -> PathBuf {
    let bin = Path::new(WORKER).with_file_name(format!("seeker{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.exists(),
        "{} is missing: build it with cargo build -p seeker",
        bin.display()
    );
    bin
}

pub fn root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// The example space and the files it names, copied to `dir`.
pub fn copy_fmtv_space(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    for entry in std::fs::read_dir(root().join("examples")).unwrap() {
        let path = entry.unwrap().path();
        if path.is_file() {
            std::fs::copy(&path, dir.join(path.file_name().unwrap())).unwrap();
        }
    }
    dir.join("fmtv-space.toml")
}

/// A 72-candidate space with a gradability constraint and three criteria.
pub fn write_space(dir: &Path) -> PathBuf {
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

/// Candidates of [`write_finer_space`].
pub const FINER_JOBS: u64 = 1944;

/// The space of [`write_space`] with 27 times the axle ratios (1,944
/// candidates): for the tests that stop or cut a run in the middle and need
/// it to outlast what they do. At 216 candidates, once a candidate cost a
/// few milliseconds, two local workers finished the run before the stop
/// that the test sends after the first results reached it.
pub fn write_finer_space(dir: &Path) -> PathBuf {
    let space = write_space(dir);
    let text = std::fs::read_to_string(&space).unwrap();
    let finer = "axle_ratio = { start = 9.0, stop = 10.61, step = 0.02 }";
    let text = text.replace(
        "axle_ratio = { start = 9.0, stop = 10.6, step = 0.8 }",
        finer,
    );
    assert!(text.contains(finer));
    std::fs::write(&space, text).unwrap();
    assert_eq!(Space::load(&space).unwrap().size(), FINER_JOBS);
    space
}

/// The survivors computed without the seeker: every candidate evaluated in
/// this process, the constraint applied, then an O(n^2) dominance check.
pub fn expected_survivors(space_path: &Path) -> Vec<u64> {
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
                    Sense::Minimize => m[&cr.metric],
                    Sense::Maximize => -m[&cr.metric],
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

/// Job ids in the CSV a read command prints, sorted.
pub fn ids(args: &[&str]) -> Vec<u64> {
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
}

/// Job ids of `seeker survivors --format csv`, and of `export --all` with
/// how many rows each job has, from a run's `source` (`--space FILE` or
/// `--db URL`).
pub fn read_back(source: &[&str]) -> (Vec<u64>, Vec<u64>) {
    let with = |cmd: &[&str]| -> Vec<u64> {
        let mut args: Vec<&str> = cmd.to_vec();
        args.extend_from_slice(source);
        args.extend_from_slice(&["--format", "csv"]);
        ids(&args)
    };
    (with(&["survivors"]), with(&["export", "--all"]))
}

pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

pub fn wait(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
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

/// Settled jobs so far, from the export of `source` (SQLite runs in WAL
/// mode and PostgreSQL both let a reader look without disturbing the run).
pub fn settled(source: &[&str]) -> usize {
    let out = Command::new(seeker_bin())
        .args(["export", "--all"])
        .args(source)
        .args(["--format", "csv"])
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

pub fn wait_until_settled(source: &[&str], at_least: usize) {
    let deadline = Instant::now() + Duration::from_secs(120);
    while settled(source) < at_least {
        assert!(Instant::now() < deadline, "the run made no progress");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// A child process killed when dropped, so a failing test leaves no
/// seeker or worker running behind it.
pub struct Reaped(pub Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

impl std::ops::Deref for Reaped {
    type Target = Child;
    fn deref(&self) -> &Child {
        &self.0
    }
}

impl std::ops::DerefMut for Reaped {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.0
    }
}

/// Waits for the seeker to finish and then for each worker to leave, and
/// checks the run's answer: the `expected` survivors, and each of the
/// `jobs` jobs recorded exactly once.
pub fn finish_and_check(
    seeker: &mut Child,
    workers: &mut [Child],
    source: &[&str],
    expected: &[u64],
    jobs: u64,
) {
    assert!(
        wait(seeker, Duration::from_secs(300)).success(),
        "the seeker failed"
    );
    for w in workers {
        assert!(
            wait(w, Duration::from_secs(60)).success(),
            "a worker did not leave when the run ended"
        );
    }
    let (survivors, all) = read_back(source);
    assert_eq!(survivors, expected);
    assert_eq!(
        all,
        (0..jobs).collect::<Vec<u64>>(),
        "every job recorded exactly once"
    );
}
