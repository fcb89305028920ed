"""Motion primitives from a learned rewards file: the best gaits of every task and their
runners-up (``host.gaits.optimize``), each rotated to every state of its circuit.

A primitive is one cycle of a gait started at one of its states. Its displacement per
cycle is the composition in SE(2) of its transitions' learned means (each measured in
the robot frame at the transition's start, DESIGN.md), not the summed J, which ignores
how a turn early in the cycle turns the later steps. Its cycle time is the sum of the
learned ``duration_s`` (device seconds); a file without durations costs one unit per
transition instead. Its uncertainty after k cycles is, per axis,

    var(k) = k · Σ std²  +  k² · Σ std² / n

the scatter of k independent cycles plus the error of the learned means, which repeats
every cycle. A heading error σθ swings the footprint's corners by R·σθ and the chord
travelled by chord·σθ; both go into the position sigma. Sigmas never drop below
``SIGMA_FLOOR`` (what the pose source and the plant's small unmodelled effects give), so
the executor's replanning threshold (k σ) and the planner's safety margin (the same k σ)
agree.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from host.errors import UsageError
from host.gaits import TASKS, optimize
from host.gaits.result import TIE_TOL
from host.navigate.arena import R_CIRC
from host.navigate.poses import compose, power
from host.rewards import Rewards

DEFAULT_TOP = 3  # gaits per task: the best and two runners-up
SIGMA_FLOOR = (2.0, 1.0)  # mm, degrees
AXES = ("Tx", "Ty", "Ttheta")
_WEIGHT_KEYS = ("x", "y", "theta")


@dataclass(frozen=True)
class Step:
    """One learned transition src -> dst: its mean displacement (mm, mm, deg) in the robot
    frame at its start, its cost (s, or 1 per transition), and its variances."""

    src: int
    dst: int
    d: tuple[float, float, float]
    cost: float
    var: tuple[float, float, float]  # one trial's
    var_mean: tuple[float, float, float]  # the learned mean's (std² / n)


@dataclass(frozen=True)
class Primitive:
    task: str  # the task whose best gaits it came from (first one, when several share it)
    rank: int  # 1 = that task's best gait
    states: tuple[str, ...]  # one cycle, started at states[0], first state not repeated
    steps: tuple[Step, ...]

    @property
    def start(self) -> int:
        return self.steps[0].src

    @property
    def per_cycle(self) -> np.ndarray:
        return compose_steps(self.steps)

    @property
    def cost(self) -> float:
        return float(sum(s.cost for s in self.steps))

    @property
    def name(self) -> str:
        return ",".join(self.states)

    def to_json(self) -> dict[str, object]:
        x, y, th = self.per_cycle.tolist()
        return {"gait": list(self.states), "task": self.task, "rank": self.rank,
                "per_cycle": [x, y, th], "cost_per_cycle": self.cost}


@dataclass
class Library:
    """Every primitive of a rewards file, and every transition (for switches)."""

    states: list[str]
    primitives: list[Primitive]
    steps: dict[tuple[int, int], Step]
    unit: str  # "s" (learned durations) or "transitions"
    mechanisms: int = 2
    behaviours: int = 2
    cache: dict = field(default_factory=dict)  # the planner's moves, per settings

    def switch(self, src: int, dst: int) -> Step | None:
        return None if src == dst else self.steps[(src, dst)]


def build_library(rewards: Rewards, top: int = DEFAULT_TOP) -> Library:
    """The primitives of every task's ``top`` best productive gaits (cost > 0)."""
    steps, unit = _steps(rewards)
    seen: set[tuple[int, ...]] = set()
    prims: list[Primitive] = []
    for task in TASKS:
        res = optimize(rewards, task=task, top=top)
        for rank, g in enumerate(res.ranked, 1):
            if g.cost <= TIE_TOL * max(1.0, abs(g.cost)) or g.indices in seen:
                continue
            seen.add(g.indices)
            prims += [_primitive(rewards, steps, task, rank, g.indices, r)
                      for r in range(len(g.indices))]
    if not prims:
        raise UsageError("the rewards file has no productive gait: no gait of any task beats "
                         "standing still", "learn again (more rounds, or another surface), "
                         "or check the file with `manduca optimize`")
    return Library(list(rewards.states), prims, steps, unit, rewards.mechanisms,
                   rewards.behaviours)


