//! A run's identity follows its inputs, not where they lie: the same space
//! folder moved elsewhere, or named by another path, is the same run; a
//! changed file makes another run.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::path::{Path, PathBuf};

use seeker_model::spec::RunSpec;

fn examples() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples"))
}

const SPACE: &str = r#"
vehicle = "fmtv.toml"
powertrain = "series"

[variables]
axle_ratio = [9.0, 9.8]

[[tests]]
name = "on_road"
kind = "mission"
mission = "mission-onroad.toml"
duration_s = 300

[objectives]
criteria = ["on_road.equivalent_fuel_gal:min", "on_road.powertrain_mass_increase_kg:min"]
"#;

fn write_space(dir: &Path) -> PathBuf {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).unwrap();
    for f in ["fmtv.toml", "mission-onroad.toml"] {
        std::fs::copy(examples().join(f), dir.join(f)).unwrap();
    }
    let path = dir.join("space.toml");
    std::fs::write(&path, SPACE).unwrap();
    path
}

fn digest(space: &Path) -> String {
    RunSpec::prepare(space).unwrap().0.digest()
}

#[test]
fn a_moved_space_folder_is_the_same_run_and_a_changed_file_is_not() {
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("run-identity");
    let a = write_space(&tmp.join("a"));
    let b = write_space(&tmp.join("elsewhere/b"));
    let da = digest(&a);
    assert!(da.starts_with("sha256:") && da.len() == 7 + 64, "{da}");
    assert_eq!(da, digest(&b), "the same files in another folder");

    // Named through another path to the same folder.
    let dotted = tmp.join("elsewhere/../a/space.toml");
    assert_eq!(da, digest(&dotted), "the same folder named another way");

    // One changed value in a file the space names is another run.
    let vehicle = tmp.join("a/fmtv.toml");
    let text = std::fs::read_to_string(&vehicle).unwrap();
    std::fs::write(&vehicle, format!("{text}\n# edited\n")).unwrap();
    assert_ne!(da, digest(&a), "an edited vehicle file");
    std::fs::remove_dir_all(&tmp).unwrap();
}
