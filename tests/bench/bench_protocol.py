"""Protocol figures: Python encode/decode frames/s, C decode instructions/byte, overhead.

Run by `make bench` (which builds build/protocol/{libmanduca_proto.so,bench_decode}).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any

import protocol
from tests.bench.checks import check

ROOT = Path(__file__).resolve().parents[2]
BENCH = ROOT / "build" / "protocol" / "bench_decode"
Figure = tuple[str, str, str]

TELEMETRY: dict[str, Any] = {"t_us": 4_000_000, "stream_seq": 513, "state": 2, "mech": [
    {"psi_cdeg": 1234, "behaviour": 1, "target": 1, "duty_permille": 450, "encoder": 1700,
     "current_ma": 310},
    {"psi_cdeg": -455, "behaviour": 0, "target": 0, "duty_permille": -1000, "encoder": -42,
     "current_ma": 0}]}


def pymavlink_rate(n: int = 20_000) -> tuple[float, str] | None:
    """pymavlink's MAVLink v2 parser on n ATTITUDE frames (28 B payload, 40 B on the wire),
    fed in 4 kB chunks like our StreamDecoder: (frames/s, best of 3), or None without the
    bench extra. Every frame must come out (a check: make bench fails otherwise)."""
    try:
        from pymavlink.dialects.v20 import common as mavlink2
    except ImportError:
        return None
    tx = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    wire = b"".join(tx.attitude_encode(i, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03).pack(tx)
                    for i in range(n))
    best = float("inf")
    for _ in range(3):
        rx = mavlink2.MAVLink(None)
        got = 0
        t0 = time.perf_counter()
        for k in range(0, len(wire), 4096):
            got += len(rx.parse_buffer(wire[k:k + 4096]) or [])
        best = min(best, time.perf_counter() - t0)
        check(got == n, f"pymavlink parsed {got} of {n} MAVLink v2 frames")
    return n / best, f"{len(wire) // n} B frames"


def mavlink_overhead() -> str:
    """MAVLink v2's bytes around a payload, measured on a packed ATTITUDE (unsigned)."""
    try:
        from pymavlink.dialects.v20 import common as mavlink2
    except ImportError:
        return "MAVLink v2 12 (unsigned; pymavlink not installed to measure it)"
    tx = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    m = tx.attitude_encode(1, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03)
    return f"MAVLink v2 {len(m.pack(tx)) - len(m.get_payload())} (unsigned, measured here)"


def pymavlink_figure() -> str:
    """The anchor's words for a row: measured here, or why not."""
    got = pymavlink_rate()
    if got is None:
        return "pymavlink not installed (make bench installs it: pip install -e '.[bench]')"
    r, size = got
    return f"pymavlink MAVLink v2 parse_buffer, measured here: {r:,.0f} frames/s ({size})"


def rate(fn: Any, n: int) -> float:
    """Calls per second of fn(i), best of 3 runs of n calls."""
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for i in range(n):
            fn(i)
        best = min(best, time.perf_counter() - t0)
    return n / best


def python_figures() -> list[Figure]:
    anchor = pymavlink_figure()
    enc = rate(lambda i: protocol.encode_frame("TELEMETRY", TELEMETRY, i & 0xFF, 2), 20_000)
    wire = protocol.encode_frame("TELEMETRY", TELEMETRY, 1, 2)
    n = 20_000
    stream = wire * n
    best = float("inf")
    for _ in range(3):
        dec = protocol.StreamDecoder()
        got = []
        t0 = time.perf_counter()
        for k in range(0, len(stream), 4096):
            got += dec.feed(stream[k:k + 4096])
        best = min(best, time.perf_counter() - t0)
        check(len(got) == dec.counters["frames_ok"] == n and got[-1].fields == TELEMETRY,
              f"StreamDecoder gave {len(got)} of {n} TELEMETRY frames "
              f"({dec.counters['frames_ok']} counted), the last one "
              f"{'right' if got and got[-1].fields == TELEMETRY else 'wrong'}")
    codec = protocol.CODECS.by_name["TELEMETRY"]
    payload = protocol.encode_payload("TELEMETRY", TELEMETRY)
    compiled = rate(lambda i: codec.construct.parse(payload), 20_000)
    interp = _interpreted_rate(payload)
    return [
        ("Python encode_frame TELEMETRY (2 mech, 40 B)", f"{enc:,.0f} frames/s",
         "(the decoder's row has the anchor)"),
        (f"Python StreamDecoder TELEMETRY, 4 kB chunks ({len(wire)} B frames)",
         f"{n / best:,.0f} frames/s", anchor),
        ("payload parse, compiled construct", f"{compiled:,.0f} /s",
         f"interpreted construct: {interp:,.0f} /s ({compiled / interp:.1f}x slower)"),
    ]


