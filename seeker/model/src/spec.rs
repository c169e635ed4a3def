//! The run spec: what a worker needs to evaluate a run's jobs (the space
//! and every file it names, so a worker on another machine needs no shared
//! files), the run's identity digest, and the evaluators a worker builds
//! from a spec it received (the space's own, and the benchmark ones).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::evaluate::{Evaluator, SetupError};
use crate::files::{Bundle, Disk, Files, Kind, Recording};
use crate::job::{DesignValue, Evaluate, JobSpec, Metrics};
use crate::space::{Space, SpaceError};

/// Why a spec could not be made or read.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error(transparent)]
    Space(#[from] SpaceError),
    #[error(transparent)]
    Setup(#[from] SetupError),
    #[error("the run spec from {origin} is not readable: {reason}")]
    Unreadable { origin: String, reason: String },
}

/// What a worker needs to evaluate a run's jobs: the space and every file it
/// names, so that a worker on another machine needs no shared files.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunSpec {
    pub space_path: PathBuf,
    pub space_text: String,
    pub files: Bundle,
}

impl RunSpec {
    /// Reads the space and all its files, checking everything a worker will
    /// need, and returns the spec with an evaluator built from it.
    pub fn prepare(space_path: &Path) -> Result<(RunSpec, Space, Evaluator), SpecError> {
        let space_text = Disk
            .read(space_path, Kind::SPACE)
            .map_err(|e| SpecError::Setup(SetupError::Input(e)))?;
        let space = Space::parse(space_path, &space_text)?;
        let recording = Recording::new(Disk);
        let evaluator = Evaluator::from_files(&space, &recording)?;
        Ok((
            RunSpec {
                space_path: space_path.to_path_buf(),
                space_text,
                files: recording.into_bundle(),
            },
            space,
            evaluator,
        ))
    }

    /// The space and evaluator a worker builds from a spec it received.
    pub fn evaluator(&self) -> Result<(Space, Evaluator), SpecError> {
        let space = Space::parse(&self.space_path, &self.space_text)?;
        let evaluator = Evaluator::from_files(&space, &self.files)?;
        Ok((space, evaluator))
    }
}

/// The default database of a space: `NAME.db` beside `NAME.toml`.
pub fn default_db(space: &Path) -> String {
    let stem = space
        .file_stem()
        .map_or("space".into(), |s| s.to_string_lossy().into_owned());
    let dir = space.parent().unwrap_or(Path::new("."));
    format!("sqlite://{}", dir.join(format!("{stem}.db")).display())
}

impl RunSpec {
    /// The run's identity: SHA-256 over the space's text and every file it
    /// names, each path taken relative to the space's folder. A restart can
    /// so tell its own run from another's, and a space folder that was
    /// moved or named by another path is still the same run, while a
    /// changed file is not.
    pub fn digest(&self) -> String {
        use sha2::Digest as _;
        let base = self.space_path.parent().unwrap_or(Path::new(""));
        let mut h = sha2::Sha256::new();
        // Each part is length-prefixed, so no two different lists of parts
        // hash the same bytes.
        let mut part = |bytes: &[u8]| {
            h.update((bytes.len() as u64).to_le_bytes());
            h.update(bytes);
        };
        part(self.space_text.as_bytes());
        for (name, content) in self.files.relative_to(base) {
            part(name.as_bytes());
            part(content.as_bytes());
        }
        let bytes = h.finalize();
        let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
        format!("sha256:{hex}")
    }
}

/// The identity runs were stored under before `RunSpec::digest`: FNV-1a
/// over the spec's JSON, paths included. Still accepted, so that a run
/// begun by an older seeker resumes from the same command.
pub fn legacy_digest(spec_json: &str) -> String {
    format!("fnv1a64:{:016x}", fnv1a(spec_json, 0xcbf2_9ce4_8422_2325))
}

/// Every metric name a space's results carry: each test's metrics, named
/// `test.metric`.
pub fn result_metric_names(space: &Space) -> Vec<String> {
    let hybrid = space.powertrain == crate::design::PowertrainKind::Series;
    let mut names = vec![];
    for t in &space.tests {
        let accel = matches!(t.kind, crate::space::TestKind::Accel { .. });
        for m in crate::metrics::metric_names(accel, hybrid) {
            names.push(format!("{}.{m}", t.name));
        }
    }
    names.sort();
    names
}

/// The space a run's spec (as `seeker start` records it and workers receive
/// it) describes; `origin` says where the spec came from, for errors.
pub fn space_from_spec(text: &str, origin: &str) -> Result<Space, SpecError> {
    let spec: RunSpec = serde_json::from_str(text).map_err(|e| SpecError::Unreadable {
        origin: origin.to_string(),
        reason: e.to_string(),
    })?;
    Space::parse(&spec.space_path, &spec.space_text).map_err(|e| SpecError::Unreadable {
        origin: origin.to_string(),
        reason: e.to_string(),
    })
}

/// Runs a space's evaluator on a worker's jobs.
pub struct SpaceEval(pub Evaluator);

