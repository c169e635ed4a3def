//! Rechargeable energy storage (RESS): ultracapacitor and NiMH packs.
//!
//! A pack is cells (or modules) in series times parallel strings, as in the
//! paper. The state is the stored energy in J, passed in and returned by each
//! step; the state of energy is `SOE = stored / maximum stored`. Both kinds
//! share one equivalent circuit, an open-circuit voltage `Voc(stored)` behind
//! a resistance, and one integration rule: over a step the stored energy
//! changes by `Voc · I · dt` (times the coulombic efficiency on charge), with
//! `Voc` taken at the start of the step. Terminal power is
//! `P = Voc I - R I²`, loss is `R I²` (plus `(1 - η_c) Voc |I|` on charge for
//! NiMH), and therefore, exactly by construction,
//! `P dt + loss dt = stored_before - stored_after` in both directions, so an
//! energy balance over a cycle closes. Because the limits use the same rule,
//! a step at a limit lands on the SOE window edge and never crosses it.
//!
//! * Ultracapacitor: `stored = ½ C V²`, so `Voc = sqrt(2 stored / C)`.
//! * NiMH: `stored = Q ∫₀^SOC Voc(s) ds` with `Voc` piecewise linear in SOC;
//!   the cumulative energy at each SOC grid point is tabulated once in the
//!   constructor and the SOC of a stored energy is recovered exactly inside a
//!   segment (a quadratic), so voltage and resistance lookups follow the
//!   energy state without any drift of a separate charge counter.
//!
//! Positive terminal power and current are discharge, negative are charge.
//! File contents (ADVISOR-style data converted to SI) are described by the
//! serde types [`UltracapData`] and [`NimhData`]; reading files is left to
//! the caller.

use serde::Deserialize;

use crate::error::{ParamError, in_range, non_negative, positive};
use crate::map::{Table1d, check_grid};

/// The chemistry of a pack.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StorageKind {
    Ultracapacitor,
    Nimh,
}

/// One ultracapacitor cell. The cell resistance is a design variable (the
/// paper explores 7e-4 and 1e-3 ohm).
#[derive(Debug, Clone, PartialEq)]
pub struct UltracapCell {
    pub capacitance_f: f64,
    pub resistance_ohm: f64,
    /// Rated (working) voltage: the top of the usable window.
    pub max_voltage_v: f64,
    /// Bottom of the usable window, and the lowest terminal voltage allowed
    /// while discharging (the DC/DC converter's input floor).
    pub min_voltage_v: f64,
    /// Current limit of one cell, either direction.
    pub max_current_a: f64,
    pub mass_kg: f64,
}

impl Default for UltracapCell {
    /// A 3000 F, 2.7 V cell. Capacitance, voltage and mass (0.51 kg) are
    /// those of the Maxwell BCAP3000 datasheet. The resistance is the paper's
    /// 7e-4 ohm design value (the datasheet DC ESR of current cells is lower,
    /// 0.29 milliohm). The window is half to full voltage, i.e. SOE 0.25 to 1,
    /// releasing 75 % of the stored energy. The 400 A current limit is an
    /// assumption between the datasheet continuous rating (about 200 A) and
    /// its 1 s peak (1900 A), suited to braking pulses of tens of seconds.
    fn default() -> Self {
        Self {
            capacitance_f: 3000.0,
            resistance_ohm: 7e-4,
            max_voltage_v: 2.7,
            min_voltage_v: 1.35,
            max_current_a: 400.0,
            mass_kg: 0.51,
        }
    }
}

impl UltracapCell {
    fn validate(&self) -> Result<(), ParamError> {
        positive("capacitance_f", self.capacitance_f)?;
        positive("resistance_ohm", self.resistance_ohm)?;
        positive("max_voltage_v", self.max_voltage_v)?;
        non_negative("min_voltage_v", self.min_voltage_v)?;
        if self.min_voltage_v >= self.max_voltage_v {
            return Err(ParamError::new(
                "min_voltage_v",
                format!(
                    "must be below max_voltage_v ({}), got {}",
                    self.max_voltage_v, self.min_voltage_v
                ),
            ));
        }
        positive("max_current_a", self.max_current_a)?;
        non_negative("mass_kg", self.mass_kg)?;
        Ok(())
    }

    /// A cell from ADVISOR-style data at a temperature: capacitance and
    /// resistance are the rows interpolated at `temperature_c`, averaged over
    /// the tested currents (the quasi-static model has one value of each).
    /// The current limit is the largest tested current, since the data say
    /// nothing beyond it. A file minimum voltage of zero means the window is
    /// left to the user; the file's own advice is half of the working
    /// voltage, which is used then.
    pub fn from_data(data: &UltracapData, temperature_c: f64) -> Result<Self, ParamError> {
        let cap = row_at(
            "capacitance_f",
            &data.temperature_c,
            &data.capacitance_f,
            temperature_c,
        )?;
        let res = row_at(
            "resistance_ohm",
            &data.temperature_c,
            &data.resistance_ohm,
            temperature_c,
        )?;
        let max_current_a = data.current_a.iter().fold(0.0_f64, |m, c| m.max(c.abs()));
        let min_voltage_v = if data.min_voltage_v > 0.0 {
            data.min_voltage_v
        } else {
            0.5 * data.max_voltage_v
        };
        let cell = Self {
            capacitance_f: mean(&cap),
            resistance_ohm: mean(&res),
            max_voltage_v: data.max_voltage_v,
            min_voltage_v,
            max_current_a,
            mass_kg: data.module_mass_kg,
        };
        cell.validate()?;
        Ok(cell)
    }
}

/// One NiMH cell (or module, treated as one unit). Tables are over a SOC
/// grid from 0 to 1.
#[derive(Debug, Clone, PartialEq)]
pub struct NimhCell {
    pub capacity_ah: f64,
    pub soc: Vec<f64>,
    pub voc_v: Vec<f64>,
    pub resistance_discharge_ohm: Vec<f64>,
    pub resistance_charge_ohm: Vec<f64>,
    /// Fraction of the charge put in that is stored.
    pub coulombic_efficiency: f64,
    /// Terminal voltage limits.
    pub min_voltage_v: f64,
    pub max_voltage_v: f64,
    pub max_current_a: f64,
    pub mass_kg: f64,
    /// Usable SOC window (charge fraction), converted to SOE in the pack.
    pub soc_min: f64,
    pub soc_max: f64,
}

