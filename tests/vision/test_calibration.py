"""``manduca camera calibrate`` on rendered ChArUco views, and the calibration file."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest

from host.errors import UsageError
from host.vision import calib
from host.vision.synthetic import Scene, charuco_poses
from tests.clihelp import assert_one_error, run

BOARD = "charuco:7x5,30,22"


@pytest.fixture(scope="module")
def views(tmp_path_factory):
    """Ten rendered board views at 1280 x 720, saved as PNG photos."""
    scene = Scene(seed=5)
    board = calib.parse_board(BOARD).board()
    d = tmp_path_factory.mktemp("views")
    for i, (r, c) in enumerate(charuco_poses(10, seed=2)):
        cv2.imwrite(str(d / f"view{i:02d}.png"), scene.charuco_view(board, (210, 150), r, c))
    return d, scene


def test_calibration_recovers_the_focal_length(views, tmp_path, capsys):
    d, scene = views
    out = tmp_path / "cam.toml"
    code, text, err = run(capsys, "camera", "calibrate", "--board", BOARD, "--images", str(d),
                          "--out", str(out))
    assert code == 0, err
    rms = float(re.search(r"RMS reprojection error ([0-9.]+) px", text).group(1))
    cal = calib.load(out)
    f_true = scene.camera.matrix[0, 0]
    print(f"fx {cal.fx:.2f} (true {f_true:.2f}), RMS {rms:.3f} px")
    assert abs(cal.fx - f_true) / f_true < 0.01
    assert abs(cal.matrix[1, 1] - scene.camera.matrix[1, 1]) / f_true < 0.01
    assert 0 < rms < 1.0 and cal.rms_px == pytest.approx(rms, abs=1e-3)
    assert (cal.width, cal.height) == (1280, 720) and cal.views == 10


def test_too_few_views_are_refused(views, tmp_path, capsys):
    d, _ = views
    few = tmp_path / "few"
    few.mkdir()
    for f in sorted(d.iterdir())[:3]:
        (few / f.name).write_bytes(f.read_bytes())
    code, _out, err = run(capsys, "camera", "calibrate", "--board", BOARD, "--images", str(few),
                          "--out", str(tmp_path / "cam.toml"))
    assert code == 2
    assert_one_error(err, "3 of 3 views", "at least 6")
    assert not (tmp_path / "cam.toml").exists()


def test_views_no_one_camera_explains_are_refused(tmp_path, capsys):
    """Photos from three different cameras in one folder: no single lens fits them."""
    from host.vision.synthetic import PinholeCamera

    b = PinholeCamera.looking_down(fx=600, dist=(0.3, -0.2, 0.01, 0.01, 0))
    b.matrix[:2, 2] += (120, -80)
    c = PinholeCamera.looking_down(fx=1500, dist=(-0.3, 0.1, -0.01, 0.01, 0))
    c.matrix[0, 2] -= 120
    scenes = [Scene(seed=5), Scene(seed=6, camera=b), Scene(seed=7, camera=c)]
    board = calib.parse_board(BOARD).board()
    for i, (r, t) in enumerate(charuco_poses(12, seed=2)):
        cv2.imwrite(str(tmp_path / f"v{i:02d}.png"),
                    scenes[i % 3].charuco_view(board, (210, 150), r, t))
    code, _out, err = run(capsys, "camera", "calibrate", "--board", BOARD, "--images",
                          str(tmp_path), "--out", str(tmp_path / "cam.toml"))
    assert code == 2
    assert_one_error(err, "RMS reprojection error", "above 1 px", "--board")
    assert not (tmp_path / "cam.toml").exists()


@pytest.mark.parametrize("board", ["chess:7x5,30,22", "charuco:7x5,30", "charuco:7x5,20,22",
                                   "charuco:2x5,30,22", "charuco:axb,1,2"])
def test_bad_board_text(board, tmp_path, capsys):
    code, _out, err = run(capsys, "camera", "calibrate", "--board", board, "--images",
                          str(tmp_path), "--out", str(tmp_path / "c.toml"))
    assert code == 2
    assert_one_error(err, "--board")


def test_the_file_round_trips(tmp_path):
    m = np.array([[900.0, 0, 640], [0, 901, 360], [0, 0, 1]])
    cal = calib.Intrinsics(1280, 720, m, np.array([-0.1, 0.02, 0, 0, 0]), 0.2, 12, BOARD)
    calib.save(cal, tmp_path / "c.toml")
    back = calib.load(tmp_path / "c.toml")
    assert np.allclose(back.matrix, m) and np.allclose(back.dist, cal.dist)
    half = back.at_size(640, 360)
    assert half.fx == pytest.approx(450) and half.matrix[1, 2] == pytest.approx(180)
    with pytest.raises(UsageError, match="aspect ratio"):
        back.at_size(640, 480)


@pytest.mark.parametrize("text,words", [
    ('format = "manduca.camera/1"\nwidth = 1280\nheight = 720\ncamera_matrix = [[1, 0], [0, 1]]'
     '\ndistortion = [0, 0, 0, 0, 0]\n', "3x3"),
    ('format = "manduca.camera/1"\nwidth = 1280\nheight = 720\n'
     'camera_matrix = [[900, 0, 640], [0, 900, 360], [0, 0, 1]]\ndistortion = [0, 0, 0]\n',
     "distortion"),
    ('format = "manduca.camera/1"\nwidth = 1280\nheight = 720\n', "camera_matrix is missing"),
    ('format = "other"\n', "format"),
    ("width = [", "not TOML"),
    ('format = "manduca.camera/1"\nwidth = "wide"\nheight = 720\ncamera_matrix = 1\n'
     'distortion = 2\n', "not numeric"),
])
def test_a_malformed_calibration_file_is_refused(tmp_path, text, words):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(UsageError, match=words):
        calib.load(bad)


class _BoardCamera:
    """A camera that sees the board at each pose in turn, each pose for three frames."""

    def __init__(self, views: list):
        self.views, self.i = views, 0
        self.size = (1280, 720)

    def read(self):
        if self.i >= 3 * len(self.views):
            return None
        self.i += 1
        return self.views[(self.i - 1) // 3], float(self.i)

    def close(self) -> None:
        pass


def test_calibration_from_a_camera_keeps_views_where_the_board_moved(views, tmp_path, capsys):
    from host.vision.capture import register_device

    d, scene = views
    imgs = [cv2.imread(str(f)) for f in sorted(d.iterdir())]
    register_device("test-board", lambda **_: _BoardCamera(imgs))
    out = tmp_path / "cam.toml"
    code, text, err = run(capsys, "camera", "calibrate", "--board", BOARD, "--device",
                          "test-board", "--views", "8", "--out", str(out))
    assert code == 0, err
    assert err.count("(move the board)") == 8  # one view per pose, not three
    assert "over 8 of 8 views" in text
    f_true = scene.camera.matrix[0, 0]
    assert abs(calib.load(out).fx - f_true) / f_true < 0.01
