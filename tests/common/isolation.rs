//! DDS discovery multicasts to the whole network; on these machines every process that opens
//! a DDS participant must run in a private network namespace holding only loopback.
//! `scripts/netns-run` makes one; the README's test command runs the tests inside it.

/// The network interfaces this process can see (per network namespace).
pub fn interfaces() -> Vec<String> {
    std::fs::read_to_string("/proc/net/dev")
        .unwrap_or_default()
        .lines()
        .skip(2)
        .filter_map(|line| line.split(':').next())
        .map(|name| name.trim().to_string())
        .collect()
}

/// True when DDS may be opened: only `lo` is visible. Otherwise says why it refuses; when
/// the test command demands DDS tests (`MAP_SCORER_REQUIRE_DDS=1`), refusing is a failure.
#[must_use]
pub fn dds_allowed(test: &str) -> bool {
    let seen = interfaces();
    if seen == ["lo"] {
        return true;
    }
    let message = format!(
        "{test}: refusing to open DDS outside a private network namespace (interfaces seen: \
         {seen:?}); run it as `scripts/netns-run 'cargo test ...'` or through scripts/test.sh"
    );
    assert!(
        std::env::var("MAP_SCORER_REQUIRE_DDS").as_deref() != Ok("1"),
        "{message}"
    );
    eprintln!("skipped: {message}");
    false
}
