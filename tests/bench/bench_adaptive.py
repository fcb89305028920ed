"""Adaptive learning figures (issue #7): the paper's I-shape (Table I + Gaussian noise
sigma = 3 per axis, 400 seeds), the paper's fixed 20 rounds against ``--adaptive``
with the default stop and with two indifference zones (``--epsilon``), and two lower
bounds on the trials of a learner that is right >= 95% (``host.adaptive_bound``): on
every robot, ignoring the walk; and on Table I and on one robot next to it, lambda
(Table I with the decisive means moved by a quarter of a unit at most, so that S_I2
beats S_I1 by 1), counting the walk and the kinks. Each setting also runs on lambda:
the change of measure says how often a learner that fast on Table I must be wrong there.
Each run is also read at --max-trials budgets (BUDGETS), to show whether a budget that
cuts the long runs short buys the goal.

Table I is the instance the learner was tuned on. Beside its figure each goal setting
also runs on a held-out family: random robots (Table I with every entry moved, seeds no
tuning run used) whose best gait beats the second best by a gap drawn like Table I's
(1, between 0.5 and 1.5), so that the decision is as hard as Table I's.

MANDUCA_BENCH_SEEDS=N caps every seed count at N (for development: the full module takes
about 12 minutes on two cores). Goals missed are marked MISSED in their rows.
"""

from __future__ import annotations

import functools
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from host.adaptive import AdaptivePolicy
from host.adaptive_bound import kl_floor, lower_bound, walk_bound
from host.gaits import optimize
from host.gaits.circuits import circuits
from host.gaits.heuristic import circuit_cost
from host.gaits.tasks import get_task
from host.rewards import Rewards
from host.synthetic import SyntheticRobot, paper_rewards
from tests.bench.checks import goal


def _seeds(n: int) -> int:
    """n, or at most MANDUCA_BENCH_SEEDS (a shorter run for development)."""
    cap = os.environ.get("MANDUCA_BENCH_SEEDS")
    return min(n, max(2, int(cap))) if cap else n


SEEDS = _seeds(400)
ALT_SEEDS = _seeds(200)  # runs on the alternative robot lambda
MAX_TRIALS = 3000
GOAL_EPSILON = 0.4  # the indifference zone that reaches the goal
# the default stop, and two indifference zones (--epsilon), with their seeds: the goal's
# setting on 1200, since 400 seeds leave about +-1% correct and +-20 trials
SETTINGS = ((None, SEEDS), (GOAL_EPSILON, _seeds(3 * 400)), (0.5, SEEDS))
SIGMA = 3.0
S_I1 = ("01", "10", "11")
S_I2 = ("00", "10", "11", "01")  # the runner-up, best on lambda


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


@functools.lru_cache(maxsize=1)
def _alternative() -> tuple[Rewards, float, float]:
    """lambda, the rate (nats per trial) of the walk bound, and the bound."""
    b = walk_bound(paper_rewards("i-shape"), "translate+x", SIGMA, delta=0.05)
    return b.alternative, b.rate, b.trials


CLI_BUDGET = 20 * 4 * 3  # ``manduca learn --adaptive``'s default --max-trials at K = 4
# --max-trials as the way to fewer trials: each run is also read at these budgets (the
# policy up to a budget is the same with or without it, so one run gives every row)
BUDGETS = (CLI_BUDGET, 800, 1500)


def _adaptive_one(job: tuple[int, float | None, bool]
                  ) -> tuple[bool, int, float, dict[int, tuple[bool, bool]]]:
    """One run; on lambda (alt) right means naming S_I2 = 00,10,11,01. The last: per
    budget in BUDGETS, right and confident at that many trials (the run's end if it
    stopped before)."""
    seed, epsilon, alt = job
    r = _alternative()[0] if alt else paper_rewards("i-shape")
    robot = SyntheticRobot(r, SIGMA, seed=seed, start=0)
    pol = AdaptivePolicy(r.states, ("translate+x",), confidence=0.95, epsilon=epsilon,
                         seed=seed, max_trials=MAX_TRIALS)
    truth = S_I2 if alt else S_I1
    at_budget: dict[int, tuple[bool, bool]] = {}
    while not pol.done():
        i, j = pol.next_transition(robot.state)
        _, _, d = robot.move(j)
        pol.observe(i, j, *d)
        if pol.trials in BUDGETS and not pol.done():
            at_budget[pol.trials] = (tuple(pol.best()["translate+x"]) == truth, False)
    right = tuple(pol.best()["translate+x"]) == truth
    conf = pol.confidence()["translate+x"]
    for b in BUDGETS:
        at_budget.setdefault(b, (right, conf >= 0.95))
    return right, pol.trials, conf, at_budget


