"""Phase one of the MILP, narrowed by what the root LP proves: integral costs above
K = 16, non-integral ones (learned means) at K >= 48, and their tie search at any K.

Both narrowings are exact: they only leave out circuits that provably cannot reach
the best cost, and the bounds or rows they leave in the model hold for every circuit
of that cost, so phase two (the tie-break) keeps them.

* **Levels** (K >= LEVELS_MIN_K): the root LP (with the cuts separated so far) bounds
  every circuit's cost by B, and its reduced costs say by how much each arc would lower
  that bound: a circuit of cost >= L uses no arc whose reduced cost exceeds B - L (and
  every arc whose move to 0 would cost more than that). So for L = floor(B), floor(B) -
  1, ... the question "a circuit of cost >= L?" is one solve with those arcs fixed and a
  cutoff at L; the first level with an answer gives the optimum. At K = 64 the LP bound
  is within 0-2 of the optimum and 85-94 % of the arcs are fixed (random [-10, 10],
  translate+x, seeds 0-7, phase one 9.7/40/12/44/68/72/88/35 s -> 3.3/1.7/1.2/57/24/
  1.9/2.3/1.0 s): what was slow is finding the optimum, and the cutoff prunes as an
  incumbent at the optimum would. At K = 32 (bound 1.6-5 above, ~76 % fixed) it was
  slower than the Hamiltonian split (seeds 0-7 in all 62 s against 34 s). Left out:
  the level solves without HiGHS's search heuristics (RENS, RINS, feasibility jump; K =
  64 seeds 3/4/0/1: 69/56/15/14 s against 120/30/3.9/2.5 s with them), iterating the
  fixing (the LP bound does not move), and the LP of each free arc fixed to 1 (seed 3:
  175 more arcs fixed in 17.7 s, the level's solve no faster), and a cap row (cost <= L)
  on the last level, so that its first circuit ends the solve (seed 3, level 628 alone:
  103 s against 89 s). There, finding the circuit is the slow part, and the heuristic
  gets nowhere near it: 629/623/615/621 on seeds 0-3 (616 on seed 2 with 200 kicks per
  start), against optima of 634/636/634/628.
* **Hamiltonian split** (HAM_MIN_K <= K < LEVELS_MIN_K): when the root LP of the
  circuits that skip a state is clearly below that of the circuits through every state
  (random data: by 5-8 at K = 32), the best Hamiltonian circuit is solved first (every
  y_i = 1: root 0, no rooting freedom for the LP), and then the rest (sum y <= K - 1) is
  asked for a circuit at least as good, which the LP bound usually refutes at once. K =
  32 seeds 0-7, phase one 6.1/3.2/2.9/4.3/10.5/4.1/23.6/27.2 s -> 4.4/2.7/2.6/2.8/7.3/
  8.3/4.6/1.7 s. At K = 64 it was no better than levels alone, and with them slower
  (seeds 0-7: 8.6/4.9/1.2/43/24/18/4.6/0.8 s).

* **Two at once** (``host.gaits.parallel``, two workers): the levels two at a time, the
  lower one's question holding the upper one's (fewer arcs fixed), so whichever
  finds a circuit first has the optimum, and an empty lower level refutes the one
  above too; phase two then keeps the fixings of the cost found. K = 64 seed 3, phase
  one 93 -> 50-61 s (level 629's refutation, 23-29 s, beside level 627's circuit, 21 s;
  level 628 alone took 67-70 s), in all 155 -> 111-133 s (make bench: 108.9 s against
  217.6 s with one worker, in the same run). Left out: the third level below the LP
  bound asked before the second (levels 0, 1, 3, 2, ...: the deeper question holds the
  one it skips): K = 64 seeds 0-7 phase one 62.4 s in all against 68.5 s (seed 3 37.8
  -> 24.4 s, seed 4 18.9 -> 26.1 s), the whole solves 161 s against 152 s; K = 32 seeds
  0-7 71 s against 82 s; one run each, within the noise. Between those bounds, the
  Hamiltonian split and the levels race (``_race``): per seed either may be far
  faster (K = 32 seeds 0-7, one worker each, CPU s: split 12.2/3.4/6.5/5.3/31.9/10.8/
  8.8/10.0, levels 25.9/4.8/3.3/1.7/51.3/9.1/10.7/14.8; the race 13.5/3.7/3.1/2.1/29.6/
  7.6/11.7/10.6, 81.8 s in all against 88.9 s for the split alone; make bench, seeds
  0-3: 12.1/4.3/3.1/1.8 s against 11.8/4.6/5.9/4.9 s with one worker).
* **Non-integral costs** (learned rewards are means, real numbers; one phase, no unit
  grid): the levels are L = B - unit·g for g in REAL_GAPS, unit a fifth of the median
  |arc value|, each solve the best circuit of cost >= L (cutoff L), from K = 48; and the
  tie search after the optimum C (another circuit of cost >= C - 1e-6·|C|, a no-good on
  C's) is one such level at any K, with the arcs fixed that it cannot use. What was slow
  there was the tie search: a dense cost row and nothing fixed. M-limb generator
  (``host.synthetic.limb_rewards``), translate+x, before -> after: K = 32 seeds 0/1
  8.1/6.1 -> 1.8/2.6 s, K = 64 seeds 0/1 40.7/58.9 -> 11.4/14.9 s; uniform reals in
  [-10, 10], K = 32 seeds 0/1 5.4/86 -> 1.4/57 s. The phase-one levels paid at K = 64
  (seeds 0-3 in all 36.0 s against 47.1 s with a plain phase one) but not at K = 32
  (uniform reals seeds 0-7: 175 s against 172 s; M-limb seeds 0-3: 9.8 s against 8.4 s).
* **--top N**: the next best costs at most the last one found, so its levels start there
  (non-integral: gaps NEXT_GAPS, finer, since the runners-up are close). M-limb K = 64
  seed 0, --top 5: 98 -> 58 s (levels from the LP bound each time, then from the last
  found with REAL_GAPS: 72 s).

A time limit: the narrowed solves stop at 80 % of it (at most 2 s early); when they have
no circuit by then (K = 64 seed 3: refuting the second level takes 15-25 s), the
heuristic's circuit (``host.gaits.heuristic``), checked against every row of the model,
is the unproven answer, with its gap to the level still open. When they have an
unproven circuit by then, the heuristic's replaces it if it costs more (K = 32 seed 4 at
--time-limit 2: 284 -> 296, the optimum); the plain solve's bound is then HiGHS's.

Measured on the shared 2-core machine; HiGHS's branch and bound is chaotic at these K, so
single seeds move 2-5x with small changes, and the sums are what decided.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from host.gaits.heuristic import best_circuit
from host.gaits.parallel import Pool, Task

if TYPE_CHECKING:
    from host.gaits.model import CycleModel

HAM_MIN_K = 17  # above the lexicographic solve's range (LEX_MAX_K = 16)
LEVELS_MIN_K = 48
MAX_LEVELS = 8  # below floor(B) - MAX_LEVELS + 1 the plain solve takes over
# non-integral costs: the levels' gaps below the LP bound B, in units of a fifth of the
# median |arc value| (random [-10, 10]: about 1, as the integral levels' step)
REAL_GAPS = (1, 2, 3, 4, 6, 8, 12, 16)
NEXT_GAPS = (0.25, 0.5, 1, 2, 3, 4, 8, 16)  # below the last of --top N found
REAL_LEVELS = True  # off: non-integral costs are solved plain (the bench's comparison)
HAM_MARGIN = 1.0  # the split only when the other circuits' LP bound is this far below
RACE = True  # with two workers, the split and the levels side by side (off: the split)
# of a time limit, the share (at most RESERVE_S) kept for a heuristic circuit in case the
# narrowed solves find none in time (a level's proof can take longer than the limit, and
# an unproven answer with its gap beats no answer)
RESERVE_SHARE, RESERVE_S = 0.2, 2.0
HEURISTIC_MIN_S = 0.1  # the least time the heuristic gets, even past the time limit
FLOOR_MARGIN = 1e-4  # floor_solve's cutoff below its floor, relative to max(1, |floor|)


def root_duals(model: CycleModel, c: np.ndarray,
               row: tuple[np.ndarray, float, float] | None = None
               ) -> tuple[float, np.ndarray, np.ndarray] | None:
    """The LP bound B of the model (maximisation), the LP solution, and per column the
    reduced cost of moving it off the bound it sits at (>= 0): any solution x has value
    <= B - sum_j r_j |x_j - bound_j|. None when the LP is infeasible or fails."""
    con, b = model.constraints(), model.bounds()
    A, lo, hi = sp.csr_matrix(con.A), np.asarray(con.lb), np.asarray(con.ub)
    if row is not None:
        A = sp.vstack([A, sp.csr_matrix(row[0])], format="csr")
        lo, hi = np.append(lo, row[1]), np.append(hi, row[2])
    eq = lo == hi
    up, down = ~eq & np.isfinite(hi), ~eq & np.isfinite(lo)
    model.lp_solves += 1
    res = linprog(c, A_ub=sp.vstack([A[up], -A[down]], format="csr"),
                  b_ub=np.concatenate([hi[up], -lo[down]]), A_eq=A[eq], b_eq=lo[eq],
                  bounds=np.column_stack([b.lb, b.ub]), method="highs")
    if res.status != 0 or res.x is None:
        return None
    # HiGHS's marginals: d(objective)/d(bound), >= 0 at a lower bound, <= 0 at an upper
    red = np.maximum(res.lower.marginals, 0.0) + np.maximum(-res.upper.marginals, 0.0)
    return -float(res.fun), res.x, red


def narrowed_solve(model: CycleModel, c: np.ndarray, deadline: float,
                   cost_of: Callable[[tuple[int, ...]], float], integral: bool = True):
    """Phase one: (res, cycles, restore) like ``CycleModel.solve_mip``'s (res, cycles),
    and a function that removes the bounds and rows the narrowing left for phase two.
    ``integral``: the costs are integers (levels a unit apart); non-integral costs are
    narrowed by levels from LEVELS_MIN_K up (their tie search: ``floor_solve``)."""
    saved = (dict(model.lb_fix), dict(model.ub_fix), len(model.extra))

    def restore() -> None:
        model.lb_fix, model.ub_fix = dict(saved[0]), dict(saved[1])
        del model.extra[saved[2]:]

    left = max(deadline - time.perf_counter(), 0.0)
    inner = deadline - min(RESERVE_S, RESERVE_SHARE * left)
    model.upper = None
    out = None
    if not integral:
        if REAL_LEVELS and model.k >= LEVELS_MIN_K:
            out = _levels(model, c, inner, restore, integral=False)
    elif model.k >= LEVELS_MIN_K:
        out = _levels(model, c, inner, restore)
    elif model.k >= HAM_MIN_K:
        out = _race(model, c, inner, restore, cost_of)
    if out is None:
        restore()
        model.narrowing = "none"
        out = model.solve_mip(c, deadline)
    if out[0].x is None and out[0].status != 2:  # the time ran out before any circuit
        restore()
        out = _heuristic_incumbent(model, out[0], deadline, cost_of) or out
    elif out[0].x is not None and out[0].status != 0:  # the time ran out: unproven
        restore()  # (no phase two follows) a heuristic circuit may be better
        if model.upper is None:  # the plain solve: HiGHS's bound holds for every circuit
            bound = getattr(out[0], "mip_dual_bound", None)
            model.upper = -bound if bound is not None and math.isfinite(bound) else None
        mine = max((cost_of(cy) for cy in out[1]), default=-math.inf)
        out = _heuristic_incumbent(model, out[0], deadline, cost_of, above=mine) or out
    return out[0], out[1], restore


def floor_solve(model: CycleModel, c: np.ndarray, deadline: float, floor: float):
    """The best circuit of objective value >= ``floor`` (``CycleModel.solve_mip``'s (res,
    cycles); none: res.x is None, status 2 when proven): one level, the arcs fixed that
    such a circuit cannot use by the root LP's reduced costs, then restored."""
    saved = (dict(model.lb_fix), dict(model.ub_fix))
    try:
        duals = root_duals(model, c)
        if duals is not None:
            bound, x, red = duals
            fix_arcs(model, x, red[: model.na] > bound - floor + 1e-6 * max(1.0, abs(bound)))
            model.levels += 1
        # HiGHS prunes a node whose bound is within its tolerance (1e-6) of the cutoff:
        # a circuit at the floor itself (an exact tie, the floor 1e-6 below its cost)
        # was lost. The cutoff goes FLOOR_MARGIN further down, and a circuit HiGHS
        # returns below the floor (then its optimum) means that none reaches the floor
        res, cycles = model.solve_mip(c, deadline, floor - FLOOR_MARGIN * max(1.0, abs(floor)),
                                      exact=True)
        if res.x is not None and model.exact_objective(c, res.x) < floor:
            res.x, cycles = None, []
            res.status = 2 if res.status == 0 else 1
        return res, cycles
    finally:
        model.lb_fix, model.ub_fix = saved


