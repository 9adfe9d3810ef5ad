"""Case files: deterministic canonical test values for every supported type, and their I/O.

A case file is JSON: {"producer": "...", "cases": [{"type", "name", "value", "cdr"}, ...]}
(see README.md). The values depend only on the type definitions and the case name (each case
seeds its own random.Random with a fixed string), so every producer makes the same values; only
the "cdr" bytes come from the producer's serializer.
"""

from __future__ import annotations

import json
import math
import random
import struct
from pathlib import Path
from typing import Any

from canonical import EMPTY_FIELD, INT_RANGES, canon_float, from_canonical, to_canonical, first_difference
import types_def

N_RANDOM = 5
SEED = "map_scorer-cases-v1"

# random_0..3 walk these in order (random_k from index k), random_4 picks some at random.
_F64_SPECIAL = [
    math.nan, math.inf, -math.inf, -0.0,
    5e-324,                       # smallest subnormal
    1.7976931348623157e308, -1.7976931348623157e308,
    2.2250738585072014e-308,      # smallest normal
    0.0, 1.0, -1.0, 0.1, 1e-300, -1e300, 123456789.125,
]
_F32_MAX = math.ldexp(2 - math.ldexp(1, -23), 127)
_F32_SPECIAL = [
    math.nan, math.inf, -math.inf, -0.0,
    math.ldexp(1, -149),          # smallest subnormal
    _F32_MAX, -_F32_MAX,
    math.ldexp(1, -126),          # smallest normal
    0.0, 1.0, -1.0, struct.unpack("<f", struct.pack("<f", 0.1))[0], 16777216.0,
]
_MULTIBYTE = ["é", "ß", "ü", "Ω", "ж", "中", "日本", "✓", "€", "ñ", "🚀", "🦀", "𝄞"]
_ASCII = "".join(chr(c) for c in range(0x20, 0x7F))


def case_names(type_name: str) -> list[str]:
    names = ["default"] + [f"random_{i}" for i in range(N_RANDOM)]
    if type_name in types_def.LONG_TYPES:
        names.append("long")
    return names


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


