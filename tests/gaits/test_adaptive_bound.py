"""The trial lower bound (host.adaptive_bound) against hand derivations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from host.adaptive_bound import kl_bernoulli, lower_bound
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
