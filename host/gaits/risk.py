"""``--risk K`` at any scale: maximise cost(J) - K·sqrt(V) exactly.

V = sum of per-arc cost variances is linear in the arcs, but sqrt is not. On an
interval lo <= V <= hi the chord of sqrt lies below it, so maximising
cost - K·chord(V) over circuits with V in the interval bounds the true objective
from above, and the circuit found gives a true value from below. Intervals whose
bound does not beat the best circuit are dropped, the others split at the found V
(a one-dimensional spatial branch and bound); it stops when no interval can beat
the best by more than the tolerance, so the answer is exact.

The best so far prunes inside the intervals too: it starts as the heuristic's circuit
(the plain cost's, when the cap and the no-goods allow it), and each interval is solved
only above it, as one level (``host.gaits.narrowing.floor_solve``: the arcs fixed that
such a circuit cannot use). An interval whose solve runs out of time stays open (the
answer is then unproven). Random [-10, 10] with std, --risk 1, K = 32 seeds 0/1:
116/126 s -> 82/34 s with the levels, 64/14 s with the heuristic start as well; K = 16
seeds 0-2: 5.1/3.0/2.6 -> 3.2/2.1/1.8 s (levels alone).

Two backends solve the intervals: the MILP (``_solve_interval``, the interval as a
constraint row) and the branch and bound (``host.gaits.bnb.Solver.interval``: the
interval as the C search's side constraint, relaxed into its assignment bound with one
multiplier per side, the chord's slope on V as a fourth axis). The branch and bound
also polishes the heuristic's start by tangents before the first interval (-sqrt(V) >=
-(V / 2t + t / 2), equal at t = sqrt(V): at K = 32 one step reached the optimum, so the
intervals only had to prove it), and searches ties at every K. The first two intervals
end at the start's V, where the chord is exact (K = 32 seed 0 on the branch and bound:
the one interval [0, V_max] took 12 s of 19 s from the plain heuristic's start; 8.9 s
in all with the polish and the split). Where no heuristic circuit is within --max-std,
the start is the circuit of least V (``least_variance``); above the cap, no circuit is.

With --per-second as well, Dinkelbach runs over this search (``_best_rate``): each step
maximises cost - K·sqrt(V) - rate·D, starting at the best rate among the rate heuristic's
circuits. (Before, the rates were compared with the intervals' bounds in cost units:
wrong, unproven answers.) Random with std and durations, K = 16 seed 0: 16.7 s, 10
interval solves.

Ties: circuits whose values are within ``TIE_TOL`` (``host.gaits.result``) of the best
are ranked like the enumeration's (fewer transitions, then the canonical order), so the
search collects them (``_search``): every circuit it finds at or above the best
less that tolerance is excluded from the interval solves after it, which then look only
for another one that good, with no tolerance of their own. On random [-10, 10] with std
(K = 16 seeds 0-2) that took the same 5/3/3 interval solves as before, in 13.4-14.2 s
in all against 12.3-12.6 s (two runs each). With --per-second the rate's ties are a
search of their own after the best rate (``_rate_ties``). More than MAX_TIES ties, or the
time running out, leaves their order unproven (``tie_break_proven`` false). Above
TIES_MAX_K they are not searched on the MILP (``tie_break_proven`` None): the proof that
nothing else comes that close doubled the time at K = 32 (on the branch and bound it
took no longer). Degenerate rewards tie (means all 0,
equal stds); learned ones hardly ever.
"""

from __future__ import annotations

import heapq
import math
import time
from typing import TYPE_CHECKING, Protocol

import numpy as np

from host.gaits.circuits import arcs_of
from host.gaits.objective import Problem

if TYPE_CHECKING:
    from host.gaits.model import Progress

TOL = 1e-7
MAX_SOLVES = 200
MAX_TIES = 32  # ties collected per rank before the order is left unproven
# the exact tie search up to this K; above it proving that no other circuit comes
# within TIE_TOL of the best doubled the time (K = 32 seed 1: 16.0 -> 32.1 s, the same
# 3 interval solves), so ties are not searched there (tie_break_proven: None)
TIES_MAX_K = 16


