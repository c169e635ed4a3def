//! Serving a coordinator: the worker and control services, gRPC health
//! checking and server reflection (so grpcurl works), all behind the token
//! check, optionally over TLS (rustls, with client certificates under mutual
//! TLS), plus the lease sweeper, on a listener the caller binds (port 0 in
//! tests) until the caller's shutdown future completes.

use std::future::Future;
use std::sync::Arc;

use tokio::net::TcpListener;
use tokio_stream::StreamExt as _;
use tokio_stream::wrappers::TcpListenerStream;
use tonic::service::Interceptor;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Identity, Server, ServerTlsConfig};
use tonic::{Request, Status};

use super::Coordinator;
use super::auth::TokenCheck;
use super::idle::IdleTimeout;
use super::services::{ControlSvc, WorkerSvc};
use seeker_proto as proto;
use seeker_proto::MAX_MESSAGE_BYTES;
use seeker_proto::control_service_server::ControlServiceServer;
use seeker_proto::transport::TlsIdentity;
use seeker_proto::worker_service_server::WorkerServiceServer;
use seeker_store::Store;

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

/// How the seeker serves.
#[derive(Debug, Clone, Default)]
pub struct ServeOptions {
    /// The shared token required on every RPC, if any.
    pub token: Option<String>,
    /// Serve over TLS with this identity; plaintext when `None`.
    pub tls: Option<TlsIdentity>,
    /// With `tls`, require every client to present a certificate signed by
    /// this CA (PEM): mutual TLS.
    pub client_ca_pem: Option<Vec<u8>>,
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
    serve_with(
        listener,
        core,
        ServeOptions {
            token,
            ..ServeOptions::default()
        },
        shutdown,
    )
    .await
}

/// What a client without a certificate is told by a seeker under mutual
/// TLS. Clients recognize its words (see `seeker_proto::transport::TlsFailure`).
pub(crate) const CLIENT_CERT_REQUIRED: &str =
    "client certificate required: this seeker runs mutual tls";

/// The check in front of every service: under mutual TLS a client
/// certificate (already verified against the client CA by the handshake),
/// then the token where one is required.
#[derive(Clone, Debug)]
pub(super) struct Guard {
    pub(super) require_cert: bool,
    pub(super) token: Option<TokenCheck>,
}

impl Interceptor for Guard {
    fn call(&mut self, request: Request<()>) -> Result<Request<()>, Status> {
        if self.require_cert && request.peer_certs().is_none_or(|certs| certs.is_empty()) {
            return Err(Status::unauthenticated(CLIENT_CERT_REQUIRED));
        }
        match &mut self.token {
            Some(token) => token.call(request),
            None => Ok(request),
        }
    }
}

/// A server builder with the TLS of `options`: rustls reads the
/// certificate, the key and the client CA here, so a file that cannot be
/// used is an error before anything is served.
pub(super) fn server_builder(options: &ServeOptions) -> Result<Server, ServeError> {
    let mut builder = Server::builder();
    match (&options.tls, &options.client_ca_pem) {
        (Some(tls), client_ca) => {
            let identity = Identity::from_pem(&tls.cert_pem, &tls.key_pem);
            let mut config = ServerTlsConfig::new().identity(identity);
            if let Some(ca) = client_ca {
                // A certificate that is presented must be signed by the CA,
                // or the handshake fails; one that is missing is refused by
                // `Guard` on every call instead. Under TLS 1.3 a handshake
                // refused for a missing certificate reaches the client only
                // as a closed connection, racing its first request; a
                // refused call says exactly what is missing.
                config = config
                    .client_ca_root(Certificate::from_pem(ca))
                    .client_auth_optional(true);
            }
            builder = builder
                .tls_config(config)
                .map_err(|e| ServeError::Tls(seeker_proto::transport::chain(&e)))?;
        }
        (None, Some(_)) => {
            return Err(ServeError::Tls(
                "a client CA needs a server certificate and key to serve TLS".into(),
            ));
        }
        (None, None) => {}
    }
    Ok(builder)
}

/// Checks that the TLS files of `options` can be served, so that a caller
/// can refuse them before it opens a database or binds a port.
pub fn check_tls(options: &ServeOptions) -> Result<(), ServeError> {
    server_builder(options).map(|_| ())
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
    let mut builder = server_builder(&options)?
        .http2_keepalive_interval(Some(idle / 3))
        .http2_keepalive_timeout(Some(idle / 3));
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
    // because orchestrators' probes (`seeker health` in compose, Kubernetes
    // and Slurm) carry no token, and it tells nothing beyond "serving".
    // Under mutual TLS the probe presents a client certificate like any
    // other client: the handshake comes before any service.
    let require_cert = options.tls.is_some() && options.client_ca_pem.is_some();
    let check = Guard {
        require_cert,
        token: Some(TokenCheck::new(token.as_deref())),
    };
    let health_check = Guard {
        require_cert,
        token: None,
    };
    let result = builder
        .add_service(InterceptedService::new(health_service, health_check))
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
