//! Terrain types and the ground-contact forces of a whole vehicle.
//!
//! A [`Terrain`] is what a cycle segment drives on: a traction model
//! (friction-limited with μ, or a Bekker soil), the rolling-resistance
//! coefficient of the tires on it, and a grade profile against distance. Its
//! [`Terrain::contact`] turns the vehicle's normal force into the most thrust
//! the driven running gear can develop and the terrain's motion resistance,
//! and says whether the vehicle is immobilized (an outcome, never an error).
//! [`table1_terrains`] gives the six terrains of the paper's mission profile
//! (Table 1) as named defaults, each value with its source or marked as an
//! assumption.

use crate::bekker::{self, SoilContact, Tire, Wheel};
use crate::error::{self, ParamError};
use crate::map::Table1d;
use crate::soils::{Soil, soil_by_name};

/// Largest normal force `contact` takes seriously (about 100,000 t): larger or
/// non-finite values are clamped so that the powers in Bekker's equations
/// stay finite.
const MAX_NORMAL_FORCE_N: f64 = 1e9;

/// A set of identical wheels sharing the vehicle's normal force evenly.
#[derive(Debug, Clone, PartialEq)]
pub struct WheelSet {
    pub count: u32,
    /// How many of the wheels are driven (all of them on a 6x6).
    pub driven: u32,
    pub diameter_m: f64,
    pub width_m: f64,
    /// Tire section height, the most the tire can deflect.
    pub section_height_m: f64,
    /// Tire inflation pressure; a parameter because central tire inflation
    /// changes it to suit the terrain.
    pub inflation_pressure_pa: f64,
    /// Carcass stiffness expressed as a pressure (Bekker's p_c).
    pub carcass_pressure_pa: f64,
}

impl WheelSet {
    pub fn validate(&self) -> Result<(), ParamError> {
        let inner = || -> Result<(), ParamError> {
            if self.count == 0 {
                return Err(ParamError::new("count", "must be at least 1"));
            }
            if self.driven == 0 || self.driven > self.count {
                return Err(ParamError::new(
                    "driven",
                    format!(
                        "must be between 1 and count ({}), got {}",
                        self.count, self.driven
                    ),
                ));
            }
            error::positive("diameter_m", self.diameter_m)?;
            error::positive("width_m", self.width_m)?;
            error::positive("section_height_m", self.section_height_m)?;
            if self.section_height_m >= self.diameter_m / 2.0 {
                return Err(ParamError::new(
                    "section_height_m",
                    format!(
                        "must be less than half the diameter ({} m), got {}",
                        self.diameter_m / 2.0,
                        self.section_height_m
                    ),
                ));
            }
            error::positive("inflation_pressure_pa", self.inflation_pressure_pa)?;
            error::non_negative("carcass_pressure_pa", self.carcass_pressure_pa)?;
            Ok(())
        };
        inner().map_err(|e| e.within("wheels"))
    }

    /// One wheel of the set, as the Bekker equations see it.
    pub fn wheel(&self) -> Wheel {
        Wheel {
            diameter_m: self.diameter_m,
            width_m: self.width_m,
            tire: Some(Tire {
                inflation_pressure_pa: self.inflation_pressure_pa,
                carcass_pressure_pa: self.carcass_pressure_pa,
                section_height_m: self.section_height_m,
            }),
        }
    }
}

/// A set of identical tracks, all driven, sharing the normal force evenly.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackSet {
    pub count: u32,
    /// Length of track on the ground.
    pub contact_length_m: f64,
    pub width_m: f64,
    /// Belly clearance: sinkage at or past it rests the hull on the soil.
    pub ground_clearance_m: f64,
}

impl TrackSet {
    pub fn validate(&self) -> Result<(), ParamError> {
        let inner = || -> Result<(), ParamError> {
            if self.count == 0 {
                return Err(ParamError::new("count", "must be at least 1"));
            }
            error::positive("contact_length_m", self.contact_length_m)?;
            error::positive("width_m", self.width_m)?;
            error::positive("ground_clearance_m", self.ground_clearance_m)?;
            Ok(())
        };
        inner().map_err(|e| e.within("tracks"))
    }
}

