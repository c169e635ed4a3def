//! Tests of the engine model against the FC_CI246 data and closed-form
//! scaling laws.

use super::*;
use crate::willans::{WillansPoint, fit_polynomial, fit_willans, relative_residuals};
use proptest::prelude::*;

const FC_CI246: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../data/components/fc_ci246.toml"
));

fn ci246() -> EngineMapData {
    toml::from_str(FC_CI246).expect("fc_ci246.toml parses as EngineMapData")
}

fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

/// The FC_CI246 fuel map as Willans points with the default stroke, and the
/// fuel rate (kg/s) of each node.
fn ci246_points() -> (Vec<WillansPoint>, Vec<f64>) {
    let d = ci246();
    let vd = d.displacement_l * 1e-3;
    let q = d.fuel_lhv_jpg * 1e3;
    let mut pts = Vec::new();
    let mut fuel = Vec::new();
    for (i, w) in d.map_speed_radps.iter().enumerate() {
        for (j, t) in d.map_torque_nm.iter().enumerate() {
            let mf = d.fuel_map_gps[i][j] * 1e-3;
            pts.push(WillansPoint {
                mean_piston_speed_mps: DEFAULT_STROKE_M * w / PI,
                bmep_pa: 4.0 * PI * t / vd,
                map_pa: 4.0 * PI * mf * q / (vd * w),
            });
            fuel.push(mf);
        }
    }
    (pts, fuel)
}

#[test]
fn default_willans_reproduces_its_fit() {
    let d = ci246();
    assert_eq!(d.displacement_l * 1e-3, DEFAULT_DISPLACEMENT_M3);
    assert_eq!(d.fuel_lhv_jpg * 1e3, DIESEL_LHV_JPKG);
    let (pts, fuel) = ci246_points();
    assert_eq!(pts.len(), 170);
    let fit = fit_willans(&pts).unwrap();
    eprintln!("fitted {fit:?}");
    for k in 0..3 {
        assert!(
            rel(fit.intercept_pa[k], DEFAULT_WILLANS.intercept_pa[k]) < 1e-9,
            "intercept {k}"
        );
        assert!(
            rel(fit.slope[k], DEFAULT_WILLANS.slope[k]) < 1e-9,
            "slope {k}"
        );
    }
    // Relative residuals of MAP are those of the fuel rate at each node.
    let r = relative_residuals(&DEFAULT_WILLANS, &pts);
    let rms = (r.iter().map(|x| x * x).sum::<f64>() / r.len() as f64).sqrt();
    let max = r.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    // Residuals in fuel rate as a fraction of the map's largest fuel rate.
    let fuel_max = fuel.iter().fold(0.0f64, |m, x| m.max(*x));
    let abs: Vec<f64> = r.iter().zip(&fuel).map(|(r, f)| r * f / fuel_max).collect();
    let abs_rms = (abs.iter().map(|x| x * x).sum::<f64>() / abs.len() as f64).sqrt();
    let abs_max = abs.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    eprintln!("relative rms {rms:.4} max {max:.4}; of max fuel rms {abs_rms:.4} max {abs_max:.4}");
    assert!(rms < 0.042, "relative rms {rms}");
    assert!(max < 0.13, "relative max {max}");
    assert!(abs_rms < 0.013, "rms of max fuel {abs_rms}");
    assert!(abs_max < 0.035, "max of max fuel {abs_max}");
}

#[test]
fn default_willans_is_physical_on_the_speed_range() {
    let s_idle = DEFAULT_STROKE_M * DEFAULT_IDLE_SPEED_RADPS / PI;
    let s_max = DEFAULT_STROKE_M * DEFAULT_MAX_SPEED_RADPS / PI;
    // 0.147 m × 2 × 650/60 rev/s = 3.185 m/s; × 2000/60 = 9.8 m/s.
    assert!((s_idle - 3.185).abs() < 1e-12 && (s_max - 9.8).abs() < 1e-12);
    DEFAULT_WILLANS
        .check_positive_on("willans", s_idle, s_max)
        .unwrap();
    // A diesel's marginal efficiency lies between 25 % and 50 %.
    for s in [s_idle, 6.0, 8.0, s_max] {
        let e = DEFAULT_WILLANS.marginal_efficiency(s);
        assert!((0.25..0.5).contains(&e), "e({s}) = {e}");
        assert!(DEFAULT_WILLANS.fmep_pa(s) > 0.0);
    }
    // b(3.185) = 5.84309 − 0.93064·3.185 + 0.058485·3.185² = 3.4723, e = 0.288;
    // b is least at S = 0.93064/(2·0.058485) = 7.956 m/s, b = 2.1406, e = 0.467.
    assert!((DEFAULT_WILLANS.marginal_efficiency(s_idle) - 0.288).abs() < 1e-3);
    assert!((DEFAULT_WILLANS.marginal_efficiency(7.956) - 0.467).abs() < 1e-3);
}

