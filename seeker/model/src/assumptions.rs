//! The defaults a simulation applied that the vehicle file did not choose:
//! each with its name (the file key it stands for), its value and its
//! source, so that `seeker simulate` never applies physics silently.
//!
//! sim-core fills defaults through serde and its own constructors; which of
//! them applied is a question about the file, so it is answered here, from
//! the file's TOML table, beside the parsed specification.

use serde::Serialize;
use sim_core::control::{EcmsParams, ThermostatParams};
use sim_core::converter::{DEFAULT_COUPLING_SPEED_RATIO, DEFAULT_SPEED_RATIOS};
use sim_core::engine::{SPECIFIC_INERTIA_M2, SPECIFIC_MASS_KGPW};
use sim_core::spec::{
    AccessorySpec, ControllerKind, DEFAULT_LOCKUP_FROM_GEAR, DEFAULT_LOCKUP_SPEED_RADPS,
    DEFAULT_STALL_SPEED_SHARE, MachineMaps, StorageType, TruckSpec,
};

use crate::design::PowertrainKind;

/// One default that applied.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Assumption {
    /// The vehicle-file key (or component) the default stands for.
    pub name: String,
    pub value: String,
    pub source: String,
}

fn a(name: &str, value: impl Into<String>, source: &str) -> Assumption {
    Assumption {
        name: name.to_string(),
        value: value.into(),
        source: source.to_string(),
    }
}

fn has(raw: &toml::Table, table: &str, key: &str) -> bool {
    raw.get(table)
        .and_then(toml::Value::as_table)
        .is_some_and(|t| t.contains_key(key))
}

/// Every default that a simulation of `powertrain` (with `controller` for
/// a hybrid) applies to the vehicle file whose TOML is `raw`, whose parsed
/// form is `spec` and whose machine maps are `maps`.
pub fn applied(
    raw: &toml::Table,
    spec: &TruckSpec,
    maps: &MachineMaps,
    powertrain: PowertrainKind,
    controller: ControllerKind,
) -> Vec<Assumption> {
    let mut out = vec![];
    if spec.engine.map_file.is_none() {
        out.push(a(
            "engine.map_file",
            "sim-core default diesel (Willans line)",
            "sim-core engine.rs DEFAULT_WILLANS, fitted to ADVISOR FC_CI246 \
             (data/components/fc_ci246.toml)",
        ));
    }
    out.push(a(
        "engine mass and inertia",
        format!(
            "{:.1} kg/kW, {:.6} m^2 per kg",
            SPECIFIC_MASS_KGPW * 1e3,
            SPECIFIC_INERTIA_M2
        ),
        "ADVISOR fc_mass and fc_inertia rules for FC_CI246 (sim-core engine.rs), \
         unless an engine map gives mass_kg and inertia_kgm2",
    ));
    if spec.engine.max_torque_nm.is_none() {
        out.push(a(
            "engine.max_torque_nm",
            "the full-load curve's own peak torque",
            "sim-core engine model",
        ));
    }
    accessories(raw, powertrain, &mut out);
    match powertrain {
        PowertrainKind::Conventional => conventional(raw, &mut out),
        PowertrainKind::Series => series(raw, spec, maps, controller, &mut out),
    }
    out
}

/// The parts of the shared accessory demand the file leaves to the default
/// and the powertrain does not override.
fn accessories(raw: &toml::Table, powertrain: PowertrainKind, out: &mut Vec<Assumption>) {
    let d = AccessorySpec::default();
    let overrides = |key: &str| match powertrain {
        PowertrainKind::Conventional => has(raw, "conventional", "accessory_power_w"),
        PowertrainKind::Series => has(
            raw,
            "series",
            if key == "electric_w" {
                "electric_accessory_power_w"
            } else {
                "mechanical_accessory_power_w"
            },
        ),
    };
    for (key, value) in [("electric_w", d.electric_w), ("engine_w", d.engine_w)] {
        if !has(raw, "accessories", key) && !overrides(key) {
            out.push(a(
                &format!("accessories.{key}"),
                format!("{value} W"),
                "sim-core spec.rs AccessorySpec::default (8 kW in all for both trucks, an \
                 assumption: a medium truck's accessories average 6-10 kW)",
            ));
        }
    }
}

