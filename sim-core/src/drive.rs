//! The drive loop: the vehicle-load block stepping a powertrain over a
//! cycle, with the forward-facing path that saturates the trace when the
//! powertrain or the ground cannot deliver the force (the paper's Fig. 5),
//! and the ledger and metrics of a driving-cycle test.
//!
//! Each step goes from the achieved speed toward the demanded one at
//! constant acceleration. If the force that needs is beyond the ground's
//! traction limit or the powertrain's maximum, the step accelerates at what
//! the limit allows instead, and the shortfall is kept as speed error: a
//! result, never an error.

use crate::cycle::Cycle;
use crate::powertrain::{Powertrain, StepPowers};
use crate::terrain::GroundContact;
use crate::vehicle::Vehicle;

/// What the search for a saturated step's speed found, from which the next
/// step's search starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SaturatedSearch {
    /// The end speed less the root of the force margin: zero to within the
    /// tolerance where the force limit bounds the step, below it where the
    /// powertrain's own decisions do.
    pub below_limit_root_mps: f64,
    /// How fast the force margin falls with the end speed there, N per m/s
    /// (negative): the secant's last slope.
    pub margin_slope_n_per_mps: f64,
}

/// One step of the forward path.
#[derive(Debug, Clone, Copy)]
pub struct Advance<S> {
    pub speed_next_mps: f64,
    /// Force delivered at the wheels (negative: held back by brakes or
    /// regeneration).
    pub wheel_force_n: f64,
    /// The limit that bounded the step if it was saturated (the force the
    /// powertrain and the ground give at the speed the wheels turn at when
    /// the step ends at the speed it reached, to within the search's
    /// tolerance of that speed), else the force.
    pub force_limit_n: f64,
    pub saturated: bool,
    /// Of a saturated step that moved, what the search for its speed
    /// found (see [`SaturationMemory`]); `None` otherwise.
    pub search: Option<SaturatedSearch>,
    pub powers: StepPowers,
    pub state: S,
}

/// Everything the forward path needs that stays fixed over a step.
pub struct StepContext<'a> {
    pub vehicle: &'a Vehicle,
    pub mass_kg: f64,
    pub equivalent_mass_kg: f64,
    pub grade: f64,
    pub contact: GroundContact,
}

impl StepContext<'_> {
    fn force_n(&self, v0: f64, v1: f64, dt_s: f64) -> f64 {
        self.vehicle
            .road_load(
                self.mass_kg,
                self.equivalent_mass_kg,
                0.5 * (v0 + v1),
                (v1 - v0) / dt_s,
                self.grade,
                &self.contact,
            )
            .tractive_force_n
    }

    /// The ground cannot give the thrust that moving off takes: grade and
    /// motion resistance at a standstill exceed the thrust at 100 % slip.
    fn stuck(&self) -> bool {
        let load = self.vehicle.road_load(
            self.mass_kg,
            self.equivalent_mass_kg,
            0.0,
            0.0,
            self.grade,
            &self.contact,
        );
        self.traction_limit_n() <= load.grade_force_n + self.contact.motion_resistance_n
    }

    /// The most thrust the ground gives: on soil, Janosi-Hanamoto thrust at
    /// 100 % slip, which is below the Mohr-Coulomb limit.
    fn traction_limit_n(&self) -> f64 {
        self.contact.thrust_limit_n()
    }
}

/// Highest wheel slip the drive loop accepts: the wheels' peripheral speed
/// `v/(1 − i)` grows without bound as the slip nears 1, and past 98 % no
/// powertrain turns fast enough anyway.
pub const MAX_SLIP: f64 = 0.98;

/// What a step to an end speed asks of the powertrain.
struct Demand {
    force_n: f64,
    mean_speed_mps: f64,
    /// The speed the powertrain turns the wheels at: on soil they slip to
    /// develop the thrust (Janosi-Hanamoto) and turn at `v/(1 − i)`, and
    /// the difference is slip loss.
    wheel_speed_mps: f64,
    slip: f64,
}

