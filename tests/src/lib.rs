//! Support for the deployment-recipe tests in `tests/tests/`: where the
//! recipes live, reading and parsing them, small lookups in parsed YAML,
//! finding the external validators (docker-compose, kubernetes-validate,
//! shellcheck) that the tests run, and the seeker and worker binaries the
//! cluster tests run.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "test support: a failed unwrap fails the test that called it"
)]

use std::path::{Path, PathBuf};

use yaml_rust2::{ScanError, Yaml, YamlLoader};

/// Why a recipe could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum RecipeError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not valid yaml: {source}")]
    Yaml { path: PathBuf, source: ScanError },
}

/// The repository root: this crate is the `tests/` folder inside it.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}

/// The absolute path of a file given relative to the repository root.
pub fn recipe_path(relative: &str) -> PathBuf {
    repo_root().join(relative)
}

/// The text of a recipe file given relative to the repository root.
pub fn read_recipe(relative: &str) -> Result<String, RecipeError> {
    let path = recipe_path(relative);
    std::fs::read_to_string(&path).map_err(|source| RecipeError::Io { path, source })
}

/// Every YAML document of a recipe file (Kubernetes files may hold several,
/// separated by `---`).
pub fn load_yaml(relative: &str) -> Result<Vec<Yaml>, RecipeError> {
    let text = read_recipe(relative)?;
    YamlLoader::load_from_str(&text).map_err(|source| RecipeError::Yaml {
        path: recipe_path(relative),
        source,
    })
}

/// A scalar as text: strings as they are, numbers and booleans written out,
/// so that `"0"` and `0` in an argument list compare alike.
pub fn scalar(value: &Yaml) -> Option<String> {
    match value {
        Yaml::String(s) | Yaml::Real(s) => Some(s.clone()),
        Yaml::Integer(i) => Some(i.to_string()),
        Yaml::Boolean(b) => Some(b.to_string()),
        _ => None,
    }
}

/// The scalars of a YAML sequence, in order; empty for anything else.
pub fn scalars(value: &Yaml) -> Vec<String> {
    value
        .as_vec()
        .map(|items| items.iter().filter_map(scalar).collect())
        .unwrap_or_default()
}

/// The keys of a YAML mapping that are strings; empty for anything else.
pub fn keys(value: &Yaml) -> Vec<String> {
    value
        .as_hash()
        .map(|hash| {
            hash.keys()
                .filter_map(|k| k.as_str().map(str::to_owned))
                .collect()
        })
        .unwrap_or_default()
}

/// The value following `flag` in an argument list (`--flag VALUE` or
/// `--flag=VALUE`).
pub fn flag_value<'a>(args: &'a [String], flag: &str) -> Option<&'a str> {
    let prefix = format!("{flag}=");
    args.iter().enumerate().find_map(|(i, arg)| {
        if arg == flag {
            args.get(i + 1).map(String::as_str)
        } else {
            arg.strip_prefix(&prefix)
        }
    })
}

/// The flags (`--name`) of an argument list, in order.
pub fn flags(args: &[String]) -> Vec<&str> {
    args.iter()
        .filter(|a| a.starts_with("--"))
        .map(|a| a.split('=').next().unwrap_or(a))
        .collect()
}

/// Where `program` is on PATH, if it is.
pub fn on_path(program: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|dir| dir.join(program))
        .find(|candidate| candidate.is_file())
}

/// The path of a required validator, or a panic that says how to install it.
/// CI installs every one of them; a test that silently skipped without them
/// would pass while checking nothing.
pub fn require_tool(program: &str, install: &str) -> PathBuf {
    match on_path(program) {
        Some(path) => path,
        None => panic!("{program} is not on PATH; install it ({install}), as CI does"),
    }
}

/// A fresh, empty scratch folder for one test, under the system's temp
/// folder and named after the test and this process.
pub fn scratch_dir(test: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("seeker-deploy-tests-{}-{test}", std::process::id()));
    // A leftover from an earlier process with the same id is stale.
    let _ = std::fs::remove_dir_all(&dir);
    if let Err(e) = std::fs::create_dir_all(&dir) {
        panic!("cannot make the scratch folder {}: {e}", dir.display());
    }
    dir
}

