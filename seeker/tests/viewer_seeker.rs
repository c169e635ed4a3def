//! The viewer of a running seeker (`seeker view --seeker URL`): a coordinator
//! on port 0 holding a run of the FMTV space, results arriving through the
//! worker service, and the viewer reading it over the control service. The
//! HTTP API returns exactly the survivors the database holds, describes the
//! run as the space does, changes its version as the set changes, and every
//! failure (unreachable seeker, refused token, a spec that is not a space's,
//! a seeker gone away) is a clear error. `seeker view --db` alone describes
//! the run by the spec recorded in the database, the same way.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

#[path = "../viewer/tests/viewer_common/mod.rs"]
mod viewer_common;

use std::collections::{BTreeMap, HashMap};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use seeker_coordinator::{Archive, Coordinator, CoordinatorConfig, SurvivorChange, serve};
use seeker_model::job::{Design, Metrics};
use seeker_model::space::Space;
use seeker_model::spec::RunSpec;
use seeker_proto as proto;
use seeker_proto::worker_service_client::WorkerServiceClient;
use seeker_store::{RunMeta, SqliteStore, Store, StoredResult};
use seeker_viewer::source::{SeekerSource, view_meta};
use serde_json::Value;
use tokio::sync::oneshot;
use viewer_common::{Reply, request};

const TOKEN: &str = "view-token";

fn space_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples/fmtv-space.toml")
}

fn space() -> Space {
    Space::load(&space_path()).expect("the example space")
}

/// The run spec `seeker start` records: the space and its files (the files
/// matter only to workers, so none are carried here).
fn spec_json() -> String {
    let spec = RunSpec {
        space_path: space_path(),
        space_text: std::fs::read_to_string(space_path()).expect("space text"),
        files: Default::default(),
    };
    serde_json::to_string(&spec).expect("spec json")
}

/// The metrics of job `id`: every metric of the space's tests, each a
/// distinct value so that a metric sent under the wrong name shows.
fn metrics_for(id: u64, names: &[String]) -> HashMap<String, f64> {
    names
        .iter()
        .enumerate()
        .map(|(k, n)| (n.clone(), id as f64 * 10.0 + k as f64 / 8.0))
        .collect()
}

/// Survivors by a rule the test can state: a job whose id is not a multiple
/// of three enters; job 31 evicts jobs 1 and 2.
struct ByRule;

impl Archive for ByRule {
    fn offer(&mut self, batch: &[(u64, Metrics)]) -> SurvivorChange {
        let mut change = SurvivorChange::default();
        for (id, _) in batch {
            if id % 3 != 0 {
                change.insert.push(*id);
            }
            if *id == 31 {
                change.delete.extend([1, 2]);
            }
        }
        change
    }

    // The rule's set cannot be rebuilt from nothing; these tests make no
    // spot checks, so no result is ever withdrawn.
    fn reset(&mut self) {}

    fn members(&self) -> Vec<u64> {
        Vec::new()
    }
}

struct Seeker {
    addr: SocketAddr,
    core: Arc<Coordinator<SqliteStore>>,
    stop: Option<oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<()>,
}

impl Seeker {
    fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    async fn stop(mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        (&mut self.task).await.expect("seeker task");
    }
}

/// A seeker holding `jobs` candidates of the space under `spec`, with the
/// token, on a free port.
async fn start_seeker(jobs: u64, spec: String) -> Seeker {
    let store = SqliteStore::open_in_memory().await.expect("store");
    start_seeker_on(store, jobs, spec).await
}

