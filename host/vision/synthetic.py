"""A synthetic camera: rendered frames of the emulator's ground truth, for tests and benches.

A pinhole camera with known intrinsics and lens distortion looks down (tilted) at the
floor. On the floor lies the world marker; on each of the robot's friction mechanisms
sits a marker, ``height_mm`` above the floor, centred on the truth's contact point and
turned with the robot's heading. Each frame is rendered exactly: every planar patch
(floor, body, markers made by ``cv2.aruco.generateImageMarker``) goes through its
homography into an undistorted image, which the lens distortion then remaps; after that
come uneven lighting, blur, sensor noise and, now and then, a hand over a marker.

``scene.truth_in_world(truth)`` gives the truth in the world marker's frame, which is
what the camera pose source reports. The same camera renders ChArUco board views for
calibration tests (``charuco_view``). ``SyntheticCamera`` serves it as the
``camera:synthetic`` device, reading the truth of the emulator that drives the device
(through the ``sim`` pose source).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from host.vision.capture import register_device
from host.vision.markers import MarkerLayout

_MARGIN = 0.2  # the undistorted canvas extends this far beyond the frame on each side


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


@dataclass
class PinholeCamera:
    """Intrinsics, distortion and pose (world -> camera: X_c = R X_w + t), mm and px."""

    width: int
    height: int
    matrix: np.ndarray
    dist: np.ndarray
    r: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))
    _maps: tuple[np.ndarray, np.ndarray] | None = None

    @classmethod
    def looking_down(cls, width: int = 1280, height: int = 720, field_mm: float = 600.0,
                     tilt_deg: float = 12.0, centre: tuple[float, float] = (160.0, 80.0),
                     fx: float | None = None, dist: tuple[float, ...] = (
                         -0.12, 0.05, 0.0006, -0.0004, 0.0)) -> PinholeCamera:
        """A camera whose view is ``field_mm`` wide on the floor, aimed at ``centre``."""
        f = fx if fx is not None else 0.86 * width
        k = np.array([[f, 0, width / 2 + 3.5], [0, f * 1.002, height / 2 - 2.5], [0, 0, 1]])
        dist_h = field_mm * f / width  # distance along the optical axis to the floor
        tilt = math.radians(tilt_deg)
        axes = np.column_stack([[1, 0, 0], [0, -1, 0], [0, 0, -1.0]])  # camera axes, world
        r_wc = axes @ _rot_x(-tilt)
        z_axis = r_wc[:, 2]
        pos = np.array([centre[0], centre[1], 0.0]) - z_axis * dist_h
        r = r_wc.T
        return cls(width, height, k, np.array(dist, dtype=np.float64), r, -r @ pos)

    def project(self, pts: np.ndarray) -> np.ndarray:
        rvec, _ = cv2.Rodrigues(self.r)
        img, _ = cv2.projectPoints(pts.reshape(-1, 1, 3).astype(np.float64), rvec, self.t,
                                   self.matrix, self.dist)
        return img.reshape(-1, 2)

    def canvas(self) -> tuple[np.ndarray, int, int]:
        """The undistorted canvas's matrix and size (the frame plus margins)."""
        mx, my = int(self.width * _MARGIN), int(self.height * _MARGIN)
        k = self.matrix.copy()
        k[0, 2] += mx
        k[1, 2] += my
        return k, self.width + 2 * mx, self.height + 2 * my

    def maps(self) -> tuple[np.ndarray, np.ndarray]:
        """For each distorted pixel, where it is in the undistorted canvas (cv2.remap)."""
        if self._maps is None:
            k, _w, _h = self.canvas()
            u, v = np.meshgrid(np.arange(self.width, dtype=np.float64),
                               np.arange(self.height, dtype=np.float64))
            pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
            crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)
            und = cv2.undistortPoints(pts, self.matrix, self.dist, R=None, P=k, criteria=crit)
            und = und.reshape(self.height, self.width, 2).astype(np.float32)
            self._maps = (und[..., 0].copy(), und[..., 1].copy())
        return self._maps

    def plane_homography(self, origin: np.ndarray, a: np.ndarray, b: np.ndarray,
                         r: np.ndarray | None = None, t: np.ndarray | None = None
                         ) -> np.ndarray:
        """Plane coordinates (u, v) -> undistorted canvas pixels, for origin + u a + v b."""
        r = self.r if r is None else r
        t = self.t if t is None else t
        k, _w, _h = self.canvas()
        return k @ np.column_stack([r @ a, r @ b, r @ origin + t])


