//! The truck as a user describes it: plain serde data (from `fmtv.toml` or
//! any vehicle file), SI units in every field name, turned into validated
//! components by [`TruckSpec::conventional`] and [`TruckSpec::series`].
//!
//! Reading the file is the caller's business; so is any tabulated engine map
//! the file points to, which arrives here as an already-built [`Engine`],
//! and of the machine maps `[series] motor_map_file` and
//! `generator_map_file` name, which arrive as [`MachineMaps`] data.

use serde::Deserialize;

use crate::control::{Controller, EcmsParams, ThermostatParams};
use crate::conventional::{Conventional, ConventionalParams};
use crate::converter::{Converter, default_characteristic};
use crate::engine::{Engine, Rating};
use crate::error::{ParamError, in_range, positive};
use crate::genset::GensetDynamicsParams;
use crate::machine::{Machine, MachineMapData};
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
    /// Genset transients of the series hybrid: start cost, shaft inertia,
    /// minimum on and off times (every field optional; see `crate::genset`).
    #[serde(default)]
    pub genset: GensetDynamicsParams,
    /// The truck's accessory demand, one for both powertrains.
    #[serde(default)]
    pub accessories: AccessorySpec,
}

/// The accessory demand of the truck, the same whichever powertrain serves
/// it, so that a comparison of the two is like for like: a conventional
/// truck drives all of it from the engine, by belts and its alternator; a
/// series hybrid drives `electric_w` from its bus, always, and `engine_w`
/// from its genset engine while that runs. `[conventional]
/// accessory_power_w` and `[series] electric_accessory_power_w` and
/// `mechanical_accessory_power_w` override it for one powertrain.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AccessorySpec {
    /// Loads a hybrid electrifies: cooling fan, air compressor, power
    /// steering and the 24 V loads an alternator carries, W.
    pub electric_w: f64,
    /// Loads that stay on the engine in either truck (water and oil
    /// pumps), carried only while the engine runs, W.
    pub engine_w: f64,
}

