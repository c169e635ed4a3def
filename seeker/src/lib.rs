//! The `seeker` binary's library: one module per command beside the
//! assembly of a run (`run`: the job table, the coordinator, local workers,
//! the viewer and the ownership of the run put together), callable from the
//! tests. Everything else lives in the crates it assembles: `seeker-model`,
//! `seeker-store`, `seeker-coordinator`, `seeker-client` and `seeker-viewer`.

#[doc(hidden)]
pub use seeker_client::logging::stderr_line as __stderr_line;

/// `eprintln!` for what the commands tell a person on standard error: a
/// reader that went away (`2>&1 | head`, a `less` quit early) is ignored
/// instead of ending the process with a panic, so a run goes on without it.
#[macro_export]
macro_rules! say {
    () => {
        $crate::__stderr_line("")
    };
    ($($arg:tt)*) => {
        $crate::__stderr_line(&format!($($arg)*))
    };
}

pub mod cycle_cmd;
pub mod export;
pub mod filter_cmd;
pub mod owner_status;
pub mod results;
pub mod retry;
pub mod run;
pub mod search_run;
pub mod standby_view;
pub mod terrain_cmd;
