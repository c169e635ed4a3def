//! The physical ranges of the numbers in a vehicle file, a cycle file and a
//! space's tests, checked when the file is read.
//!
//! sim-core validates what it builds, but only the fields it looks at and
//! only when a design is built, one job at a time; a `nan` grade or an axle
//! ratio of 0 should be refused once, when the file is read, naming the file
//! and the field. The ranges are wide on purpose: they refuse what cannot be
//! a truck (a cycle at 1e308 m/s, four billion motors), not what is unusual.
//! Every range is an assumption unless it says otherwise; the design
//! variables' own ranges are in [`crate::design::VARIABLES`].

/// An inclusive range of a number, in `unit`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    pub min: f64,
    pub max: f64,
    pub unit: &'static str,
}

const fn r(min: f64, max: f64, unit: &'static str) -> Range {
    Range { min, max, unit }
}

/// A number as an error quotes it: `1e308`, not 309 digits.
pub fn num_text(x: f64) -> String {
    if x.is_finite() && x != 0.0 && !(1e-4..1e7).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

impl Range {
    /// `x` if it is finite and within the range, else what is wrong, to
    /// follow the field's name.
    pub fn check(&self, x: f64) -> Result<f64, String> {
        if !x.is_finite() {
            return Err(format!("must be a finite number, got {x}"));
        }
        let got = num_text(x);
        if (self.min..=self.max).contains(&x) {
            return Ok(x);
        }
        let unit = match self.unit {
            "" | "-" => String::new(),
            unit => format!(" {unit}"),
        };
        if self.min == 0.0 && x < 0.0 {
            return Err(format!("must be zero or more, got {got}"));
        }
        Err(format!(
            "must be between {} and {}{unit}, got {got}",
            num_text(self.min),
            num_text(self.max)
        ))
    }
}

/// Magnitude bound of a vehicle-file number this table does not list (the
/// ECMS and thermostat tuning, which sim-core checks in detail): finite and
/// at most 1e9 in size, so that nothing astronomical reaches the model.
pub const UNLISTED: Range = r(-1e9, 1e9, "");

/// The ranges of a vehicle file's numbers, by dotted key; an array's
/// elements take its key's range. Masses go up to 500 t (past the largest
/// mining haul trucks), powers from 1 kW to 10 MW, efficiencies and shares
/// from 0 to 1.
pub const VEHICLE: &[(&str, Range)] = &[
    ("vehicle.curb_mass_kg", r(100.0, 500_000.0, "kg")),
    ("vehicle.payload_kg", r(0.0, 500_000.0, "kg")),
    ("vehicle.drag_coefficient", r(0.1, 3.0, "")),
    ("vehicle.frontal_area_m2", r(0.5, 50.0, "m2")),
    // From high plateaus (0.7 at 5,000 m) to cold sea-level air, with margin.
    ("vehicle.air_density_kgpm3", r(0.3, 2.0, "kg/m3")),
    ("vehicle.wheel_radius_m", r(0.1, 3.0, "m")),
    ("vehicle.rotating_inertia_kgm2", r(0.0, 100_000.0, "kg*m2")),
    ("vehicle.tires.count", r(2.0, 64.0, "")),
    ("vehicle.tires.driven", r(1.0, 64.0, "")),
    ("vehicle.tires.diameter_m", r(0.2, 6.0, "m")),
    ("vehicle.tires.width_m", r(0.05, 3.0, "m")),
    ("vehicle.tires.section_height_m", r(0.02, 2.0, "m")),
    // 10 kPa (a tire all but flat) to 2 MPa (past aircraft tires).
    (
        "vehicle.tires.inflation_pressure_pa",
        r(10_000.0, 2e6, "Pa"),
    ),
    ("vehicle.tires.carcass_pressure_pa", r(0.0, 1e6, "Pa")),
    ("engine.stroke_m", r(0.02, 1.0, "m")),
    ("engine.max_power_w", r(1e3, 1e7, "W")),
    ("engine.max_torque_nm", r(1.0, 1e6, "N*m")),
    ("conventional.gear_ratios", r(0.1, 30.0, "")),
    ("conventional.gearbox_efficiency", r(0.01, 1.0, "")),
    ("conventional.final_drive_ratio", r(0.5, 50.0, "")),
    ("conventional.final_drive_efficiency", r(0.01, 1.0, "")),
    ("conventional.converter_stall_ratio", r(1.0, 5.0, "")),
    ("conventional.accessory_power_w", r(0.0, 1e6, "W")),
    (
        "conventional.min_shift_speed_radps",
        r(0.0, 1_000.0, "rad/s"),
    ),
    ("conventional.shift_torque_share", r(0.0, 1.0, "")),
    ("conventional.transmission_mass_kg", r(0.0, 100_000.0, "kg")),
    ("conventional.engine_power_w", r(1e3, 1e7, "W")),
    ("conventional.converter_speed_ratios", r(0.0, 1.0, "")),
    ("conventional.converter_torque_ratios", r(0.1, 10.0, "")),
    (
        "conventional.converter_capacity_factors",
        r(0.01, 10_000.0, ""),
    ),
    ("conventional.lockup_from_gear", r(1.0, 32.0, "")),
    ("conventional.lockup_speed_radps", r(0.0, 1_000.0, "rad/s")),
    ("series.axle_ratio", r(0.5, 50.0, "")),
    ("series.engine_power_w", r(1e3, 1e7, "W")),
    ("series.generator_power_w", r(1e3, 1e7, "W")),
    // One motor per wheel of the largest tire count above.
    ("series.motor_count", r(1.0, 64.0, "")),
    ("series.motor_peak_torque_nm", r(1.0, 1e6, "N*m")),
    ("series.gearbox_ratios", r(0.1, 30.0, "")),
    ("series.driveline_efficiency", r(0.01, 1.0, "")),
    ("series.storage_series", r(1.0, 10_000.0, "")),
    ("series.storage_parallel", r(1.0, 1_000.0, "")),
    ("series.cell_resistance_ohm", r(1e-6, 10.0, "ohm")),
    ("series.dcdc_efficiency", r(0.01, 1.0, "")),
    ("series.electric_accessory_power_w", r(0.0, 1e6, "W")),
    ("series.mechanical_accessory_power_w", r(0.0, 1e6, "W")),
    ("series.electronics_mass_kg", r(0.0, 100_000.0, "kg")),
    ("series.gearbox_mass_kg", r(0.0, 100_000.0, "kg")),
    ("accessories.electric_w", r(0.0, 1e6, "W")),
    ("accessories.engine_w", r(0.0, 1e6, "W")),
    ("genset.start_fuel_kg", r(0.0, 10.0, "kg")),
    ("genset.cranking_energy_j", r(0.0, 1e8, "J")),
    ("genset.spin_up_time_s", r(0.001, 60.0, "s")),
    ("genset.min_on_time_s", r(0.0, 86_400.0, "s")),
    ("genset.min_off_time_s", r(0.0, 86_400.0, "s")),
    ("genset.inertia_kgm2", r(0.0, 10_000.0, "kg*m2")),
];

/// A tire pressure given on the command line in kPa, checked against the
/// vehicle file's range for it, in Pa.
pub fn inflation_pressure_pa(kpa: f64) -> Result<f64, String> {
    let key = "vehicle.tires.inflation_pressure_pa";
    let range = VEHICLE
        .iter()
        .find(|(k, _)| *k == key)
        .map_or(UNLISTED, |(_, r)| *r);
    range
        .check(kpa * 1e3)
        .map_err(|e| format!("--inflation-kpa (as {key}): {e}"))
}

/// The range of a cycle CSV's column. Grades beyond ±100 % (45°) are no
/// road; 60 m/s (216 km/h) is past any truck; eleven days (1e6 s) or
/// 10,000 km is past any cycle a simulation runs; a stop longer than a day
/// is no stop.
pub fn cycle_column(name: &str) -> Option<Range> {
    Some(match name {
        "time_s" => r(0.0, 1e6, "s"),
        "distance_m" => r(0.0, 1e7, "m"),
        "speed_mps" => r(0.0, 60.0, "m/s"),
        "grade_pct" => r(-100.0, 100.0, "%"),
        "stop_s" => r(0.0, 86_400.0, "s"),
        _ => return None,
    })
}

/// The ranges of a space's test fields, on the same grounds as a cycle's
/// columns; a tire pressure as the vehicle file's.
pub const SPACE_TEST: &[(&str, Range)] = &[
    ("grade_pct", r(-100.0, 100.0, "%")),
    ("duration_s", r(1.0, 1e6, "s")),
    ("distance_m", r(1.0, 1e7, "m")),
    ("inflation_kpa", r(10.0, 2_000.0, "kPa")),
];

/// Checks every number of a vehicle file (as a TOML table) against
/// [`VEHICLE`], or [`UNLISTED`] where it lists none; the error names the
/// field, e.g. `series.axle_ratio[0]: must be ...`.
pub fn check_vehicle(raw: &toml::Table) -> Result<(), String> {
    check_table("", raw)
}

fn check_table(prefix: &str, table: &toml::Table) -> Result<(), String> {
    for (key, value) in table {
        let path = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        check_value(&path, &path, value)?;
    }
    Ok(())
}

/// `path` is the key the range is looked up by, `field` what the error
/// names (an array element adds its index).
fn check_value(path: &str, field: &str, value: &toml::Value) -> Result<(), String> {
    let range = VEHICLE
        .iter()
        .find(|(k, _)| *k == path)
        .map_or(UNLISTED, |(_, r)| *r);
    let x = match value {
        toml::Value::Float(x) => *x,
        toml::Value::Integer(i) => *i as f64,
        toml::Value::Table(t) => return check_table(path, t),
        toml::Value::Array(items) => {
            for (k, item) in items.iter().enumerate() {
                check_value(path, &format!("{field}[{k}]"), item)?;
            }
            return Ok(());
        }
        _ => return Ok(()),
    };
    range
        .check(x)
        .map(|_| ())
        .map_err(|m| format!("{field} {m}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_command_line_tire_pressure_is_checked_as_the_files_is() {
        assert_eq!(inflation_pressure_pa(170.0), Ok(170_000.0));
        for bad in [f64::NAN, 0.0, 5.0, 1e9] {
            let e = inflation_pressure_pa(bad).unwrap_err();
            assert!(
                e.starts_with("--inflation-kpa (as vehicle.tires.inflation_pressure_pa): "),
                "{e}"
            );
        }
    }

    #[test]
    fn the_fmtv_file_is_within_every_range() {
        let raw: toml::Table = toml::from_str(include_str!("../../../examples/fmtv.toml")).unwrap();
        assert_eq!(check_vehicle(&raw), Ok(()));
    }

    #[test]
    fn array_elements_and_unlisted_keys_are_checked() {
        let raw: toml::Table = toml::from_str("[series]\ngearbox_ratios = [2.5, 0.0]\n").unwrap();
        assert_eq!(
            check_vehicle(&raw),
            Err("series.gearbox_ratios[1] must be between 0.1 and 30, got 0".into())
        );
        let raw: toml::Table = toml::from_str("[ecms]\npenalty_linear = 1e300\n").unwrap();
        assert_eq!(
            check_vehicle(&raw),
            Err("ecms.penalty_linear must be between -1e9 and 1e9, got 1e300".into())
        );
    }
}
