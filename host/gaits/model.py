"""The MILP's arc model of one gait problem (``CycleModel``): its variables and rows, the
connectivity cuts separated from LP and integer solutions, and the HiGHS solves
(``scipy.optimize.milp``). ``host.gaits.milp`` puts the solves together and lists what
was measured."""

from __future__ import annotations

import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse.csgraph import maximum_flow

from host.errors import ManducaError
from host.gaits.circuits import arcs_of, canonical
from host.gaits.narrowing import quiet as _quiet
from host.gaits.objective import Problem
from host.gaits.parallel import Pool, Task

EPS = 1e-6
# scipy.optimize.milp's status when HiGHS fails in a solve ("Solve error", or "Model
# error" on a badly scaled model); measured: 2 x 2 random with std, --risk 1 (presolve)
SOLVE_ERROR = 4
MAX_LP_ROUNDS = 60
SEPARATION_SHARE = 0.5  # of the time left, at most, for the root LP's cutting planes
# HiGHS trusts a pseudocost after 1 branching (default 8 strong-branching tries) from this
# K on: measured K = 32 seeds 0-2 6.8/2.3/3.4 s -> 4.9/2.5/3.5 s, K = 64 seeds 0-1
# 21.4/46.5 s -> 10.2/42.7 s; at K = 16 it was 3-10 % slower, so not there
RELIABLE_MIN_K = 32
# HiGHS's own search heuristics (sub-MIPs, the feasibility jump) mostly cost time when
# a cutoff is known: in the lexicographic solve (K <= 16), phase two and the tie search
# (K = 32 seeds 0-3 phase two 0.44/0.08/1.08/0.50 s -> 0.18/0.07/0.78/0.24 s); phase one
# needs them (K = 32 seed 0 without: 4.4 -> 18.7 s)
LEX_OPTIONS = {"mip_heuristic_run_rens": False, "mip_heuristic_run_rins": False,
               "mip_heuristic_run_feasibility_jump": False}

Progress = Callable[[str], None]


