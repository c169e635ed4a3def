//! `docker-compose.yml` run for real: a Docker engine (started here when none
//! answers, with a data root of its own and `--iptables=false`), images made
//! without a registry by `deploy/local-images.sh` (a debootstrapped Debian
//! base, the `seeker` and `worker` binaries this test run was built with,
//! Debian's PostgreSQL), and the compose file users run, with
//! `deploy/compose-local.yml` naming those images and
//! `deploy/compose-space.yml` mounting a finer FMTV space. Three workers
//! evaluate it on PostgreSQL; mid-run one worker container is killed and the
//! seeker container restarted. The run must end by itself with every job
//! recorded exactly once and the survivors (ids and criteria values) of an
//! in-process evaluation, and `seeker status`, the viewer and `/metrics`
//! must answer on the host's loopback ports while it goes on.
//!
//! It needs root (dockerd, debootstrap), so it is `#[ignore]`d in a plain
//! `cargo test` and run by CI, as root, with `cargo test -- --ignored`.
//! There, under `CI=true`, it fails if it cannot run; elsewhere it says why
//! it did not run.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use seeker_deploy_tests::{built_binaries, on_path, repo_root, scratch_dir};
use seeker_model::evaluate::Evaluator;
use seeker_model::space::{Sense, Space};

/// Where the images and the engine's data stay between runs on a machine:
/// outside the clone, so that CI's fresh clones reuse them.
const CACHE: &str = "/var/cache/seeker-ci";

/// The engine this test starts: its own sockets and state, so it cannot
/// collide with a system engine.
const OWN_RUN_DIR: &str = "/run/seeker-ci-docker";

/// The compose project: fixed, so that a run killed before its teardown is
/// cleaned up by the next one.
const PROJECT: &str = "seekercomposetest";

/// The job table's URL inside the cluster, as docker-compose.yml gives it to
/// the seeker.
const CLUSTER_DB: &str = "postgres://seeker@postgres:5432/seeker";

/// The compose file's host ports (loopback only).
const GRPC: &str = "127.0.0.1:50051";
const HTTP: &str = "127.0.0.1:8080";

/// The FMTV study's axle-ratio axis, and the finer one this test runs: 17
/// ratios instead of 5 make 1,377 candidates, enough for the run to outlast
/// a killed worker and a restarted seeker (the 405 of the shipped space take
/// 15 s on three workers).
const AXLE_SHIPPED: &str = "axle_ratio = { start = 9.0, stop = 10.6, step = 0.4 }";
const AXLE_FINER: &str = "axle_ratio = { start = 9.0, stop = 10.65, step = 0.1 }";
const JOBS: u64 = 1377;

/// A program on PATH or in the system folders (dockerd and debootstrap are
/// in /usr/sbin, which not every root environment searches).
fn system_tool(program: &str) -> Option<PathBuf> {
    on_path(program).or_else(|| {
        ["/usr/sbin", "/sbin", "/usr/bin"]
            .iter()
            .map(|dir| Path::new(dir).join(program))
            .find(|p| p.is_file())
    })
}

fn running_as_root() -> bool {
    // The effective uid is the second field of the `Uid:` line.
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("Uid:"))
                .and_then(|l| l.split_whitespace().nth(2).map(|u| u == "0"))
        })
        .unwrap_or(false)
}

/// Why the test cannot run here: a failure under CI, which promises to run
/// it, and a visible skip elsewhere.
fn cannot_run(reason: &str) {
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("the compose cluster test cannot run: {reason}");
    }
    eprintln!("compose_cluster: NOT RUN: {reason} (under CI=true this fails)");
}

/// A command's output, or the test's failure with its standard error.
fn checked(what: &str, cmd: &mut Command) -> Output {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {what}: {e}"));
    assert!(
        out.status.success(),
        "{what} failed ({}): {}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout).trim(),
        String::from_utf8_lossy(&out.stderr).trim()
    );
    out
}

fn stdout_of(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).trim().to_owned()
}

/// Polls `ok` every 300 ms until it holds, failing after `limit`.
fn wait_for<T>(what: &str, limit: Duration, mut ok: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(v) = ok() {
            return v;
        }
        assert!(
            Instant::now() < deadline,
            "{what} did not happen within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(300));
    }
}

