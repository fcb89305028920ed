"""``manduca sim fit`` and ``manduca sim params``: calibrate the emulator to a robot.

Part of the ``manduca sim`` command (the emulator's place in ``host/``, beside
sim_cmds.py). Bad input is one UsageError line, exit 2, before any work and before
anything is written.
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from pathlib import Path
from typing import Any

from host.cli.common import check_output_file, check_seed
from host.errors import UsageError

FIT_EXAMPLES = """examples:
  manduca sim fit runs/table-1/rewards.json@i-shape --budget 200 --out fitted.toml
  manduca sim fit a.json@i-shape b.json@midline-s c.json@simple-s --out fitted/ \\
      --params body_ei_plan_nmm2,channel_mu,mu_soft --budget 400 --json fit.json
  manduca sim fit robot.json@i-shape:carpet --workers 8 --seeds 1:4 --out carpet.toml
  manduca sim fit robot.json --scheduler tcp://10.0.0.5:8786 --budget 2000 --out f.toml

Each evaluation learns --rounds Euler rounds on the emulator through the real
firmware in lockstep with the host's own learner, at --seed; the fit (CMA-ES) makes
--budget of them per target. Ctrl-C keeps the best so far and writes it.
The fitted preset works anywhere a preset does: manduca demo --preset fitted.toml
"""

PARAMS_EXAMPLES = """examples:
  manduca sim params                    every parameter --set, sweep and fit accept
  manduca sim params --json
