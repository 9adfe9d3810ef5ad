"""Canonical JSON values of ROS 2 messages: the exchange format with the Rust tests.

A canonical value V of a message is a JSON object mapping each field name (in .msg order; an
empty message has the single field ``structure_needs_at_least_one_member`` = 0) to:

* integers of every width, ``byte`` and ``char``: a JSON integer; ``bool``: true/false;
  ``string``: a JSON string;
* float32/float64: a JSON string, ``"nan"`` for any NaN, otherwise the 16 lowercase hex digits
  of the IEEE-754 binary64 bit pattern (``struct.pack('>d', float(v)).hex()``), float32
  widened to float64 first;
* fixed arrays and sequences (uint8[] too): JSON lists; nested messages: nested objects.

``to_canonical(msg)`` takes a rosbags dataclass message (its types from ``types_def.typestore()``
unless a factory is given) or an rclpy message.
``from_canonical(type_name, V, factory)`` builds a message with a factory:
``RosbagsFactory(typestore)`` or ``RclpyFactory()``.

Both factories describe types with one small representation (``T`` below):
``("prim", NAME)`` with NAME one of PRIM_SIZES' keys, ``("string", bound)`` (0: unbounded),
``("msg", "pkg/msg/Type")``, ``("array", T, n)``, ``("seq", T, bound)`` (0: unbounded).
"""

from __future__ import annotations

import array
import dataclasses
import importlib
import math
import struct
from typing import Any

EMPTY_FIELD = "structure_needs_at_least_one_member"

# CDR size (= alignment) of each primitive.
PRIM_SIZES = {
    "bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1,
    "int16": 2, "uint16": 2, "int32": 4, "uint32": 4, "float32": 4,
    "int64": 8, "uint64": 8, "float64": 8,
}
INT_RANGES = {
    "byte": (0, 255), "char": (0, 255),
    "int8": (-(1 << 7), (1 << 7) - 1), "uint8": (0, (1 << 8) - 1),
    "int16": (-(1 << 15), (1 << 15) - 1), "uint16": (0, (1 << 16) - 1),
    "int32": (-(1 << 31), (1 << 31) - 1), "uint32": (0, (1 << 32) - 1),
    "int64": (-(1 << 63), (1 << 63) - 1), "uint64": (0, (1 << 64) - 1),
}
FLOATS = ("float32", "float64")
# On the wire byte, char and uint8 are the same.
WIRE_PRIM = {"byte": "uint8", "char": "uint8"}


# ---------------------------------------------------------------- floats

def canon_float(x: Any) -> str:
    x = float(x)
    if math.isnan(x):
        return "nan"
    return struct.pack(">d", x).hex()


def uncanon_float(s: str, prim: str = "float64") -> float:
    """The float of a canonical float string (NaN: the positive quiet NaN)."""
    if s == "nan":
        return math.nan
    if not isinstance(s, str) or len(s) != 16 or s != s.lower():
        raise ValueError(f"not a canonical float: {s!r}")
    x = struct.unpack(">d", bytes.fromhex(s))[0]
    if prim == "float32" and not math.isinf(x):
        try:
            ok = struct.unpack("<f", struct.pack("<f", x))[0] == x
        except OverflowError:
            ok = False
        if not ok:
            raise ValueError(f"{s} ({x!r}) is not a float32 value")
    return x


# ---------------------------------------------------------------- to_canonical

def is_rclpy_message(msg: Any) -> bool:
    return hasattr(type(msg), "get_fields_and_field_types") and hasattr(type(msg), "SLOT_TYPES")


def to_canonical(msg: Any, factory: Any = None) -> dict:
    """Canonical value of a rosbags or an rclpy message.

    factory gives the field types; by default RclpyFactory() for an rclpy message and a
    RosbagsFactory over types_def.typestore() for a rosbags one.
    """
    if factory is None:
        if is_rclpy_message(msg):
            factory = RclpyFactory()
        elif dataclasses.is_dataclass(msg) and not isinstance(msg, type) and hasattr(msg, "__msgtype__"):
            factory = default_rosbags_factory()
        else:
            raise TypeError(f"not a rosbags or rclpy message: {type(msg)!r}")
    return _msg_to_canonical(factory, factory.type_name(msg), msg)


def _msg_to_canonical(f: Any, type_name: str, msg: Any) -> dict:
    return {n: _to_canonical(f, t, f.get(msg, n), f"{type_name}.{n}") for n, t in f.fields(type_name)}


