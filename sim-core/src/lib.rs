//! sim-core: the pure, deterministic simulator of heavy-duty trucks.
//!
//! Everything here is a function of its inputs: no I/O, no async, no global
//! state. Cycles and component maps come in as data, parameters are validated
//! when a component is built, and the per-step loops cannot fail afterwards.
//! Quantities are SI and carry their unit in their name (`speed_mps`,
//! `power_w`); conversion to mph, hp and gallons happens at the edges.

pub mod accel;
pub mod attainable;
pub mod bekker;
pub mod control;
pub mod conventional;
pub mod converter;
pub mod cycle;
pub mod drive;
pub mod engine;
pub mod error;
pub mod genset;
pub mod machine;
pub mod map;
pub mod mission;
pub mod optimal;
pub mod powertrain;
pub mod ress;
pub mod series;
pub mod soils;
pub mod solve;
pub mod spec;
pub mod terrain;
pub mod vehicle;
pub mod willans;

pub use engine::{Engine, EngineMapData};
pub use error::ParamError;
