"""The MILP's phase two by probing (integral costs, outside the lexicographic path):
shorter? smaller root? smaller second (and further) state? one cost-C question each,
then the tie search with the proven prefix fixed. Forced here at small K
(LEX_MAX_K = 1) so that enumeration can check every answer, ties above all, with the
questions asked one at a time and two side by side."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from host.gaits import TASKS, milp, optimize
from host.gaits import probing as phase_two
from host.rewards import Rewards
from host.states import all_states
from tests.gaits.test_milp_lexicographic import WEIGHTS, agree, rewards_from
from tests.gaits.test_milp_ties import test_milp_ranks_ties_like_enumeration


@pytest.fixture(params=["1", "2"], ids=["one-worker", "two-workers"])
def probing(monkeypatch: pytest.MonkeyPatch, request: pytest.FixtureRequest) -> list[int]:
    """No lexicographic solve; counts the calls of the probing phase two. Its questions
    one at a time, or two side by side in forked children (host.gaits.parallel)."""
    monkeypatch.setenv("MANDUCA_SOLVE_WORKERS", request.param)
    monkeypatch.setattr(milp, "LEX_MAX_K", 1)
    calls: list[int] = []
    real = phase_two.least_key_probing

    def spy(*a, **kw):
        calls.append(1)
        return real(*a, **kw)

    monkeypatch.setattr(phase_two, "least_key_probing", spy)
    return calls


@settings(max_examples=10, deadline=None, suppress_health_check=[
    HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.integers(0, 10**6), st.sampled_from([2, 3]), st.sampled_from([1, 2, 4]),
       st.sampled_from([1, 2, 40]))
def test_probing_gives_enumerations_answer(probing: list[int], seed: int, m: int, lo: int,
                                           depth: int) -> None:
    """Small ranges tie a lot (and put roots above 0); depth 40 probes every position."""
    r = rewards_from(seed, m, -lo, lo)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(phase_two, "PROBE_DEPTH", depth)
        for task in TASKS:
            agree(r, 1, task=task)
        agree(r, 3, task="translate+x")
        agree(r, 2, weights=WEIGHTS[seed % len(WEIGHTS)])
    assert probing, "the probing phase two did not run"


@pytest.mark.parametrize("top", [1, 3])
def test_probing_on_the_tied_regression_instance(probing: list[int], top: int) -> None:
    test_milp_ranks_ties_like_enumeration(top)
    assert probing


def test_all_tied_deepens_to_the_first_circuit(probing: list[int],
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """Every transition +1 on x (integral): all 5040 Hamiltonian circuits of K = 8 tie at
    cost 8, so each tie check finds another and the probes go one state deeper each time
    (PROBE_DEPTH = 1), down to the canonical first: the states in order."""
    monkeypatch.setattr(phase_two, "PROBE_DEPTH", 1)
    k = 8
    T = {"Tx": np.ones((k, k)) - np.eye(k), "Ty": np.zeros((k, k)),
         "Ttheta": np.zeros((k, k))}
    r = Rewards(3, 2, all_states(3, 2), T)
    res = optimize(r, "translate+x", top=1, method="milp")
    assert res.optimal and res.stats["tie_break_proven"] and res.best.cost == 8
    assert res.best.states == list(r.states)
    assert res.best.states == optimize(r, "translate+x", top=1, method="enumerate").best.states
    assert len(res.ranked) == 1 and res.stats["ties_found"] >= 2  # the ties it met
