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

/// Refuses (fails the test, opening nothing) unless DDS may be opened: only `lo` is
/// visible. DDS tests are `#[ignore]`d, so a plain `cargo test` reports them as ignored;
/// scripts/test.sh runs them inside a namespace with `--include-ignored`.
pub fn require_isolation(test: &str) {
    let seen = interfaces();
    assert!(
        seen == ["lo"],
        "{test}: refusing to open DDS outside a private network namespace (interfaces seen: \
         {seen:?}); run it as `scripts/netns-run 'cargo test -- --include-ignored'` or through \
         scripts/test.sh"
    );
}
