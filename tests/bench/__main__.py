"""Run every bench module and print its figures next to what they compare with.

Each ``tests/bench/bench_<part>.py`` defines ``run() -> list[Figure]`` where a
Figure is ``(name, measured, compared_with)``: three strings. Figures are measured
within one run on a shared machine, so compare ratios, not absolute numbers. A check
inside a bench that fails (tests.bench.checks.check), or a bench that raises, makes the
exit status 1; a missed goal is only marked MISSED. The header says how the last
`make test-stress` went (build/test-stress/result.json).
"""

from __future__ import annotations

import importlib
import json
import pkgutil
import sys
import time
from pathlib import Path

import tests.bench as pkg
from tests.bench import checks

STRESS = Path(__file__).resolve().parents[2] / "build" / "test-stress" / "result.json"


def stress_header() -> str:
    """The last `make test-stress`, in one line."""
    try:
        r = json.loads(STRESS.read_text())
        target = f"make {r['target']}" + (f" {r['args']}" if r.get("args") else "")
        ok = r["runs"] - r["failed"]
        return (f"make test-stress, last run {r['finished']}: {ok} of {r['runs']} runs of "
                f"{target} passed under {r['hog']}" + ("" if r["failed"] == 0 else " (FAILED)"))
    except FileNotFoundError:
        return "make test-stress: never run in this tree (build/test-stress/result.json)"
    except (ValueError, KeyError, TypeError) as e:
        return f"make test-stress: unreadable result {STRESS} ({e!r})"


def main() -> int:
    from rich.console import Console
    from rich.table import Table

    console = Console(width=None if sys.stdout.isatty() else 140)
    failed = 0
    only = set(sys.argv[1:])
    console.print(stress_header())
    for mod in sorted(m.name for m in pkgutil.iter_modules(pkg.__path__)):
        if not mod.startswith("bench_") or (only and mod[6:] not in only):
            continue
        module = importlib.import_module(f"tests.bench.{mod}")
        seen = len(checks.FAILED)
        t0 = time.perf_counter()
        try:
            figures = module.run()
        except Exception as e:  # a failing bench is reported, the others still run
            console.print(f"[red]{mod}: failed: {e!r}[/red]")
            failed += 1
            continue
        table = Table(title=f"{mod[6:]}  ({time.perf_counter() - t0:.1f} s)", title_justify="left")
        table.add_column("figure")
        table.add_column("measured", justify="right")
        table.add_column("compared with")
        for name, measured, compared in figures:
            table.add_row(name, measured, compared)
        console.print(table)
        for what in checks.FAILED[seen:]:
            console.print(f"[red]{mod}: CHECK FAILED: {what}[/red]")
    if checks.FAILED:
        console.print(f"[red]{len(checks.FAILED)} check(s) failed inside the benches[/red]")
    return 1 if failed or checks.FAILED else 0


if __name__ == "__main__":
    raise SystemExit(main())
