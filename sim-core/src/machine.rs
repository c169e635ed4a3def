//! Electric machines with their inverters: the traction motors and the generator.
//!
//! The paper scales machine maps with torque, following the practice of using
//! one stator/rotor lamination for a family of machines and stacking more
//! laminations for more torque; torque is then nearly linear with stack
//! length. This module owns that scaling and a quasi-static operating-point
//! model built on it. The model is our own analytic design (it is not copied
//! from any data file) so that scaling can be derived rather than assumed:
//!
//! * Envelope: peak torque is constant up to a base speed and then falls as
//!   `1/ω` (constant power) up to the maximum speed; above it nothing is
//!   available. The continuous (rated) torque is the peak divided by
//!   [`PEAK_TO_RATED`] = 1.5, an assumption typical of liquid-cooled traction
//!   machines that may run at peak for tens of seconds.
//! * Machine loss: `k_cu T² + k_h |ω| + k_e ω² + P_0` (copper, hysteresis and
//!   bearing friction, eddy current and windage, constant auxiliaries such
//!   as the resolver and cooling pump).
//! * Inverter loss: a constant switching term plus a conduction term
//!   proportional to the current. With the bus voltage treated as nominally
//!   constant, current is proportional to AC power, so conduction loss is a
//!   fixed fraction of `|P_ac|` (see [`INVERTER_CONDUCTION_FRACTION`]).
//!
//! Scaling with the stack-length factor `s` (s = 1 is the base design):
//! torque at a given current is proportional to flux linkage, which is
//! proportional to stack length, so `T ∝ s`. Winding resistance is dominated
//! by the active length (end turns neglected), so `R ∝ s`; at a torque `T` the
//! current is `T / (k_t s)`, and copper loss `I²R ∝ (T/s)² s = T²/s`: the
//! copper coefficient scales as `1/s`. Iron volume, rotor surface and rotor
//! mass are all proportional to `s`, so iron, windage, friction and the
//! constant terms scale as `s`. Together these give the exact map scaling
//! `loss(s, s·T, ω) = s · loss(1, T, ω)`: the efficiency map in per-unit
//! torque is the same for every member of the family, as the paper's
//! scalable map assumes.
//!
//! Tabulated machines ([`MachineMapData`], ADVISOR `mc_*`/`gc_*` data in SI)
//! are the other loss model: the map's efficiency becomes a loss table at
//! its grid nodes, as ADVISOR itself computes it, and a lookup is one
//! bilinear interpolation. A map is scaled the common ADVISOR way, linearly
//! in torque with the speed axis kept: a scale factor `s` multiplies the
//! torque axis, the torque limits, the losses, the mass and the inertia,
//! so that `loss(s, s·T, ω) = s · loss(1, T, ω)` exactly as for the analytic
//! family. A traction motor map is scaled by its peak torque, a generator
//! map by its rated (continuous) power, which at a kept speed axis is the
//! same factor on torque. The map's loss includes the inverter (ADVISOR
//! measures motor plus controller), so for a map machine the whole loss is
//! reported as `machine_loss_w` and `inverter_loss_w` is zero.
//!
//! Sign convention: shaft torque positive is motoring (the shaft delivers
//! power), negative is generating. DC power positive is drawn from the bus.
//! `dc_power_w = shaft_power_w + machine_loss_w + inverter_loss_w` holds for
//! every operating point, and both losses are never negative; when
//! generating with losses larger than the shaft power, the machine draws from
//! the bus and the identity still holds.

use serde::Deserialize;

use crate::error::{ParamError, non_negative, positive};
use crate::map::{Table1d, Table2d, check_grid};

/// Peak torque over continuous (rated) torque, at every speed. An assumption:
/// liquid-cooled permanent-magnet traction machines are typically rated for
/// 1.5 to 2 times their continuous torque for short periods.
pub const PEAK_TO_RATED: f64 = 1.5;

/// Copper loss at rated torque, as a fraction of rated power (rated torque at
/// base speed). Calibration of the base design, see [`Machine`].
const COPPER_PU: f64 = 0.035;
/// Hysteresis and bearing-friction loss at base speed, fraction of rated power.
const HYSTERESIS_PU: f64 = 0.018;
/// Eddy-current and windage loss at base speed, fraction of rated power.
const EDDY_PU: f64 = 0.009;
/// Constant loss (resolver, pump, excitation of sensors), fraction of rated power.
const CONSTANT_PU: f64 = 0.004;

/// Inverter switching loss, as a fraction of the machine's peak power
/// (peak torque at base speed). Switching loss depends on DC voltage, current
/// ripple and frequency rather than on load, so it is modelled as constant
/// while the inverter is enabled.
pub const INVERTER_SWITCHING_FRACTION: f64 = 0.002;
/// Inverter conduction loss as a fraction of `|P_ac|`: a lumped device drop of
/// about 1.5 % of the bus voltage (IGBT plus diode at a 650 V bus) makes the
/// conduction loss `V_drop |I| ≈ 0.015 |P_ac|`.
pub const INVERTER_CONDUCTION_FRACTION: f64 = 0.015;

/// One machine family (a lamination design) before stack-length scaling.
#[derive(Debug, Clone, Copy)]
struct Design {
    peak_torque_nm: f64,
    base_speed_radps: f64,
    max_speed_radps: f64,
    /// Mass per N·m of peak torque: active parts and housing both grow with
    /// the stack.
    mass_kg_per_nm: f64,
    /// Rotor inertia per N·m of peak torque (rotor mass grows with the stack
    /// at a fixed diameter).
    inertia_kgm2_per_nm: f64,
}

