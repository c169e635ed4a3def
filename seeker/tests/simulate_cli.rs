//! Runs `seeker simulate` as a user would and checks what it prints and
//! writes.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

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
    format!("{}/../data/cycles/{name}.csv", env!("CARGO_MANIFEST_DIR"))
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

#[test]
fn json_lists_every_default_the_run_applied_under_assumptions() {
    let cycle = shared_cycle("cbdtruck");
    let run = |powertrain: &str, vehicle: &str| {
        json(&seeker(&[
            "simulate",
            "--vehicle",
            vehicle,
            "--powertrain",
            powertrain,
            "--cycle",
            &cycle,
            "--json",
        ]))
    };
    let names = |v: &serde_json::Value| -> Vec<String> {
        v["assumptions"]
            .as_array()
            .expect("an assumptions array")
            .iter()
            .map(|a| {
                assert!(a["value"].is_string() && a["source"].is_string(), "{a}");
                a["name"].as_str().unwrap().to_string()
            })
            .collect()
    };
    // The example names its converter and lock-up: only model defaults.
    let conv = names(&run("conventional", "examples/fmtv.toml"));
    assert!(conv.contains(&"engine.map_file".to_string()), "{conv:?}");
    assert!(
        !conv.iter().any(|n| n.starts_with("conventional.")),
        "{conv:?}"
    );
    // It sets no [ecms] table, so the ECMS parameters are defaults.
    let hybrid = names(&run("series", "examples/fmtv.toml"));
    for key in [
        "ecms.recovered_share",
        "ecms.rest_position",
        "series storage cell",
    ] {
        assert!(
            hybrid.contains(&key.to_string()),
            "{key} missing from {hybrid:?}"
        );
    }
    // A file without the converter tables gets the default converter, said.
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("simulate_assumptions");
    std::fs::create_dir_all(&dir).unwrap();
    let vehicle = dir.join("v.toml");
    let text: String = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/fmtv.toml"
    ))
    .unwrap()
    .lines()
    .filter(|l| !l.starts_with("converter_") || l.starts_with("converter_stall_ratio"))
    .filter(|l| !l.starts_with("lockup_"))
    .map(|l| format!("{l}\n"))
    .collect();
    std::fs::write(&vehicle, text).unwrap();
    let conv = names(&run("conventional", vehicle.to_str().unwrap()));
    for key in [
        "conventional.lockup_from_gear",
        "conventional.lockup_speed_radps",
    ] {
        assert!(
            conv.contains(&key.to_string()),
            "{key} missing from {conv:?}"
        );
    }
    assert!(
        conv.iter()
            .any(|n| n.starts_with("conventional.converter_speed_ratios"))
    );
}

#[test]
fn a_converter_that_would_return_more_power_than_it_takes_is_refused_by_field() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("simulate_converter");
    std::fs::create_dir_all(&dir).unwrap();
    let vehicle = dir.join("v.toml");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/fmtv.toml"
    ))
    .unwrap()
    .replace(
        "converter_torque_ratios = [2.2, 2.0588, 1.9176, 1.7765, 1.6353, 1.4941, 1.3529, 1.2118, 1.0706, 1.0, 1.0, 1.0]",
        "converter_torque_ratios = [2.2, 2.0588, 1.9176, 1.7765, 1.6353, 1.4941, 1.3529, 1.2118, 1.0706, 1.0, 1.2, 1.0]",
    );
    std::fs::write(&vehicle, text).unwrap();
    let o = seeker(&[
        "simulate",
        "--vehicle",
        vehicle.to_str().unwrap(),
        "--powertrain",
        "conventional",
        "--test",
        "accel",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("v.toml") && err.contains("conventional.converter_torque_ratios[10]"),
        "{err}"
    );
}

// Genset transients and the dynamic-programming optimum (issue #12).

#[test]
fn genset_starts_and_the_dp_optimum_reach_the_json_report() {
    let cycle = shared_cycle("cbdtruck");
    let run = |controller: &str| {
        json(&seeker(&[
            "simulate",
            "--vehicle",
            "examples/fmtv.toml",
            "--powertrain",
            "series",
            "--cycle",
            &cycle,
            "--controller",
            controller,
            "--dp-soe-points",
            "51",
            "--json",
        ]))
    };
    let ecms = run("ecms");
    let dp = run("dp");
    for v in [&ecms, &dp] {
        let starts = v["genset_starts"].as_f64().expect("genset_starts");
        assert!(starts >= 1.0 && starts.fract() == 0.0, "{v}");
        // The default start costs 2 g of fuel.
        let start_fuel = v["genset_start_fuel_kg"].as_f64().unwrap();
        assert!((start_fuel - 0.002 * starts).abs() < 1e-12, "{v}");
    }
    assert_eq!(dp["dp_soe_points"].as_f64(), Some(51.0));
    assert!(dp["dp_genset_speed_classes"].as_f64().unwrap() >= 2.0);
    // The optimum ends with at least its initial SOE and beats the ECMS.
    assert!(dp["soe_final"].as_f64().unwrap() >= dp["soe_initial"].as_f64().unwrap() - 1e-12);
    assert!(dp["equivalent_fuel_gal"].as_f64() < ecms["equivalent_fuel_gal"].as_f64());
}

