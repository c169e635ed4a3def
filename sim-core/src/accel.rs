//! Acceleration tests on the forward-facing path: full power from rest on a
//! terrain and grade, as the paper's "acceleration" outputs define them.
//!
//! Top speed is the highest speed the powertrain can hold indefinitely (for
//! a hybrid, on the genset alone, since storage would run down), reached
//! continuously from rest; the times and the distance come from stepping the
//! forward path at full demand from rest with the storage as it starts and
//! the engine running ([`Powertrain::launch_state`]).

use crate::drive::{SaturationMemory, StepContext, advance_from};
use crate::powertrain::Powertrain;
use crate::terrain::Terrain;
use crate::vehicle::Vehicle;

/// 30 mph and 50 mph in m/s, the thresholds of the paper's timed tests.
pub const SPEED_30_MPH_MPS: f64 = 30.0 * 0.44704;
pub const SPEED_50_MPH_MPS: f64 = 50.0 * 0.44704;

/// Time step of the timed run, s: 0.5 s. The series hybrid's genset runs
/// at the levels of its best operating line, whose shaft speeds lie 5 to
/// 25 rad/s apart; at 0.1 s the engine's spare torque cannot move the shaft
/// from one level's speed to the next within a step (the kinetic energy of
/// 5.2 kg m² between 131 and 155 rad/s is 17.5 kJ, 175 kW over 0.1 s), so
/// the genset could never speed up. Half a second lets it climb a level a
/// step on its own torque, resolves the 5 to 15 s of a truck's 0-30 mph
/// time to a few percent (crossings are interpolated within the step), and
/// is still finer than the 1 s of the mission cycles.
pub const ACCEL_DT_S: f64 = 0.5;

/// How an acceleration test is run.
#[derive(Debug, Clone)]
pub struct AccelTest {
    /// Grade as rise over run (0.6 for the 60 % gradability test).
    pub grade: f64,
    pub terrain: Terrain,
    /// Longest the timed run lasts.
    pub duration_s: f64,
    pub dt_s: f64,
    /// Whether the timed run stops solving steps once one leaves the speed
    /// and the state exactly as they were (the metrics are the same either
    /// way, bit for bit; off only to measure what that saves).
    pub stop_when_steady: bool,
}

impl AccelTest {
    /// The test on a terrain and grade, 120 s long in steps of
    /// [`ACCEL_DT_S`].
    pub fn on(terrain: Terrain, grade: f64) -> Self {
        Self {
            grade,
            terrain,
            duration_s: 120.0,
            dt_s: ACCEL_DT_S,
            stop_when_steady: true,
        }
    }
}

/// The outcome of an acceleration test. Times are `None` when the speed is
/// never reached within the test: a result about the design.
#[derive(Debug, Clone, PartialEq)]
pub struct AccelMetrics {
    pub top_speed_mps: f64,
    pub time_0_30mph_s: Option<f64>,
    pub time_0_50mph_s: Option<f64>,
    pub distance_10s_m: f64,
    pub can_move: bool,
    /// How long the timed run could last: a time not reached is at least
    /// this long.
    pub test_duration_s: f64,
    /// Time steps of the timed run, and how many of them were solved (the
    /// rest repeat a steady step): what the test cost, not a result.
    pub steps: u32,
    pub steps_solved: u32,
}

/// Highest sustained speed a search on this grid can tell apart.
const TOP_SPEED_CAP_MPS: f64 = 60.0;

/// Runs the acceleration test of `test` from `state`.
pub fn accelerate<P: Powertrain>(
    vehicle: &Vehicle,
    pt: &P,
    state: P::State,
    test: &AccelTest,
) -> AccelMetrics {
    let mass = vehicle.mass_kg(pt.mass_kg());
    let eq_mass = vehicle.equivalent_mass_kg(mass, pt.reflected_inertia_kgm2());
    let contact = vehicle.contact(&test.terrain, mass, test.grade);
    let ctx = StepContext {
        vehicle,
        mass_kg: mass,
        equivalent_mass_kg: eq_mass,
        grade: test.grade,
        contact,
    };
    let traction = if contact.immobilized {
        0.0
    } else {
        contact.max_traction_n
    };
    let surplus = |v: f64| {
        traction.min(pt.sustained_wheel_force_n(v))
            - vehicle.steady_force_n(mass, v, test.grade, &contact)
    };

    // Scan up from a creeping speed for the first speed the truck cannot
    // hold, then bisect the crossing.
    let dv = 0.1;
    let creep = 0.05;
    let top_speed_mps = if surplus(creep) < 0.0 {
        0.0
    } else {
        let mut v = creep;
        while v + dv <= TOP_SPEED_CAP_MPS && surplus(v + dv) >= 0.0 {
            v += dv;
        }
        if v + dv > TOP_SPEED_CAP_MPS {
            TOP_SPEED_CAP_MPS
        } else {
            let (mut a, mut b) = (v, v + dv);
            for _ in 0..30 {
                let m = 0.5 * (a + b);
                if surplus(m) >= 0.0 {
                    a = m;
                } else {
                    b = m;
                }
            }
            a
        }
    };

    // The timed run: demand far more acceleration than any truck has, so
    // every step runs at the limit.
    let mut state = pt.launch_state(&state);
    let (mut t, mut v, mut x) = (0.0, 0.0_f64, 0.0);
    let (mut t30, mut t50, mut x10) = (None, None, None);
    // Set once a step has left the speed and the state exactly as they
    // were: every later step would be that same step again (it is a pure
    // function of them), so the rest of the run is accumulated without
    // solving it, with the very additions the loop makes.
    let mut steady: Option<f64> = None;
    let (mut steps, mut solved) = (0u32, 0u32);
    // Every step saturates, and each step's saturated speed is close to
    // what the steps before it suggest.
    let mut memory = SaturationMemory::default();
    while t < test.duration_s - 1e-9 && (t50.is_none() || x10.is_none()) {
        let dt = test.dt_s;
        let v1 = match steady {
            Some(v1) => v1,
            None => {
                let step = advance_from(pt, &ctx, &state, v, v + 20.0 * dt, dt, &memory);
                memory.record(v, &step);
                solved += 1;
                if test.stop_when_steady
                    && step.speed_next_mps.to_bits() == v.to_bits()
                    && step.state == state
                {
                    steady = Some(v);
                }
                state = step.state;
                step.speed_next_mps
            }
        };
        let cross = |thr: f64| {
            if v < thr && v1 >= thr {
                Some(t + dt * (thr - v) / (v1 - v))
            } else {
                None
            }
        };
        t30 = t30.or(cross(SPEED_30_MPH_MPS));
        t50 = t50.or(cross(SPEED_50_MPH_MPS));
        let dx = 0.5 * (v + v1) * dt;
        if x10.is_none() && t + dt >= 10.0 - 1e-9 {
            // The step that ends at 10 s ends the distance measurement.
            x10 = Some(x + dx);
        }
        x += dx;
        t += dt;
        v = v1;
        steps += 1;
    }
    AccelMetrics {
        top_speed_mps,
        time_0_30mph_s: t30,
        time_0_50mph_s: t50,
        distance_10s_m: x10.unwrap_or(x),
        can_move: top_speed_mps > 0.0,
        test_duration_s: test.duration_s,
        steps,
        steps_solved: solved,
    }
}
