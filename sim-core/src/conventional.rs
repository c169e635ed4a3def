//! The conventional powertrain: engine, torque converter, automatic gearbox,
//! final drive, mechanical accessories (the paper's Fig. 4).
//!
//! The step is backward-facing: from the force and speed the wheels need, it
//! picks a gear, solves the torque converter and finds the engine's operating
//! point and fuel rate. When no gear can deliver the force the step says so,
//! and the caller (the forward path) saturates the trace to
//! [`Conventional::max_wheel_force_n`].

use crate::engine::Engine;
use crate::error::{ParamError, in_range, non_negative, positive};

/// Plain values for [`Conventional::new`].
#[derive(Debug, Clone)]
pub struct ConventionalParams {
    pub engine: Engine,
    /// Gearbox ratios, first gear first.
    pub gear_ratios: Vec<f64>,
    pub gearbox_efficiency: f64,
    pub final_drive_ratio: f64,
    pub final_drive_efficiency: f64,
    /// Torque multiplication of the converter at stall (turbine at rest).
    pub converter_stall_ratio: f64,
    /// Mechanical accessories (fan, compressor, steering, alternator) carried
    /// by the engine whenever it runs.
    pub accessory_power_w: f64,
    /// Lowest engine speed the shift logic holds in a gear above first in
    /// normal driving; below it, it downshifts.
    pub min_shift_speed_radps: f64,
    /// Share of the full-load torque the shift logic uses before it
    /// downshifts for power.
    pub shift_torque_share: f64,
    /// Gearbox, converter and transfer case.
    pub transmission_mass_kg: f64,
    pub wheel_radius_m: f64,
}

/// The power flows between the engine and the road, as the gear solve
/// found them.
struct Flows {
    converter_loss_w: f64,
    driveline_loss_w: f64,
    brake_power_w: f64,
    wheel_power_w: f64,
}

/// A validated conventional powertrain.
#[derive(Debug, Clone)]
pub struct Conventional {
    p: ConventionalParams,
    /// Overall ratio engine to wheel per gear (gear × final drive).
    overall: Vec<f64>,
    driveline_efficiency: f64,
}

/// The operating point of one step, with every power flow the energy
/// balance needs. Powers are positive in the direction of traction.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ConventionalStep {
    /// Gear number, 1-based; 0 when the engine idles uncoupled.
    pub gear: u8,
    pub engine_speed_radps: f64,
    pub engine_torque_nm: f64,
    pub fuel_rate_kgps: f64,
    pub fuel_power_w: f64,
    pub engine_loss_w: f64,
    pub converter_loss_w: f64,
    pub driveline_loss_w: f64,
    pub accessory_power_w: f64,
    /// Power absorbed by the friction brakes, at least zero.
    pub brake_power_w: f64,
    /// Power delivered at the wheels (negative when braking).
    pub wheel_power_w: f64,
}

