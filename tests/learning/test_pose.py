import io
import math

import pytest

from host.errors import UsageError
from host.learning.frame import Pose
from host.pose import available, make_pose_source
from host.pose.csv_source import interpolate, parse_track
from host.pose.manual import StopRequested, parse_delta
from tests.learning.fakes import FakeDevice

XYT = """# exported by a tracker
# units mm

time,x,y,theta
0.0,0,0,0
1.0,10,0,10
2.0,10,20,170
3.0,12,22,-170
"""

KINOVEA_POINTS = """Rear X (cm);Rear Y (cm);Front X (cm);Front Y (cm);Time (ms)
0,0;0,0;10,0;0,0;0
1,0;0,0;11,0;0,0;500
;;;;750
1,0;0,0;1,0;10,0;1000
"""


def test_xytheta_csv_interpolates_and_unwraps_heading():
    tr = parse_track(XYT)
    assert tr.layout == "xytheta" and tr.t == [0, 1, 2, 3]
    assert interpolate(tr, 0.5) == pytest.approx((5, 0, 5))
    # 170 -> -170 is a 20 deg anticlockwise turn, not 340 clockwise
    assert interpolate(tr, 2.5)[2] == pytest.approx(180)
    assert interpolate(tr, 3.5) is None and interpolate(tr, -0.1) is None


def test_two_point_kinovea_export_with_semicolons_decimal_commas_and_lost_frames():
    tr = parse_track(KINOVEA_POINTS)
    assert tr.layout == "points"
    assert tr.t == [0, 0.5, 1.0]  # ms -> s, the empty row (lost markers) skipped
    assert (tr.x[0], tr.y[0], tr.theta[0]) == pytest.approx((50, 0, 0))  # cm -> mm
    assert (tr.x[1], tr.y[1]) == pytest.approx((60, 0))
    assert tr.theta[2] == pytest.approx(90)  # front straight above rear


def test_hms_time_and_radians():
    tr = parse_track("t,x,y,theta (rad)\n0:00:01.5,0,0,0\n0:00:02.0,1,1,3.14159265\n")
    assert tr.t == [1.5, 2.0] and tr.theta[1] == pytest.approx(180)


@pytest.mark.parametrize("text,match", [
    ("", "empty"),
    ("# only comments\n", "empty"),
    ("x,y,theta\n1,2,3\n", "no time column"),
    ("time,a,b\n0,1,2\n", "no x, y, theta"),
    ("time,rear_x,rear_y,front_x\n0,1,2,3\n", "two tracked points need"),
    ("time,x,y,theta\n", "no complete data row"),
    ("time,x,y,theta\n0,1,abc,3\n", "line 2.*not a number"),
    ("time,x,y,theta\n1,0,0,0\n1,0,0,0\n", "does not increase"),
    ("time,x,y,theta\n0,1,inf,3\n", "not a finite number"),
    ("time x y theta\n0 1 2 3\n", "one column"),
    ("time,x (furlong),y,theta\n0,1,2,3\n", "unknown length unit"),
])
def test_bad_csvs_get_one_clear_message(text, match):
    with pytest.raises(UsageError, match=match):
        parse_track(text)


def test_csv_source_aligns_by_device_time_offset_and_sync(tmp_path):
    f = tmp_path / "track.csv"
    f.write_text(XYT)
    dev = FakeDevice()
    src = make_pose_source(f"csv:{f},offset=10")
    src.start(dev)
    dev.t = 10.5
    assert src.pose() == pytest.approx(Pose(5, 0, 5, 10.5))
    dev.t = 3.0  # before the tracker's data: a clear message
    with pytest.raises(UsageError, match="no tracker data at device time 3.000"):
        src.pose()
    dev.t = 7.0
    src2 = make_pose_source(f"csv:{f},sync=start,wait=0")
    src2.start(dev)  # first row (t=0) is device time 7
    dev.t = 8.0
    assert src2.pose().x_mm == pytest.approx(10)
    assert src2.describe()["offset_s"] == 7.0


