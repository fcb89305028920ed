"""Pose sources: where the robot is, for learning and for measuring gaits.

``make_pose_source("sim" | "csv:FILE" | "manual" | "camera:DEVICE" | "video:FILE",
**context)`` builds one; ``register(name, factory, usage)`` adds a new kind.
"""

from host.learning.frame import Delta, Pose, robot_frame_delta
from host.pose import camera, csv_source, manual, sim  # noqa: F401  (register the built-in sources)
from host.pose.base import PoseSource, available, make_pose_source, register

__all__ = ["Delta", "Pose", "PoseSource", "available", "make_pose_source", "register",
           "robot_frame_delta"]
