"""Load and check protocol/schema.toml; compute its canonical form and hash.

The schema is the one definition of the wire protocol. This module turns the
TOML into small frozen dataclasses and refuses a schema that the codecs could
not honour (duplicate ids, unknown types, a message longer than max_payload).

Canonical form (the schema hash is ``zlib.crc32`` of it; see protocol/README.md):
the parsed TOML with every prose key (``doc``, ``text``, ``hint``) removed, at any
depth, serialised as JSON with sorted keys, no whitespace (``","`` and ``":"``),
ASCII only, no NaN. Comments, layout, key order and wording do not change the
hash; every name, id, type, range, default and the order of fields do.
"""

from __future__ import annotations

import json
import re
import tomllib
import zlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SCHEMA_PATH = Path(__file__).with_name("schema.toml")
PROSE_KEYS = frozenset({"doc", "text", "hint"})
IDENT = re.compile(r"^[a-z][a-z0-9_]*$")
MSG_IDENT = re.compile(r"^[A-Z][A-Z0-9_]*$")


class SchemaError(ValueError):
    """The schema file is malformed; the message names the offending entry."""


@dataclass(frozen=True)
class Scalar:
    """A fixed-size wire type."""

    name: str
    size: int
    c_type: str
    lo: int | float
    hi: int | float
    is_float: bool = False


SCALARS: dict[str, Scalar] = {
    "u8": Scalar("u8", 1, "uint8_t", 0, 2**8 - 1),
    "u16": Scalar("u16", 2, "uint16_t", 0, 2**16 - 1),
    "u32": Scalar("u32", 4, "uint32_t", 0, 2**32 - 1),
    "u64": Scalar("u64", 8, "uint64_t", 0, 2**64 - 1),
    "i8": Scalar("i8", 1, "int8_t", -(2**7), 2**7 - 1),
    "i16": Scalar("i16", 2, "int16_t", -(2**15), 2**15 - 1),
    "i32": Scalar("i32", 4, "int32_t", -(2**31), 2**31 - 1),
    "f32": Scalar("f32", 4, "float", -3.4028234663852886e38, 3.4028234663852886e38, True),
}


@dataclass(frozen=True)
class Field:
    """One field of a message or struct.

    kind is "scalar", "str" or "array". For a scalar, lo/hi is its valid range
    (the type's range unless the schema narrows it) and ``ranged`` says whether the
    schema narrowed it. For str, ``max_len`` is the most bytes; for an array,
    ``max_len`` is the most elements and ``of`` the element type (a scalar name or
    a struct name, with ``struct`` set).
    """

    name: str
    kind: str
    scalar: Scalar | None
    max_len: int
    lo: int | float | None
    hi: int | float | None
    ranged: bool
    unit: str
    doc: str
    of: str | None = None
    struct: Struct | None = None

    @property
    def type_name(self) -> str:
        if self.kind == "scalar":
            assert self.scalar is not None
            return self.scalar.name
        if self.kind == "str":
            return f"str[{self.max_len}]"
        return f"{self.of}[{self.max_len}]"

    @property
    def min_size(self) -> int:
        return self.scalar.size if self.kind == "scalar" and self.scalar else 1

    @property
    def max_size(self) -> int:
        if self.kind == "scalar":
            assert self.scalar is not None
            return self.scalar.size
        if self.kind == "str":
            return 1 + self.max_len
        return 1 + self.max_len * self.element_size

    @property
    def element_size(self) -> int:
        if self.struct is not None:
            return self.struct.size
        return SCALARS[self.of or ""].size


@dataclass(frozen=True)
class Struct:
    """A named group of scalar fields, used as an array element."""

    name: str
    doc: str
    fields: tuple[Field, ...]

    @property
    def size(self) -> int:
        return sum(f.max_size for f in self.fields)


@dataclass(frozen=True)
class Message:
    """One message: its id, direction, reply and fields."""

    name: str
    id: int
    dir: str
    reply: str | None
    doc: str
    fields: tuple[Field, ...]

    @property
    def min_len(self) -> int:
        return sum(f.min_size for f in self.fields)

    @property
    def max_len(self) -> int:
        return sum(f.max_size for f in self.fields)

    @property
    def field_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)


@dataclass(frozen=True)
class Enum:
    """Named integer values (also used for bit numbers)."""

    name: str
    doc: str
    values: dict[str, int]

    def name_of(self, value: int) -> str | None:
        for k, v in self.values.items():
            if v == value:
                return k
        return None


@dataclass(frozen=True)
class ErrorCode:
    """A NACK code with the words and the hint the host shows."""

    name: str
    code: int
    text: str
    hint: str


@dataclass(frozen=True)
class ConfigParam:
    """A GET_CONFIG/SET_CONFIG parameter; values travel as f32 in ``unit``."""

    id: int
    name: str
    scope: str
    unit: str
    min: float
    max: float
    default: float
    doc: str
    integer: bool = False  # whole numbers only (enums, flags, ms, Hz)


