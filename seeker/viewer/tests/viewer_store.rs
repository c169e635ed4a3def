//! The viewer over a real store (a SQLite file and PostgreSQL), as `seeker
//! start` serves it.
//!
//! Its version of the survivors cannot go stale (issue #17, item 6): a
//! result is written, the page polls, and only then is the survivor change
//! it causes written, as the coordinator does it. The poll after the second
//! write must bring the new set, never `304 Not Modified` on the old one;
//! and a writer that interleaves the two writes with a polling page as fast
//! as it can must leave the page, once it stops, holding exactly the
//! database's survivors.
//!
//! Its funnel counts the jobs the way they went: evaluated, failed to
//! evaluate, rejected by each constraint, dominated, on the front.
//!
//! PostgreSQL is taken from `SEEKER_TEST_POSTGRES_URL`, else
//! `postgres://postgres@127.0.0.1:5432/test`, each test in a schema of its
//! own; an unreachable server fails the test and says so, as the store
//! suite does.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod viewer_common;

use std::path::PathBuf;

use seeker_model::job::{Design, Metrics};
use seeker_model::space::Space;
use seeker_store::{
    AnyStore, Completion, FailureOutcome, PostgresStore, RunMeta, SqliteStore, Store, Verdict,
};
use seeker_viewer::source::StoreSource;
use serde_json::Value;
use viewer_common::get;

const DEFAULT_PG_URL: &str = "postgres://postgres@127.0.0.1:5432/test";

fn space() -> Space {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/fmtv-space.toml");
    Space::load(&path).expect("the example space")
}

/// A run of the example space holding its first `n` candidates.
async fn seed(store: &AnyStore, space: &Space, n: u64) {
    let meta = RunMeta {
        space_digest: "viewer-version-test".into(),
        spec: "{}".into(),
        tests: space.tests.iter().map(|t| t.name.clone()).collect(),
        metric_names: vec![],
    };
    store.init_run(&meta, 0).await.expect("init run");
    let designs = space.candidates().zip(0..n).map(|(c, id)| {
        let d: Design = c
            .design
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect();
        (id, d)
    });
    assert_eq!(store.insert_jobs(designs).await.expect("insert jobs"), n);
}

fn completion(job_id: u64, lease_id: &str) -> Completion {
    let mut metrics = Metrics::new();
    metrics.insert("on_road.equivalent_fuel_gal".into(), 5.0 + job_id as f64);
    Completion {
        job_id,
        lease_id: lease_id.to_string(),
        metrics,
        verdict: Verdict::Done,
    }
}

/// The ids of a `/api/survivors` body.
fn ids(body: &Value) -> Vec<u64> {
    body["survivors"]
        .as_array()
        .expect("survivors")
        .iter()
        .map(|s| s["id"].as_u64().expect("id"))
        .collect()
}

/// A viewer over `store` on a free port, as `seeker start` serves it.
async fn viewer(store: AnyStore, space: &Space) -> viewer_common::Server {
    viewer_common::start(StoreSource::new(store, space), None).await
}

/// A result is written, the page polls, then the survivor change is
/// written: the next poll with the version the page holds brings the change.
async fn a_poll_between_the_two_writes_does_not_pin_the_old_set(store: AnyStore) {
    let space = space();
    seed(&store, &space, 4).await;
    let server = viewer(store.clone(), &space).await;
    let w = store.register_worker("w", 1, 0).await.expect("worker");
    let lease = store.lease(w, 4, 0, 60_000).await.expect("lease");

    store
        .complete(w, &[completion(0, &lease.lease_id)], 1)
        .await
        .expect("result of job 0");
    let first = get(server.addr, "/api/survivors").await;
    assert_eq!(first.status, 200, "{}", first.body);
    let first = first.json();
    assert_eq!(ids(&first), Vec::<u64>::new(), "no survivor is written yet");
    let v0 = first["version"].as_u64().expect("version");

    store.update_survivors(&[0], &[]).await.expect("survivor 0");
    let next = get(server.addr, &format!("/api/survivors?since={v0}")).await;
    assert_eq!(
        next.status, 200,
        "the poll after the survivor change answered {} on the set without it",
        next.status
    );
    let next = next.json();
    assert_eq!(ids(&next), vec![0]);
    let v1 = next["version"].as_u64().expect("version");
    assert_ne!(v1, v0);
    assert_eq!(
        get(server.addr, &format!("/api/survivors?since={v1}"))
            .await
            .status,
        304
    );

    // An eviction with an entry is a change as well, though the count stays.
    store
        .complete(w, &[completion(1, &lease.lease_id)], 2)
        .await
        .expect("result of job 1");
    assert_eq!(
        get(server.addr, &format!("/api/survivors?since={v1}"))
            .await
            .status,
        304,
        "a result alone does not change the set"
    );
    store.update_survivors(&[1], &[0]).await.expect("swap");
    let swapped = get(server.addr, &format!("/api/survivors?since={v1}")).await;
    assert_eq!(swapped.status, 200);
    assert_eq!(ids(&swapped.json()), vec![1]);
    server.stop().await.expect("viewer");
}

