"""``--pose video:``, ``--pose camera:`` and ``manduca track`` on rendered frames, and
their bad inputs: one line and exit 2, or a pause with the reason."""

from __future__ import annotations

import csv
import math
import time

import cv2
import numpy as np
import pytest

from host.errors import UsageError
from host.pose import make_pose_source
from host.pose.csv_source import parse_track
from host.vision import calib
from host.vision.capture import register_device
from host.vision.synthetic import Scene, SyntheticCamera
from tests.clihelp import assert_one_error, run
from tests.vision.scenes import angle_diff, true_intrinsics, truth_at

FPS = 10.0


def _moving(i: int) -> dict:
    return truth_at(-20 + 4.0 * i, 3.0 - 0.5 * i, 5.0 + 1.5 * i)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Eight frames of a robot moving, in an MJPG video at 10 fps, and the camera's
    calibration file."""
    d = tmp_path_factory.mktemp("video")
    scene = Scene(seed=7, occlusion=0.0)
    w = cv2.VideoWriter(str(d / "run.avi"), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (1280, 720))
    for i in range(8):
        w.write(cv2.cvtColor(scene.render(_moving(i)), cv2.COLOR_GRAY2BGR))
    w.release()
    calib.save(true_intrinsics(scene), d / "cam.toml")
    return d, scene


def test_track_writes_the_csv_that_pose_csv_reads(recorded, tmp_path, capsys):
    d, scene = recorded
    out = tmp_path / "track.csv"
    code, text, err = run(capsys, "track", str(d / "run.avi"), "--out", str(out), "--calib",
                          str(d / "cam.toml"))
    assert code == 0, err
    assert "8 of 8 frames" in text
    assert next(csv.reader(out.open())) == ["t", "x", "y", "theta"]
    tr = parse_track(out.read_text())
    assert tr.t == pytest.approx([i / FPS for i in range(8)], abs=1e-3)
    for i in range(8):
        x, y, th = scene.truth_in_world(_moving(i))
        assert math.hypot(tr.x[i] - x, tr.y[i] - y) <= 0.5
        assert abs(angle_diff(tr.theta[i], th)) <= 0.3


def test_track_without_calibration_says_so(recorded, tmp_path, capsys):
    d, _ = recorded
    code, _text, err = run(capsys, "track", str(d / "run.avi"), "--out", str(tmp_path / "t.csv"))
    assert code == 0 and err.startswith("note: ") and "nominal intrinsics" in err


class _Dev:
    """A device whose clock is the host's (the emulator at 1x)."""

    def device_time(self) -> float:
        return time.monotonic() + 100.0


def test_video_source_aligned_at_the_start(recorded):
    d, scene = recorded
    src = make_pose_source(f"video:{d / 'run.avi'},calib={d / 'cam.toml'},sync=start")
    dev = _Dev()
    src.start(dev)
    t0 = src.offset  # device time of the first frame
    p = src.pose_at(t0 + 0.25)  # halfway between frames 2 and 3
    a, b = scene.truth_in_world(_moving(2)), scene.truth_in_world(_moving(3))
    assert p.x_mm == pytest.approx((a[0] + b[0]) / 2, abs=0.5)
    assert p.theta_deg == pytest.approx((a[2] + b[2]) / 2, abs=0.3)
    assert src.describe()["frames_with_pose"] == 8
    with pytest.raises(UsageError, match="no tracker data"):
        src.pose_at(t0 + 5.0)


def test_a_malformed_calibration_file_on_the_command_line(recorded, tmp_path, capsys):
    d, _ = recorded
    bad = tmp_path / "bad.toml"
    bad.write_text('format = "manduca.camera/1"\nwidth = 1280\nheight = 720\n'
                   'camera_matrix = [[1, 2, 3]]\ndistortion = [0, 0, 0, 0]\n')
    code, _out, err = run(capsys, "track", str(d / "run.avi"), "--calib", str(bad),
                          "--out", str(tmp_path / "t.csv"))
    assert code == 2
    assert_one_error(err, "bad.toml", "3x3", "camera calibrate")


@pytest.mark.parametrize("content", [b"", None])
def test_a_video_with_no_frames(tmp_path, capsys, content):
    f = tmp_path / "empty.avi"
    if content is None:  # a valid container, no frame in it
        cv2.VideoWriter(str(f), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48)).release()
    else:
        f.write_bytes(content)
    code, _out, err = run(capsys, "track", str(f), "--out", str(tmp_path / "t.csv"))
    assert code == 2
    assert_one_error(err, "empty.avi")
    with pytest.raises(UsageError, match="no frames|does not open"):
        make_pose_source(f"video:{f}")


