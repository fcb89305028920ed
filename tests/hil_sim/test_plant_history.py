"""A transition's reward depends on its two states, and on what README "Physics" (Notes for
learning) says besides: the plant carries no numerical memory from one transition to the
next. With the trial-to-trial variation off (spread 0: a uniform floor, contacts that
re-seat alike, sharp critical angles, uniform channel friction) every (predecessor,
transition) repeats to a few um; the only history left is the channel's capstan
hysteresis (a state 01 reached from 11 keeps the front tendon stuck at its 11
shortening), which is physics and about 1 mm on 01 -> 10."""

from __future__ import annotations

import math
import random
import statistics as st
from collections import defaultdict

import pytest

from tests.hil_sim.test_plant_harness import Sim

STATES = ["00", "01", "10", "11"]


def walk(steps: int, spread: float) -> dict[tuple[str, str, str], list[float]]:
    """Seeded random walk over the states; Tx of each transition keyed (pred, from, to)."""
    sim = Sim(seed=1, d_mm=30.0, spread=spread)
    sim.boot()
    rng = random.Random(5)
    prev, cur = "", "00"
    sim.set_state(cur)
    sim.step(200)
    out: dict[tuple[str, str, str], list[float]] = defaultdict(list)
    for _ in range(steps):
        nxt = rng.choice([s for s in STATES if s != cur])
        x0, y0, th0 = sim.pose()
        done = sim.set_state(nxt)
        assert done.fields["result"] == 0, (cur, nxt, done)
        sim.step(200)
        x1, y1, _ = sim.pose()
        c, s = math.cos(math.radians(th0)), math.sin(math.radians(th0))
        if prev:
            out[(prev, cur, nxt)].append(c * (x1 - x0) + s * (y1 - y0))
        prev, cur = cur, nxt
    return out


@pytest.fixture(scope="module")
def flat() -> dict[tuple[str, str, str], list[float]]:
    return walk(240, spread=0.0)


def test_on_a_uniform_floor_each_predecessor_and_transition_repeats(flat) -> None:
    repeated = {k: v for k, v in flat.items() if len(v) >= 3}
    assert len(repeated) >= 20, sorted(flat)
    for key, xs in repeated.items():
        # exact ties (the hop strokes, both ends switching material together) may wobble
        tol = 0.15 if {key[1], key[2]} == {"00", "11"} else 0.05
        assert max(xs) - min(xs) < tol, (key, xs)


def test_the_hop_states_do_not_remember_how_they_were_reached(flat) -> None:
    for trans in (("11", "00"), ("00", "11"), ("00", "10"), ("11", "10")):
        means = [st.mean(v) for k, v in flat.items() if k[1:] == trans]
        assert len(means) >= 2 and max(means) - min(means) < 0.1, (trans, means)


def test_capstan_hysteresis_is_the_history_that_remains(flat) -> None:
    after_11 = st.mean(flat[("11", "01", "10")])
    after_00 = st.mean(flat[("00", "01", "10")])
    # the front tendon stuck at its 11 shortening: a larger psi, a longer stroke
    assert 0.5 < after_11 - after_00 < 1.5, (after_11, after_00)
