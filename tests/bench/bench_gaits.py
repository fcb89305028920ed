"""Gait optimiser figures (issues #6 and #7).

* optimise K = 4 and K = 8 against the plain networkx enumerate-and-score loop;
* the exact searches at K = 16, 32, 64 (random integer matrices in [-10, 10]): the
  branch and bound (host.gaits.bnb, what ``auto`` runs) next to the MILP and a
  straightforward rooted-MTZ model in HiGHS, all measured here in this run, the MILP
  above K = 16 also with one worker (no second core for its side-by-side questions);
  the two exact methods must return the same gait (both proven, or `make bench` fails);
  a speed goal missed is marked MISSED in its row;
* --top 5 at K = 32 and 64, branch and bound against the MILP;
* real-valued rewards like learned means (the M-limb generator) at K = 32 and 64: the
  branch and bound, the MILP with and without the non-integral levels;
* --risk and --max-std, --per-second: the branch and bound next to the MILP.

Adaptive learning is in bench_adaptive.py.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from contextlib import contextmanager

import networkx as nx

from host.gaits import milp, optimize, ratio
from host.gaits.baseline import solve_mtz
from host.gaits.circuits import circuits
from host.gaits.objective import Objective, build_problem
from host.gaits.tasks import TASKS
from host.synthetic import limb_rewards, random_rewards
from tests.bench.checks import check, goal

BASELINE_LIMIT = {16: 30.0, 32: 45.0, 64: 60.0}


def _networkx_loop(r) -> float:
    """The plain way: networkx simple_cycles and a Python loop scoring each circuit."""
    k = r.K
    g = nx.complete_graph(k, create_using=nx.DiGraph)
    g.add_edges_from((i, i) for i in range(k))
    best = 0.0
    for c in nx.simple_cycles(g):
        if len(c) < 2:
            continue
        arcs = list(zip(c, c[1:] + c[:1], strict=True))
        jx = sum(r.T["Tx"][i, j] for i, j in arcs)
        jy = sum(r.T["Ty"][i, j] for i, j in arcs)
        jt = sum(r.T["Ttheta"][i, j] for i, j in arcs)
        best = max(best, jx - abs(jy) - abs(jt))
    return best


def _timed(fn, repeat: int = 1) -> tuple[float, object]:
    t0 = time.perf_counter()
    for _ in range(repeat):
        out = fn()
    return (time.perf_counter() - t0) / repeat, out


def _enumeration_rows() -> list[tuple[str, str, str]]:
    rows = []
    for m in (2, 3):
        r = random_rewards(m, 2, seed=1)
        k = r.K
        circuits.cache_clear()
        cold, res = _timed(lambda r=r: optimize(r, "translate+x", method="enumerate"))
        warm, _ = _timed(lambda r=r: optimize(r, "translate+x", method="enumerate"), 5)
        plain, best = _timed(lambda r=r: _networkx_loop(r), 3 if k == 4 else 1)
        bad = check(abs(best - max(res.best.cost, 0.0)) < 1e-9,
                    f"K={k}: enumerate's cost {res.best.cost:g}, networkx loop's {best:g}")
        rows.append((f"optimize K={k} translate+x (enumerate)",
                     f"{warm * 1e3:.2f} ms warm, {cold * 1e3:.1f} ms cold",
                     f"networkx simple_cycles + Python scoring loop, measured here: "
                     f"{plain * 1e3:.1f} ms{bad}"))
    return rows


GOAL_S = {16: 1.0, 32: 5.0, 64: 30.0}  # issue #7


@contextmanager
def one_worker() -> Iterator[None]:
    """The MILP's questions one at a time (no forked second worker)."""
    old = os.environ.get("MANDUCA_SOLVE_WORKERS")
    os.environ["MANDUCA_SOLVE_WORKERS"] = "1"
    try:
        yield
    finally:
        if old is None:
            del os.environ["MANDUCA_SOLVE_WORKERS"]
        else:
            os.environ["MANDUCA_SOLVE_WORKERS"] = old


