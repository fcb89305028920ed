"""Exact gait optimisation by branch and bound on Lagrangian assignment bounds, in C.

``manduca optimize --method bnb`` (and ``auto`` above K = 8, every objective).
The search itself is ``host/gaits/csrc/bnb.c`` (built as ``build/host/libmanduca_bnb.so``
by ``make host-native``); this module asks it the questions that make up an answer:

1. **The best costs.** One search with a pool of the N best circuits, started from the
   heuristic's circuit (``host.gaits.heuristic``). Its bound: for every |lam_L| <= b_L,
   -b_L |J_L| <= lam_L J_L, and a circuit (the other states left out) is one assignment
   of the states to their successors, so the assignment problem on the weights
   (a + lam).T bounds every circuit; subgradient steps choose lam per node. Branching
   splits on a cycle of the assignment (Carpaneto and Toth). With integral data a node
   is pruned when its bound is below the pool's last cost + 1, which proves every
   cost of the pool; what ties with the last may be missing.
2. **The tie-break** (integral data, the last cost C of the pool): the enumeration's
   order (fewer transitions, then the canonical sequence) among the circuits of cost C,
   by yes/no questions, each a search that stops at its first circuit of cost >= C (the
   circuits of higher cost, and those already placed, excluded):

   * a shorter circuit? For a circuit through all K states, one question per state s:
     states below s visited, s left out (each is answered at the root at K = 64: the
     assignment bound without one state falls below C; one question with the length
     in the bound's multipliers took 8-340 s there). For shorter ones, at most L - 1
     transitions, then again with the shorter length if one is found;
   * a smaller first state s (the states below s left out, s visited)?
   * then position by position: the states before it fixed as the incumbent's, the
     next one a smaller state j (one question per j)? A "yes" gives a new incumbent
     that follows the old one up to there, and the questions go on after it.

   --top N's further places of that cost follow the one before (``next_key``): the
   deepest position where a larger state can follow its first states, then the first
   circuit from there on (K = 64 seed 0, five gaits of one cost: 59 s, against 73 s
   with each place ordered from scratch, the ones before excluded; 16 s since the
   warm-started assignments).

   With real-valued data the first search prunes below the last cost (ties within
   TIE_TOL are then all in its reach), so it is the whole answer.
3. **--per-second** (``solve_top_rate``): Dinkelbach's method per place. The cycle
   time is a fourth axis weighted -rate; each search maximises cost - rate·D, the rate
   becomes the best circuit's, until nothing beats 0 (random [-10, 10] with durations:
   1-2 searches; K = 16 0.5 s, K = 32 1.2 s, against 1.5-2.5 s and 22 s for the MILP's
   Dinkelbach, the same gaits).
4. **--max-std and --risk** need a side constraint, lo <= V <= hi on the summed cost
   variance: the C search relaxes it into the bound with one multiplier per side (like
   the length's), and offers only circuits within it. --max-std is that cap on every
   search above, the tie-break's included. --risk is ``host.gaits.risk``'s interval
   search over V, each interval one search (``Solver.interval``), its start polished by
   tangent steps (``Solver.polish``).

Measured (random [-10, 10], translate+x; the bench prints it next to the MILP): the
tie-break probes took 0.01-0.4 s at K = 32 and 0.3-18 s at K = 64; one search that
orders ties itself (pruning at C, not C + 1) took 109 s and more than 480 s on K = 64
seeds 0 and 1, against 4.4 and 25 s for the two steps. A search that prunes by the
tie-break key as well (the forced arcs along the incumbent's sequence, then a larger
state) took 14-54 s where the probes took 1.5-18 s. One question per position (the next
state any smaller one, not one question per state) took K = 64 seed 1 32 s in all
against 18.5 s, seed 3 13 s against 14 s. (These figures are from before the warm-started
assignments of bnb.c, which made every search 2-4x faster: K = 64 seeds 0-3 now take
2.3-8.8 s in all.) Measured again after them, on seed 1: one question per position took
576,542 nodes and 15.5 s against 392,694 and 11.3 s. A range of states bounds worse than
one state, and the questions per state are cheap: 1,076 of 1,088 took at most 3 nodes.
The 3 answered yes took most of the time (one of them 183,472 nodes). A patching
heuristic did not shorten those: at each node that branches, its cover's cycles merged
into one circuit by the best exchange of two arcs per merge, offered when in the region,
took 382,356 nodes against 392,694 on seed 1 and the same 261,538 on seed 3 (not kept).
"""

