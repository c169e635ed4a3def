//! The `seeker` command: parses arguments and calls the library.

use clap::{Parser, Subcommand};
use seeker::filter_cmd::{self, FilterArgs};

/// Design-space exploration of heavy-duty truck powertrains.
#[derive(Debug, Parser)]
#[command(name = "seeker", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Keep the Pareto-optimal (non-dominated) rows of a CSV of candidates.
    Filter(FilterArgs),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Filter(args) => {
            let config = args.into_config()?;
            let summary = filter_cmd::run(&config)?;
            filter_cmd::report(&config, &summary);
        }
    }
    Ok(())
}
