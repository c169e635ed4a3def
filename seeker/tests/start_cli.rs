//! `seeker start` as a user runs it, on a two-candidate space: JSON logs
//! that a collector can parse line by line, with the run's progress as
//! events, a clear refusal of a lease TTL it cannot honour, and of a
//! non-loopback address without a token.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod cli_common;

use cli_common::write_space;
use std::path::PathBuf;
use std::process::Command;

const SEEKER: &str = env!("CARGO_BIN_EXE_seeker");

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

#[test]
fn a_non_loopback_listen_without_a_token_is_refused_unless_insecure() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("start-cli-exposed-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let space = write_space(&dir);
    let run = |extra: &[&str]| {
        Command::new(SEEKER)
            .args(["start", "--space", space.to_str().unwrap()])
            .args(["--listen", "0.0.0.0:0", "--http", "127.0.0.1:0"])
            .args(["--local-workers", "1", "--quiet"])
            .args(extra)
            .env_remove("SEEKER_TOKEN")
            .output()
            .unwrap()
    };
    let out = run(&[]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("refusing to serve --listen 0.0.0.0:0 without a token"),
        "{stderr}"
    );
    assert!(stderr.contains("--insecure-no-token"), "{stderr}");
    assert!(
        !dir.join("space.db").exists(),
        "a refused start must not create the job table"
    );
    let out = run(&["--insecure-no-token"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
}

/// Runs the two-candidate space to the end with text logs, its standard
/// error a file (not a terminal), and returns (space, stdout, stderr).
fn finished_run(name: &str) -> (PathBuf, String, String) {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("start-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let space = write_space(&dir);
    let out = Command::new(SEEKER)
        .args(["start", "--space", space.to_str().unwrap()])
        .args(["--listen", "127.0.0.1:0", "--http", "127.0.0.1:0"])
        .args(["--local-workers", "1"])
        .env_remove("RUST_LOG")
        .env_remove("SEEKER_LOG_FORMAT")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stderr}");
    (space, stdout, stderr)
}

fn seeker(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(SEEKER).args(args).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn start_ends_with_a_summary_and_plain_progress_lines_into_a_file() {
    let (space, stdout, stderr) = finished_run("summary");
    let space = space.to_str().unwrap();
    // A short summary and where to look next, not a table of every survivor.
    assert!(stdout.contains("2 candidates: 2 done"), "{stdout}");
    for next in [
        "seeker survivors --space",
        "seeker view --space",
        "seeker export --all --space",
    ] {
        assert!(
            stdout.contains(&format!("{next} {space}")),
            "{next}: {stdout}"
        );
    }
    assert!(stdout.lines().count() <= 6, "{stdout}");
    // Into a file: whole lines, no carriage returns, no ETA before a rate.
    assert!(!stderr.contains('\r'), "{stderr:?}");
    assert!(
        stderr
            .lines()
            .any(|l| l.starts_with("seeker: 2/2 jobs (100 %)")),
        "{stderr}"
    );
    assert!(!stderr.contains("ETA 0 s"), "{stderr}");
}

#[test]
fn survivors_show_the_criteria_by_default_and_everything_on_request() {
    let (space, _, _) = finished_run("columns");
    let space = space.to_str().unwrap();
    let (ok, table, err) = seeker(&["survivors", "--space", space]);
    assert!(ok, "{err}");
    let header: Vec<&str> = table.lines().next().unwrap().split_whitespace().collect();
    assert_eq!(
        header,
        [
            "job",
            "axle_ratio",
            "grade20.top_speed_mph",
            "grade20.distance_10s_m"
        ],
        "{table}"
    );
    let (ok, wide, err) = seeker(&["survivors", "--space", space, "--all-columns"]);
    assert!(ok, "{err}");
    let wide_header = wide.lines().next().unwrap().split_whitespace().count();
    assert!(wide_header >= header.len() + 4, "{wide}");
    assert_eq!(wide.lines().count(), table.lines().count());
}

#[test]
fn status_reads_a_finished_run_from_its_database() {
    let (space, _, _) = finished_run("status");
    let (ok, text, err) = seeker(&["status", "--space", space.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(text.starts_with("run: finished"), "{text}");
    assert!(text.contains("jobs: 2 / 2 settled"), "{text}");
    assert!(text.contains("read from the database"), "{text}");
    let (ok, json, err) = seeker(&["status", "--space", space.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["state"], "finished", "{json}");
    assert_eq!(v["done"], 2, "{json}");
}

#[test]
fn a_reader_that_closes_the_pipe_ends_the_command_quietly() {
    let (space, _, _) = finished_run("pipe");
    for args in [
        vec!["survivors", "--space"],
        vec!["export", "--all", "--space"],
    ] {
        // A pipe whose reading end is already closed: the first write fails.
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let out = Command::new(SEEKER)
            .args(&args)
            .arg(&space)
            .stdout(writer)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{args:?}: {:?} {stderr}", out.status);
        assert!(stderr.is_empty(), "{args:?}: {stderr}");
    }
}

#[test]
fn every_option_of_every_command_says_what_it_is() {
    let (ok, top, _) = seeker(&["--help"]);
    assert!(ok);
    assert!(top.contains("Exit status:"), "{top}");
    let (_, export, _) = seeker(&["export", "--help"]);
    assert!(
        export
            .lines()
            .next()
            .unwrap()
            .contains("survivors, or with --all every result"),
        "{export}"
    );
    for cmd in [
        "start",
        "status",
        "survivors",
        "export",
        "view",
        "simulate",
        "filter",
        "terrain",
        "cycle",
    ] {
        let (ok, help, err) = seeker(&[cmd, "--help"]);
        assert!(ok, "{cmd}: {err}");
        let options = help
            .split("Options:")
            .nth(1)
            .unwrap_or_else(|| panic!("{cmd}: no options in {help}"));
        let lines: Vec<&str> = options.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            let t = line.trim_start();
            // `- value: what it means` lines list a flag's possible values.
            if !t.starts_with('-') || t.starts_with("- ") {
                continue;
            }
            // `--flag <VALUE>  Description`, or the description on the
            // next, further indented line.
            // A list of possible values alone is no description.
            let text = |p: &str| !p.trim().is_empty() && !p.trim_start().starts_with(['[', '-']);
            let described = t.split("  ").skip(1).any(text)
                || (t.split("  ").filter(|p| !p.trim().is_empty()).count() == 1
                    && lines.get(i + 1).is_some_and(|n| text(n)));
            assert!(described, "seeker {cmd}: `{}` has no description", t.trim());
        }
    }
}
