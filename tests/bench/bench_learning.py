"""Learning figures: the demo's 240 learning transitions on the emulator (wall and
device seconds: the device figure is what the real robot would take), and the
adaptive learner's transitions against the paper's fixed 20 rounds on the emulator,
for the setups of tests/e2e/test_adaptive_e2e.py (see its docstring for why these):

- i-shape, translate+x: a gait 20 fixed rounds decide; --epsilon 2 (the e2e test) and
  the default --confidence 0.95 (no epsilon), which on this emulator spends the budget;
- df-nonsymmetric, translate-x/rotate+/rotate-: "standing still", decided by >= 11 mm;
- midline-s, rotate+/rotate-: the demo's near-tie, which the learner must not claim.

Each adaptive row runs right after a fixed run on the same emulator, as the test does,
and reports both transition counts, whether the gaits agree, and the confidence reached.
"""

from __future__ import annotations

import tempfile
import time
from typing import Any

Figure = tuple[str, str, str]
SPEED = 40.0  # emulator speed factor (x real time)
SETUPS: list[tuple[str, list[str], float, float | None]] = [  # preset, tasks, confidence, eps
    ("i-shape", ["translate+x"], 0.95, 2.0),
    ("i-shape", ["translate+x"], 0.95, None),
    ("df-nonsymmetric", ["translate-x", "rotate+", "rotate-"], 0.95, None),
    ("midline-s", ["rotate+", "rotate-"], 0.95, None),
]


def _learn(emu: Any, dev: Any, tmp: str, name: str, rounds: int,
           adaptive: dict[str, Any] | None = None) -> tuple[Any, float, float]:
    from host.cli.learn_cmds import make_planner
    from host.learning.estimates import DEFAULT_WEIGHTS
    from host.learning.rundir import RunDir
    from host.learning.session import make_learner, new_meta
    from host.pose.sim import SimPose

    pose = SimPose(emulator=emu)
    pose.start(dev)
    run = RunDir.create(name, tmp)
    meta = new_meta(dev, name, rounds=rounds, weights=dict(DEFAULT_WEIGHTS), settle_s=0.3,
                    pose=pose, mode="adaptive" if adaptive else "fixed",
                    extra={"adaptive": adaptive} if adaptive else None)
    run.write_meta(meta)
    learner = make_learner(dev, pose, run, meta, planner=make_planner(meta))
    w0, d0 = time.perf_counter(), dev.device_time()
    learner.learn()
    return learner, time.perf_counter() - w0, dev.device_time() - d0


class _Emulated:
    """One emulator and its device link, as the e2e fixture opens them."""

    def __init__(self, preset: str):
        self.preset = preset

    def __enter__(self) -> tuple[Any, Any]:
        from hil_sim import Emulator
        from host.cli.common import relax_link_watchdog
        from host.device import Device

        self.emu = Emulator(preset=self.preset, seed=1, speed=SPEED).__enter__()
        self.dev = Device.open(self.emu.serial_url).__enter__()
        relax_link_watchdog(self.dev, SPEED)
        return self.emu, self.dev

    def __exit__(self, *exc: Any) -> None:
        self.dev.__exit__(*exc)
        self.emu.__exit__(*exc)


def _transitions(learner: Any) -> int:
    return sum(1 for t in learner.trials if t.get("kind") in ("learn", "move"))


def _motion_s(learner: Any) -> float:
    """Transition time plus settle time: what the real robot would take at least."""
    settle = float(learner.settle_s)
    return sum((t.get("duration_s") or 0.0) + settle for t in learner.trials
               if t.get("kind") in ("learn", "move"))


def _results(run_path: Any, tasks: list[str]) -> dict[str, Any]:
    from host.gaits import optimize
    from host.rewards import load

    r = load(run_path / "rewards.json")
    return {t: optimize(r, task=t) for t in tasks}


def _show(gaits: dict[str, list[str]], results: dict[str, Any] | None = None) -> str:
    """'rotate- 00-01', with the gait's P(beats standing still) where it is not clear."""
    def one(t: str, g: list[str]) -> str:
        c = results[t].confidence if results else None
        doubt = f" (P(beats still) {c.beats_still:.2f})" if c is not None and not c.clear else ""
        return f"{t} {'-'.join(g) if g else 'still'}{doubt}"

    return ", ".join(one(t, g) for t, g in gaits.items())


def _adaptive_row(tmp: str, preset: str, tasks: list[str], confidence: float,
                  eps: float | None, i: int) -> Figure:
    with _Emulated(preset) as (emu, dev):
        fixed, _, fdev = _learn(emu, dev, tmp, f"fixed-{i}", 20)
        ad, awall, adev = _learn(emu, dev, tmp, f"adaptive-{i}", 20, {
            "confidence": confidence, "epsilon": eps, "tasks": tasks, "max_trials": None})
    n, na = _transitions(fixed), _transitions(ad)
    rf, ra = _results(fixed.run.path, tasks), _results(ad.run.path, tasks)
    gf = {t: list(r.best.states) for t, r in rf.items()}
    ga = {t: list(r.best.states) for t, r in ra.items()}
    same = "same gaits" if ga == gf else f"DIFFERENT gaits: {_show(ga, ra)}"
    p = ad.planner
    conf = ", ".join(f"{t} {c:.3f}" for t, c in (p.confidence or {}).items())
    claim = "claims" if p.confident else "does NOT claim"
    stop = f"--epsilon {eps:g}" if eps is not None else f"--confidence {confidence:g}"
    return (f"adaptive vs 20 fixed rounds on the emulator: {preset}, {','.join(tasks)}, {stop}",
            f"adaptive {na} transitions ({na / n:.0%} of fixed), {adev:.0f} s device, "
            f"{awall:.1f} s wall; {same}; {claim} {confidence:g}: {conf}",
            f"fixed 20 rounds: {n} transitions, {fdev:.0f} s device; {_show(gf, rf)}")


def run() -> list[Figure]:
    figs: list[Figure] = []
    with tempfile.TemporaryDirectory() as tmp:
        with _Emulated("midline-s") as (emu, dev):
            fixed, wall, dev_s = _learn(emu, dev, tmp, "demo", 20)
        n = _transitions(fixed)
        motion = _motion_s(fixed)
        figs.append(("demo learning, 20 rounds on the emulator (midline-s, table)",
                     f"{n} transitions: {wall:.1f} s wall, {dev_s:.0f} s device clock "
                     f"({dev_s / max(wall, 1e-9):.0f}x real time)",
                     f"the robot itself: {motion:.0f} s of transitions + 0.3 s settle each; "
                     f"the device clock also counts host round trips at {SPEED:g}x"))
        try:
            import host.adaptive  # noqa: F401
        except ImportError:
            figs.append(("adaptive vs fixed on the emulator", "not measured",
                         "host.adaptive is not installed in this build"))
            return figs
        for i, (preset, tasks, confidence, eps) in enumerate(SETUPS):
            figs.append(_adaptive_row(tmp, preset, tasks, confidence, eps, i))
    return figs
