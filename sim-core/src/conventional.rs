//! The conventional powertrain: engine, torque converter, automatic gearbox,
//! final drive, mechanical accessories (the paper's Fig. 4).
//!
//! The step is backward-facing: from the force and speed the wheels need, it
//! picks a gear, solves the torque converter and finds the engine's operating
//! point and fuel rate. When no gear can deliver the force the step says so,
//! and the caller (the forward path) saturates the trace to
//! [`Conventional::max_wheel_force_n`].
//!
//! The converter ([`crate::converter`]) slips through its K-factor and
//! torque-ratio characteristic until its lock-up clutch engages, from
//! `lockup_from_gear` up and above `lockup_speed_radps` of turbine speed.
//! Locked, the engine turns with the wheels and its inertia is reflected
//! through the gears (by the square of the overall ratio): accelerating it
//! takes engine torque, and that power is a ledger entry of its own
//! (`engine_inertia_w`), returned when the engine slows. Slipping, the
//! converter sets the engine speed and decouples its inertia from the
//! wheels (the quasi-static model has no state for the engine speed).

use crate::converter::Converter;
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
    /// The torque converter's characteristic.
    pub converter: Converter,
    /// Lowest gear (1-based) in which the lock-up clutch engages.
    pub lockup_from_gear: u8,
    /// Turbine speed above which the lock-up clutch engages in those gears.
    pub lockup_speed_radps: f64,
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
    engine_inertia_w: f64,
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
    /// Power into the engine's rotating inertia (negative as it slows).
    pub engine_inertia_w: f64,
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
        if p.lockup_from_gear == 0 || usize::from(p.lockup_from_gear) > p.gear_ratios.len() + 1 {
            return Err(ParamError::new(
                format!("{f}.lockup_from_gear"),
                format!(
                    "must be a gear from 1 to {} (or {} for no lock-up), got {}",
                    p.gear_ratios.len(),
                    p.gear_ratios.len() + 1,
                    p.lockup_from_gear
                ),
            ));
        }
        non_negative(&format!("{f}.lockup_speed_radps"), p.lockup_speed_radps)?;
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

    /// Whether the lock-up clutch is engaged in gear `i` (0-based) at a
    /// turbine speed: only in the lock-up gears, above the lock-up speed
    /// and never below idle.
    #[inline]
    fn locked(&self, i: usize, turbine_radps: f64) -> bool {
        i + 1 >= usize::from(self.p.lockup_from_gear)
            && turbine_radps >= self.p.lockup_speed_radps
            && turbine_radps >= self.p.engine.idle_speed_radps()
    }

    /// Full-load turbine torque with the converter slipping: the engine
    /// settles where the converter absorbs what it can give, above idle
    /// and up to its governed speed.
    fn slipping_turbine_torque_nm(&self, turbine_radps: f64) -> f64 {
        let engine = &self.p.engine;
        let acc = self.p.accessory_power_w;
        let available = |w: f64| (engine.max_torque_nm(w) - acc / w).max(0.0);
        let lo = engine.idle_speed_radps().max(turbine_radps);
        let hi = engine.max_speed_radps();
        let surplus = |w: f64| {
            available(w)
                - self
                    .p
                    .converter
                    .at_pump_speed(turbine_radps, w)
                    .pump_torque_nm
        };
        if surplus(lo) <= 0.0 {
            // The converter loads the engine past its torque at the lowest
            // speed it can turn: the engine pulls down to it.
            let op = self.p.converter.at_pump_speed(turbine_radps, lo);
            return op.turbine_torque_nm / op.pump_torque_nm.max(1e-12) * available(lo);
        }
        if surplus(hi) >= 0.0 {
            return self
                .p
                .converter
                .at_pump_speed(turbine_radps, hi)
                .turbine_torque_nm;
        }
        // The surplus falls smoothly from positive to negative: regula
        // falsi with the Illinois correction converges in a few steps.
        let (mut a, mut fa, mut b, mut fb) = (lo, surplus(lo), hi, surplus(hi));
        let mut side = 0;
        let mut w = a;
        for _ in 0..40 {
            w = (a * fb - b * fa) / (fb - fa);
            let fw = surplus(w);
            if fw.abs() <= 1e-9 * available(w).max(1.0) || (b - a) < 1e-9 * hi {
                break;
            }
            if (fw > 0.0) == (fa > 0.0) {
                a = w;
                fa = fw;
                if side == -1 {
                    fb *= 0.5;
                }
                side = -1;
            } else {
                b = w;
                fb = fw;
                if side == 1 {
                    fa *= 0.5;
                }
                side = 1;
            }
        }
        self.p
            .converter
            .at_pump_speed(turbine_radps, w)
            .turbine_torque_nm
    }

    /// The most force the wheels can deliver at a speed, over every gear
    /// whose engine speed is in range. This is the forward-facing path.
    pub fn max_wheel_force_n(&self, speed_mps: f64) -> f64 {
        let wheel_radps = speed_mps.max(0.0) / self.p.wheel_radius_m;
        (0..self.overall.len())
            .filter_map(|i| self.gear_force_n(i, wheel_radps))
            .fold(0.0_f64, f64::max)
    }

    /// [`Conventional::max_wheel_force_n`] and the engine inertia its gear
    /// reflects to the wheels (`J·ratio²·η`, kg·m²) if that gear is locked,
    /// which accelerating at that force also accelerates.
    pub fn max_wheel_force_and_inertia(&self, speed_mps: f64) -> (f64, f64) {
        let wheel_radps = speed_mps.max(0.0) / self.p.wheel_radius_m;
        let mut best = (0.0_f64, 0.0);
        for i in 0..self.overall.len() {
            if let Some(f) = self.gear_force_n(i, wheel_radps)
                && f > best.0
            {
                let ratio = self.overall[i];
                let inertia = if self.locked(i, wheel_radps * ratio) {
                    self.p.engine.inertia_kgm2() * ratio * ratio * self.driveline_efficiency
                } else {
                    0.0
                };
                best = (f, inertia);
            }
        }
        best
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
        let turbine_torque = if self.locked(i, turbine) {
            (engine.max_torque_nm(turbine) - self.p.accessory_power_w / turbine).max(0.0)
        } else {
            self.slipping_turbine_torque_nm(turbine)
        };
        Some(turbine_torque * ratio * self.driveline_efficiency / self.p.wheel_radius_m)
    }

    /// Solves one step for a wheel force at a (mean) speed, steadily.
    /// Returns `None` when no gear can deliver the force: the caller
    /// saturates the trace.
    pub fn solve(&self, wheel_force_n: f64, speed_mps: f64) -> Option<ConventionalStep> {
        self.solve_accelerating(wheel_force_n, speed_mps, 0.0)
    }

    /// Solves one step for a wheel force at a (mean) speed while the truck
    /// accelerates at `accel_mps2`: in a locked gear the engine's inertia
    /// takes its share of the engine torque.
    pub fn solve_accelerating(
        &self,
        wheel_force_n: f64,
        speed_mps: f64,
        accel_mps2: f64,
    ) -> Option<ConventionalStep> {
        let r = self.p.wheel_radius_m;
        let inertia = self.p.engine.inertia_kgm2();
        let wheel_alpha = if accel_mps2.is_finite() {
            accel_mps2 / r
        } else {
            0.0
        };
        let wheel_radps = speed_mps.max(0.0) / r;
        let wheel_torque_nm = wheel_force_n * r;
        let wheel_power_w = wheel_force_n * speed_mps.max(0.0);
        let engine = &self.p.engine;
        let idle = engine.idle_speed_radps();

        if wheel_force_n <= 0.0 {
            return Some(self.coast_or_brake(
                wheel_torque_nm,
                wheel_radps,
                wheel_power_w,
                wheel_alpha,
            ));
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
                let turbine_torque = wheel_torque_nm / (ratio * self.driveline_efficiency);
                let limit_share = if pass == 0 {
                    self.p.shift_torque_share
                } else {
                    1.0
                };
                let (we, engine_torque, flows) = if self.locked(i, turbine) {
                    // Locked: the engine turns with the turbine and its
                    // inertia, geared by `ratio`, takes its share.
                    let we = turbine;
                    let inertia_torque = inertia * wheel_alpha * ratio;
                    let engine_torque =
                        turbine_torque + self.p.accessory_power_w / we + inertia_torque;
                    let turbine_power = turbine_torque * turbine;
                    (
                        we,
                        engine_torque,
                        Flows {
                            engine_inertia_w: inertia_torque * we,
                            converter_loss_w: 0.0,
                            driveline_loss_w: turbine_power - wheel_power_w,
                            brake_power_w: 0.0,
                            wheel_power_w,
                        },
                    )
                } else {
                    let conv = &self.p.converter;
                    let mut op = conv.for_turbine_torque(turbine, turbine_torque);
                    if op.pump_speed_radps < idle {
                        // The engine cannot idle slower: at idle the
                        // converter creeps with more torque than needed,
                        // and the brakes hold the rest.
                        op = conv.at_pump_speed(turbine, idle);
                    }
                    let we = op.pump_speed_radps;
                    if we > engine.max_speed_radps() {
                        continue;
                    }
                    let engine_torque = op.pump_torque_nm + self.p.accessory_power_w / we;
                    let pump_power = op.pump_torque_nm * we;
                    let turbine_power = op.turbine_torque_nm * turbine;
                    let brake =
                        (turbine_power * self.driveline_efficiency - wheel_power_w).max(0.0);
                    (
                        we,
                        engine_torque,
                        Flows {
                            engine_inertia_w: 0.0,
                            converter_loss_w: pump_power - turbine_power,
                            driveline_loss_w: turbine_power - wheel_power_w - brake,
                            brake_power_w: brake,
                            wheel_power_w,
                        },
                    )
                };
                let limit = engine.max_torque_nm(we) * limit_share;
                if engine_torque > limit * (1.0 + 1e-12) {
                    continue;
                }
                return Some(self.finish(i as u8 + 1, we, engine_torque, flows));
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
        wheel_alpha: f64,
    ) -> ConventionalStep {
        let engine = &self.p.engine;
        let idle = engine.idle_speed_radps();
        let n = self.overall.len();
        // Engine braking needs the lock-up clutch: a slipping converter
        // passes next to nothing backwards.
        let gear = (0..n).rev().find(|&i| {
            let t = wheel_radps * self.overall[i];
            t >= self.p.min_shift_speed_radps && t <= engine.max_speed_radps() && self.locked(i, t)
        });
        if let Some(i) = gear {
            let ratio = self.overall[i];
            let we = wheel_radps * ratio;
            let acc_torque = self.p.accessory_power_w / we;
            let inertia_torque = self.p.engine.inertia_kgm2() * wheel_alpha * ratio;
            // Torque that reaches the engine from the wheels, after the
            // driveline has taken its losses on the way back.
            let back_torque = wheel_torque_nm * self.driveline_efficiency / ratio;
            let wanted = back_torque + acc_torque + inertia_torque;
            let engine_torque = wanted.max(engine.closed_throttle_torque_nm(we));
            // What the engine shaft passes into the driveline: the wheels'
            // pull where the engine can absorb it, else what its friction,
            // accessories and slowing inertia leave.
            let carried = engine_torque - acc_torque - inertia_torque;
            let pump_power = carried * we;
            let at_wheels = if pump_power >= 0.0 {
                pump_power * self.driveline_efficiency
            } else {
                pump_power / self.driveline_efficiency
            };
            let brake = (at_wheels - wheel_power_w).max(0.0);
            return self.finish(
                i as u8 + 1,
                we,
                engine_torque,
                Flows {
                    engine_inertia_w: inertia_torque * we,
                    converter_loss_w: 0.0,
                    driveline_loss_w: pump_power - wheel_power_w - brake,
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
                engine_inertia_w: 0.0,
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
            engine_inertia_w,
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
            engine_inertia_w,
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

    /// The engine idles whenever the truck is stopped: nothing to change.
    fn launch_state(&self, state: &()) {
        *state
    }

    fn mass_kg(&self) -> f64 {
        Conventional::mass_kg(self)
    }

    fn reflected_inertia_kgm2(&self) -> f64 {
        // The engine's inertia depends on the gear and the lock-up clutch,
        // so it is not a fixed inertia at the wheels: each step takes it
        // into account (`step_accelerating`).
        0.0
    }

    fn max_wheel_force_n(&self, _state: &(), speed_mps: f64, _dt_s: f64) -> f64 {
        Conventional::max_wheel_force_n(self, speed_mps)
    }

    fn max_wheel_force_and_inertia(&self, _state: &(), speed_mps: f64, _dt_s: f64) -> (f64, f64) {
        Conventional::max_wheel_force_and_inertia(self, speed_mps)
    }

    fn sustained_wheel_force_n(&self, speed_mps: f64) -> f64 {
        Conventional::max_wheel_force_n(self, speed_mps)
    }

    fn step(
        &self,
        state: &(),
        wheel_force_n: f64,
        speed_mps: f64,
        dt_s: f64,
    ) -> Option<(crate::powertrain::StepPowers, ())> {
        self.step_accelerating(state, wheel_force_n, speed_mps, 0.0, dt_s)
    }

    fn step_accelerating(
        &self,
        _state: &(),
        wheel_force_n: f64,
        speed_mps: f64,
        accel_mps2: f64,
        _dt_s: f64,
    ) -> Option<(crate::powertrain::StepPowers, ())> {
        let s = self.solve_accelerating(wheel_force_n, speed_mps, accel_mps2)?;
        Some((
            crate::powertrain::StepPowers {
                fuel_rate_kgps: s.fuel_rate_kgps,
                fuel_power_w: s.fuel_power_w,
                wheel_power_w: s.wheel_power_w,
                brake_power_w: s.brake_power_w,
                engine_loss_w: s.engine_loss_w,
                engine_inertia_w: s.engine_inertia_w,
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
