//! The `map_scorer` command line: argument parsing and dispatch only (see `map_scorer::cli`).

use std::process::ExitCode;

fn main() -> ExitCode {
    // Logs to stderr; RUST_LOG overrides the level (info by default).
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
                tracing_subscriber::EnvFilter::new("info,rustdds=warn,ros2_client=warn")
            }),
        )
        .with_writer(std::io::stderr)
        .init();
    match map_scorer::cli::run(std::env::args_os()) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("map_scorer: error: {err:#}");
            ExitCode::from(2)
        }
    }
}
