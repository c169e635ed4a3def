//! The control client behind `seeker status`, `seeker survivors --seeker`,
//! `seeker export --seeker` and `seeker view --seeker`: calls a running
//! seeker's control service over gRPC (over TLS, with a client certificate
//! under mutual TLS), says clearly why a call failed (unreachable, a TLS
//! handshake refused, token refused, an older seeker), and renders a status
//! for a terminal.

use std::fmt::Write as _;
use std::time::Duration;

use seeker_proto as proto;
use seeker_proto::control_service_client::ControlServiceClient;
use seeker_proto::token::{AttachToken, TokenError};

/// Why a call to a running seeker failed.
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
    /// The TLS handshake failed: an untrusted certificate on either side.
    #[error("tls with the seeker at {url} failed: {hint} ({reason})")]
    Tls {
        /// The URL.
        url: String,
        /// What to check.
        hint: &'static str,
        /// The handshake's error.
        reason: String,
    },
    /// The seeker refused the token (or its absence).
    #[error(
        "the seeker at {url} refused the request: {reason}; give its token with --token-file or {env}",
        env = seeker_proto::token::TOKEN_ENV
    )]
    Refused {
        /// The URL.
        url: String,
        /// The seeker's message.
        reason: String,
    },
    /// The seeker does not know the call: it runs an older version.
    #[error("the seeker at {url} does not offer {call} (it runs an older version): {reason}")]
    Unsupported {
        /// The URL.
        url: String,
        /// The RPC.
        call: &'static str,
        /// The seeker's message.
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

/// A connection to a running seeker's control service, sending the token on
/// every call. Clones share the connection, which reconnects by itself when
/// the seeker comes back after a restart, so a viewer polling the seeker
/// keeps one for its whole life.
#[derive(Clone)]
pub struct ControlClient {
    url: String,
    inner: Control,
    /// Whether a client certificate is presented, which tells what a
    /// connection closed at once most likely means.
    presents_certificate: bool,
}

impl std::fmt::Debug for ControlClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The token stays out of debug output.
        f.debug_struct("ControlClient")
            .field("url", &self.url)
            .finish_non_exhaustive()
    }
}

type Control = ControlServiceClient<
    tonic::service::interceptor::InterceptedService<tonic::transport::Channel, AttachToken>,
>;

use seeker_proto::transport::{ClientTls, TlsFailure, chain, status_text};

/// A connection or call that failed below gRPC: a TLS failure if its text
/// tells of one, else the seeker is not there.
fn unreachable(url: &str, reason: String, presents_certificate: bool) -> ClientError {
    match TlsFailure::classify_presented(&reason, presents_certificate, url.starts_with("http://"))
    {
        Some(failure) => ClientError::Tls {
            url: url.to_string(),
            hint: failure.hint(),
            reason,
        },
        None => ClientError::Unreachable {
            url: url.to_string(),
            reason,
        },
    }
}

impl ControlClient {
    /// Connects to the seeker at `url`, over TLS trusting `ca_pem` when given
    /// (required for `https://`). Fails when nothing answers there.
    pub async fn connect(
        url: &str,
        token: Option<&str>,
        ca_pem: Option<&[u8]>,
    ) -> Result<Self, ClientError> {
        let tls = ClientTls {
            ca_pem: ca_pem.map(<[u8]>::to_vec),
            identity: None,
        };
        Self::connect_with(url, token, &tls).await
    }

    /// Connects to the seeker at `url` with `tls`: its CA is required for
    /// `https://`, its identity is presented to a seeker that asks for a
    /// client certificate. Fails when nothing answers there or the
    /// handshake is refused.
    pub async fn connect_with(
        url: &str,
        token: Option<&str>,
        tls: &ClientTls,
    ) -> Result<Self, ClientError> {
        let endpoint = seeker_proto::transport::tls_endpoint(
            url,
            tls.ca_pem.as_deref(),
            tls.identity.as_ref(),
        )
        .map_err(|reason| ClientError::BadUrl {
            url: url.to_string(),
            reason,
        })?
        .connect_timeout(Duration::from_secs(5))
        .timeout(Duration::from_secs(30));
        let channel = endpoint
            .connect()
            .await
            .map_err(|e| unreachable(url, chain(&e), tls.identity.is_some()))?;
        let inner = ControlServiceClient::with_interceptor(channel, AttachToken::new(token)?)
            // As large as the seeker sends: a run's spec carries every file
            // of its space (survivors and results come in pages of at most
            // 4 MiB).
            .max_decoding_message_size(seeker_proto::MAX_MESSAGE_BYTES);
        Ok(Self {
            url: url.to_string(),
            inner,
            presents_certificate: tls.identity.is_some(),
        })
    }