impl Default for NimhCell {
    /// A 6.5 A·h, 1.2 V prismatic HEV cell (the Panasonic module of this
    /// capacity holds 6 cells and weighs 1.04 kg, hence 0.174 kg a cell).
    /// The open-circuit curve is the typical flat NiMH shape, 1.25 V empty to
    /// 1.42 V full (the Ovonic charge-sustaining curve of ADVISOR divided by
    /// its 10 cells). Resistance about 2 milliohm at mid SOC, rising toward
    /// the ends, and 0.97 coulombic efficiency are assumptions; the voltage
    /// limits 0.9 and 1.55 V follow ADVISOR's cell limits with safety
    /// factors (0.87·1.05 and 1.65·0.95). The 100 A limit (about 15C) is an
    /// assumption for pulse duty. The 0.3..0.8 SOC window is the usual HEV
    /// charge-sustaining range.
    fn default() -> Self {
        Self {
            capacity_ah: 6.5,
            soc: vec![0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0],
            voc_v: vec![
                1.25, 1.28, 1.31, 1.33, 1.34, 1.34, 1.35, 1.36, 1.37, 1.39, 1.42,
            ],
            resistance_discharge_ohm: vec![
                4.0e-3, 2.4e-3, 2.2e-3, 2.1e-3, 2.0e-3, 2.0e-3, 2.0e-3, 2.05e-3, 2.15e-3, 2.3e-3,
                2.6e-3,
            ],
            resistance_charge_ohm: vec![
                4.0e-3, 2.4e-3, 2.2e-3, 2.1e-3, 2.0e-3, 2.0e-3, 2.05e-3, 2.15e-3, 2.3e-3, 2.6e-3,
                3.2e-3,
            ],
            coulombic_efficiency: 0.97,
            min_voltage_v: 0.9,
            max_voltage_v: 1.55,
            max_current_a: 100.0,
            mass_kg: 0.174,
            soc_min: 0.3,
            soc_max: 0.8,
        }
    }
}

impl NimhCell {
    fn validate(&self) -> Result<(), ParamError> {
        positive("capacity_ah", self.capacity_ah)?;
        check_grid("soc", &self.soc)?;
        if self.soc.first() != Some(&0.0) || self.soc.last() != Some(&1.0) {
            return Err(ParamError::new("soc", "grid must run from 0 to 1"));
        }
        for (name, t) in [
            ("voc_v", &self.voc_v),
            ("resistance_discharge_ohm", &self.resistance_discharge_ohm),
            ("resistance_charge_ohm", &self.resistance_charge_ohm),
        ] {
            if t.len() != self.soc.len() {
                return Err(ParamError::new(
                    name,
                    format!(
                        "has {} values for a soc grid of {}",
                        t.len(),
                        self.soc.len()
                    ),
                ));
            }
            for (i, v) in t.iter().enumerate() {
                positive(&format!("{name}[{i}]"), *v)?;
            }
        }
        in_range(
            "coulombic_efficiency",
            self.coulombic_efficiency,
            f64::MIN_POSITIVE,
            1.0,
        )?;
        positive("min_voltage_v", self.min_voltage_v)?;
        positive("max_voltage_v", self.max_voltage_v)?;
        if self.min_voltage_v >= self.max_voltage_v {
            return Err(ParamError::new(
                "min_voltage_v",
                format!(
                    "must be below max_voltage_v ({}), got {}",
                    self.max_voltage_v, self.min_voltage_v
                ),
            ));
        }
        positive("max_current_a", self.max_current_a)?;
        non_negative("mass_kg", self.mass_kg)?;
        in_range("soc_min", self.soc_min, 0.0, 1.0)?;
        in_range("soc_max", self.soc_max, 0.0, 1.0)?;
        if self.soc_min >= self.soc_max {
            return Err(ParamError::new(
                "soc_min",
                format!(
                    "must be below soc_max ({}), got {}",
                    self.soc_max, self.soc_min
                ),
            ));
        }
        Ok(())
    }

    /// A module from ADVISOR-style data at a temperature (rows interpolated
    /// at `temperature_c`). The data give no current limit; it is taken as
    /// the current that delivers the rated peak power (`peak_power_w`, a
    /// 10 s pulse at 50 % DOD) at SOC 0.5, from the quadratic
    /// `P = Voc I - R I²`. The SOC window is the default cell's.
    pub fn from_data(data: &NimhData, temperature_c: f64) -> Result<Self, ParamError> {
        let voc_v = row_at("voc_v", &data.temperature_c, &data.voc_v, temperature_c)?;
        let resistance_discharge_ohm = row_at(
            "resistance_discharge_ohm",
            &data.temperature_c,
            &data.resistance_discharge_ohm,
            temperature_c,
        )?;
        let resistance_charge_ohm = row_at(
            "resistance_charge_ohm",
            &data.temperature_c,
            &data.resistance_charge_ohm,
            temperature_c,
        )?;
        let capacity_ah = value_at(
            "capacity_ah",
            &data.temperature_c,
            &data.capacity_ah,
            temperature_c,
        )?;
        let coulombic_efficiency = value_at(
            "coulombic_eff",
            &data.temperature_c,
            &data.coulombic_eff,
            temperature_c,
        )?;
        let peak_power_w = match data.peak_power_w {
            Some(p) => positive("peak_power_w", p)?,
            None => {
                return Err(ParamError::new(
                    "peak_power_w",
                    "is missing; it is needed to derive the current limit",
                ));
            }
        };
        let defaults = NimhCell::default();
        let mut cell = Self {
            capacity_ah,
            soc: data.soc.clone(),
            voc_v,
            resistance_discharge_ohm,
            resistance_charge_ohm,
            coulombic_efficiency,
            min_voltage_v: data.min_voltage_v,
            max_voltage_v: data.max_voltage_v,
            max_current_a: 1.0,
            mass_kg: data.module_mass_kg,
            soc_min: defaults.soc_min,
            soc_max: defaults.soc_max,
        };
        cell.validate()?;
        let voc = Table1d::new("voc_v", cell.soc.clone(), cell.voc_v.clone())?.eval(0.5);
        let r = Table1d::new(
            "resistance_discharge_ohm",
            cell.soc.clone(),
            cell.resistance_discharge_ohm.clone(),
        )?
        .eval(0.5);
        let disc = voc * voc - 4.0 * r * peak_power_w;
        if disc < 0.0 {
            return Err(ParamError::new(
                "peak_power_w",
                format!(
                    "exceeds the matched-load power voc²/4r = {} W at soc 0.5",
                    voc * voc / (4.0 * r)
                ),
            ));
        }
        cell.max_current_a = 2.0 * peak_power_w / (voc + disc.sqrt());
        Ok(cell)
    }
}