/// The demand of a step from `v0_mps` to `v1_mps`, or `None` when the
/// ground cannot carry its force.
fn demand(ctx: &StepContext<'_>, v0_mps: f64, v1_mps: f64, dt_s: f64) -> Option<Demand> {
    let f = ctx.force_n(v0_mps, v1_mps, dt_s);
    if f > 0.0 && f > ctx.traction_limit_n() {
        return None;
    }
    let v_mean = 0.5 * (v0_mps + v1_mps);
    let slip = ctx.contact.slip_for_thrust(f)?;
    if slip > MAX_SLIP {
        return None;
    }
    Some(Demand {
        force_n: f,
        mean_speed_mps: v_mean,
        wheel_speed_mps: v_mean / (1.0 - slip),
        slip,
    })
}

/// One trial of the forward path: the step from `v0_mps` to exactly
/// `v1_mps` at constant acceleration, solved (the wheel force, the power
/// flows with the slip loss, the state after), or `None` if the ground or
/// the powertrain cannot deliver it. A saturated step of [`advance`] ends
/// at the highest `v1_mps` this delivers.
pub fn try_step<P: Powertrain>(
    pt: &P,
    ctx: &StepContext<'_>,
    state: &P::State,
    v0_mps: f64,
    v1_mps: f64,
    dt_s: f64,
) -> Option<(f64, StepPowers, P::State)> {
    let d = demand(ctx, v0_mps, v1_mps, dt_s)?;
    let (mut powers, next) = pt.step_accelerating(
        state,
        d.force_n,
        d.wheel_speed_mps,
        (v1_mps - v0_mps) / dt_s,
        dt_s,
    )?;
    if d.slip > 0.0 {
        let loss = d.force_n * (d.wheel_speed_mps - d.mean_speed_mps).max(0.0);
        powers.slip_loss_w = loss;
        powers.wheel_power_w -= loss;
    }
    Some((d.force_n, powers, next))
}

/// Moves the truck from `v0_mps` toward `v_demand_mps` over `dt_s`.
pub fn advance<P: Powertrain>(
    pt: &P,
    ctx: &StepContext<'_>,
    state: &P::State,
    v0_mps: f64,
    v_demand_mps: f64,
    dt_s: f64,
) -> Advance<P::State> {
    advance_from(
        pt,
        ctx,
        state,
        v0_mps,
        v_demand_mps,
        dt_s,
        &SaturationMemory::default(),
    )
}

