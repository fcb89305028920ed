"""Edge cases an audit found where the methods disagreed: rewards of large magnitude
(the MILP's absolute tolerances), ties at that scale (the branch and bound's margin),
a HiGHS solve error, transition times near 0, the SE(2) re-ranking's candidates and
the --max-std boundary. Every method must give the enumeration's answer."""

from __future__ import annotations

import numpy as np
import pytest

from host.errors import UsageError
from host.gaits import optimize
from host.gaits.objective import Objective, build_problem
from host.gaits.optimize import milp_scale
from host.gaits.tasks import get_task
from host.rewards import Rewards
from host.synthetic import random_rewards

STATES4 = ["00", "01", "10", "11"]
METHODS = ("enumerate", "bnb", "milp")


def _rewards(tx, ty, tth, mechanisms: int = 2, states=STATES4, **kw) -> Rewards:
    T = {"Tx": np.array(tx, float), "Ty": np.array(ty, float), "Ttheta": np.array(tth, float)}
    return Rewards(mechanisms, 2, list(states), T, **kw)


def _ranked(res) -> list[tuple[tuple[str, ...], float]]:
    return [(tuple(g.states), g.cost) for g in res.ranked]


def _all_agree(r: Rewards, **kw) -> list:
    out = {m: optimize(r, method=m, **kw) for m in METHODS}
    ref = _ranked(out["enumerate"])
    for m, res in out.items():
        assert res.optimal, m
        assert [s for s, _ in _ranked(res)] == [s for s, _ in ref], m
        assert np.allclose([c for _, c in _ranked(res)], [c for _, c in ref], rtol=1e-12), m
    return ref


@pytest.mark.parametrize("scale", [1.0, 1e8, 1e12])
def test_large_rewards_rank_alike(scale: float) -> None:
    """At 1e8 the unscaled MILP returned two of the five gaits, claimed proven."""
    r = _rewards(np.array([[0, -3, -2, -2], [-2, 0, 3, 1], [-3, -3, 0, 0], [1, 0, -2, 0]]) * scale,
                 np.array([[0, 2, -3, -3], [0, 0, 3, 0], [-1, 0, 0, 1], [-2, 2, 2, 0]]) * scale,
                 np.array([[0, -2, -1, 1], [1, 0, 3, -1], [3, -3, 0, 3], [3, -1, -3, 0]]) * scale)
    ref = _all_agree(r, weights="theta=3,x=-1,y=-1", top=5)
    assert [s for s, _ in ref][:2] == [("00", "01", "10", "11"), ("00", "11", "01", "10")]


def test_large_hamiltonian_ties() -> None:
    """K = 8, Tx = 1e12 on every arc: the 5,040 Hamiltonian circuits tie, the canonical
    first. The MILP returned a 7-cycle (7e12) as proven; scaled (no longer integral) it
    finds the cost, and says that the order among so many ties is not proven."""
    k = 8
    states = [f"{i:03b}" for i in range(k)]
    tx = np.full((k, k), 1e12) * (1 - np.eye(k))
    z = np.zeros((k, k))
    r = _rewards(tx, z, z, mechanisms=3, states=states)
    e, b, m = (optimize(r, top=3, method=x) for x in METHODS)
    assert _ranked(b) == _ranked(e) and e.best.states == states
    assert m.optimal and [g.cost for g in m.ranked] == [8e12] * 3
    # three distinct Hamiltonian circuits (each state once), the cost proven ...
    assert all(sorted(g.states) == states for g in m.ranked)
    assert len({tuple(g.states) for g in m.ranked}) == 3
    # ... and the order among the 5,040 ties not: the MILP says so (its three are not the
    # canonical first three, which the enumeration and the branch and bound return)
    assert m.stats["tie_break_proven"] is False and m.stats["ties_found"] > 3


def test_the_scale_is_a_power_of_two_and_only_for_large_values() -> None:
    small = build_problem(random_rewards(2, seed=0), Objective(get_task("translate+x")))
    assert milp_scale(small) == 1.0
    big = small.scaled(1e12)
    f = milp_scale(big)
    assert np.log2(f) == round(np.log2(f)) and np.abs(big.T * f).max() <= 4096


