"""The branch and bound (host.gaits.bnb, host/gaits/csrc/bnb.c) against the enumeration
and the MILP: the same gaits in the same order, ties included; its regions, time limit
and bad arguments."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from host.errors import UsageError
from host.gaits import TASKS, bnb, optimize
from host.gaits.objective import Objective, build_problem
from host.gaits.tasks import get_task
from host.synthetic import random_rewards
from tests.gaits.test_properties import rewards


@pytest.fixture(autouse=True, scope="module")
def _built() -> None:
    if bnb.library() is None:
        pytest.fail(f"{bnb.LIB_PATH} is not built or not loadable: run `make host-native` "
                    "(make test does)")


def _ranked(res) -> list[tuple[tuple[int, ...], float]]:
    return [(g.indices, round(g.cost, 9)) for g in res.ranked]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rewards(shapes=[(1, 2), (2, 2), (3, 2)], lo=-3, hi=3), st.sampled_from(sorted(TASKS)),
       st.integers(1, 6))
def test_agrees_with_the_enumeration_ties_and_all(r, task: str, top: int) -> None:
    """Small integers make many ties: the order among them is the enumeration's."""
    e = optimize(r, task=task, top=top, method="enumerate")
    b = optimize(r, task=task, top=top, method="bnb")
    assert b.method == "bnb" and b.optimal and b.proven_places == len(b.ranked)
    assert _ranked(b) == _ranked(e)
    assert b.best.states == e.best.states


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10_000), st.integers(1, 4), st.sampled_from(["integer", "real"]))
def test_agrees_with_the_enumeration_at_k8_and_k9(seed: int, top: int, kind: str) -> None:
    m, p = (3, 2) if seed % 2 else (2, 3)
    r = random_rewards(m, p, seed=seed, integer=kind == "integer")
    for task in ("translate+x", "rotate+", "translate-y"):
        e = optimize(r, task=task, top=top, method="enumerate")
        b = optimize(r, task=task, top=top, method="bnb")
        assert [g.indices for g in b.ranked] == [g.indices for g in e.ranked], task
        assert np.allclose([g.cost for g in b.ranked], [g.cost for g in e.ranked])


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10_000), st.integers(1, 4), st.sampled_from(["integer", "real"]),
       st.sampled_from([(2, 2), (3, 2), (2, 3)]))
def test_per_second_agrees_with_the_enumeration(seed: int, top: int, kind: str,
                                                 shape: tuple[int, int]) -> None:
    """Dinkelbach per place: the same best rates, in the same order."""
    r = random_rewards(*shape, seed=seed, integer=kind == "integer", with_durations=True)
    for task in ("translate+x", "rotate-"):
        e = optimize(r, task=task, top=top, method="enumerate", per_second=True)
        b = optimize(r, task=task, top=top, method="bnb", per_second=True)
        assert b.optimal and b.method == "bnb"
        assert [g.indices for g in b.ranked] == [g.indices for g in e.ranked], task
        assert np.allclose([g.cost for g in b.ranked], [g.cost for g in e.ranked])


def test_per_second_agrees_with_the_milp_at_k16() -> None:
    r = random_rewards(4, 2, seed=1, with_durations=True)
    m = optimize(r, "translate+x", top=2, method="milp", per_second=True)
    b = optimize(r, "translate+x", top=2, method="bnb", per_second=True)
    assert b.optimal and m.optimal
    assert [g.indices for g in b.ranked] == [g.indices for g in m.ranked]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_agrees_with_the_milp_at_k16(seed: int) -> None:
    r = random_rewards(4, 2, seed=seed)
    m = optimize(r, "translate+x", top=3, method="milp")
    b = optimize(r, "translate+x", top=3, method="bnb")
    assert b.optimal and m.optimal
    assert _ranked(b) == _ranked(m)


def test_custom_weights_and_real_costs_at_k16() -> None:
    r = random_rewards(4, 2, seed=5, integer=False)
    w = "x=1,y=-0.5,theta=-2"
    m = optimize(r, weights=w, top=2, method="milp")
    b = optimize(r, weights=w, top=2, method="bnb")
    assert _ranked(b) == _ranked(m)


