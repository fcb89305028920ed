"""``--pose csv:FILE[,offset=S][,sync=start][,units=mm|cm|m][,wait=S]``: a tracker export.

The file is a table with a header row, as Kinovea-style trackers export it:
comma, semicolon or tab separated (a semicolon file may use decimal commas),
``#`` comment lines and blank lines before the header are skipped. Columns:

- time: ``t``, ``time``, ``timestamp``, ``t_s``, ``device_t`` ... in seconds, or
  with a unit in the header, ``Time (ms)``, or as ``h:mm:ss.fff``;
- either ``x``, ``y``, ``theta`` (degrees; ``theta (rad)`` for radians; also
  ``heading``/``angle``) of the robot's centre,
- or two tracked points ``rear_x``, ``rear_y``, ``front_x``, ``front_y`` (also
  spelled ``rear x``, ``x_rear``, ``Rear X (mm)``): the centre is their midpoint
  and the heading is the rear->front direction.

Lengths are mm unless the header says ``(cm)`` or ``(m)`` or ``units=`` is given.
Rows with a missing value (the tracker lost the marker) are skipped.

Clock alignment: the pose at device time ``t`` is the tracker's pose at CSV time
``t - offset``, linearly interpolated. By default ``offset=0``: the CSV clock is
the device clock (a tracker fed with the device time, or a replayed manduca log).
With ``sync=start`` the first CSV row is taken to be the moment the learner
started (``offset`` = device time at start minus the first CSV time), for a
tracker recording that was started together with ``manduca learn``; ``offset``
is added on top. The file is re-read when the device time runs past its last row,
so a tracker that appends live works; after ``wait`` wall seconds (default 2)
without the needed row, the run pauses with a message.
"""

from __future__ import annotations

import bisect
import csv
import io
import math
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from host.errors import UsageError
from host.learning.frame import Pose, heading_from_points
from host.pose.base import PoseSource, register

_TIME = {"t", "time", "timestamp", "t_s", "time_s", "device_t", "device_time", "device_time_s",
         "t_ms", "time_ms", "frame_time"}
_X = {"x", "x_mm", "cx", "center_x", "centre_x", "com_x"}
_Y = {"y", "y_mm", "cy", "center_y", "centre_y", "com_y"}
_TH = {"theta", "theta_deg", "heading", "angle", "θ", "theta_rad", "heading_deg", "yaw"}
_LEN = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "px": 1.0}
_HINT = ("the CSV needs a time column and either x, y, theta or rear_x, rear_y, front_x, "
         "front_y (see `manduca learn --help`)")


@dataclass
class Track:
    """A parsed tracker export: CSV times (s) and world poses."""

    t: list[float]
    x: list[float]
    y: list[float]
    theta: list[float]  # degrees, unwrapped so that interpolation is continuous
    layout: str  # "xytheta" or "points"


def _norm(header: str) -> tuple[str, str | None]:
    """``'Rear X (mm)'`` -> (``'rear_x'``, ``'mm'``)."""
    unit = None
    m = re.search(r"[\(\[]\s*([^\)\]]*)\s*[\)\]]", header)
    if m:
        unit = m.group(1).strip().lower() or None
        header = header[:m.start()] + header[m.end():]
    name = re.sub(r"[\s.\-/]+", "_", header.strip().lower()).strip("_")
    return name, unit


def _point_col(name: str) -> tuple[str, str] | None:
    """('rear', 'x') for rear_x, x_rear, rearx ..."""
    for end in ("rear", "front"):
        for ax in ("x", "y"):
            if name in (f"{end}_{ax}", f"{ax}_{end}", f"{end}{ax}", f"{ax}{end}"):
                return end, ax
    return None


def _parse_time(text: str, unit: str | None, where: str) -> float:
    if ":" in text:
        parts = text.split(":")
        try:
            secs = 0.0
            for p in parts:
                secs = secs * 60 + float(p)
            return secs
        except ValueError:
            raise UsageError(f"{where}: time {text!r} is not h:mm:ss.fff", _HINT) from None
    v = _num(text, where)
    return v / 1000.0 if unit == "ms" else v


