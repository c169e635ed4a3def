//! The optimal-control reference of the series hybrid's energy management:
//! deterministic dynamic programming over the whole cycle, on the same
//! genset line, genset transients and storage model as the controllers.
//!
//! The state is the stored energy (on a uniform grid over the SOE window),
//! the genset's on/off state and its level; the decision is off or a level
//! of the genset line. A level's effect on the next step depends on the
//! level it comes from only through the shaft's speed, so the state keeps
//! the shaft's speed class (off, or one of the line's distinct speeds), not
//! the level itself: the same optimum on fewer states. The cost is fuel,
//! start fuel included; a decision's output, fuel and bus draw (cranking,
//! the shaft's speed changes, the engine's fuel to speed it up, levels out
//! of the engine's reach in a step) are [`Series::genset_step`]'s, as in
//! [`Series::step_deciding`]. The
//! final stored energy must be at least the initial one.
//!
//! The backward pass assumes the trace is followed (the demand of each step
//! is known in advance), regeneration beyond the storage's charge limit
//! goes to the friction brakes, and the value between grid points is
//! linear (a neighbor that is infeasible makes the point infeasible, so the
//! interpolation never promises more than the grid can keep). The forward
//! pass then drives the cycle with the real forward path, choosing each
//! step's decision from the actual state by the stage cost plus the value
//! of where it lands: the fuel, starts and SOE it reports are those of the
//! powertrain model itself. Minimum on and off times are not part of the
//! state and the DP does not honour them (they are zero by default): with
//! them set, it is a lower bound on the fuel of a controller that honours
//! them.

use crate::control::Decision;
use crate::cycle::Cycle;
use crate::drive::{DriveOutcome, drive, followed_trace};
use crate::powertrain::{Powertrain, StepPowers};
use crate::series::{Series, SeriesState};
use crate::vehicle::Vehicle;

/// The grid of the dynamic program.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DpGrid {
    /// Grid points of stored energy across the SOE window, ends included.
    pub soe_points: usize,
}

impl DpGrid {
    /// Default grid: 201 points, 0.5 % of the SOE window apart. On the CBD
    /// truck cycle its fuel is within about 0.2 % of the 801-point figure,
    /// where one more halving moves it by 0.008 % (`tests/optimal.rs`).
    pub const DEFAULT: DpGrid = DpGrid { soe_points: 201 };
    /// Bounds that keep a request's memory within reason: the value table
    /// holds steps × speed classes × points.
    pub const MIN_POINTS: usize = 11;
    pub const MAX_POINTS: usize = 2001;
}

/// The value table of the backward pass.
#[derive(Debug, Clone)]
pub struct DpPolicy {
    grid: DpGrid,
    /// Stored energy of grid point 0 and the grid's spacing.
    x0_j: f64,
    dx_j: f64,
    /// Shaft speed class of each genset level (class 0 is off).
    class_of_level: Vec<usize>,
    classes: usize,
    /// Cost to go, kg: `[step][class][point]`, flat.
    value: Vec<f64>,
    steps: usize,
    /// Stored energy the cycle must end with at least.
    final_min_j: f64,
}

impl DpPolicy {
    pub fn grid(&self) -> DpGrid {
        self.grid
    }

    /// Distinct shaft states of the genset (off and each speed), the DP's
    /// second state dimension.
    pub fn speed_classes(&self) -> usize {
        self.classes
    }

    fn class(&self, on: bool, level: usize) -> usize {
        if on { self.class_of_level[level] } else { 0 }
    }

    /// Cost to go from stored energy `x_j` in `class` at the start of step
    /// `k` (`k == steps`: the terminal constraint, exact).
    fn value_at(&self, k: usize, class: usize, x_j: f64) -> f64 {
        if k >= self.steps {
            return if x_j >= self.final_min_j {
                0.0
            } else {
                f64::INFINITY
            };
        }
        let n = self.grid.soe_points;
        let row = &self.value[(k * self.classes + class) * n..][..n];
        let u = (x_j - self.x0_j) / self.dx_j;
        if !(-1e-9..=(n - 1) as f64 + 1e-9).contains(&u) {
            return f64::INFINITY;
        }
        let u = u.clamp(0.0, (n - 1) as f64);
        let i = (u as usize).min(n - 2);
        let f = u - i as f64;
        let (a, b) = (row[i], row[i + 1]);
        if f <= 1e-12 {
            a
        } else if f >= 1.0 - 1e-12 {
            b
        } else if a.is_finite() && b.is_finite() {
            a + f * (b - a)
        } else {
            f64::INFINITY
        }
    }
}