#[test]
fn bad_genset_parameters_and_dp_requests_get_a_clear_error() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("simulate_genset");
    std::fs::create_dir_all(&dir).unwrap();
    let vehicle = dir.join("g.toml");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/fmtv.toml"
    ))
    .unwrap()
    .replace("min_on_time_s = 0.0", "min_on_time_s = -3.0");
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
        err.contains("g.toml") && err.contains("genset.min_on_time_s"),
        "{err}"
    );

    let cycle = shared_cycle("cbdtruck");
    let o = seeker(&[
        "simulate",
        "--vehicle",
        "examples/fmtv.toml",
        "--powertrain",
        "conventional",
        "--cycle",
        &cycle,
        "--controller",
        "dp",
    ]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--controller dp needs --powertrain series")
    );
    let o = seeker(&[
        "simulate",
        "--vehicle",
        "examples/fmtv.toml",
        "--powertrain",
        "series",
        "--cycle",
        &cycle,
        "--controller",
        "dp",
        "--dp-soe-points",
        "100000",
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--dp-soe-points must be between"));
}

/// A vehicle that names the ADVISOR machine maps, beside copies of them in
/// its own folder (paths are relative to the vehicle file).
fn vehicle_with_machine_maps(dir: &std::path::Path, motor_map: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let data = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/components");
    std::fs::write(dir.join("mc.toml"), motor_map).unwrap();
    std::fs::copy(format!("{data}/gc_pm63.toml"), dir.join("gc.toml")).unwrap();
    let text: String = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/fmtv.toml"
    ))
    .unwrap()
    .lines()
    .map(|l| {
        if l.trim() == "[series]" {
            format!("{l}\nmotor_map_file = \"mc.toml\"\ngenerator_map_file = \"gc.toml\"\n")
        } else {
            format!("{l}\n")
        }
    })
    .collect();
    let vehicle = dir.join("v.toml");
    std::fs::write(&vehicle, text).unwrap();
    vehicle
}

#[test]
fn a_vehicle_naming_machine_maps_does_not_list_the_machine_loss_assumption() {
    let motor = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../data/components/mc_ac187.toml"
    ))
    .unwrap();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("simulate_machine_maps");
    let vehicle = vehicle_with_machine_maps(&dir, &motor);
    let cycle = shared_cycle("cbdtruck");
    let simulate = |vehicle: &str| {
        seeker(&[
            "simulate",
            "--vehicle",
            vehicle,
            "--powertrain",
            "series",
            "--cycle",
            &cycle,
            "--json",
        ])
    };
    let v = json(&simulate(vehicle.to_str().unwrap()));
    let names: Vec<&str> = v["assumptions"]
        .as_array()
        .expect("an assumptions array")
        .iter()
        .map(|a| a["name"].as_str().unwrap())
        .collect();
    assert!(!names.contains(&"series.motor_map_file"), "{names:?}");
    assert!(!names.contains(&"series.generator_map_file"), "{names:?}");
    // MC_AC187 gives no rotor inertia (0 = unknown): that default is said.
    assert!(names.contains(&"series motor inertia"), "{names:?}");
    assert!(!names.contains(&"series generator inertia"), "{names:?}");
    // The example without maps lists both machine models.
    let v = json(&simulate("examples/fmtv.toml"));
    let names: Vec<&str> = v["assumptions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["name"].as_str().unwrap())
        .collect();
    assert!(names.contains(&"series.motor_map_file"), "{names:?}");
    assert!(names.contains(&"series.generator_map_file"), "{names:?}");

    // A map with an efficiency above 1 is refused naming the file and field.
    let bad = motor.replacen("[0.7, 0.7,", "[1.5, 0.7,", 1);
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("simulate_bad_machine_map");
    let vehicle = vehicle_with_machine_maps(&dir, &bad);
    let out = simulate(vehicle.to_str().unwrap());
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("mc.toml") && err.contains("efficiency_map[0][0]"),
        "{err}"
    );
}