/// 8 kW in all, the middle of the 6-10 kW a medium truck's fan, air
/// compressor, power steering and alternator average over a cycle (an
/// assumption, as `examples/fmtv.toml` says): 6 kW of it electrified in a
/// hybrid, 2 kW of water and oil pumps left on the engine.
impl Default for AccessorySpec {
    fn default() -> Self {
        Self {
            electric_w: 6000.0,
            engine_w: 2000.0,
        }
    }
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
    /// Rated power of the stock truck's engine.
    pub max_power_w: f64,
    // Table 2 fidelity.
    /// Rated peak torque of the stock engine, if the curve's own is not
    /// it: the full-load curve is capped so that it makes this torque at
    /// `max_power_w` (paper Table 2: 1128 N·m at 246 kW), and keeps the
    /// same torque-to-power ratio when a design resizes the engine.
    #[serde(default)]
    pub max_torque_nm: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConventionalSpec {
    pub gear_ratios: Vec<f64>,
    pub gearbox_efficiency: f64,
    pub final_drive_ratio: f64,
    pub final_drive_efficiency: f64,
    pub converter_stall_ratio: f64,
    /// The accessories on the engine; without it, the whole of the truck's
    /// `[accessories]` demand.
    #[serde(default)]
    pub accessory_power_w: Option<f64>,
    pub min_shift_speed_radps: f64,
    pub shift_torque_share: f64,
    pub transmission_mass_kg: f64,
    // The stock reference stays the stock truck.
    /// Engine rating of the conventional truck when a design resizes it
    /// (`engine_hp`); absent, the stock `[engine] max_power_w`. The stock
    /// truck, whose powertrain mass is the reference of "increase in
    /// powertrain mass", always has the stock engine.
    #[serde(default)]
    pub engine_power_w: Option<f64>,
    // Torque converter characteristic and lock-up.
    /// Converter speed ratios (turbine over pump) of the characteristic,
    /// from 0 (stall), below 1; with the two tables below. Absent, the
    /// default shape of [`crate::converter`] at `converter_stall_ratio`,
    /// sized to the engine (an assumption the output names).
    #[serde(default)]
    pub converter_speed_ratios: Option<Vec<f64>>,
    /// Torque ratio at each speed ratio; the first is the stall ratio.
    #[serde(default)]
    pub converter_torque_ratios: Option<Vec<f64>>,
    /// Capacity factor K = pump speed / √(pump torque) at each speed
    /// ratio, rad/s per √(N·m).
    #[serde(default)]
    pub converter_capacity_factors: Option<Vec<f64>>,
    /// Lowest gear with lock-up (1-based); absent, 2.
    #[serde(default)]
    pub lockup_from_gear: Option<u8>,
    /// Turbine speed above which the lock-up clutch engages; absent,
    /// 1100 rpm.
    #[serde(default)]
    pub lockup_speed_radps: Option<f64>,
}

/// Lowest lock-up gear when a vehicle file names none (an assumption:
/// heavy-duty automatics drive first gear through the converter and lock
/// up from second).
pub const DEFAULT_LOCKUP_FROM_GEAR: u8 = 2;
/// Lock-up turbine speed when a vehicle file names none: 1100 rpm, an
/// assumption above the idle of any heavy-duty diesel.
pub const DEFAULT_LOCKUP_SPEED_RADPS: f64 = 1100.0 * std::f64::consts::PI / 30.0;
/// Sizing of the default converter: the engine at full load stalls the
/// converter at this share of its governed speed (an assumption; 1820 rpm
/// on a 2600 rpm engine).
pub const DEFAULT_STALL_SPEED_SHARE: f64 = 0.7;

impl ConventionalSpec {
    /// The converter the file describes, or the default one sized to
    /// `engine`.
    fn converter(&self, engine: &Engine) -> Result<Converter, ParamError> {
        let f = "conventional";
        in_range(
            &format!("{f}.converter_stall_ratio"),
            self.converter_stall_ratio,
            1.0,
            5.0,
        )?;
        match (
            &self.converter_speed_ratios,
            &self.converter_torque_ratios,
            &self.converter_capacity_factors,
        ) {
            (None, None, None) => {
                let stall = DEFAULT_STALL_SPEED_SHARE * engine.max_speed_radps();
                let k = stall / engine.max_torque_nm(stall).sqrt();
                let (sr, tr, k) = default_characteristic(self.converter_stall_ratio, k);
                Converter::new(f, &sr, &tr, &k)
            }
            (Some(sr), Some(tr), Some(k)) => {
                if let Some(t0) = tr.first()
                    && (t0 - self.converter_stall_ratio).abs() > 1e-9
                {
                    return Err(ParamError::new(
                        format!("{f}.converter_torque_ratios[0]"),
                        format!(
                            "is the stall ratio and must equal converter_stall_ratio {}, got {t0}",
                            self.converter_stall_ratio
                        ),
                    ));
                }
                Converter::new(f, sr, tr, k)
            }
            _ => Err(ParamError::new(
                format!("{f}.converter_speed_ratios"),
                "converter_speed_ratios, converter_torque_ratios and \
                 converter_capacity_factors go together: give all three or none",
            )),
        }
    }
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
    /// The accessories on the bus; without it, `[accessories] electric_w`.
    #[serde(default)]
    pub electric_accessory_power_w: Option<f64>,
    /// The accessories on the genset engine while it runs; without it,
    /// `[accessories] engine_w`.
    #[serde(default)]
    pub mechanical_accessory_power_w: Option<f64>,
    pub electronics_mass_kg: f64,
    pub gearbox_mass_kg: f64,
    /// ADVISOR-style traction motor map (`mc_*` data in SI), relative to
    /// the vehicle file, scaled in torque to `motor_peak_torque_nm`.
    /// Absent, the analytic machine model of [`crate::machine`] is used
    /// (an assumption the output names).
    #[serde(default)]
    pub motor_map_file: Option<String>,
    /// ADVISOR-style generator map (`gc_*` data in SI), relative to the
    /// vehicle file, scaled in power to `generator_power_w`. Absent, the
    /// analytic model.
    #[serde(default)]
    pub generator_map_file: Option<String>,
}

/// The machine maps a vehicle file names, as read by the caller: `None`
/// where the file names none.
#[derive(Debug, Clone, Default)]
pub struct MachineMaps {
    pub motor: Option<MachineMapData>,
    pub generator: Option<MachineMapData>,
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