#[test]
fn default_full_load_reproduces_its_derivation() {
    let d = ci246();
    let vd = d.displacement_l * 1e-3;
    let s: Vec<f64> = d
        .map_speed_radps
        .iter()
        .map(|w| DEFAULT_STROKE_M * w / PI)
        .collect();
    let b: Vec<f64> = d.max_torque_nm.iter().map(|t| 4.0 * PI * t / vd).collect();
    let ramp_slope = (b[1] - b[0]) / (s[1] - s[0]);
    let droop_slope = (b[9] - b[8]) / (s[9] - s[8]);
    let derived = FullLoadShape {
        ramp_intercept_pa: b[0] - ramp_slope * s[0],
        ramp_slope_pa_s_per_m: ramp_slope,
        plateau_pa: b.iter().fold(0.0f64, |m, x| m.max(*x)),
        power_pa_m_per_s: (4..=7).map(|i| s[i] * b[i]).sum::<f64>() / 4.0,
        droop_intercept_pa: b[8] - droop_slope * s[8],
        droop_slope_pa_s_per_m: droop_slope,
    };
    eprintln!("derived {derived:?}");
    let c = DEFAULT_FULL_LOAD;
    for (got, want) in [
        (c.ramp_intercept_pa, derived.ramp_intercept_pa),
        (c.ramp_slope_pa_s_per_m, derived.ramp_slope_pa_s_per_m),
        (c.plateau_pa, derived.plateau_pa),
        (c.power_pa_m_per_s, derived.power_pa_m_per_s),
        (c.droop_intercept_pa, derived.droop_intercept_pa),
        (c.droop_slope_pa_s_per_m, derived.droop_slope_pa_s_per_m),
    ] {
        assert!(rel(got, want) < 1e-12, "{got} vs {want}");
    }
    // The shape stays within 1 % of the file's full-load torque at every node.
    let e = Engine::default_diesel();
    for (w, t) in d.map_speed_radps.iter().zip(&d.max_torque_nm) {
        assert!(
            rel(e.max_torque_nm(*w), *t) < 0.01,
            "at {w} rad/s: {} vs {t}",
            e.max_torque_nm(*w)
        );
    }
}

#[test]
fn default_motoring_reproduces_its_fit() {
    let d = ci246();
    let vd = d.displacement_l * 1e-3;
    let s: Vec<f64> = d
        .map_speed_radps
        .iter()
        .map(|w| DEFAULT_STROKE_M * w / PI)
        .collect();
    let m: Vec<f64> = d
        .closed_throttle_torque_nm
        .iter()
        .map(|t| -4.0 * PI * t / vd)
        .collect();
    let c = fit_polynomial("motoring", &s, &m, 2).unwrap();
    eprintln!("motoring {c:?}");
    for k in 0..3 {
        assert!(
            rel(c[k], DEFAULT_MOTORING_MEP_PA[k]) < 1e-9,
            "coefficient {k}"
        );
    }
    let e = Engine::default_diesel();
    for (w, t) in d.map_speed_radps.iter().zip(&d.closed_throttle_torque_nm) {
        let got = e.closed_throttle_torque_nm(*w);
        assert!(got < 0.0);
        assert!(rel(got, *t) < 0.015, "at {w} rad/s: {got} vs {t}");
    }
}

