"""Marker tracking of a whole video: ``manduca track`` and the ``video:`` pose source.

All frames are detected first; the world reference is then the world marker's corners
averaged over every frame that shows it (the camera is fixed), and each frame's robot
pose is computed against it. Frames without the robot's markers are kept as rows with
no pose (and a reason), the way a tracker leaves a cell empty.
"""

from __future__ import annotations

import csv
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from host.errors import UsageError
from host.pose.csv_source import Track
from host.vision import calib as calib_mod
from host.vision.calib import Intrinsics
from host.vision.capture import video_frames
from host.vision.geometry import RobotPose, WorldReference, robot_pose
from host.vision.markers import MarkerLayout, detect, make_detector


@dataclass
class FrameRecord:
    index: int
    t: float  # the frame's time (file time, or device time for a live camera)
    seen: dict[int, np.ndarray]
    pose: RobotPose | None
    why: str = ""  # why there is no pose


def intrinsics_for(calib: str | None, size: tuple[int, int], what: str,
                   warn: Any = None) -> Intrinsics:
    """The calibration file's intrinsics at this frame size, or nominal ones with a note."""
    if calib:
        return calib_mod.load(calib).at_size(*size)
    out = warn or sys.stderr
    out.write(f"note: {what}: no calibration file (calib=cam.toml); using nominal intrinsics "
              f"for {size[0]}x{size[1]} frames, so distances may be off by a few percent "
              "(`manduca camera calibrate` makes one)\n")
    return calib_mod.nominal(*size)


def track_video(path: str | Path, layout: MarkerLayout, calib: str | None = None,
                fps: float | None = None) -> tuple[list[FrameRecord], Intrinsics]:
    """Every frame of the video with its robot pose (or the reason it has none). A video
    that ``--record`` wrote keeps its frames' device times in the ``frames.csv`` beside
    it; they replace the file's nominal frame times (so the track is in device time)."""
    det = make_detector(layout)
    frames: list[tuple[int, float, dict[int, np.ndarray]]] = []
    size = None
    for f in video_frames(path, fps):
        size = (f.image.shape[1], f.image.shape[0])
        frames.append((f.index, f.t, detect(det, f.image)))
    assert size is not None  # video_frames raised on an empty video
    cal = intrinsics_for(calib, size, f"video {path}")
    times = None if fps else recorded_times(path, len(frames))
    if times is not None:
        frames = [(i, t, seen) for (i, _t, seen), t in zip(frames, times, strict=True)]
    return poses_of(frames, layout, cal), cal


def recorded_times(video: str | Path, n: int) -> list[float] | None:
    """The ``device_t`` column of the ``frames.csv`` that ``--record`` wrote beside the
    video, if it has one increasing time for each of its ``n`` frames."""
    f = Path(video).with_name("frames.csv")
    try:
        with f.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
        times = [float(r["device_t"]) for r in rows]
    except (OSError, KeyError, TypeError, ValueError):
        return None
    if len(times) != n or any(b <= a for a, b in zip(times, times[1:], strict=False)):
        return None
    return times


def poses_of(frames: Iterable[tuple[int, float, dict[int, np.ndarray]]], layout: MarkerLayout,
             cal: Intrinsics) -> list[FrameRecord]:
    frames = list(frames)
    world = WorldReference(layout.world_side, frames=len(frames))
    for _i, _t, seen in frames:
        if layout.world in seen:
            world.add(seen[layout.world], cal)
    out = []
    for i, t, seen in frames:
        p = robot_pose(seen, layout, cal, world)
        out.append(FrameRecord(i, t, seen, None if isinstance(p, str) else p,
                               p if isinstance(p, str) else ""))
    return out


def to_track(records: Iterable[FrameRecord]) -> Track:
    """The frames with a pose as a ``Track`` (theta unwrapped), as ``--pose csv`` reads."""
    tr = Track([], [], [], [], "xytheta")
    for r in records:
        if r.pose is None or (tr.t and r.t <= tr.t[-1]):
            continue
        th = r.pose.theta
        if tr.theta:
            th = tr.theta[-1] + ((th - tr.theta[-1] + 180.0) % 360.0 - 180.0)
        tr.t.append(r.t)
        tr.x.append(r.pose.x)
        tr.y.append(r.pose.y)
        tr.theta.append(th)
    return tr


def no_pose_reason(records: list[FrameRecord], layout: MarkerLayout) -> str:
    """Why no frame gave a pose, in words (the most common reason)."""
    if not records:
        return "no frames"
    whys = [r.why for r in records if r.why]
    top = max(set(whys), key=whys.count) if whys else "unknown"
    return f"{top} (in {whys.count(top)} of {len(records)} frames)"


def write_track_csv(records: list[FrameRecord], out: str | Path) -> int:
    """``t, x, y, theta`` rows (s, mm, mm, deg), the format ``--pose csv`` reads; frames
    without a pose are left out. Returns the rows written."""
    tr = to_track(records)
    with open(out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "x", "y", "theta"])
        for row in zip(tr.t, tr.x, tr.y, tr.theta, strict=True):
            w.writerow([f"{row[0]:.6f}", f"{row[1]:.4f}", f"{row[2]:.4f}", f"{row[3]:.4f}"])
    return len(tr.t)


def require_poses(records: list[FrameRecord], layout: MarkerLayout, what: str) -> None:
    if not any(r.pose is not None for r in records):
        raise UsageError(f"{what}: no frame gives the robot's pose: "
                         f"{no_pose_reason(records, layout)}",
                         f"check the markers ({marker_words(layout)}) and "
                         "--dict; `manduca camera view` shows what is detected")


def marker_words(layout: MarkerLayout) -> str:
    robot = (f"centre {layout.centre}" if layout.centre is not None
             else f"rear {layout.rear}, front {layout.front}")
    return f"DICT_{layout.dict_name}: {robot}, world {layout.world}"