def _to_canonical(f: Any, t: tuple, v: Any, where: str) -> Any:
    import numpy as np

    kind = t[0]
    if kind == "prim":
        prim = t[1]
        if prim in FLOATS:
            if not isinstance(v, (float, np.floating)):
                raise TypeError(f"{where}: {v!r} is no float")
            return canon_float(v)
        if prim == "bool":
            if not isinstance(v, (bool, np.bool_)):
                raise TypeError(f"{where}: {v!r} is no bool")
            return bool(v)
        v = f.int_of(prim, v)
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
            raise TypeError(f"{where}: {v!r} is no integer")
        lo, hi = INT_RANGES[prim]
        if not lo <= int(v) <= hi:
            raise ValueError(f"{where}: {v!r} out of the {prim} range")
        return int(v)
    if kind == "string":
        if not isinstance(v, str):
            raise TypeError(f"{where}: {v!r} is no str")
        return v
    if kind == "msg":
        return _msg_to_canonical(f, t[1], v)
    if kind in ("array", "seq"):
        if isinstance(v, (np.ndarray, array.array)):
            v = v.tolist()
        elif isinstance(v, (bytes, bytearray)) and t[1] == ("prim", "byte"):
            v = [bytes([x]) for x in v]
        if not isinstance(v, (list, tuple)):
            raise TypeError(f"{where}: {type(v)!r} is no sequence")
        if kind == "array" and len(v) != t[2]:
            raise ValueError(f"{where}: {len(v)} elements, the array has {t[2]}")
        return [_to_canonical(f, t[1], x, f"{where}[{i}]") for i, x in enumerate(v)]
    raise TypeError(f"{where}: unknown type {t!r}")


# ---------------------------------------------------------------- from_canonical

def from_canonical(type_name: str, value: dict, factory: Any) -> Any:
    """Build a message of type_name from its canonical value with a factory."""
    fields = factory.fields(type_name)
    names = [n for n, _ in fields]
    if not isinstance(value, dict) or set(value) != set(names):
        got = list(value) if isinstance(value, dict) else type(value).__name__
        raise ValueError(f"{type_name}: fields {got} differ from {names}")
    kwargs = {n: _from_canonical(t, value[n], factory, f"{type_name}.{n}") for n, t in fields}
    return factory.make(type_name, kwargs)


def _from_canonical(t: tuple, v: Any, factory: Any, where: str) -> Any:
    kind = t[0]
    if kind == "prim":
        return factory.prim(t[1], check_prim(t[1], v, where))
    if kind == "string":
        if not isinstance(v, str) or "\x00" in v:
            raise ValueError(f"{where}: {v!r} is no string value")
        if t[1] and len(v.encode()) > t[1]:
            raise ValueError(f"{where}: longer than its bound {t[1]}")
        return v
    if kind == "msg":
        return from_canonical(t[1], v, factory)
    if kind in ("array", "seq"):
        if not isinstance(v, list):
            raise ValueError(f"{where}: {v!r} is no list")
        if kind == "array" and len(v) != t[2]:
            raise ValueError(f"{where}: {len(v)} elements, the array has {t[2]}")
        if kind == "seq" and t[2] and len(v) > t[2]:
            raise ValueError(f"{where}: {len(v)} elements, the bound is {t[2]}")
        elem = t[1]
        if elem[0] == "prim":
            return factory.prim_list(elem[1], [check_prim(elem[1], x, where) for x in v], kind == "array")
        return [_from_canonical(elem, x, factory, f"{where}[{i}]") for i, x in enumerate(v)]
    raise TypeError(f"{where}: unknown type {t!r}")


def check_prim(prim: str, v: Any, where: str = "") -> Any:
    """The Python value (bool, int or float) of a canonical primitive."""
    if prim in FLOATS:
        try:
            return uncanon_float(v, prim)
        except ValueError as e:
            raise ValueError(f"{where}: {e}") from None
    if prim == "bool":
        if not isinstance(v, bool):
            raise ValueError(f"{where}: {v!r} is no bool")
        return v
    lo, hi = INT_RANGES[prim]
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ValueError(f"{where}: {v!r} is no {prim}")
    return v


# ---------------------------------------------------------------- rosbags

_NP_DTYPES = {
    "bool": "bool", "byte": "uint8", "char": "uint8", "int8": "int8", "uint8": "uint8",
    "int16": "int16", "uint16": "uint16", "int32": "int32", "uint32": "uint32",
    "int64": "int64", "uint64": "uint64", "float32": "float32", "float64": "float64",
}