impl Conventional {
    pub fn new(p: ConventionalParams) -> Result<Self, ParamError> {
        let f = "powertrain";
        if p.gear_ratios.is_empty() {
            return Err(ParamError::new(
                format!("{f}.gear_ratios"),
                "needs at least one gear",
            ));
        }
        for (i, g) in p.gear_ratios.iter().enumerate() {
            positive(&format!("{f}.gear_ratios[{i}]"), *g)?;
            if i > 0 && *g >= p.gear_ratios[i - 1] {
                return Err(ParamError::new(
                    format!("{f}.gear_ratios[{i}]"),
                    format!(
                        "ratios must decrease from first gear up, but {g} follows {}",
                        p.gear_ratios[i - 1]
                    ),
                ));
            }
        }
        in_range(
            &format!("{f}.gearbox_efficiency"),
            p.gearbox_efficiency,
            0.5,
            1.0,
        )?;
        positive(&format!("{f}.final_drive_ratio"), p.final_drive_ratio)?;
        in_range(
            &format!("{f}.final_drive_efficiency"),
            p.final_drive_efficiency,
            0.5,
            1.0,
        )?;
        in_range(
            &format!("{f}.converter_stall_ratio"),
            p.converter_stall_ratio,
            1.0,
            5.0,
        )?;
        non_negative(&format!("{f}.accessory_power_w"), p.accessory_power_w)?;
        positive(
            &format!("{f}.min_shift_speed_radps"),
            p.min_shift_speed_radps,
        )?;
        in_range(
            &format!("{f}.shift_torque_share"),
            p.shift_torque_share,
            0.1,
            1.0,
        )?;
        non_negative(&format!("{f}.transmission_mass_kg"), p.transmission_mass_kg)?;
        positive(&format!("{f}.wheel_radius_m"), p.wheel_radius_m)?;
        // The accessories must leave the engine some torque at idle, or the
        // truck could never launch.
        let idle = p.engine.idle_speed_radps();
        if p.accessory_power_w / idle >= p.engine.max_torque_nm(idle) {
            return Err(ParamError::new(
                format!("{f}.accessory_power_w"),
                format!(
                    "{} W takes all of the engine's torque at idle",
                    p.accessory_power_w
                ),
            ));
        }
        let overall = p
            .gear_ratios
            .iter()
            .map(|g| g * p.final_drive_ratio)
            .collect();
        let driveline_efficiency = p.gearbox_efficiency * p.final_drive_efficiency;
        Ok(Self {
            p,
            overall,
            driveline_efficiency,
        })
    }

    pub fn engine(&self) -> &Engine {
        &self.p.engine
    }

    pub fn params(&self) -> &ConventionalParams {
        &self.p
    }

    /// Mass of the parts this model swaps between powertrains.
    pub fn mass_kg(&self) -> f64 {
        self.p.engine.mass_kg() + self.p.transmission_mass_kg
    }

    /// Torque ratio of the converter at a turbine/pump speed ratio: the stall
    /// ratio at rest, falling linearly to 1 at the coupling point (SR = 1),
    /// the usual linear fit of a converter's characteristic.
    #[inline]
    fn converter_torque_ratio(&self, speed_ratio: f64) -> f64 {
        let s = self.p.converter_stall_ratio;
        s - (s - 1.0) * speed_ratio.clamp(0.0, 1.0)
    }

    /// Engine speed and converter torque ratio for a turbine speed: the
    /// converter slips below idle (launch) and is locked above it.
    #[inline]
    fn engine_speed_and_ratio(&self, turbine_radps: f64) -> (f64, f64) {
        let idle = self.p.engine.idle_speed_radps();
        if turbine_radps >= idle {
            (turbine_radps, 1.0)
        } else {
            (idle, self.converter_torque_ratio(turbine_radps / idle))
        }
    }

    /// The most force the wheels can deliver at a speed, over every gear
    /// whose engine speed is in range. This is the forward-facing path.
    pub fn max_wheel_force_n(&self, speed_mps: f64) -> f64 {
        let wheel_radps = speed_mps.max(0.0) / self.p.wheel_radius_m;
        (0..self.overall.len())
            .filter_map(|i| self.gear_force_n(i, wheel_radps))
            .fold(0.0_f64, f64::max)
    }

    /// The most force the wheels can deliver at a speed in each gear, first
    /// gear first: engine torque less the accessories, times the converter
    /// ratio, the gear, the final drive and the driveline efficiency, over the
    /// tire radius (the paper's seven force values). `None` for a gear whose
    /// engine speed is out of range at this speed.
    pub fn gear_max_wheel_forces_n(&self, speed_mps: f64) -> Vec<Option<f64>> {
        let wheel_radps = speed_mps.max(0.0) / self.p.wheel_radius_m;
        (0..self.overall.len())
            .map(|i| self.gear_force_n(i, wheel_radps))
            .collect()
    }