/// The contents of an ultracapacitor data file (ADVISOR `ESS_UC*` converted
/// to SI): tables have rows by temperature and columns by current.
#[derive(Debug, Clone, Deserialize)]
pub struct UltracapData {
    pub name: String,
    pub temperature_c: Vec<f64>,
    pub current_a: Vec<f64>,
    pub capacitance_f: Vec<Vec<f64>>,
    pub resistance_ohm: Vec<Vec<f64>>,
    pub min_voltage_v: f64,
    pub max_voltage_v: f64,
    pub module_mass_kg: f64,
}

/// The contents of a NiMH data file (ADVISOR `ESS_NIMH*` converted to SI):
/// tables have rows by temperature and columns by SOC.
#[derive(Debug, Clone, Deserialize)]
pub struct NimhData {
    pub name: String,
    pub soc: Vec<f64>,
    pub temperature_c: Vec<f64>,
    pub capacity_ah: Vec<f64>,
    pub coulombic_eff: Vec<f64>,
    pub voc_v: Vec<Vec<f64>>,
    pub resistance_discharge_ohm: Vec<Vec<f64>>,
    pub resistance_charge_ohm: Vec<Vec<f64>>,
    pub min_voltage_v: f64,
    pub max_voltage_v: f64,
    pub module_mass_kg: f64,
    pub peak_power_w: Option<f64>,
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// The row of `rows` (one per temperature) linearly interpolated at
/// `temperature_c`, clamped to the ends; validated for shape and finiteness.
fn row_at(
    field: &str,
    temps: &[f64],
    rows: &[Vec<f64>],
    temperature_c: f64,
) -> Result<Vec<f64>, ParamError> {
    if rows.len() != temps.len() {
        return Err(ParamError::new(
            field,
            format!("has {} rows for {} temperatures", rows.len(), temps.len()),
        ));
    }
    let n = rows.first().map_or(0, Vec::len);
    if n == 0 {
        return Err(ParamError::new(field, "has no values"));
    }
    for (i, row) in rows.iter().enumerate() {
        if row.len() != n {
            return Err(ParamError::new(
                format!("{field}[{i}]"),
                format!("has {} values, the first row has {n}", row.len()),
            ));
        }
    }
    (0..n)
        .map(|j| {
            let col: Vec<f64> = rows.iter().map(|r| r[j]).collect();
            value_at(field, temps, &col, temperature_c)
        })
        .collect()
}

/// `values` (one per temperature) interpolated at `temperature_c`.
fn value_at(
    field: &str,
    temps: &[f64],
    values: &[f64],
    temperature_c: f64,
) -> Result<f64, ParamError> {
    crate::error::finite("temperature_c", temperature_c)?;
    match (temps.len(), values.len()) {
        (1, 1) => crate::error::finite(field, values[0]),
        (nt, nv) if nt == nv => {
            check_grid("temperature_c", temps)?;
            Ok(Table1d::new(field, temps.to_vec(), values.to_vec())?.eval(temperature_c))
        }
        (nt, nv) => Err(ParamError::new(
            field,
            format!("has {nv} values for {nt} temperatures"),
        )),
    }
}

/// The state-dependent circuit of a pack.
// One circuit per pack, never in a collection, so the variants' sizes cost
// nothing; boxing the NiMH tables would add an indirection to every step.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
enum Circuit {
    Ultracap {
        capacitance_f: f64,
        resistance_ohm: f64,
    },
    Nimh {
        /// Pack charge capacity, coulombs.
        charge_c: f64,
        soc: Vec<f64>,
        /// Pack open-circuit voltage at each SOC grid point.
        voc_v: Vec<f64>,
        /// Stored energy at each SOC grid point (the cumulative integral).
        energy_j: Vec<f64>,
        resistance_discharge: Table1d,
        resistance_charge: Table1d,
        coulombic_efficiency: f64,
    },
}

/// Open-circuit voltage, discharge and charge resistance, and the fraction
/// of charging current that is stored, at one state.
#[derive(Debug, Clone, Copy)]
struct Point {
    voc_v: f64,
    r_dis_ohm: f64,
    r_chg_ohm: f64,
    eta_chg: f64,
}

/// A validated pack of cells in series times parallel strings.
#[derive(Debug, Clone)]
pub struct Ress {
    kind: StorageKind,
    circuit: Circuit,
    series: u32,
    parallel: u32,
    mass_kg: f64,
    max_stored_j: f64,
    window_min_j: f64,
    window_max_j: f64,
    max_current_a: f64,
    min_terminal_v: f64,
    max_terminal_v: f64,
}

/// The outcome of one step. `terminal_power_w * dt + loss_w * dt` equals the
/// drop in stored energy; `limited` says that the request was clamped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RessStep {
    pub terminal_power_w: f64,
    pub loss_w: f64,
    pub stored_after_j: f64,
    pub current_a: f64,
    pub voltage_v: f64,
    pub limited: bool,
}

/// The storage at one stored energy for a step of one length: its operating
/// point and its power limits, found once ([`Ress::at`]).
#[derive(Debug, Clone, Copy)]
pub struct RessAt {
    stored_j: f64,
    dt_s: f64,
    usable: bool,
    pt: Point,
    /// Largest discharge and charge power at the terminals, both at or
    /// above zero ([`Ress::power_limits_w`]).
    pub discharge_limit_w: f64,
    pub charge_limit_w: f64,
}

fn check_counts(series: u32, parallel: u32) -> Result<(), ParamError> {
    if series == 0 {
        return Err(ParamError::new("series", "must be at least 1, got 0"));
    }
    if parallel == 0 {
        return Err(ParamError::new("parallel", "must be at least 1, got 0"));
    }
    Ok(())
}

impl Ress {
    /// An ultracapacitor pack: `C = C_cell p / s`, `R = R_cell s / p`,
    /// voltages times `s`, current limit times `p`.
    pub fn ultracapacitor(
        cell: UltracapCell,
        series: u32,
        parallel: u32,
    ) -> Result<Ress, ParamError> {
        cell.validate().map_err(|e| e.within("cell"))?;
        check_counts(series, parallel)?;
        let (s, p) = (f64::from(series), f64::from(parallel));
        let capacitance_f = cell.capacitance_f * p / s;
        let v_max = cell.max_voltage_v * s;
        let v_min = cell.min_voltage_v * s;
        let max_stored_j = 0.5 * capacitance_f * v_max * v_max;
        Ok(Ress {
            kind: StorageKind::Ultracapacitor,
            circuit: Circuit::Ultracap {
                capacitance_f,
                resistance_ohm: cell.resistance_ohm * s / p,
            },
            series,
            parallel,
            mass_kg: cell.mass_kg * s * p,
            max_stored_j,
            window_min_j: 0.5 * capacitance_f * v_min * v_min,
            window_max_j: max_stored_j,
            max_current_a: cell.max_current_a * p,
            min_terminal_v: v_min,
            max_terminal_v: v_max,
        })
    }