const fn rpm(n: f64) -> f64 {
    n * std::f64::consts::PI / 30.0
}

/// Traction motor base design: 748 N·m peak (the paper's smallest preferred
/// motor), base speed 1800 rpm (141 kW peak, 94 kW continuous) and maximum
/// speed 6000 rpm. With a 9.8 final drive and 1.18 m wheels, 6000 rpm is
/// about 136 km/h in a 1:1 reduction, so a 2-speed reduction covers both
/// gradeability and highway speed. Mass 0.15 kg per N·m peak (112 kg; an
/// assumption for a liquid-cooled PM machine with housing, about 6.7 N·m/kg).
/// Inertia: a 25 kg rotor of 0.12 m radius, `½ m r² = 0.18 kg·m²`.
const TRACTION_BASE: Design = Design {
    peak_torque_nm: 748.0,
    base_speed_radps: rpm(1800.0),
    max_speed_radps: rpm(6000.0),
    mass_kg_per_nm: 0.15,
    inertia_kgm2_per_nm: 0.18 / 748.0,
};

/// Generator base design, direct-coupled to a diesel governed at up to about
/// 2600 rpm: continuous power reached from 1500 rpm (base speed, where a
/// genset's diesel makes its best efficiency at high load) and held constant
/// to 2700 rpm (maximum speed, a margin over the governed speed). The base
/// member is rated 285 kW continuous, i.e. 1814 N·m continuous and 2722 N·m
/// peak: a large-torque, low-speed machine. Mass 0.15 kg per N·m of peak
/// (408 kg; an assumption for a PM machine, lighter than a wound-field
/// industrial alternator). Inertia: a 100 kg rotor of 0.2 m radius,
/// `½ m r² = 2 kg·m²`.
const GENERATOR_BASE_RATED_POWER_W: f64 = 285_000.0;
const GENERATOR_BASE_SPEED_RADPS: f64 = rpm(1500.0);
const GENERATOR_BASE: Design = Design {
    peak_torque_nm: PEAK_TO_RATED * GENERATOR_BASE_RATED_POWER_W / GENERATOR_BASE_SPEED_RADPS,
    base_speed_radps: GENERATOR_BASE_SPEED_RADPS,
    max_speed_radps: rpm(2700.0),
    mass_kg_per_nm: 0.15,
    inertia_kgm2_per_nm: 2.0
        / (PEAK_TO_RATED * GENERATOR_BASE_RATED_POWER_W / GENERATOR_BASE_SPEED_RADPS),
};

/// A validated, scaled machine with its inverter.
///
/// Calibration (same per-unit coefficients for both families): at rated
/// torque and base speed the machine loses 3.5 % copper, 1.8 % hysteresis and
/// friction, 0.9 % eddy and windage and 0.4 % constant, i.e. 6.6 % of rated
/// power, giving a machine efficiency of `1 / 1.066 = 0.938` there. The peak
/// machine-only efficiency over the envelope is 0.946 (near 1.5 times base
/// speed, at about rated torque); with the inverter it is about 0.93.
#[derive(Debug, Clone, PartialEq)]
pub struct Machine {
    stack_scale: f64,
    base_speed_radps: f64,
    max_speed_radps: f64,
    envelope: Envelope,
    losses: Losses,
    mass_kg: f64,
    inertia_kgm2: f64,
}

/// The torque limits: the analytic constant-torque, constant-power shape,
/// or a map's tabulated curves (already scaled).
#[derive(Debug, Clone, PartialEq)]
enum Envelope {
    Analytic {
        peak_torque_nm: f64,
    },
    Map {
        peak_torque_nm: Table1d,
        rated_torque_nm: Table1d,
    },
}

/// The loss model: analytic coefficients, or a map's loss table over speed
/// and (scaled) torque.
#[derive(Debug, Clone, PartialEq)]
enum Losses {
    Analytic {
        copper_coef: f64,
        hysteresis_coef: f64,
        eddy_coef: f64,
        constant_loss_w: f64,
        inverter_switching_w: f64,
    },
    Map {
        /// Machine plus inverter loss, W, at `(|ω|, T)`.
        loss_w: Table2d,
        /// A generator map is tabulated against input torque (positive
        /// when generating): it is looked up at `|T|`, losses symmetric in
        /// torque as ADVISOR assumes for motors.
        by_magnitude: bool,
    },
}

/// Which ADVISOR convention a map follows; it decides how the efficiency
/// table becomes losses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Convention {
    /// `mc_*` motor/controller: signed torque (negative generating),
    /// efficiency = shaft over electrical power when motoring, loss
    /// `(1/η - 1)|T|ω`; the zero-torque column takes the loss of the next
    /// torque node and the zero-speed row that of the next speed node (the
    /// map's own entries there are placeholders), as ADVISOR computes
    /// `mc_losspwr_map`.
    Motor,
    /// `gc_*` generator/controller: input torque at or above zero,
    /// efficiency = electrical out over mechanical in, loss `(1 - η)|T|ω`,
    /// as ADVISOR computes `gc_loss_map` (zero at zero torque or speed).
    Generator,
}

