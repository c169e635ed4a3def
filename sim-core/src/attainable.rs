//! Attainable limits: how hard and how fast a truck can drive on a terrain
//! at a grade, as the paper's "Driving cycles" section determines them
//! before a cycle is built.
//!
//! The power-limited force at the wheels (per gear for the conventional
//! truck, per motor gear for the hybrid) is set against the traction-limited
//! force of the ground (μ W on the driven wheels on pavement, Bekker's
//! maximum thrust on soil); the lower of the two, less the road load at
//! steady speed, gives the maximum acceleration at each speed and the top
//! speed. An immobilized truck has a zero limit: a result, never an error.
//!
//! [`Attainable`] evaluates the limits exactly at any speed; [`Envelope`]
//! tabulates them conservatively over a terrain's whole grade range, which is
//! what the cycle builder ([`crate::mission`]) needs to guarantee that a
//! generated cycle never asks for more than the truck can do.
//!
//! The power limit is the powertrain's *sustained* force
//! ([`Powertrain::sustained_wheel_force_n`]): for the conventional truck that
//! is its full-load force, for the hybrid the force its genset alone can
//! feed. A hybrid can briefly exceed it from storage, so limits built on it
//! are conservative for the hybrid, and a cycle built on them can be driven
//! without depending on the storage's state.

use crate::conventional::Conventional;
use crate::powertrain::Powertrain;
use crate::series::Series;
use crate::terrain::{GroundContact, Terrain};
use crate::vehicle::Vehicle;

/// Most deceleration a generated cycle demands, m/s². The braking limit is
/// the lower of this comfort cap and what the ground can hold (the traction
/// limit over the equivalent mass): 2 m/s² is about the hardest braking of
/// the public heavy-duty cycles (UDDSHDV brakes at up to 2.07 m/s²), far
/// inside the 0.8 g pavement allows, and it keeps generated cycles within
/// what a loaded truck is driven at.
pub const COMFORT_DECEL_MPS2: f64 = 2.0;

/// Highest top speed the search can tell apart (about 134 mph).
const TOP_SPEED_CAP_MPS: f64 = 60.0;

/// Per-gear full-load force of a powertrain: the paper's breakdown of the
/// power-limited force by transmission gear.
pub trait GearForces {
    /// Wheel force each gear can deliver at a speed, lowest gear first;
    /// `None` where the gear is out of its speed range.
    fn gear_forces_n(&self, speed_mps: f64) -> Vec<Option<f64>>;
}

impl GearForces for Conventional {
    fn gear_forces_n(&self, speed_mps: f64) -> Vec<Option<f64>> {
        self.gear_max_wheel_forces_n(speed_mps)
    }
}

impl GearForces for Series {
    /// Per motor gear, within the bus power the genset sustains.
    fn gear_forces_n(&self, speed_mps: f64) -> Vec<Option<f64>> {
        self.gear_max_wheel_forces_n(speed_mps, self.sustained_motor_budget_w())
    }
}

/// The limits at one speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedLimit {
    pub speed_mps: f64,
    pub power_limited_force_n: f64,
    pub traction_limited_force_n: f64,
    /// The lower of the two.
    pub max_force_n: f64,
    /// Road load at steady speed: grade, aerodynamic drag and motion
    /// resistance.
    pub steady_force_n: f64,
    pub max_accel_mps2: f64,
}

/// The attainable limits of a truck with a powertrain on a terrain at a
/// grade (rise over run).
pub struct Attainable<'a, P> {
    vehicle: &'a Vehicle,
    pt: &'a P,
    grade: f64,
    mass_kg: f64,
    equivalent_mass_kg: f64,
    contact: GroundContact,
}

impl<'a, P: Powertrain> Attainable<'a, P> {
    pub fn new(vehicle: &'a Vehicle, pt: &'a P, terrain: &Terrain, grade: f64) -> Self {
        let mass_kg = vehicle.mass_kg(pt.mass_kg());
        let equivalent_mass_kg = vehicle.equivalent_mass_kg(mass_kg, pt.reflected_inertia_kgm2());
        let contact = vehicle.contact(terrain, mass_kg, grade);
        Self {
            vehicle,
            pt,
            grade,
            mass_kg,
            equivalent_mass_kg,
            contact,
        }
    }

    pub fn grade(&self) -> f64 {
        self.grade
    }

    pub fn mass_kg(&self) -> f64 {
        self.mass_kg
    }

    /// Mass plus the translational equivalent of the rotating parts.
    pub fn equivalent_mass_kg(&self) -> f64 {
        self.equivalent_mass_kg
    }

    pub fn contact(&self) -> &GroundContact {
        &self.contact
    }

    /// Stuck on this terrain at this grade: every limit below is zero.
    pub fn immobilized(&self) -> bool {
        self.contact.immobilized
    }

    /// The most thrust the ground lets the driven running gear develop:
    /// μ W × driven share on friction ground, Bekker's maximum thrust on
    /// soil, zero when immobilized.
    pub fn traction_limited_force_n(&self) -> f64 {
        if self.contact.immobilized {
            0.0
        } else {
            self.contact.max_traction_n
        }
    }