#[test]
fn default_engine_has_its_documented_figures() {
    let e = Engine::default_diesel();
    // Constant-power line: P = power·V_d/(4·L) = 1.34002e7 × 0.0108 / 0.588
    // = 246.12 kW, against FC_CI246's 246.21 kW.
    assert!(rel(e.max_power_w(), 246.0e3) < 0.01, "{}", e.max_power_w());
    assert!(
        rel(
            e.max_power_w(),
            DEFAULT_FULL_LOAD.power_pa_m_per_s * DEFAULT_DISPLACEMENT_M3 / (4.0 * DEFAULT_STROKE_M)
        ) < 1e-9
    );
    // The flat power top runs from plateau/power crossing (S = 6.79 m/s,
    // 1387 rpm) to the droop crossing (≈ 1810 rpm); its middle is near 1600 rpm.
    let rpm = e.speed_at_max_power_radps() * 30.0 / PI;
    assert!((1500.0..1700.0).contains(&rpm), "{rpm} rpm");
    // 1695 N·m plateau.
    assert!(rel(e.max_torque_nm(1200.0 * PI / 30.0), 1695.0) < 1e-12);
    // Mass 4.2 kg/kW × 246.12 kW = 1033.7 kg; inertia 0.003125 m² × mass = 3.23 kg·m².
    assert!(rel(e.mass_kg(), 4.2e-3 * e.max_power_w()) < 1e-12);
    assert!(rel(e.inertia_kgm2(), 0.003125 * e.mass_kg()) < 1e-12);
    assert!(rel(e.inertia_kgm2(), 3.2315) < 0.01);
    assert_eq!(e.displacement_m3(), 10.8e-3);
    assert_eq!(e.fuel_lhv_jpkg(), 43.0e6);
    assert_eq!(e.fuel_density_kgpm3(), 850.0);
}

#[test]
fn idle_fuel_is_positive_and_motoring_cuts_fuel() {
    for e in [
        Engine::default_diesel(),
        Engine::from_map_data(&ci246()).unwrap(),
    ] {
        let idle = e.idle_speed_radps();
        let idle_fuel = e.fuel_rate_kgps(idle, 0.0);
        // Default: a(3.185) ≈ 1.16e5 Pa; ṁ = MAP·V_d·ω/(4π·Q) ≈ 1.16e5 × 0.0108 × 68.07 /
        // (4π × 43e6) ≈ 0.16 g/s. The map clamps to its 100 N·m column, 0.71 g/s.
        assert!(
            idle_fuel > 1e-4 && idle_fuel < 1e-3,
            "idle fuel {idle_fuel}"
        );
        // Below idle the governor holds idle; a drag torque at idle still costs idle fuel.
        assert_eq!(e.fuel_rate_kgps(0.0, 0.0), idle_fuel);
        assert_eq!(e.fuel_rate_kgps(idle, -50.0), idle_fuel);
        // Above idle, any negative torque is motoring: injectors cut.
        assert_eq!(e.fuel_rate_kgps(idle + 1.0, -1e-6), 0.0);
        assert_eq!(e.fuel_rate_kgps(150.0, -100.0), 0.0);
        assert_eq!(
            e.fuel_rate_kgps(200.0, e.closed_throttle_torque_nm(200.0)),
            0.0
        );
        // Fuel grows with load at fixed speed.
        let mut last = 0.0;
        for t in [0.0, 200.0, 600.0, 1000.0, 1400.0] {
            let f = e.fuel_rate_kgps(150.0, t);
            assert!(f > last, "at {t} N·m: {f} <= {last}");
            last = f;
        }
        // A demand above full load costs full-load fuel (the caller enforces the limit).
        assert!(
            rel(
                e.fuel_rate_kgps(150.0, 5000.0),
                e.fuel_rate_kgps(150.0, e.max_torque_nm(150.0))
            ) < 1e-12
        );
    }
}

