//! The series-hybrid powertrain: an engine-generator set and a rechargeable
//! energy storage system (RESS) feed an electric bus; one traction motor per
//! axle drives its wheels through a gearbox and the axle ratio (the paper's
//! Fig. 6).
//!
//! Each step computes the limits first (storage power at its state, genset
//! range, motor torque), then solves: the motors' operating point from the
//! wheels back, then the split of the bus demand between the genset and the
//! storage chosen by the energy management ([`crate::control`]). The genset's
//! best operating point for each electric power is found once per design
//! ([`GensetLine`]), not once per step.

use crate::control::{Controller, Decision};
use crate::engine::Engine;
use crate::error::{ParamError, in_range, non_negative, positive};
use crate::genset::{GensetDynamics, GensetDynamicsParams, Transition};
use crate::machine::Machine;
use crate::powertrain::{Powertrain, StepPowers};
use crate::ress::{Ress, RessAt};
use crate::solve::false_position;

/// Plain values for [`Series::new`].
#[derive(Debug, Clone)]
pub struct SeriesParams {
    pub engine: Engine,
    pub generator: Machine,
    /// One traction motor; there are `motor_count` of them, one per axle.
    pub motor: Machine,
    pub motor_count: u32,
    /// Axle (final) ratio, a design variable.
    pub axle_ratio: f64,
    /// Ratios of the gearbox between each motor and its axle, lowest gear
    /// (largest ratio) first.
    pub gearbox_ratios: Vec<f64>,
    /// Gearbox and axle together.
    pub driveline_efficiency: f64,
    pub ress: Ress,
    /// Efficiency of the converter between the RESS and the bus.
    pub dcdc_efficiency: f64,
    /// Electrified accessories, on the bus all the time.
    pub electric_accessory_power_w: f64,
    /// Accessories still driven by the engine, only while it runs.
    pub mechanical_accessory_power_w: f64,
    /// Inverters, rectifier, converter, cabling.
    pub electronics_mass_kg: f64,
    /// One gearbox.
    pub gearbox_mass_kg: f64,
    pub wheel_radius_m: f64,
    pub controller: Controller,
    /// Start cost, shaft inertia and minimum on and off times.
    pub genset_dynamics: GensetDynamicsParams,
}

/// One point of the genset's best operating line.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GensetPoint {
    /// Electric power delivered to the bus.
    pub electric_power_w: f64,
    pub engine_speed_radps: f64,
    pub engine_torque_nm: f64,
    pub fuel_rate_kgps: f64,
    pub fuel_power_w: f64,
    pub engine_loss_w: f64,
    pub generator_loss_w: f64,
    pub inverter_loss_w: f64,
}

impl GensetPoint {
    /// The genset's steady point at shaft speed `w` with the generator
    /// taking `gen_torque_nm` and the engine carrying `mech_acc_w` of
    /// accessories besides: the points of the line, and the generator's
    /// share while a speed-up takes the engine to full load.
    fn at(
        engine: &Engine,
        generator: &Machine,
        mech_acc_w: f64,
        w: f64,
        gen_torque_nm: f64,
    ) -> Self {
        let op = generator.operate(w, -gen_torque_nm);
        let t_eng = gen_torque_nm + mech_acc_w / w;
        let fuel = engine.fuel_rate_kgps(w, t_eng);
        let fuel_power = fuel * engine.fuel_lhv_jpkg();
        GensetPoint {
            electric_power_w: -op.dc_power_w,
            engine_speed_radps: w,
            engine_torque_nm: t_eng,
            fuel_rate_kgps: fuel,
            fuel_power_w: fuel_power,
            engine_loss_w: fuel_power - t_eng * w,
            generator_loss_w: op.machine_loss_w,
            inverter_loss_w: op.inverter_loss_w,
        }
    }
}

/// What one decision makes of the genset over a step
/// ([`Series::genset_step`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GensetStep {
    /// The point delivered to the bus: the level's own, or, while a
    /// speed-up takes the engine to full load, the generator's share of it.
    pub point: GensetPoint,
    /// Kinetic energy the engine puts into the shaft as it speeds up, W.
    pub ramp_kinetic_w: f64,
    /// Engine torque above the point's that the speed-up takes.
    pub ramp_torque_nm: f64,
    /// Fuel above the point's that the speed-up burns.
    pub ramp_fuel_rate_kgps: f64,
    /// The shaft's kinetic change (the engine's part included) and what
    /// the bus pays for a start or gets back from a slow-down.
    pub transition: Transition,
}

impl GensetStep {
    /// `self` for a share `a` of a step and `rest` for the remainder: a
    /// start or speed change that ends within the step, at the level it
    /// reached after it. Every power is a rate, so the shares add.
    fn blend(&self, rest: &GensetStep, a: f64) -> GensetStep {
        let mix = |x: f64, y: f64| a * x + (1.0 - a) * y;
        let (p, q) = (&self.point, &rest.point);
        let (t, u) = (&self.transition, &rest.transition);
        GensetStep {
            point: GensetPoint {
                electric_power_w: mix(p.electric_power_w, q.electric_power_w),
                engine_speed_radps: q.engine_speed_radps,
                engine_torque_nm: mix(p.engine_torque_nm, q.engine_torque_nm),
                fuel_rate_kgps: mix(p.fuel_rate_kgps, q.fuel_rate_kgps),
                fuel_power_w: mix(p.fuel_power_w, q.fuel_power_w),
                engine_loss_w: mix(p.engine_loss_w, q.engine_loss_w),
                generator_loss_w: mix(p.generator_loss_w, q.generator_loss_w),
                inverter_loss_w: mix(p.inverter_loss_w, q.inverter_loss_w),
            },
            ramp_kinetic_w: mix(self.ramp_kinetic_w, rest.ramp_kinetic_w),
            ramp_torque_nm: mix(self.ramp_torque_nm, rest.ramp_torque_nm),
            ramp_fuel_rate_kgps: mix(self.ramp_fuel_rate_kgps, rest.ramp_fuel_rate_kgps),
            transition: Transition {
                kinetic_increase_w: mix(t.kinetic_increase_w, u.kinetic_increase_w),
                bus_draw_w: mix(t.bus_draw_w, u.bus_draw_w),
                start_fuel_rate_kgps: mix(t.start_fuel_rate_kgps, u.start_fuel_rate_kgps),
                loss_w: mix(t.loss_w, u.loss_w),
                started: t.started || u.started,
            },
        }
    }

    /// What the decision gives the bus, net of what it takes from it.
    #[inline]
    pub fn net_bus_w(&self) -> f64 {
        self.point.electric_power_w - self.transition.bus_draw_w
    }
}

/// For a set of electric powers, the engine speed and torque that deliver
/// each with the least fuel, found by searching the engine's speed range.
#[derive(Debug, Clone)]
pub struct GensetLine {
    points: Vec<GensetPoint>,
    best_efficiency: f64,
    best_index: usize,
}

/// Number of electric power levels on the genset line. Each is a candidate
/// of the energy management; 32 levels resolve a 300 kW genset to about
/// 10 kW, which moves a small ultracapacitor pack by well under 1 % of its
/// window in a second.
pub(crate) const GENSET_LEVELS: usize = 32;
const GENSET_SPEEDS: usize = 40;