/// [`start_seeker`] on `store`; past the space's every tenth candidate the
/// designs repeat.
async fn start_seeker_on(store: SqliteStore, jobs: u64, spec: String) -> Seeker {
    let space = space();
    let meta = RunMeta {
        space_digest: "viewer-test".into(),
        spec,
        tests: space.tests.iter().map(|t| t.name.clone()).collect(),
        metric_names: seeker_model::spec::result_metric_names(&space),
    };
    store.init_run(&meta, 0).await.expect("init run");
    // Every tenth candidate, so that both storage types are among them
    // (the NiMH designs come last in the enumeration).
    let pool: Vec<Design> = space
        .candidates()
        .step_by(10)
        .map(|c| {
            c.design
                .iter()
                .map(|(k, v)| (k.to_string(), v.clone()))
                .collect()
        })
        .collect();
    let designs = (0..jobs).zip(pool.iter().cycle().cloned());
    store.insert_jobs(designs).await.expect("insert jobs");
    // No spot checks: the test leases and counts exact batches of jobs.
    let config = CoordinatorConfig {
        spot_checks: seeker_coordinator::CheckPolicy::off(),
        ..CoordinatorConfig::default()
    };
    let core = Coordinator::new(store, config)
        .await
        .expect("coordinator")
        .with_archive(ByRule);
    core.mark_enumeration_complete().await.expect("flag");
    let core = Arc::new(core);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = listener.local_addr().expect("addr");
    let (tx, rx) = oneshot::channel::<()>();
    let task = tokio::spawn({
        let core = Arc::clone(&core);
        async move {
            serve(listener, core, Some(TOKEN.into()), async {
                let _ = rx.await;
            })
            .await
            .expect("serve");
        }
    });
    Seeker {
        addr,
        core,
        stop: Some(tx),
        task,
    }
}

/// A worker that leases `n` jobs and returns their results over gRPC.
async fn complete(seeker: &Seeker, n: u32) -> Vec<u64> {
    let channel = tonic::transport::Channel::from_shared(seeker.url())
        .expect("url")
        .connect()
        .await
        .expect("connect");
    let mut c = WorkerServiceClient::with_interceptor(channel, |mut r: tonic::Request<()>| {
        r.metadata_mut().insert(
            "authorization",
            format!("Bearer {TOKEN}").parse().expect("ascii"),
        );
        Ok(r)
    });
    let w = c
        .register(proto::RegisterRequest {
            name: "test".into(),
            threads: 1,
            evaluator: None,
            local_key: String::new(),
        })
        .await
        .expect("register")
        .into_inner()
        .worker_id;
    let jobs = c
        .lease(proto::LeaseRequest {
            worker_id: w,
            max_jobs: n,
        })
        .await
        .expect("lease")
        .into_inner()
        .jobs;
    let names = seeker_model::spec::result_metric_names(&space());
    let results = jobs
        .iter()
        .map(|j| proto::JobResult {
            job_id: j.job_id,
            lease_id: j.lease_id.clone(),
            metrics: metrics_for(j.job_id, &names),
        })
        .collect();
    let reply = c
        .complete(proto::CompleteRequest {
            worker_id: w,
            results,
        })
        .await
        .expect("complete")
        .into_inner();
    assert_eq!(reply.accepted as usize, jobs.len());
    jobs.iter().map(|j| j.job_id).collect()
}

struct Viewer {
    addr: SocketAddr,
    stop: Option<oneshot::Sender<()>>,
}

impl Drop for Viewer {
    fn drop(&mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
    }
}

async fn start_viewer(source: SeekerSource) -> Viewer {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let addr = listener.local_addr().expect("addr");
    let (tx, rx) = oneshot::channel::<()>();
    tokio::spawn(seeker_viewer::serve(
        listener,
        source,
        Some(TOKEN.into()),
        async move {
            let _ = rx.await;
        },
    ));
    Viewer {
        addr,
        stop: Some(tx),
    }
}

async fn api(addr: SocketAddr, path: &str) -> Reply {
    request(
        addr,
        "GET",
        path,
        &[("authorization", &format!("Bearer {TOKEN}"))],
    )
    .await
}

/// The JSON the API must send for a value.
fn json_number_or_null(x: f64) -> Value {
    if x.is_finite() {
        serde_json::json!(x)
    } else {
        Value::Null
    }
}

