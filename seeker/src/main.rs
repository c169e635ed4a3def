//! The `seeker` command: parses arguments into a validated config and calls
//! the library.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use seeker::cycle_cmd::{self, CycleArgs};
use seeker::filter_cmd::{self, FilterArgs};
use seeker::simulate::{PowertrainKind, SimulateConfig, TestSpec, simulate};
use seeker::terrain_cmd::{self, TerrainArgs};
use sim_core::spec::ControllerKind;

/// Design-space exploration of heavy-duty truck powertrains.
#[derive(Debug, Parser)]
#[command(name = "seeker", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulate one design on a driving cycle or an acceleration test.
    Simulate(SimulateArgs),
    /// Keep the Pareto-optimal (non-dominated) rows of a CSV of candidates.
    Filter(FilterArgs),
    /// Bekker terramechanics of one wheel or track on a soil: sinkage,
    /// resistances, thrust, drawbar pull and whether it is immobilized.
    Terrain(TerrainArgs),
    /// Build a driving cycle from a mission profile within the truck's
    /// attainable speed and acceleration on each terrain.
    Cycle(CycleArgs),
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum PowertrainArg {
    Conventional,
    Series,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ControllerArg {
    Ecms,
    Thermostat,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum TestArg {
    /// Full power from rest: top speed, 0-30 and 0-50 mph, distance in 10 s.
    Accel,
}

#[derive(Debug, clap::Args)]
struct SimulateArgs {
    /// Vehicle file (TOML), e.g. examples/fmtv.toml.
    #[arg(long)]
    vehicle: PathBuf,
    #[arg(long, value_enum)]
    powertrain: PowertrainArg,
    /// Driving cycle CSV: time_s,speed_mps,grade_pct[,terrain].
    #[arg(long, conflicts_with = "test", required_unless_present = "test")]
    cycle: Option<PathBuf>,
    /// Run an acceleration test instead of a cycle.
    #[arg(long, value_enum)]
    test: Option<TestArg>,
    /// Grade of the acceleration test, percent.
    #[arg(long, default_value_t = 0.0, requires = "test")]
    grade_pct: f64,
    /// Terrain of the acceleration test, and of a cycle without a terrain column.
    #[arg(long, default_value = "hard_road")]
    terrain: String,
    /// Design variables, name=value,... (axle_ratio, engine_hp, generator_kw,
    /// storage_type, storage_parallel, storage_series, cell_resistance_ohm,
    /// motor_peak_torque_nm, payload_kg).
    #[arg(long)]
    design: Option<String>,
    #[arg(long, value_enum, default_value = "ecms")]
    controller: ControllerArg,
    /// Write the per-step time series to this CSV.
    #[arg(long, requires = "cycle")]
    trace: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

impl SimulateArgs {
    fn into_config(self) -> anyhow::Result<SimulateConfig> {
        if !self.grade_pct.is_finite() {
            anyhow::bail!(
                "--grade-pct must be a finite number, got {}",
                self.grade_pct
            );
        }
        let test = match (self.cycle, self.test) {
            (Some(path), None) => TestSpec::Cycle(path),
            (None, Some(TestArg::Accel)) => TestSpec::Accel {
                grade_pct: self.grade_pct,
            },
            _ => anyhow::bail!("give either --cycle FILE or --test accel"),
        };
        Ok(SimulateConfig {
            vehicle: self.vehicle,
            powertrain: match self.powertrain {
                PowertrainArg::Conventional => PowertrainKind::Conventional,
                PowertrainArg::Series => PowertrainKind::Series,
            },
            test,
            terrain: self.terrain,
            design: seeker::design::parse_assignments(self.design.as_deref().unwrap_or(""))?,
            controller: match self.controller {
                ControllerArg::Ecms => ControllerKind::Ecms,
                ControllerArg::Thermostat => ControllerKind::Thermostat,
            },
            trace: self.trace,
            json: self.json,
        })
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Simulate(args) => {
            let cfg = args.into_config()?;
            let report = simulate(&cfg)?;
            if cfg.json {
                println!("{}", report.json());
            } else {
                print!("{}", report.table());
            }
        }
        Command::Terrain(args) => {
            let config = args.into_config()?;
            let report = terrain_cmd::run(&config);
            if config.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!("{}", report.to_text());
            }
        }
        Command::Filter(args) => {
            let config = args.into_config()?;
            let summary = filter_cmd::run(&config)?;
            filter_cmd::report(&config, &summary);
        }
        Command::Cycle(args) => {
            let config = args.into_config()?;
            let report = cycle_cmd::run(&config)?;
            if config.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!("{}", report.to_text());
            }
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
