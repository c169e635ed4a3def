//! The Seeker's wire: the generated gRPC types and services of
//! `seeker.proto` (package `seeker.v1`), the encoded descriptor set for
//! server reflection, and the transport both ends share (TLS files and
//! endpoints, the shared token's loading and sending).
//!
//! This crate depends on tonic and prost only, so that everything that
//! speaks the protocol (the coordinator, the worker, the control client)
//! agrees on it without pulling in anything else.

pub mod flag_file;
pub mod token;
pub mod transport;

#[allow(clippy::all, clippy::unwrap_used, clippy::expect_used, missing_docs)]
mod generated {
    tonic::include_proto!("seeker.v1");
}

pub use generated::*;

/// The largest message either end accepts: a completion of 10,000 results
/// with a few metrics each is about 1 MB; 16 MiB leaves room without
/// inviting abuse.
pub const MAX_MESSAGE_BYTES: usize = 16 * 1024 * 1024;

/// The encoded `FileDescriptorSet` of `seeker.proto`, served by reflection so
/// that grpcurl and other generic clients can discover the services.
pub const FILE_DESCRIPTOR_SET: &[u8] = tonic::include_file_descriptor_set!("seeker_descriptor");