    /// A NiMH pack: open-circuit voltage and resistance times `s / p` for
    /// resistance and `s` for voltage, capacity times `p`. The stored energy
    /// at each SOC grid point is the exact integral of the piecewise linear
    /// `Voc` (trapezoids).
    pub fn nimh(cell: NimhCell, series: u32, parallel: u32) -> Result<Ress, ParamError> {
        cell.validate().map_err(|e| e.within("cell"))?;
        check_counts(series, parallel)?;
        let (s, p) = (f64::from(series), f64::from(parallel));
        let charge_c = cell.capacity_ah * 3600.0 * p;
        let voc_v: Vec<f64> = cell.voc_v.iter().map(|v| v * s).collect();
        let mut energy_j = Vec::with_capacity(voc_v.len());
        energy_j.push(0.0);
        for i in 1..voc_v.len() {
            let seg = charge_c * (cell.soc[i] - cell.soc[i - 1]) * 0.5 * (voc_v[i] + voc_v[i - 1]);
            energy_j.push(energy_j[i - 1] + seg);
        }
        let r_scale = s / p;
        let resistance_discharge = Table1d::new(
            "resistance_discharge_ohm",
            cell.soc.clone(),
            cell.resistance_discharge_ohm.clone(),
        )
        .map_err(|e| e.within("cell"))?
        .scaled(r_scale);
        let resistance_charge = Table1d::new(
            "resistance_charge_ohm",
            cell.soc.clone(),
            cell.resistance_charge_ohm.clone(),
        )
        .map_err(|e| e.within("cell"))?
        .scaled(r_scale);
        let max_stored_j = energy_j.last().copied().unwrap_or(0.0);
        let circuit = Circuit::Nimh {
            charge_c,
            soc: cell.soc.clone(),
            voc_v,
            energy_j,
            resistance_discharge,
            resistance_charge,
            coulombic_efficiency: cell.coulombic_efficiency,
        };
        let mut ress = Ress {
            kind: StorageKind::Nimh,
            circuit,
            series,
            parallel,
            mass_kg: cell.mass_kg * s * p,
            max_stored_j,
            window_min_j: 0.0,
            window_max_j: 0.0,
            max_current_a: cell.max_current_a * p,
            min_terminal_v: cell.min_voltage_v * s,
            max_terminal_v: cell.max_voltage_v * s,
        };
        ress.window_min_j = ress.stored_at_soc(cell.soc_min);
        ress.window_max_j = ress.stored_at_soc(cell.soc_max);
        Ok(ress)
    }

    pub fn kind(&self) -> StorageKind {
        self.kind
    }

    pub fn series(&self) -> u32 {
        self.series
    }

    pub fn parallel(&self) -> u32 {
        self.parallel
    }

    pub fn mass_kg(&self) -> f64 {
        self.mass_kg
    }

    /// Energy stored when full (ultracapacitor at rated voltage, NiMH at SOC
    /// 1), whatever the usable window.
    pub fn max_stored_energy_j(&self) -> f64 {
        self.max_stored_j
    }

    /// The usable window as SOE fractions.
    pub fn soe_limits(&self) -> (f64, f64) {
        (
            self.window_min_j / self.max_stored_j,
            self.window_max_j / self.max_stored_j,
        )
    }

    pub fn soe(&self, stored_j: f64) -> f64 {
        stored_j / self.max_stored_j
    }

    pub fn stored_at_soe(&self, soe: f64) -> f64 {
        soe * self.max_stored_j
    }

    /// Pack current limit, either direction.
    pub fn max_current_a(&self) -> f64 {
        self.max_current_a
    }

    /// Charge fraction at a stored energy: `V / V_max` for an
    /// ultracapacitor, the SOC for NiMH.
    pub fn state_of_charge(&self, stored_j: f64) -> f64 {
        let e = stored_j.clamp(0.0, self.max_stored_j);
        match &self.circuit {
            Circuit::Ultracap { .. } => (e / self.max_stored_j).sqrt(),
            Circuit::Nimh {
                charge_c,
                soc,
                voc_v,
                energy_j,
                ..
            } => soc_of_energy(*charge_c, soc, voc_v, energy_j, e),
        }
    }

    /// Stored energy at a charge fraction (inverse of
    /// [`Ress::state_of_charge`]), clamped to 0..1.
    pub fn stored_at_soc(&self, soc_frac: f64) -> f64 {
        let x = soc_frac.clamp(0.0, 1.0);
        match &self.circuit {
            Circuit::Ultracap { .. } => x * x * self.max_stored_j,
            Circuit::Nimh {
                charge_c,
                soc,
                voc_v,
                energy_j,
                ..
            } => {
                let i = segment(soc, x);
                let (v0, v1) = (voc_v[i], voc_v[i + 1]);
                let m = (v1 - v0) / (soc[i + 1] - soc[i]);
                let dx = x - soc[i];
                energy_j[i] + charge_c * (v0 * dx + 0.5 * m * dx * dx)
            }
        }
    }

    pub fn open_circuit_voltage_v(&self, stored_j: f64) -> f64 {
        self.point(stored_j).voc_v
    }

    #[inline]
    fn point(&self, stored_j: f64) -> Point {
        let e = stored_j.clamp(0.0, self.max_stored_j);
        match &self.circuit {
            Circuit::Ultracap {
                capacitance_f,
                resistance_ohm,
            } => Point {
                voc_v: (2.0 * e / capacitance_f).sqrt(),
                r_dis_ohm: *resistance_ohm,
                r_chg_ohm: *resistance_ohm,
                eta_chg: 1.0,
            },
            Circuit::Nimh {
                charge_c,
                soc,
                voc_v,
                energy_j,
                resistance_discharge,
                resistance_charge,
                coulombic_efficiency,
            } => {
                let x = soc_of_energy(*charge_c, soc, voc_v, energy_j, e);
                let i = segment(soc, x);
                let t = (x - soc[i]) / (soc[i + 1] - soc[i]);
                Point {
                    voc_v: voc_v[i] + t * (voc_v[i + 1] - voc_v[i]),
                    r_dis_ohm: resistance_discharge.eval(x),
                    r_chg_ohm: resistance_charge.eval(x),
                    eta_chg: *coulombic_efficiency,
                }
            }
        }
    }