impl GensetLine {
    /// The line of an engine and generator with `mech_acc_w` of accessories
    /// on the engine: a pure function of the three, so designs that share
    /// them may share one line (see [`Series::with_genset_line`]).
    pub fn build(
        engine: &Engine,
        generator: &Machine,
        mech_acc_w: f64,
    ) -> Result<Self, ParamError> {
        let lo = engine.idle_speed_radps();
        let hi = engine.max_speed_radps().min(generator.max_speed_radps());
        if hi <= lo {
            return Err(ParamError::new(
                "powertrain.generator",
                "its speed range does not overlap the engine's",
            ));
        }
        let speeds: Vec<f64> = (0..GENSET_SPEEDS)
            .map(|i| lo + (hi - lo) * i as f64 / (GENSET_SPEEDS - 1) as f64)
            .collect();
        // Electric power at a speed and generator input torque (positive).
        let output = |w: f64, t: f64| -generator.operate(w, -t).dc_power_w;
        let torque_cap = |w: f64| {
            (engine.max_torque_nm(w) - mech_acc_w / w)
                .min(generator.peak_torque_nm(w))
                .max(0.0)
        };
        let max_power = speeds
            .iter()
            .map(|&w| output(w, torque_cap(w)))
            .fold(0.0_f64, f64::max);
        if max_power <= 0.0 {
            return Err(ParamError::new(
                "powertrain.generator",
                "the genset cannot deliver electric power at any speed",
            ));
        }
        let mut points = Vec::with_capacity(GENSET_LEVELS);
        for k in 0..GENSET_LEVELS {
            let target = max_power * (k + 1) as f64 / GENSET_LEVELS as f64;
            let mut best: Option<GensetPoint> = None;
            for &w in &speeds {
                let cap = torque_cap(w);
                if output(w, cap) < target * (1.0 - 1e-9) {
                    continue;
                }
                // Output rises with torque over the usable range: find it by
                // false position, keeping the side that delivers at least the
                // target.
                let t_gen = false_position(cap, 0.0, cap * 1e-14, |t| target - output(w, t)).0;
                let p = GensetPoint::at(engine, generator, mech_acc_w, w, t_gen);
                if best.is_none_or(|q| p.fuel_rate_kgps < q.fuel_rate_kgps) {
                    best = Some(p);
                }
            }
            // The top level is reachable by construction; lower ones are too
            // since output is continuous in torque from zero.
            if let Some(p) = best {
                points.push(p);
            }
        }
        let (best_index, best_efficiency) = points
            .iter()
            .enumerate()
            .map(|(i, p)| {
                (
                    i,
                    p.electric_power_w / p.fuel_power_w.max(f64::MIN_POSITIVE),
                )
            })
            .fold((0, 0.0), |acc, x| if x.1 > acc.1 { x } else { acc });
        Ok(Self {
            points,
            best_efficiency,
            best_index,
        })
    }

    pub fn points(&self) -> &[GensetPoint] {
        &self.points
    }

    pub fn max_power_w(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.electric_power_w)
    }

    /// Electric power out over fuel power in at the best point.
    pub fn best_efficiency(&self) -> f64 {
        self.best_efficiency
    }

    pub fn best_point(&self) -> &GensetPoint {
        &self.points[self.best_index]
    }
}

/// A validated series-hybrid powertrain.
#[derive(Debug, Clone)]
pub struct Series {
    p: SeriesParams,
    genset: GensetLine,
    n_motors: f64,
    /// Glider and payload: the controller's SOE target needs the whole
    /// truck's mass to know its kinetic energy.
    carried_mass_kg: f64,
    /// Fuel the genset at its best point burns to put one joule into the
    /// store through the converter: the price of electricity in
    /// charge-corrected fuel.
    fuel_per_stored_joule_kg: f64,
    dynamics: GensetDynamics,
    /// Shaft kinetic energy at each level of the genset line.
    level_kinetic_j: Vec<f64>,
    /// Each level's kinetic energy above the lowest level's (0 where it is
    /// not above), and each level's fuel rate, apart: the ECMS reads both
    /// for every level of every step, and contiguous they cost it less.
    level_spin_up_j: Vec<f64>,
    level_fuel_kgps: Vec<f64>,
    /// The engine's full-load torque at each level's speed: what bounds the
    /// torque it can spare to speed the shaft up.
    level_max_torque_nm: Vec<f64>,
    /// Shaft kinetic energy at the engine's idle speed, where the starter
    /// leaves it.
    idle_kinetic_j: f64,
    /// Every running decision from every state, for the step lengths the
    /// simulator uses most ([`TABULATED_DT_S`]).
    tables: Vec<StepTable>,
}

/// Step lengths whose genset decisions each design tabulates when it is
/// built: the 1 s of the public and mission cycles and the acceleration
/// tests' step, and `genset.spin_up_time_s`. Every step shorter than the
/// spin-up time shares that time's table ([`Series::table`]); any other
/// step length is computed as it comes, by the same function, so a table
/// changes nothing but the time a step takes.
const TABULATED_DT_S: [f64; 2] = [1.0, crate::accel::ACCEL_DT_S];

/// [`Series::genset_step`] of every level from every genset state for one
/// step length.
#[derive(Debug, Clone)]
struct StepTable {
    dt_s: f64,
    /// `[from * levels + level]`, `from` 0 when stopped and `l + 1` when
    /// running at level `l`.
    steps: Vec<Option<GensetStep>>,
    /// The same entries' net bus power (`NaN` where the level is out of
    /// reach) and speed-up fuel, apart: what every step's limits and
    /// controller read.
    net_w: Vec<f64>,
    ramp_fuel_kgps: Vec<f64>,
    /// The most net output of any level, per `from`.
    max_net_w: Vec<f64>,
    /// Per `from`, the levels from the first to the last within reach (as
    /// a range; those between may still be out of reach): from a running
    /// level only its neighbours can be reached in a step, and the
    /// controllers need not look at the rest.
    reach: Vec<(u16, u16)>,
    /// Each level's kinetic energy above the lowest level's, as power over
    /// the step: a start's spin-up, which the ECMS counts as stored.
    spin_up_w: Vec<f64>,
}

/// One row of a step table: every level's net bus power (`NaN` where it is
/// out of reach) and speed-up fuel from one state, the range of levels
/// within reach, and each level's spin-up power for a start.
pub(crate) struct GensetRow<'a> {
    pub net_w: &'a [f64],
    pub ramp_fuel_kgps: &'a [f64],
    pub reach: (usize, usize),
    pub spin_up_w: &'a [f64],
}

/// What the series powertrain carries from step to step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeriesState {
    pub stored_j: f64,
    /// Whether the genset runs: its shaft spins, a stop and a restart cost
    /// energy, and the thermostat remembers it.
    pub genset_on: bool,
    /// The level of the genset line it runs at (meaningless while off): the
    /// shaft's speed, hence its kinetic energy.
    pub genset_level: u16,
    /// Time since the genset last started or stopped, for the minimum on
    /// and off times (infinite before the first switch).
    pub since_switch_s: f64,
    /// Time left of a start or a speed change to `genset_level` under way,
    /// 0 when there is none: one that takes longer than the step it was
    /// decided in (`genset.spin_up_time_s`) goes on over the steps after,
    /// whatever the controller would ask.
    pub spin_up_left_s: f64,
    /// Where that start or speed change began: 0 at rest, `l + 1` at level
    /// `l`.
    pub spin_up_from: u16,
    /// The adaptive ECMS's memory: the time integral of the SOE's shortfall
    /// below its target, in half-windows times seconds
    /// ([`crate::control::Controller::soe_shortfall_after`]); 0 for every
    /// other controller.
    pub soe_shortfall_s: f64,
}

