"""--per-second, --risk, --max-std, SE(2) re-ranking and --top, on every solver (the
enumeration, the MILP and the branch and bound)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from host.errors import UsageError
from host.gaits import optimize
from host.gaits.circuits import arcs_of, circuits
from host.gaits.se2 import compose
from host.rewards import Rewards
from host.states import all_states
from host.synthetic import paper_rewards, random_rewards


def all_gaits(r, fn):
    """(value, cycle) of every gait by brute force over the cached circuits."""
    out = []
    for c in circuits(r.K).cycles:
        if len(c) > 1:
            out.append((fn(c), c))
    return sorted(out, reverse=True)


def sums(r, c, key):
    return np.array([sum(r.T[a][i, j] for i, j in arcs_of(c)) for a in key])


@pytest.mark.parametrize("method", ["enumerate", "milp"])
def test_per_second_maximises_cost_per_cycle_time(method: str) -> None:
    r = random_rewards(2, 2, seed=4, with_durations=True)

    def rate(c):
        J = sums(r, c, ("Tx", "Ty", "Ttheta"))
        return (J[0] - abs(J[1]) - abs(J[2])) / sum(r.duration_s[i, j] for i, j in arcs_of(c))

    best_val, best_c = all_gaits(r, rate)[0]
    res = optimize(r, "translate+x", per_second=True, method=method)
    assert math.isclose(res.best.cost, best_val, rel_tol=1e-9)
    assert res.best.duration_s is not None and res.optimal


@pytest.mark.parametrize("method", ["enumerate", "milp", "bnb"])
def test_risk_and_max_std(method: str) -> None:
    r = random_rewards(2, 2, seed=7, with_std=True)

    def var(c):
        return sum(sum((r.std[a][i, j]) ** 2 for a in ("Tx", "Ty", "Ttheta"))
                   for i, j in arcs_of(c))

    def risky(c):
        J = sums(r, c, ("Tx", "Ty", "Ttheta"))
        return J[0] - abs(J[1]) - abs(J[2]) - 1.5 * math.sqrt(var(c))

    res = optimize(r, "translate+x", risk=1.5, method=method, top=3)
    assert math.isclose(res.ranked[0].cost, all_gaits(r, risky)[0][0], rel_tol=1e-9)
    assert [round(g.cost, 9) for g in res.ranked] == [round(v, 9) for v, _ in
                                                      all_gaits(r, risky)[:3]]
    cap = 4.0
    capped = optimize(r, "translate+x", max_std=cap, method=method, top=2)
    assert all(g.std <= cap + 1e-9 for g in capped.ranked)

    def plain_capped(c):
        J = sums(r, c, ("Tx", "Ty", "Ttheta"))
        return J[0] - abs(J[1]) - abs(J[2]) if math.sqrt(var(c)) <= cap else -math.inf

    assert math.isclose(capped.ranked[0].cost, all_gaits(r, plain_capped)[0][0])


def test_se2_composition_and_reranking() -> None:
    r = paper_rewards("i-shape")
    # the hop turns 15 deg per transition: composed, its translation rotates
    T = np.stack([r.T[a] for a in ("Tx", "Ty", "Ttheta")])
    x, y, th = compose(T, (0, 3))
    assert (x, y, th) == (0.0, 0.0, 30.0)
    T2 = T.copy()
    T2[0, 0, 3] = 10.0  # 00 -> 11 now also moves 10 mm forward, then turns 15 deg
    x, y, th = compose(T2, (0, 3))
    assert math.isclose(x, 10.0) and math.isclose(y, 0.0) and th == 30.0
    T2[0, 3, 0] = 10.0  # the way back moves 10 mm along the turned heading
    x, y, _ = compose(T2, (0, 3))
    assert math.isclose(x, 10 + 10 * math.cos(math.radians(15)))
    assert math.isclose(y, 10 * math.sin(math.radians(15)))
    res = optimize(r, "translate+x", top=3)
    assert all(g.se2 is not None for g in res.ranked) and res.se2_best is not None


def test_top_gives_distinct_gaits_in_order() -> None:
    r = random_rewards(3, 2, seed=11)
    for method in ("enumerate", "milp"):
        res = optimize(r, "rotate-", top=6, method=method)
        seen = [tuple(g.states) for g in res.ranked]
        assert len(set(seen)) == len(seen) == 6
        costs = [g.cost for g in res.ranked]
        assert costs == sorted(costs, reverse=True)


def test_pairwise_orders_match_an_independent_ranking() -> None:
    r = random_rewards(2, 2, seed=2, low=-2, high=2)
    res = optimize(r, "translate-y", top=20, method="enumerate")
    ref = []
    for n in range(2, 5):
        for sub in itertools.combinations(range(4), n):
            for p in itertools.permutations(sub[1:]):
                c = (sub[0], *p)
                J = sums(r, c, ("Tx", "Ty", "Ttheta"))
                ref.append(-J[1] - abs(J[0]) - abs(J[2]))
    assert sorted(ref, reverse=True) == [g.cost for g in res.ranked]


@pytest.mark.parametrize("method", ["milp", "bnb"])
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10**6), st.sampled_from([2, 3]), st.sampled_from([0.0, 0.5, 1.5, 4.0]),
       st.sampled_from([None, 3.0, 6.0]))
def test_risk_agrees_with_enumeration(method: str, seed: int, m: int, risk: float,
                                           max_std: float | None) -> None:
    """mean - K·std by the sqrt's chords (each interval after the first solved only
    above the best so far, one level with the arcs fixed that it cannot use; the branch
    and bound's start polished by tangents): the enumeration's top 3 values at K = 4 and
    8, with and without a --max-std cap (risk 0: the cap alone)."""
    r = random_rewards(m, 2, seed=seed, with_std=True)
    kw = {"risk": risk, "max_std": max_std, "top": 3}
    try:
        e = optimize(r, "translate+x", method="enumerate", **kw)
    except UsageError:  # the cap leaves no gait: the MILP must say so too
        with pytest.raises(UsageError, match="no gait has a cost std"):
            optimize(r, "translate+x", method=method, **kw)
        return
    res = optimize(r, "translate+x", method=method, **kw)
    assert res.optimal
    assert [round(g.cost, 7) for g in res.ranked] == [round(g.cost, 7) for g in e.ranked]
    if not risk:  # integral costs: the tie-break too
        assert [g.states for g in res.ranked] == [g.states for g in e.ranked]


@pytest.mark.parametrize("method", ["milp", "bnb"])
@pytest.mark.parametrize("m, kw", [(2, {"risk": 1.0, "top": 3}), (3, {"risk": 1.0, "top": 2}),
                                   (3, {"risk": 0.5, "max_std": 1.6, "top": 2}),
                                   (2, {"risk": 1.0, "per_second": True, "top": 2})])
def test_risk_ties_are_ranked_like_the_enumeration(m: int, kw: dict, method: str) -> None:
    """All means 0, every std 0.5: mean - K·std depends only on the length, so circuits
    of one length tie. The MILP collects the ties (in the interval search; --per-second in
    a search of its own) and ranks them like the enumeration: fewer transitions, then the
    canonical order. It once returned a later tie and claimed the order proven."""
    k = 2**m
    off = 1.0 - np.eye(k)
    r = Rewards(m, 2, all_states(m, 2), {a: np.zeros((k, k)) for a in ("Tx", "Ty", "Ttheta")},
                std={a: 0.5 * off for a in ("Tx", "Ty", "Ttheta")},
                n=np.full((k, k), 5) * off.astype(int), duration_s=np.ones((k, k)))
    e = optimize(r, "translate+x", method="enumerate", **kw)
    res = optimize(r, "translate+x", method=method, **kw)
    assert res.optimal and res.stats["tie_break_proven"]
    assert [g.states for g in res.ranked] == [g.states for g in e.ranked]
    assert np.allclose([g.cost for g in res.ranked], [g.cost for g in e.ranked])


@pytest.mark.parametrize("method", ["milp", "bnb"])
def test_risk_time_limit_is_unproven_with_the_best_so_far(method: str) -> None:
    """K = 32, --risk 1, stopped after 2 s: the intervals still open make it unproven (an
    interval whose solve ran out is not dropped as if it held nothing), and the answer is
    the best circuit so far (the heuristic's, at least). On the MILP above K = 16 exact
    ties are not searched, and the answer says so (tie_break_proven null, and a line of
    reasoning); the branch and bound searches them."""
    r = random_rewards(5, 2, seed=0, with_std=True)
    res = optimize(r, "translate+x", risk=1.0, top=1, method=method,
                   time_limit=2.0 if method == "milp" else 0.5)
    assert not res.optimal
    assert len(res.best.states) >= 2
    assert res.gap is None or 0 < res.gap < 1
    assert res.to_json()["tie_break_proven"] is None
    if method == "milp":
        assert any("ties are not searched" in line for line in res.reasoning)
    else:  # the branch and bound searches them at any K: proven, given the time
        full = optimize(r, "translate+x", risk=1.0, top=1, method=method)
        assert full.optimal and full.to_json()["tie_break_proven"] is True
        assert full.best.cost >= res.best.cost - 1e-9
        assert not any("ties are not searched" in line for line in full.reasoning)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10**6), st.sampled_from([2, 3]), st.booleans())
def test_per_second_milp_agrees_with_enumeration(seed: int, m: int, ties: bool) -> None:
    """Dinkelbach with each solve only above the last rate, the first one's tie-break
    skipped and the tie search as one level: the enumeration's top 2 at K = 4 and 8
    (with ``ties``, durations all 0.5 s: rates tie whenever costs and lengths do)."""
    r = random_rewards(m, 2, seed=seed, with_durations=True, low=-3, high=3)
    if ties:
        r.duration_s = 0.5 * (1 - np.eye(r.K))
    e = optimize(r, "translate+x", per_second=True, method="enumerate", top=2)
    res = optimize(r, "translate+x", per_second=True, method="milp", top=2)
    assert res.optimal
    assert [g.states for g in res.ranked] == [g.states for g in e.ranked]
    assert np.allclose([g.cost for g in res.ranked], [g.cost for g in e.ranked])


def test_per_second_ties_at_rate_zero_may_differ_in_length() -> None:
    """Two circuits of rate 0 (cost 0, 3 and 4 states): the tie search at rate 0 must not
    keep the first one's length (the integral costs' tie path), or the shorter one is
    lost. Found by the hypothesis test above."""
    r = random_rewards(2, 2, seed=170951, with_durations=True, low=-3, high=3)
    e = optimize(r, "translate+x", per_second=True, method="enumerate", top=3)
    assert [g.cost for g in e.ranked][1:3] == [0.0, 0.0]
    res = optimize(r, "translate+x", per_second=True, method="milp", top=2)
    assert res.optimal
    assert [g.states for g in res.ranked] == [g.states for g in e.ranked[:2]]
    assert res.ranked[1].states == ["01", "11", "10"]


@pytest.mark.parametrize("method", ["milp", "bnb"])
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10**6), st.sampled_from([2, 3]))
def test_per_second_with_max_std_agrees_with_enumeration(method: str, seed: int,
                                                         m: int) -> None:
    """The heuristic start must respect --max-std (a start above the cap would be an
    answer the cap forbids): the enumeration's top 2 with the cap at the median gait's
    std, so that about half the gaits are out."""
    r = random_rewards(m, 2, seed=seed, with_durations=True, with_std=True)
    var = sum(np.asarray(r.std[a]) ** 2 for a in ("Tx", "Ty", "Ttheta"))
    stds = sorted(math.sqrt(sum(var[i, j] for i, j in arcs_of(c)))
                  for c in circuits(r.K).cycles if len(c) > 1)
    cap = stds[len(stds) // 2]
    e = optimize(r, "translate+x", per_second=True, max_std=cap, method="enumerate", top=2)
    res = optimize(r, "translate+x", per_second=True, max_std=cap, method=method, top=2)
    assert res.optimal
    assert [g.states for g in res.ranked] == [g.states for g in e.ranked]


def test_per_second_time_limit_reports_a_rate_gap() -> None:
    """K = 16, --per-second, stopped after 0.6 s (the solve takes 2-3 s): the heuristic
    start is the unproven answer, with a finite gap from the stopped solve's bound
    (rate <= lam + max(U, 0) / D_min), which must hold for the proven best rate."""
    r = random_rewards(4, 2, seed=1, with_durations=True)
    res = optimize(r, "translate+x", per_second=True, top=1, method="milp", time_limit=0.6)
    assert not res.optimal
    assert len(res.best.states) >= 2
    assert res.gap is not None and 0 < res.gap < 1
    full = optimize(r, "translate+x", per_second=True, top=1, method="milp")
    assert full.optimal and full.best.cost >= res.best.cost - 1e-9
    assert res.best.cost / (1 - res.gap) >= full.best.cost - 1e-9


@pytest.mark.parametrize("method", ["milp", "bnb"])
@pytest.mark.parametrize("m, seed, kw", [
    (2, 0, {"risk": 1.0}),
    (3, 1, {"risk": 1.0}),
    (3, 2, {"risk": 2.0, "max_std": 6.0}),
])
def test_per_second_with_risk_agrees_with_enumeration(m: int, seed: int, kw: dict,
                                                      method: str) -> None:
    """--per-second --risk on the MILP: Dinkelbach over the risk's interval search
    (max cost - K·sqrt(V) - rate·D). It used to compare rates with the intervals' bounds
    in cost units, and gave wrong, unproven answers (K = 8 seeds 0-2)."""
    r = random_rewards(m, 2, seed=seed, with_durations=True, with_std=True)
    e = optimize(r, "translate+x", per_second=True, method="enumerate", top=3, **kw)
    res = optimize(r, "translate+x", per_second=True, method=method, top=3, **kw)
    assert res.optimal
    assert [g.states for g in res.ranked] == [g.states for g in e.ranked]
    assert np.allclose([g.cost for g in res.ranked], [g.cost for g in e.ranked])
