//! Digests the sources that compute a result, this crate's `src/` (the
//! spec, the evaluator, the metrics) and sim-core's (the simulator), into
//! `SEEKER_MODEL_DIGEST` (`seeker_model::MODEL_DIGEST`), so that a run can
//! tell a worker built from other model code from its own. It reads only
//! source files, at build time: sim-core and this crate stay free of I/O.

use std::path::{Path, PathBuf};

fn main() {
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    // sim-core is a path dependency two folders up (the workspace layout
    // the layout test holds).
    let roots = [
        ("seeker-model", manifest.join("src")),
        ("sim-core", manifest.join("../../sim-core/src")),
    ];
    let mut h = Fnv::new();
    for (name, root) in &roots {
        println!("cargo::rerun-if-changed={}", root.display());
        let mut files = Vec::new();
        if let Err(e) = collect(root, &mut files) {
            println!("cargo::error=cannot list {}: {e}", root.display());
            return;
        }
        files.sort();
        for f in &files {
            let rel = f.strip_prefix(root).unwrap_or(f);
            h.part(format!("{name}/{}", rel.to_string_lossy().replace('\\', "/")).as_bytes());
            match std::fs::read(f) {
                Ok(bytes) => h.part(&bytes),
                Err(e) => {
                    println!("cargo::error=cannot read {}: {e}", f.display());
                    return;
                }
            }
        }
    }
    println!("cargo::rustc-env=SEEKER_MODEL_DIGEST=fnv1a64:{:016x}", h.0);
}

/// FNV-1a over length-prefixed parts, so that no two different trees hash
/// the same stream: an identity against mistakes (another checkout, another
/// version), not against a forger, which is what spot checks are for.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }

    fn part(&mut self, bytes: &[u8]) {
        for b in (bytes.len() as u64).to_le_bytes().iter().chain(bytes) {
            self.0 ^= u64::from(*b);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
}

fn collect(dir: &Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.is_dir() {
            collect(&path, out)?;
        } else {
            out.push(path);
        }
    }
    Ok(())
}
