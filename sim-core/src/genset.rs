//! The genset's transients: what starting, stopping and changing speed cost
//! the series hybrid, and the minimum on and off times its energy management
//! must respect.
//!
//! The genset line ([`crate::series::GensetLine`]) gives steady operating
//! points. Between them the shaft of the engine and generator has to be
//! brought to the new speed, and its kinetic energy `½·J·ω²` changes. What
//! the generator does to the shaft goes through the bus: a start cranks the
//! engine from rest and spins it to idle speed with energy from the bus
//! (the generator is the starter) and burns fuel to fire it; a slow-down
//! returns the kinetic energy to the bus through the generator; a stop lets
//! the engine coast down on its own friction, so the shaft's kinetic energy
//! is lost. A speed-up above idle is the engine's work, on its spare torque
//! up to full load ([`crate::series::Series::genset_step`]). All of these
//! are entries of the energy ledger: the kinetic energy of the shaft is a
//! store like the RESS, the cranking energy, the fuel to fire and the
//! coast-down are losses. This module prices what the bus sees.
//!
//! Every default below is an assumption of ours, named by its constant so
//! that a list of assumptions can cite it, with its reasoning.

use crate::error::{ParamError, non_negative, positive};

/// Default fuel burnt to fire the engine at a start, kg: 2 g. Assumption:
/// the "modest start cost" of issue #12; about 10 s of a 7 L diesel's idle
/// fuel (0.2 g/s), the order Argonne's stop-restart study (Gaines, Rask and
/// Keller, SAE 2013-01-0641) found a restart to cost.
pub const DEFAULT_START_FUEL_KG: f64 = 0.002;

/// Default energy taken from the bus to crank the engine at a start beyond
/// the shaft's kinetic energy (compression and friction work while it is
/// spun up), J: 10 kJ. Assumption: a 24 V starter on a 7 L diesel draws
/// about 300 A for 1.5 s.
pub const DEFAULT_CRANKING_ENERGY_J: f64 = 10_000.0;

/// Default time a start or a change of the genset's speed takes, s: 1 s,
/// the step of the public cycles, within which all of them always
/// completed (issue #26). A start (cranking, spin-up and fuel to fire), a
/// speed-up (the engine's spare torque into the shaft) and a slow-down (the
/// shaft's kinetic energy back to the bus) are paid at the rates of a step
/// this long; a shorter step carries its share of them and the genset
/// carries the rest over as many steps as it takes, the controller not
/// asked meanwhile ([`crate::series::SeriesState::spin_up_left_s`]), so that
/// neither their cost nor which levels a step can reach depends on the
/// sampling rate. A longer step completes them within itself. Assumption:
/// a diesel genset reaches its speed within about a second of cranking.
pub const DEFAULT_SPIN_UP_TIME_S: f64 = 1.0;

/// Default minimum time the genset runs once started, s: 0 (no minimum).
/// Assumption: the start cost is what keeps the genset from cycling; a
/// minimum protects the aftertreatment's temperature and can be set here.
pub const DEFAULT_MIN_ON_TIME_S: f64 = 0.0;

/// Default minimum time the genset rests once stopped, s: 0 (no minimum).
/// Assumption, as for [`DEFAULT_MIN_ON_TIME_S`].
pub const DEFAULT_MIN_OFF_TIME_S: f64 = 0.0;

/// The vehicle file's `[genset]` table: every field optional, defaulting to
/// the constants above. The shaft inertia is the engine's plus the
/// generator's unless `inertia_kgm2` names it.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GensetDynamicsParams {
    pub start_fuel_kg: f64,
    pub cranking_energy_j: f64,
    /// How long a start or a speed change takes
    /// ([`DEFAULT_SPIN_UP_TIME_S`]).
    pub spin_up_time_s: f64,
    pub min_on_time_s: f64,
    pub min_off_time_s: f64,
    /// Rotating inertia of engine and generator together, kg·m²; if absent,
    /// the sum of the two components' own inertias.
    pub inertia_kgm2: Option<f64>,
}

