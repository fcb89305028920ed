"""A good circuit fast: iterated local search on the exact (nonlinear) task cost.

Used by the MILP as its incumbent (``host.gaits.milp``): a circuit of cost C lets
HiGHS prune every node whose bound is below C from the start, so the exact solve
only has to prove that nothing better exists. Nothing here is trusted for
optimality; the MILP proves (or improves) whatever this returns.

A circuit is a sequence of distinct states, at least two, closed back to its start.
Its cost is cost(J) = a·J - b·|J| (b >= 0) over the summed rewards J (3 axes). The
neighbourhood, each move scored exactly for all its candidates at once (numpy):

* insert a state that is not on the circuit between two neighbours;
* remove a state (the circuit keeps at least two);
* replace a state by one that is not on the circuit;
* Or-opt: move a run of 1-3 consecutive states elsewhere, in either direction;
* 2-opt: reverse a run of the circuit (the asymmetric version: its arcs flip).

Starts: max-weight cycle covers (``linear_sum_assignment``) of the linearised costs
a·T - (lam·b)·T for a grid of multipliers |lam_L| <= 1 (|J_L| = max of lam·J_L),
patched into one circuit; and random permutations. Best improvement until a local
optimum, then a kick (a random run reversed, a few states dropped or a double
bridge) and local search again. Every circuit of the best cost seen is kept, and
the first by the optimiser's tie-break (fewer states, then the canonical order) is
the answer. The random generator is seeded: the same input gives the same circuit.

This numpy search is the reference. The same search runs in C when
``build/host/libmanduca_ils.so`` is built (``host.gaits.native``, ``make host-native``):
the same moves in the same order, so the same local optima, 15-30x faster at K = 16-64
for the same kicks, and it gets 25x more kicks at K = 16 (0.11 s against the numpy
search's 0.2 s). K = 16 seeds 0-11 then reach the optimum on all 12, against 7; MILP
K = 16 seeds 0-3 took 0.62/0.45/0.55/0.83 s, against 0.93/1.08/0.63/0.91 s.
"""

from __future__ import annotations

import time

import numpy as np

from host.gaits import native
from host.gaits.circuits import canonical

IMPROVE_TOL = 1e-9
SHORT3_MAX_K = 64  # the rate start scores every 3-state circuit up to this K
# best_move scores every move in one cost evaluation up to circuits of this length;
# longer ones block by block (measured: K = 16 0.31-0.52 -> 0.22-0.29 s per search,
# K = 32 0.7-1.0 -> 0.6 s; at K = 64 the concatenation made it 3 -> 4-5 s)
CONCAT_MAX_N = 40
# the C search's effort (host.gaits.native, ``native_effort``). K = 16 seeds 0-11: the
# optimum on 7 of 12 with 2 x 40 kicks (4 ms), 11 with 4 x 250 (29 ms), 12 with 4 x 1000
# (0.11 s); the numpy search's 2 x 40 took 0.2 s. At K = 32 (seeds 0-7) 8 x 1000 kicks
# (1 s) still miss the optimum by 1-8 on 6 of 8
USE_NATIVE = True  # off: the numpy search everywhere (the bench's comparison)
NATIVE_STARTS = 4
NATIVE_ROUNDS = 1000
NATIVE_MIN_ROUNDS = 40


def circuit_cost(T: np.ndarray, a: np.ndarray, b: np.ndarray, cycle) -> float:  # noqa: N803
    c = np.asarray(cycle, dtype=int)
    J = T[:, c, np.roll(c, -1)].sum(axis=1)
    return float(a @ J - b @ np.abs(J))


