"""--per-second at MILP scale: the best cost per second of cycle time, by Dinkelbach's
method over the MILP's linear solves (``dinkelbach``), started at the rate heuristic's
best circuit (``host.gaits.heuristic.best_ratio_circuits``)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from host.gaits import narrowing
from host.gaits.circuits import arcs_of
from host.gaits.heuristic import best_ratio_circuits
from host.gaits.model import CycleModel, rel_gap, true_value

# --per-second: the heuristic start's time is RATIO_START_S + K · RATIO_START_PER_K.
# Measured (random [-10, 10] with durations, translate+x, the C local search): 0.05 +
# K · 0.003 s made K = 16 seeds 0-3 1.05/1.90/0.69/1.79 -> 0.64/1.48/0.57/1.38 s (numpy
# searches alike) and K = 32 seeds 0-3 in all 37.3 -> 41.7 s, but K = 64 seed 0 13.1 ->
# 28.5 s (3 solves instead of 2): the start's rate matters more than its time there
RATIO_START_S = 0.25
RATIO_START_PER_K = 1 / 64
TIE_SLACK = 1e-6  # --per-second: a circuit of N - rate·D >= -TIE_SLACK ties at that rate
# --per-second: the heuristic start and the proof merged with the tie search (off: the
# best-cost circuit's rate first, then only better rates, the tie search apart; the
# bench's comparison)
RATIO_MERGED = True

# host.gaits.milp's linear solve: (model, rate, deadline, floor, order) -> its answer
SolveLinear = Callable[..., Any]


def dinkelbach(model: CycleModel, deadline: float, solve_linear: SolveLinear):
    """max N(x)/D(x) by Dinkelbach: solve max N - lam·D, lam <- N/D, until the max is 0.

    lam starts at the rate of a heuristic circuit (``_ratio_start``) that the model allows,
    or else at that of the best-cost circuit (a lam = 0 solve, its tie-break skipped), so
    each lam is the rate of a feasible circuit and the sequence increases to the optimum.
    Each later solve asks only for a circuit of N - lam·D >= -TIE_SLACK other than the
    one of rate lam (one level, ``host.gaits.narrowing.floor_solve``, and a no-good): one
    above the tolerance is a better rate; none proves the last circuit optimal and
    without a tie (``model.unique``: solve_top needs no tie search); one in between is a
    tie, which solve_top's tie search then collects. So the proof and the tie search are
    one solve. Random [-10, 10] with durations, translate+x: the lam = 0 start, whose
    solve (8 s at K = 32 seed 0) only gave rate 23.9 of the optimum's 51.7, then a
    solve per rate, the proof and the tie search, took at K = 16 seeds 0-2 6.2/8.9/3.0 s
    and at K = 32 seeds 0-3 57.7/29.0/27.2/50.3 s; the heuristic start (rate 51.3 in
    about 0.4 s there) and the merged proof: 1.7/2.7/1.2 s and 18.3/9.4/20.9/19.0 s,
    the same answers (1-3 solves instead of 5-7); K = 64 seed 0 300 s unproven -> 50 s."""
    if model.tie_rate is not None:  # the tie search: another circuit of this rate?
        return solve_linear(model, model.tie_rate, deadline, -TIE_SLACK, order=False)
    merged = RATIO_MERGED
    best = _ratio_start(model, deadline) if merged else None
    if best is None:  # the first circuit only starts lam: its tie-break does not matter
        best, proven, _, status = solve_linear(model, 0.0, deadline, order=False)
        if best is None or not proven:  # its gap is the cost's, not the rate's
            return best, proven, None, status
    lam = true_value(model.p, best)  # the rate, cost / D
    for _ in range(60):
        model.progress(f"per second: {lam:.4g} per s reached, is there more?")
        n0 = len(model.extra)
        if merged:  # any other circuit that ties or beats it
            model.no_good(best)
            floor = -TIE_SLACK
        else:  # only a better one
            floor = 1e-9 * max(1.0, abs(lam * model.p.sums(arcs_of(best))[2]))
        try:
            cyc, proven, gap, status = solve_linear(model, lam, deadline, floor,
                                                     order=False)
        finally:
            del model.extra[n0:]
        value = None
        if cyc is not None:
            J, _, D = model.p.sums(arcs_of(cyc))
            num = float(model.p.task.cost(J))
            value = num - lam * D
        if value is not None and value > 1e-9 * max(1.0, abs(num)):
            bound = _rate_bound(model, lam)
            best, lam = cyc, num / D  # a better rate
            if not proven:
                return best, False, None if bound is None else rel_gap(bound, lam), "ok"
            continue
        if cyc is None and status == "limit" or cyc is not None and not proven:
            bound = _rate_bound(model, lam)  # the time ran out
            return best, False, None if bound is None else rel_gap(bound, lam), "ok"
        # nothing else reaches the tie slack (no tie: no tie search), or a tie
        model.unique = merged and (value is None or value < -TIE_SLACK)
        model.probe_ties = []
        return best, True, 0.0, "ok"
    return best, False, None, "ok"


def _rate_bound(model: CycleModel, lam: float) -> float | None:
    """A bound on every circuit's rate when the last solve of N - lam·D stopped at its
    time limit with bound U (over the circuits it searched; the one of rate lam has
    value 0): rate = lam + (N - lam·D)/D <= lam + max(U, 0)/D_min, with D_min = 2 x the
    shortest transition time (a circuit has at least two)."""
    if model.dual_bound is None:
        return None
    d_min = 2.0 * float(model.p.dur[~np.eye(model.k, dtype=bool)].min())
    return lam + max(model.dual_bound, 0.0) / d_min


def ratio_start_deadline(k: int, deadline: float) -> float:
    """When the rate heuristic's start must end: RATIO_START_S + K/64 s from now, or a
    tenth of the time left to ``deadline``."""
    now = time.perf_counter()
    return now + min(RATIO_START_S + k * RATIO_START_PER_K, 0.1 * max(deadline - now, 0.0))


def _ratio_start(model: CycleModel, deadline: float) -> tuple[int, ...] | None:
    """The best-rate circuit of the heuristic (``host.gaits.heuristic``) that the model
    allows (no-goods and caps), by ``ratio_start_deadline``."""
    p = model.p
    if p.k < 3:
        return None
    for cyc in best_ratio_circuits(p.T, p.task.a, p.task.b, p.dur,
                                   ratio_start_deadline(p.k, deadline)):
        if narrowing.allows(model, narrowing.solution_of(model, cyc)):
            return cyc
    return None
