//! A guided search (`[search]` in the space file) with real `seeker start`
//! processes: it spends exactly its budget, one job per candidate; a seeker
//! killed with SIGKILL in the middle and started again ends with the same
//! job table and the same survivors as an uninterrupted run with the same
//! seed; and a space past the candidate limit is refused with a hint to
//! search it instead.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SEEKER: &str = env!("CARGO_BIN_EXE_seeker");

fn fresh_dir(name: &str) -> PathBuf {
    let dir =
        PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
    std::fs::copy(examples.join("fmtv.toml"), dir.join("fmtv.toml")).unwrap();
    dir
}

/// 41 axle ratios x 3 motors x 2 string counts x 7 engine and generator
/// pairs x (2 cell resistances + NiMH): 5,166 candidate numbers, 4,305
/// candidates once NiMH with one string is excluded, whose search meets a
/// coupled group, a branch, a categorical variable and an exclusion.
fn write_space(dir: &Path, search: &str) -> PathBuf {
    let path = dir.join("space.toml");
    std::fs::write(
        &path,
        format!(
            r#"
vehicle = "fmtv.toml"
powertrain = "series"

[variables]
axle_ratio = {{ start = 9.0, stop = 10.6, step = 0.04 }}
motor_peak_torque_nm = [748, 844, 941]
storage_type = ["ultracapacitor", "nimh"]
storage_parallel = [1, 2]

[[coupled]]
engine_hp = [305, 313, 322, 330, 338, 347, 355]
generator_kw = [265, 272, 278, 285, 292, 298, 305]

[branch.storage_type.ultracapacitor]
cell_resistance_ohm = [7e-4, 1e-3]

[[exclude]]
storage_type = "nimh"
storage_parallel = 1

[[tests]]
name = "accel"
kind = "accel"

[objectives]
criteria = ["accel.top_speed_mph:max", "accel.distance_10s_m:max", "accel.time_0_30mph_s:min"]

[search]
{search}
"#
        ),
    )
    .unwrap();
    path
}

fn start(space: &Path) -> Command {
    let mut c = Command::new(SEEKER);
    c.args(["start", "--space", space.to_str().unwrap()])
        .args(["--listen", "127.0.0.1:0", "--http", "127.0.0.1:0"])
        .args(["--local-workers", "2", "--log-format", "json"])
        .env_remove("RUST_LOG");
    c
}

