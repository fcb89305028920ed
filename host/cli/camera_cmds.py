"""``manduca camera calibrate``, ``manduca camera view`` and ``manduca track``.

    manduca camera calibrate --board charuco:7x5,30,22 --images views/ --out cam.toml
    manduca camera view --device 0 --calib cam.toml --out preview.png
    manduca track run.mp4 --out track.csv --calib cam.toml --markers rear=1,front=2,world=0

The camera pose sources themselves (``--pose camera:...``, ``--pose video:...``) are in
``host.pose.camera``; the vision code in ``host.vision``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from host.cli.common import add_command, check_output_file
from host.errors import UsageError

_IMAGE_EXT = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("camera", help="calibrate a camera, or look through it (ArUco markers)",
                       description="Camera tools for --pose camera:DEVICE.",
                       epilog="Examples:\n  manduca camera calibrate --board charuco:7x5,30,22 "
                       "--device 0 --out cam.toml\n  manduca camera view --device 0 "
                       "--calib cam.toml --out preview.png",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    csub = p.add_subparsers(dest="camera_command", metavar="SUBCOMMAND", parser_class=type(p))
    p.set_defaults(func=lambda a: p.error("name a subcommand: calibrate or view"))
    _register_calibrate(csub)
    _register_view(csub)
    _register_track(sub)


def _emulator_port(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", default="auto", help="with --device synthetic: the emulator it "
                   "renders (its serial port; default the one running)")


def _marker_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--markers", default="", metavar="rear=1,front=2,world=0",
                   help="marker ids: rear=, front=, world=, or centre= for one marker at the "
                        "robot's centre (default rear=1,front=2,world=0)")
    p.add_argument("--size", default=None, metavar="MM", help="robot markers' side (30 mm)")
    p.add_argument("--world-size", default=None, metavar="MM",
                   help="the floor marker's side (default --size)")
    p.add_argument("--dict", default=None, metavar="NAME", help="ArUco dictionary "
                   "(DICT_4X4_50)")
    p.add_argument("--calib", default=None, metavar="cam.toml",
                   help="intrinsics from `manduca camera calibrate` (default: nominal, with "
                        "a note)")


def _layout(args: argparse.Namespace) -> Any:
    from host.vision.markers import MarkerLayout, apply_options

    opts: dict[str, str] = {}
    for item in [s for s in args.markers.split(",") if s.strip()]:
        k, sep, v = item.partition("=")
        if not sep or k.strip().lower() not in ("rear", "front", "world", "centre", "center"):
            raise UsageError(f"--markers: cannot read {item!r}",
                             "e.g. --markers rear=1,front=2,world=0 or --markers centre=5")
        opts[k.strip().lower()] = v.strip()
    for key, v in (("size", args.size), ("world_size", args.world_size), ("dict", args.dict)):
        if v is not None:
            opts[key] = v
    return apply_options(MarkerLayout(), opts)


# ---------------------------------------------------------------- calibrate

def _register_calibrate(csub: Any) -> None:
    p = add_command(csub, "calibrate", "intrinsics and distortion from ChArUco board views",
                    "manduca camera calibrate --board charuco:7x5,30,22 --images views/ "
                    "--out cam.toml", run_calibrate, device=False,
                    description="Find the camera's intrinsics and lens distortion from views "
                    "of a printed ChArUco board (cv2.aruco.CharucoDetector + "
                    "cv2.calibrateCamera), write them to a TOML file for "
                    "--pose camera:0,calib=cam.toml, and print the RMS reprojection error. "
                    "Refuses (exit 2) with fewer than 6 usable views or an RMS above 1 px.")
    p.add_argument("--board", required=True, metavar="charuco:SxS,SQUARE_MM,MARKER_MM",
                   help="the board: squares across and down, square side, marker side (mm)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--device", default=None, help="camera index, path or URL (default 0)")
    src.add_argument("--images", default=None, metavar="DIR",
                     help="a folder of board photos (png, jpg) instead of a camera")
    p.add_argument("--views", type=int, default=15, help="views to grab from --device (15)")
    p.add_argument("--dict", default="DICT_4X4_50", help="the board's ArUco dictionary")
    p.add_argument("--out", required=True, help="the calibration file to write (cam.toml)")
    _emulator_port(p)


def _images(folder: str) -> list[Any]:
    import cv2

    d = Path(folder)
    if not d.is_dir():
        raise UsageError(f"--images {d}: no such folder", "give the folder of board photos")
    files = sorted(f for f in d.iterdir() if f.suffix.lower() in _IMAGE_EXT)
    imgs = [cv2.imread(str(f)) for f in files]
    imgs = [i for i in imgs if i is not None]
    if not imgs:
        raise UsageError(f"--images {d}: no readable image (png, jpg, bmp, tif)",
                         "save the board photos there first")
    sizes = {(i.shape[1], i.shape[0]) for i in imgs}
    if len(sizes) > 1:
        raise UsageError(f"--images {d}: the photos have different sizes {sorted(sizes)}",
                         "calibrate one camera at one frame size")
    return imgs


def _grab_views(device: str, n: int, spec: Any, settings: dict[str, Any]) -> list[Any]:
    """Frames from the camera in which the board is found and has moved since the last
    view kept (its centre by 5 % of the frame width, or its size by 10 %)."""
    import cv2
    import numpy as np

    from host.vision.calib import board_view
    from host.vision.capture import open_camera

    board = spec.board()
    det = cv2.aruco.CharucoDetector(board)
    cam = open_camera(device, **settings)
    views: list[Any] = []
    last: tuple[Any, float] | None = None
    frames = 0
    try:
        while len(views) < n and frames < 200 * n:
            got = cam.read()
            if got is None:
                break
            frames += 1
            v = board_view(det, board, got[0])
            if v is None:
                continue
            pts = v[1].reshape(-1, 2)
            here = (pts.mean(axis=0), float(np.ptp(pts, axis=0).prod()))
            if last is not None and (np.hypot(*(here[0] - last[0])) < 0.05 * got[0].shape[1]
                                     and abs(here[1] / last[1] - 1) < 0.1):
                continue
            views.append(got[0])
            last = here
            sys.stderr.write(f"view {len(views)}/{n} (move the board)\n")
    finally:
        cam.close()
    if frames == 0:
        raise UsageError(f"camera {device} gave no frame", "check the camera (is another "
                         "program using it?)")
    return views


def run_calibrate(args: argparse.Namespace) -> int:
    from host.vision import calib
    from host.vision.markers import dict_name

    spec = calib.parse_board(args.board, dict_name(args.dict))
    out = check_output_file(args.out, "--out")
    if not 1 <= args.views <= 200:
        raise UsageError(f"--views {args.views} is out of range", "use 6..200")
    frames = (_images(args.images) if args.images
              else _grab_views(args.device or "0", args.views, spec, {"port": args.port}))
    res = calib.calibrate(spec, frames)
    calib.save(res.intrinsics, out)
    k = res.intrinsics.matrix
    print(f"RMS reprojection error {res.rms_px:.3f} px over {res.views_used} of "
          f"{res.views_seen} views; fx {k[0, 0]:.1f} fy {k[1, 1]:.1f} cx {k[0, 2]:.1f} "
          f"cy {k[1, 2]:.1f} px at {res.intrinsics.width}x{res.intrinsics.height}; wrote {out}")
    return 0


# ---------------------------------------------------------------- view

def _register_view(csub: Any) -> None:
    p = add_command(csub, "view", "a snapshot with the detected markers and axes drawn",
                    "manduca camera view --device 0 --calib cam.toml --out preview.png",
                    run_view, device=False, description="Grab a few frames, detect the "
                    "ArUco markers, and write the last frame with every marker outlined, the "
                    "world and robot markers' axes drawn and the robot's pose printed: what a "
                    "lab looks at when it places its camera.")
    p.add_argument("--device", default="0", help="camera index, path, URL, or synthetic (0)")
    _emulator_port(p)
    p.add_argument("--frames", type=int, default=10, help="frames to average the world "
                   "marker over (10)")
    p.add_argument("--out", required=True, help="the PNG to write")
    _marker_args(p)


def run_view(args: argparse.Namespace) -> int:
    import cv2

    from host.vision.capture import open_camera
    from host.vision.geometry import FramePoser
    from host.vision.markers import detect, make_detector
    from host.vision.tracker import intrinsics_for, marker_words

    out = check_output_file(args.out, "--out")
    if not 1 <= args.frames <= 1000:
        raise UsageError(f"--frames {args.frames} is out of range", "use 1..1000")
    layout = _layout(args)
    cam = open_camera(args.device, layout=layout, port=args.port)
    try:
        cal = intrinsics_for(args.calib, cam.size, f"camera {args.device}")
        det, poser = make_detector(layout), FramePoser(layout, cal, args.frames)
        got = None
        for _ in range(args.frames):
            got = cam.read() or got
            if got is None:
                break
            seen = detect(det, got[0])
            pose = poser(seen)
    finally:
        cam.close()
    if got is None:
        raise UsageError(f"camera {args.device} gave no frame",
                         "check the camera (is another program using it?)")
    img = got[0] if got[0].ndim == 3 else cv2.cvtColor(got[0], cv2.COLOR_GRAY2BGR)
    _draw(img, seen, layout, cal)
    if not cv2.imwrite(str(out), img):
        raise UsageError(f"--out {out}: cannot write the image", "give a .png path")
    ids = ", ".join(str(i) for i in sorted(seen)) or "none"
    if isinstance(pose, str):
        print(f"markers seen: {ids}; no pose: {pose} ({marker_words(layout)}); wrote {out}")
    else:
        print(f"markers seen: {ids}; robot at x {pose.x:.1f} mm, y {pose.y:.1f} mm, "
              f"theta {pose.theta:.2f} deg in the world marker's frame; wrote {out}")
    return 0


def _draw(img: Any, seen: dict[int, Any], layout: Any, cal: Any) -> None:
    import cv2
    import numpy as np

    from host.vision.geometry import marker_pose

    if seen:
        ids = np.array(sorted(seen), dtype=np.int32).reshape(-1, 1)
        cv2.aruco.drawDetectedMarkers(img, [seen[int(i)].reshape(1, 4, 2) for i in ids.ravel()],
                                      ids)
    for mid in (layout.world, *layout.robot_ids):
        if mid in seen:
            side = layout.world_side if mid == layout.world else layout.size_mm
            mp = marker_pose(seen[mid], side, cal)
            if mp is not None:
                cv2.drawFrameAxes(img, cal.matrix, cal.dist, cv2.Rodrigues(mp[0])[0], mp[1],
                                  side * 0.75, 2)


# ---------------------------------------------------------------- track

def _register_track(sub: Any) -> None:
    p = add_command(sub, "track", "track the robot's markers in a video into a pose CSV",
                    "manduca track run.mp4 --out track.csv --calib cam.toml "
                    "--markers rear=1,front=2,world=0", run_track, device=False,
                    description="Detect the ArUco markers in every frame of a video and write "
                    "the robot's pose per frame as the CSV that --pose csv reads: t (s, the "
                    "video's frame times; for a --record folder the device times of its "
                    "frames.csv), x, y (mm, in the world marker's frame: origin at "
                    "its centre, x along its x axis) and theta (deg, the rear->front "
                    "heading). Frames without the markers are left out.")
    p.add_argument("video", help="the video file (mp4, avi, mkv) or image sequence "
                   "(frame_%%04d.png)")
    p.add_argument("--out", required=True, help="the CSV to write (track.csv)")
    p.add_argument("--fps", type=float, default=None,
                   help="frame rate for a file without frame times")
    _marker_args(p)


def run_track(args: argparse.Namespace) -> int:
    from host.vision.tracker import require_poses, track_video, write_track_csv

    out = check_output_file(args.out, "--out")
    if args.fps is not None and not 0.1 <= args.fps <= 10000:
        raise UsageError(f"--fps {args.fps:g} is out of range", "use 0.1..10000")
    layout = _layout(args)
    records, _cal = track_video(args.video, layout, args.calib, args.fps)
    require_poses(records, layout, f"video {args.video}")
    n = write_track_csv(records, out)
    print(f"{n} of {len(records)} frames have the robot's pose; wrote {out}")
    return 0