impl SeriesState {
    /// Storage at `stored_j` and the genset settled in `row` (0 off, `l + 1`
    /// running at level `l`, the rows of the genset tables and the encoding
    /// of `spin_up_from`), with nothing under way and no switch yet.
    pub fn settled(stored_j: f64, row: u16) -> Self {
        Self {
            stored_j,
            genset_on: row > 0,
            genset_level: row.saturating_sub(1),
            since_switch_s: f64::INFINITY,
            spin_up_left_s: 0.0,
            spin_up_from: 0,
            soe_shortfall_s: 0.0,
        }
    }
}

/// The operating point of the traction motors for one step.
#[derive(Debug, Clone, Copy, Default)]
struct Traction {
    gear: u8,
    motor_speed_radps: f64,
    motor_torque_nm: f64,
    /// All motors together.
    dc_power_w: f64,
    machine_loss_w: f64,
    inverter_loss_w: f64,
    driveline_loss_w: f64,
    brake_power_w: f64,
}

impl Series {
    /// Builds the powertrain for a truck whose glider and payload weigh
    /// `carried_mass_kg`.
    pub fn new(p: SeriesParams, carried_mass_kg: f64) -> Result<Self, ParamError> {
        Self::with_genset_line(p, carried_mass_kg, GensetLine::build)
    }

    /// [`Series::new`] with the genset line taken from `genset_line`, called
    /// with the engine, the generator and the mechanical accessory power
    /// where `new` would build it: a caller evaluating many designs passes a
    /// cache of [`GensetLine::build`]'s results.
    pub fn with_genset_line(
        p: SeriesParams,
        carried_mass_kg: f64,
        genset_line: impl FnOnce(&Engine, &Machine, f64) -> Result<GensetLine, ParamError>,
    ) -> Result<Self, ParamError> {
        let f = "powertrain";
        positive("vehicle.mass_kg", carried_mass_kg)?;
        if p.motor_count == 0 {
            return Err(ParamError::new(
                format!("{f}.motor_count"),
                "needs at least one motor",
            ));
        }
        positive(&format!("{f}.axle_ratio"), p.axle_ratio)?;
        if p.gearbox_ratios.is_empty() {
            return Err(ParamError::new(
                format!("{f}.gearbox_ratios"),
                "needs at least one gear",
            ));
        }
        for (i, g) in p.gearbox_ratios.iter().enumerate() {
            positive(&format!("{f}.gearbox_ratios[{i}]"), *g)?;
            if i > 0 && *g >= p.gearbox_ratios[i - 1] {
                return Err(ParamError::new(
                    format!("{f}.gearbox_ratios[{i}]"),
                    "ratios must decrease from the lowest gear up",
                ));
            }
        }
        in_range(
            &format!("{f}.driveline_efficiency"),
            p.driveline_efficiency,
            0.5,
            1.0,
        )?;
        in_range(&format!("{f}.dcdc_efficiency"), p.dcdc_efficiency, 0.5, 1.0)?;
        non_negative(
            &format!("{f}.electric_accessory_power_w"),
            p.electric_accessory_power_w,
        )?;
        non_negative(
            &format!("{f}.mechanical_accessory_power_w"),
            p.mechanical_accessory_power_w,
        )?;
        non_negative(&format!("{f}.electronics_mass_kg"), p.electronics_mass_kg)?;
        non_negative(&format!("{f}.gearbox_mass_kg"), p.gearbox_mass_kg)?;
        positive(&format!("{f}.wheel_radius_m"), p.wheel_radius_m)?;
        p.controller.validate().map_err(|e| e.within(f))?;
        // Named as the vehicle file's top-level `[genset]` table names it.
        p.genset_dynamics.validate()?;
        let genset = genset_line(&p.engine, &p.generator, p.mechanical_accessory_power_w)?;
        if genset.max_power_w() <= p.electric_accessory_power_w {
            return Err(ParamError::new(
                format!("{f}.electric_accessory_power_w"),
                "takes all the genset can deliver",
            ));
        }
        let n_motors = p.motor_count as f64;
        // The storage's charging efficiency at a moderate power from the
        // middle of its window, measured on the storage model itself.
        let (lo, hi) = p.ress.soe_limits();
        let mid = p.ress.stored_at_soe(0.5 * (lo + hi));
        let (_, chg) = p.ress.power_limits_w(mid, 1.0);
        let probe = p.ress.step(mid, -0.2 * chg, 1.0);
        let stored_gain = probe.stored_after_j - mid;
        let storage_eff = if probe.terminal_power_w < 0.0 && stored_gain > 0.0 {
            stored_gain / -probe.terminal_power_w
        } else {
            1.0
        };
        let fuel_per_stored_joule_kg = 1.0
            / (genset.best_efficiency()
                * p.dcdc_efficiency
                * storage_eff
                * p.engine.fuel_lhv_jpkg());
        let dynamics = GensetDynamics {
            inertia_kgm2: p
                .genset_dynamics
                .inertia_kgm2
                .unwrap_or(p.engine.inertia_kgm2() + p.generator.inertia_kgm2()),
            fuel_lhv_jpkg: p.engine.fuel_lhv_jpkg(),
            params: p.genset_dynamics.clone(),
        };
        let level_kinetic_j: Vec<f64> = genset
            .points
            .iter()
            .map(|q| dynamics.kinetic_j(q.engine_speed_radps))
            .collect();
        let level_spin_up_j = level_kinetic_j
            .iter()
            .map(|k| (k - level_kinetic_j[0]).max(0.0))
            .collect();
        let level_fuel_kgps = genset.points.iter().map(|q| q.fuel_rate_kgps).collect();
        let level_max_torque_nm = genset
            .points
            .iter()
            .map(|q| p.engine.max_torque_nm(q.engine_speed_radps))
            .collect();
        let idle_kinetic_j = dynamics.kinetic_j(p.engine.idle_speed_radps());
        let mut series = Self {
            p,
            genset,
            n_motors,
            carried_mass_kg,
            fuel_per_stored_joule_kg,
            dynamics,
            level_kinetic_j,
            level_spin_up_j,
            level_fuel_kgps,
            level_max_torque_nm,
            idle_kinetic_j,
            tables: vec![],
        };
        let spin_up_s = series.dynamics.params.spin_up_time_s;
        let mut lengths: Vec<f64> = vec![];
        for dt in TABULATED_DT_S.into_iter().chain([spin_up_s]) {
            let dt = dt.max(spin_up_s);
            if !lengths.iter().any(|l| l.to_bits() == dt.to_bits()) {
                lengths.push(dt);
            }
        }
        series.tables = lengths.iter().map(|&dt| series.tabulate(dt)).collect();
        Ok(series)
    }

    pub fn params(&self) -> &SeriesParams {
        &self.p
    }

    /// Mass of the whole truck with this powertrain.
    pub fn vehicle_mass_kg(&self) -> f64 {
        self.carried_mass_kg + self.mass_kg()
    }

    pub fn genset(&self) -> &GensetLine {
        &self.genset
    }

    pub fn ress(&self) -> &Ress {
        &self.p.ress
    }

    pub fn mass_kg(&self) -> f64 {
        let p = &self.p;
        p.engine.mass_kg()
            + p.generator.mass_kg()
            + self.n_motors * (p.motor.mass_kg() + p.gearbox_mass_kg)
            + p.ress.mass_kg()
            + p.electronics_mass_kg
    }

