"""The one pose-source interface and its registry.

A pose source tells the learner where the robot is, the way the paper's lab did
with a camera and Kinovea. ``start(dev)`` is called once with the open device
(a source may read its clock), ``pose()`` returns ``Pose(x_mm, y_mm, theta_deg,
device_t)`` in a fixed world frame, ``close()`` releases what it holds.

Sources that cannot give an absolute pose (a person with a ruler) override
``displacement()``, which the learner calls with the poses before and after a
transition; the default converts them to the robot frame at the start.

A new source (e.g. ``camera``) registers a factory with ``register("camera",
factory)``; ``--pose camera:ARG`` then builds it with ``factory(ARG, **context)``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from host.errors import UsageError
from host.learning.frame import Delta, Pose, robot_frame_delta


class PoseSource:
    """Base class of every pose source."""

    name = "base"
    spec = ""  # what the user typed, e.g. "csv:track.csv", for meta.json
    records = False  # takes ``record=DIR`` (--record): saves what it saw

    def start(self, dev: Any) -> None:
        """Called once with the open device before the first pose."""

    def pose(self) -> Pose:  # pragma: no cover - abstract
        raise NotImplementedError

    def displacement(self, before: Pose, after: Pose, src: str | None, dst: str) -> Delta:
        """Pose change of the transition ``src -> dst`` in the robot frame at its start."""
        return robot_frame_delta(before, after)

    def describe(self) -> dict[str, Any]:
        """What meta.json records about this source."""
        return {"name": self.name, "spec": self.spec}

    def close(self) -> None:
        """Release files, sockets or windows."""

    def __enter__(self) -> PoseSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


Factory = Callable[..., PoseSource]
_REGISTRY: dict[str, tuple[Factory, str]] = {}


def register(name: str, factory: Factory, usage: str) -> None:
    """Make ``--pose name[:ARG]`` build ``factory(ARG or None, **context)``."""
    _REGISTRY[name] = (factory, usage)


def available() -> dict[str, str]:
    """Registered source names and their usage text."""
    return {k: u for k, (_, u) in sorted(_REGISTRY.items())}


def make_pose_source(spec: str, **context: Any) -> PoseSource:
    """Build a pose source from ``--pose`` text such as ``sim``, ``csv:FILE`` or ``manual``.

    ``context`` carries what a source may need: ``port`` (the device URL the user
    gave), ``emulator`` (an in-process hil_sim Emulator), ``input``/``output``
    (for prompts).
    """
    name, _, arg = spec.partition(":")
    name = name.strip().lower()
    if name not in _REGISTRY:
        raise UsageError(f"--pose {spec!r}: no such pose source",
                         "use " + ", ".join(available().values()))
    factory, _usage = _REGISTRY[name]
    src = factory(arg or None, **context)
    src.spec = spec
    if context.get("record") and not src.records:
        src.close()
        raise UsageError(f"--record saves a camera's frames; --pose {name} has none",
                         "use --record with --pose camera:DEVICE")
    return src
