//! The internal combustion engine (ICE): full-load and closed-throttle torque
//! limits and fuel rate, held in Heywood's normalized variables so that one
//! map scales to any displacement (paper, "Vehicle modeling and simulator").
//!
//! Every curve is stored against mean piston speed `S_p = 2·stroke·N =
//! stroke·ω/π`; torques as brake mean effective pressure `bmep = 4π·T/V_d`
//! (four-stroke, two revolutions per cycle); fuel as mean available pressure
//! `MAP = 4π·ṁ_f·Q_LHV/(V_d·ω)`. Scaling keeps the stroke, and hence the
//! speed range, and changes only the swept volume (bore area or cylinder
//! count), so torque and power at every speed are proportional to the
//! displacement. Mass and inertia are proportional to maximum power.
//!
//! Two fuel models exist: the shipped default, a Willans line fitted to a
//! 246 kW heavy-duty diesel (see [`crate::willans`]), and a user's tabulated
//! map ([`EngineMapData`]) converted to a normalized table. An engine is
//! validated once when built; its per-step functions (`fuel_rate_kgps`,
//! `max_torque_nm`, `closed_throttle_torque_nm`) then accept any input,
//! clamp it to the engine's range and never allocate or fail.

use std::f64::consts::PI;

use serde::Deserialize;

use crate::error::{ParamError, positive};
use crate::map::{Table1d, Table2d, check_grid};
use crate::willans::{WillansCoefficients, quadratic};

/// Engine mass per unit of maximum power, 4.2 kg/kW: ADVISOR's `fc_mass`
/// rule for its FC_CI246 diesel (2.8 kg/kW base engine + 0.8 accessories +
/// 0.6 fuel system and tank), as recorded in the notes of
/// `data/components/fc_ci246.toml`.
pub const SPECIFIC_MASS_KGPW: f64 = 4.2e-3;

/// Rotating inertia per kilogram of engine, `(1/3 + 1/3·2/3)·(0.075 m)² =
/// 0.003125 m²`: the Bosch-handbook correlation ADVISOR uses for `fc_inertia`
/// (same source as [`SPECIFIC_MASS_KGPW`]).
pub const SPECIFIC_INERTIA_M2: f64 = (1.0 / 3.0 + 2.0 / 9.0) * 0.075 * 0.075;

/// Lower heating value of diesel fuel, 43.0 MJ/kg (ADVISOR's `fc_fuel_lhv`,
/// the value the FC_CI246 map was converted with, so that our fit of it
/// returns the map's fuel rates).
pub const DIESEL_LHV_JPKG: f64 = 43.0e6;

/// Density of diesel fuel, 850 kg/m³ (ADVISOR's `fc_fuel_den`).
pub const DIESEL_DENSITY_KGPM3: f64 = 850.0;

/// Default engine: Cummins M11 class, 10.8 L, 125 mm bore × 147 mm stroke,
/// six cylinders (10.83 L swept).
pub const DEFAULT_DISPLACEMENT_M3: f64 = 10.8e-3;
/// Stroke of the default engine (M11: 147 mm).
pub const DEFAULT_STROKE_M: f64 = 0.147;
/// Idle speed of the default engine, 650 rpm.
pub const DEFAULT_IDLE_SPEED_RADPS: f64 = 650.0 * PI / 30.0;
/// Governed maximum speed of the default engine, 2000 rpm (mean piston speed
/// 9.8 m/s).
pub const DEFAULT_MAX_SPEED_RADPS: f64 = 2000.0 * PI / 30.0;

