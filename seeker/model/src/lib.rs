//! The Seeker's model of a design study, with no async and no database:
//! the design variables and their units, the metrics, the input files
//! (vehicles, component maps, cycles, missions) read and validated at the
//! edge and handed to `sim-core` as data, the space and its enumeration,
//! the evaluator that turns one design into metrics, and the run spec a
//! worker receives.
//!
//! Results are converted to the engineering units users expect (mph, hp,
//! gallons) only here, never in `sim-core`.

pub mod assumptions;
pub mod cycle_io;
pub mod design;
pub mod evaluate;
pub mod files;
pub mod host;
pub mod inputs;
pub mod job;
pub mod metrics;
pub mod parse;
pub mod ranges;
pub mod search_progress;
pub mod simulate;
pub mod space;
pub mod spec;
pub mod units;

/// The digest of the sources that compute a result, seeker-model's and
/// sim-core's, taken by `build.rs`: two builds agree on it exactly when
/// they compute results from the same code.
pub const MODEL_DIGEST: &str = env!("SEEKER_MODEL_DIGEST");
