//! The command line: clap definitions and dispatch to the adapters.
//!
//! Parsing only checks what was typed; each subcommand module turns it into real work.

mod interfaces;
mod model;
mod replay;
mod state;

use anyhow::Result;
use clap::{Parser, Subcommand};
use std::ffi::OsString;
use std::process::ExitCode;

/// Scores and prunes the landmarks of a feature map (Berrio et al.), live or from bags.
#[derive(Debug, Parser)]
#[command(name = "map_scorer", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The ROS 2 message types map_scorer speaks: list, show schemas, decode payloads.
    Interfaces(interfaces::Args),
    /// The score model: fit it to a table.
    Model(model::Args),
    /// Score rosbag2 (MCAP) recordings offline, exactly as the live node would.
    Replay(replay::Args),
    /// The state directory: inspect what it holds.
    State(state::Args),
}

/// Runs the command line given by `args` (program name first).
pub fn run<I, T>(args: I) -> Result<ExitCode>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = Cli::parse_from(args);
    match cli.command {
        Command::Interfaces(args) => interfaces::run(args),
        Command::Model(args) => model::run(args),
        Command::Replay(args) => replay::run(args),
        Command::State(args) => state::run(args),
    }
}
