//! What a job is, independently of the wire and the database: a candidate's
//! design, the tests it runs, the metrics it produces, and the `Evaluate`
//! trait a worker calls to turn the one into the other.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use seeker_proto as proto;

/// One value of a design variable: a number, or a categorical choice such as
/// the storage type ("ultracapacitor", "nimh").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum DesignValue {
    /// A numeric value, in the unit the space declares for the variable.
    Number(f64),
    /// A categorical value.
    Text(String),
}

/// A candidate's design: variable name to value. A `BTreeMap` so that its
/// JSON form, and so everything derived from it, is deterministic.
pub type Design = BTreeMap<String, DesignValue>;

/// A job's results: metric name to value.
pub type Metrics = BTreeMap<String, f64>;

/// One leased job as a worker's evaluator sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct JobSpec {
    /// The job's id in the run's job table.
    pub job_id: u64,
    /// The lease the worker holds the job under.
    pub lease_id: String,
    /// The candidate's design.
    pub design: Design,
    /// The names of the tests to run, in order.
    pub tests: Vec<String>,
}

/// Evaluates one candidate: runs its tests and returns its metrics, or a
/// message saying why it could not be evaluated (the coordinator counts that
/// as a failed attempt). Implementations must be deterministic in the job's
/// design so results do not depend on which worker ran them.
pub trait Evaluate: Send + Sync + 'static {
    /// Evaluates `job`.
    fn evaluate(&self, job: &JobSpec) -> Result<Metrics, String>;

    /// What this evaluator is, as the worker declares it at registration:
    /// [`simulator_identity`] or [`bench_identity`]. Required, so that no
    /// evaluator passes for the simulator by default.
    fn identity(&self) -> Identity;
}

/// What an evaluator is (its kind and model), in the wire form a worker
/// declares at registration.
pub use proto::Evaluator as Identity;

/// The kind of the real evaluator: the simulator, `sim-core`.
pub const SIMULATOR_KIND: &str = "sim-core";

/// The kind of the benchmark evaluators, which invent their metrics.
pub const BENCH_KIND: &str = "bench";

/// The model a result of this build is computed by: seeker-model's version
/// and the digest of its sources and sim-core's
/// ([`crate::MODEL_DIGEST`]), so that a worker built from another checkout
/// is told apart from one built from the seeker's.
pub fn model_identity() -> String {
    format!(
        "seeker-model {} with sim-core {}",
        env!("CARGO_PKG_VERSION"),
        crate::MODEL_DIGEST
    )
}

/// The identity of this build's simulator.
pub fn simulator_identity() -> Identity {
    Identity {
        kind: SIMULATOR_KIND.to_string(),
        model: model_identity(),
    }
}

/// The identity of this build's benchmark evaluators.
pub fn bench_identity() -> Identity {
    Identity {
        kind: BENCH_KIND.to_string(),
        model: model_identity(),
    }
}

/// The longest part of a worker's declared identity quoted back in a
/// refusal, in characters: the field is the peer's to fill.
const MAX_QUOTED_IDENTITY_CHARS: usize = 200;

fn quoted(s: &str) -> String {
    let cut: String = s.chars().take(MAX_QUOTED_IDENTITY_CHARS).collect();
    if cut.len() < s.len() {
        format!("{cut:?}...")
    } else {
        format!("{cut:?}")
    }
}

/// How a worker's declared evaluator differs from the run's, or `None`
/// when it is the run's own: the reason a registration is refused, in
/// words an operator can act on.
pub fn identity_difference(run: &Identity, worker: Option<&Identity>) -> Option<String> {
    let Some(worker) = worker else {
        return Some(format!(
            "the worker does not say what it evaluates with (a build older than the seeker's); this run evaluates with {} ({}): build the worker from the seeker's version",
            run.kind, run.model
        ));
    };
    if worker.kind != run.kind {
        let how = if run.kind == BENCH_KIND {
            "this run admits only bench workers (`worker --bench-eval`)".to_string()
        } else if worker.kind == BENCH_KIND {
            "a bench worker (`worker --bench-eval`) invents its metrics and joins only a run started with `seeker start --evaluator bench`".to_string()
        } else {
            "the worker and the seeker must evaluate with the same evaluator".to_string()
        };
        return Some(format!(
            "the worker evaluates with {}, this run with {}: {how}",
            quoted(&worker.kind),
            quoted(&run.kind)
        ));
    }
    if worker.model != run.model {
        return Some(format!(
            "the worker's model is {}, this run's is {}: build the worker from the same version as the seeker that started the run",
            quoted(&worker.model),
            quoted(&run.model)
        ));
    }
    None
}

/// Converts a design to its wire form.
pub fn design_to_proto(design: &Design) -> std::collections::HashMap<String, proto::DesignValue> {
    design
        .iter()
        .map(|(name, value)| {
            let kind = match value {
                DesignValue::Number(x) => proto::design_value::Kind::Number(*x),
                DesignValue::Text(s) => proto::design_value::Kind::Text(s.clone()),
            };
            (name.clone(), proto::DesignValue { kind: Some(kind) })
        })
        .collect()
}

/// Converts a design from its wire form, refusing a value with neither a
/// number nor a text (a malformed message).
pub fn design_from_proto(
    design: &std::collections::HashMap<String, proto::DesignValue>,
) -> Result<Design, String> {
    design
        .iter()
        .map(|(name, value)| match &value.kind {
            Some(proto::design_value::Kind::Number(x)) => {
                Ok((name.clone(), DesignValue::Number(*x)))
            }
            Some(proto::design_value::Kind::Text(s)) => {
                Ok((name.clone(), DesignValue::Text(s.clone())))
            }
            None => Err(format!("design variable `{name}` has no value")),
        })
        .collect()
}

impl JobSpec {
    /// Builds a job from its wire form.
    pub fn from_proto(job: &proto::Job) -> Result<Self, String> {
        Ok(Self {
            job_id: job.job_id,
            lease_id: job.lease_id.clone(),
            design: design_from_proto(&job.design)?,
            tests: job.tests.clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn design_round_trips_through_proto_and_json() {
        let mut design = Design::new();
        design.insert("axle_ratio".into(), DesignValue::Number(9.4));
        design.insert("storage".into(), DesignValue::Text("nimh".into()));
        let back = design_from_proto(&design_to_proto(&design)).expect("valid design");
        assert_eq!(back, design);
        let json = serde_json::to_string(&design).expect("serializable");
        assert_eq!(json, r#"{"axle_ratio":9.4,"storage":"nimh"}"#);
        let parsed: Design = serde_json::from_str(&json).expect("parsable");
        assert_eq!(parsed, design);
    }

    #[test]
    fn a_value_without_kind_is_refused() {
        let mut wire = std::collections::HashMap::new();
        wire.insert("axle_ratio".to_string(), proto::DesignValue { kind: None });
        let err = design_from_proto(&wire).expect_err("must be refused");
        assert!(err.contains("axle_ratio"), "{err}");
    }
}