/// Willans line of the default engine, fitted by [`crate::willans::fit_willans`]
/// to the 170 nodes of the FC_CI246 fuel map (stroke 0.147 m, 10.8 L, LHV
/// 43 MJ/kg); the test `default_willans_reproduces_its_fit` refits them.
///
/// The fit keeps ADVISOR's 650 rpm idle row (the 1100 rpm row divided by
/// 1.15): it is the only information the map has below 1100 rpm, and without
/// it the line extrapolated to idle gives a negative fuel rate at zero load. Residuals
/// of the fuel rate: 4.0 % RMS and 12.5 % at worst relative to each node
/// (the worst at the 100 N·m column, where the map bends away from a line),
/// 1.2 % RMS and 3.3 % at worst relative to the map's largest fuel rate.
/// The marginal efficiency `1/b` runs from 0.29 at idle to 0.47 at
/// 7.96 m/s (1620 rpm); idle fuel at zero torque is 0.158 g/s.
pub const DEFAULT_WILLANS: WillansCoefficients = WillansCoefficients {
    intercept_pa: [193875.76895312435, -36620.59554083274, 3819.16931732409],
    slope: [5.843089175339149, -0.930643500246643, 0.058485472149381136],
};

/// Normalized full-load curve: the least of a low-speed ramp, a torque
/// plateau, a constant-power line `bmep·S_p = const` and a governor droop,
/// `bmep_max(S) = min(r0 + r1·S, plateau, power/S, g0 + g1·S)`.
///
/// For a displacement `V_d` and stroke `L` the constant-power line is the
/// power `P = power·V_d/(4·L)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FullLoadShape {
    pub ramp_intercept_pa: f64,
    pub ramp_slope_pa_s_per_m: f64,
    pub plateau_pa: f64,
    pub power_pa_m_per_s: f64,
    pub droop_intercept_pa: f64,
    pub droop_slope_pa_s_per_m: f64,
}

impl FullLoadShape {
    #[inline]
    pub fn bmep_max_pa(&self, s_mps: f64) -> f64 {
        let ramp = self.ramp_intercept_pa + self.ramp_slope_pa_s_per_m * s_mps;
        let droop = self.droop_intercept_pa + self.droop_slope_pa_s_per_m * s_mps;
        ramp.min(self.plateau_pa)
            .min(self.power_pa_m_per_s / s_mps)
            .min(droop)
    }
}

/// Full-load curve of the default engine, derived from FC_CI246's
/// `max_torque_nm` in normalized variables (see the test
/// `default_full_load_reproduces_its_derivation`): the ramp passes through
/// the 650 rpm and 1100 rpm points, the plateau is the 1695 N·m peak torque,
/// the constant-power line is the mean of `bmep·S_p` over 1500–1800 rpm
/// (where the file's power stays within 0.1 % of its peak; 246.1 kW at
/// 10.8 L) and the droop passes through the 1900 and 2000 rpm points.
pub const DEFAULT_FULL_LOAD: FullLoadShape = FullLoadShape {
    ramp_intercept_pa: 1731172.692505932,
    ramp_slope_pa_s_per_m: 44721.58854316505,
    plateau_pa: 1972222.0547535922,
    power_pa_m_per_s: 13400163.849032367,
    droop_intercept_pa: 3579088.519423042,
    droop_slope_pa_s_per_m: -235085.16455433815,
};

/// Motoring (closed-throttle) mean effective pressure of the default engine,
/// `mmep(S) = m0 + m1·S + m2·S²` in Pa with S in m/s, a least-squares
/// quadratic through FC_CI246's `closed_throttle_torque_nm` in normalized
/// variables (the classic fmep form; test `default_motoring_reproduces_its_fit`).
pub const DEFAULT_MOTORING_MEP_PA: [f64; 3] =
    [61794.65882587067, 11679.917509393093, 469.60674542467865];

