//! TLS from the command line, with real processes: `seeker start
//! --tls-cert --tls-key` on a two-candidate space, a `worker --tls-ca` that
//! finishes the run, `seeker status` and `seeker health` over TLS; a client
//! trusting another CA refused with a message naming the CA; under mutual
//! TLS (`--tls-client-ca`) a client without a certificate refused by name
//! and one with a certificate served; and the flags checked before a run
//! starts. The CA and every certificate are made here with rcgen.
//!
//! The `worker` binary is found beside `seeker` in the target folder, as
//! the worker's own end-to-end tests find `seeker`; a workspace test run
//! builds both.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod cli_common;

use cli_common::write_space;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
};

const SEEKER: &str = env!("CARGO_BIN_EXE_seeker");

fn worker_bin() -> PathBuf {
    let bin = Path::new(SEEKER).with_file_name(format!("worker{}", std::env::consts::EXE_SUFFIX));
    assert!(
        bin.exists(),
        "{} is missing: build it with cargo build -p worker",
        bin.display()
    );
    bin
}

/// A scratch folder for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("tls-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The PEM files of a test's public-key infrastructure.
struct Pki {
    ca: PathBuf,
    server_cert: PathBuf,
    server_key: PathBuf,
    client_cert: PathBuf,
    client_key: PathBuf,
    /// A CA that signed nothing here.
    other_ca: PathBuf,
    /// A client certificate signed by the other CA.
    stranger_cert: PathBuf,
    stranger_key: PathBuf,
}

fn ca(name: &str) -> (CertificateParams, KeyPair, String) {
    let key = KeyPair::generate().unwrap();
    let mut params = CertificateParams::new(Vec::<String>::new()).unwrap();
    params.distinguished_name.push(DnType::CommonName, name);
    params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    let pem = params.self_signed(&key).unwrap().pem();
    (params, key, pem)
}

fn leaf(
    names: &[&str],
    usage: ExtendedKeyUsagePurpose,
    issuer: &Issuer<'_, &KeyPair>,
) -> (String, String) {
    let key = KeyPair::generate().unwrap();
    let mut params =
        CertificateParams::new(names.iter().map(|n| n.to_string()).collect::<Vec<_>>()).unwrap();
    params.extended_key_usages = vec![usage];
    let cert = params.signed_by(&key, issuer).unwrap();
    (cert.pem(), key.serialize_pem())
}

