//! The `seeker cycle` command: a driving cycle built from a mission profile
//! for one truck, written as a time-based CSV with the terrain of every
//! sample, with a summary per terrain.
//!
//! This module owns the command's arguments, their validation into a
//! [`CycleConfig`], the call into `sim_core::mission` and the report. The
//! limits and the cycle construction are sim-core's; nothing here computes
//! physics of its own.

use std::fmt::Write as _;
use std::path::PathBuf;

use clap::{ArgGroup, Args, ValueEnum};
use serde::Serialize;
use sim_core::ParamError;
use sim_core::mission::{BuildError, CycleKind, SegmentSummary, Target, build_cycle};
use sim_core::spec::ControllerKind;

use seeker_model::cycle_io::{cycle_csv, load_micro_trips, load_mission};
use seeker_model::design::PowertrainKind;
use seeker_model::inputs::{InputError, load_truck};
use seeker_model::units::mph;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum KindArg {
    /// 5 s idle, linear acceleration, cruise, linear deceleration per terrain.
    Linear,
    /// Measured micro-trips from --micro-trips DIR, clipped to the limits.
    Real,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PowertrainArg {
    Conventional,
    Series,
}

/// Arguments of `seeker cycle`.
#[derive(Debug, Clone, Args)]
#[command(group(ArgGroup::new("target").required(true).args(["duration_s", "distance_m"])))]
pub struct CycleArgs {
    /// Vehicle file (TOML), e.g. examples/fmtv.toml
    #[arg(long)]
    pub vehicle: PathBuf,
    /// Mission profile (TOML), e.g. examples/mission.toml
    #[arg(long)]
    pub mission: PathBuf,
    /// Build the cycle to this duration, s (shares are shares of time)
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Build the cycle to this distance, m (shares are shares of distance)
    #[arg(long)]
    pub distance_m: Option<f64>,
    #[arg(long, value_enum)]
    pub kind: KindArg,
    /// Seed of the micro-trip draw (real cycles)
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Folder of time-based cycle CSVs to cut micro-trips from (required for --kind real)
    #[arg(long, value_name = "DIR")]
    pub micro_trips: Option<PathBuf>,
    /// Powertrain whose sustained limits bound the cycle
    #[arg(long, value_enum, default_value = "conventional")]
    pub powertrain: PowertrainArg,
    /// Tire pressure, kPa, instead of the vehicle file's (central tire
    /// inflation); simulate the cycle with the same pressure (`seeker
    /// simulate --inflation-kpa`)
    #[arg(long)]
    pub inflation_kpa: Option<f64>,
    /// Where to write the cycle: time_s,speed_mps,grade_pct,terrain
    #[arg(long)]
    pub out: PathBuf,
    /// Print the summary as JSON instead of a table
    #[arg(long)]
    pub json: bool,
}

/// Validated inputs of `seeker cycle`.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleConfig {
    pub vehicle: PathBuf,
    pub mission: PathBuf,
    pub target: Target,
    pub real: Option<RealSource>,
    pub powertrain: PowertrainKind,
    pub inflation_pressure_pa: Option<f64>,
    pub out: PathBuf,
    pub json: bool,
}

