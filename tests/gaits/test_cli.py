"""``manduca optimize``: output, JSON, multi-limb files, bad input (one line, exit 2)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from host.cli.main import main
from host.rewards import save
from host.synthetic import limb_rewards, paper_rewards, random_rewards


@pytest.fixture
def paper_file(tmp_path: Path) -> Path:
    p = tmp_path / "rewards.json"
    save(paper_rewards("i-shape"), p)
    return p


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_table_and_reasoning(paper_file: Path, capsys) -> None:
    code, out, _ = run(capsys, "optimize", str(paper_file), "--top", "3")
    assert code == 0
    assert "24 elementary circuits" in out and "01,10,11" in out


def test_json(paper_file: Path, capsys) -> None:
    code, out, _ = run(capsys, "optimize", str(paper_file), "--task", "rotate+", "--json")
    d = json.loads(out)
    assert code == 0 and d["task"] == "rotate+" and d["best"]["states"] == ["00", "11"]
    code, out, _ = run(capsys, "optimize", str(paper_file), "--task", "all", "--json")
    assert set(json.loads(out)) == {"translate+x", "translate-x", "translate+y", "translate-y",
                                    "rotate+", "rotate-"}


def test_custom_weights(paper_file: Path, capsys) -> None:
    code, out, _ = run(capsys, "optimize", str(paper_file), "--weights=-x=1,y=-1,theta=-1",
                       "--json")
    assert code == 0 and json.loads(out)["best"]["states"] == ["01", "11", "10"]


@pytest.mark.parametrize("m, p", [(3, 2), (4, 2), (2, 3)])
def test_multi_limb_files(tmp_path: Path, capsys, m: int, p: int) -> None:
    f = tmp_path / "r.json"
    save(limb_rewards(m, p, seed=1), f)
    code, out, _ = run(capsys, "optimize", str(f), "--json", "--top", "2")
    d = json.loads(out)
    assert code == 0 and d["optimal"]
    assert d["method"] == ("bnb" if p**m > 8 else "enumerate")
    assert all(len(s) == m for s in d["best"]["states"])


@pytest.mark.parametrize("method, m", [("milp", 5), ("bnb", 6)])
def test_time_limit_reports_the_gap(tmp_path: Path, capsys, method: str, m: int) -> None:
    f = tmp_path / "r.json"
    save(random_rewards(m, 2, seed=0), f)
    code, out, _ = run(capsys, "optimize", str(f), "--json", "--top", "1", "--time-limit", "0.5",
                       "--method", method)
    d = json.loads(out)
    assert code == 0 and d["optimal"] is False and d["method"] == method
    assert d["gap"] > 0 and d["proven_places"] == 0


@pytest.mark.parametrize("method, m", [("milp", 4), ("bnb", 6)])
def test_per_second_time_limit_in_text_and_json(tmp_path: Path, capsys, method: str,
                                                m: int) -> None:
    """--per-second stopped after 0.6 s (K = 16 for the MILP, 64 for the branch and
    bound): exit 0, unproven with a gap in the JSON; the text says the cost is per second
    and that the time limit was reached."""
    f = tmp_path / "r.json"
    save(random_rewards(m, 2, seed=1, with_durations=True), f)
    args = ("optimize", str(f), "--per-second", "--top", "1", "--time-limit", "0.6",
            "--method", method)
    code, out, _ = run(capsys, *args, "--json")
    d = json.loads(out)
    assert code == 0 and d["optimal"] is False and 0 < d["gap"] < 1
    code, out, _ = run(capsys, *args)
    text = " ".join(out.split())  # the table wraps long gaits at the console's width
    assert code == 0 and "(mm, deg per s)" in text and "time limit reached, gap" in text


def test_enumerate_refuses_large_k(tmp_path: Path, capsys) -> None:
    f = tmp_path / "r.json"
    save(random_rewards(4, 2, seed=0), f)
    code, _, err = run(capsys, "optimize", str(f), "--method", "enumerate")
    assert code == 2 and "K <= 10" in err and err.count("\n") == 2  # error + hint


@pytest.mark.parametrize("args, needle", [
    (["--task", "walk"], "unknown task"),
    (["--weights", "x=1,q=2"], "unknown axis"),
    (["--weights", "x=abc"], "not a number"),
    (["--weights", "y=-1"], "no axis has a desired motion"),
    (["--weights", "x=1,x=2"], "given twice"),
    (["--top", "0"], "--top"),
    (["--time-limit", "-1"], "--time-limit"),
    (["--per-second"], "duration_s"),
    (["--risk", "1"], "std"),
    (["--task", "all", "--weights", "x=1"], "it replaces --task all"),
    (["--task", "rotate+", "--weights", "x=1"], "give --task or --weights, not both"),
])
def test_bad_arguments(paper_file: Path, capsys, args: list[str], needle: str) -> None:
    code, out, err = run(capsys, "optimize", str(paper_file), *args)
    assert code == 2 and needle in err and "Traceback" not in err and out == ""


@pytest.mark.parametrize("content, needle", [
    ("{not json", "not valid JSON"),
    ('{"format": "manduca.rewards/1", "mechanisms": 2, "behaviours": 2, "Tx": [[0]]}',
     "Tx must be a 4x4"),
    ('{"format": "manduca.rewards/1", "mechanisms": 2, "behaviours": 2, "Tx": '
     '[[0,0,0,0],[0,0,0,0],[0,0,0,0],[0,0,0,NaN]], "Ty": [], "Ttheta": []}', "NaN"),
])
def test_malformed_files(tmp_path: Path, capsys, content: str, needle: str) -> None:
    f = tmp_path / "bad.json"
    f.write_text(content)
    code, _, err = run(capsys, "optimize", str(f))
    assert code == 2 and needle in err


def test_missing_file(tmp_path: Path, capsys) -> None:
    code, _, err = run(capsys, "optimize", str(tmp_path / "nope.json"))
    assert code == 2 and "no such file" in err


def test_max_std_infeasible(tmp_path: Path, capsys) -> None:
    f = tmp_path / "r.json"
    save(random_rewards(2, 2, seed=1, with_std=True), f)
    code, out, err = run(capsys, "optimize", str(f), "--max-std", "0.01")
    assert code == 2 and "no gait has a cost std" in err and out == ""


def test_native_stdout_goes_to_stderr_while_highs_runs(capfd) -> None:
    # scipy's HiGHS prints a stray debug line on fd 1 on some MIPs; --json must stay JSON
    import os

    from host.gaits.model import native_stdout_to_stderr

    print("before", flush=True)
    with native_stdout_to_stderr():
        os.write(1, b"HighsMipSolverData::transformNewIntegerFeasibleSolution\n")
    os.write(1, b"after\n")
    out, err = capfd.readouterr()
    assert out == "before\nafter\n"
    assert err == "HighsMipSolverData::transformNewIntegerFeasibleSolution\n"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the forked pool: Linux")
def test_ctrl_c_during_a_two_worker_solve_stops_it_and_its_children(tmp_path: Path) -> None:
    """K = 32 with two workers: SIGINT once the race's children run ends the command
    with 130 and one line, and no solver child outlives it."""
    f = tmp_path / "r.json"
    save(random_rewards(5, 2, seed=0), f)
    env = {**os.environ, "MANDUCA_SOLVE_WORKERS": "2"}
    p = subprocess.Popen([sys.executable, "-m", "host.cli.main", "optimize", str(f),
                          "--method", "milp", "--top", "1"], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    kids: set[int] = set()
    deadline = time.monotonic() + 60
    while len(kids) < 2 and p.poll() is None and time.monotonic() < deadline:
        kids |= {int(d) for d in os.listdir("/proc") if d.isdigit() and _ppid(d) == p.pid}
        time.sleep(0.02)
    assert kids, "no solver child was seen"
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 130
    assert "Traceback" not in err.decode() and len(err.decode().strip().splitlines()) <= 2
    # killed by the command, not orphaned: an orphan would go on solving for seconds
    end = time.monotonic() + 3
    while any(os.path.exists(f"/proc/{k}") for k in kids) and time.monotonic() < end:
        time.sleep(0.05)
    assert not [k for k in kids if os.path.exists(f"/proc/{k}")]


def _ppid(pid: str) -> int | None:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return int(fh.read().rsplit(")", 1)[1].split()[1])
    except (OSError, ValueError, IndexError):
        return None