/// A writer interleaves results and survivor changes as fast as it can
/// while a page polls with the version it holds, as the page does; when the
/// writer stops, one more poll leaves the page with the database's set.
async fn a_page_polling_through_interleaved_writes_ends_current(store: AnyStore) {
    const JOBS: u64 = 60;
    let space = space();
    seed(&store, &space, JOBS).await;
    let server = viewer(store.clone(), &space).await;
    let addr = server.addr;
    let writer = {
        let store = store.clone();
        tokio::spawn(async move {
            let w = store.register_worker("w", 1, 0).await.expect("worker");
            let lease = store.lease(w, 1000, 0, 600_000).await.expect("lease");
            for id in 0..JOBS {
                store
                    .complete(w, &[completion(id, &lease.lease_id)], 1)
                    .await
                    .expect("result");
                tokio::task::yield_now().await;
                // Every third result evicts the survivor before it, so the
                // set both grows and shrinks.
                let delete: Vec<u64> = if id % 3 == 2 { vec![id - 1] } else { vec![] };
                store
                    .update_survivors(&[id], &delete)
                    .await
                    .expect("change");
            }
        })
    };
    let mut held: Option<(u64, Vec<u64>)> = None;
    let mut polls = 0;
    let poll = |held: &mut Option<(u64, Vec<u64>)>| {
        let path = match held {
            Some((v, _)) => format!("/api/survivors?since={v}"),
            None => "/api/survivors".to_string(),
        };
        async move { (get(addr, &path).await, path) }
    };
    while !writer.is_finished() {
        let (reply, path) = poll(&mut held).await;
        polls += 1;
        match reply.status {
            200 => {
                let body = reply.json();
                held = Some((body["version"].as_u64().expect("version"), ids(&body)));
            }
            304 => {}
            other => panic!("{path} answered {other}: {}", reply.body),
        }
    }
    writer.await.expect("writer");
    let (reply, _) = poll(&mut held).await;
    if reply.status == 200 {
        let body = reply.json();
        held = Some((body["version"].as_u64().expect("version"), ids(&body)));
    }
    let want: Vec<u64> = store
        .survivors()
        .await
        .expect("db survivors")
        .iter()
        .map(|r| r.job_id)
        .collect();
    assert_eq!(want.len() as u64, JOBS - JOBS / 3);
    assert!(polls > 1, "the page polled once only");
    assert_eq!(
        held.map(|(_, ids)| ids),
        Some(want),
        "after {polls} polls the page holds another set than the database"
    );
    server.stop().await.expect("viewer");
}

/// Six jobs: one feasible survivor, three rejected (by the gradability
/// constraint, by it and acceleration, by the acceleration constraint's
/// metric missing and the off-road trace), one failed for good, one still
/// leased.
async fn the_funnel_counts_each_constraint(store: AnyStore) {
    let space = space();
    assert_eq!(
        space
            .constraints
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>(),
        [
            "grade60.can_move == 1",
            "accel.reached_30mph == 1",
            "on_road.distance_error_pct <= 2",
            "off_road.distance_error_pct <= 2"
        ]
    );
    seed(&store, &space, 6).await;
    let server = viewer(store.clone(), &space).await;
    let w = store.register_worker("w", 1, 0).await.expect("worker");
    let lease = store.lease(w, 6, 0, 60_000).await.expect("lease");
    let result = |id: u64, grade: Option<f64>, accel: Option<f64>, off_road_miss: f64, verdict| {
        let mut metrics = Metrics::new();
        if let Some(g) = grade {
            metrics.insert("grade60.can_move".into(), g);
        }
        if let Some(a) = accel {
            metrics.insert("accel.reached_30mph".into(), a);
        }
        metrics.insert("on_road.distance_error_pct".into(), 0.0);
        metrics.insert("off_road.distance_error_pct".into(), off_road_miss);
        Completion {
            job_id: id,
            lease_id: lease.lease_id.clone(),
            metrics,
            verdict,
        }
    };
    let outcome = store
        .complete(
            w,
            &[
                result(0, Some(1.0), Some(1.0), 0.5, Verdict::Done),
                result(1, Some(0.0), Some(1.0), 0.0, Verdict::Rejected),
                result(2, Some(0.0), Some(0.0), 0.0, Verdict::Rejected),
                // 3 % behind off-road as well.
                result(3, Some(1.0), None, 3.0, Verdict::Rejected),
            ],
            1,
        )
        .await
        .expect("results");
    assert_eq!(outcome.accepted.len(), 4);
    assert_eq!(
        store
            .report_failure(w, 4, &lease.lease_id, "boom", 1)
            .await
            .expect("failure"),
        FailureOutcome::Failed
    );
    store.update_survivors(&[0], &[]).await.expect("survivor");
    // The survivor is chosen for a spot check no one has made yet.
    seeker_store::SpotChecks::add_checks(&store, w, &[(0, seeker_store::CheckReason::Front)], 1)
        .await
        .expect("check");
    let reply = get(server.addr, "/api/funnel").await;
    assert_eq!(reply.status, 200, "{}", reply.body);
    assert_eq!(
        reply.json(),
        serde_json::json!({
            "status": "running",
            "total": 6,
            "enumeration_complete": false,
            "pending": 0,
            "running": 1,
            "evaluated": 4,
            "errors": 1,
            "rejected": 3,
            "constraints": [
                {"constraint": "grade60.can_move == 1", "failed": 2},
                {"constraint": "accel.reached_30mph == 1", "failed": 2},
                {"constraint": "on_road.distance_error_pct <= 2", "failed": 0},
                {"constraint": "off_road.distance_error_pct <= 2", "failed": 1},
            ],
            "dominated": 0,
            "front": 1,
            "checks": {
                "chosen": 1, "agreed": 0, "open": 1, "disputed": 0, "convicted": 0,
                "unresolved": 0, "unchecked": 0, "notes": [],
            },
        })
    );
    server.stop().await.expect("viewer");
}

