//! The Slurm batch scripts of `deploy/slurm/`, unchanged, on a real Slurm
//! cluster of one machine: the test starts MUNGE (`munged` with a key and a
//! socket of its own), `slurmctld` and two `slurmd` (two nodes on this host,
//! so that the scripts' `--nodes=2` runs as written) from a `slurm.conf` it
//! writes in a scratch folder, and submits the scripts with `sbatch`.
//!
//! - `seeker-cluster.sbatch` runs the FMTV example space on its default
//!   SQLite file: `seeker status` from outside the job, the viewer and
//!   `/metrics` answer while it runs, and it ends with every job recorded
//!   once and the survivors of a local `seeker start` of the same space.
//! - `seeker-cluster.sbatch` again, on PostgreSQL (`SEEKER_DB`), stopped
//!   mid-run with `scancel --batch --signal=TERM` (what the time limit's
//!   `--signal=B:TERM@300` does): the workers finish and report what they
//!   hold, nothing stays leased, and the same submission resumes the run to
//!   the same answer.
//! - `workers-only.sbatch` joins a seeker this test starts outside Slurm,
//!   with the same checks.
//!
//! It needs root (the daemons run as SlurmUser root) and the Debian packages
//! slurmctld, slurmd, slurm-client and munge, plus the local PostgreSQL, all
//! of which `.ci/setup` provides; so it is `#[ignore]`d in a plain `cargo
//! test` and run by CI with `--ignored`, where it fails if it cannot run.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::io::{Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use seeker_deploy_tests::{
    built_binaries, free_port, in_ci, on_path, recipe_path, repo_root, running_as_root, scratch_dir,
};

const CLUSTER_SCRIPT: &str = "deploy/slurm/seeker-cluster.sbatch";
const WORKERS_SCRIPT: &str = "deploy/slurm/workers-only.sbatch";

/// Candidates of `examples/fmtv-space.toml`.
const JOBS: u64 = 405;

/// The programs the test runs besides the seeker and the worker.
const TOOLS: [(&str, &str); 10] = [
    ("munged", "munge"),
    ("slurmctld", "slurmctld"),
    ("slurmd", "slurmd"),
    ("sbatch", "slurm-client"),
    ("squeue", "slurm-client"),
    ("sinfo", "slurm-client"),
    ("scontrol", "slurm-client"),
    ("scancel", "slurm-client"),
    ("srun", "slurm-client"),
    ("psql", "postgresql-client"),
];

/// Why the test cannot run here, if it cannot.
fn missing_prerequisite() -> Option<String> {
    if !running_as_root() {
        return Some("it starts munged, slurmctld and slurmd, which needs root".into());
    }
    let missing: Vec<String> = TOOLS
        .iter()
        .filter(|(program, _)| on_path(program).is_none())
        .map(|(program, package)| format!("{program} (Debian package {package})"))
        .collect();
    if !missing.is_empty() {
        return Some(format!("not on PATH: {}", missing.join(", ")));
    }
    let pg = Command::new("psql")
        .args(["-h", "127.0.0.1", "-U", "postgres", "-d", "test", "-Atc"])
        .arg("select 1")
        .output();
    if !pg.is_ok_and(|o| o.status.success()) {
        return Some(
            "PostgreSQL does not answer at 127.0.0.1:5432 (user postgres, database test)".into(),
        );
    }
    None
}