def _texture_to_plane(px_per_mm: float, w_px: int, h_px: int, flip_y: bool) -> np.ndarray:
    """Texture pixel (i, j) -> centred plane coordinates; y up if ``flip_y``. A pixel's
    centre is half a pixel inside the texture's edge (OpenCV's convention)."""
    s = 1.0 / px_per_mm
    sy = -s if flip_y else s
    return np.array([[s, 0, s * (0.5 - w_px / 2)], [0, sy, sy * (0.5 - h_px / 2)], [0, 0, 1]])


def _warp_into(canvas: np.ndarray, tex: np.ndarray, h: np.ndarray) -> None:
    """Draw a texture through homography ``h`` into the canvas (its bounding box only)."""
    th, tw = tex.shape[:2]
    corners = np.array([[0, 0], [tw, 0], [tw, th], [0, th]], dtype=np.float64)
    pc = cv2.perspectiveTransform(corners.reshape(-1, 1, 2), h).reshape(-1, 2)
    x0, y0 = np.floor(pc.min(axis=0)).astype(int) - 1
    x1, y1 = np.ceil(pc.max(axis=0)).astype(int) + 1
    x0, y0 = max(x0, 0), max(y0, 0)
    x1, y1 = min(x1, canvas.shape[1]), min(y1, canvas.shape[0])
    if x1 <= x0 or y1 <= y0:
        return
    shift = np.array([[1, 0, -x0], [0, 1, -y0], [0, 0, 1.0]]) @ h
    roi = canvas[y0:y1, x0:x1]
    cv2.warpPerspective(tex, shift, (x1 - x0, y1 - y0), dst=roi, flags=cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_TRANSPARENT)