    /// The state a cycle starts from: the controller's target at the
    /// cycle's first speed, so that a cycle ending as it began can end with
    /// the storage as it began.
    pub fn initial_state(&self, speed_mps: f64) -> SeriesState {
        let soe = self
            .p
            .controller
            .target_soe(&self.p.ress, speed_mps, self.vehicle_mass_kg());
        SeriesState::settled(self.p.ress.stored_at_soe(soe), 0)
    }

    /// Each level's shaft kinetic energy above the lowest level's, J.
    pub(crate) fn level_spin_up_j(&self) -> &[f64] {
        &self.level_spin_up_j
    }

    /// Each level's fuel rate at its own operating point, kg/s.
    pub(crate) fn level_fuel_kgps(&self) -> &[f64] {
        &self.level_fuel_kgps
    }

    pub fn dynamics(&self) -> &GensetDynamics {
        &self.dynamics
    }

    /// Speed of the genset's shaft in a state, `None` at rest.
    #[inline]
    fn shaft_speed(&self, on: bool, level: usize) -> Option<f64> {
        on.then(|| self.genset.points[level].engine_speed_radps)
    }

    /// What a decision makes of the genset over a step of `dt_s` from
    /// `state`, or `None` if the engine cannot reach the level's speed
    /// within the step.
    ///
    /// The bus pays for what the generator does to the shaft: a start
    /// cranks the engine and spins it to idle speed (the generator is the
    /// starter), and a slow-down returns the shaft's kinetic energy through
    /// the generator. A speed-up beyond that is the engine's work: it
    /// spends torque above the point's own on the shaft's kinetic energy,
    /// burning the fuel that torque costs, and while that would take it
    /// past full load the generator takes only the torque left over, so the
    /// bus gets less until the shaft is up to speed. A level the engine
    /// cannot reach in one step even with the generator unloaded is not
    /// open; the genset climbs to it through lower speeds over several
    /// steps.
    ///
    /// A start or a speed change is paid at the rates of a step of
    /// `genset.spin_up_time_s` (which also decides which levels it can
    /// reach); in a shorter step it is under way at its end, and goes on
    /// over the next steps at those rates, `decision` aside
    /// ([`SeriesState::spin_up_left_s`]).
    #[inline]
    pub fn genset_step(
        &self,
        state: &SeriesState,
        decision: Decision,
        dt_s: f64,
    ) -> Option<GensetStep> {
        if state.spin_up_left_s > 0.0 {
            return self.spin_up_going_on(state, dt_s);
        }
        match (decision, self.table(dt_s)) {
            (Decision::On(i), Some(t)) => t.steps[self.state_row(state) * self.levels() + i],
            _ => self.decided_step::<true>(state, decision, dt_s),
        }
    }

    /// Whether going to level `i` from `state` is a start or a change of
    /// the shaft's speed, which take `genset.spin_up_time_s`.
    ///
    /// A slow-down too: returned within one short step, the shaft's kinetic
    /// energy made a slow-down look to the controllers like a burst of
    /// output (at 5 Hz, slowing from the top level to the third gave the
    /// bus 222 kW, the best point's output, for one step), and the
    /// thermostat, which picks the level whose output is nearest the best
    /// point's, cycled the shaft up and down for minutes on the UDDS HDV.
    #[inline]
    fn spins_up(&self, state: &SeriesState, i: usize) -> bool {
        !state.genset_on
            || self.level_kinetic_j[i] != self.level_kinetic_j[state.genset_level as usize]
    }

    /// The step a decision from a settled `state` makes: a start or a
    /// speed change at the rates of its own duration if the step is shorter.
    #[inline]
    fn decided_step<const FUEL: bool>(
        &self,
        state: &SeriesState,
        decision: Decision,
        dt_s: f64,
    ) -> Option<GensetStep> {
        let spin_up_s = self.dynamics.params.spin_up_time_s;
        match decision {
            Decision::On(i) if dt_s < spin_up_s && self.spins_up(state, i) => {
                match (FUEL, self.table(spin_up_s)) {
                    (true, Some(t)) => t.steps[self.state_row(state) * self.levels() + i],
                    _ => self.genset_step_inner::<FUEL>(state, decision, spin_up_s),
                }
            }
            _ => self.genset_step_inner::<FUEL>(state, decision, dt_s),
        }
    }

    /// A step of a start or speed change under way: its rates for the time it
    /// has left, the level it reaches for the rest of the step.
    fn spin_up_going_on(&self, state: &SeriesState, dt_s: f64) -> Option<GensetStep> {
        let level = state.genset_level as usize;
        let from = SeriesState {
            since_switch_s: state.since_switch_s,
            ..SeriesState::settled(state.stored_j, state.spin_up_from)
        };
        let spin_up_s = self.dynamics.params.spin_up_time_s;
        let mut g = self.decided_step::<true>(&from, Decision::On(level), spin_up_s)?;
        // Counted in the step it began.
        g.transition.started = false;
        let a = (state.spin_up_left_s / dt_s).min(1.0);
        if a >= 1.0 {
            return Some(g);
        }
        let settled = SeriesState {
            spin_up_left_s: 0.0,
            spin_up_from: 0,
            ..*state
        };
        let rest = self.genset_step_inner::<true>(&settled, Decision::On(level), dt_s)?;
        Some(g.blend(&rest, a))
    }

    /// The start or speed change under way after a step of `dt_s` from `state`
    /// with `decision`: time left and where it began.
    #[inline]
    pub(crate) fn spin_up_after(
        &self,
        state: &SeriesState,
        decision: Decision,
        dt_s: f64,
    ) -> (f64, u16) {
        // Within a nanosecond it is over: steps of a tenth of a second do
        // not sum to a second exactly.
        let left = |t: f64| if t > 1e-9 { t } else { 0.0 };
        if state.spin_up_left_s > 0.0 {
            return (left(state.spin_up_left_s - dt_s), state.spin_up_from);
        }
        let spin_up_s = self.dynamics.params.spin_up_time_s;
        match decision {
            Decision::On(i) if dt_s < spin_up_s && self.spins_up(state, i) => {
                (left(spin_up_s - dt_s), self.state_row(state) as u16)
            }
            _ => (0.0, 0),
        }
    }

    fn levels(&self) -> usize {
        self.genset.points.len()
    }

    #[inline]
    fn state_row(&self, state: &SeriesState) -> usize {
        if state.genset_on {
            state.genset_level as usize + 1
        } else {
            0
        }
    }

    /// The table of a step length, if tabulated. A step shorter than
    /// `genset.spin_up_time_s` has the spin-up time's, bit for bit: every
    /// start and speed change in it is paid at that time's rates, and a
    /// level held costs the same over any step. At 10 Hz, whose steps are
    /// a tenth of a second give or take an ulp, the genset was computed at
    /// every step otherwise (2.8 times the 1 Hz cost per step).
    #[inline]
    fn table(&self, dt_s: f64) -> Option<&StepTable> {
        let spin_up_s = self.dynamics.params.spin_up_time_s;
        let dt_s = if dt_s < spin_up_s { spin_up_s } else { dt_s };
        self.tables
            .iter()
            .find(|t| t.dt_s.to_bits() == dt_s.to_bits())
    }