impl Default for GensetDynamicsParams {
    fn default() -> Self {
        Self {
            start_fuel_kg: DEFAULT_START_FUEL_KG,
            cranking_energy_j: DEFAULT_CRANKING_ENERGY_J,
            spin_up_time_s: DEFAULT_SPIN_UP_TIME_S,
            min_on_time_s: DEFAULT_MIN_ON_TIME_S,
            min_off_time_s: DEFAULT_MIN_OFF_TIME_S,
            inertia_kgm2: None,
        }
    }
}

impl GensetDynamicsParams {
    /// Checks every field; the error names it under `genset`.
    pub fn validate(&self) -> Result<(), ParamError> {
        non_negative("genset.start_fuel_kg", self.start_fuel_kg)?;
        non_negative("genset.cranking_energy_j", self.cranking_energy_j)?;
        positive("genset.spin_up_time_s", self.spin_up_time_s)?;
        if self.spin_up_time_s > 60.0 {
            return Err(ParamError::new(
                "genset.spin_up_time_s",
                "must be at most 60 s",
            ));
        }
        non_negative("genset.min_on_time_s", self.min_on_time_s)?;
        non_negative("genset.min_off_time_s", self.min_off_time_s)?;
        // Bounds keep a typo (hours for seconds) from silently freezing the
        // genset for a whole cycle, and the start cost within what a start
        // can physically be.
        if self.min_on_time_s > 3600.0 {
            return Err(ParamError::new(
                "genset.min_on_time_s",
                "must be at most 3600 s",
            ));
        }
        if self.min_off_time_s > 3600.0 {
            return Err(ParamError::new(
                "genset.min_off_time_s",
                "must be at most 3600 s",
            ));
        }
        if self.start_fuel_kg > 1.0 {
            return Err(ParamError::new(
                "genset.start_fuel_kg",
                "must be at most 1 kg",
            ));
        }
        if self.cranking_energy_j > 1e8 {
            return Err(ParamError::new(
                "genset.cranking_energy_j",
                "must be at most 1e8 J",
            ));
        }
        if let Some(j) = self.inertia_kgm2 {
            positive("genset.inertia_kgm2", j)?;
        }
        Ok(())
    }
}

/// What one step's on/off and speed change costs, as powers over the step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Transition {
    /// Rate of increase of the shaft's kinetic energy (negative as it slows
    /// or stops): a store in the ledger.
    pub kinetic_increase_w: f64,
    /// Power the bus gives the shaft and the starter beyond the steady
    /// point's output: the kinetic increase while running, plus cranking at
    /// a start (negative when the shaft returns energy as it slows).
    pub bus_draw_w: f64,
    /// Start fuel spread over the step.
    pub start_fuel_rate_kgps: f64,
    /// Cranking work, fuel to fire and the coast-down after a stop: losses.
    pub loss_w: f64,
    pub started: bool,
}

/// The genset's transients for one validated design.
#[derive(Debug, Clone, PartialEq)]
pub struct GensetDynamics {
    pub params: GensetDynamicsParams,
    pub inertia_kgm2: f64,
    pub fuel_lhv_jpkg: f64,
}

impl GensetDynamics {
    /// Kinetic energy of the shaft at a speed.
    #[inline]
    pub fn kinetic_j(&self, speed_radps: f64) -> f64 {
        0.5 * self.inertia_kgm2 * speed_radps * speed_radps
    }