/// What carries the vehicle on the ground.
#[derive(Debug, Clone, PartialEq)]
pub enum RunningGear {
    Wheels(WheelSet),
    Tracks(TrackSet),
}

impl RunningGear {
    /// Wheels, validated.
    pub fn wheels(set: WheelSet) -> Result<Self, ParamError> {
        set.validate()?;
        Ok(Self::Wheels(set))
    }

    /// Tracks, validated.
    pub fn tracks(set: TrackSet) -> Result<Self, ParamError> {
        set.validate()?;
        Ok(Self::Tracks(set))
    }

    pub fn validate(&self) -> Result<(), ParamError> {
        match self {
            Self::Wheels(w) => w.validate(),
            Self::Tracks(t) => t.validate(),
        }
    }
}

/// How the ground limits thrust.
#[derive(Debug, Clone, PartialEq)]
pub enum Traction {
    /// Hard ground: thrust up to μ times the normal force on driven wheels.
    Friction { mu: f64 },
    /// Deformable ground: Bekker's model on this soil.
    Soil(Soil),
}

/// Grade against distance travelled, in percent (rise over run × 100).
#[derive(Debug, Clone, PartialEq)]
pub enum GradeProfile {
    Level,
    /// Grade in percent interpolated over distance in m; with `repeat` the
    /// table is a period that repeats past its last point, otherwise the
    /// grade holds its end values outside the table.
    ByDistance {
        grade_pct: Table1d,
        repeat: bool,
    },
}

impl GradeProfile {
    /// Grade in percent at `distance_m` from the start of the segment. A NaN
    /// distance reads the start of the profile (Table1d's lookup is not
    /// defined for NaN), and infinite distances on a repeating profile too.
    pub fn grade_pct_at(&self, distance_m: f64) -> f64 {
        match self {
            Self::Level => 0.0,
            Self::ByDistance { grade_pct, repeat } => {
                let x = grade_pct.x();
                // Table1d guarantees at least two strictly increasing points.
                let (first, last) = (x[0], x[x.len() - 1]);
                let d = if distance_m.is_nan() || (*repeat && distance_m.is_infinite()) {
                    first
                } else if *repeat {
                    first + (distance_m - first).rem_euclid(last - first)
                } else {
                    distance_m
                };
                grade_pct.eval(d)
            }
        }
    }

    /// Grades steeper than 100 % (45°) are refused: the quasi-static vehicle
    /// model resolves weight into normal and grade forces and is not meant
    /// for climbing walls.
    pub fn validate(&self) -> Result<(), ParamError> {
        if let Self::ByDistance { grade_pct, .. } = self {
            for (i, g) in grade_pct.y().iter().enumerate() {
                error::in_range(&format!("grade.grade_pct[{i}]"), *g, -100.0, 100.0)?;
            }
        }
        Ok(())
    }
}

/// A terrain a cycle segment drives on.
#[derive(Debug, Clone, PartialEq)]
pub struct Terrain {
    /// Stable snake_case name.
    pub name: String,
    pub traction: Traction,
    /// Rolling-resistance coefficient of the tires on this surface apart from
    /// soil deformation: the whole motion resistance on hard ground, the tire
    /// hysteresis share on soil (where Bekker's compaction and bulldozing are
    /// added). For tracks it stands for the track's internal resistance.
    pub rolling_resistance_coeff: f64,
    pub grade: GradeProfile,
    /// Where the values come from, for reports.
    pub description: String,
}

/// Ground forces on the whole vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundContact {
    /// The most thrust the driven running gear can develop.
    pub max_traction_n: f64,
    /// Terrain motion resistance of all the running gear.
    pub motion_resistance_n: f64,
    /// Stuck: sinkage beyond the model's validity, or thrust that cannot
    /// exceed the motion resistance.
    pub immobilized: bool,
    // Thrust against slip.
    /// On soil, the contact length over the soil's shear deformation
    /// modulus, `l/K`, of the driven elements: thrust at slip `i` is
    /// `max_traction_n · f(i·l/K)` with the Janosi-Hanamoto fraction
    /// `f(x) = 1 − (1 − e^(−x))/x` (Wong 2.56). `None` on friction ground,
    /// where the model has no slip.
    pub slip_length_ratio: Option<f64>,
    /// The thrust fraction at 100 % slip, `f(l/K)` (1 on friction
    /// ground), computed once with the contact: the drive loop asks for the
    /// thrust limit several times a step.
    limit_fraction: f64,
}

