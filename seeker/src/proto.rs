//! The generated gRPC types and services of `proto/seeker.proto` (package
//! `seeker.v1`), and the encoded descriptor set for server reflection.

#![allow(clippy::all, missing_docs)]

tonic::include_proto!("seeker.v1");

/// The encoded `FileDescriptorSet` of `seeker.proto`, served by reflection so
/// that grpcurl and other generic clients can discover the services.
pub const FILE_DESCRIPTOR_SET: &[u8] = tonic::include_file_descriptor_set!("seeker_descriptor");
