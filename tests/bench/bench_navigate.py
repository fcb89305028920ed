"""Navigation figures: planning time in a 1 m x 1 m arena with 10 obstacles, the plan
against pMFC's rotate-then-translate scheme for the same goal, and on the emulator the
executed final error and motion time against the plan's.

The arena and the rewards are seeded: the paper's Table I I-shape (it turns 30° per hop
cycle; no durations, so costs are transitions). The emulator run learns today's
I-shape (20 rounds, speed 0) and drives it to a goal it can reach by translation: its
plant turns the I-shape by tenths of a degree per hop cycle (hil_sim/README.md).
"""

from __future__ import annotations

import math
import time

import numpy as np

from host.navigate import Arena, Settings, arena_from_dict, build_library, plan
from host.navigate.arena import R_CIRC
from host.navigate.poses import compose, error, power, wrap
from host.synthetic import paper_rewards

Figure = tuple[str, str, str]
START = np.array([120.0, 120.0, 0.0])
GOAL = np.array([850.0, 820.0, 90.0])


def arena_1m(seed: int = 3) -> Arena:
    """Ten obstacles (circles and triangles) in [0, 1000]^2, clear of start and goal."""
    rng = np.random.default_rng(seed)
    obs: list[dict] = []
    while len(obs) < 10:
        c = rng.uniform(150, 850, size=2)
        if min(np.hypot(*(c - START[:2])), np.hypot(*(c - GOAL[:2]))) < 200:
            continue
        if len(obs) % 2:
            obs.append({"circle": {"x": float(c[0]), "y": float(c[1]),
                                   "r": float(rng.uniform(25, 50))}})
        else:
            a = rng.uniform(0, 2 * math.pi) + np.array([0, 2.1, 4.2])
            r = rng.uniform(30, 55)
            obs.append({"polygon": [[float(c[0] + r * math.cos(t)), float(c[1] + r * math.sin(t))]
                                    for t in a]})
    return arena_from_dict({"obstacles": obs, "bounds": [0, 0, 1000, 1000]})


def pmfc(lib, start: np.ndarray, goal: np.ndarray) -> tuple[float, np.ndarray, list]:
    """pMFC's scheme: turn with the best rotation gait to face the goal, then translate
    with the best translation gait (whole cycles, greedy), position only."""
    rot = {p.task: p for p in lib.primitives if p.task.startswith("rotate") and p.rank == 1}
    fwd = next(p for p in lib.primitives if p.task == "translate+x" and p.rank == 1)
    bearing = math.degrees(math.atan2(goal[1] - start[1], goal[0] - start[0]))
    turn = float(wrap(bearing - start[2]))
    r = rot.get("rotate+" if turn > 0 else "rotate-") or next(iter(rot.values()))
    k_rot = max(0, round(turn / r.per_cycle[2]))
    p = compose(start, power(r.per_cycle, k_rot))
    k_fwd = max(0, round(math.hypot(*(goal[:2] - p[:2])) / max(fwd.per_cycle[0], 1e-9)))
    track = [compose(p, power(fwd.per_cycle, k)) for k in range(k_fwd + 1)]
    return k_rot * r.cost + k_fwd * fwd.cost, track[-1], [start, p, *track]


BENCH_NODES = 150_000  # the bound of the 1 m arena's search here (the CLI's is 200,000)
# the planner before issue #29 (LP facet heuristic, exact footprint test on every sample),
# measured on this machine (the arena with a bound of 20,000 nodes); too slow to measure
# again in every run
BEFORE = {"open floor": "13,431 nodes, 5.9 s wall (0.44 ms per node)",
          "1 m x 1 m arena": "not solved in 20,000 nodes: 246 s wall (7-9 ms per node)"}


