"""Phase one narrowed by the root LP (``host.gaits.narrowing``): levels with reduced-cost
fixing, and the Hamiltonian split. Forced here at K = 4 and 8 (no lexicographic solve,
thresholds down to 2) so that enumeration checks every answer, ties and tie-breaks
included; then the real thing at K = 32 and 64, checked against the LP bound."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from scipy.optimize import OptimizeResult

from host.gaits import TASKS, milp, narrowing, optimize
from host.gaits.circuits import arcs_of
from host.gaits.model import SEPARATION_SHARE
from host.gaits.objective import Objective, build_problem
from host.gaits.tasks import get_task
from host.synthetic import random_rewards
from tests.gaits.test_milp_lexicographic import WEIGHTS, agree, rewards_from


def _force(mp: pytest.MonkeyPatch, mode: str, max_levels: int = narrowing.MAX_LEVELS) -> None:
    """levels, the Hamiltonian split alone, or the race of both (two workers)."""
    mp.setattr(milp, "LEX_MAX_K", 1)
    mp.setattr(narrowing, "HAM_MIN_K", 2)
    mp.setattr(narrowing, "LEVELS_MIN_K", 2 if mode == "levels" else 99)
    mp.setattr(narrowing, "MAX_LEVELS", max_levels)
    mp.setattr(narrowing, "RACE", mode == "race")
    if mode == "race":
        mp.setenv("MANDUCA_SOLVE_WORKERS", "2")


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10**6), st.sampled_from([2, 3]), st.sampled_from([1, 3, 10]),
       st.sampled_from(["levels", "hamiltonian", "race"]), st.sampled_from([1, 8]))
def test_narrowed_phase_one_gives_enumerations_answer(seed: int, m: int, lo: int, mode: str,
                                                      max_levels: int) -> None:
    """Every task, the top 3 (no-goods, then a new narrowing per solve) and weights with
    two penalised axes; one level only (max_levels 1) falls back to the plain solve."""
    r = rewards_from(seed, m, -lo, lo)
    with pytest.MonkeyPatch.context() as mp:
        _force(mp, mode, max_levels)
        for task in TASKS:
            agree(r, 1, task=task)
        agree(r, 3, task="translate+x")
        agree(r, 2, weights=WEIGHTS[seed % len(WEIGHTS)])


@pytest.mark.parametrize("mode, seed, lo, hi, expect", [
    ("hamiltonian", 2, -10, 10, "hamiltonian"),  # the optimum goes through all 8 states
    ("hamiltonian", 6, -10, 10, "hamiltonian, shorter"),  # a 7-state circuit is better
    ("hamiltonian", 0, -10, 10, "none"),  # LP: skipping a state is not clearly worse
    ("levels", 1, -10, 10, "levels"),  # found at the 5th level below the LP bound
    ("levels", 0, -10, 10, "none"),  # 8 levels without a circuit: the plain solve
])
def test_each_way_through_the_narrowing(monkeypatch: pytest.MonkeyPatch, mode: str, seed: int,
                                        lo: int, hi: int, expect: str) -> None:
    r = rewards_from(seed, 3, lo, hi)
    _force(monkeypatch, mode)
    e = optimize(r, "translate+x", top=1, method="enumerate")
    res = optimize(r, "translate+x", top=1, method="milp")
    assert res.stats["narrowing"] == expect
    assert res.optimal and res.stats["tie_break_proven"]
    assert res.best.states == e.best.states and res.best.cost == e.best.cost
    if mode == "levels":
        assert res.stats["level_solves"] >= 1


def _root_bound(r) -> float:
    p = build_problem(r, Objective(get_task("translate+x")))
    model = milp.CycleModel(p, mtz=True)
    c = model.objective(model.arc_value())
    model.separate_lp(c, math.inf)
    out = narrowing.root_duals(model, c)
    assert out is not None
    return out[0]


def test_k64_levels_reach_the_lp_bound() -> None:
    """K = 64, seed 2: the answer's cost, recomputed from the matrices, is the floor of
    the root LP bound, so no circuit can cost more (an independent certificate)."""
    r = random_rewards(6, 2, seed=2)
    res = optimize(r, "translate+x", top=1, method="milp")
    assert res.optimal and res.stats["tie_break_proven"] and res.stats["narrowing"] == "levels"
    cyc = [r.states.index(s) for s in res.best.states]
    assert sorted(cyc) == list(range(64))
    J = [sum(np.asarray(r.T[a])[i, j] for i, j in arcs_of(tuple(cyc)))
         for a in ("Tx", "Ty", "Ttheta")]
    cost = J[0] - abs(J[1]) - abs(J[2])
    assert cost == res.best.cost == math.floor(_root_bound(r) + 1e-6)


@pytest.mark.parametrize("m, seed", [(5, 4), (6, 3)])
def test_a_time_limit_in_the_narrowing_is_not_optimal(m: int, seed: int) -> None:
    """K = 32 (the Hamiltonian split) and K = 64 (levels: seed 3's second level takes
    15-25 s to refute) stopped after 1 s: an unproven circuit and its gap, not nothing."""
    res = optimize(random_rewards(m, 2, seed=seed), "translate+x", top=1, method="milp",
                   time_limit=1.0)
    assert not res.optimal
    # K = 32: the split and the levels race (either may stop first)
    assert res.stats["narrowing"] in (("hamiltonian", "levels") if m == 5 else ("levels",))
    assert len(res.best.states) >= 2 and res.gap is not None and 0 < res.gap < 0.1
    assert res.to_json()["gap"] == res.gap
    assert res.to_json()["tie_break_proven"] is None  # the cost's ties were not searched


def _model(m: int, seed: int) -> tuple[milp.CycleModel, np.ndarray]:
    r = random_rewards(m, 2, seed=seed)
    model = milp.CycleModel(build_problem(r, Objective(get_task("translate+x"))), mtz=True)
    return model, model.objective(model.arc_value())


def test_the_lp_separation_leaves_the_solves_after_it_their_time() -> None:
    """The root LP's cutting planes stop at SEPARATION_SHARE of the time left (K = 64
    with x = 1 on every arc they took all of --time-limit 30, and the answer came 12 s
    late): with no time left no LP is solved; with time, cuts are found."""
    model, c = _model(5, 0)
    assert model.separate_lp(c, time.perf_counter() - 1.0) is None
    assert model.lp_solves == 0 and not model.cuts
    bound = model.separate_lp(c, time.perf_counter() + 600.0)
    assert bound is not None and model.lp_solves > 1 and model.cuts
    assert 0 < SEPARATION_SHARE < 1


def _satisfies(model: milp.CycleModel, v: np.ndarray) -> bool:
    con, b = model.constraints(), model.bounds()
    Av = con.A @ v
    return bool(np.all(Av >= con.lb - 1e-9) and np.all(Av <= con.ub + 1e-9)
                and np.all(v >= b.lb) and np.all(v <= b.ub))


@settings(max_examples=30, deadline=None)
@given(st.permutations(range(16)), st.integers(2, 16))
def test_a_circuits_variables_satisfy_the_model(order: list[int], length: int) -> None:
    """solution_of gives every variable of a circuit (degrees, root, |J|, MTZ order) so
    that it satisfies the model, and its objective is the circuit's cost."""
    model, c = _model(4, 0)
    cyc = milp.canonical(order[:length])
    v = narrowing.solution_of(model, cyc)
    assert _satisfies(model, v)
    assert -(c @ v) == pytest.approx(milp.exact_value(model.p, cyc))
    model.no_good(cyc)
    assert not _satisfies(model, v)


