"""Regression: above K = 16 the MILP once stopped at phase two's tie key (cost, length,
first and second state), so at K = 32 seed 2 it returned an optimal circuit later in the
canonical order than another one with that key. The tie search now runs at every K: its
answer must cost the same and come no later than the key-only answer."""

from __future__ import annotations

import pytest

from host.gaits import milp, optimize
from host.synthetic import random_rewards


def _indices(r, states: list[str]) -> tuple[int, ...]:
    return tuple(r.states.index(s) for s in states)


def test_k32_tie_search_gives_the_canonical_first_optimal_circuit() -> None:
    r = random_rewards(5, 2, seed=2)
    full = optimize(r, "translate+x", top=1, method="milp")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(milp, "TIE_CHECK_MAX_K", 16)  # the old, key-only flow
        key_only = optimize(r, "translate+x", top=1, method="milp")
    assert full.optimal and key_only.optimal
    assert full.best.cost == key_only.best.cost
    a, b = _indices(r, full.best.states), _indices(r, key_only.best.states)
    assert a[0] == min(a) and b[0] == min(b)  # canonical rotations
    assert (len(a), a) <= (len(b), b)
    assert a != b  # this instance has such a tie: the test would catch the old flow