impl Evaluate for SpaceEval {
    fn evaluate(&self, job: &JobSpec) -> Result<Metrics, String> {
        let design: Vec<(&str, crate::design::Value)> = job
            .design
            .iter()
            .map(|(k, v)| (k.as_str(), v.clone()))
            .collect();
        self.0.evaluate(&design)
    }

    fn identity(&self) -> crate::job::Identity {
        crate::job::simulator_identity()
    }
}

/// The evaluator a worker makes from the spec it received at registration.
pub fn evaluator_from_spec(spec: &str) -> Result<Arc<dyn Evaluate>, String> {
    let spec: RunSpec =
        serde_json::from_str(spec).map_err(|e| format!("the run's spec is not readable: {e}"))?;
    let (_, evaluator) = spec.evaluator().map_err(|e| e.to_string())?;
    Ok(Arc::new(SpaceEval(evaluator)))
}

/// The benchmark evaluator a `worker --bench-eval` makes from the spec it
/// received: [`BenchEval`] for a run without a space (the
/// coordinator benchmark's), [`SpaceBenchEval`] for a space's run.
pub fn bench_evaluator_from_spec(spec: &str) -> Result<Arc<dyn Evaluate>, String> {
    if spec.is_empty() {
        return Ok(Arc::new(BenchEval));
    }
    let spec: RunSpec =
        serde_json::from_str(spec).map_err(|e| format!("the run's spec is not readable: {e}"))?;
    let space = Space::parse(&spec.space_path, &spec.space_text).map_err(|e| e.to_string())?;
    Ok(Arc::new(SpaceBenchEval::new(&space)))
}

/// A benchmark evaluator for a space's run, never the default: it returns
/// every metric the space's tests declare, without simulating, so that the
/// seeker's whole path (constraints, the archive, the stored survivors) is
/// measured at a scale the simulator would take hours for. The flags
/// (`can_move`, `reached_30mph`, `reached_50mph`) are 1, so constraints on
/// them admit the candidate; every other metric is a pseudo-random value in
/// [0, 1) from a hash of the design and the metric's name.
#[derive(Debug, Clone)]
pub struct SpaceBenchEval {
    names: Vec<String>,
}

impl SpaceBenchEval {
    pub fn new(space: &Space) -> Self {
        Self {
            names: result_metric_names(space),
        }
    }
}

impl Evaluate for SpaceBenchEval {
    fn evaluate(&self, job: &JobSpec) -> Result<Metrics, String> {
        let design = serde_json::to_string(&job.design).map_err(|e| e.to_string())?;
        let flags = [".can_move", ".reached_30mph", ".reached_50mph"];
        Ok(self
            .names
            .iter()
            .map(|name| {
                let value = if flags.iter().any(|f| name.ends_with(f)) {
                    1.0
                } else {
                    let h = fnv1a(&design, fnv1a(name, 0xcbf2_9ce4_8422_2325));
                    // The top 53 bits, as a fraction.
                    (h >> 11) as f64 / (1u64 << 53) as f64
                };
                (name.clone(), value)
            })
            .collect())
    }

    fn identity(&self) -> crate::job::Identity {
        crate::job::bench_identity()
    }
}

fn fnv1a(text: &str, seed: u64) -> u64 {
    let mut h = seed;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// The benchmark evaluator: a trivially cheap, deterministic function of the
/// design values, never the default. Its metrics are `bench_sum` (the sum of
/// the numeric values) and `bench_len` (the total length of the text values),
/// so a run set up for it declares exactly those two metrics.
#[derive(Debug, Clone, Copy, Default)]
pub struct BenchEval;

/// The metric names `BenchEval` produces.
pub const BENCH_METRICS: [&str; 2] = ["bench_len", "bench_sum"];

impl Evaluate for BenchEval {
    fn evaluate(&self, job: &JobSpec) -> Result<Metrics, String> {
        let mut sum = 0.0;
        let mut len = 0usize;
        for value in job.design.values() {
            match value {
                DesignValue::Number(x) => sum += x,
                DesignValue::Text(s) => len += s.chars().count(),
            }
        }
        let mut m = Metrics::new();
        m.insert("bench_sum".to_string(), sum);
        m.insert("bench_len".to_string(), len as f64);
        Ok(m)
    }

    fn identity(&self) -> crate::job::Identity {
        crate::job::bench_identity()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::Design;

    #[test]
    fn bench_eval_is_a_deterministic_function_of_the_design() {
        let mut design = Design::new();
        design.insert("a".into(), DesignValue::Number(1.5));
        design.insert("b".into(), DesignValue::Number(2.0));
        design.insert("storage".into(), DesignValue::Text("nimh".into()));
        let job = JobSpec {
            job_id: 3,
            lease_id: "l".into(),
            design,
            tests: vec![],
        };
        let m = BenchEval.evaluate(&job).expect("bench eval");
        // 1.5 + 2.0 = 3.5; "nimh" has 4 characters.
        assert_eq!(m.get("bench_sum"), Some(&3.5));
        assert_eq!(m.get("bench_len"), Some(&4.0));
        assert_eq!(
            m.keys().map(String::as_str).collect::<Vec<_>>(),
            BENCH_METRICS
        );
    }
}
