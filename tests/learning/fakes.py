"""A small fake device and pose source for the learning unit tests.

The fake robot moves in the plane: a transition src -> dst adds the robot-frame
motion ``table[(src, dst)]`` (plus seeded Gaussian noise) to its world pose.
Failures are scripted per call number. Device time advances by a fixed duration
per transition and by ``wait_device``.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from host.device import GaitDone, Status, Transition
from host.learning.frame import Pose
from host.pose.base import PoseSource

I_SHAPE = {  # the paper's Table I, I-shape (x, y, theta), states 00 01 10 11
    ("01", "10"): (1, 0, 0), ("01", "11"): (-8, 1, 0), ("10", "01"): (-1, 0, 0),
    ("10", "11"): (8, -1, 0), ("11", "01"): (8, -1, 0), ("11", "10"): (-8, 1, 0),
    ("00", "11"): (0, 0, 15), ("11", "00"): (0, 0, 15),
}


@dataclass
class Info:
    mechanisms: int = 2
    behaviours: int = 2
    board: str = "fake"
    serial: str = "fake-1"
    fw_version: str = "0.0.0"
    capabilities: set = field(default_factory=lambda: {"emulated"})


class FakeConfig:
    def all(self) -> dict:
        return {"psi_star": [10.0, 10.0]}


class FakeDevice:
    def __init__(self, table=None, noise=0.0, seed=0, fail=None, duration=0.4):
        self.info = Info()
        self.config = FakeConfig()
        self.table = table or I_SHAPE
        self.noise = noise
        self.rng = random.Random(seed)
        self.fail = dict(fail or {})  # call number -> (result, faults)
        self.duration = duration
        self.t = 0.0
        self.x = self.y = self.th = 0.0
        self._status = Status(mode="idle", state=None, target=None, faults=set(),
                              calibrated=False, device_time_s=0.0)
        self.calls = 0
        self.stops = 0
        self.calibrations = 0
        self.url = "fake://"

    def __enter__(self) -> FakeDevice:
        return self

    def __exit__(self, *exc) -> None:
        pass

    def status(self) -> Status:
        self._status.device_time_s = self.t
        return self._status

    def calibrate(self) -> list[float]:
        self.calibrations += 1
        self._status.calibrated = True
        self._status.state = None
        self.t += 1.0
        return [0.0, 0.0]

    def device_time(self) -> float:
        return self.t

    def wait_device(self, s: float) -> None:
        self.t += s

    def set_state(self, dst: str, timeout_s=None) -> Transition:
        self.calls += 1
        src = self._status.state
        self.t += self.duration
        if self.calls in self.fail:
            result, faults = self.fail.pop(self.calls)
            self._status.faults |= set(faults)
            self._status.state = None
            return Transition(src, dst, result, False, self.duration, self.t, [0.0, 0.0])
        if self._status.faults:
            raise AssertionError("set_state with an active fault")
        if src is not None and src != dst:
            dx, dy, dth = self.table.get((src, dst), (0, 0, 0))
            dx, dy, dth = (v + self.rng.gauss(0, self.noise) for v in (dx, dy, dth))
            c, s = math.cos(math.radians(self.th)), math.sin(math.radians(self.th))
            self.x += c * dx - s * dy
            self.y += s * dx + c * dy
            self.th += dth
        self._status.state = dst
        return Transition(src, dst, "ok", True, self.duration, self.t, [0.0, 0.0])

    def run_gait(self, states, cycles, dwell_s=0.0):
        # like the firmware: the gait starts by reporting the move to its first state
        yield Transition(self._status.state, states[0], "ok", True, 0.0, self.t, [0.0, 0.0])
        n = 0
        for _ in range(cycles):
            for s in states[1:] + states[:1]:
                tr = self.set_state(s)
                tr.gait_step = n
                n += 1
                self.t += dwell_s
                yield tr
                if not tr.ok:
                    yield GaitDone(tr.result, False, n // len(states), n, self.t)
                    return
        yield GaitDone("ok", True, cycles, n, self.t)

    def clear_fault(self) -> None:
        self._status.faults = {f for f in self._status.faults if f == "sensor"}

    def stop(self) -> None:
        self.stops += 1


class FakePose(PoseSource):
    name = "fake"

    def __init__(self, dev: FakeDevice):
        self.dev = dev

    def pose(self) -> Pose:
        return Pose(self.dev.x, self.dev.y, self.dev.th, self.dev.t)


def run_best_gaits(dev: FakeDevice, pose: FakePose, run_path, rewards, tasks,
                   top: int = 5, cycles: int = 3) -> tuple[dict, dict]:
    """What `manduca demo` does after learning: the best gait of every task optimised
    (``gaits.json``) and run (``gaits/TASK.json``). Returns (gaits, executed)."""
    from pathlib import Path

    from host.gaits import optimize
    from host.learning.gaitrun import execute_gait, predicted_per_cycle
    from host.rewards import write_json_atomic

    gaits, executed = {}, {}
    for task in tasks:
        res = optimize(rewards, task=task, top=top)
        gaits[task] = res.to_json()
        if res.best.states:
            g = execute_gait(dev, pose, res.best.states, cycles, 0.0, 0.1)
            g.predicted = predicted_per_cycle(rewards, res.best.states)
            d = g.to_json()
            d["task"] = task
            write_json_atomic(Path(run_path) / "gaits" / f"{task}.json", d)
            executed[task] = g.executed_json()
    return gaits, executed