/// Where a real-world cycle's micro-trips come from.
#[derive(Debug, Clone, PartialEq)]
pub struct RealSource {
    pub dir: PathBuf,
    pub seed: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum CycleCmdError {
    #[error("{0}")]
    Invalid(#[from] ParamError),
    #[error("--kind real needs --micro-trips DIR, a folder of measured cycle CSVs")]
    NoMicroTripDir,
    #[error("--micro-trips is only used with --kind real")]
    UnusedMicroTripDir,
    #[error("{0}")]
    Pressure(String),
    #[error(transparent)]
    Input(#[from] InputError),
    #[error("{path}: {error}")]
    Vehicle { path: PathBuf, error: ParamError },
    #[error(transparent)]
    Build(#[from] BuildError),
    #[error("cannot write {path}: {error}")]
    Write {
        path: PathBuf,
        error: std::io::Error,
    },
}

impl CycleArgs {
    /// Checks every number and flag combination, naming the flag at fault.
    pub fn into_config(self) -> Result<CycleConfig, CycleCmdError> {
        let target = match (self.duration_s, self.distance_m) {
            (Some(d), None) => Target::DurationS(sim_core::error::positive("--duration-s", d)?),
            (None, Some(x)) => Target::DistanceM(sim_core::error::positive("--distance-m", x)?),
            _ => {
                return Err(ParamError::new(
                    "--duration-s",
                    "give exactly one of --duration-s and --distance-m",
                )
                .into());
            }
        };
        let real = match (self.kind, self.micro_trips) {
            (KindArg::Real, Some(dir)) => Some(RealSource {
                dir,
                seed: self.seed,
            }),
            (KindArg::Real, None) => return Err(CycleCmdError::NoMicroTripDir),
            (KindArg::Linear, Some(_)) => return Err(CycleCmdError::UnusedMicroTripDir),
            (KindArg::Linear, None) => None,
        };
        // The same check as `simulate --inflation-kpa`, so that a cycle is
        // never built for a pressure the test run on it would refuse.
        let inflation_pressure_pa = match self.inflation_kpa {
            Some(kpa) => Some(
                seeker_model::ranges::inflation_pressure_pa(kpa)
                    .map_err(CycleCmdError::Pressure)?,
            ),
            None => None,
        };
        Ok(CycleConfig {
            vehicle: self.vehicle,
            mission: self.mission,
            target,
            real,
            powertrain: match self.powertrain {
                PowertrainArg::Conventional => PowertrainKind::Conventional,
                PowertrainArg::Series => PowertrainKind::Series,
            },
            inflation_pressure_pa,
            out: self.out,
            json: self.json,
        })
    }
}

/// One terrain's line of the summary, SI and the units users read.
#[derive(Debug, Clone, Serialize)]
pub struct TerrainLine {
    pub terrain: String,
    pub target_share: f64,
    pub share: f64,
    pub duration_s: f64,
    pub distance_m: f64,
    pub attainable_top_speed_mps: f64,
    pub attainable_top_speed_mph: f64,
    pub attainable_max_accel_mps2: f64,
    pub attainable_max_decel_mps2: f64,
    pub max_speed_mps: f64,
    pub max_speed_mph: f64,
    pub max_accel_mps2: f64,
    pub min_grade_pct: f64,
    pub max_grade_pct: f64,
    pub immobilized: bool,
    pub micro_trips_used: usize,
    pub micro_trips_clipped: usize,
    pub micro_trips_rejected: usize,
    pub linear_filler: bool,
}

impl From<&SegmentSummary> for TerrainLine {
    fn from(s: &SegmentSummary) -> Self {
        Self {
            terrain: s.terrain.clone(),
            target_share: s.target_share,
            share: s.share,
            duration_s: s.duration_s,
            distance_m: s.distance_m,
            attainable_top_speed_mps: s.attainable_top_speed_mps,
            attainable_top_speed_mph: mph(s.attainable_top_speed_mps),
            attainable_max_accel_mps2: s.attainable_peak_accel_mps2,
            attainable_max_decel_mps2: s.attainable_max_decel_mps2,
            max_speed_mps: s.max_speed_mps,
            max_speed_mph: mph(s.max_speed_mps),
            max_accel_mps2: s.max_accel_mps2,
            min_grade_pct: s.min_grade_pct,
            max_grade_pct: s.max_grade_pct,
            immobilized: s.immobilized,
            micro_trips_used: s.micro_trips_used,
            micro_trips_clipped: s.micro_trips_clipped,
            micro_trips_rejected: s.micro_trips_rejected,
            linear_filler: s.linear_filler,
        }
    }
}

/// What `seeker cycle` reports.
#[derive(Debug, Clone, Serialize)]
pub struct CycleReport {
    pub out: String,
    pub kind: &'static str,
    pub powertrain: &'static str,
    pub inflation_pressure_pa: f64,
    pub samples: usize,
    pub duration_s: f64,
    pub distance_m: f64,
    pub micro_trips_available: Option<usize>,
    pub terrains: Vec<TerrainLine>,
}

impl CycleReport {
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{} cycle for the {} truck at {:.0} kPa tire pressure: {} samples, {:.1} s, {:.3} km, written to {}",
            self.kind,
            self.powertrain,
            self.inflation_pressure_pa / 1e3,
            self.samples,
            self.duration_s,
            self.distance_m / 1e3,
            self.out
        );
        if let Some(n) = self.micro_trips_available {
            let _ = writeln!(out, "micro-trips in the database: {n}");
        }
        let _ = writeln!(
            out,
            "{:<20} {:>6} {:>6} {:>8} {:>9} {:>15} {:>8} {:>15} {:>8} {:>11}  notes",
            "terrain",
            "target",
            "share",
            "time s",
            "dist km",
            "top m/s (mph)",
            "acc m/s2",
            "max m/s (mph)",
            "max acc",
            "trips/clip/rej"
        );
        for t in &self.terrains {
            let mut notes = vec![];
            if t.immobilized {
                notes.push("immobilized".to_string());
            }
            if t.linear_filler {
                notes.push("linear filler".to_string());
            }
            if t.max_grade_pct > t.min_grade_pct {
                notes.push(format!(
                    "grade {} to {} %",
                    t.min_grade_pct, t.max_grade_pct
                ));
            }
            let _ = writeln!(
                out,
                "{:<20} {:>6.3} {:>6.3} {:>8.1} {:>9.3} {:>6.2} ({:>5.1}) {:>8.3} {:>6.2} ({:>5.1}) {:>8.3} {:>4}/{}/{}  {}",
                t.terrain,
                t.target_share,
                t.share,
                t.duration_s,
                t.distance_m / 1e3,
                t.attainable_top_speed_mps,
                t.attainable_top_speed_mph,
                t.attainable_max_accel_mps2,
                t.max_speed_mps,
                t.max_speed_mph,
                t.max_accel_mps2,
                t.micro_trips_used,
                t.micro_trips_clipped,
                t.micro_trips_rejected,
                notes.join(", ")
            );
        }
        let _ = write!(
            out,
            "top/acc: attainable limits (sustained power, traction, braking, worst grade of the \
             terrain); max: what the cycle demands; trips: micro-trips used/clipped, database \
             trips rejected"
        );
        out
    }
}

/// Builds the cycle, writes it and returns the summary.
pub fn run(cfg: &CycleConfig) -> Result<CycleReport, CycleCmdError> {
    let mut truck = load_truck(&cfg.vehicle)?;
    if let Some(p) = cfg.inflation_pressure_pa {
        truck.spec.vehicle.tires.inflation_pressure_pa = p;
    }
    let param = |error| CycleCmdError::Vehicle {
        path: cfg.vehicle.clone(),
        error,
    };
    let mission = load_mission(&cfg.mission)?;
    let trips = match &cfg.real {
        Some(src) => load_micro_trips(&src.dir)?,
        None => vec![],
    };
    let kind = match &cfg.real {
        Some(src) => CycleKind::RealWorld {
            trips: &trips,
            seed: src.seed,
        },
        None => CycleKind::Linear,
    };
    let vehicle = truck.spec.vehicle(&truck.base_engine).map_err(param)?;
    let built = match cfg.powertrain {
        PowertrainKind::Conventional => {
            let pt = truck.spec.conventional(&truck.base_engine).map_err(param)?;
            build_cycle(&vehicle, &pt, &mission, cfg.target, kind)?
        }
        PowertrainKind::Series => {
            let pt = truck
                .spec
                .series_with_maps(
                    &truck.base_engine,
                    &truck.machine_maps,
                    &vehicle,
                    ControllerKind::Ecms,
                )
                .map_err(param)?;
            build_cycle(&vehicle, &pt, &mission, cfg.target, kind)?
        }
    };
    std::fs::write(&cfg.out, cycle_csv(&built.cycle)).map_err(|error| CycleCmdError::Write {
        path: cfg.out.clone(),
        error,
    })?;
    Ok(CycleReport {
        out: cfg.out.display().to_string(),
        kind: if cfg.real.is_some() {
            "real-world"
        } else {
            "linear-mode"
        },
        powertrain: match cfg.powertrain {
            PowertrainKind::Conventional => "conventional",
            PowertrainKind::Series => "series-hybrid",
        },
        inflation_pressure_pa: truck.spec.vehicle.tires.inflation_pressure_pa,
        samples: built.cycle.len(),
        duration_s: built.cycle.duration_s(),
        distance_m: built.cycle.distance_m(),
        micro_trips_available: cfg.real.as_ref().map(|_| trips.len()),
        terrains: built.segments.iter().map(TerrainLine::from).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args() -> CycleArgs {
        CycleArgs {
            vehicle: "v.toml".into(),
            mission: "m.toml".into(),
            duration_s: Some(600.0),
            distance_m: None,
            kind: KindArg::Linear,
            seed: 1,
            micro_trips: None,
            powertrain: PowertrainArg::Conventional,
            inflation_kpa: None,
            out: "c.csv".into(),
            json: false,
        }
    }

    #[test]
    fn flags_are_checked_and_named() {
        let c = args().into_config().unwrap();
        assert_eq!(c.target, Target::DurationS(600.0));
        let err = CycleArgs {
            duration_s: Some(-1.0),
            ..args()
        }
        .into_config()
        .unwrap_err();
        assert!(err.to_string().starts_with("invalid --duration-s"), "{err}");
        let err = CycleArgs {
            kind: KindArg::Real,
            ..args()
        }
        .into_config()
        .unwrap_err();
        assert!(matches!(err, CycleCmdError::NoMicroTripDir));
        let err = CycleArgs {
            inflation_kpa: Some(f64::NAN),
            ..args()
        }
        .into_config()
        .unwrap_err();
        assert!(
            err.to_string()
                .starts_with("--inflation-kpa (as vehicle.tires.inflation_pressure_pa): "),
            "{err}"
        );
        let c = CycleArgs {
            inflation_kpa: Some(100.0),
            duration_s: None,
            distance_m: Some(5e3),
            ..args()
        }
        .into_config()
        .unwrap();
        assert_eq!(c.inflation_pressure_pa, Some(100_000.0));
        assert_eq!(c.target, Target::DistanceM(5e3));
    }
}
