"""The MILP's one-solve lexicographic path (K <= 16, integral costs): a heuristic
incumbent, then (cost, tie key) as one objective. It must give enumeration's answer
whatever the incumbent, and keep the time-limit semantics."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from host.gaits import TASKS, milp, optimize
from host.gaits import heuristic as heur
from host.gaits.circuits import circuits
from host.gaits.objective import Objective, build_problem
from host.gaits.tasks import parse_weights
from host.rewards import Rewards
from host.states import all_states
from host.synthetic import random_rewards

WEIGHTS = ["x=2,y=-1,theta=-1", "-y=1,x=-2", "theta=3,x=-1,y=-1"]


def rewards_from(seed: int, m: int, lo: int, hi: int, integer: bool = True) -> Rewards:
    rng = np.random.default_rng(seed)
    k = 2**m
    off = 1 - np.eye(k)
    draw = (lambda: rng.integers(lo, hi + 1, size=(k, k)).astype(float)) if integer else \
        (lambda: rng.uniform(lo, hi, size=(k, k)))
    T = {a: draw() * off for a in ("Tx", "Ty", "Ttheta")}
    return Rewards(m, 2, all_states(m, 2), T)


def agree(r: Rewards, top: int, **kw) -> None:
    e = optimize(r, top=top, method="enumerate", **kw)
    m = optimize(r, top=top, method="milp", **kw)
    assert m.optimal
    assert [g.states for g in m.ranked] == [g.states for g in e.ranked], kw
    assert np.allclose([g.cost for g in m.ranked], [g.cost for g in e.ranked])


def worst_two_cycle(T, a, b, **_):
    """A deliberately poor incumbent: the worst two-state circuit."""
    k = T.shape[1]
    pairs = [(i, j) for i in range(k) for j in range(i + 1, k)]
    c = min(pairs, key=lambda p: heur.circuit_cost(T, np.array(a, float), np.array(b, float), p))
    return c, heur.circuit_cost(T, np.array(a, float), np.array(b, float), c), [c]


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10**6), st.sampled_from([2, 3]), st.sampled_from([1, 2]))
def test_a_poor_incumbent_still_gives_enumerations_answer(seed: int, m: int, lo: int) -> None:
    r = rewards_from(seed, m, -lo, lo)  # a small range: many ties
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(heur, "best_circuit", worst_two_cycle)
        for task in ("translate+x", "rotate+", "translate+y"):
            agree(r, 1, task=task)
        agree(r, 3, task="translate-x")
        agree(r, 2, weights=WEIGHTS[seed % len(WEIGHTS)])


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10**6))
def test_many_ties_custom_weights_and_non_integral_data(seed: int) -> None:
    r = rewards_from(seed, 3, -1, 1)
    for task in TASKS:
        agree(r, 1, task=task)
    agree(r, 2, weights=WEIGHTS[seed % len(WEIGHTS)])
    agree(r, 2, weights="x=0.5,y=-0.25")  # non-integral weights: the two-phase path
    agree(rewards_from(seed, 3, -4, 4, integer=False), 2, task="rotate-")


def test_which_problems_take_the_lexicographic_path() -> None:
    def ok(r, **kw):
        return milp.lexicographic_ok(milp.CycleModel(build_problem(r, Objective(**kw)),
                                                     mtz=True))

    task = TASKS["translate+x"]
    assert ok(random_rewards(4, 2, seed=0), task=task)
    assert not ok(random_rewards(5, 2, seed=0), task=task)  # K = 32: above the tie search
    assert not ok(random_rewards(3, 2, seed=0, integer=False), task=task)
    assert not ok(random_rewards(3, 2, seed=0, with_durations=True), task=task,
                  per_second=True)
    big = parse_weights("x=1000,y=-1")  # W·cost would leave HiGHS's exact range
    assert not ok(random_rewards(4, 2, seed=0), task=big)


def test_large_integral_weights_take_the_two_phase_path_and_agree() -> None:
    agree(rewards_from(5, 3, -2, 2), 2, weights="x=1000,y=-3,theta=-7")


def test_time_limit_reports_the_incumbent_and_not_optimal() -> None:
    res = optimize(random_rewards(4, 2, seed=3), "translate+x", top=1, method="milp",
                   time_limit=0.05)
    assert res.optimal is False and res.method == "milp"
    assert len(res.best.states) >= 2  # the heuristic's circuit, never nothing
    assert res.gap is None or res.gap >= 0.0


# hypothesis found these (K = 8, translate-y): the best cost is 0, 270 circuits have it,
# and the heuristic (of then) brought 36 of them
POOL_36 = {
    "Tx": "0 -2 1 1 1 0 -1 0; -3 0 -1 0 -1 0 -3 0; 0 0 0 2 0 0 0 2; -1 2 -3 0 1 -3 2 -3;"
          "3 0 -2 3 0 -3 -2 -2; 1 1 3 -3 3 0 -3 -2; -2 3 2 -1 -2 -1 0 2; -2 -2 0 2 2 -3 -2 0",
    "Ty": "0 2 -2 0 -2 -1 -1 0; 1 0 -3 -2 3 -1 -2 0; 2 -3 0 -3 2 -2 1 -1; 1 3 0 0 0 3 0 -3;"
          "-3 -2 -3 -1 0 1 2 1; 0 0 2 2 1 0 1 -1; -2 2 -1 0 -2 0 0 1; -1 0 -1 3 -3 -2 2 0",
    "Ttheta": "0 2 -2 0 -2 -1 -1 0; 1 0 -3 -2 3 -1 -2 0; 2 -3 0 -3 2 -2 1 -1; 0 3 0 0 0 0 0 -3;"
              "-3 -2 -3 -1 0 1 0 1; 0 0 2 2 0 0 0 -1; -2 0 -1 0 -2 0 0 0; -1 0 -1 0 -3 -2 0 0",
}


def test_a_heuristic_pool_of_many_cost_zero_ties_is_still_proven(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Where the best cost is 0, as standing still's, the heuristic can bring dozens of
    ties. The proof caps the ties its own solves meet, not those (it once returned
    optimal false here, and only one of --top 2). The heuristic's pool is topped up
    to 40 of the 270 circuits of cost 0 (the enumeration's), whatever its search."""
    T = {a: np.array([[float(v) for v in row.split()] for row in m.split(";")])
         for a, m in POOL_36.items()}
    r = Rewards(3, 2, all_states(3, 2), T)
    t = TASKS["translate-y"]
    T3 = np.stack([T[a] for a in ("Tx", "Ty", "Ttheta")])
    tied = [c for c in circuits(8).cycles if len(c) > 1
            and heur.circuit_cost(T3, np.array(t.a, float), np.array(t.b, float),
                                  np.array(c)) == 0.0]
    real = heur.best_circuit
    sizes = []

    def topped_up(*args, **kw):
        best, cost, pool = real(*args, **kw)
        pool = sorted(set(pool) | set(tied[: max(0, 40 - len(pool))]),
                      key=lambda c: (len(c), c)) if cost == 0.0 else pool
        sizes.append(len(pool))
        return pool[0] if cost == 0.0 else best, cost, pool

    monkeypatch.setattr(heur, "best_circuit", topped_up)
    agree(r, 2, task="translate-y")
    assert sizes and min(sizes) > milp.MAX_TIES  # the case this test is about
    monkeypatch.undo()
    zero = {a: np.zeros((16, 16)) for a in ("Tx", "Ty", "Ttheta")}  # every circuit costs 0
    res = optimize(Rewards(4, 2, all_states(4, 2), zero), "translate+x", top=2,
                   method="milp")
    assert res.optimal and res.stats["tie_break_proven"]
    assert [g.states for g in res.ranked] == [["0000", "0001"], ["0000", "0010"]]


def test_more_ties_than_the_lexicographic_proof_takes_go_to_probing() -> None:
    """x = 1 on every arc: all 5040 circuits through the 8 states tie. The lexicographic
    proof meets more than MAX_TIES of them and hands over to the probing path, which
    proves the canonical first (it used to stop there with optimal false)."""
    k = 8
    T = {"Tx": 1.0 - np.eye(k), "Ty": np.zeros((k, k)), "Ttheta": np.zeros((k, k))}
    r = Rewards(3, 2, all_states(3, 2), T)
    with pytest.MonkeyPatch.context() as mp:
        calls = []
        real = milp.first_lexicographic
        mp.setattr(milp, "first_lexicographic", lambda *a: calls.append(real(*a)) or calls[-1])
        agree(r, 1, task="translate+x")
    assert calls == [None]  # the hand-over happened
    res = optimize(r, "translate+x", top=1, method="milp")
    assert res.stats["tie_break_proven"] and res.best.states == all_states(3, 2)
