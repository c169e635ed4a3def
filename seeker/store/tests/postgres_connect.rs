//! What opening a PostgreSQL job table says when it cannot: a database
//! that does not exist gets the `createdb` that makes it, a port nobody
//! listens on is named at once rather than after the pool's 30 s of
//! retries. Runs against the server named by SEEKER_TEST_POSTGRES_URL
//! (default postgres://postgres@127.0.0.1:5432/test) and fails, saying so,
//! if that server is unreachable.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::time::{Duration, Instant};

use seeker_store::PostgresStore;

fn server_url() -> String {
    std::env::var("SEEKER_TEST_POSTGRES_URL")
        .unwrap_or_else(|_| "postgres://postgres@127.0.0.1:5432/test".to_string())
}

#[tokio::test]
async fn a_missing_database_is_said_with_the_createdb_that_makes_it() {
    let url = server_url();
    // The server itself must answer, or the test proves nothing.
    if let Err(e) = PostgresStore::connect(&url).await {
        panic!("PostgreSQL at {url} is unreachable or unusable ({e}); this test needs it");
    }
    let name = format!("seeker_missing_{}", std::process::id());
    let base = url.rsplit_once('/').expect("a database in the URL").0;
    let missing = format!("{base}/{name}");
    let err = PostgresStore::connect(&missing)
        .await
        .expect_err("no such database")
        .to_string();
    assert!(err.contains(&format!("no database \"{name}\"")), "{err}");
    assert!(err.contains("createdb -h "), "{err}");
    assert!(err.ends_with("or name another in the URL"), "{err}");
    // One line, the cause said once.
    assert_eq!(err.lines().count(), 1, "{err}");
    assert_eq!(err.matches("does not exist").count(), 0, "{err}");
}

#[tokio::test]
async fn a_port_nobody_listens_on_is_named_at_once() {
    // A port just freed: nothing listens there.
    let port = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        l.local_addr().expect("addr").port()
    };
    let started = Instant::now();
    let err = PostgresStore::connect(&format!("postgres://postgres@127.0.0.1:{port}/test"))
        .await
        .expect_err("nothing listens")
        .to_string();
    assert!(
        started.elapsed() < Duration::from_secs(10),
        "{:?}",
        started.elapsed()
    );
    assert!(
        err.starts_with(&format!(
            "cannot connect to the PostgreSQL server at 127.0.0.1:{port}:"
        )),
        "{err}"
    );
    assert!(err.contains("is it running"), "{err}");
}