def test_auto_takes_it_above_k8_for_every_objective() -> None:
    r = random_rewards(4, 2, seed=0, with_std=True, with_durations=True)
    assert optimize(r, top=1).method == "bnb"
    assert optimize(r, top=1, per_second=True).method == "bnb"
    assert optimize(r, top=1, risk=1.0).method == "bnb"
    assert optimize(r, top=1, max_std=50.0).method == "bnb"
    assert optimize(random_rewards(3, 2, seed=0), top=1).method == "enumerate"


def test_refuses_what_it_does_not_solve() -> None:
    r = random_rewards(4, 2, seed=0, with_std=True)
    with pytest.raises(UsageError, match="--method bnb cannot solve this.*K = 2 to 128"):
        optimize(random_rewards(8, 2, seed=0), top=1, method="bnb")  # K = 256
    with pytest.raises(UsageError, match="at most --top 256") as e:
        optimize(r, top=257, method="bnb")
    assert "--method milp" in e.value.hint
    with pytest.raises(UsageError, match="no gait has a cost std <= 0.1") as e:
        optimize(r, top=1, method="bnb", max_std=0.1)
    assert "--max-std" in e.value.hint


def test_without_its_library_auto_falls_back_to_the_milp(monkeypatch) -> None:
    monkeypatch.setattr(bnb, "library", lambda: None)
    r = random_rewards(4, 2, seed=0)
    assert optimize(r, top=1).method == "milp"
    with pytest.raises(UsageError, match="libmanduca_bnb.so is not loaded"):
        optimize(r, top=1, method="bnb")


def test_time_limit_reports_the_gap_and_the_proven_places() -> None:
    r = random_rewards(6, 2, seed=3)  # K = 64: its first search takes seconds
    res = optimize(r, "translate+x", top=2, method="bnb", time_limit=0.3)
    assert res.method == "bnb" and not res.optimal
    assert res.gap is not None and res.gap > 0
    assert res.proven_places < len(res.ranked)
    assert res.ranked  # the heuristic's circuit at least


def _solver(k_m: int = 3, seed: int = 0) -> bnb.Solver:
    r = random_rewards(k_m, 2, seed=seed)
    p = build_problem(r, Objective(get_task("translate+x")))
    return bnb.Solver(p, deadline=1e18)


def _all_circuits(k: int):
    from host.gaits.circuits import circuits

    return [c for c in circuits(k).cycles if len(c) > 1]


def test_a_region_is_respected() -> None:
    """The best of a region equals the best, by brute force, of the circuits in it."""
    sv = _solver()
    k = sv.k
    region = bnb.Region(k, max_len=5).ban([2]).require([0, 6]).force_path((4, 1))
    region.cells[0, 3] = 1  # arc 0 -> 3 forbidden

    def inside(c):
        arcs = set(zip(c, c[1:] + c[:1], strict=True))
        return (len(c) <= 5 and 2 not in c and {0, 6} <= set(c) and (4, 1) in arcs
                and (0, 3) not in arcs)

    want = sorted((c for c in _all_circuits(k) if inside(c)),
                  key=lambda c: (-sv.cost(c), len(c), c))[:3]
    got = sv.search(region, cap=3)
    assert got.complete
    assert [c for c, _ in got.pool] == want
    assert [v for _, v in got.pool] == [sv.cost(c) for c in want]


