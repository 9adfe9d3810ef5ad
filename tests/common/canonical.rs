//! A serde serializer into the canonical JSON form.

use serde::ser::{self, Serialize};
use serde_json::{Map, Value};

#[derive(Debug)]
pub struct Error(String);

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for Error {}
impl ser::Error for Error {
    fn custom<T: std::fmt::Display>(msg: T) -> Self {
        Error(msg.to_string())
    }
}

/// The canonical form of a float (f32 values are widened first, as Python does).
pub fn float(v: f64) -> Value {
    if v.is_nan() {
        Value::String("nan".into())
    } else {
        Value::String(format!("{:016x}", v.to_bits()))
    }
}

/// The canonical form of any message value.
pub fn to_canonical<T: Serialize>(value: &T) -> Value {
    value
        .serialize(Canonical)
        .expect("message values always have a canonical form")
}

pub struct Canonical;

pub struct Seq(Vec<Value>);
pub struct Struct(Map<String, Value>);

impl ser::Serializer for Canonical {
    type Ok = Value;
    type Error = Error;
    type SerializeSeq = Seq;
    type SerializeTuple = Seq;
    type SerializeTupleStruct = Seq;
    type SerializeTupleVariant = ser::Impossible<Value, Error>;
    type SerializeMap = ser::Impossible<Value, Error>;
    type SerializeStruct = Struct;
    type SerializeStructVariant = ser::Impossible<Value, Error>;

