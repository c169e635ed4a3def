//! The `seeker` binary's library: one module per command beside the
//! assembly of a run (`run`: the job table, the coordinator, local workers,
//! the viewer and the ownership of the run put together), callable from the
//! tests. Everything else lives in the crates it assembles: `seeker-model`,
//! `seeker-store`, `seeker-coordinator`, `seeker-client` and `seeker-viewer`.

pub mod cycle_cmd;
pub mod filter_cmd;
pub mod owner_status;
pub mod results;
pub mod retry;
pub mod run;
pub mod search_run;
pub mod standby_view;
pub mod terrain_cmd;
