"""``manduca navigate`` without a device: --plan-only output, --json's shape, the plot, and
every bad input as one error line and a hint, exit 2."""

from __future__ import annotations

import json

import pytest

from host.rewards import save
from host.synthetic import paper_rewards
from tests.clihelp import assert_one_error, run


@pytest.fixture
def rewards(tmp_path):
    path = tmp_path / "rewards.json"
    save(paper_rewards("i-shape"), path)
    return str(path)


def test_plan_only_prints_writes_and_plots(capsys, rewards, tmp_path):
    arena = tmp_path / "arena.json"
    arena.write_text(json.dumps({"obstacles": [{"circle": {"x": 150, "y": 75, "r": 40}}]}))
    code, out, err = run(capsys, "navigate", "--rewards", rewards, "--goal", "300,150,90",
                         "--plan-only", "--obstacles", str(arena), "--json",
                         str(tmp_path / "plan.json"), "--plot", str(tmp_path / "plan.png"),
                         "--lattice", "10,15", "--tolerance", "15,15")
    assert code == 0, err
    assert "plan:" in out and "predicted final" in out
    d = json.loads((tmp_path / "plan.json").read_text())
    assert d["states"][0] == "00" and d["start"] == [0.0, 0.0, 0.0]
    assert {"gait", "cycles", "predicted"} <= set(d["segments"][0])
    assert d["predicted_final"] == d["segments"][-1]["predicted"]
    assert d["weight"] == 1.0 and "weight" not in out  # the cheapest plan, said nowhere
    assert d["aim_charge"] == 0.0  # the cheapest plan unless given --aim
    # the states compose, with the file's T, into the predicted final pose
    from host.navigate.poses import compose, wrap

    r = paper_rewards("i-shape")
    p = [0.0, 0.0, 0.0]
    idx = [r.states.index(s) for s in d["states"]]
    for i, j in zip(idx, idx[1:], strict=False):
        p = compose(p, [r.T[a][i, j] for a in ("Tx", "Ty", "Ttheta")]).tolist()
    assert p[:2] == pytest.approx(d["predicted_final"][:2], abs=1e-6)
    assert wrap(p[2] - d["predicted_final"][2]) == pytest.approx(0.0, abs=1e-6)
    assert all(-180.0 <= s["predicted"][2] < 180.0 for s in d["segments"])
    assert (tmp_path / "plan.png").stat().st_size > 1000


@pytest.mark.parametrize("extra, words", [
    (["--tolerance", "0,10"], ["--tolerance", "> 0"]),
    (["--tolerance", "10"], ["--tolerance", "2 numbers"]),
    (["--goal", "1,2"], ["--goal", "3 numbers"]),
    (["--goal", "1,nan,3"], ["--goal"]),
    (["--lattice", "0,5"], ["--lattice"]),
    (["--replan-sigma", "0"], ["--replan-sigma"]),
    (["--top", "0"], ["--top"]),
    (["--max-nodes", "0"], ["--max-nodes"]),
    (["--weight", "0.9"], ["--weight", "1..10"]),
    (["--weight", "inf"], ["--weight"]),
    (["--aim", "-1"], ["--aim", "0..100"]),
    (["--aim", "nan"], ["--aim"]),
    (["--start-state", "21"], ["21"]),
    (["--obstacles", "/nonexistent/arena.json"], ["no such file"]),
    (["--goal", "150,75,0", "--obstacles", "ARENA"], ["inside an obstacle"]),
    (["--json", "/nonexistent/dir/plan.json"], ["--json", "does not exist"]),
    (["--no-adapt"], ["--no-adapt", "--plan-only"]),
])
def test_bad_input_is_one_line(capsys, rewards, tmp_path, extra, words):
    arena = tmp_path / "arena.json"
    arena.write_text(json.dumps({"obstacles": [{"circle": {"x": 150, "y": 75, "r": 40}}]}))
    extra = [str(arena) if x == "ARENA" else x for x in extra]
    args = ["navigate", "--rewards", rewards, "--goal", "300,150,90", "--plan-only", *extra]
    if extra[0] == "--goal":
        args = ["navigate", "--rewards", rewards, "--plan-only", *extra]
    code, _, err = run(capsys, *args)
    assert code == 2
    assert_one_error(err, *words)


@pytest.mark.parametrize("text", ["[1, 2]", "{\"obstacles\": [{\"circle\": {\"x\": 1}}]}",
                                  "{\"obstacles\": [{\"polygon\": [[0, 0], [1, 1]]}]}",
                                  "{\"bounds\": [5, 0, 1, 1]}", "not json", "{\"walls\": []}"])
