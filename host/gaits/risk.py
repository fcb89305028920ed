"""``--risk K`` at MILP scale: maximise cost(J) - K·sqrt(V) exactly.

V = sum of per-arc cost variances is linear in the arcs, but sqrt is not. On an
interval lo <= V <= hi the chord of sqrt lies below it, so maximising
cost - K·chord(V) over circuits with V in the interval bounds the true objective
from above, and the circuit found gives a true value from below. Intervals whose
bound does not beat the best circuit are dropped, the others split at the found V
(a one-dimensional spatial branch and bound); it stops when no interval can beat
the best by more than the tolerance, so the answer is exact.
"""

from __future__ import annotations

import heapq
import math
import time
from typing import TYPE_CHECKING

import numpy as np

from host.gaits.objective import Problem

if TYPE_CHECKING:
    from host.gaits.milp import Progress

TOL = 1e-7
MAX_SOLVES = 200


def solve_top_risk(problem: Problem, n: int, time_limit: float | None,
                   progress: Progress):
    from host.gaits.milp import MilpOutcome, true_value

    t0 = time.perf_counter()
    deadline = t0 + (time_limit if time_limit is not None else 1e9)
    found: list[tuple[int, ...]] = []
    optimal, gap, solves = True, 0.0, 0
    for _ in range(n):
        progress(f"mean - {problem.objective.risk:g}·std: gait {len(found) + 1} of {n}")
        cyc, ok, g, used = _best(problem, found, deadline)
        solves += used
        if cyc is None:
            break
        found.append(cyc)
        if not ok:
            optimal, gap = False, g
            break
    stats = {"solves": solves, "cuts": 0, "seconds": time.perf_counter() - t0}
    found.sort(key=lambda c: -true_value(problem, c))
    return MilpOutcome(found, optimal, gap if not optimal else 0.0, not found, stats)


def _best(problem: Problem, exclude: list, deadline: float):
    """(cycle, proven, gap, solves) of max cost - K·sqrt(V) over circuits not excluded."""
    from host.gaits.milp import true_value

    k = problem.k
    vmax = float(np.sort(problem.var[~np.eye(k, dtype=bool)])[::-1][:k].sum())
    if problem.objective.max_std is not None:
        vmax = min(vmax, problem.objective.max_std ** 2)
    best, best_val, solves = None, -math.inf, 0
    heap = [(-math.inf, 0.0, vmax)]  # (-upper bound, lo, hi)
    while heap and solves < MAX_SOLVES:
        neg_ub, lo, hi = heapq.heappop(heap)
        if -neg_ub <= best_val + TOL * max(1.0, abs(best_val)):
            break
        if time.perf_counter() > deadline:
            heapq.heappush(heap, (neg_ub, lo, hi))
            break
        cyc, ub = _solve_interval(problem, exclude, lo, hi, deadline)
        solves += 1
        if cyc is None:
            continue
        val = true_value(problem, cyc)
        if val > best_val:
            best, best_val = cyc, val
        if ub > best_val + TOL * max(1.0, abs(best_val)):
            v = _variance(problem, cyc)
            cut = v if lo + 1e-9 < v < hi - 1e-9 else (lo + hi) / 2
            if hi - lo > 1e-9:
                heapq.heappush(heap, (-ub, lo, cut))
                heapq.heappush(heap, (-ub, cut, hi))
    if best is None:
        return None, True, 0.0, solves
    open_ub = max((-h[0] for h in heap), default=-math.inf)
    if open_ub <= best_val + TOL * max(1.0, abs(best_val)):
        return best, True, 0.0, solves
    return best, False, abs(open_ub - best_val) / max(abs(open_ub), 1e-9), solves


def _variance(problem: Problem, cyc: tuple[int, ...]) -> float:
    from host.gaits.circuits import arcs_of

    return float(sum(problem.var[i, j] for i, j in arcs_of(cyc)))


def _solve_interval(problem: Problem, exclude: list, lo: float, hi: float, deadline: float):
    """Max cost - K·chord(V) with lo <= V <= hi: (cycle, its bound) or (None, -inf)."""
    from host.gaits.milp import CycleModel

    m = CycleModel(problem, mtz=True)
    va = problem.var[m.ai, m.aj]
    m.add_extra(va, lo - 1e-9, hi + 1e-9)
    for c in exclude:
        m.no_good(c)
    r = problem.objective.risk
    slope = (math.sqrt(hi) - math.sqrt(lo)) / (hi - lo) if hi > lo else 0.0
    intercept = math.sqrt(lo) - slope * lo
    c = m.objective(m.arc_value() - r * slope * va)
    m.separate_lp(c, deadline)
    res, cycles = m.solve_mip(c, deadline)
    if res.x is None or len(cycles) != 1:
        return None, -math.inf
    bound = -res.fun - r * intercept
    if res.status != 0 and res.mip_dual_bound is not None:
        bound = -res.mip_dual_bound - r * intercept
    return cycles[0], bound