    /// Full-load wheel force in gear `i` (0-based) at a wheel speed.
    #[inline]
    fn gear_force_n(&self, i: usize, wheel_radps: f64) -> Option<f64> {
        let engine = &self.p.engine;
        let ratio = self.overall[i];
        let turbine = wheel_radps * ratio;
        if turbine > engine.max_speed_radps() {
            return None;
        }
        if i > 0 && turbine < engine.idle_speed_radps() {
            // Only first gear launches through the converter.
            return None;
        }
        let (we, tr) = self.engine_speed_and_ratio(turbine);
        let available = engine.max_torque_nm(we) - self.p.accessory_power_w / we;
        Some(available.max(0.0) * tr * ratio * self.driveline_efficiency / self.p.wheel_radius_m)
    }

    /// Solves one step for a wheel force at a (mean) speed. Returns `None`
    /// when no gear can deliver the force: the caller saturates the trace.
    pub fn solve(&self, wheel_force_n: f64, speed_mps: f64) -> Option<ConventionalStep> {
        let r = self.p.wheel_radius_m;
        let wheel_radps = speed_mps.max(0.0) / r;
        let wheel_torque_nm = wheel_force_n * r;
        let wheel_power_w = wheel_force_n * speed_mps.max(0.0);
        let engine = &self.p.engine;
        let idle = engine.idle_speed_radps();

        if wheel_force_n <= 0.0 {
            return Some(self.coast_or_brake(wheel_torque_nm, wheel_radps, wheel_power_w));
        }

        // Normal shift logic: the highest gear that keeps the engine above
        // its shift speed and within a share of its full-load torque.
        // Failing that, any gear that can deliver the torque at all.
        let n = self.overall.len();
        for pass in 0..2 {
            for i in (0..n).rev() {
                let ratio = self.overall[i];
                let turbine = wheel_radps * ratio;
                if turbine > engine.max_speed_radps() {
                    continue;
                }
                if i > 0
                    && turbine
                        < if pass == 0 {
                            self.p.min_shift_speed_radps
                        } else {
                            idle
                        }
                {
                    continue;
                }
                let (we, tr) = self.engine_speed_and_ratio(turbine);
                let turbine_torque = wheel_torque_nm / (ratio * self.driveline_efficiency);
                let pump_torque = turbine_torque / tr;
                let acc_torque = self.p.accessory_power_w / we;
                let engine_torque = pump_torque + acc_torque;
                let limit = engine.max_torque_nm(we)
                    * if pass == 0 {
                        self.p.shift_torque_share
                    } else {
                        1.0
                    };
                if engine_torque > limit * (1.0 + 1e-12) {
                    continue;
                }
                let turbine_power = turbine_torque * turbine;
                let pump_power = pump_torque * we;
                return Some(self.finish(
                    i as u8 + 1,
                    we,
                    engine_torque,
                    Flows {
                        converter_loss_w: pump_power - turbine_power,
                        driveline_loss_w: turbine_power - wheel_power_w,
                        brake_power_w: 0.0,
                        wheel_power_w,
                    },
                ));
            }
        }
        None
    }

    /// Braking or coasting: the engine is motored in gear down to idle
    /// (fuel cut off, absorbing up to its closed-throttle torque) and the
    /// friction brakes take the rest. Below idle the converter uncouples and
    /// the engine idles on its accessories.
    fn coast_or_brake(
        &self,
        wheel_torque_nm: f64,
        wheel_radps: f64,
        wheel_power_w: f64,
    ) -> ConventionalStep {
        let engine = &self.p.engine;
        let idle = engine.idle_speed_radps();
        let n = self.overall.len();
        let gear = (0..n).rev().find(|&i| {
            let t = wheel_radps * self.overall[i];
            t >= self.p.min_shift_speed_radps && t <= engine.max_speed_radps()
        });
        if let Some(i) = gear {
            let ratio = self.overall[i];
            let we = wheel_radps * ratio;
            let acc_torque = self.p.accessory_power_w / we;
            // Torque that reaches the engine from the wheels, after the
            // driveline has taken its losses on the way back.
            let back_torque = wheel_torque_nm * self.driveline_efficiency / ratio;
            let wanted = back_torque + acc_torque;
            let engine_torque = wanted.max(engine.closed_throttle_torque_nm(we));
            // The share of the wheel torque the driveline carried.
            let carried_back = (engine_torque - acc_torque).min(0.0);
            let carried_wheel_power = carried_back * we / self.driveline_efficiency;
            let brake = (carried_wheel_power - wheel_power_w).max(0.0);
            let turbine_power = carried_back * we;
            return self.finish(
                i as u8 + 1,
                we,
                engine_torque,
                Flows {
                    converter_loss_w: 0.0,
                    driveline_loss_w: turbine_power - carried_wheel_power,
                    brake_power_w: brake,
                    wheel_power_w,
                },
            );
        }
        let acc_torque = self.p.accessory_power_w / idle;
        self.finish(
            0,
            idle,
            acc_torque,
            Flows {
                converter_loss_w: 0.0,
                driveline_loss_w: 0.0,
                brake_power_w: -wheel_power_w,
                wheel_power_w,
            },
        )
    }

