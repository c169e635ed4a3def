//! The seeker library: everything the `seeker` binary does, callable from tests.
//!
//! Input files (vehicles, component maps, cycles) are read and validated here,
//! at the edge, and handed to `sim-core` as data; results are converted to the
//! engineering units users expect (mph, hp, gallons) only here too.

pub mod design;
pub mod evaluate;
pub mod inputs;
pub mod metrics;
pub mod simulate;
pub mod space;
pub mod terrain_cmd;
pub mod units;
pub mod viewer;
