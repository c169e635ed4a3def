//! The control client behind `seeker status --seeker URL`: fetches a running
//! seeker's status over gRPC and renders it for a terminal.

use std::fmt::Write as _;
use std::time::Duration;

use super::auth::{AttachToken, TokenError};
use crate::proto;
use crate::proto::control_service_client::ControlServiceClient;

/// Why the status could not be fetched.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The URL is not usable.
    #[error("invalid seeker url `{url}`: {reason}")]
    BadUrl {
        /// The URL.
        url: String,
        /// Why.
        reason: String,
    },
    /// The token cannot be sent.
    #[error(transparent)]
    Token(#[from] TokenError),
    /// No seeker answered.
    #[error("cannot reach the seeker at {url}: {reason}")]
    Unreachable {
        /// The URL.
        url: String,
        /// Why.
        reason: String,
    },
    /// The seeker answered with an error.
    #[error("the seeker at {url} answered: {status}")]
    Status {
        /// The URL.
        url: String,
        /// Its message.
        status: String,
    },
}

/// Fetches the status of the seeker at `url`, over TLS trusting `ca_pem`
/// when given (required for `https://`).
pub async fn fetch_status(
    url: &str,
    token: Option<&str>,
    ca_pem: Option<&[u8]>,
) -> Result<proto::StatusResponse, ClientError> {
    let mut client = control_client(url, token, ca_pem).await?;
    client
        .status(proto::StatusRequest {})
        .await
        .map(tonic::Response::into_inner)
        .map_err(|s| ClientError::Status {
            url: url.to_string(),
            status: s.message().to_string(),
        })
}

type Control = ControlServiceClient<
    tonic::service::interceptor::InterceptedService<tonic::transport::Channel, AttachToken>,
>;

async fn control_client(
    url: &str,
    token: Option<&str>,
    ca_pem: Option<&[u8]>,
) -> Result<Control, ClientError> {
    let endpoint = crate::worker::tls_endpoint(url, ca_pem)
        .map_err(|reason| ClientError::BadUrl {
            url: url.to_string(),
            reason,
        })?
        .connect_timeout(Duration::from_secs(5))
        .timeout(Duration::from_secs(30));
    let channel = endpoint
        .connect()
        .await
        .map_err(|e| ClientError::Unreachable {
            url: url.to_string(),
            reason: e.to_string(),
        })?;
    Ok(ControlServiceClient::with_interceptor(
        channel,
        AttachToken::new(token)?,
    ))
}

/// The survivors of a running seeker, over its control service.
pub async fn fetch_survivors(
    url: &str,
    token: Option<&str>,
    ca_pem: Option<&[u8]>,
) -> Result<proto::SurvivorsResponse, ClientError> {
    let mut client = control_client(url, token, ca_pem).await?;
    client
        .survivors(proto::SurvivorsRequest {})
        .await
        .map(tonic::Response::into_inner)
        .map_err(|s| ClientError::Status {
            url: url.to_string(),
            status: s.message().to_string(),
        })
}

/// Every recorded result of a running seeker, page by page.
pub async fn fetch_results(
    url: &str,
    token: Option<&str>,
    ca_pem: Option<&[u8]>,
) -> Result<Vec<proto::StoredResult>, ClientError> {
    let mut client = control_client(url, token, ca_pem).await?;
    let mut out = vec![];
    let mut after = None;
    loop {
        let page = client
            .results(proto::ResultsRequest {
                after_job_id: after.unwrap_or(0),
                has_after: after.is_some(),
                limit: 10_000,
            })
            .await
            .map(tonic::Response::into_inner)
            .map_err(|s| ClientError::Status {
                url: url.to_string(),
                status: s.message().to_string(),
            })?;
        let Some(last) = page.results.last() else {
            break;
        };
        after = Some(last.job_id);
        out.extend(page.results);
    }
    Ok(out)
}

fn state_name(state: i32) -> &'static str {
    match proto::RunState::try_from(state) {
        Ok(proto::RunState::Running) => "running",
        Ok(proto::RunState::Paused) => "paused",
        Ok(proto::RunState::Cancelled) => "cancelled",
        Ok(proto::RunState::Finished) => "finished",
        _ => "unknown",
    }
}

/// Renders a status for a terminal; `now_ms` dates the workers' heartbeats.
pub fn render_status(s: &proto::StatusResponse, now_ms: i64) -> String {
    let c = s.counts.unwrap_or_default();
    let total = c.pending + c.leased + c.done + c.failed + c.rejected;
    let settled = c.done + c.failed + c.rejected;
    let mut out = String::new();
    let enumerating = if s.enumeration_complete {
        ""
    } else {
        " (still enumerating)"
    };
    let _ = writeln!(out, "run: {}{enumerating}", state_name(s.run_state));
    let _ = writeln!(
        out,
        "jobs: {settled} / {total} settled: {} done, {} rejected, {} failed, {} leased, {} pending",
        c.done, c.rejected, c.failed, c.leased, c.pending
    );
    let _ = writeln!(out, "rate: {:.1} jobs/s", s.rate_per_s);
    let _ = writeln!(out, "survivors: {}", s.survivors);
    let _ = writeln!(out, "workers: {}", s.workers.len());
    for w in &s.workers {
        let ago_s = (now_ms - w.last_heartbeat_ms).max(0) as f64 / 1000.0;
        let _ = writeln!(
            out,
            "  #{} {} ({} threads), last heartbeat {ago_s:.1} s ago",
            w.worker_id, w.name, w.threads
        );
    }
    out
}

/// A status as one JSON object with stable snake_case names.
pub fn status_json(s: &proto::StatusResponse) -> String {
    let c = s.counts.unwrap_or_default();
    serde_json::json!({
        "state": state_name(s.run_state),
        "pending": c.pending,
        "leased": c.leased,
        "done": c.done,
        "failed": c.failed,
        "rejected": c.rejected,
        "survivors": s.survivors,
        "rate_per_s": s.rate_per_s,
        "enumeration_complete": s.enumeration_complete,
        "workers": s.workers.iter().map(|w| serde_json::json!({
            "worker_id": w.worker_id,
            "name": w.name,
            "threads": w.threads,
            "last_heartbeat_ms": w.last_heartbeat_ms,
        })).collect::<Vec<_>>(),
    })
    .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_counts_and_heartbeat_ages() {
        let s = proto::StatusResponse {
            run_state: proto::RunState::Running as i32,
            counts: Some(proto::Counts {
                pending: 5,
                leased: 2,
                done: 10,
                failed: 1,
                rejected: 2,
            }),
            survivors: 3,
            rate_per_s: 12.5,
            workers: vec![proto::WorkerInfo {
                worker_id: 7,
                name: "node-a:41".into(),
                threads: 4,
                last_heartbeat_ms: 8_500,
            }],
            enumeration_complete: true,
        };
        let text = render_status(&s, 10_000);
        // 10 + 1 + 2 = 13 settled of 5 + 2 + 10 + 1 + 2 = 20; heartbeat 1.5 s ago.
        assert!(text.contains("run: running\n"), "{text}");
        assert!(text.contains("jobs: 13 / 20 settled"), "{text}");
        assert!(text.contains("survivors: 3"), "{text}");
        assert!(
            text.contains("#7 node-a:41 (4 threads), last heartbeat 1.5 s ago"),
            "{text}"
        );
    }
}
