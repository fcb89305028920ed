"""``manduca learn --pose camera:synthetic`` on the emulator against ``--pose sim``.

The synthetic camera (960 x 540, 12 frames a second, lens distortion, noise, the odd
occluded frame) renders the emulator's truth in the learner's own process; the frames go
through the whole pipeline: detection, solvePnP, the floor projection, host-time stamps
mapped to device time by the link's clock model, interpolation at the measuring moment.

Every transition the camera measured is first checked against the truth at the same
device times (a truth log kept during the run): within the pose goal, 0.5 mm and 0.3 deg.
Then two runs of two rounds each on one emulator at 4x: camera first, then sim. Agreement is
judged on the rewards' common scale (1 per mm, 1 per degree): every mean within 5 % of
the largest |mean| of the sim file. The emulator's trial-to-trial noise is part of the
difference, since the two runs are different trials. The gaits must be the same wherever
the sim's best beats its runner-up by more than that tolerance; in a near tie the camera's
pick must score within it of the best by the sim's rewards.
"""

from __future__ import annotations

import json
import math
import threading

import numpy as np
import pytest

from host.gaits import optimize
from host.learning.frame import Pose, robot_frame_delta
from host.rewards import load
from host.vision.calib import Intrinsics, save
from host.vision.synthetic import PinholeCamera
from tests.e2e.conftest import manduca

pytestmark = pytest.mark.e2e
SPEED = 4.0  # the camera's 12 fps are 0.33 s of device time apart, under the 0.6 s settle
TASKS = ("translate+x", "translate-x")


class _TruthLog:
    """The emulator's truth, sampled as fast as it answers, stamped with device time."""

    def __init__(self, emu):
        self.emu, self.rows = emu, []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self.stop.is_set():
            t = self.emu.truth()
            if not self.rows or t["device_t_s"] > self.rows[-1][0]:
                self.rows.append((t["device_t_s"], t["x_mm"], t["y_mm"], t["theta_deg"]))
            self.stop.wait(0.002)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join()

    def pose_at(self, device_t: float) -> Pose:
        a = np.array(self.rows)
        return Pose(*(float(np.interp(device_t, a[:, 0], a[:, k])) for k in (1, 2, 3)),
                    device_t)


def _learn(emu, pose: str, name: str, runs) -> None:
    p = manduca("learn", "--port", emu.serial_url, "--pose", pose, "--rounds", "2",
                "--settle", "0.6", "--name", name, "--runs-dir", str(runs), "--quiet")
    _out, err = p.communicate(timeout=240)
    assert p.returncode == 0, err


def _same_trials_agree(trials, truth: _TruthLog) -> None:
    """Each transition as the camera measured it against the truth at the same device
    times (the frames' grab stamps went through the link's clock model)."""
    worst = [0.0, 0.0]
    n = 0
    for ln in trials.read_text().splitlines():
        r = json.loads(ln)
        if r.get("kind") != "learn" or not r.get("ok"):
            continue
        d = robot_frame_delta(truth.pose_at(r["pose0"][3]), truth.pose_at(r["pose1"][3]))
        worst[0] = max(worst[0], math.hypot(r["dx_mm"] - d.dx_mm, r["dy_mm"] - d.dy_mm))
        worst[1] = max(worst[1], abs(r["dtheta_deg"] - d.dtheta_deg))
        n += 1
    print(f"{n} trials: the camera's delta within {worst[0]:.3f} mm, {worst[1]:.3f} deg "
          "of the truth's")
    assert n == 24 and worst[0] <= 0.5 and worst[1] <= 0.3


# Two learning runs are compared here, so the plant's trial-to-trial variation (issue #32:
# a std of 30-80 % of the mean) would swamp the camera's error: the robot runs its mean
# mechanics (spread 0), and the differences left are the camera's and the capstan's history.
@pytest.mark.parametrize("fast_emulator", [{"speed": SPEED, "overrides": {"spread": 0.0}}],
                         indirect=True)
