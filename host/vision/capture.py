"""Frame sources: a camera (index, V4L2 path, stream URL), a registered fake, a video file.

Every live frame is stamped with the host's ``time.monotonic()`` at the moment it was
grabbed (``grab()`` returns, before the frame is decoded); the pose source maps the
stamp to device time through the link's clock model. A video file's frames carry the
file's own times (``CAP_PROP_POS_MSEC``; for a file without them, index / fps).

``register_device(name, opener)`` adds a fake device that ``camera:NAME`` opens instead
of OpenCV (``synthetic``: a rendered camera of the emulator, for tests and benches).
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np

from host.errors import UsageError

# OpenCV's backends log a WARN line of their own for a camera that does not open; the
# source says so in one line with a hint, so only OpenCV's errors are let through
cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)


class Capture(Protocol):
    size: tuple[int, int]

    def read(self) -> tuple[np.ndarray, float] | None:
        """The next frame and its host monotonic grab time; None when the source ended."""

    def close(self) -> None: ...


Opener = Callable[..., Capture]
_DEVICES: dict[str, Opener] = {}
_BUILTIN = {"synthetic": "host.vision.synthetic"}  # fakes imported when first named


def register_device(name: str, opener: Opener) -> None:
    """Make ``camera:NAME`` open ``opener(**settings)`` instead of an OpenCV camera."""
    _DEVICES[name] = opener


class CvCamera:
    """An OpenCV ``VideoCapture`` on a camera index, a device path or a stream URL."""

    def __init__(self, device: str, width: int | None = None, height: int | None = None,
                 fps: float | None = None):
        src: int | str = int(device) if device.isdigit() else device
        self.device = device
        self.cap = cv2.VideoCapture(src)
        if not self.cap.isOpened():
            raise UsageError(f"camera {device!r} does not open",
                             "check the index (ls /dev/video*), the path or the stream URL, "
                             "and that no other program holds the camera")
        # one frame buffered: a frame is stamped when grab() returns, so it must be fresh
        self.cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        for prop, v in ((cv2.CAP_PROP_FRAME_WIDTH, width), (cv2.CAP_PROP_FRAME_HEIGHT, height),
                        (cv2.CAP_PROP_FPS, fps)):
            if v:
                self.cap.set(prop, float(v))
        self.fps = float(self.cap.get(cv2.CAP_PROP_FPS) or 30.0)
        self.size = (int(self.cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
                     int(self.cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))

    def read(self) -> tuple[np.ndarray, float] | None:
        if not self.cap.grab():
            return None
        stamp = time.monotonic()
        ok, frame = self.cap.retrieve()
        if not ok or frame is None:
            return None
        self.size = (frame.shape[1], frame.shape[0])
        return frame, stamp

    def close(self) -> None:
        self.cap.release()


def open_camera(device: str, **settings: Any) -> Capture:
    """A registered fake (``synthetic``) or an OpenCV camera; UsageError if it won't open."""
    name = device.strip()
    if not name:
        raise UsageError("--pose camera needs a device", "e.g. --pose camera:0")
    if name in _BUILTIN and name not in _DEVICES:
        importlib.import_module(_BUILTIN[name])  # registers it
    if name in _DEVICES:
        return _DEVICES[name](**settings)
    return CvCamera(name, settings.get("width"), settings.get("height"), settings.get("fps"))


@dataclass
class VideoFrame:
    index: int
    t: float  # seconds, the file's frame time
    image: np.ndarray


def video_frames(path: str | Path, fps: float | None = None) -> Iterator[VideoFrame]:
    """The frames of a video file (or an image sequence ``frame_%04d.png``) with their
    times; UsageError if it does not open or has no frames."""
    p = str(path)
    if "%" not in p and not Path(p).exists():
        raise UsageError(f"video {p}: no such file", "give a recorded video file")
    cap = cv2.VideoCapture(p)
    if not cap.isOpened():
        raise UsageError(f"video {p} does not open", "give a video OpenCV's FFmpeg reads "
                         "(mp4, avi, mkv) or an image sequence such as frame_%04d.png")
    rate = fps or cap.get(cv2.CAP_PROP_FPS) or 30.0
    if not 0 < rate < 10_000:
        rate = 30.0
    i, last = 0, -1.0
    try:
        while True:
            ok, img = cap.read()
            if not ok or img is None:
                break
            t = cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
            if fps or not t > last:  # the file has no usable frame times
                t = i / rate
            last = t
            yield VideoFrame(i, t, img)
            i += 1
    finally:
        cap.release()
    if i == 0:
        raise UsageError(f"video {p} has no frames", "check the file (it may be empty or "
                         "truncated); `ffprobe` shows what it holds")