/// The Janosi-Hanamoto thrust fraction `f(x) = 1 − (1 − e^(−x))/x` at
/// `x = i·l/K` (see [`bekker::thrust_n`]).
#[inline]
pub fn thrust_fraction(x: f64) -> f64 {
    if x > 1e-12 {
        1.0 + (-x).exp_m1() / x
    } else {
        0.5 * x.max(0.0)
    }
}

/// The `x` in `[0, x_max]` at which [`thrust_fraction`] first reaches
/// `target` (`x_max` where it never does), to about 1e-14 relative and
/// never below.
pub fn thrust_fraction_inverse(target: f64, x_max: f64) -> f64 {
    inverse_below(target, x_max, thrust_fraction(x_max))
}

/// [`thrust_fraction_inverse`] given the fraction at `x_max`, which a
/// contact knows already: Newton's method from `t(2 − t)/(1 − t)`, a start
/// that matches the root's behaviour at both ends (`2t` for small targets,
/// where `f(x) ≈ x/2`, and `1/(1 − t)` near 1, where `f(x) ≈ 1 − 1/x`) and
/// is within a few per cent of it between. The fraction is increasing and
/// concave, so a Newton step from either side lands left of the root and
/// every later one climbs towards it. Each step costs one exponential,
/// shared by the fraction and its slope, and the fraction at `x_max` comes
/// with the contact: about five exponentials a call where the start at `2t`,
/// the separate slope and the limit's own evaluations took about ten.
fn inverse_below(target: f64, x_max: f64, f_max: f64) -> f64 {
    if target <= 0.0 {
        return 0.0;
    }
    if f_max <= target {
        return x_max;
    }
    let mut x = (target * (2.0 - target) / (1.0 - target)).min(x_max);
    for _ in 0..100 {
        let (f, slope) = if x > 1e-3 {
            let em1 = (-x).exp_m1();
            // f'(x) = (1 − (1 + x)·e^(−x)) / x².
            (1.0 + em1 / x, (-em1 - x * (1.0 + em1)) / (x * x))
        } else {
            // The series, where the differences above cancel.
            (thrust_fraction(x), 0.5 - x / 3.0 + x * x / 8.0)
        };
        let step = (target - f) / slope;
        x = (x + step).clamp(0.0, x_max);
        // Convergence is quadratic, so a step this small leaves an error of
        // order its square; the slope's own rounding where x is small would
        // keep a tighter test from ever passing.
        if step.abs() <= 1e-8 * x.max(1e-3) {
            break;
        }
    }
    // Rounding can leave the last iterate a hair short of the target (the
    // fraction is computed to about an ulp, and where it is flat many ulps
    // of x share one value of it); the thrust at the slip returned must be
    // at least the one asked, so step up by growing hairs until it is.
    let mut bump = 4.0 * f64::EPSILON * x.max(f64::MIN_POSITIVE);
    while x < x_max && thrust_fraction(x) < target {
        x = (x + bump).min(x_max);
        bump *= 2.0;
    }
    x
}

impl GroundContact {
    /// The most thrust the ground gives at up to 100 % slip: the Mohr-Coulomb
    /// limit on friction ground, Janosi-Hanamoto at slip 1 on soil; zero
    /// when immobilized.
    pub fn thrust_limit_n(&self) -> f64 {
        if self.immobilized {
            return 0.0;
        }
        match self.slip_length_ratio {
            None => self.max_traction_n,
            Some(_) => self.max_traction_n * self.limit_fraction,
        }
    }

    /// The slip (0..1) at which the driven running gear develops
    /// `thrust_n`, or `None` where no slip suffices. Zero on friction
    /// ground and for no thrust.
    pub fn slip_for_thrust(&self, thrust_n: f64) -> Option<f64> {
        if thrust_n <= 0.0 {
            return Some(0.0);
        }
        if thrust_n > self.thrust_limit_n() {
            return None;
        }
        let Some(r) = self.slip_length_ratio else {
            return Some(0.0);
        };
        let target = thrust_n / self.max_traction_n;
        Some((inverse_below(target, r, self.limit_fraction) / r).min(1.0))
    }
}

