"""Design sweep: run a gait, or learn and optimise, over a grid of emulator parameters.

This is the paper's design tool (Sec. Actuator Design: rotation as a function of
d), done by simulation instead of static stress analysis, and generalised: any
parameter of the registry (``hil_sim/params.py``), several at once as a grid
(``d=4:56:4 mu_soft=0.5,0.68``), several seeds. At each point and seed:

- by default the real firmware runs RUN_GAIT on the plant and the ground truth
  gives the rotation and translation per cycle (``run_point``);
- with ``learn`` it learns ``rounds`` Euler rounds with the host's learner in
  lockstep (``hil_sim.lockdev``) and optimises every task (``host.gaits``): the
  best gait and its cost per task (``learn_point``).

Each point talks to the library directly through a lockstep host (no pty), so the
result depends only on the seed; points run in parallel on ``hil_sim.executor``.
Rows are tidy (one per point, seed and, with ``learn``, task).
"""

from __future__ import annotations

import csv
import itertools
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from host.errors import DeviceError, UsageError
from host.states import check_circuit, parse_states, state_index

from . import params as registry
from . import presets
from .core import SimCore
from .lockstep import LockstepHost

ALIASES = {"d": "d_mm"}  # the paper's name of the tendon attachment
BOOT_SETTLE_S = 0.5
MAX_VALUES = 200  # values per parameter
MAX_POINTS = 20_000  # grid points x seeds
LEARN_TASKS = ("translate+x", "translate-x", "rotate+", "rotate-")
GAIT_METRICS = ("rotation_deg_per_cycle", "forward_mm_per_cycle", "lateral_mm_per_cycle",
                "cycle_s")


def parse_spec(spec: str) -> tuple[str, list[float]]:
    """``d=4:56:4`` (start:stop:step, stop included) or ``mu_soft=0.5,0.68`` -> (registry
    name, values), each value checked against the registry's range."""
    m = re.fullmatch(r"\s*([\w.]+)\s*=\s*(.+?)\s*", spec)
    if not m:
        raise UsageError(f"sweep spec '{spec}' is not NAME=RANGE", "e.g. d=4:56:4 or d=4,30,56")
    key, rng = m.groups()
    name = ALIASES.get(key, key)
    if name not in registry.names():
        try:
            registry.get(name, "sweep")
        except UsageError as e:
            raise UsageError(f"cannot sweep '{key}': not an emulator parameter",
                             e.hint) from None
    try:
        if ":" in rng:
            parts = [float(x) for x in rng.split(":")]
            if len(parts) != 3:
                raise ValueError
            start, stop, step = parts
            if not all(math.isfinite(x) for x in parts):
                raise UsageError(f"sweep range '{rng}' has a value that is not finite",
                                 "use plain numbers, e.g. d=4:56:4")
            if step <= 0 or stop < start:
                raise UsageError(f"sweep range '{rng}' is empty or runs backwards",
                                 "use START:STOP:STEP with STOP >= START and STEP > 0")
            if not (stop - start) / step < MAX_VALUES:  # count first: never build a huge list
                raise UsageError(f"sweep '{spec}' gives more than {MAX_VALUES} values",
                                 f"give 1..{MAX_VALUES} values: a larger STEP or a shorter range")
            n = int(math.floor((stop - start) / step + 1e-9)) + 1
            values = [round(start + i * step, 9) for i in range(n)]
        else:
            values = [float(x) for x in rng.split(",") if x.strip()]
    except ValueError:
        raise UsageError(f"sweep range '{rng}' is not numbers", "e.g. d=4:56:4 or d=4,30,56"
                         ) from None
    if not values or len(values) > MAX_VALUES:
        raise UsageError(f"sweep '{spec}' gives {len(values)} values",
                         f"give 1..{MAX_VALUES} values")
    if not all(math.isfinite(v) for v in values):
        raise UsageError(f"sweep '{spec}' has a value that is not finite", "use plain numbers")
    if name == "d_mm" and not all(0.0 <= v <= 60.0 for v in values):
        raise UsageError("d must lie across the 60 mm wide body", "use values in 0..60 mm")
    p = registry.get(name, "sweep")
    for v in values:
        p.check(v, "sweep")
    return name, values


def parse_grid(specs: list[str]) -> tuple[list[str], list[tuple[float, ...]]]:
    """Several specs -> (names, every combination of their values, first name slowest)."""
    if not specs:
        raise UsageError("nothing to sweep", "e.g. manduca sim sweep d=4:56:4")
    parsed = [parse_spec(s) for s in specs]
    names = [n for n, _ in parsed]
    if len(set(names)) != len(names):
        raise UsageError("a parameter is swept twice", "give each parameter once")
    count = math.prod(len(v) for _, v in parsed)
    if count > MAX_POINTS:
        raise UsageError(f"the grid has {count} points", f"give at most {MAX_POINTS}")
    return names, list(itertools.product(*[v for _, v in parsed]))


