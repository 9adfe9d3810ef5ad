//! The OMG CDR encoding of ROS 2 messages, as rmw_fastrtps, rosbag2 and rustdds carry them.
//!
//! A payload is a 4-byte encapsulation header followed by the body. The header's first two
//! bytes name the representation (`00 01` CDR little-endian, `00 00` CDR big-endian); the two
//! option bytes are ignored on input (Fast CDR may store a padding count there). Primitives are
//! aligned to their own size counted from the end of the header; `string` is a u32 length that
//! includes the terminating NUL, the bytes, then the NUL; `T[]` is a u32 count then the
//! elements; `T[N]` is the elements alone. Up to 3 trailing padding bytes are accepted.
//!
//! The codec is a serde data format, so the generated message types (and ros2-client, which
//! uses serde too) share one description of the field layout. Decoding never panics: every
//! read is bounds-checked and a declared length is checked against the bytes left before
//! anything is allocated, so random bytes give an error value, never a crash or an OOM.

mod walks;
mod writer;

pub use walks::{
    matched_landmarks, pose_with_covariance_stamped, MatchedLandmarksParts, PoseWithCovarianceParts,
};

use serde::de::{self, DeserializeSeed, SeqAccess, Visitor};
use serde::ser::{self, Serialize};
use std::fmt;
use writer::Writer;

/// The length of the encapsulation header.
pub const HEADER_LEN: usize = 4;
/// The encapsulation header we write: CDR little-endian, no options.
pub const HEADER_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// The encapsulation header of CDR big-endian.
pub const HEADER_BE: [u8; 4] = [0x00, 0x00, 0x00, 0x00];

/// Why a payload could not be decoded (or, rarely, a value encoded). Offsets count from the
/// start of the payload, header included.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[allow(missing_docs)] // the fields are named for what each message prints
pub enum CdrError {
    /// Fewer than 4 bytes: not even an encapsulation header.
    #[error("payload of {len} bytes is too short for the 4-byte CDR encapsulation header")]
    NoHeader { len: usize },
    /// A representation other than plain CDR (for example XCDR2 or parameter lists).
    #[error(
        "unsupported CDR representation id 0x{id:04x} (expected 0x0001 CDR_LE or 0x0000 CDR_BE)"
    )]
    UnknownRepresentation { id: u16 },
    /// The payload ended inside a value.
    #[error("payload ends at byte {len}, but reading {what} at byte {offset} needs {needed} more")]
    Truncated {
        what: &'static str,
        offset: usize,
        needed: usize,
        len: usize,
    },
    /// A string or sequence length that runs past the end of the payload.
    #[error("{what} at byte {offset} declares length {length}, but only {remaining} bytes remain")]
    LengthPastEnd {
        what: &'static str,
        offset: usize,
        length: u64,
        remaining: usize,
    },
    /// String bytes that are not UTF-8.
    #[error("string at byte {offset} is not valid UTF-8")]
    InvalidUtf8 { offset: usize },
    /// A string whose last byte is not the NUL terminator.
    #[error("string at byte {offset} is not NUL-terminated")]
    MissingNul { offset: usize },
    /// A bool byte other than 0 or 1.
    #[error("bool at byte {offset} has value {value} (expected 0 or 1)")]
    InvalidBool { offset: usize, value: u8 },
    /// More bytes after the message than alignment padding explains: usually the wrong type.
    #[error(
        "{count} bytes left after the message (more than padding can explain): wrong message type?"
    )]
    TrailingBytes { count: usize },
    /// A serde construct that CDR cannot carry (a bug in a type, not in the input).
    #[error("CDR cannot carry {0}")]
    Unsupported(String),
    /// A message from serde's own machinery.
    #[error("{0}")]
    Custom(String),
}

impl ser::Error for CdrError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        CdrError::Custom(msg.to_string())
    }
}

impl de::Error for CdrError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        CdrError::Custom(msg.to_string())
    }
}

/// Byte order of a payload body.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endianness {
    /// CDR_LE, representation id 0x0001: what ROS 2 writes on x86 and ARM.
    Little,
    /// CDR_BE, representation id 0x0000.
    Big,
}

/// Encodes a message as a CDR little-endian payload (header included), as rosbag2 stores it.
pub fn to_vec<T: Serialize + ?Sized>(value: &T) -> Result<Vec<u8>, CdrError> {
    to_vec_with(value, Endianness::Little)
}