def test_excluded_circuits_and_the_floor() -> None:
    sv = _solver()
    ranked = sorted(_all_circuits(sv.k), key=lambda c: (-sv.cost(c), len(c), c))
    got = sv.search(cap=2, exclude=ranked[:3])
    assert [c for c, _ in got.pool] == ranked[3:5]
    floor = sv.cost(ranked[0]) + 1
    assert sv.search(floor=floor).pool == []  # nothing costs that much


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10**6), st.sampled_from(["narrow", "wide", "one side"]))
def test_the_side_constraint_against_brute_force(seed: int, kind: str) -> None:
    """The best 3 circuits with lo <= V <= hi (V: the arcs' cost variances summed, as
    --risk's intervals and --max-std use it), K = 8, against every circuit."""
    r = random_rewards(3, 2, seed=seed, with_std=True)
    p = build_problem(r, Objective(get_task("translate+x"), max_std=1e9))
    sv = bnb.Solver(p, deadline=1e18)
    vs = sorted(sv.variance(c) for c in _all_circuits(sv.k))
    rng = np.random.default_rng(seed)
    a, b = sorted(rng.choice(vs, 2))
    lo, hi = {"narrow": (a, a + 1.0), "wide": (a, b), "one side": (-np.inf, b)}[kind]
    want = sorted((c for c in _all_circuits(sv.k) if lo - 1e-9 <= sv.variance(c) <= hi + 1e-9),
                  key=lambda c: (-sv.cost(c), len(c), c))[:3]
    got = sv.search(cap=3, side=(lo - 1e-9, hi + 1e-9))
    assert got.complete and [c for c, _ in got.pool] == want


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10**6), st.sampled_from([1, 2, 3]))
def test_least_variance_is_the_least(seed: int, m: int) -> None:
    from host.gaits.risk import least_variance

    r = random_rewards(m, 2, seed=seed, with_std=True, integer=False)
    p = build_problem(r, Objective(get_task("translate+x"), risk=1.0))
    sv = bnb.Solver(p, deadline=1e18)
    c = least_variance(p.var)
    assert c in _all_circuits(sv.k)
    assert sv.variance(c) == pytest.approx(min(sv.variance(g) for g in _all_circuits(sv.k)))


@pytest.mark.parametrize("per_second", [False, True])
def test_a_cap_only_the_least_variant_gaits_meet(per_second: bool) -> None:
    """--max-std just above the least std of any gait at K = 8: the heuristic's circuits
    are all out, the search starts from the least-variance circuit, and agrees with the
    enumeration."""
    from host.gaits.risk import least_variance

    r = random_rewards(3, 2, seed=5, with_std=True, with_durations=True)
    p = build_problem(r, Objective(get_task("translate+x"), risk=1.0))
    cap = float(np.sqrt(bnb.Solver(p, 1e18).variance(least_variance(p.var)))) * 1.05
    kw = {"max_std": cap, "per_second": per_second, "top": 3}
    e = optimize(r, "translate+x", method="enumerate", **kw)
    b = optimize(r, "translate+x", method="bnb", **kw)
    assert b.optimal and [g.states for g in b.ranked] == [g.states for g in e.ranked]
    assert all(g.std <= cap for g in b.ranked)


def test_bad_arguments_are_refused() -> None:
    sv = _solver()
    with pytest.raises(ValueError, match="outside the region"):
        sv.search(bnb.Region(sv.k).ban([0]), pool=[(0, 1)])
    with pytest.raises(ValueError, match="out of range"):
        sv.search(pool=[(0, 0)])  # a repeated state is not a circuit
    bad = bnb.Region(sv.k)
    bad.cells[1, 1] = 7
    with pytest.raises(ValueError, match="out of range"):
        sv.search(bad)
    with pytest.raises(ValueError, match="at most 512"):
        sv.search(exclude=[(0, 1)] * 513)


def test_progress_says_what_the_search_is_doing() -> None:
    lines: list[str] = []
    optimize(random_rewards(4, 2, seed=1), "translate+x", top=2, method="bnb",
             progress=lines.append)
    assert lines[0] == "K = 16: the best cost (branch and bound)"
    assert any("the tie-break of place 2, position 2 of" in ln for ln in lines)


def test_time_limit_in_the_tie_break_keeps_the_proven_cost(monkeypatch) -> None:
    """The probes after the cost run out of time: the cost stays proven (optimal), the
    order among its ties is reported as not proven, in the stats and the reasoning."""
    r = random_rewards(5, 2, seed=0)
    full = optimize(r, "translate+x", top=1, method="bnb")
    real = bnb.Solver.search

    def limited(self, *args, **kw):
        out = real(self, *args, **kw)
        if kw.get("stop_first"):
            out.complete = False
        return out

    monkeypatch.setattr(bnb.Solver, "search", limited)
    res = optimize(r, "translate+x", top=1, method="bnb")
    assert res.optimal and res.best.cost == full.best.cost
    assert res.stats["tie_break_limit"] and res.to_json()["tie_break_proven"] is False
    assert any("time limit ran out in the tie-break" in line for line in res.reasoning)