/// Where a decision takes the storage from `stored_j`, and what it burns:
/// `None` if the storage cannot cover it.
#[inline]
fn transition(
    pt: &Series,
    state: &SeriesState,
    demand_w: f64,
    decision: Decision,
    dt_s: f64,
) -> Option<(f64, f64)> {
    let (dis_bus, chg_bus) = pt.bus_limits(state, dt_s);
    let g = pt.genset_step(state, decision, dt_s)?;
    let fuel_kgps = g.point.fuel_rate_kgps + g.ramp_fuel_rate_kgps;
    let mut bus = demand_w - g.net_bus_w();
    if bus > dis_bus {
        return None;
    }
    if bus < -chg_bus {
        // Braking beyond what the storage takes goes to the friction
        // brakes; a running genset adding to it is pointless.
        if matches!(decision, Decision::On(_)) {
            return None;
        }
        bus = -chg_bus;
    }
    let eta = pt.params().dcdc_efficiency;
    let terminal = if bus >= 0.0 { bus / eta } else { bus * eta };
    let next = pt
        .ress()
        .step(state.stored_j, terminal, dt_s)
        .stored_after_j;
    Some((next, (fuel_kgps + g.transition.start_fuel_rate_kgps) * dt_s))
}

/// The backward pass of the dynamic program for `pt` in `vehicle` over
/// `cycle`, from the initial state `initial`.
pub fn solve(
    vehicle: &Vehicle,
    pt: &Series,
    cycle: &Cycle,
    initial: &SeriesState,
    grid: DpGrid,
) -> DpPolicy {
    let n = grid
        .soe_points
        .clamp(DpGrid::MIN_POINTS, DpGrid::MAX_POINTS);
    let grid = DpGrid { soe_points: n };
    let steps = followed_trace(vehicle, pt, cycle);
    let demand: Vec<f64> = steps
        .iter()
        .map(|s| {
            // A force the motors cannot deliver saturates the trace; the
            // most the bus can give stands in for its demand.
            pt.bus_demand_w(s.wheel_force_n, s.speed_mps)
                .unwrap_or(pt.genset().max_power_w())
        })
        .collect();
    let ress = pt.ress();
    let (lo, hi) = ress.soe_limits();
    let (x_lo, x_hi) = (ress.stored_at_soe(lo), ress.stored_at_soe(hi));
    let dx = (x_hi - x_lo) / (n - 1) as f64;
    let points = pt.genset().points();
    // Speed classes: the distinct shaft speeds of the line, in order.
    let mut speeds: Vec<f64> = vec![];
    let class_of_level: Vec<usize> = points
        .iter()
        .map(
            |p| match speeds.iter().position(|w| *w == p.engine_speed_radps) {
                Some(c) => c + 1,
                None => {
                    speeds.push(p.engine_speed_radps);
                    speeds.len()
                }
            },
        )
        .collect();
    let classes = speeds.len() + 1;
    // A representative level of each class: the state's level only matters
    // through its speed.
    let rep_level: Vec<usize> = (0..classes)
        .map(|c| {
            if c == 0 {
                0
            } else {
                class_of_level.iter().position(|&k| k == c).unwrap_or(0)
            }
        })
        .collect();
    let t = steps.len();
    let mut policy = DpPolicy {
        grid,
        x0_j: x_lo,
        dx_j: dx,
        class_of_level,
        classes,
        value: vec![f64::INFINITY; t * classes * n],
        steps: t,
        final_min_j: initial.stored_j,
    };
    let decisions: Vec<Decision> = std::iter::once(Decision::Off)
        .chain((0..points.len()).map(Decision::On))
        .collect();
    let next_class: Vec<usize> = decisions
        .iter()
        .map(|d| match d {
            Decision::Off => 0,
            Decision::On(i) => policy.class_of_level[*i],
        })
        .collect();
    let eta = pt.params().dcdc_efficiency;
    // Per step, what each (class, decision) pair draws from the bus beyond
    // the demand and what it burns: the same transition as the drive's.
    let pairs = classes * decisions.len();
    let mut draw_w = vec![0.0; pairs];
    let mut fuel_kg = vec![0.0; pairs];
    let mut row = vec![0.0; classes * n];
    for k in (0..t).rev() {
        let dt = steps[k].dt_s;
        for c in 0..classes {
            let from = SeriesState {
                stored_j: x_lo,
                genset_on: c != 0,
                genset_level: rep_level[c] as u16,
                since_switch_s: f64::INFINITY,
            };
            for (di, &d) in decisions.iter().enumerate() {
                // A level the engine cannot reach from this class is closed:
                // an infinite fuel skips it below.
                let (draw, fuel) = match pt.genset_step(&from, d, dt) {
                    Some(g) => (
                        demand[k] - g.net_bus_w(),
                        (g.point.fuel_rate_kgps
                            + g.ramp_fuel_rate_kgps
                            + g.transition.start_fuel_rate_kgps)
                            * dt,
                    ),
                    None => (f64::INFINITY, f64::INFINITY),
                };
                draw_w[c * decisions.len() + di] = draw;
                fuel_kg[c * decisions.len() + di] = fuel;
            }
        }
        for j in 0..n {
            let x = x_lo + dx * j as f64;
            let probe = SeriesState {
                stored_j: x,
                genset_on: false,
                genset_level: 0,
                since_switch_s: f64::INFINITY,
            };
            let (dis_bus, chg_bus) = pt.bus_limits(&probe, dt);
            for c in 0..classes {
                let mut best = f64::INFINITY;
                for (di, d) in decisions.iter().enumerate() {
                    let fuel = fuel_kg[c * decisions.len() + di];
                    // The cost to go is never negative.
                    if fuel >= best {
                        continue;
                    }
                    let mut bus = draw_w[c * decisions.len() + di];
                    if bus > dis_bus {
                        continue;
                    }
                    if bus < -chg_bus {
                        if matches!(d, Decision::On(_)) {
                            continue;
                        }
                        bus = -chg_bus;
                    }
                    let terminal = if bus >= 0.0 { bus / eta } else { bus * eta };
                    let next = ress.step(x, terminal, dt).stored_after_j;
                    let v = fuel + policy.value_at(k + 1, next_class[di], next);
                    if v < best {
                        best = v;
                    }
                }
                row[c * n + j] = best;
            }
        }
        policy.value[k * classes * n..(k + 1) * classes * n].copy_from_slice(&row);
    }
    policy
}