/// Encodes a message with the given byte order (big-endian exists for tests and old peers).
pub fn to_vec_with<T: Serialize + ?Sized>(
    value: &T,
    endianness: Endianness,
) -> Result<Vec<u8>, CdrError> {
    let mut writer = Writer {
        buf: Vec::with_capacity(64),
        big_endian: endianness == Endianness::Big,
    };
    writer.buf.extend_from_slice(match endianness {
        Endianness::Little => &HEADER_LE,
        Endianness::Big => &HEADER_BE,
    });
    value.serialize(&mut writer)?;
    Ok(writer.buf)
}

/// Decodes a CDR payload (header included). Accepts CDR little- and big-endian, ignores the
/// option bytes and up to 3 trailing padding bytes.
pub fn from_slice<T: de::DeserializeOwned>(payload: &[u8]) -> Result<T, CdrError> {
    let mut reader = Reader::of(payload)?;
    let value = T::deserialize(&mut reader)?;
    reader.end()?;
    Ok(value)
}

// ---------------------------------------------------------------------------------------------
// Reading

struct Reader<'de> {
    body: &'de [u8],
    pos: usize,
    big_endian: bool,
    /// Empty sequences read: each lets Fast CDR's payload run up to 7 bytes longer (see
    /// [`from_slice`]).
    empty_sequences: usize,
}

/// 8-byte unsigned values checked to be in the payload ([`Reader::aligned_words`]).
struct Words<'de> {
    bytes: &'de [u8],
    big_endian: bool,
}

impl Words<'_> {
    /// The values, in the payload's byte order.
    #[inline]
    fn iter(&self) -> impl Iterator<Item = u64> + '_ {
        self.bytes.chunks_exact(8).map(|b| {
            let raw: [u8; 8] = b.try_into().expect("chunks of 8");
            if self.big_endian {
                u64::from_be_bytes(raw)
            } else {
                u64::from_le_bytes(raw)
            }
        })
    }
}

/// `fn u32(&mut self, what)` etc.: an unsigned integer in the payload's byte order.
macro_rules! uint_readers {
    ($($ty:ident),*) => {$(
        #[inline]
        fn $ty(&mut self, what: &'static str) -> Result<$ty, CdrError> {
            let raw = self.array::<{ std::mem::size_of::<$ty>() }>(what)?;
            Ok(if self.big_endian { $ty::from_be_bytes(raw) } else { $ty::from_le_bytes(raw) })
        }
    )*};
}

impl<'de> Reader<'de> {
    /// A reader of `payload`'s body, after checking its encapsulation header.
    fn of(payload: &'de [u8]) -> Result<Self, CdrError> {
        if payload.len() < HEADER_LEN {
            return Err(CdrError::NoHeader { len: payload.len() });
        }
        let id = u16::from_be_bytes([payload[0], payload[1]]);
        let big_endian = match id {
            0x0001 => false,
            0x0000 => true,
            _ => return Err(CdrError::UnknownRepresentation { id }),
        };
        Ok(Reader {
            body: &payload[HEADER_LEN..],
            pos: 0,
            big_endian,
            empty_sequences: 0,
        })
    }

    /// Checks what is left after the value.
    fn end(&self) -> Result<(), CdrError> {
        let count = self.body.len() - self.pos;
        // Bytes past the data: Fast CDR rounds a payload up to a multiple of 4, and its
        // length is the typesupport's size estimate, which aligns to the element size after
        // the count of every sequence, empty ones included, where the serializer writes no
        // padding (rclpy's PruneMap request with empty keep_ids and drop_ids ends 8 bytes
        // past its data).
        if count > 3 + 7 * self.empty_sequences {
            return Err(CdrError::TrailingBytes { count });
        }
        Ok(())
    }

    uint_readers! { u32, u64 }

    /// A `std_msgs/Header`, as the generated type reads it: the stamp `(sec, nanosec)` and
    /// the frame_id (for the direct walks above).
    fn header(&mut self) -> Result<((i32, u32), &'de str), CdrError> {
        let sec = self.u32("int32")? as i32;
        let nanosec = self.u32("uint32")?;
        Ok(((sec, nanosec), self.string()?))
    }

    /// A sequence's element count, counting an empty one (see [`Reader::end`]).
    fn sequence_length(&mut self) -> Result<usize, CdrError> {
        let count = self.length("sequence length", 1)?;
        if count == 0 {
            self.empty_sequences += 1;
        }
        Ok(count)
    }

    /// The payload offset (header included) of the body position `pos`.
    fn offset(&self, pos: usize) -> usize {
        pos + HEADER_LEN
    }