ROBOTS = _seeds(200)  # calibration across robots: Table I + N(0, ROBOT_SPREAD^2) per entry
ROBOT_SPREAD = 2.0
HELD_OUT = _seeds(200)  # the held-out family, gaps like Table I's
HELD_OUT_SEED = 50_000  # its seeds: no tuning run used them (the robots above: 10_000 + s)
TABLE_I_GAP = 1.0  # S_I1 (15) against S_I2 (14)
GAP_RANGE = (0.5, 1.5)


def _robot(seed: int) -> Rewards:
    """A robot like the paper's I-shape: every off-diagonal entry of Table I moved by
    N(0, ROBOT_SPREAD^2), seeded (one robot per seed)."""
    r = paper_rewards("i-shape")
    rng = np.random.default_rng(10_000 + seed)
    off = 1 - np.eye(r.K)
    T = {a: np.asarray(v, dtype=float) + ROBOT_SPREAD * rng.standard_normal(v.shape) * off
         for a, v in r.T.items()}
    return Rewards(r.mechanisms, r.behaviours, list(r.states), T)


def _held_out_robot(seed: int) -> tuple[Rewards, float]:
    """Robot `seed` of the held-out family, and its gap: Table I with every off-diagonal
    entry moved by N(0, ROBOT_SPREAD^2), drawn again from the same seeded stream until
    the best gait (not standing still) beats the second best (or standing still) by a gap
    in GAP_RANGE, like Table I's."""
    base = paper_rewards("i-shape")
    rng = np.random.default_rng(HELD_OUT_SEED + seed)
    off = 1 - np.eye(base.K)
    while True:
        T = {a: np.asarray(v, dtype=float) + ROBOT_SPREAD * rng.standard_normal(v.shape) * off
             for a, v in base.T.items()}
        r = Rewards(base.mechanisms, base.behaviours, list(base.states), T)
        ranked = optimize(r, "translate+x", top=2, method="enumerate").ranked
        if not ranked or ranked[0].cost <= 0:
            continue
        gap = ranked[0].cost - max(ranked[1].cost if len(ranked) > 1 else 0.0, 0.0)
        if GAP_RANGE[0] <= gap <= GAP_RANGE[1]:
            return r, gap


def _robot_one(job: tuple[int, float | None] | tuple[int, float | None, bool]
               ) -> tuple[bool, int, float]:
    """One run on robot `seed` (of the held-out family when the job says so); right
    means the gait named is the best (with epsilon: within epsilon of the best, what the
    stop claims)."""
    seed, epsilon, held_out = (*job, False)[:3]
    r = _held_out_robot(seed)[0] if held_out else _robot(seed)
    res = optimize(r, "translate+x", top=1, method="enumerate")
    robot = SyntheticRobot(r, SIGMA, seed=seed, start=0)
    pol = AdaptivePolicy(r.states, ("translate+x",), confidence=0.95, epsilon=epsilon,
                         seed=seed, max_trials=MAX_TRIALS)
    while not pol.done():
        i, j = pol.next_transition(robot.state)
        _, _, d = robot.move(j)
        pol.observe(i, j, *d)
    named = pol.best()["translate+x"]
    if epsilon is None:
        right = list(named) == list(res.best.states)
    else:
        t = get_task("translate+x")
        T = np.stack([np.asarray(r.T[a], dtype=float) for a in ("Tx", "Ty", "Ttheta")])
        cost = circuit_cost(T, t.a_vec, t.b_vec, [r.states.index(x) for x in named]) \
            if named else 0.0
        right = cost >= res.best.cost - epsilon - 1e-9
    return right, pol.trials, pol.confidence()["translate+x"]