/// [`advance`] knowing what the saturated steps just before it did: in a
/// run of saturated steps (an acceleration test, a climb) each step's
/// answer is close to the last one's, which saves the search for the
/// saturated speed most of its work. The answer is the same boundary
/// either way, to within [`SATURATED_SPEED_TOL_MPS`]; the caller passes
/// each step to [`SaturationMemory::record`].
pub fn advance_from<P: Powertrain>(
    pt: &P,
    ctx: &StepContext<'_>,
    state: &P::State,
    v0_mps: f64,
    v_demand_mps: f64,
    dt_s: f64,
    memory: &SaturationMemory,
) -> Advance<P::State> {
    let force = ctx.force_n(v0_mps, v_demand_mps, dt_s);
    let attempt = |v1: f64| try_step(pt, ctx, state, v0_mps, v1, dt_s);
    if let Some((f, powers, next)) = attempt(v_demand_mps) {
        return Advance {
            speed_next_mps: v_demand_mps,
            wheel_force_n: f,
            force_limit_n: f,
            saturated: false,
            search: None,
            powers,
            state: next,
        };
    }
    // The step is saturated: find the highest end speed it can deliver.
    // Feasibility falls as the trial end speed rises (the force it asks
    // grows by the equivalent mass over the step, about 10^5 N per m/s,
    // while the limit falls or holds), so the answer is a boundary, found
    // to within `SATURATED_SPEED_TOL_MPS` from the feasible side.
    let (root, limit_n, slope) = limit_root_mps(pt, ctx, state, v0_mps, v_demand_mps, dt_s, memory);
    let guess = root + memory.predicted_below_root_mps();
    let feasible = |v1: f64| {
        demand(ctx, v0_mps, v1, dt_s).is_some_and(|d| {
            pt.can_step(
                state,
                d.force_n,
                d.wheel_speed_mps,
                (v1 - v0_mps) / dt_s,
                dt_s,
            )
        })
    };
    match bracket_feasible(guess, v_demand_mps, attempt, feasible) {
        Some((v1, (f, powers, next))) => Advance {
            speed_next_mps: v1,
            wheel_force_n: f,
            // The secant's limit is the one at the step's end speed when
            // the step ended at the root; where something else bound it (a
            // decision, or the motors' top speed as the wheels slip) the
            // limit is asked again there.
            force_limit_n: if (v1 - root).abs() <= SATURATED_SPEED_TOL_MPS {
                limit_n
            } else {
                let v_wheel = demand(ctx, v0_mps, v1, dt_s).map_or(v1, |d| d.wheel_speed_mps);
                pt.max_wheel_force_n(state, v_wheel, dt_s)
                    .min(ctx.traction_limit_n())
            },
            saturated: v1 < v_demand_mps || force > f,
            search: Some(SaturatedSearch {
                below_limit_root_mps: v1 - root,
                margin_slope_n_per_mps: slope,
            }),
            powers,
            state: next,
        },
        None => {
            // The truck cannot even hold its place under power (it stands on
            // a grade beyond its reach, or is bogged down): it stops and
            // its brakes hold it, with the powertrain idling.
            let (powers, next) = pt
                .step(state, 0.0, 0.0, dt_s)
                .unwrap_or((StepPowers::default(), *state));
            Advance {
                speed_next_mps: 0.0,
                wheel_force_n: 0.0,
                force_limit_n: limit_n,
                saturated: true,
                search: None,
                powers,
                state: next,
            }
        }
    }
}

/// What the saturated steps just before a step did, for
/// [`advance_from`]'s first guesses: the speed the last two gained and
/// what their searches found.
#[derive(Debug, Clone, Copy, Default)]
pub struct SaturationMemory {
    last: Option<(f64, SaturatedSearch)>,
    before: Option<(f64, SaturatedSearch)>,
}

impl SaturationMemory {
    /// Remembers a step taken from `v0_mps`; a step that was not saturated
    /// ends the run, and the memory with it.
    pub fn record<S>(&mut self, v0_mps: f64, step: &Advance<S>) {
        match step.search {
            Some(search) if step.saturated => {
                self.before = self.last;
                self.last = Some((step.speed_next_mps - v0_mps, search));
            }
            _ => *self = Self::default(),
        }
    }

    /// The speed the last saturated step gained.
    fn last_gain_mps(&self) -> Option<f64> {
        self.last.map(|(gain, _)| gain)
    }

    /// The last step's margin slope, a better first Newton step than the
    /// equivalent mass alone: the limit's own fall with speed is in it.
    fn last_slope_n_per_mps(&self) -> Option<f64> {
        self.last
            .map(|(_, s)| s.margin_slope_n_per_mps)
            .filter(|s| *s < 0.0)
    }

    /// Where the next step should end against its force limit's root: the
    /// last two steps' offsets extrapolated. Offsets within the tolerance
    /// are the search's own scatter about a step bound by the limit, and
    /// predict the root itself.
    fn predicted_below_root_mps(&self) -> f64 {
        let predicted = match (self.last, self.before) {
            (Some((_, last)), Some((_, before))) => {
                2.0 * last.below_limit_root_mps - before.below_limit_root_mps
            }
            (Some((_, last)), None) => last.below_limit_root_mps,
            _ => 0.0,
        };
        if predicted.abs() < SATURATED_SPEED_TOL_MPS {
            0.0
        } else {
            predicted
        }
    }
}

