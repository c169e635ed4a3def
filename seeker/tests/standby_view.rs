//! A standby's viewer, and `seeker status` over an owner and a standby:
//! two `seeker start`s on one SQLite run in this process, the second with
//! `--standby --http`. While the first owns the run, the standby serves the
//! viewer from the database, its `/api/meta` and page marked as a
//! standby's and `/api/role` naming the owner, and a status given both
//! addresses (the standby's first) asks the owner and names it; when the
//! owner stops and releases the run, the standby takes it over and its
//! viewer, on the same port, answers as the owner's.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod cli_common;

use std::io::{Read as _, Write as _};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use seeker::run::{DEFAULT_MAX_CANDIDATES, Progress, StartConfig, start};

fn free_addr() -> SocketAddr {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
}

/// The body of `GET path` at `addr`, or `None` while nothing answers 200.
fn get(addr: SocketAddr, path: &str) -> Option<String> {
    let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(2)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    write!(s, "GET {path} HTTP/1.0\r\nHost: {addr}\r\n\r\n").ok()?;
    let mut text = String::new();
    s.read_to_string(&mut text).ok()?;
    let (head, body) = text.split_once("\r\n\r\n")?;
    head.starts_with("HTTP/1.0 200")
        .then(|| body.to_string())
        .or_else(|| head.starts_with("HTTP/1.1 200").then(|| body.to_string()))
}

/// Waits up to `limit` for `GET path` at `addr` to answer with a body
/// containing `needle`.
fn wait_for(addr: SocketAddr, path: &str, needle: &str, limit: Duration) -> String {
    let started = Instant::now();
    loop {
        if let Some(body) = get(addr, path)
            && body.contains(needle)
        {
            return body;
        }
        assert!(
            started.elapsed() < limit,
            "{path} at {addr} did not answer with `{needle}` within {limit:?}: {:?}",
            get(addr, path)
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn config(space: &std::path::Path, db: &str, http: SocketAddr, standby: bool) -> StartConfig {
    StartConfig {
        space: space.to_path_buf(),
        db: Some(db.to_string()),
        listen: free_addr(),
        http: Some(http),
        // No workers: the run stays unfinished while the test looks.
        local_workers: 0,
        token_file: None,
        tls: None,
        insecure_no_token: false,
        metrics_without_token: false,
        bench_eval: false,
        progress: Progress::Off,
        lease_ttl: Duration::from_secs(30),
        standby,
        owner_lease: Duration::from_secs(2),
        max_candidates: DEFAULT_MAX_CANDIDATES,
        spot_checks: seeker_coordinator::CheckPolicy::default(),
    }
}

#[test]
fn a_standby_serves_its_viewer_marked_and_hands_it_to_the_owner_at_takeover() {
    let dir = std::env::temp_dir().join(format!("seeker-sbview-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let space = cli_common::write_space(&dir);
    let db = format!("sqlite://{}", dir.join("run.db").display());
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");

    let owner_http = free_addr();
    let owner_cfg = config(&space, &db, owner_http, false);
    let owner_grpc = owner_cfg.listen;
    let (stop_owner, owner_stop) = tokio::sync::oneshot::channel::<()>();
    let owner = rt.spawn(async move {
        start(&owner_cfg, async {
            let _ = owner_stop.await;
        })
        .await
    });
    wait_for(
        owner_http,
        "/api/role",
        "\"role\":\"owner\"",
        Duration::from_secs(60),
    );

    let standby_http = free_addr();
    let standby_cfg = config(&space, &db, standby_http, true);
    let standby_grpc = standby_cfg.listen;
    let (stop_standby, standby_stop) = tokio::sync::oneshot::channel::<()>();
    let standby = rt.spawn(async move {
        start(&standby_cfg, async {
            let _ = standby_stop.await;
        })
        .await
    });
    // The standby's viewer, before any takeover: marked, naming the owner,
    // and reading the run from the database.
    let role = wait_for(
        standby_http,
        "/api/role",
        "\"role\":\"standby\"",
        Duration::from_secs(30),
    );
    assert!(role.contains(&owner_grpc.to_string()), "{role}");
    let meta = get(standby_http, "/api/meta").expect("meta from the standby");
    assert!(
        meta.contains("(standby, read-only from the database"),
        "{meta}"
    );
    assert!(meta.contains("axle_ratio"), "{meta}");
    let funnel = get(standby_http, "/api/funnel").expect("funnel from the standby");
    assert!(funnel.contains("\"total\":2"), "{funnel}");
    assert!(
        get(standby_http, "/").is_some(),
        "the standby serves the page"
    );
    assert!(!owner.is_finished() && !standby.is_finished());

    // `seeker status` given both seekers, the standby first, asks the
    // owner and says why it passed the standby over.
    let urls = [
        format!("http://{standby_grpc}"),
        format!("http://{owner_grpc}"),
    ];
    let tls = seeker_proto::transport::ClientTls::default();
    let found = rt
        .block_on(seeker::owner_status::status(&urls, None, &tls))
        .expect("the owner among the seekers");
    assert_eq!(found.asked, urls[1]);
    assert_eq!(found.passed_over.len(), 1);
    assert_eq!(found.passed_over[0].0, urls[0]);
    assert_eq!(found.passed_over[0].1, "a standby (health NOT_SERVING)");
    assert_eq!(found.status.counts.expect("counts").pending, 2);
    assert_eq!(
        seeker::owner_status::asked_line(&found),
        format!(
            "asked {} (the run's owner); passed over {}: a standby (health NOT_SERVING)\n",
            urls[1], urls[0]
        )
    );
    // With only the standby and an address nothing serves, no owner is
    // found, and the error says what each answered.
    let nobody = format!("http://{}", free_addr());
    let err = rt
        .block_on(seeker::owner_status::status(
            &[urls[0].clone(), nobody.clone()],
            None,
            &tls,
        ))
        .expect_err("no owner among a standby and nothing");
    let text = err.to_string();
    assert!(
        text.starts_with("none of the 2 seekers given owns the run: "),
        "{text}"
    );
    assert!(text.contains("a standby (health NOT_SERVING)"), "{text}");
    assert!(
        text.contains(&format!("cannot reach the seeker at {nobody}")),
        "{text}"
    );

    // The owner stops and releases the run: the standby takes it over and
    // its viewer, on the same port, is the owner's.
    let _ = stop_owner.send(());
    let summary = rt.block_on(owner).expect("owner task").expect("owner run");
    assert!(!summary.finished);
    wait_for(
        standby_http,
        "/api/role",
        "\"role\":\"owner\"",
        Duration::from_secs(30),
    );
    let meta = get(standby_http, "/api/meta").expect("meta after the takeover");
    assert!(!meta.contains("(standby,"), "{meta}");

    let _ = stop_standby.send(());
    rt.block_on(standby)
        .expect("standby task")
        .expect("standby run");
    let _ = std::fs::remove_dir_all(&dir);
}