class Table(Mapping):
    """Entries looked up by name (str) or by number (int); iterates over names."""

    def __init__(self, entries: list[Any], number: str) -> None:
        self.by_name: dict[str, Any] = {e.name: e for e in entries}
        self.by_number: dict[int, Any] = {getattr(e, number): e for e in entries}

    def __getitem__(self, key: str | int) -> Any:
        if isinstance(key, int):
            return self.by_number[key]
        return self.by_name[key]

    def __contains__(self, key: object) -> bool:
        if isinstance(key, int):
            return key in self.by_number
        return key in self.by_name

    def __iter__(self) -> Iterator[str]:
        return iter(self.by_name)

    def __len__(self) -> int:
        return len(self.by_name)

    @property
    def by_id(self) -> dict[int, Any]:
        return self.by_number


@dataclass(frozen=True)
class Schema:
    """The parsed schema. ``messages``, ``errors`` and ``config`` take a name or a number."""

    path: Path
    name: str
    version: int
    max_payload: int
    max_mechanisms: int
    max_gait_states: int
    flags: dict[str, int]
    enums: dict[str, Enum]
    errors: Table
    structs: dict[str, Struct]
    messages: Table
    config: Table
    canonical: bytes
    hash: int


# ------------------------------------------------------------------ canonical form


def strip_prose(obj: Any) -> Any:
    """The parsed TOML without its prose keys, at any depth."""
    if isinstance(obj, dict):
        return {k: strip_prose(v) for k, v in obj.items() if k not in PROSE_KEYS}
    if isinstance(obj, list):
        return [strip_prose(v) for v in obj]
    return obj


def canonical_form(raw: dict[str, Any]) -> bytes:
    """Canonical JSON of a parsed schema (see the module docstring)."""
    text = json.dumps(strip_prose(raw), sort_keys=True, separators=(",", ":"),
                      ensure_ascii=True, allow_nan=False)
    return text.encode("ascii")


def schema_hash(raw: dict[str, Any]) -> int:
    """CRC-32 (zlib, IEEE) of the canonical form, as an unsigned 32-bit int."""
    return zlib.crc32(canonical_form(raw)) & 0xFFFFFFFF


# ------------------------------------------------------------------ loading


def _need(table: dict[str, Any], key: str, where: str) -> Any:
    if key not in table:
        raise SchemaError(f"{where}: missing `{key}`")
    return table[key]


def _parse_field(spec: dict[str, Any], where: str, structs: dict[str, Struct]) -> Field:
    name = _need(spec, "name", where)
    where = f"{where}.{name}"
    if not isinstance(name, str) or not IDENT.match(name):
        raise SchemaError(f"{where}: field names are lower-case C identifiers")
    typ = _need(spec, "type", where)
    unit, doc = str(spec.get("unit", "")), str(spec.get("doc", ""))
    if typ in SCALARS:
        sc = SCALARS[typ]
        lo, hi = spec.get("min", sc.lo), spec.get("max", sc.hi)
        if not (sc.lo <= lo <= hi <= sc.hi):
            raise SchemaError(f"{where}: range [{lo}, {hi}] does not fit {typ}")
        ranged = "min" in spec or "max" in spec
        return Field(name, "scalar", sc, 0, lo, hi, ranged, unit, doc)
    if typ not in ("str", "array"):
        raise SchemaError(f"{where}: unknown type `{typ}` (known: {', '.join(SCALARS)}, "
                          "str, array)")
    max_len = _need(spec, "max", where)
    if not isinstance(max_len, int) or not 1 <= max_len <= 255:
        raise SchemaError(f"{where}: `max` of a {typ} must be 1..255 (u8 length prefix)")
    if typ == "str":
        return Field(name, "str", None, max_len, None, None, False, unit, doc)
    of = _need(spec, "of", where)
    if of not in SCALARS and of not in structs:
        raise SchemaError(f"{where}: array of unknown type `{of}`")
    return Field(name, "array", None, max_len, None, None, False, unit, doc,
                 of=of, struct=structs.get(of))


def _parse_fields(specs: list[Any], where: str, structs: dict[str, Struct]) -> tuple[Field, ...]:
    fields = tuple(_parse_field(s, where, structs) for s in specs)
    names = [f.name for f in fields]
    for f in fields:
        if names.count(f.name) > 1 or (f.kind == "array" and f"{f.name}_count" in names):
            raise SchemaError(f"{where}.{f.name}: name used twice (or clashes with _count)")
    return fields


def _parse_structs(raw: dict[str, Any]) -> dict[str, Struct]:
    structs: dict[str, Struct] = {}
    for name, spec in raw.get("structs", {}).items():
        fields = _parse_fields(_need(spec, "fields", f"structs.{name}"), f"structs.{name}", {})
        if any(f.kind != "scalar" for f in fields):
            raise SchemaError(f"structs.{name}: struct fields must be scalars")
        structs[name] = Struct(name, str(spec.get("doc", "")), fields)
    return structs


