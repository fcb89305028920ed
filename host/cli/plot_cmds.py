"""``manduca plot RUN_DIR``: PNG figures of a learning run and its executed gaits."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from host.errors import UsageError
from host.learning.gaitrun import load_gait_run, numbers
from host.learning.rundir import META, RunDir
from host.rewards import read_json

AXES = ("x", "y", "theta")

TASKS = ("translate+x", "rotate+", "rotate-")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="write PNG figures of a run (RUN_DIR/plots/)",
                       description="Heatmaps of Tx, Ty, Tθ (Table I layout), the state graph "
                       "with the chosen gaits, the trajectory of every executed gait, desired "
                       "against residual motion per cycle, and the learning convergence.",
                       epilog="Example: manduca plot runs/table")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--out", default=None, help="folder for the PNGs (default RUN_DIR/plots)")
    p.set_defaults(func=run_plot)


def chosen_gaits(run_dir: Path, rewards: Any) -> dict[str, list[str]]:
    """Gaits per task: the ones the demo chose (gaits.json), else optimised now."""
    f = run_dir / "gaits.json"
    if f.is_file():
        return _read_chosen(f, rewards.states)
    from host.gaits import optimize

    return {t: list(optimize(rewards, task=t, top=1).best.states or []) for t in TASKS}


def _read_chosen(f: Path, states: list[str]) -> dict[str, list[str]]:
    """gaits.json as task -> best circuit, every state checked against the run's."""
    hint = f"remove {f} and `manduca plot` chooses the gaits again from rewards.json"
    d = read_json(f, hint)
    if not isinstance(d, dict):
        raise UsageError(f"{f}: not a JSON object of task -> optimize result", hint)
    out = {}
    for task, g in d.items():
        best = (g.get("best") or {}) if isinstance(g, dict) else None
        cyc = (best.get("states") or []) if isinstance(best, dict) else None
        if not isinstance(cyc, list) or not all(isinstance(s, str) for s in cyc):
            raise UsageError(f"{f}: {task!r} has no best.states list of state strings", hint)
        unknown = [s for s in cyc if s not in states]
        if unknown:
            raise UsageError(f"{f}: {task} names state {unknown[0]!r}, which is not a state of "
                             f"this run ({_states_text(states)})", hint)
        out[task] = cyc
    return out


def executed_gaits(run_dir: Path) -> dict[str, dict[str, Any]]:
    out = {}
    for f in sorted((run_dir / "gaits").glob("*.json")):
        d = load_gait_run(f, f"remove {f}: the plots then leave that gait out")
        if len(d.get("poses") or []) >= 2:
            out[d.get("task") or f.stem] = d
    return out


def _check_ci95(rewards: Any, f: Path) -> None:
    """``meta.ci95`` of rewards.json, which the heatmaps print, is K x K numbers or null."""
    ci, k = (rewards.meta or {}).get("ci95") or {}, rewards.K
    if not isinstance(ci, dict) or not all(
            isinstance(m, list) and len(m) == k and all(numbers(r) and len(r) == k for r in m)
            for m in ci.values()):
        raise UsageError(f"{f}: meta.ci95 must map Tx, Ty and Ttheta to {k}x{k} matrices",
                         "the run's rewards.json is damaged; rebuild it with "
                         "`manduca learn --resume " + str(f.parent) + "`")


def _meta_weights(run: RunDir, states: list[str]) -> dict[str, float]:
    """The reward weights from meta.json, whose states must be rewards.json's."""
    f, hint = run.path / META, "the run's meta.json is damaged; start a new run"
    meta = run.read_meta()
    if "states" not in meta:
        raise UsageError(f"{f}: has no \"states\" list", hint)
    if meta["states"] != states:
        raise UsageError(f"{f}: \"states\" differ from the states of rewards.json "
                         f"({_states_text(states)})", hint)
    w = meta.get("weights")
    if not isinstance(w, dict) or not all(
            isinstance(w.get(a), int | float) and not isinstance(w.get(a), bool) for a in AXES):
        raise UsageError(f"{f}: \"weights\" must give a number for each of x, y and theta",
                         hint)
    return {a: float(w[a]) for a in AXES}


