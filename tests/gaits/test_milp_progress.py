"""The MILP's progress lines (what it is doing, for the CLI's status line), and the CLI
showing them on stderr only when stderr is a terminal."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from host.cli.main import main
from host.gaits import milp, optimize
from host.rewards import save
from host.synthetic import paper_rewards, random_rewards


def test_lines_follow_the_solve() -> None:
    lines: list[str] = []
    res = optimize(random_rewards(4, 2, seed=0), "translate+x", top=2, method="milp",
                   progress=lines.append)
    assert res.optimal
    assert lines[0] == "K = 16: the best cost"
    assert "1 of 2 gaits: the next best" in lines


def test_probing_says_when_the_cost_is_proven(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(milp, "LEX_MAX_K", 1)  # two phases, not one lexicographic solve
    lines: list[str] = []
    res = optimize(random_rewards(3, 2, seed=1), "translate+x", top=1, method="milp",
                   progress=lines.append)
    proven = [m for m in map(re.compile(r"cost (-?\d+) proven optimal: the tie-break").fullmatch,
                             lines) if m]
    assert proven and float(proven[0].group(1)) == res.best.cost


def test_risk_and_per_second_send_lines() -> None:
    lines: list[str] = []
    optimize(random_rewards(2, 2, seed=7, with_std=True), "translate+x", risk=1.5, top=2,
             method="milp", progress=lines.append)
    assert lines[:2] == ["mean - 1.5·std: gait 1 of 2", "mean - 1.5·std: gait 2 of 2"]
    lines.clear()
    optimize(random_rewards(2, 2, seed=4, with_durations=True), "translate+x",
             per_second=True, method="milp", progress=lines.append)
    assert any(re.fullmatch(r"per second: \S+ per s reached, is there more\?", x)
               for x in lines), lines


def test_enumeration_sends_none() -> None:
    lines: list[str] = []
    optimize(paper_rewards("i-shape"), "translate+x", method="enumerate", progress=lines.append)
    assert lines == []


@pytest.fixture
def k16(tmp_path: Path) -> Path:
    p = tmp_path / "k16.json"
    save(random_rewards(4, 2, seed=0), p)
    return p


def test_cli_quiet_when_stderr_is_not_a_terminal(k16: Path, capsys) -> None:
    assert main(["optimize", str(k16), "--top", "1", "--json"]) == 0
    out, err = capsys.readouterr()
    assert err == "" and json.loads(out)["optimal"] is True


@pytest.mark.parametrize("method, first", [
    ("auto", "translate+x: K = 16: the best cost (branch and bound)"),
    ("milp", "translate+x: K = 16: the best cost")])
def test_cli_status_line_on_a_terminal(k16: Path, capsys, monkeypatch: pytest.MonkeyPatch,
                                       method: str, first: str) -> None:
    monkeypatch.setenv("FORCE_COLOR", "1")  # rich: stderr counts as a terminal
    monkeypatch.delenv("NO_COLOR", raising=False)
    assert main(["optimize", str(k16), "--top", "2", "--json", "--method", method]) == 0
    out, err = capsys.readouterr()
    assert first in err
    assert json.loads(out)["optimal"] is True  # stdout stays JSON
