//! Serving as a standby: a `seeker start --standby` whose run another seeker
//! owns listens on its port all the same, so that probes and workers can
//! tell it apart from an absent seeker. gRPC health answers NOT_SERVING for
//! the server and for both services; every other call is refused with
//! UNAVAILABLE and a message saying that this seeker is a standby and where
//! the owner serves, which a worker given several seeker addresses takes as
//! its cue to try the next one. When the standby takes the run over, the
//! caller stops this server and serves the coordinator on the same socket.

use std::future::Future;
use std::sync::{Arc, RwLock};
use std::time::Duration;

use tokio::net::TcpListener;
use tokio_stream::StreamExt as _;
use tokio_stream::wrappers::TcpListenerStream;
use tonic::Status;
use tonic::service::Routes;
use tonic::service::interceptor::InterceptedService;
use tonic_health::ServingStatus;

use super::idle::IdleTimeout;
use super::server::{Guard, ServeError, ServeOptions, server_builder};
use seeker_proto as proto;

/// What a standby tells every caller but health checks; the caller keeps it
/// current (the owner it names can change while the standby waits).
pub type Refusal = Arc<RwLock<String>>;

/// The refusal text for an owner serving at `owner_address`.
pub fn refusal_text(owner_address: &str) -> String {
    format!(
        "this seeker is a standby and does not own the run; the owner serves {owner_address}: try another seeker address"
    )
}

/// Serves the standby's answers on `listener` until `shutdown` completes.
/// The refusal carries no more than the owner's address, which every worker
/// is configured with anyway, so like health it needs no token; under
/// mutual TLS health asks for a client certificate as the owner's does.
pub async fn serve_standby(
    listener: TcpListener,
    options: ServeOptions,
    idle: Duration,
    refusal: Refusal,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    let builder = server_builder(&options)?;
    let mut builder = builder
        .http2_keepalive_interval(Some(idle / 3))
        .http2_keepalive_timeout(Some(idle / 3));
    let (health, health_service) = tonic_health::server::health_reporter();
    for service in [
        "",
        proto::worker_service_server::SERVICE_NAME,
        proto::control_service_server::SERVICE_NAME,
    ] {
        health
            .set_service_status(service, ServingStatus::NotServing)
            .await;
    }
    let require_cert = options.tls.is_some() && options.client_ca_pem.is_some();
    let health_check = Guard {
        require_cert,
        token: None,
    };
    let routes = Routes::new(InterceptedService::new(health_service, health_check));
    let refuse = move || {
        let text = refusal.read().unwrap_or_else(|e| e.into_inner()).clone();
        async move { Status::unavailable(text).into_http::<axum::body::Body>() }
    };
    let routes = Routes::from(routes.into_axum_router().fallback(refuse));
    builder
        .add_routes(routes)
        .serve_with_incoming_shutdown(
            TcpListenerStream::new(listener).map(move |s| s.map(|s| IdleTimeout::new(s, idle))),
            shutdown,
        )
        .await?;
    Ok(())
}
