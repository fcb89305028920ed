"""When more circuits tie at the optimum than the tie search collects (MAX_TIES), the
cost is still proven but the canonical order is not, and the answer says so."""

from __future__ import annotations

import time

import numpy as np
import pytest

import host.gaits.milp as milp
from host.gaits import optimize
from host.rewards import Rewards
from host.states import all_states
from host.synthetic import random_rewards


def _all_tied(k: int = 9, m: int = 2, p: int = 3) -> Rewards:
    """Every transition +0.5 on x: every Hamiltonian circuit costs 4.5 (non-integral, so the
    one-solve lexicographic path is not taken)."""
    T = {"Tx": 0.5 * (np.ones((k, k)) - np.eye(k)), "Ty": np.zeros((k, k)),
         "Ttheta": np.zeros((k, k))}
    return Rewards(m, p, all_states(m, p), T)


def test_a_capped_tie_search_is_reported(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(milp, "MAX_TIES", 2)
    res = optimize(_all_tied(), "translate+x", top=1, method="milp")
    assert res.optimal and res.best.cost == pytest.approx(4.5)
    assert res.stats["tie_break_proven"] is False and res.stats["ties_found"] == 3
    assert any("canonical order was only checked among those 3" in ln for ln in res.reasoning)
    assert res.to_json()["tie_break_proven"] is False


def test_an_uncapped_tie_search_is_proven_in_json() -> None:
    """K = 4: the 6 Hamiltonian circuits tie, the search collects them all and keeps the
    first in the canonical order."""
    r = _all_tied(4, 2, 2)
    d = optimize(r, "translate+x", top=1, method="milp").to_json()
    assert d["optimal"] is True and d["tie_break_proven"] is True
    assert d["best"]["states"] == list(r.states)



def _limit_when(monkeypatch: pytest.MonkeyPatch, when) -> None:
    """Every HiGHS solve of a model for which ``when(model)`` holds ends as at a time
    limit: no circuit, status 1."""
    real = milp.CycleModel.solve_mip

    def limited(self, c, deadline, cutoff=None, exact=False, options=None):
        if when(self):
            res, _ = real(self, c, time.perf_counter() + 1e3, cutoff, exact, options)
            res.x, res.status = None, 1
            return res, []
        return real(self, c, deadline, cutoff, exact, options)

    monkeypatch.setattr(milp.CycleModel, "solve_mip", limited)


def _limit_after_the_cost(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every solve after the cost is proven (phase two's probes, the tie search)."""
    _limit_when(monkeypatch, lambda model: model.cost_proven_at is not None)


@pytest.mark.parametrize("where", ["probing", "tie search"])
def test_time_limit_after_the_cost_keeps_the_cost_proven(
        monkeypatch: pytest.MonkeyPatch, where: str) -> None:
    """The cost was proven before the time ran out: optimal, gap 0, the optimum's cost,
    and only the tie-break unproven (it said optimal false, gap inf, at K = 64 seed 3).
    Integral costs go to phase two's probes; the all-tied non-integral ones (K = 4, six
    tied circuits) to the tie search."""
    monkeypatch.setattr(milp, "LEX_MAX_K", 1)  # no lexicographic solve
    r = random_rewards(3, 2, seed=1, low=-1, high=1) if where == "probing" \
        else _all_tied(4, 2, 2)
    best = optimize(r, "translate+x", top=1, method="enumerate").best.cost
    _limit_after_the_cost(monkeypatch)
    res = optimize(r, "translate+x", top=1, method="milp")
    assert res.optimal and res.gap == 0.0 and res.best.cost == pytest.approx(best)
    assert res.stats["tie_break_limit"] is True
    d = res.to_json()
    assert d["optimal"] is True and d["tie_break_proven"] is False
    assert any("time limit ran out in the tie-break" in ln for ln in res.reasoning)


def test_time_limit_before_the_top_n_are_found_is_not_optimal(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(milp, "LEX_MAX_K", 1)
    _limit_after_the_cost(monkeypatch)
    res = optimize(random_rewards(3, 2, seed=1), "translate+x", top=3, method="milp")
    assert not res.optimal and len(res.ranked) == 1


def _limit_after_the_first(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every solve after the first gait is proven and kept (the runners-up's)."""
    _limit_when(monkeypatch, lambda model: model.ceiling is not None)


def test_a_time_limit_on_a_runner_up_keeps_the_best_proven(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        tmp_path) -> None:
    """The time ran out while --top 3 looked for the second gait: not optimal, but place 1
    is proven, and the text, the JSON and the CLI's last line say so (they said "time
    limit reached, gap ..." as if the best gait were unproven)."""
    from host.cli.main import main
    from host.rewards import save

    monkeypatch.setattr(milp, "LEX_MAX_K", 1)
    r = random_rewards(3, 2, seed=1)
    best = optimize(r, "translate+x", top=1, method="enumerate").best
    _limit_after_the_first(monkeypatch)
    res = optimize(r, "translate+x", top=3, method="milp")
    assert not res.optimal and res.proven_places == 1
    assert res.best.indices == best.indices
    assert res.to_json()["proven_places"] == 1
    assert any("the best proven optimal; time limit reached at place 2" in ln
               for ln in res.reasoning)
    f = tmp_path / "r.json"
    save(r, f)
    assert main(["optimize", str(f), "--top", "3", "--method", "milp"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "optimal (from place 2 on: time limit reached" in out


@pytest.mark.parametrize("method", ["enumerate", "milp"])
def test_every_place_is_proven_without_a_time_limit(method: str) -> None:
    res = optimize(random_rewards(3, 2, seed=1), "translate+x", top=4, method=method)
    assert res.optimal and res.proven_places == len(res.ranked) == 4
    assert res.to_json()["proven_places"] == 4
