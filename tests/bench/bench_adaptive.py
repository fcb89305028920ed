"""Adaptive learning figures (issue #7): the paper's I-shape (Table I + Gaussian noise
sigma = 3 per axis, 400 seeds), the paper's fixed 20 rounds against ``--adaptive``
with the default stop and with two indifference zones (``--epsilon``), and the lower
bound on the trials of any learner that is right >= 95% on every robot
(``host.adaptive_bound``).
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from host.adaptive import AdaptivePolicy
from host.adaptive_bound import lower_bound
from host.gaits import optimize
from host.gaits.circuits import circuits
from host.rewards import Rewards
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


ROBOTS = 200  # calibration across robots: Table I + N(0, ROBOT_SPREAD^2) per entry
ROBOT_SPREAD = 2.0


def _robot(seed: int) -> Rewards:
    """A robot like the paper's I-shape: every off-diagonal entry of Table I moved by
    N(0, ROBOT_SPREAD^2), seeded (one robot per seed)."""
    r = paper_rewards("i-shape")
    rng = np.random.default_rng(10_000 + seed)
    off = 1 - np.eye(r.K)
    T = {a: np.asarray(v, dtype=float) + ROBOT_SPREAD * rng.standard_normal(v.shape) * off
         for a, v in r.T.items()}
    return Rewards(r.mechanisms, r.behaviours, list(r.states), T)


def _robot_one(seed: int) -> tuple[bool, int, float]:
    r = _robot(seed)
    truth = optimize(r, "translate+x", top=1, method="enumerate").best.states
    robot = SyntheticRobot(r, SIGMA, seed=seed, start=0)
    pol = AdaptivePolicy(r.states, ("translate+x",), confidence=0.95, seed=seed,
                         max_trials=MAX_TRIALS)
    while not pol.done():
        i, j = pol.next_transition(robot.state)
        _, _, d = robot.move(j)
        pol.observe(i, j, *d)
    return (list(pol.best()["translate+x"]) == list(truth), pol.trials,
            pol.confidence()["translate+x"])


def _robot_rows(ex: ProcessPoolExecutor) -> list[tuple[str, str, str]]:
    out = list(ex.map(_robot_one, range(ROBOTS), chunksize=10))
    right = np.array([o[0] for o in out])
    trials = np.array([o[1] for o in out])
    claimed = np.array([o[2] for o in out]) >= 0.95
    calib = right[claimed].mean() if claimed.any() else float("nan")
    return [(f"  across {ROBOTS} robots (Table I + N(0, {ROBOT_SPREAD:g}^2) per entry), "
             "default stop",
             f"{claimed.sum()} claimed >= 95%, {calib:.1%} of them right; {right.mean():.1%} "
             f"right overall, mean {trials.mean():.0f} trials (median {np.median(trials):.0f})",
             "goal: >= 95% right when it claims 95%")]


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
    b = lower_bound(paper_rewards("i-shape"), "translate+x", SIGMA, delta=0.05)
    rows.append(("lower bound: any learner right >= 95% on every robot (Garivier-Kaufmann)",
                 f"E[trials] >= {b.trials:.0f} here (T* = {b.t_star:.0f} x kl(0.05, 0.95); "
                 f"gap {b.gap:g} over {len(b.weights)} decisive transitions, x and y only)",
                 "the goal asks <= 400: below this bound; a Bayesian stop can go below it on "
                 "one robot only by being wrong more often on others"))
    workers = min(2, os.cpu_count() or 1)
    with ProcessPoolExecutor(workers) as ex:
        for eps in EPSILONS:
            rows += _adaptive_rows(ex, eps)
            if eps is None:
                rows += _robot_rows(ex)
    return rows
