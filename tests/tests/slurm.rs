//! Tests of the Slurm batch scripts in `deploy/slurm/`: they pass `bash -n`
//! and shellcheck, Slurm reads all their `#SBATCH` lines, they drain within
//! the signal's lead time, and, run under stand-ins for srun, scontrol and
//! scancel with stand-in seeker and worker programs that log what happens to them,
//! they stop the workers before the seeker on SIGTERM, stop the workers when
//! the seeker finishes, and pass the right flags.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use seeker_deploy_tests::{read_recipe, recipe_path, require_tool, scratch_dir};

const SCRIPTS: [&str; 2] = [
    "deploy/slurm/seeker-cluster.sbatch",
    "deploy/slurm/workers-only.sbatch",
];

/// srun stand-in: drops srun's own options and runs the program in its
/// place, so a signal to "srun" reaches the program as Slurm would forward it.
const FAKE_SRUN: &str =
    "#!/usr/bin/env bash\nwhile [[ \"${1:-}\" == -* ]]; do shift; done\nexec \"$@\"\n";
/// scontrol stand-in: `scontrol show hostnames` of a two-node allocation.
const FAKE_SCONTROL: &str = "#!/usr/bin/env bash\nprintf 'node1\\nnode2\\n'\n";
/// scancel stand-in: logs its arguments and fails, as scancel does for a
/// step that does not exist, so that the scripts fall back to signalling
/// the srun stand-in. Without it, on a machine with a real Slurm cluster,
/// the scripts would cancel steps of the made-up job 4242 on that cluster.
const FAKE_SCANCEL: &str = "#!/usr/bin/env bash\necho \"scancel $*\" >> \"$FAKE_LOG\"\nexit 1\n";
/// seeker and worker stand-in: logs its start and arguments, and on SIGTERM
/// takes half a second to drain before logging that it drained. The seeker
/// ends by itself after FAKE_SEEKER_LIFETIME_S seconds; `seeker health`
/// logs its arguments and answers serving at once.
const FAKE_PROGRAM: &str = r#"#!/usr/bin/env bash
name="$(basename "$0")"
if [[ "$name" == seeker && "${1:-}" == health ]]; then echo "seeker $*" >> "$FAKE_LOG"; exit 0; fi
echo "$name started: $*" >> "$FAKE_LOG"
on_term() { echo "$name got TERM" >> "$FAKE_LOG"; sleep 0.5; echo "$name drained" >> "$FAKE_LOG"; exit 0; }
trap on_term TERM
lifetime_s=60
if [[ "$name" == seeker ]]; then lifetime_s="${FAKE_SEEKER_LIFETIME_S:-60}"; fi
end=$((SECONDS + lifetime_s))
while ((SECONDS < end)); do sleep 0.1; done
echo "$name finished" >> "$FAKE_LOG"
"#;

struct FakeCluster {
    dir: PathBuf,
    log: PathBuf,
}

impl FakeCluster {
    fn new(test: &str) -> Self {
        let dir = scratch_dir(test);
        let bin = dir.join("bin");
        std::fs::create_dir_all(&bin).expect("bin folder");
        for (name, body) in [
            ("srun", FAKE_SRUN),
            ("scontrol", FAKE_SCONTROL),
            ("scancel", FAKE_SCANCEL),
            ("seeker", FAKE_PROGRAM),
            ("worker", FAKE_PROGRAM),
        ] {
            let path = bin.join(name);
            std::fs::write(&path, body).expect("stand-in written");
            make_executable(&path);
        }
        let log = dir.join("log");
        Self { dir, log }
    }