def _robot_rows(ex: ProcessPoolExecutor, epsilon: float | None
                ) -> list[tuple[str, str, str]]:
    out = list(ex.map(_robot_one, [(s, epsilon) for s in range(ROBOTS)], chunksize=10))
    right = np.array([o[0] for o in out])
    trials = np.array([o[1] for o in out])
    claimed = np.array([o[2] for o in out]) >= 0.95
    calib = right[claimed].mean() if claimed.any() else float("nan")
    stop = "default stop" if epsilon is None else f"--epsilon {epsilon:g}, right = within it"
    return [(f"  across {ROBOTS} robots (Table I + N(0, {ROBOT_SPREAD:g}^2) per entry), "
             + stop,
             f"{claimed.sum()} claimed >= 95%, {calib:.1%} of them right; {right.mean():.1%} "
             f"right overall, mean {trials.mean():.0f} trials (median {np.median(trials):.0f})",
             goal(calib >= 0.95, "goal: >= 95% right when it claims 95%"))]


def _held_out_rows(ex: ProcessPoolExecutor, epsilon: float | None, table_right: float,
                   table_trials: float) -> list[tuple[str, str, str]]:
    """The setting on the held-out family, beside its Table I figure."""
    out = list(ex.map(_robot_one, [(s, epsilon, True) for s in range(HELD_OUT)],
                      chunksize=10))
    right = np.array([o[0] for o in out])
    trials = np.array([o[1] for o in out])
    claimed = np.array([o[2] for o in out]) >= 0.95
    gaps = np.array([_held_out_robot(s)[1] for s in range(min(HELD_OUT, 50))])
    return [(f"  held out: {HELD_OUT} random robots, best/second gap {GAP_RANGE[0]:g}-"
             f"{GAP_RANGE[1]:g} (mean {gaps.mean():.2f}; Table I's {TABLE_I_GAP:g}), "
             f"not tuned on",
             f"{right.mean():.1%} ± {_se(right):.1%} correct, mean {trials.mean():.0f} ± "
             f"{_se(trials):.0f} trials; {claimed.sum()} claimed >= 95%, "
             f"{_share(right, claimed)} of them right",
             goal(right.mean() >= 0.95 and trials.mean() <= 400,
                  f"Table I (tuned on): {table_right:.1%} correct in {table_trials:.0f} "
                  f"trials; goal >= 95% with <= 400 trials"))]


def _adaptive_rows(ex: ProcessPoolExecutor, epsilon: float | None, seeds: int,
                   rate: float) -> list[tuple[str, str, str]]:
    out = list(ex.map(_adaptive_one, [(s, epsilon, False) for s in range(seeds)],
                      chunksize=10))
    right = np.array([o[0] for o in out])
    trials = np.array([o[1] for o in out])
    conf = np.array([o[2] for o in out])
    claimed = conf >= 0.95
    calib = right[claimed].mean() if claimed.any() else float("nan")
    budget = {b: (np.array([o[3][b][0] for o in out]), np.array([o[3][b][1] for o in out]),
                  np.minimum(trials, b)) for b in BUDGETS}
    right_b, sure_b, used_b = budget[CLI_BUDGET]
    opt = "--confidence 0.95" + (f" --epsilon {epsilon:g}" if epsilon is not None else "")
    return [
        (f"adaptive ({opt}), {seeds} seeds",
         f"{right.mean():.1%} ± {_se(right):.1%} correct, mean {trials.mean():.0f} ± "
         f"{_se(trials):.0f} trials (median {np.median(trials):.0f}, max {trials.max()})",
         goal(right.mean() >= 0.95 and trials.mean() <= 400,
              "goal >= 95% with <= 400 trials") + "; plain top-two TS: 470-570"),
        (f"  calibration: runs that claimed >= 95%{' (within epsilon)' if epsilon else ''}",
         f"{claimed.sum()} of {len(claimed)} runs, {calib:.1%} right",
         goal(calib >= 0.95, "goal: >= 95% right")),
        (f"  within the CLI's default budget (--max-trials {CLI_BUDGET}, 20 rounds' worth)",
         f"{right_b.mean():.1%} right, mean {used_b.mean():.0f} trials; {sure_b.sum()} "
         f"stopped confident, {_share(right_b, sure_b)} of them right",
         "fixed 20 rounds (240 trials): the first row"),
        ("  a budget instead: " + ", ".join(f"--max-trials {b}" for b in BUDGETS[1:]),
         "; ".join(f"{b}: {budget[b][0].mean():.1%} ± {_se(budget[b][0]):.1%} right, mean "
                   f"{budget[b][2].mean():.0f} ± {_se(budget[b][2]):.0f}" for b in BUDGETS[1:]),
         "goal >= 95% with <= 400 trials on average"),
    ] + (_held_out_rows(ex, epsilon, right.mean(), trials.mean())
         if epsilon is None or epsilon == GOAL_EPSILON else []) \
        + _alt_rows(ex, epsilon, rate, right.mean(), trials.mean())


