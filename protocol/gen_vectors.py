"""Write the golden vectors protocol/vectors/*.json (run by hand when the schema changes).

    python -m protocol.gen_vectors

The committed JSON is the contract: tests/protocol checks that the Python codec
and the C codec both turn every vector's fields into exactly its ``frame_hex``,
and the frame back into the fields. This script only saves typing; review the
diff before committing its output.

- ``vectors/messages.json``: ``{"name", "message", "seq", "flags", "fields", "frame_hex"}``,
  at least two per message (typical values, all-zero, all-maximum), among them
  payloads full of 0x00, empty payloads, and the longest message (LOG with a
  200-byte text) with no 0x00 anywhere in its decoded frame.
- ``vectors/raw/frames.json``: frame-level vectors ``{"name", "version", "msg_id",
  "seq", "flags", "payload_hex", "frame_hex"}`` for what no message reaches: a
  240-byte payload with no 0x00 (a 246-byte decoded frame, COBS's longest single
  block here), 240 bytes of 0x00, an empty payload.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import protocol
from protocol.framing import crc16
from protocol.schema import Field, Message

VECTOR_DIR = Path(__file__).with_name("vectors")

TYPICAL: dict[str, dict[str, Any]] = {
    "HELLO": {"host_version": 1, "host_schema_hash": 0xFCD0FBCF},
    "PING": {"token": 0xDEADBEEF},
    "GET_CONFIG": {"param": 2, "mech": 1},
    "SET_CONFIG": {"param": 2, "mech": 2, "value": 12.5},
    "SET_STATE": {"behaviour": [1, 0]},
    "RUN_GAIT": {"states": [2, 3, 1], "cycles": 5, "dwell_ms": 250},
    "INFO": {"proto_version": 1, "schema_hash": 0xFCD0FBCF, "fw_major": 0, "fw_minor": 1,
             "fw_patch": 2, "git_sha": "a1b2c3d4e5f6", "board": "nucleo-f411re",
             "serial": "0030003A3138510B", "device_us": 123456789012, "behaviours": 2,
             "mech_type": [0, 1], "capabilities": 0b1111},
    "PONG": {"token": 0xDEADBEEF, "device_us": 1_000_000},
    "ACK": {"request_id": 0x09},
    "NACK": {"code": 3, "request_id": 0x06, "field": 2, "detail": 2},
    "STATUS": {"mode": 1, "state": 2, "target": 3, "faults": 0x21, "calibrated": 1,
               "t_ms": 60000, "rx_frames": 1200, "rx_crc_errors": 3, "rx_cobs_errors": 1,
               "rx_oversize": 0, "rx_unknown": 2, "rx_bad_length": 1, "tx_frames": 1300,
               "tx_overflow": 0, "rx_duplicates": 4, "motion_commands": 17,
               "i2c_recoveries": 2},
    "CONFIG_VALUE": {"param": 32, "mech": 0, "value": -0.25},
    "TRANSITION_DONE": {"from_state": 0, "to_state": 2, "result": 0, "duration_ms": 412,
                        "t_ms": 5012, "gait_step": 0xFFFF, "psi_cdeg": [1520, -310]},
    "GAIT_DONE": {"result": 4, "cycles_done": 3, "transitions": 10, "t_ms": 9000},
    "FAULT": {"faults": 0x09, "raised": 0x08, "mech": 2, "t_ms": 777},
    "TELEMETRY": {"t_us": 4_000_000, "stream_seq": 513, "state": 2, "mech": [
        {"psi_cdeg": 1234, "behaviour": 1, "target": 1, "duty_permille": 450,
         "encoder": 1700, "current_ma": 310},
        {"psi_cdeg": -455, "behaviour": 0, "target": 0, "duty_permille": -1000,
         "encoder": -42, "current_ma": 0}]},
    "LOG": {"level": 1, "t_ms": 1234, "text": "calibrated: rest 1.25 deg, -0.50 deg"},
    "CALIBRATION_DONE": {"result": 0, "t_ms": 2100, "rest_cdeg": [125, -50]},
    "JOG": {"mech": 1, "delta_um": -3000},
    "JOG_DONE": {"mech": 2, "result": 7, "moved": -100, "psi_start_cdeg": 12, "psi_end_cdeg": 215,
                 "t_ms": 2150},
}


def scalar_value(f: Field, which: str) -> Any:
    if which == "zero":
        return 0.0 if f.scalar and f.scalar.is_float else 0
    if f.scalar and f.scalar.is_float:
        return -3.4028234663852886e38 if which == "min" else 3.4028234663852886e38
    return f.lo if which == "min" else f.hi


def extreme(msg: Message, which: str) -> dict[str, Any]:
    """Every field 0 with empty arrays and strings (a payload of 0x00 only), or every field at
    its range's min or max with arrays and strings full."""
    out: dict[str, Any] = {}
    for f in msg.fields:
        if f.kind == "scalar":
            out[f.name] = scalar_value(f, which)
        elif f.kind == "str":
            out[f.name] = "" if which == "zero" else "~" * f.max_len
        elif which == "zero":
            out[f.name] = []
        elif f.struct is not None:
            out[f.name] = [{g.name: scalar_value(g, which) for g in f.struct.fields}] * f.max_len
        else:
            sc = protocol.schema.SCALARS[f.of or ""]
            out[f.name] = [sc.lo if which == "min" else sc.hi] * f.max_len
    return out