from __future__ import annotations

import ctypes
import functools
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from host.errors import UsageError
from host.gaits import clib
from host.gaits.circuits import canonical
from host.gaits.narrowing import quiet
from host.gaits.objective import Problem
from host.gaits.result import TIE_TOL

LIB_PATH = Path(__file__).resolve().parents[2] / "build" / "host" / "libmanduca_bnb.so"
MAX_K = 128  # BNB_MAX_K
EXCLUDE_MAX = 512  # BNB_EXCLUDE_MAX
# --top at most: the places before (and --risk's ties, up to risk.MAX_TIES each) are
# excluded circuits in the searches after them
TOP_MAX = 256
VERSION = 2  # BNB_VERSION
STATS = ("nodes", "assignments", "augmentations", "pruned_first", "max_depth")
ERRORS = {-1: "k outside [2, 128]", -2: "an argument out of range", -3: "out of memory",
          -4: "a starting circuit outside the region"}
DONE = 0  # BNB_DONE (BNB_LIMIT = 2: the search was cut short)
STOP_FIRST = 1
POLISH_STEPS = 20  # --risk's tangent steps at most (measured: 1-2 then none better)
DINKELBACH_MAX_STEPS = 1000
STRICT = 1.0 - 1e-6  # integral costs: prune below the last cost + 1
TIE = -1e-6  # ... or below the last cost itself

_i32p, _f64p, _u8p, _i64p = clib.I32P, clib.F64P, clib.U8P, clib.I64P


class _OptF64P:
    """A float64 array, or None for a NULL pointer (the side constraint's weights)."""

    @classmethod
    def from_param(cls, obj):
        return None if obj is None else _f64p.from_param(obj)


@functools.lru_cache(maxsize=1)
def library() -> ctypes.CDLL | None:
    """The loaded library, or None (not built, another version, or MANDUCA_NO_NATIVE)."""
    lib = clib.load(LIB_PATH, "bnb_version", VERSION)
    if lib is None:
        return None
    lib.bnb_search.restype = ctypes.c_int
    lib.bnb_search.argtypes = [
        ctypes.c_int, ctypes.c_int, _f64p, _f64p, _f64p,  # k, axes, T, a, b
        _u8p, _i32p, ctypes.c_int,  # region, forced, max_len
        _OptF64P, ctypes.c_double, ctypes.c_double,  # side, side_lo, side_hi
        _i32p, _i32p, ctypes.c_int,  # exclude, exclude_len, n_exclude
        _i32p, _i32p, _f64p, ctypes.c_int, _i32p,  # pool, pool_len, pool_cost, cap, n
        ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_int,  # floor .. flags
        ctypes.c_double, ctypes.c_int64, _f64p, _i64p]  # budget, max_nodes, bound, stats
    return lib


def why_not(problem: Problem, top: int = 1) -> str | None:
    """None when the branch and bound solves this problem (``top`` gaits), else why not."""
    if not 2 <= problem.k <= MAX_K:
        return f"it handles K = 2 to {MAX_K} states"
    if top > TOP_MAX:
        return f"it ranks at most --top {TOP_MAX} gaits"
    if library() is None:
        return f"{LIB_PATH.name} is not loaded (`make host-native` builds it)"
    return None


@dataclass
class Region:
    """What a search may use: banned (1) / required (2) states, forbidden arcs, forced
    arcs, at most max_len transitions."""

    k: int
    cells: np.ndarray = field(init=False)
    forced: np.ndarray = field(init=False)
    max_len: int = 0

    def __post_init__(self) -> None:
        self.cells = np.zeros((self.k, self.k), dtype=np.uint8)
        self.forced = -np.ones(self.k, dtype=np.int32)
        self.max_len = self.max_len or self.k

    def ban(self, states) -> Region:
        for s in states:
            self.cells[s, s] = 1
        return self

    def require(self, states) -> Region:
        for s in states:
            self.cells[s, s] = 2
        return self

    def force_path(self, path) -> Region:
        for i, j in zip(path, path[1:], strict=False):
            self.forced[i] = j
        return self


