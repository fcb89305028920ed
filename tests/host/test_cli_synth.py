"""``manduca synth``: the files it writes are the tests' and the bench's instances, and
every bad option is one line, exit 2, with nothing written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from host.cli.main import main
from host.rewards import load
from host.synthetic import limb_rewards, paper_rewards, random_rewards


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def same(a, b) -> bool:
    return (a.states == b.states and a.mechanisms == b.mechanisms
            and a.behaviours == b.behaviours
            and all(np.array_equal(a.T[k], b.T[k]) for k in ("Tx", "Ty", "Ttheta")))


def test_random_is_the_bench_instance(tmp_path: Path, capsys) -> None:
    f = tmp_path / "k32.json"
    code, out, _ = run(capsys, "synth", "random", "-M", "5", "--seed", "3", "-o", str(f))
    assert code == 0 and "K = 32 states" in out
    r = load(f)
    assert same(r, random_rewards(5, 2, seed=3)) and r.std is None
    assert not same(r, random_rewards(5, 2, seed=4))


def test_random_options(tmp_path: Path, capsys) -> None:
    f = tmp_path / "r.json"
    code, _, _ = run(capsys, "synth", "random", "-M", "3", "--range=-2,3", "--std",
                     "--durations", "-o", str(f))
    r = load(f)
    assert code == 0 and same(r, random_rewards(3, 2, low=-2, high=3, with_std=True))
    assert r.std is not None and r.duration_s is not None
    assert all(v.min() >= -2 and v.max() <= 3 for v in r.T.values())
    code, _, _ = run(capsys, "synth", "random", "--real", "-o", str(f), "--force")
    assert code == 0 and same(load(f), random_rewards(2, 2, integer=False))


@pytest.mark.parametrize("m, p", [(3, 2), (4, 2), (2, 3)])
def test_limbs_feed_the_optimiser(tmp_path: Path, capsys, m: int, p: int) -> None:
    f = tmp_path / "limbs.json"
    code, _, _ = run(capsys, "synth", "limbs", "-M", str(m), "-P", str(p), "--seed", "1",
                     "-o", str(f))
    assert code == 0 and same(load(f), limb_rewards(m, p, seed=1))
    code, out, _ = run(capsys, "optimize", str(f), "--json", "--top", "1")
    d = json.loads(out)
    assert code == 0 and d["optimal"] and all(len(s) == m for s in d["best"]["states"])


def test_paper(tmp_path: Path, capsys) -> None:
    f = tmp_path / "t1.json"
    code, out, _ = run(capsys, "synth", "paper", "--shape", "midline-s", "-o", str(f))
    assert code == 0 and "paper Table I, midline-s" in out
    assert same(load(f), paper_rewards("midline-s"))


@pytest.mark.parametrize("argv, message", [
    (["random", "-M", "9"], "512 states is more than 256"),
    (["random", "-M", "0"], "--mechanisms 0 is out of range"),
    (["random", "-P", "11"], "--behaviours 11 is out of range"),
    (["random", "-M", "1", "-P", "1"], "--behaviours 1 is out of range"),
    (["random", "--range", "3,1"], "LOW is above HIGH"),
    (["random", "--range", "a,b"], "is not LOW,HIGH"),
    (["random", "--range", "1,2,3"], "is not LOW,HIGH"),
    (["limbs", "--range=-1,1"], "--range is for `synth random`"),
    (["limbs", "--std"], "--std is for `synth random`"),
    (["random", "--noise", "2"], "--noise is for `synth limbs`"),
    (["random", "--shape", "i-shape"], "--shape is for `synth paper`"),
    (["paper", "-M", "3"], "takes no --mechanisms"),
    (["paper", "--seed", "2"], "takes no --mechanisms, --behaviours or --seed"),
    (["limbs", "--noise=-1"], "--noise -1 must be a std >= 0"),
])
def test_bad_options(tmp_path: Path, capsys, argv: list[str], message: str) -> None:
    f = tmp_path / "never.json"
    code, out, err = run(capsys, "synth", *argv, "-o", str(f))
    assert code == 2 and message in err and "hint:" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 2
    assert not f.exists() and out == ""


def test_no_overwrite_without_force(tmp_path: Path, capsys) -> None:
    f = tmp_path / "keep.json"
    f.write_text("mine\n")
    code, _, err = run(capsys, "synth", "random", "-o", str(f))
    assert code == 2 and "exists" in err and "--force" in err
    assert f.read_text() == "mine\n"
    code, _, err = run(capsys, "synth", "random", "-o", str(tmp_path))
    assert code == 2 and "is a folder" in err
    assert run(capsys, "synth", "random", "-o", str(f), "--force")[0] == 0
    assert same(load(f), random_rewards(2, 2))


def test_argparse_errors_are_one_line(capsys, tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as e:
        main(["synth", "nonsense", "-o", str(tmp_path / "x.json")])
    assert e.value.code == 2
    assert "invalid choice" in capsys.readouterr().err