    fn finish(
        &self,
        gear: u8,
        engine_speed_radps: f64,
        engine_torque_nm: f64,
        flows: Flows,
    ) -> ConventionalStep {
        let Flows {
            converter_loss_w,
            driveline_loss_w,
            brake_power_w,
            wheel_power_w,
        } = flows;
        let engine = &self.p.engine;
        let fuel_rate_kgps = engine.fuel_rate_kgps(engine_speed_radps, engine_torque_nm);
        let fuel_power_w = fuel_rate_kgps * engine.fuel_lhv_jpkg();
        let shaft_power_w = engine_torque_nm * engine_speed_radps;
        ConventionalStep {
            gear,
            engine_speed_radps,
            engine_torque_nm,
            fuel_rate_kgps,
            fuel_power_w,
            engine_loss_w: fuel_power_w - shaft_power_w,
            converter_loss_w,
            driveline_loss_w,
            accessory_power_w: self.p.accessory_power_w,
            brake_power_w,
            wheel_power_w,
        }
    }
}

impl crate::powertrain::Powertrain for Conventional {
    type State = ();

    fn mass_kg(&self) -> f64 {
        Conventional::mass_kg(self)
    }

    fn reflected_inertia_kgm2(&self) -> f64 {
        // The engine's inertia depends on the gear and is left out: over a
        // cycle it stores and returns energy, and the quasi-static model
        // keeps the driveline rigid (a documented simplification).
        0.0
    }

    fn max_wheel_force_n(&self, _state: &(), speed_mps: f64, _dt_s: f64) -> f64 {
        Conventional::max_wheel_force_n(self, speed_mps)
    }

    fn sustained_wheel_force_n(&self, speed_mps: f64) -> f64 {
        Conventional::max_wheel_force_n(self, speed_mps)
    }

    fn step(
        &self,
        _state: &(),
        wheel_force_n: f64,
        speed_mps: f64,
        _dt_s: f64,
    ) -> Option<(crate::powertrain::StepPowers, ())> {
        let s = self.solve(wheel_force_n, speed_mps)?;
        Some((
            crate::powertrain::StepPowers {
                fuel_rate_kgps: s.fuel_rate_kgps,
                fuel_power_w: s.fuel_power_w,
                wheel_power_w: s.wheel_power_w,
                brake_power_w: s.brake_power_w,
                engine_loss_w: s.engine_loss_w,
                converter_loss_w: s.converter_loss_w,
                driveline_loss_w: s.driveline_loss_w,
                accessory_power_w: s.accessory_power_w,
                engine_speed_radps: s.engine_speed_radps,
                engine_torque_nm: s.engine_torque_nm,
                gear: s.gear,
                ..Default::default()
            },
            (),
        ))
    }

    fn stored_energy_j(&self, _state: &()) -> f64 {
        0.0
    }

    fn soe(&self, _state: &()) -> Option<f64> {
        None
    }

    fn soe_limits(&self) -> Option<(f64, f64)> {
        None
    }

    fn fuel_density_kgpm3(&self) -> f64 {
        self.p.engine.fuel_density_kgpm3()
    }

    fn fuel_per_stored_joule_kg(&self) -> f64 {
        0.0
    }
}
