"""Gait measurement, plots and the report on the fake device."""

import json

import pytest

from host.cli.plot_cmds import make_plots
from host.learning.gaitrun import execute_gait, predicted_per_cycle
from host.learning.rundir import RunDir
from host.learning.session import make_learner, new_meta
from host.report import EXECUTED_KEYS, KEYS, build_report, report_markdown
from host.rewards import load
from tests.learning.fakes import FakeDevice, FakePose, run_best_gaits


@pytest.fixture
def learned(tmp_path):
    dev = FakeDevice(noise=0.2, seed=4)
    run = RunDir.create("g", tmp_path)
    pose = FakePose(dev)
    meta = new_meta(dev, "g", rounds=3, weights={"x": 1, "y": 1, "theta": 1}, settle_s=0.1,
                    pose=pose)
    run.write_meta(meta)
    make_learner(dev, pose, run, meta).learn()
    return dev, pose, run, meta


def test_gait_cycles_are_measured_in_the_robot_frame(learned):
    dev, pose, run, _ = learned
    dev.noise = 0.0
    g = execute_gait(dev, pose, ["10", "11", "01"], 5, 0.1, 0.1)
    assert g.result == "ok" and len(g.per_cycle) == 5
    for dx, dy, dth in g.per_cycle:  # I-shape table: 8 + 8 + 1 mm, -1 -1 + 0 mm
        assert (dx, dy, dth) == pytest.approx((17, -2, 0), abs=1e-9)
    pred = predicted_per_cycle(load(run.rewards_path), ["10", "11", "01"])
    assert pred["x"] == pytest.approx(17, abs=1.0)


def test_rotation_gait_per_cycle_frames(learned):
    dev, pose, _, _ = learned
    dev.noise = 0.0
    g = execute_gait(dev, pose, ["00", "11"], 4, 0.0, 0.1)
    assert [round(c[2], 6) for c in g.per_cycle] == [30.0] * 4
    assert g.mean_per_cycle()["theta"] == pytest.approx(30)


def test_failed_gait_keeps_the_complete_cycles(learned):
    dev, pose, _, _ = learned
    dev.fail = {dev.calls + 1 + 7: ("stall", {"stall"})}  # the 7th cycle transition fails
    g = execute_gait(dev, pose, ["10", "11", "01"], 5, 0.0, 0.1)
    assert g.result == "stall" and len(g.per_cycle) == 2


def test_plots_and_report(learned, tmp_path):
    dev, pose, run, meta = learned
    r = load(run.rewards_path)
    gaits, executed = run_best_gaits(dev, pose, run.path, r, ("translate+x", "rotate+", "rotate-"))
    pngs = make_plots(run.path)
    assert {p.name for p in pngs} == {"matrices.png", "state_graph.png", "trajectories.png",
                                      "desired_residual.png", "convergence.png"}
    assert all(p.stat().st_size > 10_000 for p in pngs)
    rep = build_report(preset="p", surface="s", seed=1, rewards=r, gaits=gaits,
                       executed=executed, trials=37, wall_s=1.0, device_s=20.0, link={"a": 1})
    assert tuple(rep) == KEYS
    assert all(set(e) == set(EXECUTED_KEYS) for e in executed.values())
    json.dumps(rep)  # serialisable as is
    md = report_markdown(rep, meta, pngs, run.path)
    assert "| translate+x |" in md and "![matrices](plots/matrices.png)" in md
    # each chosen gait's row carries P(beats still) and P(beats runner-up) as computed
    row = next(ln for ln in md.splitlines() if ln.startswith("| translate+x |"))
    conf = gaits["translate+x"]["confidence"]
    cells = [c.strip() for c in row.split("|")[1:-1]]
    assert cells[6].startswith(f"{conf['p_beats_still']:.3f}"), row
    ru = conf["p_beats_runner_up"]
    assert cells[7] == ("-" if ru is None else f"{ru:.3f}"), row
