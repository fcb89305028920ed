"""Hypothesis: the optimiser against an independent brute force, and enumeration vs MILP."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from host.gaits import TASKS, optimize
from host.rewards import Rewards
from host.states import all_states

SHAPES = [(1, 2), (2, 2), (3, 2), (2, 3)]  # (M, P): K = 2, 4, 8, 9


def brute_best(T: dict[str, np.ndarray], a, b) -> float:
    """Max cost over every elementary circuit, by itertools.permutations (no networkx)."""
    k = len(T["Tx"])
    best = 0.0  # standing still
    for n in range(2, k + 1):
        for sub in itertools.combinations(range(k), n):
            first, rest = sub[0], sub[1:]
            for perm in itertools.permutations(rest):
                cyc = (first, *perm)
                J = np.array([sum(T[ax][cyc[t], cyc[(t + 1) % n]] for t in range(n))
                              for ax in ("Tx", "Ty", "Ttheta")])
                best = max(best, float(J @ np.asarray(a) - np.abs(J) @ np.asarray(b)))
    return best


@st.composite
def rewards(draw, shapes=SHAPES, lo=-4, hi=4) -> Rewards:
    m, p = draw(st.sampled_from(shapes))
    k = p**m
    vals = st.integers(lo, hi)
    T = {a: np.array(draw(st.lists(vals, min_size=k * k, max_size=k * k)), dtype=float)
         .reshape(k, k) * (1 - np.eye(k)) for a in ("Tx", "Ty", "Ttheta")}
    return Rewards(m, p, all_states(m, p), T)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rewards(shapes=[(1, 2), (2, 2), (3, 2)]), st.sampled_from(sorted(TASKS)))
def test_best_cost_equals_brute_force(r: Rewards, task: str) -> None:
    res = optimize(r, task=task, method="enumerate")
    t = TASKS[task]
    assert abs(max(res.best.cost, 0.0) - brute_best(r.T, t.a, t.b)) < 1e-9


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rewards(shapes=[(1, 2), (2, 2), (3, 2)], lo=-3, hi=3))
def test_enumeration_and_milp_agree_on_every_task(r: Rewards) -> None:
    for task in TASKS:
        e = optimize(r, task=task, top=2, method="enumerate")
        m = optimize(r, task=task, top=2, method="milp")
        assert m.optimal
        assert m.best.states == e.best.states, task
        assert [g.states for g in m.ranked] == [g.states for g in e.ranked], task
        assert np.allclose([g.cost for g in m.ranked], [g.cost for g in e.ranked])
