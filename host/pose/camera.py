"""``--pose camera:DEVICE[,options]`` and ``--pose video:FILE[,options]``: ArUco markers.

DEVICE is a camera index (``0``), a V4L2 path (``/dev/video2``), a stream URL
(``rtsp://...``) or ``synthetic`` (a rendered camera of the emulator, for tests).
Options, comma separated (both sources unless marked):

- markers: ``rear=ID`` (1), ``front=ID`` (2), ``centre=ID`` (one marker at the centre
  instead of the pair), ``world=ID`` (0), ``size=MM`` (30), ``world_size=MM`` (``size``),
  ``dict=NAME`` (DICT_4X4_50);
- ``calib=cam.toml`` (``manduca camera calibrate``; without it nominal intrinsics, with
  a note), ``wait=S`` (2: seconds without a pose before the run pauses; a camera gets
  5 s more for its first frame);
- camera: ``latency=MS`` (the camera's own delay, subtracted from each grab time),
  ``width=``, ``height=``, ``fps=`` (asked of the camera), ``world_frames=N`` (30: world
  marker sightings averaged into the fixed world frame before the run starts);
- video: ``offset=S``, ``sync=start`` (aligned as ``--pose csv`` aligns), ``fps=`` (for a
  file without frame times). A video that ``--record`` wrote takes its frames' device
  times from the ``frames.csv`` beside it.

A live frame is stamped with the host's monotonic time when it is grabbed and mapped to
device time through the link's clock model; the pose at a device time is interpolated
between frames (``TrackPose``, shared with ``--pose csv``). A frame without the markers is
skipped. ``record=DIR`` (``--record DIR``) saves the video and a per-frame CSV.
"""

from __future__ import annotations

import collections
import threading
import time
from dataclasses import dataclass
from typing import Any

from host.errors import UsageError
from host.pose.base import register
from host.pose.csv_source import Track, TrackPose

_CAMERA_KEYS = ("calib", "wait", "latency", "width", "height", "fps", "world_frames")
_VIDEO_KEYS = ("calib", "wait", "offset", "sync", "fps")
_KEEP_FRAMES = 3000  # frames kept for look-ups (100 s at 30 fps)
_START_S = 5.0  # seconds a camera may take to deliver its first frame, on top of wait=


def parse_options(kind: str, arg: str | None, keys: tuple[str, ...]
                  ) -> tuple[str, dict[str, str], dict[str, str]]:
    """``'0,rear=3,calib=c.toml'`` -> (``'0'``, marker options, source options)."""
    from host.vision.markers import MARKER_KEYS

    if not arg or not arg.split(",")[0].strip():
        what = "a device (e.g. camera:0)" if kind == "camera" else "a file (e.g. video:run.mp4)"
        raise UsageError(f"--pose {kind} needs {what}", f"write --pose {kind}:... (see "
                         "`manduca learn --help`)")
    head, *opts = arg.split(",")
    markers: dict[str, str] = {}
    other: dict[str, str] = {}
    for o in opts:
        k, sep, v = o.partition("=")
        k = k.strip().lower()
        if not sep or not v.strip() or (k not in MARKER_KEYS and k not in keys):
            raise UsageError(f"--pose {kind}: cannot read the option {o!r}",
                             "options: " + ", ".join(f"{x}=" for x in (*MARKER_KEYS[:3],
                                                     *MARKER_KEYS[4:], *keys)))
        (markers if k in MARKER_KEYS else other)[k] = v.strip()
    return head.strip(), markers, other


def _number(kind: str, key: str, text: str, lo: float, hi: float) -> float:
    try:
        v = float(text)
    except ValueError:
        raise UsageError(f"--pose {kind}: {key}={text!r} is not a number",
                         f"e.g. {key}={lo if lo > 0 else 1:g}") from None
    if not lo <= v <= hi:
        raise UsageError(f"--pose {kind}: {key}={v:g} is out of range", f"use {lo:g}..{hi:g}")
    return v


@dataclass
class _Frame:
    host_t: float  # grabbed (minus latency=), host monotonic
    pose: Any  # RobotPose or None
    why: str
    ready_t: float = 0.0  # when its pose was known, host monotonic


def _device_at(dev: Any, host_t: float) -> float:
    """Device seconds at a host monotonic time, through the link's clock model."""
    clock = getattr(getattr(dev, "link", None), "clock", None)
    if clock is not None:
        return float(clock.device_at(host_t))
    return float(dev.device_time()) - (time.monotonic() - host_t)