impl Terrain {
    /// Forces for the whole vehicle given the total normal force on the
    /// ground (m g cos θ, shared evenly by the wheels or tracks).
    ///
    /// On friction ground the limit is μ N × driven/count and the resistance
    /// Crr N. On soil each element carries N/count; the driven ones develop
    /// Bekker's maximum thrust A c + W tan φ and every one resists with
    /// compaction plus bulldozing, to which the tire hysteresis Crr N is
    /// added. Every wheel is treated as running on fresh soil (no rut
    /// following), which overstates the resistance of the rear axles.
    ///
    /// Cost: one Bekker evaluation per call whatever the number of wheels:
    /// on soil 4 `powf`, 2 `sqrt`, an `acos` and a `tan`, plus about ten
    /// trig/`exp` calls when the rut is deep enough for bulldozing; on
    /// friction ground a few multiplications.
    pub fn contact(&self, gear: &RunningGear, normal_force_n: f64) -> GroundContact {
        let n = if normal_force_n.is_finite() {
            normal_force_n.clamp(0.0, MAX_NORMAL_FORCE_N)
        } else if normal_force_n > 0.0 {
            MAX_NORMAL_FORCE_N
        } else {
            0.0
        };
        let hysteresis_n = self.rolling_resistance_coeff * n;
        let (max_traction_n, soil_resistance_n, sunk, slip_length_ratio) = match &self.traction {
            Traction::Friction { mu } => {
                let driven_share = match gear {
                    RunningGear::Wheels(w) => driven_share(w),
                    RunningGear::Tracks(_) => 1.0,
                };
                (mu * n * driven_share, 0.0, false, None)
            }
            Traction::Soil(soil) => {
                let (per, count, driven) = self.soil_contact(soil, gear, n);
                (
                    driven * per.max_thrust_n,
                    count * per.motion_resistance_n(),
                    per.sinkage_immobilized(),
                    Some(per.contact_length_m / soil.shear_deformation_modulus_m),
                )
            }
        };
        let motion_resistance_n = soil_resistance_n + hysteresis_n;
        let immobilized = sunk || max_traction_n <= motion_resistance_n;
        GroundContact {
            max_traction_n,
            motion_resistance_n,
            immobilized,
            slip_length_ratio,
            limit_fraction: slip_length_ratio.map_or(1.0, thrust_fraction),
        }
    }

    /// The Bekker contact of one element of `gear` and the element counts
    /// (all, driven) as floats.
    fn soil_contact(&self, soil: &Soil, gear: &RunningGear, n: f64) -> (SoilContact, f64, f64) {
        match gear {
            RunningGear::Wheels(w) => {
                let count = f64::from(w.count.max(1));
                let per = bekker::wheel_on_soil(soil, &w.wheel(), n / count);
                (per, count, f64::from(w.driven.min(w.count)))
            }
            RunningGear::Tracks(t) => {
                let count = f64::from(t.count.max(1));
                let per = bekker::track_on_soil(
                    soil,
                    t.contact_length_m,
                    t.width_m,
                    t.ground_clearance_m,
                    n / count,
                );
                (per, count, count)
            }
        }
    }

    pub fn validate(&self) -> Result<(), ParamError> {
        let inner = || -> Result<(), ParamError> {
            if self.name.trim().is_empty() {
                return Err(ParamError::new("name", "must not be empty"));
            }
            match &self.traction {
                Traction::Friction { mu } => {
                    error::in_range("traction.mu", *mu, 0.0, 2.0)?;
                }
                Traction::Soil(soil) => soil.validate().map_err(|e| e.within("traction"))?,
            }
            error::in_range(
                "rolling_resistance_coeff",
                self.rolling_resistance_coeff,
                0.0,
                1.0,
            )?;
            self.grade.validate()
        };
        inner().map_err(|e| e.within(&format!("terrain[{}]", self.name)))
    }
}

fn driven_share(w: &WheelSet) -> f64 {
    f64::from(w.driven.min(w.count)) / f64::from(w.count.max(1))
}

