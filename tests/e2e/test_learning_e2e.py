"""Learning end to end over a pty against the emulator (issue #6 checks).

- learn -> optimise -> gait: the chosen translation gait moves the predicted way,
  within 30% of the learned prediction per cycle;
- resume: the learner (a subprocess) is interrupted with Ctrl-C and later killed
  outright; --resume loses no recorded trial and repeats none;
- a fault mid-learning (accelerometer NACK): the run pauses with a clear message,
  keeps its data, and resumes after `manduca clear`;
- the demo's JSON has exactly the documented shape.
"""

from __future__ import annotations

import json
import signal
import time
from collections import Counter
from pathlib import Path

import pytest

from tests.e2e.conftest import manduca

pytestmark = pytest.mark.e2e


def _lines(path: Path) -> list[str]:
    try:
        return path.read_text().split("\n")[:-1]  # complete lines only
    except FileNotFoundError:
        return []


def _wait_lines(path: Path, n: int, proc, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while len(_lines(path)) < n:
        if proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"the learner ended early ({proc.returncode}): {err}")
        assert time.monotonic() < deadline, "the learner made no progress"
        time.sleep(0.01)


def _learned_slots(path: Path) -> list[int]:
    recs = [json.loads(ln) for ln in _lines(path)]
    return [r["slot"] for r in recs if r["kind"] == "learn" and r["ok"]]


# The pipeline's own accuracy (learn -> optimise -> run the gait on board -> measure) is
# checked on the plant's mean mechanics (spread 0). At a real robot's spread (issue #32) the
# inching gaits are near-ties, the run's timing decides which one 20 rounds pick, and one
# reached in another order than the Euler rounds' (capstan history, hil_sim/README.md
# Notes for learning) was measured at 3.8 mm/cycle against 6.8 predicted; the variation's
# effect on learning is tested in test_adaptive_e2e.py and tests/hil_sim/test_plant_variation.py.
@pytest.mark.parametrize("fast_emulator", [{"overrides": {"spread": 0.0}}], indirect=True)
def test_learn_optimise_gait_matches_prediction(fast_emulator, tmp_path):
    from host.device import Device
    from host.gaits import optimize
    from host.learning.estimates import DEFAULT_WEIGHTS
    from host.learning.rundir import RunDir
    from host.learning.session import make_learner, new_meta
    from host.pose.sim import SimPose
    from host.rewards import load

    emu = fast_emulator
    with Device.open(emu.serial_url) as dev:
        pose = SimPose(emulator=emu)
        pose.start(dev)
        run = RunDir.create("e2e", tmp_path)
        # the paper's 20 rounds: the emulated robot's first rounds after calibration differ
        # a little from the later ones, enough to swap two nearly tied gaits with 4 rounds
        meta = new_meta(dev, "e2e", rounds=20, weights=dict(DEFAULT_WEIGHTS), settle_s=0.3,
                        pose=pose)
        run.write_meta(meta)
        make_learner(dev, pose, run, meta).learn()
    rewards = load(run.rewards_path)
    assert sorted(rewards.n.flatten().tolist()) == [0] * 4 + [20] * 12
    best = optimize(rewards, task="translate+x").best
    assert best.states, "the emulated robot should have a translation gait"
    # the gait command, from the CLI, measuring with `--pose sim` found by discovery
    p = manduca("gait", ",".join(best.states), "--cycles", "6", "--dwell", "0.3",
                "--port", emu.serial_url, "--pose", "sim", "--run", str(run.path), "--json")
    out, err = p.communicate(timeout=90)
    assert p.returncode == 0, err
    got = json.loads(out)
    pred, meas = got["predicted"]["x"], got["dx_per_cycle"]
    assert got["cycles"] == 6
    assert pred > 0 and meas > 0, (pred, meas)
    assert abs(meas - pred) <= 0.3 * abs(pred), (meas, pred)
    assert (run.path / "gaits" / f"{'-'.join(best.states)}.json").is_file()