class CycleModel:
    """The arc model of one Problem; linear objective terms can change per solve."""

    def __init__(self, problem: Problem, mtz: bool = False,
                 signs: tuple[int, ...] | None = None):
        self.p = problem
        self.mtz = mtz
        self.signs = signs  # a fixed sign per penalised axis: |J_L| = s_L J_L, s_L J_L >= 0
        k = self.k = problem.k
        ii, jj = np.nonzero(~np.eye(k, dtype=bool))
        self.ai, self.aj = ii, jj
        self.na = len(ii)
        self.pen = [L for L in range(3) if problem.task.b[L] > 0]  # axes with |J_L| terms
        self.nt = 0 if signs is not None else len(self.pen)
        self.iy, self.iz, self.it = self.na, self.na + k, self.na + 2 * k
        self.iu = self.it + self.nt
        self.nv = self.iu + (k if mtz else 0)
        self.base_rows, self.base_lo, self.base_hi = self._base_constraints()
        self.cuts: list[tuple[np.ndarray, np.ndarray]] = []  # (cols, vals) with rhs >= 0
        self.cut_keys: set[tuple] = set()
        self.extra: list[tuple[sp.csr_matrix, float, float]] = []  # no-goods etc.
        self.solves = 0
        self.lp_solves = 0
        self.lb_fix: dict[int, float] = {}  # column -> bound fixed by the tie search
        self.ub_fix: dict[int, float] = {}
        self.cutoff: float | None = None  # cost a solution must reach (tie search)
        self.tie_mode = False  # length, first state (and second) fixed by the tie search
        self.int_t = False  # the |J| variables t are integral (integral data)
        # phase two (the lexicographic solve or probing) proved the last circuit the first
        # of its cost in the canonical order: no tie search needed
        self.unique = False
        self.cost_proven_at: float | None = None  # perf_counter when an optimum was proven
        self.progress: Progress = _quiet  # what the solve is doing, for a status line
        self.probe_ties: list[tuple[int, ...]] = []  # ties phase two met (when unique)
        self.narrowing = "none"  # how the last phase one was narrowed (host.gaits.narrowing)
        self.levels = 0  # level solves of the narrowing by levels, in all
        # the narrowing's bound on the optimum's cost (after a timed-out plain solve, HiGHS's)
        self.upper: float | None = None
        # non-integral costs, the tie search: the least cost a circuit must have
        self.floor: float | None = None
        # no circuit left (no-goods) costs more: the last proven one of --top N
        self.ceiling: float | None = None
        # per second, the tie search: the rate a tie must reach
        self.tie_rate: float | None = None
        self.dual_bound: float | None = None  # the last solve_mip's bound on its objective

    # ----------------------------------------------------------------- model
    def _base_constraints(self):
        k, na = self.k, self.na
        rows, cols, vals, lo, hi = [], [], [], [], []
        r = 0
        for i in range(k):  # out-degree and in-degree equal y_i
            for sel in (self.ai == i, self.aj == i):
                a = np.flatnonzero(sel)
                rows += [r] * (len(a) + 1)
                cols += list(a) + [self.iy + i]
                vals += [1.0] * len(a) + [-1.0]
                lo.append(0.0)
                hi.append(0.0)
                r += 1
        rows += [r] * k  # one root
        cols += [self.iz + q for q in range(k)]
        vals += [1.0] * k
        lo.append(1.0)
        hi.append(1.0)
        r += 1
        for q in range(k):  # z_q <= y_q ; y_q <= sum_{s <= q} z_s
            rows += [r, r]
            cols += [self.iz + q, self.iy + q]
            vals += [1.0, -1.0]
            lo.append(-np.inf)
            hi.append(0.0)
            r += 1
            rows += [r] * (q + 2)
            cols += [self.iy + q] + [self.iz + s for s in range(q + 1)]
            vals += [1.0] + [-1.0] * (q + 1)
            lo.append(-np.inf)
            hi.append(0.0)
            r += 1
        T = self.p.T
        for n, L in enumerate(self.pen):  # t_L >= J_L and t_L >= -J_L (or s_L J_L >= 0)
            coef = T[L, self.ai, self.aj]
            if self.signs is not None:
                rows += [r] * na
                cols += list(range(na))
                vals += list(self.signs[n] * coef)
                lo.append(0.0)
                hi.append(np.inf)
                r += 1
                continue
            for sgn in (1.0, -1.0):
                rows += [r] * (na + 1)
                cols += list(range(na)) + [self.it + n]
                vals += list(-sgn * coef) + [1.0]
                lo.append(0.0)
                hi.append(np.inf)
                r += 1
        if self.mtz:  # u_j >= u_i + 1 - K(1 - x_ij) - K z_j
            for a in range(na):
                i, j = int(self.ai[a]), int(self.aj[a])
                rows += [r] * 4
                cols += [self.iu + j, self.iu + i, a, self.iz + j]
                vals += [1.0, -1.0, -float(k), float(k)]
                lo.append(1.0 - k)
                hi.append(np.inf)
                r += 1
        A = sp.csr_matrix((vals, (rows, cols)), shape=(r, self.nv))
        return A, np.array(lo), np.array(hi)

    def arc_value(self, lam: float = 0.0) -> np.ndarray:
        """Linear objective per arc: a·T_ij - lam·d_ij."""
        T = self.p.T[:, self.ai, self.aj]
        v = np.asarray(self.p.task.a) @ T
        if self.signs is not None:
            for n, L in enumerate(self.pen):
                v = v - self.p.task.b[L] * self.signs[n] * T[L]
        if lam and self.p.dur is not None:
            v = v - lam * self.p.dur[self.ai, self.aj]
        return v

    def objective(self, arc_value: np.ndarray) -> np.ndarray:
        """Minimisation vector c for scipy (negated maximisation objective)."""
        c = np.zeros(self.nv)
        c[: self.na] = -arc_value
        for n in range(self.nt):
            c[self.it + n] = self.p.task.b[self.pen[n]]
        return c

    def add_cut(self, S: np.ndarray, k_node: int) -> bool:
        """x(arcs into S) + z(S) - y_k >= 0; False if already present."""
        key = (tuple(np.flatnonzero(S)), k_node)
        if key in self.cut_keys:
            return False
        self.cut_keys.add(key)
        arcs = np.flatnonzero(S[self.aj] & ~S[self.ai])
        zs = self.iz + np.flatnonzero(S)
        cols = np.concatenate([arcs, zs, [self.iy + k_node]])
        vals = np.concatenate([np.ones(len(arcs) + len(zs)), [-1.0]])
        self.cuts.append((cols, vals))
        return True

    def add_extra(self, arc_coef: np.ndarray, lo: float, hi: float,
                  t_coef: np.ndarray | None = None) -> None:
        row = np.zeros(self.nv)
        row[: self.na] = arc_coef
        if t_coef is not None:
            row[self.it: self.it + self.nt] = t_coef
        self.extra.append((sp.csr_matrix(row), lo, hi))

    def add_row(self, row: np.ndarray, lo: float, hi: float) -> None:
        self.extra.append((sp.csr_matrix(row), lo, hi))

    def no_good(self, cycle: tuple[int, ...]) -> None:
        """Forbid exactly this circuit (its arcs cannot all be chosen again)."""
        coef = np.zeros(self.na)
        for i, j in arcs_of(cycle):
            coef[self.arc_index(i, j)] = 1.0
        self.add_extra(coef, -np.inf, len(cycle) - 1.0)

    def length_row(self) -> np.ndarray:
        """Row of the circuit's length (its number of arcs)."""
        row = np.zeros(self.nv)
        row[: self.na] = 1.0
        return row

    def arc_index(self, i: int, j: int) -> int:
        return i * (self.k - 1) + (j if j < i else j - 1)

    def constraints(self) -> LinearConstraint:
        blocks = [self.base_rows]
        lo = [self.base_lo]
        hi = [self.base_hi]
        if self.cuts:
            rows = np.concatenate([np.full(len(c), n) for n, (c, _) in enumerate(self.cuts)])
            cols = np.concatenate([c for c, _ in self.cuts])
            vals = np.concatenate([v for _, v in self.cuts])
            blocks.append(sp.csr_matrix((vals, (rows, cols)), shape=(len(self.cuts), self.nv)))
            lo.append(np.zeros(len(self.cuts)))
            hi.append(np.full(len(self.cuts), np.inf))
        for row, a, b in self.extra:
            blocks.append(row)
            lo.append(np.array([a]))
            hi.append(np.array([b]))
        return LinearConstraint(sp.vstack(blocks, format="csr"), np.concatenate(lo),
                                np.concatenate(hi))

    def bounds(self) -> Bounds:
        lo = np.zeros(self.nv)
        hi = np.ones(self.nv)
        hi[self.it: self.iu] = np.inf
        hi[self.iu:] = self.k - 1
        for col, v in self.lb_fix.items():
            lo[col] = v
        for col, v in self.ub_fix.items():
            hi[col] = v
        return Bounds(lo, hi)

    # ----------------------------------------------------------------- solving
    def solve_lp(self, c: np.ndarray, deadline: float | None = None):
        self.lp_solves += 1
        opts: dict = {"presolve": True}
        if deadline is not None:
            opts["time_limit"] = max(deadline - time.perf_counter(), 0.01)
        return milp(c, integrality=np.zeros(self.nv), bounds=self.bounds(),
                    constraints=self.constraints(), options=opts)

    def separate_lp(self, c: np.ndarray, deadline: float) -> float | None:
        """Cutting-plane loop on the LP relaxation; returns the final LP bound. It stops
        at SEPARATION_SHARE of the time left to ``deadline``: the solves after it need
        the rest (K = 64 with x = 1 on every arc: 40 rounds, 1,400 cuts, 31 s)."""
        bound = None
        now = time.perf_counter()
        stop = now + SEPARATION_SHARE * max(deadline - now, 0.0)
        for _ in range(MAX_LP_ROUNDS):
            if time.perf_counter() > stop:
                break
            res = self.solve_lp(c, stop)
            if res.status == 1:  # the LP itself reached the time limit
                break
            if res.x is None:
                return None
            bound = -res.fun
            if not self._separate_fractional(res.x):
                break
        return bound

    def _separate_fractional(self, v: np.ndarray) -> int:
        k = self.k
        x, y, z = v[: self.na], v[self.iy: self.iy + k], v[self.iz: self.iz + k]
        added = 0
        cap = np.zeros((k + 1, k + 1))
        cap[self.ai, self.aj] = x
        cap[k, :k] = z
        icap = np.round(cap * 1e6).astype(np.int32)
        g = sp.csr_matrix(icap)
        for t in np.argsort(-y):
            if y[t] <= EPS:
                break
            f = maximum_flow(g, k, int(t))
            if f.flow_value >= (y[t] - EPS) * 1e6:
                continue
            S = ~_reachable(icap - f.flow.toarray(), k)[:k]
            added += self.add_cut(S, int(t))
            if added >= 3 * k:
                break
        return added

    def separate_integer(self, v: np.ndarray) -> tuple[list[tuple[int, ...]], int]:
        """Cycles of an integer solution; adds a cut per node of each rootless cycle."""
        cycles = cycles_of(self, v)
        if len(cycles) <= 1:
            return cycles, 0
        root = int(np.argmax(v[self.iz: self.iz + self.k]))
        added = 0
        for cyc in cycles:
            if root in cyc:
                continue
            S = np.zeros(self.k, dtype=bool)
            S[list(cyc)] = True
            for q in cyc:
                added += self.add_cut(S, q)
        return cycles, added

    def solve_mip(self, c: np.ndarray, deadline: float, cutoff: float | None = None,
                  exact: bool = False, options: dict | None = None):
        """Branch and bound (HiGHS), pruning below ``cutoff`` (a known circuit's value;
        ``exact``: no relative slack, for integral objectives with a cutoff halfway
        between two values), then integer separation until one circuit (MTZ rows make
        that the first time)."""
        while True:
            left = max(deadline - time.perf_counter(), 0.01)
            self.solves += 1
            opts = {"time_limit": left, "mip_rel_gap": 1e-9, "presolve": True}
            if self.k >= RELIABLE_MIN_K:
                opts["mip_pscost_minreliable"] = 1
            opts.update(options or {})
            if cutoff is not None:
                opts["objective_bound"] = -cutoff + (0.0 if exact else
                                                     1e-6 * max(1.0, abs(cutoff)))
            with warnings.catch_warnings(), native_stdout_to_stderr():
                warnings.simplefilter("ignore", RuntimeWarning)  # objective_bound: verbatim
                res = milp(c, integrality=self._integrality(), bounds=self.bounds(),
                           constraints=self.constraints(), options=opts)
                if res.status == SOLVE_ERROR:  # HiGHS's presolve can fail: once without
                    opts["presolve"] = False
                    res = milp(c, integrality=self._integrality(), bounds=self.bounds(),
                               constraints=self.constraints(), options=opts)
            if res.status == SOLVE_ERROR:
                raise ManducaError(f"the MILP solver (HiGHS) failed: {res.message}",
                                   "use --method bnb or auto (the branch and bound)")
            bound = getattr(res, "mip_dual_bound", None)  # nothing in this solve is better
            self.dual_bound = -bound if bound is not None and math.isfinite(bound) else None
            if res.x is not None and cutoff is not None and \
                    self.exact_objective(c, res.x) < cutoff:
                # HiGHS prunes every node below the cutoff but may still report a worse
                # circuit its heuristics found: nothing reaches the cutoff (proven when
                # the search finished, else unknown). The value is the circuit's own:
                # HiGHS's objective can sit up to its tolerance (1e-6) below it, and a
                # tie at a floor 1e-6 below its cost was dropped for it
                res.x = None
                res.status = 2 if res.status == 0 else 1
            if res.x is None:
                return res, []
            cycles, added = self.separate_integer(res.x)
            if added == 0 or time.perf_counter() >= deadline:
                return res, cycles

    def narrowed_state(self) -> dict[str, Any]:
        """What a narrowing leaves in the model for the solves after it (``adopt``)."""
        return {"lb_fix": dict(self.lb_fix), "ub_fix": dict(self.ub_fix),
                "extra": list(self.extra), "cuts": list(self.cuts),
                "cut_keys": set(self.cut_keys), "narrowing": self.narrowing,
                "upper": self.upper, "levels": self.levels}

    def adopt(self, state: dict[str, Any]) -> None:
        """Take over a ``narrowed_state`` (from a pool's child)."""
        for name, value in state.items():
            setattr(self, name, value)

    def ask(self, pool: Pool, question: Callable[[], Any]) -> Task:
        """``question()`` (solves of this model) as one of ``pool``'s, on a copy of the
        model as it is now: the caller may change the model once this returns."""
        def run() -> tuple[Any, int, int, float | None]:
            s0, l0 = self.solves, self.lp_solves
            value = question()
            return value, self.solves - s0, self.lp_solves - l0, self.dual_bound

        return pool.submit(run)

    def answer(self, task: Task) -> Any:
        """The answer of a question put with ``ask``, its solves counted here."""
        value, solves, lp_solves, dual_bound = task.result()
        if task.pid is not None:  # a child's copy counted them (inline: this model did)
            self.solves += solves
            self.lp_solves += lp_solves
            self.dual_bound = dual_bound
        return value

    def exact_objective(self, c: np.ndarray, v: np.ndarray) -> float:
        """The maximisation value of c at solution v with the arcs rounded and t = |J|
        exactly (HiGHS may leave t a tolerance above |J|, and its objective with it)."""
        w = np.array(v, dtype=float)
        w[: self.na] = np.round(w[: self.na])
        if self.nt:
            J = self.p.T[self.pen][:, self.ai, self.aj] @ w[: self.na]
            w[self.it: self.it + self.nt] = np.abs(J)
        return -float(c @ w)

    def _integrality(self) -> np.ndarray:
        it = np.zeros(self.nv)
        it[: self.na] = 1
        if self.int_t:
            it[self.it: self.iu] = 1
        return it

    def integral_costs(self, c: np.ndarray, lam: float) -> bool:
        """Every circuit's cost is an integer: integral objective and integral J on the
        penalised axes (then t = |J| is integral too, and HiGHS prunes by whole units)."""
        if lam or not _integral(c):
            return False
        T = self.p.T[self.pen][:, self.ai, self.aj]
        return bool(np.all(np.abs(T - np.round(T)) < 1e-9))

    def tie_key_vector(self) -> np.ndarray:
        """Minimisation vector of ``tie_key`` (K²·length + K·root + s2')."""
        k = self.k
        out = np.zeros(self.nv)
        out[: self.na] = k * k
        out[self.iz: self.iz + k] = k * np.arange(k)
        out[np.flatnonzero(self.ai == 0)] += self.aj[self.ai == 0]
        return out