@dataclass
class Scene:
    """The floor, the world marker and the robot's markers, seen by a ``PinholeCamera``.

    ``world_at`` is the world marker's centre and angle (mm, mm, deg) in the emulator's
    frame; ``height_mm`` is how far the robot's markers sit above the floor.
    """

    camera: PinholeCamera = field(default_factory=PinholeCamera.looking_down)
    layout: MarkerLayout = field(default_factory=MarkerLayout)
    world_at: tuple[float, float, float] = (-150.0, -110.0, 10.0)
    height_mm: float = 18.0
    noise: float = 3.0  # grey levels, rms
    blur: float = 0.7  # px, Gaussian sigma
    occlusion: float = 0.05  # chance that a frame has a hand over a robot marker
    seed: int = 0
    _tex: dict[tuple[int, int], np.ndarray] = field(default_factory=dict)
    _gain: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)

    # ------------------------------------------------------------ frames
    def to_world(self, x: float, y: float) -> tuple[float, float]:
        """An emulator-frame point in the world marker's frame."""
        cx, cy, a = self.world_at
        c, s = math.cos(math.radians(a)), math.sin(math.radians(a))
        dx, dy = x - cx, y - cy
        return c * dx + s * dy, -s * dx + c * dy

    def truth_in_world(self, truth: dict[str, Any]) -> tuple[float, float, float]:
        """The truth's (x, y, theta) in the world marker's frame."""
        x, y = self.to_world(float(truth["x_mm"]), float(truth["y_mm"]))
        return x, y, float(truth["theta_deg"]) - self.world_at[2]

    # ------------------------------------------------------------ rendering
    def _marker_texture(self, mid: int, side_px: float) -> np.ndarray:
        cells = self.layout.dictionary().markerSize + 2
        ppc = max(3, int(round(side_px / cells)))
        key = (mid, ppc)
        if key not in self._tex:
            img = cv2.aruco.generateImageMarker(self.layout.dictionary(), mid, cells * ppc, 1)
            self._tex[key] = np.pad(img, ppc, constant_values=255)  # the white quiet zone
        return self._tex[key]

    def _draw_marker(self, canvas: np.ndarray, mid: int, side: float, centre: np.ndarray,
                     heading: float) -> None:
        a = np.array([math.cos(heading), math.sin(heading), 0.0])
        b = np.array([-math.sin(heading), math.cos(heading), 0.0])
        depth = float((self.camera.r @ centre + self.camera.t)[2])
        side_px = side * self.camera.matrix[0, 0] / max(depth, 1.0)
        tex = self._marker_texture(mid, side_px)
        cells = self.layout.dictionary().markerSize + 2
        ppc = (tex.shape[0] / (cells + 2))
        px_per_mm = ppc * cells / side
        h = self.camera.plane_homography(centre, a, b) @ _texture_to_plane(
            px_per_mm, tex.shape[1], tex.shape[0], flip_y=True)
        _warp_into(canvas, tex, h)

    def _body(self, canvas: np.ndarray, rear: np.ndarray, front: np.ndarray) -> None:
        ax = front - rear
        n = np.array([-ax[1], ax[0], 0.0]) / max(np.linalg.norm(ax), 1e-9)
        ext = ax / max(np.linalg.norm(ax), 1e-9) * 25.0
        quad = [rear - ext + 30 * n, front + ext + 30 * n, front + ext - 30 * n,
                rear - ext - 30 * n]
        k, _w, _h = self.camera.canvas()
        pts, _ = cv2.projectPoints(np.array(quad), cv2.Rodrigues(self.camera.r)[0],
                                   self.camera.t, k, None)
        cv2.fillConvexPoly(canvas, np.round(pts.reshape(-1, 2) * 16).astype(np.int32), 70,
                           lineType=cv2.LINE_AA, shift=4)

    def render(self, truth: dict[str, Any]) -> np.ndarray:
        """One grey frame of the truth (emulator frame: ``rear``/``front`` contact points and
        ``theta_deg``)."""
        _k, cw, ch = self.camera.canvas()
        canvas = np.full((ch, cw), 150, np.uint8)
        lay = self.layout
        self._draw_marker(canvas, lay.world, lay.world_side, np.zeros(3), 0.0)
        th = math.radians(float(truth["theta_deg"]) - self.world_at[2])
        ends = {}
        for end in ("rear", "front"):
            x, y = self.to_world(float(truth[end]["x_mm"]), float(truth[end]["y_mm"]))
            ends[end] = np.array([x, y, self.height_mm])
        self._body(canvas, ends["rear"], ends["front"])
        if lay.centre is not None:
            self._draw_marker(canvas, lay.centre, lay.size_mm, (ends["rear"] + ends["front"]) / 2,
                              th)
        else:
            for end in ("rear", "front"):
                mid = getattr(lay, end)
                if mid is not None:
                    self._draw_marker(canvas, mid, lay.size_mm, ends[end], th)
        return self._finish(canvas, [ends["rear"], ends["front"]])

    def _finish(self, canvas: np.ndarray, occludable: list[np.ndarray]) -> np.ndarray:
        mx, my = self.camera.maps()
        img = cv2.remap(canvas, mx, my, cv2.INTER_LINEAR, borderValue=150)
        if self._gain is None:
            h, w = img.shape
            yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
            r2 = ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / (w * w / 4)
            self._gain = (0.95 + 0.25 * xx / w - 0.2 * yy / h - 0.25 * r2).astype(np.float32)
        f = img.astype(np.float32) * self._gain
        if self.blur > 0:
            f = cv2.GaussianBlur(f, (0, 0), self.blur)
        if self.noise > 0:
            f += self.rng.standard_normal(f.shape, dtype=np.float32) * self.noise
        if occludable and self.rng.random() < self.occlusion:
            p = self.camera.project(occludable[int(self.rng.integers(len(occludable)))])[0]
            cv2.ellipse(f, (int(p[0]), int(p[1])), (45, 30), float(self.rng.uniform(0, 180)),
                        0, 360, 40.0, -1)
        return np.clip(f, 0, 255).astype(np.uint8)

    # ------------------------------------------------------------ calibration views
    def charuco_view(self, board: Any, board_mm: tuple[float, float], rvec: np.ndarray,
                     centre_cam: np.ndarray, px_per_mm: float = 4.0) -> np.ndarray:
        """A ChArUco board (``cv2.aruco.CharucoBoard``, ``board_mm`` wide and high) whose
        centre is at ``centre_cam`` (camera frame, mm), turned by ``rvec``."""
        w_px, h_px = int(board_mm[0] * px_per_mm), int(board_mm[1] * px_per_mm)
        tex = board.generateImage((w_px, h_px), marginSize=0, borderBits=1)
        tex = np.pad(tex, int(8 * px_per_mm), constant_values=255)
        r, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))
        _k, cw, ch = self.camera.canvas()
        canvas = np.full((ch, cw), 110, np.uint8)
        h = self.camera.plane_homography(np.zeros(3), np.array([1.0, 0, 0]),
                                         np.array([0, 1.0, 0]), r, np.asarray(centre_cam)
                                         ) @ _texture_to_plane(px_per_mm, tex.shape[1],
                                                               tex.shape[0], flip_y=False)
        _warp_into(canvas, tex, h)
        return self._finish(canvas, [])


