//! Compiles `proto/seeker.proto` (at the repository root) into Rust with
//! protox, a pure-Rust protobuf compiler, so no `protoc` is needed, and writes
//! the encoded descriptor set that server reflection serves; and checks the
//! viewer's vendored plotly.js against its pinned SHA-256.

use prost::Message;

#[path = "src/viewer/vendor_check.rs"]
mod vendor_check;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=../proto");
    let fds = protox::compile(["../proto/seeker.proto"], ["../proto"])?;
    let out_dir = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out_dir.join("seeker_descriptor.bin"), fds.encode_to_vec())?;
    tonic_prost_build::configure().compile_fds(fds)?;
    vendor_check::check_plotly()?;
    Ok(())
}