"""

DEFAULT_BUDGET = 200
DEFAULT_ROUNDS = 5
MAX_ROUNDS = 100


def add_executor_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("executor (Dask)")
    g.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: one per core)")
    g.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="use an existing Dask cluster instead (workers with one thread each "
                   "and this project installed)")
    g.add_argument("--quiet", action="store_true", help="no progress bar")


def register(ssub: Any) -> None:
    fp = ssub.add_parser("fit", help="fit the emulator's uncertain parameters to rewards files",
                         description="Calibrate the emulator to a measured robot: fit its "
                         "uncertain physical parameters (hil_sim/params.py) so that learning "
                         "on the emulator gives the target rewards files' matrices (mean, and "
                         "std where the files have std and n). Several targets are fit "
                         "jointly with shared parameters; each keeps its preset's geometry.",
                         epilog=FIT_EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    fp.add_argument("targets", nargs="+", metavar="TARGET.json[@PRESET[:SURFACE]]",
                    help="a rewards file and the robot preset (name or FILE.toml) and surface "
                    "it was learned with (default: the file's meta, else midline-s:table)")
    fp.add_argument("--params", default=None, metavar="NAME,...",
                    help="free parameters (default: the registry's uncertain set, plus the "
                    "variation parameters when every target has std and n)")
    fp.add_argument("--budget", type=int, default=DEFAULT_BUDGET, metavar="N",
                    help=f"parameter sets to evaluate (default {DEFAULT_BUDGET})")
    fp.add_argument("--seed", type=int, default=1, help="emulator and optimiser seed (1)")
    fp.add_argument("--seeds", default=None, metavar="A:B|S,S,...",
                    help="learn each evaluation at several emulator seeds and pool them (the "
                    "mean of the means): a fit less tied to one virtual floor; costs x seeds")
    fp.add_argument("--rounds", type=int, default=DEFAULT_ROUNDS,
                    help=f"Euler rounds per evaluation (default {DEFAULT_ROUNDS})")
    fp.add_argument("--settle", type=float, default=0.3, help="settle time, device s (0.3)")
    fp.add_argument("--out", required=True, metavar="FITTED.toml|DIR",
                    help="the fitted robot preset (one target), or a folder with one "
                    "preset per target")
    fp.add_argument("--json", default=None, metavar="REPORT.json", help="write the report")
    fp.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="sets",
                    help="hold a parameter at a value for every target (repeatable)")
    fp.add_argument("--spread", type=float, default=None, metavar="S",
                    help="variation scale of the emulator during the fit (default 1)")
    add_executor_options(fp)
    fp.set_defaults(func=cmd_fit)

    pp = ssub.add_parser("params", help="list the emulator parameters (--set, sweep, fit)",
                         description="The parameter registry (hil_sim/params.py): name, "
                         "unit, plausible range, whether the fit treats it as uncertain, "
                         "whether it is a variation mechanism, and its source.",
                         epilog=PARAMS_EXAMPLES,
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    pp.add_argument("--json", action="store_true", help="print JSON")
    pp.set_defaults(func=cmd_params)


def cmd_params(args: argparse.Namespace) -> int:
    from hil_sim import params

    rows = [{"name": p.name, "unit": p.unit, "lo": p.lo, "hi": p.hi, "uncertain": p.uncertain,
             "variation": p.variation, "source": p.source} for p in params.available()]
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    from rich.console import Console
    from rich.table import Table

    t = Table(title="emulator parameters (--set NAME=VALUE, sim sweep NAME=..., sim fit "
              "--params NAME,...)")
    for c in ("name", "unit", "range", "fit", "source"):
        t.add_column(c)
    for r in rows:
        role = "uncertain" if r["uncertain"] else ("variation" if r["variation"] else "")
        t.add_row(r["name"], r["unit"], f"{r['lo']:g}..{r['hi']:g}", role, r["source"])
    Console().print(t)
    return 0


def _check(args: argparse.Namespace) -> tuple[list[Any], list[Any]]:
    from hil_sim import executor, fit, params

    check_seed(args.seed)
    fit.check_budget(args.budget)
    if not 1 <= args.rounds <= MAX_ROUNDS:
        raise UsageError(f"--rounds {args.rounds} is out of range",
                         f"use 1..{MAX_ROUNDS}; 2 or more for the std")
    if not (math.isfinite(args.settle) and 0 <= args.settle <= 10):
        raise UsageError(f"--settle {args.settle}: give 0..10 s", "e.g. --settle 0.3")
    executor.check_options(args.workers, args.scheduler)
    out = Path(args.out)
    if len(args.targets) == 1 and out.suffix == ".toml":
        check_output_file(out, "--out")
    else:
        if out.suffix == ".toml":
            raise UsageError(f"--out {out}: {len(args.targets)} targets need a folder",
                             "give --out DIR (one preset per target)")
        if out.exists() and not out.is_dir():
            raise UsageError(f"--out {out} is a file", "give a folder for several targets")
        if not out.parent.is_dir():
            raise UsageError(f"--out {out}: the folder {out.parent} does not exist",
                             "create it first")
    if args.json:
        check_output_file(args.json, "--json")
    from hil_sim.sweep import parse_seeds

    args.seed_list = parse_seeds(args.seeds) if args.seeds is not None else None
    sets = params.parse_sets(args.sets, args.spread)
    targets = [fit.parse_target(spec, sets) for spec in args.targets]
    names = {t.name for t in targets}
    if len(targets) > 1 and len(names) < len(targets):
        raise UsageError("two targets have the same preset; each writes DIR/<preset>.toml",
                         "fit them separately, or give each its own preset file")
    wanted = None if args.params is None else [n.strip() for n in args.params.split(",")
                                               if n.strip()]
    free = fit.free_parameters(wanted, targets)
    held = [f.param.name for f in free if f.param.name in sets]
    if held:
        raise UsageError(f"{held[0]} is both fitted (--params) and held (--set)",
                         "drop one of the two")
    if args.rounds < 2 and any(t.has_spread for t in targets):
        raise UsageError("--rounds 1 gives no std to compare with the targets' std",
                         "use --rounds 2 or more")
    return targets, free


def cmd_fit(args: argparse.Namespace) -> int:
    targets, free = _check(args)
    from rich.console import Console

    from hil_sim import fit, fit_report
    from hil_sim.executor import Executor

    command = "manduca sim fit " + " ".join(shlex.quote(a) for a in sys.argv[3:]) \
        if sys.argv[1:2] == ["sim"] else "manduca sim fit " + " ".join(args.targets)
    console = Console(stderr=True)
    console.print(f"fitting {', '.join(f.param.name for f in free)} to "
                  f"{len(targets)} target(s), budget {args.budget}, {args.rounds} rounds per "
                  f"evaluation, seed{'s ' + args.seeds if args.seeds else ' ' + str(args.seed)}")
    try:
        with Executor(args.workers, args.scheduler, progress=None if not args.quiet else False,
                      label="fit") as ex:
            res = fit.fit(targets, free, args.budget, args.seed, args.rounds, args.settle, ex,
                          seeds=args.seed_list)
    except KeyboardInterrupt:
        raise UsageError("the fit was interrupted before any evaluation finished",
                         "nothing was written; run it again") from None
    if res.interrupted:
        console.print("[yellow]interrupted: writing the best parameters so far[/]")
    rep = fit_report.report_json(targets, res, args.rounds, args.seed, command)
    rep["seeds"] = args.seed_list or [args.seed]
    written = fit_report.write_outputs(targets, res, Path(args.out), command)
    if args.json:
        Path(args.json).write_text(json.dumps(rep, indent=1) + "\n", encoding="utf-8")
    fit_report.print_report(rep, Console())
    for p in written:
        print(f"fitted preset: {p}")
    return 0