/// Most grid points a machine map may have on each axis: far more than any
/// published map, and a bound on what a vehicle file can make us allocate.
pub const MAX_MAP_POINTS: usize = 1000;

/// The contents of a tabulated machine file, with ADVISOR's motor or
/// generator data converted to SI (as in `data/components/mc_ac187.toml`
/// and `gc_pm63.toml`). Fields not listed here (names, provenance, derived
/// power maps, thermal data) are ignored; the loss table is computed from
/// `efficiency_map` the way ADVISOR computes it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct MachineMapData {
    /// Speed grid, rad/s, strictly increasing from zero or above; the last
    /// value is the machine's maximum speed.
    pub map_speed_radps: Vec<f64>,
    /// Torque grid, N·m, strictly increasing: signed for a motor map
    /// (negative generating), input torque at or above zero for a
    /// generator map.
    pub map_torque_nm: Vec<f64>,
    /// Efficiency of machine plus controller, in (0, 1]; row `i` is
    /// `map_speed_radps[i]`, column `j` is `map_torque_nm[j]`.
    pub efficiency_map: Vec<Vec<f64>>,
    /// Continuous torque at each `map_speed_radps`, N·m.
    pub max_torque_nm: Vec<f64>,
    /// Short-term over continuous torque, at least 1.
    pub overtorque_factor: f64,
    /// Machine plus controller mass, kg.
    pub mass_kg: f64,
    /// Rotor inertia, kg·m²; absent or zero (ADVISOR's "unknown"), the
    /// analytic family's inertia per N·m of peak torque is used.
    #[serde(default)]
    pub inertia_kgm2: Option<f64>,
}

impl MachineMapData {
    /// Whether the map gives a rotor inertia (ADVISOR writes 0 for unknown).
    pub fn gives_inertia(&self) -> bool {
        self.inertia_kgm2.is_some_and(|j| j > 0.0)
    }

    /// Peak torque of the unscaled map, N·m: the largest continuous torque
    /// times the overtorque factor.
    fn peak_torque_nm(&self) -> f64 {
        self.max_torque_nm.iter().fold(0.0, |a: f64, t| a.max(*t)) * self.overtorque_factor
    }

    /// Rated (continuous) power of the unscaled map, W: the largest
    /// continuous torque times speed over the grid.
    fn rated_power_w(&self) -> f64 {
        self.map_speed_radps
            .iter()
            .zip(&self.max_torque_nm)
            .fold(0.0, |a: f64, (w, t)| a.max(w * t))
    }

    /// Checks the map and returns its loss table at scale 1, rows by speed.
    fn validated_losses(&self, convention: Convention) -> Result<Vec<Vec<f64>>, ParamError> {
        let (w, t) = (&self.map_speed_radps, &self.map_torque_nm);
        for (field, grid) in [("map_speed_radps", w), ("map_torque_nm", t)] {
            if grid.len() > MAX_MAP_POINTS {
                return Err(ParamError::new(
                    field,
                    format!("has {} points, at most {MAX_MAP_POINTS}", grid.len()),
                ));
            }
            check_grid(field, grid)?;
        }
        non_negative("map_speed_radps[0]", w[0])?;
        if convention == Convention::Generator {
            non_negative("map_torque_nm[0]", t[0])?;
        }
        if self.efficiency_map.len() != w.len() {
            return Err(ParamError::new(
                "efficiency_map",
                format!(
                    "has {} rows for {} speeds",
                    self.efficiency_map.len(),
                    w.len()
                ),
            ));
        }
        for (i, row) in self.efficiency_map.iter().enumerate() {
            if row.len() != t.len() {
                return Err(ParamError::new(
                    format!("efficiency_map[{i}]"),
                    format!("has {} values for {} torques", row.len(), t.len()),
                ));
            }
            for (j, e) in row.iter().enumerate() {
                if !(*e > 0.0 && *e <= 1.0) {
                    return Err(ParamError::new(
                        format!("efficiency_map[{i}][{j}]"),
                        format!("must be in (0, 1], got {e}"),
                    ));
                }
            }
        }
        if self.max_torque_nm.len() != w.len() {
            return Err(ParamError::new(
                "max_torque_nm",
                format!(
                    "has {} values for {} speeds",
                    self.max_torque_nm.len(),
                    w.len()
                ),
            ));
        }
        for (i, v) in self.max_torque_nm.iter().enumerate() {
            non_negative(&format!("max_torque_nm[{i}]"), *v)?;
        }
        positive("max_torque_nm", self.peak_torque_nm())?;
        if !(self.overtorque_factor >= 1.0 && self.overtorque_factor.is_finite()) {
            return Err(ParamError::new(
                "overtorque_factor",
                format!(
                    "must be finite and at least 1, got {}",
                    self.overtorque_factor
                ),
            ));
        }
        positive("mass_kg", self.mass_kg)?;
        if let Some(j) = self.inertia_kgm2 {
            non_negative("inertia_kgm2", j)?;
        }
        let eta = |i: usize, j: usize| self.efficiency_map[i][j];
        let node = |i: usize, j: usize| -> f64 {
            let p = t[j].abs() * w[i];
            match convention {
                Convention::Motor => (1.0 / eta(i, j) - 1.0) * p,
                Convention::Generator => (1.0 - eta(i, j)) * p,
            }
        };
        let mut loss = vec![vec![0.0; t.len()]; w.len()];
        for (i, row) in loss.iter_mut().enumerate() {
            for (j, l) in row.iter_mut().enumerate() {
                *l = match convention {
                    Convention::Generator => node(i, j),
                    Convention::Motor => {
                        // Placeholders at zero speed and zero torque take the
                        // neighbouring node's loss (the grid has two points at
                        // least, so a neighbour exists).
                        let ii = if w[i] == 0.0 { i + 1 } else { i };
                        let jj = if t[j] != 0.0 {
                            j
                        } else if j + 1 < t.len() {
                            j + 1
                        } else {
                            j - 1
                        };
                        node(ii, jj)
                    }
                };
            }
        }
        Ok(loss)
    }
}