    /// The largest discharge and charge power at the terminals (both at or
    /// above zero) for a step of `dt_s` from `stored_j`, respecting the
    /// current limit, the terminal voltage limits, the matched-load maximum
    /// `Voc²/4R`, and the SOE window (the step may end on its edge, not
    /// beyond). Each limit bounds the current, and terminal power is
    /// monotonic in current below the matched-load current, so the power at
    /// the tightest current bound is the exact limit.
    #[inline]
    pub fn power_limits_w(&self, stored_j: f64, dt_s: f64) -> (f64, f64) {
        let at = self.at(stored_j, dt_s);
        (at.discharge_limit_w, at.charge_limit_w)
    }

    /// The operating point and both power limits of a step of `dt_s` from
    /// `stored_j`, found once: a series hybrid's step needs them for its
    /// bus limits, its energy management and its storage step, and finding
    /// them there three times was a sixth of the storage model's time.
    /// [`Ress::step_at`] and [`Ress::loss_coefficients_at`] give, bit for
    /// bit, what [`Ress::step`] and [`Ress::loss_coefficients`] give.
    #[inline]
    pub fn at(&self, stored_j: f64, dt_s: f64) -> RessAt {
        let usable = stored_j.is_finite() && dt_s > 0.0 && dt_s.is_finite();
        let pt = self.point(stored_j);
        let (discharge_limit_w, charge_limit_w) = if usable {
            self.power_limits_at(stored_j, dt_s, &pt)
        } else {
            (0.0, 0.0)
        };
        RessAt {
            stored_j,
            dt_s,
            usable,
            pt,
            discharge_limit_w,
            charge_limit_w,
        }
    }

    #[inline]
    fn power_limits_at(&self, stored_j: f64, dt_s: f64, pt: &Point) -> (f64, f64) {
        (
            self.discharge_limit_w(stored_j, dt_s, pt),
            self.charge_limit_w(stored_j, dt_s, pt),
        )
    }

    /// Largest discharge power: the tightest of the current bounds, then
    /// `P = Voc I - R I²`.
    #[inline]
    fn discharge_limit_w(&self, stored_j: f64, dt_s: f64, pt: &Point) -> f64 {
        let voc = pt.voc_v;
        if voc <= 0.0 {
            return 0.0;
        }
        let i = self
            .max_current_a
            .min(voc / (2.0 * pt.r_dis_ohm))
            .min((voc - self.min_terminal_v) / pt.r_dis_ohm)
            // The stored energy falls at Voc·I: it may reach the window floor.
            .min((stored_j - self.window_min_j) / (voc * dt_s))
            .max(0.0);
        voc * i - pt.r_dis_ohm * i * i
    }

    /// Largest charge power: the tightest of the current bounds, then
    /// `|P| = Voc |I| + R I²`.
    #[inline]
    fn charge_limit_w(&self, stored_j: f64, dt_s: f64, pt: &Point) -> f64 {
        let voc = pt.voc_v;
        let mut j = self
            .max_current_a
            .min((self.max_terminal_v - voc) / pt.r_chg_ohm);
        // The stored energy rises at η·Voc·|I|: it may reach the window top.
        if voc > 0.0 {
            j = j.min((self.window_max_j - stored_j) / (pt.eta_chg * voc * dt_s));
        }
        let j = j.max(0.0);
        voc * j + pt.r_chg_ohm * j * j
    }

    /// The quadratic coefficients of the storage's loss in its terminal
    /// power, for discharge and for charge (each at least 0): what
    /// `(P_internal − P)/P²` is for a step at half the limit on that side.
    /// The ECMS asks for them every step; this is, bit for bit, the two
    /// [`Ress::step`] calls at those powers it would make, with the
    /// operating point and the limits found once instead of three times.
    pub fn loss_coefficients(&self, stored_j: f64, dt_s: f64) -> (f64, f64) {
        self.loss_coefficients_at(&self.at(stored_j, dt_s))
    }

    /// [`Ress::loss_coefficients`] at an operating point already found.
    pub fn loss_coefficients_at(&self, at: &RessAt) -> (f64, f64) {
        if !at.usable {
            return (0.0, 0.0);
        }
        let (stored_j, dt_s, pt) = (at.stored_j, at.dt_s, &at.pt);
        let (dis_max, chg_max) = (at.discharge_limit_w, at.charge_limit_w);
        let probe = |requested: f64, limit: f64| -> f64 {
            // As `step` clamps it; half a positive limit is inside it.
            let p = if requested > 0.0 {
                requested.min(limit)
            } else {
                requested.max(-limit)
            };
            if p == 0.0 {
                return 0.0;
            }
            let voc = pt.voc_v;
            let r = if p >= 0.0 { pt.r_dis_ohm } else { pt.r_chg_ohm };
            let current_a = 2.0 * p / (voc + (voc * voc - 4.0 * r * p).max(0.0).sqrt());
            let mut loss_w = r * current_a * current_a;
            if current_a < 0.0 {
                loss_w += (1.0 - pt.eta_chg) * voc * -current_a;
            }
            let stored_after_j = stored_j - (p + loss_w) * dt_s;
            let internal = (stored_j - stored_after_j) / dt_s;
            ((internal - p) / (p * p)).max(0.0)
        };
        (
            probe(0.5 * dis_max, dis_max),
            probe(-0.5 * chg_max, chg_max),
        )
    }

    /// One step of `dt_s` at a requested terminal power (positive =
    /// discharge), clamped to [`Ress::power_limits_w`]. A non-finite request
    /// is treated as zero and reported as limited; a step with `dt_s` not
    /// above zero changes nothing.
    #[inline]
    pub fn step(&self, stored_j: f64, terminal_power_w: f64, dt_s: f64) -> RessStep {
        let usable = stored_j.is_finite() && dt_s > 0.0 && dt_s.is_finite();
        let pt = self.point(stored_j);
        let requested = if terminal_power_w.is_finite() {
            terminal_power_w
        } else {
            0.0
        };
        // Only the limit on the requested side is needed.
        let p = if !usable {
            0.0
        } else if requested > 0.0 {
            requested.min(self.discharge_limit_w(stored_j, dt_s, &pt))
        } else if requested < 0.0 {
            requested.max(-self.charge_limit_w(stored_j, dt_s, &pt))
        } else {
            0.0
        };
        self.finish_step(stored_j, dt_s, usable, &pt, terminal_power_w, p)
    }

