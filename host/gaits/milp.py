"""Exact gait optimisation at any K: a MILP over the arcs, solved with HiGHS
(``scipy.optimize.milp``), single cycle by lazy connectivity cuts.

It solves ``--method milp``. ``auto`` runs the branch and bound of ``host.gaits.bnb``
instead (every objective, K <= 128): on the bench's instances it is faster at every K
(make bench prints both, on the same instances, and checks that they return the same
gait).

This module puts the solves together (``solve_top``: --top N, the lexicographic solve,
the two phases, the tie search) and keeps what was measured. The parts: the model and
its cuts in ``host.gaits.model``, phase one's narrowing in ``host.gaits.narrowing``,
phase two's probes in ``host.gaits.probing``, --per-second in ``host.gaits.ratio``,
--risk in ``host.gaits.risk``, the second core in ``host.gaits.parallel``.

Model (maximise; self-loops are standing still and are left out):

* x_ij in {0, 1} for each transition i -> j (i != j), y_i = out-degree = in-degree of i
  (flow conservation, so the chosen arcs are disjoint cycles);
* the cycle's root is its smallest state: z_r, sum z = 1, z_r <= y_r and
  y_i <= sum_{r <= i} z_r (symmetry breaking: every cycle has one representation);
* J_L = sum T_L,ij x_ij; the paper's cost a·J - b·|J| is exact with t_L >= J_L,
  t_L >= -J_L and -b·t in the objective (b >= 0, so t_L = |J_L| at the optimum);
* connectivity: for a set S of states and k in S, a cycle through k whose root
  is not in S must enter S:  x(arcs into S) + z(S) >= y_k.  These cuts are
  separated from the LP relaxation (support components and max-flow min-cuts)
  before branching, and from integer solutions (their extra cycles) after it,
  until the solution is one circuit; the cuts found are kept for later solves
  (--top N no-good cuts, phase two, the tie search, Dinkelbach iterations);
* rooted MTZ order rows as well (u_j >= u_i + 1 - K(1 - x_ij) - K z_j), so that HiGHS's
  integer solutions are single circuits and no solve has to be repeated;
* with integral costs, two phases: the best cost C (t integral too, so HiGHS prunes by
  whole units; above K = 16 narrowed by the root LP, ``host.gaits.narrowing``: the
  Hamiltonian circuits first, or at K >= 48 levels L = floor(LP bound), ... each one
  solve with the arcs fixed that no circuit of cost >= L can use), then phase two by
  probing (``host.gaits.probing``; non-integral costs get such levels at K >= 48 and
  one level for their tie search, there ``another circuit of cost >= C?``): yes/no questions
  about circuits of cost C, each a solve of the cost under a cutoff at C with a few
  bounds fixed - a shorter one? a smaller root? then, position by position up to
  PROBE_DEPTH + 1, the states before it fixed, a smaller state there (the arcs to the
  others fixed to 0)? - so the canonical order's first states are proven; then a tie
  check (another circuit of cost C with those first states?) ends it, or, when it finds
  one, the probes go PROBE_DEPTH positions further (K = 64 seed 3: the tie search,
  which collected the ties one by one with no-goods at 20-70 s each, had not finished
  in 240 s; the deeper probes prove the order in 151 s; K = 32 seeds 0-7 after phase
  one 39.0 -> 31.8 s, the check without the tie search's LP rounds). Fixed bounds
  cut the tree down far more than one search for the least key under a cost row
  (K = 64 seed 0: 16.9 s for that search, 4.5 s for the four probes it took;
  K = 32 seed 0: the tie check 7.4 s before, 4.0 s with the second state fixed). One
  question per position rather than one per smaller state j (the arc to j fixed to 1,
  an LP screen first): K = 32 seeds 0-7 after phase one 50.1 -> 39.0 s, K = 64 seed 0
  26.5 -> 20.5 s (the screens' LPs were 5 s of it);
* for K <= 16 with integral costs the first circuit comes instead from one
  lexicographic solve, W·cost - tie key with W > every key difference, cut off at a
  heuristic circuit (``host.gaits.heuristic``: cycle covers of linearised costs, then
  iterated local search), the other circuits of that cost it came across as no-goods:
  it proves the incumbent (cost, key and canonical order) or returns the better
  circuit, and is repeated (length, root and second state then fixed) only while
  ties turn up. The better the incumbent, the fewer repeats: with the search in C
  (``host.gaits.native``, 4 x 1000 kicks in 0.11 s) K = 16 seeds 0-7 took 0.45-0.84 s
  in all (min of 3), against 0.63-1.37 s with the numpy search (2 x 40 kicks, 0.2 s,
  the optimum on 4 of 8); with the optimum handed over at no cost, 0.33-0.73 s.

Measured and left out (random [-10, 10], translate+x): the four sign patterns of
|J_y|, |J_θ| as separate models (each pattern's LP bound equals the single model's, so
none is skipped; K = 16 seeds 0-3: the four proofs took 1.6-2.8 s, one model 0.3-0.7 s);
at K = 32 (seeds 0-7, the flow here took 4.9/2.5/3.3/3.7/8.5/3.9/24/21 s): phase
one without MTZ rows (lazy cuts, subtours joined into incumbents, MTZ back after two
solves) 10.1/1.3/1.7/1.2/11.6/7.6/6.2/4.0 s, since seed 0 has many subtour solutions
at the optimum; the heuristic's circuit as a phase-one cutoff (seeds 0-3
9.6/1.2/2.4/1.6 s); the lexicographic solve (its band (C, C+1) is not pruned:
21/2.7/16/5.0 s). HiGHS's branch and bound at K = 32 is chaotic: small changes move
single seeds by 2-5x either way.

Also measured and left out at K = 32 (seeds 0-7, CPU s on a loaded machine; the flow
without the tie search above K = 16 took 7.0/3.6/4.2/5.4/12.1/4.9/31.8/30.3):
reduced-cost fixing from the separated root LP (x_a = 0 when LP bound - reduced cost
< level - 0.5; what pays at K = 64 is levels from the LP bound down, in
``host.gaits.narrowing``). At the heuristic's cost as level
(40-635 of 992 arcs fixed) phase one got slower (seed 0 6.5 -> 12.5, seed 3 4.6 -> 7.5,
seed 4 12.8 -> 62): HiGHS already fixes by reduced cost at its restarts once it has an
incumbent. Even at the optimum as level (632-827 arcs) the bare phase one took
4.1/2.5/0.5/1.5/29/1.6/17/19 against 5.6/3.2/3.1/4.7/12.8/4.1/24/27 without. In phase
two, where the cost is proven and the fixing exact: 0.5/0.07/1.0/0.45/0.8/1.2/8.8 against
0.3/0.1/1.4/0.3/1.2/0.65/7.9 without (seeds 0-6), no gain; phase two as cost searches
under a key row, stopped at the first circuit of cost C: slower. What is slow is finding
the optimum, not proving it: with it as cutoff (nothing above it) phase one proves it in
7.9/2.9/0.4/0.5/8.3/3.1/3.4/3.3, and HiGHS's own search finds seed 7's optimum at 28.3 s
of 28.7. Incumbents tried, all too weak (1-15 below the optimum): the heuristic with more
effort (300 kicks x 6 starts, 4 s) or Or-opt of any run length; a MIP on the ~110 arcs of
reduced cost <= 1 (0.6-4.8 s to solve, optimum on 6 of 8; 300 nodes of it and then a
cutoff solve: 7.4/4.2/2.5/1.4/26/11/25/16); HiGHS random-seed runs of 2 s or 200 nodes.
A cutoff only when the heuristic is within 1 of the LP bound never applies (5.8-18.8).
Descending levels (is there a circuit of cost >= L, L = floor(LP bound), L - 1, ...; the
first one found is optimal): the proofs far above the optimum are cheap (0.1-1.7 s), but
phase one went 7.0/3.3/2.6/5.4/10.6/3.7/25/30 -> -/-/1.7/1.3/20/7.9/7.4/6.9 stopping at
the last level's first circuit (mip_max_improving_sols = 1, which on seeds 0-1 stops at a
circuit below the cutoff: no answer), seed 0 16 solving the last level in full (it proves
the optimum again); a large mip_abs_gap instead prunes the optimum (wrong answers).

Measured and left out in phase two (K = 32 seed 0, K = 64 seed 0, after phase one):
probes under a cost cap row (cost <= C + 0.5, so the first circuit found ends a solve):
K = 32 seeds 2-3 5.7/5.5 -> 10.3/11.8 s, and the cap in the tie search 4.0 -> 20.5 s
(a flat objective, no reduced-cost fixing); Lawler's partition of the circuits other
than the optimum (fix its first q arcs, exclude the next) as the tie check: K = 32 7.4 ->
6.7 s, K = 64 phase two and tie search 23.6 -> 44.7 s (128 solves of 0.3-8 s); one
search for any cost-C circuit with a smaller key (cost objective, key row): K = 64
97 s; HiGHS 1.16 (highspy) instead of scipy's 1.12: K = 32 seeds 0-3 phase one
4.4/4.6/1.6/1.6 s, tie check 8.6/3.7/0.7/1.0 s, no clear gain; options
(mip_detect_symmetry off, mip_heuristic_effort 0.15, mip_lp_age_limit 30,
mip_pool_soft_limit 2000, mip_pscost_minreliable 4; K = 32 seeds 0-3 31.6-38.6 s
against 33.4 s), all within the noise or worse.

Where K = 16's time goes, and what does not shorten it (random [-10, 10], translate+x,
seeds 0-7): the root LP with the cuts is 134.0-138.5 against optima of 126-133, with
|J_y| = |J_theta| = 0 in the LP; J_x alone reaches 136-139. So the work is to prove
that no circuit whose J_x is within a few units of its maximum has |J_y| + |J_theta|
that small. With the optimum known (a no-good on it, cutoff C - 0.5) that proof alone
takes HiGHS 0.3-1.2 s, mostly at the root (seed 4: two restarts, about 1,900 cuts, 48
nodes). Each of these, tried against it, stayed within the noise of single runs: HiGHS
options (heuristic effort 0; no root reduced-cost, shifting or ZI heuristics;
pscost_minreliable 1 or 2; lp_age_limit 5; pool_soft_limit 100: 5.5-6.8 s in all,
against 6.5 s with the defaults); the heuristic with no kicks, 10 kicks, or a 3-point
multiplier grid (two repeats: 30.6, 32.3 and 31.2 s in all, against 28.4 s for the
default); the two-phase path or the Hamiltonian split instead of the lexicographic
solve (17.7 and 14.6 s, against 12.4 s). scipy's HiGHS releases the GIL, so two solves
can run at once on two cores, and two ways of using that were measured. Splitting the
space on the root's successor and solving both halves in parallel took 6.1 s in all,
against 5.6 s for the whole. The halves alone took 9.2 s: the half that holds the LP
optimum is as hard as the whole. Racing HiGHS random seeds (K = 32 seeds 0-3, the whole
solve, seeds 0-3 of HiGHS: 16.0-24.1, 2.4-5.2, 4.8-16.0 and 2.3-6.8 s) gains little
from the best of two (15.98/4.86/8.28/6.69 s, against 15.98/5.15/8.28/6.82 s), and at
K = 16 the spread across seeds is about 20 %. A cap J_x <= max J_x (one solve of
0.03-0.3 s) changed the proof from 6.9 to 6.5 s in all. HiGHS without restarts
(mip_allow_restart off) is reachable only through scipy's private ``_Highs``, not through
milp's options. It cut the proof from 14.5 to 10.8 s in all (two repeats) and the whole
solve from 28.5 to 24.0 s, but seeds 1 and 6 got slower (2.0 -> 2.7 s), and at K = 32
(seeds 0-3) it went from 31.5 to 70.9 s. Left out. At K = 32, better incumbents were tried
again (seeds 0-7, optima 300/300/299/293/300/303/296/296; the heuristic 285/290/295/
278/296/290/290/287). LP-guided rounding (assignments on the separated LP's x plus noise,
then the local search, 0.3-0.5 s) gave 295/293/290/287/292/299/287/280. Local branching
(at most 8 of the incumbent's arcs dropped, cutoff above it) needed about 5 s per
neighbourhood and got to 292/296/-/282/-/-/292/- in 6 s. Neither reaches the optimum
that would make phase one fast.
Reduced-cost fixing from the separated root LP before the K = 16 proof (106-152 of
240 arcs fixed) took 13.4 s in all against 14.1 s (two repeats): within the noise.
Presolve off took 17.8 s against 10.0 s.
K = 16 once more (seeds 0-7, the whole solve, the best of two runs per seed, summed; the
default took 10.5 and 11.3 s in the same session): lazy cuts without the MTZ rows
17.1 s; HiGHS's feasibility jump on in the lexicographic solve 14.4 s; no LP
separation before it 11.3 s; the heuristic without kicks 11.7 and 12.7 s (seeds 0-11:
the optimum on 6 of 12 in 0.1 s without kicks, on 8 of 12 in 0.25-0.31 s with them).
At K = 32 seed 0 phase two is one probe: with 0 -> 11 fixed, is there a circuit of cost
300 whose third state is below 23? Refuting that took 5.4 s of its 6.1 s. With two
workers the probes go two at a time (each assumes no to those before it): K = 32 seeds
2-3 phase two 2.9/1.5 -> 1.7/0.9 s, seed 0 unchanged, since its one long probe is the
whole of it. Splitting a position's smaller states into two probes, side by side, left
it as long (seeds 0/2/3 phase two 5.3/1.7/0.9 -> 6.2/2.4/1.1 s): the half that holds the
hard part is as hard as the whole. Nor did an idle second worker asking the open probe
again with another HiGHS seed, whichever answered first (seeds 0/1/2/4/6, phase two in
two runs each: 5.2,4.7/0.2,0.3/1.1,1.1/24.3,22.6/5.1,4.6 s with one copy, 4.9,5.4/0.3,0.3/
1.4,1.2/26.8,20.5/5.0,3.9 s with two): these refutations vary little with the seed.
Nor did separating connectivity cuts from each probe's own LP (its fixings move the LP
optimum onto subtours the root's cuts miss; up to 1 s of rounds, a probe refuted when
the bound falls below C): 5-62 cuts per probe, but K = 32 seeds 0-7 phase two 39.3 ->
44.1 s in all (seed 0 5.4 -> 5.2 s).

--top N above K = 16 (random [-10, 10], translate+x, K = 32 seeds 0-3, --top 5: 118/48/
96/60 s in all, the first gait 11.5/4.4/3.4/4.1 s): each runner-up is a new solve with
no-goods on the gaits before it, and each proves again that no other circuit costs more
than the last one found, so the solves grow (seed 2, phase one 1.8/2.8/7.0/12.5/25 s and
phase two 2.0/2.2/5.8/9.6/38 s for places 1-5). Measured and left out there: a cost cap
row (cost <= the last found + 0.5, so that a circuit at the cap ends a solve): 301 s, the
dense row slows every LP; collecting every circuit of cost >= L, level by level, and
sorting them (no probes): 229-242 s, the last level's six circuits at 20-53 s each.
Stopping a solve at its first circuit of cost >= L (mip_max_improving_sols = 1, or
mip_abs_gap = B - L + 0.5) fails: HiGHS's first solutions often cost less than the
cutoff, even with its heuristics off, and then the solve has to be repeated in full;
with mip_abs_gap such a solution also made HiGHS prune circuits of cost L (a wrong "no").
What a time limit leaves is reported per place (``proven_places``).

``solve_top`` returns the best N distinct circuits with the same tie-break as the
enumeration, and whether each solve was proven optimal (or the gap at the limit).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from host.gaits import narrowing, probing, ratio
from host.gaits.circuits import canonical
from host.gaits.model import (
    LEX_OPTIONS,
    CycleModel,
    Progress,
    exact_value,
    rel_gap,
    tie_key,
    true_value,
)
from host.gaits.narrowing import floor_solve, narrowed_solve
from host.gaits.narrowing import quiet as _quiet
from host.gaits.objective import Problem
from host.gaits.ratio import TIE_SLACK
from host.gaits.result import TIE_TOL, ties

MAX_TIES = 32
LEX_MAX_K = 16  # the lexicographic first solve up to this K (measured slower at K = 32)
LEX_MAX_OBJECTIVE = 1e7  # largest |W·cost| for the lexicographic solve


@dataclass
class MilpOutcome:
    cycles: list[tuple[int, ...]]
    optimal: bool
    gap: float | None
    infeasible: bool = False
    stats: dict = field(default_factory=dict)


def solve_top(problem: Problem, n: int, time_limit: float | None,
              progress: Progress | None = None) -> MilpOutcome:
    """The n best distinct circuits (plus ties with the n-th), best first. ``progress``
    gets a line on what the solve is doing each time that changes."""
    progress = progress or _quiet
    if problem.objective.risk:
        from host.gaits.risk import solve_top_risk

        return solve_top_risk(problem, n, time_limit, progress)
    t0 = time.perf_counter()
    deadline = t0 + (time_limit if time_limit is not None else 1e9)
    model = CycleModel(problem, mtz=True)
    model.progress = progress
    progress(f"K = {problem.k}: the best cost")
    if problem.objective.max_std is not None:
        model.add_extra(problem.var[model.ai, model.aj], -np.inf, problem.var_cap)
    found: list[tuple[tuple[int, ...], float]] = []
    proven: list[tuple[int, ...]] = []  # those whose cost is proven the best left
    optimal, gap, infeasible = True, 0.0, False
    first_s = None
    tie_capped = False  # MAX_TIES ties found: the order among more is not proven
    order_limit = False  # the time ran out after the n-th cost was proven (its order not)
    first = first_lexicographic(model, deadline) if lexicographic_ok(model) else None
    while True:
        if first is not None:  # no circuit ties with it in cost and key (when proven)
            (cyc, ok, g, status), first = first, None
            model.unique = ok
            model.probe_ties = []
        else:
            cyc, ok, g, status = best_cycle(model, deadline)
        if cyc is None:
            infeasible = status == "infeasible" and not found
            if status == "limit" and len(found) >= n:
                order_limit = True  # in the tie search: the n costs are proven
            elif status == "limit":
                optimal = False
                gap = None if gap is None else max(gap, g if g is not None else math.inf)
            break
        tie = len(found) >= n  # a circuit of the n-th's cost: even unproven, a real tie
        if not ok and not tie:
            optimal = False
            gap = g if g is not None else None
        val = true_value(problem, cyc)
        found.append((cyc, val))
        if ok:
            proven.append(cyc)
        if ok:  # every circuit not yet found costs at most this
            model.ceiling = exact_value(problem, cyc)
        if len(found) == 1:
            first_s = time.perf_counter() - t0
        model.no_good(cyc)
        if status == "order_limit" or (tie and not ok):
            order_limit = True  # phase two or the tie search ran out of time
            if len(found) < n:
                optimal, gap = False, None  # the gaits after this one were not searched
            break
        if not ok:
            break
        if len(found) >= n and not ties(found[n - 1][1], val):
            break
        if len(found) >= n and len(found) >= n + MAX_TIES:
            tie_capped = True  # the cost is proven, the order among these ties is not
            break
        if len(found) == n and model.unique and not model.tie_mode:
            found += [(t, true_value(problem, t)) for t in model.probe_ties]
            break  # phase two proved the n-th first in the canonical order of its cost
        if len(found) == n:  # only ties are still of interest: cap the search there
            _keep_ties(model, found[n - 1], found)
        progress(f"{len(found)} of {n} gaits: the next best" if len(found) < n
                 else f"the tie search at cost {found[n - 1][1]:g} ({len(found)} found)")
    stats = {"solves": model.solves, "lp_solves": model.lp_solves, "cuts": len(model.cuts),
             "seconds": time.perf_counter() - t0, "first_seconds": first_s,
             "tie_break_proven": not (tie_capped or order_limit),
             "tie_break_limit": order_limit, "ties_found": len(found),
             "narrowing": model.narrowing, "level_solves": model.levels,
             "proven_cycles": proven,
             # the first optimum's cost proven (before phase two and the tie search)
             "cost_seconds": None if model.cost_proven_at is None
             else model.cost_proven_at - t0}
    cycles = [c for c, v in found if len(found) <= n or v >= found[n - 1][1] - _tol(v)]
    return MilpOutcome(cycles, optimal, gap if not optimal else 0.0, infeasible, stats)


def _tol(v: float) -> float:
    return TIE_TOL * max(1.0, abs(v))


def _keep_ties(model: CycleModel, ref: tuple[tuple[int, ...], float],
               found: list[tuple[tuple[int, ...], float]]) -> None:
    """Only circuits tied with ``ref`` stay feasible. With the integral perturbed
    objective a tie is the same cost, length and first state (the rest of the canonical
    order is what the tie search decides); otherwise the same cost (per second: the
    same rate, cost - rate·D >= 0)."""
    cyc, value = ref
    p = model.p
    per_second = p.objective.per_second
    lam = value if per_second else 0.0
    c = model.objective(model.arc_value(lam))
    # per second, circuits of one rate can differ in cost and length (even at rate 0)
    if not per_second and model.integral_costs(c, lam):
        # a tie has ref's cost (a cutoff: HiGHS prunes every node whose bound is below
        # it, no dense row in the LP) and ref's tie key: the same length and first state
        # r (and with r = 0 the same second state), fixed by bounds and one row. The
        # circuits found so far came in (cost, key) order, so those with ref's cost and
        # key are the last places of the top n; with r > 0, a tie that comes later in
        # the canonical order than all of them (a larger second state than theirs)
        # ranks after them, so it cannot enter: arcs r -> j for larger j are out.
        k = model.k
        key = tie_key(k, cyc)
        s2 = max(canonical(f)[1] for f, v in found
                 if ties(v, value) and tie_key(k, f) == key)
        model.cutoff = exact_value(p, cyc) - 0.5
        model.tie_mode = True
        _fix_key(model, cyc)
        r0 = canonical(cyc)[0]
        for j in range(s2 + 1, k):
            if j != r0:
                model.ub_fix[model.arc_index(r0, j)] = 0.0
        return
    if per_second:  # cost - rate·D >= -TIE_SLACK
        model.add_row(-c, -TIE_SLACK, np.inf)
        model.tie_rate = lam
        return
    model.floor = value - 1e-6 * max(1.0, abs(value))
    model.add_row(-c, model.floor, np.inf)


def lexicographic_ok(model: CycleModel) -> bool:
    """The first circuit can be solved in one lexicographic solve: integral costs, the
    plain task cost (no rate, no variance row), and K small enough for the full tie
    search and for the perturbed objective's range (W·cost in doubles, exact)."""
    p, k = model.p, model.k
    if not 2 <= k <= LEX_MAX_K or p.objective.per_second or model.extra:
        return False
    if not model.integral_costs(model.objective(model.arc_value()), 0.0):
        return False
    # |cost| <= K·max|a·T_ij| + sum_L b_L·K·max|T_L|; W·that must stay far inside the
    # doubles' exact integers and HiGHS's tolerances (the bench: ~2e6)
    pen = sum(p.task.b[L] * k * float(np.abs(p.T[L]).max()) for L in model.pen)
    bound = k * float(np.abs(model.arc_value()).max(initial=0.0)) + pen
    return (k ** 3 + k ** 2) * bound <= LEX_MAX_OBJECTIVE