    fn tabulate(&self, dt_s: f64) -> StepTable {
        let n = self.levels();
        let mut steps = Vec::with_capacity((n + 1) * n);
        let mut max_net_w = Vec::with_capacity(n + 1);
        let mut net_w = Vec::with_capacity((n + 1) * n);
        let mut ramp_fuel_kgps = Vec::with_capacity((n + 1) * n);
        let mut reach = Vec::with_capacity(n + 1);
        for from in 0..=n {
            // The levels are at most GENSET_LEVELS, so the row fits.
            let state = SeriesState::settled(0.0, from as u16);
            let mut most = 0.0_f64;
            let (mut first, mut last) = (n, 0);
            for i in 0..n {
                let g = self.decided_step::<true>(&state, Decision::On(i), dt_s);
                if let Some(g) = &g {
                    most = most.max(g.net_bus_w());
                }
                let w = g.as_ref().map_or(f64::NAN, GensetStep::net_bus_w);
                if !w.is_nan() {
                    first = first.min(i);
                    last = i + 1;
                }
                net_w.push(w);
                ramp_fuel_kgps.push(g.as_ref().map_or(0.0, |g| g.ramp_fuel_rate_kgps));
                steps.push(g);
            }
            max_net_w.push(most);
            // The levels are at most GENSET_LEVELS, so both fit.
            reach.push((first.min(last) as u16, last as u16));
        }
        let spin_up_s = dt_s.max(self.dynamics.params.spin_up_time_s);
        let spin_up_w = self.level_spin_up_j.iter().map(|j| j / spin_up_s).collect();
        StepTable {
            dt_s,
            steps,
            net_w,
            ramp_fuel_kgps,
            max_net_w,
            reach,
            spin_up_w,
        }
    }

