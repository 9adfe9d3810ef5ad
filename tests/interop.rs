//! Our codec against independent implementations, through case files (tests/python/README.md):
//! - rosbags (pure Python): `tests/golden/rosbags_cases.json`, committed, regenerated and
//!   compared by the test command; decoded values must match and our re-encoding must be
//!   byte-identical;
//! - rclpy (Fast CDR inside rmw_fastrtps, Jazzy and Kilted), made by the test command in the
//!   ROS venvs into `$MAP_SCORER_INTEROP_DIR`: `rclpy_<distro>_raw_cases.json` as rclpy
//!   writes it (alignment padding is uninitialised memory there), whose values must match,
//!   and `rclpy_<distro>_cases.json` with padding zeroed, whose bytes must match ours up to
//!   the end rounding Fast CDR adds to fixed-size types;
//! - the reverse direction: this test writes `rust_cases.json` there for the Python side to
//!   decode with rosbags and rclpy.
//!
//! The rclpy checks need the case files the test command makes in the ROS venvs: they are
//! `#[ignore]`d, so a plain `cargo test` reports them as ignored rather than passed, and
//! scripts/test.sh runs them with `--include-ignored`, `MAP_SCORER_INTEROP_DIR` and
//! `MAP_SCORER_REQUIRE_INTEROP=1`. Run without their files, they fail and say why.

mod common;

use common::interop::{check_cases, read_cases, rust_cases, Bytes};
use std::path::{Path, PathBuf};

fn interop_dir() -> Option<PathBuf> {
    std::env::var_os("MAP_SCORER_INTEROP_DIR").map(PathBuf::from)
}

fn required() -> bool {
    std::env::var("MAP_SCORER_REQUIRE_INTEROP").as_deref() == Ok("1")
}

fn assert_cases(file: &Path, bytes: Bytes) {
    let cases = read_cases(file);
    let (count, failures, padding_only) = check_cases(&cases, bytes);
    eprintln!(
        "{}: {count} cases from {}, {} failures, {padding_only} differing only in padding",
        file.display(),
        cases.producer,
        failures.len()
    );
    assert!(count > 0, "{}: no cases", file.display());
    assert!(
        failures.is_empty(),
        "{} of {count} cases failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn rosbags_golden_cases_decode_and_reencode_byte_identically() {
    let file = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/rosbags_cases.json");
    assert_cases(&file, Bytes::Identical);
    // Every type is covered.
    let cases = read_cases(&file);
    for name in map_scorer::msgs::all_type_names() {
        assert!(
            cases.cases.iter().any(|c| c.type_name == name),
            "no rosbags case for {name}"
        );
    }
}

#[test]
fn rosbags_big_endian_cases_decode_to_the_same_values() {
    let golden = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    let be = read_cases(&golden.join("rosbags_be_cases.json"));
    let le = read_cases(&golden.join("rosbags_cases.json"));
    assert!(be.cases.iter().all(|c| c.cdr.starts_with("00000000")));
    // Values must match; we always write little-endian, so re-encoding a big-endian case
    // must give the little-endian golden bytes of the same value.
    let (count, failures, _) = check_cases(&be, Bytes::ValuesOnly);
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    let relabelled = common::interop::CaseFile {
        producer: be.producer.clone(),
        cases: be
            .cases
            .iter()
            .zip(&le.cases)
            .map(|(b, l)| {
                assert_eq!((&b.type_name, &b.name), (&l.type_name, &l.name));
                common::interop::Case {
                    cdr: l.cdr.clone(),
                    ..b.clone()
                }
            })
            .collect(),
    };
    let (_, failures, _) = check_cases(&relabelled, Bytes::Identical);
    assert!(
        failures.is_empty() && count == le.cases.len(),
        "{}",
        failures.join("\n")
    );
}

fn rclpy_cases(distro: &str, variant: &str, bytes: Bytes) {
    let dir = interop_dir().expect(
        "MAP_SCORER_INTEROP_DIR is not set: scripts/test.sh makes the rclpy case files and runs this",
    );
    let file = dir.join(format!("rclpy_{distro}{variant}_cases.json"));
    assert!(
        file.exists(),
        "{} is missing (required: {}); scripts/test.sh makes it",
        file.display(),
        required()
    );
    assert_cases(&file, bytes);
}

#[test]
#[ignore = "needs the rclpy case files: scripts/test.sh runs it"]
fn rclpy_jazzy_raw_bytes_decode() {
    rclpy_cases("jazzy", "_raw", Bytes::ValuesOnly);
}

#[test]
#[ignore = "needs the rclpy case files: scripts/test.sh runs it"]
fn rclpy_jazzy_bytes_match_ours_once_padding_is_zeroed() {
    rclpy_cases("jazzy", "", Bytes::ModuloPadding);
}

#[test]
#[ignore = "needs the rclpy case files: scripts/test.sh runs it"]
fn rclpy_kilted_raw_bytes_decode() {
    rclpy_cases("kilted", "_raw", Bytes::ValuesOnly);
}

#[test]
#[ignore = "needs the rclpy case files: scripts/test.sh runs it"]
fn rclpy_kilted_bytes_match_ours_once_padding_is_zeroed() {
    rclpy_cases("kilted", "", Bytes::ModuloPadding);
}

#[test]
fn write_rust_cases_for_the_python_side() {
    let cases = rust_cases(6);
    // Our own cases pass our own check (a sanity check of the case machinery itself).
    let (count, failures, _) = check_cases(&cases, Bytes::Identical);
    assert!(failures.is_empty() && count > 100, "{failures:?}");
    if let Some(dir) = interop_dir() {
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("rust_cases.json");
        std::fs::write(&path, serde_json::to_string(&cases).unwrap()).unwrap();
        eprintln!("wrote {count} cases to {}", path.display());
    }
}

#[test]
fn the_case_check_catches_a_wrong_value_and_wrong_bytes() {
    let mut cases = rust_cases(1);
    let original = cases.cases[3].clone();
    // A changed value.
    cases.cases[3].value = serde_json::json!({"x": "0000000000000000"});
    let (_, failures, _) = check_cases(&cases, Bytes::Identical);
    assert_eq!(failures.len(), 1, "{failures:?}");
    // Bytes with an extra padding byte: fine modulo padding, not byte-identical.
    cases.cases[3] = original;
    cases.cases[3].cdr.push_str("00");
    let (_, strict, _) = check_cases(&cases, Bytes::Identical);
    let (_, lenient, padding_only) = check_cases(&cases, Bytes::ModuloPadding);
    assert_eq!((strict.len(), lenient.len(), padding_only), (1, 0, 1));
}