def test_the_heuristic_incumbent_respects_the_models_rows() -> None:
    """After a time limit the heuristic's circuit is the unproven answer, with the gap to
    the narrowing's bound, or the proven one when it reaches that bound; forbidden by a
    row (a no-good, as for --top N) it is not used (here it was the only circuit of its
    cost the heuristic met: no answer)."""
    from host.gaits.heuristic import best_circuit

    model, c = _model(5, 0)
    p = model.p
    hc, _, _ = best_circuit(p.T, p.task.a, p.task.b)
    cost = milp.exact_value(p, hc)
    model.upper = cost + 3

    def incumbent():
        res = type("Res", (), {})()
        return narrowing._heuristic_incumbent(model, res, math.inf,
                                              lambda cy: milp.exact_value(p, cy))

    out = incumbent()
    assert out is not None and out[1] == [hc] and out[0].status == 1
    assert _satisfies(model, out[0].x) and -out[0].fun == cost
    assert out[0].mip_gap == pytest.approx(3 / (cost + 3))
    model.upper = cost  # the circuit reaches the narrowing's bound: that proves it
    out = incumbent()
    assert out is not None and out[0].status == 0 and out[0].mip_gap == 0.0
    model.no_good(hc)
    assert incumbent() is None


def test_an_unproven_circuit_at_the_time_limit_gives_way_to_a_better_heuristic_one(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """When the time runs out with the solver's circuit unproven, the heuristic's circuit
    is the answer if it costs more (K = 32 seed 4, --time-limit 2: HiGHS had 284, the
    heuristic 296), with its gap to the narrowing's bound; never one that costs less."""
    from host.gaits.heuristic import best_circuit

    model, c = _model(5, 4)
    p = model.p
    cost_of = lambda cy: milp.exact_value(p, cy)  # noqa: E731
    hc, h_cost, _ = best_circuit(p.T, p.task.a, p.task.b)

    def timed_out(weak):
        def solve_mip(*_a, **_kw):
            res = OptimizeResult()  # pickles: the race's children return it
            res.x, res.status, res.fun = narrowing.solution_of(model, weak), 1, -cost_of(weak)
            res.mip_gap, res.mip_dual_bound = 0.5, -10 * h_cost
            return res, [weak]
        return solve_mip

    weak = milp.canonical(tuple(range(model.k)))  # 0 -> 1 -> ... -> 31: far worse
    assert cost_of(weak) < h_cost
    monkeypatch.setattr(model, "solve_mip", timed_out(weak))
    res, cycles, _ = narrowing.narrowed_solve(model, c, time.perf_counter() + 60, cost_of)
    assert cycles == [hc] and -res.fun == h_cost and res.status == 1
    assert model.upper is not None and res.mip_gap == pytest.approx(
        (model.upper - h_cost) / model.upper)
    monkeypatch.setattr(model, "solve_mip", timed_out(hc))  # as good: the solver's stays
    res, cycles, _ = narrowing.narrowed_solve(model, c, time.perf_counter() + 60, cost_of)
    assert cycles == [hc] and res.mip_gap == 0.5


# ----------------------------------------------------------------- non-integral costs
# Learned rewards are means: real numbers. Their levels are B - unit·g below the LP
# bound B (no unit grid), and the tie search asks one level: a circuit of cost >= C?

def _force_real(mp: pytest.MonkeyPatch, gaps: tuple[float, ...] = narrowing.REAL_GAPS
                ) -> None:
    mp.setattr(narrowing, "LEVELS_MIN_K", 2)
    mp.setattr(narrowing, "REAL_GAPS", gaps)


def _halves(seed: int, m: int, lo: int) -> object:
    """Multiples of 0.5 in [-lo/2, lo/2]: not integral, and full of exact ties."""
    r = rewards_from(seed, m, -lo, lo)
    r.T = {a: v / 2 for a, v in r.T.items()}
    return r


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10**6), st.sampled_from([2, 3]), st.sampled_from([1, 3, 10]),
       st.booleans(), st.sampled_from([narrowing.REAL_GAPS, (0.05,), (0.2, 0.5, 1.0, 3.0)]),
       st.sampled_from(sorted(TASKS)))
