"""The plant before issue #27/#32's mechanics, built from git, as the speed anchor.

`make bench` compares the emulator's real-time factor with the plant as it was at
ANCHOR_COMMIT (rigid plan view, no variation mechanisms), measured in the same run: the
commit's tree is exported with `git archive` into build/bench/plant-anchor, its library
built there with its own Makefile, and each tree's own lockstep harness
(tests/hil_sim/test_plant_harness.py, which reads that tree's sim_api.h) times the same
scripted hop and rest in a subprocess, alternating between the trees.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ANCHOR_COMMIT = "3e45f91"  # the last commit before the new plant mechanics
ANCHOR_DIR = ROOT / "build" / "bench" / "plant-anchor"

_PROBE = """
import json, sys, time
sys.path.insert(0, sys.argv[1])
from tests.hil_sim.test_plant_harness import Sim
sim = Sim(seed=1, **json.loads(sys.argv[2]))
sim.boot()
t0, d0 = time.perf_counter(), sim.now_us()
sim.run_cycles(["00", "11"], 8, dwell_ms=0)
hop = (sim.now_us() - d0) / 1e6 / (time.perf_counter() - t0)
t1 = time.perf_counter()
sim.step(5000)
print(json.dumps({"hop": hop, "rest": 5.0 / (time.perf_counter() - t1)}))
"""


def build_anchor() -> Path | None:
    """The anchor tree with its library built, or None when git cannot export it here."""
    lib = ANCHOR_DIR / "build" / "sim" / "libmanduca_sim.so"
    if lib.exists():
        return ANCHOR_DIR
    ANCHOR_DIR.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", ANCHOR_COMMIT],
                             capture_output=True)
    if archive.returncode != 0:
        return None
    subprocess.run(["tar", "-x", "-C", str(ANCHOR_DIR)], input=archive.stdout, check=True)
    subprocess.run(["make", "-C", str(ANCHOR_DIR), "sim"], capture_output=True, check=True)
    return ANCHOR_DIR


def factors(tree: Path, params: dict | None = None) -> dict[str, float]:
    """Real-time factors (hop, rest) of one tree's library, in a fresh process."""
    out = subprocess.run([sys.executable, "-c", _PROBE, str(tree), json.dumps(params or {})],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def compare(rounds: int = 3) -> dict[str, dict[str, float]]:
    """Best of `rounds` alternating runs: the anchor, this tree, this tree at spread 0."""
    anchor = build_anchor()
    runs: dict[str, list[dict[str, float]]] = {"now": [], "now_spread0": [], "anchor": []}
    for _ in range(rounds):
        runs["now"].append(factors(ROOT))
        runs["now_spread0"].append(factors(ROOT, {"spread": 0.0}))
        if anchor is not None:
            runs["anchor"].append(factors(anchor))
    return {k: {m: max(r[m] for r in v) for m in ("hop", "rest")} for k, v in runs.items() if v}