/// The contents of a tabulated engine file, with the field names of ADVISOR
/// fuel-converter data converted to SI (as in `fc_ci246.toml`). Fields not
/// listed here (names, provenance, emissions, thermal data) are ignored.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct EngineMapData {
    /// Speed grid of the maps, rad/s, strictly increasing; the last value is
    /// the governed maximum speed.
    pub map_speed_radps: Vec<f64>,
    /// Torque grid of the fuel map, N·m, strictly increasing.
    pub map_torque_nm: Vec<f64>,
    /// Fuel rate, g/s; row `i` is `map_speed_radps[i]`, column `j` is
    /// `map_torque_nm[j]`.
    pub fuel_map_gps: Vec<Vec<f64>>,
    /// Full-load torque at each `map_speed_radps`, N·m.
    pub max_torque_nm: Vec<f64>,
    /// Closed-throttle torque at each `map_speed_radps`, N·m, zero or
    /// negative (absorbed).
    pub closed_throttle_torque_nm: Vec<f64>,
    pub displacement_l: f64,
    pub idle_speed_radps: f64,
    pub fuel_lhv_jpg: f64,
    pub fuel_density_gpl: f64,
    /// Engine mass; if absent, [`SPECIFIC_MASS_KGPW`] times maximum power.
    #[serde(default)]
    pub mass_kg: Option<f64>,
    /// Rotating inertia; if absent, [`SPECIFIC_INERTIA_M2`] times the mass.
    #[serde(default)]
    pub inertia_kgm2: Option<f64>,
    /// Stroke; if absent, see [`assumed_stroke_m`].
    #[serde(default)]
    pub stroke_m: Option<f64>,
}

/// The stroke assumed for a map that does not give one: a six-cylinder
/// engine with bore/stroke 0.85, typical of heavy-duty diesels (M11 125/147,
/// DD15 139/163, D13 131/158), so `L = (V_d / (6·π/4·0.85²))^(1/3)`; 147 mm
/// at 10.8 L. Since scaling keeps the stroke, this choice changes only the
/// normalized values reported, never a torque, power or fuel rate.
pub fn assumed_stroke_m(displacement_m3: f64) -> f64 {
    (displacement_m3 / (6.0 * PI / 4.0 * 0.85 * 0.85)).cbrt()
}

#[derive(Debug, Clone, PartialEq)]
enum FuelModel {
    Willans(WillansCoefficients),
    /// MAP (Pa) over (S_p m/s, bmep Pa).
    Table(Table2d),
}

#[derive(Debug, Clone, PartialEq)]
enum FullLoad {
    Shape(FullLoadShape),
    /// bmep_max (Pa) over S_p (m/s).
    Table(Table1d),
}

#[derive(Debug, Clone, PartialEq)]
enum Motoring {
    Quadratic([f64; 3]),
    /// Motoring mep (Pa, >= 0) over S_p (m/s).
    Table(Table1d),
}

/// A validated, immutable engine. Speeds are clamped to
/// `[idle_speed_radps, max_speed_radps]` by every per-step function.
#[derive(Debug, Clone, PartialEq)]
pub struct Engine {
    displacement_m3: f64,
    stroke_m: f64,
    idle_speed_radps: f64,
    max_speed_radps: f64,
    fuel: FuelModel,
    full_load: FullLoad,
    motoring: Motoring,
    fuel_lhv_jpkg: f64,
    fuel_density_kgpm3: f64,
    specific_mass_kgpw: f64,
    specific_inertia_m2: f64,
    /// Cap on the full-load mean effective pressure, Pa (infinite unless
    /// [`Engine::with_torque_to_power`] set one): how a curve is made to
    /// reproduce a rated peak torque, kept when the engine is rescaled.
    bmep_cap_pa: f64,
    // Derived in `finish`, so that the step functions only multiply.
    piston_speed_per_radps: f64,
    torque_per_pa: f64,
    pa_per_torque: f64,
    fuel_kgps_per_pa_radps: f64,
    max_power_w: f64,
    speed_at_max_power_radps: f64,
    /// The rating this engine is the result of, if it came from
    /// `TruckSpec::rated_engine` unchanged since: rating an engine again
    /// for the same file is then a copy, so an evaluator of many designs
    /// rates once and gets, bit for bit, the engines rating each time gives.
    /// Every other change of the engine clears it.
    rated_as: Option<Rating>,
}

