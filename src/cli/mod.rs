//! The command line: clap definitions and dispatch to the adapters.
//!
//! Parsing only checks what was typed; each subcommand module turns it into real work.

mod demo;
mod eval;
mod export;
mod interfaces;
mod model;
mod replay;
mod simulate;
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
    /// Run the ROS 2 node beside the localiser: `map_scorer node --ros-args ...` (or just
    /// `map_scorer --ros-args ...`, as launch_ros starts an executable).
    Node {
        /// `--ros-args` and what follows: -p name:=value, --params-file FILE, -r from:=to,
        /// -r __ns:=/ns, -r __node:=name.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        ros_args: Vec<String>,
    },
    /// Score rosbag2 (MCAP) recordings offline, exactly as the live node would.
    Replay(replay::Args),
    /// The state directory: inspect what it holds.
    State(state::Args),
    /// Simulate the built-in campus: weekly drives as rosbag2 bags, with ground truth.
    Simulate(simulate::Args),
    /// Localise held-out drives with an EKF on maps pruned at increasing drop rates.
    Eval(eval::Args),
    /// The whole method in one command: simulate, replay, fit, prune, evaluate, report.
    Demo(demo::Args),
    /// The selection in force (or a what-if one) as pruned_map.csv and GeoJSON.
    Export(export::Args),
}

/// Runs the command line given by `args` (program name first).
pub fn run<I, T>(args: I) -> Result<ExitCode>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let args: Vec<OsString> = args.into_iter().map(Into::into).collect();
    // Started with only `--ros-args ...` (as launch_ros does): the node.
    if args.get(1).is_some_and(|a| a == "--ros-args") {
        let rest: Vec<String> = args[1..]
            .iter()
            .map(|a| a.to_string_lossy().into_owned())
            .collect();
        return crate::node::run::run(&rest);
    }
    let cli = Cli::parse_from(args);
    match cli.command {
        Command::Interfaces(args) => interfaces::run(args),
        Command::Model(args) => model::run(args),
        Command::Node { ros_args } => crate::node::run::run(&ros_args),
        Command::Replay(args) => replay::run(args),
        Command::State(args) => state::run(args),
        Command::Simulate(args) => simulate::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Demo(args) => demo::run(args),
        Command::Export(args) => export::run(args),
    }
}