def _interpreted_rate(payload: bytes) -> float:
    """The same struct, not compiled: what .compile() buys."""
    import construct as cs

    from protocol.codec import _field_construct
    msg = protocol.SCHEMA.messages["TELEMETRY"]
    plain = cs.Struct(*[f.name / _field_construct(f) for f in msg.fields], cs.Terminated)
    return rate(lambda i: plain.parse(payload), 5_000)


def callgrind_ir(mode: str, frames: int) -> tuple[int, int]:
    """(instructions collected in run_<mode>, bytes processed) under callgrind."""
    res = subprocess.run(
        ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
         f"--toggle-collect=run_{mode}", str(BENCH), mode, str(frames)],
        capture_output=True, text=True, check=True)
    ir = int(re.search(r"Collected\s*:\s*(\d+)", res.stderr).group(1))  # type: ignore[union-attr]
    nbytes = int(re.search(r"bytes (\d+)", res.stdout).group(1))  # type: ignore[union-attr]
    return ir, nbytes


def c_figures() -> list[Figure]:
    if not BENCH.exists():
        return [("C decode", "not built", f"make {BENCH}")]
    out = []
    timed = subprocess.run([str(BENCH), "time", "10000"], capture_output=True, text=True,
                           check=True).stdout
    ns = re.search(r"ns_per_frame ([\d.]+) ns_per_byte ([\d.]+)", timed)
    if ns:
        out.append(("C decode TELEMETRY (frame + message), host -O2",
                    f"{float(ns.group(1)):.0f} ns/frame", f"{float(ns.group(2)):.1f} ns/byte"))
    if shutil.which("valgrind") is None:
        out.append(("C decode instructions/byte", "valgrind missing", "apt-get install valgrind"))
        return out
    ir, nbytes = callgrind_ir("decode", 1000)
    cir, cbytes = callgrind_ir("copy", 1000)
    out.append(("C decode instructions/byte (callgrind, x86-64 -O2)",
                f"{ir / nbytes:.1f} Ir/byte",
                f"plain byte-copy loop: {cir / cbytes:.1f} Ir/byte"))
    return out


def overhead_figures() -> list[Figure]:
    empty = len(protocol.encode_frame("HEARTBEAT", {}, 0))
    tel = protocol.encode_frame("TELEMETRY", TELEMETRY, 0, 2)
    payload = len(protocol.encode_payload("TELEMETRY", TELEMETRY))
    baud_rate = 921_600 / 10 / len(tel)
    return [
        ("bytes of overhead per frame", f"{empty} B (payload ≤ 240 B)",
         f"{mavlink_overhead()}; Dynamixel 2.0 10, ODrive UART 13 (their specs)"),
        ("TELEMETRY (2 mech) on the wire", f"{len(tel)} B for {payload} B payload",
         f"{baud_rate:,.0f} frames/s max at 921600 baud 8N1"),
    ]


def run() -> list[Figure]:
    return python_figures() + c_figures() + overhead_figures()


if __name__ == "__main__":
    for row in run():
        print(" | ".join(row))