/// Checks a traction motor map (ADVISOR `mc_*` convention) as
/// [`Machine::traction_motor_from_map`] will, without building a machine.
pub fn check_motor_map(map: &MachineMapData) -> Result<(), ParamError> {
    map.validated_losses(Convention::Motor).map(|_| ())
}

/// Checks a generator map (ADVISOR `gc_*` convention) as
/// [`Machine::generator_from_map`] will.
pub fn check_generator_map(map: &MachineMapData) -> Result<(), ParamError> {
    map.validated_losses(Convention::Generator).map(|_| ())
}

/// One quasi-static operating point. Invariant:
/// `dc_power_w == shaft_power_w + machine_loss_w + inverter_loss_w`, with
/// both losses at or above zero.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MachineOp {
    pub shaft_power_w: f64,
    pub machine_loss_w: f64,
    pub inverter_loss_w: f64,
    pub dc_power_w: f64,
}

impl Machine {
    fn from_design(d: Design, stack_scale: f64) -> Machine {
        let peak = d.peak_torque_nm * stack_scale;
        let rated_torque = peak / PEAK_TO_RATED;
        let rated_power = rated_torque * d.base_speed_radps;
        Machine {
            stack_scale,
            base_speed_radps: d.base_speed_radps,
            max_speed_radps: d.max_speed_radps,
            envelope: Envelope::Analytic {
                peak_torque_nm: peak,
            },
            losses: Losses::Analytic {
                // k_cu T_r² = COPPER_PU P_r  =>  k_cu = COPPER_PU ω_b / T_r  (∝ 1/s).
                copper_coef: COPPER_PU * rated_power / (rated_torque * rated_torque),
                // k_h ω_b = HYSTERESIS_PU P_r  =>  k_h = HYSTERESIS_PU T_r  (∝ s).
                hysteresis_coef: HYSTERESIS_PU * rated_power / d.base_speed_radps,
                // k_e ω_b² = EDDY_PU P_r  =>  k_e = EDDY_PU T_r / ω_b  (∝ s).
                eddy_coef: EDDY_PU * rated_power / (d.base_speed_radps * d.base_speed_radps),
                constant_loss_w: CONSTANT_PU * rated_power,
                inverter_switching_w: INVERTER_SWITCHING_FRACTION * peak * d.base_speed_radps,
            },
            mass_kg: d.mass_kg_per_nm * peak,
            inertia_kgm2: d.inertia_kgm2_per_nm * peak,
        }
    }

    /// A machine from a map scaled linearly in torque by `scale` (speed
    /// axis kept): torque axis, torque limits, losses, mass and inertia all
    /// times `scale`. `family` gives the inertia per N·m when the map has
    /// none.
    fn from_map(
        map: &MachineMapData,
        convention: Convention,
        scale: f64,
        family: Design,
    ) -> Result<Machine, ParamError> {
        let loss = map.validated_losses(convention)?;
        let w = map.map_speed_radps.clone();
        let torque: Vec<f64> = map.map_torque_nm.iter().map(|t| t * scale).collect();
        let loss: Vec<Vec<f64>> = loss
            .into_iter()
            .map(|row| row.into_iter().map(|l| l * scale).collect())
            .collect();
        let rated: Vec<f64> = map.max_torque_nm.iter().map(|t| t * scale).collect();
        let peak: Vec<f64> = rated.iter().map(|t| t * map.overtorque_factor).collect();
        let peak_max = map.peak_torque_nm() * scale;
        // Base speed: the highest grid speed still at the peak torque, the
        // corner of the envelope.
        let base_speed_radps = w
            .iter()
            .zip(&peak)
            .filter(|(_, t)| **t >= peak_max * (1.0 - 1e-12))
            .map(|(w, _)| *w)
            .fold(0.0, f64::max);
        let inertia_kgm2 = match map.inertia_kgm2 {
            Some(j) if j > 0.0 => j * scale,
            _ => family.inertia_kgm2_per_nm * peak_max,
        };
        Ok(Machine {
            stack_scale: scale,
            base_speed_radps,
            max_speed_radps: w[w.len() - 1],
            envelope: Envelope::Map {
                peak_torque_nm: Table1d::new("max_torque_nm", w.clone(), peak)?,
                rated_torque_nm: Table1d::new("max_torque_nm", w.clone(), rated)?,
            },
            losses: Losses::Map {
                loss_w: Table2d::new("efficiency_map", w, torque, loss)?,
                by_magnitude: convention == Convention::Generator,
            },
            mass_kg: map.mass_kg * scale,
            inertia_kgm2,
        })
    }

