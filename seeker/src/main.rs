//! The `seeker` command: parses arguments and calls the library.

use clap::Parser;

/// Design-space exploration of heavy-duty truck powertrains.
#[derive(Debug, Parser)]
#[command(name = "seeker", version, about)]
struct Cli {}

fn main() -> anyhow::Result<()> {
    let _cli = Cli::parse();
    Ok(())
}