    /// The file's engine at its own rating: the base engine with the file's
    /// stroke and, if the file gives a rated torque, the full-load curve
    /// capped to reproduce it at the stock rating. Every engine of a design
    /// is this one scaled. Rating is the dear part of building an engine
    /// (the cap is found by bisection, each trial a scan of the full-load
    /// curve), so an engine this returned is marked, and rating it again
    /// for a file with the same stroke, torque and stock power is a copy:
    /// an evaluator rates once and passes the result as the base engine.
    pub fn rated_engine(&self, base_engine: &Engine) -> Result<Engine, ParamError> {
        let rating = Rating {
            stroke_bits: self.engine.stroke_m.map(f64::to_bits),
            torque_bits: self.engine.max_torque_nm.map(f64::to_bits),
            power_bits: self.engine.max_power_w.to_bits(),
        };
        if base_engine.rated_as() == Some(rating) {
            return Ok(base_engine.clone());
        }
        let mut engine = self.stroked(base_engine)?;
        if let Some(torque) = self.engine.max_torque_nm {
            let stock_w = positive("engine.max_power_w", self.engine.max_power_w)?;
            positive("engine.max_torque_nm", torque)?;
            engine = engine
                .scaled_to_power(stock_w)
                .and_then(|e| e.with_torque_to_power(torque / stock_w))
                .map_err(|e| e.within("engine"))?;
        }
        Ok(engine.marked_rated(rating))
    }

    /// The rated engine (see [`TruckSpec::rated_engine`]) scaled to
    /// `power_w` (`field` names where that power came from, `scope` where
    /// the engine's own errors belong).
    fn engine_at(
        &self,
        base_engine: &Engine,
        field: &str,
        scope: &str,
        power_w: f64,
    ) -> Result<Engine, ParamError> {
        self.rated_engine(base_engine)?
            .scaled_to_power(positive(field, power_w)?)
            .map_err(|e| e.within(scope))
    }

    /// The stock conventional truck: the file's `[conventional]` table on
    /// the stock engine, whatever a design sets. Its mass is the reference
    /// of "increase in powertrain mass".
    pub fn stock_conventional(&self, base_engine: &Engine) -> Result<Conventional, ParamError> {
        let mut stock = self.clone();
        stock.conventional.engine_power_w = None;
        stock.conventional(base_engine)
    }

