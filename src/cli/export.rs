//! `map_scorer export`: the selection in force of a state (or a what-if selection given on
//! the command line, nothing stored) as files a localiser or a GIS loads (see
//! [`crate::export`]).

use crate::core::Sessions;
use crate::export::{self, Origin};
use crate::params::Params;
use crate::pipeline::{
    map_with_candidates, restore_stored, score, score_candidates, selection_inputs,
};
use crate::selection::modes::PruneMode;
use crate::selection::policy::SelectionInForce;
use crate::store::StateStore;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::process::ExitCode;

/// `map_scorer export`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The state directory.
    #[arg(long)]
    state: PathBuf,
    /// Output directory (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Formats, comma-separated: csv (pruned_map.csv), geojson (pruned_map.geojson and
    /// scored_map.geojson).
    #[arg(long, default_value = "csv")]
    format: String,
    /// The map frame's geodetic origin, LAT,LON in degrees (the frame is taken as
    /// east-north-up metres there); needed for geojson.
    #[arg(long, allow_hyphen_values = true)]
    origin: Option<String>,
    /// A what-if selection instead of the one in force (nothing is stored): auto,
    /// drop_fraction or keep_count. The state's pins still apply.
    #[arg(long)]
    mode: Option<String>,
    /// With --mode drop_fraction: the fraction in [0, 1).
    #[arg(long)]
    drop_fraction: Option<f64>,
    /// With --mode keep_count: the landmark budget.
    #[arg(long)]
    keep_count: Option<u64>,
    /// ROS 2 parameter file (core and model parameters).
    #[arg(long)]
    params_file: Option<PathBuf>,
}

/// The what-if mode of the command line, if any.
fn what_if(args: &Args) -> Result<Option<PruneMode>> {
    let Some(mode) = args.mode.as_deref() else {
        if args.drop_fraction.is_some() || args.keep_count.is_some() {
            bail!("--drop-fraction and --keep-count go with --mode drop_fraction / keep_count");
        }
        return Ok(None);
    };
    Ok(Some(match mode {
        "auto" => PruneMode::Auto,
        "drop_fraction" => {
            let f = args
                .drop_fraction
                .context("--mode drop_fraction needs --drop-fraction F")?;
            if !(0.0..1.0).contains(&f) {
                bail!("--drop-fraction must lie in [0, 1), got {f}");
            }
            PruneMode::DropFraction(f)
        }
        "keep_count" => PruneMode::KeepCount(
            args.keep_count
                .context("--mode keep_count needs --keep-count K")?,
        ),
        other => bail!("unknown --mode {other} (auto, drop_fraction, keep_count)"),
    }))
}

pub fn run(args: Args) -> Result<ExitCode> {
    let mut params = Params::default();
    if let Some(file) = &args.params_file {
        for warning in params.apply_file(file, "map_scorer")? {
            eprintln!("map_scorer: warning: {warning}");
        }
    }
    let formats = export::parse_formats(&args.format)?;
    let origin = args.origin.as_deref().map(Origin::parse).transpose()?;
    if formats.contains(&export::Format::GeoJson) && origin.is_none() {
        bail!(export::ExportError::NoOrigin);
    }
    let mode = what_if(&args)?;
    if !args.state.is_dir() {
        bail!("{}: no such state directory", args.state.display());
    }
    let (store, _) = StateStore::open_read_only(&args.state)
        .with_context(|| format!("opening state directory {}", args.state.display()))?;
    // From the snapshot where one holds (a large state opens in about a second instead of
    // merging every session), never writing one: export only reads.
    let (mut core, warnings) = restore_stored(&params.core, &store, false)?;
    for warning in warnings {
        eprintln!("map_scorer: warning: {warning}");
    }
    if core.session_count() == 0 {
        bail!(
            "{}: the state holds no completed session: nothing is scored yet",
            args.state.display()
        );
    }
    let mut policy: SelectionInForce = store.selection()?.unwrap_or_default();
    if let Some(mode) = mode {
        policy.mode = mode;
    }
    let rows = core.predictors(Sessions::Completed);
    let snapshot = score(
        &rows,
        &params.model,
        core.session_count(),
        &policy,
        &selection_inputs(&core, &params.model),
    )?;
    // The candidates the selection added are in the map the localiser loads.
    let candidates = score_candidates(&mut core, &snapshot, &params.model, &policy);
    let map = map_with_candidates(&snapshot, Some(&candidates));
    let files = export::files(&map, &formats, origin)?;
    let written = export::write_all(&args.out, &files)?;
    println!(
        "{} ({}): {}",
        snapshot.summary.selection,
        if mode.is_some() {
            "what-if, nothing stored"
        } else {
            "the selection in force"
        },
        written
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(ExitCode::SUCCESS)
}