def test_csv_source_rereads_a_growing_file(tmp_path):
    f = tmp_path / "live.csv"
    f.write_text("t,x,y,theta\n0,0,0,0\n")
    dev = FakeDevice()
    src = make_pose_source(f"csv:{f},wait=0.5")
    src.start(dev)
    dev.t = 1.0
    import threading

    threading.Timer(0.1, lambda: f.write_text("t,x,y,theta\n0,0,0,0\n2,4,0,0\n")).start()
    assert src.pose().x_mm == pytest.approx(2)


def _waiting_csv(tmp_path, wait: float):
    """A csv source started on a one-row file, asked for a pose after its data ends."""
    f = tmp_path / "live.csv"
    f.write_text("t,x,y,theta\n0,0,0,0\n")
    src = make_pose_source(f"csv:{f},wait={wait}")
    dev = FakeDevice()
    src.start(dev)
    dev.t = 1.0
    return src


def test_csv_source_waits_out_a_file_read_mid_write(tmp_path, monkeypatch):
    """A re-read that finds the file empty (the tracker truncated it to write it again)
    keeps the last good track and reads again; the race the test above can hit."""
    src = _waiting_csv(tmp_path, 2)
    reads = iter(["", "t,x,y,theta\n0,0,0,0\n2,4,0,0\n"])
    monkeypatch.setattr(type(src.path), "read_text", lambda self, **kw: next(reads))
    assert src.pose().x_mm == pytest.approx(2)


def test_csv_source_reports_a_file_that_stays_unreadable(tmp_path, monkeypatch):
    src = _waiting_csv(tmp_path, 0.2)
    monkeypatch.setattr(type(src.path), "read_text", lambda self, **kw: "")
    with pytest.raises(UsageError, match="the file is empty"):
        src.pose()


@pytest.mark.parametrize("spec,match", [
    ("csv", "needs a file"), ("csv:/no/such.csv", "no such file"),
    ("csv:x.csv,speed=3", "cannot read the option"), ("lidar", "no such pose source"),
    ("sim:foo", "takes no argument"), ("manual:x", "takes no argument"),
])
def test_bad_pose_specs(spec, match, tmp_path):
    if "x.csv" in spec:
        (tmp_path / "x.csv").write_text(XYT)
        spec = spec.replace("x.csv", str(tmp_path / "x.csv"))
    with pytest.raises(UsageError, match=match):
        make_pose_source(spec)


def test_manual_source_prompts_and_retries_bad_answers():
    out = io.StringIO()
    src = make_pose_source("manual", input=io.StringIO("oops\n\n8, -0.5 1\nq\n"), output=out)
    dev = FakeDevice()
    src.start(dev)
    p = src.pose()
    assert math.isnan(p.x_mm) and p.device_t == 0.0
    d = src.displacement(p, p, "10", "11")
    assert tuple(d) == (8, -0.5, 1)
    assert "10 -> 11" in out.getvalue() and "three numbers" in out.getvalue()
    with pytest.raises(StopRequested):
        src.displacement(p, p, "11", "01")


def test_parse_delta():
    assert parse_delta("1 2 3") == (1, 2, 3)
    assert parse_delta("quit") == "quit"
    assert parse_delta("1 2") is None and parse_delta("1 2 nan") is None


def test_registry_lists_the_built_in_sources_and_accepts_new_ones():
    from host.pose import PoseSource, register

    assert {"sim", "csv", "manual", "camera", "video"} <= set(available())

    class Camera(PoseSource):  # a name of its own: the real camera source stays registered
        name = "testcam"

        def __init__(self, arg):
            self.arg = arg

        def pose(self):
            return Pose(0, 0, 0, 0)

    register("testcam", lambda arg, **_: Camera(arg), "testcam:INDEX")
    src = make_pose_source("testcam:2")
    assert src.arg == "2" and src.describe() == {"name": "testcam", "spec": "testcam:2"}


def test_sim_source_reads_an_in_process_emulator_truth():
    class Emu:
        def truth(self):
            return {"t_s": 1.5, "x_mm": 3.0, "y_mm": -1.0, "theta_deg": 4.0}

    src = make_pose_source("sim", emulator=Emu())
    src.start(None)
    assert src.pose() == Pose(3.0, -1.0, 4.0, 1.5)