    /// A traction motor of the base family scaled by stack length so that
    /// its peak torque is `peak_torque_nm`.
    pub fn traction_motor(peak_torque_nm: f64) -> Result<Machine, ParamError> {
        let t = positive("peak_torque_nm", peak_torque_nm)?;
        Ok(Self::from_design(
            TRACTION_BASE,
            t / TRACTION_BASE.peak_torque_nm,
        ))
    }

    /// A traction motor from an ADVISOR-style motor/controller map, scaled
    /// linearly in torque (speed axis kept) so that its peak torque, the
    /// map's largest continuous torque times its overtorque factor, is
    /// `peak_torque_nm`. Errors name the map's field.
    pub fn traction_motor_from_map(
        map: &MachineMapData,
        peak_torque_nm: f64,
    ) -> Result<Machine, ParamError> {
        let t = positive("peak_torque_nm", peak_torque_nm)?;
        check_motor_map(map)?;
        Self::from_map(
            map,
            Convention::Motor,
            t / map.peak_torque_nm(),
            TRACTION_BASE,
        )
    }

    /// A generator of the base family scaled by stack length so that its
    /// continuous power (rated torque at and above base speed) is
    /// `rated_power_w`.
    pub fn generator(rated_power_w: f64) -> Result<Machine, ParamError> {
        let p = positive("rated_power_w", rated_power_w)?;
        Ok(Self::from_design(
            GENERATOR_BASE,
            p / GENERATOR_BASE_RATED_POWER_W,
        ))
    }

    /// A generator from an ADVISOR-style generator/controller map, scaled
    /// linearly in power (torque axis and losses, speed axis kept) so that
    /// its rated power, the largest continuous torque times speed over the
    /// map, is `rated_power_w`. With the speed axis kept, a high-speed map
    /// coupled to a slower diesel reaches only part of that power at the
    /// diesel's speeds.
    pub fn generator_from_map(
        map: &MachineMapData,
        rated_power_w: f64,
    ) -> Result<Machine, ParamError> {
        let p = positive("rated_power_w", rated_power_w)?;
        check_generator_map(map)?;
        let base = positive("max_torque_nm", map.rated_power_w())?;
        Self::from_map(map, Convention::Generator, p / base, GENERATOR_BASE)
    }

    /// Scale factor relative to the base design of the family or to the
    /// map (stack length for both: torque, losses and mass scale with it).
    pub fn stack_scale(&self) -> f64 {
        self.stack_scale
    }

    /// Whether the losses come from a map rather than the analytic model.
    pub fn is_mapped(&self) -> bool {
        matches!(self.losses, Losses::Map { .. })
    }

    pub fn max_speed_radps(&self) -> f64 {
        self.max_speed_radps
    }

    /// The corner of the envelope: the highest speed at peak torque.
    pub fn base_speed_radps(&self) -> f64 {
        self.base_speed_radps
    }

    /// Peak torque magnitude available at `speed_radps` (either direction of
    /// rotation, motoring or generating); zero above the maximum speed.
    #[inline]
    pub fn peak_torque_nm(&self, speed_radps: f64) -> f64 {
        let w = speed_radps.abs();
        if w > self.max_speed_radps || w.is_nan() {
            return 0.0;
        }
        match &self.envelope {
            Envelope::Analytic { peak_torque_nm } => {
                if w <= self.base_speed_radps {
                    *peak_torque_nm
                } else {
                    peak_torque_nm * self.base_speed_radps / w
                }
            }
            Envelope::Map { peak_torque_nm, .. } => peak_torque_nm.eval(w),
        }
    }

    /// Continuous torque magnitude at `speed_radps`.
    #[inline]
    pub fn rated_torque_nm(&self, speed_radps: f64) -> f64 {
        match &self.envelope {
            Envelope::Analytic { .. } => self.peak_torque_nm(speed_radps) / PEAK_TO_RATED,
            Envelope::Map {
                rated_torque_nm, ..
            } => {
                let w = speed_radps.abs();
                if w > self.max_speed_radps || w.is_nan() {
                    0.0
                } else {
                    rated_torque_nm.eval(w)
                }
            }
        }
    }

    /// Continuous power: for the analytic model rated torque times base
    /// speed, held to max speed; for a map the largest continuous torque
    /// times speed over its grid.
    pub fn rated_power_w(&self) -> f64 {
        match &self.envelope {
            Envelope::Analytic { peak_torque_nm } => {
                peak_torque_nm / PEAK_TO_RATED * self.base_speed_radps
            }
            Envelope::Map {
                rated_torque_nm, ..
            } => rated_torque_nm
                .x()
                .iter()
                .zip(rated_torque_nm.y())
                .fold(0.0, |a: f64, (w, t)| a.max(w * t)),
        }
    }

    /// Peak power: peak torque times base speed (for a map, the largest
    /// over its grid).
    pub fn peak_power_w(&self) -> f64 {
        match &self.envelope {
            Envelope::Analytic { peak_torque_nm } => peak_torque_nm * self.base_speed_radps,
            Envelope::Map { peak_torque_nm, .. } => peak_torque_nm
                .x()
                .iter()
                .zip(peak_torque_nm.y())
                .fold(0.0, |a: f64, (w, t)| a.max(w * t)),
        }
    }

