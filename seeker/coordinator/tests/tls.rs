//! The seeker over TLS (rustls): a worker that trusts the seeker's CA
//! finishes a run; a plaintext client and a client that does not trust the
//! certificate get nowhere, and nothing changes. The certificate is made for
//! the test with rcgen, self-signed for "localhost".

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::sync::Arc;
use std::time::Duration;

use seeker_client::control::fetch_status;
use seeker_client::worker::{WorkerOptions, run_worker};
use seeker_coordinator::{Coordinator, CoordinatorConfig, ServeOptions, serve_with};
use seeker_model::job::{Design, DesignValue};
use seeker_model::spec::{BENCH_METRICS, BenchEval};
use seeker_proto as proto;
use seeker_proto::transport::TlsIdentity;
use seeker_proto::worker_service_client::WorkerServiceClient;
use seeker_store::{Counts, RunMeta, SqliteStore, Store};
use tokio::net::TcpListener;

#[tokio::test]
async fn a_worker_that_trusts_the_ca_finishes_a_run_over_tls() {
    let key = rcgen::KeyPair::generate().expect("key");
    let params = rcgen::CertificateParams::new(vec!["localhost".to_string()]).expect("params");
    let cert = params.self_signed(&key).expect("self-signed certificate");
    let ca_pem = cert.pem().into_bytes();
    let tls = TlsIdentity {
        cert_pem: ca_pem.clone(),
        key_pem: key.serialize_pem().into_bytes(),
    };

    let store = SqliteStore::open_in_memory().await.expect("store");
    let meta = RunMeta {
        space_digest: "tls".into(),
        spec: String::new(),
        tests: vec![],
        metric_names: BENCH_METRICS.iter().map(|s| s.to_string()).collect(),
    };
    store.init_run(&meta, 0).await.expect("init");
    store
        .insert_jobs((0..5).map(|i| {
            let mut d = Design::new();
            d.insert("x".into(), DesignValue::Number(i as f64));
            (i, d)
        }))
        .await
        .expect("insert");
    store.set_enumeration_complete().await.expect("flag");
    let core = Arc::new(
        Coordinator::new(store, CoordinatorConfig::default())
            .await
            .expect("core"),
    );
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let port = listener.local_addr().expect("addr").port();
    let (stop, rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(serve_with(
        listener,
        Arc::clone(&core),
        ServeOptions {
            token: None,
            tls: Some(tls),
            client_ca_pem: None,
        },
        async {
            let _ = rx.await;
        },
    ));

    // Plaintext against the TLS port fails, and registers nobody.
    let plain = async {
        let mut c = WorkerServiceClient::connect(format!("http://127.0.0.1:{port}")).await?;
        c.register(proto::RegisterRequest {
            name: "plain".into(),
            threads: 1,
            evaluator: None,
            local_key: String::new(),
        })
        .await?;
        Ok::<_, Box<dyn std::error::Error>>(())
    };
    assert!(
        tokio::time::timeout(Duration::from_secs(10), plain)
            .await
            .expect("no hang")
            .is_err()
    );
    // https without the CA is refused before any connection is tried.
    let err = fetch_status(&format!("https://localhost:{port}"), None, None)
        .await
        .expect_err("no CA");
    assert!(err.to_string().contains("--tls-ca"), "{err}");
    // Trusting some other CA, the handshake fails, and says so.
    let other_key = rcgen::KeyPair::generate().expect("key");
    let other = rcgen::CertificateParams::new(vec!["localhost".to_string()])
        .expect("params")
        .self_signed(&other_key)
        .expect("cert");
    let err = fetch_status(
        &format!("https://localhost:{port}"),
        None,
        Some(other.pem().as_bytes()),
    )
    .await
    .expect_err("untrusted certificate");
    assert!(
        matches!(err, seeker_client::control::ClientError::Tls { .. }),
        "{err}"
    );
    assert!(core.store().workers().await.expect("workers").is_empty());

    let mut opts = WorkerOptions::new(format!("https://localhost:{port}"), 1);
    opts.tls_ca_pem = Some(ca_pem.clone());
    let summary = tokio::time::timeout(
        Duration::from_secs(30),
        run_worker(opts, Arc::new(BenchEval), std::future::pending()),
    )
    .await
    .expect("finishes")
    .expect("worker ok");
    assert_eq!(summary.accepted, 5);
    assert_eq!(
        core.store().counts().await.expect("counts"),
        Counts {
            done: 5,
            ..Counts::default()
        }
    );
    let status = fetch_status(&format!("https://localhost:{port}"), None, Some(&ca_pem))
        .await
        .expect("status");
    assert_eq!(status.run_state, proto::RunState::Finished as i32);
    let _ = stop.send(());
    server.await.expect("task").expect("serve");
}