def test_a_video_where_the_markers_never_show(tmp_path, capsys):
    f = tmp_path / "floor.avi"
    w = cv2.VideoWriter(str(f), cv2.VideoWriter_fourcc(*"MJPG"), 10, (320, 240))
    for _ in range(3):
        w.write(np.full((240, 320, 3), 128, np.uint8))
    w.release()
    code, _out, err = run(capsys, "track", str(f), "--out", str(tmp_path / "t.csv"))
    assert code == 2
    assert_one_error(err, "no frame gives the robot's pose", "world marker 0", "camera view")


# ------------------------------------------------------------------ live camera

class _Stage:
    """What the test camera sees: the robot's truth, or an empty floor."""

    def __init__(self) -> None:
        self.truth = truth_at(0, 0, 0)
        self.robot = True
        self.frames = 0


STAGE = _Stage()


class _StageScene(Scene):
    def render(self, truth):
        if STAGE.robot:
            return super().render(truth)
        return np.full((self.camera.height, self.camera.width), 140, np.uint8)


def _open_stage(layout=None, **_):
    scene = _StageScene(seed=1, occlusion=0.0, noise=1.0)
    scene.camera = scene.camera.__class__.looking_down(640, 360)
    return SyntheticCamera(scene, lambda: STAGE.truth, fps=40.0)


register_device("test-stage", _open_stage)


@pytest.fixture
def stage(tmp_path):
    STAGE.__init__()
    scene = _open_stage().scene
    calib.save(true_intrinsics(scene), tmp_path / "cam.toml")
    return tmp_path / "cam.toml", scene


def test_camera_source_follows_the_robot_and_records(stage, tmp_path):
    cal, scene = stage
    rec = tmp_path / "rec"
    src = make_pose_source(f"camera:test-stage,calib={cal},world_frames=5,wait=3",
                           record=str(rec))
    with src:
        src.start(_Dev())
        p0 = src.pose()
        STAGE.truth = truth_at(12, -4, 8)
        p1 = src.pose_at(src._dev.device_time() + 0.2)  # waits for a later frame
    x, y, th = scene.truth_in_world(STAGE.truth)
    # 640 x 360 here (0.94 mm a pixel): twice test_accuracy's 0.5 mm at 1280 x 720
    assert math.hypot(p1.x_mm - x, p1.y_mm - y) <= 1.0
    assert abs(angle_diff(p1.theta_deg, th)) <= 0.3
    assert p1.device_t > p0.device_t
    rows = list(csv.DictReader((rec / "frames.csv").open()))
    assert len(rows) == src.grabbed and (rec / "video.avi").stat().st_size > 0
    assert rows[-1]["x"] and float(rows[-1]["device_t"]) > float(rows[0]["device_t"])
    assert rows[0]["note"] == "the world reference is still being averaged"
    # re-processed, the recording's track is in device time (frames.csv), as --pose csv
    # reads it without an offset
    from host.vision.tracker import to_track, track_video

    tr = to_track(track_video(rec / "video.avi", scene.layout, str(cal))[0])
    posed = [float(r["device_t"]) for r in rows if r["x"]]
    assert len(tr.t) >= len(posed) - 2 and set(tr.t) <= {float(r["device_t"]) for r in rows}


def test_markers_lost_mid_run_pause_with_the_reason(stage):
    cal, _ = stage
    src = make_pose_source(f"camera:test-stage,calib={cal},world_frames=3,wait=0.5")
    with src:
        src.start(_Dev())
        STAGE.robot = False
        with pytest.raises(UsageError, match="no pose for 0.5 s: the world marker|not seen"):
            src.pose_at(src._dev.device_time() + 0.05)


def test_a_marker_never_seen_stops_before_the_run(stage):
    cal, _ = stage
    STAGE.robot = False
    src = make_pose_source(f"camera:test-stage,calib={cal},wait=0.3")
    with src, pytest.raises(UsageError, match="world marker 0 has not been seen") as e:
        src.start(_Dev())
    assert "camera view" in e.value.hint


def test_a_camera_that_does_not_open(tmp_path, capsys):
    with pytest.raises(UsageError, match="does not open"):
        make_pose_source("camera:/dev/video-none-here")
    code, _out, err = run(capsys, "camera", "view", "--device", "/dev/video-none-here",
                          "--out", str(tmp_path / "p.png"))
    assert code == 2
    assert_one_error(err, "does not open", "ls /dev/video")


@pytest.mark.parametrize("spec,words", [
    ("camera", "needs a device"), ("camera:0,zoom=2", "cannot read the option"),
    ("camera:0,latency=x", "not a number"), ("camera:0,fps=0", "out of range"),
    ("video", "needs a file"), ("video:run.avi,sync=end", "sync="),
])
def test_bad_pose_text(spec, words):
    with pytest.raises(UsageError, match=words):
        make_pose_source(spec)


def test_record_needs_a_camera():
    with pytest.raises(UsageError, match="--record"):
        make_pose_source("manual", record="rec")