def test_a_bad_arena_file_is_one_line(capsys, rewards, tmp_path, text):
    arena = tmp_path / "arena.json"
    arena.write_text(text)
    code, _, err = run(capsys, "navigate", "--rewards", rewards, "--goal", "300,150,90",
                       "--plan-only", "--obstacles", str(arena))
    assert code == 2
    assert_one_error(err, str(arena))


def test_a_file_with_no_productive_gait_is_refused(capsys, tmp_path):
    r = paper_rewards("i-shape")
    for a in r.T:
        r.T[a][:] = 0.0
    save(r, tmp_path / "flat.json")
    code, _, err = run(capsys, "navigate", "--rewards", str(tmp_path / "flat.json"),
                       "--goal", "100,0,0", "--plan-only")
    assert code == 2
    assert_one_error(err, "no productive gait")


def test_a_weighted_plan_says_so(capsys, rewards, tmp_path):
    code, out, err = run(capsys, "navigate", "--rewards", rewards, "--goal", "200,0,0",
                         "--plan-only", "--weight", "1.25", "--json", str(tmp_path / "p.json"))
    assert code == 0, err
    assert "weight 1.25: at most 1.25x the lattice's cheapest" in out
    assert json.loads((tmp_path / "p.json").read_text())["weight"] == 1.25


def test_unreachable_is_reported_with_its_reason(capsys, rewards):
    code, _, err = run(capsys, "navigate", "--rewards", rewards, "--goal", "300,150,90",
                       "--plan-only", "--max-nodes", "3")
    assert code == 1
    assert_one_error(err, "unreachable", "stopped after 3 lattice nodes")


def _navigate_run(folder, plan_json):
    from host.navigate.executor import LOG_NAME, RunLog

    folder.mkdir()
    log = RunLog(folder / LOG_NAME)
    log("start", goal=[300, 150, 90], tolerance=[10, 10],
        arena={"obstacles": [{"circle": {"x": 150, "y": 75, "r": 40}}]})
    log("pose", pose=[0, 0, 0], t=0.0, segment=0, cycle=None)
    log("plan", n=0, reason="start", plan=plan_json)
    log("pose", pose=[20, 5, 3], t=1.0, segment=0, cycle=1)
    log("end", arrived=False)
    log.close()
    return folder / LOG_NAME


def test_plot_draws_a_navigation_run_and_refuses_a_damaged_one(capsys, rewards, tmp_path):
    code, _, err = run(capsys, "navigate", "--rewards", rewards, "--goal", "300,150,90",
                       "--plan-only", "--json", str(tmp_path / "plan.json"))
    assert code == 0, err
    f = _navigate_run(tmp_path / "go", json.loads((tmp_path / "plan.json").read_text()))
    code, out, err = run(capsys, "plot", str(tmp_path / "go"))
    assert code == 0, err
    png = tmp_path / "go" / "plots" / "navigate.png"
    assert out.strip() == str(png) and png.stat().st_size > 1000
    lines = f.read_text().splitlines()
    f.write_text("\n".join([lines[0], "{not json", *lines[1:]]) + "\n")
    code, _, err = run(capsys, "plot", str(tmp_path / "go"))
    assert code == 2
    assert_one_error(err, "line 2 is not JSON")


def test_a_plan_that_does_not_hold_exactly_says_so(capsys, tmp_path, monkeypatch):
    """When no repair of the lattice plan's drift holds (forced here: every search after
    the first finds nothing, the search rounding a turning gait's residual at the old
    snap charge), the plan is the lattice's, marked inexact in --json and warned about."""
    from dataclasses import replace

    import numpy as np

    import host.navigate.planner as planner
    from host.navigate.poses import error

    r = paper_rewards("i-shape")
    th = r.T["Ttheta"].copy()
    for a, b in ((1, 2), (2, 3), (3, 1)):
        th[a, b] += 0.4
    path = tmp_path / "rewards.json"
    save(replace(r, T={**r.T, "Ttheta": th}), path)
    first = planner._astar
    calls = []

    def only_the_first(*args, **kw):
        calls.append(1)
        if len(calls) > 1:
            raise planner.Unreachable("forced: no repair")
        return first(*args, **kw)

    monkeypatch.setattr(planner, "SNAP_CHARGE", 3.0)
    monkeypatch.setattr(planner, "_astar", only_the_first)
    code, out, err = run(capsys, "navigate", "--rewards", str(path), "--goal", "300,150,90",
                         "--plan-only", "--json", str(tmp_path / "plan.json"))
    assert code == 0, err
    assert len(calls) == 2 and "warning: composed from the start" in err
    d = json.loads((tmp_path / "plan.json").read_text())
    assert d["exact"] is False
    miss = error(np.array(d["predicted_final"]), np.array([300.0, 150.0, 90.0]))
    assert miss[0] > 10.0 or miss[1] > 10.0  # what the warning is about
