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
    /// Bus demand and length of each step of the followed trace, for the
    /// steps a start or speed change goes on over ([`committed`]).
    demand_w: Vec<f64>,
    dt_s: Vec<f64>,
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

/// What the genset takes from the bus beyond the demand and burns in each
/// step a decision commits it to: one step, or, for a start or a speed
/// change decided in a step shorter than `genset.spin_up_time_s`, every
/// step it goes on over, during which the drive does not ask for another
/// decision ([`Series::step_deciding`]). The DP and its replay cost such a
/// decision over all of them and land where it ends, so that a start is
/// never cheaper to the DP than the drive makes it.
#[derive(Debug, Clone, Default)]
struct Committed {
    /// Per step: its length, the bus power the storage must cover and the
    /// fuel burnt.
    steps: Vec<(f64, f64, f64)>,
    /// Whether the genset runs in them (regeneration beyond the storage's
    /// limit then makes the decision pointless in its first step).
    on: bool,
}

/// A step of the cycle: its index, bus demand and length.
#[derive(Debug, Clone, Copy)]
struct StepAt {
    k: usize,
    demand_w: f64,
    dt_s: f64,
}

/// The steps from `at` that `decision` from the settled `state` commits
/// the genset to, the first with `at`'s demand, the later ones with those
/// of `later` (bus demands and lengths of every step); `None` if the
/// engine cannot carry it out.
fn committed(
    pt: &Series,
    state: &SeriesState,
    decision: Decision,
    at: StepAt,
    later: (&[f64], &[f64]),
    out: &mut Committed,
) -> Option<()> {
    let StepAt { k, demand_w, dt_s } = at;
    out.steps.clear();
    out.on = matches!(decision, Decision::On(_));
    let fuel = |g: &crate::series::GensetStep| {
        g.point.fuel_rate_kgps + g.ramp_fuel_rate_kgps + g.transition.start_fuel_rate_kgps
    };
    let g = pt.genset_step(state, decision, dt_s)?;
    out.steps
        .push((dt_s, demand_w - g.net_bus_w(), fuel(&g) * dt_s));
    let (mut left, from) = pt.spin_up_after(state, decision, dt_s);
    let (demands, dts) = later;
    let mut kk = k + 1;
    while left > 0.0 && kk < dts.len() {
        let under_way = SeriesState {
            genset_on: true,
            genset_level: match decision {
                Decision::On(i) => i as u16,
                Decision::Off => state.genset_level,
            },
            spin_up_left_s: left,
            spin_up_from: from,
            ..*state
        };
        let dt = dts[kk];
        let g = pt.genset_step(&under_way, decision, dt)?;
        out.steps
            .push((dt, demands[kk] - g.net_bus_w(), fuel(&g) * dt));
        left = pt.spin_up_after(&under_way, decision, dt).0;
        kk += 1;
    }
    Some(())
}

/// Where the committed steps take the storage from `stored_j`, and what
/// they burn: `None` if the storage cannot cover them. The first step's
/// bus limits may be given (the backward pass has them per grid point).
#[inline]
fn land(
    pt: &Series,
    stored_j: f64,
    c: &Committed,
    first_limits: Option<(f64, f64)>,
) -> Option<(f64, f64)> {
    let eta = pt.params().dcdc_efficiency;
    let (mut x, mut fuel_kg) = (stored_j, 0.0);
    for (s, &(dt, bus_w, fuel)) in c.steps.iter().enumerate() {
        let (dis_bus, chg_bus) = match (s, first_limits) {
            (0, Some(l)) => l,
            _ => pt.bus_limits(&SeriesState::settled(x, 0), dt),
        };
        let mut bus = bus_w;
        if bus > dis_bus {
            return None;
        }
        if bus < -chg_bus {
            // Braking beyond what the storage takes goes to the friction
            // brakes; a running genset adding to it is pointless, unless a
            // start or speed change under way holds it on (the drive then
            // trims its output: the fuel counted here is an upper bound).
            if c.on && s == 0 {
                return None;
            }
            bus = -chg_bus;
        }
        let terminal = if bus >= 0.0 { bus / eta } else { bus * eta };
        x = pt.ress().step(x, terminal, dt).stored_after_j;
        fuel_kg += fuel;
    }
    Some((x, fuel_kg))
}

