"""The arena: circles and polygons in mm (world frame of the pose source), optional bounds,
and the robot's 135 x 60 mm footprint checked against them.

    {"obstacles": [{"circle": {"x": 150, "y": 75, "r": 40}},
                   {"polygon": [[0, 200], [50, 200], [50, 260]]}],
     "bounds": [xmin, ymin, xmax, ymax]}

``clear(poses, margin)`` says, per pose, whether the footprint (a rectangle centred on the
pose, its long side along the heading) keeps ``margin`` mm from every obstacle and stays
``margin`` mm inside the bounds. It first checks the pose's centre against the
circumscribed circle (exact distances, cheap) and computes the rectangle's exact distance
only for the poses that this does not clear.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.path import Path as MplPath
from scipy import ndimage

from host.errors import UsageError

LENGTH_MM = 135.0  # along the robot's x (rear to front)
WIDTH_MM = 60.0
HALF = np.array([LENGTH_MM / 2, WIDTH_MM / 2])
R_CIRC = float(np.hypot(*HALF))  # the footprint's circumscribed radius about its centre
R_INSCRIBED = WIDTH_MM / 2  # a disk the footprint always contains, whatever the heading
MAX_OBSTACLES = 10_000
_CORNERS = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float) * HALF


@dataclass
class Arena:
    circles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # x, y, r
    polygons: list[np.ndarray] = field(default_factory=list)  # each (m, 2), m >= 3
    bounds: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        self.circles = np.asarray(self.circles, dtype=float).reshape(-1, 3)
        self._paths = [MplPath(p) for p in self.polygons]
        self._edges = _edges(self.polygons)
        single = len(self.circles) + len(self.polygons) == 1 and self.bounds is None
        # one arena per obstacle (itself when it is one), for clear()'s per-obstacle checks
        self._circle_arenas = [self] if single and len(self.circles) else \
            [Arena(c[None, :]) for c in self.circles]
        self._polygon_arenas = [self] if single and self.polygons else \
            [Arena(polygons=[p]) for p in self.polygons]
        self._fields: dict[tuple, DistanceField] = {}
        self._discs = [(p.mean(axis=0), float(np.hypot(*(p - p.mean(axis=0)).T).max()))
                       for p in self.polygons]

    @property
    def empty(self) -> bool:
        return not len(self.circles) and not self.polygons and self.bounds is None

    def to_json(self) -> dict[str, Any]:
        obs: list[dict[str, Any]] = [{"circle": {"x": c[0], "y": c[1], "r": c[2]}}
                                     for c in self.circles.tolist()]
        obs += [{"polygon": p.tolist()} for p in self.polygons]
        d: dict[str, Any] = {"obstacles": obs}
        if self.bounds is not None:
            d["bounds"] = list(self.bounds)
        return d

    # ------------------------------------------------------------ distances
    def centre_distance(self, pts: np.ndarray) -> np.ndarray:
        """Exact distance from points (n, 2) to the nearest obstacle (0 inside one) and,
        with bounds, to the nearest wall (negative outside); inf with nothing around."""
        pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        d = np.full(len(pts), np.inf)
        if len(self.circles):
            dc = np.hypot(pts[:, None, 0] - self.circles[:, 0],
                          pts[:, None, 1] - self.circles[:, 1])
            d = np.minimum(d, np.maximum(dc - self.circles[:, 2], 0.0).min(axis=1))
        if len(self._edges):
            de = _point_segment(pts[:, None, :], self._edges[:, 0], self._edges[:, 1]).min(axis=1)
            for path in self._paths:
                de[path.contains_points(pts)] = 0.0
            d = np.minimum(d, de)
        if self.bounds is not None:
            x0, y0, x1, y1 = self.bounds
            wall = np.minimum.reduce([pts[:, 0] - x0, x1 - pts[:, 0], pts[:, 1] - y0,
                                      y1 - pts[:, 1]])
            d = np.minimum(d, wall)
        return d

    def footprint_distance(self, poses: np.ndarray) -> np.ndarray:
        """Exact distance from the footprint at each pose (n, 3) to the nearest obstacle
        (0 when they touch or overlap) or wall (negative when a corner is outside)."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        d = np.full(len(poses), np.inf)
        if not len(poses):
            return d
        r = np.radians(poses[:, 2])
        c, s = np.cos(r), np.sin(r)
        if len(self.circles):
            q = _to_robot(self.circles[:, :2], poses, c, s)  # (n, m, 2)
            out = np.maximum(np.abs(q) - HALF, 0.0)
            d = np.minimum(d, np.maximum(np.hypot(out[..., 0], out[..., 1])
                                         - self.circles[:, 2], 0.0).min(axis=1))
        corners = _corners(poses, c, s)  # (n, 4, 2)
        if self.polygons:
            d = np.minimum(d, self._polygon_distance(poses, c, s, corners))
        if self.bounds is not None:
            x0, y0, x1, y1 = self.bounds
            cx, cy = corners[..., 0], corners[..., 1]
            wall = np.minimum.reduce([cx - x0, x1 - cx, cy - y0, y1 - cy]).min(axis=1)
            d = np.minimum(d, wall)
        return d

    def _polygon_distance(self, poses: np.ndarray, c: np.ndarray, s: np.ndarray,
                          corners: np.ndarray) -> np.ndarray:
        verts = np.concatenate(self.polygons)
        q = _to_robot(verts, poses, c, s)
        out = np.maximum(np.abs(q) - HALF, 0.0)
        d = np.hypot(out[..., 0], out[..., 1]).min(axis=1)  # a vertex to the rectangle
        a, b = self._edges[:, 0], self._edges[:, 1]
        d = np.minimum(d, _point_segment(corners[:, :, None, :], a, b).min(axis=(1, 2)))
        ra, rb = corners, np.roll(corners, -1, axis=1)
        cross = _segments_cross(ra[:, :, None, :], rb[:, :, None, :], a, b).any(axis=(1, 2))
        inside = np.zeros(len(poses), dtype=bool)
        for path in self._paths:
            inside |= path.contains_points(corners[:, 0, :])
        d[cross | inside] = 0.0
        return d

    def clear(self, poses: np.ndarray, margin: np.ndarray | float) -> np.ndarray:
        """Per pose: the footprint keeps more than ``margin`` mm from every obstacle and
        wall (with margin 0: it does not touch one), i.e. ``footprint_distance > margin``.
        Each obstacle is checked exactly only for the poses whose circumscribed circle
        (plus margin) reaches it: one that does not is more than ``margin`` away."""
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        margin = np.broadcast_to(np.asarray(margin, dtype=float), (len(poses),))
        ok = np.ones(len(poses), dtype=bool)
        if self.empty or not len(poses):
            return ok
        reach = R_CIRC + margin
        for (cx, cy, r), one in zip(self.circles, self._circle_arenas, strict=True):
            near = np.hypot(poses[:, 0] - cx, poses[:, 1] - cy) - r <= reach
            if near.any():
                ok[near] &= one.footprint_distance(poses[near]) > margin[near]
        for (c, rad), one in zip(self._discs, self._polygon_arenas, strict=True):
            near = np.hypot(poses[:, 0] - c[0], poses[:, 1] - c[1]) - rad <= reach
            if near.any():
                idx = np.flatnonzero(near)
                idx = idx[one.centre_distance(poses[idx, :2]) <= reach[idx]]
                if len(idx):
                    ok[idx] &= one.footprint_distance(poses[idx]) > margin[idx]
        if self.bounds is not None:
            x0, y0, x1, y1 = self.bounds
            wall = np.minimum.reduce([poses[:, 0] - x0, x1 - poses[:, 0], poses[:, 1] - y0,
                                      y1 - poses[:, 1]])
            near = wall <= reach
            if near.any():
                walls = Arena(bounds=self.bounds)
                ok[near] &= walls.footprint_distance(poses[near]) > margin[near]
        return ok

    def field(self, area: tuple[float, ...], cell: float = 2.5) -> DistanceField:
        """The centre distance (``centre_distance``) on a grid over ``area`` grown by the
        footprint's reach, for ``DistanceField.classify``; kept per area and cell."""
        key = (tuple(area), cell)
        if key not in self._fields:
            self._fields[key] = DistanceField(self, area, cell)
        return self._fields[key]

    def disk_connected(self, a: np.ndarray, b: np.ndarray, area: tuple[float, ...],
                       cell: float = 5.0) -> bool:
        """False only when no path of the footprint's inscribed disk joins the centres
        ``a`` and ``b`` inside ``area`` (xmin, ymin, xmax, ymax): then no motion of the
        robot can, whatever its heading. A grid flood fill, conservative toward True."""
        x0, y0, x1, y1 = area
        nx, ny = int(math.ceil((x1 - x0) / cell)) + 1, int(math.ceil((y1 - y0) / cell)) + 1
        if nx * ny > 4_000_000:
            return True  # too fine to decide cheaply; the search decides
        gx, gy = np.meshgrid(x0 + cell * np.arange(nx), y0 + cell * np.arange(ny), indexing="ij")
        free = self.centre_distance(np.stack([gx.ravel(), gy.ravel()], axis=1)) \
            >= R_INSCRIBED - cell * math.sqrt(0.5)
        labels, _ = ndimage.label(free.reshape(nx, ny), structure=np.ones((3, 3)))

        def lab(p: np.ndarray) -> int:
            i = int(np.clip(round((p[0] - x0) / cell), 0, nx - 1))
            j = int(np.clip(round((p[1] - y0) / cell), 0, ny - 1))
            return int(labels[i, j])
        la, lb = lab(a), lab(b)
        return la == 0 or lb == 0 or la == lb  # a centre off the grid's free cells: unknown