/// Output of a finished command as text, standard output then standard error.
fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// Runs a command and returns its standard output, failing the test with
/// everything it said if it fails.
fn run_ok(cmd: &mut Command) -> String {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    assert!(out.status.success(), "{cmd:?} failed: {}", text(&out));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn wait_for(what: &str, limit: Duration, mut ok: impl FnMut() -> bool) {
    let deadline = Instant::now() + limit;
    while !ok() {
        assert!(
            Instant::now() < deadline,
            "{what} did not happen within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// Sends SIGTERM to a process; it may have ended already.
fn terminate(child: &Child) {
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .stderr(Stdio::null())
        .status();
}

/// Waits at most `limit` for a child to end, then kills it.
fn reap(child: &mut Child, limit: Duration) {
    let deadline = Instant::now() + limit;
    while Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = child.kill();
    let _ = child.wait();
}

/// This machine's short host name (what `hostname -s` prints).
fn short_hostname() -> String {
    let name = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .expect("/proc/sys/kernel/hostname reads");
    name.trim().split('.').next().unwrap_or_default().to_owned()
}

fn set_mode(path: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode))
        .unwrap_or_else(|e| panic!("cannot chmod {}: {e}", path.display()));
}

/// The machine's memory in MiB, from /proc/meminfo.
fn memory_mib() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|m| {
            m.lines()
                .find(|l| l.starts_with("MemTotal:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kib| kib.parse::<u64>().ok())
        })
        .map(|kib| kib / 1024)
        .expect("/proc/meminfo has MemTotal")
}

/// A one-machine Slurm cluster: munged, slurmctld and one slurmd per node,
/// children of this test. Dropping it cancels its jobs, stops the daemons
/// and removes its folder (kept, with the logs, when the test failed).
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    nodes: Vec<String>,
    /// CPUs each node declares: the workers' threads.
    node_cpus: usize,
    daemons: Vec<(String, Child)>,
}

impl Cluster {
    fn start(dir: &Path) -> Cluster {
        let dir = dir.join("slurm");
        let munge_dir = dir.join("munge");
        std::fs::create_dir_all(dir.join("state")).expect("state folder");
        std::fs::create_dir_all(&munge_dir).expect("munge folder");
        // munged refuses a socket folder others cannot enter and a key
        // others can read, whatever the umask made of them.
        set_mode(&dir, 0o755);
        set_mode(&munge_dir, 0o755);
        let key = munge_dir.join("munge.key");
        let mut bytes = vec![0u8; 1024];
        std::fs::File::open("/dev/urandom")
            .and_then(|mut f| f.read_exact(&mut bytes))
            .expect("random bytes for the munge key");
        std::fs::write(&key, &bytes).expect("munge key written");
        set_mode(&key, 0o600);
        let socket = munge_dir.join("munge.sock");

        let host = short_hostname();
        assert!(
            !host.is_empty() && host != "localhost",
            "the test names its nodes after the host ({host:?}) and localhost, which must differ"
        );
        // The workers dial the allocation's first node by name.
        for name in [host.as_str(), "localhost"] {
            assert!(
                (name, 1)
                    .to_socket_addrs()
                    .is_ok_and(|mut a| a.next().is_some()),
                "the node name {name} does not resolve; add it to /etc/hosts"
            );
        }
        let nodes = vec![host.clone(), "localhost".to_owned()];
        // Two slurmd share the machine, so each node declares half of it.
        let cpus = std::thread::available_parallelism().map_or(2, |n| n.get());
        let node_cpus = (cpus / 2).max(1);
        let node_mib = (memory_mib() / 2).max(1);
        let ctld_port = free_port();
        let mut node_lines = String::new();
        for node in &nodes {
            std::fs::create_dir_all(dir.join(format!("spool-{node}"))).expect("spool folder");
            node_lines.push_str(&format!(
                "NodeName={node} NodeHostname={host} NodeAddr=127.0.0.1 Port={} CPUs={node_cpus} RealMemory={node_mib}\n",
                free_port()
            ));
        }
        // The daemons run as root beside the test, on a machine without
        // systemd or cgroup delegation (a container, often): processes are
        // tracked by their parents (proctrack/linuxproc), not confined
        // (task/none), and nothing is accounted. With no accounting
        // database, `scontrol show job` is how the test learns a job's end,
        // so finished jobs are kept for 10 minutes (MinJobAge); KillWait is
        // short so that the teardown does not wait long on a cancelled job.
        // ReturnToService=2 lets a node that registers come up idle.
        let d = dir.display();
        let conf_text = format!(
            "# A one-machine cluster for tests/tests/slurm_cluster.rs.\n\
             ClusterName=seekertest\n\
             SlurmctldHost={host}(127.0.0.1)\n\
             SlurmctldPort={ctld_port}\n\
             SlurmUser=root\n\
             SlurmdUser=root\n\
             AuthType=auth/munge\n\
             CredType=cred/munge\n\
             AuthInfo=socket={socket}\n\
             MpiDefault=none\n\
             MailProg=/bin/true\n\
             ProctrackType=proctrack/linuxproc\n\
             TaskPlugin=task/none\n\
             JobAcctGatherType=jobacct_gather/none\n\
             AccountingStorageType=accounting_storage/none\n\
             SelectType=select/cons_tres\n\
             SelectTypeParameters=CR_CPU\n\
             ReturnToService=2\n\
             KillWait=5\n\
             MinJobAge=600\n\
             StateSaveLocation={d}/state\n\
             SlurmdSpoolDir={d}/spool-%n\n\
             SlurmctldPidFile={d}/slurmctld.pid\n\
             SlurmdPidFile={d}/slurmd-%n.pid\n\
             SlurmctldLogFile={d}/slurmctld.log\n\
             SlurmdLogFile={d}/slurmd-%n.log\n\
             {node_lines}\
             PartitionName=seeker Nodes=ALL Default=YES MaxTime=INFINITE State=UP\n",
            socket = socket.display(),
        );
        let conf = dir.join("slurm.conf");
        std::fs::write(&conf, conf_text).expect("slurm.conf written");
        let mut cluster = Cluster {
            dir: dir.clone(),
            conf,
            nodes,
            node_cpus,
            daemons: vec![],
        };

        let log = |name: &str| {
            std::fs::File::create(dir.join(format!("{name}.out"))).expect("daemon output file")
        };
        let munged = Command::new("munged")
            .arg("--foreground")
            .arg(format!("--socket={}", socket.display()))
            .arg(format!("--key-file={}", key.display()))
            .arg(format!(
                "--log-file={}",
                munge_dir.join("munged.log").display()
            ))
            .arg(format!(
                "--pid-file={}",
                munge_dir.join("munged.pid").display()
            ))
            .arg(format!(
                "--seed-file={}",
                munge_dir.join("munged.seed").display()
            ))
            .stdout(Stdio::null())
            .stderr(log("munged"))
            .spawn()
            .expect("munged starts");
        cluster.daemons.push(("munged".into(), munged));
        wait_for("munged making its socket", Duration::from_secs(20), || {
            socket.exists()
        });
        let slurmctld = cluster
            .command("slurmctld")
            .args(["-D", "-c"])
            .stdout(Stdio::null())
            .stderr(log("slurmctld"))
            .spawn()
            .expect("slurmctld starts");
        cluster.daemons.push(("slurmctld".into(), slurmctld));
        for node in cluster.nodes.clone() {
            let slurmd = cluster
                .command("slurmd")
                .args(["-D", "-N", &node])
                .stdout(Stdio::null())
                .stderr(log(&format!("slurmd-{node}")))
                .spawn()
                .expect("slurmd starts");
            cluster.daemons.push((format!("slurmd -N {node}"), slurmd));
        }
        let started = Instant::now();
        wait_for(
            "sinfo showing both nodes idle",
            Duration::from_secs(90),
            || {
                cluster.check_daemons();
                let out = cluster
                    .command("sinfo")
                    .args(["-h", "-N", "-o", "%N %t"])
                    .output();
                out.is_ok_and(|o| {
                    let states = String::from_utf8_lossy(&o.stdout).into_owned();
                    o.status.success()
                        && states.lines().count() == 2
                        && states.lines().all(|l| l.ends_with(" idle"))
                })
            },
        );
        eprintln!(
            "slurm cluster of nodes {:?} idle after {:.1} s",
            cluster.nodes,
            started.elapsed().as_secs_f64()
        );
        cluster
    }

    /// A Slurm command (daemon or client) pointed at this cluster.
    fn command(&self, program: &str) -> Command {
        let mut cmd = Command::new(program);
        cmd.env("SLURM_CONF", &self.conf);
        cmd
    }

    /// Fails the test if a daemon has ended, pointing at its output.
    fn check_daemons(&mut self) {
        for (name, child) in &mut self.daemons {
            if let Ok(Some(status)) = child.try_wait() {
                panic!(
                    "{name} ended ({status}); see the logs in {}",
                    self.dir.display()
                );
            }
        }
    }

    /// Submits a batch script from `cwd` and returns its job id.
    fn sbatch(&self, script: &str, args: &[&str], env: &[(&str, String)], cwd: &Path) -> u32 {
        let mut cmd = self.command("sbatch");
        cmd.arg("--parsable")
            .arg(recipe_path(script))
            .args(args)
            .current_dir(cwd)
            .env_remove("SEEKER_TOKEN")
            .env_remove("SEEKER_TOKEN_FILE")
            .env_remove("SEEKER_DB");
        for (k, v) in env {
            cmd.env(k, v);
        }
        let out = run_ok(&mut cmd);
        out.trim()
            .split(';')
            .next()
            .and_then(|id| id.parse().ok())
            .unwrap_or_else(|| panic!("sbatch printed `{out}`, not a job id"))
    }

    /// The value of one `Field=value` of `scontrol show job` for a job.
    fn job_field(&self, job: u32, field: &str) -> Option<String> {
        let out = self
            .command("scontrol")
            .args(["show", "job", "-o", &job.to_string()])
            .output()
            .ok()?;
        let prefix = format!("{field}=");
        String::from_utf8_lossy(&out.stdout)
            .split_whitespace()
            .find_map(|kv| kv.strip_prefix(&prefix).map(str::to_owned))
    }

    /// Waits for a job to end and returns its final state and exit code.
    fn wait_job_end(&mut self, job: u32, limit: Duration) -> (String, String) {
        let deadline = Instant::now() + limit;
        loop {
            self.check_daemons();
            let state = self.job_field(job, "JobState").unwrap_or_default();
            let ended = !state.is_empty()
                && ![
                    "PENDING",
                    "CONFIGURING",
                    "RUNNING",
                    "COMPLETING",
                    "SUSPENDED",
                ]
                .contains(&state.as_str());
            if ended {
                let code = self.job_field(job, "ExitCode").unwrap_or_default();
                return (state, code);
            }
            assert!(
                Instant::now() < deadline,
                "job {job} did not end within {limit:?} (state {state})"
            );
            std::thread::sleep(Duration::from_millis(300));
        }
    }

    fn scancel(&self, args: &[&str]) {
        run_ok(self.command("scancel").args(args));
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // Jobs first: a slurmd stopped under a running step would leave its
        // slurmstepd, and the seeker and workers under it, running.
        let jobs = self
            .command("squeue")
            .args(["-h", "-o", "%i"])
            .output()
            .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
            .unwrap_or_default();
        for job in jobs.split_whitespace() {
            let _ = self.command("scancel").arg(job).status();
        }
        let deadline = Instant::now() + Duration::from_secs(40);
        while Instant::now() < deadline {
            let left = self
                .command("squeue")
                .args(["-h", "-o", "%i"])
                .output()
                .map(|o| o.stdout.iter().any(|b| !b.is_ascii_whitespace()))
                .unwrap_or(false);
            if !left {
                break;
            }
            std::thread::sleep(Duration::from_millis(300));
        }
        // The slurmd before slurmctld before munged, which they all use.
        for (_, child) in self.daemons.iter_mut().rev() {
            terminate(child);
            reap(child, Duration::from_secs(15));
        }
        if std::thread::panicking() {
            // The runs' folders, with the jobs' output, are beside it.
            let kept = self.dir.parent().unwrap_or(&self.dir);
            eprintln!(
                "the cluster's logs and the jobs' output are kept in {}",
                kept.display()
            );
        } else {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// A database of its own on the local PostgreSQL, dropped at the end.
struct Db {
    name: String,
}

impl Db {
    fn create() -> Db {
        let name = format!("seeker_slurm_{}", std::process::id());
        for sql in [
            format!("DROP DATABASE IF EXISTS {name}"),
            format!("CREATE DATABASE {name}"),
        ] {
            run_ok(
                Command::new("psql")
                    .args(["-h", "127.0.0.1", "-U", "postgres", "-d", "test"])
                    .args(["-v", "ON_ERROR_STOP=1", "-Atc", &sql]),
            );
        }
        Db { name }
    }

    fn url(&self) -> String {
        format!("postgres://postgres@127.0.0.1:5432/{}", self.name)
    }
}

impl Drop for Db {
    fn drop(&mut self) {
        let _ = Command::new("psql")
            .args(["-h", "127.0.0.1", "-U", "postgres", "-d", "test", "-c"])
            .arg(format!(
                "DROP DATABASE IF EXISTS {} WITH (FORCE)",
                self.name
            ))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status();
    }
}

/// A child process killed when dropped, so that a failing test leaves no
/// seeker behind.
struct Reaped(Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// The seeker's commands, run from the host.
struct Seeker {
    bin: PathBuf,
}

impl Seeker {
    fn output(&self, args: &[&str]) -> Output {
        Command::new(&self.bin)
            .args(args)
            .env_remove("SEEKER_TOKEN")
            .output()
            .unwrap_or_else(|e| panic!("cannot run {}: {e}", self.bin.display()))
    }

    fn ok(&self, args: &[&str]) -> String {
        let out = self.output(args);
        assert!(
            out.status.success(),
            "seeker {} failed: {}",
            args.join(" "),
            text(&out)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// Job ids of the CSV a read command prints, sorted.
    fn ids(&self, args: &[&str]) -> Vec<u64> {
        let csv = self.ok(args);
        let mut ids: Vec<u64> = csv
            .lines()
            .skip(1)
            .map(|l| {
                l.split(',')
                    .next()
                    .and_then(|id| id.parse().ok())
                    .unwrap_or_else(|| panic!("`{l}` does not start with a job id"))
            })
            .collect();
        ids.sort_unstable();
        ids
    }

    /// The survivors and every recorded result (one id per result row) of
    /// the run in database `db`.
    fn read_back(&self, db: &str) -> (Vec<u64>, Vec<u64>) {
        (
            self.ids(&["survivors", "--db", db, "--format", "csv"]),
            self.ids(&["export", "--all", "--db", db, "--format", "csv"]),
        )
    }

    /// `seeker status --json` of a database or, with `--seeker`, of a
    /// running seeker; `None` when it does not answer.
    fn status(&self, args: &[&str]) -> Option<serde_json::Value> {
        let mut all = vec!["status", "--json"];
        all.extend_from_slice(args);
        let out = self.output(&all);
        if !out.status.success() {
            return None;
        }
        serde_json::from_slice(&out.stdout).ok()
    }
}

fn count(status: &serde_json::Value, field: &str) -> u64 {
    status[field]
        .as_u64()
        .unwrap_or_else(|| panic!("the status has no count `{field}`: {status}"))
}

fn settled(status: &serde_json::Value) -> u64 {
    count(status, "done") + count(status, "rejected") + count(status, "failed")
}

/// An HTTP GET on 127.0.0.1: the status code and the body.
fn http_get(port: u16, path: &str) -> Option<(u16, String)> {
    let mut s = TcpStream::connect(("127.0.0.1", port)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(10))).ok()?;
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n"
    )
    .ok()?;
    let mut bytes = vec![];
    s.read_to_end(&mut bytes).ok()?;
    let response = String::from_utf8_lossy(&bytes).into_owned();
    let code = response.split_whitespace().nth(1)?.parse().ok()?;
    let body = response
        .split_once("\r\n\r\n")
        .map_or(String::new(), |(_, b)| b.to_owned());
    Some((code, body))
}

/// A copy of the example space and the files it names, in a folder of its
/// own (so that the default SQLite file lands there, not in the checkout).
fn copy_examples(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir).expect("run folder");
    for entry in std::fs::read_dir(repo_root().join("examples")).expect("examples/ reads") {
        let path = entry.expect("examples/ entry").path();
        if path.extension().is_some_and(|e| e == "toml") {
            std::fs::copy(&path, dir.join(path.file_name().expect("a file name")))
                .expect("example copied");
        }
    }
    dir.join("fmtv-space.toml")
}

/// The job's output file (`--output=NAME-%j.out` in the scripts).
fn job_output(dir: &Path, prefix: &str, job: u32) -> String {
    std::fs::read_to_string(dir.join(format!("{prefix}-{job}.out"))).unwrap_or_default()
}

/// What a live seeker must answer while the run goes on: `seeker status`
/// through its gRPC port, from outside the job, and the viewer's page, API
/// and `/metrics` on its HTTP port.
fn check_live(seeker: &Seeker, url: &str, token_file: &Path, token: &str, http_port: u16) {
    let token_file = token_file.to_str().expect("a UTF-8 path");
    let live = seeker
        .status(&["--seeker", url, "--token-file", token_file])
        .unwrap_or_else(|| panic!("seeker status --seeker {url} does not answer"));
    assert_eq!(live["state"], "running", "live status: {live}");

    let (code, page) =
        http_get(http_port, &format!("/?token={token}")).expect("the viewer answers");
    assert_eq!(code, 200, "the viewer's page: {page}");
    assert!(page.contains("<html"), "the viewer serves its page: {page}");
    let (code, _) = http_get(http_port, "/api/survivors").expect("the viewer answers");
    assert_eq!(code, 401, "the viewer's API wants the run's token");
    let (code, api) =
        http_get(http_port, &format!("/api/survivors?token={token}")).expect("the viewer answers");
    assert_eq!(code, 200, "the viewer's API with the token: {api}");
    assert!(api.contains("\"survivors\""), "survivors JSON: {api}");
    let (code, _) = http_get(http_port, "/metrics").expect("/metrics answers");
    assert_eq!(code, 401, "/metrics wants the run's token");
    let (code, metrics) =
        http_get(http_port, &format!("/metrics?token={token}")).expect("/metrics answers");
    assert_eq!(code, 200, "/metrics with the token: {metrics}");
    assert!(
        metrics.contains("seeker_jobs{state=\"done\"}"),
        "/metrics counts jobs by state: {metrics}"
    );
}

/// The `worker: evaluated N, failed F, accepted A, refused R, skipped S`
/// summaries in a job's output, as (accepted, refused) pairs.
fn worker_summaries(output: &str) -> Vec<(u64, u64)> {
    output
        .lines()
        .filter_map(|l| l.strip_prefix("worker: evaluated "))
        .map(|rest| {
            let field = |name: &str| -> u64 {
                rest.split(", ")
                    .find_map(|p| p.strip_prefix(&format!("{name} ")))
                    .and_then(|v| v.parse().ok())
                    .unwrap_or_else(|| panic!("no `{name}` in the worker summary `{rest}`"))
            };
            (field("accepted"), field("refused"))
        })
        .collect()
}

/// The jobs each worker held when it was told to stop, from its log line
/// `shutting down: finishing the jobs in hand outstanding=N` (coloured, so
/// the terminal escapes are dropped first).
fn in_hand_at_stop(output: &str) -> Vec<u64> {
    let mut plain = String::with_capacity(output.len());
    let mut chars = output.chars();
    while let Some(c) = chars.next() {
        if c == '\x1b' {
            // An escape runs to its final letter (`ESC [ 2 m`).
            for e in chars.by_ref() {
                if e.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            plain.push(c);
        }
    }
    plain
        .lines()
        .filter(|l| l.contains("shutting down: finishing the jobs in hand"))
        .map(|l| {
            l.split_whitespace()
                .find_map(|w| w.strip_prefix("outstanding="))
                .and_then(|n| n.parse().ok())
                .unwrap_or_else(|| panic!("no count of jobs in hand in `{l}`"))
        })
        .collect()
}

/// A fresh random token in a file only its owner reads (the "shared
/// filesystem" file the scripts take in SEEKER_TOKEN_FILE).
fn new_token(path: &Path) -> String {
    let mut bytes = [0u8; 32];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .expect("random bytes for the token");
    let token: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
    std::fs::write(path, &token).expect("token written");
    set_mode(path, 0o600);
    token
}

fn every_job() -> Vec<u64> {
    (0..JOBS).collect()
}

/// What every part of the test shares: the cluster, the seeker's commands,
/// the binaries the scripts are given, the scratch folder and the survivors
/// every run must end with.
struct Bench {
    cluster: Cluster,
    seeker: Seeker,
    bins: Vec<(&'static str, String)>,
    dir: PathBuf,
    expected: Vec<u64>,
}

/// One submission of `seeker-cluster.sbatch` in its own folder, with its
/// own token and ports.
struct ClusterRun {
    dir: PathBuf,
    token_file: PathBuf,
    token: String,
    http_port: u16,
    env: Vec<(&'static str, String)>,
}

impl Bench {
    fn cluster_run(&self, name: &str, db: Option<&Db>) -> ClusterRun {
        let dir = self.dir.join(name);
        copy_examples(&dir);
        let token_file = dir.join("token");
        let token = new_token(&token_file);
        let http_port = free_port();
        let mut env = self.bins.clone();
        env.extend([
            ("SEEKER_PORT", free_port().to_string()),
            ("SEEKER_HTTP_PORT", http_port.to_string()),
            ("SEEKER_TOKEN_FILE", token_file.display().to_string()),
        ]);
        if let Some(db) = db {
            env.push(("SEEKER_DB", db.url()));
        }
        ClusterRun {
            dir,
            token_file,
            token,
            http_port,
            env,
        }
    }

    /// Fails the test, with the job's output, if the job has ended.
    fn still_running(&mut self, job: u32, dir: &Path, prefix: &str) {
        self.cluster.check_daemons();
        let state = self.cluster.job_field(job, "JobState").unwrap_or_default();
        assert!(
            ["PENDING", "CONFIGURING", "RUNNING"].contains(&state.as_str()),
            "job {job} is {state} already; its output:\n{}",
            job_output(dir, prefix, job)
        );
    }

    /// Waits for the job's output to name the seeker (`seeker: URL
    /// (viewer: ...)`), and returns the URL.
    fn seeker_url_of(&mut self, run: &ClusterRun, job: u32) -> String {
        let mut url = None;
        wait_for(
            "the job naming its seeker",
            Duration::from_secs(120),
            || {
                self.still_running(job, &run.dir, "seeker");
                url = job_output(&run.dir, "seeker", job)
                    .lines()
                    .find_map(|l| l.strip_prefix("seeker: http://"))
                    .and_then(|rest| rest.split_whitespace().next())
                    .map(|at| format!("http://{at}"));
                url.is_some()
            },
        );
        url.expect("the URL was found")
    }

    /// The live status of the job's seeker, once it answers.
    fn live_status(&mut self, run: &ClusterRun, job: u32, url: &str) -> serde_json::Value {
        let token_file = run.token_file.to_str().expect("a UTF-8 path");
        let mut status = None;
        wait_for(
            "the seeker answering `seeker status`",
            Duration::from_secs(120),
            || {
                self.still_running(job, &run.dir, "seeker");
                status = self
                    .seeker
                    .status(&["--seeker", url, "--token-file", token_file]);
                status.is_some()
            },
        );
        status.expect("the status was read")
    }

    /// Waits for the job to end and checks that it ended well.
    fn completes(&mut self, job: u32, dir: &Path, prefix: &str) -> String {
        let (state, code) = self.cluster.wait_job_end(job, Duration::from_secs(600));
        let output = job_output(dir, prefix, job);
        assert_eq!(
            (state.as_str(), code.as_str()),
            ("COMPLETED", "0:0"),
            "job {job}'s output:\n{output}"
        );
        output
    }
}

/// The answer: the space run by a local `seeker start` with local workers.
fn reference_survivors(seeker: &Seeker, dir: &Path) -> Vec<u64> {
    let space = copy_examples(&dir.join("reference"));
    let db = format!("sqlite://{}", dir.join("reference/ref.db").display());
    let space = space.to_str().expect("a UTF-8 path");
    seeker.ok(&[
        "start",
        "--space",
        space,
        "--db",
        &db,
        "--local-workers",
        "2",
        "--listen",
        "127.0.0.1:0",
        "--http",
        "127.0.0.1:0",
        "--quiet",
    ]);
    let (expected, all) = seeker.read_back(&db);
    assert_eq!(all, every_job(), "the local run is whole");
    assert!(!expected.is_empty(), "the example space has survivors");
    expected
}

/// `seeker-cluster.sbatch` as written, on its default SQLite file beside the
/// space: live answers while it runs, then the whole run and its survivors.
fn cluster_script_on_sqlite(b: &mut Bench) {
    let run = b.cluster_run("cluster-sqlite", None);
    let job = b
        .cluster
        .sbatch(CLUSTER_SCRIPT, &["fmtv-space.toml"], &run.env, &run.dir);
    let url = b.seeker_url_of(&run, job);
    b.live_status(&run, job, &url);
    check_live(&b.seeker, &url, &run.token_file, &run.token, run.http_port);
    let output = b.completes(job, &run.dir, "seeker");
    assert_eq!(
        b.cluster.job_field(job, "NumNodes").as_deref(),
        Some("2"),
        "the job ran on both nodes"
    );
    let shape = format!(
        "workers: 2 tasks of {} threads on 2 nodes",
        b.cluster.node_cpus
    );
    assert!(output.contains(&shape), "one worker a node: {output}");
    let db = format!("sqlite://{}", run.dir.join("fmtv-space.db").display());
    let (survivors, all) = b.seeker.read_back(&db);
    assert_eq!(all, every_job(), "every job recorded exactly once");
    assert_eq!(survivors, b.expected, "the survivors of the local run");
    let status = b
        .seeker
        .status(&["--db", &db])
        .expect("status of the database");
    assert_eq!(status["state"], "finished", "{status}");
    assert_eq!(
        status["workers"].as_array().map(Vec::len),
        Some(2),
        "a worker on each node: {status}"
    );
}

/// `seeker-cluster.sbatch` on PostgreSQL, sent the time limit's signal
/// mid-run with scancel: the workers drain (finish and report what they
/// hold) before the seeker stops, and the same submission then finishes the
/// run with every job recorded once.
fn cluster_script_drained_and_resumed(b: &mut Bench) {
    let db = Db::create();
    let run = b.cluster_run("cluster-postgres", Some(&db));
    let job = b
        .cluster
        .sbatch(CLUSTER_SCRIPT, &["fmtv-space.toml"], &run.env, &run.dir);
    let url = b.seeker_url_of(&run, job);
    let token_file = run.token_file.to_str().expect("a UTF-8 path");
    let mut at_cancel = 0;
    wait_for(
        "the first results of the run",
        Duration::from_secs(120),
        || {
            b.still_running(job, &run.dir, "seeker");
            at_cancel = b
                .seeker
                .status(&["--seeker", &url, "--token-file", token_file])
                .map_or(0, |s| settled(&s));
            at_cancel >= 1
        },
    );
    check_live(&b.seeker, &url, &run.token_file, &run.token, run.http_port);
    b.cluster
        .scancel(&["--batch", "--signal=TERM", &job.to_string()]);
    let output = b.completes(job, &run.dir, "seeker");
    assert!(
        output.contains("draining: stopping the workers, then the seeker"),
        "{output}"
    );
    let status = b
        .seeker
        .status(&["--db", &db.url()])
        .expect("status of the database");
    let drained = settled(&status);
    // Both workers were told to stop while they held jobs, and finished
    // them: nothing is left leased, the results they say the seeker
    // accepted are the ones recorded, and none was refused.
    let in_hand = in_hand_at_stop(&output);
    assert_eq!(in_hand.len(), 2, "both workers were stopped: {output}");
    assert!(
        in_hand.iter().sum::<u64>() > 0,
        "the workers held jobs when they were stopped: {output}"
    );
    assert_eq!(count(&status, "leased"), 0, "no job left leased: {status}");
    let summaries = worker_summaries(&output);
    assert_eq!(summaries.len(), 2, "both workers drained: {output}");
    // Beside the results, the seeker accepts the spot checks the two
    // workers made of each other's results: honest workers agree on each.
    let checks = &status["checks"];
    assert_eq!(
        (count(checks, "disputed"), count(checks, "convicted")),
        (0, 0),
        "honest workers agree: {status}"
    );
    assert_eq!(
        summaries.iter().map(|s| s.0).sum::<u64>(),
        drained + count(checks, "agreed"),
        "the workers' accepted results are the recorded ones and the checks they made: {output}"
    );
    assert!(
        summaries.iter().all(|s| s.1 == 0),
        "no result refused: {output}"
    );
    let (_, all) = b.seeker.read_back(&db.url());
    assert_eq!(all.len() as u64, drained, "one row per settled job");
    assert!(all.windows(2).all(|w| w[0] < w[1]), "no job recorded twice");
    eprintln!(
        "drained job {job}: {at_cancel} jobs settled at the cancel, {in_hand:?} in the workers' hands, {drained} of {JOBS} settled after"
    );

    let job = b
        .cluster
        .sbatch(CLUSTER_SCRIPT, &["fmtv-space.toml"], &run.env, &run.dir);
    b.completes(job, &run.dir, "seeker");
    let (survivors, all) = b.seeker.read_back(&db.url());
    assert_eq!(
        all,
        every_job(),
        "every job recorded exactly once across the drain"
    );
    assert_eq!(survivors, b.expected, "the survivors of the local run");
}

/// `workers-only.sbatch` joining a seeker that runs outside Slurm: the
/// workers dial it by the host's name, as from another machine, and leave
/// when the run is done.
fn workers_only_script(b: &mut Bench) {
    let dir = b.dir.join("workers-only");
    let space = copy_examples(&dir);
    let token_file = dir.join("token");
    let token = new_token(&token_file);
    let port = free_port();
    let http_port = free_port();
    let db = format!("sqlite://{}", dir.join("run.db").display());
    let log = dir.join("seeker.log");
    let mut own = Reaped(
        Command::new(&b.seeker.bin)
            .args(["start", "--space", space.to_str().expect("a UTF-8 path")])
            .args(["--db", &db, "--local-workers", "0", "--quiet"])
            .args(["--listen", &format!("0.0.0.0:{port}")])
            .args(["--http", &format!("127.0.0.1:{http_port}")])
            .arg("--token-file")
            .arg(&token_file)
            .env_remove("SEEKER_TOKEN")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).expect("seeker log"))
            .spawn()
            .expect("the seeker starts"),
    );
    let local = format!("http://127.0.0.1:{port}");
    wait_for("the seeker serving", Duration::from_secs(120), || {
        assert!(
            matches!(own.0.try_wait(), Ok(None)),
            "the seeker ended; see {}",
            log.display()
        );
        b.seeker
            .output(&["health", "--addr", &local, "--timeout", "2"])
            .status
            .success()
    });
    let env = [
        b.bins[1].clone(),
        ("SEEKER_TOKEN_FILE", token_file.display().to_string()),
    ];
    let seeker_url = format!("http://{}:{port}", short_hostname());
    let job = b.cluster.sbatch(WORKERS_SCRIPT, &[&seeker_url], &env, &dir);
    let token_arg = token_file.to_str().expect("a UTF-8 path");
    wait_for(
        "the workers' first results",
        Duration::from_secs(120),
        || {
            b.still_running(job, &dir, "seeker-workers");
            b.seeker
                .status(&["--seeker", &local, "--token-file", token_arg])
                .is_some_and(|s| settled(&s) >= 1)
        },
    );
    check_live(&b.seeker, &local, &token_file, &token, http_port);
    let deadline = Instant::now() + Duration::from_secs(600);
    let exit = loop {
        if let Some(status) = own.0.try_wait().expect("try_wait") {
            break status;
        }
        assert!(
            Instant::now() < deadline,
            "the seeker did not finish the run"
        );
        b.cluster.check_daemons();
        std::thread::sleep(Duration::from_millis(300));
    };
    assert!(
        exit.success(),
        "the seeker ended with {exit}; see {}",
        log.display()
    );
    let output = b.completes(job, &dir, "seeker-workers");
    assert_eq!(b.cluster.job_field(job, "NumNodes").as_deref(), Some("2"));
    let summaries = worker_summaries(&output);
    assert_eq!(summaries.len(), 2, "a worker on each node: {output}");
    // The two workers also checked each other's results (spot checks),
    // and honest workers agree on every one.
    let status = b
        .seeker
        .status(&["--db", &db])
        .expect("status of the database");
    let checks = &status["checks"];
    assert_eq!(
        (
            count(checks, "open"),
            count(checks, "disputed"),
            count(checks, "convicted")
        ),
        (0, 0, 0),
        "every check closed, none disputed: {status}"
    );
    assert_eq!(
        summaries.iter().map(|s| s.0).sum::<u64>(),
        JOBS + count(checks, "agreed"),
        "the workers' accepted results are the whole run and the checks they made: {output}"
    );
    let (survivors, all) = b.seeker.read_back(&db);
    assert_eq!(all, every_job(), "every job recorded exactly once");
    assert_eq!(survivors, b.expected, "the survivors of the local run");
}

/// A part of the test, by name; the parts run in turn on one cluster.
type Part = (&'static str, fn(&mut Bench));

/// Ignored in a plain `cargo test`, so that a user who is not root sees it
/// listed as ignored with its reason instead of a quiet pass; CI runs it as
/// root with `cargo test -- --ignored`, and there it fails if it cannot run.
#[test]
#[ignore = "needs root: starts munged, slurmctld and slurmd"]
fn slurm_scripts_run_unchanged_on_a_one_machine_cluster() {
    if let Some(why) = missing_prerequisite() {
        if in_ci() {
            panic!(
                "the Slurm cluster test cannot run: {why} (CI runs it as root, after .ci/setup)"
            );
        }
        eprintln!("skipped: the Slurm cluster test cannot run: {why}");
        return;
    }
    let started = Instant::now();
    let bin_dir = built_binaries();
    let (seeker_bin, worker_bin) = (bin_dir.join("seeker"), bin_dir.join("worker"));
    let seeker = Seeker { bin: seeker_bin };
    let dir = scratch_dir("slurm-cluster");
    let cluster = Cluster::start(&dir);
    let phase = Instant::now();
    let expected = reference_survivors(&seeker, &dir);
    eprintln!(
        "local reference run: {} survivors in {:.1} s",
        expected.len(),
        phase.elapsed().as_secs_f64()
    );
    let bins = vec![
        ("SEEKER_BIN", seeker.bin.display().to_string()),
        ("WORKER_BIN", worker_bin.display().to_string()),
    ];
    let mut bench = Bench {
        cluster,
        seeker,
        bins,
        dir: dir.clone(),
        expected,
    };
    let parts: [Part; 3] = [
        ("seeker-cluster.sbatch on SQLite", cluster_script_on_sqlite),
        (
            "seeker-cluster.sbatch on PostgreSQL, drained and resumed",
            cluster_script_drained_and_resumed,
        ),
        (
            "workers-only.sbatch against a seeker outside Slurm",
            workers_only_script,
        ),
    ];
    for (name, part) in parts {
        let phase = Instant::now();
        part(&mut bench);
        eprintln!("{name}: passed in {:.1} s", phase.elapsed().as_secs_f64());
    }
    drop(bench);
    eprintln!(
        "slurm cluster test passed in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
