"""``Emulator``: the in-process API (BRIEF contract 6).

    with Emulator(preset="midline-s", surface="table", seed=1, speed=20.0) as emu:
        ser = serial.serial_for_url(emu.serial_url)
        emu.truth(); emu.inject("accel_nack", mech=1); emu.wait_device(0.5)

It starts the runner thread at construction and stops it in ``close()`` (or on
leaving the ``with``). One emulator per process at a time: the C library holds
one robot; a second one raises a ManducaError saying so.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import shutil
import struct
import tempfile
import threading
import time
import weakref
import zlib
from typing import Any

from host.errors import DeviceError, ManducaError, UsageError

from . import discovery, presets
from .bottom import LOCALHOST, Bottom
from .core import SimCore
from .runner import Runner

LINKS = ("pty", "tcp")
_live: weakref.WeakSet[Emulator] = weakref.WeakSet()


@atexit.register
def _close_all() -> None:
    for emu in list(_live):
        with contextlib.suppress(Exception):
            emu.close()


class Emulator:
    """The real firmware against the plant, behind a pty (and/or TCP) and an observer."""

    def __init__(self, preset: str = presets.DEFAULT_ROBOT,
                 surface: str = presets.DEFAULT_SURFACE, seed: int = 1, speed: float = 20.0,
                 link: str = "pty", tcp_port: int | None = None, voltage: float | None = None,
                 *, symlink: str | None = "auto", config_path: str | None = None,
                 observer_port: int = 0, overrides: dict[str, Any] | None = None,
                 sets: dict[str, float] | None = None, library: str | None = None) -> None:
        if link not in LINKS:
            raise UsageError(f"unknown link '{link}'", "use link='pty' or link='tcp'")
        if speed is None or speed < 0:
            raise UsageError(f"speed {speed} is negative", "use 0 (free-running) or N > 0")
        if link == "tcp" and tcp_port is None:
            tcp_port = 0
        if tcp_port is not None and not 0 <= tcp_port <= 65535:
            raise UsageError(f"TCP port {tcp_port} is out of range", "use 1..65535 (0 = any)")
        if config_path is not None:
            check_config_path(config_path)
        self.resolved = presets.resolve(preset, surface, voltage, overrides, sets)
        self.preset, self.surface, self.seed = preset, surface, int(seed)
        self._tmpdir: str | None = None
        if config_path is None:
            self._tmpdir = tempfile.mkdtemp(prefix="manduca-sim-cfg-")
            config_path = os.path.join(self._tmpdir, "config.bin")
        self.config_path = config_path
        self._closed = False
        self._thread: threading.Thread | None = None
        self._core: SimCore | None = None
        self._bottom: Bottom | None = None
        self._discovery_written = False
        try:
            self._start(link, tcp_port, symlink, observer_port, speed, library)
        except BaseException:
            self.close()
            raise
        _live.add(self)

    def _start(self, link: str, tcp_port: int | None, symlink: str | None,
               observer_port: int, speed: float, library: str | None) -> None:
        self._core = SimCore(self.resolved, self.seed, config_path=self.config_path,
                             owner=f"Emulator({self.preset})", library=library)
        with discovery.claim_lock():
            if symlink == "auto":
                symlink = discovery.free_symlink() if link == "pty" else None
            try:
                self._bottom = Bottom(pty_symlink=symlink, use_pty=(link == "pty"),
                                      tcp_port=tcp_port, observer_port=observer_port)
            except OSError as e:
                raise DeviceError(f"cannot open the emulator's links: {e.strerror or e}",
                                  "is the TCP port in use? pick another with --tcp or "
                                  "--observer-port") from e
            self._runner = Runner(self._core, self._bottom, speed, info=self._info,
                                  on_relink=self._write_discovery)
            self._write_discovery()
        self._thread = threading.Thread(target=self._runner.run, name="hil_sim-runner",
                                        daemon=True)
        self._thread.start()

    # -------------------------------------------------------------- addresses

    @property
    def serial_url(self) -> str:
        """What to pass to serial.serial_for_url: the pty path, or socket://127.0.0.1:PORT."""
        b = self._live_bottom()
        if b.pty is not None:
            return b.pty.path or ""
        assert b.tcp is not None
        return b.tcp.url

    @property
    def pty_path(self) -> str | None:
        """The pty slave (/dev/pts/N) right now; it changes after a disconnect."""
        b = self._live_bottom()
        return b.pty.path if b.pty is not None and b.pty.connected else None

    @property
    def symlink(self) -> str | None:
        b = self._live_bottom()
        return b.pty.symlink if b.pty is not None else None

    @property
    def tcp_url(self) -> str | None:
        b = self._live_bottom()
        return b.tcp.url if b.tcp is not None else None

    @property
    def observer(self) -> tuple[str, int]:
        b = self._live_bottom()
        assert b.observer is not None
        return b.observer.address

    @property
    def speed(self) -> float:
        return self._runner.speed

    def set_speed(self, speed: float) -> None:
        if speed < 0:
            raise UsageError(f"speed {speed} is negative", "use 0 (free-running) or N > 0")
        self._runner.set_speed(speed)

    def _live_bottom(self) -> Bottom:
        if self._closed or self._bottom is None:
            raise DeviceError("the emulator is closed", "start a new Emulator")
        return self._bottom

    # -------------------------------------------------------------- truth, time, faults

    def truth(self) -> dict[str, Any]:
        self._check_running()
        return self._runner.truth()

    def device_time(self) -> float:
        """Simulated seconds since start (the device's own clock restarts at a reset;
        truth()["device_t_s"] has that one)."""
        self._check_running()
        with self._runner.lock:
            return self._core.now_s() if self._core else 0.0

    @property
    def stalls(self) -> int:
        """Times the loop fell behind its pace by more than the pacer's slack (a busy
        machine) and moved its device-to-wall mapping forward instead of bursting."""
        return self._runner.pacer.stalls

    def stalled_device_s(self, since_wall: float) -> float:
        """Device seconds the clock fell behind its line in wall time through the stalls
        after ``since_wall`` (time.monotonic()) among the latest 256: what a host's
        clock model fitted before then cannot know."""
        with self._runner.lock:
            return sum(lag for wall, lag in self._runner.pacer.stall_log if wall > since_wall)

    def inject(self, kind: str, **params: Any) -> None:
        self._check_running()
        self._runner.inject(kind, **params)

    def wait_device(self, seconds: float, timeout: float | None = None) -> float:
        """Block until device time advanced ``seconds``; returns the device time then.

        ``timeout`` (wall seconds) defaults to generous: 10 x the paced time + 10 s."""
        self._check_running()
        if seconds < 0:
            raise UsageError(f"cannot wait {seconds} s", "give seconds >= 0")
        speed = self._runner.speed
        if timeout is None:
            timeout = 10.0 + (10.0 * seconds / speed if speed > 0 else seconds)
        deadline = time.monotonic() + timeout
        with self._runner.stepped:
            target = self._core.now_us() + int(round(seconds * 1e6))  # type: ignore[union-attr]
            while self._core.now_us() < target:  # type: ignore[union-attr]
                left = deadline - time.monotonic()
                if left <= 0:
                    raise DeviceError(f"device time did not advance {seconds:g} s within "
                                      f"{timeout:g} s of wall time", "is the machine overloaded?")
                if not self._runner.running:
                    self._check_running()
                self._runner.stepped.wait(min(left, 0.5))
            return self._core.now_us() / 1e6  # type: ignore[union-attr]

    def _check_running(self) -> None:
        if self._closed:
            raise DeviceError("the emulator is closed", "start a new Emulator")
        if self._runner.error is not None:
            raise DeviceError(f"the emulator loop failed: {self._runner.error!r}",
                              "see the traceback with MANDUCA_DEBUG=1") from self._runner.error
        if not self._runner.running:
            raise DeviceError("the emulator loop has stopped", "start a new Emulator")

    # -------------------------------------------------------------- discovery

    def _info(self) -> dict[str, Any]:
        b = self._bottom
        assert b is not None and b.observer is not None
        return {
            "pid": os.getpid(),
            "serial": b.pty.path if b.pty is not None and b.pty.connected else None,
            "serial_url": b.pty.path if b.pty is not None else
            (b.tcp.url if b.tcp is not None else ""),
            "symlink": b.pty.symlink if b.pty is not None else None,
            "observer": list(b.observer.address),
            "tcp_port": b.tcp.port if b.tcp is not None else None,
            "preset": self.preset, "surface": self.surface, "seed": self.seed,
            "voltage": self.resolved.voltage, "connected": b.plugged,
        }

    def _write_discovery(self) -> None:
        info = self._info()
        info["speed"] = self._runner.speed if hasattr(self, "_runner") else 0.0
        inst = discovery.SimInstance.from_dict(info)
        discovery.write_discovery(inst)
        self._discovery_written = True

    # -------------------------------------------------------------- shutdown

    def close(self) -> None:
        """Stop the loop, close the links, remove the symlink and the discovery file."""
        if self._closed:
            return
        self._closed = True
        runner = getattr(self, "_runner", None)
        if runner is not None:
            runner.stop()
        if self._thread is not None:
            self._thread.join(timeout=10.0)
        if self._bottom is not None:
            self._bottom.close()
        if self._discovery_written:
            discovery.remove_discovery()
        if self._core is not None:
            self._core.close()
        if self._tmpdir is not None:
            shutil.rmtree(self._tmpdir, ignore_errors=True)
        _live.discard(self)

    def __enter__(self) -> Emulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else f"serial {self._bottom and self.serial_url}"
        return f"<Emulator {self.preset} on {self.surface}, seed {self.seed}, {state}>"