def _primitive(rewards: Rewards, steps: dict[tuple[int, int], Step], task: str, rank: int,
               cycle: tuple[int, ...], rot: int) -> Primitive:
    c = cycle[rot:] + cycle[:rot]
    arcs = tuple(steps[(c[t], c[(t + 1) % len(c)])] for t in range(len(c)))
    return Primitive(task, rank, tuple(rewards.states[i] for i in c), arcs)


def _steps(rewards: Rewards) -> tuple[dict[tuple[int, int], Step], str]:
    w = (rewards.meta or {}).get("weights") or {}
    scale = np.array([float(w.get(a, 1.0)) or 1.0 for a in _WEIGHT_KEYS])
    T = np.stack([rewards.T[a] for a in AXES]) / scale[:, None, None]
    std = np.stack([rewards.std[a] for a in AXES]) / scale[:, None, None] \
        if rewards.std is not None else np.zeros_like(T)
    n = np.maximum(rewards.n, 1) if rewards.n is not None else np.ones(T.shape[1:])
    k = rewards.K
    off = ~np.eye(k, dtype=bool)
    dur = rewards.duration_s
    timed = dur is not None and bool(np.all(dur[off] > 0))
    out = {}
    for i in range(k):
        for j in range(k):
            if i != j:
                v = std[:, i, j] ** 2
                out[(i, j)] = Step(i, j, _t3(T[:, i, j]), float(dur[i, j]) if timed else 1.0,
                                   _t3(v), _t3(v / n[i, j]))
    return out, "s" if timed else "transitions"


def _t3(a: np.ndarray) -> tuple[float, float, float]:
    return float(a[0]), float(a[1]), float(a[2])


def compose_steps(steps: tuple[Step, ...] | list[Step]) -> np.ndarray:
    """The transitions' learned means composed in SE(2), from the origin."""
    p = np.zeros(3)
    for s in steps:
        p = compose(p, np.asarray(s.d))
    return p


# ------------------------------------------------------------------ a move's prediction
@dataclass(frozen=True)
class Move:
    """``cycles`` cycles of ``primitive``, after a switch transition from ``state`` when
    the robot is not in the primitive's first state."""

    state: int
    primitive: Primitive
    cycles: int
    switch: Step | None

    @property
    def cost(self) -> float:
        return (self.switch.cost if self.switch else 0.0) + self.cycles * self.primitive.cost

    @property
    def displacement(self) -> np.ndarray:
        start = np.asarray(self.switch.d) if self.switch else np.zeros(3)
        return compose(start, power(self.primitive.per_cycle, self.cycles))

    def state_sequence(self) -> list[int]:
        """The states entered, in order (the switch's target, then every cycle's)."""
        idx = [s.dst for s in self.primitive.steps]
        return ([self.switch.dst] if self.switch else []) + idx * self.cycles


def sigma(switch: Step | None, prim: Primitive, cycles: int | np.ndarray,
          chord: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sigma of the centre's position in mm, sigma of the heading in degrees) after
    ``cycles`` cycles of ``prim`` (after ``switch``) that moved the centre ``chord`` mm:
    the position's own scatter and the heading error's swing of the chord travelled."""
    k = np.asarray(cycles, dtype=float)
    vt = np.sum([s.var for s in prim.steps], axis=0)
    vm = np.sum([s.var_mean for s in prim.steps], axis=0)
    v0 = np.add(switch.var, switch.var_mean) if switch else np.zeros(3)
    var = v0[:, None] + np.outer(vt, k.ravel()) + np.outer(vm, k.ravel() ** 2)
    sth = np.maximum(np.sqrt(var[2]), SIGMA_FLOOR[1]).reshape(k.shape)
    swing = np.asarray(chord, dtype=float) * np.radians(sth)
    sxy = np.maximum(np.sqrt(var[0] + var[1]).reshape(k.shape), SIGMA_FLOOR[0])
    return np.hypot(sxy, swing), sth


def margin(sxy: np.ndarray, sth: np.ndarray, k_sigma: float, clearance: float) -> np.ndarray:
    """The footprint's safety margin: ``clearance`` plus k sigma of the centre's position
    and of the corners' swing about the centre (R · σθ)."""
    return clearance + k_sigma * (sxy + R_CIRC * np.radians(sth))


def describe_cost(unit: str, cost: float) -> str:
    return f"{cost:.1f} s" if unit == "s" else f"{cost:.0f} transitions"
