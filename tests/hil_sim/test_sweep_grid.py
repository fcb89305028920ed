"""`manduca sim sweep` over any parameter: grids, seeds, --learn, tidy output, bad input."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from hil_sim import sweep
from host.errors import UsageError
from tests.clihelp import assert_one_error, run


def test_a_grid_is_every_combination_first_name_slowest() -> None:
    names, grid = sweep.parse_grid(["d=4,56", "mu_soft=0.5,0.6,0.68"])
    assert names == ["d_mm", "mu_soft"]
    assert grid == [(4.0, 0.5), (4.0, 0.6), (4.0, 0.68), (56.0, 0.5), (56.0, 0.6), (56.0, 0.68)]
    assert sweep.parse_spec("psi_star_deg.1=20:30:5") == ("psi_star_deg.1", [20.0, 25.0, 30.0])
    assert sweep.parse_seeds("1:4") == [1, 2, 3, 4] and sweep.parse_seeds("3,9") == [3, 9]


def test_grid_with_seeds_gives_tidy_rows_and_mean_std(real_lib: str, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "rows.csv"
    code, stdout, err = run(capsys, "sim", "sweep", "d=4,56", "psi_star_deg=26,30", "--seeds",
                            "1:2", "--cycles", "1", "--workers", "2", "--quiet", "--out", str(out))
    assert code == 0, err
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 2 * 2 * 2
    assert {(r["d_mm"], r["psi_star_deg"], r["seed"]) for r in rows} == {
        (d, p, s) for d in ("4.0", "56.0") for p in ("26.0", "30.0") for s in ("1", "2")}
    assert all(r["result"] == "ok" for r in rows)
    lines = stdout.splitlines()
    assert lines[1].split()[:2] == ["d_mm", "psi_star_deg"]
    # the printed mean +- std is the rows' own
    rot = [float(r["rotation_deg_per_cycle"]) for r in rows
           if r["d_mm"] == "4.0" and r["psi_star_deg"] == "26.0"]
    first = lines[2].split()
    assert first[:2] == ["4.0", "26.0"]
    mean, std = (float(x) for x in first[2].split("±"))
    assert mean == pytest.approx(np.mean(rot), abs=5e-4)
    assert std == pytest.approx(np.std(rot, ddof=1), abs=5e-4)
    # the two ends of the body turn opposite ways whatever psi*, as the paper's design tool
    by_d = {d: [float(r["rotation_deg_per_cycle"]) for r in rows if r["d_mm"] == d]
            for d in ("4.0", "56.0")}
    assert max(by_d["4.0"]) < 0 < min(by_d["56.0"])


def test_learn_reports_the_best_gait_and_cost_per_task(real_lib: str, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    out = tmp_path / "best.csv"
    code, stdout, err = run(capsys, "sim", "sweep", "d=30", "--learn", "--rounds", "2",
                            "--workers", "1", "--quiet", "--out", str(out), "--json")
    assert code == 0, err
    rows = list(csv.DictReader(out.open()))
    assert [r["task"] for r in rows] == list(sweep.LEARN_TASKS)
    # each row is the host's optimiser on what the host's learner learns at that point
    from hil_sim import lockdev, presets
    from host.gaits import optimize

    rewards = lockdev.learn(presets.resolve("midline-s", "table", sets={"d_mm": 30.0}), 1, 2)
    for r in rows:
        best = optimize(rewards, task=r["task"], top=1).best
        assert r["gait"] == ",".join(best.states) and r["result"] == "ok"
        assert float(r["cost"]) == pytest.approx(best.cost)
        assert float(r["J_x"]) == pytest.approx(best.J["x"])
    assert json.loads(stdout)[0]["task"] == "translate+x"


def test_parquet_needs_pyarrow(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        code, _, err = run(capsys, "sim", "sweep", "d=4", "--out", str(tmp_path / "r.parquet"))
        assert code == 2
        assert_one_error(err, "pyarrow")
    else:
        assert sweep.check_out(str(tmp_path / "r.parquet")).suffix == ".parquet"


@pytest.mark.parametrize("argv, words", [
    (["mu_sof=0.5"], ["cannot sweep 'mu_sof'", "mu_soft"]),
    (["mu_soft=0.5,3"], ["mu_soft=3 is out of range", "0.3..1.2"]),
    (["d=4", "d=8"], ["swept twice"]),
    (["d=4", "--learn", "--gait", "00,11"], ["--learn", "--gait"]),
    (["d=4", "mu_soft=0.5", "--plot", "x.png"], ["one swept parameter"]),
    (["d=4", "--learn", "--plot", "x.png"], ["one swept parameter"]),
    (["d=4", "--out", "rows.txt"], [".csv or .parquet"]),
    (["d=4", "--out", "/nonexistent/rows.csv"], ["existing folder"]),
    (["d=4", "--seeds", "5:1"], ["backwards"]),
    (["d=4", "--seeds", "a"], ["not seeds"]),
    (["d=4", "--seeds", "1,1"], ["twice"]),
    (["d=4", "--rounds", "0"], ["--rounds 0"]),
    (["d=4", "--workers", "0"], ["--workers 0"]),
    (["d=4", "--scheduler", "localhost"], ["not a scheduler address"]),
    (["d=0:60:1", "mu_soft=0.3:1.2:0.01", "psi_star_deg=20:36:0.1"], ["grid has"]),
])
def test_bad_sweep_input_is_one_line(argv: list[str], words: list[str],
                                     capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "sim", "sweep", *argv)
    assert code == 2
    assert_one_error(err, *words)


def test_parse_grid_refuses_nothing() -> None:
    with pytest.raises(UsageError, match="nothing to sweep"):
        sweep.parse_grid([])


def test_an_existing_cluster_runs_the_sweep(real_lib: str, capsys: pytest.CaptureFixture[str]
                                            ) -> None:
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster:
        code, out, err = run(capsys, "sim", "sweep", "d=4,56", "--cycles", "1", "--quiet",
                             "--json", "--scheduler", cluster.scheduler_address)
    assert code == 0, err
    rows = json.loads(out)
    assert [r["d_mm"] for r in rows] == [4.0, 56.0] and all(r["result"] == "ok" for r in rows)


def test_an_unreachable_scheduler_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "sim", "sweep", "d=4", "--scheduler", "tcp://127.0.0.1:9")
    assert code == 2
    assert_one_error(err, "cannot connect")