class CameraPose(TrackPose):
    """A live camera: a thread grabs, detects and stores each frame's pose."""

    name = "camera"
    records = True

    def __init__(self, device: str, layout: Any, calib: str | None = None, wait_s: float = 2.0,
                 latency_s: float = 0.0, world_frames: int = 30, record: str | None = None,
                 settings: dict[str, Any] | None = None):
        super().__init__(0.0, None, wait_s)
        from host.vision.capture import open_camera
        from host.vision.geometry import FramePoser
        from host.vision.markers import make_detector
        from host.vision.tracker import intrinsics_for

        self.device, self.layout, self.latency_s = device, layout, latency_s
        self.capture = open_camera(device, layout=layout, **(settings or {}))
        try:
            self.cal = intrinsics_for(calib, self.capture.size, f"--pose camera:{device}")
        except UsageError:
            self.capture.close()
            raise
        self.detector = make_detector(layout)
        self.poser = FramePoser(layout, self.cal, world_frames)
        self.record_dir = record
        self.recorder: Any = None
        self._frames: collections.deque[_Frame] = collections.deque(maxlen=_KEEP_FRAMES)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._ended: str | None = None
        self.grabbed = 0

    # ------------------------------------------------------------ the grabbing thread
    def _run(self) -> None:
        try:
            while not self._stop.is_set() and self._grab_one():
                pass
        except Exception as e:  # a driver, stream or disk error ends the camera, with words
            self._ended = f"the camera failed ({type(e).__name__}: {e})"

    def _grab_one(self) -> bool:
        """Grab, detect and store one frame; False when the camera has ended."""
        from host.vision.markers import detect

        got = self.capture.read()
        if got is None:
            self._ended = "the camera stopped delivering frames"
            return False
        frame, stamp = got
        host_t = stamp - self.latency_s
        seen = detect(self.detector, frame)
        p = self.poser(seen)
        pose, why = (None, p) if isinstance(p, str) else (p, "")
        if pose is not None and not self.poser.world.frozen:
            pose, why = None, "the world reference is still being averaged"
        with self._lock:
            self._frames.append(_Frame(host_t, pose, why, time.monotonic()))
            self.grabbed += 1
        if self.recorder is not None:
            self.recorder.write(frame, host_t, _device_at(self._dev, host_t), seen, pose, why)
        return True

    def start(self, dev: Any) -> None:
        """Start grabbing; return once the world frame is fixed and the robot is seen."""
        self._dev = dev
        if self.record_dir:
            from host.vision.record import Recorder

            self.recorder = Recorder(self.record_dir, self.capture.size,
                                     float(getattr(self.capture, "fps", 30.0) or 30.0),
                                     self.layout)
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + self.wait_s + _START_S  # a camera takes a while to start
        seen_world, started = 0, False
        while not self._has_pose():
            if not started and self.grabbed:  # frames come: from now on, wait= applies
                started, deadline = True, time.monotonic() + self.wait_s
            if self.poser.world.count > seen_world:  # averaging: progress, so wait on
                seen_world = self.poser.world.count
                deadline = time.monotonic() + self.wait_s
            if self._ended or time.monotonic() > deadline:
                raise self._no_data(None)
            time.sleep(0.02)
        self.track = self._load()

    def latencies(self) -> list[float]:
        """Seconds from each kept frame's grab to its pose (``make bench``)."""
        with self._lock:
            return [f.ready_t - f.host_t - self.latency_s for f in self._frames]

    def _has_pose(self) -> bool:
        with self._lock:
            return any(f.pose is not None for f in self._frames)

    def _load(self) -> Track:
        from host.vision.tracker import FrameRecord, to_track

        with self._lock:
            frames = list(self._frames)
        if not any(f.pose is not None for f in frames):
            raise self._no_data(None)
        return to_track(FrameRecord(i, _device_at(self._dev, f.host_t), {}, f.pose)
                        for i, f in enumerate(frames))

    def _no_data(self, device_t: float | None) -> UsageError:
        """Why there is no pose: the camera ended, gave no frame, or the markers are not
        seen (the most common reason over the recent frames)."""
        from host.vision.tracker import marker_words

        with self._lock:
            recent = [f for f in self._frames if f.host_t >= time.monotonic() - self.wait_s]
        what = f"--pose camera:{self.device}"
        hint = (f"check the markers ({marker_words(self.layout)}) are in view and lit; "
                "`manduca camera view` shows what the camera sees")
        if self._ended:
            return UsageError(f"{what}: {self._ended} after {self.grabbed} frames",
                              "check the cable or the stream, then resume the run")
        if not recent:
            return UsageError(f"{what}: no frame from the camera for {self.wait_s:g} s",
                              "check the camera (is another program using it?)")
        whys = [f.why for f in recent if f.why]
        if whys:
            top = max(set(whys), key=whys.count)
            return UsageError(f"{what}: no pose for {self.wait_s:g} s: {top} (in {whys.count(top)}"
                              f" of the last {len(recent)} frames)", hint)
        at = "" if device_t is None else f" at device time {device_t:.3f} s"
        return UsageError(f"{what}: no frame covers the pose{at}", hint)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "spec": self.spec, "device": self.device,
                "markers": self.layout.describe(), "intrinsics": self.cal.describe(),
                "latency_s": self.latency_s, "record": self.record_dir}

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self.capture.close()
        if self.recorder is not None:
            self.recorder.close()