def solve_top_risk(problem: Problem, n: int, time_limit: float | None,
                   progress: Progress, backend: Backend | None = None):
    """The n best circuits by cost - K·sqrt(V) (plus the ties of each, up to the
    backend's ties_max_k), best first. ``backend``: what solves an interval, the MILP
    (``MILP``) unless another is given (the branch and bound, ``host.gaits.bnb``)."""
    from host.gaits.milp import MilpOutcome
    from host.gaits.model import true_value

    backend = backend or MILP
    t0 = time.perf_counter()
    deadline = t0 + (time_limit if time_limit is not None else 1e9)
    found: list[tuple[int, ...]] = []
    proven: list[tuple[int, ...]] = []  # those proven the best left (and their ties)
    optimal, gap, solves = True, 0.0, 0
    search_ties = problem.k <= backend.ties_max_k
    order_proven: bool | None = True if search_ties else None
    order_limit = False
    while len(found) < n:
        progress(f"mean - {problem.objective.risk:g}·std: gait {len(found) + 1} of {n}")
        if problem.objective.per_second or not search_ties:
            best = _best_rate if problem.objective.per_second else _best
            cyc, ok, g, used = best(problem, found, deadline, backend=backend)
            ties, complete = [], True
        else:
            cyc, ties, ok, g, complete, used = _search(problem, found, deadline, backend=backend)
        solves += used
        if cyc is None:
            break
        found.append(cyc)
        if not ok:
            optimal, gap = False, g
            break
        proven.append(cyc)
        if problem.objective.per_second and search_ties:  # the rate's: a search apart
            progress(f"mean - {problem.objective.risk:g}·std per second: ties with gait "
                     f"{len(found)}")
            ties, complete, used = _rate_ties(problem, found, deadline, backend)
            solves += used
        found += ties
        proven += ties  # as good as the proven one (within TIE_TOL)
        if not complete:
            order_proven = False
            order_limit = time.perf_counter() > deadline
            break
    stats = {"solves": solves, "cuts": 0, "seconds": time.perf_counter() - t0,
             "tie_break_proven": order_proven, "tie_break_limit": order_limit,
             "ties_found": len(found), "proven_cycles": proven}
    found.sort(key=lambda c: -true_value(problem, c))
    return MilpOutcome(found, optimal, gap if not optimal else 0.0, not found, stats)


def _best_rate(problem: Problem, exclude: list, deadline: float,
               backend: Backend | None = None):
    """--per-second with --risk: (cycle, proven, gap, solves) of max (cost - K·sqrt(V)) / D
    by Dinkelbach over ``_best``: lam starts at the best rate of the heuristic's circuits
    (``host.gaits.heuristic.best_ratio_circuits``, each scored with the risk), then
    x <- argmax cost - K·sqrt(V) - lam·D and lam <- its rate, until that max is 0 (within
    the tolerance): the last circuit's rate is then the best."""
    lam, best = _rate_start(problem, exclude, deadline)
    solves = 0
    for _ in range(60):
        cyc, ok, _, used = _best(problem, exclude, deadline, lam, backend)
        solves += used
        if cyc is None:
            return best, ok and best is not None, None, solves
        n_val = risk_value(problem, cyc)
        D = problem.sums(arcs_of(cyc))[2]
        if best is not None and n_val - lam * D <= TOL * max(1.0, abs(n_val)):
            return best, ok, None if not ok else 0.0, solves  # nothing beats rate lam
        best, lam = cyc, n_val / D
        if not ok:
            return best, False, None, solves
    return best, False, None, solves


def _rate_start(problem: Problem, exclude: list, deadline: float):
    """(rate, circuit) of the best allowed heuristic circuit for the rate with the risk,
    or (0, None): with lam = 0 the first solve is the risk's plain solve."""
    from host.gaits.heuristic import best_ratio_circuits
    from host.gaits.model import true_value
    from host.gaits.ratio import ratio_start_deadline

    if problem.k < 3:
        return 0.0, None
    t = problem.task
    cands = best_ratio_circuits(problem.T, t.a, t.b, problem.dur,
                                ratio_start_deadline(problem.k, deadline))
    ok = _allowed(problem, cands, exclude, _vmax(problem))
    if not ok:
        return 0.0, None
    rates = [true_value(problem, c) for c in ok]  # (cost - K·sqrt(V)) / D
    best = int(np.argmax(rates))
    return rates[best], ok[best]


def risk_value(problem: Problem, cyc: tuple[int, ...], lam: float = 0.0) -> float:
    """cost - K·sqrt(V) - lam·D of one circuit (no division by D)."""
    J, V, D = problem.sums(arcs_of(cyc))
    v = float(problem.task.cost(J)) - problem.objective.risk * math.sqrt(max(V, 0.0))
    return v - lam * D if lam else v


