//! The Seeker's clients, everything a worker process runs: the worker loop
//! and its pool of evaluation threads, the control client (status,
//! survivors, results, cancel), the health check, and the logging and
//! shutdown signal both binaries share. It depends on the wire and the
//! model only, so a worker carries no database, HTTP server or viewer.

pub mod control;
pub mod health;
pub mod logging;
pub mod shutdown;
pub mod worker;
