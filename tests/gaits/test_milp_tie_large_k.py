"""Regression: at K = 32 (seed 2) two optimal circuits share the cost, the length and the
first eight states; the MILP once stopped at phase two's tie key (cost, length, first
and second state) and returned the later one. The answer must be the earlier one in the
canonical order (enumeration's tie-break), whichever of the two a solve meets first."""

from __future__ import annotations

import numpy as np

from host.gaits import optimize
from host.gaits.circuits import arcs_of
from host.synthetic import random_rewards

EARLY = (0, 28, 8, 9, 11, 27, 26, 10, 6, 19, 31, 21, 7, 13, 5, 30, 4, 25, 22, 2, 3, 24, 29,
         17, 23, 15, 18, 14, 1, 16, 12, 20)
LATE = (0, 28, 8, 9, 11, 27, 26, 10, 17, 23, 2, 3, 15, 18, 6, 24, 29, 19, 31, 21, 7, 13, 5,
        30, 4, 25, 22, 14, 1, 16, 12, 20)


def _cost(r, cyc: tuple[int, ...]) -> float:
    J = [sum(r.T[a][i, j] for i, j in arcs_of(cyc)) for a in ("Tx", "Ty", "Ttheta")]
    return float(J[0] - abs(J[1]) - abs(J[2]))


def test_k32_tie_search_gives_the_canonical_first_optimal_circuit() -> None:
    r = random_rewards(5, 2, seed=2)
    res = optimize(r, "translate+x", top=1, method="milp")
    assert res.optimal and res.stats["tie_break_proven"]
    assert sorted(EARLY) == sorted(LATE) == list(range(32))  # both Hamiltonian
    assert _cost(r, EARLY) == _cost(r, LATE) == res.best.cost == 299.0  # a real tie
    got = tuple(r.states.index(s) for s in res.best.states)
    assert got == EARLY, np.array(got)