def _baseline(p, k: int) -> str:
    cyc, ok, bt, bval = solve_mtz(p, BASELINE_LIMIT[k])
    if ok:
        return f"rooted MTZ HiGHS (no tie-break): {bt:.2f} s, cost {bval:g}"
    return (f"rooted MTZ HiGHS: not proven in {BASELINE_LIMIT[k]:.0f} s"
            + (f" (best {bval:g})" if bval is not None else ""))


def _heuristic_rows() -> list[tuple[str, str, str]]:
    """The MILP's incumbent search in C (host.gaits.native) against its numpy reference
    (the same moves; host.gaits.heuristic), each at its default effort; at K = 16 also
    the whole MILP with each, since there the search is a share of the solve."""
    from host.gaits import heuristic

    rows = []
    t = TASKS["translate+x"]
    for m, seeds in ((4, (0, 1, 2, 3)), (5, (0,)), (6, (0,))):
        for seed in seeds:
            r = random_rewards(m, 2, seed=seed)
            T = [r.T[n] for n in ("Tx", "Ty", "Ttheta")]
            tc, (_, cc, _) = _timed(lambda T=T: heuristic.best_circuit(T, t.a, t.b,
                                                                       use_native=True))
            tn, (_, cn, _) = _timed(lambda T=T: heuristic.best_circuit(T, t.a, t.b,
                                                                       use_native=False))
            ts, _ = _timed(lambda T=T: heuristic.best_circuit(T, t.a, t.b, rounds=40,
                                                              starts=2, use_native=True))
            s, n = heuristic.native_effort(r.K)
            rows.append((f"incumbent search K={r.K} seed {seed}",
                         f"C, {s} x {n} kicks: {tc:.3f} s, cost {cc:g}; "
                         f"C, 2 x 40 kicks: {ts:.3f} s",
                         f"numpy, 2 x 40 kicks: {tn:.3f} s (x{tn / ts:.0f} the C time), "
                         f"cost {cn:g}"))
    for seed in (0, 1, 2, 3):
        r = random_rewards(4, 2, seed=seed)
        both = []
        for use in (True, False):
            heuristic.USE_NATIVE = use
            try:
                both.append(min(_timed(lambda r=r: optimize(r, "translate+x", top=1,
                                                            method="milp"))[0]
                                for _ in range(3)))
            finally:
                heuristic.USE_NATIVE = True
        rows.append((f"MILP K=16 seed {seed}, incumbent search in C",
                     f"{both[0]:.2f} s (min of 3)", f"numpy search: {both[1]:.2f} s"))
    return rows


def _best_of(repeat: int, r, method: str):
    """The fastest of ``repeat`` top-1 solves, when its cost was proven, and its answer."""
    times, cost_times = [], []
    for _ in range(repeat):
        t, res = _timed(lambda: optimize(r, "translate+x", top=1, method=method,
                                         time_limit=300))
        times.append(t)
        cost_times.append(res.stats.get("cost_seconds") or t)
    return min(times), min(cost_times), res


