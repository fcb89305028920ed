"""``--record DIR``: the camera's video and a per-frame CSV, so that a run can be audited.

``DIR/video.avi`` (MJPG) holds every frame the source grabbed; ``DIR/frames.csv`` has
one row per frame: ``frame``, ``host_t`` (s, monotonic), ``device_t`` (s, through the
clock model), the four corners of each marker of the layout (``m<ID>_x0 .. m<ID>_y3``,
empty when it was not seen), the pose ``x``, ``y``, ``theta`` (empty without one) and
``note`` (why there is no pose). ``manduca track DIR/video.avi`` re-processes it.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import IO

import cv2
import numpy as np

from host.errors import UsageError
from host.vision.geometry import RobotPose
from host.vision.markers import MarkerLayout


class Recorder:
    def __init__(self, folder: str | Path, size: tuple[int, int], fps: float,
                 layout: MarkerLayout):
        self.dir = Path(folder)
        if self.dir.exists() and not self.dir.is_dir():
            raise UsageError(f"--record {self.dir} is a file, not a folder",
                             "give a folder, e.g. --record runs/cam-1")
        if (self.dir / "video.avi").exists() or (self.dir / "frames.csv").exists():
            raise UsageError(f"--record {self.dir} already holds a recording",
                             "give a new folder for this run, e.g. --record runs/cam-2")
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise UsageError(f"--record {self.dir}: cannot create it ({e.strerror})",
                             "give a folder you can write") from None
        self.size = size
        self.ids = [layout.world, *layout.robot_ids]
        self.video = cv2.VideoWriter(str(self.dir / "video.avi"),
                                     cv2.VideoWriter_fourcc(*"MJPG"), max(fps, 1.0), size)
        if not self.video.isOpened():
            raise UsageError(f"--record {self.dir}: cannot write video.avi",
                             "check the folder and free space")
        self._f: IO[str] = open(self.dir / "frames.csv", "w", newline="")  # noqa: SIM115
        self._csv = csv.writer(self._f)
        head = ["frame", "host_t", "device_t"]
        for i in self.ids:
            head += [f"m{i}_{a}{k}" for k in range(4) for a in ("x", "y")]
        self._csv.writerow([*head, "x", "y", "theta", "note"])
        self.frames = 0

    def write(self, frame: np.ndarray, host_t: float, device_t: float | None,
              seen: dict[int, np.ndarray], pose: RobotPose | None, note: str) -> None:
        img = frame if frame.ndim == 3 else cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
        if (img.shape[1], img.shape[0]) != self.size:
            img = cv2.resize(img, self.size)
        self.video.write(img)
        row: list[str] = [str(self.frames), f"{host_t:.6f}",
                          "" if device_t is None else f"{device_t:.6f}"]
        for i in self.ids:
            c = seen.get(i)
            row += [""] * 8 if c is None else [f"{v:.3f}" for v in c.ravel()]
        row += ["", "", ""] if pose is None else [f"{pose.x:.4f}", f"{pose.y:.4f}",
                                                  f"{pose.theta:.4f}"]
        self._csv.writerow([*row, note])
        self.frames += 1

    def close(self) -> None:
        self.video.release()
        self._f.close()