# hypothesis found it: with -y=1,x=-2 the second of --top 2 ties with a shorter circuit of
# cost 1.0 exactly, which the tie search (floor 1e-6 below) lost to HiGHS's tolerance
@example(seed=1000000, m=2, lo=3, halves=True, gaps=narrowing.REAL_GAPS, task="rotate+")
def test_non_integral_levels_give_enumerations_answer(seed: int, m: int, lo: int,
                                                      halves: bool, gaps, task: str) -> None:
    """Uniform reals, or halves (ties everywhere: the tie search's level decides them);
    gaps that find the optimum at some level, or one tiny gap whose refusal falls back to
    the plain solve. A task, the top 3 and custom weights."""
    r = _halves(seed, m, lo) if halves else rewards_from(seed, m, -lo, lo, integer=False)
    with pytest.MonkeyPatch.context() as mp:
        _force_real(mp, gaps)
        agree(r, 1, task=task)
        agree(r, 3, task="translate+x")
        agree(r, 2, weights=WEIGHTS[seed % len(WEIGHTS)])


@pytest.mark.parametrize("gaps, expect", [
    (narrowing.REAL_GAPS, "levels"),  # found at a level below the LP bound
    ((1e-9,), "none"),  # the one level is above the optimum: the plain solve
])
def test_non_integral_levels_each_way(monkeypatch: pytest.MonkeyPatch, gaps, expect: str
                                      ) -> None:
    r = rewards_from(3, 3, -10, 10, integer=False)
    _force_real(monkeypatch, gaps)
    e = optimize(r, "translate+x", top=1, method="enumerate")
    res = optimize(r, "translate+x", top=1, method="milp")
    assert res.stats["narrowing"] == expect
    assert res.optimal and res.stats["tie_break_proven"]
    assert res.best.states == e.best.states and res.best.cost == pytest.approx(e.best.cost)
    # phase one's levels (or its one refused level) and the tie search's one level
    assert res.stats["level_solves"] >= 2


def test_k64_learned_looking_rewards_levels_agree_with_the_plain_solve(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """K = 64, the structured M-limb generator (real-valued, like learned means): the
    levels' answer is the plain phase one's, circuit and cost (both then check ties with
    the one level: without it the plain solve's tie search takes 20 s here)."""
    from host.synthetic import limb_rewards

    r = limb_rewards(6, 2, seed=3)
    res = optimize(r, "translate+x", top=1, method="milp")
    assert res.stats["narrowing"] == "levels" and res.optimal
    monkeypatch.setattr(narrowing, "LEVELS_MIN_K", 99)
    plain = optimize(r, "translate+x", top=1, method="milp")
    assert plain.stats["narrowing"] == "none" and plain.optimal
    assert res.best.states == plain.best.states
    assert res.best.cost == pytest.approx(plain.best.cost)


def test_a_time_limit_in_the_non_integral_levels_is_not_optimal() -> None:
    """K = 64, the M-limb generator, seed 1 (15 s in all), stopped after 1 s: an
    unproven circuit with a finite gap to the last refused level."""
    from host.synthetic import limb_rewards

    r = limb_rewards(6, 2, seed=1)
    res = optimize(r, "translate+x", top=1, method="milp", time_limit=1.0)
    assert not res.optimal and res.stats["narrowing"] == "levels"
    assert len(res.best.states) >= 2 and res.gap is not None and 0 < res.gap < 0.1