#[test]
fn map_data_loads_with_its_figures() {
    let d = ci246();
    let e = Engine::from_map_data(&d).unwrap();
    // Piecewise-linear torque between 1700 rpm (1383 N·m) and 1800 rpm
    // (1306 N·m) peaks just inside the segment at 183.05 rad/s, 246.39 kW;
    // the file's node maximum is 246.21 kW.
    assert!(rel(e.max_power_w(), 246.2e3) < 0.005, "{}", e.max_power_w());
    let peak_torque = d
        .map_speed_radps
        .iter()
        .map(|w| e.max_torque_nm(*w))
        .fold(0.0f64, f64::max);
    assert!(rel(peak_torque, 1695.0) < 1e-12);
    assert!(rel(e.max_torque_nm(1200.0 * PI / 30.0), 1695.0) < 1e-12);
    assert_eq!(e.max_speed_radps(), d.map_speed_radps[9]);
    assert_eq!(e.idle_speed_radps(), d.idle_speed_radps);
    // No stroke in the file: 6 cylinders at bore/stroke 0.85 give 147.0 mm.
    assert!((e.stroke_m() - 0.147).abs() < 5e-4, "{}", e.stroke_m());
    assert!(rel(e.mass_kg(), d.mass_kg.unwrap()) < 1e-12);
    assert!(rel(e.inertia_kgm2(), d.inertia_kgm2.unwrap()) < 1e-12);
    assert!(rel(e.fuel_lhv_jpkg(), 43.0e6) < 1e-15);
    // Fuel at map nodes (inside the full-load curve) is the file's value.
    for (i, j) in [(0, 0), (1, 0), (3, 4), (4, 14), (5, 9), (9, 9), (6, 12)] {
        let got = e.fuel_rate_kgps(d.map_speed_radps[i], d.map_torque_nm[j]);
        let want = d.fuel_map_gps[i][j] * 1e-3;
        assert!(rel(got, want) < 1e-12, "node ({i}, {j}): {got} vs {want}");
    }
    // Nodes above full load (1700 N·m at 2000 rpm, where 1096 N·m is the
    // limit) are clamped to full load: 1096 N·m lies 96 % of the way from the
    // 1000 to the 1100 N·m column, 11.7933 + 0.96 × 1.1535 = 12.9007 g/s.
    let clamped = e.fuel_rate_kgps(d.map_speed_radps[9], d.map_torque_nm[16]);
    assert!(rel(clamped, 12.90066e-3) < 1e-6, "{clamped}");
    for (i, w) in d.map_speed_radps.iter().enumerate() {
        assert!(
            rel(
                e.closed_throttle_torque_nm(*w),
                d.closed_throttle_torque_nm[i]
            ) < 1e-12
        );
    }
}

#[test]
fn doubling_displacement_doubles_torque_power_and_fuel() {
    for e in [
        Engine::default_diesel(),
        Engine::from_map_data(&ci246()).unwrap(),
    ] {
        let big = e.scaled_to_displacement(2.0 * e.displacement_m3()).unwrap();
        assert!(rel(big.max_power_w(), 2.0 * e.max_power_w()) < 1e-9);
        assert!(rel(big.mass_kg(), 2.0 * e.mass_kg()) < 1e-9);
        assert!(rel(big.inertia_kgm2(), 2.0 * e.inertia_kgm2()) < 1e-9);
        // Stroke kept, so the speed range is kept.
        assert_eq!(big.idle_speed_radps(), e.idle_speed_radps());
        assert_eq!(big.max_speed_radps(), e.max_speed_radps());
        assert!(rel(big.speed_at_max_power_radps(), e.speed_at_max_power_radps()) < 1e-9);
        for w in [70.0, 120.0, 150.0, 180.0, 209.0] {
            assert!(rel(big.max_torque_nm(w), 2.0 * e.max_torque_nm(w)) < 1e-9);
            assert!(
                rel(
                    big.closed_throttle_torque_nm(w),
                    2.0 * e.closed_throttle_torque_nm(w)
                ) < 1e-9
            );
            // Same bmep, so twice the torque costs twice the fuel.
            let t = 0.6 * e.max_torque_nm(w);
            assert!(rel(big.fuel_rate_kgps(w, 2.0 * t), 2.0 * e.fuel_rate_kgps(w, t)) < 1e-9);
        }
    }
}

#[test]
fn scaling_to_power_hits_the_requested_power() {
    let e = Engine::default_diesel();
    for p in [150e3, 246e3, 300e3, 400e3] {
        let s = e.scaled_to_power(p).unwrap();
        assert!(rel(s.max_power_w(), p) < 1e-9, "{} vs {p}", s.max_power_w());
        // Displacement proportional to power: 10.8 L × p / 246.12 kW.
        assert!(rel(s.displacement_m3(), 10.8e-3 * p / e.max_power_w()) < 1e-12);
    }
    assert_eq!(e.scaled_to_power(0.0).unwrap_err().field, "max_power_w");
    assert_eq!(
        e.scaled_to_displacement(f64::NAN).unwrap_err().field,
        "displacement_m3"
    );
}

