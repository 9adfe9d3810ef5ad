//! Writing CDR: the serde serializer behind [`super::to_vec_with`].

use super::{CdrError, HEADER_LEN};
use serde::ser::{self, Serialize};

pub(super) struct Writer {
    pub(super) buf: Vec<u8>,
    pub(super) big_endian: bool,
}

impl Writer {
    /// Pads with zeros so the next value of `size` bytes is aligned within the body.
    #[inline]
    fn align(&mut self, size: usize) {
        let pos = self.buf.len() - HEADER_LEN;
        let pad = (size - pos % size) % size;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    #[inline]
    fn put<const N: usize>(&mut self, le: [u8; N], be: [u8; N]) {
        self.align(N);
        self.buf
            .extend_from_slice(if self.big_endian { &be } else { &le });
    }

    fn put_len(&mut self, len: usize) -> Result<(), CdrError> {
        let len = u32::try_from(len)
            .map_err(|_| CdrError::Unsupported(format!("a length of {len} (over u32)")))?;
        self.put(len.to_le_bytes(), len.to_be_bytes());
        Ok(())
    }
}

macro_rules! put_number {
    ($($method:ident: $ty:ty),*) => {$(
        #[inline]
        fn $method(self, v: $ty) -> Result<(), CdrError> {
            self.put(v.to_le_bytes(), v.to_be_bytes());
            Ok(())
        }
    )*};
}

impl ser::Serializer for &mut Writer {
    type Ok = ();
    type Error = CdrError;
    type SerializeSeq = Self;
    type SerializeTuple = Self;
    type SerializeTupleStruct = Self;
    type SerializeTupleVariant = ser::Impossible<(), CdrError>;
    type SerializeMap = ser::Impossible<(), CdrError>;
    type SerializeStruct = Self;
    type SerializeStructVariant = ser::Impossible<(), CdrError>;

    fn serialize_bool(self, v: bool) -> Result<(), CdrError> {
        self.buf.push(v as u8);
        Ok(())
    }
    fn serialize_i8(self, v: i8) -> Result<(), CdrError> {
        self.buf.push(v as u8);
        Ok(())
    }
    fn serialize_u8(self, v: u8) -> Result<(), CdrError> {
        self.buf.push(v);
        Ok(())
    }
    put_number!(serialize_i16: i16, serialize_u16: u16, serialize_i32: i32, serialize_u32: u32,
        serialize_i64: i64, serialize_u64: u64, serialize_f32: f32, serialize_f64: f64);

    fn serialize_char(self, _v: char) -> Result<(), CdrError> {
        Err(CdrError::Unsupported("a Rust char (ROS char is u8)".into()))
    }
    fn serialize_str(self, v: &str) -> Result<(), CdrError> {
        self.put_len(v.len() + 1)?;
        self.buf.extend_from_slice(v.as_bytes());
        self.buf.push(0);
        Ok(())
    }
    fn serialize_bytes(self, v: &[u8]) -> Result<(), CdrError> {
        self.put_len(v.len())?;
        self.buf.extend_from_slice(v);
        Ok(())
    }
    fn serialize_none(self) -> Result<(), CdrError> {
        Err(CdrError::Unsupported("an optional value".into()))
    }
    fn serialize_some<T: Serialize + ?Sized>(self, _v: &T) -> Result<(), CdrError> {
        Err(CdrError::Unsupported("an optional value".into()))
    }
    fn serialize_unit(self) -> Result<(), CdrError> {
        Ok(())
    }
    fn serialize_unit_struct(self, _name: &'static str) -> Result<(), CdrError> {
        Ok(())
    }
    fn serialize_unit_variant(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
    ) -> Result<(), CdrError> {
        Err(CdrError::Unsupported("an enum".into()))
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _name: &'static str,
        value: &T,
    ) -> Result<(), CdrError> {
        value.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
        _value: &T,
    ) -> Result<(), CdrError> {
        Err(CdrError::Unsupported("an enum".into()))
    }
    fn serialize_seq(self, len: Option<usize>) -> Result<Self, CdrError> {
        let len =
            len.ok_or_else(|| CdrError::Unsupported("a sequence of unknown length".into()))?;
        self.put_len(len)?;
        Ok(self)
    }
    fn serialize_tuple(self, _len: usize) -> Result<Self, CdrError> {
        Ok(self)
    }
    fn serialize_tuple_struct(self, _name: &'static str, _len: usize) -> Result<Self, CdrError> {
        Ok(self)
    }
    fn serialize_tuple_variant(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
        _len: usize,
    ) -> Result<Self::SerializeTupleVariant, CdrError> {
        Err(CdrError::Unsupported("an enum".into()))
    }
    fn serialize_map(self, _len: Option<usize>) -> Result<Self::SerializeMap, CdrError> {
        Err(CdrError::Unsupported("a map".into()))
    }
    fn serialize_struct(self, _name: &'static str, _len: usize) -> Result<Self, CdrError> {
        Ok(self)
    }
    fn serialize_struct_variant(
        self,
        _name: &'static str,
        _index: u32,
        _variant: &'static str,
        _len: usize,
    ) -> Result<Self::SerializeStructVariant, CdrError> {
        Err(CdrError::Unsupported("an enum".into()))
    }
}

impl ser::SerializeSeq for &mut Writer {
    type Ok = ();
    type Error = CdrError;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), CdrError> {
        value.serialize(&mut **self)
    }
    fn end(self) -> Result<(), CdrError> {
        Ok(())
    }
}

impl ser::SerializeTuple for &mut Writer {
    type Ok = ();
    type Error = CdrError;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), CdrError> {
        value.serialize(&mut **self)
    }
    fn end(self) -> Result<(), CdrError> {
        Ok(())
    }
}

impl ser::SerializeTupleStruct for &mut Writer {
    type Ok = ();
    type Error = CdrError;
    fn serialize_field<T: Serialize + ?Sized>(&mut self, value: &T) -> Result<(), CdrError> {
        value.serialize(&mut **self)
    }
    fn end(self) -> Result<(), CdrError> {
        Ok(())
    }
}

impl ser::SerializeStruct for &mut Writer {
    type Ok = ();
    type Error = CdrError;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        _key: &'static str,
        value: &T,
    ) -> Result<(), CdrError> {
        value.serialize(&mut **self)
    }
    fn end(self) -> Result<(), CdrError> {
        Ok(())
    }
}
