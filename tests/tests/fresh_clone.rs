//! What a fresh clone promises a new user: every file the README names is in
//! the repository, nothing in the repository reaches outside it for data,
//! and CI runs the README's own test command.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::path::{Path, PathBuf};

use seeker_deploy_tests::repo_root;

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Repository-relative paths the text names under the folders a user is
/// pointed to: `examples/…`, `data/…`, `deploy/…`.
fn named_paths(text: &str) -> Vec<String> {
    let mut out = vec![];
    for word in text.split(|c: char| c.is_whitespace() || "`()[],;:\"'".contains(c)) {
        for root in ["examples/", "data/", "deploy/"] {
            if let Some(at) = word.find(root) {
                // Only a word that starts the path there, not a/examples/x.
                if at == 0 {
                    let path = word.trim_end_matches(['.', '|']);
                    if path.len() > root.len() && !path.contains(['*', '<', '{']) {
                        out.push(path.to_string());
                    }
                }
            }
        }
    }
    out
}

#[test]
fn every_file_the_readme_names_is_in_the_repository() {
    let root = repo_root();
    let readme = read(&root.join("README.md"));
    let paths = named_paths(&readme);
    assert!(
        paths.iter().any(|p| p.starts_with("data/cycles/")),
        "the README should name a cycle in data/cycles: {paths:?}"
    );
    let missing: Vec<&String> = paths.iter().filter(|p| !root.join(p).exists()).collect();
    assert!(
        missing.is_empty(),
        "the README names files the repository lacks: {missing:?}"
    );
}

fn text_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let name = e.file_name();
        let name = name.to_string_lossy();
        if name == "target" || name == ".git" {
            continue;
        }
        if path.is_dir() {
            text_files(&path, out);
        } else if path.is_file() {
            out.push(path);
        }
    }
}

#[test]
fn nothing_in_the_repository_reads_the_workplace_shared_folder() {
    // Spelled in two parts so that this file does not name it itself.
    let outside = ["..", "/shared"].concat();
    let mut files = vec![];
    text_files(&repo_root(), &mut files);
    assert!(files.len() > 50, "only {} files found", files.len());
    let offenders: Vec<String> = files
        .iter()
        .filter(|p| {
            std::fs::read(p)
                .ok()
                .and_then(|b| String::from_utf8(b).ok())
                .is_some_and(|t| t.contains(&outside))
        })
        .map(|p| p.display().to_string())
        .collect();
    assert!(
        offenders.is_empty(),
        "these files refer to {outside}, which a user's clone does not have: {offenders:?}"
    );
}

#[test]
fn ci_runs_the_readme_test_command_after_the_setup_it_names() {
    let root = repo_root();
    let readme = read(&root.join("README.md"));
    let ci = read(&root.join(".ci/run"));
    for command in ["cargo test --workspace", "bash .ci/setup"] {
        assert!(
            readme.lines().any(|l| l.trim() == command),
            "the README does not give `{command}` as a command of its own"
        );
        assert!(
            ci.lines().any(|l| l.trim() == command),
            ".ci/run does not run `{command}`"
        );
    }
}
