//! Case files: messages with their canonical value and CDR bytes, exchanged with the Python
//! implementations (rosbags, rclpy). Format: tests/python/README.md.

use super::arbitrary::arbitrary;
use super::canonical::to_canonical;
use map_scorer::msgs::{visit_all_types, RosMessage, TypeVisitor};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::Path;

#[derive(Debug, Serialize, Deserialize)]
pub struct CaseFile {
    pub producer: String,
    pub cases: Vec<Case>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Case {
    #[serde(rename = "type")]
    pub type_name: String,
    pub name: String,
    pub value: Value,
    pub cdr: String,
}

pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

pub fn unhex(text: &str) -> Vec<u8> {
    (0..text.len() / 2)
        .map(|i| u8::from_str_radix(&text[2 * i..2 * i + 2], 16).expect("hex"))
        .collect()
}

pub fn read_cases(path: &Path) -> CaseFile {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read case file {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("bad case file {}: {e}", path.display()))
}

/// How strictly re-encoded bytes must match the producer's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bytes {
    /// Byte for byte (rosbags: the same conventions as ours).
    Identical,
    /// Equal after ignoring the two encapsulation option bytes and up to 3 trailing zero
    /// bytes (Fast CDR rounds a fixed-size payload up to a multiple of 4); for rclpy files
    /// made with `--zero-padding`.
    ModuloPadding,
    /// Values only: for rclpy's raw output, whose alignment padding is uninitialised memory.
    ValuesOnly,
}

/// Whether `theirs` is `ours` plus trailing zero bytes, option bytes aside: at most 3 (Fast
/// CDR rounds to 4) and 7 more per empty sequence in the value (its size estimate aligns
/// after an empty sequence's count, where the serializer writes nothing): what
/// `Bytes::ModuloPadding` accepts.
fn equal_modulo_padding(ours: &[u8], theirs: &[u8], value: &serde_json::Value) -> bool {
    fn empty_arrays(v: &serde_json::Value) -> usize {
        match v {
            serde_json::Value::Array(a) if a.is_empty() => 1,
            serde_json::Value::Array(a) => a.iter().map(empty_arrays).sum(),
            serde_json::Value::Object(o) => o.values().map(empty_arrays).sum(),
            _ => 0,
        }
    }
    let extra = theirs.len().wrapping_sub(ours.len());
    extra <= 3 + 7 * empty_arrays(value)
        && ours.len() >= 4
        && ours[..2] == theirs[..2]
        && ours[4..] == theirs[4..ours.len()]
        && theirs[ours.len()..].iter().all(|b| *b == 0)
}

/// Decodes every case, compares its canonical value and re-encodes it. Returns
/// (cases checked, failure messages, cases whose bytes differed only by padding).
pub fn check_cases(file: &CaseFile, bytes: Bytes) -> (usize, Vec<String>, usize) {
    struct Check<'a> {
        cases: &'a [Case],
        bytes: Bytes,
        seen: Vec<bool>,
        failures: Vec<String>,
        padding_only: usize,
    }
    impl TypeVisitor for Check<'_> {
        fn visit<T: RosMessage>(&mut self) {
            for (i, case) in self.cases.iter().enumerate() {
                if case.type_name != T::ROS_NAME {
                    continue;
                }
                self.seen[i] = true;
                let label = format!("{} {}", case.type_name, case.name);
                let payload = unhex(&case.cdr);
                let decoded = match T::from_cdr(&payload) {
                    Ok(v) => v,
                    Err(e) => {
                        self.failures.push(format!("{label}: does not decode: {e}"));
                        continue;
                    }
                };
                let value = to_canonical(&decoded);
                if value != case.value {
                    self.failures.push(format!(
                        "{label}: decoded value differs\n  ours:   {value}\n  theirs: {}",
                        case.value
                    ));
                    continue;
                }
                let ours = decoded.to_cdr();
                if self.bytes != Bytes::ValuesOnly && ours != payload {
                    let close = equal_modulo_padding(&ours, &payload, &case.value);
                    if self.bytes == Bytes::ModuloPadding && close {
                        self.padding_only += 1;
                    } else {
                        self.failures.push(format!(
                            "{label}: re-encoded bytes differ\n  ours:   {}\n  theirs: {}",
                            hex(&ours),
                            case.cdr
                        ));
                    }
                }
            }
        }
    }
    let mut check = Check {
        cases: &file.cases,
        bytes,
        seen: vec![false; file.cases.len()],
        failures: Vec::new(),
        padding_only: 0,
    };
    visit_all_types(&mut check);
    for (case, seen) in file.cases.iter().zip(&check.seen) {
        if !seen {
            check
                .failures
                .push(format!("{} {}: unknown type", case.type_name, case.name));
        }
    }
    (file.cases.len(), check.failures, check.padding_only)
}

/// Our own cases for every type: the default value and `per_type` arbitrary ones.
pub fn rust_cases(per_type: u64) -> CaseFile {
    struct Make(Vec<Case>, u64);
    impl TypeVisitor for Make {
        fn visit<T: RosMessage>(&mut self) {
            let mut push = |name: String, value: T| {
                self.0.push(Case {
                    type_name: T::ROS_NAME.to_string(),
                    name,
                    value: to_canonical(&value),
                    cdr: hex(&value.to_cdr()),
                })
            };
            push("default".into(), T::default());
            // An empty message's placeholder member is always 0 in rclpy: nothing to vary.
            let per_type = if T::FIELDS.is_empty() { 0 } else { self.1 };
            for seed in 0..per_type {
                push(format!("random_{seed}"), arbitrary::<T>(seed * 7919 + 1));
            }
        }
    }
    let mut make = Make(Vec::new(), per_type);
    visit_all_types(&mut make);
    CaseFile {
        producer: "map_scorer-rust".into(),
        cases: make.0,
    }
}