    /// Starts a batch script as sbatch would, in a two-node allocation.
    fn start(&self, script: &str, args: &[&str], env: &[(&str, &str)]) -> Child {
        let path = format!(
            "{}:{}",
            self.dir.join("bin").display(),
            std::env::var("PATH").unwrap_or_default()
        );
        let mut cmd = Command::new("bash");
        cmd.arg(recipe_path(script))
            .args(args)
            .current_dir(&self.dir)
            .env("PATH", path)
            .env("FAKE_LOG", &self.log)
            .env("SLURM_JOB_ID", "4242")
            .env("SLURM_JOB_NODELIST", "node[1-2]")
            .env("SLURM_JOB_NUM_NODES", "2")
            .env("SLURM_NTASKS", "2")
            .env("SLURM_CPUS_ON_NODE", "8")
            .env_remove("SLURM_CPUS_PER_TASK")
            .env_remove("SEEKER_TOKEN")
            .env_remove("SEEKER_TOKEN_FILE")
            .env_remove("SEEKER_DB")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        for (k, v) in env {
            cmd.env(k, v);
        }
        cmd.spawn().expect("bash starts the script")
    }

    fn log_lines(&self) -> Vec<String> {
        std::fs::read_to_string(&self.log)
            .unwrap_or_default()
            .lines()
            .map(str::to_owned)
            .collect()
    }