@dataclass
class Search:
    """One call's answer: the pool (canonical circuits, best first, with their costs),
    whether it was complete, and the open bound when it was not."""

    pool: list[tuple[tuple[int, ...], float]]
    complete: bool
    bound: float
    stats: dict


class Solver:
    """The searches of one problem, with their counters and a deadline."""

    def __init__(self, problem: Problem, deadline: float):
        lib = library()
        if lib is None:
            raise RuntimeError(f"{LIB_PATH} is not loaded: run `make host-native`")
        self.lib = lib
        self.k = problem.k
        self.T = np.ascontiguousarray(problem.T, dtype=np.float64)
        self.a = np.ascontiguousarray(problem.task.a, dtype=np.float64)
        self.b = np.ascontiguousarray(problem.task.b, dtype=np.float64)
        # --per-second: the cycle time as a fourth axis, weighted -rate (no |.| term)
        self.D = None if problem.dur is None else np.asarray(problem.dur, dtype=np.float64)
        self.T4 = None if self.D is None else np.ascontiguousarray(
            np.concatenate([self.T, self.D[None]]))
        # --max-std: every search within V <= max_std^2; --risk: V's intervals
        self.var = np.ascontiguousarray(problem.var, dtype=np.float64)
        self.cap = problem.var_cap
        self.risk = problem.objective.risk
        # --risk's ties are searched at every K: at K = 32 (seeds 0-3) that took no
        # longer (0.65-7.2 s either way), where the MILP's doubled (risk.TIES_MAX_K)
        self.ties_max_k = MAX_K
        self.deadline = deadline
        self.searches = 0
        self.totals = dict.fromkeys(STATS, 0)
        self.integral = self.D is None and bool(
            np.all(np.abs(self.T - np.round(self.T)) < 1e-9)
            and np.all(self.a == np.round(self.a)) and np.all(self.b == np.round(self.b)))

    def cost(self, cycle) -> float:
        c = list(cycle)
        nxt = c[1:] + c[:1]
        J = self.T[:, c, nxt].sum(axis=1)
        return float(self.a @ J - self.b @ np.abs(J))

    def duration(self, cycle) -> float:
        c = list(cycle)
        return float(self.D[c, c[1:] + c[:1]].sum())

    def variance(self, cycle) -> float:
        c = list(cycle)
        return float(self.var[c, c[1:] + c[:1]].sum())

    def allowed(self, cycle) -> bool:
        """Within --max-std's cap (always, without one)."""
        return self.cap is None or self.variance(cycle) <= self.cap

    def with_fallback(self, starts: list) -> list | None:
        """The allowed starts; with --max-std and none allowed, the circuit of least V
        (a search without a start circuit would have no floor to prune by); None: no
        circuit is within the cap at all."""
        from host.gaits.risk import least_variance

        ok = [c for c in starts if self.allowed(c)]
        if self.cap is None or ok:
            return ok
        least = least_variance(self.var)
        return [least] if self.allowed(least) else None

    def search(self, region: Region | None = None, pool=(), cap: int = 1,
               floor: float = -math.inf, margin: float = TIE, stop_first: bool = False,
               exclude=(), rate: float | None = None, lin: np.ndarray | None = None,
               side: tuple[float, float] | None = None) -> Search:
        """One bnb_search; with ``rate``, of cost - rate·D, with ``lin`` (k x k), of
        cost + the sum of lin over the arcs (the pool's costs are that). ``side``: V
        within (lo, hi), and always within --max-std's cap."""
        k = self.k
        if rate is not None:
            T, a, b = self.T4, np.append(self.a, -rate), np.append(self.b, 0.0)
        elif lin is not None:
            T = np.ascontiguousarray(np.concatenate([self.T, np.asarray(lin, float)[None]]))
            a, b = np.append(self.a, 1.0), np.append(self.b, 0.0)
        else:
            T, a, b = self.T, self.a, self.b
        lo, hi = side if side is not None else (-math.inf, math.inf)
        if self.cap is not None:
            hi = min(hi, self.cap)
        constrained = side is not None or self.cap is not None
        region = region or Region(k)
        excl = list(exclude)
        if len(excl) > EXCLUDE_MAX:
            raise ValueError(f"at most {EXCLUDE_MAX} circuits can be excluded")
        ex = np.array([s for c in excl for s in c] or [0], dtype=np.int32)
        ex_len = np.array([len(c) for c in excl] or [0], dtype=np.int32)
        cap = max(cap, len(pool), 1)
        buf = np.zeros(cap * k, dtype=np.int32)
        blen = np.zeros(cap, dtype=np.int32)
        bcost = np.zeros(cap)
        for q, c in enumerate(pool):
            buf[q * k: q * k + len(c)] = c
            blen[q] = len(c)
        n = np.array([len(pool)], dtype=np.int32)
        bound = np.zeros(1)
        stats = np.zeros(len(STATS), dtype=np.int64)
        left = self.deadline - time.perf_counter()
        rc = self.lib.bnb_search(
            k, len(a), T, a, b, np.ascontiguousarray(region.cells), region.forced,
            region.max_len, self.var if constrained else None, lo, hi,
            ex, ex_len, len(excl), buf, blen, bcost, cap, n,
            floor, margin, TIE_TOL, STOP_FIRST if stop_first else 0,
            max(left, 0.0), 0, bound, stats)
        if rc < 0:
            raise ValueError(f"branch and bound: {ERRORS.get(rc, rc)}")
        self.searches += 1
        st = dict(zip(STATS, stats.tolist(), strict=True))
        for key, v in st.items():
            self.totals[key] = max(self.totals[key], v) if key == "max_depth" \
                else self.totals[key] + v
        out = [(tuple(int(s) for s in buf[q * k: q * k + blen[q]]), float(bcost[q]))
               for q in range(int(n[0]))]
        return Search(out, rc == DONE, float(bound[0]), st)

    def interval(self, problem: Problem, exclude: list, lo: float, hi: float,
                 deadline: float, best_val: float = -math.inf, lam: float = 0.0,
                 strict: bool = False):
        """--risk's interval solve (``host.gaits.risk``, in place of its MILP): max
        cost - K·chord(V) - lam·D with lo <= V <= hi, over the circuits not excluded
        whose chord value beats ``best_val`` (by more than risk.TOL; ``strict``: or
        equals it). (cycle, its chord value); (None, -inf): none there; under the time
        limit the open bound instead, with the best found or None."""
        from host.gaits import risk

        r = self.risk
        slope, intercept = risk.chord(lo, hi)
        lin = -r * slope * self.var
        if lam:
            lin = lin - lam * self.D
        floor = -math.inf
        if math.isfinite(best_val):
            floor = best_val + (0.0 if strict else risk.TOL * max(1.0, abs(best_val))) \
                + r * intercept
        self.deadline = deadline
        s = self.search(floor=floor, lin=lin, side=(lo - 1e-9, hi + 1e-9), exclude=exclude)
        best = s.pool[0] if s.pool else None
        if s.complete:
            return (None, -math.inf) if best is None else (best[0], best[1] - r * intercept)
        top = max(s.bound, best[1] if best else -math.inf)
        return (best[0] if best else None), top - r * intercept

    def polish(self, problem: Problem, cyc: tuple[int, ...], exclude: list,
               deadline: float, lam: float = 0.0) -> tuple[int, ...]:
        """--risk's start, improved by tangents: -r·sqrt(V) >= -r·(V / 2t + t / 2) with
        equality at t = sqrt(V), so the circuit that maximises cost - r·V / 2t - lam·D
        at the start's t is at least as good; repeat from it until no circuit beats the
        last (each step a search above the last's value). K = 32 seeds 0 / 1: the
        optimum after one step (3.3 / 0.8 s); the interval search from there."""
        from host.gaits.risk import TOL, risk_value

        r = self.risk
        self.deadline = deadline
        for _ in range(POLISH_STEPS):
            t = math.sqrt(max(self.variance(cyc), 0.0))
            if t <= 0.0 or not r:
                break
            lin = -r * self.var / (2.0 * t)
            if lam:
                lin = lin - lam * self.D
            v = risk_value(problem, cyc, lam)
            s = self.search(floor=v + r * t / 2 + TOL * max(1.0, abs(v)), lin=lin,
                            exclude=exclude)
            if not s.pool or risk_value(problem, s.pool[0][0], lam) <= v:
                break
            cyc = s.pool[0][0]
            if not s.complete:
                break
        return cyc


