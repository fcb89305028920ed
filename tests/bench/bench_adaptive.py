"""Adaptive learning figures (issue #7): the paper's I-shape (Table I + Gaussian noise
sigma = 3 per axis, 400 seeds), the paper's fixed 20 rounds against ``--adaptive``
with the default stop and with two indifference zones (``--epsilon``).
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from host.adaptive import AdaptivePolicy
from host.gaits.circuits import circuits
from host.synthetic import SyntheticRobot, paper_rewards

SEEDS = 400
MAX_TRIALS = 3000
EPSILONS = (None, 0.25, 0.5)  # the default stop, and two indifference zones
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


def _adaptive_one(job: tuple[int, float | None]) -> tuple[bool, int, float]:
    seed, epsilon = job
    r = paper_rewards("i-shape")
    robot = SyntheticRobot(r, SIGMA, seed=seed, start=0)
    pol = AdaptivePolicy(r.states, ("translate+x",), confidence=0.95, epsilon=epsilon,
                         seed=seed, max_trials=MAX_TRIALS)
    while not pol.done():
        i, j = pol.next_transition(robot.state)
        _, _, d = robot.move(j)
        pol.observe(i, j, *d)
    return (tuple(pol.best()["translate+x"]) == S_I1, pol.trials,
            pol.confidence()["translate+x"])


def _adaptive_rows(ex: ProcessPoolExecutor, epsilon: float | None) -> list[tuple[str, str, str]]:
    out = list(ex.map(_adaptive_one, [(s, epsilon) for s in range(SEEDS)], chunksize=10))
    right = np.array([o[0] for o in out])
    trials = np.array([o[1] for o in out])
    conf = np.array([o[2] for o in out])
    claimed = conf >= 0.95
    calib = right[claimed].mean() if claimed.any() else float("nan")
    se = np.sqrt(right.mean() * (1 - right.mean()) / len(right))
    opt = "--confidence 0.95" + (f" --epsilon {epsilon:g}" if epsilon is not None else "")
    return [
        (f"adaptive ({opt}), {SEEDS} seeds",
         f"{right.mean():.1%} ± {se:.1%} correct, mean {trials.mean():.0f} trials "
         f"(median {np.median(trials):.0f}, max {trials.max()})",
         "goal >= 95% with <= 400 trials; plain top-two TS: 470-570"),
        (f"  calibration: runs that claimed >= 95%{' (within epsilon)' if epsilon else ''}",
         f"{claimed.sum()} of {len(claimed)} runs, {calib:.1%} right", "goal: >= 95% right"),
    ]


def run() -> list[tuple[str, str, str]]:
    fixed = _fixed_rounds(20, 2000)
    need = next((n for n in range(20, 400, 10) if _fixed_rounds(n, 2000) >= 0.95), None)
    rows = [
        (f"fixed 20 rounds (240 trials), I-shape σ={SIGMA:g}, 2000 draws",
         f"{fixed:.1%} correct translation gait", "reference measured before: 74%"),
        ("fixed rounds needed for 95% correct",
         f"{need} rounds = {need * 12 if need else '?'} trials", "reference: about 2,100"),
    ]
    workers = min(2, os.cpu_count() or 1)
    with ProcessPoolExecutor(workers) as ex:
        for eps in EPSILONS:
            rows += _adaptive_rows(ex, eps)
    return rows