    /// [`Ress::step`] at an operating point already found (`at` must be of
    /// the same stored energy and step length).
    #[inline]
    pub fn step_at(&self, at: &RessAt, terminal_power_w: f64) -> RessStep {
        let requested = if terminal_power_w.is_finite() {
            terminal_power_w
        } else {
            0.0
        };
        let p = if !at.usable {
            0.0
        } else if requested > 0.0 {
            requested.min(at.discharge_limit_w)
        } else if requested < 0.0 {
            requested.max(-at.charge_limit_w)
        } else {
            0.0
        };
        self.finish_step(at.stored_j, at.dt_s, at.usable, &at.pt, terminal_power_w, p)
    }

    /// The current, loss and stored energy of a step at terminal power `p`,
    /// already within the limits.
    #[inline]
    fn finish_step(
        &self,
        stored_j: f64,
        dt_s: f64,
        usable: bool,
        pt: &Point,
        terminal_power_w: f64,
        p: f64,
    ) -> RessStep {
        let limited = p != terminal_power_w;
        let voc = pt.voc_v;
        let r = if p >= 0.0 { pt.r_dis_ohm } else { pt.r_chg_ohm };
        // Smaller root of R I² - Voc I + P = 0, in the form that stays
        // accurate for small P and for charging from an empty capacitor.
        let current_a = if p == 0.0 {
            0.0
        } else {
            2.0 * p / (voc + (voc * voc - 4.0 * r * p).max(0.0).sqrt())
        };
        let mut loss_w = r * current_a * current_a;
        if current_a < 0.0 {
            loss_w += (1.0 - pt.eta_chg) * voc * -current_a;
        }
        let stored_after_j = if usable {
            stored_j - (p + loss_w) * dt_s
        } else {
            stored_j
        };
        RessStep {
            terminal_power_w: p,
            loss_w,
            stored_after_j,
            current_a,
            voltage_v: voc - r * current_a,
            limited,
        }
    }
}

/// Index of the SOC grid segment holding `x` (clamped).
#[inline]
fn segment(grid: &[f64], x: f64) -> usize {
    let n = grid.len();
    grid.partition_point(|g| *g <= x)
        .saturating_sub(1)
        .min(n - 2)
}