    /// Every level's net bus power (`NaN` where it is out of reach) and
    /// speed-up fuel from `state`, if the step length is tabulated: the
    /// controllers read a whole row at once.
    #[inline]
    pub(crate) fn genset_row(&self, state: &SeriesState, dt_s: f64) -> Option<GensetRow<'_>> {
        if state.spin_up_left_s > 0.0 {
            return None;
        }
        let t = self.table(dt_s)?;
        let n = self.levels();
        let row = self.state_row(state);
        let at = row * n;
        let (first, last) = t.reach[row];
        Some(GensetRow {
            net_w: &t.net_w[at..at + n],
            ramp_fuel_kgps: &t.ramp_fuel_kgps[at..at + n],
            reach: (usize::from(first), usize::from(last)),
            spin_up_w: &t.spin_up_w,
        })
    }

    /// The fuel above the level's own that going to level `i` from `state`
    /// burns to speed the shaft up (0 where it does not, or cannot).
    #[inline]
    pub(crate) fn ramp_fuel_kgps(&self, state: &SeriesState, i: usize, dt_s: f64) -> f64 {
        if !self.ramps(state, i) {
            return 0.0;
        }
        match self.table(dt_s) {
            Some(t) if state.spin_up_left_s <= 0.0 => {
                t.ramp_fuel_kgps[self.state_row(state) * self.levels() + i]
            }
            _ => self
                .genset_step(state, Decision::On(i), dt_s)
                .map_or(0.0, |g| g.ramp_fuel_rate_kgps),
        }
    }

    /// Whether going to level `i` from `state` speeds the shaft up with the
    /// engine's torque (a start always does, unless the level idles).
    #[inline]
    pub(crate) fn ramps(&self, state: &SeriesState, i: usize) -> bool {
        let ke_from = if state.genset_on {
            self.level_kinetic_j[state.genset_level as usize]
        } else {
            self.idle_kinetic_j
        };
        self.level_kinetic_j[i] > ke_from
    }

    /// [`Series::genset_step`] without the fuel of a speed-up within the
    /// engine's full load, which the bus never sees: what the limits and
    /// the controllers' feasibility checks need.
    #[inline]
    pub(crate) fn genset_net_w(
        &self,
        state: &SeriesState,
        decision: Decision,
        dt_s: f64,
    ) -> Option<f64> {
        if state.spin_up_left_s > 0.0 {
            return self.spin_up_going_on(state, dt_s).map(|g| g.net_bus_w());
        }
        match (decision, self.table(dt_s)) {
            (Decision::On(i), Some(t)) => {
                let w = t.net_w[self.state_row(state) * self.levels() + i];
                (!w.is_nan()).then_some(w)
            }
            _ => self
                .decided_step::<false>(state, decision, dt_s)
                .map(|g| g.net_bus_w()),
        }
    }

    #[inline]
    fn genset_step_inner<const FUEL: bool>(
        &self,
        state: &SeriesState,
        decision: Decision,
        dt_s: f64,
    ) -> Option<GensetStep> {
        let from = self.shaft_speed(state.genset_on, state.genset_level as usize);
        let Decision::On(i) = decision else {
            return Some(GensetStep {
                transition: self.dynamics.transition(from, None, dt_s),
                ..GensetStep::default()
            });
        };
        let base = self.genset.points[i];
        let w = base.engine_speed_radps;
        let ke_to = self.level_kinetic_j[i];
        // Where the bus leaves the shaft: idle after a start, the new speed
        // after a slow-down, the old one otherwise.
        let (bus_to, ke_bus) = match from {
            None => (
                self.p.engine.idle_speed_radps().min(w),
                self.idle_kinetic_j.min(ke_to),
            ),
            Some(w0) if w0 >= w => (w, ke_to),
            Some(_) => {
                let l = state.genset_level as usize;
                (
                    self.genset.points[l].engine_speed_radps,
                    self.level_kinetic_j[l],
                )
            }
        };
        let mut transition = self.dynamics.transition(from, Some(bus_to), dt_s);
        let ramp_w = (ke_to - ke_bus) / dt_s;
        if ramp_w <= 0.0 {
            return Some(GensetStep {
                point: base,
                transition,
                ..GensetStep::default()
            });
        }
        transition.kinetic_increase_w += ramp_w;
        let ramp_torque = ramp_w / w;
        let max_torque = self.level_max_torque_nm[i];
        if base.engine_torque_nm + ramp_torque <= max_torque {
            let ramp_fuel = if FUEL {
                let f = self
                    .p
                    .engine
                    .fuel_rate_kgps(w, base.engine_torque_nm + ramp_torque);
                (f - base.fuel_rate_kgps).max(0.0)
            } else {
                0.0
            };
            return Some(GensetStep {
                point: base,
                ramp_kinetic_w: ramp_w,
                ramp_torque_nm: ramp_torque,
                ramp_fuel_rate_kgps: ramp_fuel,
                transition,
            });
        }
        // Full load: the generator gets what the speed-up leaves.
        let mech_torque = self.p.mechanical_accessory_power_w / w;
        let gen_torque = max_torque - mech_torque - ramp_torque;
        if gen_torque < 0.0 {
            return None;
        }
        let point = GensetPoint::at(
            &self.p.engine,
            &self.p.generator,
            self.p.mechanical_accessory_power_w,
            w,
            gen_torque,
        );
        let ramp_fuel = if FUEL {
            (self.p.engine.fuel_rate_kgps(w, max_torque) - point.fuel_rate_kgps).max(0.0)
        } else {
            0.0
        };
        Some(GensetStep {
            point,
            ramp_kinetic_w: ramp_w,
            ramp_torque_nm: max_torque - point.engine_torque_nm,
            ramp_fuel_rate_kgps: ramp_fuel,
            transition,
        })
    }

    /// Electric demand on the bus (motors and accessories) for a wheel force
    /// at a speed, with regeneration unlimited by the storage; `None` if the
    /// motors cannot deliver the force.
    pub fn bus_demand_w(&self, wheel_force_n: f64, speed_mps: f64) -> Option<f64> {
        self.traction(wheel_force_n, speed_mps, f64::INFINITY)
            .map(|t| t.dc_power_w + self.p.electric_accessory_power_w)
    }

    /// The most the genset can give the bus over the next step from
    /// `state`, net of what a start or a speed change takes.
    pub fn max_genset_bus_w(&self, state: &SeriesState, dt_s: f64) -> f64 {
        if state.spin_up_left_s > 0.0 {
            // Under way, it goes on, giving or taking what it does.
            return self
                .spin_up_going_on(state, dt_s)
                .map_or(0.0, |g| g.net_bus_w());
        }
        if let Some(t) = self.table(dt_s) {
            return t.max_net_w[self.state_row(state)];
        }
        (0..self.genset.points.len())
            .filter_map(|i| self.genset_net_w(state, Decision::On(i), dt_s))
            .fold(0.0_f64, f64::max)
    }

    /// Whether the minimum on and off times let the genset change its
    /// on/off state at the start of this step.
    #[inline]
    pub fn may_switch(&self, state: &SeriesState) -> bool {
        let d = &self.dynamics.params;
        let min = if state.genset_on {
            d.min_on_time_s
        } else {
            d.min_off_time_s
        };
        state.since_switch_s >= min
    }

    /// The motors' operating point for a wheel force at a (mean) speed,
    /// with regeneration limited to what the bus can absorb. `None` if the
    /// motors cannot deliver the force.
    fn traction(
        &self,
        wheel_force_n: f64,
        speed_mps: f64,
        absorb_limit_w: f64,
    ) -> Option<Traction> {
        let p = &self.p;
        let r = p.wheel_radius_m;
        let wheel_radps = speed_mps.max(0.0) / r;
        let wheel_torque_each = wheel_force_n * r / self.n_motors;
        let wheel_power_w = wheel_force_n * speed_mps.max(0.0);
        let eta = p.driveline_efficiency;
        let mut best: Option<Traction> = None;
        for (i, g) in p.gearbox_ratios.iter().enumerate() {
            let ratio = g * p.axle_ratio;
            let wm = wheel_radps * ratio;
            if wm > p.motor.max_speed_radps() {
                continue;
            }
            let peak = p.motor.peak_torque_nm(wm);
            let draw = |tm: f64| self.n_motors * p.motor.operate(wm, tm).dc_power_w;
            let (tm, carried_wheel_w) = if wheel_force_n >= 0.0 {
                let tm = wheel_torque_each / (ratio * eta);
                if tm > peak * (1.0 + 1e-12) {
                    continue;
                }
                (tm, wheel_power_w)
            } else {
                // Regenerate what the motor's torque and the bus allow; the
                // friction brakes take the rest.
                let mut tm = (wheel_torque_each * eta / ratio).max(-peak);
                if draw(tm) < -absorb_limit_w {
                    let tol = tm.abs() * 1e-12;
                    tm = false_position(0.0, tm, tol, |t| -absorb_limit_w - draw(t)).0;
                }
                let shaft = self.n_motors * tm * wm;
                (tm, shaft / eta)
            };
            let op = p.motor.operate(wm, tm);
            let shaft = self.n_motors * op.shaft_power_w;
            let t = Traction {
                gear: i as u8 + 1,
                motor_speed_radps: wm,
                motor_torque_nm: tm,
                dc_power_w: self.n_motors * op.dc_power_w,
                machine_loss_w: self.n_motors * op.machine_loss_w,
                inverter_loss_w: self.n_motors * op.inverter_loss_w,
                driveline_loss_w: shaft - carried_wheel_w,
                brake_power_w: (carried_wheel_w - wheel_power_w).max(0.0),
            };
            // Motoring: the gear that draws least; braking: the one that
            // returns most.
            if best.is_none_or(|b| t.dc_power_w < b.dc_power_w) {
                best = Some(t);
            }
        }
        best
    }

    /// Bus power the storage can give and take in this state, on the bus
    /// side of the converter, with a hair of margin so that a decision made
    /// against these limits is never clamped by the storage itself.
    pub(crate) fn bus_limits(&self, state: &SeriesState, dt_s: f64) -> (f64, f64) {
        self.bus_limits_at(&self.p.ress.at(state.stored_j, dt_s))
    }

    /// [`Series::bus_limits`] from the storage's operating point.
    fn bus_limits_at(&self, at: &RessAt) -> (f64, f64) {
        let (dis, chg) = (at.discharge_limit_w, at.charge_limit_w);
        let eta = self.p.dcdc_efficiency;
        let margin = 1.0 - 1e-9;
        (dis * eta * margin, chg / eta * margin)
    }

    fn max_force_for_budget(&self, speed_mps: f64, motor_budget_w: f64) -> f64 {
        let wheel_radps = speed_mps.max(0.0) / self.p.wheel_radius_m;
        (0..self.p.gearbox_ratios.len())
            .filter_map(|i| self.gear_force_for_budget(i, wheel_radps, motor_budget_w))
            .fold(0.0_f64, f64::max)
    }

    /// Bus power the motors may draw indefinitely: the genset's maximum
    /// less the electric accessories, which is what sets the top speed.
    pub fn sustained_motor_budget_w(&self) -> f64 {
        self.genset.max_power_w() - self.p.electric_accessory_power_w
    }

    /// The most force all motors together deliver at the wheels in each
    /// motor gear, lowest gear first, when they may draw `motor_budget_w`
    /// from the bus: motor torque (peak, or less where the budget binds)
    /// through the gearbox and axle ratio and the driveline efficiency, over
    /// the wheel radius. `None` for a gear that would overspeed the motors.
    pub fn gear_max_wheel_forces_n(&self, speed_mps: f64, motor_budget_w: f64) -> Vec<Option<f64>> {
        let wheel_radps = speed_mps.max(0.0) / self.p.wheel_radius_m;
        (0..self.p.gearbox_ratios.len())
            .map(|i| self.gear_force_for_budget(i, wheel_radps, motor_budget_w))
            .collect()
    }

    /// The limits of a step, the part of [`Powertrain::step`] that decides
    /// whether it can be delivered: the motors' operating point, the bus
    /// demand and the storage's bus limits, or `None`. The bus can absorb
    /// what the storage takes plus the accessories (genset off); it can
    /// supply the genset's maximum plus what the storage gives.
    fn limits(
        &self,
        state: &SeriesState,
        at: &RessAt,
        wheel_force_n: f64,
        speed_mps: f64,
        dt_s: f64,
    ) -> Option<(Traction, f64, f64, f64)> {
        let (dis_bus, chg_bus) = self.bus_limits_at(at);
        let acc = self.p.electric_accessory_power_w;
        let tr = self.traction(wheel_force_n, speed_mps, chg_bus + acc)?;
        let demand_w = tr.dc_power_w + acc;
        if demand_w > self.max_genset_bus_w(state, dt_s) + dis_bus {
            return None;
        }
        Some((tr, demand_w, dis_bus, chg_bus))
    }

    /// Motor-limited wheel force in gear `i` (0-based) within a bus budget.
    fn gear_force_for_budget(
        &self,
        i: usize,
        wheel_radps: f64,
        motor_budget_w: f64,
    ) -> Option<f64> {
        let p = &self.p;
        let ratio = p.gearbox_ratios[i] * p.axle_ratio;
        let wm = wheel_radps * ratio;
        if wm > p.motor.max_speed_radps() {
            return None;
        }
        let peak = p.motor.peak_torque_nm(wm);
        let draw = |t: f64| self.n_motors * p.motor.operate(wm, t).dc_power_w;
        let tm = if draw(peak) <= motor_budget_w {
            peak
        } else if draw(0.0) > motor_budget_w {
            0.0
        } else {
            // The analytic motor's torque for the budget in closed form,
            // else a search to 1e-12 of the peak torque, as 40 halvings
            // reached.
            p.motor
                .motoring_torque_for_dc_power_nm(wm, motor_budget_w / self.n_motors, peak)
                .unwrap_or_else(|| {
                    false_position(0.0, peak, peak * 1e-12, |t| draw(t) - motor_budget_w).0
                })
        };
        Some(self.n_motors * tm * ratio * p.driveline_efficiency / p.wheel_radius_m)
    }

    /// The running genset's `point` with its generator taking less torque
    /// at the same shaft speed, so that it gives the bus at most `target_w`:
    /// the engine's fuel is its map's at the lower torque, its pumps still
    /// turning. Scaling the point's fuel down with its output, as this once
    /// did, ran the engine on nothing at no output, a saving a controller
    /// could aim for.
    fn trimmed(&self, point: &GensetPoint, target_w: f64) -> GensetPoint {
        let p = &self.p;
        let w = point.engine_speed_radps;
        let at = |gen_torque_nm: f64| {
            GensetPoint::at(
                &p.engine,
                &p.generator,
                p.mechanical_accessory_power_w,
                w,
                gen_torque_nm,
            )
        };
        let full_nm = (point.engine_torque_nm - p.mechanical_accessory_power_w / w).max(0.0);
        // At no torque the generator's own losses draw from the bus, so the
        // bracket holds at 0 for any `target_w` the caller can give (at
        // least 0); it fails at the point's own torque, which gave more.
        let target_w = target_w.max(0.0);
        let (nm, _) = crate::solve::false_position(0.0, full_nm, 1e-9 * full_nm.max(1.0), |t| {
            at(t).electric_power_w - target_w
        });
        at(nm)
    }

    /// One step as [`Powertrain::step`] solves it, with the genset's
    /// decision taken by `decide` from the bus demand and the storage's bus
    /// limits (discharge, charge): the energy management's hook, which the
    /// optimal-control replay ([`crate::optimal`]) uses too.
    pub fn step_deciding(
        &self,
        state: &SeriesState,
        wheel_force_n: f64,
        speed_mps: f64,
        dt_s: f64,
        decide: impl FnOnce(f64, f64, f64, &RessAt) -> Decision,
    ) -> Option<(StepPowers, SeriesState)> {
        let p = &self.p;
        let acc = p.electric_accessory_power_w;
        // The storage's operating point, found once for the limits, the
        // decision and the storage's step.
        let at = p.ress.at(state.stored_j, dt_s);
        let (traction, demand_w, dis_bus, chg_bus) =
            self.limits(state, &at, wheel_force_n, speed_mps, dt_s)?;
        // A start or speed change under way goes on, whatever the controller
        // would ask: it is not asked.
        let decision = if state.spin_up_left_s > 0.0 {
            Decision::On(state.genset_level as usize)
        } else {
            decide(demand_w, dis_bus, chg_bus, &at)
        };
        let (spin_up_left_s, spin_up_from) = self.spin_up_after(state, decision, dt_s);
        let (on, level) = match decision {
            Decision::Off => (false, state.genset_level),
            Decision::On(i) => (true, i as u16),
        };
        // A decision the engine cannot carry out (the controllers' last
        // resort) leaves the step undeliverable, as a shortfall does.
        let gs = self.genset_step(state, decision, dt_s)?;
        let mut genset = gs.point;
        let tr = gs.transition;
        // The shaft's speed change and the cranking are drawn from the bus
        // (returned to it as the shaft slows).
        let mut ress_bus_w = demand_w + tr.bus_draw_w - genset.electric_power_w;
        // A decision the storage cannot balance (the controllers' last resort
        // when no level lands within the storage's limits): a shortfall makes
        // the step infeasible, and the drive loop saturates the trace; a
        // surplus is trimmed from the genset, whose generator takes less
        // torque at the same shaft speed so that the storage takes its limit.
        if ress_bus_w > dis_bus {
            return None;
        }
        if ress_bus_w < -chg_bus && genset.electric_power_w > 0.0 {
            genset = self.trimmed(&genset, demand_w + tr.bus_draw_w + chg_bus);
            ress_bus_w = demand_w + tr.bus_draw_w - genset.electric_power_w;
        }
        // What the shaft returns as it slows beyond what the storage takes
        // even with the genset trimmed to nothing is dissipated (engine
        // friction, the generator's braking resistor).
        let mut tr = tr;
        if ress_bus_w < -chg_bus {
            let excess = -chg_bus - ress_bus_w;
            ress_bus_w = -chg_bus;
            tr.bus_draw_w += excess;
            tr.loss_w += excess;
        }
        let terminal_w = if ress_bus_w >= 0.0 {
            ress_bus_w / p.dcdc_efficiency
        } else {
            ress_bus_w * p.dcdc_efficiency
        };
        let rs = p.ress.step_at(&at, terminal_w);
        let stored_decrease_w = (state.stored_j - rs.stored_after_j) / dt_s;
        let mech_acc = if on {
            p.mechanical_accessory_power_w
        } else {
            0.0
        };
        let rated = p.motor.rated_torque_nm(traction.motor_speed_radps);
        let rated_op = p.motor.operate(traction.motor_speed_radps, rated);
        let powers = StepPowers {
            fuel_rate_kgps: genset.fuel_rate_kgps
                + gs.ramp_fuel_rate_kgps
                + tr.start_fuel_rate_kgps,
            fuel_power_w: genset.fuel_power_w
                + (gs.ramp_fuel_rate_kgps + tr.start_fuel_rate_kgps) * self.dynamics.fuel_lhv_jpkg,
            wheel_power_w: wheel_force_n * speed_mps.max(0.0),
            brake_power_w: traction.brake_power_w,
            // The speed-up's fuel beyond the kinetic energy it gives the shaft
            // is the engine's loss too.
            engine_loss_w: genset.engine_loss_w
                + gs.ramp_fuel_rate_kgps * self.dynamics.fuel_lhv_jpkg
                - gs.ramp_kinetic_w,
            converter_loss_w: 0.0,
            driveline_loss_w: traction.driveline_loss_w,
            generator_loss_w: genset.generator_loss_w + genset.inverter_loss_w,
            motor_loss_w: traction.machine_loss_w,
            inverter_loss_w: traction.inverter_loss_w,
            dcdc_loss_w: terminal_w - ress_bus_w,
            // The storage's own loss: what it gave up beyond what reached its
            // terminals.
            ress_loss_w: stored_decrease_w - rs.terminal_power_w,
            accessory_power_w: acc + mech_acc,
            stored_decrease_w,
            regen_to_bus_w: (-traction.dc_power_w).max(0.0),
            genset_power_w: genset.electric_power_w,
            ress_terminal_power_w: rs.terminal_power_w,
            engine_speed_radps: genset.engine_speed_radps,
            engine_torque_nm: genset.engine_torque_nm + gs.ramp_torque_nm,
            gear: traction.gear,
            motor_speed_radps: traction.motor_speed_radps,
            motor_torque_nm: traction.motor_torque_nm,
            motor_rated_torque_nm: rated,
            motor_rated_loss_w: self.n_motors * rated_op.machine_loss_w,
            genset_kinetic_increase_w: tr.kinetic_increase_w,
            genset_transient_loss_w: tr.loss_w,
            genset_started: tr.started,
            genset_start_fuel_rate_kgps: tr.start_fuel_rate_kgps,
            // Engine inertia through gears (conventional) and wheel slip
            // (set by the drive loop) stay zero here.
            ..StepPowers::default()
        };
        let since_switch_s = if on == state.genset_on {
            state.since_switch_s + dt_s
        } else {
            dt_s
        };
        let soe_shortfall_s =
            p.controller
                .soe_shortfall_after(self, state, rs.stored_after_j, speed_mps, dt_s);
        Some((
            powers,
            SeriesState {
                stored_j: rs.stored_after_j,
                genset_on: on,
                genset_level: level,
                since_switch_s,
                spin_up_left_s,
                spin_up_from,
                soe_shortfall_s,
            },
        ))
    }
}

