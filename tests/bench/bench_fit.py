"""Calibration speed: fit evaluations per second, the plant's speed at each spread, and
the residual of the presets against the paper's Table TransMatrices.

- fit evaluations per second (one evaluation = a ``--rounds 3`` lockstep learning run
  of the I-shape robot, as ``manduca sim fit`` makes them) with 1 worker and with one
  worker per core, in the same run (the cluster's start is not counted);
- the real-time factor of the library free-running at rest and during the hop, at the
  default spread and at ``--spread 0`` (when this build has the ``spread`` field);
- the residual (RMS z in mm and degrees) per matrix of each virtual-grip preset against
  the paper's Table TransMatrices (hil_sim/targets), at the presets' current values: the
  figure ``manduca sim fit`` brings down.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from hil_sim import fit
from hil_sim.executor import Executor
from tests.bench.bench_sim import lib_factor

TARGETS = Path(fit.__file__).resolve().parent / "targets"
ROUNDS = 3


def _jobs(n: int) -> list[fit.Job]:
    t = fit.parse_target(str(TARGETS / "i-shape.json"))
    return [fit.Job(fit.with_values(t, {"psi_star_deg": 27.0 + 0.1 * i}), 1, ROUNDS, 0.3)
            for i in range(n)]


def _evals_per_s(workers: int, n: int) -> float:
    with Executor(workers, progress=False) as ex:
        ex.map(fit.evaluate, _jobs(workers))  # warm the workers (imports, library)
        t0 = time.perf_counter()
        ex.map(fit.evaluate, _jobs(n))
        return n / (time.perf_counter() - t0)


def _paper_residuals() -> list[tuple[str, str, str]]:
    out = []
    for shape in ("i-shape", "midline-s", "simple-s"):
        t = fit.parse_target(str(TARGETS / f"{shape}.json"))
        x = fit.evaluate(fit.Job(t.resolved, 1, 5, 0.3))
        r = fit.residuals([t], [x])[t.spec]
        out.append((f"paper Table TransMatrices, {shape}: RMS error per matrix at the preset",
                    ", ".join(f"{k} {v:.2f}" for k, v in r.items() if isinstance(v, float)),
                    "mm / deg; 0 = the paper's matrices (manduca sim fit lowers it)"))
    return out


def run() -> list[tuple[str, str, str]]:
    cores = os.cpu_count() or 1
    one = _evals_per_s(1, 6)
    many = _evals_per_s(cores, 6 * cores)
    rows = [
        (f"fit evaluations per second, 1 worker ({ROUNDS}-round learning run)", f"{one:.2f}",
         "one emulator per process"),
        (f"fit evaluations per second, {cores} workers (one per core)", f"{many:.2f}",
         f"{many / one:.2f}x the 1-worker rate; ideal {cores}x on an idle machine"),
    ]
    for label, sets in (("default spread", {}), ("--spread 0", {"spread": 0.0})):
        rest, hop = lib_factor(False, sets=sets), lib_factor(True, sets=sets)
        rows.append((f"real-time factor, library free-running at rest, {label}", f"{rest:.0f}x",
                     "goal >= 100x"))
        rows.append((f"real-time factor, library free-running, hop gait, {label}", f"{hop:.0f}x",
                     "goal >= 100x during motion, aim 300x"))
    return rows + _paper_residuals()


if __name__ == "__main__":
    for row in run():
        print(" | ".join(row))
