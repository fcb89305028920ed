"""``manduca learn``: learn the reward matrices Tx, Ty, Tθ of a robot on a surface.

    manduca learn [--port auto] [--pose sim|csv:FILE|manual] [--rounds 20]
                  [--name NAME | --resume RUN_DIR] [--settle S] [--weights x=1,y=1,theta=1]
                  [--adaptive [--confidence 0.95] [--epsilon E] [--tasks translate+x,...]
                              [--max-trials N]]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

from rich.console import Console

from host.cli.common import add_port_options, check_output_dir, open_device
from host.errors import UsageError
from host.learning.estimates import parse_weights
from host.learning.progress import RichProgress, matrices_table
from host.learning.rundir import RunDir
from host.learning.runner import RunPaused
from host.learning.session import check_same_robot, make_learner, new_meta

DEFAULT_TASKS = "translate+x,rotate+,rotate-"
DEFAULT_CONFIDENCE = 0.95
MAX_ROUNDS = 1000  # K = 4: 12,000 trials, days of robot time


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("learn", help="learn the transition reward matrices (runs/NAME/)",
                       description="Calibrate, then run every transition between distinct "
                       "states once per round (an Euler circuit), --rounds times, measuring "
                       "each with the pose source. Writes runs/NAME/trials.jsonl, rewards.json "
                       "and meta.json. Ctrl-C stops the robot; --resume continues.",
                       epilog="Examples: manduca learn --pose sim --rounds 20 --name table\n"
                       "          manduca learn --pose csv:track.csv,offset=3.5\n"
                       "          manduca learn --pose camera:0,calib=cam.toml --record runs/cam\n"
                       "          manduca learn --resume runs/table\n"
                       "          manduca learn --pose sim --adaptive --tasks translate+x "
                       "--epsilon 0.25\n\n"
                       "Resume: the schedule position comes from trials.jsonl (no recorded "
                       "trial is lost or repeated);\nthe robot's state is read from the device; "
                       "a move to the next trial's start state is recorded\nas a repositioning "
                       "move (kind=move), never as a reward sample, so every transition keeps\n"
                       "exactly --rounds samples. A failed transition is recorded as a failure, "
                       "retried (timeout,\nstall) or the run pauses (fault) with the command "
                       "that continues it.",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_port_options(p)
    p.add_argument("--record", default=None, metavar="DIR",
                   help="with --pose camera: save the video and a per-frame CSV in DIR")
    p.add_argument("--pose", default=None,
                   help="pose source: sim (emulator truth; the default on the emulator), "
                   "csv:FILE[,offset=S][,sync=start][,units=mm|cm|m][,wait=S] (tracker export "
                   "with a time column and x,y,theta or rear_x,rear_y,front_x,front_y), "
                   "camera:DEVICE[,calib=cam.toml,...] or video:FILE[,...] (ArUco markers), "
                   "or manual")
    p.add_argument("--rounds", type=int, default=None, help="Euler rounds (default 20)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--name", help="run name: results go to runs/NAME/ (default: learn-<time>)")
    g.add_argument("--resume", metavar="RUN_DIR", help="continue an interrupted run")
    p.add_argument("--runs-dir", default="runs", help="where new runs go (default: runs)")
    p.add_argument("--settle", type=float, default=None,
                   help="device seconds to wait after a transition before measuring (0.3)")
    p.add_argument("--weights", default=None, help="reward per mm / per degree, x=1,y=1,theta=1")
    p.add_argument("--retries", type=int, default=2,
                   help="retries of a timed-out or stalled transition before pausing (2)")
    p.add_argument("--adaptive", action="store_true",
                   help="after one Euler round, run only the transitions that decide the best "
                   "gaits, until --confidence is reached or --max-trials is spent; reports "
                   "each gait and the confidence it reached")
    p.add_argument("--confidence", type=float, default=None,
                   help="with --adaptive: stop when P(the chosen gaits are the best) reaches "
                   f"this ({DEFAULT_CONFIDENCE})")
    p.add_argument("--epsilon", type=float, default=None,
                   help="with --adaptive: stop when P(the chosen gait is within E of the "
                   "best) reaches --confidence (E in reward units per gait cycle; e.g. 0.4: "
                   "on Table I with noise sd 3, right 96%% of the time in ~390 trials, "
                   "make bench)")
    p.add_argument("--tasks", default=DEFAULT_TASKS, help=f"with --adaptive ({DEFAULT_TASKS})")
    p.add_argument("--max-trials", type=int, default=None,
                   help="with --adaptive: budget of transitions, moves to reach one "
                   "included (default 20 rounds' worth, 20·K·(K-1)); when it is spent the "
                   "run ends with the confidence reached")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_learn)


def _check_args(args: argparse.Namespace) -> None:
    check_output_dir(args.runs_dir, "--runs-dir")
    for flag, v in (("--name", args.name), ("--weights", args.weights)):
        if v is not None and not v.strip():
            raise UsageError(f"{flag} is empty", f"leave {flag} out for the default")
    if args.rounds is not None and not 1 <= args.rounds <= MAX_ROUNDS:
        raise UsageError(f"--rounds {args.rounds}: give 1..{MAX_ROUNDS} rounds",
                         "the paper used --rounds 20")
    if args.settle is not None and not (0 <= args.settle <= 60 and math.isfinite(args.settle)):
        raise UsageError(f"--settle {args.settle}: give 0..60 device seconds",
                         "0.3 s lets the body come to rest")
    parse_weights(args.weights)  # a bad --weights fails before anything moves
    if args.adaptive:
        from host.gaits import get_task

        tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
        if not tasks:
            raise UsageError("--tasks names no task", f"e.g. --tasks {DEFAULT_TASKS}")
        for t in tasks:
            get_task(t)
        if args.max_trials is not None and args.max_trials < 1:
            raise UsageError("--max-trials must be at least 1", "e.g. --max-trials 200")
    if args.retries < 0:
        raise UsageError("--retries cannot be negative", "use --retries 2")
    if args.confidence is not None and not 0.5 <= args.confidence < 1:
        raise UsageError(f"--confidence {args.confidence}: give a probability in [0.5, 1)",
                         "e.g. --confidence 0.95")
    if args.epsilon is not None and not (args.epsilon >= 0 and math.isfinite(args.epsilon)):
        raise UsageError(f"--epsilon {args.epsilon}: give a cost margin >= 0",
                         "e.g. --epsilon 1 (reward units per gait cycle)")
    adaptive_only = [f for f, given in (("--confidence", args.confidence is not None),
                                        ("--epsilon", args.epsilon is not None),
                                        ("--tasks", args.tasks != DEFAULT_TASKS),
                                        ("--max-trials", args.max_trials is not None)) if given]
    if args.resume and (args.adaptive or adaptive_only):
        raise UsageError("--resume continues a run with its own mode and adaptive settings "
                         "(meta.json)", "drop --adaptive/--confidence/--epsilon/--tasks/"
                         "--max-trials, or start a new run with --name")
    if not args.adaptive and adaptive_only:
        raise UsageError(f"{', '.join(adaptive_only)} go with --adaptive "
                         "(without it the run is 20 fixed rounds)", "add --adaptive, or drop them")
    if args.resume and (args.weights or args.rounds or args.settle is not None):
        raise UsageError("--resume continues a run with its own rounds, settle and weights",
                         "drop --rounds/--settle/--weights, or start a new run with --name")


def default_pose_spec(dev: Any) -> str:
    caps = getattr(dev.info, "capabilities", set()) or set()
    if "emulated" in caps:
        return "sim"
    raise UsageError("this is a real robot: say how its pose is measured",
                     "add --pose csv:FILE (a tracker export) or --pose manual")


def run_learn(args: argparse.Namespace) -> int:
    _check_args(args)
    from host.pose import make_pose_source

    console = Console(stderr=True)
    meta = None
    if args.resume:  # a wrong folder is reported before anything is opened
        run = RunDir.open(args.resume)
        meta = run.read_meta()
    with open_device(args) as dev:
        if meta is not None:
            check_same_robot(meta, dev)
            spec = args.pose or meta["pose"]["spec"]
        else:
            spec = args.pose or default_pose_spec(dev)
        pose = make_pose_source(spec, port=args.port, record=args.record)
        with pose:
            pose.start(dev)
            if meta is None:
                run = RunDir.create(args.name or time.strftime("learn-%Y%m%d-%H%M%S"),
                                    args.runs_dir)
                meta = new_meta(dev, run.path.name, rounds=args.rounds or 20,
                                weights=parse_weights(args.weights),
                                settle_s=0.3 if args.settle is None else args.settle, pose=pose,
                                mode="adaptive" if args.adaptive else "fixed", port=args.port,
                                extra={"adaptive": _adaptive_meta(args)} if args.adaptive else None)
            else:
                meta.setdefault("resumes", []).append(
                    {"utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                     "pose": pose.describe(), "port": args.port,
                     "firmware_serial": getattr(dev.info, "serial", None)})
            run.write_meta(meta)
            return _learn(dev, pose, run, meta, args, console)


def _adaptive_meta(args: argparse.Namespace) -> dict[str, Any]:
    conf = DEFAULT_CONFIDENCE if args.confidence is None else args.confidence
    return {"confidence": conf, "epsilon": args.epsilon,
            "tasks": [t.strip() for t in args.tasks.split(",") if t.strip()],
            "max_trials": args.max_trials}


def make_planner(meta: dict[str, Any]) -> Any:
    """The fixed Euler schedule, or the adaptive policy for a run in adaptive mode."""
    if meta.get("mode") != "adaptive":
        return None
    from host.learning.adaptive_driver import AdaptivePlanner

    return AdaptivePlanner.from_meta(meta)


def _learn(dev: Any, pose: Any, run: RunDir, meta: dict[str, Any], args: argparse.Namespace,
           console: Console) -> int:
    planner = make_planner(meta)
    learner = make_learner(dev, pose, run, meta, planner=planner, retries=args.retries)
    done = learner.planner.done(learner.trials)
    total = learner.planner.total
    if done and total is not None and done >= total:
        console.print(f"{run.path}: all {total} trials are already recorded")
    quiet = args.quiet or not sys.stderr.isatty() or meta["pose"]["name"] == "manual"
    t0 = time.monotonic()
    try:
        if quiet:
            learner.learn()
        else:
            with RichProgress(total, done, console, rounds=meta.get("rounds")) as bar:
                learner.progress = bar
                learner.learn()
    except RunPaused:
        raise
    except KeyboardInterrupt:
        n = learner.planner.done(learner.trials)
        console.print(f"interrupted: the robot was stopped; {n} learning trials are kept in "
                      f"{run.path}\nhint: `manduca learn --resume {run.path}` continues")
        return 130
    rewards = learner.est.to_rewards(int(meta["mechanisms"]), int(meta["behaviours"]))
    console.print(matrices_table(rewards, f"learned rewards ({run.path})"))
    summary = getattr(learner.planner, "summary", None)
    if callable(summary):  # adaptive: why it stopped, the confidence reached, trials used
        console.print(summary(), soft_wrap=True, highlight=False, markup=False)
    console.print(f"{len(learner.trials)} records, {time.monotonic() - t0:.1f} s wall; "
                  f"rewards: {run.rewards_path}")
    print(run.rewards_path)
    return 0
