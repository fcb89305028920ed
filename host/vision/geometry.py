"""Marker poses from ``solvePnP``, projected onto the floor the world marker defines.

The world frame: origin at the world marker's centre, x along its x axis, y along its
y axis (the marker's "up" in its image), z out of the floor towards the camera. So θ is
anticlockwise seen from above, as the emulator's truth and the rewards define it.
A robot marker's pose is its centre projected along the floor's normal (its x, y in the
world frame); the robot's pose is the rear and front markers' midpoint and the
rear -> front heading, or a centre marker's position and x axis.

The camera is fixed, so the world reference is the pose of the world marker's corners
averaged over its first ``frames`` sightings (default 30), then held.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from host.vision.calib import Intrinsics
from host.vision.markers import MarkerLayout


def object_points(side_mm: float) -> np.ndarray:
    """A square marker's corners in its own frame, in ArUco order (TL, TR, BR, BL)."""
    h = side_mm / 2.0
    return np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)


def marker_pose(corners: np.ndarray, side_mm: float, cal: Intrinsics
                ) -> tuple[np.ndarray, np.ndarray] | None:
    """(R, t): the marker's frame in the camera's (mm), or None if solvePnP fails."""
    ok, rvec, tvec = cv2.solvePnP(object_points(side_mm), corners.astype(np.float64),
                                  cal.matrix, cal.dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if not ok:
        return None
    r, _ = cv2.Rodrigues(rvec)
    return r, tvec.ravel()


class WorldReference:
    """The world marker's pose in the camera, from its corners averaged over frames."""

    def __init__(self, side_mm: float, frames: int = 30):
        self.side_mm = side_mm
        self.frames = max(1, frames)
        self._sum = np.zeros((4, 2))
        self.count = 0
        self._pose: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def frozen(self) -> bool:
        return self.count >= self.frames

    @property
    def known(self) -> bool:
        return self._pose is not None

    def add(self, corners: np.ndarray, cal: Intrinsics) -> None:
        if self.frozen:
            return
        self._sum += corners
        self.count += 1
        self._pose = marker_pose(self._sum / self.count, self.side_mm, cal)

    def pose(self) -> tuple[np.ndarray, np.ndarray] | None:
        return self._pose

    def to_world(self, p_cam: np.ndarray) -> np.ndarray:
        """A point in camera coordinates -> world coordinates (mm)."""
        assert self._pose is not None
        r, t = self._pose
        return r.T @ (p_cam - t)

    def dir_to_world(self, v_cam: np.ndarray) -> np.ndarray:
        assert self._pose is not None
        return self._pose[0].T @ v_cam


@dataclass(frozen=True)
class RobotPose:
    """The robot's pose on the floor (mm, degrees) and the points it came from."""

    x: float
    y: float
    theta: float
    rear: tuple[float, float] | None = None
    front: tuple[float, float] | None = None


def robot_pose(seen: dict[int, np.ndarray], layout: MarkerLayout, cal: Intrinsics,
               world: WorldReference) -> RobotPose | str:
    """The robot's pose in one frame, or the reason there is none."""
    if not world.known:
        return f"the world marker {layout.world} has not been seen"
    if layout.centre is not None:
        c = seen.get(layout.centre)
        if c is None:
            return f"the centre marker {layout.centre} is not seen"
        mp = marker_pose(c, layout.size_mm, cal)
        if mp is None:
            return "solvePnP failed on the centre marker"
        p = world.to_world(mp[1])
        ax = world.dir_to_world(mp[0][:, 0])
        return RobotPose(float(p[0]), float(p[1]), math.degrees(math.atan2(ax[1], ax[0])))
    pts: dict[str, tuple[float, float]] = {}
    for end, mid in (("rear", layout.rear), ("front", layout.front)):
        c = seen.get(mid) if mid is not None else None
        if c is None:
            return f"the {end} marker {mid} is not seen"
        mp = marker_pose(c, layout.size_mm, cal)
        if mp is None:
            return f"solvePnP failed on the {end} marker"
        p = world.to_world(mp[1])
        pts[end] = (float(p[0]), float(p[1]))
    r, f = pts["rear"], pts["front"]
    th = math.degrees(math.atan2(f[1] - r[1], f[0] - r[0]))
    return RobotPose((r[0] + f[0]) / 2, (r[1] + f[1]) / 2, th, r, f)


class FramePoser:
    """Detections of successive frames -> robot poses, keeping the world reference."""

    def __init__(self, layout: MarkerLayout, cal: Intrinsics, world_frames: int = 30):
        self.layout = layout
        self.cal = cal
        self.world = WorldReference(layout.world_side, world_frames)

    def __call__(self, seen: dict[int, np.ndarray]) -> RobotPose | str:
        w = seen.get(self.layout.world)
        if w is not None:
            self.world.add(w, self.cal)
        return robot_pose(seen, self.layout, self.cal, self.world)