/// The Docker client: the one of the engine's package (/usr/bin/docker),
/// whose `docker build` uses BuildKit; a newer client elsewhere on PATH
/// without the buildx plugin falls back to the legacy builder, which builds
/// every stage before the target, the Rust one included.
fn docker_client() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("SEEKER_DOCKER") {
        return Some(PathBuf::from(p));
    }
    let packaged = PathBuf::from("/usr/bin/docker");
    if packaged.is_file() {
        return Some(packaged);
    }
    on_path("docker")
}

/// dockerd with this test's own data root, sockets and state.
fn spawn_dockerd(dockerd: &Path, data_root: &str, host: &str, driver: &str) -> Child {
    let log = std::fs::File::create(format!("{OWN_RUN_DIR}/dockerd.log")).unwrap();
    Command::new(dockerd)
        .args(["--data-root", data_root])
        .args(["--exec-root", &format!("{OWN_RUN_DIR}/exec")])
        .args(["--pidfile", &format!("{OWN_RUN_DIR}/dockerd.pid")])
        .args(["-H", host])
        .arg(format!("--storage-driver={driver}"))
        // Containers reach each other over the compose networks' bridges
        // without NAT, and the published ports go through docker-proxy:
        // nothing here needs the host's firewall touched.
        .arg("--iptables=false")
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {}: {e}", dockerd.display()))
}

/// A Docker engine to run the cluster on: one that already answers, or
/// dockerd started here and stopped when this is dropped.
struct Engine {
    docker: PathBuf,
    host: String,
    started: Option<Child>,
}

impl Engine {
    fn answers(docker: &Path, host: &str) -> bool {
        Command::new(docker)
            .args(["info", "--format", "{{.ServerVersion}}"])
            .env("DOCKER_HOST", host)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    }

    fn get(docker: PathBuf, dockerd: &Path) -> Engine {
        let own = format!("unix://{OWN_RUN_DIR}/docker.sock");
        // An engine given to the test, this test's own left by a run that
        // was killed, or the system's.
        let candidates = [
            std::env::var("DOCKER_HOST").ok(),
            Some(own.clone()),
            Some("unix:///var/run/docker.sock".to_owned()),
        ];
        for host in candidates.into_iter().flatten() {
            if Engine::answers(&docker, &host) {
                eprintln!("compose_cluster: using the Docker engine at {host}");
                return Engine {
                    docker,
                    host,
                    started: None,
                };
            }
        }
        std::fs::create_dir_all(OWN_RUN_DIR).unwrap();
        let data_root = format!("{CACHE}/docker");
        std::fs::create_dir_all(&data_root).unwrap();
        // overlay2 where the kernel allows it, vfs (slow, but it works on
        // any filesystem) where it does not.
        for driver in ["overlay2", "vfs"] {
            let mut child = spawn_dockerd(dockerd, &data_root, &own, driver);
            let deadline = Instant::now() + Duration::from_secs(60);
            while Instant::now() < deadline && child.try_wait().unwrap().is_none() {
                if Engine::answers(&docker, &own) {
                    eprintln!("compose_cluster: started dockerd ({driver}, data root {data_root})");
                    return Engine {
                        docker,
                        host: own,
                        started: Some(child),
                    };
                }
                std::thread::sleep(Duration::from_millis(200));
            }
            let _ = child.kill();
            let _ = child.wait();
        }
        panic!("dockerd did not answer with overlay2 or vfs; see {OWN_RUN_DIR}/dockerd.log");
    }

    fn docker(&self) -> Command {
        let mut cmd = Command::new(&self.docker);
        cmd.env("DOCKER_HOST", &self.host);
        cmd
    }
}

