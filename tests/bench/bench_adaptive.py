"""Adaptive learning figures (issue #7): the paper's I-shape (Table I + Gaussian noise
sigma = 3 per axis, 200 seeds), the paper's fixed 20 rounds against ``--adaptive``.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from host.adaptive import AdaptivePolicy
from host.gaits.circuits import circuits
from host.synthetic import SyntheticRobot, paper_rewards

SEEDS = 200
SIGMA = 3.0
S_I1 = ("01", "10", "11")


def _fixed_rounds(rounds: int, seeds: int) -> float:
    """P(correct translation gait) after `rounds` Euler rounds, vectorised over seeds."""
    r = paper_rewards("i-shape")
    T = np.stack([r.T[a] for a in ("Tx", "Ty", "Ttheta")])
    rng = np.random.default_rng(12345)
    est = T[None] + SIGMA * rng.standard_normal((seeds, 3, 4, 4)) / np.sqrt(rounds)
    cs = circuits(4)
    keep = [g for g, c in enumerate(cs.cycles) if len(c) > 1]
    inc = cs.incidence[keep].toarray()  # (G, 16)
    J = est.reshape(seeds, 3, 16) @ inc.T  # (S, 3, G)
    cost = J[:, 0] - np.abs(J[:, 1]) - np.abs(J[:, 2])
    best = np.argmax(cost, axis=1)
    target = keep.index(cs.cycles.index((1, 2, 3)))
    return float(np.mean(best == target))


def _adaptive_one(seed: int) -> tuple[bool, int, float]:
    r = paper_rewards("i-shape")
    robot = SyntheticRobot(r, SIGMA, seed=seed, start=0)
    pol = AdaptivePolicy(r.states, ("translate+x",), confidence=0.95, seed=seed,
                         max_trials=3000)
    while not pol.done():
        i, j = pol.next_transition(robot.state)
        _, _, d = robot.move(j)
        pol.observe(i, j, *d)
    return (tuple(pol.best()["translate+x"]) == S_I1, pol.trials,
            pol.confidence()["translate+x"])


def run() -> list[tuple[str, str, str]]:
    fixed = _fixed_rounds(20, SEEDS)
    need = next((n for n in range(20, 400, 10) if _fixed_rounds(n, 2000) >= 0.95), None)
    workers = min(2, os.cpu_count() or 1)
    with ProcessPoolExecutor(workers) as ex:
        out = list(ex.map(_adaptive_one, range(SEEDS), chunksize=10))
    right = np.array([o[0] for o in out])
    trials = np.array([o[1] for o in out])
    conf = np.array([o[2] for o in out])
    claimed = conf >= 0.95
    calib = right[claimed].mean() if claimed.any() else float("nan")
    return [
        (f"fixed 20 rounds (240 trials), I-shape σ={SIGMA:g}, {SEEDS} seeds",
         f"{fixed:.1%} correct translation gait", "reference measured before: 74%"),
        ("fixed rounds needed for 95% correct",
         f"{need} rounds = {need * 12 if need else '?'} trials", "reference: about 2,100"),
        (f"adaptive (--confidence 0.95), {SEEDS} seeds",
         f"{right.mean():.1%} correct, mean {trials.mean():.0f} trials "
         f"(median {np.median(trials):.0f}, max {trials.max()})",
         "goal >= 95% with <= 400 trials; plain top-two TS: 470-570"),
        ("adaptive calibration: runs that claimed >= 95%",
         f"{claimed.sum()} runs, {calib:.1%} right", "goal: >= 95% right"),
    ]