    /// The seeker's URL.
    pub fn url(&self) -> &str {
        &self.url
    }

    fn answer_error(&self, call: &'static str, s: tonic::Status) -> ClientError {
        let url = self.url.clone();
        let text = status_text(&s);
        // Under TLS 1.3 a refused handshake can surface only with the first
        // call; a seeker under mutual TLS refuses a call without a client
        // certificate by name.
        if let Some(failure) = TlsFailure::classify_presented(
            &text,
            self.presents_certificate,
            url.starts_with("http://"),
        ) {
            return ClientError::Tls {
                url,
                hint: failure.hint(),
                reason: text,
            };
        }
        let reason = s.message().to_string();
        match s.code() {
            tonic::Code::Unauthenticated => ClientError::Refused { url, reason },
            tonic::Code::Unimplemented => ClientError::Unsupported { url, call, reason },
            // The connection broke after it was made (the seeker stopped).
            tonic::Code::Unavailable => ClientError::Unreachable { url, reason: text },
            _ => ClientError::Status {
                url,
                status: reason,
            },
        }
    }

    /// The run's status.
    pub async fn status(&self) -> Result<proto::StatusResponse, ClientError> {
        self.inner
            .clone()
            .status(proto::StatusRequest {})
            .await
            .map(tonic::Response::into_inner)
            .map_err(|s| self.answer_error("Status", s))
    }

    /// The survivors with their designs and metrics.
    pub async fn survivors(&self) -> Result<proto::SurvivorsResponse, ClientError> {
        // Page by page, each within the message limit, after the last job
        // id of the one before; a seeker without paging sends them all in
        // one page without `more`.
        let mut all = proto::SurvivorsResponse::default();
        let mut after = None;
        loop {
            let page = self.survivors_page(after).await?;
            let last = page.survivors.last().map(|s| s.job_id);
            all.survivors.extend(page.survivors);
            match last {
                Some(id) if page.more && after.is_none_or(|a| id > a) => after = Some(id),
                _ => break,
            }
        }
        Ok(all)
    }

    /// One page of the survivors, in job order, after job `after` (from
    /// the first without it), as many as the seeker's page holds; `more`
    /// says whether another may follow. A reader that writes each page as
    /// it comes holds one page at a time.
    pub async fn survivors_page(
        &self,
        after: Option<u64>,
    ) -> Result<proto::SurvivorsResponse, ClientError> {
        self.inner
            .clone()
            .survivors(proto::SurvivorsRequest {
                after_job_id: after.unwrap_or(0),
                has_after: after.is_some(),
                limit: 0,
            })
            .await
            .map(tonic::Response::into_inner)
            .map_err(|s| self.answer_error("Survivors", s))
    }

    /// The run's spec, as workers receive it.
    pub async fn spec(&self) -> Result<String, ClientError> {
        self.inner
            .clone()
            .spec(proto::SpecRequest {})
            .await
            .map(|r| r.into_inner().run_spec)
            .map_err(|s| self.answer_error("Spec", s))
    }

    /// Every recorded result, page by page.
    pub async fn results(&self) -> Result<Vec<proto::StoredResult>, ClientError> {
        let mut out = vec![];
        let mut after = None;
        loop {
            let page = self.results_page(after, 10_000).await?;
            let Some(last) = page.results.last() else {
                break;
            };
            after = Some(last.job_id);
            out.extend(page.results);
        }
        Ok(out)
    }

    /// One page of the recorded results, in job order, after job `after`
    /// (from the first without it), at most `limit` (the seeker caps it
    /// further, by count and by size); an empty page is the end.
    pub async fn results_page(
        &self,
        after: Option<u64>,
        limit: u32,
    ) -> Result<proto::ResultsResponse, ClientError> {
        self.inner
            .clone()
            .results(proto::ResultsRequest {
                after_job_id: after.unwrap_or(0),
                has_after: after.is_some(),
                limit,
            })
            .await
            .map(tonic::Response::into_inner)
            .map_err(|s| self.answer_error("Results", s))
    }
}

