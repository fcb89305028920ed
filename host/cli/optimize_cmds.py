"""``manduca optimize REWARDS.json``: the best periodic gait per task, with the reasoning."""

from __future__ import annotations

import argparse
import json
import math
import sys

from host.errors import UsageError
from host.gaits import METHODS, TASKS, OptimizeResult, optimize
from host.rewards import load

EPILOG = """\
examples:
  manduca optimize runs/demo/rewards.json --task translate+x --top 5
  manduca optimize rewards.json --task all --json
  manduca optimize rewards.json --weights x=1,y=-1,theta=-0.5
  manduca optimize rewards.json --task rotate+ --per-second
  manduca optimize rewards.json --risk 1 --max-std 4 --method milp --time-limit 30

cost: desired motion minus the sum of |residual motions| (paper Eqs. S_x, S_±θ), e.g.
translate+x = J_x - (|J_y| + |J_θ|). --weights: AXIS=W terms; W > 0 desired motion,
W < 0 penalised |residual|, --weights=-x=1,... desired motion along -x.

methods: above K = 8, auto runs the branch and bound (bnb, in C) for every objective;
the MILP (HiGHS) solves them all too. Random K = 32 rewards (solver time, make bench):
the best gait in 0.3-0.6 s and five in 0.5-1.3 s with bnb; 2-15 s and 50-120 s with the
MILP, where each runner-up proves again that no other circuit beats it. --risk 1 at
K = 32: 0.5-3 s with bnb, 10-45 s with the MILP; --max-std: 1-3 s and 6-11 s.
--time-limit stops either; the answer then says which places are proven, and the gap.

On a terminal, a status line on stderr shows what the search is doing (the best cost,
the tie-break, the next of --top N) and the time so far; stdout holds only the answer.
Above K = 16 the MILP uses a second core (forked solver processes, Linux);
MANDUCA_SOLVE_WORKERS=1 keeps it to one, with the same answers.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("optimize", help="best periodic gait for a task from a rewards file",
                       description="Find the best periodic gait (elementary circuit of the "
                       "state graph) for a locomotion task.", epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("rewards", metavar="REWARDS.json", help="a manduca.rewards/1 file")
    p.add_argument("--task", default=None,
                   help=f"{'|'.join(TASKS)}|all (default translate+x; not with --weights)")
    p.add_argument("--top", type=int, default=5, help="how many distinct gaits to rank (5)")
    p.add_argument("--json", action="store_true",
                   help="print JSON instead of tables: per task the ranked gaits, method, "
                   "optimal, gap and tie_break_proven (false when more circuits tie at the "
                   "proven cost than the MILP's tie search collects, or when --time-limit "
                   "ran out after the cost was proven; null where ties were not searched: "
                   "the cost not proven (optimal false), or --risk on the MILP above K = 16), "
                   "proven_places (how many ranked gaits, from the first, are proven: all "
                   "of them when optimal; fewer when --time-limit ran out on a runner-up) and "
                   "confidence: the best gait's cost posterior from the file's std and n "
                   "(sd, p_beats_still, p_beats_runner_up, min_trials, clear: p_beats_still >= "
                   "0.95; null without them)")
    p.add_argument("--method", default="auto", choices=METHODS,
                   help="auto (enumerate up to K = 8; above, the branch and bound), "
                        "enumerate (K <= 10), bnb (branch and bound on assignment bounds, "
                        "in C, K <= 128, --top <= 256), milp (HiGHS, any objective)")
    p.add_argument("--time-limit", type=float, default=None, metavar="S",
                   help="time limit of the exact search (bnb or milp) in seconds; "
                        "reports the gap when reached")
    p.add_argument("--weights", default=None,
                   help="a custom cost instead of --task, e.g. x=1,y=-1,theta=-1")
    p.add_argument("--per-second", action="store_true",
                   help="maximise cost per second of cycle time (needs duration_s)")
    p.add_argument("--risk", type=float, default=0.0, metavar="K",
                   help="maximise cost - K·std (needs the learned std)")
    p.add_argument("--max-std", type=float, default=None, metavar="S",
                   help="only gaits whose cost std per cycle is <= S")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.task is not None and args.weights is not None:
        raise UsageError(f"--weights is a custom task: it replaces --task {args.task}",
                         "give --task or --weights, not both")
    task = args.task or "translate+x"
    rewards = load(args.rewards)
    tasks = list(TASKS) if task == "all" else [task]
    results = {}
    with SolveStatus() as status:
        for t in tasks:
            results[t] = optimize(rewards, task=t, top=args.top, method=args.method,
                                  time_limit=args.time_limit, weights=args.weights,
                                  per_second=args.per_second, risk=args.risk,
                                  max_std=args.max_std, progress=status.line(t))
    if args.json:
        out = {t: r.to_json() for t, r in results.items()} if task == "all" \
            else next(iter(results.values())).to_json()
        sys.stdout.write(json.dumps(out, indent=1) + "\n")
        return 0
    for r in results.values():
        _print_result(r, rewards.units, args.per_second)
    return 0


class SolveStatus:
    """A status line on stderr (spinner, what the exact search is doing, time so far) while a
    solve runs, when stderr is a terminal; it starts with the first line the solver
    sends (enumeration sends none) and is cleared at the end, so stdout stays clean."""

    def __init__(self) -> None:
        from rich.console import Console

        self.console = Console(stderr=True)
        self.bar = None
        self.task = None

    def __enter__(self) -> SolveStatus:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.stop()

    def line(self, task: str):
        def update(text: str) -> None:
            if not self.console.is_terminal:
                return
            first = self.bar is None
            if first:
                from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

                self.bar = Progress(SpinnerColumn(), TextColumn("{task.description}"),
                                    TimeElapsedColumn(), console=self.console, transient=True)
                self.task = self.bar.add_task("", total=None)
                self.bar.start()
            # the first line is drawn at once (a quick solve replaces it before the 10 Hz
            # refresh would); the ones after it at the refresh's pace
            self.bar.update(self.task, description=f"{task}: {text}", refresh=first)
        return update


def _print_result(res: OptimizeResult, units: dict[str, str], per_second: bool = False) -> None:
    from rich.console import Console
    from rich.table import Table

    con = Console()
    title = f"{res.task}: cost {res.objective}"
    table = Table(title=title, title_justify="left")
    for col in ("#", "gait", "J_x", "J_y", "J_θ", "cost", "SE(2) cost"):
        table.add_column(col, justify="left" if col == "gait" else "right")
    for n, g in enumerate(res.ranked, 1):
        mark = " [bold green]<- best[/]" if g.indices == res.best.indices else ""
        table.add_row(str(n), " → ".join(g.states + g.states[:1]) + mark,
                      f"{g.J['x']:.3g}", f"{g.J['y']:.3g}", f"{g.J['theta']:.3g}",
                      f"{g.cost:.4g}", f"{g.se2['cost']:.4g}" if g.se2 else "")
    con.print(table)
    for line in res.reasoning:
        con.print(f"  {line}", highlight=False)
    u = f"({units.get('x', 'mm')}, {units.get('theta', 'deg')}{' per s' if per_second else ''})"
    if res.moves:
        con.print(f"[bold]best for {res.task}:[/] {','.join(res.best.states)}  "
                  f"cost {res.best.cost:.4g} {u}; method {res.method}, "
                  f"{_proof_text(res)}"
                  + ("" if res.confidence is None or res.confidence.clear else
                     f"; [yellow]not clear (P(beats standing still) "
                     f"{res.confidence.beats_still:.2f})[/]") + "\n", highlight=False)
    elif res.optimal or res.ranked:
        con.print(f"[bold]best for {res.task}:[/] stand still (no gait beats it)\n",
                  highlight=False)
    else:
        con.print(f"[bold]best for {res.task}:[/] unknown (time limit, no circuit found)\n",
                  highlight=False)


def _proof_text(res: OptimizeResult) -> str:
    if res.optimal:
        return "optimal"
    if res.proven_places:  # the time ran out on a runner-up
        return f"optimal (from place {res.proven_places + 1} on: {_gap_text(res.gap)})"
    return _gap_text(res.gap)


def _gap_text(gap: float | None) -> str:
    known = gap is not None and math.isfinite(gap)
    return "time limit reached" + (f", gap {gap:.2%}" if known else ", gap unknown")
