"""The typed robot API that everything above the link uses (BRIEF contract 7).

    from host.device import Device
    with Device.open("auto") as dev:          # HELLO handshake done, heartbeat running
        dev.set_state("10")                   # -> Transition
        for ev in dev.run_gait(["10", "11", "01"], cycles=3):
            ...

Every refusal from the firmware raises :class:`NackError` (a ``DeviceError``) with
the NACK code, its schema name, text and hint. Bad arguments raise ``UsageError``
before anything is sent. A failed transition is returned (``ok=False``), not raised.
Timeouts about device behaviour are in device seconds (see :mod:`host.clock`).
"""

from __future__ import annotations

import contextlib
import csv
import math
import random
import time
import tomllib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from importlib import resources
from typing import Any, TextIO

import protocol
from host import ports
from host.errors import DeviceError, UsageError
from host.link import DEFAULT_BAUD, Event, Link, Subscription
from host.states import check_state, state_from_index, state_index

_NONE_U8 = 0xFF
_NONE_U16 = 0xFFFF
_FIX_HINT = ("flash firmware built from this checkout with `make flash` "
             "(or install the host that matches the firmware: `pip install -e .`)")


def _load_schema() -> dict[str, Any]:
    text = resources.files("protocol").joinpath("schema.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


_SCHEMA = _load_schema()
ENUMS: dict[str, dict[int, str]] = {
    name: {v: k for k, v in table.items() if k != "doc" and isinstance(v, int)}
    for name, table in _SCHEMA["enums"].items()
}
MESSAGE_FIELDS: dict[str, list[str]] = {
    name: [f["name"] for f in m.get("fields", [])] for name, m in _SCHEMA["messages"].items()
}
MESSAGE_BY_ID: dict[int, str] = {m["id"]: name for name, m in _SCHEMA["messages"].items()}
CONFIG_NAMES: list[str] = sorted(_SCHEMA["config"], key=lambda n: _SCHEMA["config"][n]["id"])


def enum_name(enum: str, value: int) -> str:
    return ENUMS[enum].get(value, f"{enum}_{value}")


def bit_names(enum: str, word: int) -> set[str]:
    names = ENUMS[enum]
    return {names.get(b, f"bit{b}") for b in range(32) if word >> b & 1}


# ---------------------------------------------------------------------- errors


class NackError(DeviceError):
    """The firmware refused a request; nothing was done."""

    def __init__(self, request: str, code: int, field_index: int = _NONE_U8, detail: int = 0):
        try:
            name, text, hint = protocol.error_info(code)
        except Exception:
            name, text, hint = f"code_{code}", "unknown error code", None
        self.code = code
        self.name = name
        self.text = text
        self.request = request
        self.field = field_index
        self.detail = detail
        super().__init__(f"{request} refused: {text}{self._context()} (NACK {name}, code {code})",
                         hint)

    def _context(self) -> str:
        parts = []
        fields = MESSAGE_FIELDS.get(self.request, [])
        if self.field != _NONE_U8 and self.field < len(fields):
            parts.append(f"field {fields[self.field]}")
        if self.name == "fault_active" and self.detail:
            parts.append("faults: " + ", ".join(sorted(bit_names("fault_bit", self.detail))))
        elif self.name in ("unknown_param", "out_of_range") and self.request.endswith("CONFIG"):
            with contextlib.suppress(Exception):
                parts.append(f"param {protocol.config_param(self.detail).name}")
        return f" ({'; '.join(parts)})" if parts else ""


class VersionMismatchError(DeviceError):
    """Host and firmware were built from different protocol versions or schemas."""


# ---------------------------------------------------------------------- records


@dataclass
class Info:
    proto_version: int
    schema_hash: int
    fw_version: str
    git_sha: str
    board: str
    serial: str
    mechanisms: int
    behaviours: int
    mech_types: list[str]
    capabilities: set[str]
    device_time_s: float
    port: str = ""


@dataclass
class Status:
    mode: str
    state: str | None
    target: str | None
    faults: set[str]
    calibrated: bool
    device_time_s: float
    counters: dict[str, int] = field(default_factory=dict)


@dataclass
class Transition:
    from_state: str | None
    to_state: str
    result: str
    ok: bool
    duration_s: float | None
    device_time_s: float | None
    psi_deg: list[float]
    gait_step: int | None = None
    event_lost: bool = False  # the TRANSITION_DONE event was lost; filled from STATUS


@dataclass
class GaitDone:
    result: str
    ok: bool
    cycles_done: int | None
    transitions: int | None
    device_time_s: float | None
    event_lost: bool = False


@dataclass
class TelemetrySample:
    t_s: float  # device time, unwrapped
    host_s: float
    stream_seq: int
    state: str | None
    psi_deg: list[float]
    behaviour: list[int | None]
    target: list[int | None]
    duty: list[float]  # ratio, + winds the tendon
    encoder: list[int]
    current_ma: list[int]
    lost_before: int = 0


_FAULT_RESULT = {"transition_timeout": "timeout", "stall": "stall", "sensor": "sensor_fault",
                 "link_watchdog": "watchdog", "estop": "stopped", "runaway": "runaway"}

# what a fault means and what to do, for the faults whose cause is the wiring
FAULT_HINTS: dict[str, str] = {
    "runaway": "a motor drove its tendon the wrong way or out of its stroke: the encoder or the "
               "motor leads are reversed; `manduca selftest` says which and prints the "
               "`manduca config set mechN.encoder_sign=-1` or `mechN.motor_polarity=-1` fix",
    "stall": "a motor was driven without encoder progress for stall_ms: check the gearhead, the "
             "tendon and the encoder wiring, then `manduca clear`",
}


@dataclass
class JogResult:
    mech: int
    result: str          # result enum name: ok, runaway, stall, watchdog, timeout, ...
    moved_mm: float      # encoder travel, + = wound
    psi_start_deg: float
    psi_end_deg: float
    device_time_s: float | None


# ---------------------------------------------------------------------- config


class Config:
    """Typed access to GET_CONFIG / SET_CONFIG / SAVE_CONFIG, checked before sending."""

    def __init__(self, dev: Device) -> None:
        self._dev = dev

    @staticmethod
    def param(name: str | int) -> Any:
        try:
            p = protocol.config_param(name)
        except Exception:
            p = None
        if p is None:
            raise UsageError(f"no configuration parameter '{name}'",
                             "`manduca config get` lists them: " + ", ".join(CONFIG_NAMES))
        return p

    def _mechs(self, p: Any, mech: int | None) -> list[int]:
        m_count = self._dev.info.mechanisms
        if p.scope == "global":
            if mech not in (None, 0):
                raise UsageError(f"{p.name} is a global parameter, not per mechanism",
                                 f"write it without a mechanism, e.g. {p.name}={p.default:g}")
            return [0]
        if mech is None:
            return list(range(1, m_count + 1))
        if not isinstance(mech, int) or not 1 <= mech <= m_count:
            raise UsageError(f"mechanism {mech} does not exist on this robot",
                             f"use mechanism 1..{m_count}, e.g. mech1.{p.name}")
        return [mech]

    @staticmethod
    def check_value(p: Any, value: Any) -> float:
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise UsageError(f"{p.name} must be a number, not '{value}'",
                             f"e.g. {p.name}={p.default:g} ({p.unit})") from None
        if not math.isfinite(v) or not p.min <= v <= p.max:
            raise UsageError(f"{p.name} = {value} is out of range {p.min:g}..{p.max:g} {p.unit}",
                             f"{p.doc}; default {p.default:g}")
        if p.integer and v != int(v):
            raise UsageError(f"{p.name} must be a whole number ({p.unit}), not {value}",
                             f"{p.doc}")
        if p.unit == "sign" and v == 0:
            raise UsageError(f"{p.name} is a sign: -1 or +1, not 0",
                             f"e.g. {p.name}=-1 when the wiring is reversed ({p.doc})")
        return v

    def get(self, name: str, mech: int | None = None) -> float | dict[int, float]:
        p = self.param(name)
        mechs = self._mechs(p, mech)
        values = {m: self._get_one(p, m) for m in mechs}
        if p.scope == "global" or mech is not None:
            return values[mechs[0]]
        return values

    def _get_one(self, p: Any, mech: int) -> float:
        f = self._dev._call("GET_CONFIG", {"param": p.id, "mech": mech})
        return float(f.fields["value"])

    def set(self, name: str, value: Any, mech: int | None = None) -> float:
        p = self.param(name)
        v = self.check_value(p, value)
        mechs = self._mechs(p, mech)
        if p.name == "telemetry_rate":
            self._dev.link.reset_telemetry_tracking()  # before: samples may follow at once
        now = v
        for m in mechs:
            f = self._dev._call("SET_CONFIG", {"param": p.id, "mech": m, "value": v})
            now = float(f.fields["value"])
        self._dev._config_changed(p.name, now)
        return now

    def save(self) -> None:
        self._dev._call("SAVE_CONFIG")

    def all(self) -> dict[str, float | dict[int, float]]:
        return {name: self.get(name) for name in CONFIG_NAMES}


# ---------------------------------------------------------------------- telemetry


class TelemetryStream:
    """Iterator of :class:`TelemetrySample`; switches telemetry off when closed."""

    def __init__(self, dev: Device, rate_hz: float, duration_s: float | None) -> None:
        self._dev = dev
        self.rate_hz = rate_hz
        self.duration_s = duration_s
        self.received = 0
        self.lost = 0
        self._sub: Subscription | None = dev.link.subscribe(["TELEMETRY"], maxsize=1 << 16)
        self._t_start: float | None = None
        self._prev_seq: int | None = None
        try:
            dev.config.set("telemetry_rate", rate_hz)
        except BaseException:
            self.close()
            raise

    @property
    def overflow(self) -> int:
        return self._sub.overflow if self._sub is not None else 0

    def __iter__(self) -> TelemetryStream:
        return self

    def __next__(self) -> TelemetrySample:
        if self._sub is None:
            raise StopIteration
        silence = max(1.0, 20.0 / self.rate_hz)  # device seconds without a sample
        while True:
            ev = self._sub.get(timeout=self._dev.link.clock.host_seconds(silence) + 0.2)
            if ev is None:
                self.close()
                raise DeviceError(f"no telemetry sample for {silence:.1f} s (device time)",
                                  "check `manduca status`; the link may be down")
            s = self._dev._sample(ev)
            if self._t_start is None:
                self._t_start = s.t_s
            elif self.duration_s is not None and s.t_s - self._t_start >= self.duration_s:
                self.close()
                raise StopIteration
            # this stream's own gap count: exact over the samples it returned
            prev, self._prev_seq = self._prev_seq, s.stream_seq
            s.lost_before = 0 if prev is None else (s.stream_seq - prev - 1) & 0xFFFF
            self.lost += s.lost_before
            self.received += 1
            return s

    def close(self) -> None:
        sub, self._sub = self._sub, None
        if sub is None:
            return
        with contextlib.suppress(DeviceError):
            self._dev.config.set("telemetry_rate", 0)
        sub.close()

    def __enter__(self) -> TelemetryStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class TelemetryCsv:
    """Write telemetry samples as CSV: one row per sample, one column group per mechanism."""

    PER_MECH = ("psi_deg", "behaviour", "target", "duty", "encoder", "current_ma")

    def __init__(self, out: TextIO, mechanisms: int) -> None:
        self._w = csv.writer(out)
        self._w.writerow(["t_s", "stream_seq", "state", "lost_before"]
                         + [f"{k}_{m}" for m in range(1, mechanisms + 1) for k in self.PER_MECH])

    def write(self, s: TelemetrySample) -> None:
        row: list[Any] = [f"{s.t_s:.6f}", s.stream_seq, s.state or "", s.lost_before]
        for i in range(len(s.psi_deg)):
            row += [f"{s.psi_deg[i]:.2f}", _opt(s.behaviour[i]), _opt(s.target[i]),
                    f"{s.duty[i]:.3f}", s.encoder[i], s.current_ma[i]]
        self._w.writerow(row)


def _opt(v: int | None) -> Any:
    return "" if v is None else v


# ---------------------------------------------------------------------- device

COUNTS_PER_MM = 200  # the firmware's MOTORCOUNTS_PER_MM (firmware/core/motor.h; a build constant)
_WAIT_CHECKS = 50  # PINGs wait_device spends before it says the device clock is stuck


class Device:
    """One manduca device behind a :class:`host.link.Link`, handshake done."""

    def __init__(self, link: Link) -> None:
        self.link = link
        self.config = Config(self)
        self.info: Info = None  # type: ignore[assignment]  # set by the handshake
        self._transition_timeout_s = 3.0
        self._watchdog_s = float(protocol.config_param("watchdog_ms").default) / 1000.0
        self._closed = False

    # ------------------------------------------------------------ open / close

    @classmethod
    def open(cls, port: str = "auto", trace: bool = False, baud: int = DEFAULT_BAUD,
             timeout: float | None = None, *, retries: int | None = None,
             reconnect: bool = True, check_version: bool = True,
             trace_file: TextIO | None = None) -> Device:
        """Open ``port`` (``auto``, a path, ``socket://host:port`` or ``loop://``),
        run the HELLO handshake and start the heartbeat.

        ``timeout``: host seconds per request try (default adaptive)."""
        url = ports.resolve(port)
        link = Link(url, baud=baud, trace=trace, trace_file=trace_file, timeout=timeout,
                    retries=5 if retries is None else retries,
                    reconnect_urls=_reconnect_urls(url), usb_serial=_usb_serial(url),
                    reconnect=reconnect)
        link.open()
        dev = cls(link)
        try:
            dev._handshake(check_version)
            link.start_heartbeat(dev._watchdog_s)  # the firmware's default until read
            dev._sync_clock()
            dev._read_limits()
            link.set_watchdog(dev._watchdog_s)
            link.on_reconnect = dev._rehandshake
            link.log_device_warnings = True
        except BaseException:
            link.close()
            raise
        return dev

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.link.close()

    def __enter__(self) -> Device:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _handshake(self, check_version: bool = True) -> float:
        hello = {"host_version": protocol.PROTO_VERSION, "host_schema_hash": protocol.SCHEMA_HASH}
        t0 = time.monotonic()
        undecodable0 = self._undecodable()
        try:
            f = self.link.request("HELLO", hello, retries=3, budget=1.5)
        except DeviceError:
            if self._undecodable() > undecodable0:
                raise VersionMismatchError(
                    f"a device answered on {self.link.port_name}, but its frames do not decode "
                    f"with this host's schema (version {protocol.PROTO_VERSION}, hash "
                    f"0x{protocol.SCHEMA_HASH:08x}): it was built from another schema",
                    _FIX_HINT) from None
            raise DeviceError(
                f"no manduca device answered on {self.link.port_name} "
                f"(no INFO to HELLO in {time.monotonic() - t0:.1f} s)",
                "is the board plugged in and flashed (`make flash`), or the emulator running "
                "(`manduca sim`)? `manduca ports` lists the ports") from None
        if f.name == "NACK":
            if f.fields.get("code") == _err_code("bad_version"):
                raise VersionMismatchError(
                    f"the firmware on {self.link.port_name} refused this host's protocol "
                    f"version {protocol.PROTO_VERSION} (schema hash 0x{protocol.SCHEMA_HASH:08x})",
                    _FIX_HINT)
            raise NackError("HELLO", f.fields["code"], f.fields["field"], f.fields["detail"])
        info = self._info_from(f.fields)
        if check_version:
            self._check_version(info)
        self.info = info
        return info.device_time_s

    def _undecodable(self) -> int:
        c = self.link.counters
        return int(c.get("unknown_msg", 0)) + int(c.get("bad_length", 0))

    def _rehandshake(self) -> float:
        """After a reconnect: HELLO again, refuse a different firmware, re-arm limits."""
        old = self.info
        t = self._handshake(check_version=True)
        if old is not None and self.info.serial != old.serial:
            raise DeviceError(f"another device ({self.info.serial}) answered on "
                              f"{self.link.port_name}; expected {old.serial}",
                              "reopen the port to talk to the new device")
        self._read_limits()  # a reset device runs its stored configuration again
        self.link.set_watchdog(self._watchdog_s)
        return t

    def _check_version(self, info: Info) -> None:
        ours_v, ours_h = protocol.PROTO_VERSION, protocol.SCHEMA_HASH
        if info.proto_version == ours_v and info.schema_hash == ours_h:
            return
        raise VersionMismatchError(
            f"the firmware on {self.link.port_name} speaks protocol version "
            f"{info.proto_version} with schema hash 0x{info.schema_hash:08x}, but this host "
            f"speaks version {ours_v} with schema hash 0x{ours_h:08x}", _FIX_HINT)

    def _info_from(self, f: dict[str, Any]) -> Info:
        mech = list(f["mech_type"])
        return Info(
            proto_version=f["proto_version"], schema_hash=f["schema_hash"],
            fw_version=f"{f['fw_major']}.{f['fw_minor']}.{f['fw_patch']}",
            git_sha=f["git_sha"], board=f["board"], serial=f["serial"],
            mechanisms=len(mech), behaviours=f["behaviours"],
            mech_types=[enum_name("mech_type", m) for m in mech],
            capabilities=bit_names("capability", f["capabilities"]),
            device_time_s=f["device_us"] / 1e6, port=self.link.port_name)

    def _sync_clock(self, n: int = 4, spacing_s: float = 0.025, most: int = 10) -> None:
        """``n`` PINGs ``spacing_s`` apart, so the clock rate is known, and up to ``most``
        while it is not (the link keeps only answers whose round trip is near the
        shortest so far: on a busy host the first few may all be loose). With HELLO's
        answer that makes five samples, enough for the fit to drop one whose midpoint
        is off (HELLO's round trip is often the longest). Measured against the fake
        device on a pty: 3 PINGs 12 ms apart left the rate unknown after 6 of 20 opens
        at 1x and 10-50 % off after some at 20x; 4 PINGs 25 ms apart (80 ms more per
        open) none unknown in 40 opens at 1x, at most 3 % off in 80 at 20x."""
        for i in range(most):
            if i >= n and self.link.clock.rate_known:
                return
            if i:
                time.sleep(spacing_s)
            self.ping()

    def _read_limits(self) -> None:
        self._watchdog_s = float(self.config.get("watchdog_ms")) / 1000.0  # type: ignore[arg-type]
        tt = self.config.get("transition_timeout")
        self._transition_timeout_s = max(tt.values()) / 1000.0 if isinstance(tt, dict) else 3.0

    def _config_changed(self, name: str, value: float) -> None:
        if name == "watchdog_ms":
            self._watchdog_s = value / 1000.0
            self.link.set_watchdog(self._watchdog_s)
        elif name == "transition_timeout":
            self._transition_timeout_s = max(self._transition_timeout_s, value / 1000.0)

    # ------------------------------------------------------------ requests

    def _call(self, name: str, fields: dict[str, Any] | None = None) -> Any:
        f = self.link.request(name, fields or {})
        if f.name == "NACK":
            raise NackError(name, f.fields["code"], f.fields["field"], f.fields["detail"])
        return f

    def ping(self) -> float:
        """Round trip of one PING, wall seconds."""
        token = random.getrandbits(32)
        t0 = time.perf_counter()
        f = self._call("PING", {"token": token})
        dt = time.perf_counter() - t0
        if f.fields["token"] != token:
            raise DeviceError(f"PONG carried token {f.fields['token']:#x}, expected {token:#x}",
                              "another program may be using the port")
        return dt

    def status(self) -> Status:
        f = self._call("GET_STATUS")
        return self._status_from(f.fields)

    def _status_from(self, f: dict[str, Any]) -> Status:
        counters = {k: v for k, v in f.items() if k.startswith(("rx_", "tx_")) or k in
                    ("motion_commands", "i2c_recoveries")}
        return Status(mode=enum_name("mode", f["mode"]), state=self._state_name(f["state"]),
                      target=self._state_name(f["target"]),
                      faults=bit_names("fault_bit", f["faults"]),
                      calibrated=bool(f["calibrated"]),
                      device_time_s=self.link.clock.unwrap_ms(f["t_ms"]), counters=counters)

    def _state_name(self, index: int) -> str | None:
        if index == _NONE_U8:
            return None
        try:
            return state_from_index(index, self.info.mechanisms, self.info.behaviours)
        except UsageError:
            return f"#{index}"

    def check_state(self, state: str) -> str:
        return check_state(state, self.info.mechanisms, self.info.behaviours)

    def stop(self) -> None:
        self._call("STOP")

    def estop(self) -> None:
        self._call("ESTOP")

    def clear_fault(self) -> None:
        self._call("CLEAR_FAULT")

    def device_time(self) -> float:
        return self.link.clock.now()

    def wait_device(self, seconds: float) -> None:
        """Sleep ``seconds`` of device time: by the clock model, then checked against the
        device clock itself (a PING) so that it never returns early."""
        clock = self.link.clock
        target = self._device_now() + seconds
        left = target - clock.now()  # the model's view first: no PING while it sleeps
        for _ in range(_WAIT_CHECKS):
            if left > 0:
                clock.wait_device(left)
            now = self._device_now()
            if now >= target:
                return
            left = target - now  # the model ran ahead of the device (a stalled emulator)
        raise DeviceError(f"the device clock did not reach +{seconds:g} s "
                          f"({_WAIT_CHECKS} checks; it is {left:.3g} s short)",
                          "the device or its emulator is stalled: check the port and the load")

    def _device_now(self) -> float:
        """The device clock as a PONG reports it (exact, at most one round trip old)."""
        return self._call("PING", {"token": 0}).fields["device_us"] / 1e6

    # ------------------------------------------------------------ calibrate

    def calibrate(self, timeout_s: float = 30.0) -> list[float]:
        """Calibrate; returns each mechanism's rest angle in degrees."""
        with self.link.subscribe(["CALIBRATION_DONE"]) as sub:
            self._call("CALIBRATE")
            ev = self._await(sub, lambda e: True, timeout_s, busy_mode="calibrating")
        if ev is None:
            st = self.status()
            if st.calibrated:
                return []  # the CALIBRATION_DONE event was lost; STATUS says it worked
            raise DeviceError("calibration did not complete (CALIBRATION_DONE lost or late)",
                              protocol.error_info(_err_code("calibration_failed"))[2])
        result = enum_name("result", ev.fields["result"])
        if result == "travel_limit":
            raise DeviceError("calibration failed: homing did not find a tendon's slack end "
                              "(the contact angle did not settle or did not respond)",
                              "see the LOG line; `manduca selftest` checks the wiring")
        if result in FAULT_HINTS:
            raise DeviceError(f"calibration stopped by the {result} fault", FAULT_HINTS[result])
        if result != "ok":
            _, text, hint = protocol.error_info(_err_code("calibration_failed"))
            raise DeviceError(f"calibration failed: {result}", hint)
        return [c / 100.0 for c in ev.fields["rest_cdeg"]]

    def _await(self, sub: Subscription, match: Any, timeout_s: float,
               busy_mode: str) -> Event | None:
        """Wait for a matching event; poll STATUS when the line is quiet, so a lost event
        ends the wait as soon as the device is no longer ``busy_mode``. None then."""
        clock = self.link.clock
        # the deadline on the device's own clock, as the check below reads it: the model
        # (clock.now()) can lag an emulator whose pace changes (measured in the demo: 5 s
        # of device time behind, its rate 15 against the device's 20-32, which ended a
        # transition's wait at once in 3 of about 23 runs; none of 20 since)
        deadline = self._device_now() + timeout_s
        while True:
            chunk = max(clock.host_seconds(0.25), 0.02)
            ev = sub.get(timeout=chunk)
            if ev is not None:
                if match(ev):
                    return ev
                continue
            st = self.status()
            if st.mode != busy_mode:
                # frames arrive in order: an event sent before this STATUS is queued by now
                while (ev := sub.get(timeout=0)) is not None:
                    if match(ev):
                        return ev
                return None  # it was lost on the link
            # the device's own clock decides: an emulator that stalls (its process starved)
            # stops device time, while the clock model would extrapolate past the deadline
            if st.device_time_s > deadline:
                raise DeviceError(f"the device is still {busy_mode} after {timeout_s:.1f} s "
                                  "(device time)", "send `manduca stop` and check `manduca status`")

    # ------------------------------------------------------------ jog (bring-up)

    def jog(self, mech: int, mm: float, timeout_s: float = 5.0) -> JogResult:
        """Drive mechanism ``mech``'s tendon by ``mm`` (+ winds) and wait for JOG_DONE."""
        p = protocol.SCHEMA.messages["JOG"].fields[1]
        um = round(mm * 1000)
        if not 1 <= mech <= self.info.mechanisms:
            raise UsageError(f"mech {mech}: this robot has mechanisms 1..{self.info.mechanisms}",
                             "e.g. mech 1 (rear)")
        if um == 0 or not p.lo <= um <= p.hi:
            raise UsageError(f"jog of {mm} mm: give a non-zero distance within "
                             f"{p.lo / 1000:g}..{p.hi / 1000:g} mm", "e.g. 3 or -3")
        with self.link.subscribe(["JOG_DONE"]) as sub:
            self._call("JOG", {"mech": mech, "delta_um": um})
            ev = self._await(sub, lambda e: e.fields["mech"] == mech, timeout_s, "jog")
        if ev is None:
            raise DeviceError(f"the jog of mechanism {mech} ended but its JOG_DONE was lost",
                              "retry; check the link with `manduca ping`")
        f = ev.fields
        return JogResult(mech, enum_name("result", f["result"]), f["moved"] / COUNTS_PER_MM,
                         f["psi_start_cdeg"] / 100.0, f["psi_end_cdeg"] / 100.0, ev.device_s)

    # ------------------------------------------------------------ motion

    def set_state(self, state: str, timeout_s: float | None = None) -> Transition:
        """Drive every mechanism to ``state`` and wait for TRANSITION_DONE."""
        state = self.check_state(state)
        target = state_index(state, self.info.behaviours)
        timeout_s = timeout_s if timeout_s is not None else self._transition_timeout_s + 2.0
        with self.link.subscribe(["TRANSITION_DONE"]) as sub:
            self._call("SET_STATE", {"behaviour": [int(c) for c in state]})
            ev = self._await(sub, lambda e: e.fields["to_state"] == target
                             and e.fields["gait_step"] == _NONE_U16, timeout_s, "transition")
        if ev is None:
            return self._transition_from_status(state)
        return self._transition(ev)

    def _transition(self, ev: Event) -> Transition:
        f = ev.fields
        result = enum_name("result", f["result"])
        step = f["gait_step"]
        return Transition(
            from_state=self._state_name(f["from_state"]),
            to_state=self._state_name(f["to_state"]) or "?", result=result, ok=result == "ok",
            duration_s=f["duration_ms"] / 1000.0, device_time_s=ev.device_s,
            psi_deg=[c / 100.0 for c in f["psi_cdeg"]],
            gait_step=None if step == _NONE_U16 else step)

    def _transition_from_status(self, state: str) -> Transition:
        st = self.status()
        result = _result_from_faults(st.faults) or ("ok" if st.state == state else "unknown")
        return Transition(None, state, result, result == "ok", None, st.device_time_s, [],
                          event_lost=True)

    def run_gait(self, states: list[str], cycles: int, dwell_s: float = 0.0
                 ) -> Iterator[Transition | GaitDone]:
        """Run a gait on board; yields each Transition, then the GaitDone.

        Leaving the iterator early (break, exception) sends STOP."""
        states = [self.check_state(s) for s in states]
        if not 1 <= len(states) <= protocol_max_gait_states():
            raise UsageError(f"a gait has 1..{protocol_max_gait_states()} states, "
                             f"not {len(states)}", "e.g. --states 10,11,01")
        if not isinstance(cycles, int) or not 0 <= cycles <= 0xFFFF:
            raise UsageError(f"cycles must be 0..65535 (0 = until stop), not {cycles}", None)
        if not 0 <= dwell_s <= 10.0:
            raise UsageError(f"dwell must be 0..10 s, not {dwell_s}", None)
        fields = {"states": [state_index(s, self.info.behaviours) for s in states],
                  "cycles": cycles, "dwell_ms": round(dwell_s * 1000)}
        return self._gait_events(fields, dwell_s)

    def _gait_events(self, fields: dict[str, Any], dwell_s: float
                     ) -> Iterator[Transition | GaitDone]:
        sub = self.link.subscribe(["TRANSITION_DONE", "GAIT_DONE"])
        finished = False
        try:
            self._call("RUN_GAIT", fields)
            step_timeout = self._transition_timeout_s + dwell_s + 2.0
            while True:
                ev = self._await(sub, lambda e: e.name == "GAIT_DONE"
                                 or e.fields["gait_step"] != _NONE_U16, step_timeout, "gait")
                if ev is None:
                    finished = True
                    yield self._gait_done_from_status()
                    return
                if ev.name == "GAIT_DONE":
                    finished = True
                    yield self._gait_done(ev)
                    return
                yield self._transition(ev)
        finally:
            sub.close()
            if not finished and not self._closed:
                with contextlib.suppress(DeviceError):
                    self.stop()

    def _gait_done(self, ev: Event) -> GaitDone:
        f = ev.fields
        result = enum_name("result", f["result"])
        return GaitDone(result, result in ("ok", "stopped"), f["cycles_done"], f["transitions"],
                        ev.device_s)

    def _gait_done_from_status(self) -> GaitDone:
        st = self.status()
        result = _result_from_faults(st.faults) or "unknown"
        return GaitDone(result, False, None, None, st.device_time_s, event_lost=True)

    # ------------------------------------------------------------ telemetry

    def telemetry(self, rate_hz: float, duration_s: float | None = None) -> TelemetryStream:
        """Switch telemetry on at ``rate_hz`` and iterate over the samples (device time
        ``duration_s``, or until closed)."""
        p = Config.param("telemetry_rate")
        if not 0 < float(rate_hz) <= p.max:
            raise UsageError(f"telemetry rate {rate_hz} Hz is out of range 1..{p.max:g} Hz",
                             "e.g. --rate 200")
        return TelemetryStream(self, float(rate_hz), duration_s)

    def _sample(self, ev: Event) -> TelemetrySample:
        f = ev.fields
        mech = f["mech"]
        return TelemetrySample(
            t_s=ev.device_s if ev.device_s is not None else 0.0, host_s=ev.host_s,
            stream_seq=f["stream_seq"], state=self._state_name(f["state"]),
            psi_deg=[m["psi_cdeg"] / 100.0 for m in mech],
            behaviour=[None if m["behaviour"] == _NONE_U8 else m["behaviour"] for m in mech],
            target=[None if m["target"] == _NONE_U8 else m["target"] for m in mech],
            duty=[m["duty_permille"] / 1000.0 for m in mech],
            encoder=[m["encoder"] for m in mech], current_ma=[m["current_ma"] for m in mech],
            lost_before=ev.lost_before)


def connect(port: str = "auto", **kwargs: Any) -> Device:
    """Open a device and run the handshake (same as :meth:`Device.open`)."""
    return Device.open(port, **kwargs)


def protocol_max_gait_states() -> int:
    return int(_SCHEMA["protocol"]["max_gait_states"])


def _err_code(name: str) -> int:
    return int(_SCHEMA["errors"][name]["code"])


def _result_from_faults(faults: Iterable[str]) -> str | None:
    for bit, result in _FAULT_RESULT.items():
        if bit in faults:
            return result
    return None


def _reconnect_urls(url: str) -> list[str]:
    if url.startswith(("socket://", "loop://")):
        return []
    link = ports.emulator_symlink_of(url)
    return [link] if link else []


def _usb_serial(url: str) -> str | None:
    if "://" in url:
        return None
    with contextlib.suppress(Exception):
        return ports.usb_serial_of(url)
    return None
