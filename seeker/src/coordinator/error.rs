//! The coordinator's error type and its single mapping to gRPC statuses. A
//! client learns what it did wrong and what to do; database internals are
//! written to the seeker's log and never sent over the wire.

use tonic::{Code, Status};

use crate::store::StoreError;

/// What can go wrong serving a request.
#[derive(Debug, thiserror::Error)]
pub enum SeekerError {
    /// The request is malformed: the message says which field and why.
    #[error("{0}")]
    InvalidArgument(String),
    /// The request names a lease the caller no longer holds.
    #[error("{0}")]
    NotLeased(String),
    /// The worker id was never registered with this run.
    #[error("unknown worker id {0}: register first")]
    UnknownWorker(u64),
    /// The request conflicts with the run's state (e.g. resuming a cancelled run).
    #[error("{0}")]
    RunState(String),
    /// The database holds no run.
    #[error("the seeker has no run to serve")]
    NoRun,
    /// The store failed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The task serving the request stopped before it finished (it
    /// panicked, or the runtime is shutting down).
    #[error("the task serving the request stopped: {0}")]
    Task(String),
}

impl From<SeekerError> for Status {
    fn from(err: SeekerError) -> Self {
        match err {
            SeekerError::InvalidArgument(msg) => Status::new(Code::InvalidArgument, msg),
            SeekerError::NotLeased(msg) => Status::new(Code::FailedPrecondition, msg),
            e @ SeekerError::UnknownWorker(_) => Status::new(Code::NotFound, e.to_string()),
            SeekerError::RunState(msg) => Status::new(Code::FailedPrecondition, msg),
            e @ SeekerError::NoRun => Status::new(Code::FailedPrecondition, e.to_string()),
            SeekerError::Store(e) => {
                // The detail may name tables, SQL or file paths: log it here,
                // tell the client only that the fault is on the seeker's side.
                tracing::error!(error = %e, "store failure while serving a request");
                Status::new(
                    Code::Internal,
                    "internal error in the seeker's database; see the seeker's log",
                )
            }
            SeekerError::Task(e) => {
                tracing::error!(error = %e, "a request's task stopped before it finished");
                Status::new(
                    Code::Internal,
                    "the seeker could not finish the request; send it again",
                )
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn store_errors_do_not_leak_to_clients() {
        let err = SeekerError::Store(StoreError::Corrupt(
            "table jobs row 7 design json: eof".into(),
        ));
        let status = Status::from(err);
        assert_eq!(status.code(), Code::Internal);
        assert!(!status.message().contains("jobs"), "{}", status.message());
        assert!(!status.message().contains("json"), "{}", status.message());
    }

    #[test]
    fn client_errors_keep_their_message_and_code() {
        let status = Status::from(SeekerError::InvalidArgument(
            "metric `fuel_l` is NaN".into(),
        ));
        assert_eq!(status.code(), Code::InvalidArgument);
        assert_eq!(status.message(), "metric `fuel_l` is NaN");
        let status = Status::from(SeekerError::UnknownWorker(42));
        assert_eq!(status.code(), Code::NotFound);
        assert_eq!(status.message(), "unknown worker id 42: register first");
    }
}
