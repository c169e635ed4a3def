//! A Cancel call ends `seeker start`, a real process, with its own exit
//! status (6) and a message saying so, and a start of the cancelled run
//! again ends the same way rather than waiting for ever.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod cli_common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use cli_common::write_space;
use seeker_proto as proto;
use seeker_proto::control_service_client::ControlServiceClient;

const SEEKER: &str = env!("CARGO_BIN_EXE_seeker");

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `seeker start` of `space` with no workers, so that nothing settles by
/// itself, on `port`.
fn start(space: &Path, port: u16) -> Child {
    Command::new(SEEKER)
        .args(["start", "--space", space.to_str().unwrap(), "--quiet"])
        .args(["--listen", &format!("127.0.0.1:{port}")])
        .args(["--http", "127.0.0.1:0", "--local-workers", "0"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits for `child` to exit within `limit`, killing it otherwise.
fn wait_exit(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("seeker start still runs {limit:?} after the Cancel call");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn stderr_of(child: &mut Child) -> String {
    let mut text = String::new();
    if let Some(mut err) = child.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut err, &mut text);
    }
    text
}

#[test]
fn a_cancel_call_ends_seeker_start_with_status_6() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cancel-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let space = write_space(&dir);
    let port = free_port();
    let mut seeker = start(&space, port);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let url = format!("http://127.0.0.1:{port}");
    rt.block_on(async {
        let deadline = Instant::now() + Duration::from_secs(60);
        let mut client = loop {
            match ControlServiceClient::connect(url.clone()).await {
                Ok(c) => break c,
                Err(e) => {
                    assert!(Instant::now() < deadline, "the seeker never listened: {e}");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            }
        };
        client
            .cancel(proto::CancelRequest {})
            .await
            .expect("cancel");
    });
    // The runtime closes the client's connection as it goes; kept, the
    // seeker's graceful shutdown would wait for it.
    drop(rt);
    let cancelled_at = Instant::now();
    let status = wait_exit(&mut seeker, Duration::from_secs(30));
    let took = cancelled_at.elapsed();
    let stderr = stderr_of(&mut seeker);
    assert_eq!(status.code(), Some(6), "{stderr}");
    assert!(
        stderr.contains("the run was cancelled with 0 of 2 jobs settled"),
        "{stderr}"
    );
    eprintln!("seeker start exited {took:?} after the Cancel call");
    // A two-second grace for remote workers to hear it, and a poll.
    assert!(took < Duration::from_secs(10), "{took:?}");

    // The cancelled run stays cancelled: starting it again ends alike.
    let mut again = start(&space, free_port());
    let status = wait_exit(&mut again, Duration::from_secs(60));
    let stderr = stderr_of(&mut again);
    assert_eq!(status.code(), Some(6), "{stderr}");
}
