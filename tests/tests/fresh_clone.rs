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

/// The folders a user is pointed to, whose paths the documents name as
/// repository-relative words (`examples/fmtv.toml`, `sim-core/src/drive.rs`).
const ROOTS: [&str; 11] = [
    "examples/",
    "data/",
    "deploy/",
    "docs/",
    "sim-core/",
    "seeker/",
    "worker/",
    "proto/",
    "migrations/",
    "bench/",
    "tests/",
];

/// Repository-relative paths the text names under [`ROOTS`]: a word that
/// starts with one of them, not `a/examples/x`, and is not a pattern
/// (`*`, `<`, `{`) or a placeholder in capitals (`examples/OTHER.toml`).
fn named_paths(text: &str) -> Vec<String> {
    let mut out = vec![];
    for word in text.split(|c: char| c.is_whitespace() || "`()[],;:\"'".contains(c)) {
        let path = word.trim_end_matches(['.', '|']);
        let Some(root) = ROOTS.iter().find(|r| path.starts_with(**r)) else {
            continue;
        };
        let placeholder = path
            .split(['/', '.'])
            .any(|part| part.len() > 1 && part.chars().all(|c| c.is_ascii_uppercase() || c == '_'));
        if path.len() > root.len() && !path.contains(['*', '<', '{', '#', '…']) && !placeholder {
            out.push(path.to_string());
        }
    }
    out
}

/// GitHub's anchor of a heading: lower case, punctuation but `-` and `_`
/// dropped, spaces as hyphens.
fn anchor(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || matches!(c, ' ' | '-' | '_'))
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

fn anchors(markdown: &str) -> Vec<String> {
    markdown
        .lines()
        .filter_map(|l| l.strip_prefix('#'))
        .map(|l| anchor(l.trim_start_matches('#')))
        .collect()
}

/// The targets of the markdown links `[text](target)` that are not URLs.
fn link_targets(markdown: &str) -> Vec<String> {
    let mut out = vec![];
    let mut rest = markdown;
    while let Some(at) = rest.find("](") {
        rest = &rest[at + 2..];
        let Some(end) = rest.find(')') else { break };
        let target = &rest[..end];
        if !target.contains("://") && !target.starts_with("mailto:") {
            out.push(target.to_string());
        }
    }
    out
}

/// The documents a newcomer reads: the README, ARCHITECTURE.md, the
/// CHANGELOG, everything in docs/ and deploy/README.md.
fn documents(root: &Path) -> Vec<PathBuf> {
    let mut docs: Vec<PathBuf> = [
        "README.md",
        "ARCHITECTURE.md",
        "CHANGELOG.md",
        "deploy/README.md",
    ]
    .iter()
    .map(|p| root.join(p))
    .collect();
    let mut in_docs: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    in_docs.sort();
    docs.extend(in_docs);
    docs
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
    let docs = documents(&root);
    assert!(docs.len() >= 8, "docs/ should hold the guides: {docs:?}");
    // What a command makes and git ignores (`deploy/secrets/`) is named
    // before it exists.
    let generated: Vec<String> = read(&root.join(".gitignore"))
        .lines()
        .filter_map(|l| l.strip_prefix('/'))
        .map(str::to_string)
        .collect();
    let mut missing = vec![];
    for doc in &docs {
        let text = read(doc);
        for p in named_paths(&text) {
            if !root.join(&p).exists() && !generated.iter().any(|g| p.starts_with(g.as_str())) {
                missing.push(format!("{}: {p}", doc.display()));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "the documents name files the repository lacks:\n{}",
        missing.join("\n")
    );
}

#[test]
fn every_link_of_the_documents_leads_somewhere() {
    let root = repo_root();
    let mut broken = vec![];
    for doc in documents(&root) {
        let text = read(&doc);
        let dir = doc.parent().unwrap();
        for target in link_targets(&text) {
            let (file, fragment) = match target.split_once('#') {
                Some((f, a)) => (f, Some(a)),
                None => (target.as_str(), None),
            };
            let path = if file.is_empty() {
                doc.clone()
            } else {
                dir.join(file)
            };
            if !path.exists() {
                broken.push(format!("{}: {target} (no such file)", doc.display()));
                continue;
            }
            if let Some(fragment) = fragment
                && !anchors(&read(&path)).iter().any(|a| a == fragment)
            {
                broken.push(format!("{}: {target} (no such heading)", doc.display()));
            }
        }
    }
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn the_readme_is_a_front_door() {
    let readme = read(&repo_root().join("README.md"));
    let lines = readme.lines().count();
    assert!(
        lines <= 200,
        "the README has {lines} lines: guides belong in docs/, history in CHANGELOG.md"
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