/// How close a saturated step's end speed comes to the highest end speed
/// the step can deliver: never above it, and at most this below it. A
/// micrometre per second changes the distance of a 0.1 s step by 0.1 µm
/// and a 0-50 mph time by well under a microsecond; rounding in the
/// powertrains' own solvers (their torque bisections) is far finer still,
/// so the boundary is the powertrain's and not the search's.
pub const SATURATED_SPEED_TOL_MPS: f64 = 1e-6;

/// The end speed at which the force a step asks meets the force the
/// powertrain and the ground can give, that force, and the margin's slope
/// there: the root of the
/// force margin, by the secant method from the speed the last saturated
/// step gained (or from a Newton step off the demanded speed), clamped to
/// `[0, v_demand_mps]`. The margin counts what
/// the feasibility check counts: the wheels turn at the slipping speed on
/// soil, a locked engine's inertia takes its share of the force, and the
/// ground limits the thrust. It is only a guess for
/// [`bracket_feasible`], which decides by the step itself; a powertrain
/// whose feasibility differs from its force limit (a genset start the
/// storage cannot carry) costs more checks, not a wrong answer.
fn limit_root_mps<P: Powertrain>(
    pt: &P,
    ctx: &StepContext<'_>,
    state: &P::State,
    v0_mps: f64,
    v_demand_mps: f64,
    dt_s: f64,
    memory: &SaturationMemory,
) -> (f64, f64, f64) {
    let traction = ctx.traction_limit_n();
    let r2 = ctx.vehicle.wheel_radius_m().powi(2);
    let margin = |v1: f64| -> (f64, f64, f64) {
        let f = ctx.force_n(v0_mps, v1, dt_s);
        let v_mean = 0.5 * (v0_mps + v1);
        let v_wheel = match ctx.contact.slip_for_thrust(f) {
            Some(slip) if slip < 1.0 => v_mean / (1.0 - slip),
            _ => v_mean,
        };
        let (force_pt, inertia) = pt.max_wheel_force_and_inertia(state, v_wheel, dt_s);
        let accel = (v1 - v0_mps) / dt_s;
        let held = (force_pt - inertia / r2 * accel.max(0.0)).min(traction);
        // The margin's slope is dominated by the equivalent mass over the
        // step; the inertia adds to it where the engine is locked.
        let slope = (ctx.equivalent_mass_kg + inertia / r2) / dt_s;
        (held - f, slope, force_pt.min(traction))
    };
    let clamp = |v: f64| v.clamp(0.0, v_demand_mps);
    let mut x0 = clamp(memory.last_gain_mps().map_or(v_demand_mps, |g| v0_mps + g));
    let (mut h0, slope0, mut limit_n) = margin(x0);
    let mut secant = memory.last_slope_n_per_mps().unwrap_or(-slope0);
    let mut x1 = clamp(x0 - h0 / secant);
    // The margin is smooth between the kinks of the limit (a gear change,
    // the motor's corner speed), so a few secant steps settle it far below
    // the tolerance; the iteration cap only bounds the cost at a kink.
    for _ in 0..6 {
        if (x1 - x0).abs() <= 0.05 * SATURATED_SPEED_TOL_MPS {
            break;
        }
        let (h1, slope1, limit1) = margin(x1);
        limit_n = limit1;
        let chord = (h1 - h0) / (x1 - x0);
        // A margin that does not fall (a kink, or a limit that jumps) has
        // no secant root to trust: step by the dominant slope instead.
        secant = if chord < 0.0 { chord } else { -slope1 };
        let step = -h1 / secant;
        (x0, h0) = (x1, h1);
        x1 = clamp(x1 + step);
    }
    (x1, limit_n, secant)
}