    /// The cost of going from `from_radps` (`None`: at rest) to `to_radps`
    /// (`None`: stopped) over a step of `dt_s`, with the bus as the source:
    /// the part of a decision the generator carries out.
    #[inline]
    pub fn transition(
        &self,
        from_radps: Option<f64>,
        to_radps: Option<f64>,
        dt_s: f64,
    ) -> Transition {
        let ke = |w: Option<f64>| w.map_or(0.0, |w| self.kinetic_j(w));
        let kinetic_increase_w = (ke(to_radps) - ke(from_radps)) / dt_s;
        match (from_radps, to_radps) {
            (None, None) => Transition::default(),
            (Some(_), Some(_)) => Transition {
                kinetic_increase_w,
                bus_draw_w: kinetic_increase_w,
                ..Transition::default()
            },
            (None, Some(_)) => {
                let crank_w = self.params.cranking_energy_j / dt_s;
                let fuel_rate = self.params.start_fuel_kg / dt_s;
                Transition {
                    kinetic_increase_w,
                    bus_draw_w: kinetic_increase_w + crank_w,
                    start_fuel_rate_kgps: fuel_rate,
                    loss_w: crank_w + fuel_rate * self.fuel_lhv_jpkg,
                    started: true,
                }
            }
            // The engine coasts down on its own friction.
            (Some(_), None) => Transition {
                kinetic_increase_w,
                bus_draw_w: 0.0,
                loss_w: -kinetic_increase_w,
                ..Transition::default()
            },
        }
    }

    /// Fuel a start costs, with the bus energy it takes priced at
    /// `fuel_per_bus_joule_kg`: the controllers' start penalty.
    pub fn start_cost_kg(&self, speed_radps: f64, fuel_per_bus_joule_kg: f64) -> f64 {
        self.params.start_fuel_kg
            + (self.params.cranking_energy_j + self.kinetic_j(speed_radps)) * fuel_per_bus_joule_kg
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dynamics() -> GensetDynamics {
        GensetDynamics {
            params: GensetDynamicsParams::default(),
            inertia_kgm2: 3.0,
            fuel_lhv_jpkg: 43e6,
        }
    }

    #[test]
    fn a_start_then_a_stop_accounts_for_every_joule() {
        let d = dynamics();
        let w = 200.0;
        let start = d.transition(None, Some(w), 1.0);
        // Spin-up to 200 rad/s: ½·3·200² = 60 kJ, plus 10 kJ cranking.
        assert!((start.kinetic_increase_w - 60_000.0).abs() < 1e-9);
        assert!((start.bus_draw_w - 70_000.0).abs() < 1e-9);
        assert!((start.loss_w - (10_000.0 + 0.002 * 43e6)).abs() < 1e-6);
        assert!(start.started);
        let stop = d.transition(Some(w), None, 1.0);
        assert!((stop.kinetic_increase_w + 60_000.0).abs() < 1e-9);
        assert_eq!(stop.bus_draw_w, 0.0);
        assert!((stop.loss_w - 60_000.0).abs() < 1e-9);
        // Sources (fuel to fire, bus) equal sinks (shaft store, losses) in
        // each step.
        for t in [start, stop] {
            let sources = t.start_fuel_rate_kgps * d.fuel_lhv_jpkg + t.bus_draw_w;
            let sinks = t.kinetic_increase_w + t.loss_w;
            assert!((sources - sinks).abs() < 1e-6, "{t:?}");
        }
    }

    #[test]
    fn a_speed_change_moves_kinetic_energy_through_the_bus() {
        let d = dynamics();
        let down = d.transition(Some(200.0), Some(100.0), 2.0);
        // ½·3·(100² - 200²) / 2 s = -22.5 kW, returned to the bus.
        assert!((down.bus_draw_w + 22_500.0).abs() < 1e-9);
        assert_eq!(down.loss_w, 0.0);
        assert!(!down.started);
    }

    #[test]
    fn bad_values_name_their_field() {
        let mut p = GensetDynamicsParams {
            start_fuel_kg: -1.0,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().field, "genset.start_fuel_kg");
        p.start_fuel_kg = 0.002;
        p.min_on_time_s = f64::NAN;
        assert_eq!(p.validate().unwrap_err().field, "genset.min_on_time_s");
        p.min_on_time_s = 5.0;
        for bad in [0.0, -1.0, f64::NAN, 61.0] {
            p.spin_up_time_s = bad;
            assert_eq!(p.validate().unwrap_err().field, "genset.spin_up_time_s");
        }
        p.spin_up_time_s = 0.5;
        assert!(p.validate().is_ok());
        p.inertia_kgm2 = Some(0.0);
        assert_eq!(p.validate().unwrap_err().field, "genset.inertia_kgm2");
    }
}