    /// The most force the powertrain can hold at the wheels at a speed.
    pub fn power_limited_force_n(&self, speed_mps: f64) -> f64 {
        self.pt.sustained_wheel_force_n(speed_mps)
    }

    /// The lower of the power and traction limits.
    pub fn max_force_n(&self, speed_mps: f64) -> f64 {
        self.traction_limited_force_n()
            .min(self.power_limited_force_n(speed_mps))
    }

    /// Road load at a steady speed on this terrain and grade: grade force,
    /// aerodynamic drag and the terrain's motion resistance, which a truck
    /// about to move off from rest feels too.
    pub fn steady_force_n(&self, speed_mps: f64) -> f64 {
        let rl = self.vehicle.road_load(
            self.mass_kg,
            self.mass_kg,
            speed_mps,
            0.0,
            self.grade,
            &self.contact,
        );
        rl.grade_force_n + rl.aero_force_n + self.contact.motion_resistance_n
    }

    /// The most acceleration at a speed: the force left over the steady
    /// road load, over the equivalent mass. Negative above the top speed
    /// (full power cannot hold the speed); exactly zero when immobilized
    /// (the truck stands, held by its brakes).
    pub fn max_accel_mps2(&self, speed_mps: f64) -> f64 {
        if self.contact.immobilized {
            return 0.0;
        }
        (self.max_force_n(speed_mps) - self.steady_force_n(speed_mps)) / self.equivalent_mass_kg
    }

    /// The most deceleration a cycle should demand: the comfort cap
    /// [`COMFORT_DECEL_MPS2`] or the traction limit over the equivalent
    /// mass, whichever is lower; zero when immobilized.
    pub fn max_decel_mps2(&self) -> f64 {
        COMFORT_DECEL_MPS2.min(self.traction_limited_force_n() / self.equivalent_mass_kg)
    }

    /// Every limit at one speed.
    pub fn at(&self, speed_mps: f64) -> SpeedLimit {
        let power = self.power_limited_force_n(speed_mps);
        let traction = self.traction_limited_force_n();
        SpeedLimit {
            speed_mps,
            power_limited_force_n: power,
            traction_limited_force_n: traction,
            max_force_n: power.min(traction),
            steady_force_n: self.steady_force_n(speed_mps),
            max_accel_mps2: self.max_accel_mps2(speed_mps),
        }
    }

    /// The limits on a grid of speeds from rest to `max_speed_mps` in steps
    /// of `step_mps` (both ends included): the acceleration curve.
    pub fn curve(&self, max_speed_mps: f64, step_mps: f64) -> Vec<SpeedLimit> {
        let step = if step_mps.is_finite() && step_mps > 0.0 {
            step_mps
        } else {
            1.0
        };
        let top = if max_speed_mps.is_finite() {
            max_speed_mps.clamp(0.0, TOP_SPEED_CAP_MPS)
        } else {
            TOP_SPEED_CAP_MPS
        };
        let n = (top / step).ceil() as usize;
        (0..=n)
            .map(|i| self.at((i as f64 * step).min(top)))
            .collect()
    }

    /// The highest speed the truck can hold at full sustained power, reached
    /// continuously from rest: the first speed where the acceleration
    /// vanishes, found by a 0.1 m/s scan and a bisection (the definition of
    /// [`crate::accel::accelerate`]'s top speed). Zero when the truck cannot
    /// move off.
    pub fn top_speed_mps(&self) -> f64 {
        let surplus = |v: f64| {
            if self.contact.immobilized {
                -1.0
            } else {
                self.max_force_n(v) - self.steady_force_n(v)
            }
        };
        let dv = 0.1;
        let creep = 0.05;
        if surplus(creep) < 0.0 {
            return 0.0;
        }
        let mut v = creep;
        while v + dv <= TOP_SPEED_CAP_MPS && surplus(v + dv) >= 0.0 {
            v += dv;
        }
        if v + dv > TOP_SPEED_CAP_MPS {
            return TOP_SPEED_CAP_MPS;
        }
        let (mut a, mut b) = (v, v + dv);
        for _ in 0..40 {
            let m = 0.5 * (a + b);
            if surplus(m) >= 0.0 {
                a = m;
            } else {
                b = m;
            }
        }
        a
    }
}

impl<P: Powertrain + GearForces> Attainable<'_, P> {
    /// The power-limited force per gear at a speed (the paper's seven
    /// values for the conventional truck's seven gears).
    pub fn gear_forces_n(&self, speed_mps: f64) -> Vec<Option<f64>> {
        self.pt.gear_forces_n(speed_mps)
    }
}

/// Speed grid of an [`Envelope`], m/s.
pub const ENVELOPE_SPEED_STEP_MPS: f64 = 0.25;
/// Share of the tabulated acceleration an envelope allows: the margin covers
/// speeds and grades between the grid points.
pub const ENVELOPE_ACCEL_SHARE: f64 = 0.97;
/// Share of the lowest top speed an envelope allows.
pub const ENVELOPE_SPEED_SHARE: f64 = 0.99;