/// The highest end speed in `[0, v_infeasible_mps)` whose step `solve`
/// delivers, to within [`SATURATED_SPEED_TOL_MPS`], with the solved step;
/// `None` if not even standing still can be delivered. Starts just below
/// `guess` and widens the bracket from there by doubling steps until it
/// holds the boundary, then bisects: two checks when the guess is good, a
/// few dozen at worst. Speeds above the guess, expected to fail, ask the
/// cheaper `feasible` (exactly whether `solve` succeeds); the others solve,
/// so that the step finally taken need not be solved again. Assumes, like
/// any bisection, that feasibility falls as the speed rises; a speed it
/// returns is always one `solve` delivered.
fn bracket_feasible<R>(
    guess: f64,
    v_infeasible_mps: f64,
    solve: impl Fn(f64) -> Option<R>,
    feasible: impl Fn(f64) -> bool,
) -> Option<(f64, R)> {
    let tol = SATURATED_SPEED_TOL_MPS;
    let mut hi = v_infeasible_mps;
    // Just inside the guess, so that a guess on the boundary itself is
    // bracketed by the first two checks.
    let first = (guess - 0.25 * tol).clamp(0.0, hi);
    let mut step = 0.5 * tol;
    let mut lo: (f64, Option<R>) = match (first < hi).then(|| solve(first)).flatten() {
        Some(r) => {
            let mut lo = (first, Some(r));
            loop {
                let x = lo.0 + step;
                if x >= hi {
                    break;
                }
                if feasible(x) {
                    lo = (x, None);
                    step *= 2.0;
                } else {
                    hi = x;
                    break;
                }
            }
            lo
        }
        None => {
            hi = hi.min(first);
            loop {
                let x = (hi - step).max(0.0);
                if let Some(r) = solve(x) {
                    break (x, Some(r));
                }
                if x <= 0.0 {
                    return None;
                }
                hi = x;
                step *= 2.0;
            }
        }
    };
    while hi - lo.0 > tol {
        let mid = 0.5 * (lo.0 + hi);
        match solve(mid) {
            Some(r) => lo = (mid, Some(r)),
            None => hi = mid,
        }
    }
    let (v, r) = lo;
    match r {
        Some(r) => Some((v, r)),
        None => solve(v).map(|r| (v, r)),
    }
}

/// Energy over a cycle, J, by where it went.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Ledger {
    pub fuel_j: f64,
    /// Fall of the stored RESS energy from start to end.
    pub stored_decrease_j: f64,
    pub wheel_j: f64,
    pub brake_j: f64,
    pub engine_loss_j: f64,
    pub converter_loss_j: f64,
    pub driveline_loss_j: f64,
    pub generator_loss_j: f64,
    pub motor_loss_j: f64,
    pub inverter_loss_j: f64,
    pub dcdc_loss_j: f64,
    pub ress_loss_j: f64,
    pub accessory_j: f64,
    // Engine inertia and wheel slip.
    /// Net energy put into the engine's rotating parts (near zero from
    /// idle to idle).
    pub engine_inertia_j: f64,
    /// Energy lost in wheel slip on soil.
    pub slip_loss_j: f64,
    // Genset transients (see `crate::genset`).
    /// Rise of the genset shaft's kinetic energy from start to end: a store.
    pub genset_kinetic_increase_j: f64,
    /// Cranking, fuel to fire starts and coast-downs after stops.
    pub genset_transient_loss_j: f64,
}

impl Ledger {
    fn add(&mut self, p: &StepPowers, dt_s: f64) {
        self.fuel_j += p.fuel_power_w * dt_s;
        self.stored_decrease_j += p.stored_decrease_w * dt_s;
        self.wheel_j += p.wheel_power_w * dt_s;
        self.brake_j += p.brake_power_w * dt_s;
        self.engine_loss_j += p.engine_loss_w * dt_s;
        self.converter_loss_j += p.converter_loss_w * dt_s;
        self.driveline_loss_j += p.driveline_loss_w * dt_s;
        self.generator_loss_j += p.generator_loss_w * dt_s;
        self.motor_loss_j += p.motor_loss_w * dt_s;
        self.inverter_loss_j += p.inverter_loss_w * dt_s;
        self.dcdc_loss_j += p.dcdc_loss_w * dt_s;
        self.ress_loss_j += p.ress_loss_w * dt_s;
        self.accessory_j += p.accessory_power_w * dt_s;
        self.engine_inertia_j += p.engine_inertia_w * dt_s;
        self.slip_loss_j += p.slip_loss_w * dt_s;
        self.genset_kinetic_increase_j += p.genset_kinetic_increase_w * dt_s;
        self.genset_transient_loss_j += p.genset_transient_loss_w * dt_s;
    }