@contextmanager
def native_stdout_to_stderr() -> Iterator[None]:
    """While HiGHS runs, what native code writes to file descriptor 1 goes to 2: scipy's
    HiGHS prints a stray debug line (``HighsMipSolverData::transformNewIntegerFeasible
    Solution tmpSolver.run();``) on stdout on some MIPs, which would corrupt
    ``manduca optimize --json``. Python's own sys.stdout is flushed first, so nothing
    written before moves."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no fd 1 (closed or replaced): nothing to guard
        yield
        return
    try:
        os.dup2(2, 1)
    except OSError:  # no fd 2 to send it to: leave stdout as it is
        os.close(saved)
        yield
        return
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def tie_key(k: int, cycle: tuple[int, ...]) -> int:
    """The tie-break among equal integral costs, smaller first: K²·length + K·root + s2',
    s2' the state after state 0 when 0 is on the circuit (its second state, since 0 is
    then the root), else 0. It orders by fewer transitions, then the smallest first
    state, then (first state 0) the smallest second state: the canonical order's first
    keys (the tie search settles the rest)."""
    ref = canonical(cycle)
    return k * k * len(ref) + k * ref[0] + (ref[1] if ref[0] == 0 else 0)


def _integral(c: np.ndarray) -> bool:
    return bool(np.all(np.abs(c - np.round(c)) < 1e-9)) and float(np.abs(c).max(initial=0)) < 1e6


def _reachable(resid: np.ndarray, s: int) -> np.ndarray:
    seen = np.zeros(len(resid), dtype=bool)
    seen[s] = True
    stack = [s]
    while stack:
        u = stack.pop()
        for w in np.flatnonzero((resid[u] > 0) & ~seen):
            seen[w] = True
            stack.append(int(w))
    return seen


def cycles_of(model: CycleModel, v: np.ndarray) -> list[tuple[int, ...]]:
    """The disjoint circuits of an (integer) arc solution."""
    x = v[: model.na] > 0.5
    succ = {int(i): int(j) for i, j in zip(model.ai[x], model.aj[x], strict=True)}
    out, seen = [], set()
    for s in sorted(succ):
        if s in seen:
            continue
        cyc, u = [], s
        while u not in seen and u in succ:
            seen.add(u)
            cyc.append(u)
            u = succ[u]
        if cyc:
            out.append(canonical(cyc))
    return out


# --------------------------------------------------------------------------- driver
def exact_value(problem: Problem, cycle: tuple[int, ...], lam: float = 0.0) -> float:
    """value of a circuit under the MILP's linear model (cost - lam·D), exactly."""
    J, V, D = problem.sums(arcs_of(cycle))
    v = float(problem.task.cost(J))
    if lam and D is not None:
        v -= lam * D
    return v


def true_value(problem: Problem, cycle: tuple[int, ...]) -> float:
    J, V, D = problem.sums(arcs_of(cycle))
    with np.errstate(divide="ignore", invalid="ignore"):
        return float(problem.value(J[None], np.array([V]), None if D is None else np.array([D]))[0])


def rel_gap(bound: float, value: float) -> float:
    return abs(bound - value) / max(abs(bound), 1e-9) if math.isfinite(bound) else math.inf
