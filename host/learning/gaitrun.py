"""Running a gait on board (RUN_GAIT) and measuring what it really did, per cycle.

The robot is first brought to the gait's first state and left to settle; then
one RUN_GAIT runs all cycles on the device. The pose is read when a transition
back to the first state is reported (the end of a cycle), so every cycle boundary
is read with the same small delay and consecutive differences are whole cycles;
the final pose is read after the settle time. A reported transition from a state
to itself (the device first making sure it is in the first state) is not part of
a cycle. A cycle's motion is expressed in the robot frame at
the cycle's start, the way the rewards are (DESIGN.md). The result is compared
with the prediction J of the rewards file (sum of the transitions' mean rewards,
divided by the learning weights to get mm and degrees).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from host.errors import DeviceError, UsageError
from host.learning.frame import Pose, robot_frame_delta
from host.learning.records import jsonable
from host.rewards import read_json, write_json_atomic


@dataclass
class GaitRun:
    states: list[str]
    cycles_asked: int
    dwell_s: float
    poses: list[Pose] = field(default_factory=list)  # start, then the end of every cycle
    transitions: list[dict[str, Any]] = field(default_factory=list)
    result: str = "ok"
    cycles_done: int = 0
    wall_s: float = 0.0
    device_s: float = 0.0
    predicted: dict[str, float] | None = None

    @property
    def per_cycle(self) -> list[tuple[float, float, float]]:
        return [tuple(robot_frame_delta(a, b)) for a, b in zip(self.poses, self.poses[1:],
                                                              strict=False)]

    def mean_per_cycle(self) -> dict[str, float]:
        pc = self.per_cycle
        if not pc:
            return {"x": 0.0, "y": 0.0, "theta": 0.0}
        m = np.mean(np.asarray(pc), axis=0)
        return {"x": float(m[0]), "y": float(m[1]), "theta": float(m[2])}

    def executed_json(self) -> dict[str, Any]:
        """The demo JSON's ``executed`` entry for this gait."""
        m = self.mean_per_cycle()
        return {"cycles": len(self.per_cycle), "dx_per_cycle": m["x"], "dy_per_cycle": m["y"],
                "dtheta_per_cycle": m["theta"], "predicted": self.predicted}

    def to_json(self) -> dict[str, Any]:
        return jsonable({"states": self.states, "cycles_asked": self.cycles_asked,
                         "cycles": len(self.per_cycle), "dwell_s": self.dwell_s,
                         "result": self.result, "poses": [list(p) for p in self.poses],
                         "per_cycle": self.per_cycle, "mean_per_cycle": self.mean_per_cycle(),
                         "predicted": self.predicted, "wall_s": self.wall_s,
                         "device_s": self.device_s, "transitions": self.transitions})

    def save(self, path: str | Path) -> None:
        write_json_atomic(path, self.to_json())


def load_gait_run(path: str | Path, hint: str) -> dict[str, Any]:
    """A saved GaitRun (``to_json``), its keys checked to have the shapes readers use
    (a lost pose is null); a damaged file is one UsageError with ``hint``."""
    d = read_json(path, hint)
    if not isinstance(d, dict) or not _is_gait(d):
        raise UsageError(f"{path}: not an executed gait (states, poses and per_cycle lists)",
                         hint)
    return d


def _is_gait(d: dict[str, Any]) -> bool:
    states, poses, cycles = d.get("states"), d.get("poses") or [], d.get("per_cycle") or []
    return (isinstance(states, list) and all(isinstance(s, str) for s in states)
            and isinstance(d.get("task") or "", str)
            and isinstance(d.get("predicted") or {}, dict)
            and _rows(poses, 3) and _rows(cycles, 3))


def _rows(v: Any, width: int) -> bool:
    """Rows of the same length, ``width`` or more numbers each (poses also carry the time)."""
    return isinstance(v, list) and all(
        numbers(r) and len(r) >= width and len(r) == len(v[0]) for r in v)


def numbers(r: Any) -> bool:
    """A list of numbers (or nulls: a value that was lost)."""
    return isinstance(r, list) and all(
        x is None or (isinstance(x, int | float) and not isinstance(x, bool)) for x in r)


def predicted_per_cycle(rewards: Any, states: list[str]) -> dict[str, float]:
    """J of the gait from the rewards file, in mm and degrees per cycle."""
    from host.gaits import score

    j = score(rewards, states)
    w = (rewards.meta or {}).get("weights") or {}
    return {a: float(j[a]) / float(w.get(a, 1.0)) for a in ("x", "y", "theta")}


def execute_gait(dev: Any, pose: Any, states: list[str], cycles: int, dwell_s: float = 0.0,
                 settle_s: float = 0.3) -> GaitRun:
    """Run ``states`` for ``cycles`` cycles on board and measure every cycle."""
    run = GaitRun(list(states), cycles, dwell_s)
    from host.learning.runner import clear_benign_faults

    w0, d0 = time.monotonic(), dev.device_time()
    st = clear_benign_faults(dev)
    if st.faults:
        raise DeviceError(f"a fault is active on the device ({', '.join(sorted(st.faults))}); "
                          "motion is refused", "fix the cause, then `manduca clear`")
    if st.state != states[0]:
        tr = dev.set_state(states[0])
        if not tr.ok:
            raise DeviceError(f"could not reach the gait's first state {states[0]}: {tr.result}",
                              "check `manduca status`; clear a fault with `manduca clear`")
    dev.wait_device(settle_s)
    run.poses.append(pose.pose())
    n = 0  # transitions of the cycle proper (the device may first report a move to states[0])
    for ev in dev.run_gait(states, cycles, dwell_s):
        if hasattr(ev, "to_state"):
            run.transitions.append({"from": ev.from_state, "to": ev.to_state,
                                    "result": ev.result, "duration_s": ev.duration_s,
                                    "device_t": ev.device_time_s,
                                    "step": getattr(ev, "gait_step", None)})
            if ev.from_state == ev.to_state:
                continue  # standing still: the gait's start, not part of a cycle
            n += 1
            if ev.ok and ev.to_state == states[0]:
                run.poses.append(pose.pose())  # a cycle ended
        else:
            run.result = ev.result
            run.cycles_done = ev.cycles_done if ev.cycles_done is not None else n // len(states)
    dev.wait_device(settle_s)
    if len(run.poses) > 1 and run.transitions and run.transitions[-1]["to"] == states[0]:
        run.poses[-1] = pose.pose()  # the last complete cycle, measured at rest
    run.wall_s, run.device_s = time.monotonic() - w0, dev.device_time() - d0
    return run