impl Drop for Engine {
    fn drop(&mut self) {
        if self.started.is_none() {
            return;
        }
        // The engine started here runs nothing but this test's cluster:
        // whatever a failed teardown left is removed, so that the next start
        // does not wait out the workers' stop grace period to restore it.
        if let Ok(out) = self.docker().args(["ps", "-aq"]).output() {
            let ids = stdout_of(&out);
            if !ids.is_empty() {
                let _ = self
                    .docker()
                    .args(["rm", "-f", "-v"])
                    .args(ids.lines())
                    .stdout(Stdio::null())
                    .stderr(Stdio::null())
                    .status();
            }
        }
        let Some(child) = self.started.as_mut() else {
            return;
        };
        // SIGTERM: dockerd stops its containers and its containerd, then
        // exits.
        let _ = Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status();
        let deadline = Instant::now() + Duration::from_secs(60);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = child.try_wait() {
                eprintln!("compose_cluster: stopped the dockerd it started");
                return;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        let _ = child.kill();
        let _ = child.wait();
    }
}

/// The compose command: the v2 plugin when the client has it, else the
/// standalone docker-compose (Debian 12's is 1.29); both read the same files.
fn compose_program(engine: &Engine) -> Option<Vec<String>> {
    let plugin = engine
        .docker()
        .args(["compose", "version"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if plugin {
        return Some(vec![
            engine.docker.display().to_string(),
            "compose".to_owned(),
        ]);
    }
    on_path("docker-compose").map(|p| vec![p.display().to_string()])
}

/// The cluster: `compose down -v` when dropped, with the services' last log
/// lines first when the test is failing.
struct Cluster<'a> {
    engine: &'a Engine,
    program: Vec<String>,
    /// deploy/local-images.sh's image names, which every compose command
    /// needs to read deploy/compose-local.yml.
    images_env: PathBuf,
    env: Vec<(String, String)>,
}

impl Cluster<'_> {
    fn compose(&self) -> Command {
        let mut cmd = Command::new(&self.program[0]);
        cmd.args(&self.program[1..])
            .current_dir(repo_root())
            .env("DOCKER_HOST", &self.engine.host)
            .envs(self.env.iter().map(|(k, v)| (k, v)))
            .args(["-p", PROJECT])
            .arg("--env-file")
            .arg(&self.images_env)
            .args(["-f", "docker-compose.yml"])
            .args(["-f", "deploy/compose-local.yml"])
            .args(["-f", "deploy/compose-space.yml"]);
        cmd
    }

    fn container_ids(&self, service: &str) -> Vec<String> {
        let out = checked(
            &format!("compose ps -q {service}"),
            self.compose().args(["ps", "-q", service]),
        );
        stdout_of(&out).lines().map(str::to_owned).collect()
    }

    /// `STATUS EXITCODE` of a container, e.g. `running 0`, `exited 137`.
    fn state(&self, id: &str) -> String {
        let out = checked(
            "docker inspect",
            self.engine.docker().args([
                "inspect",
                "-f",
                "{{.State.Status}} {{.State.ExitCode}}",
                id,
            ]),
        );
        stdout_of(&out)
    }

    /// A one-off seeker container on the cluster's networks running
    /// `seeker ARGS`, its standard output.
    fn seeker_run(&self, args: &[&str]) -> String {
        let out = checked(
            &format!("compose run seeker {}", args.join(" ")),
            self.compose()
                .args(["run", "--rm", "--no-deps", "-T", "seeker", "seeker"])
                .args(args),
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    fn down(&self) {
        let _ = self
            .compose()
            .args(["down", "-v", "--remove-orphans", "-t", "10"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status();
    }
}

impl Drop for Cluster<'_> {
    fn drop(&mut self) {
        if std::thread::panicking()
            && let Ok(out) = self
                .compose()
                .args(["logs", "--no-color", "--tail=30"])
                .output()
        {
            eprintln!(
                "compose_cluster: the services' last lines:\n{}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        self.down();
    }
}

/// The run's progress as `seeker status --json` sees it from the host, or
/// `None` while the seeker does not answer.
fn status(seeker: &Path, token: &Path) -> Option<serde_json::Value> {
    let out = Command::new(seeker)
        .args(["status", "--seeker", &format!("http://{GRPC}"), "--json"])
        .arg("--token-file")
        .arg(token)
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    serde_json::from_slice(&out.stdout).ok()
}

/// Jobs settled (done, rejected or failed) in a status.
fn settled(s: &serde_json::Value) -> u64 {
    ["done", "rejected", "failed"]
        .iter()
        .map(|k| s[k].as_u64().unwrap_or(0))
        .sum()
}

/// The status line and the body of GET `path` from the viewer's port, with
/// the token as a bearer when one is given.
fn http_get(path: &str, token: Option<&str>) -> Option<(String, String)> {
    let mut s = TcpStream::connect(HTTP).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(10))).ok()?;
    let auth = token
        .map(|t| format!("Authorization: Bearer {t}\r\n"))
        .unwrap_or_default();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {HTTP}\r\n{auth}Connection: close\r\n\r\n"
    )
    .ok()?;
    let mut text = String::new();
    // The page and the metrics are small; the bound keeps a runaway answer
    // from filling memory.
    s.take(16 << 20).read_to_string(&mut text).ok()?;
    let (head, body) = text.split_once("\r\n\r\n")?;
    Some((head.lines().next()?.to_owned(), body.to_owned()))
}

/// The FMTV study with the finer axle-ratio axis, in a folder of its own
/// with every file it names, readable by the image's uid.
fn write_finer_fmtv(dir: &Path) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    std::fs::create_dir_all(dir).unwrap();
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o755)).unwrap();
    for entry in std::fs::read_dir(repo_root().join("examples")).unwrap() {
        let entry = entry.unwrap();
        let to = dir.join(entry.file_name());
        std::fs::copy(entry.path(), &to).unwrap();
        std::fs::set_permissions(&to, std::fs::Permissions::from_mode(0o644)).unwrap();
    }
    let shipped = std::fs::read_to_string(dir.join("fmtv-space.toml")).unwrap();
    assert!(
        shipped.contains(AXLE_SHIPPED),
        "examples/fmtv-space.toml no longer has `{AXLE_SHIPPED}`"
    );
    let path = dir.join("fmtv-space-finer.toml");
    std::fs::write(&path, shipped.replace(AXLE_SHIPPED, AXLE_FINER)).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
    path
}