def parse_seeds(text: str) -> list[int]:
    """``1:8`` (both included), ``1,5,9`` or ``3`` -> seeds."""
    try:
        if ":" in text:
            a, b = (int(x) for x in text.split(":"))
            if b < a:
                raise UsageError(f"--seeds {text} runs backwards", "e.g. --seeds 1:8")
            if b - a + 1 > MAX_VALUES:
                raise UsageError(f"--seeds {text} gives more than {MAX_VALUES} seeds",
                                 f"give 1..{MAX_VALUES}")
            seeds = list(range(a, b + 1))
        else:
            seeds = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise UsageError(f"--seeds {text!r} is not seeds", "e.g. --seeds 1:8 or 1,2,3") from None
    if not seeds or any(not 0 <= x < 2**63 for x in seeds):
        raise UsageError(f"--seeds {text}: give seeds in 0 .. 2^63-1", "e.g. --seeds 1:8")
    if len(set(seeds)) != len(seeds):
        raise UsageError(f"--seeds {text} names a seed twice", "give each seed once")
    return seeds


def parse_gait(text: str) -> list[int]:
    """The gait's state indices; refused like `manduca gait` refuses it (not a circuit)."""
    states = parse_states(text, 2, 2)
    if len(states) < 2:
        raise UsageError(f"gait '{text}' has one state", "a gait needs 2 or more, e.g. 00,11")
    check_circuit(states, text)
    if len(states) > 16:
        raise UsageError(f"gait '{text}' has {len(states)} states", "RUN_GAIT takes at most 16")
    return [state_index(s, 2) for s in states]


def _bits(index: int) -> list[int]:
    return [(index >> 1) & 1, index & 1]  # mechanism 1 is the high digit ("10")


@dataclass(frozen=True)
class Point:
    """One run of the sweep (picklable, for the executor)."""

    names: tuple[str, ...]
    values: tuple[float, ...]
    seed: int
    robot: str
    surface: str
    voltage: float | None
    sets: tuple[tuple[str, float], ...]
    gait: tuple[int, ...] = (0, 3)
    cycles: int = 5
    learn: bool = False
    rounds: int = 5
    settle_s: float = 0.3

    def resolved(self) -> presets.Resolved:
        values = dict(self.sets)
        values.update(zip(self.names, self.values, strict=True))
        return presets.resolve(self.robot, self.surface, self.voltage, sets=values)

    def key(self) -> dict[str, Any]:
        return {**dict(zip(self.names, self.values, strict=True)), "seed": self.seed}


def run_point(pt: Point) -> list[dict[str, Any]]:
    """Run the gait at one point; one row (failed runs: NaN figures and the reason)."""
    if pt.learn:
        return learn_point(pt)
    try:
        return [{**pt.key(), **_gait_figures(pt)}]
    except DeviceError as e:
        return [{**pt.key(), **{m: math.nan for m in GAIT_METRICS}, "cycles_done": 0,
                 "result": f"failed: {e.message}"}]


def _gait_figures(pt: Point) -> dict[str, Any]:
    gait = list(pt.gait)
    label = ",".join(f"{k}={v:g}" for k, v in zip(pt.names, pt.values, strict=True))
    with SimCore(pt.resolved(), pt.seed, owner=f"sweep {label}") as core:
        host = LockstepHost(core)
        host.run(BOOT_SETTLE_S)  # the firmware's angle filters fill before CALIBRATE
        host.hello()
        host.calibrate()
        host.expect("SET_STATE", {"behaviour": _bits(gait[0])})
        host.wait_event("TRANSITION_DONE", 10.0)
        host.run(0.2)  # let the body settle in the first state
        t0 = core.truth_struct()
        host.expect("RUN_GAIT", {"states": gait, "cycles": pt.cycles, "dwell_ms": 0})
        done = host.wait_event("GAIT_DONE", 5.0 + 10.0 * pt.cycles * len(gait))
        t1 = core.truth_struct()
    n = int(done.fields.get("cycles_done", 0))
    dx, dy = t1.x_mm - t0.x_mm, t1.y_mm - t0.y_mm
    th = math.radians(t0.theta_deg)
    fwd = dx * math.cos(th) + dy * math.sin(th)
    lat = -dx * math.sin(th) + dy * math.cos(th)
    per = max(n, 1)
    return {"rotation_deg_per_cycle": (t1.theta_deg - t0.theta_deg) / per,
            "forward_mm_per_cycle": fwd / per, "lateral_mm_per_cycle": lat / per,
            "cycle_s": (t1.t_s - t0.t_s) / per, "cycles_done": n,
            "result": _result_name(int(done.fields.get("result", 0)))}


