"""``--pose sim``: the emulator's ground truth, read the way a tracking camera is read.

This is one of the three places in ``host/`` allowed to touch ``hil_sim``, and
only through its public API: an in-process ``Emulator`` handed in (``manduca
demo``), or ``hil_sim.discover()`` + ``ObserverClient`` for an emulator that
another process started (``manduca sim``). The emulator is matched to the
device by its serial path or symlink; with one emulator running it is used.
The pose is the body's ground truth (``x_mm``, ``y_mm``, ``theta_deg``) stamped
with the emulator's device time ``t_s``.
"""

from __future__ import annotations

import os
from typing import Any

from host.errors import UsageError
from host.learning.frame import Pose
from host.pose.base import PoseSource, register


def _field(entry: Any, *names: str) -> Any:
    for n in names:
        if isinstance(entry, dict) and entry.get(n) is not None:
            return entry[n]
        if getattr(entry, n, None) is not None:
            return getattr(entry, n)
    return None


def _same_port(a: str | None, b: str | None) -> bool:
    if not a or not b:
        return False
    if a == b:
        return True
    try:
        return os.path.realpath(a) == os.path.realpath(b)
    except OSError:
        return False


def find_emulator(port: str | None) -> Any:
    """The discovery entry of the running emulator behind ``port``."""
    try:
        import hil_sim
    except ImportError:
        raise UsageError("--pose sim needs the emulator package (hil_sim), which is not "
                         "installed", "use --pose csv:FILE or --pose manual on a real robot"
                         ) from None
    running = list(hil_sim.discover())
    if not running:
        raise UsageError("--pose sim: no emulator is running",
                         "start one with `manduca sim`, or use --pose csv:FILE / manual")
    if port and port != "auto":
        for e in running:
            paths = [_field(e, "serial", "serial_path", "serial_url", "pty"),
                     _field(e, "symlink", "link")]
            if any(_same_port(port, p) for p in paths if isinstance(p, str)):
                return e
        if len(running) > 1 or not port.startswith(("/dev/pts", "/tmp", "socket://")):
            raise UsageError(f"--pose sim: no running emulator serves {port}",
                             "--pose sim works only against the emulator; "
                             "on a robot use --pose csv:FILE or manual")
    elif len(running) > 1:
        raise UsageError(f"--pose sim: {len(running)} emulators are running",
                         "name the one you mean with --port PATH")
    return running[0]


class SimPose(PoseSource):
    """Ground truth of the emulator driving the device."""

    name = "sim"
    spec = "sim"

    def __init__(self, emulator: Any = None, port: str | None = None):
        self._emu = emulator
        self._port = port
        self._client: Any = None
        self._robot: dict[str, Any] = {}
        if emulator is not None:
            self._robot = {k: getattr(emulator, k, None) for k in ("preset", "surface", "seed")}

    def describe(self) -> dict[str, Any]:
        """Also names the emulated robot (preset, surface, seed), for meta.json."""
        return {"name": self.name, "spec": self.spec,
                "emulator": {k: v for k, v in self._robot.items() if v is not None}}

    def start(self, dev: Any) -> None:
        if self._emu is not None:
            self._client = self._emu
            return
        try:
            from hil_sim import ObserverClient
        except ImportError:
            raise UsageError("--pose sim needs the emulator package (hil_sim)",
                             "use --pose csv:FILE or --pose manual on a real robot") from None
        port = self._port
        if (not port or port == "auto") and dev is not None:
            port = getattr(getattr(dev, "info", None), "port", None) or port
        entry = find_emulator(port if isinstance(port, str) else None)
        self._robot = {k: _field(entry, k) for k in ("preset", "surface", "seed", "speed")}
        self._client = ObserverClient(_field(entry, "observer", "observer_addr"))

    @property
    def emulator_speed(self) -> float | None:
        """The speed the emulator behind this source was started at (x real time, 0 = as
        fast as it can), when its registry entry says; None for an in-process one."""
        v = self._robot.get("speed") if self._emu is None else None
        return float(v) if isinstance(v, int | float) else None

    def truth(self) -> dict[str, Any]:
        """The emulator's whole ground truth (contact points, angles ...), as a dict."""
        if self._client is None:
            self.start(None)
        return dict(self._client.truth())

    def pose(self) -> Pose:
        t = self.truth()
        dt = t.get("device_t_s", t["t_s"])  # the firmware clock (restarts at a reset)
        return Pose(float(t["x_mm"]), float(t["y_mm"]), float(t["theta_deg"]), float(dt))

    def close(self) -> None:
        c, self._client = self._client, None
        if c is not None and c is not self._emu and hasattr(c, "close"):
            c.close()


def _factory(arg: str | None, emulator: Any = None, port: str | None = None, **_: Any
             ) -> SimPose:
    if arg:
        raise UsageError(f"--pose sim:{arg}: the sim source takes no argument",
                         "write --pose sim")
    return SimPose(emulator=emulator, port=port)


register("sim", _factory, "sim (the emulator's ground truth)")
