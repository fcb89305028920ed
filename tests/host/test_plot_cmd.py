"""``manduca plot RUN_DIR`` on damaged run folders: one line naming the file and what is
wrong, exit 2, checked before any figure is drawn."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

import host.rewards
from host.cli.main import build_parser
from host.cli.plot_cmds import TASKS
from host.learning.rundir import RunDir
from host.learning.session import make_learner, new_meta
from host.rewards import load, write_json_atomic
from tests.clihelp import assert_one_error, run
from tests.learning.fakes import FakeDevice, FakePose, run_best_gaits

PNGS = {"matrices.png", "state_graph.png", "trajectories.png", "desired_residual.png",
        "convergence.png"}




@pytest.fixture(scope="module")
def demo_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run folder as `manduca demo` leaves it: learned on the fake robot, then the best
    gait of every task optimised (gaits.json) and executed (gaits/TASK.json)."""
    dev = FakeDevice(noise=0.2, seed=4)
    pose = FakePose(dev)
    run = RunDir.create("demo", tmp_path_factory.mktemp("runs"))
    meta = new_meta(dev, "demo", rounds=2, weights={"x": 1, "y": 1, "theta": 1},
                    settle_s=0.1, pose=pose)
    run.write_meta(meta)
    make_learner(dev, pose, run, meta).learn()
    gaits, _ = run_best_gaits(dev, pose, run.path, load(run.rewards_path), TASKS)
    write_json_atomic(run.path / "gaits.json", gaits)
    return run.path


@pytest.fixture
def run_dir(demo_run: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(demo_run, tmp_path / "run"))


def edit(path: Path, change: Any) -> None:
    path.write_text(json.dumps(change(json.loads(path.read_text()))))


def test_the_demo_run_plots(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "plot", str(run_dir))
    assert code == 0 and err == ""
    assert {Path(p).name for p in out.split()} == PNGS


def _bad_state(d: dict[str, Any]) -> dict[str, Any]:
    d["translate+x"]["best"]["states"] = ["12", "01"]
    return d


def _no_key(key: str) -> Any:
    return lambda d: {k: v for k, v in d.items() if k != key}


def _first_gait_file(run_dir: Path) -> Path:
    return sorted((run_dir / "gaits").glob("*.json"))[0]


@pytest.mark.parametrize("name, damage, words", [
    ("gaits.json", lambda f: f.write_text('{"translate+x": {"best": '),
     ("gaits.json", "cannot read it")),
    ("gaits.json", lambda f: f.write_bytes(b"\xff\xfe\x00"), ("gaits.json", "not UTF-8")),
    ("gaits.json", lambda f: f.write_text("[1, 2]"), ("gaits.json", "not a JSON object")),
    ("gaits.json", lambda f: edit(f, _bad_state), ("gaits.json", "'12'", "00, 01, 10, 11")),
    ("gaits.json", lambda f: edit(f, lambda d: {"rotate+": 3}),
     ("gaits.json", "best.states")),
    ("meta.json", lambda f: edit(f, _no_key("states")), ("meta.json", '"states"')),
    ("meta.json", lambda f: edit(f, lambda d: {**d, "states": ["0", "1"]}),
     ("meta.json", "differ", "rewards.json")),
    ("meta.json", lambda f: edit(f, _no_key("weights")), ("meta.json", '"weights"')),
    ("meta.json", lambda f: f.write_text("[]"), ("meta.json", "not a JSON object")),
    ("meta.json", lambda f: f.write_bytes(b"\xff\xfe{}"), ("meta.json", "not UTF-8")),
    ("rewards.json", lambda f: edit(f, lambda d: {**d, "meta": {"ci95": {"Tx": [[1]]}}}),
     ("rewards.json", "meta.ci95", "4x4")),
    ("gait", lambda f: f.write_text("[1, 2]"), ("gaits/", "not an executed gait")),
    ("gait", lambda f: edit(f, lambda d: {**d, "poses": [[0, 0, 0], [1, "a", 0]]}),
     ("gaits/", "not an executed gait")),
    ("gait", lambda f: edit(f, lambda d: {**d, "poses": [[0, 0, 0, 1], [1, 2]]}),
     ("gaits/", "not an executed gait")),
])
def test_damaged_run_folders(run_dir: Path, capsys: pytest.CaptureFixture[str], name: str,
                             damage: Any, words: tuple[str, ...]) -> None:
    damage(_first_gait_file(run_dir) if name == "gait" else run_dir / name)
    code, out, err = run(capsys, "plot", str(run_dir))
    assert code == 2 and out == ""
    assert_one_error(err, *words)
    assert not (run_dir / "plots").exists()  # refused before any figure


def test_a_lost_pose_still_plots(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A pose the source lost is written as null (NaN): a gap, not a damaged file."""
    edit(_first_gait_file(run_dir),
         lambda d: {**d, "poses": [d["poses"][0], [None] * 4, *d["poses"][2:]]})
    code, out, err = run(capsys, "plot", str(run_dir), "--out", str(run_dir / "p"))
    assert code == 0 and {Path(p).name for p in out.split()} == PNGS


@pytest.mark.parametrize("out", ["k4.json", "k4.json/sub"])
def test_out_that_is_a_file_is_refused_up_front(run_dir: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str],
                                               monkeypatch: pytest.MonkeyPatch,
                                               out: str) -> None:
    (tmp_path / "k4.json").write_text("{}")
    build_parser()  # every command module imported first: none may bind the patched load
    monkeypatch.setattr(host.rewards, "load", lambda *a: pytest.fail("did work first"))
    code, stdout, err = run(capsys, "plot", str(run_dir), "--out", str(tmp_path / out))
    assert code == 2 and stdout == ""
    assert_one_error(err, f"--out {tmp_path / out}", "is a file, not a folder")
    assert (tmp_path / "k4.json").read_text() == "{}"
