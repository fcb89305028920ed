"""``manduca gait STATES``: run a gait on board and measure it per cycle.

    manduca gait 10,11,01 --cycles 10 [--dwell S] [--pose sim] [--rewards FILE] [--run RUN_DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from host.cli.common import add_port_options, open_device
from host.errors import DeviceError, UsageError
from host.learning.gaitrun import GaitRun, execute_gait, predicted_per_cycle
from host.states import check_circuit, parse_states


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("gait", help="run a periodic gait on board and measure it",
                       description="Run the gait with RUN_GAIT (the device sequences it), "
                       "measure the pose at the end of every cycle, and compare the motion per "
                       "cycle with the J that the rewards file predicts.",
                       epilog="Example: manduca gait 10,11,01 --cycles 10 --pose sim "
                       "--run runs/table")
    p.add_argument("states", help="the gait's states, comma separated, first not repeated: "
                   "10,11,01")
    add_port_options(p)
    p.add_argument("--cycles", type=int, default=10, help="cycles to run (10)")
    p.add_argument("--dwell", type=float, default=0.0,
                   help="pause after each transition, device seconds (0)")
    p.add_argument("--settle", type=float, default=0.3,
                   help="rest before and after measuring, device seconds (0.3)")
    p.add_argument("--record", default=None, metavar="DIR",
                   help="with --pose camera: save the video and a per-frame CSV in DIR")
    p.add_argument("--pose", default=None, help="sim | csv:FILE | camera:DEVICE[,...] | "
                   "video:FILE[,...] | manual (default: sim on the emulator)")
    p.add_argument("--rewards", default=None, help="rewards.json to compare with")
    p.add_argument("--run", default=None, metavar="RUN_DIR",
                   help="a learning run: its rewards are compared with, and the measured gait "
                   "is saved in RUN_DIR/gaits/ for `manduca plot`")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run_gait)


def _rewards(args: argparse.Namespace) -> Any:
    from host.rewards import load

    if args.rewards:
        return load(args.rewards)
    if args.run:
        path = Path(args.run) / "rewards.json"
        if not path.is_file():
            raise UsageError(f"{args.run} has no rewards.json", "give --rewards FILE")
        return load(path)
    return None


def run_gait(args: argparse.Namespace) -> int:
    if not 1 <= args.cycles <= 65535:
        raise UsageError(f"--cycles {args.cycles}: give 1..65535", "e.g. --cycles 10")
    for name in ("dwell", "settle"):
        v = getattr(args, name)
        if not (math.isfinite(v) and 0 <= v <= 10):
            raise UsageError(f"--{name} {v}: give 0..10 seconds", f"e.g. --{name} 0.3")
    if args.run and not Path(args.run).is_dir():
        raise UsageError(f"--run {args.run}: no such run folder", "give runs/NAME")
    rewards = _rewards(args)
    from host.cli.learn_cmds import default_pose_spec
    from host.pose import make_pose_source

    with open_device(args) as dev:
        m, p = dev.info.mechanisms, dev.info.behaviours
        if rewards is not None and (rewards.mechanisms, rewards.behaviours) != (m, p):
            raise UsageError(f"{args.rewards or args.run} is for a robot with "
                             f"{rewards.mechanisms} mechanisms and {rewards.behaviours} "
                             f"behaviours; this device has {m} and {p}",
                             "compare with a rewards file learned on this robot, or drop "
                             "--rewards")
        states = check_circuit(parse_states(args.states, m, p), args.states)
        pose = make_pose_source(args.pose or default_pose_spec(dev), port=args.port,
                                 record=args.record)
        if pose.name == "manual":
            raise UsageError("--pose manual measures single transitions while learning, not "
                             "the cycles of a running gait", "use --pose sim or csv:FILE")
        with pose:
            pose.start(dev)
            run = execute_gait(dev, pose, states, args.cycles, args.dwell, args.settle)
    if rewards is not None:
        run.predicted = predicted_per_cycle(rewards, states)
    if args.run:
        out = Path(args.run) / "gaits" / f"{'-'.join(states)}.json"
        run.save(out)
    if args.json:
        json.dump(run.executed_json(), sys.stdout, indent=1)
        print()
    else:
        Console().print(gait_table(run))
    if run.result not in ("ok", "stopped"):
        raise DeviceError(f"the gait ended with {run.result} after {len(run.per_cycle)} of "
                          f"{args.cycles} cycles (the cycles done are reported above)",
                          "check `manduca status`; clear a fault with `manduca clear`")
    return 0


def gait_table(run: GaitRun, title: str | None = None) -> Table:
    m = run.mean_per_cycle()
    t = Table(title=title or f"gait {','.join(run.states)}: {len(run.per_cycle)} cycles, "
              f"result {run.result}, {run.device_s:.1f} s device", title_justify="left")
    t.add_column("per cycle")
    t.add_column("measured", justify="right")
    t.add_column("predicted", justify="right")
    t.add_column("measured/predicted", justify="right")
    for a, unit in (("x", "mm"), ("y", "mm"), ("theta", "deg")):
        p = run.predicted[a] if run.predicted else None
        ratio = f"{m[a] / p:.2f}" if p not in (None, 0) and abs(p) > 1e-9 else "-"
        t.add_row(f"Δ{a} ({unit})", f"{m[a]:+.2f}", f"{p:+.2f}" if p is not None else "-", ratio)
    return t
