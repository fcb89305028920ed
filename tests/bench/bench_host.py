"""Host link figures: PING round trip over the emulator's pty, sustained 1 kHz
telemetry, and the host's decode throughput."""

from __future__ import annotations

import contextlib
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import protocol
from host.device import Device
from host.link import Link
from tests.bench.bench_protocol import pymavlink_figure
from tests.bench.checks import check, goal

Figure = tuple[str, str, str]


def _pct(sorted_ms: list[float], p: float) -> float:
    return sorted_ms[min(len(sorted_ms) - 1, int(round(p * (len(sorted_ms) - 1))))]


_EMULATOR = """
import sys, time
from hil_sim import Emulator
with Emulator(speed=float(sys.argv[1])) as emu:
    print(emu.serial_url, flush=True)
    sys.stdin.read()  # until the bench closes our stdin
"""


_FAKE = """
import sys
from tests.host.fakedev import FakeDevice
with FakeDevice() as fd:
    print(fd.path, flush=True)
    sys.stdin.read()
"""


@contextlib.contextmanager
def emulator_process(speed: float = 1.0, script: str = _EMULATOR) -> Iterator[str]:
    """An emulator in its own process (like a board: it does not share our CPU or GIL)."""
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.Popen([sys.executable, "-c", script, str(speed)], cwd=root,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            env=dict(os.environ, MANDUCA_SIM_DIR=os.environ.get(
                                "MANDUCA_SIM_DIR", "/tmp/manduca-sim-bench")))
    try:
        url = proc.stdout.readline().strip()  # type: ignore[union-attr]
        if not url:
            raise RuntimeError("the emulator process did not start")
        yield url
    finally:
        with contextlib.suppress(Exception):
            proc.stdin.close()  # type: ignore[union-attr]
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _ping_stats(speed: float, n: int, script: str = _EMULATOR) -> tuple[list[float], int]:
    with emulator_process(speed, script) as url, Device.open(url) as dev:
        for _ in range(50):
            dev.ping()
        r0 = dev.link.counters["retries"]
        ms = sorted(dev.ping() * 1e3 for _ in range(n))
        return ms, dev.link.counters["retries"] - r0


def ping_figures(n: int = 2000) -> list[Figure]:
    out = []
    for speed, note in ((1.0, "1 kHz firmware tick; the emulator loop steps 2 ms chunks"),
                        (20.0, "ticks 20x faster; the emulator loop wakes ~every 1 ms")):
        ms, retries = _ping_stats(speed, n)
        out.append((f"PING round trip, pty, emulator {speed:g}x in its own process "
                     f"({n} PINGs; {note})",
                     f"median {statistics.median(ms):.3f} ms, p99 {_pct(ms, 0.99):.3f} ms, "
                     f"max {ms[-1]:.2f} ms, {retries} retries",
                     goal(statistics.median(ms) < 1.0,
                          "ODrive ~5 ms, Dynamixel ~6 ms per transaction; goal median < 1 ms")))
    ms, retries = _ping_stats(1.0, n, _FAKE)
    out.append((f"PING round trip, pty, to a Python responder that answers at once ({n}; "
                "the host link's own share)",
                f"median {statistics.median(ms):.3f} ms, p99 {_pct(ms, 0.99):.3f} ms, "
                f"max {ms[-1]:.2f} ms, {retries} retries", "the emulator rows above"))
    return out


def telemetry_figures(seconds: float = 10.0) -> list[Figure]:
    with emulator_process(1.0) as url, Device.open(url) as dev:
        cpu0, wall0 = time.process_time(), time.perf_counter()
        with dev.telemetry(1000, duration_s=seconds) as stream:
            for _ in stream:
                pass
        cpu = time.process_time() - cpu0
        wall = time.perf_counter() - wall0
        got, lost, ovf = stream.received, stream.lost, stream.overflow
        fw_overflow = dev.status().counters.get("tx_overflow", 0)
    expected = int(seconds * 1000)
    return [
        (f"telemetry 1 kHz for {seconds:g} s device time (emulator 1x)",
         f"{got} received, {lost} lost by stream_seq, {ovf} host queue overflow "
         f"(firmware tx_overflow {fw_overflow})",
         f"{expected} sent at 1 kHz"),
        ("host CPU while receiving 1 kHz telemetry (the host process only)",
         f"{100 * cpu / wall:.1f} % of one core ({cpu:.2f} s CPU in {wall:.2f} s)",
         "one core = 100 %"),
    ]


def decode_figures(n: int = 20000) -> list[Figure]:
    mech = {"psi_cdeg": 1234, "behaviour": 1, "target": 1, "duty_permille": -500,
            "encoder": 123456, "current_ma": 80}
    wire = b"".join(protocol.encode_frame(
        "TELEMETRY", {"t_us": i * 1000, "stream_seq": i & 0xFFFF, "state": 2,
                      "mech": [mech, mech]}, 0, protocol.FLAG_EVENT) for i in range(n))
    link = Link("loop://")
    sub = link.subscribe(["TELEMETRY"], maxsize=n + 1)
    chunk = 4096
    t0 = time.perf_counter()
    for i in range(0, len(wire), chunk):
        link._feed(wire[i:i + chunk])
    dt = time.perf_counter() - t0
    check(len(sub) == n, f"the link queued {len(sub)} of {n} TELEMETRY frames "
                         f"({link.counters})")
    return [("host decode throughput (TELEMETRY, 2 mechanisms, through the link's reader path: "
             "decode + clock + gap count + queue)",
             f"{n / dt:,.0f} frames/s ({len(wire) / dt / 1e6:.2f} MB/s)",
             f"1 kHz telemetry needs 1,000 frames/s; {pymavlink_figure()}")]


def run() -> list[Figure]:
    return decode_figures() + ping_figures() + telemetry_figures()
