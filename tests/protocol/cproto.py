"""ctypes access to the C codec: build/protocol/libmanduca_proto.so (frame.c, crc.c, generated).

The message structs are mirrored in ctypes from the schema with the generator's
layout rules (arrays: ``<name>_count`` + ``<name>[max]``; strings: ``char[max+1]``),
and each one's size is compared with the C ``msg_struct_size()``.
"""

from __future__ import annotations

import ctypes as C
from functools import cache
from pathlib import Path
from typing import Any

import protocol
from protocol.schema import Field, Message, Struct
from tests.buildlock import make_in_root

ROOT = Path(__file__).resolve().parents[2]
LIB = ROOT / "build" / "protocol" / "libmanduca_proto.so"
MAX_ENCODED = 248

CTYPES = {"u8": C.c_uint8, "u16": C.c_uint16, "u32": C.c_uint32, "u64": C.c_uint64,
          "i8": C.c_int8, "i16": C.c_int16, "i32": C.c_int32, "f32": C.c_float}


class FrameT(C.Structure):
    _fields_ = [("version", C.c_uint8), ("msg_id", C.c_uint8), ("seq", C.c_uint8),
                ("flags", C.c_uint8), ("len", C.c_uint8), ("payload", C.POINTER(C.c_uint8))]


class CountersT(C.Structure):
    _fields_ = [(n, C.c_uint32) for n in
                ("ok", "crc_errors", "cobs_errors", "oversize", "unknown", "bad_length")]


class DecoderT(C.Structure):
    _fields_ = [("buf", C.c_uint8 * MAX_ENCODED), ("n", C.c_uint16), ("overflow", C.c_uint8),
                ("cnt", CountersT)]


def build_library() -> Path:
    """make the shared library (up to date with its sources); the path."""
    make_in_root("-s", str(LIB), check=True, capture_output=True, text=True)
    return LIB


@cache
def lib() -> C.CDLL:
    so = C.CDLL(str(build_library()))
    so.frame_decoder_init.argtypes = [C.POINTER(DecoderT)]
    so.frame_decoder_feed.argtypes = [C.POINTER(DecoderT), C.c_uint8, C.POINTER(FrameT)]
    so.frame_decoder_feed.restype = C.c_bool
    so.frame_encode.argtypes = [C.c_uint8, C.c_uint8, C.c_uint8, C.c_char_p, C.c_size_t,
                                C.c_char_p, C.c_size_t]
    so.frame_encode.restype = C.c_size_t
    so.cobs_decode_in_place.argtypes = [C.c_char_p, C.c_size_t]
    so.cobs_decode_in_place.restype = C.c_int
    so.cobs_encode.argtypes = [C.c_char_p, C.c_size_t, C.c_char_p, C.c_size_t]
    so.cobs_encode.restype = C.c_size_t
    so.crc16_ccitt_false.argtypes = [C.c_uint16, C.c_char_p, C.c_size_t]
    so.crc16_ccitt_false.restype = C.c_uint16
    so.crc32_ieee.argtypes = [C.c_uint32, C.c_char_p, C.c_size_t]
    so.crc32_ieee.restype = C.c_uint32
    for fn in ("msg_encode_any", "msg_decode_any"):
        getattr(so, fn).restype = C.c_int
    so.msg_encode_any.argtypes = [C.c_uint8, C.c_void_p, C.c_char_p, C.c_size_t]
    so.msg_decode_any.argtypes = [C.c_uint8, C.c_void_p, C.c_char_p, C.c_size_t]
    so.msg_check_any.argtypes = [C.c_uint8, C.c_void_p]
    so.msg_check_any.restype = C.c_uint8
    so.msg_struct_size.argtypes = [C.c_uint8]
    so.msg_struct_size.restype = C.c_size_t
    return so


# ------------------------------------------------------------------ struct mirrors


def _ctype(f: Field) -> type:
    if f.kind == "scalar":
        return CTYPES[f.type_name]
    if f.kind == "str":
        return C.c_char * (f.max_len + 1)
    elem = struct_class(f.struct) if f.struct else CTYPES[f.of or ""]
    return elem * f.max_len


def _members(fields: tuple[Field, ...]) -> list[tuple[str, type]]:
    out: list[tuple[str, type]] = []
    for f in fields:
        if f.kind == "array":
            out.append((f"{f.name}_count", C.c_uint8))
        out.append((f.name, _ctype(f)))
    return out