def _num(text: str, where: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise UsageError(f"{where}: {text!r} is not a number", _HINT) from None
    if not math.isfinite(v):
        raise UsageError(f"{where}: {text!r} is not a finite number", _HINT)
    return v


def _sniff(header_line: str) -> str:
    counts = {d: header_line.count(d) for d in (",", ";", "\t")}
    best = max(counts, key=lambda d: counts[d])
    if counts[best] == 0:
        raise UsageError("the CSV header has one column only", _HINT)
    return best


def parse_track(text: str, source: str = "CSV", units: str | None = None) -> Track:
    """Parse a tracker export (see the module doc); UsageError naming the problem."""
    lines = text.splitlines()
    start = next((i for i, ln in enumerate(lines)
                  if ln.strip() and not ln.lstrip().startswith("#")), None)
    if start is None:
        raise UsageError(f"{source}: the file is empty", _HINT)
    delim = _sniff(lines[start])
    rows = list(csv.reader(io.StringIO("\n".join(lines[start:])), delimiter=delim))
    header = [_norm(h) for h in rows[0]]
    names = [h[0] for h in header]
    ti = next((i for i, n in enumerate(names) if n in _TIME), None)
    if ti is None:
        raise UsageError(f"{source}: no time column among {rows[0]}", _HINT)
    tunit = header[ti][1] or ("ms" if names[ti].endswith("_ms") else None)
    cols = _layout(names, source, rows[0])
    return _read_rows(rows[1:], header, ti, tunit, cols, delim, source, units)


def _layout(names: list[str], source: str, raw: list[str]) -> dict[str, int]:
    pts = {_point_col(n): i for i, n in enumerate(names) if _point_col(n)}
    if len(pts) == 4:
        return {f"{e}_{a}": i for (e, a), i in pts.items()}
    xi = next((i for i, n in enumerate(names) if n in _X), None)
    yi = next((i for i, n in enumerate(names) if n in _Y), None)
    thi = next((i for i, n in enumerate(names) if n in _TH), None)
    if xi is None or yi is None or thi is None:
        if pts:
            raise UsageError(f"{source}: two tracked points need rear_x, rear_y, front_x and "
                             f"front_y; the header has {raw}", _HINT)
        raise UsageError(f"{source}: no x, y, theta or rear/front point columns among {raw}",
                         _HINT)
    return {"x": xi, "y": yi, "theta": thi}


def _read_rows(rows: list[list[str]], header: list[tuple[str, str | None]], ti: int,
               tunit: str | None, cols: dict[str, int], delim: str, source: str,
               units: str | None) -> Track:
    scale = {k: _length_scale(header[i][1], units, source) for k, i in cols.items()
             if k != "theta"}
    rad = "theta" in cols and (header[cols["theta"]][1] == "rad"
                               or header[cols["theta"]][0].endswith("_rad"))
    tr = Track([], [], [], [], "points" if "rear_x" in cols else "xytheta")
    need = [ti, *cols.values()]
    for k, row in enumerate(rows, start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) <= max(need) or any(not row[i].strip() for i in need):
            continue  # the tracker lost a marker in this frame
        cell = [c.strip().replace(",", ".") if delim == ";" else c.strip() for c in row]
        where = f"{source} line {k}"
        t = _parse_time(cell[ti], tunit, where)
        v = {c: _num(cell[i], f"{where}, column {header[i][0]}") for c, i in cols.items()}
        if tr.layout == "points":
            rear = (v["rear_x"] * scale["rear_x"], v["rear_y"] * scale["rear_y"])
            front = (v["front_x"] * scale["front_x"], v["front_y"] * scale["front_y"])
            x, y = (rear[0] + front[0]) / 2, (rear[1] + front[1]) / 2
            th = heading_from_points(rear, front)
        else:
            x, y = v["x"] * scale["x"], v["y"] * scale["y"]
            th = math.degrees(v["theta"]) if rad else v["theta"]
        if tr.t and t <= tr.t[-1]:
            raise UsageError(f"{where}: time {t} does not increase (previous {tr.t[-1]})",
                             "sort the export by time and remove duplicate frames")
        if tr.theta:  # unwrap, so that 179 -> -179 interpolates through 180
            th = tr.theta[-1] + ((th - tr.theta[-1] + 180.0) % 360.0 - 180.0)
        tr.t.append(t)
        tr.x.append(x)
        tr.y.append(y)
        tr.theta.append(th)
    if not tr.t:
        raise UsageError(f"{source}: no complete data row after the header", _HINT)
    return tr


def _length_scale(header_unit: str | None, units: str | None, source: str) -> float:
    u = (units or header_unit or "mm").lower()
    if u not in _LEN:
        raise UsageError(f"{source}: unknown length unit {u!r}", "use mm, cm or m")
    return _LEN[u]


def interpolate(tr: Track, t: float) -> tuple[float, float, float] | None:
    """Pose at CSV time ``t`` by linear interpolation; None if outside the data."""
    if t < tr.t[0] or t > tr.t[-1]:
        return None
    j = bisect.bisect_left(tr.t, t)
    if tr.t[j] == t:
        return tr.x[j], tr.y[j], tr.theta[j]
    i = j - 1
    f = (t - tr.t[i]) / (tr.t[j] - tr.t[i])

    def lerp(a: list[float]) -> float:
        return a[i] + f * (a[j] - a[i])

    return lerp(tr.x), lerp(tr.y), lerp(tr.theta)


class TrackPose(PoseSource):
    """Poses looked up by device time in a track that ``_load()`` (re)reads: a tracker
    export here, a camera's or a video's frames in ``host.pose.camera``."""

    name = "track"

    def __init__(self, offset: float = 0.0, sync: str | None = None, wait_s: float = 2.0):
        self.offset = offset
        self.sync = sync
        self.wait_s = wait_s
        self._dev: Any = None
        self.track = Track([], [], [], [], "xytheta")

    def _load(self) -> Track:  # pragma: no cover - abstract
        raise NotImplementedError

    def _no_data(self, device_t: float) -> UsageError:
        lo, hi = self.track.t[0] + self.offset, self.track.t[-1] + self.offset
        return UsageError(f"--pose {self.name}: no tracker data at device time {device_t:.3f} s "
                          f"(the file covers {lo:.3f}..{hi:.3f} s in device time)",
                          "check that the tracker is running and the clock offset "
                          f"({self.name}:FILE,offset=S or sync=start)")

    def start(self, dev: Any) -> None:
        self._dev = dev
        if self.sync == "start":
            self.offset += float(dev.device_time()) - self.track.t[0]

    def pose_at(self, device_t: float) -> Pose:
        """The tracker's pose at a device time (re-reading a file that grows). A tracker
        that rewrites its export can be read mid-write (empty, or a torn last line): the
        last good track stays and the file is read again until ``wait_s``; if it still
        does not parse then, that error is the answer."""
        deadline = time.monotonic() + self.wait_s
        torn: UsageError | None = None
        while True:
            p = interpolate(self.track, device_t - self.offset) if self.track.t else None
            if p is not None:
                return Pose(p[0], p[1], p[2], device_t)
            early = bool(self.track.t) and device_t - self.offset < self.track.t[0]
            if early or time.monotonic() > deadline:
                break
            time.sleep(0.05)
            try:
                self.track = self._load()
                torn = None
            except UsageError as e:
                torn = e
        if torn is not None:
            raise torn
        raise self._no_data(device_t)

    def pose(self) -> Pose:
        if self._dev is None:
            raise UsageError(f"--pose {self.name}: the source was not started",
                             "call start(dev) first")
        return self.pose_at(float(self._dev.device_time()))


class CsvPose(TrackPose):
    """Poses looked up by device time in a tracker export."""

    name = "csv"

    def __init__(self, path: str, offset: float = 0.0, sync: str | None = None,
                 units: str | None = None, wait_s: float = 2.0):
        super().__init__(offset, sync, wait_s)
        self.path = Path(path)
        self.units = units
        self.track = self._load()

    def _load(self) -> Track:
        try:
            text = self.path.read_text(encoding="utf-8-sig")
        except FileNotFoundError:
            raise UsageError(f"--pose csv: {self.path}: no such file",
                             "give the tracker's CSV export") from None
        except (OSError, UnicodeDecodeError) as e:
            raise UsageError(f"--pose csv: cannot read {self.path} ({e})",
                             "give the tracker's CSV export (UTF-8 text)") from None
        return parse_track(text, str(self.path), self.units)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "spec": self.spec, "file": str(self.path),
                "offset_s": self.offset, "sync": self.sync, "layout": self.track.layout}


def _factory(arg: str | None, **_: Any) -> CsvPose:
    if not arg:
        raise UsageError("--pose csv needs a file", "write --pose csv:track.csv")
    path, *opts = arg.split(",")
    kw: dict[str, Any] = {}
    for o in opts:
        k, sep, v = o.partition("=")
        k = k.strip()
        try:
            if k == "offset" and sep:
                kw["offset"] = float(v)
            elif k == "wait" and sep:
                kw["wait_s"] = float(v)
            elif k == "sync" and v in ("start", "device"):
                kw["sync"] = None if v == "device" else v
            elif k == "units" and sep:
                kw["units"] = v
            else:
                raise ValueError
        except ValueError:
            raise UsageError(f"--pose csv: cannot read the option {o!r}",
                             "options: offset=SECONDS, sync=start, units=mm|cm|m, wait=SECONDS"
                             ) from None
    return CsvPose(path, **kw)


register("csv", _factory, "csv:FILE (a tracker export: time + x,y,theta or rear/front points)")