/// What `TruckSpec::rated_engine` made an engine for: the file's stroke,
/// rated torque and stock power, compared bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Rating {
    pub(crate) stroke_bits: Option<u64>,
    pub(crate) torque_bits: Option<u64>,
    pub(crate) power_bits: u64,
}

impl Engine {
    /// Our default: a Willans-line diesel of 10.8 L and 246 kW (Cummins M11
    /// class), idle 650 rpm, governed at 2000 rpm, stroke 147 mm.
    pub fn default_diesel() -> Engine {
        let engine = Engine {
            displacement_m3: DEFAULT_DISPLACEMENT_M3,
            stroke_m: DEFAULT_STROKE_M,
            idle_speed_radps: DEFAULT_IDLE_SPEED_RADPS,
            max_speed_radps: DEFAULT_MAX_SPEED_RADPS,
            fuel: FuelModel::Willans(DEFAULT_WILLANS),
            full_load: FullLoad::Shape(DEFAULT_FULL_LOAD),
            motoring: Motoring::Quadratic(DEFAULT_MOTORING_MEP_PA),
            fuel_lhv_jpkg: DIESEL_LHV_JPKG,
            fuel_density_kgpm3: DIESEL_DENSITY_KGPM3,
            specific_mass_kgpw: SPECIFIC_MASS_KGPW,
            specific_inertia_m2: SPECIFIC_INERTIA_M2,
            bmep_cap_pa: f64::INFINITY,
            piston_speed_per_radps: 0.0,
            torque_per_pa: 0.0,
            pa_per_torque: 0.0,
            fuel_kgps_per_pa_radps: 0.0,
            max_power_w: 0.0,
            speed_at_max_power_radps: 0.0,
            rated_as: None,
        };
        // The shipped constants are checked by tests to pass validation.
        engine.finish()
    }