class ValueGen:
    """Makes the canonical value of one case of one type from a schema (a factory's fields)."""

    def __init__(self, schema: Any, type_name: str, case: str):
        self.schema = schema
        self.case = case
        self.default = case == "default"
        self.long = case == "long"
        self.k = int(case.split("_")[1]) if case.startswith("random_") else N_RANDOM
        self.rng = random.Random(f"{SEED}/{type_name}/{case}")
        self.counter = 0
        self.fcount = 0                   # floats made so far (inside sequences)
        self.fcount_top = 0               # floats made so far outside sequences

    def _tick(self) -> int:
        self.counter += 1
        return self.k + self.counter

    # ---- messages
    def message(self, type_name: str, depth: int = 0, top: bool = True) -> dict:
        fields = self.schema.fields(type_name)
        if [n for n, _ in fields] == [EMPTY_FIELD]:
            return {EMPTY_FIELD: 0}
        defaults = types_def.defaults_of(type_name) if self.default else {}
        out = {}
        for name, t in fields:
            if name in defaults:
                out[name] = self._default_literal(t, *defaults[name])
            elif self.long and top and t[0] == "seq" and t[1][0] == "msg":
                out[name] = [self.message(t[1][1], depth + 1, False) for _ in range(types_def.LONG_LEN)]
            else:
                out[name] = self.value(t, depth)
        return out

    def value(self, t: tuple, depth: int) -> Any:
        kind = t[0]
        if kind == "prim":
            return self.prim(t[1], depth)
        if kind == "string":
            return self.string(depth, t[1])
        if kind == "msg":
            return self.message(t[1], depth, False)
        if kind == "array":
            return [self.value(t[1], depth) for _ in range(t[2])]
        if kind == "seq":
            n = self.seq_len(depth)
            if t[2]:
                n = min(n, t[2])
            return [self.value(t[1], depth + 1) for _ in range(n)]
        raise TypeError(t)

    def _default_literal(self, t: tuple, typ: str, lit: str) -> Any:
        if t[0] != "prim":
            raise NotImplementedError(f"default of {t}")
        if t[1] in ("float32", "float64"):
            x = float(lit)
            return canon_float(_f32(x) if t[1] == "float32" else x)
        if t[1] == "bool":
            return lit.lower() in ("true", "1")
        return int(lit, 0)

    # ---- leaves
    def prim(self, prim: str, depth: int = 0) -> Any:
        if self.default:
            return False if prim == "bool" else canon_float(0.0) if prim.startswith("float") else 0
        c = self._tick()
        if prim == "bool":
            return (c + self.rng.randrange(2)) % 2 == 0
        if prim in ("float32", "float64"):
            return canon_float(self.float(prim, c, depth))
        lo, hi = INT_RANGES[prim]
        sel = c % 6
        if sel == 0:
            return lo
        if sel == 1:
            return hi
        if sel == 4:
            return 0
        if sel == 5:
            return -1 if lo < 0 else 1
        return self.rng.randint(lo, hi)

    def float(self, prim: str, c: int, depth: int = 0) -> float:
        f32 = prim == "float32"
        if self.long:                     # plain finite values for the long cases
            x = self.rng.uniform(-500.0, 500.0)
            return _f32(x) if f32 else x
        specials = _F32_SPECIAL if f32 else _F64_SPECIAL
        if self.k < 4:                    # random_0..3: the special values in turn
            # (counted apart outside sequences, so that a type's top-level floats meet every
            # special value whatever its sequences hold)
            if depth == 0:
                self.fcount_top += 1
                return specials[(self.k + self.fcount_top - 1) % len(specials)]
            self.fcount += 1
            return specials[(self.k + self.fcount - 1) % len(specials)]
        if c % 4 == 0:
            return self.rng.choice(specials)
        mode = self.rng.randrange(3)
        if mode == 0:
            x = self.rng.uniform(-1000.0, 1000.0)
        elif mode == 1:
            x = self.rng.gauss(0.0, 1.0) * 10.0 ** self.rng.randint(-30, 30)
        else:                             # any finite bit pattern
            while True:
                bits = self.rng.getrandbits(32 if f32 else 64)
                x = struct.unpack("<f" if f32 else "<d", bits.to_bytes(4 if f32 else 8, "little"))[0]
                if math.isfinite(x):
                    break
        if f32:
            x = _f32(x) if abs(x) <= _F32_MAX else math.copysign(_F32_MAX, x)
        return x

    def string(self, depth: int, bound: int = 0) -> str:
        if self.default:
            return ""
        c = self._tick()
        cat = (c % 4) if depth == 0 and not self.long else (c % 3)
        if cat == 0:
            s = ""
        elif cat == 1:
            s = "".join(self.rng.choice(_ASCII) for _ in range(self.rng.randint(1, 24)))
        elif cat == 2:
            parts = [self.rng.choice(_MULTIBYTE)]
            parts += [self.rng.choice(_MULTIBYTE + list("abc xyz")) for _ in range(self.rng.randint(0, 11))]
            self.rng.shuffle(parts)
            s = "".join(parts)
        else:                             # ~300 characters, multibyte mixed in
            s = "".join(
                self.rng.choice(_MULTIBYTE) if self.rng.random() < 0.15 else self.rng.choice(_ASCII)
                for _ in range(300)
            )
        if bound:
            s = s.encode()[:bound].decode(errors="ignore")
        return s

    def seq_len(self, depth: int) -> int:
        if self.default:
            return 0
        c = self._tick()
        if depth == 0 and not self.long:
            return (0, 1, 3, 17)[c % 4]
        return (0, 1, 3)[c % 3]


def canonical_value(schema: Any, type_name: str, case: str) -> dict:
    return ValueGen(schema, type_name, case).message(type_name)


def build_cases(producer: str, factory: Any, schema: Any, types: list[str] | None = None) -> dict:
    """Every case of every type, serialized with factory (values from schema)."""
    cases = []
    for type_name in types or types_def.ALL_TYPES:
        for case in case_names(type_name):
            value = canonical_value(schema, type_name, case)
            msg = from_canonical(type_name, value, factory)
            back = to_canonical(msg)
            diff = first_difference(value, back)
            if diff:
                raise AssertionError(f"{type_name} {case}: from_canonical/to_canonical round trip: {diff}")
            cdr = factory.serialize(msg)
            cases.append({"type": type_name, "name": case, "value": value, "cdr": bytes(cdr).hex()})
    return {"producer": producer, "cases": cases}


def write_case_file(path: str | Path, doc: dict) -> None:
    """One case a line: stable, diff-friendly output."""
    lines = [json.dumps(c, ensure_ascii=False, separators=(",", ":")) for c in doc["cases"]]
    text = '{"producer":' + json.dumps(doc["producer"]) + ',"cases":[\n' + ",\n".join(lines) + "\n]}\n"
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def read_case_file(path: str | Path) -> dict:
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    if set(doc) != {"producer", "cases"} or not isinstance(doc["cases"], list):
        raise ValueError(f"{path}: not a case file")
    for c in doc["cases"]:
        if set(c) != {"type", "name", "value", "cdr"}:
            raise ValueError(f"{path}: case with keys {sorted(c)}")
    return doc
