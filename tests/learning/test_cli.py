"""The learn / gait / plot commands against the fake device (no emulator needed)."""

import json

import pytest

from host.cli.main import main


def test_learn_then_resume_then_gait_then_plot(fake, tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["learn", "--pose", "fake", "--rounds", "2", "--name", "t1", "--settle", "0.1",
                 "--runs-dir", str(runs), "--quiet"]) == 0
    run = runs / "t1"
    meta = json.loads((run / "meta.json").read_text())
    assert meta["rounds"] == 2 and meta["pose"]["spec"] == "fake" and meta["settle_s"] == 0.1
    assert meta["firmware"]["board"] == "fake" and "versions" in meta
    rewards = json.loads((run / "rewards.json").read_text())
    assert rewards["format"] == "manduca.rewards/1" and rewards["n"][2][3] == 2
    # resuming a finished run does nothing more and says so
    n = len((run / "trials.jsonl").read_text().splitlines())
    assert main(["learn", "--resume", str(run), "--quiet"]) == 0
    assert len((run / "trials.jsonl").read_text().splitlines()) == n
    assert "already recorded" in capsys.readouterr().err
    assert main(["gait", "10,11,01", "--cycles", "3", "--pose", "fake", "--run", str(run),
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["cycles"] == 3 and out["dx_per_cycle"] > 10 and out["predicted"]["x"] > 10
    assert (run / "gaits" / "10-11-01.json").is_file()
    assert main(["plot", str(run)]) == 0
    pngs = capsys.readouterr().out.split()
    assert len(pngs) == 5 and all(p.endswith(".png") for p in pngs)


@pytest.mark.parametrize("argv,match", [
    (["learn", "--rounds", "0"], "give 1..1000 rounds"),
    (["learn", "--settle", "-1"], "--settle"),
    (["learn", "--epsilon", "0.1"], "go with --adaptive"),
    (["learn", "--adaptive", "--confidence", "1.5"], "--confidence"),
    (["learn", "--adaptive", "--tasks", "fly"], "fly"),
    (["learn", "--adaptive", "--max-trials", "0"], "--max-trials"),
    (["learn", "--weights", "x=oops"], "not a number"),
    (["learn", "--pose", "lidar"], "no such pose source"),
    (["learn", "--resume", "/nonexistent/run"], "not a learning run"),
    (["learn", "--resume", "x", "--rounds", "3"], "--resume continues"),
    (["gait", "10,11,01", "--cycles", "0"], "--cycles"),
    (["gait", "10,12", "--pose", "fake"], "not a state"),
    (["gait", "10,10", "--pose", "fake"], "not a circuit"),
    (["gait", "10,11", "--run", "/nonexistent"], "no such run"),
    (["gait", "10,11", "--pose", "manual"], "single transitions"),
    (["plot", "/nonexistent"], "not a learning run"),
])
def test_bad_input_is_one_line_and_exit_2(fake, argv, match, capsys, tmp_path):
    if "--weights" in argv or "--pose" in argv and argv[0] == "learn":
        argv = [*argv, "--runs-dir", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and match in err and "hint: " in err
    assert "Traceback" not in err


def test_real_robot_needs_a_pose_source(fake, capsys, tmp_path):
    fake.info.capabilities = set()
    assert main(["learn", "--runs-dir", str(tmp_path), "--quiet"]) == 2
    assert "--pose csv:FILE" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # nothing half-made


def test_pause_on_fault_exits_1_and_keeps_data(fake, capsys, tmp_path):
    fake.fail = {6: ("sensor_fault", {"sensor"})}
    assert main(["learn", "--pose", "fake", "--rounds", "1", "--name", "f",
                 "--runs-dir", str(tmp_path), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "learning paused" in err and "--resume" in err
    lines = (tmp_path / "f" / "trials.jsonl").read_text().splitlines()
    assert sum('"kind":"learn"' in ln and '"ok":true' in ln for ln in lines) == 4


@pytest.mark.parametrize("argv,match", [
    (["demo", "--rounds", "0"], "--rounds"),
    (["demo", "--cycles", "0"], "--cycles"),
    (["demo", "--speed", "-1"], "--speed"),
    (["demo", "--settle", "nan"], "--settle"),
    (["demo", "--preset", "nope"], "unknown robot preset"),
    (["demo", "--surface", "ice"], "unknown surface preset"),
])
def test_demo_bad_input(argv, match, capsys, tmp_path):
    assert main([*argv, "--runs-dir", str(tmp_path / "runs")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and match in err and "hint: " in err
    assert not (tmp_path / "runs").exists()  # nothing half-made