class VideoPose(TrackPose):
    """A recorded video, tracked once; frame times aligned as ``--pose csv`` aligns."""

    name = "video"

    def __init__(self, path: str, layout: Any, calib: str | None = None, offset: float = 0.0,
                 sync: str | None = None, wait_s: float = 2.0, fps: float | None = None):
        super().__init__(offset, sync, wait_s)
        from host.vision.tracker import require_poses, to_track, track_video

        self.path, self.layout = path, layout
        self.records, self.cal = track_video(path, layout, calib, fps)
        require_poses(self.records, layout, f"--pose video:{path}")
        self.track = to_track(self.records)

    def _load(self) -> Track:
        return self.track  # a file does not grow

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "spec": self.spec, "file": self.path,
                "markers": self.layout.describe(), "intrinsics": self.cal.describe(),
                "offset_s": self.offset, "sync": self.sync,
                "frames": len(self.records),
                "frames_with_pose": sum(r.pose is not None for r in self.records)}


def _layout(markers: dict[str, str]) -> Any:
    from host.vision.markers import MarkerLayout, apply_options

    return apply_options(MarkerLayout(), markers)


def _camera_factory(arg: str | None, record: str | None = None, **context: Any) -> CameraPose:
    device, markers, o = parse_options("camera", arg, _CAMERA_KEYS)
    settings: dict[str, Any] = {k: int(_number("camera", k, o[k], 16, 10000))
                                for k in ("width", "height") if k in o}
    if "fps" in o:
        settings["fps"] = _number("camera", "fps", o["fps"], 0.1, 1000)
    settings.update({k: context.get(k) for k in ("port", "emulator")})
    return CameraPose(device, _layout(markers), o.get("calib"),
                      wait_s=_number("camera", "wait", o.get("wait", "2"), 0.1, 3600),
                      latency_s=_number("camera", "latency", o.get("latency", "0"), 0,
                                        10000) / 1000,
                      world_frames=int(_number("camera", "world_frames",
                                               o.get("world_frames", "30"), 1, 100000)),
                      record=record, settings=settings)


def _video_factory(arg: str | None, record: str | None = None, **_: Any) -> VideoPose:
    path, markers, o = parse_options("video", arg, _VIDEO_KEYS)
    if record:
        raise UsageError("--record saves a live camera's frames; a video is already recorded",
                         "drop --record, or use --pose camera:DEVICE")
    sync = o.get("sync")
    if sync not in (None, "start", "device"):
        raise UsageError(f"--pose video: sync={sync!r} is not start or device",
                         "sync=start aligns the first frame with the start of the run")
    fps = _number("video", "fps", o["fps"], 0.1, 10000) if "fps" in o else None
    return VideoPose(path, _layout(markers), o.get("calib"),
                     offset=_number("video", "offset", o.get("offset", "0"), -1e9, 1e9),
                     sync=None if sync == "device" else sync,
                     wait_s=_number("video", "wait", o.get("wait", "2"), 0.1, 3600), fps=fps)


register("camera", _camera_factory,
         "camera:DEVICE[,calib=cam.toml,rear=1,front=2,world=0,size=30] (ArUco markers)")
register("video", _video_factory,
         "video:FILE[,calib=cam.toml,sync=start] (ArUco markers in a recorded video)")