/// The series hybrid driven by a DP policy: the state carries the step's
/// index, so the shared drive loop can run it.
struct Replay<'a> {
    pt: &'a Series,
    policy: &'a DpPolicy,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct ReplayState {
    inner: SeriesState,
    k: usize,
}

impl Replay<'_> {
    /// The decision at step `k` from `state`: least fuel plus cost to go.
    fn decide(&self, state: &SeriesState, k: usize, demand_w: f64, dt_s: f64) -> Decision {
        let pt = self.pt;
        let n_levels = pt.genset().points().len();
        let mut best = (Decision::Off, f64::INFINITY);
        // If nothing keeps a finite cost to go, charge the most: the way
        // back into the feasible set.
        let mut fallback = (Decision::Off, f64::NEG_INFINITY);
        for d in std::iter::once(Decision::Off).chain((0..n_levels).map(Decision::On)) {
            let Some((next, fuel)) = transition(pt, state, demand_w, d, dt_s) else {
                continue;
            };
            let class = match d {
                Decision::Off => self.policy.class(false, 0),
                Decision::On(i) => self.policy.class(true, i),
            };
            let v = fuel + self.policy.value_at(k + 1, class, next);
            if v < best.1 {
                best = (d, v);
            }
            if next > fallback.1 {
                fallback = (d, next);
            }
        }
        if best.1.is_finite() {
            best.0
        } else if fallback.1.is_finite() {
            fallback.0
        } else {
            // No decision is feasible by the DP's rules (a demand admitted at
            // the margin): the controller's own choice.
            Decision::On(n_levels - 1)
        }
    }
}

impl Powertrain for Replay<'_> {
    type State = ReplayState;

    fn mass_kg(&self) -> f64 {
        self.pt.mass_kg()
    }

    fn launch_state(&self, state: &ReplayState) -> ReplayState {
        ReplayState {
            inner: self.pt.launch_state(&state.inner),
            k: state.k,
        }
    }

    fn reflected_inertia_kgm2(&self) -> f64 {
        self.pt.reflected_inertia_kgm2()
    }

    fn max_wheel_force_n(&self, state: &ReplayState, speed_mps: f64, dt_s: f64) -> f64 {
        self.pt.max_wheel_force_n(&state.inner, speed_mps, dt_s)
    }

    fn sustained_wheel_force_n(&self, speed_mps: f64) -> f64 {
        self.pt.sustained_wheel_force_n(speed_mps)
    }

    fn step(
        &self,
        state: &ReplayState,
        wheel_force_n: f64,
        speed_mps: f64,
        dt_s: f64,
    ) -> Option<(StepPowers, ReplayState)> {
        let (powers, inner) = self.pt.step_deciding(
            &state.inner,
            wheel_force_n,
            speed_mps,
            dt_s,
            |demand, _, _, _| self.decide(&state.inner, state.k, demand, dt_s),
        )?;
        Some((
            powers,
            ReplayState {
                inner,
                k: state.k + 1,
            },
        ))
    }

    fn stored_energy_j(&self, state: &ReplayState) -> f64 {
        state.inner.stored_j
    }

    fn soe(&self, state: &ReplayState) -> Option<f64> {
        self.pt.soe(&state.inner)
    }

    fn soe_limits(&self) -> Option<(f64, f64)> {
        self.pt.soe_limits()
    }

    fn fuel_density_kgpm3(&self) -> f64 {
        self.pt.fuel_density_kgpm3()
    }

    fn fuel_per_stored_joule_kg(&self) -> f64 {
        self.pt.fuel_per_stored_joule_kg()
    }
}

/// The optimum of a cycle: the backward pass, then the cycle driven with
/// its decisions. The outcome is that of [`drive`], trace included on
/// request.
pub fn optimal_drive(
    vehicle: &Vehicle,
    pt: &Series,
    cycle: &Cycle,
    grid: DpGrid,
    record_trace: bool,
) -> (DpPolicy, DriveOutcome) {
    let initial = pt.initial_state(cycle.speed_mps()[0]);
    let policy = solve(vehicle, pt, cycle, &initial, grid);
    let replay = Replay {
        pt,
        policy: &policy,
    };
    let out = drive(
        vehicle,
        &replay,
        ReplayState {
            inner: initial,
            k: 0,
        },
        cycle,
        record_trace,
    );
    (policy, out)
}
