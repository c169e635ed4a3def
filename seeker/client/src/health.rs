//! `seeker health`: the standard gRPC health check (`grpc.health.v1.Health/
//! Check`) of a running seeker, over TLS when asked, within a deadline. It
//! is the one probe that compose, Kubernetes and Slurm all run, so the image
//! needs no other program (no Go-built `grpc-health-probe`), and a seeker
//! under TLS or mutual TLS is probed with the same files as its clients.

use std::time::Duration;

use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;

use seeker_proto::transport::{ClientTls, TlsFailure, chain, status_text};

/// What a health check found out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Health {
    /// The seeker answered SERVING.
    Serving,
    /// The seeker answered, but not SERVING (the status it gave).
    NotServing(ServingStatus),
}

/// Why a health check got no answer.
#[derive(Debug, thiserror::Error)]
pub enum HealthError {
    /// The address or the TLS files cannot be used.
    #[error("invalid seeker address `{url}`: {reason}")]
    BadUrl {
        /// The address.
        url: String,
        /// Why.
        reason: String,
    },
    /// Nothing answered, or the answer was not a health check's.
    #[error("cannot reach the seeker at {url}: {reason}")]
    Unreachable {
        /// The address.
        url: String,
        /// Why.
        reason: String,
    },
    /// The TLS handshake failed.
    #[error("tls with the seeker at {url} failed: {hint} ({reason})")]
    Tls {
        /// The address.
        url: String,
        /// What to check.
        hint: &'static str,
        /// The handshake's error.
        reason: String,
    },
    /// No answer within the deadline.
    #[error("the seeker at {url} did not answer within {secs} s")]
    Timeout {
        /// The address.
        url: String,
        /// The deadline.
        secs: f64,
    },
}

/// `addr` as a URL: a bare `host:port` (what probes usually name) gets
/// `https://` when a CA is given, `http://` otherwise.
pub fn health_url(addr: &str, tls: &ClientTls) -> String {
    if addr.contains("://") {
        addr.to_string()
    } else if tls.ca_pem.is_some() {
        format!("https://{addr}")
    } else {
        format!("http://{addr}")
    }
}

fn failed(url: &str, reason: String, presents_certificate: bool) -> HealthError {
    match TlsFailure::classify_presented(&reason, presents_certificate, url.starts_with("http://"))
    {
        Some(failure) => HealthError::Tls {
            url: url.to_string(),
            hint: failure.hint(),
            reason,
        },
        None => HealthError::Unreachable {
            url: url.to_string(),
            reason,
        },
    }
}

/// Checks the health of the whole server (service `""`) at `addr`, the
/// connection and the call together within `timeout`.
pub async fn check(addr: &str, tls: &ClientTls, timeout: Duration) -> Result<Health, HealthError> {
    let url = health_url(addr, tls);
    let endpoint =
        seeker_proto::transport::tls_endpoint(&url, tls.ca_pem.as_deref(), tls.identity.as_ref())
            .map_err(|reason| HealthError::BadUrl {
                url: url.clone(),
                reason,
            })?
            .connect_timeout(timeout)
            .timeout(timeout);
    let presents = tls.identity.is_some();
    let call = async {
        let channel = endpoint
            .connect()
            .await
            .map_err(|e| failed(&url, chain(&e), presents))?;
        let reply = HealthClient::new(channel)
            .check(HealthCheckRequest {
                service: String::new(),
            })
            .await
            .map_err(|s| failed(&url, status_text(&s), presents))?;
        Ok(
            match ServingStatus::try_from(reply.into_inner().status)
                .unwrap_or(ServingStatus::Unknown)
            {
                ServingStatus::Serving => Health::Serving,
                other => Health::NotServing(other),
            },
        )
    };
    match tokio::time::timeout(timeout, call).await {
        Ok(outcome) => outcome,
        Err(_) => Err(HealthError::Timeout {
            url,
            secs: timeout.as_secs_f64(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bare_address_gets_the_scheme_its_tls_settings_say() {
        let plain = ClientTls::default();
        assert_eq!(
            health_url("127.0.0.1:50051", &plain),
            "http://127.0.0.1:50051"
        );
        let tls = ClientTls {
            ca_pem: Some(b"ca".to_vec()),
            identity: None,
        };
        assert_eq!(health_url("seeker:50051", &tls), "https://seeker:50051");
        assert_eq!(
            health_url("http://seeker:50051", &tls),
            "http://seeker:50051"
        );
    }
}