def _plan_figures() -> list[Figure]:
    from host.navigate import Unreachable

    lib = build_library(paper_rewards("i-shape"))
    arena = arena_1m()
    cost, end, track = pmfc(lib, START, GOAL)
    hits = not arena.clear(np.array(track), 0.0).all()
    pd, pa = error(end, GOAL)
    pm = f"pMFC rotate-then-translate: {cost:.0f} transitions, {pd:.1f} mm / {pa:.1f} deg " \
        "off (position only), " + ("through an obstacle" if hits else "clear of obstacles")
    figs = []
    for label, a, goal, start in (
            ("open floor, (0,0,0) -> (300,150,90)", Arena(), np.array([300.0, 150, 90]),
             np.zeros(3)),
            ("1 m x 1 m arena, 10 obstacles, (120,120,0) -> (850,820,90)", arena, GOAL,
             START)):
        t0 = time.perf_counter()
        try:
            p = plan(lib, a, start, 0, goal, Settings(tolerance=(10.0, 10.0),
                                                       max_nodes=BENCH_NODES))
        except Unreachable as e:
            figs.append((f"plan, {label}", f"{time.perf_counter() - t0:.1f} s wall: "
                         f"{e.reason}", pm if a is arena else "-"))
            figs.append(_before(label, time.perf_counter() - t0, BENCH_NODES))
            continue
        wall = time.perf_counter() - t0
        d, ang = error(p.predicted_final, goal)
        c2, e2, _ = pmfc(lib, start, goal)
        d2, a2 = error(e2, goal)
        other = pm if a is arena else \
            f"pMFC: {c2:.0f} transitions, {d2:.1f} mm / {a2:.1f} deg off (position only)"
        figs.append((f"plan, {label}", f"{wall:.1f} s wall, {p.expanded:,} nodes, "
                     f"{p.cost:.0f} transitions, {len(p.segments)} segments, predicted "
                     f"{d:.1f} mm / {ang:.1f} deg off", other))
        figs.append(_before(label, wall, p.expanded))
        if a is arena:
            figs.append(_weighted(lib, arena, start, goal, p, wall))
    figs.append(("the footprint's reach", f"{R_CIRC:.1f} mm from its centre", "135 x 60 mm"))
    return figs


WEIGHT = 1.25


def _weighted(lib, arena: Arena, start: np.ndarray, goal: np.ndarray, best, wall: float
              ) -> Figure:
    """The same arena with ``--weight`` WEIGHT, next to the cheapest plan just made."""
    t0 = time.perf_counter()
    p = plan(lib, arena, start, 0, goal, Settings(tolerance=(10.0, 10.0),
                                                   max_nodes=BENCH_NODES, weight=WEIGHT))
    w = time.perf_counter() - t0
    return (f"plan, 1 m x 1 m arena, --weight {WEIGHT}",
            f"{w:.1f} s wall, {p.expanded:,} nodes, {p.cost:.0f} transitions "
            f"(at most {WEIGHT}x the lattice's cheapest)",
            f"weight 1: {wall:.1f} s, {best.expanded:,} nodes, {best.cost:.0f} transitions")


def _before(label: str, wall: float, nodes: int) -> Figure:
    before = next(v for k, v in BEFORE.items() if label.startswith(k))
    return (f"  planning speed, {label.split(',')[0]}",
            f"{1000 * wall / max(nodes, 1):.2f} ms per node (setup included)",
            f"before #29: {before}")


def _emulator_figures(goal=(150.0, 0.0, 0.0)) -> list[Figure]:
    import tempfile

    from hil_sim import Emulator
    from host.cli.common import relax_link_watchdog
    from host.device import Device
    from host.learning.estimates import DEFAULT_WEIGHTS
    from host.learning.rundir import RunDir
    from host.learning.session import make_learner, new_meta
    from host.navigate.executor import RunLog, navigate
    from host.pose.sim import SimPose
    from host.rewards import load

    with tempfile.TemporaryDirectory() as tmp, \
            Emulator(preset="i-shape", surface="table", seed=1, speed=0) as emu, \
            Device.open(emu.serial_url) as dev:
        relax_link_watchdog(dev, 0)
        dev.calibrate()
        pose = SimPose(emulator=emu)
        pose.start(dev)
        run = RunDir.create("i-shape", tmp)
        meta = new_meta(dev, "i-shape", rounds=20, weights=dict(DEFAULT_WEIGHTS),
                        settle_s=0.3, pose=pose)
        run.write_meta(meta)
        make_learner(dev, pose, run, meta).learn()
        emu.set_speed(20.0)  # closed loop: at speed 0 the board outruns the pose reads
        lib = build_library(load(run.rewards_path))
        t = emu.truth()
        start = np.array([t["x_mm"], t["y_mm"], t["theta_deg"]])
        target = compose(start, np.array(goal))
        t0 = time.perf_counter()
        out = navigate(dev, pose, lib, Arena(), target, Settings(), RunLog(None))
        wall = time.perf_counter() - t0
        t = emu.truth()
    d, a = error(np.array([t["x_mm"], t["y_mm"], t["theta_deg"]]), target)
    planned = out.plans[0]
    pd, pa = error(planned.predicted_final, target)
    return [
        (f"emulator, goal {goal} from the learned pose: final error (truth)",
         f"{d:.1f} mm, {a:.1f} deg", f"the first plan predicted {pd:.1f} mm, {pa:.1f} deg"),
        ("emulator: motion time", f"{out.moving_s:.1f} s device, {out.segments} segments",
         f"the first plan: {planned.cost:.1f} s, {len(planned.segments)} segments"),
        ("emulator: wall time of the run", f"{wall:.1f} s", "speed 20 (20x real time)"),
    ]


def run() -> list[Figure]:
    return _plan_figures() + _emulator_figures()
