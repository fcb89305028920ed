"""The MILP's incumbent heuristic: every move is scored exactly, every answer is a
valid circuit of the cost it claims, and it never beats the true optimum; the
--per-second start: valid circuits ranked by their true rate, at least as good as every
circuit of two or three states."""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from host.gaits import TASKS, heuristic
from host.gaits.circuits import canonical, circuits
from host.gaits.heuristic import (
    IMPROVE_TOL,
    _assignment_starts,
    _Search,
    best_circuit,
    best_ratio_circuits,
    circuit_cost,
    circuit_rate,
)

TASK_LIST = sorted(TASKS)


@st.composite
def instances(draw, kmax: int = 9, integral: bool | None = None):
    """(T, a, b, rng): K <= kmax, integral rewards in [-3, 3] or uniform in [-5, 5]
    (``integral`` None: either), a task's weights, and a generator for the rest."""
    k = draw(st.integers(2, kmax))
    seed = draw(st.integers(0, 2**31))
    rng = np.random.default_rng(seed)
    if draw(st.booleans()) if integral is None else integral:
        T = rng.integers(-3, 4, size=(3, k, k)).astype(float)
    else:
        T = rng.uniform(-5, 5, size=(3, k, k))
    T *= 1 - np.eye(k)
    task = TASKS[draw(st.sampled_from(TASK_LIST))]
    return T, np.array(task.a, dtype=float), np.array(task.b, dtype=float), rng


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances())
def test_every_move_is_scored_exactly_and_keeps_a_circuit(inst) -> None:
    T, a, b, rng = inst
    k = T.shape[1]
    s = _Search(T, a, b)
    c = rng.permutation(k)[: int(rng.integers(2, k + 1))]
    base = circuit_cost(T, a, b, c)
    for gain, build in s.moves(c, s.sums(c)):
        for idx in np.ndindex(gain.shape):
            new = build(idx)
            assert len(new) >= 2 and len(set(new.tolist())) == len(new)
            assert set(new.tolist()) <= set(range(k))
            assert abs(circuit_cost(T, a, b, new) - base - gain[idx]) < 1e-9


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances(kmax=12), st.booleans())
def test_best_move_is_the_first_largest_gain_of_the_neighbourhood(inst, blocks) -> None:
    """best_move (one cost evaluation over all moves, or block by block for long
    circuits) picks the move ``moves`` ranks first: the largest gain, the first of
    equal ones, nothing below IMPROVE_TOL."""
    T, a, b, rng = inst
    k = T.shape[1]
    s = _Search(T, a, b)
    c = rng.permutation(k)[: int(rng.integers(2, k + 1))]
    J = s.sums(c)
    best, first = IMPROVE_TOL, None
    for gain, build in s.moves(c, J):
        idx = np.unravel_index(int(np.argmax(gain)), gain.shape)
        if gain[idx] > best:
            best, first = float(gain[idx]), build(idx)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(heuristic, "CONCAT_MAX_N", 0 if blocks else 10**6)
        got, new = s.best_move(c, J)
    assert got == best
    assert (new is None) == (first is None)
    assert new is None or np.array_equal(new, first)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances(kmax=7), st.booleans())
def test_answer_is_a_valid_circuit_no_better_than_the_optimum(inst, use_native) -> None:
    """Both searches: the C one (host.gaits.native) and the numpy reference."""
    T, a, b, _ = inst
    k = T.shape[1]
    best, cost, pool = best_circuit(T, a, b, rounds=5, use_native=use_native)
    assert best == canonical(best) and len(best) >= 2 and len(set(best)) == len(best)
    assert all(0 <= s < k for s in best)
    assert abs(circuit_cost(T, a, b, best) - cost) < 1e-9
    assert pool[0] == best and len(set(pool)) == len(pool)
    assert all(abs(circuit_cost(T, a, b, c) - cost) < 1e-9 for c in pool)
    assert all((len(best), best) <= (len(c), c) for c in pool)
    opt = max(circuit_cost(T, a, b, c) for c in circuits(k).cycles if len(c) > 1)
    assert cost <= opt + 1e-9


