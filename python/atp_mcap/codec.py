"""Decoder of AtP message bytes, driven by the layout description the Rust schemas generate
(`layout.json`, printed by `atp layout`; `schemas/src/layout.rs` checks the two are equal).

Wire format: bincode 2.0.1 through serde, standard configuration: little endian, variable-length integers
(an unsigned value < 251 is one byte; 251, 252, 253 are followed by a u16, u32, u64), signed integers
zigzag-encoded, f64 as 8 bytes, `u8` and `bool` as one byte, strings and sequences prefixed by their
length as a varint, enums as the variant index (varint u32), structs as their fields in order. A message
is the envelope followed by the body, nothing else.
"""

from __future__ import annotations

import dataclasses
import json
import keyword
import struct
from pathlib import Path
from typing import Any, Callable, Dict, Tuple

import numpy as np

_F64 = struct.Struct("<d")


class DecodeError(ValueError):
    """Bytes that are not a message of the expected type."""


def load_layout(path: Path | None = None) -> dict:
    """The layout description shipped with the package (or the file at `path`)."""
    p = Path(path) if path is not None else Path(__file__).with_name("layout.json")
    with open(p, "r", encoding="utf-8") as f:
        return json.load(f)


LAYOUT = load_layout()

_UNSIGNED_MAX = {"u16": 0xFFFF, "u32": 0xFFFFFFFF, "u64": 0xFFFFFFFFFFFFFFFF}


def _varint(buf: bytes, pos: int, kind: str) -> Tuple[int, int]:
    try:
        b = buf[pos]
    except IndexError:
        raise DecodeError(f"unexpected end of message at byte {pos}") from None
    if b < 251:
        v, pos = b, pos + 1
    else:
        width = {251: 2, 252: 4, 253: 8}.get(b)
        if width is None:
            raise DecodeError(f"invalid varint tag {b} at byte {pos}")
        if pos + 1 + width > len(buf):
            raise DecodeError(f"unexpected end of message at byte {pos}")
        v = int.from_bytes(buf[pos + 1 : pos + 1 + width], "little")
        pos += 1 + width
    if v > _UNSIGNED_MAX.get(kind, _UNSIGNED_MAX["u64"]):
        raise DecodeError(f"{kind} out of range: {v}")
    return v, pos


def _u8(buf, pos):
    if pos >= len(buf):
        raise DecodeError(f"unexpected end of message at byte {pos}")
    return buf[pos], pos + 1


def _bool(buf, pos):
    v, pos = _u8(buf, pos)
    if v > 1:
        raise DecodeError(f"invalid bool {v}")
    return bool(v), pos


def _i64(buf, pos):
    z, pos = _varint(buf, pos, "u64")
    return (z >> 1) ^ -(z & 1), pos


def _f64(buf, pos):
    if pos + 8 > len(buf):
        raise DecodeError(f"unexpected end of message at byte {pos}")
    return _F64.unpack_from(buf, pos)[0], pos + 8


def _str(buf, pos):
    n, pos = _varint(buf, pos, "u64")
    if pos + n > len(buf):
        raise DecodeError(f"string of {n} bytes runs past the end of the message")
    try:
        return bytes(buf[pos : pos + n]).decode("utf-8"), pos + n
    except UnicodeDecodeError as e:
        raise DecodeError(f"string is not UTF-8: {e}") from None


def _seq_f64(buf, pos):
    n, pos = _varint(buf, pos, "u64")
    if pos + 8 * n > len(buf):
        raise DecodeError(f"sequence of {n} f64 runs past the end of the message")
    a = np.frombuffer(buf, dtype="<f8", count=n, offset=pos).astype(np.float64)
    return a, pos + 8 * n


def _seq_u8(buf, pos):
    n, pos = _varint(buf, pos, "u64")
    if pos + n > len(buf):
        raise DecodeError(f"sequence of {n} u8 runs past the end of the message")
    return np.frombuffer(buf, dtype=np.uint8, count=n, offset=pos).copy(), pos + n


def py_name(field: str) -> str:
    """The attribute name of a field: a Python keyword gets a trailing underscore (`MdBc.lambda_`)."""
    return field + "_" if keyword.iskeyword(field) else field


