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
use crate::solve::bisect;
use crate::terrain::GroundContact;
use crate::vehicle::Vehicle;

/// One step of the forward path.
#[derive(Debug, Clone, Copy)]
pub struct Advance<S> {
    pub speed_next_mps: f64,
    /// Force delivered at the wheels (negative: held back by brakes or
    /// regeneration).
    pub wheel_force_n: f64,
    /// The limit that bounded the step if it was saturated, else the force.
    pub force_limit_n: f64,
    pub saturated: bool,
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

/// Moves the truck from `v0_mps` toward `v_demand_mps` over `dt_s`.
pub fn advance<P: Powertrain>(
    pt: &P,
    ctx: &StepContext<'_>,
    state: &P::State,
    v0_mps: f64,
    v_demand_mps: f64,
    dt_s: f64,
) -> Advance<P::State> {
    let traction = ctx.traction_limit_n();
    let force = ctx.force_n(v0_mps, v_demand_mps, dt_s);
    // What a step to `v1` asks of the powertrain: the wheel force, the mean
    // vehicle speed, the speed the wheels turn at and the slip, or `None`
    // when the ground cannot carry the force. On soil the wheels slip to
    // develop the thrust (Janosi-Hanamoto): the powertrain turns them at
    // v/(1 − i), and the difference is slip loss.
    let demand = |v1: f64| -> Option<(f64, f64, f64, f64)> {
        let f = ctx.force_n(v0_mps, v1, dt_s);
        if f > 0.0 && f > traction {
            return None;
        }
        let v_mean = 0.5 * (v0_mps + v1);
        let slip = ctx.contact.slip_for_thrust(f)?;
        if slip > MAX_SLIP {
            return None;
        }
        Some((f, v_mean, v_mean / (1.0 - slip), slip))
    };
    let attempt = |v1: f64| -> Option<(f64, StepPowers, P::State)> {
        let (f, v_mean, v_wheel, slip) = demand(v1)?;
        let (mut powers, next) =
            pt.step_accelerating(state, f, v_wheel, (v1 - v0_mps) / dt_s, dt_s)?;
        if slip > 0.0 {
            let loss = f * (v_wheel - v_mean).max(0.0);
            powers.slip_loss_w = loss;
            powers.wheel_power_w -= loss;
        }
        Some((f, powers, next))
    };
    if let Some((f, powers, next)) = attempt(v_demand_mps) {
        return Advance {
            speed_next_mps: v_demand_mps,
            wheel_force_n: f,
            force_limit_n: f,
            saturated: false,
            powers,
            state: next,
        };
    }
    // The fixed-point passes below often ask again at the speed they asked
    // last (once the estimate has settled), and so does the result: a
    // pure function, so the last answer is kept.
    let last_limit: std::cell::Cell<Option<(u64, f64)>> = std::cell::Cell::new(None);
    let limit_at = |v_mean: f64| {
        if let Some((key, f)) = last_limit.get()
            && key == v_mean.to_bits()
        {
            return f;
        }
        let f = traction.min(pt.max_wheel_force_n(state, v_mean, dt_s));
        last_limit.set(Some((v_mean.to_bits(), f)));
        f
    };
    // Estimate the saturated speed from the limit and the resistances, a
    // few fixed-point passes since both depend on the mean speed.
    let mut v1 = v_demand_mps;
    let r2 = ctx.vehicle.wheel_radius_m().powi(2);
    for _ in 0..4 {
        let v_mean = 0.5 * (v0_mps + v1);
        let resist = ctx.force_n(v_mean, v_mean, dt_s);
        // Held by the powertrain, the force also spins up what it gears to
        // the wheels (a locked engine); held by the ground, it does not.
        let (force_pt, inertia) = pt.max_wheel_force_and_inertia(state, v_mean, dt_s);
        let accel = if traction < force_pt {
            (traction - resist) / ctx.equivalent_mass_kg
        } else {
            (force_pt - resist) / (ctx.equivalent_mass_kg + inertia / r2)
        };
        // 0.01 % of the step's speed change inside the limit (50 µm/s on a
        // 0.5 m/s step), so that rounding and the powertrain's own solver
        // tolerances do not make the estimate infeasible and send it to
        // the 40-step bisection.
        let dv = accel * dt_s;
        v1 = (v0_mps + dv - 1e-4 * dv.abs()).clamp(0.0, v_demand_mps);
    }
    let mut found = attempt(v1).map(|r| (v1, r));
    if found.is_none() {
        // Bisect between the estimate and a speed the powertrain can surely
        // reach: standing still or coasting down.
        if attempt(0.0).is_some() {
            // Only feasibility matters to the bisection: ask for it without
            // solving each trial step.
            let feasible = |v1: f64| {
                demand(v1).is_some_and(|(f, _, v_wheel, _)| {
                    pt.can_step(state, f, v_wheel, (v1 - v0_mps) / dt_s, dt_s)
                })
            };
            let (lo, _) = bisect(0.0, v1, 40, feasible);
            found = attempt(lo).map(|r| (lo, r));
        }
    }
    match found {
        Some((v1, (f, powers, next))) => Advance {
            speed_next_mps: v1,
            wheel_force_n: f,
            force_limit_n: limit_at(0.5 * (v0_mps + v1)),
            saturated: v1 < v_demand_mps || force > f,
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
                force_limit_n: limit_at(0.5 * v0_mps),
                saturated: true,
                powers,
                state: next,
            }
        }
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

    for k in 0..n - 1 {
        let dt = t[k + 1] - t[k];
        let grade = 0.5 * (g[k] + g[k + 1]);
        let terrain = &terrains[ti[k] as usize];
        let ctx = StepContext {
            vehicle,
            mass_kg: mass,
            equivalent_mass_kg: eq_mass,
            grade,
            contact: vehicle.contact(terrain, mass, grade),
        };
        let step = advance(pt, &ctx, &state, v_now, v[k + 1], dt);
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
