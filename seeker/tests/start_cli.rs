//! `seeker start` as a user runs it, on a two-candidate space: JSON logs
//! that a collector can parse line by line, with the run's progress as
//! events, a clear refusal of a lease TTL it cannot honour, and of a
//! non-loopback address without a token; a reader of its standard error
//! that goes away early does not end the run; a port that is taken is
//! named with what to do, before anything is written; and a run whose every
//! job settled ends finished even when the stop signal came at its end.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod cli_common;

use cli_common::write_space;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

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
    // A usage error, as clap's own are: status 2, naming the flag.
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--lease-ttl")
            && stderr.contains("must be between 1 and 3600 seconds, not 0.2"),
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
    finished_run_under(name, false)
}

/// A finished run of a small space; `under_cargo` says whether the seeker
/// looks started by cargo (`CARGO` set, as `cargo run` and `cargo test`
/// set it), which decides how it prints the next commands.
fn finished_run_under(name: &str, under_cargo: bool) -> (PathBuf, String, String) {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("start-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let space = write_space(&dir);
    let mut command = Command::new(SEEKER);
    command
        .args(["start", "--space", space.to_str().unwrap()])
        .args(["--listen", "127.0.0.1:0", "--http", "127.0.0.1:0"])
        .args(["--local-workers", "1"])
        .env_remove("RUST_LOG")
        .env_remove("SEEKER_LOG_FORMAT");
    if under_cargo {
        command.env("CARGO", "cargo");
    } else {
        command.env_remove("CARGO");
    }
    let out = command.output().unwrap();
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
    assert!(!stdout.contains("cargo run"), "{stdout}");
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
fn after_cargo_run_the_next_commands_go_through_cargo() {
    // Nothing is on PATH after `cargo run`: the commands printed must run
    // as printed, and stay aligned.
    let (space, stdout, _) = finished_run_under("cargo", true);
    let space = space.to_str().unwrap();
    let profile = if cfg!(debug_assertions) {
        "cargo run -p seeker --"
    } else {
        "cargo run --release -p seeker --"
    };
    let next: Vec<&str> = stdout.lines().filter(|l| l.starts_with("  ")).collect();
    assert_eq!(next.len(), 3, "{stdout}");
    for (line, command) in next.iter().zip(["survivors", "view", "export --all"]) {
        assert!(
            line.starts_with(&format!("  {profile} {command} --space {space}")),
            "{line}"
        );
    }
    // The descriptions start in one column.
    let column = |l: &str| {
        l.find(" the ")
            .or_else(|| l.find(" explore"))
            .or_else(|| l.find(" every"))
    };
    let columns: Vec<Option<usize>> = next.iter().map(|l| column(l)).collect();
    assert!(
        columns.iter().all(|c| c.is_some() && *c == columns[0]),
        "{stdout}"
    );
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

/// The file of the space's default SQLite job table.
fn default_db_file(space: &Path) -> PathBuf {
    let url = seeker_model::spec::default_db(space);
    PathBuf::from(url.trim_start_matches("sqlite://"))
}

#[test]
fn a_reader_that_closes_standard_error_early_leaves_the_run_going() {
    // `seeker start ... 2>&1 | head -1`: one line read, then the pipe is
    // closed while the run still has lines to write.
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("start-cli-stderr-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let space = write_space(&dir);
    let (reader, writer) = std::io::pipe().unwrap();
    let mut child = Command::new(SEEKER)
        .args(["start", "--space", space.to_str().unwrap()])
        .args(["--listen", "127.0.0.1:0", "--http", "127.0.0.1:0"])
        .args(["--local-workers", "1"])
        .env_remove("RUST_LOG")
        .env_remove("SEEKER_LOG_FORMAT")
        .stdout(Stdio::null())
        .stderr(writer)
        .spawn()
        .unwrap();
    let mut first = String::new();
    std::io::BufRead::read_line(&mut std::io::BufReader::new(reader), &mut first).unwrap();
    assert!(first.starts_with("seeker: 2 candidates"), "{first}");
    // The reader is gone: every later line (the progress, the final
    // count) is written into a closed pipe.
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    let (ok, text, err) = seeker(&["status", "--space", space.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(text.starts_with("run: finished"), "{text}");
    assert!(text.contains("jobs: 2 / 2 settled"), "{text}");
}

#[test]
fn a_taken_port_is_named_with_what_to_do_before_anything_is_written() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("start-cli-port-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let space = write_space(&dir);
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let busy = taken.local_addr().unwrap().to_string();
    for (flag, listen, http) in [
        ("--http", "127.0.0.1:0", busy.as_str()),
        ("--listen", busy.as_str(), "127.0.0.1:0"),
    ] {
        let out = Command::new(SEEKER)
            .args(["start", "--space", space.to_str().unwrap()])
            .args(["--listen", listen, "--http", http])
            .args(["--local-workers", "1"])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{flag}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{flag}: {stderr}");
        for needed in [
            format!("cannot listen on {busy} ({flag})"),
            format!("{flag} ADDR"),
            format!("{flag} 127.0.0.1:0"),
        ] {
            assert!(
                stderr.contains(&needed),
                "{flag}: no `{needed}` in {stderr}"
            );
        }
        // No job table: `status` finds no run rather than one `running`.
        assert!(
            !default_db_file(&space).exists(),
            "{flag}: the refused start wrote {}",
            default_db_file(&space).display()
        );
    }
    // The viewer on its own says the same, under its old flag name too.
    for flag in ["--http", "--listen"] {
        let out = Command::new(SEEKER)
            .args(["view", "--space", space.to_str().unwrap(), flag, &busy])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "view {flag}: {stderr}");
        assert!(
            stderr.contains(&format!("cannot listen on {busy} (--http)"))
                && stderr.contains("--http 127.0.0.1:0"),
            "view {flag}: {stderr}"
        );
    }
    drop(taken);
}

#[test]
fn a_stop_that_comes_as_the_last_jobs_settle_ends_the_run_finished() {
    use seeker::run::{DEFAULT_MAX_CANDIDATES, Progress, StartConfig, start};
    use seeker_store::Store as _;
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("start-cli-late-stop-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let space = write_space(&dir);
    let db = seeker_model::spec::default_db(&space);
    let cfg = StartConfig {
        space: space.clone(),
        db: Some(db.clone()),
        listen: "127.0.0.1:0".parse().unwrap(),
        http: None,
        local_workers: 1,
        token_file: None,
        tls: None,
        insecure_no_token: false,
        metrics_without_token: false,
        bench_eval: false,
        progress: Progress::Off,
        lease_ttl: Duration::from_secs(30),
        standby: false,
        owner_lease: Duration::from_secs(2),
        max_candidates: DEFAULT_MAX_CANDIDATES,
        spot_checks: seeker_coordinator::CheckPolicy::default(),
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let (summary, stopped_with) = rt.block_on(async {
        // The stop comes once the local worker holds both jobs and has
        // returned neither: the run is then stopped with nothing settled,
        // and its worker settles both while it finishes the jobs in hand.
        let watched = db.clone();
        let stop = async move {
            loop {
                if let Ok(store) = seeker_store::AnyStore::open_existing(&watched).await {
                    loop {
                        if let Ok(c) = store.counts().await
                            && c.leased == 2
                        {
                            return c;
                        }
                        tokio::time::sleep(Duration::from_millis(1)).await;
                    }
                }
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        };
        let (tx, rx) = tokio::sync::oneshot::channel();
        let shutdown = async move {
            let _ = tx.send(stop.await);
        };
        let summary = start(&cfg, shutdown).await.unwrap();
        (summary, rx.await.ok())
    });
    let at_stop = stopped_with.expect("the stop never came: the jobs were not both leased at once");
    assert_eq!(
        at_stop.done + at_stop.rejected + at_stop.failed,
        0,
        "{at_stop:?}"
    );
    assert_eq!(summary.total, 2, "{summary:?}");
    assert_eq!(
        summary.done + summary.rejected + summary.failed,
        2,
        "{summary:?}"
    );
    assert!(summary.finished, "{summary:?}");
    assert!(!summary.cancelled, "{summary:?}");
}

#[test]
fn health_takes_the_seekers_address_as_every_other_command_does() {
    // `--seeker` as status, survivors and view call it, beside `--addr`;
    // nothing listens on port 1, so it is unreachable (5), not a usage
    // error (2).
    for flag in ["--seeker", "--addr"] {
        let out = Command::new(SEEKER)
            .args(["health", flag, "127.0.0.1:1", "--timeout", "2"])
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(5),
            "{flag}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

/// A run records the evaluator its results are computed by, and a start of
/// it with another one is refused before anything is touched (issue #27):
/// here a real start of a bench run, as a seeker of another build would be.
#[test]
fn a_run_is_resumed_only_by_its_own_evaluator() {
    let (space, _, _) = finished_run("evaluator");
    let space = space.to_str().unwrap();
    let (ok, _, stderr) = seeker(&[
        "start",
        "--space",
        space,
        "--evaluator",
        "bench",
        "--listen",
        "127.0.0.1:0",
        "--http",
        "127.0.0.1:0",
    ]);
    assert!(!ok, "a bench start of a simulated run must be refused");
    assert!(
        stderr.contains("was evaluated by sim-core (seeker-model ")
            && stderr.contains("this seeker evaluates by bench (")
            && stderr.contains("another --db"),
        "{stderr}"
    );
    // Nothing was touched: the run still reads finished, and its own
    // evaluator resumes it.
    let (ok, status, _) = seeker(&["status", "--space", space]);
    assert!(ok && status.contains("run: finished"), "{status}");
    let (ok, _, stderr) = seeker(&[
        "start",
        "--space",
        space,
        "--listen",
        "127.0.0.1:0",
        "--http",
        "127.0.0.1:0",
        "--local-workers",
        "1",
    ]);
    assert!(ok, "{stderr}");
}

/// The status line and body of `GET path` on `port`, with `bearer` sent as
/// the token when given; `None` while nothing answers.
fn http_get(port: u16, path: &str, bearer: Option<&str>) -> Option<(u16, String)> {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    let auth = bearer.map_or(String::new(), |t| format!("Authorization: Bearer {t}\r\n"));
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n{auth}Connection: close\r\n\r\n"
    )
    .ok()?;
    let mut text = String::new();
    s.read_to_string(&mut text).ok()?;
    let code = text.split_whitespace().nth(1)?.parse().ok()?;
    Some((code, text))
}

/// With a token set, `/metrics` (the run's counts, workers and archive
/// size) wants it like the viewer, unless `--metrics-without-token`
/// (issue #27).
#[test]
fn metrics_want_the_token_when_one_is_set_unless_kept_open() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("start-cli-metrics-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let space = write_space(&dir);
    let token_file = dir.join("token");
    std::fs::write(&token_file, "s3cret-token\n").unwrap();
    for open in [false, true] {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let mut cmd = Command::new(SEEKER);
        cmd.args(["start", "--space", space.to_str().unwrap(), "--quiet"])
            .args(["--listen", "127.0.0.1:0", "--local-workers", "0"])
            .args(["--http", &format!("127.0.0.1:{port}")])
            .arg("--token-file")
            .arg(&token_file)
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        if open {
            cmd.arg("--metrics-without-token");
        }
        let mut seeker = cmd.spawn().unwrap();
        let deadline = std::time::Instant::now() + Duration::from_secs(60);
        let bare = loop {
            if let Some(answer) = http_get(port, "/metrics", None) {
                break answer;
            }
            assert!(std::time::Instant::now() < deadline, "no answer on {port}");
            std::thread::sleep(Duration::from_millis(50));
        };
        let with = http_get(port, "/metrics", Some("s3cret-token")).unwrap();
        let wrong = http_get(port, "/metrics", Some("guess")).unwrap();
        let _ = seeker.kill();
        let _ = seeker.wait();
        assert_eq!(with.0, 200, "{}", with.1);
        assert!(
            with.1.contains("seeker_jobs{state=\"pending\"}"),
            "{}",
            with.1
        );
        if open {
            assert_eq!(bare.0, 200, "{}", bare.1);
        } else {
            assert_eq!(bare.0, 401, "{}", bare.1);
            assert!(bare.1.contains("a valid token is required"), "{}", bare.1);
            assert_eq!(wrong.0, 401, "{}", wrong.1);
        }
    }
}
