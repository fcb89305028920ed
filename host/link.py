"""The host end of the serial link: frames in and out, requests, events, heartbeat.

One code path for every port: :func:`serial.serial_for_url` opens a device path
(``/dev/ttyACM0``), the emulator's pty, ``socket://127.0.0.1:PORT`` or ``loop://``.

- A **reader thread** feeds every byte to ``protocol.StreamDecoder``; answers go to
  the request waiting for their seq, events to subscribers.
- **Requests** get a seq; the host waits for the answer with the same seq and on a
  timeout sends the *same bytes* again (same seq), so the firmware's deduplication
  makes execution at-most-once. After the last try a ``DeviceError`` says so.
  One request is in flight at a time (the firmware's dedup cache is per seq).
- **Events** (TRANSITION_DONE, GAIT_DONE, FAULT, LOG, CALIBRATION_DONE, TELEMETRY)
  go to :class:`Subscription` queues; a full queue drops its oldest entry and counts it.
- A **heartbeat thread** sends HEARTBEAT when nothing else was sent for a fifth of the
  firmware's watchdog, in device time (through :class:`host.clock.DeviceClock`),
  and a PING now and then to keep the clock model fresh.
- **Reconnect**: when the port vanishes the reader looks for it again (same path or
  symlink, or the same USB serial number), calls ``on_reconnect`` (the device API
  redoes the handshake) and records the gap in :attr:`Link.gaps`.
- **Trace**: every frame in hex and decoded, with host and device timestamps, to stderr.
"""

from __future__ import annotations

import contextlib
import logging
import os
import random
import socket
import sys
import threading
import time
import tomllib
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from importlib import resources
from typing import Any, TextIO

import serial

import protocol
from host.clock import DeviceClock
from host.errors import DeviceError, ManducaError, UsageError

log = logging.getLogger("manduca.link")
log.addHandler(logging.NullHandler())  # quiet as a library; the CLI adds a `note:` handler

DEFAULT_BAUD = 921600
DEFAULT_RETRIES = 5
DEFAULT_BUDGET_S = 3.0  # host seconds a request keeps retrying (a lossy link needs many tries)
EVENT_NAMES = ("TRANSITION_DONE", "GAIT_DONE", "FAULT", "LOG", "CALIBRATION_DONE", "TELEMETRY",
               "JOG_DONE")
_FIRST_RTO_S = 0.2  # per-try timeout before any round trip was measured
_MIN_RTO_S = 0.002
_MAX_RTO_S = 1.0
_BACKOFF = 1.5
_READ_TIMEOUT_S = 0.02
_REOPEN_EVERY_S = 0.05
_SYNC_EVERY_S = 0.5  # host seconds between clock-refresh PINGs from the heartbeat thread
_NO_DEVICE_HINT = ("is a manduca board or emulator behind this port? "
                   "check `manduca ports`, the cable, and that the firmware runs (`make flash`)")


def _load_replies() -> dict[str, str]:
    """Request name -> reply name ("none" for no reply), from the schema file."""
    text = resources.files("protocol").joinpath("schema.toml").read_text(encoding="utf-8")
    msgs = tomllib.loads(text)["messages"]
    return {name: m.get("reply", "none") for name, m in msgs.items() if m.get("dir") == "h2d"}


REPLIES = _load_replies()


@dataclass
class Event:
    """One event frame as subscribers see it."""

    name: str
    fields: dict[str, Any]
    seq: int
    host_s: float  # time.monotonic() when it was decoded
    device_s: float | None = None  # device time it carries, unwrapped (None if it has none)
    lost_before: int = 0  # TELEMETRY: samples missing between the previous one and this


@dataclass
class Gap:
    """One disconnect: when it happened, how long the link was down."""

    lost_host_s: float
    back_host_s: float
    device_s_lost: float | None = None  # device time the host lost the link
    device_s_back: float | None = None  # device time in the INFO after the reconnect
    port: str = ""

    @property
    def host_s(self) -> float:
        return self.back_host_s - self.lost_host_s

    @property
    def device_s(self) -> float | None:
        if self.device_s_lost is None or self.device_s_back is None:
            return None
        return self.device_s_back - self.device_s_lost