def _se(x: np.ndarray) -> float:
    """Standard error of the mean of x (of a share, for booleans)."""
    x = np.asarray(x, dtype=float)
    return float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else float("nan")


def _share(right: np.ndarray, among: np.ndarray) -> str:
    return f"{right[among].mean():.1%}" if among.any() else "-"


def _alt_rows(ex: ProcessPoolExecutor, epsilon: float | None, rate: float, p: float,
              mean_trials: float) -> list[tuple[str, str, str]]:
    """The same setting on lambda, and the least error the change of measure allows
    there to a learner right p of the time on Table I with that many trials."""
    out = list(ex.map(_adaptive_one, [(s, epsilon, True) for s in range(ALT_SEEDS)],
                      chunksize=5))
    right = np.array([o[0] for o in out])
    trials = np.array([o[1] for o in out])
    claimed = np.array([o[2] for o in out]) >= 0.95
    floor = kl_floor(p, (mean_trials + 1) * rate)
    return [(f"  on lambda (S_I2 best by 1), {ALT_SEEDS} seeds",
             f"{right.mean():.1%} right, mean {trials.mean():.0f} trials; "
             f"{claimed.sum()} claimed >= 95%, {_share(right, claimed)} of them right",
             f"with {p:.1%} right in {mean_trials:.0f} trials on Table I, any learner "
             f"names S_I1 here >= {floor:.1%} of the time")]


def run() -> list[tuple[str, str, str]]:
    fixed = _fixed_rounds(20, 2000)
    need = next((n for n in range(20, 400, 10) if _fixed_rounds(n, 2000) >= 0.95), None)
    rows = [
        (f"fixed 20 rounds (240 trials), I-shape σ={SIGMA:g}, 2000 draws",
         f"{fixed:.1%} correct translation gait", "reference measured before: 74%"),
        ("fixed rounds needed for 95% correct",
         f"{need} rounds = {need * 12 if need else '?'} trials", "reference: about 2,100"),
    ]
    table1 = paper_rewards("i-shape")
    b = lower_bound(table1, "translate+x", SIGMA, delta=0.05)
    rows.append(("lower bound: any learner right >= 95% on every robot (Garivier-Kaufmann)",
                 f"mean trials >= {b.trials:.0f} here (T* = {b.t_star:.0f} x kl(0.05, 0.95); "
                 f"gap {b.gap:g} over {len(b.weights)} decisive transitions, x and y only)",
                 "the goal asks <= 400: below this bound; a Bayesian stop can go below it on "
                 "one robot only by being wrong more often on others"))
    alt, rate, walk = _alternative()
    moved = max(float(np.abs(np.asarray(alt.T[a]) - np.asarray(table1.T[a])).max())
                for a in alt.T)
    rows.append(("lower bound counting the walk and the kinks: a learner right >= 95% on "
                 "Table I and on lambda",
                 f"mean trials >= {walk:.0f} on Table I (lambda: decisive means moved by <= "
                 f"{moved:.2f}, S_I2 best by 1; {rate * 1000:.2f} mnats per trial at best)",
                 "the goal asks <= 400 at >= 95%: reachable only by a learner that is "
                 "wrong more often on lambda"))
    workers = min(2, os.cpu_count() or 1)
    with ProcessPoolExecutor(workers) as ex:
        for eps, seeds in SETTINGS:
            rows += _adaptive_rows(ex, eps, seeds, rate)
            if eps is None or eps == GOAL_EPSILON:
                rows += _robot_rows(ex, eps)
    return rows
