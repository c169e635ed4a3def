//! The worker carries only what it runs: its normal dependencies hold no
//! database driver, no HTTP server framework and none of the seeker's
//! server-side crates. Checked on the resolved graph (`cargo tree`), so a
//! feature or a dependency added anywhere below the worker that drags one
//! in fails here.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::process::Command;

/// Crates a worker must never link: the database (sqlx), the HTTP server
/// framework (axum, which tonic brings only with its router), the viewer's
/// page and templates (plotly, askama, tower-http) and the seeker's own
/// server-side crates.
const FORBIDDEN: &[&str] = &[
    "sqlx",
    "axum",
    "plotly",
    "askama",
    "tower-http",
    "seeker-store",
    "seeker-coordinator",
    "seeker-viewer",
    "seeker",
];

#[test]
fn the_worker_depends_on_no_database_server_or_viewer_crate() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args([
            "tree",
            "-p",
            "worker",
            "-e",
            "normal",
            "--prefix",
            "none",
            "--offline",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run cargo tree");
    assert!(
        out.status.success(),
        "cargo tree failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let tree = String::from_utf8(out.stdout).expect("utf-8");
    let crates: std::collections::BTreeSet<&str> = tree
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    // The check must see the graph it is about, or it proves nothing.
    for needed in [
        "worker",
        "seeker-client",
        "seeker-model",
        "sim-core",
        "tonic",
    ] {
        assert!(crates.contains(needed), "{needed} missing from:\n{tree}");
    }
    let found: Vec<&&str> = FORBIDDEN.iter().filter(|c| crates.contains(**c)).collect();
    assert!(
        found.is_empty(),
        "the worker links {found:?}; `cargo tree -p worker -e normal -i NAME` shows through what"
    );
    // 136 when this test was written (305 before the crates were split).
    assert!(crates.len() < 170, "{} crates: {tree}", crates.len());
}