def fix_arcs(model: CycleModel, x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Fix the arcs in ``mask`` where the LP has them (at 0: out of every circuit the
    level wants; at 1: in every one); returns their indices."""
    out = np.flatnonzero(mask)
    for a in out:
        if x[a] > 0.5:
            model.lb_fix[int(a)] = 1.0
        else:
            model.ub_fix[int(a)] = 0.0
    return out


def _heuristic_incumbent(model: CycleModel, res, deadline: float,
                         cost_of: Callable[[tuple[int, ...]], float],
                         above: float = -math.inf):
    """A heuristic circuit that satisfies the model (no-goods and rows included) and
    costs more than ``above`` (the solver's unproven circuit, if any) as the answer in
    ``res``, or None: unproven (status 1, the gap to ``model.upper``) unless it reaches
    ``model.upper``, the narrowing's bound on every circuit, which proves it (status 0;
    K = 64 with x = 1 on every arc: HiGHS found no circuit of the LP bound's cost 64 in
    120 s, the heuristic one at once). K = 32 seed 4 at --time-limit 2: HiGHS's circuit
    of cost 284, the heuristic's 296 (the optimum is 296). The search gets at least
    HEURISTIC_MIN_S, past the deadline if need be: with none left (a loaded machine, K =
    64 seed 3 at --time-limit 1) its unsearched start cost -457, after 0.01 s 65, after
    0.05 s 621, as much as it finds with no limit."""
    p = model.p
    deadline = max(deadline, time.perf_counter() + HEURISTIC_MIN_S)
    hc, _, pool = best_circuit(p.T, p.task.a, p.task.b, deadline=deadline)
    for cyc in [hc, *pool]:
        v = solution_of(model, cyc)
        if allows(model, v):
            cost = cost_of(cyc)
            if cost <= above + 1e-9 * max(1.0, abs(above)):
                return None
            up = model.upper
            proven = up is not None and cost >= up - 1e-9 * max(1.0, abs(up))
            res.x, res.status, res.fun = v, 0 if proven else 1, -cost
            res.mip_gap = 0.0 if proven else \
                None if up is None else abs(up - cost) / max(abs(up), 1e-9)
            return res, [cyc]
    return None


def allows(model: CycleModel, v: np.ndarray) -> bool:
    """The model's rows and bounds (no-goods, caps and fixings included) hold for v."""
    con, b = model.constraints(), model.bounds()
    Av = con.A @ v
    return bool(np.all(Av >= con.lb - 1e-6) and np.all(Av <= con.ub + 1e-6)
                and np.all(v >= b.lb - 1e-9) and np.all(v <= b.ub + 1e-9))


def solution_of(model: CycleModel, cyc: tuple[int, ...]) -> np.ndarray:
    """The model's variables for one circuit (canonical, its root first): arcs, degrees,
    root, |J| per penalised axis and the MTZ order."""
    v = np.zeros(model.nv)
    for n, i in enumerate(cyc):
        j = cyc[(n + 1) % len(cyc)]
        v[model.arc_index(i, j)] = 1.0
        v[model.iy + i] = 1.0
        if model.mtz:
            v[model.iu + i] = n
    v[model.iz + cyc[0]] = 1.0
    J = model.p.T[:, model.ai, model.aj] @ v[: model.na]
    for n, L in enumerate(model.pen[: model.nt]):
        v[model.it + n] = abs(J[L])
    return v


def level_plan(bound: float, integral: bool, unit: float = 1.0,
               gaps: tuple[float, ...] = REAL_GAPS) -> list[tuple[float, float, float]]:
    """The levels below the LP bound, as (cutoff, least cost wanted, bound on the optimum
    once the levels before were refuted). Integral costs: L = floor(B), floor(B) - 1, ...
    with the cutoff L - 0.5. Otherwise L = B - unit·g for g in ``gaps`` (cutoff L)."""
    if integral:
        top = math.floor(bound + 1e-6 * max(1.0, abs(bound)))
        return [(L - 0.5, L, L) for L in range(top, top - MAX_LEVELS, -1)]
    levels = [bound - unit * g for g in gaps]
    return [(L, L, bound if n == 0 else levels[n - 1]) for n, L in enumerate(levels)]


def level_unit(model: CycleModel, c: np.ndarray) -> float:
    """The step of non-integral levels: a fifth of the median nonzero |arc value|."""
    v = np.abs(c[: model.na])
    v = v[v > 1e-12]
    return float(np.median(v)) / 5.0 if len(v) else 1.0


def _levels(model: CycleModel, c: np.ndarray, deadline: float,
            restore: Callable[[], None], integral: bool = True):
    """Level by level from the LP bound down, two levels at a time on two cores
    (``host.gaits.parallel``): level L's question holds level L - 1's, since its arcs
    fixed are fewer, so the lower one's circuit is the optimum whichever finishes first,
    and an empty lower level refutes the one above it too."""
    duals = root_duals(model, c)
    if duals is None:
        return None  # the plain solve says why (infeasible, or the LP failed)
    bound, x, red = duals
    red = red[: model.na]
    tol = 1e-6 * max(1.0, abs(bound))
    unit = 1.0 if integral else level_unit(model, c)
    model.narrowing = "levels"
    # the next of --top N costs at most the last one found: the levels start there
    top = bound if model.ceiling is None else min(bound, model.ceiling + tol)
    gaps = REAL_GAPS if model.ceiling is None else NEXT_GAPS
    plan = level_plan(top, integral, unit, gaps)

    def narrow(least: float) -> np.ndarray:
        restore()
        return fix_arcs(model, x, red > bound - least + tol)

    def launch(n: int) -> Task:
        out = narrow(plan[n][1])
        model.levels += 1
        model.progress(f"is there a circuit of cost >= {plan[n][1]:.6g}? (LP bound "
                       f"{bound:.2f}, {len(out)} of {model.na} arcs fixed)")
        try:
            return model.ask(pool, lambda: model.solve_mip(c, deadline, plan[n][0],
                                                           exact=True))
        finally:
            restore()

    running: dict[int, Task] = {}
    refuted = -1  # every level up to this one has no circuit
    nxt = 0
    with Pool() as pool:
        while True:
            while nxt < len(plan) and len(running) < pool.workers:
                running[nxt] = launch(nxt)
                nxt += 1
            if not running:
                restore()
                return None  # every level refuted: the plain solve below them
            t = pool.wait(running.values())
            n = next(i for i, task in running.items() if task is t)
            del running[n]
            res, cycles = model.answer(t)
            if res.x is not None or res.status != 2:
                # the optimum (proven when status 0), or the time ran out: the levels
                # above it that are still open bound it
                for task in running.values():
                    task.kill()
                # phase two keeps the fixings of the cost found (a level above the one
                # asked when that level's question finished first: fewer arcs free)
                least = plan[n][1]
                if res.x is not None and res.status == 0 and integral:
                    least = max(least, round(model.exact_objective(c, res.x)))
                narrow(least)
                model.upper = plan[refuted + 1][2]
                return res, cycles
            refuted = max(refuted, n)
            for i in [i for i in running if i < n]:  # refuted with it
                running.pop(i).kill()


def _race(model: CycleModel, c: np.ndarray, deadline: float,
          restore: Callable[[], None], cost_of: Callable[[tuple[int, ...]], float]):
    """With two workers, the Hamiltonian split and the levels side by side, each in a
    child on its own copy of the model: the first proven answer wins, and the model
    takes over the narrowing that gave it (its bounds and rows, for phase two). One
    worker: the Hamiltonian split alone."""
    with Pool() as pool:
        if not pool.parallel or not RACE:
            return _hamiltonian_split(model, c, deadline, restore, cost_of)
        model.progress(f"the best circuit through all {model.k} states, and levels from "
                       "the LP bound, side by side")

        def way(narrowing: Callable[[], tuple | None]) -> Callable[[], tuple]:
            def run() -> tuple:
                model.progress = quiet  # the parent's status line is not the child's
                out = narrowing()
                return (None if out is None else out[:2]), model.narrowed_state()
            return run

        tasks = [model.ask(pool, way(lambda: _hamiltonian_split(model, c, deadline, restore,
                                                                  cost_of))),
                 model.ask(pool, way(lambda: _levels(model, c, deadline, restore)))]
        unproven = None
        while tasks:
            t = pool.wait(tasks)
            tasks.remove(t)
            out, state = model.answer(t)
            if out is None:
                continue  # that narrowing did not apply (or refuted all its levels)
            if out[0].x is not None and out[0].status == 0:
                model.adopt(state)
                return out  # the other is killed as the pool closes
            unproven = unproven or (out, state)  # the time ran out
        if unproven is None:
            return None
        model.adopt(unproven[1])
        return unproven[0]


def quiet(_: str) -> None:
    """A progress callback that shows nothing."""


def _hamiltonian_split(model: CycleModel, c: np.ndarray, deadline: float,
                       restore: Callable[[], None],
                       cost_of: Callable[[tuple[int, ...]], float]):
    k = model.k
    every = {model.iy + i: 1.0 for i in range(k)}
    count = np.zeros(model.nv)
    count[model.iy: model.iy + k] = 1.0
    model.lb_fix.update(every)
    ham = root_duals(model, c)
    restore()
    rest = root_duals(model, c, (count, -np.inf, k - 1.0))
    if ham is None or rest is None or rest[0] > ham[0] - HAM_MARGIN:
        return None
    model.narrowing = "hamiltonian"
    model.upper = math.floor(ham[0] + 1e-6 * max(1.0, abs(ham[0])))  # ham[0] > rest[0]
    model.progress(f"the best circuit through all {k} states")
    model.lb_fix.update(every)
    res, cycles = model.solve_mip(c, deadline)
    if res.x is None and res.status == 2:
        restore()
        return None  # no Hamiltonian circuit (a --max-std row, no-goods): the plain solve
    if res.x is None or res.status != 0 or len(cycles) != 1:
        return res, cycles  # the time ran out
    cost = cost_of(cycles[0])
    restore()
    model.add_row(count, -np.inf, k - 1.0)
    model.progress(f"cost {cost:g} through all states: a shorter circuit as good?")
    res2, cycles2 = model.solve_mip(c, deadline, cost - 0.5, exact=True)
    if res2.x is None and res2.status == 2:
        restore()  # none: every optimal circuit goes through all states
        model.lb_fix.update(every)
        return res, cycles
    if res2.x is None:  # the time ran out: the Hamiltonian circuit, unproven
        restore()
        res.status, res.mip_gap = 1, None
        return res, cycles
    model.narrowing = "hamiltonian, shorter"
    return res2, cycles2  # at least as good and shorter: the optimum (the row stays)
