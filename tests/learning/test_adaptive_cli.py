"""`manduca learn --adaptive` from the CLI against the fake device: what it reports at the
end, and the adaptive options that are refused before anything moves."""

import json

import pytest

from host.cli.main import main


@pytest.fixture
def fake_seed() -> int:
    return 5


@pytest.mark.parametrize("argv,match", [
    (["learn", "--confidence", "0.99"], "--confidence go with --adaptive"),
    (["learn", "--confidence", "0.95", "--epsilon", "1"], "--confidence, --epsilon go with"),
    (["learn", "--adaptive", "--epsilon", "-1"], "--epsilon -1.0"),
    (["learn", "--adaptive", "--epsilon", "nan"], "--epsilon nan"),
    (["learn", "--resume", "x", "--adaptive"], "own mode and adaptive settings"),
    (["learn", "--resume", "x", "--confidence", "0.9"], "own mode and adaptive settings"),
])
def test_adaptive_options_refused_before_anything_moves(fake, argv, match, capsys, tmp_path):
    assert main([*argv, "--pose", "fake", "--runs-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and match in err and "hint: " in err
    assert fake.calls == 0 and not list(tmp_path.iterdir())  # nothing moved, no run dir


def test_adaptive_run_reports_confidence_gaits_and_trials(fake, tmp_path, capsys):
    assert main(["learn", "--adaptive", "--tasks", "translate+x", "--pose", "fake",
                 "--name", "a", "--runs-dir", str(tmp_path), "--quiet", "--settle", "0.1"]) == 0
    err = capsys.readouterr().err
    a = json.loads((tmp_path / "a" / "rewards.json").read_text())["meta"]["adaptive"]
    n = a["learning_trials"]
    assert 12 <= n < 240 and a["confident"] and a["confidence"]["translate+x"] >= 0.95
    # the end of the output: why it stopped, trials used against 20 fixed rounds, per task
    # the gait and the confidence reached, one line each (no wrapping on a narrow stderr)
    assert "adaptive learning stopped: the gaits are known with the confidence asked (0.95)\n" \
        in err
    assert f"  used {n} learning trials and " in err and "20 fixed rounds: 240" in err
    line = next(ln for ln in err.splitlines() if ln.startswith("  translate+x: "))
    assert "confidence " in line and "P(it is the best)" in line and "below" not in line
    gait = line.split(": ", 1)[1].split(";")[0]
    assert gait.split(" → ")[0] == gait.split(" → ")[-1]  # a closed cycle, as `optimize` shows
