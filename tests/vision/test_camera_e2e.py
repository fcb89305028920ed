"""``manduca learn --pose camera:synthetic`` on the emulator against ``--pose sim``.

The synthetic camera (960 x 540, 12 frames a second, lens distortion, noise, the odd
occluded frame) renders the emulator's truth in the learner's own process; the frames go
through the whole pipeline: detection, solvePnP, the floor projection, host-time stamps
mapped to device time by the link's clock model, interpolation at the measuring moment.

Two runs of two rounds each on one emulator at 4x: camera first, then sim. Agreement is
judged on the rewards' common scale (1 per mm, 1 per degree): every mean within 5 % of
the largest |mean| of the sim file. The emulator's trial-to-trial noise is part of the
difference, since the two runs are different trials. The gaits must be the same wherever
the sim's best beats its runner-up by more than that tolerance; in a near tie the camera's
pick must score within it of the best by the sim's rewards.
"""

from __future__ import annotations

import numpy as np
import pytest

from host.gaits import optimize
from host.rewards import load
from host.vision.calib import Intrinsics, save
from host.vision.synthetic import PinholeCamera
from tests.e2e.conftest import manduca

pytestmark = pytest.mark.e2e
SPEED = 4.0  # the camera's 12 fps are 0.33 s of device time apart, under the 0.6 s settle
TASKS = ("translate+x", "translate-x")


def _learn(emu, pose: str, name: str, runs) -> None:
    p = manduca("learn", "--port", emu.serial_url, "--pose", pose, "--rounds", "2",
                "--settle", "0.6", "--name", name, "--runs-dir", str(runs), "--quiet")
    _out, err = p.communicate(timeout=240)
    assert p.returncode == 0, err


@pytest.mark.parametrize("fast_emulator", [{"speed": SPEED}], indirect=True)
def test_learning_through_the_camera_agrees_with_the_truth(fast_emulator, tmp_path):
    cam = PinholeCamera.looking_down(960, 540)
    save(Intrinsics(960, 540, cam.matrix, cam.dist), tmp_path / "cam.toml")
    spec = (f"camera:synthetic,calib={tmp_path / 'cam.toml'},width=960,height=540,fps=12,"
            "world_frames=10,wait=5")
    _learn(fast_emulator, spec, "cam", tmp_path)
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