/// Where a decision takes the storage from `state` over the steps it
/// commits the genset to, what it burns, and the step it lands at: `None`
/// if the storage cannot cover it.
#[inline]
fn transition(
    pt: &Series,
    policy: &DpPolicy,
    state: &SeriesState,
    decision: Decision,
    at: StepAt,
    buf: &mut Committed,
) -> Option<(f64, f64, usize)> {
    committed(
        pt,
        state,
        decision,
        at,
        (&policy.demand_w, &policy.dt_s),
        buf,
    )?;
    let (next, fuel) = land(pt, state.stored_j, buf, None)?;
    Some((next, fuel, at.k + buf.steps.len()))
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
        demand_w: demand.clone(),
        dt_s: steps.iter().map(|s| s.dt_s).collect(),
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
    // A start or speed change that goes on over later steps is costed over
    // all of them (`committed`).
    let pairs = classes * decisions.len();
    let mut draw_w = vec![0.0; pairs];
    let mut fuel_kg = vec![0.0; pairs];
    let mut longer: Vec<Option<Committed>> = vec![None; pairs];
    let mut buf = Committed::default();
    let mut row = vec![0.0; classes * n];
    for k in (0..t).rev() {
        let dt = steps[k].dt_s;
        for (c, &rep) in rep_level.iter().enumerate() {
            let from = SeriesState {
                stored_j: x_lo,
                genset_on: c != 0,
                genset_level: rep as u16,
                since_switch_s: f64::INFINITY,
                spin_up_left_s: 0.0,
                spin_up_from: 0,
                soe_shortfall_s: 0.0,
            };
            for (di, &d) in decisions.iter().enumerate() {
                // A level the engine cannot reach from this class is closed:
                // an infinite fuel skips it below.
                let pair = c * decisions.len() + di;
                longer[pair] = None;
                let later = (&policy.demand_w[..], &policy.dt_s[..]);
                let at = StepAt {
                    k,
                    demand_w: demand[k],
                    dt_s: dt,
                };
                let (draw, fuel) = match committed(pt, &from, d, at, later, &mut buf) {
                    Some(()) if buf.steps.len() > 1 => {
                        let fuel = buf.steps.iter().map(|s| s.2).sum();
                        longer[pair] = Some(buf.clone());
                        (buf.steps[0].1, fuel)
                    }
                    Some(()) => (buf.steps[0].1, buf.steps[0].2),
                    None => (f64::INFINITY, f64::INFINITY),
                };
                draw_w[pair] = draw;
                fuel_kg[pair] = fuel;
            }
        }
        for j in 0..n {
            let x = x_lo + dx * j as f64;
            let (dis_bus, chg_bus) = pt.bus_limits(&SeriesState::settled(x, 0), dt);
            for c in 0..classes {
                let mut best = f64::INFINITY;
                for (di, d) in decisions.iter().enumerate() {
                    let pair = c * decisions.len() + di;
                    let fuel = fuel_kg[pair];
                    // The cost to go is never negative.
                    if fuel >= best {
                        continue;
                    }
                    if let Some(long) = &longer[pair] {
                        let Some((next, fuel)) = land(pt, x, long, Some((dis_bus, chg_bus))) else {
                            continue;
                        };
                        let landing = k + long.steps.len();
                        let v = fuel + policy.value_at(landing, next_class[di], next);
                        if v < best {
                            best = v;
                        }
                        continue;
                    }
                    let mut bus = draw_w[pair];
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
    /// The decision at step `k` from `state`: least fuel plus cost to go,
    /// among the decisions the genset's minimum on and off times allow if
    /// any of them is feasible (the physics of the step comes first, as
    /// for the controllers): the policy does not carry the time since the
    /// last switch as state, so its replay keeps the minimums itself.
    fn decide(&self, state: &SeriesState, k: usize, demand_w: f64, dt_s: f64) -> Decision {
        let pt = self.pt;
        let n_levels = pt.genset().points().len();
        let may_switch = pt.may_switch(state);
        // [the minimums allowed, any]: the least fuel plus cost to go, and,
        // if nothing keeps a finite cost to go, the decision that charges
        // the most, the way back into the feasible set.
        let mut best = [(Decision::Off, f64::INFINITY); 2];
        let mut fallback = [(Decision::Off, f64::NEG_INFINITY); 2];
        let mut buf = Committed::default();
        for d in std::iter::once(Decision::Off).chain((0..n_levels).map(Decision::On)) {
            let Some((next, fuel, landing)) = transition(
                pt,
                self.policy,
                state,
                d,
                StepAt { k, demand_w, dt_s },
                &mut buf,
            ) else {
                continue;
            };
            let class = match d {
                Decision::Off => self.policy.class(false, 0),
                Decision::On(i) => self.policy.class(true, i),
            };
            let v = fuel + self.policy.value_at(landing, class, next);
            let switches = matches!(d, Decision::On(_)) != state.genset_on;
            let sets: &[usize] = if may_switch || !switches {
                &[0, 1]
            } else {
                &[1]
            };
            for &i in sets {
                if v < best[i].1 {
                    best[i] = (d, v);
                }
                if next > fallback[i].1 {
                    fallback[i] = (d, next);
                }
            }
        }
        for i in 0..2 {
            if best[i].1.is_finite() {
                return best[i].0;
            }
            if fallback[i].1.is_finite() {
                return fallback[i].0;
            }
        }
        // No decision is feasible by the DP's rules (a demand admitted at
        // the margin): the controller's own choice.
        Decision::On(n_levels - 1)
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
