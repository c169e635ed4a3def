//! What the command-line tests of `seeker start` share: the small space
//! they run.

use std::path::{Path, PathBuf};

/// The two-candidate space the `start` tests run (the example FMTV at two
/// axle ratios, one 20 % grade test), written with its vehicle file into
/// `dir`.
pub fn write_space(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
    std::fs::copy(examples.join("fmtv.toml"), dir.join("fmtv.toml")).unwrap();
    let path = dir.join("space.toml");
    std::fs::write(
        &path,
        r#"
vehicle = "fmtv.toml"
powertrain = "series"

[variables]
axle_ratio = [9.0, 10.6]

[[tests]]
name = "grade20"
kind = "accel"
grade_pct = 20

[objectives]
criteria = ["grade20.top_speed_mph:max", "grade20.distance_10s_m:max"]
"#,
    )
    .unwrap();
    path
}
