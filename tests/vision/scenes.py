"""Shared helpers of the vision tests: truth poses and their rendered frames."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from host.vision.calib import Intrinsics
from host.vision.synthetic import Scene


def truth_at(x: float, y: float, theta: float, half_chord: float = 55.0) -> dict[str, Any]:
    """An emulator-style truth: centre, heading and the two contact points."""
    c, s = math.cos(math.radians(theta)), math.sin(math.radians(theta))
    return {"x_mm": x, "y_mm": y, "theta_deg": theta,
            "rear": {"x_mm": x - half_chord * c, "y_mm": y - half_chord * s},
            "front": {"x_mm": x + half_chord * c, "y_mm": y + half_chord * s}}


def random_truths(n: int, seed: int) -> list[dict[str, Any]]:
    rng = np.random.default_rng(seed)
    return [truth_at(rng.uniform(-60, 60), rng.uniform(-50, 50), rng.uniform(-40, 40),
                     rng.uniform(45, 62)) for _ in range(n)]


def true_intrinsics(scene: Scene) -> Intrinsics:
    c = scene.camera
    return Intrinsics(c.width, c.height, c.matrix, c.dist, source="truth")


def angle_diff(a: float, b: float) -> float:
    return (a - b + 180.0) % 360.0 - 180.0