/// μ on dry pavement and on dry gravel: the paper assumes 0.8 for both
/// ("Driving cycles": "the coefficient of friction was assumed to be 0.8").
const PAPER_MU: f64 = 0.8;

/// Rolling-resistance coefficient of the tires on pavement. Assumption: the
/// paper's Table 2 lists 0.0238 in its "Wheel" block beside the 6 wheels and
/// the 1.18 m diameter, with its label lost from the text; it is read here as
/// the rolling-resistance coefficient, plausible for an off-road truck tire.
const PAVEMENT_CRR: f64 = 0.0238;

/// The six terrains of the paper's mission profile (Table 1), in its order.
///
/// - `hard_road` (hard-surfaced road, dry pavement): μ = 0.8 (paper), Crr
///   0.0238 (paper Table 2 as read, see above), level (assumption).
/// - `secondary_gravel` (secondary road, dry pavement/gravel): μ = 0.8
///   (paper), Crr 0.030 (assumption: pavement value raised by about a quarter
///   for the loose gravel layer), level (assumption).
/// - `secondary_dirt` (secondary road, dry packed dirt): Wong's lean clay at
///   22 % moisture, the firmest cohesive soil of Table 2.3 short of heavy
///   clay (assumption: packed dirt roads are compacted fine soil); Crr 0.0238
///   for tire hysteresis (assumption: as on pavement); level.
/// - `secondary_mud` (secondary road, mud): Wong's clayey soil at 55 %
///   moisture, the wettest soil of Table 2.3 (assumption); Crr 0.0238; level.
/// - `level_cross_country`: Wong's sandy loam at 15 % moisture, an
///   agricultural soil of middling strength (assumption); Crr 0.0238; level.
/// - `hilly_cross_country`: the same sandy loam and Crr, with a repeating
///   2 km profile of a 10 % climb and descent then a 20 % climb and descent,
///   ramping linearly over 250 m each (assumption: the FMTV requirement is
///   60 % gradeability, which sustained grades on hills stay well below).
#[allow(
    clippy::expect_used,
    reason = "the soils and the grade table are constants that `table1_terrains_are_valid` checks"
)]
pub fn table1_terrains() -> Vec<Terrain> {
    // The soil names and the grade table below are constants of this file;
    // `table1_terrains_are_valid` checks them, so these cannot fail at run time.
    let soil = |name: &str| Traction::Soil(soil_by_name(name).expect("preset soil exists"));
    let hills = GradeProfile::ByDistance {
        grade_pct: Table1d::new(
            "grade",
            vec![
                0.0, 250.0, 500.0, 750.0, 1000.0, 1250.0, 1500.0, 1750.0, 2000.0,
            ],
            vec![0.0, 10.0, 0.0, -10.0, 0.0, 20.0, 0.0, -20.0, 0.0],
        )
        .expect("constant grade table is increasing"),
        repeat: true,
    };
    vec![
        Terrain {
            name: "hard_road".into(),
            traction: Traction::Friction { mu: PAPER_MU },
            rolling_resistance_coeff: PAVEMENT_CRR,
            grade: GradeProfile::Level,
            description: "hard-surfaced road, dry pavement: mu 0.8 (paper), crr 0.0238 \
                          (paper table 2 as read), level (assumption)"
                .into(),
        },
        Terrain {
            name: "secondary_gravel".into(),
            traction: Traction::Friction { mu: PAPER_MU },
            rolling_resistance_coeff: 0.030,
            grade: GradeProfile::Level,
            description: "secondary road, dry pavement/gravel: mu 0.8 (paper), crr 0.030 \
                          (assumption), level (assumption)"
                .into(),
        },
        Terrain {
            name: "secondary_dirt".into(),
            traction: soil("lean_clay_22"),
            rolling_resistance_coeff: PAVEMENT_CRR,
            grade: GradeProfile::Level,
            description: "secondary road, dry packed dirt: lean clay 22 % (Wong table 2.3, \
                          choice an assumption), tire crr 0.0238 (assumption), level"
                .into(),
        },
        Terrain {
            name: "secondary_mud".into(),
            traction: soil("clayey_soil_55"),
            rolling_resistance_coeff: PAVEMENT_CRR,
            grade: GradeProfile::Level,
            description: "secondary road, mud: clayey soil 55 % (Wong table 2.3, choice an \
                          assumption), tire crr 0.0238 (assumption), level"
                .into(),
        },
        Terrain {
            name: "level_cross_country".into(),
            traction: soil("sandy_loam_15"),
            rolling_resistance_coeff: PAVEMENT_CRR,
            grade: GradeProfile::Level,
            description: "level cross-country: sandy loam 15 % (Wong table 2.3, choice an \
                          assumption), tire crr 0.0238 (assumption), level"
                .into(),
        },
        Terrain {
            name: "hilly_cross_country".into(),
            traction: soil("sandy_loam_15"),
            rolling_resistance_coeff: PAVEMENT_CRR,
            grade: hills,
            description: "hilly cross-country: sandy loam 15 % (Wong table 2.3, choice an \
                          assumption), tire crr 0.0238 (assumption), repeating 2 km profile \
                          of +-10 % and +-20 % grades (assumption)"
                .into(),
        },
    ]
}

