//! The `seeker terrain` command: one wheel or track on one soil, by Bekker.
//!
//! This module owns the command's arguments, their validation into a
//! [`TerrainConfig`] (including reading a user soil from TOML), and the
//! report it prints. The physics is `sim_core::bekker`; nothing here computes
//! a force of its own.

use std::path::{Path, PathBuf};

use clap::{ArgGroup, Args};
use serde::Serialize;
use sim_core::ParamError;
use sim_core::bekker::{self, SoilContact, Tire, TireMode, Wheel};
use sim_core::soils::{Soil, soil_by_name, soil_presets};

/// Arguments of `seeker terrain`.
#[derive(Debug, Clone, Args)]
#[command(group(ArgGroup::new("soil_source").required(true).args(["soil", "soil_file"])))]
#[command(group(ArgGroup::new("gear").required(true).args(["wheel_load_n", "track_load_n"])))]
pub struct TerrainArgs {
    /// Preset soil from Wong (2008) Table 2.3, e.g. dry_sand, lete_sand, clayey_soil_55
    #[arg(long)]
    pub soil: Option<String>,
    /// TOML file holding one soil (fields as in sim_core::soils::Soil, SI units)
    #[arg(long, value_name = "F.toml")]
    pub soil_file: Option<PathBuf>,
    /// Load on one wheel, N
    #[arg(long, requires = "diameter_m")]
    pub wheel_load_n: Option<f64>,
    /// Wheel diameter, m
    #[arg(long, requires = "wheel_load_n")]
    pub diameter_m: Option<f64>,
    /// Tire inflation pressure, kPa; without it the wheel is rigid
    #[arg(long, requires = "wheel_load_n")]
    pub inflation_kpa: Option<f64>,
    /// Tire carcass stiffness as a pressure, kPa
    #[arg(long, requires = "inflation_kpa", default_value_t = 0.0)]
    pub carcass_kpa: f64,
    /// Tire section height (largest deflection), m; defaults to D/2, no limit short of the rim
    #[arg(long, requires = "inflation_kpa")]
    pub section_height_m: Option<f64>,
    /// Load on one track, N
    #[arg(long, requires_all = ["track_length_m", "clearance_m"])]
    pub track_load_n: Option<f64>,
    /// Length of track on the ground, m
    #[arg(long, requires = "track_load_n")]
    pub track_length_m: Option<f64>,
    /// Belly clearance of the tracked vehicle, m (sinkage beyond it immobilizes)
    #[arg(long, requires = "track_load_n")]
    pub clearance_m: Option<f64>,
    /// Width of the wheel or track, m
    #[arg(long)]
    pub width_m: f64,
    /// Slip at which thrust and drawbar pull are reported, 0 to 1
    #[arg(long, default_value_t = 0.2)]
    pub slip: f64,
    /// Print JSON instead of text
    #[arg(long)]
    pub json: bool,
}

