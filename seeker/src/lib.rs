//! The seeker library: everything the `seeker` binary does, callable from tests.
//!
//! Input files (vehicles, component maps, cycles) are read and validated here,
//! at the edge, and handed to `sim-core` as data; results are converted to the
//! engineering units users expect (mph, hp, gallons) only here too.

pub mod assumptions;
pub mod coordinator;
pub mod cycle_cmd;
pub mod cycle_io;
pub mod design;
pub mod evaluate;
pub mod files;
pub mod filter_cmd;
pub mod health;
pub mod inputs;
pub mod job;
pub mod logging;
pub mod metrics;
pub mod proto;
pub mod ranges;
pub mod results;
pub mod retry;
pub mod run;
pub mod search_run;
pub mod shutdown;
pub mod simulate;
pub mod space;
pub mod store;
pub mod terrain_cmd;
pub mod tls;
pub mod units;
pub mod view_source;
pub mod viewer;
pub mod worker;
