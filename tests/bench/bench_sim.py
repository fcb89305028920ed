"""Emulator speed: real-time factor (device seconds per wall second).

- free-running, no host: the C library stepped directly (firmware + plant + sensor
  models at 1 kHz), at rest and while a gait runs;
- the runner at speed 0 (thread, pty and observer polled), no host;
- host in the loop over the pty: PING round trips, and a hop gait driven with
  heartbeats, both at speed 0.
"""

from __future__ import annotations

import time

import serial

import protocol
from hil_sim import Emulator, SimCore, presets
from hil_sim.lockstep import LockstepHost
from tests.bench.checks import goal

GOAL = "goal >= 100x; ArduPilot SITL 8-100x, QEMU -icount ~31x"


def _goal(factor: float) -> str:
    return goal(factor >= 100, GOAL)


def lib_factor(moving: bool, device_s: float = 20.0, sets: dict[str, float] | None = None
               ) -> float:
    """Real-time factor of the library stepped directly, at rest or running the hop."""
    with SimCore(presets.resolve("midline-s", "table", sets=sets), 1, owner="bench") as core:
        host = LockstepHost(core)
        host.run(0.5)
        host.hello()
        pid = protocol.config_param("watchdog_ms").id
        host.expect("SET_CONFIG", {"param": pid, "mech": 0, "value": 60000.0})
        host.calibrate()
        if moving:
            host.expect("RUN_GAIT", {"states": [0, 3], "cycles": 0, "dwell_ms": 0})
        ticks = int(device_s * 1000)
        t0 = time.perf_counter()
        for _ in range(ticks // 1000):
            core.step(1000)
            core.read()
        wall = time.perf_counter() - t0
        return device_s / wall


def _runner_factor(wall_s: float = 2.0) -> float:
    with Emulator(speed=0) as emu:
        d0, w0 = emu.device_time(), time.perf_counter()
        time.sleep(wall_s)
        return (emu.device_time() - d0) / (time.perf_counter() - w0)


class _Pty:
    def __init__(self, emu: Emulator) -> None:
        self.port = serial.serial_for_url(emu.serial_url, timeout=0.05)
        self.dec = protocol.StreamDecoder()
        self.seq = 0
        self.pending: list = []  # received, not yet looked at

    def send(self, name: str, fields: dict | None = None) -> int:
        self.seq = (self.seq + 1) & 0xFF or 1
        self.port.write(protocol.encode_frame(name, fields or {}, seq=self.seq))
        return self.seq

    def poll(self) -> list:
        self.pending.extend(self.dec.feed(self.port.read(max(1, self.port.in_waiting))))
        out, self.pending = self.pending, []
        return out

    def wait(self, pred, wall_s: float = 10.0):
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            frames = self.poll()
            for i, f in enumerate(frames):
                if pred(f):
                    self.pending = frames[i + 1:] + self.pending
                    return f
        raise TimeoutError("no answer from the emulator")

    def request(self, name: str, fields: dict | None = None):
        seq = self.send(name, fields)
        return self.wait(lambda f: f.seq == seq and f.flags & protocol.FLAG_RESPONSE)


def _ping_figures(n: int = 300) -> tuple[float, float]:
    with Emulator(speed=0) as emu:
        pty = _Pty(emu)
        pty.request("HELLO", {"host_version": protocol.PROTO_VERSION,
                              "host_schema_hash": protocol.SCHEMA_HASH})
        d0, w0 = emu.device_time(), time.perf_counter()
        for i in range(n):
            pty.request("PING", {"token": i})
        wall = time.perf_counter() - w0
        device = emu.device_time() - d0
        pty.port.close()
        return wall / n * 1e3, device / n * 1e3, device / wall


def _gait_factor(cycles: int = 20) -> tuple[float, float]:
    with Emulator(speed=0) as emu:
        pty = _Pty(emu)
        pty.request("HELLO", {"host_version": protocol.PROTO_VERSION,
                              "host_schema_hash": protocol.SCHEMA_HASH})
        pid = protocol.config_param("watchdog_ms").id
        pty.request("SET_CONFIG", {"param": pid, "mech": 0, "value": 60000.0})
        emu.wait_device(0.5)
        pty.request("CALIBRATE")
        pty.wait(lambda f: f.name == "CALIBRATION_DONE")
        d0, w0 = emu.device_time(), time.perf_counter()
        pty.request("RUN_GAIT", {"states": [0, 3], "cycles": cycles, "dwell_ms": 0})
        last = time.monotonic()
        done = None
        while done is None:
            if time.monotonic() - last > 0.002:  # a host heartbeat every 2 ms of wall time
                pty.send("HEARTBEAT")
                last = time.monotonic()
            for f in pty.poll():
                if f.name == "GAIT_DONE":
                    done = f
        wall = time.perf_counter() - w0
        pty.port.close()
        return (emu.device_time() - d0) / wall, done.fields["cycles_done"]


def _anchor_rows() -> list[tuple[str, str, str]]:
    """The plant before the issue #27/#32 mechanics, and spread 0, in the same run."""
    from tests.bench.plant_anchor import ANCHOR_COMMIT, compare

    f = compare()
    rows = []
    for m, what in (("rest", "robot at rest"), ("hop", "hop gait (8 cycles, no dwell)")):
        was = (f"plant of {ANCHOR_COMMIT}: {f['anchor'][m]:.0f}x" if "anchor" in f
               else f"plant of {ANCHOR_COMMIT}: not buildable here (git archive failed)")
        rows.append((f"real-time factor, lockstep harness, {what}, default spread",
                     f"{f['now'][m]:.0f}x", f"{was}; --spread 0: {f['now_spread0'][m]:.0f}x; "
                     + _goal(f["now"][m])))
    return rows


def run() -> list[tuple[str, str, str]]:
    anchor = _anchor_rows()
    idle = lib_factor(moving=False)
    moving = lib_factor(moving=True)
    runner = _runner_factor()
    ping_ms, ping_dev_ms, ping_factor = _ping_figures()
    gait_factor, cycles = _gait_factor()
    return [
        ("real-time factor, library free-running, robot at rest", f"{idle:.0f}x", _goal(idle)),
        ("real-time factor, library free-running, hop gait running", f"{moving:.0f}x",
         _goal(moving)),
        ("real-time factor, runner at --speed 0 (pty + observer polled), no host",
         f"{runner:.0f}x", _goal(runner)),
        ("host in the loop: PING round trip over the pty, speed 0",
         f"{ping_ms:.2f} ms wall = {ping_dev_ms:.0f} ms device",
         "USB CDC on the board: ~1 ms; 921600 baud wire time of PING+PONG: 0.4 ms"),
        ("host in the loop: real-time factor during a PING flood", f"{ping_factor:.0f}x",
         "free-running factor above"),
        (f"host in the loop: real-time factor, {cycles}-cycle hop gait over the pty",
         f"{gait_factor:.0f}x", _goal(gait_factor)),
        *anchor,
    ]


if __name__ == "__main__":
    for row in run():
        print(" | ".join(row))
