"""When more circuits tie at the optimum than the tie search collects (MAX_TIES), the
cost is still proven but the canonical order is not, and the answer says so."""

from __future__ import annotations

import numpy as np
import pytest

import host.gaits.milp as milp
from host.gaits import optimize
from host.rewards import Rewards
from host.states import all_states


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