    /// Builds an engine from a tabulated map, converting it to normalized
    /// variables. Errors name the offending field, e.g. `fuel_map_gps[3][4]`.
    pub fn from_map_data(data: &EngineMapData) -> Result<Engine, ParamError> {
        check_grid("map_speed_radps", &data.map_speed_radps)?;
        positive("map_speed_radps[0]", data.map_speed_radps[0])?;
        check_grid("map_torque_nm", &data.map_torque_nm)?;
        let n_speed = data.map_speed_radps.len();
        let n_torque = data.map_torque_nm.len();
        let last_torque = data.map_torque_nm[n_torque - 1];
        if last_torque <= 0.0 {
            return Err(ParamError::new(
                format!("map_torque_nm[{}]", n_torque - 1),
                format!("the map must reach a positive torque, got {last_torque}"),
            ));
        }
        if data.fuel_map_gps.len() != n_speed {
            return Err(ParamError::new(
                "fuel_map_gps",
                format!(
                    "has {} rows for {n_speed} map speeds",
                    data.fuel_map_gps.len()
                ),
            ));
        }
        for (i, row) in data.fuel_map_gps.iter().enumerate() {
            if row.len() != n_torque {
                return Err(ParamError::new(
                    format!("fuel_map_gps[{i}]"),
                    format!("has {} values for {n_torque} map torques", row.len()),
                ));
            }
            for (j, v) in row.iter().enumerate() {
                if !(v.is_finite() && *v >= 0.0) {
                    return Err(ParamError::new(
                        format!("fuel_map_gps[{i}][{j}]"),
                        format!("must be a finite fuel rate of zero or more, got {v}"),
                    ));
                }
            }
        }
        for (name, curve, want_positive) in [
            ("max_torque_nm", &data.max_torque_nm, true),
            (
                "closed_throttle_torque_nm",
                &data.closed_throttle_torque_nm,
                false,
            ),
        ] {
            if curve.len() != n_speed {
                return Err(ParamError::new(
                    name,
                    format!("has {} values for {n_speed} map speeds", curve.len()),
                ));
            }
            for (i, v) in curve.iter().enumerate() {
                let ok = v.is_finite() && if want_positive { *v > 0.0 } else { *v <= 0.0 };
                if !ok {
                    let want = if want_positive {
                        "greater than zero"
                    } else {
                        "zero or negative (absorbed torque)"
                    };
                    return Err(ParamError::new(
                        format!("{name}[{i}]"),
                        format!("must be {want}, got {v}"),
                    ));
                }
            }
        }
        let displacement_m3 = positive("displacement_l", data.displacement_l)? * 1e-3;
        let max_speed_radps = data.map_speed_radps[n_speed - 1];
        let idle_speed_radps = positive("idle_speed_radps", data.idle_speed_radps)?;
        if idle_speed_radps >= max_speed_radps {
            return Err(ParamError::new(
                "idle_speed_radps",
                format!(
                    "must be below the highest map speed {max_speed_radps}, got {idle_speed_radps}"
                ),
            ));
        }
        let fuel_lhv_jpkg = positive("fuel_lhv_jpg", data.fuel_lhv_jpg)? * 1e3;
        let fuel_density_kgpm3 = positive("fuel_density_gpl", data.fuel_density_gpl)?;
        let stroke_m = match data.stroke_m {
            Some(v) => positive("stroke_m", v)?,
            None => assumed_stroke_m(displacement_m3),
        };
        if let Some(v) = data.mass_kg {
            positive("mass_kg", v)?;
        }
        if let Some(v) = data.inertia_kgm2 {
            positive("inertia_kgm2", v)?;
        }

        let s_grid: Vec<f64> = data
            .map_speed_radps
            .iter()
            .map(|w| stroke_m * w / PI)
            .collect();
        let bmep_grid: Vec<f64> = data
            .map_torque_nm
            .iter()
            .map(|t| 4.0 * PI * t / displacement_m3)
            .collect();
        let map_pa: Vec<Vec<f64>> = data
            .fuel_map_gps
            .iter()
            .zip(&data.map_speed_radps)
            .map(|(row, w)| {
                row.iter()
                    .map(|gps| 4.0 * PI * gps * 1e-3 * fuel_lhv_jpkg / (displacement_m3 * w))
                    .collect()
            })
            .collect();
        let to_mep = |t: &f64| 4.0 * PI * t / displacement_m3;
        let full_load = Table1d::new(
            "max_torque_nm",
            s_grid.clone(),
            data.max_torque_nm.iter().map(to_mep).collect(),
        )?;
        let motoring = Table1d::new(
            "closed_throttle_torque_nm",
            s_grid.clone(),
            data.closed_throttle_torque_nm
                .iter()
                .map(|t| -to_mep(t))
                .collect(),
        )?;
        let fuel = Table2d::new("fuel_map_gps", s_grid, bmep_grid, map_pa)?;

        let mut engine = Engine {
            displacement_m3,
            stroke_m,
            idle_speed_radps,
            max_speed_radps,
            fuel: FuelModel::Table(fuel),
            full_load: FullLoad::Table(full_load),
            motoring: Motoring::Table(motoring),
            fuel_lhv_jpkg,
            fuel_density_kgpm3,
            specific_mass_kgpw: SPECIFIC_MASS_KGPW,
            specific_inertia_m2: SPECIFIC_INERTIA_M2,
            bmep_cap_pa: f64::INFINITY,
            piston_speed_per_radps: 0.0,
            torque_per_pa: 0.0,
            pa_per_torque: 0.0,
            fuel_kgps_per_pa_radps: 0.0,
            max_power_w: 0.0,
            speed_at_max_power_radps: 0.0,
            rated_as: None,
        }
        .finish();
        // A stated mass and inertia become per-kW and per-kg figures, so that
        // a scaled engine keeps the file's proportions.
        let mass_kg = data
            .mass_kg
            .unwrap_or(engine.specific_mass_kgpw * engine.max_power_w);
        engine.specific_mass_kgpw = mass_kg / engine.max_power_w;
        engine.specific_inertia_m2 =
            data.inertia_kgm2.unwrap_or(SPECIFIC_INERTIA_M2 * mass_kg) / mass_kg;
        Ok(engine)
    }