/// Checks the API's survivors against the database's rows, value by value
/// under each variable's and metric's name.
fn assert_same_survivors(body: &Value, db: &[StoredResult]) {
    let vars: Vec<&str> = body["variables"]
        .as_array()
        .expect("variables")
        .iter()
        .map(|v| v.as_str().expect("name"))
        .collect();
    let metrics: Vec<&str> = body["metrics"]
        .as_array()
        .expect("metrics")
        .iter()
        .map(|v| v.as_str().expect("name"))
        .collect();
    let got: BTreeMap<u64, &Value> = body["survivors"]
        .as_array()
        .expect("survivors")
        .iter()
        .map(|s| (s["id"].as_u64().expect("id"), s))
        .collect();
    assert_eq!(
        got.keys().copied().collect::<Vec<_>>(),
        db.iter().map(|r| r.job_id).collect::<Vec<_>>(),
        "the API's survivors are the database's"
    );
    for r in db {
        let s = got[&r.job_id];
        for (k, name) in vars.iter().enumerate() {
            let want = match r.design.get(*name) {
                Some(seeker_model::job::DesignValue::Number(x)) => json_number_or_null(*x),
                Some(seeker_model::job::DesignValue::Text(t)) => serde_json::json!(t),
                // A variable the candidate does not set.
                None => Value::Null,
            };
            assert_eq!(s["design"][k], want, "job {} variable {name}", r.job_id);
        }
        for (k, name) in metrics.iter().enumerate() {
            let want = r
                .metrics
                .get(*name)
                .map_or(Value::Null, |x| json_number_or_null(*x));
            assert_eq!(s["metrics"][k], want, "job {} metric {name}", r.job_id);
        }
    }
}