def learn_point(pt: Point) -> list[dict[str, Any]]:
    """Learn and optimise at one point: a row per task with the best gait and its cost."""
    from host.gaits import optimize

    from . import lockdev

    try:
        rewards = lockdev.learn(pt.resolved(), pt.seed, pt.rounds, pt.settle_s)
    except DeviceError as e:
        return [{**pt.key(), "task": task, "gait": "", "cost": math.nan, "J_x": math.nan,
                 "J_y": math.nan, "J_theta": math.nan, "result": f"failed: {e.message}"}
                for task in LEARN_TASKS]
    rows = []
    for task in LEARN_TASKS:
        best = optimize(rewards, task=task, top=1).best
        rows.append({**pt.key(), "task": task, "gait": ",".join(best.states),
                     "cost": best.cost, "J_x": best.J["x"], "J_y": best.J["y"],
                     "J_theta": best.J["theta"], "result": "ok"})
    return rows


def _bits(index: int) -> list[int]:
    return [(index >> 1) & 1, index & 1]  # mechanism 1 is the high digit ("10")


def _result_name(code: int) -> str:
    import protocol

    for name, value in protocol.SCHEMA.enums["result"].values.items():
        if value == code:
            return str(name)
    return str(code)


def sweep(points: list[Point], ex: Any) -> list[dict[str, Any]]:
    """Every point on the executor; the rows in the points' order."""
    ex.start_progress(len(points), "done")
    return [row for rows in ex.map(run_point, points) for row in rows]


def summarise(rows: list[dict[str, Any]], names: list[str]) -> list[dict[str, Any]]:
    """Mean and std over seeds per point (and task): one summary row each."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[n] for n in names) + (r.get("task"),), []).append(r)
    out = []
    for key, rs in groups.items():
        s: dict[str, Any] = dict(zip(names, key, strict=False))
        if rs[0].get("task") is not None:
            s["task"] = rs[0]["task"]
            gaits = [r["gait"] for r in rs if r["result"] == "ok"]
            s["gait"] = max(set(gaits), key=gaits.count) if gaits else ""
            s["gait_share"] = gaits.count(s["gait"]) / len(rs) if gaits else 0.0
            metrics: tuple[str, ...] = ("cost",)
        else:
            metrics = GAIT_METRICS
        s["seeds"] = len(rs)
        s["ok"] = sum(1 for r in rs if r["result"] == "ok")
        for m in metrics:
            v = np.array([r[m] for r in rs if r["result"] == "ok"], dtype=float)
            s[m] = float(v.mean()) if v.size else math.nan
            s[f"{m}_std"] = float(v.std(ddof=1)) if v.size > 1 else math.nan
        out.append(s)
    return out


def check_out(path: str) -> Path:
    """--out rows.csv or rows.parquet (parquet needs pyarrow), checked before any work."""
    p = Path(path)
    if p.suffix not in (".csv", ".parquet"):
        raise UsageError(f"--out {path}: write .csv or .parquet", "e.g. --out rows.csv")
    if p.suffix == ".parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise UsageError("--out .parquet needs pyarrow, which is not installed",
                             "pip install pyarrow, or use --out rows.csv") from None
    if p.is_dir() or not p.parent.is_dir():
        raise UsageError(f"--out {path}: not a file in an existing folder",
                         "give a file name in a folder that exists")
    return p


def write_rows(rows: list[dict[str, Any]], path: Path) -> None:
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    if path.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        pq.write_table(pa.Table.from_pylist([{c: r.get(c) for c in cols} for r in rows]), path)
        return
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({c: r.get(c, "") for c in cols})


def jsonable(row: dict[str, Any]) -> dict[str, Any]:
    """A row as JSON-ready values (NaN figures become None)."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in row.items()}


def plot(summary: list[dict[str, Any]], name: str, path: str, title: str) -> None:
    """Rotation per cycle against one swept parameter (error bars: std over seeds)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = registry.get(name)
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.axhline(0.0, color="0.6", lw=0.8)
    xs = [r[name] for r in summary]
    ys = [r["rotation_deg_per_cycle"] for r in summary]
    err = [r["rotation_deg_per_cycle_std"] for r in summary]
    if all(math.isfinite(e) for e in err):
        ax.errorbar(xs, ys, yerr=err, fmt="o-", capsize=3)
    else:
        ax.plot(xs, ys, "o-")
    if name == "d_mm":
        for d, label in ((4, "simple-S"), (30, "midline-S"), (56, "I-shape")):
            ax.axvline(d, color="0.85", lw=0.8, zorder=0)
            ax.annotate(label, (d, 1.0), xycoords=("data", "axes fraction"), ha="center",
                        va="top", fontsize=8, color="0.4")
        ax.set_xlabel("tendon attachment d from the opposite edge (mm)")
    else:
        ax.set_xlabel(f"{name} ({p.unit})" if p.unit else name)
    ax.set_ylabel("rotation per cycle (deg, + anticlockwise)")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