/// A TCP port that was free a moment ago: the kernel's pick for a listener
/// on loopback, closed again so that the program under test can bind it.
pub fn free_port() -> u16 {
    match std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()) {
        Ok(addr) => addr.port(),
        Err(e) => panic!("cannot find a free port on 127.0.0.1: {e}"),
    }
}

/// Whether this process runs as root (effective uid 0, the second field of
/// the `Uid:` line of /proc/self/status).
pub fn running_as_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("Uid:"))
                .and_then(|l| l.split_whitespace().nth(2).map(|u| u == "0"))
        })
        .unwrap_or(false)
}

/// Whether this is CI (`CI=true`), where a test that cannot run must fail
/// instead of skipping.
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
}

/// The folder holding the `seeker` and `worker` binaries of the profile the
/// calling test was built in (target/debug for `cargo test`), which the
/// cluster tests run: the binaries the workspace's other tests test, at no
/// extra build cost, as `cargo test --workspace` builds them before it runs
/// any test. A debug build suffices: sim-core, where the time goes, is
/// optimized in it (see Cargo.toml). Run alone, a test builds them when they
/// are missing or older than a source file, and not otherwise, because
/// `cargo build -p seeker -p worker` resolves features differently from
/// `cargo test --workspace`, and each would rebuild what the other made.
pub fn built_binaries() -> PathBuf {
    let exe = std::env::current_exe().expect("the test knows its own path");
    // TARGET/PROFILE/deps/TEST-HASH
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("the test binary is in a cargo profile folder")
        .to_path_buf();
    let bins = [profile_dir.join("seeker"), profile_dir.join("worker")];
    let newest_source = newest_mtime(&[
        "Cargo.lock",
        "sim-core",
        "seeker",
        "worker",
        "proto",
        "migrations",
    ]);
    let fresh = |bin: &PathBuf| {
        std::fs::metadata(bin)
            .and_then(|m| m.modified())
            .is_ok_and(|built| built >= newest_source)
    };
    if bins.iter().all(fresh) {
        return profile_dir;
    }
    let target_dir = profile_dir.parent().expect("a target folder").to_path_buf();
    let profile = match profile_dir.file_name().and_then(|n| n.to_str()) {
        Some("debug") => "dev".to_owned(),
        Some(other) => other.to_owned(),
        None => panic!("no profile in {}", profile_dir.display()),
    };
    eprintln!("building seeker and worker ({profile} profile)");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut build = std::process::Command::new(cargo);
    build
        .current_dir(repo_root())
        .args(["build", "--quiet", "-p", "seeker", "-p", "worker"])
        .args(["--profile", &profile])
        .env("CARGO_TARGET_DIR", &target_dir);
    // Cargo describes the calling test's package to it in the environment;
    // a build script that watches one of those variables (ring's watches
    // CARGO_MANIFEST_DIR) would see it change, and everything above it
    // would be built again here, and again by the next plain build.
    for (key, _) in std::env::vars_os() {
        let key = key.to_string_lossy();
        if key.starts_with("CARGO_PKG_")
            || [
                "CARGO_MANIFEST_DIR",
                "CARGO_MANIFEST_PATH",
                "CARGO_CRATE_NAME",
                "CARGO_PRIMARY_PACKAGE",
                "CARGO_TARGET_TMPDIR",
            ]
            .contains(&key.as_ref())
        {
            build.env_remove(key.as_ref());
        }
    }
    let status = build.status().expect("cargo starts");
    assert!(
        status.success(),
        "cargo build -p seeker -p worker failed: {status}"
    );
    for bin in &bins {
        assert!(bin.is_file(), "{} was not built", bin.display());
    }
    profile_dir
}

/// The newest modification time of the files under these paths of the
/// repository (their `target` folders aside).
fn newest_mtime(paths: &[&str]) -> std::time::SystemTime {
    fn walk(path: &Path, newest: &mut std::time::SystemTime) {
        let Ok(meta) = std::fs::metadata(path) else {
            return;
        };
        if meta.is_dir() {
            if path.file_name().is_some_and(|n| n == "target") {
                return;
            }
            for entry in std::fs::read_dir(path).into_iter().flatten().flatten() {
                walk(&entry.path(), newest);
            }
        } else if let Ok(m) = meta.modified() {
            *newest = (*newest).max(m);
        }
    }
    let mut newest = std::time::UNIX_EPOCH;
    for p in paths {
        walk(&repo_root().join(p), &mut newest);
    }
    newest
}
