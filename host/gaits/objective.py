"""The objective a gait is ranked by: a task's cost plus the options beyond the paper.

For a gait (a circuit of transitions) with summed rewards J, summed cost variance
V and cycle time D:

    value = cost(J) - risk * sqrt(V)          (--risk K; 0 = the paper's cost)
    value = value / D                         (--per-second)
    subject to sqrt(V) <= max_std             (--max-std S)

V is the variance of the gait's cost per cycle, taking the transitions' trials as
independent and each axis' effect bounded by the task's sensitivity |a_L| + b_L:
V = sum over arcs of sum_L (|a_L| + b_L)^2 std_L(i, j)^2, with the learned std.
D is the sum of the learned mean transition times (``Rewards.duration_s``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from host.errors import UsageError
from host.gaits.tasks import Task
from host.rewards import AXES, Rewards


@dataclass(frozen=True)
class Objective:
    task: Task
    risk: float = 0.0
    max_std: float | None = None
    per_second: bool = False

    def describe(self) -> str:
        s = self.task.formula()
        if self.risk:
            s = f"{s} - {self.risk:g}·std"
        if self.per_second:
            s = f"({s}) / cycle time"
        if self.max_std is not None:
            s += f", std <= {self.max_std:g}"
        return s


@dataclass
class Problem:
    """Per-arc data of one rewards object under one objective (self-loops kept)."""

    k: int
    T: np.ndarray  # (3, K, K) mean rewards x, y, theta
    var: np.ndarray  # (K, K) variance of the cost contributed by each arc (0 without std)
    dur: np.ndarray | None  # (K, K) mean transition time, s
    objective: Objective

    def scaled(self, f: float) -> Problem:
        """The same problem with every value (cost, std, --max-std) times f > 0: the
        same gaits win in the same order (cost, risk and rate are all linear in f)."""
        o = self.objective
        cap = None if o.max_std is None else o.max_std * f
        return Problem(self.k, self.T * f, self.var * (f * f), self.dur,
                       Objective(o.task, o.risk, cap, o.per_second))

    @property
    def task(self) -> Task:
        return self.objective.task

    def value(self, J: np.ndarray, V: np.ndarray, D: np.ndarray | None) -> np.ndarray:  # noqa: N803
        """Objective values of gaits with sums J (n, 3), V (n,), D (n,)."""
        v = self.task.cost(J)
        if self.objective.risk:
            v = v - self.objective.risk * np.sqrt(np.maximum(V, 0.0))
        if self.objective.per_second:
            v = v / D
        return v

    @property
    def var_cap(self) -> float | None:
        """--max-std as a cap on V, with the one slack every method uses (1e-9 of the
        std, relative): a std at the cap is in, whichever method asks."""
        ms = self.objective.max_std
        return None if ms is None else (ms * (1.0 + 1e-9)) ** 2 + 1e-18

    def feasible(self, V: np.ndarray) -> np.ndarray:  # noqa: N803
        cap = self.var_cap
        if cap is None:
            return np.ones(np.shape(V), dtype=bool)
        return np.asarray(V) <= cap

    def sums(self, arcs: list[tuple[int, int]]) -> tuple[np.ndarray, float, float | None]:
        """J, V and D of one gait given as its transitions."""
        ii = np.array([a for a, _ in arcs], dtype=int)
        jj = np.array([b for _, b in arcs], dtype=int)
        J = self.T[:, ii, jj].sum(axis=1)
        V = float(self.var[ii, jj].sum())
        D = float(self.dur[ii, jj].sum()) if self.dur is not None else None
        return J, V, D


MAX_RISK = 1e6  # std weights beyond it only overflow the arithmetic
MIN_DURATION_S = 1e-6  # below it a rate can overflow (an audit's 1e-310 s hung a search)
MAX_VALUE = 1e100  # |reward| and std: sums and squares of them stay finite


def build_problem(rewards: Rewards, objective: Objective) -> Problem:
    """Check that the rewards carry what the objective needs, and tabulate it."""
    k = rewards.K
    T = np.stack([np.asarray(rewards.T[a], dtype=float) for a in AXES])
    big = [a for a in AXES if np.abs(np.asarray(rewards.T[a], dtype=float)).max(initial=0)
           > MAX_VALUE or (rewards.std is not None and
                           np.asarray(rewards.std[a], dtype=float).max(initial=0) > MAX_VALUE)]
    if big:
        raise UsageError(f"the rewards file has |{big[0]}| values above {MAX_VALUE:g}: "
                         "too large to rank (the cost's arithmetic would overflow)",
                         "check its units (mm and degrees)")
    var = np.zeros((k, k))
    if not 0 <= objective.risk <= MAX_RISK:
        raise UsageError(f"--risk {objective.risk:g} must be a number in 0..{MAX_RISK:g}",
                         "e.g. --risk 1 for mean - 1 std")
    if objective.max_std is not None and (not math.isfinite(objective.max_std)
                                          or objective.max_std < 0):
        raise UsageError(f"--max-std {objective.max_std:g} must be a finite number >= 0",
                         "give the largest std of the cost per cycle you accept")
    if objective.risk or objective.max_std is not None:
        if rewards.std is None:
            raise UsageError("--risk and --max-std need the learned std, and this rewards "
                             "file has none", "learn with `manduca learn`, which records it")
        sens = objective.task.sensitivity()
        for s, a in zip(sens, AXES, strict=True):
            var += (s * np.asarray(rewards.std[a], dtype=float)) ** 2
    dur = None
    if objective.per_second:
        if rewards.duration_s is None:
            raise UsageError("--per-second needs transition durations, and this rewards file "
                             "has no duration_s", "learn with `manduca learn`, which records them")
        dur = np.asarray(rewards.duration_s, dtype=float)
        off = ~np.eye(k, dtype=bool)
        if k > 1 and not np.all(dur[off] >= MIN_DURATION_S):
            i, j = np.argwhere((dur < MIN_DURATION_S) & off)[0]
            raise UsageError(f"duration_s[{i}][{j}] is {dur[i, j]:g} s; a transition takes "
                             f"at least {MIN_DURATION_S:g} s", "re-learn that transition, or "
                             "drop --per-second")
    return Problem(k, T, var, dur, objective)