fn make_pki(dir: &Path) -> Pki {
    let write = |name: &str, text: &str| {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        path
    };
    let (ca_params, ca_key, ca_pem) = ca("seeker test ca");
    let issuer = Issuer::from_params(&ca_params, &ca_key);
    let (server_cert, server_key) =
        leaf(&["localhost"], ExtendedKeyUsagePurpose::ServerAuth, &issuer);
    let (client_cert, client_key) =
        leaf(&["worker-1"], ExtendedKeyUsagePurpose::ClientAuth, &issuer);
    let (other_params, other_key, other_pem) = ca("some other ca");
    let other_issuer = Issuer::from_params(&other_params, &other_key);
    let (stranger_cert, stranger_key) = leaf(
        &["stranger"],
        ExtendedKeyUsagePurpose::ClientAuth,
        &other_issuer,
    );
    Pki {
        ca: write("ca.pem", &ca_pem),
        server_cert: write("server.pem", &server_cert),
        server_key: write("server.key", &server_key),
        client_cert: write("client.pem", &client_cert),
        client_key: write("client.key", &client_key),
        other_ca: write("other-ca.pem", &other_pem),
        stranger_cert: write("stranger.pem", &stranger_cert),
        stranger_key: write("stranger.key", &stranger_key),
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A child process killed if the test ends before it does.
struct Running(Child);

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Running {
    /// Waits at most `limit` for the process to end, and returns its output.
    fn finish(mut self, limit: Duration) -> Output {
        let deadline = Instant::now() + limit;
        while self.0.try_wait().unwrap().is_none() {
            assert!(
                Instant::now() < deadline,
                "process {} still running after {limit:?}",
                self.0.id()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        let child = std::mem::replace(
            &mut self.0,
            // A placeholder that has already ended, for Drop.
            Command::new("true").spawn().unwrap(),
        );
        child.wait_with_output().unwrap()
    }
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `seeker start` on `space` with TLS, serving remote workers only.
fn start_tls(space: &Path, port: u16, pki: &Pki, client_ca: bool) -> Running {
    let mut cmd = Command::new(SEEKER);
    cmd.args(["start", "--space", path(space), "--quiet"])
        .args(["--listen", &format!("127.0.0.1:{port}")])
        .args(["--http", "127.0.0.1:0"])
        .args(["--tls-cert", path(&pki.server_cert)])
        .args(["--tls-key", path(&pki.server_key)]);
    if client_ca {
        cmd.args(["--tls-client-ca", path(&pki.ca)]);
    }
    Running(
        cmd.env_remove("RUST_LOG")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    )
}

fn seeker(args: &[&str]) -> Output {
    Command::new(SEEKER)
        .args(args)
        .env_remove("SEEKER_TOKEN")
        .output()
        .unwrap()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Polls `seeker health` with `tls_args` until it answers SERVING.
fn wait_healthy(port: u16, tls_args: &[&str]) {
    let addr = format!("localhost:{port}");
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let mut args = vec!["health", "--addr", &addr, "--timeout", "2"];
        args.extend_from_slice(tls_args);
        let out = seeker(&args);
        if out.status.success() {
            assert_eq!(String::from_utf8_lossy(&out.stdout), "serving\n");
            return;
        }
        assert!(
            Instant::now() < deadline,
            "the seeker never became healthy: {}",
            stderr(&out)
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn worker(port: u16, tls_args: &[&str]) -> Running {
    Running(
        Command::new(worker_bin())
            .args(["--seeker", &format!("https://localhost:{port}")])
            .args(["--threads", "1"])
            .args(tls_args)
            .env_remove("SEEKER_TOKEN")
            .env("RUST_BACKTRACE", "0")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    )
}

/// A refusal is an error message, never a panic.
fn assert_clear_refusal(out: &Output, expected: &[&str]) {
    assert!(!out.status.success(), "{}", stderr(out));
    let text = stderr(out);
    assert!(!text.contains("panicked"), "{text}");
    for e in expected {
        assert!(text.contains(e), "no `{e}` in: {text}");
    }
}

#[test]
fn a_tls_run_is_served_to_a_worker_that_trusts_the_ca_and_refused_to_another_ca() {
    let dir = scratch("run");
    let space = write_space(&dir);
    let pki = make_pki(&dir);
    let port = free_port();
    let url = format!("https://localhost:{port}");
    let seeker_process = start_tls(&space, port, &pki, false);
    let ca = ["--tls-ca", path(&pki.ca)];
    wait_healthy(port, &ca);

    // Status over TLS, while the run waits for its first worker (the
    // seeker runs no local workers beside TLS).
    let out = seeker(&["status", "--seeker", &url, "--tls-ca", path(&pki.ca)]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("run: running"), "{text}");
    assert!(text.contains("0 / 2 settled"), "{text}");

    // Another CA: refused, naming the CA flag, by every client.
    let other = path(&pki.other_ca);
    let out = seeker(&["status", "--seeker", &url, "--tls-ca", other]);
    assert_clear_refusal(
        &out,
        &["tls with the seeker at", "--tls-ca", "UnknownIssuer"],
    );
    let out = seeker(&["survivors", "--seeker", &url, "--tls-ca", other]);
    assert_clear_refusal(&out, &["tls with the seeker at", "--tls-ca"]);
    let addr = format!("localhost:{port}");
    let out = seeker(&["health", "--addr", &addr, "--tls-ca", other]);
    assert_eq!(out.status.code(), Some(5), "{}", stderr(&out));
    assert_clear_refusal(&out, &["--tls-ca"]);
    // Plaintext to the TLS port: no answer, and told to dial https://.
    // (What the client reads first, a TLS record or a closed connection,
    // varies from run to run; both say so.)
    let out = seeker(&["health", "--addr", &addr]);
    assert_eq!(out.status.code(), Some(5), "{}", stderr(&out));
    assert_clear_refusal(&out, &["the seeker at http://localhost:", "dial https://"]);
    let plain = format!("http://localhost:{port}");
    let out = seeker(&["status", "--seeker", &plain]);
    assert_clear_refusal(&out, &["the seeker at http://localhost:", "dial https://"]);
    // https without a CA, or a CA for plaintext: refused before dialling.
    let out = seeker(&["status", "--seeker", &url]);
    assert_clear_refusal(&out, &["--tls-ca FILE"]);
    let out = seeker(&["status", "--seeker", &plain, "--tls-ca", path(&pki.ca)]);
    assert_clear_refusal(&out, &["is for an https:// seeker"]);
    // A worker trusting another CA stops at once, not after its outage
    // allowance, and says why.
    let out = worker(port, &["--tls-ca", other]).finish(Duration::from_secs(60));
    assert_clear_refusal(&out, &["tls with the seeker at", "--tls-ca"]);

    // The worker that trusts the CA finishes the run.
    let out = worker(port, &ca).finish(Duration::from_secs(120));
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("accepted 2"),
        "the worker did both jobs: {}",
        stderr(&out)
    );
    let out = seeker_process.finish(Duration::from_secs(60));
    assert!(out.status.success(), "{}", stderr(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("2 candidates: 2 done"), "{stdout}");
}

#[test]
fn mutual_tls_refuses_a_client_without_a_certificate_by_name() {
    let dir = scratch("mtls");
    let space = write_space(&dir);
    let pki = make_pki(&dir);
    let port = free_port();
    let url = format!("https://localhost:{port}");
    let addr = format!("localhost:{port}");
    let seeker_process = start_tls(&space, port, &pki, true);
    let with_cert = [
        "--tls-ca",
        path(&pki.ca),
        "--tls-cert",
        path(&pki.client_cert),
        "--tls-key",
        path(&pki.client_key),
    ];
    wait_healthy(port, &with_cert);

    // No certificate: every client is told to give one.
    let ca = ["--tls-ca", path(&pki.ca)];
    let out = seeker(&["health", "--addr", &addr, "--tls-ca", path(&pki.ca)]);
    assert_eq!(out.status.code(), Some(5), "{}", stderr(&out));
    assert_clear_refusal(&out, &["client certificate", "--tls-cert and --tls-key"]);
    let out = seeker(&["status", "--seeker", &url, "--tls-ca", path(&pki.ca)]);
    assert_clear_refusal(&out, &["client certificate", "--tls-cert and --tls-key"]);
    let out = worker(port, &ca).finish(Duration::from_secs(60));
    assert_clear_refusal(&out, &["client certificate", "--tls-cert and --tls-key"]);
    // A certificate from another CA: refused at the handshake, which the
    // client may learn only as a connection closed at once.
    let out = seeker(&[
        "status",
        "--seeker",
        &url,
        "--tls-ca",
        path(&pki.ca),
        "--tls-cert",
        path(&pki.stranger_cert),
        "--tls-key",
        path(&pki.stranger_key),
    ]);
    assert_clear_refusal(&out, &["tls with the seeker at", "--tls-cert"]);

    // With the certificate: status answers and a worker finishes the run.
    let mut args = vec!["status", "--seeker", &url, "--json"];
    args.extend_from_slice(&with_cert);
    let out = seeker(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let status: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(status["pending"], 2, "{status}");
    let out = worker(port, &with_cert).finish(Duration::from_secs(120));
    assert!(out.status.success(), "{}", stderr(&out));
    let out = seeker_process.finish(Duration::from_secs(60));
    assert!(out.status.success(), "{}", stderr(&out));
}

#[test]
fn tls_flags_are_checked_before_a_run_starts() {
    let dir = scratch("flags");
    let space = write_space(&dir);
    let pki = make_pki(&dir);
    let start = |extra: &[&str]| {
        let mut args = vec![
            "start",
            "--space",
            path(&space),
            "--listen",
            "127.0.0.1:0",
            "--http",
            "127.0.0.1:0",
            "--quiet",
        ];
        args.extend_from_slice(extra);
        seeker(&args)
    };
    // A certificate without its key is a usage error.
    let out = start(&["--tls-cert", path(&pki.server_cert)]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("--tls-key"), "{}", stderr(&out));
    // A file that is not PEM is named.
    let out = start(&[
        "--tls-cert",
        path(&space),
        "--tls-key",
        path(&pki.server_key),
    ]);
    assert_clear_refusal(&out, &["the TLS certificate", "is not a PEM file"]);
    // A key that does not belong to the certificate: refused by rustls.
    let out = start(&[
        "--tls-cert",
        path(&pki.server_cert),
        "--tls-key",
        path(&pki.client_key),
    ]);
    assert_clear_refusal(&out, &["cannot set up TLS"]);
    // Local workers cannot dial a TLS listener.
    let out = start(&[
        "--tls-cert",
        path(&pki.server_cert),
        "--tls-key",
        path(&pki.server_key),
        "--local-workers",
        "2",
    ]);
    assert_clear_refusal(&out, &["--local-workers 0"]);
    assert!(
        !dir.join("space.db").exists(),
        "a refused start must not create the job table"
    );

    // `health` with nothing listening: unreachable, status 5; a bad
    // timeout: a usage error, status 2.
    let addr = format!("127.0.0.1:{}", free_port());
    let out = seeker(&["health", "--addr", &addr, "--timeout", "2"]);
    assert_eq!(out.status.code(), Some(5), "{}", stderr(&out));
    assert_clear_refusal(&out, &["cannot reach the seeker at http://127.0.0.1:"]);
    let out = seeker(&["health", "--addr", &addr, "--timeout", "0"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert_clear_refusal(
        &out,
        &["--timeout", "must be more than 0 and at most 3600 seconds"],
    );
}