impl Powertrain for Series {
    type State = SeriesState;

    /// The genset running at its slowest level: a standing start is made
    /// with the engine running. A start completes within its step
    /// ([`Series::genset_step`]), so within one of the test's half-second
    /// steps it would ask the storage for twice the cranking power of a
    /// cycle's 1 s step, more than a small NiMH pack gives (250 cells at
    /// 100 A, about 30 kW, against 40 kW): a limit of the step, not of the
    /// truck.
    fn launch_state(&self, state: &SeriesState) -> SeriesState {
        let slowest = self
            .genset
            .points
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.engine_speed_radps.total_cmp(&b.1.engine_speed_radps))
            .map_or(0, |(i, _)| i);
        SeriesState {
            genset_on: true,
            genset_level: slowest as u16,
            since_switch_s: f64::INFINITY,
            spin_up_left_s: 0.0,
            spin_up_from: 0,
            ..*state
        }
    }

    fn mass_kg(&self) -> f64 {
        Series::mass_kg(self)
    }

    fn reflected_inertia_kgm2(&self) -> f64 {
        // Motors turn with the wheels through a fixed ratio in top gear; the
        // low gear is for creeping and climbing, where inertia matters little.
        let p = &self.p;
        let ratio = p.axle_ratio * p.gearbox_ratios[p.gearbox_ratios.len() - 1];
        self.n_motors * p.motor.inertia_kgm2() * ratio * ratio
    }

    fn max_wheel_force_n(&self, state: &SeriesState, speed_mps: f64, dt_s: f64) -> f64 {
        let (dis_bus, _) = self.bus_limits(state, dt_s);
        let budget =
            self.max_genset_bus_w(state, dt_s) + dis_bus - self.p.electric_accessory_power_w;
        self.max_force_for_budget(speed_mps, budget)
    }

    fn sustained_wheel_force_n(&self, speed_mps: f64) -> f64 {
        self.max_force_for_budget(speed_mps, self.sustained_motor_budget_w())
    }

    /// The limits refuse most infeasible steps without the energy
    /// management; a step within them can still fail on the genset's
    /// decision (a start the storage cannot carry), so only the full step
    /// says yes.
    fn can_step(
        &self,
        state: &SeriesState,
        wheel_force_n: f64,
        speed_mps: f64,
        _accel_mps2: f64,
        dt_s: f64,
    ) -> bool {
        self.limits(
            state,
            &self.p.ress.at(state.stored_j, dt_s),
            wheel_force_n,
            speed_mps,
            dt_s,
        )
        .is_some()
            && self.step(state, wheel_force_n, speed_mps, dt_s).is_some()
    }

    fn step(
        &self,
        state: &SeriesState,
        wheel_force_n: f64,
        speed_mps: f64,
        dt_s: f64,
    ) -> Option<(StepPowers, SeriesState)> {
        self.step_deciding(
            state,
            wheel_force_n,
            speed_mps,
            dt_s,
            |demand, dis, chg, at| {
                self.p
                    .controller
                    .decide(self, state, at, demand, dis, chg, speed_mps, dt_s)
            },
        )
    }

    fn stored_energy_j(&self, state: &SeriesState) -> f64 {
        state.stored_j
    }

    fn soe(&self, state: &SeriesState) -> Option<f64> {
        Some(self.p.ress.soe(state.stored_j))
    }

    fn soe_limits(&self) -> Option<(f64, f64)> {
        Some(self.p.ress.soe_limits())
    }

    fn fuel_density_kgpm3(&self) -> f64 {
        self.p.engine.fuel_density_kgpm3()
    }

    fn fuel_per_stored_joule_kg(&self) -> f64 {
        self.fuel_per_stored_joule_kg
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::{ControllerKind, TruckSpec};

    /// The tables give what computing each decision as it comes gives, bit
    /// for bit, from every settled genset state.
    #[test]
    fn tabulated_decisions_are_the_computed_ones() {
        let spec: TruckSpec =
            toml::from_str(include_str!("../../examples/fmtv.toml")).expect("example parses");
        let engine = Engine::default_diesel();
        let vehicle = spec.vehicle(&engine).expect("vehicle");
        let pt = spec
            .series(&engine, &vehicle, ControllerKind::Ecms)
            .expect("series");
        // The acceleration tests' 0.5 s shares the 1 s spin-up's table.
        assert_eq!(pt.tables.len(), 1);
        let n = pt.levels();
        // Every step shorter than the spin-up time, 10 Hz's included (a
        // tenth of a second give or take an ulp), has a table.
        let tenth = 0.30000000000001137 - 0.2;
        for &dt in TABULATED_DT_S.iter().chain(&[0.1, tenth, 0.25]) {
            assert!(pt.table(dt).is_some());
            for from in 0..=n {
                let state = SeriesState {
                    stored_j: pt.initial_state(0.0).stored_j,
                    genset_on: from > 0,
                    genset_level: from.saturating_sub(1) as u16,
                    since_switch_s: 3.0,
                    spin_up_left_s: 0.0,
                    spin_up_from: 0,
                    soe_shortfall_s: 0.0,
                };
                let mut most = 0.0_f64;
                for i in 0..n {
                    let d = Decision::On(i);
                    // A start or a speed change at the rates of its own
                    // duration if the step is shorter.
                    let spin_up_s = pt.dynamics.params.spin_up_time_s;
                    let computed = if dt < spin_up_s && pt.spins_up(&state, i) {
                        pt.genset_step_inner::<true>(&state, d, spin_up_s)
                    } else {
                        pt.genset_step_inner::<true>(&state, d, dt)
                    };
                    assert_eq!(pt.genset_step(&state, d, dt), computed);
                    let net = computed.map(|g| g.net_bus_w());
                    assert_eq!(
                        pt.genset_net_w(&state, d, dt).map(f64::to_bits),
                        net.map(f64::to_bits)
                    );
                    let ramp = if pt.ramps(&state, i) {
                        computed.map_or(0.0, |g| g.ramp_fuel_rate_kgps)
                    } else {
                        0.0
                    };
                    assert_eq!(pt.ramp_fuel_kgps(&state, i, dt).to_bits(), ramp.to_bits());
                    most = most.max(net.unwrap_or(0.0));
                }
                assert_eq!(pt.max_genset_bus_w(&state, dt).to_bits(), most.to_bits());
            }
        }
        // A step length not tabulated is computed.
        assert!(pt.table(1.5).is_none());
    }
}
