//! Helpers shared by the integration tests: a canonical value form that two independent
//! codecs can be compared in, and a generator of arbitrary message values.
//!
//! The canonical form is the exchange format with the Python side (tests/python/README.md):
//! a JSON object per message, integers and bools as JSON, strings as JSON strings, floats as
//! the 16 hex digits of their binary64 bit pattern ("nan" for any NaN), arrays as lists.

#![allow(dead_code)]

pub mod arbitrary;
pub mod canonical;
pub mod interop;
pub mod isolation;