@pytest.mark.parametrize("use_native", [True, False])
def test_same_input_same_answer_and_a_deadline_stops_it(use_native: bool) -> None:
    rng = np.random.default_rng(3)
    T = rng.integers(-10, 11, size=(3, 16, 16)).astype(float) * (1 - np.eye(16))
    t = TASKS["translate+x"]
    first = best_circuit(T, t.a, t.b, use_native=use_native)
    assert best_circuit(T, t.a, t.b, use_native=use_native) == first
    quick, cost, _ = best_circuit(T, t.a, t.b, deadline=0.0,  # cycle-cover starts only
                                  use_native=use_native)
    assert len(set(quick)) == len(quick) >= 2 and cost <= first[1] + 1e-9


def test_cycle_cover_starts_are_patched_once_per_weight_matrix_and_stop_at_a_deadline(
) -> None:
    """Tx = 1 on every arc, Ty = Ttheta = 0: the 25 multiplier pairs give one weight
    matrix, so one start (it took 25 patchings, 6 s, at K = 64); with random rewards
    the 25 differ, and past the deadline only the first is built."""
    k = 12
    t = TASKS["translate+x"]
    a, b = np.array(t.a, dtype=float), np.array(t.b, dtype=float)
    flat = np.zeros((3, k, k))
    flat[0] = 1 - np.eye(k)
    (only,) = _assignment_starts(flat, a, b, 5)
    assert sorted(only.tolist()) == list(range(k))  # all of them, one circuit
    rng = np.random.default_rng(1)
    T = rng.integers(-10, 11, size=(3, k, k)).astype(float) * (1 - np.eye(k))
    assert len(_assignment_starts(T, a, b, 5)) > 1
    assert len(_assignment_starts(T, a, b, 5, deadline=0.0)) == 1
    for use_native in (True, False):
        _, cost, _ = best_circuit(flat, a, b, deadline=0.0, use_native=use_native)
        assert cost == k  # the patched cover, no move needed



@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances(kmax=7), st.booleans())
def test_ratio_start_ranks_valid_circuits_by_rate(inst, equal_times) -> None:
    T, a, b, rng = inst
    k = T.shape[1]
    D = np.full((k, k), 0.5) if equal_times else rng.uniform(0.2, 3.0, size=(k, k))
    use_native = bool(rng.integers(2))  # its local searches in C, or in numpy
    out = best_ratio_circuits(T, a, b, D, deadline=time.perf_counter() + 0.05,
                              use_native=use_native)
    assert out and len(set(out)) == len(out)
    for c in out:
        assert c == canonical(c) and len(c) >= 2 and len(set(c)) == len(c)
        assert all(0 <= s < k for s in c)
    rates = [circuit_rate(T, a, b, D, c) for c in out]
    assert rates == sorted(rates, reverse=True)
    every = [circuit_rate(T, a, b, D, c) for c in circuits(k).cycles if len(c) > 1]
    short = [circuit_rate(T, a, b, D, c) for c in circuits(k).cycles if 1 < len(c) <= 3]
    assert max(short) - 1e-9 <= rates[0] <= max(every) + 1e-9
    c = np.asarray(out[0])
    assert np.isclose(rates[0], circuit_cost(T, a, b, c) / D[c, np.roll(c, -1)].sum())


def test_ratio_start_past_its_deadline_stops_at_the_short_circuits() -> None:
    """K = 128 with the deadline already past: no search makes a move and no cycle cover
    is built, so the answer is the best circuits of two states (three-state circuits
    are scored only up to K = 64), the best by rate first."""
    rng = np.random.default_rng(5)
    k = 128
    T = rng.integers(-10, 11, size=(3, k, k)).astype(float) * (1 - np.eye(k))
    D = rng.uniform(0.1, 0.6, size=(k, k))
    t = TASKS["translate+x"]
    for use_native in (True, False):
        out = best_ratio_circuits(T, t.a, t.b, D, deadline=0.0, use_native=use_native)
        assert 1 <= len(out) <= 8 and all(len(c) == 2 for c in out)
    pairs = [circuit_rate(T, t.a, t.b, D, (i, j)) for i in range(k) for j in range(i + 1, k)]
    assert np.isclose(circuit_rate(T, t.a, t.b, D, out[0]), max(pairs))
