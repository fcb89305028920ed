"""The trial lower bound (host.adaptive_bound) against hand derivations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from host.adaptive_bound import kl_bernoulli, kl_floor, lower_bound, walk_bound
from host.rewards import Rewards
from host.states import all_states
from host.synthetic import paper_rewards


def _two_states(tx01: float, tx10: float, ty01: float = 0.0) -> Rewards:
    T = {"Tx": np.array([[0.0, tx01], [tx10, 0.0]]),
         "Ty": np.array([[0.0, ty01], [0.0, 0.0]]), "Ttheta": np.zeros((2, 2))}
    return Rewards(1, 2, all_states(1, 2), T)


def test_kl_bernoulli() -> None:
    assert kl_bernoulli(0.05, 0.95) == pytest.approx(0.9 * math.log(19))
    assert kl_bernoulli(0.3, 0.3) == 0.0


def test_paper_i_shape() -> None:
    """S_I1 = 01,10,11 (15) against S_I2 = 00,10,11,01 (14): they differ in 01->10 against
    01->00 and 00->10, each with x and y coefficient +-1 (|J_y| = 2 for both, away from its
    kink; J_theta = 0 for both, on it). T* = 2·9·(3·sqrt 2)^2 / 1 = 324."""
    b = lower_bound(paper_rewards("i-shape"), "translate+x", sigma=3.0, delta=0.05)
    assert b.best == (1, 2, 3) and b.runner_up == (0, 2, 3, 1) and b.gap == pytest.approx(1.0)
    assert set(b.weights) == {(1, 2), (0, 2), (1, 0)}
    assert all(w == pytest.approx(1 / 3) for w in b.weights.values())
    assert b.t_star == pytest.approx(324.0)
    assert b.trials == pytest.approx(324.0 * 0.9 * math.log(19))


def test_one_circuit_against_standing_still() -> None:
    """K = 2: the gait 0,1 (cost 1 + 2) against standing still; only x counts (y and theta
    are 0, on the kink): T* = 2 sigma^2 (1 + 1)^2 / 3^2."""
    b = lower_bound(_two_states(1.0, 2.0), "translate+x", sigma=3.0, delta=0.1)
    assert b.best == (0, 1) and b.runner_up == () and b.gap == pytest.approx(3.0)
    assert b.t_star == pytest.approx(2 * 9 * 4 / 9)
    assert b.trials == pytest.approx(8.0 * kl_bernoulli(0.1, 0.9))


def test_bound_grows_with_noise_and_confidence() -> None:
    r = paper_rewards("i-shape")
    assert lower_bound(r, "translate+x", 6.0).trials == pytest.approx(
        4 * lower_bound(r, "translate+x", 3.0).trials)
    assert lower_bound(r, "translate+x", 3.0, 0.01).trials > \
        lower_bound(r, "translate+x", 3.0, 0.05).trials


def test_refuses_when_an_alternative_could_cross_a_kink() -> None:
    """J_y = 0.1 for the gait: an alternative that closes a gap of 3 could move it past 0,
    where the linear model of |J_y| is wrong."""
    with pytest.raises(ValueError, match="kink"):
        lower_bound(_two_states(1.0, 2.0, ty01=0.1), "translate+x", sigma=3.0)


def test_refuses_a_tie() -> None:
    with pytest.raises(ValueError, match="not unique"):
        lower_bound(_two_states(1.0, -1.0), "translate+x", sigma=3.0)


# ---------------------------------------------------------------- walk_bound


def _mean_kl_per_trial(truth: Rewards, alt: Rewards, sigma: float) -> float:
    """The largest mean KL per trial of any circuit, computed here from the two robots."""
    from itertools import permutations

    k = truth.K
    kl = sum((np.asarray(alt.T[a]) - np.asarray(truth.T[a])) ** 2
             for a in ("Tx", "Ty", "Ttheta")) / (2 * sigma ** 2)
    best = 0.0
    for n in range(2, k + 1):
        for c in permutations(range(k), n):
            if c[0] == min(c):
                best = max(best, sum(kl[c[t], c[(t + 1) % n]] for t in range(n)) / n)
    return best


def _cost(r: Rewards, cycle: tuple[int, ...]) -> float:
    J = [sum(np.asarray(r.T[a])[cycle[t], cycle[(t + 1) % len(cycle)]]
             for t in range(len(cycle))) for a in ("Tx", "Ty", "Ttheta")]
    return J[0] - abs(J[1]) - abs(J[2])


def test_walk_bound_by_hand_on_two_states() -> None:
    """K = 2: the gait 0,1 (cost 3) against standing still. Every move of the six means
    (two arcs, three axes; y and theta on their kinks) closes the gap one for one, the
    only circulation is (1/2, 1/2), so the least move is shift / 6 on each: a shift of
    gap + margin = 6 costs 3 (6/6)^2 / (2·9) per trial, and E[N] >= 6 kl(0.1, 0.9) - 1."""
    b = walk_bound(_two_states(1.0, 2.0), "translate+x", sigma=3.0, delta=0.1)
    assert b.best == (0, 1) and b.runner_up == () and b.gap == pytest.approx(3.0)
    assert b.margin == pytest.approx(3.0)
    assert b.rate == pytest.approx(3 / 18)
    assert b.trials == pytest.approx(6 * kl_bernoulli(0.1, 0.9) - 1)
    assert b.weights == pytest.approx({(0, 1): 0.5, (1, 0): 0.5})
    truth = _two_states(1.0, 2.0)
    for a in ("Tx", "Ty", "Ttheta"):
        moved = np.asarray(b.alternative.T[a]) - np.asarray(truth.T[a])
        assert np.abs(moved[[0, 1], [1, 0]]) == pytest.approx([1.0, 1.0], abs=1e-4)


def test_walk_bound_on_the_paper_i_shape() -> None:
    """The alternative is a real robot: the runner-up S_I2 beats S_I1 by the gap (1) in
    true costs, and the bound's rate is the largest mean KL per trial of any circuit,
    recomputed here by brute force. It counts the walk and the theta kink, so it is
    well above the 400 trials the issue asks for."""
    r = paper_rewards("i-shape")
    b = walk_bound(r, "translate+x", sigma=3.0, delta=0.05)
    assert b.best == (1, 2, 3) and b.runner_up == (0, 2, 3, 1)
    alt = b.alternative
    assert _cost(alt, b.runner_up) - _cost(alt, b.best) == pytest.approx(1.0, abs=1e-6)
    assert b.rate == pytest.approx(_mean_kl_per_trial(r, alt, 3.0), rel=1e-9)
    assert b.trials == pytest.approx(kl_bernoulli(0.05, 0.95) / b.rate - 1)
    assert b.trials > 500
    # only the decisive means move, and by little (a tenth of sigma)
    moved = sum(np.abs(np.asarray(alt.T[a]) - np.asarray(r.T[a])) for a in alt.T)
    assert moved.max() < 0.8
    assert moved[0, 3] == 0 and moved[3, 0] == 0


def test_walk_bound_grows_as_the_margin_shrinks() -> None:
    r = paper_rewards("i-shape")
    wide = walk_bound(r, "translate+x", 3.0, margin=1.0).trials
    narrow = walk_bound(r, "translate+x", 3.0, margin=0.25).trials
    assert narrow > wide
    assert walk_bound(r, "translate+x", 3.0, delta=0.01).trials > wide
    with pytest.raises(ValueError, match="margin"):
        walk_bound(r, "translate+x", 3.0, margin=0.0)


def test_kl_floor_inverts_kl() -> None:
    q = kl_floor(0.95, 1.0)
    assert 0 < q < 0.95 and kl_bernoulli(0.95, q) == pytest.approx(1.0, rel=1e-6)
    assert kl_floor(0.95, 0.0) == 0.95
    assert kl_floor(0.95, 100.0) == pytest.approx(0.0, abs=1e-12)