    /// The same engine with another swept volume and the same stroke: every
    /// torque, power, fuel rate and the mass scale by the volume ratio.
    pub fn scaled_to_displacement(&self, displacement_m3: f64) -> Result<Engine, ParamError> {
        positive("displacement_m3", displacement_m3)?;
        let mut e = self.clone();
        e.displacement_m3 = displacement_m3;
        Ok(e.finish())
    }

    /// The same engine with another stroke and the same swept volume and
    /// normalized maps: since every curve lives in mean piston speed, a
    /// shorter stroke turns faster (idle and governed speed scale by the
    /// stroke ratio) and, at the same mean effective pressures, makes the
    /// same torque at proportionally more power. This is how a map fitted to
    /// one engine stands for a smaller-stroke, faster-revving one.
    pub fn with_stroke(&self, stroke_m: f64) -> Result<Engine, ParamError> {
        positive("stroke_m", stroke_m)?;
        let ratio = self.stroke_m / stroke_m;
        let mut e = self.clone();
        e.stroke_m = stroke_m;
        e.idle_speed_radps *= ratio;
        e.max_speed_radps *= ratio;
        Ok(e.finish())
    }

    /// The same engine scaled so that its maximum power is `max_power_w`.
    pub fn scaled_to_power(&self, max_power_w: f64) -> Result<Engine, ParamError> {
        positive("max_power_w", max_power_w)?;
        self.scaled_to_displacement(self.displacement_m3 * max_power_w / self.max_power_w)
    }

    /// Computes the conversion factors and the power peak for the current
    /// displacement.
    fn finish(mut self) -> Engine {
        self.rated_as = None;
        self.piston_speed_per_radps = self.stroke_m / PI;
        self.torque_per_pa = self.displacement_m3 / (4.0 * PI);
        self.pa_per_torque = 4.0 * PI / self.displacement_m3;
        self.fuel_kgps_per_pa_radps = self.displacement_m3 / (4.0 * PI * self.fuel_lhv_jpkg);
        let (p, w) = self.find_max_power();
        self.max_power_w = p;
        self.speed_at_max_power_radps = w;
        self
    }

    /// Peak of `ω·T_max(ω)` on the speed range: a dense scan, then a
    /// golden-section refinement around the best sample. The reported speed
    /// is the middle of the band within 0.01 % of the peak, because a
    /// governed diesel often has a flat power top where the bare argmax would
    /// be an accident of rounding.
    fn find_max_power(&self) -> (f64, f64) {
        const N: usize = 4000;
        let (lo, hi) = (self.idle_speed_radps, self.max_speed_radps);
        let step = (hi - lo) / N as f64;
        let power = |w: f64| w * self.max_torque_nm(w);
        let mut best = (0.0, lo, 0usize);
        for k in 0..=N {
            let w = lo + step * k as f64;
            let p = power(w);
            if p > best.0 {
                best = (p, w, k);
            }
        }
        let (mut a, mut b) = (
            lo + step * best.2.saturating_sub(1) as f64,
            (lo + step * (best.2 + 1) as f64).min(hi),
        );
        let ratio = (5f64.sqrt() - 1.0) / 2.0;
        for _ in 0..80 {
            let c = b - ratio * (b - a);
            let d = a + ratio * (b - a);
            if power(c) >= power(d) {
                b = d;
            } else {
                a = c;
            }
        }
        let w_peak = 0.5 * (a + b);
        let p_max = power(w_peak).max(best.0);
        let threshold = p_max * (1.0 - 1e-4);
        let in_band: Vec<f64> = (0..=N)
            .map(|k| lo + step * k as f64)
            .filter(|w| power(*w) >= threshold)
            .collect();
        let w = match (in_band.first(), in_band.last()) {
            (Some(first), Some(last)) if last - first > 2.0 * step => 0.5 * (first + last),
            _ => w_peak,
        };
        (p_max, w)
    }

