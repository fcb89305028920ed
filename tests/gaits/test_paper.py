"""The optimiser on the paper's Table I (section Experiments)."""

from __future__ import annotations

import pytest

from host.gaits import optimize, score
from host.synthetic import paper_rewards

SHAPES = ("i-shape", "midline-s", "simple-s")
S_I1 = ["01", "10", "11"]  # 10 -> 11 -> 01 -> 10, canonical rotation
S_H = ["00", "11"]


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("method", ["enumerate", "milp"])
def test_translation_is_the_inching_gait(shape: str, method: str) -> None:
    res = optimize(paper_rewards(shape), task="translate+x", method=method)
    assert res.best.states == S_I1
    assert res.circuits == 24
    assert res.optimal


@pytest.mark.parametrize("shape, direction", [("i-shape", "rotate+"), ("midline-s", "rotate-"),
                                              ("simple-s", "rotate-")])
def test_rotation_is_the_hop_in_the_tables_direction(shape: str, direction: str) -> None:
    r = paper_rewards(shape)
    res = optimize(r, task=direction)
    assert res.best.states == S_H
    other = "rotate-" if direction == "rotate+" else "rotate+"
    assert optimize(r, task=other).best.states == []  # the other way: nothing beats standing


def test_i_shape_numbers() -> None:
    r = paper_rewards("i-shape")
    res = optimize(r, task="translate+x", top=3)
    assert res.best.cost == 15.0
    assert res.best.J == {"x": 17.0, "y": -2.0, "theta": 0.0}
    assert [g.cost for g in res.ranked] == [15.0, 14.0, 1.0]
    assert score(r, ["10", "11", "01"]) == {"x": 17.0, "y": -2.0, "theta": 0.0}
    assert score(r, ["10", "11", "01", "10"]) == score(r, ["11", "01", "10"])  # any rotation


def test_json_contract() -> None:
    d = optimize(paper_rewards("i-shape"), task="translate+x", top=2).to_json()
    assert list(d) == ["task", "circuits", "productive", "best", "ranked", "method", "optimal",
                       "gap", "tie_break_proven", "proven_places", "confidence"]
    assert d["best"]["states"] == S_I1 and set(d["best"]["J"]) == {"x", "y", "theta"}
    assert d["productive"] == 3 and d["method"] == "enumerate" and d["optimal"] is True
    assert len(d["ranked"]) == 2 and d["gap"] == 0.0 and d["tie_break_proven"] is True
    assert d["confidence"] is None  # Table I has means only, no std or n


def test_standing_still_is_said_plainly() -> None:
    res = optimize(paper_rewards("midline-s"), task="translate+y")
    assert res.best.states == [] and not res.moves
    assert any("No gait beats standing still" in line for line in res.reasoning)
    assert res.to_json()["best"]["states"] == []