    fn serialize_bool(self, v: bool) -> Result<Value, Error> {
        Ok(Value::Bool(v))
    }
    fn serialize_i8(self, v: i8) -> Result<Value, Error> {
        Ok(v.into())
    }
    fn serialize_i16(self, v: i16) -> Result<Value, Error> {
        Ok(v.into())
    }
    fn serialize_i32(self, v: i32) -> Result<Value, Error> {
        Ok(v.into())
    }
    fn serialize_i64(self, v: i64) -> Result<Value, Error> {
        Ok(v.into())
    }
    fn serialize_u8(self, v: u8) -> Result<Value, Error> {
        Ok(v.into())
    }
    fn serialize_u16(self, v: u16) -> Result<Value, Error> {
        Ok(v.into())
    }
    fn serialize_u32(self, v: u32) -> Result<Value, Error> {
        Ok(v.into())
    }
    fn serialize_u64(self, v: u64) -> Result<Value, Error> {
        Ok(v.into())
    }
    fn serialize_f32(self, v: f32) -> Result<Value, Error> {
        Ok(float(v as f64))
    }
    fn serialize_f64(self, v: f64) -> Result<Value, Error> {
        Ok(float(v))
    }
    fn serialize_char(self, _v: char) -> Result<Value, Error> {
        Err(Error("char".into()))
    }
    fn serialize_str(self, v: &str) -> Result<Value, Error> {
        Ok(Value::String(v.into()))
    }
    fn serialize_bytes(self, v: &[u8]) -> Result<Value, Error> {
        Ok(Value::Array(v.iter().map(|b| (*b).into()).collect()))
    }
    fn serialize_none(self) -> Result<Value, Error> {
        Err(Error("option".into()))
    }
    fn serialize_some<T: Serialize + ?Sized>(self, _v: &T) -> Result<Value, Error> {
        Err(Error("option".into()))
    }
    fn serialize_unit(self) -> Result<Value, Error> {
        Ok(Value::Null)
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<Value, Error> {
        Ok(Value::Null)
    }
    fn serialize_unit_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
    ) -> Result<Value, Error> {
        Err(Error("enum".into()))
    }
    fn serialize_newtype_struct<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<Value, Error> {
        v.serialize(self)
    }
    fn serialize_newtype_variant<T: Serialize + ?Sized>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<Value, Error> {
        Err(Error("enum".into()))
    }
    fn serialize_seq(self, len: Option<usize>) -> Result<Seq, Error> {
        Ok(Seq(Vec::with_capacity(len.unwrap_or(0))))
    }
    fn serialize_tuple(self, len: usize) -> Result<Seq, Error> {
        Ok(Seq(Vec::with_capacity(len)))
    }
    fn serialize_tuple_struct(self, _: &'static str, len: usize) -> Result<Seq, Error> {
        Ok(Seq(Vec::with_capacity(len)))
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, Error> {
        Err(Error("enum".into()))
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, Error> {
        Err(Error("map".into()))
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Struct, Error> {
        Ok(Struct(Map::new()))
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, Error> {
        Err(Error("enum".into()))
    }
}

impl ser::SerializeSeq for Seq {
    type Ok = Value;
    type Error = Error;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Error> {
        self.0.push(v.serialize(Canonical)?);
        Ok(())
    }
    fn end(self) -> Result<Value, Error> {
        Ok(Value::Array(self.0))
    }
}
impl ser::SerializeTuple for Seq {
    type Ok = Value;
    type Error = Error;
    fn serialize_element<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Error> {
        ser::SerializeSeq::serialize_element(self, v)
    }
    fn end(self) -> Result<Value, Error> {
        Ok(Value::Array(self.0))
    }
}
impl ser::SerializeTupleStruct for Seq {
    type Ok = Value;
    type Error = Error;
    fn serialize_field<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), Error> {
        ser::SerializeSeq::serialize_element(self, v)
    }
    fn end(self) -> Result<Value, Error> {
        Ok(Value::Array(self.0))
    }
}
impl ser::SerializeStruct for Struct {
    type Ok = Value;
    type Error = Error;
    fn serialize_field<T: Serialize + ?Sized>(
        &mut self,
        key: &'static str,
        v: &T,
    ) -> Result<(), Error> {
        self.0.insert(key.to_string(), v.serialize(Canonical)?);
        Ok(())
    }
    fn end(self) -> Result<Value, Error> {
        Ok(Value::Object(self.0))
    }
}

/// The struct field names in declaration order, for the drift check (serde sees the Rust
/// struct as it really is).
pub fn field_names<T: Serialize>(value: &T) -> Vec<String> {
    struct Names(Vec<String>);
    impl ser::SerializeStruct for &mut Names {
        type Ok = ();
        type Error = Error;
        fn serialize_field<T: Serialize + ?Sized>(
            &mut self,
            key: &'static str,
            _: &T,
        ) -> Result<(), Error> {
            self.0.push(key.to_string());
            Ok(())
        }
        fn end(self) -> Result<(), Error> {
            Ok(())
        }
    }
    struct Top<'a>(&'a mut Names);
    impl<'a> ser::Serializer for Top<'a> {
        type Ok = ();
        type Error = Error;
        type SerializeSeq = ser::Impossible<(), Error>;
        type SerializeTuple = ser::Impossible<(), Error>;
        type SerializeTupleStruct = ser::Impossible<(), Error>;
        type SerializeTupleVariant = ser::Impossible<(), Error>;
        type SerializeMap = ser::Impossible<(), Error>;
        type SerializeStruct = &'a mut Names;
        type SerializeStructVariant = ser::Impossible<(), Error>;
        fn serialize_struct(self, _: &'static str, _: usize) -> Result<&'a mut Names, Error> {
            Ok(self.0)
        }
        fn serialize_bool(self, _: bool) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_i8(self, _: i8) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_i16(self, _: i16) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_i32(self, _: i32) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_i64(self, _: i64) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_u8(self, _: u8) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_u16(self, _: u16) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_u32(self, _: u32) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_u64(self, _: u64) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_f32(self, _: f32) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_f64(self, _: f64) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_char(self, _: char) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_str(self, _: &str) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_bytes(self, _: &[u8]) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_none(self) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_some<T: Serialize + ?Sized>(self, _: &T) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_unit(self) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_unit_struct(self, _: &'static str) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_unit_variant(
            self,
            _: &'static str,
            _: u32,
            _: &'static str,
        ) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_newtype_struct<T: Serialize + ?Sized>(
            self,
            _: &'static str,
            _: &T,
        ) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_newtype_variant<T: Serialize + ?Sized>(
            self,
            _: &'static str,
            _: u32,
            _: &'static str,
            _: &T,
        ) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_seq(self, _: Option<usize>) -> Result<Self::SerializeSeq, Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple, Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_tuple_struct(
            self,
            _: &'static str,
            _: usize,
        ) -> Result<Self::SerializeTupleStruct, Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_tuple_variant(
            self,
            _: &'static str,
            _: u32,
            _: &'static str,
            _: usize,
        ) -> Result<Self::SerializeTupleVariant, Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_struct_variant(
            self,
            _: &'static str,
            _: u32,
            _: &'static str,
            _: usize,
        ) -> Result<Self::SerializeStructVariant, Error> {
            Err(Error("not a struct".into()))
        }
    }
    let mut names = Names(Vec::new());
    value
        .serialize(Top(&mut names))
        .expect("message types serialize as structs");
    names.0
}
