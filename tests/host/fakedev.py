"""A small fake manduca device for host tests: speaks frames on a pty with `protocol`.

It is a test double for the parts the emulator cannot fake (a different schema hash
in INFO, garbage on the line, a device that never answers). The real behaviour is
tested against ``hil_sim.Emulator``.
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
import time
import tty
from typing import Any

import protocol

RESP = protocol.FLAG_RESPONSE
EVT = protocol.FLAG_EVENT
ERR = protocol.FLAG_ERROR | protocol.FLAG_RESPONSE


class FakeDevice:
    """Answers HELLO, PING, GET_STATUS, GET/SET_CONFIG and SET_STATE on a pty."""

    def __init__(self, *, speed: float = 1.0, info: dict[str, Any] | None = None,
                 answer: bool = True, garbage_every: int = 0, lose_replies: int = 0,
                 symlink: str | None = None, raw_info: bytes | None = None) -> None:
        self.speed = speed
        self.answer = answer
        self.garbage_every = garbage_every
        self.lose_replies = lose_replies  # execute, but do not send, the next N replies
        self.lose_of: str | None = None  # only replies to this request (None: any)
        self.seqs: list[tuple[str, int]] = []
        self.info_overrides = info or {}
        self.symlink = symlink
        self.raw_info = raw_info  # INFO payload bytes as another schema would lay them out
        self._plug()
        self._t0 = time.monotonic()
        self._dec = protocol.StreamDecoder()
        self._last: tuple[int, int, bytes] | None = None  # seq, msg_id, cached reply
        self._timers: list[tuple[float, bytes]] = []
        self.config: dict[tuple[int, int], float] = {}
        self.state = 0xFF
        self.motion_commands = 0
        self.transition_s = 0.05  # device seconds a SET_STATE's transition takes
        self._busy_until_us = 0  # STATUS says "transition" until then
        self.duplicate_names: list[str] = []  # the request of each duplicate, in order
        self.received: list[str] = []
        self.received_us: list[tuple[str, int]] = []  # each frame with its device time
        self._stop = threading.Event()
        self._unplugged = False
        self._n_out = 0
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _plug(self) -> None:
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.path = os.ttyname(self._slave)
        if self.symlink:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.symlink)
            os.symlink(self.path, self.symlink)

    def unplug(self, seconds: float) -> None:
        """Close the pty (the host's port dies) and open a new one after ``seconds``."""
        self._unplugged = True
        if self.symlink:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.symlink)
        for fd in (self.master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)

        def later() -> None:
            time.sleep(seconds)
            self._plug()
            self._dec = protocol.StreamDecoder()
            self._unplugged = False

        threading.Thread(target=later, daemon=True).start()

    def device_us(self) -> int:
        return int((time.monotonic() - self._t0) * self.speed * 1e6)

    def device_s_at(self, host_s: float) -> float:
        """This device's clock at a host monotonic time (its truth, for the clock model)."""
        return (host_s - self._t0) * self.speed

    @property
    def duplicates(self) -> int:
        """Requests received again (same seq and id as the last reply), of any kind."""
        return len(self.duplicate_names)

    def jump(self, seconds: float) -> None:
        """Move the device clock ``seconds`` ahead at once (an emulator whose pace
        changed): the host's clock model lags it until it has new samples."""
        self._t0 -= seconds / self.speed

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        for fd in (self.master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        if self.symlink:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.symlink)

    def __enter__(self) -> FakeDevice:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------- loop

    def _run(self) -> None:
        while not self._stop.is_set():
            if self._unplugged:
                time.sleep(0.001)
                continue
            try:
                r, _, _ = select.select([self.master], [], [], 0.001)
            except (OSError, ValueError):
                continue
            if r:
                try:
                    data = os.read(self.master, 4096)
                except OSError:
                    continue
                for f in self._dec.feed(data):
                    self.received.append(f.name)
                    self.received_us.append((f.name, self.device_us()))
                    self.seqs.append((f.name, f.seq))
                    if self.answer:
                        self._handle(f)
            now = self.device_us()
            due = [t for t in self._timers if t[0] <= now]
            for t in due:
                self._timers.remove(t)
                with contextlib.suppress(OSError):
                    self._write(t[1])

    def _write(self, wire: bytes) -> None:
        self._n_out += 1
        if self.garbage_every and self._n_out % self.garbage_every == 0:
            os.write(self.master, bytes([0x55, 0xAA, 0x13, 0x00, 0x07, 0x07, 0x01, 0x00]))
        os.write(self.master, wire)

    def _reply(self, f: Any, name: str, fields: dict[str, Any], flags: int = RESP) -> None:
        wire = protocol.encode_frame(name, fields, f.seq, flags)
        self._last = (f.seq, f.msg_id, wire)
        if self._lose(f):
            return
        self._write(wire)

    def _lose(self, f: Any) -> bool:
        """Whether this reply to ``f`` is to be lost (and one fewer after it)."""
        if self.lose_replies > 0 and self.lose_of in (None, f.name):
            self.lose_replies -= 1
            return True
        return False

    def _nack(self, f: Any, code: str, field: int = 0xFF, detail: int = 0) -> None:
        c = protocol.SCHEMA.errors[code].code
        self._reply(f, "NACK", {"code": c, "request_id": f.msg_id, "field": field,
                                "detail": detail}, ERR)

    def _event(self, delay_device_s: float, name: str, fields: dict[str, Any]) -> None:
        wire = protocol.encode_frame(name, fields, 0, EVT)
        self._timers.append((self.device_us() + delay_device_s * 1e6, wire))

    def _handle(self, f: Any) -> None:
        if f.name == "HEARTBEAT":
            return
        if self._last and self._last[0] == f.seq and self._last[1] == f.msg_id:
            self.duplicate_names.append(f.name)
            if not self._lose(f):
                self._write(self._last[2])
            return
        getattr(self, "_on_" + f.name.lower(), self._on_other)(f)

    def _on_other(self, f: Any) -> None:
        self._reply(f, "ACK", {"request_id": f.msg_id})

    def _on_hello(self, f: Any) -> None:
        if self.raw_info is not None:
            self._write(protocol.encode_raw(1, 0x41, f.seq, RESP, self.raw_info))
            return
        info = {"proto_version": protocol.PROTO_VERSION, "schema_hash": protocol.SCHEMA_HASH,
                "fw_major": 0, "fw_minor": 1, "fw_patch": 0, "git_sha": "fake", "board": "fake",
                "serial": "FAKE0001", "device_us": self.device_us(), "behaviours": 2,
                "mech_type": [0, 0], "capabilities": 1 << 5}
        info.update(self.info_overrides)
        self._reply(f, "INFO", info)

    def _on_ping(self, f: Any) -> None:
        self._reply(f, "PONG", {"token": f.fields["token"], "device_us": self.device_us()})

    def _on_get_status(self, f: Any) -> None:
        fields = {n: 0 for n in protocol.SCHEMA.messages["STATUS"].field_names}
        busy = self.device_us() < self._busy_until_us
        fields.update(mode=1 if busy else 0, state=self.state, target=0xFF, calibrated=1,
                      t_ms=(self.device_us() // 1000) & 0xFFFFFFFF,
                      rx_duplicates=self.duplicates, motion_commands=self.motion_commands)
        self._reply(f, "STATUS", fields)

    def _on_get_config(self, f: Any) -> None:
        p = protocol.config_param(f.fields["param"])
        v = self.config.get((p.id, f.fields["mech"]), p.default)
        self._reply(f, "CONFIG_VALUE", {"param": p.id, "mech": f.fields["mech"], "value": v})

    def _on_set_config(self, f: Any) -> None:
        p = protocol.config_param(f.fields["param"])
        if not p.min <= f.fields["value"] <= p.max:
            self._nack(f, "out_of_range", 2, p.id)
            return
        self.config[(p.id, f.fields["mech"])] = f.fields["value"]
        self._reply(f, "CONFIG_VALUE", {"param": p.id, "mech": f.fields["mech"],
                                        "value": f.fields["value"]})

    def _on_set_state(self, f: Any) -> None:
        b = f.fields["behaviour"]
        target = b[0] * 2 + b[1]
        self.motion_commands += 1
        self._reply(f, "ACK", {"request_id": f.msg_id})
        frm, self.state = self.state, target
        ms = round(self.transition_s * 1000)
        self._busy_until_us = self.device_us() + ms * 1000
        self._event(self.transition_s, "TRANSITION_DONE", {
            "from_state": frm, "to_state": target, "result": 0, "duration_ms": ms,
            "t_ms": (self.device_us() // 1000 + ms) & 0xFFFFFFFF, "gait_step": 0xFFFF,
            "psi_cdeg": [1200, -300]})