@dataclass
class BnbOutcome:
    cycles: list[tuple[int, ...]]
    optimal: bool
    gap: float | None
    stats: dict
    infeasible: bool = False  # proven: no circuit within --max-std


def solve_top_risk(problem: Problem, n: int, time_limit: float | None,
                   progress=None) -> BnbOutcome:
    """--risk: ``host.gaits.risk``'s interval search over V, each interval one branch
    and bound (``Solver.interval``: V's interval as the side constraint, the chord's
    slope on V as a fourth axis) instead of a MILP."""
    from host.gaits.risk import solve_top_risk as interval_search

    sv = Solver(problem, math.inf)
    out = interval_search(problem, n, time_limit, progress or quiet, backend=sv)
    stats = {**out.stats, **sv.totals, "searches": sv.searches}
    return BnbOutcome(out.cycles, out.optimal, out.gap, stats,
                      infeasible=not out.cycles and out.optimal)


def solve_top(problem: Problem, n: int, time_limit: float | None,
              progress=None) -> BnbOutcome:
    """The n best distinct circuits, best first, with the enumeration's tie-break."""
    from host.gaits.heuristic import best_circuit
    from host.gaits.model import rel_gap

    progress = progress or quiet
    t0 = time.perf_counter()
    deadline = t0 + (time_limit if time_limit is not None else 1e9)
    sv = Solver(problem, deadline)
    k = sv.k
    if sv.D is not None:
        return solve_top_rate(sv, n, progress, t0)
    progress(f"K = {k}: the best cost (branch and bound)")
    hc, _, hpool = best_circuit(sv.T, sv.a, sv.b, deadline=deadline)
    stats = {"probes": 0, "cost_seconds": None, "tie_break_proven": True,
             "tie_break_limit": False, "proven_cycles": []}
    ok = sv.with_fallback([canonical(c) for c in [hc, *hpool]])
    if ok is None:
        return _done(sv, [], True, 0.0, stats, t0)  # nothing within --max-std
    start = sorted(set(ok), key=lambda c: (-sv.cost(c), len(c), c))[:n]
    first = sv.search(pool=start, cap=n, margin=STRICT if sv.integral else TIE)
    pool = first.pool
    if not first.complete:  # time limit: what beats the open bound is proven
        proven = [c for c, v in pool if v >= first.bound - 1e-9 * max(1.0, abs(v))]
        at = len(proven)
        gap = rel_gap(first.bound, pool[at][1]) if at < len(pool) else 0.0
        stats.update(proven_cycles=proven)
        return _done(sv, [c for c, _ in pool], False, gap, stats, t0)
    stats["cost_seconds"] = time.perf_counter() - t0
    stats["proven_cycles"] = [c for c, _ in pool]
    if not sv.integral or len(pool) < n:  # ties within reach of the search, or all found
        return _done(sv, [c for c, _ in pool], True, 0.0, stats, t0)
    last = pool[-1][1]
    above = [c for c, v in pool if v > last + 0.5]
    known = sorted((c for c, v in pool if v <= last + 0.5), key=lambda c: (len(c), c))
    progress(f"cost {last:g} proven: the tie-break")
    chosen: list[tuple[int, ...]] = []
    try:
        for _ in range(n - len(above)):  # each place: the next circuit of cost `last`
            place = len(above) + len(chosen) + 1

            def line(text: str, place: int = place) -> None:
                progress(f"cost {last:g} proven: the tie-break of place {place}, {text}")

            g = least_key(sv, known[0], last, above, line) if not chosen else \
                next_key(sv, chosen[-1], last, above + chosen, line)
            if g is None:
                break
            chosen.append(g)
    except _Limit:
        stats.update(tie_break_proven=False, tie_break_limit=True)
        chosen += [c for c in known if c not in chosen][: n - len(above) - len(chosen)]
    stats["probes"] = sv.searches - 1
    return _done(sv, above + chosen, True, 0.0, stats, t0)