def test_view_draws_the_markers(stage, tmp_path, capsys):
    cal, _ = stage
    out = tmp_path / "p.png"
    code, text, err = run(capsys, "camera", "view", "--device", "test-stage", "--calib",
                          str(cal), "--frames", "3", "--out", str(out))
    assert code == 0, err
    assert "markers seen: 0, 1, 2; robot at x" in text
    img = cv2.imread(str(out))
    assert img.shape == (360, 640, 3) and (img[..., 1] > img[..., 0] + 60).any()  # green lines


class _Stamps(SyntheticCamera):
    """The stage camera, remembering the grab stamps it handed out."""

    stamps: list[float] = []

    def read(self):
        got = super().read()
        _Stamps.stamps.append(got[1])
        return got


def _open_stamps(layout=None, **_):
    cam = _open_stage()
    return _Stamps(cam.scene, cam.truth, fps=40.0)


register_device("test-stamps", _open_stamps)


def test_latency_moves_each_frame_back_in_time(stage):
    cal, _ = stage
    _Stamps.stamps = []
    src = make_pose_source(f"camera:test-stamps,calib={cal},world_frames=3,latency=400")
    with src:
        src.start(_Dev())
    grabbed = {round(t, 9) for t in _Stamps.stamps}
    kept = [f.host_t + 0.4 for f in src._frames]
    assert kept and all(round(t, 9) in grabbed for t in kept)
    assert src.describe()["latency_s"] == 0.4


def test_the_synthetic_camera_finds_the_one_running_emulator(monkeypatch):
    import hil_sim
    from host.pose.sim import find_emulator

    entry = {"serial": "/dev/pts/77", "observer": ("127.0.0.1", 4000), "preset": "midline-s"}
    monkeypatch.setattr(hil_sim, "discover", lambda: [entry])
    assert find_emulator(None) is entry  # the entry, whose observer SimPose then opens
    assert find_emulator("auto") is entry
    monkeypatch.setattr(hil_sim, "discover", lambda: [entry, dict(entry, serial="/dev/pts/78")])
    with pytest.raises(UsageError, match="2 emulators are running"):
        make_pose_source("camera:synthetic")


@pytest.mark.parametrize("args,words", [
    (["--markers", "rear"], "--markers"), (["--markers", "left=3"], "--markers"),
    (["--size", "abc"], "size="), (["--dict", "DICT_9X9_1"], "dictionary"),
    (["--fps", "0"], "--fps"), (["--markers", "rear=2"], "different ids"),
])
def test_track_bad_arguments(recorded, tmp_path, capsys, args, words):
    d, _ = recorded
    code, _out, err = run(capsys, "track", str(d / "run.avi"), "--out", str(tmp_path / "t.csv"),
                          *args)
    assert code == 2
    assert_one_error(err, words)
    assert not (tmp_path / "t.csv").exists()


def test_track_output_folder_must_exist(recorded, tmp_path, capsys):
    d, _ = recorded
    code, _out, err = run(capsys, "track", str(d / "run.avi"), "--out",
                          str(tmp_path / "no" / "t.csv"))
    assert code == 2
    assert_one_error(err, "does not exist")


class _Unplugged(SyntheticCamera):
    """The stage camera, unplugged after ``frames`` frames (the driver raises, or ends)."""

    def __init__(self, frames: int, how: str):
        cam = _open_stage()
        super().__init__(cam.scene, cam.truth, fps=40.0)
        self.left, self.how = frames, how

    def read(self):
        self.left -= 1
        if self.left < 0:
            if self.how == "raise":
                raise OSError("select() timeout")
            return None
        return super().read()


@pytest.mark.parametrize("how,words", [("raise", r"the camera failed \(OSError: select"),
                                       ("end", "the camera stopped delivering frames")])
def test_an_unplugged_camera_pauses_with_the_reason(stage, how, words):
    cal, _ = stage
    register_device(f"test-unplug-{how}", lambda **_: _Unplugged(6, how))
    src = make_pose_source(f"camera:test-unplug-{how},calib={cal},world_frames=3,wait=0.3")
    with src:
        src.start(_Dev())
        with pytest.raises(UsageError, match=words) as e:
            src.pose_at(src._dev.device_time() + 1.0)
    assert "after 6 frames" in e.value.message and "resume" in e.value.hint


def test_record_will_not_overwrite_a_recording(stage, tmp_path):
    cal, _ = stage
    rec = tmp_path / "rec"
    rec.mkdir()
    (rec / "frames.csv").write_text("frame\n")
    src = make_pose_source(f"camera:test-stage,calib={cal}", record=str(rec))
    with src, pytest.raises(UsageError, match="already holds a recording"):
        src.start(_Dev())
    assert (rec / "frames.csv").read_text() == "frame\n"
