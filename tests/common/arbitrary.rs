//! Arbitrary message values of any generated type, made by a serde deserializer that reads
//! from a seeded random source instead of bytes. It favours the values that break codecs:
//! integer extremes, NaN, infinities, -0.0, subnormals, empty and long strings, multi-byte
//! UTF-8, and sequences of length 0, 1, 3 and 17.

use serde::de::{self, DeserializeOwned, DeserializeSeed, SeqAccess, Visitor};

/// SplitMix64: small, seedable, good enough for test data.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// A random value of `T`; the same seed always gives the same value.
pub fn arbitrary<T: DeserializeOwned>(seed: u64) -> T {
    let mut source = Source {
        rng: Rng::new(seed),
        depth: 0,
    };
    T::deserialize(&mut source).expect("every generated type can be made up")
}

struct Source {
    rng: Rng,
    depth: usize,
}

#[derive(Debug)]
pub struct Error(String);
impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for Error {}
impl de::Error for Error {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        Error(msg.to_string())
    }
}

const STRINGS: &[&str] = &["", "map", "ünïcödé ✓ 地图 🚗", "base_link", "a"];

impl Source {
    fn int<T: Copy>(&mut self, extremes: &[T], random: impl Fn(u64) -> T) -> T {
        match self.rng.below(4) {
            0 => extremes[self.rng.below(extremes.len() as u64) as usize],
            _ => random(self.rng.next()),
        }
    }
    fn float(&mut self) -> f64 {
        match self.rng.below(12) {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => f64::NEG_INFINITY,
            3 => -0.0,
            4 => 0.0,
            5 => 5e-324,
            6 => 1.7e308,
            _ => {
                let mantissa = (self.rng.next() >> 11) as f64 / (1u64 << 53) as f64;
                let exponent = self.rng.below(40) as i32 - 20;
                let sign = if self.rng.below(2) == 0 { 1.0 } else { -1.0 };
                sign * mantissa * 10f64.powi(exponent)
            }
        }
    }
    fn string(&mut self) -> String {
        match self.rng.below(6) {
            0 => "long ".repeat(60),
            1 => (0..self.rng.below(40))
                .map(|_| char::from(b' ' + self.rng.below(95) as u8))
                .collect(),
            _ => STRINGS[self.rng.below(STRINGS.len() as u64) as usize].to_string(),
        }
    }
    fn length(&mut self) -> usize {
        let choices: &[usize] = if self.depth > 2 {
            &[0, 1, 2]
        } else {
            &[0, 1, 3, 17]
        };
        choices[self.rng.below(choices.len() as u64) as usize]
    }
}

impl<'de> de::Deserializer<'de> for &mut Source {
    type Error = Error;

    fn deserialize_any<V: Visitor<'de>>(self, _v: V) -> Result<V::Value, Error> {
        Err(Error("any".into()))
    }
    fn deserialize_bool<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        v.visit_bool(self.rng.below(2) == 1)
    }
    fn deserialize_i8<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let x = self.int(&[0, -1, i8::MIN, i8::MAX], |r| r as i8);
        v.visit_i8(x)
    }
    fn deserialize_i16<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let x = self.int(&[0, -1, i16::MIN, i16::MAX], |r| r as i16);
        v.visit_i16(x)
    }
    fn deserialize_i32<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let x = self.int(&[0, -1, i32::MIN, i32::MAX], |r| r as i32);
        v.visit_i32(x)
    }
    fn deserialize_i64<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let x = self.int(&[0, -1, i64::MIN, i64::MAX], |r| r as i64);
        v.visit_i64(x)
    }
    fn deserialize_u8<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let x = self.int(&[0, 1, u8::MAX], |r| r as u8);
        v.visit_u8(x)
    }
    fn deserialize_u16<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let x = self.int(&[0, 1, u16::MAX], |r| r as u16);
        v.visit_u16(x)
    }
    fn deserialize_u32<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let x = self.int(&[0, 1, u32::MAX], |r| r as u32);
        v.visit_u32(x)
    }
    fn deserialize_u64<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let x = self.int(&[0, 1, u64::MAX], |r| r);
        v.visit_u64(x)
    }
    fn deserialize_f32<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let x = self.float() as f32;
        v.visit_f32(x)
    }
    fn deserialize_f64<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let x = self.float();
        v.visit_f64(x)
    }
    fn deserialize_char<V: Visitor<'de>>(self, _v: V) -> Result<V::Value, Error> {
        Err(Error("char".into()))
    }
    fn deserialize_str<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let s = self.string();
        v.visit_string(s)
    }
    fn deserialize_string<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        self.deserialize_str(v)
    }
    fn deserialize_bytes<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let n = self.length();
        let bytes: Vec<u8> = (0..n).map(|_| self.rng.next() as u8).collect();
        v.visit_byte_buf(bytes)
    }
    fn deserialize_byte_buf<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        self.deserialize_bytes(v)
    }
    fn deserialize_option<V: Visitor<'de>>(self, _v: V) -> Result<V::Value, Error> {
        Err(Error("option".into()))
    }
    fn deserialize_unit<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        v.visit_unit()
    }
    fn deserialize_unit_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        v: V,
    ) -> Result<V::Value, Error> {
        v.visit_unit()
    }
    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        v: V,
    ) -> Result<V::Value, Error> {
        v.visit_newtype_struct(self)
    }
    fn deserialize_seq<V: Visitor<'de>>(self, v: V) -> Result<V::Value, Error> {
        let left = self.length();
        self.depth += 1;
        let out = v.visit_seq(Elements { source: self, left });
        self.depth -= 1;
        out
    }
    fn deserialize_tuple<V: Visitor<'de>>(self, len: usize, v: V) -> Result<V::Value, Error> {
        v.visit_seq(Elements {
            source: self,
            left: len,
        })
    }
    fn deserialize_tuple_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        len: usize,
        v: V,
    ) -> Result<V::Value, Error> {
        self.deserialize_tuple(len, v)
    }
    fn deserialize_map<V: Visitor<'de>>(self, _v: V) -> Result<V::Value, Error> {
        Err(Error("map".into()))
    }
    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        fields: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, Error> {
        self.deserialize_tuple(fields.len(), v)
    }
    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _: &'static str,
        _: &'static [&'static str],
        _v: V,
    ) -> Result<V::Value, Error> {
        Err(Error("enum".into()))
    }
    fn deserialize_identifier<V: Visitor<'de>>(self, _v: V) -> Result<V::Value, Error> {
        Err(Error("identifier".into()))
    }
    fn deserialize_ignored_any<V: Visitor<'de>>(self, _v: V) -> Result<V::Value, Error> {
        Err(Error("ignored".into()))
    }
}

struct Elements<'a> {
    source: &'a mut Source,
    left: usize,
}

impl<'de> SeqAccess<'de> for Elements<'_> {
    type Error = Error;
    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, Error> {
        if self.left == 0 {
            return Ok(None);
        }
        self.left -= 1;
        seed.deserialize(&mut *self.source).map(Some)
    }
}
