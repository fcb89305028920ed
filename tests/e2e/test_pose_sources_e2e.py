"""The csv and manual pose sources end to end: `manduca learn` against the emulator, with
the emulator's ground truth delivered the way a lab would deliver it (a tracker writing
a CSV live; a person typing what they measured)."""

from __future__ import annotations

import bisect
import json
import subprocess
import threading
import time

import pytest

from host.learning.frame import Pose, robot_frame_delta
from tests.e2e.conftest import manduca

pytestmark = pytest.mark.e2e
# mm and degrees: the CSV keeps 4 decimals (+-5e-5 mm a coordinate), which moves the centre
# by as much and the heading by 5e-5 / 175 mm rad (2e-5 deg); measured differences <= 3e-5
TOL = 1e-3


def _tracker(emu, path, stop: threading.Event, truth: list[Pose]) -> None:
    """A Kinovea-like two-point tracker export, written live, stamped with device time; the
    truth's own centre and heading at each row go to `truth`."""
    with open(path, "w") as f:
        f.write("# tracker export\nTime (ms);Rear X (mm);Rear Y (mm);Front X (mm);Front Y (mm)\n")
        f.flush()
        last = -1.0
        while not stop.is_set():
            t = emu.truth()
            if t["device_t_s"] > last:
                last = t["device_t_s"]
                r, fr = t["rear"], t["front"]
                row = [t["device_t_s"] * 1000, r["x_mm"], r["y_mm"], fr["x_mm"], fr["y_mm"]]
                f.write(";".join(f"{v:.4f}".replace(".", ",") for v in row) + "\n")
                f.flush()
                truth.append(Pose(t["x_mm"], t["y_mm"], t["theta_deg"], t["device_t_s"]))
            time.sleep(0.002)  # a tracker's frame period (wall time); rows carry device time


def _truth_at(truth: list[Pose], device_t: float) -> Pose:
    """The truth's pose at `device_t`, linearly interpolated between the rows around it."""
    ts = [p.device_t for p in truth]
    i = bisect.bisect_left(ts, device_t)
    assert 0 < i < len(ts), f"device time {device_t} outside the tracked {ts[0]}..{ts[-1]}"
    a, b = truth[i - 1], truth[i]
    w = (device_t - a.device_t) / (b.device_t - a.device_t)
    return Pose(*(u + w * (v - u) for u, v in zip((a.x_mm, a.y_mm, a.theta_deg),
                                                   (b.x_mm, b.y_mm, b.theta_deg), strict=True)),
                device_t)


def test_learn_with_a_live_tracker_csv(fast_emulator, tmp_path):
    emu = fast_emulator
    csv = tmp_path / "track.csv"
    stop = threading.Event()
    truth: list[Pose] = []
    th = threading.Thread(target=_tracker, args=(emu, csv, stop, truth), daemon=True)
    th.start()
    try:
        while not csv.exists() or csv.read_text().count("\n") < 4:
            time.sleep(0.01)
        p = manduca("learn", "--port", emu.serial_url, "--pose", f"csv:{csv},wait=5",
                    "--rounds", "1", "--name", "c", "--runs-dir", str(tmp_path), "--quiet")
        out, err = p.communicate(timeout=120)
    finally:
        stop.set()
        th.join()
    assert p.returncode == 0, err
    recs = [json.loads(ln) for ln in (tmp_path / "c" / "trials.jsonl").read_text().splitlines()]
    learn = [r for r in recs if r["kind"] == "learn"]
    assert len(learn) == 12 and all(r["ok"] for r in learn)
    # the tracker's two points give the same motion as the truth's centre and heading
    moved = [r for r in learn if abs(r["dx_mm"]) > 0.2]
    assert moved, "some transitions move the robot"
    for r in learn:
        want = robot_frame_delta(_truth_at(truth, r["pose0"][3]), _truth_at(truth, r["pose1"][3]))
        got = (r["dx_mm"], r["dy_mm"], r["dtheta_deg"])
        assert got == pytest.approx((want.dx_mm, want.dy_mm, want.dtheta_deg), abs=TOL), r
    meta = json.loads((tmp_path / "c" / "meta.json").read_text())
    assert meta["pose"]["layout"] == "points"


def test_learn_with_manual_measurements(fast_emulator, tmp_path):
    emu = fast_emulator
    p = manduca("learn", "--port", emu.serial_url, "--pose", "manual", "--rounds", "1",
                "--name", "m", "--runs-dir", str(tmp_path), stdin=subprocess.PIPE)

    def truth_pose() -> Pose:
        t = emu.truth()
        return Pose(t["x_mm"], t["y_mm"], t["theta_deg"], t["device_t_s"])

    before = truth_pose()
    typed = []
    buf = ""
    deadline = time.monotonic() + 120
    while p.poll() is None and time.monotonic() < deadline:
        ch = p.stderr.read(1)
        if not ch:
            break
        buf += ch
        if buf.endswith("(mm mm deg, q stops)? "):
            now = truth_pose()
            d = robot_frame_delta(before, now)
            before = now
            typed.append(d)
            p.stdin.write(f"{d.dx_mm:.3f} {d.dy_mm:.3f} {d.dtheta_deg:.3f}\n")
            p.stdin.flush()
            buf = ""
    p.stdin.close()
    rest = p.stderr.read()
    p.wait(timeout=30)
    assert p.returncode == 0, buf + rest
    assert len(typed) == 13  # the first move to the start state, then one round
    recs = [json.loads(ln) for ln in (tmp_path / "m" / "trials.jsonl").read_text().splitlines()]
    learn = [r for r in recs if r["kind"] == "learn"]
    assert [round(r["dx_mm"], 3) for r in learn] == [round(d.dx_mm, 3) for d in typed[1:]]
    assert all(r["pose0"][:3] == [None, None, None] for r in learn)  # no absolute pose


def test_navigate_against_a_fast_emulator_widens_the_link_watchdog(tmp_path):
    """`--pose sim` knows the emulator's speed: at 40x the firmware's 500 ms link window is
    12 ms of wall time, which a replan of seconds can starve the heartbeat of, so navigate
    widens it to half a second of wall time (RAM only) before it drives the motors, as the
    demo does (a navigate against `manduca sim --speed 20` printed four link-watchdog
    faults before)."""
    from hil_sim import Emulator
    from host.device import Device
    from host.rewards import save
    from host.synthetic import paper_rewards

    save(paper_rewards("midline-s"), tmp_path / "r.json")
    with Emulator(speed=40.0) as emu:  # no relax here: the CLI must do it
        with Device.open(emu.serial_url) as dev:
            dev.calibrate()
            assert dev.config.get("watchdog_ms") == 500
        p = manduca("navigate", "--rewards", str(tmp_path / "r.json"), "--goal", "20,0,0",
                    "--port", emu.serial_url, "--pose", "sim", "--max-segments", "2",
                    "--runs-dir", str(tmp_path), "--name", "n")
        out, err = p.communicate(timeout=120)
        # arrived, or did not within 2 segments (the window is the point); not a crash
        assert p.returncode == 0 or (p.returncode == 1 and "did not arrive" in err), err
        assert "Traceback" not in err, err
        with Device.open(emu.serial_url) as dev:
            assert dev.config.get("watchdog_ms") == 20000  # 0.5 s x 40 x 1000 ms
    start = json.loads((tmp_path / "n" / "navigate.jsonl").read_text().splitlines()[0])
    assert start["kind"] == "start" and start["pose_source"]["emulator"]["speed"] == 40.0