    /// Sources minus sinks: zero when every joule is accounted for.
    pub fn residual_j(&self) -> f64 {
        self.fuel_j + self.stored_decrease_j
            - (self.wheel_j
                + self.brake_j
                + self.engine_loss_j
                + self.converter_loss_j
                + self.driveline_loss_j
                + self.generator_loss_j
                + self.motor_loss_j
                + self.inverter_loss_j
                + self.dcdc_loss_j
                + self.ress_loss_j
                + self.accessory_j
                + self.engine_inertia_j
                + self.slip_loss_j
                + self.genset_kinetic_increase_j
                + self.genset_transient_loss_j)
    }
}

/// The metrics of a driving-cycle test, in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleMetrics {
    pub duration_s: f64,
    pub distance_m: f64,
    pub demanded_distance_m: f64,
    pub fuel_kg: f64,
    pub fuel_volume_m3: f64,
    /// Raw fuel rate, ignoring any net change of stored energy.
    pub fuel_rate_m3ps: f64,
    /// Energy the wheels had to shed over the energy they delivered, %: what
    /// the cycle offers for recovery.
    pub recovery_potential_pct: f64,
    pub max_speed_error_mps: f64,
    pub rms_speed_error_mps: f64,
    /// Shortfall of the achieved distance, % of the demanded.
    pub distance_error_pct: f64,
    /// Share of steps that were saturated, %.
    pub saturated_time_pct: f64,
    // Slip on soil.
    /// Share of the time the truck stood immobilized, %: it needed thrust
    /// to move and no slip gave enough (or it was sunk past the model's
    /// limit).
    pub immobilized_time_pct: f64,
    pub powertrain_mass_kg: f64,
    pub powertrain_mass_increase_kg: f64,
    pub hybrid: Option<HybridMetrics>,
}

/// The extra metrics of a series hybrid on a driving cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct HybridMetrics {
    /// Stored energy at the start minus at the end.
    pub net_electricity_j: f64,
    /// Fuel plus the fuel that would restore the net electricity.
    pub equivalent_fuel_kg: f64,
    pub equivalent_fuel_volume_m3: f64,
    pub equivalent_fuel_rate_m3ps: f64,
    /// Energy the motors returned to the bus over the energy the wheels had
    /// to shed, %.
    pub recovered_pct: f64,
    /// Span of SOE used over the allowed window, %.
    pub soe_range_used_pct: f64,
    pub soe_initial: f64,
    pub soe_final: f64,
    /// Traction-motor thermal stress factor: losses at the actual operating
    /// points over losses at rated torque at the same speeds.
    pub tmtsf: f64,
    pub motor_over_rated_time_pct: f64,
    // Genset transients (see `crate::genset`).
    /// Number of genset starts.
    pub genset_starts: u32,
    /// Fuel burnt to fire those starts (part of the cycle's fuel).
    pub genset_start_fuel_kg: f64,
}

/// A row of the per-step time series.
#[derive(Debug, Clone, Copy)]
pub struct TraceRow {
    pub time_s: f64,
    pub speed_demand_mps: f64,
    pub speed_mps: f64,
    pub grade: f64,
    pub terrain: u16,
    pub wheel_force_n: f64,
    pub force_limit_n: f64,
    pub saturated: bool,
    pub soe: f64,
    pub powers: StepPowers,
}

/// The outcome of a driving-cycle test.
#[derive(Debug, Clone)]
pub struct DriveOutcome {
    pub metrics: CycleMetrics,
    pub ledger: Ledger,
    pub trace: Vec<TraceRow>,
}