def test_ties_of_large_real_costs_follow_the_tie_break() -> None:
    """01,11 (1e12) and 00,01,11 (1e12 + 242.6) tie within TIE_TOL: the shorter wins.
    The branch and bound pruned with an absolute margin and returned the longer one."""
    a = 250000000121.2621
    tx = [[0, a, -974324723568.6218, -655915726005.2427],
          [-711663224486.2878, 0, a, 500000000000.123],
          [-513779556621.5342, -876756554337.4033, 0, a],
          [a, 499999999999.877, -726748944740.3257, 0]]
    z = np.zeros((4, 4))
    for top in (1, 2):
        ref = _all_agree(_rewards(tx, z, z), top=top)
        assert ref[0][0] == ("01", "11")


def test_a_highs_solve_error_is_retried_not_reported_as_a_time_limit() -> None:
    """HiGHS's presolve failed (status 4) on this one; the MILP said 'time limit reached'
    with no time limit and optimal false."""
    r = random_rewards(2, seed=20, low=-3, high=10, with_std=True, with_durations=True)
    _all_agree(r, risk=1.0, top=2)


@pytest.mark.parametrize("method", METHODS)
def test_transition_times_near_zero_are_refused(method: str) -> None:
    """1e-310 s made a rate overflow: the MILP tracebacked, the branch and bound looped
    forever (past --time-limit) and the enumeration said 'stand still'."""
    r = random_rewards(2, seed=3, with_durations=True)
    r.duration_s = np.where(np.eye(4, dtype=bool), 0.0, 1e-310)
    with pytest.raises(UsageError, match="a transition takes at least"):
        optimize(r, task="rotate-", per_second=True, method=method, time_limit=5)


def test_rewards_too_large_to_rank_are_refused() -> None:
    r = random_rewards(2, seed=0)
    r.T["Ty"] = r.T["Ty"] * 1e300
    with pytest.raises(UsageError, match="too large to rank"):
        optimize(r, method="enumerate")


def test_se2_reranks_exactly_the_top_n_with_every_method() -> None:
    """The enumeration re-ranked a candidate list longer than --top 1 and named a gait
    outside it; the other methods re-ranked their own lists."""
    r = _rewards([[0, 1, -2, 2], [0, 0, 0, 2], [-1, -1, 0, 1], [0, 1, 2, 0]],
                 [[0, -1, -2, 2], [-2, 0, -2, -1], [1, 0, 0, -1], [-2, -1, 2, 0]],
                 [[0, -30, -30, 0], [0, 0, -30, 0], [-30, 30, 0, 30], [-30, 0, -30, 0]])
    for top in (1, 3):
        bests = set()
        for m in METHODS:
            res = optimize(r, top=top, method=m)
            assert res.se2_best is not None
            assert res.se2_best.indices in [g.indices for g in res.ranked]
            bests.add(res.se2_best.indices)
        assert len(bests) == 1


@pytest.mark.parametrize("risk", [0.0, 1.0])
def test_the_max_std_boundary_is_the_same_for_every_method(risk: float) -> None:
    """The gait's std is 100 (to rounding): at --max-std 100 - 5e-10 the enumeration
    allowed it, the branch and bound did not."""
    s = 70.71067811865476
    z = np.zeros((2, 2))
    std = {"Tx": np.array([[0, s], [s, 0]]), "Ty": z, "Ttheta": z}
    r = _rewards([[0, 1], [1, 0]], z, z, mechanisms=1, states=["0", "1"], std=std)
    for m in METHODS:
        res = optimize(r, max_std=99.9999999995, risk=risk, method=m)
        assert [g.states for g in res.ranked] == [["0", "1"]], m
        with pytest.raises(UsageError, match="no gait has a cost std <= 99.9999 per cycle"):
            optimize(r, max_std=99.9999, risk=risk, method=m)