/// Conservative limits of a truck on one terrain over a range of grades:
/// at every speed the least acceleration over the grades, the least top
/// speed, the least braking, each with a margin. A speed trace that keeps
/// within [`Envelope::top_speed_mps`], [`Envelope::accel_limit_mps2`] and
/// [`Envelope::max_decel_mps2`] is attainable at any grade of the range.
#[derive(Debug, Clone, PartialEq)]
pub struct Envelope {
    pub terrain: String,
    /// Grades the envelope covers, % (rise over run × 100).
    pub min_grade_pct: f64,
    pub max_grade_pct: f64,
    /// Immobilized at some grade of the range.
    pub immobilized: bool,
    /// Least top speed over the grades, times [`ENVELOPE_SPEED_SHARE`].
    pub top_speed_mps: f64,
    /// Largest allowed acceleration at any speed (the acceleration from rest
    /// or near it, for a summary).
    pub peak_accel_mps2: f64,
    pub max_decel_mps2: f64,
    /// Allowed acceleration at speeds 0, step, 2 step, … up to past the top
    /// speed, already reduced by [`ENVELOPE_ACCEL_SHARE`] and never negative.
    accel_mps2: Vec<f64>,
}

impl Envelope {
    /// Tabulates the limits on `terrain` at 1 % steps of grade from
    /// `min_grade_pct` to `max_grade_pct` (both included; swapped if given in
    /// the wrong order, read as 0 if not finite).
    pub fn build<P: Powertrain>(
        vehicle: &Vehicle,
        pt: &P,
        terrain: &Terrain,
        min_grade_pct: f64,
        max_grade_pct: f64,
    ) -> Self {
        let clean = |g: f64| {
            if g.is_finite() {
                g.clamp(-100.0, 100.0)
            } else {
                0.0
            }
        };
        let (lo, hi) = {
            let (a, b) = (clean(min_grade_pct), clean(max_grade_pct));
            (a.min(b), a.max(b))
        };
        let mut grades = vec![lo];
        let mut g = lo.floor() + 1.0;
        while g < hi {
            grades.push(g);
            g += 1.0;
        }
        if hi > lo {
            grades.push(hi);
        }
        let limits: Vec<Attainable<'_, P>> = grades
            .iter()
            .map(|g| Attainable::new(vehicle, pt, terrain, g / 100.0))
            .collect();
        let immobilized = limits.iter().any(Attainable::immobilized);
        let top = limits
            .iter()
            .map(Attainable::top_speed_mps)
            .fold(f64::INFINITY, f64::min);
        let top_speed_mps = if immobilized {
            0.0
        } else {
            top * ENVELOPE_SPEED_SHARE
        };
        let max_decel_mps2 = limits
            .iter()
            .map(Attainable::max_decel_mps2)
            .fold(f64::INFINITY, f64::min);
        let n = (top_speed_mps / ENVELOPE_SPEED_STEP_MPS).ceil() as usize + 1;
        let accel_mps2: Vec<f64> = (0..=n)
            .map(|i| {
                let v = i as f64 * ENVELOPE_SPEED_STEP_MPS;
                let a = limits
                    .iter()
                    .map(|l| l.max_accel_mps2(v))
                    .fold(f64::INFINITY, f64::min);
                if immobilized {
                    0.0
                } else {
                    (a * ENVELOPE_ACCEL_SHARE).max(0.0)
                }
            })
            .collect();
        let peak_accel_mps2 = accel_mps2.iter().copied().fold(0.0, f64::max);
        Self {
            terrain: terrain.name.clone(),
            min_grade_pct: lo,
            max_grade_pct: hi,
            immobilized,
            top_speed_mps,
            peak_accel_mps2,
            max_decel_mps2: if immobilized { 0.0 } else { max_decel_mps2 },
            accel_mps2,
        }
    }

    /// The allowed acceleration anywhere between two speeds: the least of
    /// the tabulated values on the grid cells the interval touches, so that
    /// it holds at the mean speed of a step whatever the curve does between
    /// grid points. Zero past the table (at or above the top speed).
    pub fn accel_limit_mps2(&self, speed_a_mps: f64, speed_b_mps: f64) -> f64 {
        let (lo, hi) = (speed_a_mps.min(speed_b_mps), speed_a_mps.max(speed_b_mps));
        if !(lo.is_finite() && hi.is_finite()) {
            return 0.0;
        }
        let i0 = (lo.max(0.0) / ENVELOPE_SPEED_STEP_MPS).floor() as usize;
        let i1 = (hi.max(0.0) / ENVELOPE_SPEED_STEP_MPS).ceil() as usize;
        if i1 >= self.accel_mps2.len() {
            return 0.0;
        }
        self.accel_mps2[i0..=i1]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
    }

    /// A constant acceleration allowed all the way from rest to `speed_mps`.
    pub fn linear_accel_mps2(&self, speed_mps: f64) -> f64 {
        self.accel_limit_mps2(0.0, speed_mps)
    }
}