def first_lexicographic(model: CycleModel, deadline: float):
    """The best circuit with the enumeration's full tie-break, from a heuristic incumbent.

    With integral costs the pair (cost, tie key) is one integral objective
    W·cost - key (W = K³ + K² exceeds every difference of keys). A heuristic circuit H
    of cost C and the other circuits of cost C it came across (``known``) give the
    cutoff W·C - key(best known) - 0.5 and no-good rows: one solve then either proves
    that nothing else reaches (C, key) - the answer is the best known, by the
    canonical order - or returns the lexicographically best other circuit. That one
    joins the known circuits (or replaces them, when it costs more), and from then on
    the least key is proven, so its length, root and (root 0) second state are fixed
    by bounds while the solve repeats until nothing new is found.
    Returns (cycle, proven, gap, status) like ``best_cycle``, or None when the solves
    meet more than MAX_TIES ties (the heuristic's own are not counted: where the best is
    standing still, it can bring dozens of circuits of cost 0): ``best_cycle``'s probing
    then orders them position by position."""
    from host.gaits.heuristic import best_circuit

    p, k = model.p, model.k
    hc, _, pool = best_circuit(p.T, p.task.a, p.task.b, deadline=deadline)
    cost = exact_value(p, hc)
    known = [cy for cy in pool if abs(exact_value(p, cy) - cost) < 0.5]
    c = model.objective(model.arc_value())
    model.separate_lp(c, deadline)
    model.int_t = True
    w = float(k ** 3 + k ** 2)
    obj = w * c + model.tie_key_vector()
    n_extra = len(model.extra)
    fixed = (dict(model.lb_fix), dict(model.ub_fix))
    key_proven = False
    met = 0  # ties the solves found at the current cost

    def order(cy):
        return len(cy), canonical(cy)

    try:
        while True:
            best = min(known, key=order)
            key = tie_key(k, best)
            del model.extra[n_extra:]
            model.lb_fix, model.ub_fix = dict(fixed[0]), dict(fixed[1])
            for cy in known:
                if tie_key(k, cy) <= key:
                    model.no_good(cy)
            if key_proven:
                _fix_key(model, best)
            res, cycles = model.solve_mip(obj, deadline, w * cost - key - 0.5, exact=True,
                                          options=LEX_OPTIONS)
            if res.x is None:
                if res.status == 2:
                    return best, True, 0.0, "ok"
                return best, False, _lex_gap(res, w, cost), "ok"
            new = min(cycles, key=lambda cy: (-exact_value(p, cy), order(cy)))
            v = exact_value(p, new)
            if res.status != 0 or len(cycles) != 1:  # time limit with a solution
                if v > cost + 0.5 or (v > cost - 0.5 and order(new) < order(best)):
                    best, cost = new, v
                return best, False, _lex_gap(res, w, cost), "ok"
            if v > cost + 0.5:
                cost, known, met = v, [new], 0
            else:
                known.append(new)
                met += 1
            key_proven = True
            if met > MAX_TIES:
                return None
    finally:
        del model.extra[n_extra:]
        model.lb_fix, model.ub_fix = fixed