#[tokio::test]
async fn the_viewer_of_a_running_seeker_shows_exactly_its_survivors_live() {
    let seeker = start_seeker(40, spec_json()).await;
    let source = SeekerSource::connect(&seeker.url(), Some(TOKEN), None)
        .await
        .expect("the viewer's source");
    let viewer = start_viewer(source).await;

    // The run as the space describes it, read from the seeker's spec.
    let meta = api(viewer.addr, "/api/meta").await;
    assert_eq!(meta.status, 200, "{}", meta.body);
    let meta = meta.json();
    let mut want = serde_json::to_value(view_meta(&space())).expect("meta json");
    want["status"] = "running".into();
    assert_eq!(meta, want);
    assert_eq!(
        meta["metrics"][0]["name"],
        "on_road.equivalent_fuel_gal_per_100mi"
    );
    assert_eq!(meta["metrics"][0]["sense"], "min");
    assert_eq!(meta["metrics"][0]["unit"], "gal/100 mi");
    assert_eq!(meta["metrics"][3]["name"], "offroad_accel.top_speed_mph");
    assert_eq!(meta["metrics"][3]["sense"], "max");
    assert_eq!(meta["metrics"][3]["unit"], "mph");
    let vars: Vec<&str> = meta["variables"]
        .as_array()
        .expect("variables")
        .iter()
        .map(|v| v["name"].as_str().expect("name"))
        .collect();
    assert!(vars.contains(&"storage_type") && vars.contains(&"cell_resistance_ohm"));

    // Nothing evaluated yet: no survivors.
    let body = api(viewer.addr, "/api/survivors").await.json();
    let v0 = body["version"].as_u64().expect("version");
    assert_eq!(body["survivors"].as_array().map(Vec::len), Some(0));

    // 30 results: the 20 whose id is not a multiple of 3 survive.
    assert_eq!(complete(&seeker, 30).await, (0..30).collect::<Vec<_>>());
    let reply = api(viewer.addr, &format!("/api/survivors?since={v0}")).await;
    assert_eq!(reply.status, 200);
    let body = reply.json();
    let v30 = body["version"].as_u64().expect("version");
    assert_ne!(v30, v0);
    assert_eq!(reply.header("etag"), Some(format!("\"{v30}\"").as_str()));
    let db = seeker.core.store().survivors().await.expect("db survivors");
    assert_eq!(db.len(), 20);
    assert_same_survivors(&body, &db);
    // The NiMH designs do not set the cell resistance: null, not a number.
    assert!(
        body["survivors"]
            .as_array()
            .expect("survivors")
            .iter()
            .any(|s| s["design"][vars
                .iter()
                .position(|v| *v == "cell_resistance_ohm")
                .expect("var")]
            .is_null())
    );
    let same = api(viewer.addr, &format!("/api/survivors?since={v30}")).await;
    assert_eq!(same.status, 304);

    // The CSV holds the same survivors.
    let csv = api(viewer.addr, "/api/survivors.csv").await;
    assert_eq!(csv.status, 200);
    let (_, rows) = viewer_common::parse_csv(&csv.body);
    assert_eq!(
        rows.keys().copied().collect::<Vec<_>>(),
        db.iter().map(|r| r.job_id).collect::<Vec<_>>()
    );

    // The last 10 arrive: 31, 32, 34, 35, 37 and 38 enter, 1 and 2 leave,
    // under a new version; the run is finished.
    complete(&seeker, 10).await;
    let reply = api(viewer.addr, &format!("/api/survivors?since={v30}")).await;
    assert_eq!(reply.status, 200);
    let body = reply.json();
    let v40 = body["version"].as_u64().expect("version");
    assert_ne!(v40, v30);
    let db = seeker.core.store().survivors().await.expect("db survivors");
    assert_eq!(db.len(), 20 + 6 - 2);
    assert!(db.iter().all(|r| r.job_id != 1 && r.job_id != 2));
    assert_same_survivors(&body, &db);
    assert_eq!(
        api(viewer.addr, "/api/meta").await.json()["status"],
        "finished"
    );

    // The page needs the token too.
    let r = request(viewer.addr, "GET", "/api/survivors", &[]).await;
    assert_eq!(r.status, 401);

    // The seeker goes away: the API says why with 503, it does not hang or
    // answer with stale data.
    seeker.stop().await;
    let r = api(viewer.addr, &format!("/api/survivors?since={v40}")).await;
    assert_eq!(r.status, 503);
    let msg = r.json()["error"].as_str().unwrap_or("").to_string();
    assert!(msg.contains("cannot reach the seeker at http://"), "{msg}");
}

#[tokio::test]
async fn a_refused_token_an_absent_seeker_and_a_foreign_spec_are_clear_errors() {
    let seeker = start_seeker(3, spec_json()).await;
    let err = SeekerSource::connect(&seeker.url(), Some("wrong"), None)
        .await
        .expect_err("wrong token");
    let msg = err.to_string();
    assert!(
        msg.contains(&format!(
            "the seeker at {} refused the request: invalid token",
            seeker.url()
        )),
        "{msg}"
    );
    assert!(msg.contains("--token-file"), "{msg}");
    let err = SeekerSource::connect(&seeker.url(), None, None)
        .await
        .expect_err("no token");
    assert!(err.to_string().contains("requires a token"), "{err}");
    seeker.stop().await;

    // Nobody listens on a port just freed.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("free port")
        .port();
    let url = format!("http://127.0.0.1:{port}");
    let err = SeekerSource::connect(&url, Some(TOKEN), None)
        .await
        .expect_err("nobody there");
    let msg = err.to_string();
    assert!(
        msg.starts_with(&format!("cannot reach the seeker at {url}: ")),
        "{msg}"
    );
    assert!(
        msg.to_lowercase().contains("refused"),
        "the reason is given: {msg}"
    );

    // A seeker whose spec is not a space's (a benchmark run).
    let seeker = start_seeker(3, "{\"base\":\"test\"}".into()).await;
    let err = SeekerSource::connect(&seeker.url(), Some(TOKEN), None)
        .await
        .expect_err("foreign spec");
    assert!(
        err.to_string().contains(&format!(
            "the run spec from the seeker at {} is not readable",
            seeker.url()
        )),
        "{err}"
    );
    seeker.stop().await;
}