class Subscription:
    """A bounded event queue. Overflow drops the oldest event and counts it."""

    def __init__(self, link: Link, names: Iterable[str] | None, maxsize: int) -> None:
        self._link = link
        self.names = frozenset(names) if names is not None else None
        self.maxsize = maxsize
        self._q: deque[Event] = deque()
        self._cv = threading.Condition()
        self.overflow = 0
        self.received = 0

    def wants(self, name: str) -> bool:
        return self.names is None or name in self.names

    def put(self, ev: Event) -> None:
        with self._cv:
            if len(self._q) >= self.maxsize:
                self._q.popleft()
                self.overflow += 1
                self._link._count("event_overflow")
            self._q.append(ev)
            self.received += 1
            self._cv.notify_all()

    def get(self, timeout: float | None = None) -> Event | None:
        """Next event, or None after ``timeout`` host seconds."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cv:
            while not self._q:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return None
                self._cv.wait(left)
            return self._q.popleft()

    def drain(self) -> list[Event]:
        with self._cv:
            out = list(self._q)
            self._q.clear()
            return out

    def __len__(self) -> int:
        return len(self._q)

    def close(self) -> None:
        self._link._unsubscribe(self)

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class _Pending:
    seq: int
    expect: frozenset[str]
    done: threading.Event = field(default_factory=threading.Event)
    frame: Any = None
    collision: Any = None


class _Disconnected(Exception):
    pass


def open_serial(url: str, baud: int) -> serial.SerialBase:
    """Open ``url`` with pyserial; a port that cannot be opened is a UsageError."""
    try:
        ser = serial.serial_for_url(url, baudrate=baud, timeout=_READ_TIMEOUT_S,
                                    write_timeout=2.0, do_not_open=True)
        if hasattr(ser, "exclusive") and not url.startswith(("socket://", "loop://")):
            with contextlib.suppress(ValueError, AttributeError):
                ser.exclusive = True
        ser.open()
    except (serial.SerialException, OSError, ValueError) as e:
        reason = str(e).split(":", 1)[-1].strip() if ":" in str(e) else str(e)
        raise UsageError(f"cannot open port {url}: {reason or e}",
                         "`manduca ports` lists the serial ports; or start an emulator "
                         "with `manduca sim` and use `--port auto`") from None
    sock = getattr(ser, "_socket", None)  # socket://: pyserial leaves Nagle on; small
    if sock is not None:                   # frames would wait for ACKs (tens of ms)
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    with contextlib.suppress(Exception):
        ser.reset_input_buffer()
    return ser


class Link:
    """A framed, retried, traced serial link to one device."""

    def __init__(self, url: str, *, baud: int = DEFAULT_BAUD, trace: bool = False,
                 trace_file: TextIO | None = None, timeout: float | None = None,
                 retries: int = DEFAULT_RETRIES, budget: float = DEFAULT_BUDGET_S,
                 reconnect_urls: Iterable[str] = (),
                 usb_serial: str | None = None, reconnect: bool = True) -> None:
        self.url = url
        self.baud = baud
        self.trace = trace
        self.trace_file = trace_file
        self.fixed_timeout = timeout
        self.retries = retries
        self.budget_s = budget
        self.reconnect_urls = [u for u in reconnect_urls if u and u != url]
        self.usb_serial = usb_serial
        self.reconnect_enabled = reconnect
        self.clock = DeviceClock()
        self.on_reconnect: Callable[[], float | None] | None = None
        self.gaps: list[Gap] = []
        self.log_device_warnings = False  # the device API turns it on after its handshake
        self._fatal: ManducaError | None = None  # a reconnect found another device/firmware
        self.port_name = url
        self._ser: serial.SerialBase | None = None
        self._decoder = protocol.StreamDecoder()
        self._dec_seen: dict[str, int] = {}
        self._counters: dict[str, int] = dict.fromkeys(
            ("frames_in", "frames_out", "bytes_in", "bytes_out", "requests", "retries",
             "failed_requests", "nacks", "stale_responses", "seq_collisions", "events",
             "event_overflow", "telemetry_samples", "telemetry_lost", "heartbeats",
             "clock_pings", "clock_ping_failures", "disconnects", "reconnects",
             "unexpected_frames", "reader_errors"), 0)
        self._cnt_lock = threading.Lock()
        self._dec_before: dict[str, int] = {}  # decoder counters of earlier connections
        self._req_lock = threading.Lock()  # one request in flight
        self._wlock = threading.Lock()
        self._plock = threading.Lock()  # pending + subscribers
        self._pending: dict[int, _Pending] = {}
        self._subs: list[Subscription] = []
        self._seq = random.randrange(256)
        self._srtt: float | None = None
        self._recent_rtts: deque[float] = deque(maxlen=32)
        self._rttvar = 0.0
        self._last_tx = 0.0
        self._max_tx_gap = 0.0  # longest silence from the host, wall s (watchdog margin)
        self._last_rx = 0.0
        self._t0 = time.monotonic()
        self._closing = threading.Event()
        self._port_open = threading.Event()  # the serial port is open
        self._ready = threading.Event()  # open and (after a reconnect) handshaken
        self._lost_at: tuple[float, float | None] | None = None
        self._watchdog_s: float | None = None
        self._hb_paused = False  # selftest: let the firmware's link watchdog expire
        self._hb_thread: threading.Thread | None = None
        self._reader: threading.Thread | None = None
        self._last_tlm_seq: int | None = None
        self._in_handshake = threading.local()

    # ------------------------------------------------------------------ lifetime

    def open(self) -> Link:
        self._ser = open_serial(self.url, self.baud)
        self._port_open.set()
        self._ready.set()
        self._reader = threading.Thread(target=self._reader_loop, name="manduca-reader",
                                        daemon=True)
        self._reader.start()
        return self

    def close(self) -> None:
        self._closing.set()
        self._port_open.set()  # wake anyone waiting for a reconnect
        self._ready.set()
        for t in (self._hb_thread, self._reader):
            if t is not None and t is not threading.current_thread():
                t.join(timeout=1.0)
        ser, self._ser = self._ser, None
        if ser is not None:
            with contextlib.suppress(Exception):
                ser.close()

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def connected(self) -> bool:
        return self._ser is not None

    @property
    def counters(self) -> dict[str, Any]:
        with self._cnt_lock:
            out: dict[str, Any] = dict(self._counters)
        for k, v in self._decoder.counters.items():
            out[k] = v + self._dec_before.get(k, 0)
        out["rtt_ms"] = round(self._srtt * 1e3, 3) if self._srtt is not None else None
        out["clock_rate"] = self.clock.rate
        out["max_tx_gap_ms"] = round(self._max_tx_gap * 1e3, 3)
        out["gaps"] = len(self.gaps)
        return out

    def _count(self, key: str, n: int = 1) -> None:
        with self._cnt_lock:
            self._counters[key] = self._counters.get(key, 0) + n

    # ------------------------------------------------------------------ sending

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFF
        return self._seq

    def _write(self, wire: bytes) -> None:
        with self._wlock:
            ser = self._ser
            if ser is None:
                raise _Disconnected()
            try:
                ser.write(wire)
                failed = False
            except (serial.SerialException, OSError, TypeError, AttributeError, ValueError):
                failed = True
            if not failed:
                self._sent(len(wire))
        if failed:  # outside _wlock: _lost takes it (a Lock, not re-entrant)
            self._lost(ser)
            raise _Disconnected() from None

    def _sent(self, nbytes: int) -> None:
        """Transmit bookkeeping of one written frame (under _wlock)."""
        now = time.monotonic()
        if self._last_tx:
            self._max_tx_gap = max(self._max_tx_gap, now - self._last_tx)
        self._last_tx = now
        self._count("frames_out")
        self._count("bytes_out", nbytes)

    def send(self, name: str, fields: dict[str, Any] | None = None, seq: int | None = None) -> None:
        """Send a message that has no answer (HEARTBEAT). Lost silently if disconnected."""
        seq = self._seq if seq is None else seq
        wire = protocol.encode_frame(name, fields or {}, seq, 0)
        if self.trace:
            self._trace("->", name, seq, 0, fields or {}, wire)
        with contextlib.suppress(_Disconnected):
            self._write(wire)

    def request(self, name: str, fields: dict[str, Any] | None = None, *,
                timeout: float | None = None, retries: int | None = None,
                budget: float | None = None) -> Any:
        """Send a request and return its answer frame (the reply, or a NACK frame).

        ``timeout``: host seconds per try (default: adaptive from the measured round
        trip). Tries go on, with the same bytes, until at least ``retries`` + 1 tries
        were made and ``budget`` host seconds have passed; then a DeviceError."""
        reply = REPLIES.get(name)
        if reply is None or reply == "none":
            raise ValueError(f"{name} is not a request with an answer")
        if not getattr(self._in_handshake, "active", False):
            self._wait_for(self._ready, name)  # a new request waits for the handshake
        with self._req_lock:
            return self._request_locked(name, fields or {}, reply, timeout, retries, budget)

    def _request_locked(self, name: str, fields: dict[str, Any], reply: str,
                        timeout: float | None, retries: int | None,
                        budget: float | None = None, background: bool = False) -> Any:
        retries = self.retries if retries is None else retries
        seq = self._next_seq()
        wire = protocol.encode_frame(name, fields, seq, 0)
        slot = _Pending(seq, frozenset({reply, "NACK"}))
        with self._plock:
            self._pending[seq] = slot
        self._count("requests")
        t_start = time.monotonic()
        budget = self.budget_s if budget is None else budget
        attempt = tries_since = 0
        try:
            while True:
                if attempt:
                    self._count("retries")
                if self._wait_for(self._port_open, name):  # in flight: retry once it is back,
                    t_start, tries_since = time.monotonic(), 0  # with a fresh budget
                frame = self._try_once(name, fields, seq, wire, slot,
                                       self._rto(timeout, attempt), first=attempt == 0)
                if frame is not None:
                    return frame
                if slot.collision is not None:  # the device replayed another request's reply
                    return self._request_after_collision(name, fields, reply, timeout, retries,
                                                         budget)
                attempt += 1
                tries_since += 1
                if tries_since > retries and time.monotonic() - t_start >= budget:
                    break
        finally:
            with self._plock:
                self._pending.pop(seq, None)
        self._count("clock_ping_failures" if background else "failed_requests")
        raise DeviceError(
            f"no answer to {name} from {self.port_name} after {attempt} tries "
            f"({time.monotonic() - t_start:.1f} s)", _NO_DEVICE_HINT)

    def _request_after_collision(self, name: str, fields: dict[str, Any], reply: str,
                                 timeout: float | None, retries: int | None,
                                 budget: float | None) -> Any:
        self._count("seq_collisions")
        return self._request_locked(name, fields, reply, timeout, retries, budget)

    def _try_once(self, name: str, fields: dict[str, Any], seq: int, wire: bytes,
                  slot: _Pending, rto: float, first: bool) -> Any:
        if self._closing.is_set():
            raise DeviceError(f"the link to {self.port_name} is closed", None)
        if self.trace:
            self._trace("->", name, seq, 0, fields, wire)
        sent = time.monotonic()
        try:
            self._write(wire)
        except _Disconnected:
            slot.done.wait(rto)
            return None
        if not slot.done.wait(rto):
            return None
        if slot.collision is not None:
            return None
        got = time.monotonic()
        if first:  # Karn: only unambiguous round trips update the estimate
            self._rtt_sample(got - sent)
        if first and slot.frame.name in ("PONG", "INFO") and self._tight(got - sent):
            # only a first try (a retry's answer may be the cached reply of an earlier try)
            # with a round trip near the shortest seen (the midpoint is then accurate)
            self.clock.observe((sent + got) / 2, slot.frame.fields["device_us"] / 1e6)
        if slot.frame.name == "NACK":
            self._count("nacks")
        return slot.frame

    def _rto(self, fixed: float | None, attempt: int) -> float:
        if fixed is not None or self.fixed_timeout is not None:
            base = fixed if fixed is not None else self.fixed_timeout
            return float(base) * (_BACKOFF ** attempt)  # type: ignore[arg-type]
        if self._srtt is None:
            base = _FIRST_RTO_S
        else:
            # a few device ticks plus the usual round trip and its spread
            floor = _MIN_RTO_S + self.clock.host_seconds(0.003)
            base = min(max(self._srtt + 4 * self._rttvar, floor, 4 * self._srtt), _MAX_RTO_S)
            return min(base * (_BACKOFF ** attempt), 4 * base)  # a lossy link: keep trying
        return min(base * (_BACKOFF ** attempt), 2 * _MAX_RTO_S)

    def _tight(self, rtt: float) -> bool:
        self._recent_rtts.append(rtt)
        return rtt <= 2.0 * min(self._recent_rtts) + 0.0005

    def _rtt_sample(self, rtt: float) -> None:
        if self._srtt is None:
            self._srtt, self._rttvar = rtt, rtt / 2
        else:
            self._rttvar = 0.75 * self._rttvar + 0.25 * abs(self._srtt - rtt)
            self._srtt = 0.875 * self._srtt + 0.125 * rtt

    def _wait_for(self, flag: threading.Event, name: str) -> bool:
        """Wait until ``flag`` (port open / handshake done); True if it had to wait."""
        waited = not flag.is_set()
        if waited and not flag.wait(self.reconnect_timeout):
            raise DeviceError(
                f"{self.port_name} disappeared and did not come back within "
                f"{self.reconnect_timeout:.0f} s (while sending {name})",
                "check the cable and the board's power, then retry")
        if self._fatal is not None:
            raise self._fatal
        if self._closing.is_set():
            raise DeviceError(f"the link to {self.port_name} is closed", None)
        return waited

    reconnect_timeout = 15.0  # host seconds a request waits for a vanished port

    # ------------------------------------------------------------------ receiving

    def _reader_loop(self) -> None:
        while not self._closing.is_set():
            ser = self._ser
            if ser is None:
                if not self.reconnect_enabled or not self._try_reopen():
                    self._closing.wait(_REOPEN_EVERY_S)
                continue
            try:
                data = ser.read(max(1, ser.in_waiting))
            except (serial.SerialException, OSError, TypeError, AttributeError, ValueError):
                if self._closing.is_set():
                    break
                self._lost()
                continue
            if data:
                try:
                    self._feed(data)
                except Exception as e:  # never let one bad frame kill the reader
                    self._count("reader_errors")
                    log.warning("reader: %r while handling received bytes", e)

    def _feed(self, data: bytes) -> None:
        now = time.monotonic()
        self._last_rx = now
        self._count("bytes_in", len(data))
        frames = self._decoder.feed(data)
        if self.trace:
            self._trace_drops()
        last_tlm = max((i for i, f in enumerate(frames) if f.name == "TELEMETRY"), default=-1)
        for i, f in enumerate(frames):
            self._count("frames_in")
            if self.trace:
                self._trace("<-", f.name, f.seq, f.flags, f.fields, None, f)
            self._dispatch(f, now, i == last_tlm)

    def _dispatch(self, f: Any, now: float, freshest: bool = False) -> None:
        flags = f.flags
        if flags & protocol.FLAG_EVENT:
            self._dispatch_event(f, now, freshest)
            return
        if not flags & (protocol.FLAG_RESPONSE | protocol.FLAG_ERROR):
            self._count("unexpected_frames")
            return
        with self._plock:
            slot = self._pending.get(f.seq)
        if slot is None or slot.done.is_set():
            self._count("stale_responses")
            return
        if f.name in slot.expect:
            slot.frame = f
        else:
            slot.collision = f
        slot.done.set()

    def _dispatch_event(self, f: Any, now: float, freshest: bool = False) -> None:
        self._count("events")
        ev = Event(f.name, f.fields, f.seq, now)
        if f.name == "TELEMETRY":
            self._telemetry(ev, freshest)
        elif "t_ms" in f.fields:
            ev.device_s = self.clock.unwrap_ms(f.fields["t_ms"], now)
        if f.name == "LOG":  # warnings and errors become `note:` lines in the CLI
            level = logging.WARNING if f.fields.get("level", 0) >= 2 else logging.INFO
            if not self.log_device_warnings:  # before our handshake: an earlier session's
                level = logging.INFO
            log.log(level, "device says: %s", f.fields.get("text", ""))
        with self._plock:
            subs = [s for s in self._subs if s.wants(f.name)]
        for s in subs:
            s.put(ev)

    def _telemetry(self, ev: Event, freshest: bool) -> None:
        """Unwrap t_us, count stream_seq gaps; the newest sample of a read feeds the clock
        (the earlier ones waited in the buffer, their arrival time says less)."""
        self._count("telemetry_samples")
        if freshest:
            ev.device_s = self.clock.observe_u32_us(ev.host_s, ev.fields["t_us"])
        else:
            ev.device_s = self.clock.unwrap_us(ev.fields["t_us"], ev.host_s)
        seq = ev.fields["stream_seq"]
        if self._last_tlm_seq is not None:
            ev.lost_before = (seq - self._last_tlm_seq - 1) & 0xFFFF
            self._count("telemetry_lost", ev.lost_before)
        self._last_tlm_seq = seq

    def reset_telemetry_tracking(self) -> None:
        """Forget the last stream_seq (the stream was restarted on purpose)."""
        self._last_tlm_seq = None

    def subscribe(self, names: Iterable[str] | None = None, maxsize: int = 4096) -> Subscription:
        """A queue of the named events (all events if ``names`` is None)."""
        if names is not None:
            names = list(names)
            bad = [n for n in names if n not in EVENT_NAMES]
            if bad:
                raise ValueError(f"not event names: {bad}")
        sub = Subscription(self, names, maxsize)
        with self._plock:
            self._subs.append(sub)
        return sub

    def _unsubscribe(self, sub: Subscription) -> None:
        with self._plock, contextlib.suppress(ValueError):
            self._subs.remove(sub)

    # ------------------------------------------------------------------ reconnect

    def _lost(self, failed: Any = None) -> None:
        """The port is gone: drop it and look for it again. ``failed``: the port object
        whose write failed; if the reader has already replaced it, nothing is dropped."""
        with self._wlock:
            if failed is not None and self._ser is not failed:
                return
            ser, self._ser = self._ser, None
        if ser is None or self._closing.is_set():
            return
        self._port_open.clear()
        self._ready.clear()
        with contextlib.suppress(Exception):
            ser.close()
        self._count("disconnects")
        dev = self.clock.now() if self.clock.synced else None
        self._lost_at = (time.monotonic(), dev)
        log.warning("link: %s vanished; looking for it again", self.port_name)
        if self.trace:
            self._trace_line(f"-- link lost: {self.port_name}")

    def reconnect_candidates(self) -> list[str]:
        """Where the device may be now: its symlink or path, or its USB serial number."""
        out = list(self.reconnect_urls) + [self.url]
        if self.usb_serial:
            from host.ports import find_by_usb_serial

            out = [p for p in find_by_usb_serial(self.usb_serial)] + out
        return out

    def _try_reopen(self) -> bool:
        for url in self.reconnect_candidates():
            if not url.startswith(("socket://", "loop://")) and not os.path.exists(url):
                continue
            try:
                ser = open_serial(url, self.baud)
            except UsageError:
                continue
            for k, v in self._decoder.counters.items():
                self._dec_before[k] = self._dec_before.get(k, 0) + v
            self._decoder = protocol.StreamDecoder()
            self._dec_seen = {}
            with self._wlock:
                self._ser = ser
            self.port_name = url
            self._port_open.set()
            self._count("reconnects")
            threading.Thread(target=self._after_reconnect, name="manduca-reconnect",
                             daemon=True).start()
            return True
        return False

    def _after_reconnect(self) -> None:
        back_host = time.monotonic()
        device_back: float | None = None
        self._in_handshake.active = True
        try:
            if self.on_reconnect is not None:
                device_back = self.on_reconnect()
        except Exception as e:  # the handshake failed: the port is not usable
            log.warning("link: reconnected to %s but the handshake failed: %s", self.port_name, e)
            if isinstance(e, ManducaError) and not _is_timeout(e):
                self._fatal = e  # another firmware or device: stop, tell every waiter
                self.reconnect_enabled = False
                self._lost()
                self._port_open.set()
                self._ready.set()
                return
            self._lost()
            return
        finally:
            self._in_handshake.active = False
        lost_host, lost_dev = self._lost_at or (back_host, None)
        gap = Gap(lost_host, back_host, lost_dev, device_back, self.port_name)
        self.gaps.append(gap)
        dev_txt = f", device time {gap.device_s:.2f} s" if gap.device_s is not None else ""
        log.warning("link: reconnected to %s after %.2f s%s", self.port_name, gap.host_s, dev_txt)
        if self.trace:
            self._trace_line(f"-- link back: {self.port_name} after {gap.host_s:.3f} s{dev_txt}")
        self._ready.set()

    # ------------------------------------------------------------------ heartbeat

    def start_heartbeat(self, watchdog_s: float) -> None:
        """Keep the firmware's link watchdog (``watchdog_s`` device seconds) fed."""
        self._watchdog_s = watchdog_s
        if self._hb_thread is None:
            self._hb_thread = threading.Thread(target=self._heartbeat_loop,
                                               name="manduca-heartbeat", daemon=True)
            self._hb_thread.start()

    def set_watchdog(self, watchdog_s: float) -> None:
        self._watchdog_s = watchdog_s

    def pause_heartbeat(self, paused: bool) -> None:
        """Stop (or resume) the heartbeat and the clock PINGs of the background thread,
        so that only requests reach the device: ``manduca selftest`` lets the firmware's
        link watchdog expire with it."""
        self._hb_paused = paused

    def heartbeat_period(self) -> float:
        """Host seconds between heartbeats: a fifth of the watchdog in device time."""
        wd = self._watchdog_s or 0.5
        period = self.clock.host_seconds(wd / 5)
        if not self.clock.rate_known:
            period = min(period, 0.005)  # rate unknown: assume a fast emulator
        return max(period, 0.0005)

    def _heartbeat_loop(self) -> None:
        last_sync = time.monotonic()
        while not self._closing.is_set():
            period = self.heartbeat_period()
            now = time.monotonic()
            live = self._ready.is_set() and not self._hb_paused
            if live and now - self._last_tx >= period:
                self._count("heartbeats")
                self.send("HEARTBEAT")
            if live and now - last_sync >= _SYNC_EVERY_S:
                last_sync = now
                self._clock_ping()
            self._closing.wait(max(period / 2, 0.0005))

    def _clock_ping(self) -> None:
        """Refresh the clock model with one PING, if no other request is in flight."""
        if not self._req_lock.acquire(blocking=False):
            return
        try:
            self._count("clock_pings")
            self._request_locked("PING", {"token": 0xC10C}, "PONG", None, 1, 0.0,
                                 background=True)
        except DeviceError:
            pass
        finally:
            self._req_lock.release()

    # ------------------------------------------------------------------ trace

    def _trace_line(self, text: str) -> None:
        out = self.trace_file or sys.stderr
        with contextlib.suppress(Exception):
            out.write(text + "\n")
            out.flush()

    def _stamp(self) -> str:
        host = time.monotonic() - self._t0
        dev = f"{self.clock.now():12.6f}" if self.clock.synced else "           ?"
        return f"[{host:10.6f} dev {dev}]"

    def _trace(self, arrow: str, name: str, seq: int, flags: int, fields: dict[str, Any],
               wire: bytes | None, frame: Any = None) -> None:
        if wire is None:
            try:
                wire = protocol.encode_frame(name, fields, seq, flags)
            except Exception:
                wire = bytes(getattr(frame, "payload", b""))
        self._trace_line(f"{self._stamp()} {arrow} {name} seq={seq} flags=0x{flags:02x} "
                         f"{fields} | {wire.hex(' ')}")

    def _trace_drops(self) -> None:
        now = dict(self._decoder.counters)
        for k, v in now.items():
            if k != "frames_ok" and v != self._dec_seen.get(k, 0):
                self._trace_line(f"{self._stamp()} <- dropped: {k} +{v - self._dec_seen.get(k, 0)}")
        self._dec_seen = now


def _is_timeout(e: Exception) -> bool:
    return str(e).startswith(("no answer to", "no manduca device answered"))


def iter_events(sub: Subscription, clock: DeviceClock, device_timeout_s: float,
                stop: threading.Event | None = None) -> Iterator[Event]:
    """Events from ``sub`` until none arrives for ``device_timeout_s`` device seconds."""
    while stop is None or not stop.is_set():
        ev = sub.get(timeout=clock.host_seconds(device_timeout_s))
        if ev is None:
            return
        yield ev
