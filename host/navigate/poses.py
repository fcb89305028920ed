"""SE(2) poses (x mm, y mm, θ degrees) as numpy rows, composed the way DESIGN.md says.

A displacement ``d`` = (dx, dy, dθ) is measured in the robot frame at its start:
``compose(p, d)`` moves pose ``p`` by (dx, dy) rotated by p's heading, then turns it
by dθ. Every function takes one pose (shape (3,)) or many (shape (n, 3)).
"""

from __future__ import annotations

import numpy as np


def compose(p: np.ndarray, d: np.ndarray) -> np.ndarray:
    """World pose after displacement ``d`` (robot frame at ``p``) from pose ``p``."""
    p, d = np.asarray(p, dtype=float), np.asarray(d, dtype=float)
    r = np.radians(p[..., 2])
    c, s = np.cos(r), np.sin(r)
    x = p[..., 0] + c * d[..., 0] - s * d[..., 1]
    y = p[..., 1] + s * d[..., 0] + c * d[..., 1]
    return np.stack([x, y, p[..., 2] + d[..., 2]], axis=-1)


def relative(p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """The displacement from ``p0`` to ``p1`` in the robot frame at ``p0`` (θ wrapped)."""
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    r = np.radians(p0[..., 2])
    c, s = np.cos(r), np.sin(r)
    dx, dy = p1[..., 0] - p0[..., 0], p1[..., 1] - p0[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap(p1[..., 2] - p0[..., 2])],
                    axis=-1)


def power(d: np.ndarray, k: int) -> np.ndarray:
    """``d`` composed with itself ``k`` times (k cycles of one gait), from the origin."""
    out = np.zeros(3)
    for _ in range(k):
        out = compose(out, d)
    return out


def wrap(a: np.ndarray | float) -> np.ndarray:
    """Angles in degrees wrapped to [-180, 180)."""
    return (np.asarray(a, dtype=float) + 180.0) % 360.0 - 180.0


def error(p: np.ndarray, goal: np.ndarray) -> tuple[float, float]:
    """(distance in mm, |heading difference| in degrees) between a pose and the goal."""
    p, goal = np.asarray(p, dtype=float), np.asarray(goal, dtype=float)
    return (float(np.hypot(p[0] - goal[0], p[1] - goal[1])),
            float(abs(wrap(p[2] - goal[2]))))
