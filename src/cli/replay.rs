//! `map_scorer replay`: score rosbag2 recordings offline.

use crate::node::names::Names;
use crate::params::Params;
use crate::replay::{replay, ReplayOptions, TimeSource};
use anyhow::{Context, Result};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// ROS 2 parameter file (the node's; section `map_scorer` or `/**`).
    #[arg(long)]
    params_file: Option<PathBuf>,
    /// State directory (overrides state_dir).
    #[arg(long)]
    state: Option<PathBuf>,
    /// Output directory: scored_map.csv, pruned_map.csv, summary.json and the bag `bag/`.
    #[arg(long)]
    out: PathBuf,
    /// The vehicle that drove these bags, recorded with every session and part of its
    /// key (overrides vehicle_id; see `map_scorer state merge`).
    #[arg(long)]
    vehicle_id: Option<String>,
    /// Split a bag into sessions where pose stamps jump by more than this (seconds;
    /// overrides session_gap_s).
    #[arg(long)]
    split_gap: Option<f64>,
    /// Event time: the header stamps (default) or the bag's log time.
    #[arg(long, value_parser = ["header", "log"], default_value = "header")]
    time: String,
    /// No progress and no warnings on the terminal.
    #[arg(long)]
    quiet: bool,
    /// Bags read and accumulated at once (default: the core count). The result is the same
    /// for any N: sessions are merged in bag order.
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
    jobs: Option<u16>,
    /// A `-r` rule the recorded node ran with (repeatable): `from:=to`, `__ns:=/robot1`,
    /// `__node:=name`, as after `--ros-args -r`. The bags' inputs (/tf and /tf_static too)
    /// are read, and the outputs recorded, on the topics that node resolved them to.
    #[arg(long = "remap", value_name = "RULE")]
    remaps: Vec<String>,
    /// rosbag2 directories or bare .mcap files, one session each.
    #[arg(required = true)]
    bags: Vec<PathBuf>,
}

fn progress(done: u64, expected: Option<u64>, elapsed: f64) {
    let rate = done as f64 / elapsed.max(1e-9);
    match expected {
        Some(total) if total > 0 => {
            let eta = (total.saturating_sub(done)) as f64 / rate.max(1.0);
            eprint!(
                "\r  {:>5.1}%  {done}/{total} messages  {:.0} msg/s  ETA {:.0} s   ",
                100.0 * done as f64 / total as f64,
                rate,
                eta
            );
        }
        _ => eprint!("\r  {done} messages  {rate:.0} msg/s   "),
    }
}

pub fn run(args: Args) -> Result<ExitCode> {
    let mut params = Params::default();
    if let Some(file) = &args.params_file {
        for warning in params.apply_file(file, "map_scorer")? {
            if !args.quiet {
                eprintln!("map_scorer: warning: {warning}");
            }
        }
    }
    if let Some(vehicle) = &args.vehicle_id {
        params.core.vehicle_id = vehicle.clone();
    }
    if let Some(gap) = args.split_gap {
        params.core.session_gap_s = gap;
    }
    let state_dir = args
        .state
        .clone()
        .or_else(|| params.core.state_dir.clone())
        .context("no state directory: give --state DIR (or state_dir in the parameter file)")?;
    let show_progress = !args.quiet && std::io::stderr().is_terminal();
    let options = ReplayOptions {
        params,
        state_dir,
        out_dir: args.out.clone(),
        time: if args.time == "log" {
            TimeSource::Log
        } else {
            TimeSource::Header
        },
        progress: show_progress.then_some(progress as fn(u64, Option<u64>, f64)),
        jobs: args
            .jobs
            .map_or_else(crate::replay::default_jobs, usize::from),
        names: Names::from_rules(&args.remaps)?,
    };
    let report = replay(&args.bags, &options)?;
    if show_progress {
        eprintln!();
    }
    if !args.quiet {
        for warning in &report.warnings {
            eprintln!("map_scorer: warning: {warning}");
        }
        eprintln!(
            "replayed {} messages ({} decoded, {} failed, {} on other topics) from {} file(s): {} session(s) completed, {} already known; \
             streaming {:.2} s, session ends {:.2} s; outputs in {}",
            report.messages.read,
            report.messages.decoded,
            report.messages.failed,
            report.messages.ignored,
            report.files.len(),
            report.completed,
            report.duplicates,
            report.streaming_s,
            report.session_end_s,
            args.out.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}
