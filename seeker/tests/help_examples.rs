//! Every command's help ends with an example (issue #29), and the examples
//! that need no run (simulate, terrain, cycle) run as printed from the top
//! of the repository, so a help text cannot drift from the flags and the
//! files it names.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::process::Command;

const COMMANDS: [&str; 11] = [
    "start",
    "status",
    "survivors",
    "export",
    "view",
    "retry-failed",
    "health",
    "simulate",
    "filter",
    "terrain",
    "cycle",
];

fn root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The example command lines of `seeker CMD --help`: the indented lines
/// that start with `seeker `.
fn examples(cmd: &str) -> Vec<String> {
    let out = Command::new(env!("CARGO_BIN_EXE_seeker"))
        .args([cmd, "--help"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{cmd} --help");
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("Example"),
        "`seeker {cmd} --help` has no example:\n{text}"
    );
    text.lines()
        .map(str::trim)
        .filter(|l| l.starts_with("seeker "))
        .map(str::to_string)
        .collect()
}

#[test]
fn every_command_has_an_example_naming_itself() {
    for cmd in COMMANDS {
        let lines = examples(cmd);
        assert!(
            lines
                .iter()
                .any(|l| l.starts_with(&format!("seeker {cmd} "))),
            "{cmd}: {lines:?}"
        );
    }
}

#[test]
fn the_examples_that_need_no_run_run_as_printed() {
    let scratch = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("help-examples-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).unwrap();
    let mut ran = 0;
    for cmd in ["simulate", "terrain", "cycle"] {
        for line in examples(cmd) {
            let mut args: Vec<String> = line
                .split_whitespace()
                .skip(1)
                .map(str::to_string)
                .collect();
            // What an example writes goes to a scratch folder, not into
            // the repository.
            if let Some(k) = args.iter().position(|a| a == "--out") {
                args[k + 1] = scratch.join(&args[k + 1]).display().to_string();
            }
            let out = Command::new(env!("CARGO_BIN_EXE_seeker"))
                .current_dir(root())
                .args(&args)
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "`{line}` failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            assert!(
                !out.stdout.is_empty() || args.contains(&"--out".to_string()),
                "`{line}` printed nothing"
            );
            ran += 1;
        }
    }
    assert_eq!(ran, 4, "the simulate, terrain and cycle examples");
    assert!(scratch.join("cycle.csv").is_file());
}

/// `simulate --design` (issue #29): every design variable with its unit and
/// the range a value is checked against, from the same table the check
/// reads, so the help cannot drift from it.
#[test]
fn simulate_help_gives_every_design_variables_unit_and_range() {
    let out = Command::new(env!("CARGO_BIN_EXE_seeker"))
        .args(["simulate", "--help"])
        .output()
        .unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    // clap wraps long help at the terminal's width: compare words.
    let flat = text.split_whitespace().collect::<Vec<_>>().join(" ");
    for v in seeker_model::design::VARIABLES {
        let want = if v.textual {
            format!("{}: {}", v.name, v.description)
        } else {
            format!("{} to {}", v.min, v.max)
        };
        assert!(
            flat.contains(&format!("{}: ", v.name)) && flat.contains(&want),
            "{} ({want}) is not in:\n{text}",
            v.name
        );
    }
    assert!(
        flat.contains("payload_kg: payload, 0 to 500000 kg"),
        "{text}"
    );
}
