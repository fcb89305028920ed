"""``manduca demo``: the whole pipeline on the emulator, from a fresh clone.

Starts the emulator (hil_sim.Emulator, one of the three places in host/ that may
use hil_sim), connects to it over its pty like to a board, calibrates, learns
``--rounds`` Euler rounds with the emulator's ground truth as the pose source,
optimises translate+x, rotate+ and rotate-, runs each chosen gait ``--cycles``
cycles on board, and writes ``runs/demo-<preset>-<surface>-<seed>-<time>/`` with
``report.md``, ``report.json`` and the plots. Prints a summary table.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from host.cli.common import (
    add_set_options,
    check_output_dir,
    check_output_file,
    check_seed,
    relax_link_watchdog,
)
from host.errors import UsageError
from host.learning.rundir import RunDir

TASKS = ("translate+x", "rotate+", "rotate-")
DEFAULT_SPEED = 20.0  # x real time; see `make bench` for the figures
DESCRIPTION = """\
The whole pipeline on the emulator (the real firmware against a physics model):
start it, connect over its pty as to a board, calibrate, learn --rounds Euler
rounds with the emulator's ground truth as the pose source, find the best gait
for translate+x, rotate+ and rotate-, run each on board for --cycles cycles, and
write runs/demo-<preset>-<surface>-<seed>-<time>/ with report.md, report.json
and the plots. Prints a summary table."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="learn, optimise and run gaits on the emulator",
                       description=DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="Examples:\n"
                       "  manduca demo --preset i-shape --surface table --seed 2\n"
                       "  manduca demo --preset fitted.toml --set mu_soft=0.6")
    p.add_argument("--preset", default="midline-s",
                   help="robot preset or preset FILE.toml (default midline-s)")
    p.add_argument("--surface", default="table", help="surface (default table)")
    p.add_argument("--seed", type=int, default=1, help="emulator seed (default 1)")
    p.add_argument("--speed", type=float, default=DEFAULT_SPEED,
                   help=f"emulator speed factor, x real time (default {DEFAULT_SPEED:g}; "
                   "0 = free-running)")
    p.add_argument("--rounds", type=int, default=20, help="Euler rounds to learn (20)")
    p.add_argument("--cycles", type=int, default=10, help="cycles per chosen gait (10)")
    p.add_argument("--settle", type=float, default=0.3, help="settle time, device s (0.3)")
    p.add_argument("--json", default=None, metavar="FILE", help="also write report.json here")
    p.add_argument("--runs-dir", default="runs", help="where the run folder goes (runs)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_set_options(p)
    p.set_defaults(func=run_demo_cmd)


def _check(args: argparse.Namespace) -> None:
    check_seed(args.seed)
    try:
        from hil_sim import params
    except ImportError as e:
        raise UsageError(f"the emulator is not available ({e})",
                         "build it with `make sim` (make demo does this)") from None
    args.set_values = params.parse_sets(args.sets, args.spread)
    check_output_dir(args.runs_dir, "--runs-dir")
    if args.json:
        check_output_file(args.json, "--json")
    if args.rounds < 1:
        raise UsageError(f"--rounds {args.rounds}: at least one round", "the paper used 20")
    if not 1 <= args.cycles <= 1000:
        raise UsageError(f"--cycles {args.cycles}: give 1..1000", "e.g. --cycles 10")
    if not (math.isfinite(args.speed) and 0 <= args.speed <= 10000):
        raise UsageError(f"--speed {args.speed}: give 0 (as fast as possible) or a factor "
                         "> 0 (x real time, at most 10000)", "e.g. --speed 50")
    if not (math.isfinite(args.settle) and 0 <= args.settle <= 10):
        raise UsageError(f"--settle {args.settle}: give 0..10 s", "e.g. --settle 0.3")


def start_emulator(preset: str, surface: str, seed: int, speed: float,
                   sets: dict[str, float] | None = None) -> Any:
    try:
        from hil_sim import Emulator
    except ImportError as e:
        raise UsageError(f"the emulator is not available ({e})",
                         "build it with `make sim` (make demo does this)") from None
    return Emulator(preset=preset, surface=surface, seed=seed, speed=speed, link="pty",
                    sets=sets)


def run_demo(*, preset: str = "midline-s", surface: str = "table", seed: int = 1,
             speed: float = DEFAULT_SPEED, rounds: int = 20, cycles: int = 10,
             settle_s: float = 0.3, runs_dir: str | Path = "runs", progress: bool = False,
             console: Console | None = None, sets: dict[str, float] | None = None
             ) -> tuple[dict[str, Any], Path]:
    """Run the demo; returns (report dict, run folder)."""
    console = console or Console(stderr=True)
    log = _DeviceLog()
    try:
        return _run_demo(preset, surface, seed, speed, rounds, cycles, settle_s, runs_dir,
                         progress, console, log, sets or {})
    finally:
        log.close()


class _DeviceLog(logging.Handler):
    """Keeps the firmware's LOG lines and link notices for device.log instead of the
    console, where they would interleave with the progress bar."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.lines: list[str] = []
        self.logger = logging.getLogger("manduca.link")
        self._saved = self.logger.propagate
        self.logger.addHandler(self)
        self.logger.propagate = False

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(f"{record.levelname.lower()}: {record.getMessage()}")

    def close(self) -> None:
        self.logger.removeHandler(self)
        self.logger.propagate = self._saved
        super().close()


def _run_demo(preset: str, surface: str, seed: int, speed: float, rounds: int, cycles: int,
              settle_s: float, runs_dir: str | Path, progress: bool, console: Console,
              log: _DeviceLog, sets: dict[str, float]) -> tuple[dict[str, Any], Path]:
    from host.device import Device
    from host.pose.sim import SimPose

    t0 = time.monotonic()
    from hil_sim.presets import label

    name = f"demo-{label(preset)}-{label(surface)}-{seed}-{time.strftime('%Y%m%d-%H%M%S')}"
    with start_emulator(preset, surface, seed, speed, sets) as emu, \
            Device.open(emu.serial_url) as dev:
        d0 = dev.device_time()
        relax_link_watchdog(dev, speed)
        pose = SimPose(emulator=emu)
        pose.start(dev)
        run = RunDir.create(name, runs_dir)
        robot = {"preset": preset, "surface": surface, "seed": seed, "speed": speed,
                 "emulator": True, **({"sets": dict(sets)} if sets else {})}
        learner, meta = _learn(dev, pose, run, rounds, settle_s, robot, progress, console)
        gaits, executed = _optimise_and_run(dev, pose, run, cycles, settle_s, console)
        link = _link_counters(dev)
        device_s = dev.device_time() - d0
    from host.report import build_report
    from host.rewards import load

    transitions = sum(1 for t in learner.trials if t.get("kind") in ("learn", "move"))
    rep = build_report(preset=preset, surface=surface, seed=seed,
                       rewards=load(run.rewards_path), gaits=gaits, executed=executed,
                       trials=transitions, wall_s=0.0, device_s=device_s, link=link)
    (run.path / "device.log").write_text("\n".join(log.lines) + "\n")
    rep["wall_s"] = time.monotonic() - t0
    motion_s = sum((t.get("duration_s") or 0.0) + settle_s for t in learner.trials
                   if t.get("kind") in ("learn", "move"))
    _write_report(rep, meta, run, motion_s)
    rep["wall_s"] = time.monotonic() - t0  # including the report and plots
    from host.rewards import write_json_atomic

    write_json_atomic(run.path / "report.json", rep)
    return rep, run.path


def _learn(dev: Any, pose: Any, run: RunDir, rounds: int, settle_s: float,
           robot: dict[str, Any], progress: bool, console: Console) -> tuple[Any, dict]:
    from host.learning.estimates import DEFAULT_WEIGHTS
    from host.learning.progress import RichProgress
    from host.learning.session import make_learner, new_meta

    meta = new_meta(dev, run.path.name, rounds=rounds, weights=dict(DEFAULT_WEIGHTS),
                    settle_s=settle_s, pose=pose, robot=robot, port=dev.info.port)
    run.write_meta(meta)
    learner = make_learner(dev, pose, run, meta)
    if progress:
        with RichProgress(learner.planner.total, 0, console, rounds=rounds) as bar:
            learner.progress = bar
            learner.learn()
    else:
        learner.learn()
    return learner, meta


def _optimise_and_run(dev: Any, pose: Any, run: RunDir, cycles: int, settle_s: float,
                      console: Console) -> tuple[dict[str, Any], dict[str, Any]]:
    from host.gaits import optimize
    from host.learning.gaitrun import execute_gait, predicted_per_cycle
    from host.rewards import load, write_json_atomic

    rewards = load(run.rewards_path)
    gaits: dict[str, Any] = {}
    executed: dict[str, Any] = {}
    for task in TASKS:
        res = optimize(rewards, task=task, top=5)
        gaits[task] = res.to_json()
        states = list(res.best.states or [])
        if not states:
            console.print(f"{task}: no gait beats standing still; nothing to run")
            continue
        g = execute_gait(dev, pose, states, cycles, dwell_s=settle_s, settle_s=settle_s)
        g.predicted = predicted_per_cycle(rewards, states)
        d = g.to_json()
        d["task"] = task
        write_json_atomic(run.path / "gaits" / f"{task}.json", d)
        executed[task] = g.executed_json()
    write_json_atomic(run.path / "gaits.json", gaits)
    return gaits, executed


def _link_counters(dev: Any) -> dict[str, Any]:
    counters = dict(getattr(dev.link, "counters", {}) or {})
    try:
        for k, v in dev.status().counters.items():
            counters[f"device_{k}"] = v
    except Exception as e:  # the report still has the host side
        counters["device_status_error"] = str(e)
    return {k: v for k, v in counters.items() if isinstance(v, int | float | str)}


def _write_report(rep: dict[str, Any], meta: dict[str, Any], run: RunDir,
                  motion_s: float) -> None:
    from host.cli.plot_cmds import make_plots
    from host.report import report_markdown

    plots = make_plots(run.path)
    (run.path / "report.md").write_text(report_markdown(rep, meta, plots, run.path, motion_s))


def summary_table(rep: dict[str, Any], run_dir: Path) -> Table:
    t = Table(title=f"manduca demo: {rep['preset']} on {rep['surface']}, seed {rep['seed']}\n"
              f"{rep['trials']} learning transitions, {rep['wall_s']:.1f} s wall, "
              f"{rep['device_s']:.0f} s device", title_justify="left")
    t.add_column("task")
    t.add_column("gait")
    for c in ("Δx mm", "Δy mm", "Δθ deg"):
        t.add_column(f"{c}/cycle\nmeasured/pred", justify="right")
    for task, g in rep["gaits"].items():
        states = g["best"]["states"]
        gait = "→".join([*states, states[0]]) if states else "standing still"
        conf = g.get("confidence")
        if conf and not conf["clear"]:
            gait += f"\nnot clear: P(beats\nstill) = {conf['p_beats_still']:.2f}"
        e = rep["executed"].get(task)
        if e is None:
            t.add_row(task, gait, "-", "-", "-")
            continue
        p = e["predicted"]
        t.add_row(task, gait, f"{e['dx_per_cycle']:+.2f}/{p['x']:+.2f}",
                  f"{e['dy_per_cycle']:+.2f}/{p['y']:+.2f}",
                  f"{e['dtheta_per_cycle']:+.2f}/{p['theta']:+.2f}")
    t.caption = f"report: {run_dir / 'report.md'}"
    return t


def run_demo_cmd(args: argparse.Namespace) -> int:
    _check(args)
    console = Console(stderr=True)
    rep, run_dir = run_demo(preset=args.preset, surface=args.surface, seed=args.seed,
                            speed=args.speed, rounds=args.rounds, cycles=args.cycles,
                            settle_s=args.settle, runs_dir=args.runs_dir,
                            progress=not args.quiet and sys.stderr.isatty(), console=console,
                            sets=args.set_values)
    if args.json:
        Path(args.json).write_text(json.dumps(rep, indent=1) + "\n")
    Console().print(summary_table(rep, run_dir))
    return 0