def solve_top_rate(sv: Solver, n: int, progress, t0: float) -> BnbOutcome:
    """--per-second: the n best rates cost / D, by Dinkelbach's method per place. Each
    search maximises cost - rate·D (the places before excluded), rate the best one found;
    when nothing beats 0 the rate is optimal, and the search's pool, ordered by value and
    then by the tie-break, has the first circuit of that rate in front. Starts: the rate
    heuristic's circuits (``host.gaits.heuristic.best_ratio_circuits``)."""
    from host.gaits.heuristic import best_ratio_circuits
    from host.gaits.ratio import RATIO_START_PER_K, RATIO_START_S

    k = sv.k
    progress(f"K = {k}: the best rate (branch and bound, Dinkelbach)")
    budget = RATIO_START_S + k * RATIO_START_PER_K
    starts = sv.with_fallback(best_ratio_circuits(
        sv.T, sv.a, sv.b, sv.D, deadline=min(sv.deadline, time.perf_counter() + budget)))
    chosen: list[tuple[int, ...]] = []
    optimal, gap = True, 0.0
    stats: dict = {"tie_break_proven": True, "tie_break_limit": False, "proven_cycles": [],
                   "dinkelbach_steps": 0}
    if starts is None:
        stats["cost_seconds"] = None
        return _done(sv, [], True, 0.0, stats, t0)  # nothing within --max-std
    for place in range(1, n + 1):
        left = [c for c in starts if c not in chosen]
        best = left[0] if left else None
        rate = -math.inf if best is None else sv.cost(best) / sv.duration(best)
        for _ in range(DINKELBACH_MAX_STEPS):  # converges in a few (superlinearly)
            if math.isinf(rate) and rate > 0:
                raise UsageError("a gait's cost per second overflows (a transition time "
                                 "near 0?)", "check duration_s in the rewards file")
            progress(f"place {place}: a rate above {rate:.6g} per s?")
            stats["dinkelbach_steps"] += 1
            s = sv.search(pool=[best] if best is not None else (), rate=None
                          if not math.isfinite(rate) else rate, exclude=chosen)
            if not s.complete:  # time limit: keep a better rate if one was found
                optimal = False
                if s.pool and (best is None or s.pool[0][1] > 0):
                    best = s.pool[0][0]
                gap = _rate_gap(sv, best, rate, s.bound)
                break
            if not s.pool:
                break
            c, v = s.pool[0]
            if not math.isfinite(rate) or v > TIE_TOL * max(1.0, sv.duration(c)):
                best, rate = c, sv.cost(c) / sv.duration(c)
                continue
            best = c  # nothing above the rate: the first circuit of this rate
            break
        else:
            optimal = False  # never seen: each step raises the rate, and circuits are finite
        if best is None:
            break
        chosen.append(best)
        if not optimal:
            break
        stats["proven_cycles"].append(best)
    stats["cost_seconds"] = None
    return _done(sv, chosen, optimal, gap, stats, t0)