#[test]
fn bad_map_data_is_refused_naming_the_field() {
    let field = |f: &dyn Fn(&mut EngineMapData)| {
        let mut d = ci246();
        f(&mut d);
        Engine::from_map_data(&d).unwrap_err().field
    };
    assert_eq!(
        field(&|d| d.fuel_map_gps[3][4] = -0.1),
        "fuel_map_gps[3][4]"
    );
    assert_eq!(
        field(&|d| d.fuel_map_gps[2][7] = f64::NAN),
        "fuel_map_gps[2][7]"
    );
    assert_eq!(
        field(&|d| {
            d.fuel_map_gps[5].pop();
        }),
        "fuel_map_gps[5]"
    );
    assert_eq!(
        field(&|d| {
            d.fuel_map_gps.pop();
        }),
        "fuel_map_gps"
    );
    assert_eq!(
        field(&|d| d.map_speed_radps[2] = d.map_speed_radps[1]),
        "map_speed_radps[2]"
    );
    assert_eq!(
        field(&|d| d.map_torque_nm[4] = f64::INFINITY),
        "map_torque_nm[4]"
    );
    assert_eq!(
        field(&|d| {
            d.max_torque_nm.pop();
        }),
        "max_torque_nm"
    );
    assert_eq!(field(&|d| d.max_torque_nm[6] = 0.0), "max_torque_nm[6]");
    assert_eq!(
        field(&|d| d.closed_throttle_torque_nm[0] = 10.0),
        "closed_throttle_torque_nm[0]"
    );
    assert_eq!(field(&|d| d.displacement_l = 0.0), "displacement_l");
    assert_eq!(field(&|d| d.idle_speed_radps = 300.0), "idle_speed_radps");
    assert_eq!(field(&|d| d.fuel_lhv_jpg = -1.0), "fuel_lhv_jpg");
    assert_eq!(field(&|d| d.stroke_m = Some(0.0)), "stroke_m");
    assert_eq!(field(&|d| d.mass_kg = Some(f64::NAN)), "mass_kg");
    let e = Engine::from_map_data(&{
        let mut d = ci246();
        d.fuel_map_gps[3][4] = -0.1;
        d
    })
    .unwrap_err();
    assert!(
        e.to_string().starts_with("invalid fuel_map_gps[3][4]: "),
        "{e}"
    );
}

proptest! {
    #[test]
    fn fuel_rate_is_finite_and_non_negative_everywhere(
        speed in -1e6f64..1e6,
        torque in -1e7f64..1e7,
        scale in 0.1f64..10.0,
    ) {
        for base in [Engine::default_diesel(), Engine::from_map_data(&ci246()).unwrap()] {
            let e = base.scaled_to_displacement(base.displacement_m3() * scale).unwrap();
            let f = e.fuel_rate_kgps(speed, torque);
            prop_assert!(f.is_finite() && f >= 0.0, "fuel {f} at {speed} rad/s, {torque} N·m");
            let t = e.max_torque_nm(speed);
            prop_assert!(t.is_finite() && t > 0.0);
            let c = e.closed_throttle_torque_nm(speed);
            prop_assert!(c.is_finite() && c <= 0.0);
        }
    }

    #[test]
    fn fuel_rate_is_finite_for_any_finite_bits(speed in proptest::num::f64::NORMAL, torque in proptest::num::f64::NORMAL) {
        let e = Engine::default_diesel();
        let f = e.fuel_rate_kgps(speed, torque);
        prop_assert!(f.is_finite() && f >= 0.0);
    }
}

#[test]
fn non_finite_inputs_still_give_a_finite_fuel_rate() {
    let e = Engine::default_diesel();
    for (w, t) in [
        (f64::NAN, 100.0),
        (150.0, f64::NAN),
        (f64::INFINITY, 1e3),
        (f64::NEG_INFINITY, f64::INFINITY),
    ] {
        let f = e.fuel_rate_kgps(w, t);
        assert!(f.is_finite() && f >= 0.0, "{w} {t}: {f}");
    }
}