/// SOC at a stored energy: locate the segment by the cumulative energies,
/// then solve `E - E_i = Q (v_i dx + ½ m dx²)` for `dx`.
#[inline]
fn soc_of_energy(charge_c: f64, soc: &[f64], voc_v: &[f64], energy_j: &[f64], e: f64) -> f64 {
    let i = segment(energy_j, e);
    let v0 = voc_v[i];
    let m = (voc_v[i + 1] - v0) / (soc[i + 1] - soc[i]);
    let d = (e - energy_j[i]) / charge_c;
    let dx = 2.0 * d / (v0 + (v0 * v0 + 2.0 * m * d).max(0.0).sqrt());
    (soc[i] + dx).clamp(soc[i], soc[i + 1])
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The paper's pack: 250 cells in series, 3 strings, 7e-4 ohm cells.
    /// C = 3000·3/250 = 36 F, R = 250·7e-4/3 = 0.058333 ohm, V_max = 675 V,
    /// V_min = 337.5 V, E_max = ½·36·675² = 8 201 250 J.
    fn uc_pack() -> Ress {
        Ress::ultracapacitor(UltracapCell::default(), 250, 3).unwrap()
    }

    fn nimh_pack() -> Ress {
        Ress::nimh(NimhCell::default(), 300, 2).unwrap()
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(1e-300)
    }

    /// `loss_coefficients` is the two probing steps the ECMS made before,
    /// bit for bit, across each pack's window and past its ends.
    #[test]
    fn loss_coefficients_are_the_probing_steps() {
        for r in [uc_pack(), nimh_pack()] {
            let e_max = r.max_stored_energy_j();
            for k in 0..=40 {
                let stored = e_max * (k as f64 / 36.0 - 0.05);
                for dt in [0.5, 1.0] {
                    let (dis, chg) = r.power_limits_w(stored, dt);
                    let probe = |p: f64| -> f64 {
                        if p == 0.0 {
                            return 0.0;
                        }
                        let s = r.step(stored, p, dt);
                        let internal = (stored - s.stored_after_j) / dt;
                        ((internal - s.terminal_power_w)
                            / (s.terminal_power_w * s.terminal_power_w))
                            .max(0.0)
                    };
                    let (kd, kc) = r.loss_coefficients(stored, dt);
                    assert_eq!(kd.to_bits(), probe(0.5 * dis).to_bits(), "{stored} J");
                    assert_eq!(kc.to_bits(), probe(-0.5 * chg).to_bits(), "{stored} J");
                }
            }
            assert_eq!(r.loss_coefficients(f64::NAN, 1.0), (0.0, 0.0));
        }
    }

    /// A step from an operating point found once is, bit for bit, the step
    /// that finds it itself, on both sides, at and beyond the limits, with
    /// a step length of zero and with a stored energy that is not a number.
    #[test]
    fn a_step_at_a_found_point_is_the_step() {
        let bits = |s: RessStep| {
            [
                s.terminal_power_w.to_bits(),
                s.loss_w.to_bits(),
                s.stored_after_j.to_bits(),
                s.current_a.to_bits(),
                s.voltage_v.to_bits(),
                u64::from(s.limited),
            ]
        };
        for r in [uc_pack(), nimh_pack()] {
            let e_max = r.max_stored_energy_j();
            let mut stored_cases: Vec<f64> =
                (0..=40).map(|k| e_max * (k as f64 / 36.0 - 0.05)).collect();
            stored_cases.extend([f64::NAN, f64::INFINITY]);
            for stored in stored_cases {
                for dt in [0.0, 0.5, 1.0] {
                    let at = r.at(stored, dt);
                    let (dis, chg) = r.power_limits_w(stored, dt);
                    assert_eq!(at.discharge_limit_w.to_bits(), dis.to_bits());
                    assert_eq!(at.charge_limit_w.to_bits(), chg.to_bits());
                    for p in [
                        0.0,
                        0.5 * dis,
                        dis,
                        2.0 * dis + 1.0,
                        -0.5 * chg,
                        -chg,
                        -2.0 * chg - 1.0,
                        f64::NAN,
                    ] {
                        assert_eq!(
                            bits(r.step_at(&at, p)),
                            bits(r.step(stored, p, dt)),
                            "{stored} J, {p} W, {dt} s"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn ultracap_pack_matches_the_closed_form() {
        let r = uc_pack();
        assert_eq!(r.kind(), StorageKind::Ultracapacitor);
        assert!(rel(r.max_stored_energy_j(), 8_201_250.0) < 1e-12);
        let (lo, hi) = r.soe_limits();
        assert!((lo - 0.25).abs() < 1e-12 && (hi - 1.0).abs() < 1e-12);
        // 750 cells of 0.51 kg.
        assert!(rel(r.mass_kg(), 382.5) < 1e-12);
        // ½·36·500² = 4.5 MJ holds 500 V.
        let e = 4.5e6;
        assert!(rel(r.open_circuit_voltage_v(e), 500.0) < 1e-12);
        // 100 kW at 500 V: R I² - 500 I + 1e5 = 0 gives I = 204.898 A,
        // loss R I² = 2449.02 W, terminal voltage 488.048 V.
        let s = r.step(e, 1e5, 1.0);
        assert!(!s.limited);
        assert!((s.current_a - 204.898_040_8).abs() < 1e-6);
        assert!((s.loss_w - 2_449.020_416).abs() < 1e-5);
        assert!((s.voltage_v - 488.047_614_3).abs() < 1e-6);
        assert!(rel(s.voltage_v * s.current_a, 1e5) < 1e-12);
        assert!(rel(e - s.stored_after_j, 1e5 + 2_449.020_416) < 1e-9);
    }

    #[test]
    fn ultracap_limits_follow_current_voltage_and_matched_load() {
        let r = uc_pack();
        // At 500 V the 1200 A pack limit binds: 500·1200 - R·1200² = 516 kW
        // discharge, 500·1200 + R·1200² = 684 kW charge.
        let (d, c) = r.power_limits_w(4.5e6, 1.0);
        assert!(rel(d, 516_000.0) < 1e-12, "{d}");
        assert!(rel(c, 684_000.0) < 1e-12, "{c}");
        // At 340 V, just above the 337.5 V floor, the terminal-voltage floor
        // binds: I = 2.5/R = 42.857 A, P = 340 I - R I² = 14 464.29 W, and
        // the terminal voltage ends exactly on the floor.
        let e = 0.5 * 36.0 * 340.0 * 340.0;
        let s = r.step(e, 1e6, 1.0);
        assert!(s.limited);
        assert!(rel(s.terminal_power_w, 14_464.285_714) < 1e-9);
        assert!((s.voltage_v - 337.5).abs() < 1e-9);
        // With a high current limit and a low floor, the matched-load maximum
        // Voc²/4R = 500²/(4·0.058333) = 1 071 428.6 W binds.
        let cell = UltracapCell {
            max_current_a: 1e6,
            min_voltage_v: 0.5,
            ..UltracapCell::default()
        };
        let r = Ress::ultracapacitor(cell, 250, 3).unwrap();
        let (d, _) = r.power_limits_w(4.5e6, 1e-3);
        assert!(rel(d, 1_071_428.571_428_6) < 1e-12);
        let s = r.step(4.5e6, 2e6, 1e-3);
        assert!(
            (s.voltage_v - 250.0).abs() < 1e-6,
            "half of Voc at matched load"
        );
    }

    #[test]
    fn a_step_at_the_energy_limit_lands_on_the_window_edge() {
        let r = uc_pack();
        let (lo, hi) = r.soe_limits();
        // Long steps make the window, not current, the binding limit.
        let e = r.stored_at_soe(0.3);
        let s = r.step(e, 1e7, 100.0);
        assert!(s.limited);
        assert!((r.soe(s.stored_after_j) - lo).abs() < 1e-12);
        let e = r.stored_at_soe(0.95);
        let s = r.step(e, -1e7, 100.0);
        assert!((r.soe(s.stored_after_j) - hi).abs() < 1e-12);
        // Outside the window there is nothing more to give that way.
        assert_eq!(r.power_limits_w(r.stored_at_soe(0.2), 1.0).0, 0.0);
        assert_eq!(r.power_limits_w(r.stored_at_soe(0.2), 0.0), (0.0, 0.0));
    }

    #[test]
    fn nimh_energy_integral_and_soc_inversion_are_exact() {
        let r = Ress::nimh(NimhCell::default(), 1, 1).unwrap();
        assert_eq!(r.kind(), StorageKind::Nimh);
        // Trapezoids of the default curve: ∫₀¹ Voc ds = 1.3405 V, times
        // 6.5 A·h = 23 400 C gives 31 367.7 J per cell.
        assert!(rel(r.max_stored_energy_j(), 31_367.7) < 1e-12);
        // To SOC 0.55: 0.6645 + 1.34·0.05 + ½·0.1·0.05² = 0.722625 V,
        // times 23 400 C = 16 909.425 J.
        let e = r.stored_at_soc(0.55);
        assert!(rel(e, 16_909.425) < 1e-12);
        assert!((r.state_of_charge(e) - 0.55).abs() < 1e-12);
        assert!(rel(r.open_circuit_voltage_v(e), 1.345) < 1e-12);
        for k in 0..=200 {
            let x = k as f64 / 200.0;
            assert!(
                (r.state_of_charge(r.stored_at_soc(x)) - x).abs() < 1e-12,
                "{x}"
            );
        }
        // The 0.3..0.8 SOC window in energy: 0.388/1.3405 and 1.062/1.3405.
        let (lo, hi) = r.soe_limits();
        assert!(rel(lo, 0.388 / 1.3405) < 1e-12);
        assert!(rel(hi, 1.062 / 1.3405) < 1e-12);
        // 300 × 2 scales energy by 600 and mass to 600 · 0.174 kg.
        let p = nimh_pack();
        assert!(rel(p.max_stored_energy_j(), 600.0 * 31_367.7) < 1e-12);
        assert!(rel(p.mass_kg(), 104.4) < 1e-12);
    }

    #[test]
    fn nimh_charge_stores_only_the_coulombic_fraction() {
        let r = Ress::nimh(NimhCell::default(), 300, 1).unwrap();
        let e = r.stored_at_soc(0.5);
        // Voc = 300·1.34 = 402 V, R_chg = 0.6 ohm. Charging 10 kW:
        // I = -2e4/(402 + sqrt(402² + 4·0.6·1e4)) = -24.0154 A.
        let s = r.step(e, -1e4, 1.0);
        assert!(!s.limited);
        let i = -2e4 / (402.0 + (402.0_f64 * 402.0 + 4.0 * 0.6 * 1e4).sqrt());
        assert!((s.current_a - i).abs() < 1e-9);
        // Stored gain η·Voc·|I|; loss R I² + (1-η)·Voc·|I|.
        let gain = 0.97 * 402.0 * -i;
        assert!(rel(s.stored_after_j - e, gain) < 1e-9);
        assert!(rel(s.loss_w, 0.6 * i * i + 0.03 * 402.0 * -i) < 1e-9);
        // Discharging uses no coulombic loss: loss = R_dis I².
        let d = r.step(e, 1e4, 1.0);
        assert!(rel(d.loss_w, 0.6 * d.current_a * d.current_a) < 1e-12);
    }

    #[test]
    fn nimh_voltage_limits_bind() {
        // At SOC 0.8 the per-cell Voc is 1.37 V and R_chg 2.3 milliohm; the
        // 1.55 V ceiling allows (1.55 - 1.37)/0.0023 = 78.26 A < 100 A.
        let r = Ress::nimh(
            NimhCell {
                soc_max: 1.0,
                ..NimhCell::default()
            },
            1,
            1,
        )
        .unwrap();
        let e = r.stored_at_soc(0.8);
        let s = r.step(e, -1e4, 1e-3);
        assert!(s.limited);
        assert!((s.voltage_v - 1.55).abs() < 1e-9);
        assert!((s.current_a + 0.18 / 0.0023).abs() < 1e-6);
    }

    fn check_sequence(r: &Ress, start_soe: f64, steps: &[(f64, f64)]) -> Result<(), TestCaseError> {
        let (lo, hi) = r.soe_limits();
        let mut e = r.stored_at_soe(start_soe);
        for &(p, dt) in steps {
            let (pd, pc) = r.power_limits_w(e, dt);
            let s = r.step(e, p, dt);
            prop_assert!(s.loss_w >= 0.0);
            prop_assert!(s.terminal_power_w <= pd && s.terminal_power_w >= -pc);
            prop_assert_eq!(s.limited, s.terminal_power_w != p);
            let lhs = s.terminal_power_w * dt + s.loss_w * dt;
            prop_assert!((lhs - (e - s.stored_after_j)).abs() <= 1e-12 * r.max_stored_energy_j());
            prop_assert!(
                r.soe(s.stored_after_j) >= lo - 1e-12 && r.soe(s.stored_after_j) <= hi + 1e-12
            );
            prop_assert!(s.current_a.abs() <= r.max_current_a() * (1.0 + 1e-12));
            e = s.stored_after_j;
        }
        Ok(())
    }

    proptest! {
        #[test]
        fn ultracap_energy_identity_and_window_hold(
            start in 0.25f64..1.0,
            steps in proptest::collection::vec((-1.5e6f64..1.5e6, 0.01f64..20.0), 1..200),
        ) {
            check_sequence(&uc_pack(), start, &steps)?;
        }

        #[test]
        fn nimh_energy_identity_and_window_hold(
            start in 0.29f64..0.79,
            steps in proptest::collection::vec((-3e5f64..3e5, 0.01f64..20.0), 1..200),
        ) {
            check_sequence(&nimh_pack(), start, &steps)?;
        }
    }

    #[test]
    fn bad_parameters_are_refused_naming_the_field() {
        let bad = UltracapCell {
            capacitance_f: -1.0,
            ..UltracapCell::default()
        };
        assert_eq!(
            Ress::ultracapacitor(bad, 1, 1).unwrap_err().field,
            "cell.capacitance_f"
        );
        let bad = UltracapCell {
            min_voltage_v: 3.0,
            ..UltracapCell::default()
        };
        assert_eq!(
            Ress::ultracapacitor(bad, 1, 1).unwrap_err().field,
            "cell.min_voltage_v"
        );
        assert_eq!(
            Ress::ultracapacitor(UltracapCell::default(), 0, 1)
                .unwrap_err()
                .field,
            "series"
        );
        assert_eq!(
            Ress::nimh(NimhCell::default(), 1, 0).unwrap_err().field,
            "parallel"
        );
        let mut bad = NimhCell::default();
        bad.resistance_charge_ohm[3] = -1e-3;
        assert_eq!(
            Ress::nimh(bad, 1, 1).unwrap_err().field,
            "cell.resistance_charge_ohm[3]"
        );
        let mut bad = NimhCell::default();
        bad.voc_v.pop();
        assert_eq!(Ress::nimh(bad, 1, 1).unwrap_err().field, "cell.voc_v");
        let bad = NimhCell {
            coulombic_efficiency: 1.2,
            ..NimhCell::default()
        };
        assert_eq!(
            Ress::nimh(bad, 1, 1).unwrap_err().field,
            "cell.coulombic_efficiency"
        );
    }

    fn component_file(name: &str) -> String {
        let path = format!("{}/../data/components/{name}", env!("CARGO_MANIFEST_DIR"));
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
    }

    #[test]
    fn maxwell_ultracap_file_builds_a_pack() {
        let data: UltracapData = toml::from_str(&component_file("ess_uc2_maxwell.toml")).unwrap();
        let cell = UltracapCell::from_data(&data, 25.0).unwrap();
        // Mean of the 25 C capacitance row: 2895.88 F; 2.5 V, window from
        // 1.25 V (the file's min is 0); 225 A largest tested current.
        assert!(rel(cell.capacitance_f, 2895.88) < 1e-12);
        assert_eq!(cell.max_voltage_v, 2.5);
        assert_eq!(cell.min_voltage_v, 1.25);
        assert_eq!(cell.max_current_a, 225.0);
        assert!(cell.resistance_ohm > 8.8e-4 && cell.resistance_ohm < 9.6e-4);
        let r = Ress::ultracapacitor(cell, 250, 3).unwrap();
        // ½ · (2895.88·3/250) · 625² J, 750 · 0.71 kg.
        assert!(
            rel(
                r.max_stored_energy_j(),
                0.5 * 2895.88 * 3.0 / 250.0 * 625.0 * 625.0
            ) < 1e-12
        );
        assert!(rel(r.mass_kg(), 532.5) < 1e-12);
    }

    #[test]
    fn ovonic_nimh_file_builds_a_pack() {
        let data: NimhData = toml::from_str(&component_file("ess_nimh45_ovonic.toml")).unwrap();
        let cell = NimhCell::from_data(&data, 25.0).unwrap();
        // Current delivering 3.3 kW at SOC 0.5 (13.4 V, 9.7 milliohm):
        // 6600/(13.4 + sqrt(13.4² - 4·0.0097·3300)) = 320.735 A.
        assert!((cell.max_current_a - 320.734_877).abs() < 1e-5);
        let r = Ress::nimh(cell, 25, 1).unwrap();
        // Trapezoids of the module curve: 13.405 V · 45 A·h · 3600 = 2 171 610 J
        // a module (603.2 Wh, the file's derived 603.0 Wh used a plain mean).
        assert!(rel(r.max_stored_energy_j(), 25.0 * 2_171_610.0) < 1e-12);
        assert!(rel(r.open_circuit_voltage_v(r.stored_at_soc(0.5)), 335.0) < 1e-12);
        assert!(rel(r.mass_kg(), 210.0) < 1e-12);
    }
}