/// The survivors of a finished run as `seeker export` writes them, every
/// column, in job order.
fn export(space: &Path) -> String {
    let out = Command::new(SEEKER)
        .args(["export", "--all", "--space", space.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn run_to_end(space: &Path) -> String {
    let out = start(space).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

const SEARCH: &str = "strategy = \"refine\"\nbudget = 150\npopulation = 25\nseed = 9\n";

#[test]
fn a_search_killed_with_sigkill_resumes_to_the_front_of_an_uninterrupted_run() {
    let whole_dir = fresh_dir("search-whole");
    let whole = write_space(&whole_dir, SEARCH);
    let summary = run_to_end(&whole);
    // The budget, each candidate once, and no more.
    assert!(summary.contains("150 candidates: "), "{summary}");
    let expected = export(&whole);
    assert!(expected.lines().count() > 2, "{expected}");

    let killed_dir = fresh_dir("search-killed");
    let killed = write_space(&killed_dir, SEARCH);
    let mut child = start(&killed)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Killed once at least 60 jobs are settled, read from the job table
    // as `seeker status` reads it: in the third generation or later.
    let mut settled_at_kill = 0;
    let started = Instant::now();
    while started.elapsed() < Duration::from_secs(300) {
        std::thread::sleep(Duration::from_millis(50));
        if child.try_wait().unwrap().is_some() {
            break;
        }
        let out = Command::new(SEEKER)
            .args(["status", "--space", killed.to_str().unwrap(), "--json"])
            .output()
            .unwrap();
        let Ok(s) = serde_json::from_slice::<serde_json::Value>(&out.stdout) else {
            continue;
        };
        let settled = ["done", "rejected", "failed"]
            .iter()
            .map(|k| s[k].as_u64().unwrap_or(0))
            .sum::<u64>();
        if settled >= 60 {
            settled_at_kill = settled;
            // SIGKILL: nothing of the seeker's shutdown runs.
            child.kill().unwrap();
            break;
        }
    }
    let status = child.wait().unwrap();
    assert!(
        settled_at_kill >= 60,
        "the run ended before it could be killed"
    );
    assert!(!status.success(), "killed, not finished: {status:?}");
    // The rerun waits out the dead owner's lease and finishes the search.
    let summary = run_to_end(&killed);
    assert!(summary.contains("150 candidates: "), "{summary}");
    assert_eq!(export(&killed), expected);
}

#[test]
fn another_seed_searches_other_candidates() {
    let a_dir = fresh_dir("search-seed-a");
    let a = write_space(
        &a_dir,
        "strategy = \"nsga2\"\nbudget = 40\npopulation = 20\nseed = 1\n",
    );
    let b_dir = fresh_dir("search-seed-b");
    let b = write_space(
        &b_dir,
        "strategy = \"nsga2\"\nbudget = 40\npopulation = 20\nseed = 2\n",
    );
    let sa = run_to_end(&a);
    let sb = run_to_end(&b);
    assert!(sa.contains("40 candidates: "), "{sa}");
    assert!(sb.contains("40 candidates: "), "{sb}");
    // The final line says it was a search, and of what (issue #32).
    assert!(
        sa.contains(
            "a guided search (nsga2, budget 40) evaluated 40 of the space's 4305 candidates"
        ),
        "{sa}"
    );
    let all = |space: &Path| {
        let out = Command::new(SEEKER)
            .args(["export", "--all", "--space", space.to_str().unwrap()])
            .output()
            .unwrap();
        String::from_utf8(out.stdout).unwrap()
    };
    assert_ne!(all(&a), all(&b));
}

#[test]
fn a_space_past_the_limit_suggests_a_guided_search() {
    let dir = fresh_dir("search-limit");
    let space = write_space(&dir, "strategy = \"grid\"\n");
    let out = start(&space)
        .args(["--max-candidates", "1000"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(
            "the space has 5166 candidates, more than the 1000 allowed; raise --max-candidates \
             to run it, or search it instead of enumerating it: add [search] with \
             strategy = \"refine\" (or \"nsga2\") and a budget of evaluations"
        ),
        "{stderr}"
    );
    // Searched, the same space runs under the same limit.
    let space = write_space(
        &dir,
        "strategy = \"refine\"\nbudget = 30\npopulation = 10\n",
    );
    let out = start(&space)
        .args(["--max-candidates", "1000"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("30 candidates: "));
}

/// A budget past the space's size (issue #32) is said, and the search ends
/// having evaluated the space: 1 axle ratio x 3 motors x 7 engines x 5
/// storages, 105 candidates, for a budget of 500.
#[test]
fn a_budget_past_the_space_is_said_and_the_search_ends_with_the_space() {
    let dir = fresh_dir("search-budget");
    let space = write_space(
        &dir,
        "strategy = \"refine\"\nbudget = 500\npopulation = 20\n",
    );
    let text = std::fs::read_to_string(&space).unwrap();
    let text = text.replace(
        "axle_ratio = { start = 9.0, stop = 10.6, step = 0.04 }",
        "axle_ratio = [9.8]",
    );
    std::fs::write(&space, text).unwrap();
    let out = start(&space).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains(
            "the search's budget of 500 is more than the space's 105 candidates; \
             it ends when it has evaluated every one it can reach"
        ),
        "{stderr}"
    );
    assert!(
        stdout.contains(
            "a guided search (refine, budget 500) evaluated 105 of the space's 105 candidates"
        ),
        "{stdout}"
    );
    assert!(stdout.contains("105 candidates: 105 done"), "{stdout}");
}