def _milp_rows() -> list[tuple[str, str, str]]:
    """Issue #7's goal: K = 16 < 1 s, K = 32 < 5 s, K = 64 < 30 s, proven optimal, each
    next to the rooted-MTZ baseline measured in the same run. Seed 0 is the goal's
    instance; seeds 1-3 show the spread (at K = 32 and 64 without the slow baseline; at K =
    64 with a 300 s limit, seed 3 being the slowest seen)."""
    rows = []
    for m, seeds, repeat in ((4, (0, 1, 2, 3), 3), (5, (0, 1, 2, 3), 1), (6, (0, 1, 2, 3), 1)):
        for seed in seeds:
            r = random_rewards(m, 2, seed=seed)
            k = r.K
            b_time, b_cost, rb = _best_of(repeat, r, "bnb")
            m_time, m_cost, res = _best_of(repeat, r, "milp")
            p = build_problem(r, Objective(TASKS["translate+x"]))
            base = _baseline(p, k) if seed == 0 or k == 16 else "(baseline: seed 0 only)"
            if k > milp.LEX_MAX_K:  # the second core's share (host.gaits.parallel)
                with one_worker():
                    t1, res1 = _timed(lambda r=r: optimize(r, "translate+x", top=1,
                                                           method="milp", time_limit=300))
                base += check(res1.best.states == res.best.states or not res1.optimal,
                              f"K={k} seed {seed}: the MILP with one worker gave "
                              f"{res1.best.states}, with two {res.best.states}")
                base += (f"; one worker (MANDUCA_SOLVE_WORKERS=1): {t1:.2f} s, phase one "
                         f"narrowed: {res1.stats.get('narrowing', 'none')}")
            agree = "the same gait" if rb.best.indices == res.best.indices or not \
                (rb.optimal and res.optimal) else "A DIFFERENT GAIT"
            agree += check(agree == "the same gait",
                           f"K={k} seed {seed}: branch and bound {rb.best.states}, MILP "
                           f"{res.best.states}, both proven")
            state = "proven optimal" if rb.optimal else f"gap {rb.gap}"
            mstate = "proven" if res.optimal else f"gap {res.gap}"
            best = f"min of {repeat}" if repeat > 1 else "one run"
            rows.append((f"exact K={k} seed {seed} random [-10,10] translate+x",
                         f"branch and bound {b_time:.2f} s ({best}), {state} with "
                         f"the enumeration's tie-break (the cost at {b_cost:.2f} s), "
                         f"{rb.stats.get('nodes', 0):,} nodes, {rb.stats.get('searches')} "
                         f"searches; cost {rb.best.cost:g}, {len(rb.best.states)} states",
                         f"MILP {m_time:.2f} s ({mstate}, the cost at "
                         f"{m_cost:.2f} s, {agree}); {base}; "
                         + goal(rb.optimal and b_time <= GOAL_S[k],
                                f"goal {GOAL_S[k]:g} s proven (branch and bound)")))
    return rows


def _top_rows() -> list[tuple[str, str, str]]:
    """--top 5, the CLI's default, at K = 32 (seeds 0-3; the MILP on seed 0) and 64."""
    rows = []
    for m, seed, with_milp in ((5, 0, True), (5, 1, False), (5, 2, False), (5, 3, False),
                               (6, 0, False)):
        r = random_rewards(m, 2, seed=seed)
        t, rb = _timed(lambda r=r: optimize(r, "translate+x", top=5, method="bnb",
                                            time_limit=600))
        t1, _ = _timed(lambda r=r: optimize(r, "translate+x", top=1, method="bnb",
                                            time_limit=600))
        other = f"--top 1: {t1:.2f} s"
        if with_milp:
            tm, rm = _timed(lambda r=r: optimize(r, "translate+x", top=5, method="milp",
                                                 time_limit=600))
            same = [g.indices for g in rm.ranked] == [g.indices for g in rb.ranked]
            other += (f"; MILP --top 5: {tm:.2f} s (x{tm / t:.0f}), "
                      f"{'the same five' if same else 'OTHER GAITS'}")
            other += check(same or not (rb.optimal and rm.optimal),
                           f"K={r.K} seed {seed} --top 5: the exact methods ranked other gaits")
        rows.append((f"bnb K={r.K} seed {seed} --top 5",
                     f"{t:.2f} s, {'proven' if rb.optimal else 'not proven'}, costs "
                     f"{', '.join(f'{g.cost:g}' for g in rb.ranked)}", other))
    return rows