# 20x and 3 rounds leave the Ctrl-C seconds to land mid-run on a loaded machine (2 rounds
# at 40x are over in about 2 s of wall time); the premise is checked before it is sent
@pytest.mark.parametrize("fast_emulator", [{"speed": 20.0}], indirect=True)
def test_resume_after_ctrl_c_and_kill_loses_and_repeats_nothing(fast_emulator, tmp_path):
    url = fast_emulator.serial_url
    args = ["--port", url, "--quiet"]
    trials = tmp_path / "r" / "trials.jsonl"
    p = manduca("learn", *args, "--pose", "sim", "--rounds", "3", "--settle", "0.2",
                "--name", "r", "--runs-dir", str(tmp_path))
    _wait_lines(trials, 6, p)
    assert p.poll() is None, "the learner ended before the Ctrl-C"
    p.send_signal(signal.SIGINT)  # Ctrl-C
    out, err = p.communicate(timeout=30)
    assert p.returncode == 130, err
    assert "the robot was stopped" in err and "--resume" in err
    first = _lines(trials)
    p = manduca("learn", *args, "--resume", str(tmp_path / "r"))
    _wait_lines(trials, len(first) + 6, p)
    p.kill()  # a crash: no chance to clean up
    p.communicate(timeout=30)
    second = _lines(trials)
    assert second[:len(first)] == first  # nothing recorded was lost or rewritten
    p = manduca("learn", *args, "--resume", str(tmp_path / "r"))
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    final = _lines(trials)
    assert final[:len(second)] == second
    slots = _learned_slots(trials)
    assert Counter(slots) == Counter(range(36)), "every scheduled trial exactly once"
    recs = [json.loads(ln) for ln in final]
    assert [r["i"] for r in recs] == list(range(len(recs)))
    rewards = json.loads((tmp_path / "r" / "rewards.json").read_text())
    assert all(rewards["n"][i][j] == 3 for i in range(4) for j in range(4) if i != j)


def test_fault_mid_learning_pauses_keeps_data_and_resumes(fast_emulator, tmp_path):
    emu = fast_emulator
    args = ["--port", emu.serial_url, "--quiet"]
    trials = tmp_path / "f" / "trials.jsonl"
    p = manduca("learn", *args, "--pose", "sim", "--rounds", "2", "--settle", "0.2",
                "--name", "f", "--runs-dir", str(tmp_path))
    _wait_lines(trials, 8, p)
    emu.inject("accel_nack", mech=1)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 1, err
    lines = err.strip().splitlines()
    assert lines[-2].startswith("error: learning paused") and "kept in" in lines[-2], err
    assert lines[-1].startswith("hint: ") and "manduca clear" in lines[-1], err
    assert "--resume" in lines[-1] and "Traceback" not in err
    kept = _lines(trials)
    n_before = len(_learned_slots(trials))
    assert 6 <= n_before < 24
    assert json.loads(kept[-1])["ok"] is False  # the failure is recorded as a failure
    emu.inject("clear")
    c = manduca("clear", "--port", emu.serial_url)
    _, cerr = c.communicate(timeout=30)
    assert c.returncode == 0, cerr
    p = manduca("learn", *args, "--resume", str(tmp_path / "f"))
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    assert _lines(trials)[:len(kept)] == kept
    assert Counter(_learned_slots(trials)) == Counter(range(24))


def test_demo_json_has_the_documented_shape(tmp_path):
    f = tmp_path / "demo.json"
    p = manduca("demo", "--rounds", "2", "--cycles", "3", "--json", str(f),
                "--runs-dir", str(tmp_path / "runs"), "--quiet")
    out, err = p.communicate(timeout=180)
    assert p.returncode == 0, err
    rep = json.loads(f.read_text())
    assert set(rep) == {"preset", "surface", "seed", "rewards", "gaits", "executed", "trials",
                        "wall_s", "device_s", "link"}
    assert (rep["preset"], rep["surface"], rep["seed"]) == ("midline-s", "table", 1)
    assert rep["rewards"]["format"] == "manduca.rewards/1"
    assert set(rep["gaits"]) == {"translate+x", "rotate+", "rotate-"}
    for g in rep["gaits"].values():
        assert {"task", "circuits", "productive", "best", "ranked"} <= set(g)
        assert g["circuits"] == 24
    assert rep["executed"], "at least one gait was run"
    for task, e in rep["executed"].items():
        assert set(e) == {"cycles", "dx_per_cycle", "dy_per_cycle", "dtheta_per_cycle",
                          "predicted"}
        assert e["cycles"] == 3 and set(e["predicted"]) == {"x", "y", "theta"}
        assert rep["gaits"][task]["best"]["states"]
    assert rep["trials"] >= 24 and rep["device_s"] > rep["trials"] * 0.2
    assert isinstance(rep["link"], dict) and rep["link"]
    run_dir = next((tmp_path / "runs").iterdir())
    assert json.loads((run_dir / "report.json").read_text())["trials"] == rep["trials"]
    md = (run_dir / "report.md").read_text()
    assert "Predicted against measured" in md and "plots/matrices.png" in md
    assert "manduca demo" in out