fn conventional(raw: &toml::Table, out: &mut Vec<Assumption>) {
    if !has(raw, "conventional", "converter_speed_ratios") {
        out.push(a(
            "conventional.converter_speed_ratios, converter_torque_ratios, \
             converter_capacity_factors",
            format!(
                "default characteristic at {} speed ratios: torque ratio 1 + (stall - 1)(1 - \
                 SR/{DEFAULT_COUPLING_SPEED_RATIO})^2, K sized so the engine at full load \
                 stalls it at {:.0} % of its governed speed",
                DEFAULT_SPEED_RATIOS.len(),
                DEFAULT_STALL_SPEED_SHARE * 100.0
            ),
            "assumption: the usual shape of a three-element converter (sim-core converter.rs)",
        ));
    }
    if !has(raw, "conventional", "lockup_from_gear") {
        out.push(a(
            "conventional.lockup_from_gear",
            DEFAULT_LOCKUP_FROM_GEAR.to_string(),
            "assumption: heavy-duty automatics drive first gear through the converter",
        ));
    }
    if !has(raw, "conventional", "lockup_speed_radps") {
        out.push(a(
            "conventional.lockup_speed_radps",
            format!("{DEFAULT_LOCKUP_SPEED_RADPS:.2}"),
            "assumption: 1100 rpm, above the idle of any heavy-duty diesel",
        ));
    }
}

