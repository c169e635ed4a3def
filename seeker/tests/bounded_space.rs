//! Bounded spaces with real `seeker start` processes: a space past the
//! candidate limit is refused before anything is written, naming the file
//! and the count, `--max-candidates` moves the limit, and a big space is
//! enumerated after the gRPC port opens, with its progress in `status`.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod cli_common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use cli_common::write_space;

const SEEKER: &str = env!("CARGO_BIN_EXE_seeker");

/// A seeker killed and reaped when dropped, so that a failed assertion
/// does not leave it running (one did, enumerating for forty minutes).
struct Reaped(Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn fresh_dir(name: &str) -> PathBuf {
    let dir =
        PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
    std::fs::copy(examples.join("fmtv.toml"), dir.join("fmtv.toml")).unwrap();
    dir
}

/// A space of the example truck with `variables` (TOML lines) and one
/// cheap test, written into `dir`.
fn write_grid(dir: &Path, name: &str, variables: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(
        &path,
        format!(
            "vehicle = \"fmtv.toml\"\npowertrain = \"series\"\n\n[variables]\n{variables}\n\
             [[tests]]\nname = \"grade20\"\nkind = \"accel\"\ngrade_pct = 20\n\n\
             [objectives]\ncriteria = [\"grade20.top_speed_mph:max\"]\n"
        ),
    )
    .unwrap();
    path
}

fn start_args(space: &Path) -> Command {
    let mut c = Command::new(SEEKER);
    c.args(["start", "--space", space.to_str().unwrap(), "--quiet"])
        .args(["--listen", "127.0.0.1:0", "--http", "127.0.0.1:0"]);
    c
}

#[test]
fn a_space_past_the_limit_is_refused_before_anything_is_written() {
    let dir = fresh_dir("bounded-refused");
    // 4000 × 1000 × 1000 × 250 = 10^12 candidates, each axis within the
    // bounds on one variable.
    let space = write_grid(
        &dir,
        "huge.toml",
        "axle_ratio = { start = 1.0, stop = 40.99, step = 0.01 }\n\
         motor_peak_torque_nm = { start = 100, stop = 10090, step = 10 }\n\
         payload_kg = { start = 0, stop = 9990, step = 10 }\n\
         engine_hp = { start = 200, stop = 449, step = 1 }\n",
    );
    let started = Instant::now();
    let out = start_args(&space).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(
            "huge.toml: the space has 1000000000000 candidates, more than the 10000000 allowed; \
             raise --max-candidates to run it"
        ),
        "{stderr}"
    );
    assert!(started.elapsed() < Duration::from_secs(10));
    assert!(
        !dir.join("huge.db").exists(),
        "a job table was written for a refused space"
    );

    // The limit is the flag's: two candidates past a limit of one are
    // refused, and run under a limit of two.
    let small = write_space(&dir.join("small"));
    let out = start_args(&small)
        .args(["--max-candidates", "1", "--local-workers", "1"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("space.toml: the space has 2 candidates, more than the 1 allowed"),
        "{stderr}"
    );
    assert!(!small.with_extension("db").exists());
    let out = start_args(&small)
        .args(["--max-candidates", "2", "--local-workers", "1"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `seeker status --seeker URL --json`, or `None` while nothing answers.
fn status_json(url: &str) -> Option<serde_json::Value> {
    let out = Command::new(SEEKER)
        .args(["status", "--seeker", url, "--json"])
        .output()
        .unwrap();
    out.status
        .success()
        .then(|| serde_json::from_slice(&out.stdout).unwrap())
}

fn total(s: &serde_json::Value) -> u64 {
    ["pending", "leased", "done", "failed", "rejected"]
        .iter()
        .map(|k| s[*k].as_u64().unwrap())
        .sum()
}

#[test]
fn a_big_space_is_enumerated_after_the_port_opens_with_progress_in_status() {
    let dir = fresh_dir("bounded-background");
    // 4000 × 100 = 400,000 candidates: seconds of inserting.
    let n = 400_000;
    let space = write_grid(
        &dir,
        "big.toml",
        "axle_ratio = { start = 1.0, stop = 40.99, step = 0.01 }\n\
         motor_peak_torque_nm = { start = 100, stop = 1090, step = 10 }\n",
    );
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut seeker = Reaped(
        Command::new(SEEKER)
            .args(["start", "--space", space.to_str().unwrap(), "--quiet"])
            .args(["--listen", &format!("127.0.0.1:{port}")])
            .args(["--http", "127.0.0.1:0", "--local-workers", "0"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let url = format!("http://127.0.0.1:{port}");
    let deadline = Instant::now() + Duration::from_secs(60);
    let first = loop {
        if let Some(s) = status_json(&url) {
            break s;
        }
        assert!(Instant::now() < deadline, "the seeker never answered");
        std::thread::sleep(Duration::from_millis(20));
    };
    // The port answers while the table is still being filled.
    assert_eq!(first["enumeration_complete"], false, "{first}");
    assert_eq!(first["candidates"], n, "{first}");
    assert!(total(&first) < n, "{first}");
    // The enumeration goes on to the end in the background.
    let last = loop {
        let s = status_json(&url).expect("the seeker answers");
        if s["enumeration_complete"] == true {
            break s;
        }
        assert!(Instant::now() < deadline, "the enumeration never finished");
        std::thread::sleep(Duration::from_millis(200));
    };
    assert_eq!(total(&last), n, "{last}");
    assert_eq!(last["pending"], n, "{last}");
    let _ = Command::new("kill")
        .args(["-TERM", &seeker.0.id().to_string()])
        .status();
    let deadline = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(s) = seeker.0.try_wait().unwrap() {
            break s;
        }
        if Instant::now() > deadline {
            panic!("the seeker did not stop on SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(status.code(), Some(3));
    let _ = std::fs::remove_dir_all(&dir);
}
