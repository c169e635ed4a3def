//! The `seeker` command: parses arguments and calls the library.

use clap::{Parser, Subcommand};
use seeker::terrain_cmd::{self, TerrainArgs};

/// Design-space exploration of heavy-duty truck powertrains.
#[derive(Debug, Parser)]
#[command(name = "seeker", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Bekker terramechanics of one wheel or track on a soil: sinkage,
    /// resistances, thrust, drawbar pull and whether it is immobilized
    Terrain(TerrainArgs),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Terrain(args) => {
            let config = args.into_config()?;
            let report = terrain_cmd::run(&config);
            if config.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!("{}", report.to_text());
            }
        }
    }
    Ok(())
}