_CONFIG_MAGIC, _CONFIG_VERSION = 0x43444E4D, 1  # firmware/core/config.h


def check_config_path(path: str) -> str | None:
    """Refuse a config path the sim port could never load or save (a folder, a device, a
    file in a folder that does not exist). For an existing file that is not a config the
    firmware saved, return why: the firmware will start from its defaults (config_load)."""
    hint = "give a file path in an existing folder, e.g. --config runs/sim-config.bin"
    if not path:
        raise UsageError("the config path is empty", hint)
    parent = os.path.dirname(path) or "."
    if not os.path.isdir(parent):
        raise UsageError(f"config file {path}: the folder {parent} does not exist", hint)
    if os.path.isdir(path):
        raise UsageError(f"config file {path} is a folder", hint)
    if not os.path.exists(path):
        return None  # a fresh config; SAVE_CONFIG creates the file
    if not os.path.isfile(path):
        raise UsageError(f"config file {path} is not a regular file", hint)
    try:
        with open(path, "rb") as f:
            data = f.read(64 * 1024)
    except OSError as e:
        return f"it cannot be read: {e.strerror or e}"
    return _config_problem(data)


def _config_problem(data: bytes) -> str | None:
    """What ``config_load`` would reject in a stored record (header, schema hash, CRC)."""
    import protocol

    size = 16 + 4 * protocol.SCHEMA.max_mechanisms * len(protocol.SCHEMA.config)
    if len(data) < size:
        return f"{len(data)} bytes, a saved config has {size}"
    magic, version, size_field, schema_hash = struct.unpack_from("<IHHI", data)
    if magic != _CONFIG_MAGIC or version != _CONFIG_VERSION or size_field != size:
        return "it has no config header of this firmware"
    if schema_hash != protocol.SCHEMA_HASH:
        return "it was saved by firmware of another protocol schema"
    if zlib.crc32(data[:size - 4]) != struct.unpack_from("<I", data, size - 4)[0]:
        return "its CRC does not match"
    return None


def observer_address(text: str) -> tuple[str, int]:
    """Parse ``HOST:PORT`` (the observer line's address)."""
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit():
        raise UsageError(f"'{text}' is not an observer address", "use HOST:PORT, e.g. "
                         f"{LOCALHOST}:40123")
    return host, int(port)


__all__ = ["Emulator", "ManducaError", "check_config_path", "observer_address"]