def _states_text(states: list[str]) -> str:
    return ", ".join(states) if len(states) <= 8 else f"{states[0]} .. {states[-1]}"


def _check_out(outdir: Path, label: str) -> None:
    """Refuse, before any work, a PNG folder that is a file, lies under one, or is not
    writable."""
    there = next(p for p in (outdir, *outdir.parents) if p.exists())
    where = label if there == outdir else f"{label} lies under {there}, which"
    if not there.is_dir():
        raise UsageError(f"{where} is a file, not a folder for the PNGs",
                         "give --out a folder (new or existing), e.g. --out plots")
    if not os.access(there, os.W_OK | os.X_OK):
        raise UsageError(f"{where} is a folder you cannot write in",
                         "give --out a folder you can write in")


def make_plots(run_dir: str | Path, out: str | Path | None = None) -> list[Path]:
    from host import plots
    from host.rewards import load

    if (Path(run_dir) / NAVIGATE_LOG).is_file() and not (Path(run_dir) / META).is_file():
        return [navigate_plot(Path(run_dir), out)]
    run = RunDir.open(run_dir)
    outdir = Path(out) if out else run.path / "plots"
    _check_out(outdir, f"--out {out}" if out else str(outdir))
    if not run.rewards_path.is_file():
        raise UsageError(f"{run.path} has no rewards.json yet",
                         "learn first: `manduca learn --resume " + str(run.path) + "`")
    rewards = load(run.rewards_path)
    _check_ci95(rewards, run.rewards_path)
    weights = _meta_weights(run, rewards.states)
    trials = run.read_trials()
    ex = executed_gaits(run.path)
    gaits = chosen_gaits(run.path, rewards)
    paths = [plots.plot_matrices(rewards, outdir / "matrices.png"),
             plots.plot_state_graph(rewards.states, gaits, outdir / "state_graph.png")]
    if ex:
        paths.append(plots.plot_trajectories(ex, outdir / "trajectories.png"))
        paths.append(plots.plot_desired_residual(ex, outdir / "desired_residual.png"))
    paths.append(plots.plot_convergence(trials, rewards.states, weights,
                                        outdir / "convergence.png"))
    return paths


NAVIGATE_LOG = "navigate.jsonl"


def navigate_plot(run_dir: Path, out: str | Path | None) -> Path:
    """navigate.png of a ``manduca navigate`` run folder."""
    import json

    from host import plots
    from host.navigate.arena import arena_from_dict

    outdir = Path(out) if out else run_dir / "plots"
    _check_out(outdir, f"--out {out}" if out else str(outdir))
    f = run_dir / NAVIGATE_LOG
    hint = f"{f} is damaged; navigate again"
    recs = []
    for n, line in enumerate(f.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
        try:
            r = json.loads(line)
        except ValueError:
            if n == len(f.read_text(errors="replace").splitlines()):
                break  # a torn last line (the run was killed while writing it)
            raise UsageError(f"{f}: line {n} is not JSON", hint) from None
        if not isinstance(r, dict) or not isinstance(r.get("kind"), str):
            raise UsageError(f"{f}: line {n} is not a record with a kind", hint)
        recs.append(r)
    start = next((r for r in recs if r["kind"] == "start"), None)
    try:
        if start is None:
            raise KeyError("start")
        arena = arena_from_dict(start.get("arena") or {}, str(f))
        plans = [r["plan"] for r in recs if r["kind"] == "plan"]
        for p in plans:
            _ = [list(map(float, p["start"]))] + [list(map(float, s["predicted"]))
                                                 for s in p["segments"]]
        poses = [list(map(float, r["pose"]))[:3] for r in recs if r["kind"] == "pose"]
        goal = [float(v) for v in start["goal"]][:3]
        tol = tuple(float(v) for v in start["tolerance"])[:2]
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise UsageError(f"{f}: a record lacks or garbles {e}", hint) from None
    return plots.plot_navigation(arena, plans, poses, outdir / "navigate.png", goal, tol)


def run_plot(args: argparse.Namespace) -> int:
    for p in make_plots(args.run_dir, args.out):
        print(p)
    return 0
