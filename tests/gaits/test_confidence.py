"""``host.gaits.confidence``: the chosen gait's cost posterior from the learned std and n,
checked against closed forms where the cost is linear, at a kink, and through optimize,
the CLI and the demo report."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import norm

from host.cli.main import main
from host.gaits import optimize
from host.gaits.confidence import CLEAR, SAMPLES, gait_confidence
from host.gaits.tasks import get_task
from host.report import build_report, report_markdown
from host.rewards import Rewards, save
from host.states import all_states

AXES = ("Tx", "Ty", "Ttheta")


def _rewards(T: dict[str, np.ndarray], std: float | dict[str, float] | None = 1.0,
             n: int | None = 16) -> Rewards:
    k = next(iter(T.values())).shape[0]
    m = int(math.log2(k))
    sd = None if std is None else {
        a: np.full((k, k), std if isinstance(std, float) else std[a]) for a in AXES}
    counts = None if n is None else np.full((k, k), n)
    return Rewards(m, 2, all_states(m, 2), {a: np.asarray(T[a], dtype=float) for a in AXES},
                   sd, counts)


def _zero(k: int = 4) -> dict[str, np.ndarray]:
    return {a: np.zeros((k, k)) for a in AXES}


def _binomial_tol(p: float) -> float:
    return 4 * math.sqrt(max(p * (1 - p), 1e-4) / SAMPLES)  # 4 standard errors


def test_linear_cost_matches_the_normal_closed_form() -> None:
    # translate+x on a gait whose J_y and J_theta sit far from 0: the cost is linear
    # there, J_x - J_y - J_theta, so its sd is sqrt(2 arcs x 3 axes) x std / sqrt(n)
    T = _zero()
    T["Tx"][0, 1], T["Tx"][1, 0] = 0.3, 0.2
    T["Ty"][0, 1] = T["Ty"][1, 0] = 5.0
    T["Ttheta"][0, 1] = T["Ttheta"][1, 0] = 5.0
    r = _rewards(T, std=2.0, n=25)
    t = get_task("translate+x")
    mean_cost = float(t.cost(np.array([0.5, 10.0, 10.0])))
    sd = math.sqrt(6) * 2.0 / 5.0
    c = gait_confidence(r, t, (0, 1))
    assert c is not None and c.min_n == 25
    assert abs(c.sd - sd) < 4 * sd / math.sqrt(2 * SAMPLES)  # the sd's sampling error
    p = float(norm.cdf(mean_cost / sd))
    assert abs(c.beats_still - p) < _binomial_tol(p)
    assert c.beats_runner_up is None


def test_a_clear_gait_and_an_unclear_one() -> None:
    T = _zero()
    T["Tx"][0, 1] = T["Tx"][1, 0] = 5.0
    clear = gait_confidence(_rewards(T, std=1.0, n=20), get_task("translate+x"), (0, 1))
    assert clear is not None and clear.clear and clear.beats_still > 0.999
    T["Tx"][0, 1] = T["Tx"][1, 0] = 0.01
    unclear = gait_confidence(_rewards(T, std=1.0, n=20), get_task("translate+x"), (0, 1))
    assert unclear is not None and not unclear.clear and unclear.beats_still < CLEAR


def test_the_kinks_count_noise_against_the_gait() -> None:
    # rotate+ with J_x = J_y = 0: the cost at the means is J_theta > 0, but every draw's
    # |J_x| + |J_y| > 0 pulls it down; the closed form: P(Z_t - |Z_x| - |Z_y| > -m)
    T = _zero()
    T["Ttheta"][0, 1] = 0.05
    r = _rewards(T, std=1.0, n=10)
    c = gait_confidence(r, get_task("rotate+"), (0, 1))
    assert c is not None
    s = math.sqrt(2 / 10)  # the sd of each J_L: 2 arcs of std 1 over sqrt(10)
    z = np.random.default_rng(7).standard_normal((400_000, 3)) * s
    p = float(np.mean(0.05 + z[:, 2] - np.abs(z[:, 0]) - np.abs(z[:, 1]) > 0))
    assert p < 0.5  # below a coin flip, though the mean's cost is positive
    assert abs(c.beats_still - p) < _binomial_tol(p)


def test_runner_up_shares_its_arcs_noise() -> None:
    # best 0 -> 1 -> 2 and runner-up 0 -> 1 -> 3: they share 0 -> 1, so only the other
    # arcs decide between them (linear: J_y, J_theta far from 0 on both)
    T = _zero()
    for a, b_ in ((0, 1), (1, 2), (2, 0), (1, 3), (3, 0)):
        T["Ty"][a, b_] = T["Ttheta"][a, b_] = 4.0
    T["Tx"][1, 2] = 0.5  # best ahead by 0.5 in J_x
    r = _rewards(T, std=1.0, n=9)
    c = gait_confidence(r, get_task("translate+x"), (0, 1, 2), (0, 1, 3))
    assert c is not None
    sd = math.sqrt(4 * 3) / 3.0  # 2 + 2 unshared arcs, 3 axes, std 1 / sqrt(9)
    p = float(norm.cdf(0.5 / sd))
    assert c.beats_runner_up is not None and abs(c.beats_runner_up - p) < _binomial_tol(p)


def test_none_without_std_or_counts_or_with_too_few_trials() -> None:
    T = _zero()
    T["Tx"][0, 1] = 1.0
    t = get_task("translate+x")
    assert gait_confidence(_rewards(T, std=None), t, (0, 1)) is None
    assert gait_confidence(_rewards(T, n=None), t, (0, 1)) is None
    one = _rewards(T, n=20)
    one.n[1, 0] = 1
    assert gait_confidence(one, t, (0, 1)) is None
    assert gait_confidence(_rewards(T), t, ()) is None


def test_seeded_and_repeatable() -> None:
    """Two equal rewards objects give equal results whatever the global RNG holds; another
    seed gives other draws (p near 0.3 here: a new seed moves it), within their error."""
    def fresh() -> Rewards:
        T = _zero()
        T["Tx"][0, 1] = 0.3
        return _rewards(T)

    t = get_task("translate+x")
    np.random.seed(1)
    a = gait_confidence(fresh(), t, (0, 1))
    np.random.seed(2)
    b = gait_confidence(fresh(), t, (0, 1))
    other = gait_confidence(fresh(), t, (0, 1), seed=1)
    assert a is not None and b is not None and other is not None
    assert a == b
    assert 0.15 < a.beats_still < 0.85
    assert other.beats_still != a.beats_still
    assert abs(other.beats_still - a.beats_still) < 2 * _binomial_tol(a.beats_still)


def _learned(tx: float) -> Rewards:
    """The paper-style four states with one gait, 01 <-> 10, of J_x = 2·tx."""
    T = _zero()
    T["Tx"][1, 2] = T["Tx"][2, 1] = tx
    return _rewards(T, std=1.0, n=20)


def test_optimize_reports_it_and_says_when_a_gait_is_not_clear() -> None:
    res = optimize(_learned(3.0), "translate+x", top=3)
    assert res.confidence is not None and res.confidence.clear
    assert res.to_json()["confidence"]["p_beats_still"] > 0.999
    assert not any("Not clearly" in line for line in res.reasoning)
    res = optimize(_learned(0.02), "translate+x", top=3)
    assert res.moves and res.confidence is not None and not res.confidence.clear
    assert any("Not clearly better than standing still" in line for line in res.reasoning)
    # the ranking stays the paper's: by the means
    assert res.best.states == ["01", "10"]


def test_optimize_leaves_it_out_where_it_does_not_apply() -> None:
    learned = _learned(3.0)
    assert optimize(learned, "translate+x", risk=1.0).confidence is None  # another value
    assert optimize(learned, "rotate+").confidence is None  # standing still
    bare = Rewards(learned.mechanisms, 2, learned.states, learned.T)
    res = optimize(bare, "translate+x")
    assert res.confidence is None and res.to_json()["confidence"] is None


def test_cli_marks_an_unclear_gait(tmp_path: Path, capsys) -> None:
    f = tmp_path / "r.json"
    save(_learned(0.02), f)
    assert main(["optimize", str(f), "--task", "translate+x"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "not clear (P(beats standing still)" in out
    assert main(["optimize", str(f), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["confidence"]["p_beats_still"] < CLEAR and d["confidence"]["min_trials"] == 20
    assert d["confidence"]["clear"] is False


@pytest.mark.parametrize("tx, mark", [(3.0, False), (0.02, True)])
def test_demo_report_column(tmp_path: Path, tx: float, mark: bool) -> None:
    r = _learned(tx)
    gaits = {"translate+x": optimize(r, "translate+x").to_json()}
    rep = build_report(preset="i-shape", surface="table", seed=0, rewards=r, gaits=gaits,
                       executed={}, trials=240, wall_s=1.0, device_s=2.0, link={})
    md = report_markdown(rep, {}, [], tmp_path, 1.0)
    row = next(line for line in md.splitlines() if line.startswith("| translate+x"))
    assert ("(not clear)" in row) == mark