/// Why the arguments could not become a configuration.
#[derive(Debug, thiserror::Error)]
pub enum TerrainCmdError {
    #[error("unknown soil {name:?}; known soils: {known}")]
    UnknownSoil { name: String, known: String },
    #[error("cannot read soil file {path}: {source}")]
    ReadSoilFile {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot parse soil file {path}: {message}")]
    ParseSoilFile { path: PathBuf, message: String },
    #[error("{0}")]
    Invalid(#[from] ParamError),
    #[error("give either --wheel-load-n with --diameter-m, or --track-load-n")]
    NoGear,
}

/// The element the command evaluates.
#[derive(Debug, Clone, PartialEq)]
pub enum Element {
    Wheel {
        wheel: Wheel,
        load_n: f64,
    },
    Track {
        contact_length_m: f64,
        width_m: f64,
        clearance_m: f64,
        load_n: f64,
    },
}

/// Validated inputs of `seeker terrain`.
#[derive(Debug, Clone, PartialEq)]
pub struct TerrainConfig {
    pub soil: Soil,
    pub element: Element,
    pub slip: f64,
    pub json: bool,
}

/// Reads one soil from a TOML file and validates it.
pub fn read_soil_file(path: &Path) -> Result<Soil, TerrainCmdError> {
    use seeker_model::inputs::InputError;
    let text =
        seeker_model::files::read_bounded(path, seeker_model::files::Kind::SOIL).map_err(|e| {
            let source = match e {
                InputError::Read { error, .. } => error,
                InputError::Parse { message, .. } => {
                    std::io::Error::new(std::io::ErrorKind::InvalidData, message)
                }
                other => std::io::Error::new(std::io::ErrorKind::InvalidData, other.to_string()),
            };
            TerrainCmdError::ReadSoilFile {
                path: path.to_path_buf(),
                source,
            }
        })?;
    let soil: Soil = toml::from_str(&text).map_err(|e| TerrainCmdError::ParseSoilFile {
        path: path.to_path_buf(),
        message: seeker_model::parse::toml_message(&e),
    })?;
    soil.validate()?;
    Ok(soil)
}

impl TerrainArgs {
    /// Resolves the soil and checks every number, naming the flag at fault.
    pub fn into_config(self) -> Result<TerrainConfig, TerrainCmdError> {
        let soil = match (&self.soil, &self.soil_file) {
            (_, Some(path)) => read_soil_file(path)?,
            (Some(name), None) => {
                soil_by_name(name).ok_or_else(|| TerrainCmdError::UnknownSoil {
                    name: name.clone(),
                    known: soil_presets()
                        .iter()
                        .map(|s| s.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                })?
            }
            (None, None) => {
                return Err(ParamError::new("--soil", "give --soil or --soil-file").into());
            }
        };
        let width_m = sim_core::error::positive("--width-m", self.width_m)?;
        let slip = sim_core::error::in_range("--slip", self.slip, 0.0, 1.0)?;
        let element = match (self.wheel_load_n, self.diameter_m, self.track_load_n) {
            (Some(load), Some(diameter), None) => {
                let load_n = sim_core::error::non_negative("--wheel-load-n", load)?;
                let diameter_m = sim_core::error::positive("--diameter-m", diameter)?;
                let tire = match self.inflation_kpa {
                    None => None,
                    Some(p) => {
                        let inflation = sim_core::error::positive("--inflation-kpa", p)?;
                        let carcass =
                            sim_core::error::non_negative("--carcass-kpa", self.carcass_kpa)?;
                        let section_height_m = match self.section_height_m {
                            None => diameter_m / 2.0,
                            Some(h) => sim_core::error::in_range(
                                "--section-height-m",
                                h,
                                f64::MIN_POSITIVE,
                                diameter_m / 2.0,
                            )?,
                        };
                        Some(Tire {
                            inflation_pressure_pa: inflation * 1e3,
                            carcass_pressure_pa: carcass * 1e3,
                            section_height_m,
                        })
                    }
                };
                Element::Wheel {
                    wheel: Wheel {
                        diameter_m,
                        width_m,
                        tire,
                    },
                    load_n,
                }
            }
            (None, None, Some(load)) => Element::Track {
                load_n: sim_core::error::non_negative("--track-load-n", load)?,
                contact_length_m: sim_core::error::positive(
                    "--track-length-m",
                    self.track_length_m.unwrap_or(f64::NAN),
                )?,
                clearance_m: sim_core::error::positive(
                    "--clearance-m",
                    self.clearance_m.unwrap_or(f64::NAN),
                )?,
                width_m,
            },
            _ => return Err(TerrainCmdError::NoGear),
        };
        Ok(TerrainConfig {
            soil,
            element,
            slip,
            json: self.json,
        })
    }
}

/// What `seeker terrain` reports, in SI units.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TerrainReport {
    pub soil: String,
    /// "wheel" or "track".
    pub element: &'static str,
    /// "rigid" or "elastic" for a tire, absent for a rigid wheel or a track.
    pub tire_mode: Option<&'static str>,
    /// Present for a tire: the pressure its inflation plus carcass pressure
    /// is compared against.
    pub critical_ground_pressure_pa: Option<f64>,
    pub load_n: f64,
    pub sinkage_m: f64,
    pub sinkage_limit_m: f64,
    pub ground_pressure_pa: f64,
    pub contact_length_m: f64,
    pub compaction_resistance_n: f64,
    pub bulldozing_resistance_n: f64,
    pub motion_resistance_n: f64,
    pub slip: f64,
    pub thrust_n: f64,
    pub max_thrust_n: f64,
    pub drawbar_pull_n: f64,
    pub immobilized: bool,
    /// Why it is immobilized, absent when it is not.
    pub immobilized_reason: Option<String>,
}

/// Evaluates the element on the soil.
pub fn run(config: &TerrainConfig) -> TerrainReport {
    let soil = &config.soil;
    let (element, contact, critical): (_, SoilContact, _) = match &config.element {
        Element::Wheel { wheel, load_n } => (
            "wheel",
            bekker::wheel_on_soil(soil, wheel, *load_n),
            wheel.tire.map(|_| {
                bekker::critical_ground_pressure_pa(soil, *load_n, wheel.diameter_m, wheel.width_m)
            }),
        ),
        Element::Track {
            contact_length_m,
            width_m,
            clearance_m,
            load_n,
        } => (
            "track",
            bekker::track_on_soil(soil, *contact_length_m, *width_m, *clearance_m, *load_n),
            None,
        ),
    };
    let motion = contact.motion_resistance_n();
    let reason = if contact.sinkage_immobilized() {
        Some(format!(
            "sinkage {:.3} m is at or beyond the limit of {:.3} m ({})",
            contact.sinkage_m,
            contact.sinkage_limit_m,
            if element == "wheel" {
                "D/6, where Bekker's wheel model stops holding"
            } else {
                "the belly clearance"
            }
        ))
    } else if contact.max_thrust_n <= motion {
        Some(format!(
            "maximum thrust {:.0} N does not exceed motion resistance {:.0} N",
            contact.max_thrust_n, motion
        ))
    } else {
        None
    };
    TerrainReport {
        soil: soil.name.clone(),
        element,
        tire_mode: contact.tire_mode.map(|m| match m {
            TireMode::Rigid => "rigid",
            TireMode::Elastic => "elastic",
        }),
        critical_ground_pressure_pa: critical,
        load_n: contact.load_n,
        sinkage_m: contact.sinkage_m,
        sinkage_limit_m: contact.sinkage_limit_m,
        ground_pressure_pa: contact.ground_pressure_pa,
        contact_length_m: contact.contact_length_m,
        compaction_resistance_n: contact.compaction_resistance_n,
        bulldozing_resistance_n: contact.bulldozing_resistance_n,
        motion_resistance_n: motion,
        slip: config.slip,
        thrust_n: contact.thrust_n(soil, config.slip),
        max_thrust_n: contact.max_thrust_n,
        drawbar_pull_n: contact.drawbar_pull_n(soil, config.slip),
        immobilized: reason.is_some(),
        immobilized_reason: reason,
    }
}

impl TerrainReport {
    /// The report as aligned text, pressures in kPa and forces in N.
    pub fn to_text(&self) -> String {
        let mut lines = vec![
            format!("soil:                    {}", self.soil),
            format!("element:                 {}", self.element),
        ];
        if let (Some(mode), Some(pgcr)) = (self.tire_mode, self.critical_ground_pressure_pa) {
            lines.push(format!(
                "tire mode:               {mode} (critical ground pressure {:.1} kPa)",
                pgcr / 1e3
            ));
        }
        lines.extend([
            format!("load:                    {:.1} N", self.load_n),
            format!(
                "sinkage:                 {:.4} m (limit {:.4} m)",
                self.sinkage_m, self.sinkage_limit_m
            ),
            format!(
                "ground pressure:         {:.1} kPa",
                self.ground_pressure_pa / 1e3
            ),
            format!("contact length:          {:.4} m", self.contact_length_m),
            format!(
                "compaction resistance:   {:.1} N",
                self.compaction_resistance_n
            ),
            format!(
                "bulldozing resistance:   {:.1} N",
                self.bulldozing_resistance_n
            ),
            format!("total motion resistance: {:.1} N", self.motion_resistance_n),
            format!(
                "thrust at slip {:.2}:     {:.1} N",
                self.slip, self.thrust_n
            ),
            format!("maximum thrust:          {:.1} N", self.max_thrust_n),
            format!("drawbar pull:            {:.1} N", self.drawbar_pull_n),
            match &self.immobilized_reason {
                Some(why) => format!("immobilized:             yes, {why}"),
                None => "immobilized:             no".to_string(),
            },
        ]);
        lines.join("\n")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wheel_args() -> TerrainArgs {
        TerrainArgs {
            soil: Some("lete_sand".into()),
            soil_file: None,
            wheel_load_n: Some(25_000.0),
            diameter_m: Some(1.18),
            inflation_kpa: Some(100.0),
            carcass_kpa: 30.0,
            section_height_m: None,
            track_load_n: None,
            track_length_m: None,
            clearance_m: None,
            width_m: 0.395,
            slip: 0.2,
            json: false,
        }
    }

    #[test]
    fn kilopascals_become_pascals_and_section_height_defaults_to_half_the_diameter() {
        let config = wheel_args().into_config().unwrap();
        let Element::Wheel { wheel, load_n } = config.element else {
            panic!("expected a wheel")
        };
        assert_eq!(load_n, 25_000.0);
        let tire = wheel.tire.unwrap();
        assert_eq!(tire.inflation_pressure_pa, 100_000.0);
        assert_eq!(tire.carcass_pressure_pa, 30_000.0);
        assert_eq!(tire.section_height_m, 0.59);
    }

    #[test]
    fn bad_numbers_name_their_flag() {
        let field = |args: TerrainArgs| match args.into_config() {
            Err(TerrainCmdError::Invalid(e)) => e.field,
            other => panic!("expected a parameter error, got {other:?}"),
        };
        assert_eq!(
            field(TerrainArgs {
                width_m: 0.0,
                ..wheel_args()
            }),
            "--width-m"
        );
        assert_eq!(
            field(TerrainArgs {
                inflation_kpa: Some(f64::NAN),
                ..wheel_args()
            }),
            "--inflation-kpa"
        );
        assert_eq!(
            field(TerrainArgs {
                section_height_m: Some(0.7),
                ..wheel_args()
            }),
            "--section-height-m"
        );
        assert_eq!(
            field(TerrainArgs {
                slip: -0.1,
                ..wheel_args()
            }),
            "--slip"
        );
    }

    #[test]
    fn report_text_carries_every_required_line() {
        let report = run(&wheel_args().into_config().unwrap());
        let text = report.to_text();
        for label in [
            "sinkage:",
            "compaction resistance:",
            "total motion resistance:",
            "thrust at slip 0.20:",
            "maximum thrust:",
            "drawbar pull:",
            "immobilized:             no",
        ] {
            assert!(text.contains(label), "missing {label:?} in\n{text}");
        }
        // Drawbar pull is thrust less motion resistance.
        assert!(
            (report.drawbar_pull_n - (report.thrust_n - report.motion_resistance_n)).abs() < 1e-9
        );
    }
}