    /// Waits (at most 10 s) until `count` programs have logged their start.
    fn wait_for_starts(&self, count: usize) {
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            if self
                .log_lines()
                .iter()
                .filter(|l| l.contains(" started: "))
                .count()
                >= count
            {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!(
            "{count} programs did not start; log: {:?}",
            self.log_lines()
        );
    }

    fn line_index(&self, text: &str) -> usize {
        let lines = self.log_lines();
        lines
            .iter()
            .position(|l| l == text)
            .unwrap_or_else(|| panic!("the log has `{text}`: {lines:?}"))
    }
}

impl Drop for FakeCluster {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn make_executable(path: &Path) {
    use std::os::unix::fs::PermissionsExt;
    let mut perms = std::fs::metadata(path).expect("metadata").permissions();
    perms.set_mode(0o755);
    std::fs::set_permissions(path, perms).expect("chmod");
}

fn send_term(child: &Child) {
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success(), "SIGTERM delivered");
}

/// Waits for the script to end, at most 20 s, and returns its exit code and
/// its output.
fn finish(mut child: Child) -> (Option<i32>, String) {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        if let Some(status) = child.try_wait().expect("try_wait") {
            let out = child.wait_with_output().expect("output");
            let text = format!(
                "{}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            return (status.code(), text);
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("the batch script did not end within 20 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn scripts_pass_bash_syntax_check() {
    for script in SCRIPTS {
        let out = Command::new("bash")
            .arg("-n")
            .arg(recipe_path(script))
            .output()
            .expect("bash runs");
        assert!(
            out.status.success(),
            "bash -n {script}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn scripts_pass_shellcheck() {
    let program = require_tool("shellcheck", "apt-get install -y shellcheck");
    for script in SCRIPTS {
        let out = Command::new(&program)
            .arg(recipe_path(script))
            .output()
            .expect("shellcheck runs");
        assert!(
            out.status.success(),
            "shellcheck {script}:\n{}",
            String::from_utf8_lossy(&out.stdout)
        );
    }
}

#[test]
fn sbatch_options_are_read_and_the_drain_fits_the_signal_lead_time() {
    for script in SCRIPTS {
        let text = read_recipe(script).expect("script reads");
        // Slurm stops reading #SBATCH lines at the first command.
        let first_command = text
            .lines()
            .position(|l| !l.trim().is_empty() && !l.starts_with('#'))
            .expect("the script has commands");
        let lines: Vec<&str> = text.lines().collect();
        let late = lines
            .iter()
            .skip(first_command)
            .any(|l| l.starts_with("#SBATCH"));
        assert!(
            !late,
            "{script}: every #SBATCH line comes before the first command"
        );
        let lead_s: u64 = lines
            .iter()
            .find_map(|l| l.strip_prefix("#SBATCH --signal=B:TERM@"))
            .and_then(|v| v.trim().parse().ok())
            .unwrap_or_else(|| {
                panic!("{script}: SIGTERM goes to the batch shell ahead of the limit")
            });
        let drain_s: u64 = text
            .split("SEEKER_DRAIN_S:-")
            .nth(1)
            .and_then(|rest| rest.split('}').next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{script}: a default drain time"));
        assert!(
            drain_s < lead_s,
            "{script}: the drain ({drain_s} s) ends before the allocation ({lead_s} s after the signal)"
        );
    }
}

#[test]
fn cluster_script_drains_workers_before_stopping_the_seeker() {
    let cluster = FakeCluster::new("drain-order");
    let child = cluster.start(SCRIPTS[0], &["space.toml"], &[]);
    cluster.wait_for_starts(2);
    send_term(&child);
    let (code, output) = finish(child);
    assert_eq!(code, Some(0), "a drained run exits 0; output:\n{output}");
    let worker_drained = cluster.line_index("worker drained");
    let seeker_termed = cluster.line_index("seeker got TERM");
    assert!(
        worker_drained < seeker_termed,
        "the seeker is stopped only after the workers drained: {:?}",
        cluster.log_lines()
    );
    // SLURM_JOB_ID 4242: port 20000 + (4242 % 10000) * 2 = 28484, http 28485.
    let lines = cluster.log_lines();
    assert!(
        lines.contains(&"seeker started: start --space space.toml --listen 0.0.0.0:28484 --http 127.0.0.1:28485 --local-workers 0".to_owned()),
        "seeker flags: {lines:?}"
    );
    // No SLURM_CPUS_PER_TASK: a worker takes the whole node's 8 CPUs.
    assert!(
        lines.contains(&"worker started: --seeker http://node1:28484 --threads 8".to_owned()),
        "worker flags: {lines:?}"
    );
    // The workers start after the seeker answered the same health check
    // compose and Kubernetes run.
    let health = cluster.line_index("seeker health --addr http://node1:28484 --timeout 2");
    assert!(
        health < cluster.line_index("worker started: --seeker http://node1:28484 --threads 8"),
        "the workers wait for a healthy seeker: {lines:?}"
    );
}

#[test]
fn cluster_script_stops_the_workers_when_the_seeker_finishes() {
    let cluster = FakeCluster::new("seeker-finishes");
    let child = cluster.start(
        SCRIPTS[0],
        &[],
        &[
            ("SEEKER_SPACE", "space.toml"),
            ("FAKE_SEEKER_LIFETIME_S", "1"),
            ("SEEKER_DB", "postgres://seeker@db:5432/seeker"),
            ("SEEKER_TOKEN_FILE", "/shared/token"),
            ("SLURM_CPUS_PER_TASK", "4"),
        ],
    );
    let (code, output) = finish(child);
    assert_eq!(
        code,
        Some(0),
        "the seeker's status is the job's; output:\n{output}"
    );
    assert!(cluster.line_index("seeker finished") < cluster.line_index("worker got TERM"));
    let lines = cluster.log_lines();
    assert!(
        lines.iter().any(|l| l.starts_with(
            "seeker started: start --space space.toml --db postgres://seeker@db:5432/seeker "
        ) && l.ends_with("--token-file /shared/token")),
        "seeker flags: {lines:?}"
    );
    assert!(
        lines
            .iter()
            .any(|l| l.ends_with("--threads 4 --token-file /shared/token")),
        "worker flags: {lines:?}"
    );
}

#[test]
fn cluster_script_serves_tls_to_the_workers_and_the_health_check() {
    let cluster = FakeCluster::new("tls");
    let child = cluster.start(
        SCRIPTS[0],
        &["space.toml"],
        &[
            ("FAKE_SEEKER_LIFETIME_S", "1"),
            ("SEEKER_TLS_CERT", "/shared/seeker.pem"),
            ("SEEKER_TLS_KEY", "/shared/seeker.key"),
            ("SEEKER_TLS_CA", "/shared/ca.pem"),
        ],
    );
    let (code, output) = finish(child);
    assert_eq!(code, Some(0), "output:\n{output}");
    let lines = cluster.log_lines();
    assert!(
        lines.iter().any(|l| l.starts_with("seeker started: start ")
            && l.ends_with("--tls-cert /shared/seeker.pem --tls-key /shared/seeker.key")),
        "seeker flags: {lines:?}"
    );
    cluster
        .line_index("seeker health --addr https://node1:28484 --timeout 2 --tls-ca /shared/ca.pem");
    assert!(
        lines.contains(
            &"worker started: --seeker https://node1:28484 --threads 8 --tls-ca /shared/ca.pem"
                .to_owned()
        ),
        "worker flags: {lines:?}"
    );

    // Mutual TLS on top: the seeker requires client certificates, the
    // workers and the health check present one.
    let cluster = FakeCluster::new("mtls");
    let child = cluster.start(
        SCRIPTS[0],
        &["space.toml"],
        &[
            ("FAKE_SEEKER_LIFETIME_S", "1"),
            ("SEEKER_TLS_CERT", "/shared/seeker.pem"),
            ("SEEKER_TLS_KEY", "/shared/seeker.key"),
            ("SEEKER_TLS_CA", "/shared/ca.pem"),
            ("SEEKER_TLS_CLIENT_CA", "/shared/clients.pem"),
            ("SEEKER_TLS_CLIENT_CERT", "/shared/worker.pem"),
            ("SEEKER_TLS_CLIENT_KEY", "/shared/worker.key"),
        ],
    );
    let (code, output) = finish(child);
    assert_eq!(code, Some(0), "output:\n{output}");
    let lines = cluster.log_lines();
    let client =
        "--tls-ca /shared/ca.pem --tls-cert /shared/worker.pem --tls-key /shared/worker.key";
    assert!(
        lines.iter().any(|l| l.starts_with("seeker started: start ")
            && l.ends_with("--tls-key /shared/seeker.key --tls-client-ca /shared/clients.pem")),
        "seeker flags: {lines:?}"
    );
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("seeker health ") && l.ends_with(client)),
        "health flags: {lines:?}"
    );
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("worker started: --seeker https://") && l.ends_with(client)),
        "worker flags: {lines:?}"
    );

    // Half the TLS settings: refused before anything starts.
    let cluster = FakeCluster::new("tls-half");
    let (code, output) = finish(cluster.start(
        SCRIPTS[0],
        &["space.toml"],
        &[("SEEKER_TLS_CERT", "/shared/seeker.pem")],
    ));
    assert_eq!(code, Some(2));
    assert!(output.contains("SEEKER_TLS_KEY"), "{output}");
    assert!(cluster.log_lines().is_empty(), "nothing was started");
}

#[test]
fn cluster_script_refuses_to_run_without_a_space() {
    let cluster = FakeCluster::new("no-space");
    let (code, output) = finish(cluster.start(SCRIPTS[0], &[], &[]));
    assert_eq!(code, Some(2));
    assert!(output.contains("error: give the design space"), "{output}");
    assert!(cluster.log_lines().is_empty(), "nothing was started");
}

#[test]
fn workers_only_script_forwards_sigterm_and_requires_a_token() {
    let cluster = FakeCluster::new("workers-only");
    let (code, output) = finish(cluster.start(SCRIPTS[1], &["http://seeker-host:50051"], &[]));
    assert_eq!(code, Some(2), "no token, no start");
    assert!(output.contains("SEEKER_TOKEN_FILE"), "{output}");

    let token = cluster.dir.join("token");
    std::fs::write(&token, "0123abcd").expect("token written");
    let token = token.display().to_string();
    let child = cluster.start(
        SCRIPTS[1],
        &["http://seeker-host:50051"],
        &[("SEEKER_TOKEN_FILE", &token)],
    );
    cluster.wait_for_starts(1);
    send_term(&child);
    let (code, output) = finish(child);
    assert_eq!(code, Some(0), "drained workers exit 0; output:\n{output}");
    let lines = cluster.log_lines();
    assert_eq!(
        lines,
        vec![
            format!(
                "worker started: --seeker http://seeker-host:50051 --threads 8 --token-file {token}"
            ),
            // The script asks Slurm to signal the workers' step first; the
            // stand-in refuses, as for a step that does not exist.
            "scancel --quiet --signal=TERM 4242.0".to_owned(),
            "worker got TERM".to_owned(),
            "worker drained".to_owned(),
        ]
    );
}
