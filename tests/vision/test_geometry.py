"""The floor projection on exact corners (no image): any camera placement, marker height
and robot pose give back the robot's pose in the world marker's frame."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from host.vision.geometry import FramePoser, object_points
from host.vision.markers import MarkerLayout
from host.vision.synthetic import PinholeCamera, Scene, _rot_z
from tests.vision.scenes import angle_diff, true_intrinsics, truth_at


def _corners(scene: Scene, centre: tuple[float, float, float], heading_deg: float,
             side: float) -> np.ndarray:
    r = _rot_z(math.radians(heading_deg))
    return scene.camera.project((r @ object_points(side).T).T + np.array(centre)).astype(
        np.float32)


@given(x=st.floats(-80, 80), y=st.floats(-60, 60), th=st.floats(-180, 180),
       tilt=st.floats(0, 30), height=st.floats(0, 40), world=st.floats(-180, 180))
def test_exact_corners_give_the_exact_pose(x, y, th, tilt, height, world):
    lay = MarkerLayout(world_size_mm=60)
    scene = Scene(camera=PinholeCamera.looking_down(tilt_deg=tilt), layout=lay,
                  world_at=(-150.0, -110.0, world), height_mm=height)
    t = truth_at(x, y, th)
    wth = th - world
    seen = {0: _corners(scene, (0, 0, 0), 0, 60)}
    for end, mid in (("rear", 1), ("front", 2)):
        px, py = scene.to_world(t[end]["x_mm"], t[end]["y_mm"])
        seen[mid] = _corners(scene, (px, py, height), wth, lay.size_mm)
    p = FramePoser(lay, true_intrinsics(scene), 1)(seen)
    ex, ey, eth = scene.truth_in_world(t)
    assert not isinstance(p, str)
    assert math.hypot(p.x - ex, p.y - ey) < 0.01 and abs(angle_diff(p.theta, eth)) < 0.01