fn series(
    raw: &toml::Table,
    spec: &TruckSpec,
    maps: &MachineMaps,
    controller: ControllerKind,
    out: &mut Vec<Assumption>,
) {
    // A machine whose file names a map has the map's losses (ADVISOR data,
    // chosen by the user); the analytic model is listed where it applies.
    let analytic = "sim-core machine.rs analytic model (our own calibration; copper, \
                    hysteresis, eddy, constant and inverter terms, 6.6 % machine loss at the \
                    rated point), scaled by stack length; name an ADVISOR map such as \
                    data/components/mc_ac187.toml or gc_pm63.toml to use it instead";
    if spec.series.motor_map_file.is_none() {
        out.push(a(
            "series.motor_map_file",
            "analytic traction motor and inverter losses, peak torque 1.5 x rated",
            analytic,
        ));
    }
    if spec.series.generator_map_file.is_none() {
        out.push(a(
            "series.generator_map_file",
            "analytic generator and inverter losses, peak torque 1.5 x rated",
            analytic,
        ));
    }
    if let Some(map) = &maps.motor
        && !map.gives_inertia()
    {
        out.push(a(
            "series motor inertia",
            "0.18 kg m^2 per 748 N m of peak torque",
            "the motor map gives none (ADVISOR writes 0 for unknown): the analytic \
             family's rotor (sim-core machine.rs TRACTION_BASE)",
        ));
    }
    if let Some(map) = &maps.generator
        && !map.gives_inertia()
    {
        out.push(a(
            "series generator inertia",
            "2 kg m^2 per 2722 N m of peak torque",
            "the generator map gives none: the analytic family's rotor \
             (sim-core machine.rs GENERATOR_BASE)",
        ));
    }
    match spec.series.storage_type {
        StorageType::Ultracapacitor => out.push(a(
            "series storage cell",
            "3000 F, 2.7 V, 0.51 kg cell, window half to full voltage, 400 A; \
             resistance from series.cell_resistance_ohm",
            "sim-core ress.rs UltracapCell::default (Maxwell BCAP3000 datasheet; current \
             limit an assumption), not data/components/ess_uc2_maxwell.toml",
        )),
        StorageType::Nimh => out.push(a(
            "series storage cell",
            "6.5 A h, 1.2 V, 0.174 kg cell, SOC window 0.3..0.8, 100 A",
            "sim-core ress.rs NimhCell::default (ADVISOR Ovonic curve per cell; resistance \
             and limits assumptions), not data/components/ess_nimh45_ovonic.toml",
        )),
    }
    match controller {
        ControllerKind::Ecms => {
            let d = EcmsParams::default();
            for (key, value) in [
                ("recovered_share", d.recovered_share),
                ("storage_path_efficiency", d.storage_path_efficiency),
                ("penalty_linear", d.penalty_linear),
                ("penalty_cubic", d.penalty_cubic),
                ("kinetic_share", d.kinetic_share),
                ("rest_position", d.rest_position),
                ("coast_horizon_s", d.coast_horizon_s),
                ("soe_band_up", d.soe_band_up),
                ("soe_band_down", d.soe_band_down),
                ("adapt_gain_per_s", d.adapt_gain_per_s),
                ("adapt_limit", d.adapt_limit),
            ] {
                if !has(raw, "ecms", key) {
                    out.push(a(
                        &format!("ecms.{key}"),
                        value.to_string(),
                        "sim-core control.rs EcmsParams::default",
                    ));
                }
            }
        }
        ControllerKind::Thermostat => {
            let d = ThermostatParams::default();
            for (key, value) in [
                ("on_position", d.on_position),
                ("off_position", d.off_position),
            ] {
                if !has(raw, "thermostat", key) {
                    out.push(a(
                        &format!("thermostat.{key}"),
                        value.to_string(),
                        "sim-core control.rs ThermostatParams::default",
                    ));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec_and_raw(text: &str) -> (TruckSpec, toml::Table) {
        (toml::from_str(text).unwrap(), toml::from_str(text).unwrap())
    }

    #[test]
    fn the_example_names_its_converter_so_only_the_model_defaults_are_listed() {
        let text = include_str!("../../../examples/fmtv.toml");
        let (spec, raw) = spec_and_raw(text);
        let conv = applied(
            &raw,
            &spec,
            &MachineMaps::default(),
            PowertrainKind::Conventional,
            ControllerKind::Ecms,
        );
        let names: Vec<&str> = conv.iter().map(|a| a.name.as_str()).collect();
        assert!(
            !names.iter().any(|n| n.starts_with("conventional.")),
            "{names:?}"
        );
        assert!(names.contains(&"engine.map_file"));
        let hybrid = applied(
            &raw,
            &spec,
            &MachineMaps::default(),
            PowertrainKind::Series,
            ControllerKind::Ecms,
        );
        let names: Vec<&str> = hybrid.iter().map(|a| a.name.as_str()).collect();
        assert!(names.contains(&"series.motor_map_file"), "{names:?}");
        assert!(names.contains(&"series.generator_map_file"), "{names:?}");
        let ecms: Vec<_> = hybrid
            .iter()
            .filter(|a| a.name.starts_with("ecms."))
            .collect();
        assert_eq!(ecms.len(), 11, "{hybrid:?}");
        assert!(!names.iter().any(|n| n.starts_with("accessories.")));
        assert!(
            ecms.iter()
                .any(|a| a.name == "ecms.recovered_share" && a.value == "0")
        );
    }

    #[test]
    fn the_shared_accessory_demand_is_listed_where_the_default_applies() {
        let text = include_str!("../../../examples/fmtv.toml")
            .replace("electric_w = 6000.0", "")
            .replace("engine_w = 2000.0", "");
        let (spec, raw) = spec_and_raw(&text);
        let listed = |raw: &toml::Table, powertrain| -> Vec<String> {
            applied(
                raw,
                &spec,
                &MachineMaps::default(),
                powertrain,
                ControllerKind::Ecms,
            )
            .into_iter()
            .filter(|a| a.name.starts_with("accessories."))
            .map(|a| format!("{} = {}", a.name, a.value))
            .collect()
        };
        let both = [
            "accessories.electric_w = 6000 W",
            "accessories.engine_w = 2000 W",
        ];
        assert_eq!(listed(&raw, PowertrainKind::Conventional), both);
        assert_eq!(listed(&raw, PowertrainKind::Series), both);
        // A powertrain's own key replaces the part of the default it covers.
        let (_, raw) = spec_and_raw(&text.replace(
            "[conventional]\n",
            "[conventional]\naccessory_power_w = 9000.0\n",
        ));
        assert!(listed(&raw, PowertrainKind::Conventional).is_empty());
        let with_series_key = text.replace(
            "[series]\n",
            "[series]\nelectric_accessory_power_w = 4000.0\n",
        );
        let (_, raw) = spec_and_raw(&with_series_key);
        assert_eq!(listed(&raw, PowertrainKind::Series), both[1..]);
    }

    #[test]
    fn a_key_the_file_sets_is_not_listed() {
        let text = format!(
            "{}\n[thermostat]\non_position = 0.5\n",
            include_str!("../../../examples/fmtv.toml")
        );
        let (spec, raw) = spec_and_raw(&text);
        let list = applied(
            &raw,
            &spec,
            &MachineMaps::default(),
            PowertrainKind::Series,
            ControllerKind::Thermostat,
        );
        let names: Vec<&str> = list.iter().map(|a| a.name.as_str()).collect();
        assert!(!names.contains(&"thermostat.on_position"));
        assert!(names.contains(&"thermostat.off_position"));
    }
}
