"""How sure the learned rewards make the chosen gait.

The optimiser ranks gaits by the learned *means*. A rewards file from ``manduca learn``
also holds each transition's std and trial count n, so each mean is known to about
std/sqrt(n). This module draws the means of the transitions the best gait and its
runner-up use from N(mean, std²/n) per transition and axis (a flat prior; the trials are
independent) and scores both gaits in every draw with the task's own cost a·J - b·|J|.
That gives the cost's posterior sd, P(the best gait beats standing still, cost 0) and
P(it beats the runner-up), |J| kinks included (a delta-method sd would miss them).

Where it matters: a task no gait serves well. On the demo's midline-S robot the best
rotate- gait is predicted to turn -0.01 degrees per cycle and its cost, 0.003, is within
the noise of 0: P(it beats standing still) is about 0.15, since noise on the J_x and
J_y near 0 only adds to |J_x| + |J_y|. Ranking by the means alone would call it a gait.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from host.gaits.circuits import arcs_of
from host.gaits.tasks import Task
from host.rewards import Rewards

SAMPLES = 4000  # P(...) to about ±0.008 (its binomial sd at 0.5)
CLEAR = 0.95  # below this P(beats standing still) the answer says the gait is not clear
AXES = ("Tx", "Ty", "Ttheta")


@dataclass(frozen=True)
class GaitConfidence:
    sd: float  # posterior sd of the best gait's cost per cycle
    beats_still: float  # P(cost > 0)
    beats_runner_up: float | None  # P(cost > the runner-up's cost); None without one
    min_n: int  # the fewest trials of any transition the two gaits use

    @property
    def clear(self) -> bool:
        return self.beats_still >= CLEAR

    def to_json(self) -> dict[str, float | int | bool | None]:
        return {"sd": self.sd, "p_beats_still": self.beats_still,
                "p_beats_runner_up": self.beats_runner_up, "min_trials": self.min_n,
                "clear": self.clear}


def gait_confidence(rewards: Rewards, task: Task, best: tuple[int, ...],
                    runner_up: tuple[int, ...] | None = None, samples: int = SAMPLES,
                    seed: int = 0) -> GaitConfidence | None:
    """The posterior of the best gait's cost (state indices, a circuit) from the learned
    std and n; None when the rewards carry no std or n, or a transition either gait uses
    has fewer than 2 trials (no std to go by). Seeded: the same file, the same answer."""
    if rewards.std is None or rewards.n is None or len(best) < 2:
        return None
    gaits = [best] if runner_up is None or len(runner_up) < 2 else [best, runner_up]
    arcs = sorted({a for g in gaits for a in arcs_of(g)})
    ii = np.array([i for i, _ in arcs])
    jj = np.array([j for _, j in arcs])
    n = np.asarray(rewards.n)[ii, jj]
    if n.min() < 2:
        return None
    mean = np.stack([np.asarray(rewards.T[a], dtype=float)[ii, jj] for a in AXES])
    sd = np.stack([np.asarray(rewards.std[a], dtype=float)[ii, jj] for a in AXES]) / np.sqrt(n)
    rng = np.random.default_rng(seed)
    draws = mean[None] + sd[None] * rng.standard_normal((samples, 3, len(arcs)))
    col = {a: c for c, a in enumerate(arcs)}
    costs = []
    for g in gaits:
        J = draws[:, :, [col[a] for a in arcs_of(g)]].sum(axis=2)  # (samples, 3)
        costs.append(task.cost(J))
    ahead = float(np.mean(costs[0] > costs[1])) if len(costs) > 1 else None
    return GaitConfidence(float(np.std(costs[0])), float(np.mean(costs[0] > 0)), ahead,
                          int(n.min()))


def describe(conf: GaitConfidence) -> str:
    """One reasoning line: the cost's spread and the two probabilities."""
    line = (f"From the learned std and trial counts (>= {conf.min_n} per transition): the "
            f"cost's posterior sd is {conf.sd:.2g}; P(it beats standing still) "
            f"{_p(conf.beats_still)}")
    if conf.beats_runner_up is not None:
        line += f", P(it beats the runner-up) {_p(conf.beats_runner_up)}"
    if not conf.clear:
        line += (". Not clearly better than standing still: this robot may have no gait "
                 "for the task, or its transitions need more trials")
    return line + "."


def _p(p: float) -> str:
    """'= 0.131', or '> 0.999' / '< 0.001' past what SAMPLES draws can tell."""
    return "> 0.999" if p > 0.999 else "< 0.001" if p < 0.001 else f"= {p:.3f}"


__all__ = ["CLEAR", "GaitConfidence", "describe", "gait_confidence"]