/// Drives `pt` in `vehicle` over `cycle` from `state`.
pub fn drive<P: Powertrain>(
    vehicle: &Vehicle,
    pt: &P,
    state: P::State,
    cycle: &Cycle,
    record_trace: bool,
) -> DriveOutcome {
    let mass = vehicle.mass_kg(pt.mass_kg());
    let eq_mass = vehicle.equivalent_mass_kg(mass, pt.reflected_inertia_kgm2());
    let t = cycle.time_s();
    let v = cycle.speed_mps();
    let g = cycle.grade();
    let ti = cycle.terrain_index();
    let terrains = cycle.terrains();
    let n = cycle.len();

    let mut ledger = Ledger::default();
    let mut trace = Vec::with_capacity(if record_trace { n - 1 } else { 0 });
    let mut state = state;
    let stored_initial = pt.stored_energy_j(&state);
    let soe_initial = pt.soe(&state).unwrap_or(0.0);
    let (mut soe_min, mut soe_max) = (soe_initial, soe_initial);
    let mut v_now = v[0];
    let mut distance = 0.0;
    let mut fuel_kg = 0.0;
    let (mut wheel_out_j, mut wheel_in_j, mut regen_j) = (0.0, 0.0, 0.0);
    let (mut max_err, mut sq_err) = (0.0_f64, 0.0);
    let (mut loss_actual, mut loss_rated, mut over_rated_s, mut saturated_s) = (0.0, 0.0, 0.0, 0.0);
    let mut immobilized_s = 0.0;
    let (mut starts, mut start_fuel_kg) = (0_u32, 0.0);
    // Where the trace cannot be followed for a while (a climb, a weak
    // design off-road), consecutive saturated steps are alike.
    let mut memory = SaturationMemory::default();
    // The ground contact is a Bekker evaluation (powers, roots, trig) that
    // depends on the terrain and the grade only, which stay the same over
    // most of a mission cycle: the last one is kept and reused while they
    // do, the very value evaluating it again gives.
    let mut last_contact: Option<(u16, u64, GroundContact)> = None;

    for k in 0..n - 1 {
        let dt = t[k + 1] - t[k];
        let grade = 0.5 * (g[k] + g[k + 1]);
        let contact = match last_contact {
            Some((i, bits, c)) if i == ti[k] && bits == grade.to_bits() => c,
            _ => {
                let c = vehicle.contact(&terrains[ti[k] as usize], mass, grade);
                last_contact = Some((ti[k], grade.to_bits(), c));
                c
            }
        };
        let ctx = StepContext {
            vehicle,
            mass_kg: mass,
            equivalent_mass_kg: eq_mass,
            grade,
            contact,
        };
        let step = advance_from(pt, &ctx, &state, v_now, v[k + 1], dt, &memory);
        memory.record(v_now, &step);
        let p = &step.powers;
        ledger.add(p, dt);
        fuel_kg += p.fuel_rate_kgps * dt;
        distance += 0.5 * (v_now + step.speed_next_mps) * dt;
        wheel_out_j += p.wheel_power_w.max(0.0) * dt;
        wheel_in_j += (-p.wheel_power_w).max(0.0) * dt;
        regen_j += p.regen_to_bus_w * dt;
        let err = v[k + 1] - step.speed_next_mps;
        max_err = max_err.max(err.abs());
        sq_err += err * err;
        loss_actual += p.motor_loss_w * dt;
        loss_rated += p.motor_rated_loss_w * dt;
        if p.motor_torque_nm.abs() > p.motor_rated_torque_nm && p.motor_rated_torque_nm > 0.0 {
            over_rated_s += dt;
        }
        if step.saturated {
            saturated_s += dt;
            if step.speed_next_mps <= 0.0 && v[k + 1] > 0.0 && ctx.stuck() {
                immobilized_s += dt;
            }
        }
        starts += p.genset_started as u32;
        start_fuel_kg += p.genset_start_fuel_rate_kgps * dt;
        state = step.state;
        v_now = step.speed_next_mps;
        let soe = pt.soe(&state).unwrap_or(0.0);
        soe_min = soe_min.min(soe);
        soe_max = soe_max.max(soe);
        if record_trace {
            trace.push(TraceRow {
                time_s: t[k + 1],
                speed_demand_mps: v[k + 1],
                speed_mps: v_now,
                grade,
                terrain: ti[k],
                wheel_force_n: step.wheel_force_n,
                force_limit_n: step.force_limit_n,
                saturated: step.saturated,
                soe,
                powers: step.powers,
            });
        }
    }

    let duration = cycle.duration_s();
    let demanded = cycle.distance_m();
    let density = pt.fuel_density_kgpm3();
    let pct = |a: f64, b: f64| if b > 0.0 { 100.0 * a / b } else { 0.0 };
    let hybrid = pt.soe_limits().map(|(lo, hi)| {
        let net = stored_initial - pt.stored_energy_j(&state);
        let eq_fuel = fuel_kg + net * pt.fuel_per_stored_joule_kg();
        HybridMetrics {
            net_electricity_j: net,
            equivalent_fuel_kg: eq_fuel,
            equivalent_fuel_volume_m3: eq_fuel / density,
            equivalent_fuel_rate_m3ps: eq_fuel / density / duration,
            recovered_pct: pct(regen_j, wheel_in_j),
            soe_range_used_pct: pct(soe_max - soe_min, hi - lo),
            soe_initial,
            soe_final: pt.soe(&state).unwrap_or(0.0),
            tmtsf: if loss_rated > 0.0 {
                loss_actual / loss_rated
            } else {
                0.0
            },
            motor_over_rated_time_pct: pct(over_rated_s, duration),
            genset_starts: starts,
            genset_start_fuel_kg: start_fuel_kg,
        }
    });
    let pt_mass = pt.mass_kg();
    DriveOutcome {
        metrics: CycleMetrics {
            duration_s: duration,
            distance_m: distance,
            demanded_distance_m: demanded,
            fuel_kg,
            fuel_volume_m3: fuel_kg / density,
            fuel_rate_m3ps: fuel_kg / density / duration,
            recovery_potential_pct: pct(wheel_in_j, wheel_out_j),
            max_speed_error_mps: max_err,
            rms_speed_error_mps: (sq_err / (n - 1) as f64).sqrt(),
            distance_error_pct: pct(demanded - distance, demanded),
            saturated_time_pct: pct(saturated_s, duration),
            immobilized_time_pct: pct(immobilized_s, duration),
            powertrain_mass_kg: pt_mass,
            powertrain_mass_increase_kg: pt_mass - vehicle.stock_powertrain_mass_kg(),
            hybrid,
        },
        ledger,
        trace,
    }
}

