"""Where the data and the alignment padding of a CDR payload are, and a padding-aware compare.

Plain CDR (XCDR1, as ROS 2 uses it: encapsulation 00 01 = CDR_LE): every primitive is aligned
to its size (8-byte ones to 8), counted from the end of the 4-byte encapsulation header; a string
is an aligned u32 length (bytes + 1), the UTF-8 bytes and a NUL; a sequence an aligned u32 count
and its elements; a fixed array just its elements; a nested message just its fields.

Fast CDR (rclpy over rmw_fastrtps) does not clear alignment padding, and for a type of fixed
size (no string, no sequence) rounds the payload up to a multiple of 4 bytes: those bytes hold
whatever was in the buffer (the encapsulation options stay 00 00). Its payload length is the
typesupport's size estimate, which aligns to the element size after a sequence's count even
when the sequence is empty (the serializer then writes no such padding): a message with an
empty uint64[] before later fields ends up to 7 bytes past its data per such sequence
([`fast_cdr_size`]). So rclpy output can only be compared
with another serializer's modulo padding; compare() says exactly what differs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from canonical import EMPTY_FIELD, PRIM_SIZES


def body_mask(schema: Any, type_name: str, value: dict) -> bytearray:
    """One byte per body byte (after the 4-byte header): 1 = data, 0 = alignment padding."""
    mask = bytearray()
    _walk_msg(schema, type_name, value, mask)
    return mask


def fast_cdr_size(schema: Any, type_name: str, value: dict) -> int:
    """The body length rosidl_typesupport_fastrtps's get_serialized_size gives: as the data,
    except that a sequence of primitives aligns to its element size even when empty."""
    size = [0]
    _estimate_msg(schema, type_name, value, size)
    return size[0]


def _estimate_msg(schema: Any, type_name: str, value: dict, size: list[int]) -> None:
    for name, t in schema.fields(type_name):
        _estimate(schema, t, value[name], size)


def _estimate(schema: Any, t: tuple, v: Any, size: list[int]) -> None:
    def align(n: int) -> None:
        size[0] += (-size[0]) % n
    kind = t[0]
    if kind == "prim":
        n = PRIM_SIZES[t[1]]
        align(n)
        size[0] += n
    elif kind == "string":
        align(4)
        size[0] += 4 + len(v.encode("utf-8")) + 1
    elif kind == "msg":
        _estimate_msg(schema, t[1], v, size)
    elif kind == "array":
        for x in v:
            _estimate(schema, t[1], x, size)
    elif kind == "seq":
        align(4)
        size[0] += 4
        if t[1][0] == "prim":
            align(PRIM_SIZES[t[1][1]])     # even for an empty sequence
        for x in v:
            _estimate(schema, t[1], x, size)
    else:
        raise TypeError(t)


def _align(mask: bytearray, n: int) -> None:
    mask.extend(b"\x00" * ((-len(mask)) % n))


def _walk_msg(schema: Any, type_name: str, value: dict, mask: bytearray) -> None:
    for name, t in schema.fields(type_name):
        _walk(schema, t, value[name], mask)


def _walk(schema: Any, t: tuple, v: Any, mask: bytearray) -> None:
    kind = t[0]
    if kind == "prim":
        n = PRIM_SIZES[t[1]]
        _align(mask, n)
        mask.extend(b"\x01" * n)
    elif kind == "string":
        _align(mask, 4)
        mask.extend(b"\x01" * (4 + len(v.encode("utf-8")) + 1))
    elif kind == "msg":
        _walk_msg(schema, t[1], v, mask)
    elif kind == "array":
        for x in v:
            _walk(schema, t[1], x, mask)
    elif kind == "seq":
        _align(mask, 4)
        mask.extend(b"\x01" * 4)
        for x in v:
            _walk(schema, t[1], x, mask)
    else:
        raise TypeError(t)


@dataclass
class Comparison:
    identical: bool
    ok: bool                                   # equal modulo options, padding and short-body tail
    notes: list[str] = field(default_factory=list)      # differences that are allowed
    problems: list[str] = field(default_factory=list)   # differences that are not
    kinds: list[str] = field(default_factory=list)      # "options", "padding", "tail" per note

    def describe(self) -> str:
        return "; ".join(self.problems + self.notes) or "identical"


def compare(expected: bytes, got: bytes, mask: bytearray, estimate: int | None = None) -> Comparison:
    """Compare two payloads of the same value whose body layout is mask.

    Allowed: different encapsulation option bytes (2-3), different alignment padding bytes, and
    bytes after the data when they pad the payload to a multiple of 4 (Fast CDR), or, given
    `estimate` (fast_cdr_size), when the body ends within Fast CDR's size estimate rounded up
    to 4. Everything else (header id, data bytes, other lengths) is a problem.
    """
    c = Comparison(identical=expected == got, ok=True)
    if c.identical:
        return c
    data_end = 4 + len(mask)
    for label, b in (("expected", expected), ("got", got)):
        if len(b) < data_end:
            c.problems.append(f"{label} is {len(b)} bytes, the value needs {data_end}")
    if c.problems:
        c.ok = False
        return c
    if expected[:2] != got[:2]:
        c.problems.append(f"encapsulation id {expected[:2].hex()} != {got[:2].hex()}")
    if expected[2:4] != got[2:4]:
        c.notes.append(f"options {expected[2:4].hex()} != {got[2:4].hex()}")
        c.kinds.append("encapsulation option bytes differ")
    data_diff = [i for i in range(len(mask)) if mask[i] and expected[4 + i] != got[4 + i]]
    if data_diff:
        i = data_diff[0]
        c.problems.append(
            f"{len(data_diff)} data bytes differ, first at body offset {i}: "
            f"{expected[4 + i:4 + i + 8].hex()} != {got[4 + i:4 + i + 8].hex()}"
        )
    pad_diff = [i for i in range(len(mask)) if not mask[i] and expected[4 + i] != got[4 + i]]
    if pad_diff:
        shown = ", ".join(f"{i}:{expected[4 + i]:02x}/{got[4 + i]:02x}" for i in pad_diff[:6])
        c.notes.append(f"{len(pad_diff)} of {mask.count(0)} alignment padding bytes differ "
                       f"(body offset:expected/got {shown}{', ...' if len(pad_diff) > 6 else ''})")
        c.kinds.append("alignment padding bytes differ")
    for label, b in (("expected", expected), ("got", got)):
        tail = b[data_end:]
        if not tail:
            continue
        desc = f"{label} has {len(tail)} trailing bytes {tail.hex()} after the data"
        if len(tail) <= 3 and len(b) % 4 == 0:     # Fast CDR rounds fixed-size types up to 4
            c.notes.append(desc + " (payload padded to a multiple of 4)")
            c.kinds.append(f"{label} payload padded to a multiple of 4")
        elif estimate is not None and len(b) - 4 <= estimate + (-estimate) % 4:
            c.notes.append(desc + f" (within Fast CDR's size estimate of {estimate} bytes)")
            c.kinds.append(f"{label} payload as long as Fast CDR's size estimate")
        else:
            c.problems.append(desc)
    c.ok = not c.problems
    return c


def padding_zero(payload: bytes, mask: bytearray) -> bool:
    """Whether every alignment padding byte (and any trailing byte) is zero."""
    body = payload[4:]
    return all(body[i] == 0 for i in range(len(mask)) if not mask[i]) and not any(body[len(mask):])


def zero_padding(payload: bytes, mask: bytearray) -> bytes:
    """payload with its padding and trailing bytes set to zero (length kept)."""
    out = bytearray(payload)
    for i in range(len(mask)):
        if not mask[i]:
            out[4 + i] = 0
    for i in range(4 + len(mask), len(out)):
        out[i] = 0
    return bytes(out)


__all__ = ["EMPTY_FIELD", "body_mask", "compare", "Comparison", "fast_cdr_size", "padding_zero",
           "zero_padding"]
