"""``manduca navigate`` end to end on the emulator (issue #29 checks).

The I-shape is learned on the table once (20 rounds, emulator speed 0), then every test
drives a fresh emulator of the same robot at 20x real time, ground truth from the
observer (not at speed 0: free-running, the board runs a gait's cycles faster than the
host reads the pose after each, and the closed loop would see where the robot was some
cycles later):

- a goal reachable by translation alone, through the CLI (runs on today's plant);
- 250 mm straight ahead with ``link_delay`` or a surface change injected after the first
  segment: replanning still arrives (today's plant);
- (300 mm, 150 mm, 90°) with and without an obstacle on the straight path: within 10 mm
  and 10°, the footprint never touching the obstacle (truth streamed every 20 ms of
  device time);
- the same goal with ``link_delay`` or a surface change injected after the first segment:
  replanning still arrives.

The 90° goal needs a plant that turns the I-shape by degrees per hop cycle. Today's plant
turns it by about half a degree (hil_sim/README.md, Physics: Rotation), less than its hop's
translation scatter, so no rotate+ gait is learned: those tests are strict xfails whose
first assertion is that premise (`_assert_it_turns`), so they fail in seconds, not after a
search of 200,000 lattice nodes, and they fail CI as XPASS once the plant turns.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest

from tests.e2e.conftest import manduca

pytestmark = pytest.mark.e2e

GOAL = (300.0, 150.0, 90.0)
TOLERANCE = (10.0, 10.0)
OBSTACLE = {"circle": {"x": 150.0, "y": 75.0, "r": 40.0}}  # on the straight path to GOAL


@pytest.fixture(scope="module")
def learned(request, tmp_path_factory) -> Path:
    """rewards.json of the I-shape on the table, 20 rounds."""
    if request.config.getoption("--port"):
        pytest.skip("needs the emulator's ground truth; running against a real board (--port)")
    from hil_sim import Emulator
    from host.learning.estimates import DEFAULT_WEIGHTS
    from host.learning.rundir import RunDir
    from host.learning.session import make_learner, new_meta
    from host.pose.sim import SimPose

    root = tmp_path_factory.mktemp("navigate")
    with _robot(Emulator, speed=0) as (emu, dev):
        pose = SimPose(emulator=emu)
        pose.start(dev)
        run = RunDir.create("i-shape", root)
        meta = new_meta(dev, "i-shape", rounds=20, weights=dict(DEFAULT_WEIGHTS),
                        settle_s=0.3, pose=pose)
        run.write_meta(meta)
        make_learner(dev, pose, run, meta).learn()
    return run.rewards_path


class _robot:
    """A fresh I-shape emulator (20x real time unless told), calibrated, and a device on
    it."""

    def __init__(self, emulator_cls, speed: float = 20.0):
        self.emu = emulator_cls(preset="i-shape", surface="table", seed=1, speed=speed)
        self.speed = speed

    def __enter__(self):
        from host.cli.common import relax_link_watchdog
        from host.device import Device

        self.dev = Device.open(self.emu.serial_url)
        relax_link_watchdog(self.dev, self.speed)
        self.dev.calibrate()
        return self.emu, self.dev

    def __exit__(self, *exc):
        self.dev.close()
        self.emu.close()


class TruthTrack:
    """The observer's ground truth every ``1/rate`` device seconds, in a thread."""

    def __init__(self, emu, rate_hz: float = 50.0):
        from hil_sim import ObserverClient

        self.poses: list[tuple[float, float, float]] = []
        self._stop = threading.Event()
        self._client = ObserverClient(emu.observer)
        self._thread = threading.Thread(target=self._run, args=(rate_hz,), daemon=True)
        self._thread.start()

    def _run(self, rate_hz: float) -> None:
        from host.errors import DeviceError

        try:
            for t in self._client.stream(rate_hz):
                self.poses.append((t["x_mm"], t["y_mm"], t["theta_deg"]))
                if self._stop.is_set():
                    break
        except DeviceError:
            if not self._stop.is_set():  # the emulator went away while the test ran
                raise

    def stop(self) -> np.ndarray:
        self._stop.set()
        self._thread.join(timeout=60)
        self._client.close()
        return np.array(self.poses)


def _truth_pose(emu) -> np.ndarray:
    t = emu.truth()
    return np.array([t["x_mm"], t["y_mm"], t["theta_deg"]])


def _error(p: np.ndarray, goal) -> tuple[float, float]:
    from host.navigate.poses import error

    return error(p, np.asarray(goal, dtype=float))


def test_a_translation_goal_from_the_cli(learned, tmp_path):
    """Runs on today's plant: 60 mm straight ahead, through the CLI and `--pose sim`."""
    from hil_sim import Emulator

    with _robot(Emulator) as (emu, _dev):
        _dev.close()  # the CLI opens the port itself
        out = tmp_path / "plan.json"
        p = manduca("navigate", "--rewards", str(learned), "--goal", "60,0,0", "--pose", "sim",
                    "--port", emu.serial_url, "--runs-dir", str(tmp_path), "--name", "go",
                    "--json", str(out))
        stdout, stderr = p.communicate(timeout=300)
        assert p.returncode == 0, stderr
        truth = _truth_pose(emu)
    d, a = _error(truth, (60, 0, 0))
    assert d <= TOLERANCE[0] and a <= TOLERANCE[1], (truth, stdout)
    got = json.loads(out.read_text())
    assert got["arrived"] is True
    assert got["final"] == pytest.approx(truth.tolist(), abs=1.0)  # measured after settling
    assert got["states"][0] == "00" and got["segments"][0]["task"] == "translate+x"
    recs = [json.loads(ln) for ln in (tmp_path / "go" / "navigate.jsonl").read_text()
            .splitlines()]
    assert [r["kind"] for r in recs][0] == "start" and recs[-1]["kind"] == "end"
    assert recs[0]["settings"]["aim"] == 0.0  # --aim's default: the cheapest plans


