"""Trial-to-trial variation like a real robot's (issue #32), from the mechanics.

A 20-round fixed-schedule learning run (the host's Euler rounds, hil_sim lockstep, the real
firmware) measures each transition's Tx in the robot frame at its start, as the host's
`sim` pose source does. A real robot of this kind scatters with a median per-transition std
of 30-80 % of the median |mean| (pMFC's 16-state robot: 3.2 mm against 4.5 mm, 72 %); the
plant's variation mechanisms (hil_sim/csrc/plant_vary.c), all scaled by `spread`, must give
that at the default spread and nothing at spread 0. No noise is added to the pose: the
scatter comes from friction and contact geometry, so it is state dependent.
"""

from __future__ import annotations

import math
import statistics as st
from typing import Any

import pytest

from host.learning.schedule import euler_round
from tests.hil_sim.test_plant_harness import Sim

STATES = ["00", "01", "10", "11"]
PRESETS = {"i-shape": 56.0, "midline-s": 30.0, "simple-s": 4.0}


def learn_tx(rounds: int, seed: int = 1, **params: Any) -> dict[tuple[str, str], list[float]]:
    sim = Sim(seed=seed, **params)
    sim.boot()
    sim.set_state("00")
    sim.step(300)
    out: dict[tuple[str, str], list[float]] = {}
    for _ in range(rounds):
        for a, b in euler_round(STATES, "00"):
            x0, y0, th0 = sim.pose()
            done = sim.set_state(b)
            assert done.fields["result"] == 0, (a, b, done)
            sim.step(300)
            x1, y1, _ = sim.pose()
            c, s = math.cos(math.radians(th0)), math.sin(math.radians(th0))
            out.setdefault((a, b), []).append(c * (x1 - x0) + s * (y1 - y0))
    return out


def spread_ratio(tx: dict[tuple[str, str], list[float]]) -> float:
    """Median per-transition std over median per-transition |mean| (issue #32)."""
    stds = [st.stdev(v) for v in tx.values()]
    means = [abs(st.mean(v)) for v in tx.values()]
    return st.median(stds) / st.median(means)


@pytest.mark.parametrize("robot", list(PRESETS))
def test_default_spread_is_a_real_robots(robot: str) -> None:
    ratio = spread_ratio(learn_tx(20, d_mm=PRESETS[robot]))
    assert 0.3 <= ratio <= 0.8, ratio


def test_spread_zero_is_the_deterministic_plant() -> None:
    tx = learn_tx(5, d_mm=PRESETS["midline-s"], spread=0.0)
    assert spread_ratio(tx) < 0.05, tx


def test_spread_scales_the_variation_together() -> None:
    half = spread_ratio(learn_tx(8, d_mm=PRESETS["midline-s"], spread=0.5))
    full = spread_ratio(learn_tx(8, d_mm=PRESETS["midline-s"], spread=1.0))
    assert 0.05 < half < full, (half, full)


def test_a_seed_repeats_at_every_spread() -> None:
    for spread in (0.0, 1.0, 2.5):
        a = learn_tx(1, seed=7, d_mm=30.0, spread=spread)
        b = learn_tx(1, seed=7, d_mm=30.0, spread=spread)
        assert a == b, spread
    assert learn_tx(1, seed=7, d_mm=30.0) != learn_tx(1, seed=8, d_mm=30.0)


@pytest.mark.parametrize("knob", ["mu_seat_var", "psi_star_jitter_deg", "channel_mu_var"])
def test_each_mechanism_varies_the_rewards_on_its_own(knob: str) -> None:
    """Each mechanism alone (the others and the floor field off) moves the rewards."""
    off = {"mu_seat_var": 0.0, "psi_star_jitter_deg": 0.0, "channel_mu_var": 0.0, "mu_var": 0.0}
    base = learn_tx(3, d_mm=30.0, **off)
    alone = learn_tx(3, d_mm=30.0, **dict(off, **{knob: {"mu_seat_var": 0.03,
                                                        "psi_star_jitter_deg": 1.5,
                                                        "channel_mu_var": 0.2}[knob]}))
    assert spread_ratio(base) < 0.05, base
    assert spread_ratio(alone) > 0.01, alone
