"""The paper-finding figures of README "Physics", from one library build (study script).

  .venv/bin/python hil_sim/csrc/test/paper_numbers.py [--lib PATH]
Same scripted runs as tests/hil_sim/test_plant_paper.py (table, seed 1, 200 ms dwell).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--lib", default="")
    a = ap.parse_args()
    if a.lib:
        import tests.hil_sim.test_plant_harness as harness
        harness.LIB_PATH = Path(a.lib)
    from tests.hil_sim.test_plant_paper import HOP, INCH, INCH_BACK, ROBOTS, gait
    for robot, d in ROBOTS.items():
        f, b = gait(INCH, 6, d_mm=d), gait(INCH_BACK, 6, d_mm=d)
        h = gait(HOP, 8, d_mm=d)
        print(f"{robot:10s} inch {f['x']:+.2f} mm/cycle (y {f['y']:+.3f}, th {f['theta']:+.3f}, "
              f"{f['s_per_cycle']:.2f} s) back {b['x']:+.2f}; hop th {h['theta']:+.3f} deg/cycle "
              f"x {h['x']:+.3f}")
    for label, extra in (("defaults", {}), ("range ends", {"grad_extreme": 2.0,
                                                          "mu_lat_ratio": [0.3, 0.3]})):
        turns = {r: hop_strokes(d, **extra) for r, d in ROBOTS.items()}
        print(f"hop per stroke, {label}: " + "; ".join(
            f"{r} wind {w:+.2f} release {t:+.2f} deg" for r, (w, t) in turns.items()))
    sweep = {d: gait(HOP, 6, d_mm=float(d))["theta"] for d in (4, 12, 20, 28, 36, 44, 52)}
    print("sweep th/cycle " + " ".join(f"{d}:{t:+.3f}" for d, t in sweep.items()))
    for v in (10.0, 12.0, 14.0):
        r = gait(INCH, 8, seed=2, d_mm=30.0, supply_v=v)
        print(f"{v:.0f} V: {r['x'] / r['s_per_cycle']:.2f} mm/s, {r['x']:.2f} mm/cycle, "
              f"{r['s_per_cycle']:.2f} s/cycle")
    return 0


def hop_strokes(d_mm: float, cycles: int = 3, **params: object) -> tuple[float, float]:
    """Mean turn (deg) of the hop's winding stroke 00 -> 11 and of its release 11 -> 00,
    after one settling cycle (table, seed 1, spread 0, 200 ms dwell)."""
    from tests.hil_sim.test_plant_harness import Sim

    sim = Sim(seed=1, spread=0.0, d_mm=d_mm, **params)
    sim.boot()
    sim.set_state("00")
    sim.step(200)
    turns: list[float] = []
    for _ in range(cycles + 1):
        for s in ("11", "00"):
            a = sim.pose()[2]
            sim.set_state(s)
            sim.step(200)
            turns.append(sim.pose()[2] - a)
    wind, release = turns[2::2], turns[3::2]
    return sum(wind) / len(wind), sum(release) / len(release)


if __name__ == "__main__":
    raise SystemExit(main())
