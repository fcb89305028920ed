"""The marker pipeline against rendered truth: a 1280 x 720 view of a 600 mm field, with
lens distortion, blur, noise, uneven light and a hand over a marker now and then."""

from __future__ import annotations

import math

import numpy as np
import pytest

from host.errors import UsageError
from host.vision.markers import MarkerLayout, apply_options, detect, make_detector
from host.vision.synthetic import PinholeCamera, Scene
from host.vision.tracker import poses_of, to_track
from tests.vision.scenes import angle_diff, random_truths, true_intrinsics, truth_at

POS_MM, HEADING_DEG = 0.5, 0.3


def _track(scene: Scene, truths: list[dict]) -> list:
    det = make_detector(scene.layout)
    frames = [(i, float(i), detect(det, scene.render(t))) for i, t in enumerate(truths)]
    return poses_of(frames, scene.layout, true_intrinsics(scene))


@pytest.mark.parametrize("seed", [3, 11])
def test_pose_error_against_the_truth_at_1280x720(seed):
    scene = Scene(seed=seed)  # default markers: 30 mm, world 30 mm, DICT_4X4_50
    assert (scene.camera.width, scene.camera.height) == (1280, 720)
    truths = random_truths(10, seed)
    recs = _track(scene, truths)
    posed = [(r, t) for r, t in zip(recs, truths, strict=True) if r.pose is not None]
    assert len(posed) >= 8  # an occluded frame is skipped, not guessed
    worst_mm = worst_deg = 0.0
    for r, t in posed:
        x, y, th = scene.truth_in_world(t)
        worst_mm = max(worst_mm, math.hypot(r.pose.x - x, r.pose.y - y))
        worst_deg = max(worst_deg, abs(angle_diff(r.pose.theta, th)))
    print(f"worst error over {len(posed)} frames: {worst_mm:.3f} mm, {worst_deg:.3f} deg")
    assert worst_mm <= POS_MM and worst_deg <= HEADING_DEG


def test_the_field_is_600_mm_wide():
    cam = PinholeCamera.looking_down()
    left, right = cam.project(np.array([[160 - 300.0, 80, 0], [160 + 300, 80, 0]]))
    assert abs(right[0] - left[0] - 1280) < 60  # distortion bends the edges a little


def test_an_occluded_marker_gives_no_pose_and_says_which():
    scene = Scene(seed=1, occlusion=1.0)
    recs = _track(scene, [truth_at(0, 0, 0)] * 3)
    assert all(r.pose is None for r in recs)
    assert all("marker" in r.why and "not seen" in r.why for r in recs)
    assert to_track(recs).t == []


def test_one_centre_marker_gives_position_and_heading():
    layout = apply_options(MarkerLayout(), {"centre": "5", "size": "40"})
    scene = Scene(seed=4, layout=layout, occlusion=0.0)
    truths = random_truths(3, 4)
    for r, t in zip(_track(scene, truths), truths, strict=True):
        x, y, th = scene.truth_in_world(t)
        assert math.hypot(r.pose.x - x, r.pose.y - y) <= POS_MM
        assert abs(angle_diff(r.pose.theta, th)) <= HEADING_DEG


def test_without_the_world_marker_there_is_no_pose():
    scene = Scene(seed=2, occlusion=0.0, layout=MarkerLayout(world=7))
    other = MarkerLayout()  # looks for world 0, the scene shows 7
    det = make_detector(other)
    recs = poses_of([(0, 0.0, detect(det, scene.render(truth_at(0, 0, 10))))], other,
                    true_intrinsics(scene))
    assert recs[0].pose is None and "world marker 0" in recs[0].why


@pytest.mark.parametrize("opts,words", [
    ({"rear": "1", "front": "1"}, "different ids"),
    ({"rear": "60"}, "ids 0..49"),
    ({"dict": "7x7_9"}, "unknown ArUco dictionary"),
    ({"size": "0"}, "out of range"),
    ({"world": "x"}, "not an id"),
])
def test_bad_marker_options_are_refused(opts, words):
    with pytest.raises(UsageError, match=words):
        apply_options(MarkerLayout(), opts)
