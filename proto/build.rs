//! Compiles `seeker.proto` into Rust with protox, a pure-Rust protobuf
//! compiler, so no `protoc` is needed, and writes the encoded descriptor set
//! that server reflection serves.

use prost::Message;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=seeker.proto");
    let fds = protox::compile(["seeker.proto"], ["."])?;
    let out_dir = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out_dir.join("seeker_descriptor.bin"), fds.encode_to_vec())?;
    tonic_prost_build::configure().compile_fds(fds)?;
    Ok(())
}