    /// Machine loss at a point. Analytic: copper, iron, windage, friction
    /// and constant terms, without the inverter. Map: the map's loss,
    /// machine and controller together.
    #[inline]
    pub fn machine_loss_w(&self, speed_radps: f64, torque_nm: f64) -> f64 {
        let w = speed_radps.abs();
        match &self.losses {
            Losses::Analytic {
                copper_coef,
                hysteresis_coef,
                eddy_coef,
                constant_loss_w,
                ..
            } => {
                copper_coef * torque_nm * torque_nm
                    + hysteresis_coef * w
                    + eddy_coef * w * w
                    + constant_loss_w
            }
            Losses::Map {
                loss_w,
                by_magnitude,
            } => {
                let t = if *by_magnitude {
                    torque_nm.abs()
                } else {
                    torque_nm
                };
                // Bilinear interpolation of non-negative nodes is never
                // negative; the max only guards against rounding.
                loss_w.eval(w, t).max(0.0)
            }
        }
    }

    /// The quasi-static operating point at a shaft speed and torque. The
    /// point is evaluated as asked: callers keep torque within
    /// [`Machine::peak_torque_nm`] (the analytic losses extrapolate smoothly
    /// if they do not; a map clamps to its edge). At standstill with no
    /// torque the inverter is disabled and nothing is lost.
    #[inline]
    pub fn operate(&self, speed_radps: f64, torque_nm: f64) -> MachineOp {
        if torque_nm == 0.0 && speed_radps == 0.0 {
            return MachineOp {
                shaft_power_w: 0.0,
                machine_loss_w: 0.0,
                inverter_loss_w: 0.0,
                dc_power_w: 0.0,
            };
        }
        let shaft_power_w = torque_nm * speed_radps;
        let machine_loss_w = self.machine_loss_w(speed_radps, torque_nm);
        let ac_power_w = shaft_power_w + machine_loss_w;
        let inverter_loss_w = match &self.losses {
            Losses::Analytic {
                inverter_switching_w,
                ..
            } => inverter_switching_w + INVERTER_CONDUCTION_FRACTION * ac_power_w.abs(),
            Losses::Map { .. } => 0.0,
        };
        MachineOp {
            shaft_power_w,
            machine_loss_w,
            inverter_loss_w,
            dc_power_w: ac_power_w + inverter_loss_w,
        }
    }

    /// The motoring torque in `[0, peak_nm]` at which the machine draws
    /// `dc_power_w` from the bus at `speed_radps` (at or above zero), in
    /// closed form for the analytic losses: there, for a motoring torque
    /// `T` at speed `ω`, the AC power `k T² + ω T + L(ω)` is at or above
    /// zero and the DC power is `(1 + c)·P_ac + P_sw`, so `T` is the root
    /// of a quadratic, taken in the form that stays accurate when `k T` is
    /// small. `None` for a map machine, or where the draw at zero torque
    /// already exceeds `dc_power_w`: the caller searches then. The force
    /// limits asked for this in every saturated step by a 40-trial search.
    pub fn motoring_torque_for_dc_power_nm(
        &self,
        speed_radps: f64,
        dc_power_w: f64,
        peak_nm: f64,
    ) -> Option<f64> {
        let Losses::Analytic {
            copper_coef,
            hysteresis_coef,
            eddy_coef,
            constant_loss_w,
            inverter_switching_w,
        } = &self.losses
        else {
            return None;
        };
        let w = speed_radps;
        if w.is_nan() || w <= 0.0 {
            return None;
        }
        let ac_w = (dc_power_w - inverter_switching_w) / (1.0 + INVERTER_CONDUCTION_FRACTION);
        let spare_w = ac_w - (hysteresis_coef * w + eddy_coef * w * w + constant_loss_w);
        if spare_w.is_nan() || spare_w < 0.0 {
            return None;
        }
        let t = 2.0 * spare_w / (w + (w * w + 4.0 * copper_coef * spare_w).sqrt());
        t.is_finite().then(|| t.clamp(0.0, peak_nm))
    }

    pub fn mass_kg(&self) -> f64 {
        self.mass_kg
    }

    pub fn inertia_kgm2(&self) -> f64 {
        self.inertia_kgm2
    }

    /// Total loss (machine plus inverter) at a point; for the TMTSF metric,
    /// which compares losses at actual torque with losses at rated torque.
    #[inline]
    pub fn total_loss_w(&self, speed_radps: f64, torque_nm: f64) -> f64 {
        let op = self.operate(speed_radps, torque_nm);
        op.machine_loss_w + op.inverter_loss_w
    }

    /// Total loss at rated (continuous) torque at a speed: the denominator
    /// of the TMTSF, `P_elec(T_rate(ω), ω) - T_rate(ω) ω`.
    #[inline]
    pub fn rated_loss_w(&self, speed_radps: f64) -> f64 {
        self.total_loss_w(speed_radps, self.rated_torque_nm(speed_radps))
    }