    /// Takes `n` bytes after aligning to `align`, or says what is missing.
    #[inline]
    fn take(&mut self, n: usize, align: usize, what: &'static str) -> Result<&'de [u8], CdrError> {
        let start = self.pos + (align - self.pos % align) % align;
        match start.checked_add(n) {
            Some(end) if end <= self.body.len() => {
                self.pos = end;
                Ok(&self.body[start..end])
            }
            _ => Err(CdrError::Truncated {
                what,
                offset: self.offset(start.min(self.body.len())),
                needed: (start + n).saturating_sub(self.body.len()),
                len: self.body.len() + HEADER_LEN,
            }),
        }
    }

    /// `n` consecutive 8-byte unsigned values after aligning to 8, when all of them are
    /// there (then taken); None, taking nothing, when not.
    #[inline]
    fn aligned_words(&mut self, n: usize) -> Option<Words<'de>> {
        let start = self.pos + (8 - self.pos % 8) % 8;
        let end = start.checked_add(n.checked_mul(8)?)?;
        let bytes = self.body.get(start..end)?;
        self.pos = end;
        Some(Words {
            bytes,
            big_endian: self.big_endian,
        })
    }

    #[inline]
    fn array<const N: usize>(&mut self, what: &'static str) -> Result<[u8; N], CdrError> {
        let bytes = self.take(N, N, what)?;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        Ok(out)
    }

    /// Reads a u32 length and checks it against the bytes left, so that no allocation is
    /// made for a length that cannot be real. Each element takes at least `min_element` bytes.
    fn length(&mut self, what: &'static str, min_element: usize) -> Result<usize, CdrError> {
        let at = self.offset(self.pos);
        let raw = self.array::<4>(what)?;
        let length = if self.big_endian {
            u32::from_be_bytes(raw)
        } else {
            u32::from_le_bytes(raw)
        } as usize;
        let remaining = self.body.len() - self.pos;
        if length.saturating_mul(min_element) > remaining {
            return Err(CdrError::LengthPastEnd {
                what,
                offset: at,
                length: length as u64,
                remaining,
            });
        }
        Ok(length)
    }

    fn string(&mut self) -> Result<&'de str, CdrError> {
        let length = self.length("string length", 1)?;
        if length == 0 {
            // Not what ROS writes (it always writes the NUL), but some DDS vendors do.
            return Ok("");
        }
        let at = self.offset(self.pos);
        let bytes = self.take(length, 1, "string")?;
        let (text, nul) = bytes.split_at(length - 1);
        if nul != [0] {
            return Err(CdrError::MissingNul { offset: at });
        }
        std::str::from_utf8(text).map_err(|_| CdrError::InvalidUtf8 { offset: at })
    }
}

macro_rules! get_number {
    ($($method:ident: $ty:ty => $visit:ident, $what:literal);* $(;)?) => {$(
        #[inline]
        fn $method<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, CdrError> {
            const N: usize = std::mem::size_of::<$ty>();
            let raw = self.array::<N>($what)?;
            let v = if self.big_endian { <$ty>::from_be_bytes(raw) } else { <$ty>::from_le_bytes(raw) };
            visitor.$visit(v)
        }
    )*};
}

