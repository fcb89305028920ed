"""Design sweep: run a gait (the hop, by default) for each tendon attachment d.

This is the paper's design tool (Sec. Actuator Design: rotation as a function of
d), done by simulation instead of static stress analysis: for each d the real
firmware runs RUN_GAIT on the plant, and the ground truth gives the rotation and
translation per cycle. It talks to the library directly through a lockstep host
(no pty), so the result depends only on the seed.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import asdict, dataclass

from host.errors import DeviceError, UsageError
from host.states import check_circuit, parse_states, state_index

from . import presets
from .core import SimCore
from .lockstep import LockstepHost

SWEEP_KEYS = {"d": "d_mm"}
BOOT_SETTLE_S = 0.5
MAX_VALUES = 200  # values per sweep


@dataclass
class SweepRow:
    d_mm: float
    rotation_deg_per_cycle: float
    forward_mm_per_cycle: float  # along the robot's x at the gait's start
    lateral_mm_per_cycle: float  # along its y
    cycle_s: float
    cycles_done: int
    result: str

    def to_dict(self) -> dict:
        """As JSON-ready values (a failed run's NaN figures become None)."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in asdict(self).items()}


def parse_spec(spec: str) -> tuple[str, list[float]]:
    """``d=4:56:4`` (start:stop:step, stop included) or ``d=4,30,56`` -> ("d_mm", values)."""
    m = re.fullmatch(r"\s*(\w+)\s*=\s*(.+?)\s*", spec)
    if not m:
        raise UsageError(f"sweep spec '{spec}' is not NAME=RANGE", "e.g. d=4:56:4 or d=4,30,56")
    key, rng = m.groups()
    if key not in SWEEP_KEYS:
        raise UsageError(f"cannot sweep '{key}'", f"sweepable: {', '.join(SWEEP_KEYS)}")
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
    if key == "d" and not all(0.0 <= v <= 60.0 for v in values):
        raise UsageError("d must lie across the 60 mm wide body", "use values in 0..60 mm")
    if not all(math.isfinite(v) for v in values):
        raise UsageError(f"sweep '{spec}' has a value that is not finite", "use plain numbers")
    return SWEEP_KEYS[key], values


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


def run_one(key: str, value: float, gait: list[int], cycles: int, *, robot: str,
            surface: str, seed: int, voltage: float | None) -> SweepRow:
    resolved = presets.resolve(robot, surface, voltage, {key: value})
    with SimCore(resolved, seed, owner=f"sweep {key}={value:g}") as core:
        host = LockstepHost(core)
        host.run(BOOT_SETTLE_S)  # the firmware's angle filters fill before CALIBRATE
        host.hello()
        host.calibrate()
        host.expect("SET_STATE", {"behaviour": _bits(gait[0])})
        host.wait_event("TRANSITION_DONE", 10.0)
        host.run(0.2)  # let the body settle in the first state
        t0 = core.truth_struct()
        host.expect("RUN_GAIT", {"states": gait, "cycles": cycles, "dwell_ms": 0})
        done = host.wait_event("GAIT_DONE", 5.0 + 10.0 * cycles * len(gait))
        t1 = core.truth_struct()
    n = int(done.fields.get("cycles_done", 0))
    dx, dy = t1.x_mm - t0.x_mm, t1.y_mm - t0.y_mm
    th = math.radians(t0.theta_deg)
    fwd = dx * math.cos(th) + dy * math.sin(th)
    lat = -dx * math.sin(th) + dy * math.cos(th)
    per = max(n, 1)
    result = _result_name(int(done.fields.get("result", 0)))
    return SweepRow(value, (t1.theta_deg - t0.theta_deg) / per, fwd / per, lat / per,
                    (t1.t_s - t0.t_s) / per, n, result)


def _result_name(code: int) -> str:
    import protocol

    for name, value in protocol.SCHEMA.enums["result"].values.items():
        if value == code:
            return str(name)
    return str(code)


def sweep(key: str, values: list[float], gait: list[int], cycles: int, *,
          robot: str = "midline-s", surface: str = "table", seed: int = 1,
          voltage: float | None = None,
          progress: Callable[[SweepRow], None] | None = None) -> list[SweepRow]:
    if not 1 <= cycles <= 1000:
        raise UsageError(f"{cycles} cycles is out of range", "use 1..1000")
    rows = []
    for v in values:
        try:
            row = run_one(key, v, gait, cycles, robot=robot, surface=surface, seed=seed,
                          voltage=voltage)
        except DeviceError as e:
            row = SweepRow(v, math.nan, math.nan, math.nan, math.nan, 0, f"failed: {e.message}")
        rows.append(row)
        if progress:
            progress(row)
    return rows


def plot(rows: list[SweepRow], path: str, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.plot([r.d_mm for r in rows], [r.rotation_deg_per_cycle for r in rows], "o-")
    for d, name in ((4, "simple-S"), (30, "midline-S"), (56, "I-shape")):
        ax.axvline(d, color="0.85", lw=0.8, zorder=0)
        ax.annotate(name, (d, 1.0), xycoords=("data", "axes fraction"), ha="center",
                    va="top", fontsize=8, color="0.4")
    ax.set_xlabel("tendon attachment d from the opposite edge (mm)")
    ax.set_ylabel("rotation per cycle (deg, + anticlockwise)")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
