"""The Python codec: round trips, the API of BRIEF contract 3, clear errors."""

from __future__ import annotations

import math

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import protocol
from protocol.schema import SchemaError, parse_schema, schema_hash
from tests.protocol.strategies import any_message


@settings(max_examples=300, deadline=None)
@given(any_message())
def test_every_message_round_trips(m: tuple) -> None:
    name, fields, seq, flags = m
    wire = protocol.encode_frame(name, fields, seq, flags)
    assert wire[-1] == 0 and 0 not in wire[:-1]
    assert len(wire) <= protocol.MAX_ENCODED
    dec = protocol.StreamDecoder()
    (frame,) = dec.feed(wire)
    assert (frame.name, frame.seq, frame.flags, frame.version) == (name, seq, flags, 1)
    assert frame.msg_id == protocol.SCHEMA.messages[name].id
    assert frame.fields == fields
    assert dec.counters == dict(frames_ok=1, crc_errors=0, cobs_errors=0, oversize=0,
                                unknown_msg=0, bad_length=0)


def test_api_constants() -> None:
    assert (protocol.FLAG_RESPONSE, protocol.FLAG_EVENT, protocol.FLAG_ERROR) == (1, 2, 4)
    assert protocol.PROTO_VERSION == 1
    assert 0 <= protocol.SCHEMA_HASH < 2**32
    assert protocol.SCHEMA.messages["HELLO"] is protocol.SCHEMA.messages[0x01]
    assert protocol.SCHEMA.max_payload == protocol.MAX_PAYLOAD == 240
    assert protocol.SCHEMA.enums["mode"].values["idle"] == 0
    assert protocol.SCHEMA.errors[3].name == "out_of_range"
    assert protocol.OVERHEAD == 8


def test_error_info_known_and_unknown() -> None:
    name, text, hint = protocol.error_info(6)
    assert name == "not_calibrated" and "calibrat" in text and "manduca calibrate" in hint
    name, text, hint = protocol.error_info(200)
    assert name == "error_200" and "200" in text and hint


def test_config_param_by_name_and_id() -> None:
    p = protocol.config_param("psi_star")
    assert p is protocol.config_param(2)
    assert (p.scope, p.unit, p.min, p.max, p.default) == ("mech", "deg", -45.0, 60.0, 10.0)
    assert protocol.config_param("watchdog_ms").scope == "global"
    with pytest.raises(protocol.ProtocolError, match="psi_star"):
        protocol.config_param("psi_sta")
    with pytest.raises(protocol.ProtocolError):
        protocol.config_param(99)


@pytest.mark.parametrize("name, fields, match", [
    ("NOPE", {}, "unknown message"),
    ("PING", {}, "missing"),
    ("PING", {"token": 1, "tokn": 2}, "unknown"),
    ("PING", {"token": -1}, "token"),
    ("PING", {"token": 2**32}, "token"),
    ("PING", {"token": "7"}, "token"),
    ("HEARTBEAT", {"x": 1}, "no fields"),
    ("SET_STATE", {"behaviour": [0] * 5}, "at most 4"),
    ("SET_STATE", {"behaviour": 1}, "list"),
    ("LOG", {"level": 1, "t_ms": 0, "text": "x" * 201}, "at most 200"),
    ("LOG", {"level": 1, "t_ms": 0, "text": "a\x00b"}, "NUL"),
    ("LOG", {"level": 1, "t_ms": 0, "text": b"bytes"}, "str"),
    ("TELEMETRY", {"t_us": 0, "stream_seq": 0, "state": 0, "mech": [{"psi_cdeg": 0}]}, "entry"),
    ("SET_CONFIG", {"param": 1, "mech": 1, "value": 1e39}, "value"),
])
def test_encode_refuses_with_a_clear_message(name: str, fields: dict, match: str) -> None:
    with pytest.raises(protocol.ProtocolError, match=match):
        protocol.encode_frame(name, fields, seq=0)


def test_encode_refuses_bad_seq_and_flags() -> None:
    with pytest.raises(protocol.ProtocolError, match="seq"):
        protocol.encode_frame("PING", {"token": 1}, seq=256)
    with pytest.raises(protocol.ProtocolError, match="flags"):
        protocol.encode_frame("PING", {"token": 1}, seq=0, flags=-1)


def test_f32_travels_as_single_precision() -> None:
    wire = protocol.encode_frame("SET_CONFIG", {"param": 2, "mech": 1, "value": 0.1}, seq=1)
    (frame,) = protocol.StreamDecoder().feed(wire)
    assert frame.fields["value"] != 0.1 and math.isclose(frame.fields["value"], 0.1, rel_tol=1e-7)


def test_check_fields_names_the_first_out_of_range_field() -> None:
    ok = {"param": 2, "mech": 4}
    assert protocol.check_fields(protocol.SCHEMA, "GET_CONFIG", ok) is None
    assert protocol.check_fields(protocol.SCHEMA, "GET_CONFIG", {**ok, "mech": 5}) == 1
    mech = {"psi_cdeg": 0, "behaviour": 0, "target": 0, "duty_permille": 1001, "encoder": 0,
            "current_ma": 0}
    tel = {"t_us": 0, "stream_seq": 0, "state": 0, "mech": [mech]}
    assert protocol.check_fields(protocol.SCHEMA, "TELEMETRY", tel) == 3