FLOAT32_SLACK = 1e-6  # float32 keeps a distance to within 1e-6 of it (and 1e-6 mm)


class DistanceField:
    """``Arena.centre_distance`` sampled on a grid, to decide most poses of ``clear``
    without its exact test. The centre distance D is 1-Lipschitz (a distance to a set,
    and a wall's), so at a pose within half a grid diagonal q of a grid point,
    D >= D_grid - q and D <= D_grid + q. Every footprint point lies within R_CIRC of the
    centre, so the footprint keeps at least D - R_CIRC from every obstacle and wall:
    D_grid - q - R_CIRC > margin means clear. The footprint contains the disk of radius
    R_INSCRIBED about its centre, so it comes within max(0, D - R_INSCRIBED) of the
    nearest obstacle (or D - R_INSCRIBED of the wall): D_grid + q - R_INSCRIBED <=
    margin (margin >= 0) means not clear. The poses between get the same two tests with
    the exact footprint distance at the nearest point of a finer (x, y, heading) grid
    (``_footprint``); only the rest, and poses off the grid in an arena without bounds,
    need ``clear``'s exact test. The answers are exactly ``clear``'s."""

    MAX_POINTS = 4_000_000
    HEADING_CELL = 4.0  # mm
    HEADING_BIN = 4.0  # degrees
    MAX_CELLS3 = 20_000_000  # float32: 80 MB at most

    def __init__(self, arena: Arena, area: tuple[float, ...], cell: float):
        pad = R_CIRC + 50.0
        x0, y0, x1, y1 = area[0] - pad, area[1] - pad, area[2] + pad, area[3] + pad
        cell = max(cell, math.sqrt((x1 - x0) * (y1 - y0) / self.MAX_POINTS))
        self.x0, self.y0, self.cell = x0, y0, cell
        self.nx = int(math.ceil((x1 - x0) / cell)) + 1
        self.ny = int(math.ceil((y1 - y0) / cell)) + 1
        gx, gy = np.meshgrid(x0 + cell * np.arange(self.nx), y0 + cell * np.arange(self.ny),
                             indexing="ij")
        d = np.empty(gx.size)
        pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
        for lo in range(0, len(pts), 200_000):
            d[lo:lo + 200_000] = arena.centre_distance(pts[lo:lo + 200_000])
        self.slack = cell * math.sqrt(0.5)
        self.d = d.reshape(self.nx, self.ny)
        self.arena = arena
        # off the grid is beyond a wall by more than the pad when the grid covers the
        # bounds: the centre's wall distance (at least the footprint's corners') < 0
        b = arena.bounds
        self.off_is_bad = b is not None and area[0] <= b[0] and area[1] <= b[1] \
            and area[2] >= b[2] and area[3] >= b[3]
        self.nt = int(round(360.0 / self.HEADING_BIN))
        self.cell3 = max(self.HEADING_CELL,
                         math.sqrt((x1 - x0) * (y1 - y0) * self.nt / self.MAX_CELLS3))
        self.ny3 = int(math.ceil((y1 - y0) / self.cell3)) + 2
        self.nt = int(round(360.0 / self.HEADING_BIN))
        self.slack3 = self.cell3 * math.sqrt(0.5) + R_CIRC * math.radians(self.HEADING_BIN / 2)
        nx3 = int(math.ceil((x1 - x0) / self.cell3)) + 2
        self._f3 = np.full(nx3 * self.ny3 * self.nt, np.nan, dtype=np.float32)

    def classify(self, poses: np.ndarray, margin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(surely clear, surely not clear) per pose, for ``Arena.clear(poses, margin)``.
        The slack is each pose's own distance to its grid point (at most ``slack``)."""
        fx, fy = (poses[:, 0] - self.x0) / self.cell, (poses[:, 1] - self.y0) / self.cell
        ix, iy = np.rint(fx), np.rint(fy)
        q = self.cell * np.hypot(fx - ix, fy - iy)
        ix, iy = ix.astype(np.int64), iy.astype(np.int64)
        on = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        d = np.where(on, self.d[np.clip(ix, 0, self.nx - 1), np.clip(iy, 0, self.ny - 1)],
                     np.nan)
        with np.errstate(invalid="ignore"):
            ok = on & (d - q - R_CIRC > margin)
            bad = on & (d + q - R_INSCRIBED <= margin)
        if self.off_is_bad:
            bad |= ~on
        rest = np.flatnonzero(on & ~ok & ~bad)
        if len(rest) and self._f3 is not None:
            f, q3 = self._footprint(poses[rest])
            q3 += FLOAT32_SLACK * (1.0 + np.abs(f))
            ok[rest] = f - q3 > margin[rest]
            bad[rest] = f + q3 <= margin[rest]
        return ok, bad

    def _footprint(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The footprint distance at the nearest point of a (x, y, heading) grid (cell
        HEADING_CELL mm, HEADING_BIN degrees), computed exactly the first time it is
        asked for, and each pose's slack: a footprint point moves at most
        |Δxy| + R_CIRC·|Δθ| between a pose and its grid point, so the pose's footprint
        distance is within that of the grid's (stored as float32: within
        FLOAT32_SLACK·(1 + |d|) more)."""
        fx, fy = (poses[:, 0] - self.x0) / self.cell3, (poses[:, 1] - self.y0) / self.cell3
        ft = poses[:, 2] / self.HEADING_BIN
        ix, iy, it = np.rint(fx), np.rint(fy), np.rint(ft)
        q = self.cell3 * np.hypot(fx - ix, fy - iy) \
            + R_CIRC * np.radians(self.HEADING_BIN * np.abs(ft - it))
        ix, iy = ix.astype(np.int64), iy.astype(np.int64)
        key = (ix * self.ny3 + iy) * self.nt + it.astype(np.int64) % self.nt
        out = self._f3[key].astype(float)
        new = np.flatnonzero(np.isnan(out))
        if len(new):
            uk, inv = np.unique(key[new], return_inverse=True)
            rest, t = np.divmod(uk, self.nt)
            gx, gy = np.divmod(rest, self.ny3)
            grid = np.stack([self.x0 + gx * self.cell3, self.y0 + gy * self.cell3,
                             t * self.HEADING_BIN], axis=1)
            vals = self.arena.footprint_distance(grid).astype(np.float32)
            self._f3[uk] = vals
            out[new] = vals[inv]
        return out, q


def _to_robot(pts: np.ndarray, poses: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    dx = pts[None, :, 0] - poses[:, None, 0]
    dy = pts[None, :, 1] - poses[:, None, 1]
    return np.stack([c[:, None] * dx + s[:, None] * dy, -s[:, None] * dx + c[:, None] * dy],
                    axis=-1)


def _corners(poses: np.ndarray, c: np.ndarray, s: np.ndarray) -> np.ndarray:
    x = poses[:, None, 0] + c[:, None] * _CORNERS[:, 0] - s[:, None] * _CORNERS[:, 1]
    y = poses[:, None, 1] + s[:, None] * _CORNERS[:, 0] + c[:, None] * _CORNERS[:, 1]
    return np.stack([x, y], axis=-1)


def _edges(polygons: list[np.ndarray]) -> np.ndarray:
    if not polygons:
        return np.zeros((0, 2, 2))
    return np.concatenate([np.stack([p, np.roll(p, -1, axis=0)], axis=1) for p in polygons])


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-12),
                0.0, 1.0)
    proj = a + t[..., None] * ab
    return np.hypot(p[..., 0] - proj[..., 0], p[..., 1] - proj[..., 1])


def _segments_cross(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray,
                    q2: np.ndarray) -> np.ndarray:
    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
        return np.sign((b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1])
                       - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0]))
    return ((orient(p1, p2, q1) * orient(p1, p2, q2) <= 0)
            & (orient(q1, q2, p1) * orient(q1, q2, p2) <= 0))


# ------------------------------------------------------------------ the arena file
def load_arena(path: str | Path) -> Arena:
    """Read and check an arena.json; every problem is one UsageError naming the file."""
    p = Path(path)
    hint = ('an arena is {"obstacles": [{"circle": {"x": 150, "y": 75, "r": 40}}, '
            '{"polygon": [[0, 200], [50, 200], [50, 260]]}], "bounds": [xmin, ymin, xmax, ymax]}'
            ' in mm')
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"--obstacles {p}: no such file", hint) from None
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as e:
        why = getattr(e, "strerror", None) or str(e).splitlines()[0][:120]
        raise UsageError(f"--obstacles {p}: cannot read it ({why})", hint) from None
    return arena_from_dict(d, str(p), hint)


def arena_from_dict(d: Any, source: str = "arena", hint: str = "") -> Arena:
    def bad(what: str) -> UsageError:
        return UsageError(f"{source}: {what}", hint or "see `manduca navigate --help`")

    if not isinstance(d, dict):
        raise bad("the top level is not a JSON object")
    unknown = set(d) - {"obstacles", "bounds"}
    if unknown:
        raise bad(f"unknown key {sorted(unknown)[0]!r} (expected obstacles and bounds)")
    obs = d.get("obstacles", [])
    if not isinstance(obs, list) or len(obs) > MAX_OBSTACLES:
        raise bad(f"obstacles must be a list of at most {MAX_OBSTACLES} objects")
    circles, polygons = [], []
    for n, o in enumerate(obs):
        if isinstance(o, dict) and set(o) == {"circle"} and isinstance(o["circle"], dict):
            c = o["circle"]
            vals = [_num(c.get(k), f"obstacles[{n}].circle.{k}", bad) for k in ("x", "y", "r")]
            if set(c) != {"x", "y", "r"} or vals[2] <= 0:
                raise bad(f"obstacles[{n}].circle needs x, y and a radius r > 0 (mm)")
            circles.append(vals)
        elif isinstance(o, dict) and set(o) == {"polygon"}:
            pts = o["polygon"]
            if not isinstance(pts, list) or len(pts) < 3 or not all(
                    isinstance(q, list) and len(q) == 2 for q in pts):
                raise bad(f"obstacles[{n}].polygon needs 3 or more [x, y] points")
            poly = np.array([[_num(v, f"obstacles[{n}].polygon", bad) for v in q] for q in pts])
            if abs(_area(poly)) < 1e-9:
                raise bad(f"obstacles[{n}].polygon has no area")
            polygons.append(poly)
        else:
            raise bad(f"obstacles[{n}] must be {{\"circle\": {{...}}}} or {{\"polygon\": [...]}}")
    bounds = d.get("bounds")
    if bounds is not None:
        if not isinstance(bounds, list) or len(bounds) != 4:
            raise bad("bounds must be [xmin, ymin, xmax, ymax]")
        b = [_num(v, "bounds", bad) for v in bounds]
        if not (b[0] < b[2] and b[1] < b[3]):
            raise bad("bounds must have xmin < xmax and ymin < ymax")
        bounds = (b[0], b[1], b[2], b[3])
    return Arena(np.array(circles).reshape(-1, 3), polygons, bounds)


def _num(v: Any, name: str, bad: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise bad(f"{name} must be a finite number, not {str(v)[:30]!r}")
    return float(v)


def _area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
