"""The footprint test of the arena: ``Arena.footprint_distance`` against a brute-force
distance between densely sampled outlines, and ``Arena.clear`` on batches of any size
against ``footprint_distance > margin``."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from matplotlib.path import Path as MplPath

from host.navigate.arena import HALF, arena_from_dict

STEP = 0.25  # mm between the brute force's outline samples


def _outline(pts: np.ndarray) -> np.ndarray:
    """Points every STEP mm along a closed polygon."""
    out = []
    for a, b in zip(pts, np.roll(pts, -1, axis=0), strict=True):
        n = max(1, math.ceil(np.hypot(*(b - a)) / STEP))
        out.append(a + np.arange(n)[:, None] / n * (b - a))
    return np.concatenate(out)


def _footprint(pose: np.ndarray) -> np.ndarray:
    c, s = math.cos(math.radians(pose[2])), math.sin(math.radians(pose[2]))
    corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * HALF
    return pose[:2] + corners @ np.array([[c, s], [-s, c]])


def _brute(pose: np.ndarray, obstacle: dict) -> float:
    """Distance between the footprint and one obstacle from sampled outlines: 0 when one
    outline has a sample inside the other."""
    fp = _footprint(pose)
    if "circle" in obstacle:
        c = obstacle["circle"]
        t = np.arange(0, 2 * math.pi, STEP / c["r"])
        poly = np.stack([c["x"] + c["r"] * np.cos(t), c["y"] + c["r"] * np.sin(t)], axis=1)
    else:
        poly = np.asarray(obstacle["polygon"], dtype=float)
    a = _outline(fp)
    b = _outline(poly) if "polygon" in obstacle else poly  # a circle is sampled already
    if MplPath(fp).contains_points(b).any() or MplPath(poly).contains_points(a).any():
        return 0.0
    return float(np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1]).min())


def _triangle(x: float, y: float, r: float, turn: float) -> dict:
    t = turn + np.array([0.0, 2.1, 4.2])
    return {"polygon": [[x + r * math.cos(a), y + r * math.sin(a)] for a in t]}


coords = st.floats(-150, 150)
obstacles = st.one_of(
    st.builds(lambda x, y, r: {"circle": {"x": x, "y": y, "r": r}}, coords, coords,
              st.floats(3, 60)),
    st.builds(_triangle, coords, coords, st.floats(5, 60), st.floats(0, 2 * math.pi)))
poses = st.tuples(st.floats(-100, 100), st.floats(-100, 100), st.floats(-180, 180))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(obstacle=obstacles, pose=poses)
def test_the_footprint_distance_is_the_outlines_distance(obstacle, pose):
    pose = np.array(pose)
    exact = float(arena_from_dict({"obstacles": [obstacle]}).footprint_distance(pose)[0])
    brute = _brute(pose, obstacle)
    # the sampled outlines miss a corner or an edge's nearest point by at most STEP
    assert exact <= brute + 1e-9
    assert brute <= exact + STEP + 1e-6


@settings(max_examples=40, deadline=None)
@given(obs=st.lists(obstacles, min_size=1, max_size=8), bounded=st.booleans(),
       n=st.sampled_from([1, 7, 300, 900]),
       seed=st.integers(0, 2**32 - 1))
def test_clear_is_the_footprint_distance_above_the_margin_in_any_batch(obs, bounded, n, seed):
    d = {"obstacles": obs}
    if bounded:
        d["bounds"] = [-300, -300, 300, 300]
    arena = arena_from_dict(d)
    rng = np.random.default_rng(seed)
    p = np.stack([rng.uniform(-320, 320, n), rng.uniform(-320, 320, n),
                  rng.uniform(-180, 180, n)], axis=1)
    margin = rng.uniform(0, 40, n)
    expected = arena.footprint_distance(p) > margin
    assert np.array_equal(arena.clear(p, margin), expected)
    # a pose checked alone gets the answer it gets in the batch
    for i in rng.integers(0, n, 5):
        assert arena.clear(p[i], margin[i])[0] == expected[i]