    /// The conventional powertrain, on the given base engine scaled to the
    /// design's engine power (`conventional.engine_power_w`) or, without
    /// one, the stock engine power.
    pub fn conventional(&self, base_engine: &Engine) -> Result<Conventional, ParamError> {
        let c = &self.conventional;
        let engine = match c.engine_power_w {
            Some(w) => self.engine_at(base_engine, "conventional.engine_power_w", "engine", w)?,
            None => self.engine_at(
                base_engine,
                "engine.max_power_w",
                "engine",
                self.engine.max_power_w,
            )?,
        };
        let converter = c.converter(&engine)?;
        Conventional::new(ConventionalParams {
            engine,
            gear_ratios: c.gear_ratios.clone(),
            gearbox_efficiency: c.gearbox_efficiency,
            final_drive_ratio: c.final_drive_ratio,
            final_drive_efficiency: c.final_drive_efficiency,
            converter,
            lockup_from_gear: c.lockup_from_gear.unwrap_or(DEFAULT_LOCKUP_FROM_GEAR),
            lockup_speed_radps: c.lockup_speed_radps.unwrap_or(DEFAULT_LOCKUP_SPEED_RADPS),
            accessory_power_w: c
                .accessory_power_w
                .unwrap_or(self.accessories.electric_w + self.accessories.engine_w),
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
        let stock = self.stock_conventional(base_engine)?;
        self.vehicle_with_stock_mass(stock.mass_kg())
    }

    /// [`TruckSpec::vehicle`] given the mass of the stock powertrain, which
    /// nothing of the vehicle table (the tires included) enters: how an
    /// evaluator makes a test's vehicle at another tire pressure without
    /// building the stock truck again.
    pub fn vehicle_with_stock_mass(
        &self,
        stock_powertrain_mass_kg: f64,
    ) -> Result<Vehicle, ParamError> {
        let v = &self.vehicle;
        Vehicle::new(VehicleParams {
            curb_mass_kg: v.curb_mass_kg,
            payload_kg: v.payload_kg,
            stock_powertrain_mass_kg,
            drag_coefficient: v.drag_coefficient,
            frontal_area_m2: v.frontal_area_m2,
            air_density_kgpm3: v.air_density_kgpm3,
            wheel_radius_m: v.wheel_radius_m,
            rotating_inertia_kgm2: v.rotating_inertia_kgm2,
            running_gear: self.running_gear()?,
        })
    }

    /// The series hybrid the file's `[series]` table describes, for a truck
    /// of the given glider and payload, with analytic machines: refused if
    /// the file names a machine map (use [`TruckSpec::series_with_maps`]).
    pub fn series(
        &self,
        base_engine: &Engine,
        vehicle: &Vehicle,
        controller: ControllerKind,
    ) -> Result<Series, ParamError> {
        self.series_with(
            base_engine,
            &MachineMaps::default(),
            vehicle,
            controller,
            GensetLine::build,
        )
    }

    /// The series hybrid with the machine maps the file names. A map the
    /// file names must be given, and a map given must be named, so that the
    /// loss model is always the one the file chose.
    pub fn series_with_maps(
        &self,
        base_engine: &Engine,
        maps: &MachineMaps,
        vehicle: &Vehicle,
        controller: ControllerKind,
    ) -> Result<Series, ParamError> {
        self.series_with(base_engine, maps, vehicle, controller, GensetLine::build)
    }

    /// [`TruckSpec::series_with_maps`] with the genset line from
    /// `genset_line` (see [`Series::with_genset_line`]): how an evaluator of
    /// many designs shares one line between those with the same genset.
    pub fn series_with(
        &self,
        base_engine: &Engine,
        maps: &MachineMaps,
        vehicle: &Vehicle,
        controller: ControllerKind,
        genset_line: impl FnOnce(&Engine, &Machine, f64) -> Result<GensetLine, ParamError>,
    ) -> Result<Series, ParamError> {
        let s = &self.series;
        let f = |e: ParamError| ParamError {
            field: e.field.replacen("powertrain", "series", 1),
            ..e
        };
        let engine = self.engine_at(
            base_engine,
            "series.engine_power_w",
            "series.engine",
            s.engine_power_w,
        )?;
        let generator = match (&s.generator_map_file, &maps.generator) {
            (None, None) => Machine::generator(s.generator_power_w)
                .map_err(|e| e.within("series.generator_power_w"))?,
            (Some(_), Some(map)) => {
                positive("series.generator_power_w", s.generator_power_w)?;
                Machine::generator_from_map(map, s.generator_power_w)
                    .map_err(|e| e.within("series.generator_map_file"))?
            }
            (named, _) => return Err(map_mismatch("series.generator_map_file", named.is_some())),
        };
        let motor = match (&s.motor_map_file, &maps.motor) {
            (None, None) => Machine::traction_motor(s.motor_peak_torque_nm)
                .map_err(|e| e.within("series.motor_peak_torque_nm"))?,
            (Some(_), Some(map)) => {
                positive("series.motor_peak_torque_nm", s.motor_peak_torque_nm)?;
                Machine::traction_motor_from_map(map, s.motor_peak_torque_nm)
                    .map_err(|e| e.within("series.motor_map_file"))?
            }
            (named, _) => return Err(map_mismatch("series.motor_map_file", named.is_some())),
        };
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
                electric_accessory_power_w: s
                    .electric_accessory_power_w
                    .unwrap_or(self.accessories.electric_w),
                mechanical_accessory_power_w: s
                    .mechanical_accessory_power_w
                    .unwrap_or(self.accessories.engine_w),
                electronics_mass_kg: s.electronics_mass_kg,
                gearbox_mass_kg: s.gearbox_mass_kg,
                wheel_radius_m: self.vehicle.wheel_radius_m,
                controller,
                genset_dynamics: self.genset.clone(),
            },
            vehicle.glider_mass_kg() + vehicle.payload_kg(),
            genset_line,
        )
        .map_err(f)
    }
}

/// The error for a machine map named but not given, or given but not named.
fn map_mismatch(field: &str, named: bool) -> ParamError {
    ParamError::new(
        field,
        if named {
            "names a map that was not loaded"
        } else {
            "no map is named, but one was given"
        },
    )
}