def charuco_poses(n: int, seed: int = 0, distance_mm: tuple[float, float] = (420, 620)
                  ) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` board poses (rvec, centre in the camera frame) spread over angles and the frame."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        ax, ay = rng.uniform(-0.6, 0.6, 2)
        r = _rot_x(ax) @ _rot_y(ay) @ _rot_z(rng.uniform(-0.3, 0.3))
        z = rng.uniform(*distance_mm)
        sx, sy = [(-1, -1), (1, -1), (1, 1), (-1, 1), (0, 0)][i % 5]
        c = np.array([sx * 0.22 * z + rng.uniform(-20, 20), sy * 0.1 * z + rng.uniform(-15, 15),
                      z])
        out.append((cv2.Rodrigues(r)[0].ravel(), c))
    return out


class SyntheticCamera:
    """The ``camera:synthetic`` device: frames of ``truth()`` paced at ``fps`` (host time).

    Each frame is stamped with the host's monotonic time of its truth read, as a real
    camera's frame is stamped at its exposure.
    """

    def __init__(self, scene: Scene, truth: Callable[[], dict[str, Any]], fps: float = 15.0):
        self.scene = scene
        self.truth = truth
        self.fps = fps
        self.period = 1.0 / fps
        self._next = time.monotonic()
        self.size = (scene.camera.width, scene.camera.height)
        self.frames = 0

    def read(self) -> tuple[np.ndarray, float] | None:
        now = time.monotonic()
        if now < self._next:
            time.sleep(self._next - now)  # a camera's read blocks until its next frame
        self._next = max(self._next + self.period, time.monotonic())
        h0 = time.monotonic()
        t = self.truth()
        stamp = (h0 + time.monotonic()) / 2
        self.frames += 1
        return self.scene.render(t), stamp

    def close(self) -> None:
        pass


def open_synthetic(layout: MarkerLayout | None = None, width: int | None = None,
                   height: int | None = None, fps: float | None = None, port: Any = None,
                   emulator: Any = None, **_: Any) -> SyntheticCamera:
    """``camera:synthetic``: a rendered camera of the emulator behind ``port`` (or the
    in-process ``emulator``); ``width``/``height`` (default 1280x720), ``fps`` (15)."""
    from host.pose.sim import SimPose

    w = width or 1280
    h = height or (w * 9 // 16)
    truth = SimPose(emulator=emulator, port=port if isinstance(port, str) else None)
    truth.start(None)
    scene = Scene(camera=PinholeCamera.looking_down(w, h), layout=layout or MarkerLayout())
    cam = SyntheticCamera(scene, truth.truth, fps or 15.0)
    cam.close = truth.close  # type: ignore[method-assign]
    return cam


register_device("synthetic", open_synthetic)