def _rate_gap(sv: Solver, best, rate: float, bound: float) -> float | None:
    """Relative gap of best's rate under a time limit: every circuit left has
    cost - rate·D <= bound, so its rate is at most rate + bound / D, and D is at least
    twice the shortest transition time."""
    from host.gaits.model import rel_gap

    if best is None or not math.isfinite(rate) or not math.isfinite(bound):
        return None
    k = sv.k
    d_min = 2.0 * float(np.min(sv.D[~np.eye(k, dtype=bool)]))
    value = sv.cost(best) / sv.duration(best)
    return rel_gap(max(rate, value) + max(bound, 0.0) / d_min, value)


class _Limit(Exception):
    pass


def _check(s: Search) -> None:
    if not s.complete:
        raise _Limit


class _Probes:
    """Yes/no questions about the circuits of one cost (the excluded ones do not count):
    each is a search that stops at its first circuit."""

    def __init__(self, sv: Solver, cost: float, exclude: list, progress=None):
        self.sv, self.k, self.cost, self.exclude = sv, sv.k, cost, exclude
        self.progress = progress or quiet

    def ask(self, region: Region) -> tuple[int, ...] | None:
        s = self.sv.search(region, floor=self.cost, stop_first=True, exclude=self.exclude)
        _check(s)
        return s.pool[0][0] if s.pool else None

    def prefixed(self, length: int, prefix: tuple[int, ...]) -> tuple[int, ...] | None:
        """A circuit of ``length`` transitions (none shorter is left) starting with
        ``prefix`` (its root first)?"""
        k = self.k
        region = Region(k, max_len=length).ban(range(prefix[0])).force_path(prefix)
        if length == k:
            region.require(range(k))
        return self.ask(region)

    def complete(self, g: tuple[int, ...], p: int) -> tuple[int, ...]:
        """The first in the canonical order of the circuits of g's length that share
        g's first p states, from g: position by position, a smaller state there?"""
        while p < len(g):
            self.progress(f"position {p + 1} of {len(g)}")
            for j in range(g[0] + 1, g[p]):
                if j not in g[:p]:
                    hit = self.prefixed(len(g), g[:p] + (j,))
                    if hit is not None:
                        g = hit
                        break
            p += 1
        return g


