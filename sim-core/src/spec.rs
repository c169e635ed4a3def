//! The truck as a user describes it: plain serde data (from `fmtv.toml` or
//! any vehicle file), SI units in every field name, turned into validated
//! components by [`TruckSpec::conventional`] and [`TruckSpec::series`].
//!
//! Reading the file is the caller's business; so is any tabulated engine map
//! the file points to, which arrives here as an already-built [`Engine`].

use serde::Deserialize;

use crate::control::{Controller, EcmsParams, ThermostatParams};
use crate::conventional::{Conventional, ConventionalParams};
use crate::engine::Engine;
use crate::error::{ParamError, positive};
use crate::machine::Machine;
use crate::ress::{NimhCell, Ress, UltracapCell};
use crate::series::{GensetLine, Series, SeriesParams};
use crate::terrain::{RunningGear, WheelSet};
use crate::vehicle::{Vehicle, VehicleParams};

/// A whole vehicle file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruckSpec {
    pub vehicle: VehicleSpec,
    pub engine: EngineSpec,
    pub conventional: ConventionalSpec,
    pub series: SeriesSpec,
    #[serde(default)]
    pub ecms: EcmsParams,
    #[serde(default)]
    pub thermostat: ThermostatParams,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleSpec {
    pub curb_mass_kg: f64,
    pub payload_kg: f64,
    pub drag_coefficient: f64,
    pub frontal_area_m2: f64,
    pub air_density_kgpm3: f64,
    pub wheel_radius_m: f64,
    pub rotating_inertia_kgm2: f64,
    pub tires: TireSpec,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TireSpec {
    pub count: u32,
    pub driven: u32,
    pub diameter_m: f64,
    pub width_m: f64,
    pub section_height_m: f64,
    pub inflation_pressure_pa: f64,
    pub carcass_pressure_pa: f64,
}

/// Which engine: the default model, or a tabulated map named by `map_file`
/// (resolved and read by the caller), scaled to `max_power_w`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EngineSpec {
    #[serde(default)]
    pub map_file: Option<String>,
    /// Stroke of the engine the truck carries, if not the map's own: it
    /// sets the speed range over which the normalized map is used.
    #[serde(default)]
    pub stroke_m: Option<f64>,
    pub max_power_w: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConventionalSpec {
    pub gear_ratios: Vec<f64>,
    pub gearbox_efficiency: f64,
    pub final_drive_ratio: f64,
    pub final_drive_efficiency: f64,
    pub converter_stall_ratio: f64,
    pub accessory_power_w: f64,
    pub min_shift_speed_radps: f64,
    pub shift_torque_share: f64,
    pub transmission_mass_kg: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StorageType {
    Ultracapacitor,
    Nimh,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeriesSpec {
    pub axle_ratio: f64,
    pub engine_power_w: f64,
    pub generator_power_w: f64,
    pub motor_count: u32,
    pub motor_peak_torque_nm: f64,
    pub gearbox_ratios: Vec<f64>,
    pub driveline_efficiency: f64,
    pub storage_type: StorageType,
    pub storage_series: u32,
    pub storage_parallel: u32,
    /// Per-cell resistance of ultracapacitor cells; NiMH cells keep their
    /// own resistance curves.
    pub cell_resistance_ohm: f64,
    pub dcdc_efficiency: f64,
    pub electric_accessory_power_w: f64,
    pub mechanical_accessory_power_w: f64,
    pub electronics_mass_kg: f64,
    pub gearbox_mass_kg: f64,
}

/// Which energy management a series hybrid runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControllerKind {
    Ecms,
    Thermostat,
}

impl TruckSpec {
    fn running_gear(&self) -> Result<RunningGear, ParamError> {
        let t = &self.vehicle.tires;
        RunningGear::wheels(WheelSet {
            count: t.count,
            driven: t.driven,
            diameter_m: t.diameter_m,
            width_m: t.width_m,
            section_height_m: t.section_height_m,
            inflation_pressure_pa: t.inflation_pressure_pa,
            carcass_pressure_pa: t.carcass_pressure_pa,
        })
        .map_err(|e| e.within("vehicle.tires"))
    }

    /// The base engine with the file's stroke, if it gives one.
    fn stroked(&self, base_engine: &Engine) -> Result<Engine, ParamError> {
        match self.engine.stroke_m {
            Some(stroke) => base_engine
                .with_stroke(stroke)
                .map_err(|e| e.within("engine")),
            None => Ok(base_engine.clone()),
        }
    }

    /// The stock conventional powertrain, on the given base engine scaled to
    /// the file's engine power.
    pub fn conventional(&self, base_engine: &Engine) -> Result<Conventional, ParamError> {
        let c = &self.conventional;
        let engine = self
            .stroked(base_engine)?
            .scaled_to_power(positive("engine.max_power_w", self.engine.max_power_w)?)
            .map_err(|e| e.within("engine"))?;
        Conventional::new(ConventionalParams {
            engine,
            gear_ratios: c.gear_ratios.clone(),
            gearbox_efficiency: c.gearbox_efficiency,
            final_drive_ratio: c.final_drive_ratio,
            final_drive_efficiency: c.final_drive_efficiency,
            converter_stall_ratio: c.converter_stall_ratio,
            accessory_power_w: c.accessory_power_w,
            min_shift_speed_radps: c.min_shift_speed_radps,
            shift_torque_share: c.shift_torque_share,
            transmission_mass_kg: c.transmission_mass_kg,
            wheel_radius_m: self.vehicle.wheel_radius_m,
        })
        .map_err(|e| ParamError {
            field: e.field.replacen("powertrain", "conventional", 1),
            ..e
        })
    }

    /// The vehicle, with the stock conventional powertrain's mass as the
    /// reference for "increase in powertrain mass".
    pub fn vehicle(&self, base_engine: &Engine) -> Result<Vehicle, ParamError> {
        let v = &self.vehicle;
        let stock = self.conventional(base_engine)?;
        Vehicle::new(VehicleParams {
            curb_mass_kg: v.curb_mass_kg,
            payload_kg: v.payload_kg,
            stock_powertrain_mass_kg: stock.mass_kg(),
            drag_coefficient: v.drag_coefficient,
            frontal_area_m2: v.frontal_area_m2,
            air_density_kgpm3: v.air_density_kgpm3,
            wheel_radius_m: v.wheel_radius_m,
            rotating_inertia_kgm2: v.rotating_inertia_kgm2,
            running_gear: self.running_gear()?,
        })
    }

    /// The series hybrid the file's `[series]` table describes, for a truck
    /// of the given glider and payload.
    pub fn series(
        &self,
        base_engine: &Engine,
        vehicle: &Vehicle,
        controller: ControllerKind,
    ) -> Result<Series, ParamError> {
        self.series_with_genset_line(base_engine, vehicle, controller, GensetLine::build)
    }

    /// [`TruckSpec::series`] with the genset line from `genset_line` (see
    /// [`Series::with_genset_line`]).
    pub fn series_with_genset_line(
        &self,
        base_engine: &Engine,
        vehicle: &Vehicle,
        controller: ControllerKind,
        genset_line: impl FnOnce(&Engine, &Machine, f64) -> Result<GensetLine, ParamError>,
    ) -> Result<Series, ParamError> {
        let s = &self.series;
        let f = |e: ParamError| ParamError {
            field: e.field.replacen("powertrain", "series", 1),
            ..e
        };
        let engine = self
            .stroked(base_engine)?
            .scaled_to_power(positive("series.engine_power_w", s.engine_power_w)?)
            .map_err(|e| e.within("series.engine"))?;
        let generator = Machine::generator(s.generator_power_w)
            .map_err(|e| e.within("series.generator_power_w"))?;
        let motor = Machine::traction_motor(s.motor_peak_torque_nm)
            .map_err(|e| e.within("series.motor_peak_torque_nm"))?;
        let ress = match s.storage_type {
            StorageType::Ultracapacitor => {
                let cell = UltracapCell {
                    resistance_ohm: s.cell_resistance_ohm,
                    ..UltracapCell::default()
                };
                Ress::ultracapacitor(cell, s.storage_series, s.storage_parallel)
            }
            StorageType::Nimh => {
                Ress::nimh(NimhCell::default(), s.storage_series, s.storage_parallel)
            }
        }
        .map_err(|e| e.within("series.storage"))?;
        let controller = match controller {
            ControllerKind::Ecms => Controller::Ecms(self.ecms.clone()),
            ControllerKind::Thermostat => Controller::Thermostat(self.thermostat.clone()),
        };
        Series::with_genset_line(
            SeriesParams {
                engine,
                generator,
                motor,
                motor_count: s.motor_count,
                axle_ratio: s.axle_ratio,
                gearbox_ratios: s.gearbox_ratios.clone(),
                driveline_efficiency: s.driveline_efficiency,
                ress,
                dcdc_efficiency: s.dcdc_efficiency,
                electric_accessory_power_w: s.electric_accessory_power_w,
                mechanical_accessory_power_w: s.mechanical_accessory_power_w,
                electronics_mass_kg: s.electronics_mass_kg,
                gearbox_mass_kg: s.gearbox_mass_kg,
                wheel_radius_m: self.vehicle.wheel_radius_m,
                controller,
            },
            vehicle.glider_mass_kg() + vehicle.payload_kg(),
            genset_line,
        )
        .map_err(f)
    }
}
