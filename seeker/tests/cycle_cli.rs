//! Runs `seeker cycle` and checks the cycle it writes (read back through the
//! seeker's own cycle reader) and what it prints; then drives the cycle with
//! `seeker simulate`.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "a failed unwrap is how a test or a benchmark fails"
)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use seeker_model::cycle_io::load_cycle;
use sim_core::cycle::Cycle;
use sim_core::terrain::terrain_by_name;

const VEHICLE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/fmtv.toml");
const MISSION: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/mission.toml");
const MICRO_TRIPS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/cycles");
/// Table 1 shares as examples/mission.toml writes them.
const SHARES: [f64; 6] = [0.2, 0.1666667, 0.1666667, 0.1666667, 0.15, 0.15];
const TERRAINS: [&str; 6] = [
    "hard_road",
    "secondary_gravel",
    "secondary_dirt",
    "secondary_mud",
    "level_cross_country",
    "hilly_cross_country",
];

fn seeker(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_seeker"))
        .env_remove("RUST_BACKTRACE")
        .env_remove("RUST_LIB_BACKTRACE")
        .args(args)
        .output()
        .expect("the seeker binary runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn out_path(test: &str, name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(test);
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn read(path: &Path) -> Cycle {
    load_cycle(path, &terrain_by_name("hard_road").unwrap()).expect("the written cycle reads back")
}

/// Shares of time and of distance per terrain, from the samples.
fn shares(c: &Cycle) -> (Vec<f64>, Vec<f64>) {
    let (mut time, mut dist) = (vec![0.0; 6], vec![0.0; 6]);
    for k in 0..c.len() - 1 {
        let dt = c.time_s()[k + 1] - c.time_s()[k];
        let name = &c.terrains()[c.terrain_index()[k] as usize].name;
        let j = TERRAINS.iter().position(|t| t == name).unwrap();
        time[j] += dt;
        dist[j] += 0.5 * (c.speed_mps()[k] + c.speed_mps()[k + 1]) * dt;
    }
    let (tt, dd) = (c.duration_s(), c.distance_m());
    (
        time.iter().map(|x| x / tt).collect(),
        dist.iter().map(|x| x / dd).collect(),
    )
}

#[test]
fn linear_cycle_by_duration_meets_the_mission_and_prints_a_summary() {
    let out = out_path("linear_duration", "cycle.csv");
    let o = seeker(&[
        "cycle",
        "--vehicle",
        VEHICLE,
        "--mission",
        MISSION,
        "--duration-s",
        "1800",
        "--kind",
        "linear",
        "--inflation-kpa",
        "100",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let stdout = text(&o.stdout);
    for t in TERRAINS {
        assert!(stdout.contains(t), "{stdout}");
    }
    assert!(stdout.contains("100 kPa") && stdout.contains("(mph)") && stdout.contains("m/s2"));
    let c = read(&out);
    assert!((c.duration_s() - 1800.0).abs() < 1e-9);
    let (by_time, _) = shares(&c);
    for (got, want) in by_time.iter().zip(SHARES) {
        assert!((got - want).abs() <= 0.01, "{by_time:?}");
    }
    // The written terrains are the mission's, in its order.
    let names: Vec<&str> = c.terrains().iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names, TERRAINS);
}

#[test]
fn real_cycle_by_distance_is_seeded_and_simulates() {
    let run = |seed: &str, name: &str| {
        let out = out_path("real_distance", name);
        let o = seeker(&[
            "cycle",
            "--vehicle",
            VEHICLE,
            "--mission",
            MISSION,
            "--distance-m",
            "12000",
            "--kind",
            "real",
            "--micro-trips",
            MICRO_TRIPS,
            "--seed",
            seed,
            "--inflation-kpa",
            "100",
            "--json",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o.stderr));
        let json: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json summary");
        (out, json)
    };
    let (a, json) = run("11", "a.csv");
    let (b, _) = run("11", "b.csv");
    let (c, _) = run("12", "c.csv");
    let bytes = |p: &Path| std::fs::read(p).unwrap();
    assert_eq!(bytes(&a), bytes(&b));
    assert_ne!(bytes(&a), bytes(&c));
    let cycle = read(&a);
    // 12 km within rounding, and each terrain's share of the distance.
    assert!(
        (cycle.distance_m() - 12_000.0).abs() < 1e-6,
        "{}",
        cycle.distance_m()
    );
    let (_, by_distance) = shares(&cycle);
    for (got, want) in by_distance.iter().zip(SHARES) {
        assert!((got - want).abs() <= 0.01, "{by_distance:?}");
    }
    let terrains = json["terrains"].as_array().unwrap();
    assert_eq!(terrains.len(), 6);
    assert!(json["micro_trips_available"].as_u64().unwrap() > 40);
    let used: u64 = terrains
        .iter()
        .map(|t| t["micro_trips_used"].as_u64().unwrap())
        .sum();
    assert!(used > 5, "{json}");
    for t in terrains {
        let top = t["attainable_top_speed_mps"].as_f64().unwrap();
        assert!(t["max_speed_mps"].as_f64().unwrap() <= top);
        // mph = m/s / 0.44704.
        let mph = t["attainable_top_speed_mph"].as_f64().unwrap();
        assert!((mph * 0.44704 - top).abs() < 1e-9);
    }
    // The cycle drives through the simulator with the truck at the pressure
    // it was built for.
    let vehicle = out_path("real_distance", "fmtv_100kpa.toml");
    let spec = std::fs::read_to_string(VEHICLE).unwrap();
    assert!(spec.contains("inflation_pressure_pa = 414000.0"));
    let spec = spec.replace(
        "inflation_pressure_pa = 414000.0",
        "inflation_pressure_pa = 100000.0",
    );
    std::fs::write(&vehicle, spec).unwrap();
    for powertrain in ["conventional", "series"] {
        let o = seeker(&[
            "simulate",
            "--vehicle",
            vehicle.to_str().unwrap(),
            "--powertrain",
            powertrain,
            "--cycle",
            a.to_str().unwrap(),
            "--json",
        ]);
        assert!(o.status.success(), "{}", text(&o.stderr));
        let m: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let fuel = m["fuel_gal"].as_f64().unwrap();
        assert!(fuel.is_finite() && fuel > 0.0, "{m}");
        assert!(m["distance_error_pct"].as_f64().unwrap() < 1.0, "{m}");
    }
}

#[test]
fn bad_requests_are_refused_with_a_reason() {
    let out = out_path("bad", "cycle.csv");
    let out = out.to_str().unwrap();
    let base = ["cycle", "--vehicle", VEHICLE, "--mission", MISSION];
    let run = |extra: &[&str]| {
        let args: Vec<&str> = base.iter().chain(extra).copied().collect();
        seeker(&args)
    };
    // The highway tire pressure bogs the truck down in the mud.
    let o = run(&["--distance-m", "5000", "--kind", "linear", "--out", out]);
    assert!(!o.status.success());
    assert!(
        text(&o.stderr).contains("cannot move on secondary_mud"),
        "{}",
        text(&o.stderr)
    );
    let o = run(&["--duration-s", "600", "--kind", "real", "--out", out]);
    assert!(
        text(&o.stderr).contains("--kind real needs --micro-trips DIR"),
        "{}",
        text(&o.stderr)
    );
    let o = run(&[
        "--duration-s",
        "600",
        "--distance-m",
        "5",
        "--kind",
        "linear",
        "--out",
        out,
    ]);
    assert!(!o.status.success());
    let o = run(&["--duration-s", "-5", "--kind", "linear", "--out", out]);
    assert!(
        text(&o.stderr).contains("--duration-s"),
        "{}",
        text(&o.stderr)
    );
    // A pressure `simulate --inflation-kpa` would refuse is refused here
    // too, by the same range: 5 kPa is below a flat tire's 10.
    let o = run(&[
        "--duration-s",
        "600",
        "--kind",
        "linear",
        "--inflation-kpa",
        "5",
        "--out",
        out,
    ]);
    assert!(!o.status.success());
    assert!(
        text(&o.stderr).contains("--inflation-kpa (as vehicle.tires.inflation_pressure_pa): "),
        "{}",
        text(&o.stderr)
    );
    let empty = out_path("bad_empty", "x");
    let empty_dir = empty.parent().unwrap().to_str().unwrap();
    let o = run(&[
        "--duration-s",
        "600",
        "--kind",
        "real",
        "--micro-trips",
        empty_dir,
        "--out",
        out,
    ]);
    assert!(
        text(&o.stderr).contains("holds no .csv cycle files"),
        "{}",
        text(&o.stderr)
    );
    // A mission that does not sum to 1 names the problem.
    let mission = out_path("bad", "mission.toml");
    std::fs::write(
        &mission,
        "[[segment]]\nterrain = \"hard_road\"\nshare = 0.5\n[[segment]]\nterrain = \"secondary_mud\"\nshare = 0.4\n",
    )
    .unwrap();
    let o = seeker(&[
        "cycle",
        "--vehicle",
        VEHICLE,
        "--mission",
        mission.to_str().unwrap(),
        "--duration-s",
        "600",
        "--kind",
        "linear",
        "--out",
        out,
    ]);
    assert!(
        text(&o.stderr).contains("shares sum to 0.9"),
        "{}",
        text(&o.stderr)
    );
}