_NUMPY_DTYPE = {"u8": np.uint8, "u16": np.uint16, "u32": np.uint32, "u64": np.uint64, "i64": np.int64, "bool": bool}


class Codec:
    """Decoders for every type of a layout description; bodies become dataclasses (one per struct, built
    from the layout: `Codec.classes[name]`; a field named like a Python keyword gets a trailing underscore,
    `MdBc.lambda_`), enums their variant name (str), sequences of numbers numpy arrays."""

    def __init__(self, layout: dict | None = None):
        self.layout = layout if layout is not None else LAYOUT
        types = self.layout["types"]
        self.classes: Dict[str, type] = {}
        for name, d in types.items():
            if "struct" in d:
                cls = dataclasses.make_dataclass(name, [(py_name(f), Any) for f, _ in d["struct"]], eq=False)
                cls.__module__ = __name__
                self.classes[name] = cls
        self._decoders: Dict[str, Callable] = {}
        for name in types:
            self._decoder(name)
        self.topics = self.layout["topics"]
        self.envelope_type = self.layout["envelope"]
        self.schema_version = self.layout["schema_version"]

    def _decoder(self, ty: str) -> Callable:
        if ty in self._decoders:
            return self._decoders[ty]
        prim = {
            "u8": _u8,
            "bool": _bool,
            "u16": lambda b, p: _varint(b, p, "u16"),
            "u32": lambda b, p: _varint(b, p, "u32"),
            "u64": lambda b, p: _varint(b, p, "u64"),
            "i64": _i64,
            "f64": _f64,
            "str": _str,
        }
        if ty in prim:
            dec = prim[ty]
        elif ty == "seq<f64>":
            dec = _seq_f64
        elif ty == "seq<u8>":
            dec = _seq_u8
        elif ty.startswith("seq<") and ty.endswith(">"):
            inner_ty = ty[4:-1]
            inner = self._decoder(inner_ty)
            dtype = _NUMPY_DTYPE.get(inner_ty)

            def dec(buf, pos, inner=inner, dtype=dtype):
                n, pos = _varint(buf, pos, "u64")
                if n > len(buf) - pos:  # every element takes at least one byte
                    raise DecodeError(f"sequence of {n} elements runs past the end of the message")
                out = []
                for _ in range(n):
                    v, pos = inner(buf, pos)
                    out.append(v)
                return (np.array(out, dtype=dtype) if dtype is not None else out), pos

        else:
            d = self.layout["types"].get(ty)
            if d is None:
                raise KeyError(f"layout has no type {ty}")
            if "enum" in d:
                variants = d["enum"]

                def dec(buf, pos, variants=variants, ty=ty):
                    i, pos = _varint(buf, pos, "u32")
                    if i >= len(variants):
                        raise DecodeError(f"{ty}: no variant {i}")
                    return variants[i], pos

            else:
                cls = self.classes[ty]
                fields = d["struct"]
                decs = [(py_name(f), self._decoder(t)) for f, t in fields]

                def dec(buf, pos, decs=decs, cls=cls):
                    vals = {}
                    for f, fd in decs:
                        vals[f], pos = fd(buf, pos)
                    return cls(**vals), pos

        self._decoders[ty] = dec
        return dec

    def decode_type(self, ty: str, buf: bytes, pos: int = 0):
        """Decodes one value of type `ty` at `pos`: (value, position after it)."""
        return self._decoders[ty](buf, pos)

    def decode(self, topic: str, buf: bytes):
        """Decodes a whole message on `topic`: (envelope, body). Checks the envelope's schema id and
        version against the layout and that no bytes are left over."""
        t = self.topics.get(topic)
        if t is None:
            raise DecodeError(f"topic {topic!r} is not in the layout")
        env, pos = self.decode_type(self.envelope_type, buf)
        if env.schema != t["schema_id"]:
            raise DecodeError(f"message on {topic} carries schema {env.schema}, expected {t['schema_id']}")
        if env.version != self.schema_version:
            raise DecodeError(
                f"message on {topic} has schema version {env.version}, this layout is version {self.schema_version}"
            )
        body, pos = self.decode_type(t["type"], buf, pos)
        if pos != len(buf):
            raise DecodeError(f"message on {topic} has {len(buf) - pos} trailing bytes")
        return env, body