    #[inline]
    fn clamp_speed(&self, speed_radps: f64) -> f64 {
        // max/min rather than clamp: a NaN speed becomes the idle speed.
        speed_radps
            .max(self.idle_speed_radps)
            .min(self.max_speed_radps)
    }

    #[inline]
    fn bmep_max_pa(&self, s_mps: f64) -> f64 {
        match &self.full_load {
            FullLoad::Shape(shape) => shape.bmep_max_pa(s_mps),
            FullLoad::Table(t) => t.eval(s_mps),
        }
        .min(self.bmep_cap_pa)
    }

    /// Highest full-load torque over the speed range (a dense scan; used
    /// when an engine is built, never per step).
    pub fn peak_torque_nm(&self) -> f64 {
        const N: usize = 2000;
        let (lo, hi) = (self.idle_speed_radps, self.max_speed_radps);
        (0..=N)
            .map(|k| self.max_torque_nm(lo + (hi - lo) * k as f64 / N as f64))
            .fold(0.0, f64::max)
    }

    /// The same engine with its full-load curve capped so that its peak
    /// torque over its maximum power is `torque_per_power` (N·m per W): a
    /// rated torque and power, such as a table's 246 kW and 1128 N·m, are
    /// met by capping the curve and then scaling it with
    /// [`Engine::scaled_to_power`], which keeps the cap in mean effective
    /// pressure and hence the ratio. The cap can only lower the curve: a
    /// ratio above the curve's own is refused.
    pub fn with_torque_to_power(&self, torque_per_power: f64) -> Result<Engine, ParamError> {
        positive("max_torque_nm", torque_per_power)?;
        let own = self.peak_torque_nm() / self.max_power_w;
        if torque_per_power > own * (1.0 + 1e-9) {
            return Err(ParamError::new(
                "max_torque_nm",
                format!(
                    "asks for {:.1} N·m at {:.1} kW, more than the curve's own {:.1} N·m at that \
                     power; a full-load curve can only be capped",
                    torque_per_power * self.max_power_w,
                    self.max_power_w / 1e3,
                    own * self.max_power_w
                ),
            ));
        }
        let capped = |cap: f64| {
            let mut e = self.clone();
            e.bmep_cap_pa = cap;
            e.finish()
        };
        // Usually the cap stays below the power peak: the power is kept and
        // the cap is the rated torque itself, one evaluation.
        let direct = capped(torque_per_power * self.max_power_w * self.pa_per_torque);
        if (direct.max_power_w - self.max_power_w).abs() <= 1e-9 * self.max_power_w {
            return Ok(direct);
        }
        // Otherwise the cap cuts into the power peak too. The ratio peak
        // torque / power rises with the cap (torque falls in proportion to
        // it, power less), and peak torque under a cap is the lesser of the
        // cap and the curve's own peak, so bisection on the cap finds it.
        let own_peak = self.peak_torque_nm();
        let ratio = |cap: f64| {
            let e = capped(cap);
            (cap * e.torque_per_pa).min(own_peak) / e.max_power_w
        };
        let top = own_peak * self.pa_per_torque;
        let (mut lo, mut hi) = (0.0, top);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if ratio(mid) < torque_per_power {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Ok(capped(hi))
    }

    /// This engine marked as the result of `rating`.
    pub(crate) fn marked_rated(mut self, rating: Rating) -> Engine {
        self.rated_as = Some(rating);
        self
    }

    /// The rating this engine is the unchanged result of, if any.
    pub(crate) fn rated_as(&self) -> Option<Rating> {
        self.rated_as
    }

    pub fn displacement_m3(&self) -> f64 {
        self.displacement_m3
    }

    pub fn stroke_m(&self) -> f64 {
        self.stroke_m
    }

    pub fn idle_speed_radps(&self) -> f64 {
        self.idle_speed_radps
    }

    pub fn max_speed_radps(&self) -> f64 {
        self.max_speed_radps
    }

    /// Mean piston speed at a crankshaft speed (not clamped).
    pub fn mean_piston_speed_mps(&self, speed_radps: f64) -> f64 {
        speed_radps * self.piston_speed_per_radps
    }

    /// Full-load torque at a speed clamped to the engine's range.
    #[inline]
    pub fn max_torque_nm(&self, speed_radps: f64) -> f64 {
        let s = self.clamp_speed(speed_radps) * self.piston_speed_per_radps;
        self.bmep_max_pa(s) * self.torque_per_pa
    }

    /// The most negative torque the engine absorbs with the throttle closed
    /// (friction and pumping, no engine brake), at a clamped speed; <= 0.
    #[inline]
    pub fn closed_throttle_torque_nm(&self, speed_radps: f64) -> f64 {
        let s = self.clamp_speed(speed_radps) * self.piston_speed_per_radps;
        let mmep = match &self.motoring {
            Motoring::Quadratic(c) => quadratic(c, s),
            Motoring::Table(t) => t.eval(s),
        };
        -mmep.max(0.0) * self.torque_per_pa
    }

    /// Fuel mass rate at an operating point; finite and >= 0 for every input.
    ///
    /// Below zero torque above idle speed the injectors are cut (motoring):
    /// zero fuel. Otherwise the speed is clamped to `[idle, max]` (the idle
    /// governor holds the engine at idle) and the torque to `[0, full load]`,
    /// so a negative torque at idle costs idle fuel and a demand above full
    /// load costs full-load fuel; the caller enforces the torque limits. A
    /// tabulated map clamps to its own torque grid as well. Whether the
    /// engine is running at all is the caller's decision: a stopped engine
    /// burns nothing and does not call this.
    #[inline]
    pub fn fuel_rate_kgps(&self, speed_radps: f64, torque_nm: f64) -> f64 {
        if torque_nm < 0.0 && speed_radps > self.idle_speed_radps {
            return 0.0;
        }
        let w = self.clamp_speed(speed_radps);
        let s = w * self.piston_speed_per_radps;
        // max/min also turn a NaN torque into zero load.
        let bmep = (torque_nm * self.pa_per_torque)
            .max(0.0)
            .min(self.bmep_max_pa(s));
        let map = match &self.fuel {
            FuelModel::Willans(c) => c.map_pa(s, bmep),
            FuelModel::Table(t) => t.eval(s, bmep),
        };
        (map * w * self.fuel_kgps_per_pa_radps).max(0.0)
    }

    pub fn max_power_w(&self) -> f64 {
        self.max_power_w
    }

    pub fn speed_at_max_power_radps(&self) -> f64 {
        self.speed_at_max_power_radps
    }

    /// Mass, proportional to maximum power (default [`SPECIFIC_MASS_KGPW`]).
    pub fn mass_kg(&self) -> f64 {
        self.specific_mass_kgpw * self.max_power_w
    }

    /// Rotating inertia, proportional to mass (default [`SPECIFIC_INERTIA_M2`]).
    pub fn inertia_kgm2(&self) -> f64 {
        self.specific_inertia_m2 * self.mass_kg()
    }

    pub fn fuel_lhv_jpkg(&self) -> f64 {
        self.fuel_lhv_jpkg
    }

    pub fn fuel_density_kgpm3(&self) -> f64 {
        self.fuel_density_kgpm3
    }
}

#[cfg(test)]
mod tests;