def _vmax(problem: Problem) -> float:
    k = problem.k
    vmax = float(np.sort(problem.var[~np.eye(k, dtype=bool)])[::-1][:k].sum())
    if problem.var_cap is not None:
        vmax = min(vmax, problem.var_cap)
    return vmax


def _best(problem: Problem, exclude: list, deadline: float, lam: float = 0.0,
          backend: Backend | None = None):
    """(cycle, proven, gap, solves) of max cost - K·sqrt(V) - lam·D over circuits not
    excluded (lam: --per-second's Dinkelbach, ``_best_rate``)."""
    best, _, proven, gap, _, solves = _search(problem, exclude, deadline, lam, collect=False,
                                              backend=backend)
    return best, proven, gap, solves


def _search(problem: Problem, exclude: list, deadline: float, lam: float = 0.0,
            collect: bool = True, tie_tol: float | None = None,
            start: tuple[int, ...] | None = None, backend: Backend | None = None):
    """The interval branch and bound: (best, ties, proven, gap, complete, solves).

    Without ``collect`` it looks only for a circuit that beats the best so far by more
    than TOL (``_best``). With it, it also collects the circuits that tie with the best
    (values within TIE_TOL as ``host.gaits.result.ties`` has it, or within ``tie_tol``):
    every circuit found at or above the best's value less that tolerance (the level) is
    excluded from the interval solves after it, which then only look for another one
    above the level; so an interval is done when nothing else there reaches the level.
    ``complete``: no other tie exists (False when MAX_TIES were collected: the search then
    goes on for a better circuit only, at the best's value plus TOL). ``start``: a known
    circuit as the first best, instead of the heuristic's (which the backend may polish
    first). ``backend``: what solves an interval (the MILP by default)."""
    from host.gaits.result import TIE_TOL, ties

    backend = backend or MILP

    def tied(a: float, b: float) -> bool:
        return ties(a, b) if tie_tol is None else abs(a - b) <= tie_tol

    vmax = _vmax(problem)
    excl = list(exclude)
    if start is not None:
        best, best_val = start, risk_value(problem, start, lam)
    else:
        least = least_variance(problem.var)
        best, best_val = _heuristic_start(problem, exclude, vmax, deadline, lam, least)
        if best is not None:
            best = backend.polish(problem, best, exclude, deadline, lam)
            best_val = risk_value(problem, best, lam)
        elif _variance(problem, least) > vmax + 1e-9:
            return None, [], True, 0.0, True, 0  # no circuit within the cap
    found_ties: list[tuple[int, ...]] = []
    if collect and best is not None:
        excl.append(best)
    solves = 0

    def collecting() -> bool:
        return collect and len(found_ties) < MAX_TIES

    def level() -> float:
        if best is None:
            return -math.inf
        if collecting():
            return best_val - (TIE_TOL * max(1.0, abs(best_val)) if tie_tol is None
                               else tie_tol)
        return best_val + TOL * max(1.0, abs(best_val))

    heap = [(-math.inf, 0.0, vmax)]  # (-upper bound, lo, hi)
    v0 = _variance(problem, best) if best is not None else 0.0
    if 1e-9 < v0 < vmax - 1e-9:  # the first chords end at the start's V (exact there)
        heap = [(-math.inf, 0.0, v0), (-math.inf, v0, vmax)]
    while heap and solves < MAX_SOLVES:
        neg_ub, lo, hi = heapq.heappop(heap)
        if -neg_ub < level() or (not collecting() and -neg_ub <= level()):
            heapq.heappush(heap, (neg_ub, lo, hi))
            break
        cyc, ub, state = _solve_popped(problem, excl, heap, (neg_ub, lo, hi), deadline,
                                       level() if collect else best_val, lam, strict=collect,
                                       backend=backend)
        solves += state != "late"
        if state != "ok":
            break
        if cyc is None:
            continue
        val = risk_value(problem, cyc, lam)
        taken = collect  # excluded from here on (never excluded before): the best or a tie
        if not collect:
            if val > best_val:
                best, best_val = cyc, val
        elif best is None or (val > best_val and not tied(val, best_val)):
            found_ties = [t for t in ([best] if best is not None else []) + found_ties
                          if tied(risk_value(problem, t, lam), val)]
            best, best_val = cyc, val
        elif tied(val, best_val):
            if val > best_val:  # the best stays the highest of the tied values
                found_ties.append(best)
                best, best_val = cyc, val
            else:
                found_ties.append(cyc)
        else:
            taken = False  # the chord overestimated it: below the level
        if taken:
            excl.append(cyc)
        if ub >= level() if collect else ub > level():
            v = _variance(problem, cyc)
            cut = v if lo + 1e-9 < v < hi - 1e-9 else (lo + hi) / 2
            if hi - lo > 1e-9:
                heapq.heappush(heap, (-ub, lo, cut))
                heapq.heappush(heap, (-ub, cut, hi))
            elif taken:
                heapq.heappush(heap, (-ub, lo, hi))  # more may lie there
    open_ub = max((-h[0] for h in heap), default=-math.inf)
    if best is None:
        return None, [], True, 0.0, True, solves
    complete = collecting() and open_ub < level()
    if open_ub <= best_val + TOL * max(1.0, abs(best_val)):
        return best, found_ties, True, 0.0, complete, solves
    if not math.isfinite(open_ub):  # an interval was never solved: no bound on it
        return best, found_ties, False, None, False, solves
    gap = abs(open_ub - best_val) / max(abs(open_ub), 1e-9)
    return best, found_ties, False, gap, False, solves


