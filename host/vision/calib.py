"""Camera intrinsics: the ``cam.toml`` file, nominal values, and ChArUco calibration.

``cam.toml`` (written by ``manduca camera calibrate``)::

    format = "manduca.camera/1"
    width = 1280
    height = 720
    camera_matrix = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]
    distortion = [k1, k2, p1, p2, k3]
    rms_px = 0.21
    views = 14
    board = "charuco:7x5,30,22"

A frame of another size with the same aspect ratio scales the matrix; another aspect
ratio is refused. Without a file the source runs from nominal intrinsics (focal length
= frame width, principal point at the centre, no distortion) and says so.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from host.errors import UsageError
from host.vision.markers import DICTS, grey

FORMAT = "manduca.camera/1"
MAX_RMS_PX = 1.0
MIN_VIEWS = 6
MIN_CORNERS = 8  # ChArUco corners a view needs to count


@dataclass
class Intrinsics:
    """Pinhole matrix and OpenCV distortion (k1, k2, p1, p2[, k3 ...]) at a frame size."""

    width: int
    height: int
    matrix: np.ndarray  # 3x3
    dist: np.ndarray  # (n,)
    rms_px: float | None = None
    views: int | None = None
    board: str | None = None
    source: str = "nominal"

    @property
    def fx(self) -> float:
        return float(self.matrix[0, 0])

    def at_size(self, width: int, height: int) -> Intrinsics:
        """The same camera at another frame size (same aspect ratio)."""
        if (width, height) == (self.width, self.height):
            return self
        if abs(width * self.height - height * self.width) > max(width, height):
            raise UsageError(f"the calibration is for {self.width}x{self.height} frames, the "
                             f"camera gives {width}x{height} (another aspect ratio)",
                             "calibrate at this frame size, or set width=/height= on the "
                             "camera to the calibrated size")
        s = width / self.width
        m = self.matrix.copy()
        m[:2] *= s
        return Intrinsics(width, height, m, self.dist.copy(), self.rms_px, self.views,
                          self.board, self.source)

    def describe(self) -> dict[str, Any]:
        return {"source": self.source, "width": self.width, "height": self.height,
                "fx": self.fx, "fy": float(self.matrix[1, 1]), "rms_px": self.rms_px}


def nominal(width: int, height: int) -> Intrinsics:
    m = np.array([[width, 0, width / 2], [0, width, height / 2], [0, 0, 1]], dtype=np.float64)
    return Intrinsics(width, height, m, np.zeros(5), source="nominal")


def _fmt(v: float) -> str:
    return repr(float(v))


def save(cal: Intrinsics, path: str | Path) -> None:
    m = cal.matrix
    rows = ", ".join("[" + ", ".join(_fmt(x) for x in r) + "]" for r in m)
    lines = [f'format = "{FORMAT}"', f"width = {cal.width}", f"height = {cal.height}",
             f"camera_matrix = [{rows}]",
             "distortion = [" + ", ".join(_fmt(x) for x in cal.dist.ravel()) + "]"]
    if cal.rms_px is not None:
        lines.append(f"rms_px = {_fmt(cal.rms_px)}")
    if cal.views is not None:
        lines.append(f"views = {cal.views}")
    if cal.board:
        lines.append(f'board = "{cal.board}"')
    Path(path).write_text("# manduca camera calibration\n" + "\n".join(lines) + "\n")


def load(path: str | Path) -> Intrinsics:
    """Read ``cam.toml``; UsageError naming what is wrong with it."""
    p = Path(path)
    hint = "write it with `manduca camera calibrate --out cam.toml`"
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"calibration file {p}: no such file", hint) from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise UsageError(f"calibration file {p} is not TOML ({e})", hint) from None
    if doc.get("format") != FORMAT:
        raise UsageError(f"calibration file {p}: format is {doc.get('format')!r}, "
                         f"not {FORMAT!r}", hint)
    try:
        w, h = int(doc["width"]), int(doc["height"])
        m = np.array(doc["camera_matrix"], dtype=np.float64)
        d = np.array(doc["distortion"], dtype=np.float64).ravel()
    except KeyError as e:
        raise UsageError(f"calibration file {p}: {e.args[0]} is missing", hint) from None
    except (TypeError, ValueError):
        raise UsageError(f"calibration file {p}: width, height, camera_matrix or distortion "
                         "is not numeric", hint) from None
    ok = (m.shape == (3, 3) and d.size in (4, 5, 8, 12, 14) and w > 0 and h > 0
          and np.isfinite(m).all() and np.isfinite(d).all() and m[0, 0] > 0 and m[1, 1] > 0
          and np.allclose(m[2], [0, 0, 1]))
    if not ok:
        raise UsageError(f"calibration file {p}: camera_matrix must be 3x3 [[fx,0,cx],"
                         "[0,fy,cy],[0,0,1]] and distortion 4, 5, 8, 12 or 14 numbers", hint)
    rms = doc.get("rms_px")
    return Intrinsics(w, h, m, d, float(rms) if isinstance(rms, int | float) else None,
                      doc.get("views"), doc.get("board"), source=str(p))


# ---------------------------------------------------------------- ChArUco boards

@dataclass(frozen=True)
class BoardSpec:
    squares_x: int
    squares_y: int
    square_mm: float
    marker_mm: float
    dict_name: str = "4X4_50"

    @property
    def text(self) -> str:
        return f"charuco:{self.squares_x}x{self.squares_y},{self.square_mm:g},{self.marker_mm:g}"

    def board(self) -> Any:
        d = cv2.aruco.getPredefinedDictionary(DICTS[self.dict_name])
        return cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_mm,
                                      self.marker_mm, d)


def parse_board(text: str, dict_name: str = "4X4_50") -> BoardSpec:
    """``charuco:7x5,30,22`` -> BoardSpec (squares across x down, square and marker mm)."""
    hint = "e.g. --board charuco:7x5,30,22 (7x5 squares of 30 mm, 22 mm markers)"
    kind, _, rest = text.partition(":")
    if kind.strip().lower() != "charuco":
        raise UsageError(f"--board {text!r}: only ChArUco boards are supported", hint)
    try:
        sq, smm, mmm = rest.split(",")
        sx, sy = (int(v) for v in sq.lower().split("x"))
        spec = BoardSpec(sx, sy, float(smm), float(mmm), dict_name)
    except ValueError:
        raise UsageError(f"--board {text!r} is not SQUARESxSQUARES,SQUARE_MM,MARKER_MM",
                         hint) from None
    if min(sx, sy) < 3 or max(sx, sy) > 40:
        raise UsageError(f"--board {text!r}: a board has 3..40 squares a side", hint)
    if not 0 < spec.marker_mm < spec.square_mm or not math.isfinite(spec.square_mm):
        raise UsageError(f"--board {text!r}: the marker must be smaller than the square", hint)
    n = cv2.aruco.getPredefinedDictionary(DICTS[dict_name]).bytesList.shape[0]
    if (sx * sy) // 2 > n:
        raise UsageError(f"--board {text!r} needs {(sx * sy) // 2} markers, DICT_{dict_name} "
                         f"has {n}", "use a bigger dictionary with --dict")
    return spec


@dataclass
class Calibration:
    intrinsics: Intrinsics
    rms_px: float
    views_used: int
    views_seen: int


def board_view(detector: Any, board: Any, frame: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray] | None:
    """Object and image points of the ChArUco corners in one frame (None if too few)."""
    ch_corners, ch_ids, _mc, _mi = detector.detectBoard(grey(frame))
    if ch_ids is None or len(ch_ids) < MIN_CORNERS:
        return None
    obj, img = board.matchImagePoints(ch_corners, ch_ids)
    if obj is None or len(obj) < MIN_CORNERS:
        return None
    return obj.astype(np.float32), img.astype(np.float32)


def calibrate(spec: BoardSpec, frames: Iterable[np.ndarray]) -> Calibration:
    """Intrinsics from views of a ChArUco board; UsageError if too few views or RMS > 1 px."""
    board = spec.board()
    detector = cv2.aruco.CharucoDetector(board)
    objs, imgs, size, seen = [], [], None, 0
    for f in frames:
        seen += 1
        size = (f.shape[1], f.shape[0])
        v = board_view(detector, board, f)
        if v is not None:
            objs.append(v[0])
            imgs.append(v[1])
    if len(objs) < MIN_VIEWS or size is None:
        raise UsageError(f"the board was found in {len(objs)} of {seen} views; calibration "
                         f"needs at least {MIN_VIEWS}",
                         f"show the whole {spec.text} board at {MIN_VIEWS}+ angles and "
                         "distances, filling the frame's corners too")
    rms, m, d, _r, _t = cv2.calibrateCamera(objs, imgs, size, None, None)
    cal = Intrinsics(size[0], size[1], m, d.ravel(), float(rms), len(objs), spec.text,
                     source="calibration")
    if not math.isfinite(rms) or rms > MAX_RMS_PX:
        raise UsageError(f"calibration RMS reprojection error {rms:.2f} px is above "
                         f"{MAX_RMS_PX:g} px ({len(objs)} views)",
                         "check the board's measurements (--board), keep it flat, avoid "
                         "motion blur, and drop blurred views")
    return Calibration(cal, float(rms), len(objs), seen)
