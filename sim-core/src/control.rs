//! Energy management of the series hybrid: the ECMS of the paper's
//! equations (3), (10) and (18), and a thermostat baseline.
//!
//! At each step the controller picks the genset's operating point among the
//! levels of its best operating line (or off). The ECMS minimizes the engine's
//! fuel rate plus the equivalent fuel of the storage's power: a discharge is
//! charged at `1/η̄_rechg` (the fuel a future recharge will cost), a charge is
//! credited at `η̄_el,dis/η̄_fc,dis` (the fuel a future discharge will save),
//! each applied to the power that leaves or enters the store itself, which is
//! what `P_el/η_el,dis` and `η_el,chg·P_el` are. The mean efficiencies are
//! those of the paper's remark; they come from the design's own genset
//! optimum and storage path, so they need no tuning per design.
//!
//! Charge sustenance: the equivalence is scaled by a penalty that grows as
//! the state of energy (SOE) falls below its target and shrinks above it,
//! steeply near the window's limits. Its cost over a step is integrated over
//! the SOE the step moves through (evaluated at the mid-point, exact for the
//! linear part), so a single step cannot overshoot the target the way a
//! penalty frozen at the step's start would; a step shorter than the
//! genset's `spin_up_time_s` is judged over that time instead, so that the
//! decision does not depend on the sampling rate. The target falls with the
//! truck's kinetic energy, leaving room to recapture braking energy; a cycle
//! that ends at its starting speed therefore aims at its starting SOE.
//!
//! The target has a hysteresis: it sits higher while the genset runs and
//! lower while it rests (`soe_band_up`, `soe_band_down`), so the genset runs
//! in long bursts near its best point over a wide SOE swing, as the
//! dynamic-programming optimum does, instead of paying a start and a stop
//! for each small excursion about one target. A start's first step counts
//! the shaft's spin-up above its lowest speed as stored, not lost.

use crate::error::{ParamError, in_range, non_negative};
use crate::ress::{Ress, RessAt};
use crate::series::Series;

/// The choice of one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    Off,
    /// The genset at level `i` of its best operating line.
    On(usize),
}

impl EcmsParams {
    /// The SOE the ECMS aims at: its rest position, less room for the
    /// kinetic energy it expects to recover.
    fn target_soe(&self, ress: &Ress, speed_mps: f64, vehicle_mass_kg: f64) -> f64 {
        let (lo, hi) = ress.soe_limits();
        let rest = lo + self.rest_position * (hi - lo);
        let room = self.kinetic_share * 0.5 * vehicle_mass_kg * speed_mps * speed_mps
            / ress.max_stored_energy_j();
        // Never aim into the last tenth of the window at either end.
        (rest - room).clamp(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo))
    }
}

/// Parameters of the ECMS, as a vehicle file's `[ecms]` table gives them
/// (every field optional, defaulting to the values below).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EcmsParams {
    /// Ratio of energy recovered by braking to energy recharged by the
    /// genset that the designer expects (the paper's R̄_recov/rech).
    pub recovered_share: f64,
    /// Mean efficiency of the storage path (converter and storage) in either
    /// direction, η̄_el.
    pub storage_path_efficiency: f64,
    /// Slope of the penalty per half-window of SOE below the target.
    pub penalty_linear: f64,
    /// Cubic term that makes the penalty steep near the window's limits.
    pub penalty_cubic: f64,
    /// Share of the kinetic energy the target leaves room for.
    pub kinetic_share: f64,
    /// Where in the window the target sits when standing still (0 = bottom,
    /// 1 = top).
    pub rest_position: f64,
    /// Time over which a stop's loss of the shaft's kinetic energy is
    /// spread when the ECMS weighs stopping against running on, and a
    /// start's cost when it weighs a steady run at full demand, s.
    pub coast_horizon_s: f64,
    /// Share of the SOE window by which the target rises while the genset
    /// runs, so that once started it runs on until the SOE has swung up.
    pub soe_band_up: f64,
    /// Share of the SOE window by which the target falls while the genset
    /// rests, so that once stopped it stays off until the SOE has swung
    /// down. Smaller than `soe_band_up` by the sweep's choice: the storage's
    /// loss grows as its SOE (and so its voltage) falls.
    pub soe_band_down: f64,
    /// The adaptive part (A-ECMS), per second: the equivalence is scaled
    /// further by this gain times the time integral of the SOE's shortfall
    /// below its target (in half-windows), so that on a cycle that keeps
    /// drawing the storage down (or filling it) the factor drifts until the
    /// SOE holds its target on average, whatever the cycle. 0 turns it off.
    pub adapt_gain_per_s: f64,
    /// The most the adaptive part may add to or take from the penalty's
    /// scale: the integral stops growing there (anti-windup), so a long
    /// stretch the storage cannot follow (a climb, a stop) is not paid back
    /// for minutes after.
    pub adapt_limit: f64,
}

