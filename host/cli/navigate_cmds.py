"""``manduca navigate``: reach a goal pose by chaining learned gaits around obstacles.

    manduca navigate --rewards runs/table-1/rewards.json --goal 300,150,90
        [--obstacles arena.json] [--pose sim|csv:...] [--tolerance 10,10] [--plan-only]
        [--start-state 00] [--plot path.png] [--json plan.json] [--name NAME] [--port ...]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from host.cli.common import (
    add_port_options,
    check_output_dir,
    check_output_file,
    open_device,
    pace_link_watchdog,
)
from host.errors import UsageError

EXAMPLE = """Examples:
  manduca navigate --rewards runs/table-1/rewards.json --goal 300,150,90 --plan-only \\
      --obstacles arena.json --plot plan.png --json plan.json
  manduca navigate --rewards runs/table-1/rewards.json --goal 60,0,0 --pose sim --name go-1
  manduca plot runs/go-1            # planned path, executed track, obstacles, replans

arena.json (mm, the pose source's world frame; bounds optional):
  {"obstacles": [{"circle": {"x": 150, "y": 75, "r": 40}},
                 {"polygon": [[0, 200], [50, 200], [50, 260]]}],
   "bounds": [-200, -200, 800, 600]}

The plan minimises the total time (the file's learned durations; one unit per transition
without them) over moves "k cycles of a gait" (the best gaits of every task and their
runners-up, from every starting state), switches between gaits included. It is optimal
on the (x, y, heading, state) lattice (--lattice) and keeps the 135 x 60 mm footprint
--clearance mm plus --replan-sigma sigmas of the predicted uncertainty from every
obstacle, as the robot runs it: the moves composed from the exact start (a move ends in
a lattice cell; the plan is repaired where that drift matters, and says so with a warning
and "exact": false in --json where no repair holds). On the device it replans from the
measured pose after every segment, keeping the rest of the last plan unless the new one is
cheaper, and at once when a cycle ends more than --replan-sigma sigmas from the
prediction. Each replan predicts a gait's cycle from the cycles of it the robot has run
(the learned cycle counts as 2 of them; --no-adapt: from the learned file alone), and the
report lists each gait's learned and measured cycle. A long search reports on stderr,
every 2,000 nodes, how many it expanded and the least lattice cost (the moves' cost plus
the lattice's snap charges) a plan can still have. A cheapest plan ends on the edge of
--tolerance, where a robot that scatters by a few mm a move lands outside about half the
time; with --aim A every plan also pays A times what its predicted miss of the goal's
centre would take to cover, so it ends near the centre. Around obstacles that force a
turn away and back the cheapest plan can take minutes to find: --weight 1.25 finds one at
most 1.25 times as costly, usually in a small fraction of the time (every replan too)."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("navigate", help="reach a goal pose by chaining learned gaits",
                       description="Plan with A* over moves of the learned gaits to a goal "
                       "pose (x mm, y mm, heading deg), around obstacles, and run the plan "
                       "on the device with closed-loop replanning (or --plan-only).",
                       epilog=EXAMPLE, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rewards", required=True, help="the rewards.json that `manduca learn` "
                   "wrote")
    p.add_argument("--goal", required=True, metavar="X,Y,THETA",
                   help="goal pose in the pose source's world frame: mm, mm, degrees")
    p.add_argument("--obstacles", default=None, metavar="ARENA_JSON",
                   help="circles and polygons in mm, optional bounds (see below)")
    p.add_argument("--pose", default=None, help="sim | csv:FILE (default: sim on the "
                   "emulator); manual cannot follow a moving robot")
    p.add_argument("--tolerance", default="10,10", metavar="MM,DEG",
                   help="how close counts as arrived (10,10)")
    p.add_argument("--plan-only", action="store_true",
                   help="plan from (0, 0, 0) in --start-state, print and plot it; no device")
    p.add_argument("--start-state", default=None,
                   help="with --plan-only: the robot's state at the start (the file's first)")
    p.add_argument("--plot", default=None, metavar="PNG", help="draw the plan (and the run)")
    p.add_argument("--json", default=None, metavar="PLAN_JSON",
                   help="write the plan (and after a run, final and error) as JSON")
    p.add_argument("--replan-sigma", type=float, default=3.0,
                   help="replan when a cycle ends this many sigmas off the prediction; the "
                   "safety margin is as many sigmas (3)")
    p.add_argument("--clearance", type=float, default=5.0,
                   help="mm kept from obstacles on top of the uncertainty's margin, on "
                   "the lattice; the exact path may use it for the lattice's snaps (5)")
    p.add_argument("--top", type=int, default=3,
                   help="gaits per task: the best and runners-up (3)")
    p.add_argument("--lattice", default="5,5", metavar="MM,DEG",
                   help="lattice cell and heading bin (5,5)")
    p.add_argument("--max-nodes", type=int, default=200_000,
                   help="bound on the lattice nodes the search expands (200000)")
    p.add_argument("--weight", type=float, default=1.0,
                   help="A* weight: 1 plans the lattice's cheapest path; W > 1 (e.g. 1.25) "
                   "plans far faster around obstacles, at most W times as costly (1)")
    p.add_argument("--aim", type=float, default=0.0, metavar="A",
                   help="a plan pays A times what covering its predicted miss of the goal's "
                   "centre would cost, so that it ends near the centre, not on the "
                   "tolerance's edge where the robot's scatter puts it outside about half the "
                   "time (0: the cheapest plan; 3 helped a one-way turner arrive, README)")
    p.add_argument("--max-segments", type=int, default=40,
                   help="on the device: segments (replans) before giving up (40)")
    p.add_argument("--no-adapt", action="store_true",
                   help="on the device: predict every gait from the learned file only, not "
                   "from the cycles it has run")
    p.add_argument("--name", default=None, help="run folder name: runs/NAME/navigate.jsonl "
                   "(default navigate-<time>)")
    p.add_argument("--runs-dir", default="runs", help="where run folders go (runs)")
    add_port_options(p)
    p.set_defaults(func=run_navigate)


def _numbers(text: str, n: int, flag: str, example: str) -> list[float]:
    parts = [t.strip() for t in str(text).split(",")]
    try:
        vals = [float(t) for t in parts]
    except ValueError:
        vals = []
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise UsageError(f"{flag} {text!r}: give {n} numbers separated by commas",
                         f"e.g. {flag} {example}")
    return vals


def _settings(args: argparse.Namespace) -> Any:
    from host.navigate import Settings

    tol = _numbers(args.tolerance, 2, "--tolerance", "10,10")
    if min(tol) <= 0:
        raise UsageError(f"--tolerance {args.tolerance}: both must be > 0 (mm, degrees)",
                         "e.g. --tolerance 10,10")
    lat = _numbers(args.lattice, 2, "--lattice", "5,5")
    if not (0.5 <= lat[0] <= 1000 and 0.5 <= lat[1] <= 90):
        raise UsageError(f"--lattice {args.lattice}: give a cell of 0.5..1000 mm and a "
                         "heading bin of 0.5..90 degrees", "e.g. --lattice 5,5")
    for flag, v in (("--replan-sigma", args.replan_sigma), ("--clearance", args.clearance)):
        if not (math.isfinite(v) and 0 <= v <= 1000) or (flag == "--replan-sigma" and v <= 0):
            raise UsageError(f"{flag} {v}: give a number in (0, 1000]" if flag ==
                             "--replan-sigma" else f"{flag} {v}: give 0..1000 mm",
                             f"e.g. {flag} {3 if flag == '--replan-sigma' else 5}")
    if not (math.isfinite(args.aim) and 0.0 <= args.aim <= 100.0):
        raise UsageError(f"--aim {args.aim}: give 0..100 (0 = the cheapest plan)",
                         "e.g. --aim 3")
    if not (math.isfinite(args.weight) and 1.0 <= args.weight <= 10.0):
        raise UsageError(f"--weight {args.weight}: give 1..10 (1 = the cheapest plan)",
                         "e.g. --weight 1.25")
    for flag, v, hi in (("--top", args.top, 20), ("--max-nodes", args.max_nodes, 10**8),
                        ("--max-segments", args.max_segments, 10**4)):
        if not 1 <= v <= hi:
            raise UsageError(f"{flag} {v}: give 1..{hi}", f"leave {flag} out for the default")
    return Settings(tolerance=(tol[0], tol[1]), lattice=(lat[0], lat[1]),
                    k_sigma=args.replan_sigma, clearance=args.clearance,
                    max_nodes=args.max_nodes, weight=args.weight, aim=args.aim)


def run_navigate(args: argparse.Namespace) -> int:
    import numpy as np

    from host.navigate import Arena, build_library, load_arena
    from host.rewards import load

    st = _settings(args)
    goal = np.array(_numbers(args.goal, 3, "--goal", "300,150,90"))
    for flag in ("--json", "--plot"):
        v = getattr(args, flag[2:])
        if v is not None:
            check_output_file(v, flag)
    if args.start_state is not None and not args.plan_only:
        raise UsageError("--start-state goes with --plan-only (on the device the state is "
                         "read from it)", "drop --start-state, or add --plan-only")
    if args.plan_only and args.pose:
        raise UsageError("--plan-only uses no pose source", "drop --pose, or --plan-only")
    if args.plan_only and args.no_adapt:
        raise UsageError("--no-adapt changes what the robot's cycles teach a run; a plan "
                         "alone uses the file only", "drop --no-adapt, or --plan-only")
    rewards = load(args.rewards)
    arena = load_arena(args.obstacles) if args.obstacles else Arena()
    lib = build_library(rewards, top=args.top)
    if args.plan_only:
        return _plan_only(args, lib, arena, goal, st)
    return _run(args, rewards, lib, arena, goal, st)


def _plan_only(args: argparse.Namespace, lib: Any, arena: Any, goal: Any, st: Any) -> int:
    import numpy as np

    from host.navigate import plan
    from host.navigate.planner import PROGRESS_EVERY
    from host.states import check_state

    s0 = lib.states[0] if args.start_state is None else check_state(
        args.start_state.strip(), lib.mechanisms, lib.behaviours)
    t0 = time.monotonic()
    pl = plan(lib, arena, np.zeros(3), lib.states.index(s0), goal, st, _progress(lib, t0))
    if sys.stderr.isatty() and pl.expanded >= PROGRESS_EVERY:
        print(file=sys.stderr)
    wall = time.monotonic() - t0
    print_plan(pl, wall)
    out = pl.to_json()
    if args.json:
        _write_json(args.json, out)
    if args.plot:
        from host import plots

        plots.plot_navigation(arena, [pl.to_json()], [], args.plot, pl.goal, st.tolerance)
    return 0


def _progress(lib: Any, t0: float) -> Any:
    """Report a long search on stderr: nodes expanded and the bound reached on the
    lattice cost (what A* minimises: the moves' cost plus their snap charges)."""
    from host.navigate.primitives import describe_cost

    def report(nodes: int, bound: float) -> None:
        end = "\r" if sys.stderr.isatty() else "\n"
        low = f", lattice cost >= {describe_cost(lib.unit, bound)} (moves and snap charges)" \
            if math.isfinite(bound) else " (weighted: no lower bound)"
        print(f"planning: {nodes:,} nodes in {time.monotonic() - t0:.0f} s{low}", end=end,
              file=sys.stderr, flush=True)
    return report


def print_plan(pl: Any, wall: float | None = None) -> None:
    from host.cli.common import print_table
    from host.navigate.poses import error

    rows = []
    for n, s in enumerate(pl.segments, 1):
        m = s.move
        sw = "" if m.switch is None else f"{pl.states_names[m.switch.src]}->" \
            f"{pl.states_names[m.switch.dst]}, "
        rows.append((n, f"{sw}{','.join(m.primitive.states)} x {m.cycles}", m.primitive.task,
                     ", ".join(f"{v:.1f}" for v in s.predicted)))
    weighted = f"; weight {pl.weight:g}: at most {pl.weight:g}x the lattice's cheapest" \
        if pl.weight != 1.0 else ""
    took = f" (planned in {wall:.2f} s, {pl.expanded:,} nodes{weighted})" \
        if wall is not None else ""
    print_table(f"plan: {len(pl.segments)} segments, {pl.describe_cost()}{took}",
                ["#", "moves", "from task", "predicted end (mm, mm, deg)"], rows)
    d, a = error(pl.predicted_final, pl.goal)
    print(f"predicted final: {', '.join(f'{v:.1f}' for v in pl.predicted_final)}; "
          f"{d:.1f} mm and {a:.1f} deg from the goal")
    if not pl.exact:
        print("warning: composed from the start, this plan ends outside --tolerance (the "
              "lattice path reaches it; no repair of the drift held): a finer --lattice "
              "helps; on the robot the closed loop replans from the measured pose",
              file=sys.stderr)


def print_gaits(gaits: list[dict[str, Any]]) -> None:
    """Each gait the run measured: its cycle as learned, as run, and as the last replans
    predicted it."""
    if not gaits:
        return
    from host.cli.common import print_table

    def f(v: list[float]) -> str:
        return ", ".join(f"{x:+.1f}" for x in v)

    print_table("gaits as run (per cycle: mm, mm, deg)",
                ["gait", "cycles run", "learned", "measured", "predicted"],
                [(",".join(g["gait"]), f"{g['cycles']:.0f}", f(g["learned"]),
                  f(g["measured"]), f(g["used"])) for g in gaits])


def _write_json(path: str, obj: Any) -> None:
    from host.navigate.executor import _plain
    from host.rewards import write_json_atomic

    write_json_atomic(path, _plain(obj))


def _run(args: argparse.Namespace, rewards: Any, lib: Any, arena: Any, goal: Any,
         st: Any) -> int:
    from host.cli.learn_cmds import default_pose_spec
    from host.navigate.executor import LOG_NAME, RunLog, check_reached, navigate
    from host.pose import make_pose_source

    root = check_output_dir(args.runs_dir, "--runs-dir")
    name = args.name or time.strftime("navigate-%Y%m%d-%H%M%S")
    folder = root / name
    if (folder / LOG_NAME).exists():
        raise UsageError(f"{folder} already holds a navigation run", "pick another --name")
    with open_device(args) as dev:
        m, p = dev.info.mechanisms, dev.info.behaviours
        if (rewards.mechanisms, rewards.behaviours) != (m, p):
            raise UsageError(f"{args.rewards} is for a robot with {rewards.mechanisms} "
                             f"mechanisms and {rewards.behaviours} behaviours; this device "
                             f"has {m} and {p}", "navigate with a file learned on this robot")
        pose = make_pose_source(args.pose or default_pose_spec(dev), port=args.port)
        if pose.name == "manual":
            raise UsageError("--pose manual measures single transitions, not a moving robot",
                             "use --pose sim or csv:FILE")
        folder.mkdir(parents=True, exist_ok=True)
        log = RunLog(folder / LOG_NAME)
        try:
            with pose:
                pose.start(dev)
                pace_link_watchdog(dev, pose)
                log("start", rewards=str(args.rewards), goal=goal,
                    tolerance=list(st.tolerance), arena=arena.to_json(),
                    pose_source=pose.describe(), settings={
                        "lattice": list(st.lattice), "replan_sigma": st.k_sigma,
                        "clearance": st.clearance, "top": args.top, "weight": st.weight,
                        "aim": st.aim,
                        "adapt": not args.no_adapt})
                try:
                    out = navigate(dev, pose, lib, arena, goal, st, log, args.max_segments,
                                   adapt=not args.no_adapt)
                except KeyboardInterrupt:
                    sys.stderr.write(f"interrupted: the robot was stopped; the run is in "
                                     f"{folder}\n")
                    return 130
        finally:
            log.close()
    _report(args, out, folder, arena, goal, st, log)
    check_reached(out)
    return 0


def _report(args: argparse.Namespace, out: Any, folder: Path, arena: Any, goal: Any,
            st: Any, log: Any) -> None:
    if out.plans:
        print_plan(out.plans[0])
    print(f"final: {', '.join(f'{v:.1f}' for v in out.final)}; error {out.error[0]:.1f} mm, "
          f"{out.error[1]:.1f} deg; {out.segments} segments "
          f"({out.replans_on_deviation} stopped on a deviation), {out.moving_s:.1f} s of "
          f"motion (planned: {out.plans[0].cost if out.plans else 0:.1f}); "
          f"run: {folder}")
    print_gaits(out.gaits)
    if args.json:
        d = out.plans[0].to_json() if out.plans else {"segments": [], "states": []}
        d.update({"final": out.final, "error": list(out.error), "arrived": out.arrived,
                  "executed_segments": out.segments, "moving_s": out.moving_s,
                  "gaits": out.gaits})
        _write_json(args.json, d)
    if args.plot:
        from host import plots

        plots.plot_navigation(arena, [r["plan"] for r in log.records if r["kind"] == "plan"],
                              [r["pose"] for r in log.records if r["kind"] == "pose"],
                              args.plot, goal, st.tolerance)
