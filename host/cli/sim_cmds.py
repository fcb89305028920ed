"""``manduca sim``: run the emulator, list its presets, sweep a design parameter.

One of the three places in ``host/`` that use ``hil_sim`` (DESIGN.md). Bad input is
a ``UsageError`` (one line, a hint, exit 2).
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
from typing import Any

from host.cli.common import add_set_options
from host.errors import DeviceError, UsageError

RUN_EXAMPLES = """examples:
  manduca sim                                   midline-s on the table, real time
  manduca sim --preset i-shape --surface carpet --speed 20 --seed 7
  manduca sim --tcp 5760                        also serve socket://127.0.0.1:5760
  manduca sim presets                           list robots and surfaces
  manduca sim --preset fitted.toml --set mu_soft=0.6
                                                a preset file with one value changed
  manduca sim params                            the parameters --set, sweep and fit accept
  manduca sim fit robot.json@i-shape --out fitted.toml     calibrate to a robot's rewards
  manduca sim sweep d=4:56:4 --gait 00,11 --plot rotation.png

It prints two lines a script can parse, then runs until Ctrl-C:
  manduca-sim: serial /dev/pts/N (link /tmp/manduca-sim/ttySIM0)
  manduca-sim: observer 127.0.0.1:PORT
"""

SWEEP_EXAMPLES = """examples:
  manduca sim sweep d=4:56:4 --gait 00,11                the hop gait, d = 4, 8, ... 56 mm
  manduca sim sweep d=4,30,56 --gait 00,11 --cycles 10 --plot hop.png
  manduca sim sweep d=0:60:5 --gait 10,11,01 --json     the inching gait, as JSON
  manduca sim sweep d=4:56:4 mu_soft=0.5,0.68 --seeds 1:8 --out rows.csv
                                                        a grid, 8 seeds: mean +- std
  manduca sim sweep d=4,30,56 --learn --rounds 5 --workers 2 --out best.csv
                                                        learn + optimise at each point
  manduca sim sweep body_ei_plan_nmm2=1e5,3e5,1e6 --scheduler tcp://10.0.0.5:8786