class _Search:
    def __init__(self, T: np.ndarray, a: np.ndarray, b: np.ndarray):  # noqa: N803
        self.T = T
        self.a = a
        self.b = b
        self.k = T.shape[1]

        self.terms = [(n, float(a[n]), float(b[n])) for n in range(len(a)) if a[n] or b[n]]

    def cost(self, J: np.ndarray) -> np.ndarray:  # noqa: N803
        """Cost of sums J, shape (axes, ...) -> (...)."""
        v = np.zeros(J.shape[1:])
        for n, wa, wb in self.terms:
            if wa:
                v = v + wa * J[n]
            if wb:
                v = v - wb * np.abs(J[n])
        return v

    def outside(self, c: np.ndarray) -> np.ndarray:
        on = np.zeros(self.k, dtype=bool)
        on[c] = True
        return np.flatnonzero(~on)

    def sums(self, c: np.ndarray) -> np.ndarray:
        return self.T[:, c, np.roll(c, -1)].sum(axis=1)

    def moves(self, c: np.ndarray, J: np.ndarray):  # noqa: N803
        """Every move of the neighbourhood as (gain array, builder): builder(index) is
        the circuit after the move with that index into the gain array."""
        base = float(self.cost(J))
        for dJ, build in self._deltas(c):
            yield self.cost(J.reshape((len(J),) + (1,) * (dJ.ndim - 1)) + dJ) - base, build

    def best_move(self, c: np.ndarray, J: np.ndarray):  # noqa: N803
        """The move of largest gain (above IMPROVE_TOL; the first of equal gains, in the
        order of ``moves``) and the circuit after it, or (IMPROVE_TOL, None). Every
        move's change of J is scored in one evaluation of the cost: at K = 16 the
        search spends most of its time in numpy's per-call overhead, not in the
        arithmetic."""
        if len(c) > CONCAT_MAX_N:  # large arrays: one block at a time stays in cache
            best_gain, best = IMPROVE_TOL, None
            for gain, build in self.moves(c, J):
                idx = np.unravel_index(int(np.argmax(gain)), gain.shape)
                if gain[idx] > best_gain:
                    best_gain, best = float(gain[idx]), (build, idx)
            return best_gain, None if best is None else best[0](best[1])
        blocks = list(self._deltas(c))
        if not blocks:  # two states and nothing outside: no move
            return IMPROVE_TOL, None
        axes = len(J)
        flat = np.concatenate([dJ.reshape(axes, -1) for dJ, _ in blocks], axis=1)
        gain = self.cost(J[:, None] + flat) - float(self.cost(J))
        m = int(np.argmax(gain))
        best_gain = float(gain[m])
        if not best_gain > IMPROVE_TOL:
            return IMPROVE_TOL, None
        for dJ, build in blocks:
            size = dJ[0].size
            if m < size:
                return best_gain, build(np.unravel_index(m, dJ.shape[1:]))
            m -= size
        raise AssertionError("unreachable: m indexes the concatenation")

    def _deltas(self, c: np.ndarray):
        """(dJ, builder) per kind of move: dJ (axes, ...) is the change of J for every
        candidate, in the order insert, remove, replace, Or-opt, 2-opt."""
        T = self.T
        n = len(c)
        pos = np.arange(n)
        pv, nx = c[(pos - 1) % n], c[(pos + 1) % n]
        out = self.outside(c)
        here = T[:, c, nx]  # each state's arc to its successor
        if len(out):  # insert out[q] after c[p]
            dJ = T[:, c[:, None], out[None, :]] + T[:, out[None, :], nx[:, None]] - \
                here[:, :, None]
            yield dJ, lambda idx: np.insert(c, idx[0] + 1, out[idx[1]])
        into = T[:, pv, c]  # each state's arc from its predecessor
        if n > 2:
            yield T[:, pv, nx] - into - here, lambda idx: np.delete(c, idx[0])
        if len(out):  # replace c[p] by out[q]
            dJ = (T[:, pv[:, None], out[None, :]] + T[:, out[None, :], nx[:, None]]
                  - (into + here)[:, :, None])

            def build(idx):
                new = c.copy()
                new[idx[0]] = out[idx[1]]
                return new

            yield dJ, build
        yield from self._oropt(c)
        yield from self._two_opt(c)

    def _oropt(self, c):
        n = len(c)
        T = self.T
        d = np.concatenate([c, c, c])
        i = np.arange(n) + n  # run d[i .. i+s-1], rest of the circuit d[i+s .. i+n-1]
        pv = d[i - 1]
        for s in (1, 2, 3):
            if n < s + 2:
                break
            first, last = d[i], d[i + s - 1]
            nx = d[i + s]
            # insert between rest positions q, q+1 (q = i+s .. i+n-2), i.e. not at the gap
            q = i[:, None] + s + np.arange(n - s - 1)[None, :]
            u, w = d[q], d[q + 1]
            close = T[:, pv, nx] - T[:, pv, first] - T[:, last, nx]
            keep = close[:, :, None] - T[:, u, w]
            yield (keep + T[:, u, first[:, None]] + T[:, last[:, None], w],
                   self._or_builder(d, i, n, s, False))
            if s > 1:  # the run reversed: its inner arcs flip
                fwd = sum(T[:, d[i + t], d[i + t + 1]] for t in range(s - 1))
                bwd = sum(T[:, d[i + t + 1], d[i + t]] for t in range(s - 1))
                yield (keep + T[:, u, last[:, None]] + T[:, first[:, None], w]
                       + (bwd - fwd)[:, :, None], self._or_builder(d, i, n, s, True))

    @staticmethod
    def _or_builder(d, i, n, s, rev):
        def build(idx):
            p, qq = idx
            run = d[i[p]: i[p] + s]
            rest = d[i[p] + s: i[p] + n]
            cut = qq + 1  # insert after rest[qq]
            return np.concatenate([rest[:cut], run[::-1] if rev else run, rest[cut:]])
        return build

    def _two_opt(self, c):
        n = len(c)
        if n < 3:
            return
        T = self.T
        d = np.concatenate([c, c])
        zero = np.zeros((len(T), 1))
        F = np.concatenate([zero, np.cumsum(T[:, d[:-1], d[1:]], axis=1)], axis=1)
        B = np.concatenate([zero, np.cumsum(T[:, d[1:], d[:-1]], axis=1)], axis=1)
        i = np.arange(1, n + 1)[:, None]  # reverse d[i .. j], j = i+1 .. i+n-2
        j = i + np.arange(1, n - 1)[None, :]
        old = T[:, d[i - 1], d[i]] + (F[:, j] - F[:, i]) + T[:, d[j], d[j + 1]]
        new = T[:, d[i - 1], d[j]] + (B[:, j] - B[:, i]) + T[:, d[i], d[j + 1]]

        def build(idx):
            ii, jj = int(i[idx[0], 0]), int(j[idx])
            seq = d[ii - 1: ii - 1 + n]  # starts at d[i-1], the run is seq[1 .. jj-ii+1]
            return np.concatenate([seq[:1], seq[1: jj - ii + 2][::-1], seq[jj - ii + 2:]])

        yield new - old, build

    def local_search(self, c: np.ndarray, max_moves: int,
                     deadline: float | None = None) -> np.ndarray:
        J = self.sums(c)
        for _ in range(max_moves):
            if deadline is not None and time.perf_counter() > deadline:
                break
            gain, new = self.best_move(c, J)
            if new is None:
                break
            c = new
            J = self.sums(c)
        return c

    def kick(self, c: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        n = len(c)
        kind = int(rng.integers(3))
        if kind == 0 and n >= 8:  # double bridge
            p = np.sort(rng.choice(np.arange(1, n), size=3, replace=False))
            return np.concatenate([c[:p[0]], c[p[2]:], c[p[1]:p[2]], c[p[0]:p[1]]])
        if kind == 1 and n >= 4:  # drop a few states
            drop = rng.choice(n, size=min(n - 2, int(rng.integers(1, 4))), replace=False)
            return np.delete(c, drop)
        if n >= 3:  # reverse a random run
            i, j = np.sort(rng.choice(n, size=2, replace=False))
            out = c.copy()
            out[i: j + 1] = out[i: j + 1][::-1]
            return out
        return c


def _patch(w: np.ndarray, succ: np.ndarray) -> np.ndarray:
    """One circuit from a cycle cover (succ[i] = i: state i left out) by Karp patching:
    merge the two cycles whose exchange of one arc each loses the least weight."""
    k = len(succ)
    seen = np.zeros(k, dtype=bool)
    cycles = []
    for s in range(k):
        if seen[s] or succ[s] == s:
            continue
        cyc, u = [], s
        while not seen[u]:
            seen[u] = True
            cyc.append(u)
            u = int(succ[u])
        cycles.append(np.array(cyc))
    if not cycles:
        return np.array([], dtype=int)
    while len(cycles) > 1:
        best = None
        for x in range(len(cycles)):
            for y in range(x + 1, len(cycles)):
                a, b = cycles[x], cycles[y]
                an, bn = np.roll(a, -1), np.roll(b, -1)
                # drop a->an and b->bn, add a->bn and b->an
                d = (w[a[:, None], bn[None, :]] + w[b[None, :], an[:, None]]
                     - w[a, an][:, None] - w[b, bn][None, :])
                p, q = np.unravel_index(int(np.argmax(d)), d.shape)
                if best is None or d[p, q] > best[0]:
                    best = (d[p, q], x, y, p, q)
        _, x, y, p, q = best
        a, b = cycles[x], cycles[y]
        merged = np.concatenate([a[: p + 1], np.roll(b, -(q + 1)), a[p + 1:]])
        cycles = [c for n, c in enumerate(cycles) if n not in (x, y)] + [merged]
    return cycles[0]


def _assignment_starts(T: np.ndarray, a: np.ndarray, b: np.ndarray, grid: int,  # noqa: N803
                       deadline: float | None = None):
    """Circuits from max-weight cycle covers of linear weights a·T - (lam*b)·T, lam on a
    grid in [-1, 1] per penalised axis (|J_L| = max over |lam| <= 1 of lam·J_L). Equal
    weight matrices are patched once (an axis of zeros makes its multipliers alike);
    past ``deadline`` no more than the first."""
    from scipy.optimize import linear_sum_assignment

    pen = [n for n in range(len(b)) if b[n] > 0]
    lams = np.linspace(-1.0, 1.0, grid)
    out: list[np.ndarray] = []
    done: set[bytes] = set()
    for combo in np.array(np.meshgrid(*([lams] * len(pen)))).reshape(len(pen), -1).T \
            if pen else [np.zeros(0)]:
        if out and deadline is not None and time.perf_counter() > deadline:
            break
        coef = a.copy()
        for n, lam in zip(pen, combo, strict=True):
            coef[n] -= lam * b[n]
        w = np.tensordot(coef, T, 1)
        np.fill_diagonal(w, 0.0)  # a self-loop leaves the state out
        if w.tobytes() in done:
            continue
        done.add(w.tobytes())
        _, succ = linear_sum_assignment(w, maximize=True)
        c = _patch(w, succ)
        if len(c) >= 2:
            out.append(c)
    return out


def native_effort(k: int) -> tuple[int, int]:
    """(starts, rounds) of the C search at K states: NATIVE_STARTS starts of
    NATIVE_ROUNDS kicks at K <= 16, fewer kicks above (a kick's search grows about as
    K²: 0.11 s in all at K = 16, 0.13 s at K = 32, 0.2 s at K = 64)."""
    rounds = int(NATIVE_ROUNDS * min(1.0, (16 / k) ** 2))
    return NATIVE_STARTS, max(NATIVE_MIN_ROUNDS, rounds)


def best_circuit(T: np.ndarray, a, b, seed: int = 0, rounds: int | None = None,  # noqa: N803
                 starts: int | None = None, grid: int = 5,
                 deadline: float | None = None,
                 use_native: bool | None = None) -> tuple[tuple[int, ...], float, list]:
    """A good circuit (canonical rotation), its cost a·J - b·|J|, and every other
    circuit of that cost the search came across (canonical, best first by the tie-break).

    ``T``: (3, K, K) rewards (diagonal ignored). Starts: the best circuit patched from
    max-weight cycle covers of the linearised costs (``grid`` multipliers per penalised
    axis), then ``starts - 1`` random permutations; each start gets ``rounds`` kicks.
    Past ``deadline`` (``time.perf_counter``) no more moves, kicks or starts: the
    patched cycle covers are the answer then (K = 64 with x = 1 on every arc, the 25
    starts' local searches alone took 10 s).

    The search runs in C (``host.gaits.native``) when its library is built
    (``use_native`` None: then; True: it must be), with ``native_effort(K)`` unless
    rounds and starts are given; else in numpy, 2 starts of 40 kicks by default. Same
    moves, same local optima; the C kicks draw from another generator."""
    T = np.asarray(T, dtype=float)
    k = T.shape[1]
    if k < 2:
        raise ValueError("a circuit needs at least two states")
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if use_native is None:
        use_native = USE_NATIVE and native.available(k)
    if use_native:
        n_starts, n_rounds = native_effort(k)
        covers = _assignment_starts(T, a, b, grid, deadline)
        budget = None if deadline is None else deadline - time.perf_counter()
        pool_c, best_v, _ = native.iterated_search(
            T, a, b, covers, n_starts if starts is None else starts,
            n_rounds if rounds is None else rounds, 8 * k, seed, budget)
        ranked = sorted(pool_c, key=lambda c: (len(c), c))
        return ranked[0], best_v, ranked
    rounds = 40 if rounds is None else rounds
    starts = 2 if starts is None else starts
    s = _Search(T, a, b)
    rng = np.random.default_rng(seed)
    max_moves = 8 * k
    best_v = -np.inf
    pool: set[tuple[int, ...]] = set()

    def seen(c: np.ndarray) -> float:
        nonlocal best_v
        v = circuit_cost(T, a, b, c)
        tol = IMPROVE_TOL * max(1.0, abs(best_v)) if np.isfinite(best_v) else 0.0
        if v > best_v + tol:
            best_v = v
            pool.clear()
        if v >= best_v - tol:
            pool.add(canonical(c))
        return v

    # the best covers are searched first (under a deadline, only they may be searched);
    # cands stays in grid order, which decides among equal costs below
    covers = _assignment_starts(T, a, b, grid, deadline)
    cands = list(covers)
    for n in sorted(range(len(covers)), key=lambda n: -circuit_cost(T, a, b, covers[n])):
        cands[n] = s.local_search(covers[n], max_moves, deadline)
    if not cands:  # every cycle cover was all self-loops
        cands = [s.local_search(rng.permutation(k), max_moves, deadline)]
    for c in cands:
        seen(c)
    cands.sort(key=lambda c: -circuit_cost(T, a, b, c))
    for start in range(starts):
        if deadline is not None and time.perf_counter() > deadline:
            break
        c = cands[start] if start < min(len(cands), starts - 1) else \
            s.local_search(rng.permutation(k), max_moves)
        cur_v = seen(c)
        for _ in range(rounds):
            if deadline is not None and time.perf_counter() > deadline:
                break
            cand = s.local_search(s.kick(c, rng), max_moves)
            v = seen(cand)
            if v >= cur_v - IMPROVE_TOL * max(1.0, abs(cur_v)):
                c, cur_v = cand, v  # equal costs too: drift along a plateau
    ranked = sorted(pool, key=lambda c: (len(c), c))
    return ranked[0], float(best_v), ranked


def circuit_rate(T: np.ndarray, a, b, D: np.ndarray, cycle) -> float:  # noqa: N803
    """Cost per second of one circuit: cost(J) / the sum of its transitions' times D."""
    c = np.asarray(cycle, dtype=int)
    return circuit_cost(T, a, b, c) / float(D[c, np.roll(c, -1)].sum())


def _short_cycles(T: np.ndarray, a, b, D: np.ndarray, n: int) -> list[np.ndarray]:  # noqa: N803
    """The n best circuits of two and, up to SHORT3_MAX_K, three states by rate (all of
    them scored: K^3 candidates, 8 MB of indices at K = 64)."""
    k = T.shape[1]
    i, j = np.triu_indices(k, 1)
    out = [(np.stack([i, j], axis=1), T[:, i, j] + T[:, j, i], D[i, j] + D[j, i])]
    if 3 <= k <= SHORT3_MAX_K:
        g = np.array(np.meshgrid(np.arange(k), np.arange(k), np.arange(k), indexing="ij"))
        g = g.reshape(3, -1)
        g = g[:, (g[0] < g[1]) & (g[0] < g[2]) & (g[1] != g[2])]  # smallest state first
        x, y, z = g
        out.append((g.T, T[:, x, y] + T[:, y, z] + T[:, z, x], D[x, y] + D[y, z] + D[z, x]))
    cyc = np.concatenate([np.pad(c, ((0, 0), (0, 3 - c.shape[1])), constant_values=-1)
                          for c, _, _ in out])
    J = np.concatenate([j for _, j, _ in out], axis=1)
    rate = (a @ J - b @ np.abs(J)) / np.concatenate([d for _, _, d in out])
    top = np.argsort(-rate)[:n]
    return [cyc[t][cyc[t] >= 0] for t in top]


def best_ratio_circuits(T: np.ndarray, a, b, D: np.ndarray,  # noqa: N803
                        deadline: float, starts: int = 8, seed: int = 0,
                        use_native: bool | None = None) -> list[tuple[int, ...]]:
    """Good circuits for the rate cost(J) / D (--per-second), best rate first.

    Dinkelbach on the local search above: every circuit is improved on cost(J) - lam·D
    (the cycle time as a fourth axis, weight -lam), lam the best rate so far and updated
    after every search. Starts: the best circuits of two and three states by rate (all
    scored), then cycle covers of cost(J) - lam·D (patched, as for the plain cost),
    built again while lam grows; then kicks from the best until the time is up. Every
    circuit met on the way is returned (canonical), so that a caller with more
    constraints can take the first it allows. Up to ``deadline``
    (``time.perf_counter``): past it, every search stops at its next move. Measured
    (random [-10, 10] with durations): K = 256 took 41.6 s against a 4.3 s budget before
    the searches and the cycle covers checked it; now 4.3 s, and 105 MB at most. The
    local searches run in C when the library is built (``use_native`` as for
    ``best_circuit``), the kicks and lam here."""
    T = np.asarray(T, dtype=float)
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    D = np.asarray(D, dtype=float)
    k = T.shape[1]
    if k < 2:
        raise ValueError("a circuit needs at least two states")
    T4 = np.concatenate([T, D[None]])
    b4 = np.append(b, 0.0)
    rng = np.random.default_rng(seed)
    found: set[tuple[int, ...]] = set()
    cands = _short_cycles(T, a, b, D, starts)
    lam = max(circuit_rate(T, a, b, D, c) for c in cands)
    max_moves = 8 * k

    fast = use_native if use_native is not None else USE_NATIVE and native.available(k, 4)

    def search(c: np.ndarray) -> np.ndarray:
        nonlocal lam
        a4 = np.append(a, -lam)
        if fast:
            c = native.local_search(T4, a4, b4, c, max_moves, deadline - time.perf_counter())
        else:
            c = _Search(T4, a4, b4).local_search(c, max_moves, deadline)
        found.add(canonical(c))
        lam = max(lam, circuit_rate(T, a, b, D, c))
        return c

    cands = [search(c) for c in cands]
    for _ in range(16):  # cycle covers of cost - lam·D, searched, until lam stops growing
        if time.perf_counter() >= deadline:
            break
        before = lam
        a4 = np.append(a, -lam)
        cands += [search(c) for c in _assignment_starts(T4, a4, b4, grid=3)]
        if lam <= before + IMPROVE_TOL * max(1.0, abs(before)) or \
                time.perf_counter() >= deadline:
            break
    best = max(cands, key=lambda c: circuit_rate(T, a, b, D, c))
    while time.perf_counter() < deadline:  # kicks from the best
        c2 = search(_Search(T4, np.append(a, -lam), b4).kick(best, rng))
        if circuit_rate(T, a, b, D, c2) >= circuit_rate(T, a, b, D, best):
            best = c2
    return sorted(found, key=lambda c: (-circuit_rate(T, a, b, D, c), len(c), c))


__all__ = ["best_circuit", "best_ratio_circuits", "circuit_cost", "circuit_rate"]