def _heuristic_start(problem: Problem, exclude: list, vmax: float, deadline: float,
                     lam: float, least: tuple[int, ...]):
    """A heuristic circuit (the plain cost's, else ``least``, the circuit of least V) as
    the first best, when it is allowed (not excluded, variance within the cap), so that
    even the first interval is solved only above its value. (None, -inf) otherwise."""
    from host.gaits.heuristic import best_circuit

    cands = [least]  # the circuit of least V: within any cap that some circuit meets
    if problem.k >= 3:
        t = problem.task
        hc, _, pool = best_circuit(problem.T, t.a, t.b,
                                   deadline=min(deadline, time.perf_counter() + 1.0))
        cands = [hc, *pool, *cands]
    ok = _allowed(problem, cands, exclude, vmax)
    return (ok[0], risk_value(problem, ok[0], lam)) if ok else (None, -math.inf)


def least_variance(var: np.ndarray) -> tuple[int, ...]:
    """The circuit of least V (canonical): Floyd-Warshall on the arcs' variances (>= 0)
    with the diagonal left out, so d[i, i] ends as the least circuit through i. No
    circuit within a --max-std cap exists when it is above the cap."""
    from host.gaits.circuits import canonical

    k = var.shape[0]
    d = np.array(var, dtype=float)
    np.fill_diagonal(d, np.inf)
    nxt = np.tile(np.arange(k), (k, 1))  # nxt[i, j]: the first state after i towards j
    for m in range(k):
        via = d[:, m:m + 1] + d[m:m + 1, :]
        better = via < d
        d = np.where(better, via, d)
        nxt = np.where(better, nxt[:, m:m + 1], nxt)
    i = int(np.argmin(np.diag(d)))
    path = [i]
    j = int(nxt[i, i])
    while j != i and len(path) < k:
        path.append(j)
        j = int(nxt[j, i])
    return canonical(tuple(path))


def _allowed(problem: Problem, cycles: list, exclude: list, vmax: float) -> list:
    """The circuits, in order, that are not excluded and whose variance is within vmax."""
    from host.gaits.circuits import canonical

    banned = {canonical(c) for c in exclude}
    return [c for c in cycles
            if canonical(c) not in banned and _variance(problem, c) <= vmax + 1e-9]


def _variance(problem: Problem, cyc: tuple[int, ...]) -> float:
    return problem.sums(arcs_of(cyc))[1]


def _solve_popped(problem: Problem, exclude: list, heap: list, entry: tuple, deadline: float,
                  best_val: float, lam: float = 0.0, strict: bool = False,
                  backend: Backend | None = None):
    """``_solve_interval`` on an interval popped from the heap: (cycle or None, bound,
    state). State "late": the deadline had passed, no solve; "open": the time ran out
    inside the solve. Both put the interval back on the heap, still open; "ok" otherwise."""
    _, lo, hi = entry
    if time.perf_counter() > deadline:
        heapq.heappush(heap, entry)
        return None, math.inf, "late"
    cyc, ub = (backend or MILP).interval(problem, exclude, lo, hi, deadline, best_val, lam,
                                         strict)
    if cyc is None and ub > -math.inf:
        heapq.heappush(heap, entry)
        return None, ub, "open"
    return cyc, ub, "ok"