@cache
def struct_class(st: Struct) -> type:
    return type(f"{st.name}_t", (C.Structure,), {"_fields_": _members(st.fields)})


@cache
def message_class(name: str) -> type:
    msg = protocol.SCHEMA.messages[name]
    return type(f"msg_{name.lower()}_t", (C.Structure,), {"_fields_": _members(msg.fields)})


def _to_c(obj: Any, fields: tuple[Field, ...], values: dict[str, Any]) -> None:
    for f in fields:
        v = values[f.name]
        if f.kind == "scalar":
            setattr(obj, f.name, v)
        elif f.kind == "str":
            setattr(obj, f.name, v.encode("utf-8"))
        else:
            setattr(obj, f"{f.name}_count", len(v))
            arr = getattr(obj, f.name)
            for i, e in enumerate(v):
                if f.struct is not None:
                    _to_c(arr[i], f.struct.fields, e)
                else:
                    arr[i] = e


def _from_c(obj: Any, fields: tuple[Field, ...]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in fields:
        v = getattr(obj, f.name)
        if f.kind == "str":
            out[f.name] = v.decode("utf-8", errors="replace")  # as protocol does
        elif f.kind == "array":
            n = getattr(obj, f"{f.name}_count")
            out[f.name] = [_from_c(v[i], f.struct.fields) if f.struct else v[i] for i in range(n)]
        else:
            out[f.name] = v
    return out


def to_struct(name: str, fields: dict[str, Any]) -> Any:
    msg: Message = protocol.SCHEMA.messages[name]
    obj = message_class(name)() if msg.fields else None
    if obj is not None:
        _to_c(obj, msg.fields, fields)
    return obj


def from_struct(name: str, obj: Any) -> dict[str, Any]:
    msg: Message = protocol.SCHEMA.messages[name]
    return _from_c(obj, msg.fields) if msg.fields else {}


# ------------------------------------------------------------------ message codec


def c_encode(name: str, fields: dict[str, Any]) -> bytes | None:
    """Payload the C msg_<name>_encode writes, None if it returns -1."""
    msg = protocol.SCHEMA.messages[name]
    obj = to_struct(name, fields)
    buf = C.create_string_buffer(protocol.MAX_PAYLOAD)
    n = lib().msg_encode_any(msg.id, None if obj is None else C.byref(obj), buf, len(buf))
    return None if n < 0 else buf.raw[:n]


def c_decode(name: str, payload: bytes) -> dict[str, Any] | None:
    """Fields the C msg_<name>_decode gives, None if it returns -1."""
    msg = protocol.SCHEMA.messages[name]
    obj = message_class(name)() if msg.fields else None
    rc = lib().msg_decode_any(msg.id, None if obj is None else C.byref(obj), payload,
                              len(payload))
    return None if rc != 0 else from_struct(name, obj)


def c_check(name: str, fields: dict[str, Any]) -> int | None:
    msg = protocol.SCHEMA.messages[name]
    obj = to_struct(name, fields)
    r = lib().msg_check_any(msg.id, None if obj is None else C.byref(obj))
    return None if r == protocol.FIELD_NONE else r


# ------------------------------------------------------------------ frames


def c_frame_encode(msg_id: int, seq: int, flags: int, payload: bytes,
                   cap: int = MAX_ENCODED) -> bytes | None:
    out = C.create_string_buffer(cap)
    n = lib().frame_encode(msg_id, seq, flags, payload, len(payload), out, cap)
    return None if n == 0 else out.raw[:n]


class CDecoder:
    """The C frame decoder, fed through ctypes byte by byte."""

    def __init__(self) -> None:
        self.d = DecoderT()
        self.f = FrameT()
        lib().frame_decoder_init(C.byref(self.d))

    def feed(self, data: bytes) -> list[protocol.RawFrame]:
        so, d, f = lib(), C.byref(self.d), C.byref(self.f)
        out = []
        for b in data:
            if so.frame_decoder_feed(d, b, f):
                fr = self.f
                out.append(protocol.RawFrame(fr.version, fr.msg_id, fr.seq, fr.flags,
                                             C.string_at(fr.payload, fr.len)))
        return out

    @property
    def counters(self) -> dict[str, int]:
        c = self.d.cnt
        return {"frames_ok": c.ok, "crc_errors": c.crc_errors, "cobs_errors": c.cobs_errors,
                "oversize": c.oversize}