/// Fetches the status of the seeker at `url`, over TLS trusting `ca_pem`
/// when given (required for `https://`).
pub async fn fetch_status(
    url: &str,
    token: Option<&str>,
    ca_pem: Option<&[u8]>,
) -> Result<proto::StatusResponse, ClientError> {
    ControlClient::connect(url, token, ca_pem)
        .await?
        .status()
        .await
}

/// The survivors of a running seeker, over its control service.
pub async fn fetch_survivors(
    url: &str,
    token: Option<&str>,
    ca_pem: Option<&[u8]>,
) -> Result<proto::SurvivorsResponse, ClientError> {
    ControlClient::connect(url, token, ca_pem)
        .await?
        .survivors()
        .await
}

/// Every recorded result of a running seeker, page by page.
pub async fn fetch_results(
    url: &str,
    token: Option<&str>,
    ca_pem: Option<&[u8]>,
) -> Result<Vec<proto::StoredResult>, ClientError> {
    ControlClient::connect(url, token, ca_pem)
        .await?
        .results()
        .await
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
///
/// `live` says whether `s` came from a running seeker; one read from a
/// database alone has no rate and its workers may be long gone, which the
/// text says instead of showing a rate of zero.
pub fn render_status(s: &proto::StatusResponse, now_ms: i64, live: bool) -> String {
    let c = s.counts.unwrap_or_default();
    let total = c.pending + c.leased + c.done + c.failed + c.rejected;
    let settled = c.done + c.failed + c.rejected;
    let mut out = String::new();
    let enumerating = match (s.enumeration_complete, s.candidates) {
        (true, _) => String::new(),
        (false, _) if s.search.is_some() => " (searching)".to_string(),
        (false, 0) => " (still enumerating)".to_string(),
        (false, n) => format!(
            " (still enumerating: {} of {n} candidates in the job table)",
            c.pending + c.leased + c.done + c.failed + c.rejected
        ),
    };
    let _ = writeln!(out, "run: {}{enumerating}", state_name(s.run_state));
    let _ = writeln!(
        out,
        "jobs: {settled} / {total} settled: {} done, {} rejected, {} failed, {} leased, {} pending",
        c.done, c.rejected, c.failed, c.leased, c.pending
    );
    if live {
        let _ = writeln!(out, "rate: {:.1} jobs/s", s.rate_per_s);
    } else {
        let _ = writeln!(
            out,
            "read from the database: no rate, and the workers below may have left"
        );
    }
    if let Some(search) = &s.search {
        let _ = writeln!(out, "{}", render_search(search));
    }
    let _ = writeln!(out, "survivors: {}", s.survivors);
    if let Some(checks) = &s.checks {
        out.push_str(&render_checks(checks, live));
    }
    let _ = writeln!(out, "workers: {}", s.workers.len());
    for w in &s.workers {
        let ago_s = (now_ms - w.last_heartbeat_ms).max(0) as f64 / 1000.0;
        let _ = writeln!(
            out,
            "  #{} {} ({} thread{}), last heartbeat {ago_s:.1} s ago",
            w.worker_id,
            w.name,
            w.threads,
            if w.threads == 1 { "" } else { "s" }
        );
        if !w.quarantine_reason.is_empty() {
            let _ = writeln!(out, "    quarantined: {}", w.quarantine_reason);
        }
    }
    if !s.refused_workers.is_empty() {
        let times: u64 = s.refused_workers.iter().map(|r| r.times).sum();
        let _ = writeln!(
            out,
            "refused at registration (another evaluator than the run's): {times} time{}",
            if times == 1 { "" } else { "s" }
        );
        for r in &s.refused_workers {
            let ago_s = (now_ms - r.last_ms).max(0) as f64 / 1000.0;
            let _ = writeln!(
                out,
                "  {} ({} time{}, last {ago_s:.1} s ago): {}",
                r.name,
                r.times,
                if r.times == 1 { "" } else { "s" },
                r.reason
            );
        }
    }
    out
}

/// The spot checks' lines of a status: what is checked (known only to a
/// running seeker), the verdicts so far, and what each mismatch found.
pub fn render_checks(c: &proto::SpotCheckStatus, live: bool) -> String {
    let mut out = String::new();
    let policy = if !live {
        String::new()
    } else if c.share == 0.0 && !c.front {
        " (off)".to_string()
    } else {
        let share = format!("{:.3} % of results", c.share * 100.0);
        if c.front {
            format!(" ({share} and every one that entered the front)")
        } else {
            format!(" ({share})")
        }
    };
    let _ = writeln!(
        out,
        "spot checks{policy}: {} chosen, {} agreed bit for bit, {} open ({} disputed), {} convicted, {} unresolved, {} unchecked",
        c.chosen, c.agreed, c.open, c.disputed, c.convicted, c.unresolved, c.unchecked
    );
    for note in &c.notes {
        let _ = writeln!(out, "  mismatch: {note}");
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
        "candidates": (s.candidates > 0).then_some(s.candidates),
        "search": s.search.as_ref().map(|g| serde_json::json!({
            "strategy": g.strategy,
            "budget": g.budget,
            "proposed": g.proposed,
            "generations": g.generations,
            "hypervolume": g.hypervolume.iter().map(|p| [p.evaluations as f64, p.hypervolume]).collect::<Vec<_>>(),
        })),
        "workers": s.workers.iter().map(|w| serde_json::json!({
            "worker_id": w.worker_id,
            "name": w.name,
            "threads": w.threads,
            "last_heartbeat_ms": w.last_heartbeat_ms,
            "quarantine_reason": (!w.quarantine_reason.is_empty()).then_some(&w.quarantine_reason),
        })).collect::<Vec<_>>(),
        "checks": s.checks.as_ref().map(|c| serde_json::json!({
            "share": c.share,
            "front": c.front,
            "chosen": c.chosen,
            "agreed": c.agreed,
            "open": c.open,
            "disputed": c.disputed,
            "convicted": c.convicted,
            "unresolved": c.unresolved,
            "unchecked": c.unchecked,
            "notes": c.notes,
        })),
        "refused_workers": s.refused_workers.iter().map(|r| serde_json::json!({
            "name": r.name,
            "reason": r.reason,
            "times": r.times,
            "last_ms": r.last_ms,
        })).collect::<Vec<_>>(),
    })
    .to_string()
}

