//! `seeker start` as a user runs it, on a two-candidate space: JSON logs
//! that a collector can parse line by line, with the run's progress as
//! events, and a clear refusal of a lease TTL it cannot honour.

use std::path::{Path, PathBuf};
use std::process::Command;

const SEEKER: &str = env!("CARGO_BIN_EXE_seeker");

fn write_space(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
    std::fs::copy(examples.join("fmtv.toml"), dir.join("fmtv.toml")).unwrap();
    let path = dir.join("space.toml");
    std::fs::write(
        &path,
        r#"
vehicle = "fmtv.toml"
powertrain = "series"

[variables]
axle_ratio = [9.0, 10.6]

[[tests]]
name = "grade20"
kind = "accel"
grade_pct = 20

[objectives]
criteria = ["grade20.top_speed_mph:max", "grade20.distance_10s_m:max"]
"#,
    )
    .unwrap();
    path
}

#[test]
fn json_logs_are_one_object_per_line_with_the_runs_progress() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("start-cli-json-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let space = write_space(&dir);
    let out = Command::new(SEEKER)
        .args(["start", "--space", space.to_str().unwrap()])
        .args(["--listen", "127.0.0.1:0", "--http", "127.0.0.1:0"])
        .args(["--local-workers", "1", "--log-format", "json"])
        .env_remove("RUST_LOG")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");

    let mut messages = vec![];
    let mut last_progress = None;
    for line in stderr.lines() {
        let event: serde_json::Value = serde_json::from_str(line)
            .unwrap_or_else(|e| panic!("not a JSON object ({e}): {line}"));
        assert!(event["timestamp"].is_string(), "{line}");
        assert!(event["level"].is_string(), "{line}");
        let message = event["fields"]["message"]
            .as_str()
            .unwrap_or_else(|| panic!("no message: {line}"))
            .to_string();
        if message == "progress" {
            last_progress = Some(event["fields"].clone());
        }
        messages.push(message);
    }
    for expected in ["run started", "worker registered", "progress"] {
        assert!(
            messages.iter().any(|m| m == expected),
            "no `{expected}` event in {messages:?}"
        );
    }
    // The last progress event is the final count: both candidates settled.
    let p = last_progress.unwrap();
    assert_eq!(p["settled"], 2, "{p}");
    assert_eq!(p["total"], 2, "{p}");
    assert_eq!(p["pending"], 0, "{p}");
    // The survivors' table still goes to standard output, apart from logs.
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("2 candidates: 2 done"), "{stdout}");
}

#[test]
fn a_lease_ttl_out_of_range_is_refused_by_name() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("start-cli-ttl-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let space = write_space(&dir);
    let out = Command::new(SEEKER)
        .args(["start", "--space", space.to_str().unwrap()])
        .args(["--listen", "127.0.0.1:0", "--http", "127.0.0.1:0"])
        .args(["--lease-ttl", "0.2"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("--lease-ttl must be between 1 and 3600 seconds, not 0.2"),
        "{stderr}"
    );
    assert!(
        !dir.join("space.db").exists(),
        "a refused start must not create the job table"
    );
}
