"""Camera figures: ArUco detection + pose frames per second at 1280x720 and 1920x1080, and
the latency from a frame's grab to its pose in the ``camera:`` source.

Frames are rendered by the synthetic camera (host/vision/synthetic.py) beforehand, so
only the pipeline is timed: detection (``cv2.aruco.ArucoDetector``, sub-pixel corners),
the edge-line corner refinement, ``solvePnP`` for three markers and the floor projection.
"""

from __future__ import annotations

import statistics
import time

from host.vision.calib import Intrinsics
from host.vision.capture import register_device
from host.vision.geometry import FramePoser
from host.vision.markers import MarkerLayout, detect, make_detector
from host.vision.synthetic import PinholeCamera, Scene
from tests.vision.scenes import random_truths

Figure = tuple[str, str, str]
CAMERA_30FPS = "a 30 fps camera delivers 30 frames/s"


def _frames(width: int, height: int, n: int = 8) -> tuple[Scene, list]:
    scene = Scene(camera=PinholeCamera.looking_down(width, height), occlusion=0.0, seed=1)
    return scene, [scene.render(t) for t in random_truths(n, 1)]


def _fps(scene: Scene, frames: list, edges: bool, repeat: int = 3) -> float:
    cam = scene.camera
    cal = Intrinsics(cam.width, cam.height, cam.matrix, cam.dist)
    det, poser = make_detector(scene.layout), FramePoser(scene.layout, cal, 5)
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for f in frames:
            poser(detect(det, f, edges=edges))
        best = min(best, time.perf_counter() - t0)
    return len(frames) / best


class _Replay:
    """A camera that replays rendered frames at ``fps``, stamping each when grabbed."""

    def __init__(self, frames: list, fps: float):
        self.frames, self.period, self.i = frames, 1.0 / fps, 0
        self.size = (frames[0].shape[1], frames[0].shape[0])
        self.fps = fps
        self._next = time.monotonic()

    def read(self):
        now = time.monotonic()
        if now < self._next:
            time.sleep(self._next - now)
        self._next += self.period
        self.i += 1
        return self.frames[self.i % len(self.frames)], time.monotonic()

    def close(self) -> None:
        pass


class _Dev:
    def device_time(self) -> float:
        return time.monotonic()


def _latency_ms(width: int, height: int, fps: float = 15.0, seconds: float = 2.0
                ) -> tuple[float, float]:
    from host.pose import make_pose_source
    from host.vision.calib import save

    scene, frames = _frames(width, height, 4)
    register_device("bench-replay", lambda **_: _Replay(frames, fps))
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        cam = scene.camera
        save(Intrinsics(cam.width, cam.height, cam.matrix, cam.dist), Path(d) / "c.toml")
        src = make_pose_source(f"camera:bench-replay,calib={Path(d) / 'c.toml'},world_frames=3")
        with src:
            src.start(_Dev())
            time.sleep(seconds)
            lat = sorted(src.latencies())
    return statistics.median(lat) * 1e3, lat[int(0.95 * (len(lat) - 1))] * 1e3


def run() -> list[Figure]:
    out: list[Figure] = []
    for w, h in ((1280, 720), (1920, 1080)):
        scene, frames = _frames(w, h)
        with_edges = _fps(scene, frames, True)
        plain = _fps(scene, frames, False)
        out.append((f"detect + pose, {w}x{h}, 3 markers", f"{with_edges:.0f} frames/s",
                    f"{CAMERA_30FPS}; without the edge refinement {plain:.0f} frames/s"))
    for w, h in ((1280, 720), (1920, 1080)):
        med, p95 = _latency_ms(w, h)
        out.append((f"grab -> pose latency, {w}x{h} at 15 fps", f"{med:.1f} ms median, "
                    f"{p95:.1f} ms p95", "a 30 fps frame period is 33 ms"))
    assert MarkerLayout().world == 0
    return out