def _fix_key(model: CycleModel, cyc: tuple[int, ...]) -> None:
    """Bounds and one row: only circuits with cyc's length, root and (root 0) second
    state stay feasible."""
    ref = canonical(cyc)
    r0 = ref[0]
    model.lb_fix[model.iz + r0] = 1.0
    for i in range(r0):
        model.ub_fix[model.iy + i] = 0.0
        model.ub_fix[model.iz + i] = 0.0
    if r0 == 0:
        model.lb_fix[model.arc_index(0, ref[1])] = 1.0
    model.add_row(model.length_row(), len(ref), len(ref))


def _lex_gap(res, w: float, cost: float) -> float | None:
    """Relative gap of the cost from a perturbed solve's dual bound (key < w)."""
    bound = getattr(res, "mip_dual_bound", None)
    if bound is None or not math.isfinite(bound):
        return None
    ub = math.floor((-bound + w) / w - 1e-9)
    return rel_gap(ub, cost) if ub > cost else 0.0


def best_cycle(model: CycleModel, deadline: float):
    """One optimal circuit of the current model: (cycle, proven, gap, status)."""
    if model.p.objective.per_second:
        return ratio.dinkelbach(model, deadline, _solve_linear)
    return _solve_linear(model, 0.0, deadline)


def _solve_linear(model: CycleModel, lam: float, deadline: float,
                  floor: float | None = None, order: bool = True):
    """Best circuit of max a·J - b·|J| - lam·D: LP-separated cuts, then HiGHS.

    With integral costs in two phases: the best cost C (t integral, so HiGHS prunes every
    node whose bound is below the incumbent + 1), then the smallest tie key among the
    circuits of cost C, by probing (``host.gaits.probing``). One perturbed objective
    (cost·scale - key) does both in one solve, but its nodes with a bound between C and
    C + 1 cannot be pruned: measured slower."""
    c = model.objective(model.arc_value(lam))
    model.unique = False
    model.probe_ties = []
    if not model.tie_mode:  # the tie search: MTZ rows and the cuts so far (measured when
        model.separate_lp(c, deadline)  # it followed the probes, K = 64 seed 0: 15 LP
        # rounds, 2.4 s, saved its MIP only 1.1 s)
    two_phase = model.integral_costs(c, lam)
    model.int_t = two_phase
    if floor is None and narrowing.REAL_LEVELS:
        floor = model.floor  # non-integral ties: another circuit of the optimum's cost?
    if floor is not None and not model.tie_mode:  # a tie, a better rate, or none
        res, cycles = floor_solve(model, c, deadline, floor)
        restore = _nothing
    elif two_phase and not model.tie_mode:  # the plain solve below K = 17
        res, cycles, restore = narrowed_solve(model, c, deadline,
                                              lambda cy: exact_value(model.p, cy))
    elif not two_phase and lam == 0 and not model.p.objective.per_second:
        res, cycles, restore = narrowed_solve(model, c, deadline,
                                              lambda cy: exact_value(model.p, cy),
                                              integral=False)
    else:
        res, cycles = model.solve_mip(c, deadline, model.cutoff,
                                      options=LEX_OPTIONS if model.tie_mode else None)
        restore = _nothing
    try:
        if res.x is None:
            return (None, True, 0.0, "infeasible") if res.status == 2 else \
                (None, False, None, "limit")
        if len(cycles) == 1:
            proven = res.status == 0
            if proven and model.cost_proven_at is None:
                model.cost_proven_at = time.perf_counter()
            if proven and two_phase and not model.tie_mode and order:
                model.progress(f"cost {exact_value(model.p, cycles[0]):g} proven optimal: "
                               "the tie-break")
                # the narrowing's bounds and rows hold for every circuit of this cost
                return probing.least_key_probing(model, c, cycles[0], deadline)
            return cycles[0], proven, 0.0 if proven else _gap(res), "ok"
    finally:
        restore()
    # time limit with a multi-cycle solution: every cycle alone is feasible, keep the best
    best = max(cycles, key=lambda cy: exact_value(model.p, cy, lam))
    bound = -res.mip_dual_bound if res.mip_dual_bound is not None else math.inf
    return best, False, rel_gap(bound, exact_value(model.p, best, lam)), "ok"


def _nothing() -> None:
    pass


def _gap(res) -> float | None:
    return float(res.mip_gap) if getattr(res, "mip_gap", None) is not None else None



__all__ = ["CycleModel", "MilpOutcome", "Progress", "solve_top"]