def least_key(sv: Solver, g: tuple[int, ...], cost: float, exclude: list,
              progress=None) -> tuple[int, ...]:
    """The circuit of the given (proven best) cost that comes first in the canonical
    order, from one of them, g; the circuits in ``exclude`` do not count. ``progress``
    gets a line per step."""
    q = _Probes(sv, cost, exclude, progress)
    k = sv.k
    q.progress("a shorter gait?")
    shorter = len(g) < k
    if not shorter:  # through every state: which is the smallest state a shorter one skips?
        for s in range(k):
            hit = q.ask(Region(k).require(range(s)).ban([s]))
            if hit is not None:
                g, shorter = hit, True
                break
    while shorter and len(g) > 2:  # at most len(g) - 1 transitions
        hit = q.ask(Region(k, max_len=len(g) - 1))
        if hit is None:
            break
        g = hit
    for s in range(g[0]):  # a smaller first state
        hit = q.ask(Region(k, max_len=len(g)).ban(range(s)).require([s]))
        if hit is not None:
            g = hit
            break
    return q.complete(g, 1)


def next_key(sv: Solver, prev: tuple[int, ...], cost: float, exclude: list,
             progress=None) -> tuple[int, ...] | None:
    """The circuit of the given cost that comes next in the canonical order after
    ``prev``, when every circuit of that cost before prev is in ``exclude`` (and prev
    too). The same length and root first: the deepest position where a larger state
    can follow prev's first states, then the first circuit from there on; then a larger
    root; then a longer circuit (``least_key`` of any one left). None: no circuit left."""
    q = _Probes(sv, cost, exclude, progress)
    k, n = sv.k, len(prev)
    for p in range(n - 1, 0, -1):
        q.progress(f"after place {len(exclude)}: position {p + 1} of {n}")
        for j in range(prev[p] + 1, k):
            if j not in prev[:p]:
                hit = q.prefixed(n, prev[:p] + (j,))
                if hit is not None:
                    return q.complete(hit, p + 1)
    for s in range(prev[0] + 1, k):
        hit = q.ask(Region(k, max_len=n).ban(range(s)).require([s]))
        if hit is not None:
            return q.complete(hit, 1)
    hit = q.ask(Region(k))
    return None if hit is None else least_key(sv, hit, cost, exclude, progress)


def _done(sv: Solver, cycles, optimal: bool, gap: float | None, stats: dict,
          t0: float) -> BnbOutcome:
    stats.update(sv.totals)
    stats["searches"] = sv.searches
    stats["seconds"] = time.perf_counter() - t0
    return BnbOutcome(list(cycles), optimal, gap, stats, infeasible=not cycles and optimal)
