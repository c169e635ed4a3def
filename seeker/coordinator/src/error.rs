//! The coordinator's error type and its single mapping to gRPC statuses. A
//! client learns what it did wrong and what to do; database internals are
//! written to the seeker's log and never sent over the wire, and no message
//! is longer than [`MAX_STATUS_MESSAGE_BYTES`], whatever the client sent.

use std::borrow::Cow;

use tonic::{Code, Status};

use seeker_store::StoreError;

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
    /// The worker is quarantined: its results did not fit the run.
    #[error("worker {worker_id} is quarantined and gets no more jobs: {reason}")]
    Quarantined {
        /// The worker.
        worker_id: u64,
        /// Why.
        reason: String,
    },
    /// The caller sends a call more often than its budget allows.
    #[error("{0}")]
    TooFrequent(String),
    /// The worker evaluates with another evaluator than the run's: the
    /// message says what differs.
    #[error("{0}")]
    OtherEvaluator(String),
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

/// The longest message a status carries, in bytes: a message quoting a
/// client's input (a metric name of 5 MB) must not send it back whole.
pub const MAX_STATUS_MESSAGE_BYTES: usize = 1024;

/// `text` cut to at most `max` bytes at a character boundary, with a marker
/// saying how much was cut.
pub fn clip(text: &str, max: usize) -> Cow<'_, str> {
    if text.len() <= max {
        return Cow::Borrowed(text);
    }
    let mut end = max;
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    Cow::Owned(format!(
        "{}... ({} more bytes cut)",
        &text[..end],
        text.len() - end
    ))
}

impl From<SeekerError> for Status {
    fn from(err: SeekerError) -> Self {
        let status = status_of(err);
        match clip(status.message(), MAX_STATUS_MESSAGE_BYTES) {
            Cow::Borrowed(_) => status,
            Cow::Owned(short) => Status::new(status.code(), short),
        }
    }
}

/// The code and message of each error, before the length bound.
fn status_of(err: SeekerError) -> Status {
    match err {
        SeekerError::InvalidArgument(msg) => Status::new(Code::InvalidArgument, msg),
        SeekerError::NotLeased(msg) => Status::new(Code::FailedPrecondition, msg),
        e @ SeekerError::UnknownWorker(_) => Status::new(Code::NotFound, e.to_string()),
        SeekerError::RunState(msg) => Status::new(Code::FailedPrecondition, msg),
        SeekerError::OtherEvaluator(msg) => Status::new(Code::FailedPrecondition, msg),
        SeekerError::TooFrequent(msg) => Status::new(Code::ResourceExhausted, msg),
        e @ SeekerError::Quarantined { .. } => Status::new(Code::PermissionDenied, e.to_string()),
        e @ SeekerError::NoRun => Status::new(Code::FailedPrecondition, e.to_string()),
        // An id past the database's range is the caller's mistake, not
        // a fault of the seeker: say so, and log nothing.
        SeekerError::Store(e @ StoreError::IdOutOfRange(_)) => {
            Status::new(Code::InvalidArgument, e.to_string())
        }
        // A seeker whose run another has taken over: the worker should
        // ask the seeker that owns it now.
        SeekerError::Store(e @ StoreError::Fenced { .. }) => {
            tracing::warn!(error = %e, "a write was refused: this seeker no longer owns the run");
            Status::new(
                Code::Unavailable,
                "this seeker no longer owns the run: try another seeker address",
            )
        }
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

    #[test]
    fn an_out_of_range_id_from_the_store_is_invalid_argument() {
        let status = Status::from(SeekerError::Store(StoreError::IdOutOfRange(u64::MAX)));
        assert_eq!(status.code(), Code::InvalidArgument);
        assert_eq!(
            status.message(),
            "id 18446744073709551615 is out of range: ids are at most 9223372036854775807"
        );
    }

    #[test]
    fn a_fenced_write_sends_the_worker_to_another_seeker() {
        let status = Status::from(SeekerError::Store(StoreError::Fenced { epoch: 3 }));
        assert_eq!(status.code(), Code::Unavailable);
        assert!(
            status.message().contains("no longer owns the run"),
            "{}",
            status.message()
        );
    }

    #[test]
    fn a_huge_message_is_cut_with_a_marker() {
        let name = "é".repeat(2_500_000);
        let status = Status::from(SeekerError::InvalidArgument(format!("metric `{name}`")));
        assert!(status.message().len() <= MAX_STATUS_MESSAGE_BYTES + 40);
        assert!(
            status.message().ends_with(" more bytes cut)"),
            "{}",
            &status.message()[status.message().len() - 40..]
        );
        assert_eq!(clip("short", 10), "short");
        // A cut never splits a character: 3 bytes into "é" (2 bytes each)
        // leaves one whole "é".
        assert_eq!(clip("ééé", 3), "é... (4 more bytes cut)");
    }
}