    /// Electrical power delivered to the bus when generating a shaft power
    /// `shaft_input_w >= 0` at `speed_radps` (positive result = delivered),
    /// for the genset optimum search. Zero torque gives the negative of the
    /// spinning losses.
    #[inline]
    pub fn generated_power_w(&self, speed_radps: f64, shaft_input_w: f64) -> f64 {
        if speed_radps <= 0.0 {
            return 0.0;
        }
        -self
            .operate(speed_radps, -shaft_input_w / speed_radps)
            .dc_power_w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The copper term alone: the loss at a torque minus the loss at zero
    /// torque, same speed.
    fn copper(m: &Machine, torque_nm: f64) -> f64 {
        m.machine_loss_w(100.0, torque_nm) - m.machine_loss_w(100.0, 0.0)
    }

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-300)
    }

    /// The closed-form torque for a DC power draws that power, to rounding,
    /// and is the root the bracketed search finds, to the search's own
    /// tolerance of 1e-12 of the peak torque, across the speed range and
    /// from just above the draw at zero torque to the draw at peak.
    #[test]
    fn closed_form_torque_for_a_dc_power_is_the_searched_root() {
        let m = Machine::traction_motor(748.0).unwrap();
        let mut checked = 0;
        for k in 1..=60 {
            let w = m.max_speed_radps() * f64::from(k) / 60.0;
            let peak = m.peak_torque_nm(w);
            let (lo, hi) = (m.operate(w, 0.0).dc_power_w, m.operate(w, peak).dc_power_w);
            for j in 1..=20 {
                let b = lo + (hi - lo) * f64::from(j) / 20.0;
                let t = m.motoring_torque_for_dc_power_nm(w, b, peak).unwrap();
                assert!((0.0..=peak).contains(&t));
                let drawn = m.operate(w, t).dc_power_w;
                assert!(
                    (drawn - b).abs() <= 1e-9 * b.abs().max(1.0),
                    "{drawn} against {b} W"
                );
                let searched = crate::solve::false_position(0.0, peak, peak * 1e-12, |t| {
                    m.operate(w, t).dc_power_w - b
                })
                .0;
                assert!(
                    (t - searched).abs() <= 2e-12 * peak,
                    "{t} against {searched} N m"
                );
                checked += 1;
            }
        }
        assert_eq!(checked, 60 * 20);
        // Below the draw at zero torque there is no motoring root, and a
        // map machine has no closed form: the caller searches.
        let w = 100.0;
        let idle = m.operate(w, 0.0).dc_power_w;
        assert_eq!(
            m.motoring_torque_for_dc_power_nm(w, 0.5 * idle, 748.0),
            None
        );
        assert_eq!(m.motoring_torque_for_dc_power_nm(0.0, 1e4, 748.0), None);
    }

    #[test]
    fn dc_power_is_shaft_plus_losses_and_losses_are_not_negative() {
        let m = Machine::traction_motor(748.0).unwrap();
        for &w in &[0.0, 10.0, 188.0, 400.0, 628.0, -50.0] {
            for &t in &[-748.0, -200.0, 0.0, 1.0, 300.0, 748.0] {
                let op = m.operate(w, t);
                assert!(op.machine_loss_w >= 0.0 && op.inverter_loss_w >= 0.0);
                let sum = op.shaft_power_w + op.machine_loss_w + op.inverter_loss_w;
                assert!((op.dc_power_w - sum).abs() <= 1e-9 * sum.abs().max(1.0));
                assert_eq!(op.shaft_power_w, t * w);
            }
        }
    }

    #[test]
    fn efficiency_at_rated_torque_and_base_speed_matches_the_calibration() {
        // At T_r, ω_b the machine loss is (0.035 + 0.018 + 0.009 + 0.004) P_r
        // = 0.066 P_r, so η_machine = 1 / 1.066 = 0.938086. Inverter:
        // 0.002 · 1.5 P_r + 0.015 · 1.066 P_r = 0.01899 P_r, so the drive
        // efficiency is 1 / (1.066 + 0.01899) = 0.921668.
        let m = Machine::traction_motor(748.0).unwrap();
        let wb = 1800.0 * std::f64::consts::PI / 30.0;
        let tr = 748.0 / 1.5;
        let op = m.operate(wb, tr);
        let eta_m = op.shaft_power_w / (op.shaft_power_w + op.machine_loss_w);
        assert!((eta_m - 1.0 / 1.066).abs() < 1e-12);
        let eta = op.shaft_power_w / op.dc_power_w;
        assert!((eta - 1.0 / (1.066 + 0.002 * 1.5 + 0.015 * 1.066)).abs() < 1e-12);
        assert!((m.rated_power_w() - tr * wb).abs() < 1e-6);
    }

    #[test]
    fn peak_machine_efficiency_is_in_the_documented_range() {
        // A grid search over the envelope; the documented peak is 0.946.
        let m = Machine::traction_motor(748.0).unwrap();
        let mut best: f64 = 0.0;
        for i in 1..=300 {
            let w = m.max_speed_radps() * i as f64 / 300.0;
            for j in 1..=100 {
                let t = m.peak_torque_nm(w) * j as f64 / 100.0;
                let op = m.operate(w, t);
                best = best.max(op.shaft_power_w / (op.shaft_power_w + op.machine_loss_w));
            }
        }
        assert!((best - 0.9456).abs() < 0.001, "peak efficiency {best}");
    }

    #[test]
    fn envelope_is_constant_torque_then_constant_power_then_zero() {
        let m = Machine::traction_motor(748.0).unwrap();
        let wb = m.base_speed_radps();
        assert_eq!(m.peak_torque_nm(0.5 * wb), 748.0);
        // At twice base speed, constant power halves the torque.
        assert!((m.peak_torque_nm(2.0 * wb) - 374.0).abs() < 1e-9);
        assert!((m.rated_torque_nm(2.0 * wb) - 374.0 / 1.5).abs() < 1e-9);
        assert_eq!(m.peak_torque_nm(m.max_speed_radps() * 1.001), 0.0);
        assert!((m.max_speed_radps() - 6000.0 * std::f64::consts::PI / 30.0).abs() < 1e-9);
    }

    #[test]
    fn peak_torque_mass_and_inertia_scale_linearly_with_stack_length() {
        let a = Machine::traction_motor(748.0).unwrap();
        let b = Machine::traction_motor(941.0).unwrap();
        let s = 941.0 / 748.0;
        for &w in &[0.0, 100.0, 300.0, 600.0] {
            assert!(close(b.peak_torque_nm(w), s * a.peak_torque_nm(w), 1e-12));
        }
        assert!(close(b.stack_scale(), s, 1e-12));
        assert!(close(b.mass_kg(), s * a.mass_kg(), 1e-12));
        assert!(close(b.inertia_kgm2(), s * a.inertia_kgm2(), 1e-12));
        // 0.15 kg per N·m peak: 748 N·m weighs 112.2 kg.
        assert!(close(a.mass_kg(), 112.2, 1e-12));
    }

    #[test]
    fn copper_loss_coefficient_scales_inversely_and_the_map_scales_exactly() {
        let a = Machine::traction_motor(748.0).unwrap();
        let b = Machine::traction_motor(2.0 * 748.0).unwrap();
        // Same torque in a machine twice as long: half the copper loss.
        assert!(close(copper(&b, 400.0), 0.5 * copper(&a, 400.0), 1e-12));
        // loss(s, sT, ω) = s · loss(1, T, ω) for the whole machine loss.
        for &(w, t) in &[(50.0, 700.0), (200.0, 300.0), (500.0, 100.0)] {
            assert!(close(
                b.machine_loss_w(w, 2.0 * t),
                2.0 * a.machine_loss_w(w, t),
                1e-12
            ));
            assert!(close(
                b.total_loss_w(w, 2.0 * t),
                2.0 * a.total_loss_w(w, t),
                1e-12
            ));
        }
    }

    #[test]
    fn generator_is_rated_at_the_requested_power_over_the_diesel_range() {
        let g = Machine::generator(285_000.0).unwrap();
        assert!(close(g.rated_power_w(), 285_000.0, 1e-12));
        // Continuous power is available from 1500 rpm to 2700 rpm.
        for rpm in [1500.0, 2100.0, 2700.0] {
            let w = rpm * std::f64::consts::PI / 30.0;
            assert!(close(g.rated_torque_nm(w) * w, 285_000.0, 1e-12));
        }
        // Rated torque below base speed: 285 kW / 157.08 rad/s = 1814.4 N·m.
        assert!(close(
            g.rated_torque_nm(62.83),
            285_000.0 / (1500.0 * std::f64::consts::PI / 30.0),
            1e-12
        ));
        let g2 = Machine::generator(142_500.0).unwrap();
        assert!(close(g2.mass_kg(), 0.5 * g.mass_kg(), 1e-12));
        // Generating 285 kW shaft at 1800 rpm delivers less to the bus.
        let w = 1800.0 * std::f64::consts::PI / 30.0;
        let p = g.generated_power_w(w, 285_000.0);
        assert!(p < 285_000.0 && p > 0.9 * 285_000.0);
    }

    #[test]
    fn generating_with_losses_above_shaft_power_draws_from_the_bus() {
        let m = Machine::traction_motor(748.0).unwrap();
        let op = m.operate(600.0, -0.1);
        assert!(op.dc_power_w > 0.0);
        assert!(op.shaft_power_w < 0.0);
    }

    #[test]
    fn rated_loss_for_the_thermal_stress_factor() {
        // At base speed: machine 0.066 P_r, inverter 0.002 · 1.5 P_r +
        // 0.015 · 1.066 P_r, total 0.08499 P_r with P_r = 498.67 · 188.50 W.
        let m = Machine::traction_motor(748.0).unwrap();
        let wb = m.base_speed_radps();
        let pr = 748.0 / 1.5 * wb;
        assert!(close(
            m.rated_loss_w(wb),
            (0.066 + 0.003 + 0.015 * 1.066) * pr,
            1e-12
        ));
        let op = m.operate(wb, m.rated_torque_nm(wb));
        assert!(close(
            m.rated_loss_w(wb),
            op.dc_power_w - op.shaft_power_w,
            1e-12
        ));
    }

    proptest::proptest! {
        #[test]
        fn energy_identity_holds_for_any_point(
            peak in 100.0f64..3000.0,
            w in -700.0f64..700.0,
            frac in -1.2f64..1.2,
        ) {
            for m in [Machine::traction_motor(peak).unwrap(), Machine::generator(peak * 300.0).unwrap()] {
                let t = frac * m.peak_torque_nm(w);
                let op = m.operate(w, t);
                proptest::prop_assert!(op.machine_loss_w >= 0.0 && op.inverter_loss_w >= 0.0);
                let sum = op.shaft_power_w + op.machine_loss_w + op.inverter_loss_w;
                proptest::prop_assert!((op.dc_power_w - sum).abs() <= 1e-12 * sum.abs().max(1.0));
            }
        }
    }

    #[test]
    fn bad_parameters_are_refused_naming_the_field() {
        assert_eq!(
            Machine::traction_motor(0.0).unwrap_err().field,
            "peak_torque_nm"
        );
        assert_eq!(
            Machine::traction_motor(f64::NAN).unwrap_err().field,
            "peak_torque_nm"
        );
        assert_eq!(Machine::generator(-1.0).unwrap_err().field, "rated_power_w");
    }
}