/// Every candidate evaluated in this process (on two threads), the
/// constraints applied, then an O(n^2) dominance check: the survivors by
/// job id, with their criteria values (each as the run records it).
fn expected_survivors(space_path: &Path) -> BTreeMap<u64, Vec<(String, f64)>> {
    let space = Space::load(space_path).unwrap();
    let threads = 2;
    let evaluated: Vec<(u64, BTreeMap<String, f64>)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let space = &space;
                scope.spawn(move || {
                    let eval = Evaluator::new(space).unwrap();
                    space
                        .candidates()
                        .filter(|c| c.index % threads == t)
                        .map(|c| {
                            let m = eval.evaluate(&c.design).unwrap();
                            (c.index, m.into_iter().collect::<BTreeMap<String, f64>>())
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    let feasible: Vec<(u64, &BTreeMap<String, f64>, Vec<f64>)> = evaluated
        .iter()
        .filter(|(_, m)| space.constraints.iter().all(|k| k.holds(m[&k.metric])))
        .map(|(i, m)| {
            let obj = space
                .criteria
                .iter()
                .map(|cr| match cr.sense {
                    Sense::Minimize => m[&cr.metric],
                    Sense::Maximize => -m[&cr.metric],
                })
                .collect();
            (*i, m, obj)
        })
        .collect();
    let dominates = |a: &[f64], b: &[f64]| {
        a.iter().zip(b).all(|(x, y)| x <= y) && a.iter().zip(b).any(|(x, y)| x < y)
    };
    feasible
        .iter()
        .filter(|(_, _, b)| !feasible.iter().any(|(_, _, a)| dominates(a, b)))
        .map(|(i, m, _)| {
            let values = space
                .criteria
                .iter()
                .map(|cr| (cr.metric.clone(), m[&cr.metric]))
                .collect();
            (*i, values)
        })
        .collect()
}

/// The rows of a CSV the seeker printed (no quoted commas occur in its
/// numbers and names), each as a column-to-text map.
fn csv_rows(text: &str) -> Vec<BTreeMap<String, String>> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    lines
        .filter(|l| !l.is_empty())
        .map(|l| {
            header
                .iter()
                .zip(l.split(','))
                .map(|(h, v)| ((*h).to_owned(), v.to_owned()))
                .collect()
        })
        .collect()
}

fn job_id(row: &BTreeMap<String, String>) -> u64 {
    row["job_id"]
        .parse()
        .unwrap_or_else(|_| panic!("job_id {:?} is not a number", row["job_id"]))
}

/// The test's duration, piece by piece, printed as it goes and at the end.
struct Laps {
    started: Instant,
    lap: Instant,
    pieces: Vec<(&'static str, Duration)>,
}

impl Laps {
    fn new() -> Laps {
        Laps {
            started: Instant::now(),
            lap: Instant::now(),
            pieces: vec![],
        }
    }

    fn done(&mut self, piece: &'static str) {
        let took = self.lap.elapsed();
        eprintln!("compose_cluster: {piece}: {:.1} s", took.as_secs_f64());
        self.pieces.push((piece, took));
        self.lap = Instant::now();
    }

    fn summary(&self) -> String {
        let mut text = String::new();
        for (piece, took) in &self.pieces {
            text.push_str(&format!("  {:>7.1} s  {piece}\n", took.as_secs_f64()));
        }
        text.push_str(&format!(
            "  {:>7.1} s  in all\n",
            self.started.elapsed().as_secs_f64()
        ));
        text
    }
}

fn port_is_free(addr: &str) -> bool {
    std::net::TcpListener::bind(addr).is_ok()
}

#[test]
#[ignore = "needs root: starts dockerd, debootstraps a base image and runs the compose cluster; CI runs it with --ignored"]
fn compose_cluster_survives_a_killed_worker_and_a_restarted_seeker() {
    let mut laps = Laps::new();
    if !running_as_root() {
        return cannot_run("it is not running as root (dockerd and debootstrap need it)");
    }
    let Some(dockerd) = system_tool("dockerd") else {
        return cannot_run("dockerd is missing (apt-get install -y docker.io)");
    };
    if system_tool("debootstrap").is_none() {
        return cannot_run("debootstrap is missing (apt-get install -y debootstrap)");
    }
    let Some(docker) = docker_client() else {
        return cannot_run("the docker client is missing (apt-get install -y docker.io)");
    };
    for addr in [GRPC, HTTP] {
        assert!(
            port_is_free(addr),
            "{addr} is taken; docker-compose.yml publishes the seeker there"
        );
    }

    let bin_dir = built_binaries();
    laps.done("seeker and worker binaries");

    let engine = Engine::get(docker, &dockerd);
    let Some(program) = compose_program(&engine) else {
        return cannot_run("neither `docker compose` nor docker-compose is there");
    };
    laps.done("docker engine");

    let dir = scratch_dir("compose-cluster");
    let images_env = dir.join("local-images.env");
    checked(
        "deploy/local-images.sh",
        Command::new(repo_root().join("deploy/local-images.sh"))
            .arg(&bin_dir)
            .arg(&images_env)
            .env("DOCKER", &engine.docker)
            .env("DOCKER_HOST", &engine.host)
            .env("SEEKER_LOCAL_CACHE", CACHE)
            .stdout(Stdio::inherit())
            .stderr(Stdio::inherit()),
    );
    laps.done("images (deploy/local-images.sh)");

    let space_dir = dir.join("space");
    let space = write_finer_fmtv(&space_dir);
    let space_size = Space::load(&space).unwrap().candidates().count() as u64;
    assert_eq!(space_size, JOBS, "the finer FMTV space's candidates");
    let token = dir.join("secret").join("seeker-token");
    checked(
        "deploy/make-token.sh",
        Command::new(repo_root().join("deploy/make-token.sh")).arg(&token),
    );
    let seeker = bin_dir.join("seeker");

    let cluster = Cluster {
        engine: &engine,
        program,
        images_env,
        env: vec![
            ("SEEKER_TOKEN_FILE".into(), token.display().to_string()),
            ("SEEKER_SPACE_DIR".into(), space_dir.display().to_string()),
            (
                "SEEKER_SPACE".into(),
                "/opt/seeker/spaces/fmtv-space-finer.toml".into(),
            ),
        ],
    };
    // Whatever a killed earlier run left.
    cluster.down();
    checked(
        "compose up",
        cluster
            .compose()
            .args(["up", "-d", "--no-build", "--scale", "worker=3"]),
    );
    laps.done("compose up (healthy database and seeker)");

    let status_now = || status(&seeker, &token);
    let first = wait_for(
        "three workers registered and a tenth of the jobs settled",
        Duration::from_secs(180),
        || {
            status_now().filter(|s| {
                s["workers"].as_array().is_some_and(|w| w.len() >= 3) && settled(s) >= JOBS / 10
            })
        },
    );
    eprintln!("compose_cluster: seeker status from the host: {first}");
    laps.done("first tenth of the run");

    // The viewer and the metrics, through the published loopback port: the
    // token is asked for, and with it both answer.
    let secret = std::fs::read_to_string(&token).unwrap();
    let (line, _) = http_get("/", None).expect("the viewer answers on the host");
    assert!(
        line.contains(" 401 "),
        "GET / without the token answered {line}"
    );
    let (line, page) = http_get("/", Some(secret.trim())).expect("the viewer answers");
    assert!(line.contains(" 200 "), "GET / answered {line}");
    assert!(page.contains("<html"), "GET / is the viewer's page: {page}");
    let (line, metrics) =
        http_get("/metrics", Some(secret.trim())).expect("/metrics answers on the host");
    assert!(line.contains(" 200 "), "GET /metrics answered {line}");
    assert!(
        metrics.lines().any(|l| l.starts_with("seeker_")),
        "/metrics has the seeker's metrics: {metrics}"
    );

    let workers = cluster.container_ids("worker");
    assert_eq!(workers.len(), 3, "three worker containers: {workers:?}");
    let killed = workers[0].clone();
    checked(
        "docker kill (a worker)",
        engine.docker().args(["kill", &killed]),
    );
    let at_kill = settled(&first);
    let before_restart = wait_for(
        "the two other workers going on",
        Duration::from_secs(180),
        || status_now().filter(|s| settled(s) >= at_kill + JOBS / 10),
    );
    let at_restart = settled(&before_restart);
    assert!(
        at_restart < JOBS * 8 / 10,
        "{at_restart} of {JOBS} jobs were settled before the seeker's restart; the run is too short to restart it mid-run"
    );
    let seeker_id = cluster
        .container_ids("seeker")
        .into_iter()
        .next()
        .expect("a seeker container");
    checked(
        "docker restart (the seeker)",
        engine.docker().args(["restart", "-t", "10", &seeker_id]),
    );
    laps.done("kill a worker, restart the seeker");

    // The restarted seeker resumes from the job table: nothing settled is
    // lost, and the run goes on.
    let resumed = wait_for(
        "the restarted seeker answering with the run going on",
        Duration::from_secs(120),
        || status_now().filter(|s| settled(s) > at_restart),
    );
    eprintln!("compose_cluster: after the restart: {resumed}");
    let state = wait_for(
        "the seeker finishing the run",
        Duration::from_secs(600),
        || {
            let state = cluster.state(&seeker_id);
            state.starts_with("exited").then_some(state)
        },
    );
    assert_eq!(state, "exited 0", "the seeker ended the run");
    laps.done("rest of the run");

    // A finished run ends the workers too, and they stay down.
    for id in &workers[1..] {
        let state = wait_for("a worker leaving", Duration::from_secs(60), || {
            let state = cluster.state(id);
            state.starts_with("exited").then_some(state)
        });
        assert_eq!(state, "exited 0", "worker {id} left when the run ended");
    }

    // The kill stuck: the run was finished by the other two.
    assert_eq!(
        cluster.state(&killed),
        "exited 137",
        "the killed worker stayed down"
    );

    // The job table itself, in the database's container.
    let postgres = cluster
        .container_ids("postgres")
        .into_iter()
        .next()
        .expect("a postgres container");
    let sql = |query: &str| {
        stdout_of(&checked(
            &format!("psql {query}"),
            engine.docker().args([
                "exec", &postgres, "psql", "-U", "seeker", "-d", "seeker", "-At", "-c", query,
            ]),
        ))
    };
    assert_eq!(
        sql("SELECT count(*), count(DISTINCT job_id) FROM results"),
        format!("{JOBS}|{JOBS}"),
        "one result a job in PostgreSQL"
    );
    assert_eq!(
        sql("SELECT count(*) FROM jobs WHERE state NOT IN ('done', 'rejected', 'failed')"),
        "0",
        "no job left unsettled"
    );

    let all = csv_rows(&cluster.seeker_run(&["export", "--all", "--db", CLUSTER_DB]));
    let mut ids: Vec<u64> = all.iter().map(job_id).collect();
    ids.sort_unstable();
    assert_eq!(
        ids,
        (0..JOBS).collect::<Vec<u64>>(),
        "every job recorded exactly once"
    );
    let survivors =
        csv_rows(&cluster.seeker_run(&["survivors", "--db", CLUSTER_DB, "--format", "csv"]));
    laps.done("read the run back");
    drop(cluster);
    laps.done("compose down -v");

    let expected = expected_survivors(&space);
    laps.done("in-process evaluation (2 threads)");
    let got: Vec<u64> = survivors.iter().map(job_id).collect();
    assert_eq!(
        got,
        expected.keys().copied().collect::<Vec<u64>>(),
        "the run's survivors are the in-process evaluation's"
    );
    for row in &survivors {
        for (metric, value) in &expected[&job_id(row)] {
            let text = row
                .get(metric)
                .unwrap_or_else(|| panic!("the survivors' CSV has no column {metric}"));
            let recorded: f64 = text
                .parse()
                .unwrap_or_else(|_| panic!("{metric} = {text:?} is not a number"));
            assert!(
                (recorded - value).abs() <= 1e-9 * value.abs().max(1.0),
                "job {}: {metric} recorded {recorded}, evaluated {value}",
                job_id(row)
            );
        }
    }

    drop(engine);
    laps.done("engine stop");
    // The scratch folder holds the run's token.
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!(
        "compose_cluster: {} survivors of {JOBS} jobs; the test's time:\n{}",
        expected.len(),
        laps.summary()
    );
}
