"""Camera vision for the pose sources: ArUco markers through OpenCV.

- ``markers``: the marker layout (dictionary, ids, sizes) and the detector;
- ``calib``: camera intrinsics (a ``cam.toml`` file, or nominal ones) and ChArUco calibration;
- ``geometry``: marker poses (``solvePnP``) projected onto the floor the world marker defines;
- ``capture``: cameras, streams and video files, each frame stamped when it was grabbed;
- ``tracker``: a whole video to a track (``manduca track``, ``--pose video:``);
- ``record``: ``--record DIR`` (video + per-frame CSV);
- ``synthetic``: a rendered camera of the emulator's ground truth, for tests and benches.

OpenCV is imported by these modules only, so the rest of the CLI starts without it.
"""
