//! The build-time check of the vendored plotly.js
//! (`assets/vendor/plotly.min.js`, see `assets/vendor/README.md`):
//! `build.rs` includes this file and fails the build when the file's SHA-256
//! is not the pinned one, so that a changed, truncated or swapped copy is a
//! build error rather than a page that breaks in the browser.

use sha2::Digest as _;

/// Where the vendored file is, from the crate's root (the build script's
/// working directory).
pub const PLOTLY_PATH: &str = "src/assets/vendor/plotly.min.js";

/// The SHA-256 of `plotly.min.js` from the npm package
/// `plotly.js-dist-min@3.0.1`.
pub const PLOTLY_SHA256: &str = "a32e817bb121e9e89016ce4cee85ee3f1c66f6a6c95c4b53a5f488f77756d7a4";

/// Checks the vendored plotly.js against [`PLOTLY_SHA256`], and tells cargo
/// to run the check again whenever the file changes.
pub fn check_plotly() -> Result<(), String> {
    println!("cargo:rerun-if-changed={PLOTLY_PATH}");
    let bytes =
        std::fs::read(PLOTLY_PATH).map_err(|e| format!("cannot read {PLOTLY_PATH}: {e}"))?;
    let hex: String = sha2::Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    if hex != PLOTLY_SHA256 {
        return Err(format!(
            "{PLOTLY_PATH} has SHA-256 {hex}, but the pinned plotly.js 3.0.1 has {PLOTLY_SHA256}: \
             restore the file from the npm package plotly.js-dist-min@3.0.1, or pin the new \
             version's checksum in seeker/viewer/src/vendor_check.rs"
        ));
    }
    Ok(())
}