def vector(name: str, msg: str, fields: dict[str, Any], seq: int, flags: int) -> dict[str, Any]:
    wire = protocol.encode_frame(msg, fields, seq, flags)
    return {"name": name, "message": msg, "seq": seq, "flags": flags, "fields": fields,
            "frame_hex": wire.hex()}


def flags_for(msg: Message) -> int:
    if msg.name == "NACK":
        return protocol.FLAG_RESPONSE | protocol.FLAG_ERROR
    if msg.dir == "h2d":
        return 0
    return protocol.FLAG_EVENT if msg.id >= 0x60 else protocol.FLAG_RESPONSE


def longest_log_without_zero() -> dict[str, Any]:
    """LOG with a 200-byte text whose whole decoded frame has no 0x00 (the longest message)."""
    base = "manduca LOG vector: 200 bytes of text and not one zero byte in header, payload or CRC. "
    text = (base * 3)[:199]
    for last in "ABCDEFGHIJKLMNOPQRSTUVWXYZ":
        fields = {"level": 2, "t_ms": 0x01020304, "text": text + last}
        wire = protocol.encode_frame("LOG", fields, 0x11, protocol.FLAG_EVENT)
        payload = protocol.encode_payload("LOG", fields)
        body = bytes((1, 0x64, 0x11, protocol.FLAG_EVENT)) + payload
        if 0 not in body + crc16(body).to_bytes(2, "little"):
            v = vector("LOG_longest_no_zero_byte", "LOG", fields, 0x11, protocol.FLAG_EVENT)
            assert v["frame_hex"] == wire.hex() and len(wire) == 206 + 8
            return v
    raise AssertionError("no letter gives a CRC without a zero byte")


def message_vectors() -> list[dict[str, Any]]:
    out = []
    for i, msg in enumerate(sorted(protocol.SCHEMA.messages.values(), key=lambda m: m.id)):
        seq, flags = (i * 37 + 1) & 0xFF, flags_for(msg)
        if not msg.fields:
            out.append(vector(f"{msg.name}_empty_payload", msg.name, {}, seq, flags))
            out.append(vector(f"{msg.name}_empty_payload_seq_0", msg.name, {}, 0, flags))
            continue
        out.append(vector(f"{msg.name}_typical", msg.name, TYPICAL[msg.name], seq, flags))
        out.append(vector(f"{msg.name}_all_zero", msg.name, extreme(msg, "zero"), 0, 0))
        out.append(vector(f"{msg.name}_max", msg.name, extreme(msg, "max"), 0xFF, 0xFF))
        if any(f.kind == "scalar" and f.scalar and f.scalar.lo < 0 for f in msg.fields) or any(
                f.struct is not None for f in msg.fields):
            out.append(vector(f"{msg.name}_min", msg.name, extreme(msg, "min"), 0x80, flags))
    out.append(longest_log_without_zero())
    return out


def raw_vector(name: str, msg_id: int, seq: int, flags: int, payload: bytes) -> dict[str, Any]:
    wire = protocol.encode_raw(1, msg_id, seq, flags, payload)
    return {"name": name, "version": 1, "msg_id": msg_id, "seq": seq, "flags": flags,
            "payload_hex": payload.hex(), "frame_hex": wire.hex()}


def max_payload_without_zero() -> dict[str, Any]:
    for start in range(1, 256):
        payload = bytes((start + i) % 255 + 1 for i in range(protocol.MAX_PAYLOAD))
        body = bytes((1, 0xF0, 0x5A, 0x07)) + payload
        if 0 not in crc16(body).to_bytes(2, "little"):
            v = raw_vector("max_payload_240_no_zero_byte", 0xF0, 0x5A, 0x07, payload)
            assert len(bytes.fromhex(v["frame_hex"])) == protocol.MAX_ENCODED == 248
            return v
    raise AssertionError("unreachable")


def raw_vectors() -> list[dict[str, Any]]:
    return [
        max_payload_without_zero(),
        raw_vector("max_payload_240_all_zero", 0xF1, 0x00, 0x00, bytes(protocol.MAX_PAYLOAD)),
        raw_vector("empty_payload_unknown_id", 0xFE, 0x01, 0x02, b""),
        raw_vector("empty_payload_all_zero_header", 0x00, 0x00, 0x00, b""),
        raw_vector("payload_0xff_run", 0x63, 0xFF, 0xFF, b"\xff" * 100),
    ]


def write(path: Path, vectors: list[dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(vectors, indent=1, ensure_ascii=True)
    path.write_text(text + "\n", encoding="utf-8")
    print(f"wrote {len(vectors)} vectors to {path}")


def main() -> int:
    write(VECTOR_DIR / "messages.json", message_vectors())
    write(VECTOR_DIR / "raw" / "frames.json", raw_vectors())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