def _real_rows() -> list[tuple[str, str, str]]:
    """Learned rewards are means, real numbers: the M-limb generator (host.synthetic.
    limb_rewards), K = 32 and 64, seeds 0-1, with the non-integral levels
    (host.gaits.narrowing) against the same MILP without them, both in this run."""
    from host.gaits import narrowing

    rows = []
    for m, seed in ((5, 0), (5, 1), (6, 0), (6, 1)):
        r = limb_rewards(m, 2, seed=seed)
        tb, rb = _timed(lambda r=r: optimize(r, "translate+x", top=1, method="bnb",
                                             time_limit=300))
        t, res = _timed(lambda r=r: optimize(r, "translate+x", top=1, method="milp",
                                             time_limit=300))
        bad = check(rb.best.indices == res.best.indices or not (rb.optimal and res.optimal),
                    f"K={r.K} M-limb seed {seed}: branch and bound {rb.best.states}, MILP "
                    f"{res.best.states}, both proven")
        narrowing.REAL_LEVELS = False
        try:
            tp, plain = _timed(lambda r=r: optimize(r, "translate+x", top=1, method="milp",
                                                    time_limit=300))
        finally:
            narrowing.REAL_LEVELS = True
        bad += check(plain.best.states == res.best.states or not plain.optimal,
                     f"K={r.K} M-limb seed {seed}: the MILP without the levels gave "
                     f"{plain.best.states}, with them {res.best.states}")
        state = "proven optimal" if res.optimal else f"gap {res.gap}"
        rows.append((f"exact K={r.K} seed {seed} M-limb real-valued translate+x",
                     f"branch and bound {tb:.2f} s, "
                     f"{'proven optimal' if rb.optimal else 'not proven'}, cost "
                     f"{rb.best.cost:.6g}",
                     f"MILP {t:.2f} s ({state}, {res.stats.get('level_solves', 0)} level "
                     f"solves), without the levels: {tp:.2f} s; "
                     + goal(rb.optimal and tb <= GOAL_S[r.K],
                            f"goal {GOAL_S[r.K]:g} s proven (branch and bound)") + bad))
        if r.K == 64 and seed == 0:  # the CLI's default --top 5 (auto: bnb)
            tb5, rb5 = _timed(lambda r=r: optimize(r, "translate+x", top=5, method="bnb",
                                                   time_limit=600))
            t5, res5 = _timed(lambda r=r: optimize(r, "translate+x", top=5, method="milp",
                                                   time_limit=600))
            same = [g.indices for g in rb5.ranked] == [g.indices for g in res5.ranked]
            rows.append(("  the same, --top 5 (the CLI default), bnb",
                         f"{tb5:.2f} s, costs {', '.join(f'{g.cost:.6g}' for g in rb5.ranked)}"
                         f"{'' if rb5.optimal else ' (not proven)'}",
                         f"MILP --top 5: {t5:.2f} s{'' if res5.optimal else ' (not proven)'}, "
                         f"{'the same five' if same else 'OTHER GAITS'}; bnb --top 1: "
                         f"{tb:.2f} s"
                         + check(same or not (rb5.optimal and res5.optimal),
                                 "K=64 M-limb seed 0 --top 5: the exact methods ranked "
                                 "other gaits")))
    return rows