impl<'de> de::Deserializer<'de> for &mut Reader<'de> {
    type Error = CdrError;

    fn deserialize_any<V: Visitor<'de>>(self, _visitor: V) -> Result<V::Value, CdrError> {
        Err(CdrError::Unsupported(
            "self-describing reads (CDR needs the type)".into(),
        ))
    }

    fn deserialize_bool<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, CdrError> {
        let at = self.offset(self.pos);
        match self.array::<1>("bool")?[0] {
            0 => visitor.visit_bool(false),
            1 => visitor.visit_bool(true),
            value => Err(CdrError::InvalidBool { offset: at, value }),
        }
    }

    get_number! {
        deserialize_i8: i8 => visit_i8, "int8";
        deserialize_u8: u8 => visit_u8, "uint8";
        deserialize_i16: i16 => visit_i16, "int16";
        deserialize_u16: u16 => visit_u16, "uint16";
        deserialize_i32: i32 => visit_i32, "int32";
        deserialize_u32: u32 => visit_u32, "uint32";
        deserialize_i64: i64 => visit_i64, "int64";
        deserialize_u64: u64 => visit_u64, "uint64";
        deserialize_f32: f32 => visit_f32, "float32";
        deserialize_f64: f64 => visit_f64, "float64";
    }

    fn deserialize_char<V: Visitor<'de>>(self, _visitor: V) -> Result<V::Value, CdrError> {
        Err(CdrError::Unsupported("a Rust char (ROS char is u8)".into()))
    }
    fn deserialize_str<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, CdrError> {
        visitor.visit_borrowed_str(self.string()?)
    }
    fn deserialize_string<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, CdrError> {
        visitor.visit_borrowed_str(self.string()?)
    }
    fn deserialize_bytes<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, CdrError> {
        let length = self.length("byte sequence length", 1)?;
        visitor.visit_borrowed_bytes(self.take(length, 1, "byte sequence")?)
    }
    fn deserialize_byte_buf<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, CdrError> {
        self.deserialize_bytes(visitor)
    }
    fn deserialize_option<V: Visitor<'de>>(self, _visitor: V) -> Result<V::Value, CdrError> {
        Err(CdrError::Unsupported("an optional value".into()))
    }
    fn deserialize_unit<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, CdrError> {
        visitor.visit_unit()
    }
    fn deserialize_unit_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, CdrError> {
        visitor.visit_unit()
    }
    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, CdrError> {
        visitor.visit_newtype_struct(self)
    }
    fn deserialize_seq<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, CdrError> {
        let count = self.sequence_length()?;
        visitor.visit_seq(Elements {
            reader: self,
            left: count,
        })
    }
    fn deserialize_tuple<V: Visitor<'de>>(
        self,
        len: usize,
        visitor: V,
    ) -> Result<V::Value, CdrError> {
        visitor.visit_seq(Elements {
            reader: self,
            left: len,
        })
    }
    fn deserialize_tuple_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        len: usize,
        visitor: V,
    ) -> Result<V::Value, CdrError> {
        self.deserialize_tuple(len, visitor)
    }
    fn deserialize_map<V: Visitor<'de>>(self, _visitor: V) -> Result<V::Value, CdrError> {
        Err(CdrError::Unsupported("a map".into()))
    }
    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        fields: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, CdrError> {
        self.deserialize_tuple(fields.len(), visitor)
    }
    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        _visitor: V,
    ) -> Result<V::Value, CdrError> {
        Err(CdrError::Unsupported("an enum".into()))
    }
    fn deserialize_identifier<V: Visitor<'de>>(self, _visitor: V) -> Result<V::Value, CdrError> {
        Err(CdrError::Unsupported("field identifiers".into()))
    }
    fn deserialize_ignored_any<V: Visitor<'de>>(self, _visitor: V) -> Result<V::Value, CdrError> {
        Err(CdrError::Unsupported("skipping values".into()))
    }
    fn is_human_readable(&self) -> bool {
        false
    }
}

/// The elements of a sequence, fixed array or struct, read in order.
struct Elements<'a, 'de> {
    reader: &'a mut Reader<'de>,
    left: usize,
}

impl<'de> SeqAccess<'de> for Elements<'_, 'de> {
    type Error = CdrError;
    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, CdrError> {
        if self.left == 0 {
            return Ok(None);
        }
        self.left -= 1;
        seed.deserialize(&mut *self.reader).map(Some)
    }
    fn size_hint(&self) -> Option<usize> {
        Some(self.left)
    }
}

/// serde for fixed arrays longer than 32 elements (`float64[36]` covariances), which serde's
/// own impls stop short of. Use as `#[serde(with = "crate::msgs::cdr::fixed_array")]`.
pub mod fixed_array {
    use serde::de::{self, Deserialize, Deserializer, SeqAccess, Visitor};
    use serde::ser::{Serialize, SerializeTuple, Serializer};
    use std::fmt;
    use std::marker::PhantomData;

    /// Writes the N elements with no length prefix.
    pub fn serialize<S: Serializer, T: Serialize, const N: usize>(
        array: &[T; N],
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        let mut tuple = serializer.serialize_tuple(N)?;
        for element in array {
            tuple.serialize_element(element)?;
        }
        tuple.end()
    }

    /// Reads exactly N elements.
    pub fn deserialize<'de, D, T, const N: usize>(deserializer: D) -> Result<[T; N], D::Error>
    where
        D: Deserializer<'de>,
        T: Deserialize<'de>,
    {
        struct ArrayVisitor<T, const N: usize>(PhantomData<T>);
        impl<'de, T: Deserialize<'de>, const N: usize> Visitor<'de> for ArrayVisitor<T, N> {
            type Value = [T; N];
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "an array of {N} elements")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[T; N], A::Error> {
                let mut elements = Vec::with_capacity(N);
                while elements.len() < N {
                    match seq.next_element()? {
                        Some(element) => elements.push(element),
                        None => return Err(de::Error::invalid_length(elements.len(), &self)),
                    }
                }
                elements
                    .try_into()
                    .map_err(|_| de::Error::invalid_length(N, &self))
            }
        }
        deserializer.deserialize_tuple(N, ArrayVisitor::<T, N>(PhantomData))
    }
}