/// `seeker view --seeker` as a process: it serves the seeker's survivors, and
/// exits with a one-line error for a wrong token and an absent seeker.
#[tokio::test]
async fn the_view_command_serves_a_seeker_and_fails_clearly() {
    let seeker = start_seeker(12, spec_json()).await;
    complete(&seeker, 12).await;
    let dir = std::env::temp_dir().join(format!("seeker-view-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let good = dir.join("token");
    std::fs::write(&good, format!("{TOKEN}\n")).expect("token file");
    let bad = dir.join("bad-token");
    std::fs::write(&bad, "nope\n").expect("token file");
    let bin = env!("CARGO_BIN_EXE_seeker");

    let out = tokio::process::Command::new(bin)
        .args(["view", "--seeker", &seeker.url(), "--listen", "127.0.0.1:0"])
        .arg("--token-file")
        .arg(&bad)
        .output()
        .await
        .expect("run seeker view");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.starts_with("error: the seeker at http://")
            && err.contains("refused the request: invalid token"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");

    let out = tokio::process::Command::new(bin)
        .args([
            "view",
            "--seeker",
            "http://127.0.0.1:9",
            "--listen",
            "127.0.0.1:0",
        ])
        .output()
        .await
        .expect("run seeker view");
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.starts_with("error: cannot reach the seeker at http://127.0.0.1:9"),
        "{err}"
    );

    let out = tokio::process::Command::new(bin)
        .args(["view", "--seeker", &seeker.url(), "--db", "sqlite://x.db"])
        .output()
        .await
        .expect("run seeker view");
    assert_eq!(out.status.code(), Some(2), "one source only");

    // With the right token it serves until stopped.
    let mut child = tokio::process::Command::new(bin)
        .args(["view", "--seeker", &seeker.url(), "--listen", "127.0.0.1:0"])
        .arg("--token-file")
        .arg(&good)
        .stderr(std::process::Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .expect("start seeker view");
    let stderr = child.stderr.take().expect("stderr");
    let mut lines = tokio::io::AsyncBufReadExt::lines(tokio::io::BufReader::new(stderr));
    let line = tokio::time::timeout(std::time::Duration::from_secs(20), lines.next_line())
        .await
        .expect("the viewer starts")
        .expect("read stderr")
        .expect("a line");
    let want = format!(
        "seeker: viewer of the seeker at {} at http://",
        seeker.url()
    );
    assert!(line.starts_with(&want), "{line}");
    let addr: SocketAddr = line[want.len()..]
        .trim_end_matches('/')
        .parse()
        .unwrap_or_else(|e| panic!("address in {line:?}: {e}"));
    let body = api(addr, "/api/survivors").await.json();
    let db = seeker.core.store().survivors().await.expect("db survivors");
    assert_eq!(db.len(), 8);
    assert_same_survivors(&body, &db);
    child.start_kill().expect("stop seeker view");
    let _ = child.wait().await;
    let _ = std::fs::remove_dir_all(&dir);
    seeker.stop().await;
}

/// `seeker view --db URL`: the run in a database is described by the spec
/// recorded with it, as a seeker's is by its `Spec` answer.
#[tokio::test]
async fn a_database_alone_is_described_by_the_spec_recorded_with_it() {
    use seeker::results::RunSource;
    use seeker_store::AnyStore;
    use seeker_viewer::SurvivorSource;

    let dir = std::env::temp_dir().join(format!("seeker-view-db-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let record = |spec: String, name: &str| {
        let db = format!("sqlite://{}", dir.join(name).display());
        async move {
            let store = AnyStore::open(&db).await.expect("store");
            let meta = RunMeta {
                space_digest: "viewer-test".into(),
                spec,
                tests: vec![],
                metric_names: vec![],
            };
            store.init_run(&meta, 0).await.expect("init run");
            db
        }
    };
    let db = record(spec_json(), "run.db").await;
    let (view, what) = seeker::results::open_view(&RunSource::Db(db.clone()))
        .await
        .expect("open the database");
    assert_eq!(what, db);
    let mut want = view_meta(&space());
    want.status = seeker_viewer::RunStatus::Running;
    assert_eq!(view.meta().await.expect("meta"), want);

    let foreign = record("{\"base\":\"test\"}".into(), "bench.db").await;
    let err = seeker::results::open_view(&RunSource::Db(foreign.clone()))
        .await
        .expect_err("a spec that is not a space's");
    assert!(
        err.to_string()
            .starts_with(&format!("the run spec from {foreign} is not readable")),
        "{err}"
    );

    // A space whose default database does not exist is refused, not created.
    let lone = dir.join("lone-space.toml");
    std::fs::copy(space_path(), &lone).expect("copy the space");
    let err = seeker::results::open_view(&RunSource::Space(lone))
        .await
        .expect_err("no database beside the space");
    assert!(
        err.to_string().ends_with("lone-space.db holds no run"),
        "{err}"
    );
    assert!(!dir.join("lone-space.db").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// `seeker survivors --seeker` and `seeker export --seeker` (issue #27)
/// write exactly what the same commands write from the run's database,
/// though they read a page at a time: 2,500 results, more than a page of
/// survivors and of results, in every format.
#[tokio::test]
async fn a_seekers_rows_are_written_page_by_page_as_its_databases_are() {
    use seeker::export::{Format, Which, write_rows};
    use seeker::results::RunSource;

    let dir = std::env::temp_dir().join(format!("seeker-export-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("run.db");
    let store = SqliteStore::open(&path).await.expect("store");
    let seeker = start_seeker_on(store, 2_500, spec_json()).await;
    assert_eq!(complete(&seeker, 2_500).await.len(), 2_500);
    let from_seeker = RunSource::Seeker {
        url: seeker.url(),
        token: Some(TOKEN.into()),
        tls: Default::default(),
    };
    let from_db = RunSource::Db(format!("sqlite://{}", path.display()));
    let mut survivors = 0;
    for (which, format) in [
        (Which::Survivors, Format::Csv),
        (Which::Survivors, Format::Table),
        (Which::Survivors, Format::Json),
        (Which::All, Format::Csv),
        (Which::All, Format::Json),
    ] {
        let mut a = vec![];
        let n_seeker = write_rows(&from_seeker, which, format, &[], &mut a)
            .await
            .expect("from the seeker");
        let mut b = vec![];
        let n_db = write_rows(&from_db, which, format, &[], &mut b)
            .await
            .expect("from the database");
        assert_eq!(n_seeker, n_db, "{which:?} {format:?}");
        assert!(
            a == b,
            "{which:?} {format:?}: the seeker's rows differ from the database's"
        );
        match which {
            Which::Survivors => survivors = n_db,
            Which::All => assert_eq!(n_db, 2_500),
        }
    }
    // A page holds at most 1,000 rows (and 4 MiB), so these took several.
    assert!(survivors > 1_000, "{survivors} survivors");
    let text = {
        let mut out = vec![];
        write_rows(&from_seeker, Which::All, Format::Csv, &[], &mut out)
            .await
            .expect("csv");
        String::from_utf8(out).expect("utf-8")
    };
    let header = text.lines().next().expect("header");
    let names = seeker_model::spec::result_metric_names(&space());
    assert!(header.starts_with("job_id,state,"), "{header}");
    assert!(header.ends_with(&names.join(",")), "{header}");
    let ids: Vec<u64> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().expect("id").parse().expect("an id"))
        .collect();
    assert_eq!(ids, (0..2_500).collect::<Vec<u64>>());
    seeker.stop().await;
    let _ = std::fs::remove_dir_all(&dir);
}