struct SqliteFile(PathBuf);

impl SqliteFile {
    async fn open() -> (Self, AnyStore) {
        let path = std::env::temp_dir().join(format!(
            "seeker-viewer-version-{}.db",
            uuid::Uuid::new_v4().simple()
        ));
        let store = SqliteStore::open(&path).await.expect("open sqlite file");
        (Self(path), AnyStore::Sqlite(store))
    }
}

impl Drop for SqliteFile {
    fn drop(&mut self) {
        for suffix in ["", "-wal", "-shm"] {
            let mut p = self.0.clone().into_os_string();
            p.push(suffix);
            let _ = std::fs::remove_file(p);
        }
    }
}

/// A PostgreSQL store in a fresh schema, dropped by `drop_schema`.
struct PgSchema {
    url: String,
    schema: String,
}

impl PgSchema {
    async fn open() -> (Self, AnyStore) {
        let url = std::env::var("SEEKER_TEST_POSTGRES_URL")
            .unwrap_or_else(|_| DEFAULT_PG_URL.to_string());
        let schema = format!("seeker_test_{}", uuid::Uuid::new_v4().simple());
        let store = match tokio::time::timeout(
            std::time::Duration::from_secs(10),
            PostgresStore::connect_in_schema(&url, &schema),
        )
        .await
        {
            Ok(Ok(s)) => s,
            Ok(Err(e)) => panic!(
                "PostgreSQL at {url} is unreachable ({e}); this test needs it: start it (.ci/run does) or set SEEKER_TEST_POSTGRES_URL"
            ),
            Err(_) => panic!("PostgreSQL at {url} did not answer within 10 s; this test needs it"),
        };
        (Self { url, schema }, AnyStore::Postgres(store))
    }

    async fn drop_schema(self) {
        use sqlx::Connection;
        let mut admin = sqlx::postgres::PgConnection::connect(&self.url)
            .await
            .expect("reconnect to drop the schema");
        sqlx::query(sqlx::AssertSqlSafe(format!(
            "DROP SCHEMA {} CASCADE",
            self.schema
        )))
        .execute(&mut admin)
        .await
        .expect("drop the test schema");
    }
}

#[tokio::test]
async fn sqlite_a_poll_between_the_two_writes_does_not_pin_the_old_set() {
    let (_file, store) = SqliteFile::open().await;
    a_poll_between_the_two_writes_does_not_pin_the_old_set(store).await;
}

#[tokio::test]
async fn postgres_a_poll_between_the_two_writes_does_not_pin_the_old_set() {
    let (db, store) = PgSchema::open().await;
    a_poll_between_the_two_writes_does_not_pin_the_old_set(store).await;
    db.drop_schema().await;
}

#[tokio::test]
async fn sqlite_a_page_polling_through_interleaved_writes_ends_current() {
    let (_file, store) = SqliteFile::open().await;
    a_page_polling_through_interleaved_writes_ends_current(store).await;
}

#[tokio::test]
async fn postgres_a_page_polling_through_interleaved_writes_ends_current() {
    let (db, store) = PgSchema::open().await;
    a_page_polling_through_interleaved_writes_ends_current(store).await;
    db.drop_schema().await;
}

#[tokio::test]
async fn sqlite_the_funnel_counts_each_constraint() {
    let (_file, store) = SqliteFile::open().await;
    the_funnel_counts_each_constraint(store).await;
}

#[tokio::test]
async fn postgres_the_funnel_counts_each_constraint() {
    let (db, store) = PgSchema::open().await;
    the_funnel_counts_each_constraint(store).await;
    db.drop_schema().await;
}