/// One line for `seeker status`.
pub fn render_search(s: &seeker_proto::SearchStatus) -> String {
    let hv = match s.hypervolume.last() {
        Some(p) => format!(
            ", hypervolume {:.4} after {} evaluations (first generation's scale)",
            p.hypervolume, p.evaluations
        ),
        None => String::new(),
    };
    format!(
        "search: {}, {} of {} evaluations proposed, {} generations{hv}",
        s.strategy, s.proposed, s.budget, s.generations
    )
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
                quarantine_reason: "its result for job 3 lacks metric `x`".into(),
            }],
            enumeration_complete: true,
            candidates: 20,
            search: None,
            refused_workers: vec![proto::RefusedWorker {
                name: "node-b".into(),
                reason: "the worker evaluates with \"bench\", this run with \"sim-core\"".into(),
                times: 3,
                last_ms: 9_000,
            }],
            checks: Some(proto::SpotCheckStatus {
                share: 0.01,
                front: true,
                chosen: 9,
                agreed: 6,
                open: 2,
                disputed: 1,
                convicted: 1,
                unresolved: 0,
                unchecked: 0,
                notes: vec!["job 4: worker 2's result differed".into()],
            }),
        };
        let text = render_status(&s, 10_000, true);
        assert!(
            text.contains("spot checks (1.000 % of results and every one that entered the front): 9 chosen, 6 agreed bit for bit, 2 open (1 disputed), 1 convicted, 0 unresolved, 0 unchecked\n  mismatch: job 4: worker 2's result differed\n"),
            "{text}"
        );
        assert!(!render_status(&s, 10_000, false).contains("(1.000 %"));
        assert!(
            text.contains("refused at registration (another evaluator than the run's): 3 times\n  node-b (3 times, last 1.0 s ago): the worker evaluates with \"bench\""),
            "{text}"
        );
        let json: serde_json::Value = serde_json::from_str(&status_json(&s)).unwrap();
        assert_eq!(json["refused_workers"][0]["times"], 3);
        assert_eq!(json["checks"]["convicted"], 1);
        // 10 + 1 + 2 = 13 settled of 5 + 2 + 10 + 1 + 2 = 20; heartbeat 1.5 s ago.
        assert!(text.contains("run: running\n"), "{text}");
        assert!(text.contains("jobs: 13 / 20 settled"), "{text}");
        assert!(text.contains("survivors: 3"), "{text}");
        assert!(
            text.contains("#7 node-a:41 (4 threads), last heartbeat 1.5 s ago"),
            "{text}"
        );
        assert!(
            text.contains("    quarantined: its result for job 3 lacks metric `x`\n"),
            "{text}"
        );
    }
}
