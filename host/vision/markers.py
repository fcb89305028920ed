"""The marker layout on the robot and the floor, and the ArUco detector.

Defaults: DICT_4X4_50, rear id 1, front id 2, world id 0, 30 mm markers. One marker
at the robot's centre (``centre=ID``) replaces the rear/front pair: its x axis is the
robot's +x (rear -> front). ``world_size`` is the floor reference's side (default the
robot markers' ``size``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np

from host.errors import UsageError

DICTS = {n[len("DICT_"):]: getattr(cv2.aruco, n) for n in dir(cv2.aruco)
         if n.startswith("DICT_") and n.upper() == n}


@dataclass(frozen=True)
class MarkerLayout:
    """Which marker is where, and how big (mm, the black square's side)."""

    dict_name: str = "4X4_50"
    rear: int | None = 1
    front: int | None = 2
    centre: int | None = None
    world: int = 0
    size_mm: float = 30.0
    world_size_mm: float | None = None

    @property
    def world_side(self) -> float:
        return self.world_size_mm if self.world_size_mm is not None else self.size_mm

    @property
    def robot_ids(self) -> tuple[int, ...]:
        if self.centre is not None:
            return (self.centre,)
        return tuple(i for i in (self.rear, self.front) if i is not None)

    def describe(self) -> dict[str, Any]:
        return {"dict": self.dict_name, "rear": self.rear, "front": self.front,
                "centre": self.centre, "world": self.world, "size_mm": self.size_mm,
                "world_size_mm": self.world_side}

    def dictionary(self) -> Any:
        return cv2.aruco.getPredefinedDictionary(DICTS[self.dict_name])


def dict_name(text: str) -> str:
    """``DICT_4X4_50`` or ``4x4_50`` -> ``4X4_50``; UsageError for an unknown name."""
    name = text.strip().upper()
    name = name[len("DICT_"):] if name.startswith("DICT_") else name
    if name not in DICTS:
        raise UsageError(f"unknown ArUco dictionary {text!r}",
                         "e.g. DICT_4X4_50, DICT_5X5_100, DICT_6X6_250, DICT_APRILTAG_36H11")
    return name


def _marker_id(layout: MarkerLayout, key: str, text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise UsageError(f"marker {key}={text!r} is not an id", f"e.g. {key}=3") from None
    n = layout.dictionary().bytesList.shape[0]
    if not 0 <= v < n:
        raise UsageError(f"marker {key}={v} is not in DICT_{layout.dict_name} (ids 0..{n - 1})",
                         "pick an id the dictionary has, or another dict=")
    return v


def _length(key: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise UsageError(f"{key}={text!r} is not a length in mm", f"e.g. {key}=30") from None
    if not 1.0 <= v <= 2000.0:
        raise UsageError(f"{key}={v:g} mm is out of range", "a printed marker is 1..2000 mm")
    return v


MARKER_KEYS = ("rear", "front", "centre", "center", "world", "size", "world_size", "dict")


def apply_options(layout: MarkerLayout, opts: dict[str, str]) -> MarkerLayout:
    """The layout with ``rear=``, ``front=``, ``centre=``, ``world=``, ``size=``,
    ``world_size=``, ``dict=`` applied (the dictionary first, so ids are checked in it)."""
    if "dict" in opts:
        layout = replace(layout, dict_name=dict_name(opts["dict"]))
    for key, v in opts.items():
        if key in ("rear", "front", "world"):
            layout = replace(layout, **{key: _marker_id(layout, key, v)})
        elif key in ("centre", "center"):
            layout = replace(layout, centre=_marker_id(layout, key, v), rear=None, front=None)
        elif key == "size":
            layout = replace(layout, size_mm=_length(key, v))
        elif key == "world_size":
            layout = replace(layout, world_size_mm=_length(key, v))
    ids = [layout.world, *layout.robot_ids]
    if len(set(ids)) != len(ids):
        raise UsageError(f"markers need different ids (world {layout.world}, robot "
                         f"{', '.join(map(str, layout.robot_ids))})",
                         "e.g. rear=1,front=2,world=0")
    return layout


def make_detector(layout: MarkerLayout) -> Any:
    """``cv2.aruco.ArucoDetector`` for the layout's dictionary, sub-pixel corners on."""
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 4
    params.cornerRefinementMaxIterations = 50
    params.cornerRefinementMinAccuracy = 0.01
    return cv2.aruco.ArucoDetector(layout.dictionary(), params)


def grey(frame: np.ndarray) -> np.ndarray:
    return frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)


def detect(detector: Any, frame: np.ndarray, edges: bool = True) -> dict[int, np.ndarray]:
    """Marker id -> its four corners (4x2 float32, ArUco order: TL, TR, BR, BL).
    An id seen twice in a frame is ambiguous and dropped. With ``edges`` the corners are
    then moved to the intersections of lines fitted to the square's four edges."""
    g = grey(frame)
    corners, ids, _rej = detector.detectMarkers(g)
    if ids is None:
        return {}
    seen: dict[int, np.ndarray] = {}
    dup: set[int] = set()
    for c, i in zip(corners, ids.ravel(), strict=True):
        k = int(i)
        if k in seen:
            dup.add(k)
        seen[k] = c.reshape(4, 2).astype(np.float32)
    out = {k: v for k, v in seen.items() if k not in dup}
    if edges:
        out = {k: refine_by_edges(g, v) for k, v in out.items()}
    return out


def _edge_line(img: np.ndarray, a: np.ndarray, b: np.ndarray, n: int = 16,
               half: float = 2.5) -> tuple[np.ndarray, np.ndarray] | None:
    """A line (point, direction) through the 50 % crossings of the edge from a to b,
    sampled across the edge at ``n`` places (white outside, black inside)."""
    d = b - a
    length = float(np.hypot(*d))
    if length < 8:
        return None
    u = d / length
    nrm = np.array([-u[1], u[0]])  # points into the marker (clockwise corners, y down)
    ts = np.linspace(0.2, 0.8, n)
    offs = np.arange(-half, half + 1e-9, 0.25)
    pts = a[None, :] + ts[:, None] * d[None, :]
    s = pts[:, None, :] + offs[None, :, None] * nrm[None, None, :]
    prof = cv2.remap(img, s[..., 0].astype(np.float32), s[..., 1].astype(np.float32),
                     cv2.INTER_LINEAR).astype(np.float64)
    white, black = prof[:, :2].mean(axis=1), prof[:, -2:].mean(axis=1)
    level = (white + black)[:, None] / 2
    below = prof < level
    j = np.argmax(below, axis=1)  # the first sample darker than the mid level
    ok = (white - black >= 20) & below.any(axis=1) & (j > 0)
    if ok.sum() < n // 2:
        return None
    rows = np.nonzero(ok)[0]
    j = j[ok]
    a0, a1 = prof[rows, j - 1], prof[rows, j]
    f = (a0 - level[rows, 0]) / (a0 - a1)
    off = offs[j - 1] + f * (offs[j] - offs[j - 1])
    q = pts[rows] + off[:, None] * nrm[None, :]  # the edge's points
    c = q.mean(axis=0)
    _u, _s, vt = np.linalg.svd(q - c)
    return c, vt[0]


def refine_by_edges(img: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Corners at the intersections of the fitted edge lines (unbiased for a blurred
    straight edge, where a corner's own refinement is pulled into the black square);
    the detector's corners where an edge cannot be fitted."""
    c = corners.astype(np.float64)
    lines = [_edge_line(img, c[k], c[(k + 1) % 4]) for k in range(4)]
    out = corners.copy()
    for k in range(4):  # corner k is where edge k-1 meets edge k
        l0, l1 = lines[k - 1], lines[k]
        if l0 is None or l1 is None:
            continue
        m = np.column_stack([l0[1], -l1[1]])
        if abs(np.linalg.det(m)) < 1e-6:
            continue
        s = np.linalg.solve(m, l1[0] - l0[0])
        p = l0[0] + s[0] * l0[1]
        if np.hypot(*(p - c[k])) < 3.0:
            out[k] = p
    return out.astype(np.float32)