def _risk_rows() -> list[tuple[str, str, str]]:
    """--risk 1 (mean - std) at K = 16 and 32 and --max-std 15 at K = 32: the branch and
    bound (what auto runs) next to the MILP, both in this run, on the same instances;
    they must return the same value. --risk 1 at K = 64 on the branch and bound alone."""
    rows = []
    cases = [(4, 0, {"risk": 1.0}), (4, 1, {"risk": 1.0}), (5, 0, {"risk": 1.0}),
             (5, 1, {"risk": 1.0}), (5, 0, {"max_std": 15.0}), (5, 1, {"max_std": 15.0})]
    for m, seed, kw in cases:
        r = random_rewards(m, 2, seed=seed, with_std=True)
        tb, b = _timed(lambda r=r, kw=kw: optimize(r, "translate+x", top=1, method="bnb",
                                                   time_limit=300, **kw))
        tm, ml = _timed(lambda r=r, kw=kw: optimize(r, "translate+x", top=1, method="milp",
                                                    time_limit=300, **kw))
        same = abs(b.best.cost - ml.best.cost) <= 1e-7 * max(1.0, abs(b.best.cost))
        bad = check(same or not (b.optimal and ml.optimal),
                    f"K={2 ** m} seed {seed} {kw}: branch and bound {b.best.cost:.9g}, MILP "
                    f"{ml.best.cost:.9g}, both proven")
        opt = " ".join(f"--{k.replace('_', '-')} {v:g}" for k, v in kw.items())
        rows.append((f"K={2 ** m} seed {seed} random [-10,10] {opt}, bnb",
                     f"{tb:.2f} s, {'proven optimal' if b.optimal else 'not proven'}, "
                     f"value {b.best.cost:.6g} (std {b.best.std:.3g})",
                     f"MILP: {tm:.2f} s{'' if ml.optimal else ' (not proven)'} "
                     f"(x{tm / tb:.1f}), {'the same value' if same else 'ANOTHER VALUE'}{bad}"))
    r = random_rewards(6, 2, seed=0, with_std=True)
    tb, b = _timed(lambda: optimize(r, "translate+x", top=1, method="bnb", risk=1.0,
                                    time_limit=300))
    rows.append(("K=64 seed 0 random [-10,10] --risk 1, bnb",
                 f"{tb:.2f} s, {'proven optimal' if b.optimal else 'not proven'}, value "
                 f"{b.best.cost:.6g}", "the MILP: not run (K = 32 already takes it 10-60 s)"))
    return rows


def _per_second_rows() -> list[tuple[str, str, str]]:
    """--per-second (Dinkelbach) at K = 16 and 32, next to the same instance in this run
    without the heuristic start and the merged proof (``ratio.RATIO_MERGED`` off: the
    best-cost circuit's rate first, the tie search apart) and the plain cost's solve."""
    rows = []
    for m, seed in ((4, 0), (5, 0)):
        r = random_rewards(m, 2, seed=seed, with_durations=True)

        def solve(r=r):
            return optimize(r, "translate+x", top=1, method="milp", per_second=True,
                            time_limit=300)

        t, res = _timed(solve)
        ratio.RATIO_MERGED = False
        try:
            tb, base = _timed(solve)
        finally:
            ratio.RATIO_MERGED = True
        tc, _ = _timed(lambda r=r: optimize(r, "translate+x", top=1, method="milp",
                                            time_limit=300))
        tn, rn = _timed(lambda r=r: optimize(r, "translate+x", top=1, method="bnb",
                                             per_second=True, time_limit=300))
        state = "proven optimal" if res.optimal else f"gap {res.gap}"
        same = "same gait" if base.best.states == res.best.states else "A DIFFERENT GAIT"
        agree = "the same gait" if rn.best.states == res.best.states else "A DIFFERENT GAIT"
        agree += check(rn.best.states == res.best.states or not (rn.optimal and res.optimal),
                       f"K={r.K} seed {seed} --per-second: branch and bound {rn.best.states}, "
                       f"MILP {res.best.states}, both proven")
        same += check(base.best.states == res.best.states or not (base.optimal and res.optimal),
                      f"K={r.K} seed {seed} --per-second: the MILP's two starts disagree")
        rows.append((f"exact K={r.K} seed {seed} random [-10,10] --per-second",
                     f"branch and bound {tn:.2f} s, "
                     f"{'proven optimal' if rn.optimal else 'not proven'}, "
                     f"{rn.stats.get('dinkelbach_steps')} searches, {agree}",
                     f"MILP {t:.2f} s ({state}, {res.best.cost:.6g} per s, "
                     f"{res.stats.get('solves')} solves); its lam = 0 start, tie search "
                     f"apart: {tb:.2f} s ({base.stats.get('solves')} solves, {same}); the "
                     f"cost alone: {tc:.2f} s"))
    return rows


def run() -> list[tuple[str, str, str]]:
    return (_enumeration_rows() + _heuristic_rows() + _milp_rows() + _top_rows() + _real_rows()
            + _risk_rows() + _per_second_rows())


if __name__ == "__main__":
    for row in run():
        print(" | ".join(row))
