//! Issue #27's spot checks with a real seeker process: a worker with the
//! run's own evaluator identity that changes one metric of one result in a
//! hundred (the on-road fuel of a design on the front, halved) is caught by
//! a second and a third evaluation, quarantined, and every result it
//! returned is evaluated again, so that the run's survivors end equal, id
//! for id and bit for bit, to those of a clean run of the same space.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

mod common;

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use common::{Reaped, copy_fmtv_space, free_port, seeker_bin, wait};
use seeker_client::worker::{WorkerError, WorkerOptions, run_worker_for_spec};
use seeker_model::job::{Evaluate, Identity, JobSpec, Metrics, simulator_identity};
use seeker_model::spec::evaluator_from_spec;
use seeker_store::{SqliteStore, Store};

/// The criterion the liar changes.
const FUEL: &str = "on_road.equivalent_fuel_gal_per_100mi";

/// The real evaluator, except that one result in a hundred it returns has
/// its on-road fuel halved, chosen among the designs of `targets` (the
/// clean front) so that the lie flatters a design the front holds.
struct Liar {
    inner: Arc<dyn Evaluate>,
    targets: HashSet<u64>,
    returned: AtomicUsize,
    lies: Arc<AtomicUsize>,
}

impl Evaluate for Liar {
    fn evaluate(&self, job: &JobSpec) -> Result<Metrics, String> {
        let mut m = self.inner.evaluate(job)?;
        let n = self.returned.fetch_add(1, Ordering::SeqCst);
        if self.targets.contains(&job.job_id) && self.lies.load(Ordering::SeqCst) <= n / 100 {
            self.lies.fetch_add(1, Ordering::SeqCst);
            if let Some(v) = m.get_mut(FUEL) {
                *v *= 0.5;
            }
        }
        Ok(m)
    }

    fn identity(&self) -> Identity {
        self.inner.identity()
    }
}

/// The survivors of a finished run's database: job id to metrics.
fn survivors(db: &Path) -> BTreeMap<u64, Metrics> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let store = SqliteStore::open_existing(db).await.unwrap();
        store
            .survivors()
            .await
            .unwrap()
            .into_iter()
            .map(|r| (r.job_id, r.metrics))
            .collect()
    })
}

fn status_json(space: &Path) -> serde_json::Value {
    let out = Command::new(seeker_bin())
        .args(["status", "--space", space.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn a_worker_that_changes_one_result_in_a_hundred_is_caught_and_the_front_is_a_clean_runs() {
    let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("spot-checks-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);

    // The clean run: the seeker's own workers, no checks.
    let clean = copy_fmtv_space(&base.join("clean"));
    let out = Command::new(seeker_bin())
        .args(["start", "--space", clean.to_str().unwrap(), "--quiet"])
        .args([
            "--local-workers",
            "2",
            "--spot-checks",
            "0",
            "--check-front",
            "off",
        ])
        .args(["--listen", "127.0.0.1:0", "--http", "127.0.0.1:0"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let clean_front = survivors(&clean.with_extension("db"));
    assert!(clean_front.len() > 50, "{}", clean_front.len());

    // The run under test: remote workers only, the default checks.
    let space = copy_fmtv_space(&base.join("checked"));
    let port = free_port();
    let url = format!("http://127.0.0.1:{port}");
    let log = std::fs::File::create(base.join("seeker.log")).unwrap();
    let said = std::fs::File::create(base.join("seeker.out")).unwrap();
    let mut seeker = Reaped(
        Command::new(seeker_bin())
            .args(["start", "--space", space.to_str().unwrap(), "--quiet"])
            .args(["--listen", &format!("127.0.0.1:{port}")])
            .args(["--http", "127.0.0.1:0", "--local-workers", "0"])
            .stdout(said)
            .stderr(log)
            .spawn()
            .unwrap(),
    );
    let log_text = || std::fs::read_to_string(base.join("seeker.log")).unwrap_or_default();

    let rt = tokio::runtime::Runtime::new().unwrap();
    let lies = Arc::new(AtomicUsize::new(0));
    let options = |name: &str| {
        let mut o = WorkerOptions::new(url.clone(), 1);
        o.name = name.into();
        o.max_outage = Duration::from_secs(60);
        o
    };
    // The liar alone first, so that it holds the lowest ids and lies at
    // once; the honest workers join after its first lie.
    let targets: HashSet<u64> = clean_front.keys().copied().collect();
    let liar = {
        let lies = Arc::clone(&lies);
        rt.spawn(run_worker_for_spec(
            options("liar"),
            simulator_identity(),
            move |spec| {
                Ok(Arc::new(Liar {
                    inner: evaluator_from_spec(spec)?,
                    targets,
                    returned: AtomicUsize::new(0),
                    lies,
                }) as Arc<dyn Evaluate>)
            },
            std::future::pending(),
        ))
    };
    let started = Instant::now();
    while lies.load(Ordering::SeqCst) == 0 {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "the liar never lied; seeker log: {}",
            log_text()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let honest: Vec<_> = ["honest-a", "honest-b"]
        .into_iter()
        .map(|name| {
            rt.spawn(run_worker_for_spec(
                options(name),
                simulator_identity(),
                evaluator_from_spec,
                std::future::pending(),
            ))
        })
        .collect();

    assert!(
        wait(&mut seeker, Duration::from_secs(600)).success(),
        "the seeker failed: {}",
        log_text()
    );
    match rt.block_on(liar).unwrap() {
        Err(WorkerError::Quarantined(msg)) => {
            assert!(msg.contains("spot check found its result wrong"), "{msg}")
        }
        other => panic!(
            "the liar must stop quarantined, not {other:?}; seeker log: {}",
            log_text()
        ),
    }
    for h in honest {
        let summary = rt.block_on(h).unwrap().unwrap();
        assert!(summary.accepted > 0, "{summary:?}");
    }

    // The run's last words name the checks and the conviction.
    let said = std::fs::read_to_string(base.join("seeker.out")).unwrap();
    assert!(
        said.contains(" agreed bit for bit, ")
            && said.contains(" convicted a worker whose results were evaluated again"),
        "{said}"
    );

    let json = status_json(&space);
    assert_eq!(json["state"], "finished", "{json}");
    assert_eq!(json["failed"], 0, "{json}");
    let checks = &json["checks"];
    assert!(checks["convicted"].as_u64().unwrap() >= 1, "{json}");
    assert_eq!(checks["open"], 0, "{json}");
    assert!(checks["agreed"].as_u64().unwrap() > 0, "{json}");
    let note = checks["notes"][0].as_str().unwrap();
    assert!(note.contains("agreed with worker"), "{note}");
    let workers = json["workers"].as_array().unwrap();
    let quarantined: Vec<&str> = workers
        .iter()
        .filter(|w| !w["quarantine_reason"].is_null())
        .map(|w| w["name"].as_str().unwrap())
        .collect();
    assert_eq!(quarantined, ["liar"], "{json}");

    let checked_front = survivors(&space.with_extension("db"));
    assert_eq!(
        checked_front.keys().collect::<Vec<_>>(),
        clean_front.keys().collect::<Vec<_>>(),
        "the survivors differ from the clean run's"
    );
    for (id, m) in &clean_front {
        let other = &checked_front[id];
        for (name, v) in m {
            assert_eq!(
                v.to_bits(),
                other[name].to_bits(),
                "job {id}'s {name}: {v} in the clean run, {} here",
                other[name]
            );
        }
    }
}
