"""The C search (host.gaits.native, host/gaits/csrc/ils.c) against the numpy reference
(host.gaits.heuristic._Search): from the same circuit both local searches end at the
same local optimum; the iterated search's pool holds distinct canonical circuits of the
cost it reports, never above the optimum; bad arguments are refused, not read."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from host.gaits import TASKS, native
from host.gaits.circuits import canonical, circuits
from host.gaits.heuristic import _assignment_starts, _Search, best_circuit, circuit_cost
from tests.gaits.test_heuristic import instances


@pytest.fixture(autouse=True, scope="module")
def _built() -> None:
    if native.library() is None:
        pytest.fail(f"{native.LIB_PATH} is not built or not loadable: run `make host-native` "
                    "(make test does)")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances(kmax=18, integral=True), st.integers(0, 200), st.booleans())
def test_local_search_ends_where_the_reference_does(inst, max_moves: int, rate: bool) -> None:
    """Integral rewards: every gain is exact, so equal gains are equal in both and the
    first of them (the reference's order) must be the same move. ``rate``: the
    --per-second search, cost - lam·D with integral cycle times D as a fourth axis."""
    T, a, b, rng = inst
    k = T.shape[1]
    if rate:
        T = np.concatenate([T, rng.integers(1, 6, size=(1, k, k)).astype(float)])
        a, b = np.append(a, -float(rng.integers(0, 4))), np.append(b, 0.0)
    c = rng.permutation(k)[: int(rng.integers(2, k + 1))]
    ref = _Search(T, a, b).local_search(c.copy(), max_moves)
    assert native.local_search(T, a, b, c.copy(), max_moves).tolist() == ref.tolist()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances(kmax=18, integral=False))
def test_real_valued_local_optima_agree_in_cost(inst) -> None:
    """Real rewards: the sums may round differently, so the circuits may part at a near
    tie, but each is a local optimum of the reference's neighbourhood."""
    T, a, b, rng = inst
    k = T.shape[1]
    c = rng.permutation(k)[: int(rng.integers(2, k + 1))]
    s = _Search(T, a, b)
    nat = native.local_search(T, a, b, c.copy(), 8 * k)
    assert len(set(nat.tolist())) == len(nat) >= 2
    gain, _ = s.best_move(nat, s.sums(nat))
    assert gain <= 1e-6  # no move of the reference improves it (beyond rounding)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances(kmax=7), st.integers(1, 4), st.integers(0, 30), st.integers(0, 2**40))
def test_iterated_search_pool_is_distinct_canonical_of_its_cost(inst, restarts, rounds,
                                                                seed) -> None:
    T, a, b, _ = inst
    k = T.shape[1]
    starts = _assignment_starts(T, a, b, 3)
    pool, cost, stats = native.iterated_search(T, a, b, starts, restarts, rounds, 8 * k,
                                               seed, None)
    assert pool and len(set(pool)) == len(pool)
    for c in pool:
        assert c == canonical(c) and len(set(c)) == len(c) >= 2
        assert all(0 <= s < k for s in c)
        assert abs(circuit_cost(T, a, b, c) - cost) <= 1e-9 * max(1.0, abs(cost))
    opt = max(circuit_cost(T, a, b, c) for c in circuits(k).cycles if len(c) > 1)
    assert cost <= opt + 1e-9
    assert stats["kicks"] == restarts * rounds
    again = native.iterated_search(T, a, b, starts, restarts, rounds, 8 * k, seed, None)
    assert again[:2] == (pool, cost)  # seeded: the same run


def test_finds_the_optimum_of_a_k16_instance_the_numpy_search_misses() -> None:
    """Random [-10, 10] at K = 16, translate+x, seed 1 of the bench: the numpy search's
    2 x 40 kicks stop at 125, the C search's default effort reaches the optimum 130
    (proven by the MILP, tests/gaits/test_milp_*)."""
    from host.synthetic import random_rewards

    r = random_rewards(4, 2, seed=1)
    T = np.stack([r.T[n] for n in ("Tx", "Ty", "Ttheta")])
    t = TASKS["translate+x"]
    _, cost, _ = best_circuit(T, t.a, t.b, use_native=True)
    _, ref_cost, _ = best_circuit(T, t.a, t.b, use_native=False)
    assert (cost, ref_cost) == (130.0, 125.0)


def test_a_full_pool_keeps_its_cap_and_counts_the_rest() -> None:
    """All-zero rewards: every circuit costs 0, so every one the search meets ties."""
    k = 8
    T = np.zeros((3, k, k))
    t = TASKS["translate+x"]
    pool, cost, stats = native.iterated_search(T, t.a, t.b, [], 2, 50, 8 * k, 0, None,
                                               pool_cap=5)
    assert cost == 0.0 and len(pool) == 5 and stats["pool_full"] > 0


def test_a_zero_budget_searches_nothing() -> None:
    rng = np.random.default_rng(4)
    k = 12
    T = rng.integers(-10, 11, size=(3, k, k)).astype(float) * (1 - np.eye(k))
    t = TASKS["translate+x"]
    a, b = np.array(t.a, dtype=float), np.array(t.b, dtype=float)
    starts = _assignment_starts(T, a, b, 5)
    pool, cost, stats = native.iterated_search(T, a, b, starts, 4, 1000, 8 * k, 0, 0.0)
    assert stats["moves"] == 0 and stats["kicks"] == 0
    assert cost == max(circuit_cost(T, a, b, c) for c in starts)


@pytest.mark.parametrize("start, what", [
    ([0, 0, 1], "a start is not a circuit"),
    ([0, 12], "a start is not a circuit"),
    ([3], "a start is not a circuit"),
])
def test_bad_starts_are_refused(start: list[int], what: str) -> None:
    k = 6
    T = np.ones((3, k, k))
    t = TASKS["translate+x"]
    with pytest.raises(ValueError, match=what):
        native.iterated_search(T, t.a, t.b, [np.array(start)], 1, 1, 10, 0, None)
    with pytest.raises(ValueError, match=what):
        native.local_search(T, t.a, t.b, np.array(start), 10)


def test_weights_that_do_not_match_the_axes_are_refused() -> None:
    T = np.zeros((5, 4, 4))  # one axis more than the C search holds
    with pytest.raises(ValueError, match="number of axes"):
        native.local_search(T, np.ones(5), np.zeros(5), np.array([0, 1]), 1)
    with pytest.raises(ValueError, match="weights"):
        native.local_search(T[:3], np.ones(4), np.zeros(3), np.array([0, 1]), 1)
    assert not native.available(4, axes=5)


def test_k_out_of_range_is_refused_and_falls_back_to_numpy() -> None:
    T = np.zeros((3, native.MAX_K + 1, native.MAX_K + 1))
    t = TASKS["translate+x"]
    with pytest.raises(ValueError, match="k outside"):
        native.local_search(T, t.a, t.b, np.array([0, 1]), 1)
    assert not native.available(native.MAX_K + 1) and native.available(native.MAX_K)


def test_optimize_says_where_its_incumbent_search_ran(monkeypatch: pytest.MonkeyPatch) -> None:
    """The answer records "C" or "numpy"; with numpy (the library not loaded) its
    reasoning says so and how to build the library. Same gait either way."""
    from host.gaits import optimize
    from host.synthetic import random_rewards

    r = random_rewards(3, 2, seed=2)  # K = 8 on the MILP
    fast = optimize(r, "translate+x", top=1, method="milp")
    assert fast.stats["incumbent_search"] == "C"
    assert not any("numpy" in line for line in fast.reasoning)
    monkeypatch.setattr(native, "available", lambda k, axes=3: False)
    slow = optimize(r, "translate+x", top=1, method="milp")
    assert slow.stats["incumbent_search"] == "numpy"
    assert any("make host-native" in line for line in slow.reasoning)
    assert slow.best.states == fast.best.states
