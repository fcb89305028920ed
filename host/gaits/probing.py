"""Phase two of the MILP with integral costs: among the circuits of the proven best cost,
the first in the enumeration's tie-break (fewer transitions, then the canonical order),
by yes/no probes (``least_key_probing``). ``host.gaits.milp`` lists what was measured."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from host.gaits.circuits import canonical
from host.gaits.model import LEX_OPTIONS, CycleModel, exact_value
from host.gaits.parallel import Pool, Task, first_decisive

# phase two probes the canonical order's states 2 .. PROBE_DEPTH + 1 (one probe per
# smaller state, K = 32 seeds 0-7, CPU s: the earlier key solve plus tie check 143 s in
# all; depth 1 131, 2 123, 3 118; one probe per position, K = 64 seed 0, wall s: depth
# 1/2/3/5 23.0/20.9/18.6/22.1)
PROBE_DEPTH = 3  # >= 1: after a tie check finds a tie, the probes must go deeper


def least_key_probing(model: CycleModel, c: np.ndarray, cyc: tuple[int, ...],
                      deadline: float):
    """Phase two by probing: the least (length, root, second state) among the circuits of
    cyc's proven optimal cost C, by yes/no questions, each a solve of the cost itself
    (cutoff C) under a few fixed bounds: a circuit of cost C that is shorter? (asked
    again while one is found) with a smaller root? then, position by position up to
    PROBE_DEPTH + 1, the first states of the best one fixed: with a smaller state at
    this position (every arc from the state before to one at or above the best one's
    fixed to 0)? The LP with the cuts so far answers many of these without a solve. Then
    the tie check: another circuit of cost C with those first states? None: the best one
    is the first in the canonical order (``model.unique``). One (a tie, kept in
    ``model.probe_ties`` unless it comes first): probe PROBE_DEPTH positions further and
    check again. Each question assumes no to the ones before it (the usual answer), so
    they go to the pool two at a time (``host.gaits.parallel``); a yes makes the ones
    after it moot, and they are asked again from the new best. Returns like
    ``best_cycle`` (proven: the cost is; status "order_limit" when the time ran out
    before the order was)."""
    p, k = model.p, model.k
    cost = exact_value(p, cyc)
    base = len(model.extra)
    fixed = (dict(model.lb_fix), dict(model.ub_fix))
    model.add_row(-c, cost - 0.5, np.inf)  # for the LP screen (the solves: a cutoff)
    length = model.length_row()
    best, proven = canonical(cyc), True
    stage, depth, limit = "shorter", 0, PROBE_DEPTH  # positions up to depth are proven
    seen: list[tuple[int, ...]] = []

    def ask(screen: bool) -> tuple[tuple[int, ...] | None, bool]:
        """(a circuit of cost C under the model's bounds now, or None; proven)"""
        if screen and model.solve_lp(c).x is None:
            return None, True
        res, cycles = model.solve_mip(c, deadline, cost - 0.5, exact=True,
                                      options=LEX_OPTIONS)
        if res.x is None or len(cycles) != 1:
            return None, res.status == 2
        return canonical(cycles[0]), True

    def question(rows, lb, ub, goods=(), screen=False) -> Callable[[], Task]:
        def put() -> Task:
            n0 = len(model.extra)
            keep = (dict(model.lb_fix), dict(model.ub_fix))
            for t in goods:
                model.no_good(t)
            for row, lo, hi in rows:
                model.add_row(row, lo, hi)
            model.lb_fix.update(lb)
            model.ub_fix.update(ub)
            try:
                return model.ask(pool, lambda: ask(screen))
            finally:
                del model.extra[n0:]
                model.lb_fix, model.ub_fix = keep
        return put

    def questions() -> list[tuple[str, int, Callable[[], Task]]]:
        """(kind, position, put) of every question from here on, in order."""
        qs = []
        if stage == "shorter" and len(best) > 2:
            qs.append(("shorter", 0, question([(length, -np.inf, len(best) - 1)], {}, {})))
        same_length = [(length, len(best), len(best))]
        if stage in ("shorter", "root") and best[0] > 0:  # a state below it on the circuit
            qs.append(("root", 0, question(same_length, {},
                                           {model.iz + q: 0.0 for q in range(best[0], k)})))
        r0 = best[0]
        fix = {model.iz + r0: 1.0}
        below = {model.iy + i: 0.0 for i in range(r0)}
        last = min(limit, len(best) - 1)
        for pos in range(1, last + 1):
            if pos > depth and any(j not in best[:pos] for j in range(r0 + 1, best[pos])):
                # one question per position: a circuit of cost C from best[pos - 1] to a
                # state below best[pos] (every arc to a state at or above it fixed to 0)
                prev = best[pos - 1]
                closed = {model.arc_index(prev, j): 0.0 for j in range(k)
                          if j != prev and (j >= best[pos] or j <= r0)}
                qs.append(("pos", pos, question(same_length, dict(fix), {**below, **closed},
                                                screen=True)))
            fix[model.arc_index(best[pos - 1], best[pos])] = 1.0
        if last < len(best) - 1:
            # the tie check: another circuit of cost C with these first states? If none,
            # best is the first in the canonical order; else probe PROBE_DEPTH further
            qs.append(("tie", last, question(same_length, fix, below, goods=(best, *seen),
                                             screen=True)))
        return qs

    try:
        with Pool() as pool:
            while True:
                if time.perf_counter() > deadline:
                    proven = False
                    break
                qs = questions()
                if stage == "pos" and qs and qs[0][0] == "tie":
                    model.progress(f"cost {cost:g}, the tie-break: the first {qs[0][1] + 1} "
                                   "states proven, any tie with them?")
                hit = first_decisive(pool, [q[2] for q in qs],
                                     lambda a: a[0] is not None or not a[1], model.answer)
                if hit is None:  # no to every one: best is first in the canonical order
                    break
                i, (x, ok) = hit
                if x is None:  # the time ran out (ok is False)
                    proven = False
                    break
                kind, pos, _ = qs[i]
                if kind == "tie":  # same length and first states
                    best, x = min(best, x), max(best, x)
                    seen.append(x)
                    depth, limit = pos, pos + PROBE_DEPTH
                else:  # the same first states before pos, a smaller one at pos: ask again
                    best = x
                    depth = pos - 1 if kind == "pos" else 0
                stage = kind if kind != "tie" else "pos"
        model.unique = proven
        model.probe_ties = [t for t in seen if t != best] if model.unique else []
    finally:
        del model.extra[base:]
        model.lb_fix, model.ub_fix = fixed
    return best, True, 0.0, "ok" if proven else "order_limit"  # the cost is proven