def test_decode_payload_refuses_bad_payloads() -> None:
    assert protocol.decode_payload("PING", b"\x01\x00\x00\x00") == {"token": 1}
    for bad in [b"", b"\x01\x00\x00", b"\x01\x00\x00\x00\x00"]:
        with pytest.raises(protocol.BadPayload):
            protocol.decode_payload("PING", bad)
    with pytest.raises(protocol.BadPayload):  # count 5 > max 4
        protocol.decode_payload("SET_STATE", b"\x05" + bytes(5))
    with pytest.raises(protocol.BadPayload):  # string with a NUL in it
        protocol.decode_payload("LOG", b"\x01" + bytes(4) + b"\x02a\x00")
    with pytest.raises(protocol.BadPayload):
        protocol.decode_payload("HEARTBEAT", b"\x00")


def test_invalid_utf8_decodes_with_replacement() -> None:
    fields = protocol.decode_payload("LOG", b"\x01" + bytes(4) + b"\x02\xff\xfe")
    assert fields["text"] == "\ufffd\ufffd"


def test_schema_hash_ignores_prose_but_not_wire_facts() -> None:
    import tomllib
    raw = tomllib.loads(protocol.SCHEMA_PATH.read_text())
    assert schema_hash(raw) == protocol.SCHEMA_HASH
    raw["messages"]["PING"]["doc"] = "reworded"
    assert schema_hash(raw) == protocol.SCHEMA_HASH
    raw["messages"]["PING"]["fields"][0]["type"] = "u16"
    assert schema_hash(raw) != protocol.SCHEMA_HASH


@pytest.mark.parametrize("mutate, match", [
    (lambda r: r["messages"]["PING"].update(id=1), "used twice"),
    (lambda r: r["messages"]["PING"]["fields"][0].update(type="u24"), "unknown type"),
    (lambda r: r["messages"]["LOG"]["fields"][2].update(max=255 - 1), "payload bytes"),
    (lambda r: r["messages"]["HELLO"].update(reply="NOPE"), "reply"),
    (lambda r: r["config"]["psi_star"].update(default=99.0), "default"),
    (lambda r: r["messages"]["GET_CONFIG"]["fields"][1].update(max=300), "does not fit"),
])
def test_bad_schema_is_refused_with_the_entry_named(mutate, match: str) -> None:
    import tomllib
    raw = tomllib.loads(protocol.SCHEMA_PATH.read_text())
    mutate(raw)
    with pytest.raises(SchemaError, match=match):
        parse_schema(raw)


@st.composite
def name_and_payload(draw: st.DrawFn) -> tuple[str, bytes]:
    """A message name and bytes: any length, or one the message can have (so some decode)."""
    name = draw(st.sampled_from(sorted(protocol.SCHEMA.messages)))
    msg = protocol.SCHEMA.messages[name]
    size = draw(st.integers(0, 250) | st.integers(msg.min_len, msg.max_len))
    return name, draw(st.binary(min_size=size, max_size=size))


@settings(max_examples=500, deadline=None)
@given(name_and_payload())
@example(("LOG", bytes(5) + b"\x22" + b"\x01" * 33 + b"\x80"))  # found by make test-stress
def test_random_payloads_decode_or_raise_bad_payload(m: tuple[str, bytes]) -> None:
    """Whether bytes decode is checked against the schema's sizes: a message of scalars only
    takes exactly its size (every bit pattern is a value), any other message a length within
    its min..max; what decodes re-encodes to the same bytes. Lossy values re-encode to what
    decodes to the same fields: a NaN (another NaN's bits, the same size), text that was
    not UTF-8 (each bad byte became U+FFFD, three bytes: longer, and refused when that
    passes the field's maximum)."""
    name, payload = m
    msg = protocol.SCHEMA.messages[name]
    fixed = all(f.kind == "scalar" for f in msg.fields)
    try:
        fields = protocol.decode_payload(name, payload)
    except protocol.BadPayload:
        assert not (fixed and len(payload) == msg.min_len), f"{name}: {payload.hex()} refused"
        return
    assert msg.min_len <= len(payload) <= msg.max_len
    lossy = any((isinstance(v, str) and "\ufffd" in v) or (isinstance(v, float) and math.isnan(v))
                for v in fields.values())
    if not lossy:  # a payload that decodes re-encodes to the same bytes
        assert protocol.encode_payload(name, fields) == payload
        return
    try:
        again = protocol.encode_payload(name, fields)
    except protocol.ProtocolError as e:  # replacement made a text longer than its field
        texts = [f for f in msg.fields if f.kind == "str" and "\ufffd" in fields[f.name]]
        assert any(len(fields[f.name].encode()) > f.max_len for f in texts), e
        return
    assert _same(protocol.decode_payload(name, again), fields), (fields, again.hex())


def _same(a: dict, b: dict) -> bool:
    """Field values equal, a NaN equal to a NaN."""
    def eq(x: object, y: object) -> bool:
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
            return True
        if isinstance(x, list | tuple) and isinstance(y, list | tuple):
            return len(x) == len(y) and all(eq(u, v) for u, v in zip(x, y, strict=True))
        if isinstance(x, dict) and isinstance(y, dict):
            return x.keys() == y.keys() and all(eq(x[k], y[k]) for k in x)
        return x == y
    return a.keys() == b.keys() and all(eq(a[k], b[k]) for k in a)