def _solve_interval(problem: Problem, exclude: list, lo: float, hi: float, deadline: float,
                    best_val: float = -math.inf, lam: float = 0.0, strict: bool = False):
    """Max cost - K·chord(V) with lo <= V <= hi: (cycle, its bound), (None, -inf) when no
    circuit there can matter, or (None, inf) when the time ran out before that was known.
    With a best circuit so far (``best_val``) only a circuit whose chord value beats it
    by more than TOL (relative) matters: one level at that value (the arcs fixed that
    such a circuit cannot use), and none found prunes the interval. ``strict``: a chord
    value equal to ``best_val`` matters too (the tie search's floor)."""
    from host.gaits.model import CycleModel
    from host.gaits.narrowing import floor_solve

    m = CycleModel(problem, mtz=True)
    va = problem.var[m.ai, m.aj]
    m.add_extra(va, lo - 1e-9, hi + 1e-9)
    for c in exclude:
        m.no_good(c)
    r = problem.objective.risk
    slope, intercept = chord(lo, hi)
    c = m.objective(m.arc_value(lam) - r * slope * va)
    m.separate_lp(c, deadline)
    if math.isfinite(best_val):
        floor = best_val + (0.0 if strict else TOL * max(1.0, abs(best_val))) + r * intercept
        res, cycles = floor_solve(m, c, deadline, floor)
    else:
        res, cycles = m.solve_mip(c, deadline)
    if res.x is None:
        return None, -math.inf if res.status == 2 else math.inf
    if len(cycles) != 1:
        return None, math.inf  # the time ran out with subtours only
    bound = -res.fun - r * intercept
    if res.status != 0 and res.mip_dual_bound is not None:
        bound = -res.mip_dual_bound - r * intercept
    return cycles[0], bound


def chord(lo: float, hi: float) -> tuple[float, float]:
    """(slope, intercept) of the chord of sqrt between V = lo and V = hi (below sqrt
    there, equal at both ends)."""
    slope = (math.sqrt(hi) - math.sqrt(lo)) / (hi - lo) if hi > lo else 0.0
    return slope, math.sqrt(lo) - slope * lo


class Backend(Protocol):
    """What solves the interval search's subproblems."""

    ties_max_k: int  # ties are searched up to this K

    def interval(self, problem: Problem, exclude: list, lo: float, hi: float,
                 deadline: float, best_val: float = -math.inf, lam: float = 0.0,
                 strict: bool = False) -> tuple[tuple[int, ...] | None, float]:
        """As ``_solve_interval``."""

    def polish(self, problem: Problem, cyc: tuple[int, ...], exclude: list,
               deadline: float, lam: float = 0.0) -> tuple[int, ...]:
        """A circuit at least as good as cyc (cost - K·sqrt(V) - lam·D), allowed as
        it is (not excluded, within the cap)."""


class _Milp:
    """The MILP backend: ``_solve_interval``; the heuristic's start as it is."""

    ties_max_k = TIES_MAX_K

    @staticmethod
    def interval(problem: Problem, exclude: list, lo: float, hi: float, deadline: float,
                 best_val: float = -math.inf, lam: float = 0.0, strict: bool = False):
        return _solve_interval(problem, exclude, lo, hi, deadline, best_val, lam, strict)

    @staticmethod
    def polish(problem: Problem, cyc: tuple[int, ...], exclude: list, deadline: float,
               lam: float = 0.0) -> tuple[int, ...]:
        return cyc


MILP = _Milp()


def _rate_ties(problem: Problem, found: list, deadline: float,
               backend: Backend | None = None):
    """--per-second: the circuits not in ``found`` whose rate ties with the proven best
    rate's circuit ``found[-1]``: (ties, complete, solves). One ``_search`` at that
    rate lam, from that circuit: cost - K·sqrt(V) - lam·D is 0 there, and a rate within
    TIE_TOL of lam makes it at least -TIE_TOL·max(1, |lam|)·D_max, D_max the longest cycle
    time any circuit can have, so no tie is missed."""
    from host.gaits.circuits import canonical
    from host.gaits.model import true_value
    from host.gaits.result import TIE_TOL

    best = found[-1]
    lam = true_value(problem, best)
    k = problem.k
    d_max = float(np.sort(problem.dur[~np.eye(k, dtype=bool)])[::-1][:k].sum())
    top, ties, _, _, complete, solves = _search(
        problem, found[:-1], deadline, lam, True, TIE_TOL * max(1.0, abs(lam)) * d_max, best,
        backend)
    return [c for c in [top, *ties] if c is not None and canonical(c) != canonical(best)], \
        complete, solves