/// The defaults of `penalty_linear`, `penalty_cubic`, `kinetic_share`,
/// `rest_position`, `coast_horizon_s`, `soe_band_up`, `soe_band_down` and
/// `adapt_gain_per_s` are the set of `sim-core/examples/ecms_sweep.rs` with
/// the least worst-case excess fuel over the dynamic-programming optimum on
/// the tuning set of urban public cycles (UDDS-HDV, Manhattan, CBD truck,
/// EPA transient) among those that keep every one of them
/// charge-sustaining by SAE J2711 (net storage energy within 1 % of the
/// fuel energy), start the genset at most twice as often as the optimum and
/// give the same results at 10, 5, 2 and 1 Hz, on the example FMTV: one set
/// for every cycle, chosen once, and judged on a test set of five other
/// urban cycles in docs/validation.md. The adaptive part's best gains on
/// the tuning set made the starts depend on the sampling rate, so it is
/// off. `recovered_share` (0, an earlier sweep's choice),
/// `storage_path_efficiency` and `adapt_limit` are assumptions.
impl Default for EcmsParams {
    fn default() -> Self {
        Self {
            recovered_share: 0.0,
            storage_path_efficiency: 0.92,
            penalty_linear: 0.5,
            penalty_cubic: 4.0,
            kinetic_share: 0.5,
            rest_position: 0.8,
            coast_horizon_s: 10.0,
            soe_band_up: 0.25,
            soe_band_down: 0.05,
            adapt_gain_per_s: 0.0,
            adapt_limit: 0.5,
        }
    }
}

/// Parameters of the thermostat: the genset turns on at its best point when
/// the SOE falls below `on_position` of the window and off above
/// `off_position`.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ThermostatParams {
    pub on_position: f64,
    pub off_position: f64,
}