def rosbags_type(desc: tuple) -> tuple:
    """Our type representation of a rosbags field description."""
    from rosbags.interfaces import Nodetype as NT

    node, rest = desc
    if node == NT.BASE:
        name, bound = rest
        if name == "string":
            return ("string", bound)
        if name not in PRIM_SIZES:
            raise TypeError(f"unsupported primitive {name!r}")
        return ("prim", name)
    if node == NT.NAME:
        return ("msg", rest)
    if node == NT.ARRAY:
        return ("array", rosbags_type(rest[0]), rest[1])
    if node == NT.SEQUENCE:
        return ("seq", rosbags_type(rest[0]), rest[1])
    raise TypeError(f"unsupported rosbags field {desc!r}")


_DEFAULT_ROSBAGS = None


def default_rosbags_factory() -> "RosbagsFactory":
    global _DEFAULT_ROSBAGS
    if _DEFAULT_ROSBAGS is None:
        import types_def

        _DEFAULT_ROSBAGS = RosbagsFactory(types_def.typestore())
    return _DEFAULT_ROSBAGS


class RosbagsFactory:
    """Builds rosbags dataclass messages of a typestore.

    rosbags keeps ROS 1's meaning of `byte` (int8, -128..127; `char` is uint8); in ROS 2 `byte`
    is an octet (0..255). The canonical value is the octet: 255 <-> rosbags' -1.
    """

    def __init__(self, typestore: Any, little_endian: bool = True):
        self.ts = typestore
        self.little_endian = little_endian
        self._fields: dict[str, list] = {}

    def fields(self, type_name: str) -> list:
        if type_name not in self._fields:
            defs = self.ts.fielddefs[type_name][1]
            f = [(n, rosbags_type(d)) for n, d in defs] or [(EMPTY_FIELD, ("prim", "uint8"))]
            self._fields[type_name] = f
        return self._fields[type_name]

    def type_name(self, msg: Any) -> str:
        return msg.__msgtype__

    def get(self, msg: Any, name: str) -> Any:
        return getattr(msg, name)

    def int_of(self, prim: str, v: Any) -> Any:
        if prim == "byte" and not isinstance(v, bool) and hasattr(v, "__index__") and -128 <= v < 0:
            return int(v) + 256
        return v

    def make(self, type_name: str, kwargs: dict) -> Any:
        return self.ts.types[type_name](**kwargs)

    def prim(self, prim: str, v: Any) -> Any:
        return v - 256 if prim == "byte" and v > 127 else v

    def prim_list(self, prim: str, values: list, fixed: bool) -> Any:
        import numpy as np

        if prim == "byte":
            return np.array([self.prim(prim, v) for v in values], dtype="int8")
        return np.array(values, dtype=_NP_DTYPES[prim])

    def serialize(self, msg: Any) -> bytes:
        return bytes(self.ts.serialize_cdr(msg, msg.__msgtype__, little_endian=self.little_endian))

    def deserialize(self, data: bytes, type_name: str) -> Any:
        return self.ts.deserialize_cdr(data, type_name)


# ---------------------------------------------------------------- rclpy

_RCLPY_PRIMS = {
    "boolean": "bool", "octet": "byte", "char": "char", "float": "float32", "double": "float64",
    "int8": "int8", "uint8": "uint8", "int16": "int16", "uint16": "uint16",
    "int32": "int32", "uint32": "uint32", "int64": "int64", "uint64": "uint64",
}


def rclpy_type(slot: Any) -> tuple:
    """Our type representation of an rclpy SLOT_TYPES entry (rosidl_parser.definition)."""
    from rosidl_parser import definition as d

    if isinstance(slot, d.BasicType):
        if slot.typename not in _RCLPY_PRIMS:
            raise TypeError(f"unsupported primitive {slot.typename!r}")
        return ("prim", _RCLPY_PRIMS[slot.typename])
    if isinstance(slot, d.UnboundedString):
        return ("string", 0)
    if isinstance(slot, d.BoundedString):
        return ("string", slot.maximum_size)
    if isinstance(slot, d.NamespacedType):
        return ("msg", "/".join([*slot.namespaces, slot.name]))
    if isinstance(slot, d.Array):
        return ("array", rclpy_type(slot.value_type), slot.size)
    if isinstance(slot, d.UnboundedSequence):
        return ("seq", rclpy_type(slot.value_type), 0)
    if isinstance(slot, d.BoundedSequence):
        return ("seq", rclpy_type(slot.value_type), slot.maximum_size)
    raise TypeError(f"unsupported rclpy slot type {slot!r}")