NAME is any emulator parameter (`manduca sim params`; d = d_mm); several NAME=...
make a grid. Rows (one per point, seed and, with --learn, task) go to --out.
"""


def register(sub: Any) -> None:
    p = sub.add_parser("sim", help="run the emulator (real firmware + physics) behind a pty",
                       description="Run the emulator: the real firmware against a physics "
                       "model of the robot, behind a pty (and optionally TCP), with a "
                       "JSON-lines observer channel for ground truth and fault injection.",
                       epilog=RUN_EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_robot_args(p)
    p.add_argument("--speed", type=float, default=1.0,
                   help="N x real time; 0 = as fast as possible (default 1)")
    p.add_argument("--tcp", type=int, default=None, metavar="PORT",
                   help="also serve the serial stream on 127.0.0.1:PORT (0 = any free port)")
    p.add_argument("--symlink", default="auto", metavar="PATH",
                   help="stable symlink to the pty (default /tmp/manduca-sim/ttySIM<n>)")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="config file the firmware loads and SAVE_CONFIG writes "
                   "(default: a fresh factory config each run)")
    p.add_argument("--observer-port", type=int, default=0, metavar="PORT",
                   help="observer port on 127.0.0.1 (default: any free port)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds of device time (default: run until Ctrl-C)")
    p.set_defaults(func=cmd_run)
    ssub = p.add_subparsers(dest="sim_command", metavar="SUBCOMMAND", parser_class=type(p))

    pp = ssub.add_parser("presets", help="list robot and surface presets",
                         description="List the robot and surface presets (hil_sim/presets/).",
                         epilog="example: manduca sim presets --json",
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    pp.add_argument("--json", action="store_true", help="print JSON")
    pp.set_defaults(func=cmd_presets)

    sp = ssub.add_parser("sweep", help="run a gait (or learn) over a grid of emulator parameters",
                         description="Design sweep: run a gait (default the hop 00,11) on the "
                         "emulator at each value of one or more parameters (a grid; d, the "
                         "tendon attachment, is the paper's design tool) and report rotation "
                         "and translation per cycle, or with --learn the best gait and its "
                         "cost per task; several seeds give mean +- std.",
                         epilog=SWEEP_EXAMPLES,
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    sp.add_argument("specs", nargs="+", metavar="SPEC", help="NAME=START:STOP:STEP or "
                    "NAME=V1,V2,...; NAME is any emulator parameter (d = d_mm, mm)")
    sp.add_argument("--gait", default=None, help="states, comma separated (default 00,11)")
    sp.add_argument("--cycles", type=int, default=5, help="cycles per value (default 5)")
    sp.add_argument("--seeds", default=None, metavar="A:B|S,S,...",
                    help="several seeds per point, reported as mean +- std (default --seed)")
    sp.add_argument("--learn", action="store_true",
                    help="learn and optimise at each point instead of running one gait: the "
                    "best gait and its cost per task")
    sp.add_argument("--rounds", type=int, default=5,
                    help="Euler rounds learned per point with --learn (default 5)")
    sp.add_argument("--out", default=None, metavar="ROWS.csv|ROWS.parquet",
                    help="write the tidy rows (parquet needs pyarrow)")
    sp.add_argument("--plot", metavar="FILE.png", default=None,
                    help="plot rotation against the (one) swept parameter")
    sp.add_argument("--json", action="store_true", help="print the rows as JSON")
    from host.cli.sim_fit_cmds import add_executor_options

    add_executor_options(sp)
    _add_robot_args(sp)
    sp.set_defaults(func=cmd_sweep)

    from host.cli import sim_fit_cmds

    sim_fit_cmds.register(ssub)


def _add_robot_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="midline-s",
                   help="robot preset or preset FILE.toml (default midline-s; `manduca sim "
                   "presets` lists them)")
    p.add_argument("--surface", default="table", help="surface preset (default table)")
    p.add_argument("--seed", type=int, default=1, help="seed of every random draw (default 1)")
    p.add_argument("--voltage", type=float, default=None, metavar="V",
                   help="supply voltage (default the preset's, 11 V as in the paper)")
    add_set_options(p)


# ------------------------------------------------------------------ checks

def _check_common(args: argparse.Namespace) -> None:
    from hil_sim import presets

    presets.load(args.preset, "robot")
    presets.load(args.surface, "surface")
    if args.voltage is not None:
        if not math.isfinite(args.voltage):
            raise UsageError(f"--voltage {args.voltage} is not a number", "e.g. --voltage 12")
        presets.check_voltage(args.voltage)
    if not 0 <= args.seed < 2**63:
        raise UsageError(f"--seed {args.seed} is out of range", "use 0 .. 2^63-1")
    args.set_values = parse_set_options(args)


def parse_set_options(args: argparse.Namespace) -> dict[str, float]:
    """``--set``/``--spread`` as registry name -> value (UsageError on a bad one)."""
    from hil_sim import params

    return params.parse_sets(args.sets, args.spread)


def _check_run(args: argparse.Namespace) -> None:
    _check_common(args)
    if not math.isfinite(args.speed) or args.speed < 0:
        raise UsageError(f"--speed {args.speed}: give 0 (as fast as possible) or a factor > 0",
                         "e.g. --speed 20")
    if args.tcp is not None and not 0 <= args.tcp <= 65535:
        raise UsageError(f"--tcp {args.tcp} is not a TCP port",
                         "use 1..65535 (0 = any free port), e.g. --tcp 5760")
    if not 0 <= args.observer_port <= 65535:
        raise UsageError(f"--observer-port {args.observer_port} is not a TCP port",
                         "use 1..65535, or leave it out for any free port")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UsageError(f"--duration {args.duration}: give device seconds > 0",
                         "e.g. --duration 10")
    if args.config is not None:
        from hil_sim.emulator import check_config_path

        why = check_config_path(args.config)
        if why:
            print(f"note: --config {args.config} is not a saved config ({why}): the firmware "
                  "starts from the defaults, and `manduca config save` overwrites the file",
                  file=sys.stderr, flush=True)


# ------------------------------------------------------------------ commands

def cmd_run(args: argparse.Namespace) -> int:
    _check_run(args)
    from hil_sim import Emulator

    emu = Emulator(preset=args.preset, surface=args.surface, seed=args.seed, speed=args.speed,
                   link="pty", tcp_port=args.tcp, voltage=args.voltage,
                   symlink=None if args.symlink in ("", "none") else args.symlink,
                   config_path=args.config, observer_port=args.observer_port,
                   sets=args.set_values)
    # Ctrl-C and SIGTERM only set a flag that the serving loop polls: an exception raised
    # asynchronously in the main thread could land while it holds the runner's lock
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda _s, _f: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        host, port = emu.observer
        print(f"manduca-sim: serial {emu.pty_path} (link {emu.symlink or 'none'})", flush=True)
        print(f"manduca-sim: observer {host}:{port}", flush=True)
        if emu.tcp_url:
            print(f"manduca-sim: tcp {emu.tcp_url}", flush=True)
        sets = "".join(f", {k}={v:g}" for k, v in args.set_values.items())
        print(f"manduca-sim: {args.preset} on {args.surface}, seed {args.seed}, "
              f"{emu.resolved.voltage:g} V{sets}, speed {args.speed:g}x; Ctrl-C stops",
              file=sys.stderr, flush=True)
        _serve(emu, args.duration, stop)
    except KeyboardInterrupt:  # a Ctrl-C before the handlers were in place
        pass
    finally:
        emu.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print("manduca-sim: stopped", file=sys.stderr, flush=True)
    return 0


def _serve(emu: Any, duration: float | None, stop: threading.Event) -> None:
    start = emu.device_time()
    while not stop.wait(0.2):
        t = emu.device_time()  # raises DeviceError if the loop died
        if duration is not None and t - start >= duration:
            return


def cmd_presets(args: argparse.Namespace) -> int:
    from hil_sim import presets

    rows = [{"name": p.name, "kind": p.kind, "summary": p.summary,
             "file": str(p.path.name), **_highlights(p.params)} for p in presets.all_presets()]
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    for kind in ("robot", "surface"):
        print(f"{kind}s:")
        for r in (r for r in rows if r["kind"] == kind):
            print(f"  {r['name']:<16} {r['summary']}")
    print(f"supply voltage: {presets.DEFAULT_VOLTAGE:g} V by default (--voltage, "
          f"{presets.VOLTAGE_RANGE[0]:g}..{presets.VOLTAGE_RANGE[1]:g} V)")
    print("sources: the comments in hil_sim/presets/*.toml")
    return 0


def _highlights(params: dict[str, Any]) -> dict[str, Any]:
    keys = ("d_mm", "mech_type", "preferred_dir", "mu", "supply_v")
    return {k: params[k] for k in keys if k in params}


def cmd_sweep(args: argparse.Namespace) -> int:
    _check_common(args)
    from hil_sim import sweep
    from hil_sim.executor import Executor, Interrupted, check_options

    names, grid = sweep.parse_grid(args.specs)
    if args.learn and args.gait is not None:
        raise UsageError("--learn finds the best gait itself; --gait is for a fixed gait",
                         "drop --gait, or drop --learn")
    gait = sweep.parse_gait(args.gait or "00,11")
    if not 1 <= args.cycles <= 1000:
        raise UsageError(f"--cycles {args.cycles} is out of range", "use 1..1000, e.g. --cycles 5")
    if not 1 <= args.rounds <= 100:
        raise UsageError(f"--rounds {args.rounds} is out of range", "use 1..100, e.g. --rounds 5")
    seeds = sweep.parse_seeds(args.seeds) if args.seeds is not None else [args.seed]
    if len(grid) * len(seeds) > sweep.MAX_POINTS:
        raise UsageError(f"{len(grid)} points x {len(seeds)} seeds is too many runs",
                         f"give at most {sweep.MAX_POINTS}")
    if args.plot is not None:
        if not args.plot.lower().endswith(".png"):
            raise UsageError(f"--plot {args.plot}: the plot is a PNG file", "e.g. --plot sweep.png")
        if len(names) != 1 or args.learn:
            raise UsageError("--plot draws rotation against one swept parameter",
                             "sweep one parameter without --learn, or use --out and plot "
                             "the rows yourself")
    out = sweep.check_out(args.out) if args.out else None
    check_options(args.workers, args.scheduler)
    points = [sweep.Point(tuple(names), values, seed, args.preset, args.surface, args.voltage,
                          tuple(args.set_values.items()), tuple(gait), args.cycles, args.learn,
                          args.rounds) for values in grid for seed in seeds]
    what = ("learn + optimise" if args.learn
            else f"gait {args.gait or '00,11'}, {args.cycles} cycles")
    try:
        with Executor(args.workers, args.scheduler, progress=False if args.quiet else None,
                      label="sweep") as ex:
            rows = sweep.sweep(points, ex)
    except Interrupted as e:
        rows = [r for _, rs in sorted(e.done) for r in rs]
        print(f"interrupted: {len(e.done)} of {len(points)} runs done", file=sys.stderr)
    summary = sweep.summarise(rows, names)
    if out is not None:
        sweep.write_rows(rows, out)
    if args.plot and summary:
        sweep.plot(summary, names[0], args.plot, f"{what}, {args.surface}, seeds "
                   f"{args.seeds or args.seed}")
    if args.json:
        print(json.dumps([sweep.jsonable(r) for r in (rows if len(seeds) == 1 else summary)],
                         indent=1))
    else:
        print(f"sweep {' '.join(args.specs)}, {what}, {args.preset} body on {args.surface}, "
              f"seed{'s ' + args.seeds if args.seeds else ' ' + str(args.seed)}")
        _print_summary(summary, names, args.learn, len(seeds) > 1)
        if out is not None:
            print(f"rows: {out}")
        if args.plot:
            print(f"plot: {args.plot}")
    if rows and all(r["result"].startswith("failed") for r in rows):
        raise DeviceError("every sweep run failed", "see the result column; is `make sim` fresh?")
    return 0


def _print_summary(summary: list[dict[str, Any]], names: list[str], learn: bool,
                   seeds: bool) -> None:
    def width(w: int) -> int:
        return w + 6 if seeds else w  # room for "±0.000"

    def pm(r: dict[str, Any], m: str, w: int, prec: int) -> str:
        v, s = r[m], r.get(f"{m}_std", math.nan)
        text = f"{v:.{prec}f}" + (f"±{s:.{prec}f}" if seeds and math.isfinite(s) else "")
        return text.rjust(width(w))

    cols = " ".join(f"{n:>{max(6, len(n))}}" for n in names)
    if learn:
        print(f"{cols} {'task':<12} {'best gait':<14} {'cost':>{width(9)}}  seeds")
        for r in summary:
            vals = " ".join(f"{r[n]:{max(6, len(n))}.{_prec(r[n])}f}" for n in names)
            share = f" ({r['gait_share']:.0%})" if seeds else ""
            print(f"{vals} {r['task']:<12} {r['gait'] or 'stand still':<14} "
                  f"{pm(r, 'cost', 9, 3)}  {r['ok']}/{r['seeds']}{share}")
        return
    print(f"{cols} {'rot_deg/cyc':>{width(12)}} {'fwd_mm/cyc':>{width(11)}} "
          f"{'lat_mm/cyc':>{width(11)}} {'cycle_s':>{width(8)}} {'ok':>6}")
    for r in summary:
        vals = " ".join(f"{r[n]:{max(6, len(n))}.{_prec(r[n])}f}" for n in names)
        print(f"{vals} {pm(r, 'rotation_deg_per_cycle', 12, 3)} "
              f"{pm(r, 'forward_mm_per_cycle', 11, 3)} {pm(r, 'lateral_mm_per_cycle', 11, 3)} "
              f"{pm(r, 'cycle_s', 8, 3)} {r['ok']:>3}/{r['seeds']}")


def _prec(v: float) -> int:
    """Decimals that show a swept value (1 for d = 4.0, more for mu = 0.68 or 1e-3)."""
    for p in range(1, 7):
        if abs(round(v, p) - v) < 1e-9 * max(1.0, abs(v)):
            return p
    return 6
