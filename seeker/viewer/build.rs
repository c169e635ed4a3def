//! Checks the viewer's vendored plotly.js against its pinned SHA-256, so a
//! changed or truncated copy fails the build instead of the page.

#[path = "src/vendor_check.rs"]
mod vendor_check;

fn main() -> Result<(), String> {
    vendor_check::check_plotly()
}