def rclpy_class(type_name: str) -> type:
    """The rclpy class of pkg/msg/Type or pkg/srv/Type_Request|_Response."""
    pkg, kind, name = type_name.split("/")
    mod = importlib.import_module(f"{pkg}.{kind}")
    if hasattr(mod, name):
        return getattr(mod, name)
    if kind == "srv":
        base, _, part = name.rpartition("_")
        if part in ("Request", "Response") and hasattr(mod, base):
            return getattr(getattr(mod, base), part)
    raise LookupError(f"no rclpy class for {type_name}")


def rclpy_fields(cls: type) -> list:
    names = list(cls.get_fields_and_field_types())
    if not names:
        return [(EMPTY_FIELD, ("prim", "uint8"))]
    slots = cls.SLOT_TYPES
    if len(slots) != len(names):
        raise TypeError(f"{cls.__name__}: {len(names)} fields but {len(slots)} slot types")
    return [(n, rclpy_type(s)) for n, s in zip(names, slots)]


class RclpyFactory:
    """Builds rclpy messages (their packages must be importable)."""

    def __init__(self):
        self._fields: dict[str, list] = {}

    def cls(self, type_name: str) -> type:
        return rclpy_class(type_name)

    def fields(self, type_name: str) -> list:
        if type_name not in self._fields:
            self._fields[type_name] = rclpy_fields(self.cls(type_name))
        return self._fields[type_name]

    def type_name(self, msg: Any) -> str:
        cls = type(msg)
        pkg, kind = cls.__module__.split(".")[:2]
        return f"{pkg}/{kind}/{cls.__name__}"

    def get(self, msg: Any, name: str) -> Any:
        if name == EMPTY_FIELD and not type(msg).get_fields_and_field_types():
            return 0
        return getattr(msg, name)

    def int_of(self, prim: str, v: Any) -> Any:
        if prim == "byte" and isinstance(v, (bytes, bytearray)):
            if len(v) != 1:
                raise ValueError(f"octet value {v!r}")
            return v[0]
        return v

    def make(self, type_name: str, kwargs: dict) -> Any:
        cls = self.cls(type_name)
        if not cls.get_fields_and_field_types():
            kwargs = dict(kwargs)
            if kwargs.pop(EMPTY_FIELD, 0) != 0:
                raise ValueError(f"{type_name}: {EMPTY_FIELD} must be 0 (rclpy cannot carry another value)")
        return cls(**kwargs)

    def prim(self, prim: str, v: Any) -> Any:
        return bytes([v]) if prim == "byte" else v

    def prim_list(self, prim: str, values: list, fixed: bool) -> Any:
        if prim == "byte":
            return [bytes([v]) for v in values]
        return values

    def serialize(self, msg: Any) -> bytes:
        from rclpy.serialization import serialize_message

        return serialize_message(msg)

    def deserialize(self, data: bytes, type_name: str) -> Any:
        from rclpy.serialization import deserialize_message

        return deserialize_message(data, self.cls(type_name))


# ---------------------------------------------------------------- comparing

def wire_type(t: tuple) -> tuple:
    """t with the primitives that are the same on the wire made equal (byte, char, uint8)."""
    kind = t[0]
    if kind == "prim":
        return ("prim", WIRE_PRIM.get(t[1], t[1]))
    if kind in ("array", "seq"):
        return (kind, wire_type(t[1]), t[2])
    return t


def first_difference(a: Any, b: Any, path: str = "") -> str | None:
    """Where canonical values a (expected) and b (got) first differ, or None."""
    if isinstance(a, dict) and isinstance(b, dict):
        if list(a) != list(b):
            return f"{path or '.'}: fields {list(a)} != {list(b)}"
        for k in a:
            d = first_difference(a[k], b[k], f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{path}: length {len(a)} != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            d = first_difference(x, y, f"{path}[{i}]")
            if d:
                return d
        return None
    if type(a) is not type(b) or a != b:
        return f"{path}: expected {_short(a)}, got {_short(b)}"
    return None


def _short(v: Any) -> str:
    r = repr(v)
    return r if len(r) <= 80 else r[:77] + "..."