/// The Table 1 terrain with this name, if any.
pub fn terrain_by_name(name: &str) -> Option<Terrain> {
    table1_terrains().into_iter().find(|t| t.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    const G_MPS2: f64 = 9.81;

    /// An FMTV-class 6x6: 15 800 kg on six 395/85R20 tires (1.18 m diameter,
    /// 0.395 m width, section height 0.85 × 0.395 = 0.336 m), all driven. The
    /// carcass pressure of 30 kPa is an assumption for a stiff truck carcass.
    fn fmtv(inflation_pa: f64) -> RunningGear {
        RunningGear::wheels(WheelSet {
            count: 6,
            driven: 6,
            diameter_m: 1.18,
            width_m: 0.395,
            section_height_m: 0.336,
            inflation_pressure_pa: inflation_pa,
            carcass_pressure_pa: 30_000.0,
        })
        .unwrap()
    }

    const FMTV_WEIGHT_N: f64 = 15_800.0 * G_MPS2;

    /// The Newton inverse of the thrust fraction against a bisection run to
    /// the last bit: the same root to 1e-13 of it, and never short of the
    /// thrust asked, from a near-zero slip to near the fraction's limit.
    #[test]
    fn the_thrust_fraction_inverse_matches_an_exhaustive_bisection() {
        for x_max in [0.5, 4.0, 30.0, 300.0] {
            for k in 1..200 {
                let target = thrust_fraction(x_max) * (k as f64 / 200.0).powi(3);
                let (mut lo, mut hi) = (0.0, x_max);
                for _ in 0..200 {
                    let mid = 0.5 * (lo + hi);
                    if thrust_fraction(mid) < target {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                let x = thrust_fraction_inverse(target, x_max);
                assert!(
                    (x - hi).abs() <= 1e-13 * hi.max(1.0),
                    "x_max {x_max}, target {target}: {x} against {hi}"
                );
                assert!(thrust_fraction(x) >= target, "{x}: short of {target}");
            }
        }
        assert_eq!(thrust_fraction_inverse(0.0, 4.0), 0.0);
        assert_eq!(thrust_fraction_inverse(1.0, 4.0), 4.0);
    }

    #[test]
    fn table1_terrains_are_valid_and_named() {
        let names: Vec<String> = table1_terrains().into_iter().map(|t| t.name).collect();
        assert_eq!(
            names,
            [
                "hard_road",
                "secondary_gravel",
                "secondary_dirt",
                "secondary_mud",
                "level_cross_country",
                "hilly_cross_country"
            ]
        );
        for t in table1_terrains() {
            t.validate().unwrap();
            assert_eq!(terrain_by_name(&t.name).as_ref(), Some(&t));
        }
        assert!(terrain_by_name("moon").is_none());
    }

    #[test]
    fn pavement_traction_is_mu_times_the_load_on_driven_wheels() {
        let road = terrain_by_name("hard_road").unwrap();
        // All six driven: 0.8 × 154 998 N = 123 998.4 N exactly (up to rounding).
        let c = road.contact(&fmtv(480_000.0), FMTV_WEIGHT_N);
        assert!((c.max_traction_n - 0.8 * FMTV_WEIGHT_N).abs() < 1e-6);
        // Crr × N = 0.0238 × 154 998 = 3688.95 N.
        assert!((c.motion_resistance_n - 3688.95).abs() < 0.01);
        assert!(!c.immobilized);
        // Four of six driven (a 6x4): 0.8 × N × 4/6.
        let six_by_four = RunningGear::wheels(WheelSet {
            driven: 4,
            ..match fmtv(480_000.0) {
                RunningGear::Wheels(w) => w,
                RunningGear::Tracks(_) => unreachable!(),
            }
        })
        .unwrap();
        let c = road.contact(&six_by_four, FMTV_WEIGHT_N);
        assert!((c.max_traction_n - 0.8 * FMTV_WEIGHT_N * 4.0 / 6.0).abs() < 1e-6);
    }

    fn on_soil(soil: &str) -> Terrain {
        Terrain {
            name: soil.into(),
            traction: Traction::Soil(soil_by_name(soil).unwrap()),
            rolling_resistance_coeff: PAVEMENT_CRR,
            grade: GradeProfile::Level,
            description: String::new(),
        }
    }

    #[test]
    fn central_tire_inflation_frees_an_fmtv_on_soft_soil() {
        // At 480 kPa (about 70 psi, highway setting) the tires stay round in
        // these soils and sink until compaction and bulldozing exceed the
        // thrust; at 100 kPa (about 15 psi, the mud-sand-snow setting) they
        // flatten, sink far less and the truck moves.
        for terrain in [
            on_soil("dry_sand"),
            terrain_by_name("secondary_mud").unwrap(),
        ] {
            let high = terrain.contact(&fmtv(480_000.0), FMTV_WEIGHT_N);
            let low = terrain.contact(&fmtv(100_000.0), FMTV_WEIGHT_N);
            assert!(high.immobilized, "{} at 480 kPa: {high:?}", terrain.name);
            assert!(!low.immobilized, "{} at 100 kPa: {low:?}", terrain.name);
            assert!(low.motion_resistance_n < 0.5 * high.motion_resistance_n);
        }
    }

    #[test]
    fn soil_contact_sums_the_wheels() {
        // On soil the vehicle figures are six times one wheel's, plus Crr N.
        let terrain = on_soil("sandy_loam_15");
        let gear = fmtv(240_000.0);
        let RunningGear::Wheels(set) = &gear else {
            unreachable!()
        };
        let soil = soil_by_name("sandy_loam_15").unwrap();
        let one = bekker::wheel_on_soil(&soil, &set.wheel(), FMTV_WEIGHT_N / 6.0);
        let c = terrain.contact(&gear, FMTV_WEIGHT_N);
        assert!((c.max_traction_n - 6.0 * one.max_thrust_n).abs() < 1e-6);
        let expected = 6.0 * one.motion_resistance_n() + PAVEMENT_CRR * FMTV_WEIGHT_N;
        assert!((c.motion_resistance_n - expected).abs() < 1e-6);
    }

    #[test]
    fn deep_sinkage_immobilizes_and_stays_finite() {
        // US snow under an FMTV tire at any pressure sinks past D/6 = 0.197 m.
        let c = on_soil("snow_us").contact(&fmtv(100_000.0), FMTV_WEIGHT_N);
        assert!(c.immobilized);
        assert!(c.max_traction_n.is_finite() && c.motion_resistance_n.is_finite());
    }

    #[test]
    fn tracks_carry_the_load_with_little_sinkage() {
        // Two 3 m × 0.5 m tracks under the same truck on dry sand: each carries
        // 77 499 N on 1.5 m², p = 51 666 Pa; k = 990/0.5 + 1 528 430 = 1 530 410,
        // z = (51 666 / 1 530 410)^(1/1.1) = 0.033 76^0.9091 = 0.0460 m, well
        // below a 0.4 m belly clearance, so the truck moves where its wheels
        // at 480 kPa do not.
        let tracks = RunningGear::tracks(TrackSet {
            count: 2,
            contact_length_m: 3.0,
            width_m: 0.5,
            ground_clearance_m: 0.4,
        })
        .unwrap();
        let one = bekker::track_on_soil(
            &soil_by_name("dry_sand").unwrap(),
            3.0,
            0.5,
            0.4,
            FMTV_WEIGHT_N / 2.0,
        );
        assert!((one.sinkage_m - 0.0460).abs() < 5e-4, "{}", one.sinkage_m);
        let c = on_soil("dry_sand").contact(&tracks, FMTV_WEIGHT_N);
        assert!(!c.immobilized);
        // Friction ground: all tracks are driven.
        let road = terrain_by_name("hard_road")
            .unwrap()
            .contact(&tracks, FMTV_WEIGHT_N);
        assert!((road.max_traction_n - 0.8 * FMTV_WEIGHT_N).abs() < 1e-6);
    }

    #[test]
    fn contact_is_finite_for_any_normal_force() {
        for t in table1_terrains()
            .into_iter()
            .chain([on_soil("snow_us"), on_soil("heavy_clay_40")])
        {
            for n in [
                0.0,
                -5.0,
                1e-12,
                1e4,
                1e12,
                f64::NAN,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ] {
                let c = t.contact(&fmtv(100_000.0), n);
                assert!(c.max_traction_n.is_finite() && c.motion_resistance_n.is_finite());
                assert!(c.max_traction_n >= 0.0 && c.motion_resistance_n >= 0.0);
            }
        }
    }

    #[test]
    fn bad_gear_and_terrain_values_name_their_field() {
        let RunningGear::Wheels(w) = fmtv(100_000.0) else {
            unreachable!()
        };
        let err = RunningGear::wheels(WheelSet {
            driven: 7,
            ..w.clone()
        })
        .unwrap_err();
        assert_eq!(err.field, "wheels.driven");
        let err = RunningGear::wheels(WheelSet {
            section_height_m: 0.6,
            ..w.clone()
        })
        .unwrap_err();
        assert_eq!(err.field, "wheels.section_height_m");
        let err = RunningGear::tracks(TrackSet {
            count: 2,
            contact_length_m: f64::NAN,
            width_m: 0.5,
            ground_clearance_m: 0.4,
        })
        .unwrap_err();
        assert_eq!(err.field, "tracks.contact_length_m");
        let mut t = terrain_by_name("secondary_mud").unwrap();
        if let Traction::Soil(s) = &mut t.traction {
            s.cohesion_pa = -1.0;
        }
        assert_eq!(
            t.validate().unwrap_err().field,
            "terrain[secondary_mud].traction.soil.cohesion_pa"
        );
    }

    #[test]
    fn hilly_profile_repeats_every_two_kilometres() {
        let hills = terrain_by_name("hilly_cross_country").unwrap().grade;
        // Halfway up the first ramp: 125 m → 5 %; the 20 % peak at 1250 m;
        // one period later the same values; the profile averages zero.
        assert!((hills.grade_pct_at(125.0) - 5.0).abs() < 1e-12);
        assert!((hills.grade_pct_at(1250.0) - 20.0).abs() < 1e-12);
        assert!((hills.grade_pct_at(2125.0) - 5.0).abs() < 1e-9);
        assert!((hills.grade_pct_at(5750.0) + 20.0).abs() < 1e-9);
        let mean: f64 = (0..2000)
            .map(|m| hills.grade_pct_at(f64::from(m) + 0.5))
            .sum::<f64>()
            / 2000.0;
        assert!(mean.abs() < 1e-9);
        assert_eq!(
            terrain_by_name("level_cross_country")
                .unwrap()
                .grade
                .grade_pct_at(900.0),
            0.0
        );
        // Odd distances read the start of the profile instead of panicking.
        for d in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(hills.grade_pct_at(d), 0.0);
        }
        // Without repeat the profile holds its end value past the table.
        let once = GradeProfile::ByDistance {
            grade_pct: Table1d::new("g", vec![0.0, 100.0], vec![0.0, 6.0]).unwrap(),
            repeat: false,
        };
        assert_eq!(once.grade_pct_at(150.0), 6.0);
        assert_eq!(once.grade_pct_at(50.0), 3.0);
        assert_eq!(once.grade_pct_at(f64::NAN), 0.0);
    }
}
