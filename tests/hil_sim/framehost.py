"""A minimal frame-level host over a serial URL, for the emulator tests.

It talks with the ``protocol`` package directly (helper A's codec); helper E's host
link is tested on its own. Timeouts are in DEVICE seconds, read from the emulator.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import serial

import protocol
from hil_sim import Emulator

FAULT_BITS = protocol.SCHEMA.enums["fault_bit"].values
RESULTS = protocol.SCHEMA.enums["result"].values
MODES = protocol.SCHEMA.enums["mode"].values
ERRORS = {name: e.code for name, e in protocol.SCHEMA.errors.items()}


def fault_bit(name: str) -> int:
    return 1 << FAULT_BITS[name]


class FrameHost:
    def __init__(self, emu: Emulator, url: str | None = None) -> None:
        self.emu = emu
        self.port = serial.serial_for_url(url or emu.serial_url, timeout=0.01)
        self.port.reset_input_buffer()
        self.decoder = protocol.StreamDecoder()
        self.frames: list[Any] = []  # everything received, in order
        self._seq = 0

    def close(self) -> None:
        self.port.close()

    def send(self, name: str, fields: dict[str, Any] | None = None) -> int:
        self._seq = (self._seq + 1) & 0xFF or 1
        self.port.write(protocol.encode_frame(name, fields or {}, seq=self._seq))
        return self._seq

    def pump(self) -> list[Any]:
        new = self.decoder.feed(self.port.read(max(1, self.port.in_waiting)))
        self.frames.extend(new)
        return new

    def wait(self, pred: Callable[[Any], bool], device_s: float, since: int = 0) -> Any | None:
        """First frame (received after index ``since``) matching ``pred`` within
        ``device_s`` of device time; None if none came.

        Bytes the device sent before the deadline can still be on their way when the
        deadline passes (the pty hands them over asynchronously, and at 20x real time a
        loaded machine's few ms of that are many ms of device time), so at the deadline a
        PING is sent and its PONG awaited: the link keeps order, so everything sent before
        it is in. A frame that carries the device clock (``t_ms``) and came after the
        deadline by that clock does not count."""
        end = self.emu.device_time() + device_s
        fw_end_ms = (end + self._firmware_offset_s()) * 1000.0 + 1.0  # whole ms
        wall_end = time.monotonic() + 30.0
        idx = since
        while True:
            self.pump()
            for f in self.frames[idx:]:
                if pred(f):
                    return f
            idx = len(self.frames)
            if self.emu.device_time() >= end or time.monotonic() > wall_end:
                self._barrier(end + 5.0, wall_end + 30.0)
                return next((f for f in self.frames[idx:] if pred(f)
                             and f.fields.get("t_ms", 0) <= fw_end_ms), None)

    def _firmware_offset_s(self) -> float:
        """The firmware's clock minus the emulator's device time (they differ after a reset)."""
        return float(self.emu.truth()["device_t_s"]) - self.emu.device_time()

    def _barrier(self, device_end: float, wall_end: float) -> None:
        """Send a PING and read until its PONG (a dropped link: until ``device_end``)."""
        seq = self.send("PING", {"token": 0xBA221E5})
        while self.emu.device_time() < device_end and time.monotonic() < wall_end:
            for f in self.pump():
                if f.name == "PONG" and f.seq == seq:
                    return

    def request(self, name: str, fields: dict[str, Any] | None = None,
                device_s: float = 1.0) -> Any | None:
        mark = len(self.frames)
        seq = self.send(name, fields)
        return self.wait(lambda f: f.seq == seq and f.flags & protocol.FLAG_RESPONSE,
                         device_s, since=mark)

    def ok(self, name: str, fields: dict[str, Any] | None = None, device_s: float = 1.0) -> Any:
        reply = self.request(name, fields, device_s)
        assert reply is not None, f"no answer to {name}"
        assert reply.name != "NACK", f"{name} refused: {reply.fields}"
        return reply

    def event(self, name: str, device_s: float, since: int = 0,
              pred: Callable[[Any], bool] = lambda f: True) -> Any | None:
        return self.wait(lambda f: f.name == name and pred(f), device_s, since=since)

    def status(self) -> dict[str, Any]:
        return self.ok("GET_STATUS").fields

    def set_config(self, param: str, value: float, mech: int = 0) -> None:
        pid = protocol.config_param(param).id
        self.ok("SET_CONFIG", {"param": pid, "mech": mech, "value": float(value)})

    def get_config(self, param: str, mech: int = 0) -> float:
        pid = protocol.config_param(param).id
        return float(self.ok("GET_CONFIG", {"param": pid, "mech": mech}).fields["value"])

    def hello(self) -> Any:
        return self.ok("HELLO", {"host_version": protocol.PROTO_VERSION,
                                 "host_schema_hash": protocol.SCHEMA_HASH})

    def ready(self, watchdog_ms: float = 60000, timeout_ms: float | None = None) -> None:
        """HELLO, faults cleared, calibrated, then the link watchdog set (this host sends no
        heartbeats, so a short watchdog fires whenever it waits)."""
        self.hello()
        self.set_config("watchdog_ms", 60000)
        if timeout_ms is not None:
            for m in (1, 2):
                self.set_config("transition_timeout", timeout_ms, m)
        self.ok("CLEAR_FAULT")
        mark = len(self.frames)
        self.ok("CALIBRATE")
        done = self.event("CALIBRATION_DONE", 10.0, since=mark)
        assert done is not None and done.fields["result"] == RESULTS["ok"], done
        self.set_config("watchdog_ms", watchdog_ms)

    def set_state(self, behaviour: list[int], device_s: float = 10.0) -> Any:
        mark = len(self.frames)
        self.ok("SET_STATE", {"behaviour": behaviour})
        done = self.event("TRANSITION_DONE", device_s, since=mark)
        assert done is not None, "the transition never ended"
        return done
