"""The adaptive learning policy on a synthetic robot (host.synthetic)."""

from __future__ import annotations

import numpy as np
import pytest

from host.adaptive import AdaptivePolicy
from host.errors import UsageError
from host.rewards import from_dict
from host.synthetic import SyntheticRobot, paper_rewards

S_I1 = ["01", "10", "11"]


def learn(seed: int, sigma: float, confidence: float, start: int = 0,
          epsilon: float | None = None):
    r = paper_rewards("i-shape")
    robot = SyntheticRobot(r, sigma, seed=seed, start=start)
    pol = AdaptivePolicy(r.states, ("translate+x",), confidence=confidence, seed=seed,
                         max_trials=2000, epsilon=epsilon)
    moves = []
    while not pol.done():
        i, j = pol.next_transition(robot.state)
        assert i == robot.state  # it always starts where the robot is
        _, _, d = robot.move(j)
        pol.observe(i, j, *d)
        moves.append((i, j))
    return pol, moves


def test_starts_with_one_euler_round_from_the_robots_state() -> None:
    pol, moves = learn(seed=0, sigma=1.0, confidence=0.9, start=2)
    first = moves[:12]
    assert len(set(first)) == 12 and all(i != j for i, j in first)
    assert first[0][0] == 2
    assert all(first[t][1] == first[t + 1][0] for t in range(11))  # a walk: chained moves


def test_calibrated_on_a_small_case() -> None:
    """When it claims >= 90% it is right about that often (binomial slack for 40 runs)."""
    right, trials = 0, []
    for seed in range(40):
        pol, _ = learn(seed, sigma=1.0, confidence=0.9)
        # it stopped because it is confident, not on the budget (never reached here)
        assert pol.confidence()["translate+x"] >= 0.9 and pol.trials < 2000, pol.trials
        right += pol.best()["translate+x"] == S_I1
        trials.append(pol.trials)
    assert right >= 33  # P(X <= 32 | n=40, p=0.9) < 5%
    assert np.mean(trials) < 240  # fewer than the paper's 20 fixed rounds


def test_epsilon_stops_sooner_with_a_gait_within_epsilon() -> None:
    """--epsilon 0.5 on Table I: S_I2 is 1 below S_I1, so "within 0.5" still means S_I1;
    the indifference zone only lets the learner stop sooner."""
    right, with_eps, without = 0, [], []
    for seed in range(30):
        pol, _ = learn(seed, sigma=2.0, confidence=0.9, epsilon=0.5)
        # it stopped because it is confident, not on the budget (never reached here)
        assert pol.confidence()["translate+x"] >= 0.9 and pol.trials < 2000, pol.trials
        right += pol.best()["translate+x"] == S_I1
        with_eps.append(pol.trials)
        without.append(learn(seed, sigma=2.0, confidence=0.9)[0].trials)
    assert right >= 24  # P(X <= 23 | n=30, p=0.9) < 5%
    assert np.mean(with_eps) < np.mean(without)


def test_posterior_samples_carry_the_noise_variances_uncertainty() -> None:
    """Each mean's posterior is Student-t: the pooled noise variance is drawn per sample
    (nu = prior dof + pooled dof), so the spread is nu / (nu - 2) times the plug-in one.
    With the plug-in std the ratio is 1, and early claims were overconfident."""
    pol = AdaptivePolicy(["00", "01", "10", "11"], ("translate+x",), seed=1)
    rng = np.random.default_rng(0)
    for _ in range(2):  # every transition twice: 12 pooled degrees of freedom
        for a in range(12):
            pol.observe(int(pol.arc_i[a]), int(pol.arc_j[a]), *rng.normal(0, 3, 3))
    nu = pol.noise_dof + 12
    plug_in = pol._posterior_sd() ** 2  # (3, A)
    spread = pol._sample(200_000).var(axis=0)
    ratio = float((spread / plug_in).mean())
    assert ratio == pytest.approx(nu / (nu - 2), rel=0.02)  # 1.18 here, against 1


def test_string_states_and_outputs() -> None:
    r = paper_rewards("i-shape")
    pol = AdaptivePolicy(r.states, ("translate+x", "rotate+"), confidence=0.9, seed=1)
    robot = SyntheticRobot(r, 0.5, seed=1)
    cur = "00"
    while not pol.done():
        i, j = pol.next_transition(cur)
        assert isinstance(i, str) and i == cur
        pol.observe(i, j, *robot.trial(r.states.index(i), r.states.index(j)))
        cur = j
    assert pol.best() == {"translate+x": S_I1, "rotate+": ["00", "11"]}
    back = from_dict(pol.rewards().to_dict())
    assert back.n is not None and back.n.sum() == pol.trials
    assert set(pol.summary()) >= {"trials", "confidence", "best"}


def test_bad_arguments() -> None:
    states = paper_rewards("i-shape").states
    with pytest.raises(UsageError):
        AdaptivePolicy(states, confidence=1.5)
    with pytest.raises(UsageError):
        AdaptivePolicy(states, tasks=("fly",))
    with pytest.raises(UsageError):
        AdaptivePolicy([f"{i:04b}" for i in range(16)])
    pol = AdaptivePolicy(states)
    with pytest.raises(UsageError):
        pol.observe("00", "12", 1, 2, 3)
    with pytest.raises(UsageError):
        pol.observe("00", "01", float("nan"), 0, 0)