def test_learning_through_the_camera_agrees_with_the_truth(fast_emulator, tmp_path):
    cam = PinholeCamera.looking_down(960, 540)
    save(Intrinsics(960, 540, cam.matrix, cam.dist), tmp_path / "cam.toml")
    spec = (f"camera:synthetic,calib={tmp_path / 'cam.toml'},width=960,height=540,fps=12,"
            "world_frames=10,wait=5")
    with _TruthLog(fast_emulator) as truth:
        _learn(fast_emulator, spec, "cam", tmp_path)
    _same_trials_agree(tmp_path / "cam" / "trials.jsonl", truth)
    _learn(fast_emulator, "sim", "sim", tmp_path)
    rc, rs = load(tmp_path / "cam" / "rewards.json"), load(tmp_path / "sim" / "rewards.json")
    scale = max(float(np.nanmax(np.abs(rs.T[m]))) for m in ("Tx", "Ty", "Ttheta"))
    tol = 0.05 * scale
    off = np.eye(4, dtype=bool)
    for m in ("Tx", "Ty", "Ttheta"):
        d = np.abs(rc.T[m] - rs.T[m])[~off]
        print(f"{m}: largest difference {d.max():.3f} (tolerance {tol:.3f})")
        assert d.max() <= tol, m
    for task in TASKS:
        ranked = optimize(rs, task=task, top=20).ranked  # every gait, by the sim's rewards
        cost = {tuple(g.states): g.cost for g in ranked}
        pick = tuple(optimize(rc, task=task, top=1).best.states)
        best = ranked[0]
        print(f"{task}: sim picks {best.states}, the camera {list(pick)}")
        if len(ranked) < 2 or best.cost - ranked[1].cost > tol:
            assert pick == tuple(best.states), task
        else:  # a near tie: the camera's pick is as good by the sim's own rewards
            assert pick in cost and best.cost - cost[pick] <= tol, task


class _Hider:
    """Learner progress: after ``after`` trials the camera stops seeing the robot."""

    def __init__(self, scene, after: int):
        self.scene, self.after = scene, after

    def trial(self, record, est, done, total) -> None:
        if done >= self.after:
            self.scene.layout = self.scene.layout.__class__(rear=9, front=8)  # not drawn: 1, 2


@pytest.mark.parametrize("fast_emulator", [{"speed": 8.0}], indirect=True)
def test_markers_lost_mid_run_pause_the_run_with_the_reason(fast_emulator, tmp_path):
    from host.device import Device
    from host.learning.estimates import DEFAULT_WEIGHTS
    from host.learning.rundir import RunDir
    from host.learning.runner import RunPaused
    from host.learning.session import make_learner, new_meta
    from host.pose import make_pose_source

    emu = fast_emulator
    cam = PinholeCamera.looking_down(640, 360)
    save(Intrinsics(640, 360, cam.matrix, cam.dist), tmp_path / "cam.toml")
    with Device.open(emu.serial_url) as dev:
        pose = make_pose_source(f"camera:synthetic,calib={tmp_path / 'cam.toml'},width=640,"
                                "fps=20,world_frames=5,wait=1", emulator=emu)
        with pose:
            pose.start(dev)
            run = RunDir.create("lost", tmp_path)
            meta = new_meta(dev, "lost", rounds=1, weights=dict(DEFAULT_WEIGHTS), settle_s=0.6,
                            pose=pose)
            run.write_meta(meta)
            learner = make_learner(dev, pose, run, meta,
                                   progress=_Hider(pose.capture.scene, after=2))
            with pytest.raises(RunPaused) as e:
                learner.learn()
    msg = e.value.message
    assert msg.startswith("learning paused: ") and "the rear marker 1 is not seen" in msg
    assert "learning trials are kept" in msg and "camera view" in e.value.hint
    kept = [t for t in run.read_trials() if t.get("kind") == "learn" and t.get("ok")]
    assert len(kept) == 2


@pytest.mark.parametrize("fast_emulator", [{"speed": SPEED}], indirect=True)
def test_gait_measured_through_the_camera(fast_emulator, tmp_path):
    import json

    cam = PinholeCamera.looking_down(960, 540)
    save(Intrinsics(960, 540, cam.matrix, cam.dist), tmp_path / "cam.toml")
    spec = (f"camera:synthetic,calib={tmp_path / 'cam.toml'},width=960,fps=12,"
            "world_frames=10,wait=5")
    assert manduca("calibrate", "--port", fast_emulator.serial_url).wait(timeout=60) == 0
    p = manduca("gait", "01,10,11", "--cycles", "3", "--port", fast_emulator.serial_url,
                "--pose", spec, "--record", str(tmp_path / "rec"), "--json")
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    got = json.loads(out)
    assert got["cycles"] == 3 and got["dx_per_cycle"] > 3  # the inching gait moves forward
    rows = (tmp_path / "rec" / "frames.csv").read_text().splitlines()
    assert len(rows) > 10 and (tmp_path / "rec" / "video.avi").stat().st_size > 0
