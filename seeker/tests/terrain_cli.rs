//! Runs the `seeker terrain` binary and checks what it prints.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::path::PathBuf;
use std::process::{Command, Output};

fn seeker(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_seeker"))
        .env_remove("RUST_BACKTRACE")
        .env_remove("RUST_LIB_BACKTRACE")
        .args(args)
        .output()
        .expect("the seeker binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Writes a soil file into a fresh directory under the target dir.
fn soil_file(test: &str, text: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(test);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("soil.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// n = 1 so the hand arithmetic below stays short.
const LINEAR_SOIL: &str = r#"
name = "linear"
sinkage_exponent = 1.0
kc_n_per_m_pow_n_plus_1 = 20000.0
kphi_n_per_m_pow_n_plus_2 = 800000.0
cohesion_pa = 1000.0
friction_angle_deg = 30.0
shear_deformation_modulus_m = 0.02
unit_weight_n_per_m3 = 15000.0
"#;

fn field(json: &serde_json::Value, name: &str) -> f64 {
    json[name]
        .as_f64()
        .unwrap_or_else(|| panic!("no number {name} in {json}"))
}

fn close(actual: f64, expected: f64, tol: f64) {
    assert!(
        (actual - expected).abs() <= tol,
        "got {actual}, expected {expected} ± {tol}"
    );
}

#[test]
fn user_soil_rigid_wheel_json_matches_hand_values() {
    let path = soil_file("linear", LINEAR_SOIL);
    let out = seeker(&[
        "terrain",
        "--soil-file",
        path.to_str().unwrap(),
        "--wheel-load-n",
        "10000",
        "--width-m",
        "0.5",
        "--diameter-m",
        "1.0",
        "--slip",
        "0.2",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(json["soil"], "linear");
    assert!(json["tire_mode"].is_null());
    // kc/b + kφ = 20 000/0.5 + 800 000 = 840 000 N/m³.
    // z₀ = [3 × 10 000 / (2 × (20 000 + 400 000) × √1)]^(2/3) = 0.035 714^(2/3) = 0.108 450 m.
    close(field(&json, "sinkage_m"), 0.108450, 1e-6);
    // R_c = 0.5 × 840 000 × 0.108 450² / 2 = 2469.88 N.
    close(field(&json, "compaction_resistance_n"), 2469.88, 0.01);
    // α = acos(1 − 0.216 90) = 38.455°, K_c = 22.1717, K_γ = 58.9534 (φ 30°);
    // R_b = 0.5 × sin 68.455° / (2 sin 38.455° cos 30°) × (2 × 0.108 45 × 1000 × 22.1717
    //       + 15 000 × 0.108 45² × 58.9534) + l₀ terms
    //     = 0.5 × 0.930 13 / (2 × 0.621 89 × 0.866 03) × 15 209.6 + 0.247 + 3.570
    //     = 6566.77 + 3.82 = 6570.58 N.
    close(field(&json, "bulldozing_resistance_n"), 6570.58, 0.01);
    close(field(&json, "motion_resistance_n"), 2469.88 + 6570.58, 0.02);
    // Contact arc l = 0.5 × 0.671 16 = 0.335 58 m; F_max = 0.5 × 0.335 58 × 1000
    // + 10 000 tan 30° = 167.79 + 5773.50 = 5941.29 N.
    close(field(&json, "max_thrust_n"), 5941.29, 0.01);
    // i l / K = 0.2 × 0.335 58 / 0.02 = 3.3558; F = 5941.29 × [1 − (1 − e^−3.3558)/3.3558]
    // = 5941.29 × 0.712 40 = 4232.59 N; drawbar pull 4232.59 − 9040.46 = −4807.87 N.
    close(field(&json, "thrust_n"), 4232.59, 0.01);
    close(field(&json, "drawbar_pull_n"), -4807.87, 0.02);
    assert_eq!(json["immobilized"], true);
    let reason = json["immobilized_reason"].as_str().unwrap();
    assert!(
        reason.contains("does not exceed motion resistance"),
        "{reason}"
    );
}

#[test]
fn lowering_tire_pressure_frees_an_fmtv_wheel_in_dry_sand() {
    // One of six wheels of a 15 800 kg truck: 15 800 × 9.81 / 6 = 25 833 N.
    let run = |kpa: &str| {
        let out = seeker(&[
            "terrain",
            "--soil",
            "dry_sand",
            "--wheel-load-n",
            "25833",
            "--width-m",
            "0.395",
            "--diameter-m",
            "1.18",
            "--inflation-kpa",
            kpa,
            "--carcass-kpa",
            "30",
            "--section-height-m",
            "0.336",
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        stdout(&out)
    };
    let high = run("480");
    assert!(high.contains("tire mode:               rigid"), "{high}");
    assert!(high.contains("immobilized:             yes"), "{high}");
    let low = run("100");
    assert!(low.contains("tire mode:               elastic"), "{low}");
    assert!(low.contains("immobilized:             no"), "{low}");
    // Elastic mode presses with inflation plus carcass pressure, 130 kPa.
    assert!(low.contains("ground pressure:         130.0 kPa"), "{low}");
    for line in [
        "sinkage:",
        "total motion resistance:",
        "maximum thrust:",
        "drawbar pull:",
    ] {
        assert!(low.contains(line), "missing {line} in {low}");
    }
}

#[test]
fn a_track_reports_without_bulldozing() {
    // 77 000 N on 3 m × 0.5 m of LETE sand: p = 51 333 Pa;
    // k = 102 000/0.5 + 5 301 000 = 5 505 000, z = (51 333/5 505 000)^(1/0.79)
    // = 0.009 325^1.2658 = 0.002 70 m.
    let out = seeker(&[
        "terrain",
        "--soil",
        "lete_sand",
        "--track-load-n",
        "77000",
        "--track-length-m",
        "3",
        "--width-m",
        "0.5",
        "--clearance-m",
        "0.4",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(json["element"], "track");
    close(field(&json, "sinkage_m"), 0.00270, 2e-5);
    assert_eq!(field(&json, "bulldozing_resistance_n"), 0.0);
    assert_eq!(json["immobilized"], false);
}

#[test]
fn bad_input_is_refused_with_a_clear_message() {
    let out = seeker(&[
        "terrain",
        "--soil",
        "mud",
        "--wheel-load-n",
        "1000",
        "--width-m",
        "0.3",
        "--diameter-m",
        "1",
    ]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("unknown soil \"mud\"") && err.contains("lete_sand"),
        "{err}"
    );

    let out = seeker(&[
        "terrain",
        "--soil",
        "dry_sand",
        "--wheel-load-n",
        "1000",
        "--width-m",
        "0.3",
        "--diameter-m",
        "1",
        "--slip",
        "1.5",
    ]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--slip"), "{}", stderr(&out));

    let path = soil_file(
        "misspelt",
        &LINEAR_SOIL.replace("cohesion_pa", "cohesion_kpa"),
    );
    let out = seeker(&[
        "terrain",
        "--soil-file",
        path.to_str().unwrap(),
        "--wheel-load-n",
        "1000",
        "--width-m",
        "0.3",
        "--diameter-m",
        "1",
    ]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("cannot parse soil file"),
        "{}",
        stderr(&out)
    );

    // Neither a wheel nor a track: clap refuses before the library runs.
    let out = seeker(&["terrain", "--soil", "dry_sand", "--width-m", "0.3"]);
    assert!(!out.status.success());
}
