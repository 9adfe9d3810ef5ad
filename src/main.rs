//! The `map_scorer` command line: argument parsing and dispatch only (see `map_scorer::cli`).

use std::process::ExitCode;

fn main() -> ExitCode {
    // Logs to stderr (and, for the node, /rosout); RUST_LOG overrides the level (info by
    // default), the node's --log-level overrides both.
    map_scorer::logging::init();
    match map_scorer::cli::run(std::env::args_os()) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("map_scorer: error: {err:#}");
            ExitCode::from(2)
        }
    }
}