impl Default for ThermostatParams {
    fn default() -> Self {
        Self {
            on_position: 0.4,
            off_position: 0.8,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum Controller {
    Ecms(EcmsParams),
    Thermostat(ThermostatParams),
}

impl Controller {
    pub fn validate(&self) -> Result<(), ParamError> {
        match self {
            Controller::Ecms(e) => {
                non_negative("ecms.recovered_share", e.recovered_share)?;
                in_range(
                    "ecms.storage_path_efficiency",
                    e.storage_path_efficiency,
                    0.5,
                    1.0,
                )?;
                non_negative("ecms.penalty_linear", e.penalty_linear)?;
                non_negative("ecms.penalty_cubic", e.penalty_cubic)?;
                in_range("ecms.kinetic_share", e.kinetic_share, 0.0, 1.0)?;
                in_range("ecms.rest_position", e.rest_position, 0.0, 1.0)?;
                in_range("ecms.coast_horizon_s", e.coast_horizon_s, 0.0, 3600.0)?;
                in_range("ecms.soe_band_up", e.soe_band_up, 0.0, 0.4)?;
                in_range("ecms.soe_band_down", e.soe_band_down, 0.0, 0.4)?;
                in_range("ecms.adapt_gain_per_s", e.adapt_gain_per_s, 0.0, 1.0)?;
                in_range("ecms.adapt_limit", e.adapt_limit, 0.0, 1.0)?;
            }
            Controller::Thermostat(t) => {
                in_range("thermostat.on_position", t.on_position, 0.0, 1.0)?;
                in_range("thermostat.off_position", t.off_position, 0.0, 1.0)?;
                if t.off_position <= t.on_position {
                    return Err(ParamError::new(
                        "thermostat.off_position",
                        "must be above on_position",
                    ));
                }
            }
        }
        Ok(())
    }

    /// SOE the controller aims at, at a speed.
    pub fn target_soe(&self, ress: &Ress, speed_mps: f64, vehicle_mass_kg: f64) -> f64 {
        let (lo, hi) = ress.soe_limits();
        match self {
            Controller::Ecms(e) => e.target_soe(ress, speed_mps, vehicle_mass_kg),
            Controller::Thermostat(t) => lo + 0.5 * (t.on_position + t.off_position) * (hi - lo),
        }
    }

    /// The adaptive ECMS's integral of the SOE's shortfall after a step of
    /// `dt_s` from `state` that leaves `stored_after_j` in the storage: the
    /// shortfall below the target without its hysteresis (the bands are a
    /// swing the ECMS means to make), at the step's mid-point, times the
    /// step, so that it is the same integral at any sampling rate. Bounded
    /// where the adaptive part reaches its limit; 0 for the thermostat and
    /// an ECMS without adaptation, which compute nothing for it in the step
    /// loop.
    pub fn soe_shortfall_after(
        &self,
        pt: &Series,
        state: &crate::series::SeriesState,
        stored_after_j: f64,
        speed_mps: f64,
        dt_s: f64,
    ) -> f64 {
        match self {
            Controller::Ecms(e) if e.adapt_gain_per_s > 0.0 => {
                let ress = pt.ress();
                let (lo, hi) = ress.soe_limits();
                let target = e.target_soe(ress, speed_mps, pt.vehicle_mass_kg());
                let mid = 0.5 * (ress.soe(state.stored_j) + ress.soe(stored_after_j));
                let x = (target - mid) / (0.5 * (hi - lo));
                let bound = e.adapt_limit / e.adapt_gain_per_s;
                (state.soe_shortfall_s + x * dt_s).clamp(-bound, bound)
            }
            _ => 0.0,
        }
    }

    /// Picks the genset's level for a step with electric `demand_w` on the
    /// bus, given what the storage can give (`dis_bus_w`) and take
    /// (`chg_bus_w`) on the bus side.
    ///
    /// A level's output counts net of its transients (a start's cranking,
    /// the shaft's speed change), and the minimum on and off times hold
    /// unless the storage cannot cover the step without the switch: the
    /// physics of the step comes first.
    #[allow(clippy::too_many_arguments)]
    pub fn decide(
        &self,
        pt: &Series,
        state: &crate::series::SeriesState,
        ress_at: &RessAt,
        demand_w: f64,
        dis_bus_w: f64,
        chg_bus_w: f64,
        speed_mps: f64,
        dt_s: f64,
    ) -> Decision {
        let options = Options::new(pt, state, demand_w, dis_bus_w, chg_bus_w, dt_s);
        match self {
            Controller::Ecms(e) => ecms(e, pt, state, ress_at, demand_w, speed_mps, dt_s, &options),
            Controller::Thermostat(t) => {
                let ress = pt.ress();
                let (lo, hi) = ress.soe_limits();
                // The thresholds are judged at the middle of the step, on
                // the SOE the step would reach with the genset left as it
                // is (at its best point if running): judged at the step's
                // start, the genset switched up to a step late, past the
                // threshold by up to a step's swing, 0.04 of the window a
                // second here. At 1 Hz the storage then stood fuller when
                // braking came and sent more of it to the friction brakes
                // (0.56 MJ against 0.05 MJ at 10 Hz on the EPA phase 2
                // transient, 2 % more fuel for the same starts and end SOE).
                let best = pt.genset().best_point().electric_power_w;
                let bus = demand_w - if state.genset_on { best } else { 0.0 };
                let bus = bus.clamp(-chg_bus_w, dis_bus_w);
                let eta_dcdc = pt.params().dcdc_efficiency;
                let internal = if bus >= 0.0 {
                    bus / eta_dcdc
                } else {
                    bus * eta_dcdc
                };
                let soe =
                    ress.soe(state.stored_j) - 0.5 * internal * dt_s / ress.max_stored_energy_j();
                let on = if soe < lo + t.on_position * (hi - lo) {
                    true
                } else if soe > lo + t.off_position * (hi - lo) {
                    false
                } else {
                    state.genset_on
                };
                if !on && options.off {
                    return Decision::Off;
                }
                // On: the best point if the bus and storage allow it,
                // otherwise the nearest level that is feasible.
                options.nearest(best).map_or(Decision::Off, Decision::On)
            }
        }
    }
}

/// The decisions open in a step: which are feasible (the storage covers the
/// rest of the demand within its limits) and allowed by the minimum on and
/// off times, with each level's output net of its transients.
struct Options {
    off: bool,
    /// The least and the most the genset may give the bus, the storage
    /// covering the rest within its limits.
    need_w: f64,
    max_w: f64,
    /// Stopped: whether a start would be open with the motors drawing
    /// nothing, and the start that gives the bus most.
    could_start: bool,
    strongest: Option<usize>,
    /// Net bus power of each level, `NaN` where the level is not open.
    net_w: [f64; crate::series::GENSET_LEVELS],
    len: usize,
    /// The open levels lie in `open.0..open.1` (an empty range if none).
    open: (usize, usize),
}

impl Options {
    fn new(
        pt: &Series,
        state: &crate::series::SeriesState,
        demand_w: f64,
        dis_bus_w: f64,
        chg_bus_w: f64,
        dt_s: f64,
    ) -> Self {
        let points = pt.genset().points();
        // `need` is the least the genset must give.
        let need = demand_w - dis_bus_w;
        // Braking at the storage's charge limit, the motors' regeneration is
        // solved to that limit and the demand lands on `-chg_bus_w` give or
        // take a rounding (1e-13 to 1e-11 W): judged exactly, staying off was
        // then infeasible, and the controller started the genset to sink the
        // ulps into its cranking, a start and its fuel for nothing, once per
        // step at the limit (4 of the thermostat's 16 starts on the UDDS HDV
        // at 1 Hz, 16 of its 32 at 10 Hz). The slack, 1e-12 of the powers at
        // stake, is far below the 1e-9 margin the bus limits keep from the
        // storage's own, so the storage still takes what is decided.
        let slack = 1e-12 * (demand_w.abs() + dis_bus_w.abs() + chg_bus_w.abs());
        let feasible = |p: f64| p >= need - slack && p <= demand_w + chg_bus_w + slack;
        let may_switch = pt.may_switch(state);
        let mut net_w = [f64::NAN; crate::series::GENSET_LEVELS];
        let mut any_on = false;
        let mut strongest: Option<(usize, f64)> = None;
        // A level the engine cannot reach within the step is not open; a
        // tabulated row says which range of levels can be, and the loop
        // skips the rest, whose output would be `NaN`.
        let row = pt.genset_row(state, dt_s);
        let (first, last) = row.as_ref().map_or((0, points.len()), |r| r.reach);
        let (mut open_first, mut open_last) = (last, first);
        for (i, slot) in net_w.iter_mut().enumerate().take(last).skip(first) {
            let net = match &row {
                Some(r) => (!r.net_w[i].is_nan()).then_some(r.net_w[i]),
                None => pt.genset_net_w(state, Decision::On(i), dt_s),
            };
            if let Some(net) = net {
                if strongest.is_none_or(|s| net > s.1) {
                    strongest = Some((i, net));
                }
                if feasible(net) {
                    *slot = net;
                    any_on = true;
                    open_first = open_first.min(i);
                    open_last = i + 1;
                }
            }
        }
        let could_start = !state.genset_on
            && may_switch
            && strongest.is_some_and(|s| s.1 + dis_bus_w >= pt.params().electric_accessory_power_w);
        let off_feasible = feasible(0.0);
        let (off, keep_on) = if state.genset_on {
            // Stopping early is allowed only if no level is feasible.
            (off_feasible && (may_switch || !any_on), true)
        } else {
            // Starting early is allowed only if staying off is not.
            (off_feasible, may_switch || !off_feasible)
        };
        if !keep_on || !any_on {
            net_w = [f64::NAN; crate::series::GENSET_LEVELS];
            (open_first, open_last) = (0, 0);
        }
        Self {
            off,
            need_w: need,
            max_w: demand_w + chg_bus_w,
            could_start,
            strongest: strongest.map(|s| s.0),
            net_w,
            len: points.len(),
            open: (open_first, open_last),
        }
    }

    /// Open levels with their net bus power.
    fn levels(&self) -> impl Iterator<Item = (usize, f64)> + '_ {
        self.net_w[..self.len]
            .iter()
            .enumerate()
            .filter(|(_, p)| !p.is_nan())
            .map(|(i, p)| (i, *p))
    }

    /// The open level whose net output is nearest `target_w`.
    fn nearest(&self, target_w: f64) -> Option<usize> {
        self.levels()
            .min_by(|a, b| (a.1 - target_w).abs().total_cmp(&(b.1 - target_w).abs()))
            .map(|(i, _)| i)
    }
}

fn nearest_level(points: &[crate::series::GensetPoint], target_w: f64) -> Option<usize> {
    points
        .iter()
        .enumerate()
        .min_by(|a, b| {
            (a.1.electric_power_w - target_w)
                .abs()
                .total_cmp(&(b.1.electric_power_w - target_w).abs())
        })
        .map(|(i, _)| i)
}

/// Share of what the storage can give the bus beyond which the motors'
/// demand counts as full for the ECMS's start rule (see [`ecms`]): 90 %, an
/// assumption that leaves the cycles' ordinary accelerations to the
/// step-by-step choice.
const FULL_DEMAND_SHARE: f64 = 0.9;

#[allow(clippy::too_many_arguments)]
fn ecms(
    e: &EcmsParams,
    pt: &Series,
    state: &crate::series::SeriesState,
    ress_at: &RessAt,
    demand_w: f64,
    speed_mps: f64,
    dt_s: f64,
    options: &Options,
) -> Decision {
    let ress = pt.ress();
    let eta_dcdc = pt.params().dcdc_efficiency;
    let lhv = pt.params().engine.fuel_lhv_jpkg();
    let eta_fc = pt.genset().best_efficiency();
    let eta_el = e.storage_path_efficiency;
    // Equations (10) and (18) with the mean efficiencies of the remark.
    let s_dis = 1.0 / (eta_fc * eta_el * (1.0 + e.recovered_share));
    let s_chg = eta_el / eta_fc;
    // Charging from the genset only to discharge later loses the storage
    // path twice, so with the bare factors the ECMS would hold the SOE below
    // its target until the penalty made up for that round trip. Scaling the
    // penalty by 1/η̄_el² puts the point where charging from the genset at
    // its best point breaks even exactly at the target.
    let neutral = 1.0 / (eta_el * eta_el);
    let (lo, hi) = ress.soe_limits();
    let half = 0.5 * (hi - lo);
    let mass = pt.vehicle_mass_kg();
    // The hysteresis of the target: running, the genset aims above it and
    // so runs on at its efficient points until the SOE has swung up;
    // resting, it aims below it and stays off until the SOE has swung down.
    // A start and a stop are then paid once per swing rather than once per
    // small excursion about a single target.
    let band = if state.genset_on {
        e.soe_band_up
    } else {
        -e.soe_band_down
    };
    let target = (e.target_soe(ress, speed_mps, mass) + band * (hi - lo)).clamp(lo, hi);
    let e_max = ress.max_stored_energy_j();
    let soe0 = ress.soe(state.stored_j);
    // The storage's loss is nearly quadratic in its power: one probe per
    // direction gives the coefficient, instead of solving it per candidate.
    let (k_dis, k_chg) = ress.loss_coefficients_at(ress_at);
    // The cost of a decision, evaluated for every level of every step: the
    // divisions are taken out of it.
    let inv_eta_dcdc = 1.0 / eta_dcdc;
    let x0 = (target - soe0) / half;
    // The penalty is integrated over the step, or over
    // `genset.spin_up_time_s` if the step is shorter: the time a start or a
    // speed change holds, and the public cycles' step. Over the step alone,
    // the same state and demand were judged differently at every sampling
    // rate; a knife-edge start just before a braking on Manhattan came and
    // went with the rate (charge-corrected fuel 1.71 % apart between 5 and
    // 1 Hz, 1.09 % with the fixed horizon).
    let horizon_s = dt_s.max(pt.dynamics().params.spin_up_time_s);
    let x_per_internal = 0.5 * horizon_s / (e_max * half);
    let (s_dis_kg, s_chg_kg) = (s_dis / lhv, s_chg / lhv);
    // The adaptive part: the equivalence the SOE's history says this cycle
    // needs, on top of the penalty's answer to where the SOE is now.
    let adapted = 1.0 + e.adapt_gain_per_s * state.soe_shortfall_s;
    let cost = |genset_w: f64, fuel_kgps: f64| -> f64 {
        let bus = demand_w - genset_w;
        let term = if bus >= 0.0 {
            bus * inv_eta_dcdc
        } else {
            bus * eta_dcdc
        };
        let internal = term + term * term * if term >= 0.0 { k_dis } else { k_chg };
        let x = x0 + internal * x_per_internal;
        let penalty =
            neutral * (adapted + e.penalty_linear * x + e.penalty_cubic * x * x * x).max(0.0);
        let s = if internal >= 0.0 { s_dis_kg } else { s_chg_kg };
        fuel_kgps + s * penalty * internal
    };
    let points = pt.genset().points();
    let mut best = (Decision::Off, f64::INFINITY);
    let mut best_on = (0, f64::INFINITY);
    if options.off {
        // A stop lets the shaft coast down, losing its kinetic energy: the
        // fuel that energy cost at the genset's best point is the price of
        // stopping now rather than after slowing the shaft through the
        // generator. This is what makes the ECMS slow down before it stops.
        let coast_kgps = if state.genset_on {
            let w = points[state.genset_level as usize].engine_speed_radps;
            pt.dynamics().kinetic_j(w) / (eta_fc * lhv * e.coast_horizon_s.max(dt_s))
        } else {
            0.0
        };
        best = (Decision::Off, cost(0.0, 0.0) + coast_kgps);
    }
    // A start burns its fuel to fire over its duration (this step, or
    // `genset.spin_up_time_s` if that is longer: the step pays its share);
    // its cranking and the spin-up to idle are in the level's net output.
    // A speed-up beyond that burns the fuel of the engine's extra torque,
    // counted here, or, past full load, takes from the generator, which the
    // net output shows.
    let start_fuel_kgps = if state.genset_on {
        0.0
    } else {
        pt.dynamics().params.start_fuel_kg / horizon_s
    };
    let row = pt.genset_row(state, dt_s);
    // A start's spin-up draws the shaft's kinetic energy from the bus in its
    // first step, but only the part at the lowest speed of the line (the
    // bottom level's) is lost: the ECMS slows the shaft through the
    // generator before it stops, and gets the rest back. That part is a
    // store, like the storage's, so it counts as bus power here; judged
    // with all of it as a loss a start looked dearer than it is, and the
    // ECMS started late into each acceleration, after drawing the storage
    // down at its highest currents.
    let n = points.len();
    let (open_first, open_last) = options.open;
    let fuel_kgps = pt.level_fuel_kgps();
    let mut ramp_buf = [0.0; crate::series::GENSET_LEVELS];
    let mut spin_buf = [0.0; crate::series::GENSET_LEVELS];
    let (ramp, spin_up_w) = match &row {
        Some(r) => (r.ramp_fuel_kgps, r.spin_up_w),
        None => {
            let spin_up_j = pt.level_spin_up_j();
            for i in open_first..open_last {
                ramp_buf[i] = pt.ramp_fuel_kgps(state, i, dt_s);
                spin_buf[i] = spin_up_j[i] / horizon_s;
            }
            (&ramp_buf[..n], &spin_buf[..n])
        }
    };
    // Every open level's cost, in a loop without branches that the
    // compiler can vectorize; a level within the range that is not open
    // has a `NaN` output, hence a `NaN` cost, which no comparison below
    // picks.
    let mut costs = [f64::NAN; crate::series::GENSET_LEVELS];
    let starting = !state.genset_on;
    for i in open_first..open_last {
        let spun_up_w = if starting { spin_up_w[i] } else { 0.0 };
        costs[i] = cost(
            options.net_w[i] + spun_up_w,
            fuel_kgps[i] + ramp[i] + start_fuel_kgps,
        );
    }
    for (i, &c) in costs.iter().enumerate().take(open_last).skip(open_first) {
        if c < best_on.1 {
            best_on = (i, c);
        }
    }
    if best_on.1 < best.1 {
        best = (Decision::On(best_on.0), best_on.1);
    }
    // Stopped, a start pays in its own step (cranking, spin-up, fuel to
    // fire) for what running gains in later ones. Judged by its first step
    // alone it looks worst when the motors take (nearly) all the storage
    // gives, which is when the genset is needed most: at full demand the
    // ECMS would never start. There, and only there, the ECMS also weighs
    // running steadily at each level against staying off, the start's cost
    // spread over the horizon. If running wins, it starts; if no start is
    // open only because traction takes the storage's power, it asks for
    // the start anyway, a step that is not deliverable, so that the drive
    // loop gives up the traction the start needs, as a supervisory
    // controller cranking the engine does.
    let dis_bus_w = demand_w - options.need_w;
    let storage_bound = demand_w >= FULL_DEMAND_SHARE * dis_bus_w;
    if !state.genset_on && best.0 == Decision::Off && storage_bound && options.could_start {
        let per_bus_joule = s_dis / lhv;
        let horizon_s = e.coast_horizon_s.max(dt_s);
        let steady = points
            .iter()
            .filter(|p| p.electric_power_w >= options.need_w && p.electric_power_w <= options.max_w)
            .map(|p| {
                cost(p.electric_power_w, p.fuel_rate_kgps)
                    + pt.dynamics()
                        .start_cost_kg(p.engine_speed_radps, per_bus_joule)
                        / horizon_s
            })
            .fold(f64::INFINITY, f64::min);
        if steady < best.1 {
            if best_on.1.is_finite() {
                return Decision::On(best_on.0);
            }
            if let Some(i) = options.strongest {
                return Decision::On(i);
            }
        }
    }
    if best.1.is_finite() {
        return best.0;
    }
    // Nothing is feasible only when the demand was admitted at the margin;
    // the level nearest the need is the closest the bus can come.
    nearest_level(points, demand_w).map_or(Decision::Off, Decision::On)
}
