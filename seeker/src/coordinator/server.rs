//! Serving a coordinator: the worker and control services, gRPC health
//! checking and server reflection (so grpcurl works), all behind the token
//! check, optionally over TLS (rustls), plus the lease sweeper, on a listener
//! the caller binds (port 0 in tests) until the caller's shutdown future
//! completes.

use std::future::Future;
use std::path::Path;
use std::sync::Arc;

use tokio::net::TcpListener;
use tokio_stream::StreamExt as _;
use tokio_stream::wrappers::TcpListenerStream;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Identity, Server, ServerTlsConfig};

use super::Coordinator;
use super::auth::TokenCheck;
use super::idle::IdleTimeout;
use super::services::{ControlSvc, WorkerSvc};
use crate::proto;
use crate::proto::control_service_server::ControlServiceServer;
use crate::proto::worker_service_server::WorkerServiceServer;
use crate::store::Store;

/// Why serving stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The transport failed.
    #[error("grpc server failed: {0}")]
    Transport(#[from] tonic::transport::Error),
    /// The TLS certificate or key could not be read or used.
    #[error("cannot set up TLS: {0}")]
    Tls(String),
    /// The reflection service could not be built from the descriptor set.
    #[error("cannot build the reflection service: {0}")]
    Reflection(#[from] tonic_reflection::server::Error),
}

/// The largest message accepted: a completion of 10,000 results with a few
/// metrics each is about 1 MB; 16 MiB leaves room without inviting abuse.
pub(crate) const MAX_MESSAGE_BYTES: usize = 16 * 1024 * 1024;

/// The seeker's TLS certificate (chain) and private key, PEM encoded.
#[derive(Clone)]
pub struct TlsIdentity {
    /// The certificate chain.
    pub cert_pem: Vec<u8>,
    /// The private key.
    pub key_pem: Vec<u8>,
}

impl std::fmt::Debug for TlsIdentity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Never print the key.
        f.debug_struct("TlsIdentity")
            .field("cert_pem_bytes", &self.cert_pem.len())
            .finish_non_exhaustive()
    }
}

impl TlsIdentity {
    /// Reads the certificate and key files.
    pub fn from_files(cert: &Path, key: &Path) -> Result<Self, ServeError> {
        let read = |p: &Path| {
            std::fs::read(p)
                .map_err(|e| ServeError::Tls(format!("cannot read {}: {e}", p.display())))
        };
        Ok(Self {
            cert_pem: read(cert)?,
            key_pem: read(key)?,
        })
    }
}

/// How the seeker serves.
#[derive(Debug, Clone, Default)]
pub struct ServeOptions {
    /// The shared token required on every RPC, if any.
    pub token: Option<String>,
    /// Serve over TLS with this identity; plaintext when `None`.
    pub tls: Option<TlsIdentity>,
}

/// Serves `core` on `listener` until `shutdown` completes, checking `token`
/// on every RPC when it is `Some`, in plaintext. The lease sweeper runs
/// alongside and stops with the server.
pub async fn serve<S: Store>(
    listener: TcpListener,
    core: Arc<Coordinator<S>>,
    token: Option<String>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    serve_with(listener, core, ServeOptions { token, tls: None }, shutdown).await
}

/// Serves `core` on `listener` with `options` until `shutdown` completes.
pub async fn serve_with<S: Store>(
    listener: TcpListener,
    core: Arc<Coordinator<S>>,
    options: ServeOptions,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    // HTTP/2 pings at a third of the idle timeout: a live client answers
    // them, so only a connection that has gone silent reaches the timeout
    // (`idle.rs`).
    let idle = core.config().idle_timeout;
    let mut builder = Server::builder()
        .http2_keepalive_interval(Some(idle / 3))
        .http2_keepalive_timeout(Some(idle / 3));
    if let Some(tls) = &options.tls {
        let identity = Identity::from_pem(&tls.cert_pem, &tls.key_pem);
        builder = builder
            .tls_config(ServerTlsConfig::new().identity(identity))
            .map_err(|e| ServeError::Tls(e.to_string()))?;
    }
    let token = options.token;
    let (health, health_service) = tonic_health::server::health_reporter();
    health
        .set_serving::<WorkerServiceServer<WorkerSvc<S>>>()
        .await;
    health
        .set_serving::<ControlServiceServer<ControlSvc<S>>>()
        .await;

    let reflection_v1 = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(proto::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()?;
    let reflection_v1alpha = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(proto::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1alpha()?;

    let worker = WorkerServiceServer::new(WorkerSvc {
        core: Arc::clone(&core),
    })
    .max_decoding_message_size(MAX_MESSAGE_BYTES)
    .max_encoding_message_size(MAX_MESSAGE_BYTES);
    let control = ControlServiceServer::new(ControlSvc {
        core: Arc::clone(&core),
    })
    .max_encoding_message_size(MAX_MESSAGE_BYTES);

    let sweeper = {
        let core = Arc::clone(&core);
        tokio::spawn(async move {
            let mut ticker = tokio::time::interval(core.config().sweep_interval);
            loop {
                ticker.tick().await;
                if let Err(e) = core.sweep().await {
                    tracing::error!(error = %e, "sweeping expired leases failed");
                }
            }
        })
    };

    // Every service but health checking needs the token. Health stays open
    // because orchestrators' probes (Kubernetes, grpc-health-probe in
    // compose) cannot send one, and it tells nothing beyond "serving".
    let check = TokenCheck::new(token.as_deref());
    let result = builder
        .add_service(health_service)
        .add_service(InterceptedService::new(reflection_v1, check.clone()))
        .add_service(InterceptedService::new(reflection_v1alpha, check.clone()))
        .add_service(InterceptedService::new(worker, check.clone()))
        .add_service(InterceptedService::new(control, check))
        .serve_with_incoming_shutdown(
            TcpListenerStream::new(listener).map(move |s| s.map(|s| IdleTimeout::new(s, idle))),
            shutdown,
        )
        .await;
    sweeper.abort();
    result?;
    Ok(())
}