STRAIGHT = (250.0, 0.0, 0.0)  # more than one segment of the inching gait (64 cycles at most)
FAULTS = pytest.mark.parametrize(
    "fault", [("link_delay", {"ms": 30}), ("surface", {"name": "carpet"})],
    ids=["link_delay", "surface"])


def _arrives_after_a_fault(learned: Path, fault, goal) -> None:
    """Navigate to ``goal`` with ``fault`` injected after the first segment: the loop
    replans from the measured pose and arrives (ground truth within tolerance)."""
    from hil_sim import Emulator
    from host.navigate import Arena

    kind, params = fault
    injected = []
    with _robot(Emulator) as (emu, dev):
        def inject(k, fields):
            if k == "segment" and not injected:
                emu.inject(kind, **params)
                injected.append(fields["n"])

        out, log = _navigate(learned, emu, dev, Arena(), inject, goal=goal)
        truth = _truth_pose(emu)
    assert injected == [0]
    assert out.arrived and out.segments >= 2, (out.error, truth)  # it planned again
    d, a = _error(truth, goal)
    assert d <= TOLERANCE[0] and a <= TOLERANCE[1], truth
    assert sum(r["kind"] == "plan" for r in log.records) == out.segments


@FAULTS
def test_replanning_after_a_fault_reaches_a_translation_goal(learned, fault):
    """Runs on today's plant. On the carpet the learned gaits no longer do what the file
    says; the replans predict them from the cycles run."""
    _arrives_after_a_fault(learned, fault, STRAIGHT)


def _navigate(learned: Path, emu, dev, arena, on_record=None, goal=GOAL):
    from host.navigate import Settings, build_library
    from host.navigate.executor import RunLog, navigate
    from host.pose.sim import SimPose
    from host.rewards import load

    lib = build_library(load(learned))
    log = RunLog(None)

    def record(kind: str, **fields):
        log(kind, **fields)
        if on_record is not None:
            on_record(kind, fields)

    pose = SimPose(emulator=emu)
    pose.start(dev)
    # a 10 mm, 10 degree lattice: the goal test is exact, and the replans are quicker
    st = Settings(tolerance=TOLERANCE, lattice=(10.0, 10.0))
    return navigate(dev, pose, lib, arena, np.array(goal), st, record), log


TURN_NEEDED = 5.0  # deg per cycle: half a heading cell of the 10 degree lattice
WAITS_ON_TURNING = pytest.mark.xfail(
    strict=True, raises=AssertionError,
    reason="the emulated I-shape turns about 0.5 deg per hop cycle, less than its hop's "
           "translation scatter, so it learns no rotate+ gait (issue #27, hil_sim/README.md "
           "Physics: Rotation)")


def _assert_it_turns(rewards_path: Path) -> None:
    """The premise of the 90 degree goal: the learned robot has a gait that turns it."""
    from host.gaits import optimize
    from host.rewards import load

    best = optimize(load(rewards_path), task="rotate+").best
    turn = best.J["theta"] if best.states else 0.0
    assert turn >= TURN_NEEDED, (f"the learned rotate+ gait {best.states} turns {turn:.2f} "
                                 f"deg per cycle, below {TURN_NEEDED}")


@WAITS_ON_TURNING
@pytest.mark.parametrize("with_obstacle", [False, True], ids=["open", "obstacle"])
def test_reach_300_150_90(learned, with_obstacle):
    """Waits on a plant that turns the I-shape by degrees per hop cycle."""
    from hil_sim import Emulator
    from host.navigate import Arena, arena_from_dict

    _assert_it_turns(learned)

    arena = arena_from_dict({"obstacles": [OBSTACLE]}) if with_obstacle else Arena()
    with _robot(Emulator) as (emu, dev):
        track = TruthTrack(emu)
        try:
            out, _log = _navigate(learned, emu, dev, arena)
            truth = _truth_pose(emu)
        finally:
            path = track.stop()
    assert out.arrived
    d, a = _error(truth, GOAL)
    assert d <= TOLERANCE[0] and a <= TOLERANCE[1], truth
    if with_obstacle:
        obstacle = arena_from_dict({"obstacles": [OBSTACLE]})
        assert len(path) > 10
        assert obstacle.footprint_distance(path).min() > 0.0  # never touched


@WAITS_ON_TURNING
@FAULTS
def test_replanning_arrives_after_a_fault_mid_run(learned, fault):
    """Waits on the same plant; the fault comes after the first segment."""
    _assert_it_turns(learned)
    _arrives_after_a_fault(learned, fault, GOAL)
