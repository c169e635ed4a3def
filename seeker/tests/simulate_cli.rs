//! Runs `seeker simulate` as a user would and checks what it prints and
//! writes.

use std::path::PathBuf;
use std::process::{Command, Output};

fn seeker(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_seeker"))
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .args(args)
        .output()
        .expect("the seeker binary runs")
}

fn shared_cycle(name: &str) -> String {
    format!(
        "{}/../data/cycles/{name}.csv",
        env!("CARGO_MANIFEST_DIR")
    )
}

fn json(o: &Output) -> serde_json::Value {
    assert!(
        o.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("one JSON object")
}

#[test]
fn a_hybrid_cycle_run_prints_every_metric_with_its_unit_in_the_name() {
    let cycle = shared_cycle("manhattan");
    let out = seeker(&[
        "simulate",
        "--vehicle",
        "examples/fmtv.toml",
        "--powertrain",
        "series",
        "--cycle",
        &cycle,
        "--json",
    ]);
    let v = json(&out);
    for key in [
        "fuel_gal",
        "fuel_gal_per_h",
        "recovery_potential_pct",
        "max_speed_error_mph",
        "rms_speed_error_mph",
        "distance_error_pct",
        "powertrain_mass_increase_kg",
        "net_electricity_kwh",
        "equivalent_gal_per_h",
        "energy_recovered_pct",
        "soe_range_used_pct",
        "tmtsf",
        "motor_over_rated_time_pct",
        "soe_initial",
        "soe_final",
        "distance_mi",
    ] {
        assert!(
            v[key].as_f64().is_some_and(f64::is_finite),
            "{key} missing or not finite in {v}"
        );
    }
    // Manhattan is 2.066 mi (the shared data's README); the hybrid follows it.
    assert!((v["distance_mi"].as_f64().unwrap() - 2.066).abs() < 0.005);
    // 1089 s at a raw gal/h gives the gallons.
    let gal = v["fuel_gal"].as_f64().unwrap();
    let gph = v["fuel_gal_per_h"].as_f64().unwrap();
    assert!((gal - gph * 1089.0 / 3600.0).abs() < 1e-9);
}

#[test]
fn design_variables_change_the_design_and_the_table_shows_units() {
    let out = seeker(&[
        "simulate",
        "--vehicle",
        "examples/fmtv.toml",
        "--powertrain",
        "series",
        "--test",
        "accel",
        "--grade-pct",
        "60",
        "--design",
        "axle_ratio=10.6,motor_peak_torque_nm=941",
    ]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("top_speed_mph") && text.contains(" mph"),
        "{text}"
    );
    let can_move = |design: &str| {
        let o = seeker(&[
            "simulate",
            "--vehicle",
            "examples/fmtv.toml",
            "--powertrain",
            "series",
            "--test",
            "accel",
            "--grade-pct",
            "60",
            "--design",
            design,
            "--json",
        ]);
        json(&o)["can_move"].as_f64().unwrap()
    };
    assert_eq!(can_move("axle_ratio=10.6,motor_peak_torque_nm=941"), 1.0);
    assert_eq!(can_move("axle_ratio=9.0,motor_peak_torque_nm=748"), 0.0);
}

#[test]
fn the_trace_has_one_row_per_step_with_named_columns() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("simulate_trace");
    std::fs::create_dir_all(&dir).unwrap();
    let trace = dir.join("trace.csv");
    let cycle = shared_cycle("cbdtruck");
    let out = seeker(&[
        "simulate",
        "--vehicle",
        "examples/fmtv.toml",
        "--powertrain",
        "conventional",
        "--cycle",
        &cycle,
        "--trace",
        trace.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&trace).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&header[..3], &["time_s", "speed_demand_mps", "speed_mps"]);
    assert!(header.contains(&"fuel_rate_kgps") && header.contains(&"soe"));
    // cbdtruck has 851 samples: 850 steps.
    assert_eq!(lines.clone().count(), 850);
    assert!(lines.all(|l| l.split(',').count() == header.len()));
}

#[test]
fn bad_input_gets_a_clear_error() {
    let o = seeker(&[
        "simulate",
        "--vehicle",
        "examples/fmtv.toml",
        "--powertrain",
        "series",
        "--test",
        "accel",
        "--design",
        "axle=9",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("unknown design variable \"axle\""), "{err}");

    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("simulate_bad");
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("nan.csv");
    std::fs::write(&bad, "time_s,speed_mps,grade_pct\n0,0,0\n1,nan,0\n").unwrap();
    let o = seeker(&[
        "simulate",
        "--vehicle",
        "examples/fmtv.toml",
        "--powertrain",
        "conventional",
        "--cycle",
        bad.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("nan.csv, line 3: speed_mps must be finite"),
        "{err}"
    );

    let vehicle = dir.join("v.toml");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/fmtv.toml"
    ))
    .unwrap()
    .replace("storage_series = 250", "storage_series = 0");
    std::fs::write(&vehicle, text).unwrap();
    let o = seeker(&[
        "simulate",
        "--vehicle",
        vehicle.to_str().unwrap(),
        "--powertrain",
        "series",
        "--test",
        "accel",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("v.toml") && err.contains("series.storage"),
        "{err}"
    );

    let o = seeker(&[
        "simulate",
        "--vehicle",
        "nope.toml",
        "--powertrain",
        "series",
        "--test",
        "accel",
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot read nope.toml"));
}