def _parse_messages(raw: dict[str, Any], structs: dict[str, Struct],
                    max_payload: int) -> list[Message]:
    msgs = []
    for name, spec in raw.get("messages", {}).items():
        where = f"messages.{name}"
        if not MSG_IDENT.match(name):
            raise SchemaError(f"{where}: message names are upper-case identifiers")
        mid, direction = _need(spec, "id", where), _need(spec, "dir", where)
        if not isinstance(mid, int) or not 1 <= mid <= 255:
            raise SchemaError(f"{where}: id must be 1..255")
        if direction not in ("h2d", "d2h"):
            raise SchemaError(f"{where}: dir must be h2d or d2h")
        reply = spec.get("reply")
        reply = None if reply in (None, "none") else reply
        fields = _parse_fields(spec.get("fields", []), where, structs)
        msg = Message(name, mid, direction, reply, str(spec.get("doc", "")), fields)
        if msg.max_len > max_payload:
            raise SchemaError(f"{where}: up to {msg.max_len} payload bytes, max is {max_payload}")
        msgs.append(msg)
    _check_unique([m.id for m in msgs], "message id")
    names = {m.name for m in msgs}
    for m in msgs:
        if m.reply is not None and m.reply not in names:
            raise SchemaError(f"messages.{m.name}: reply `{m.reply}` is not a message")
    return msgs


def _check_unique(numbers: list[int], what: str) -> None:
    seen = set()
    for n in numbers:
        if n in seen:
            raise SchemaError(f"{what} {n} (0x{n:02X}) used twice")
        seen.add(n)


def _parse_enums(raw: dict[str, Any]) -> dict[str, Enum]:
    enums = {}
    for name, spec in raw.get("enums", {}).items():
        values = {k: v for k, v in spec.items() if k != "doc"}
        if not all(isinstance(v, int) and IDENT.match(k) for k, v in values.items()):
            raise SchemaError(f"enums.{name}: values are `name = integer`")
        _check_unique(list(values.values()), f"enums.{name} value")
        enums[name] = Enum(name, str(spec.get("doc", "")), values)
    return enums


def _parse_errors(raw: dict[str, Any]) -> list[ErrorCode]:
    errs = [ErrorCode(name, _need(s, "code", f"errors.{name}"), str(s.get("text", name)),
                      str(s.get("hint", ""))) for name, s in raw.get("errors", {}).items()]
    _check_unique([e.code for e in errs], "error code")
    if any(not 1 <= e.code <= 254 for e in errs):
        raise SchemaError("error codes must be 1..254")
    return errs


def _parse_config(raw: dict[str, Any]) -> list[ConfigParam]:
    params = []
    for name, s in raw.get("config", {}).items():
        where = f"config.{name}"
        p = ConfigParam(_need(s, "id", where), name, _need(s, "scope", where),
                        str(s.get("unit", "")), float(_need(s, "min", where)),
                        float(_need(s, "max", where)), float(_need(s, "default", where)),
                        str(s.get("doc", "")), bool(s.get("integer", False)))
        if p.scope not in ("mech", "global"):
            raise SchemaError(f"{where}: scope must be mech or global")
        if p.integer and any(v != int(v) for v in (p.min, p.max, p.default)):
            raise SchemaError(f"{where}: an integer parameter needs whole min, max and default")
        if not (p.min <= p.default <= p.max) or not 1 <= p.id <= 255:
            raise SchemaError(f"{where}: need 1 <= id <= 255 and min <= default <= max")
        params.append(p)
    _check_unique([p.id for p in params], "config id")
    return params


def parse_schema(raw: dict[str, Any], path: Path = SCHEMA_PATH) -> Schema:
    """Build a Schema from parsed TOML; SchemaError if it is inconsistent."""
    proto = _need(raw, "protocol", "schema")
    max_payload = int(_need(proto, "max_payload", "protocol"))
    structs = _parse_structs(raw)
    return Schema(
        path=path, name=str(proto.get("name", "")),
        version=int(_need(proto, "version", "protocol")),
        max_payload=max_payload, max_mechanisms=int(_need(proto, "max_mechanisms", "protocol")),
        max_gait_states=int(_need(proto, "max_gait_states", "protocol")),
        flags=dict(raw.get("flags", {})), enums=_parse_enums(raw),
        errors=Table(_parse_errors(raw), "code"), structs=structs,
        messages=Table(_parse_messages(raw, structs, max_payload), "id"),
        config=Table(_parse_config(raw), "id"),
        canonical=canonical_form(raw), hash=schema_hash(raw),
    )


def load_schema(path: Path | str = SCHEMA_PATH) -> Schema:
    """Read and check a schema file."""
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise SchemaError(f"{path}: not valid TOML: {e}") from None
    return parse_schema(raw, path)