// Demand of a followed trace, for the optimal-control reference.

/// One step of a cycle followed exactly: the wheel force, the mean speed and
/// the step length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowedStep {
    pub wheel_force_n: f64,
    pub speed_mps: f64,
    pub dt_s: f64,
}

/// The wheel force of every step of `cycle` if `pt` in `vehicle` follows
/// its trace exactly, by the same road load as [`drive`].
pub fn followed_trace<P: Powertrain>(
    vehicle: &Vehicle,
    pt: &P,
    cycle: &Cycle,
) -> Vec<FollowedStep> {
    let mass = vehicle.mass_kg(pt.mass_kg());
    let eq_mass = vehicle.equivalent_mass_kg(mass, pt.reflected_inertia_kgm2());
    let (t, v, g) = (cycle.time_s(), cycle.speed_mps(), cycle.grade());
    let (ti, terrains) = (cycle.terrain_index(), cycle.terrains());
    (0..cycle.len() - 1)
        .map(|k| {
            let dt = t[k + 1] - t[k];
            let grade = 0.5 * (g[k] + g[k + 1]);
            let ctx = StepContext {
                vehicle,
                mass_kg: mass,
                equivalent_mass_kg: eq_mass,
                grade,
                contact: vehicle.contact(&terrains[ti[k] as usize], mass, grade),
            };
            FollowedStep {
                wheel_force_n: ctx.force_n(v[k], v[k + 1], dt),
                speed_mps: 0.5 * (v[k] + v[k + 1]),
                dt_s: dt,
            }
        })
        .collect()
}
