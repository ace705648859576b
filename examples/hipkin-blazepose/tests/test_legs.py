"""Unreliable leg labels: found on the image landmarks, and the world legs dropped there (no mediapipe)."""

import warnings

import numpy as np
import pytest
from hipkin_core.containers import BoxTrack, Keypoints2D
from hipkin_core.errors import ValidationError
from hipkin_core.leg_identity import swap_legs
from hipkin_core.video import ArrayVideo

from hipkin_blazepose.crops import SquareCrop
from hipkin_blazepose.layout import BLAZEPOSE33
from hipkin_blazepose.legs import bridge_short_gaps, drop_lower_legs, lower_leg_joints, unreliable_legs
from hipkin_blazepose.runner import NUM_LANDMARKS, Landmarks
from hipkin_blazepose.stages import BlazePose3D, UnreliableLegsWarning

FRAMES = 40
EXCHANGED = (24, 25)  # the model called the legs the other way round here
MERGED = 30  # ... and put both labels on its left leg here
CROSSING = 10  # the legs pass each other here: distal joints coincide, reported as merged too


def walking_legs() -> Keypoints2D:
    """Image landmarks (pixels) of two straight legs swinging past each other, the far one crossing the
    near one at frame 10, with a two-frame label exchange and one merged frame."""
    xy = np.full((FRAMES, NUM_LANDMARKS, 2), 300.0)
    t = np.arange(FRAMES, dtype=float)
    feet = {"left": 350.0 + 15.0 * t, "right": 650.0 - 15.0 * t}
    for side, foot in feet.items():
        hip = np.stack([np.full(FRAMES, 500.0), np.full(FRAMES, 500.0)], axis=1)
        ankle = np.stack([foot, np.full(FRAMES, 700.0)], axis=1)
        points = {
            "hip": hip,
            "knee": (hip + ankle) / 2,
            "ankle": ankle,
            "heel": ankle + [-10.0, 5.0],
            "foot_index": ankle + [25.0, 10.0],
        }
        for joint, value in points.items():
            xy[:, BLAZEPOSE33.index(f"{side}_{joint}")] = value
    for joint in lower_leg_joints(BLAZEPOSE33)[1::2]:  # the right leg's joints drawn on the left leg
        xy[MERGED, joint] = xy[MERGED, joint - 1]
    values = np.concatenate([xy, np.ones((FRAMES, NUM_LANDMARKS, 1))], axis=-1)
    keypoints = Keypoints2D(values, BLAZEPOSE33, fps=30.0, image_size=(1000, 1000))
    exchanged = np.zeros(FRAMES, dtype=bool)
    exchanged[list(EXCHANGED)] = True
    return swap_legs(keypoints, exchanged)


def test_exchanged_and_merged_frames_are_found_on_the_image_landmarks():
    legs = unreliable_legs(walking_legs())
    assert np.flatnonzero(legs.exchanged).tolist() == list(EXCHANGED)
    assert np.flatnonzero(legs.merged).tolist() == [CROSSING, MERGED]
    assert np.flatnonzero(legs.frames).tolist() == sorted([MERGED, CROSSING, *EXCHANGED])
    assert legs.describe(np.arange(FRAMES) / 30.0) == (
        "4 frames (exchanged 2, merged 2): 0.333–0.333 s, 0.800–0.833 s, 1.000–1.000 s"
    )


def test_no_landmarks_no_unreliable_frames():
    values = np.full((FRAMES, NUM_LANDMARKS, 3), np.nan)
    values[..., 2] = 0.0
    legs = unreliable_legs(Keypoints2D(values, BLAZEPOSE33, fps=30.0, image_size=(1000, 1000)))
    assert not legs.frames.any()


def test_dropping_removes_only_the_legs_below_the_hips_in_those_frames():
    rng = np.random.default_rng(0)
    positions, scores = rng.normal(size=(5, NUM_LANDMARKS, 3)), rng.uniform(size=(5, NUM_LANDMARKS))
    frames = np.array([False, True, False, False, True])
    dropped, dropped_scores = drop_lower_legs(positions, scores, BLAZEPOSE33, frames)
    lower = lower_leg_joints(BLAZEPOSE33)
    assert sorted(BLAZEPOSE33.joints[i] for i in lower) == sorted(
        f"{side}_{joint}" for side in ("left", "right") for joint in ("knee", "ankle", "heel", "foot_index")
    )
    kept = [i for i in range(NUM_LANDMARKS) if i not in lower]
    assert np.isnan(dropped[np.ix_(frames, lower)]).all() and (dropped_scores[np.ix_(frames, lower)] == 0).all()
    assert np.array_equal(dropped[:, kept], positions[:, kept]) and np.array_equal(dropped[~frames], positions[~frames])
    assert np.isfinite(positions).all(), "the input is not changed"


def fake_landmarks(stage: BlazePose3D, image: Keypoints2D):
    """Replace BlazePose by ``image`` (as crop-normalised landmarks of a 1000 px crop) and world landmarks
    that are the image ones in metres."""
    crop = SquareCrop(0.0, 0.0, 1000.0)

    def track_landmarks(video, track, mode):
        for frame in video:
            normalised = np.concatenate([image.xy[frame.index] / 1000.0, np.ones((NUM_LANDMARKS, 2))], axis=1)
            world = np.concatenate([image.xy[frame.index] / 1000.0, np.zeros((NUM_LANDMARKS, 1))], axis=1)
            yield frame, (crop, Landmarks(normalised, world))

    stage._track_landmarks = track_landmarks


def run_stage(unreliable: str, mode: str = "image"):
    image = walking_legs()
    stage = BlazePose3D(unreliable_legs=unreliable, mode=mode)
    fake_landmarks(stage, image)
    video = ArrayVideo(np.zeros((FRAMES, 8, 8, 3), np.uint8), fps=30.0)
    boxes = np.tile([0.0, 0.0, 8.0, 8.0], (FRAMES, 1))
    track = BoxTrack(boxes, np.ones(FRAMES), np.arange(FRAMES) / 30.0, image_size=(8, 8))
    return stage.estimate_video(video, track)


def test_the_3d_stage_drops_the_world_legs_where_the_labels_are_unreliable_and_says_so():
    with pytest.warns(UnreliableLegsWarning, match=r"unreliable in 4 frames \(exchanged 2, merged 2\)"):
        poses = run_stage("drop")
    lower = lower_leg_joints(BLAZEPOSE33)
    missing = np.isnan(poses.positions[:, lower]).all(axis=(1, 2))
    assert np.flatnonzero(missing).tolist() == sorted([MERGED, CROSSING, *EXCHANGED])
    assert np.isfinite(poses.positions[:, [BLAZEPOSE33.index("left_hip"), BLAZEPOSE33.index("right_hip")]]).all()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        kept = run_stage("keep")
    assert np.isfinite(kept.positions).all()


def dropped_frames(poses) -> list[int]:
    return np.flatnonzero(np.isnan(poses.positions[:, lower_leg_joints(BLAZEPOSE33)]).all(axis=(1, 2))).tolist()


def test_auto_drops_in_image_mode_and_keeps_in_video_mode():
    with pytest.warns(UnreliableLegsWarning):
        image_mode = run_stage("auto", "image")
    assert dropped_frames(image_mode) == sorted([MERGED, CROSSING, *EXCHANGED])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        video_mode = run_stage("auto", "video")
    assert np.isfinite(video_mode.positions).all()


def test_an_explicit_rule_is_honoured_in_either_mode():
    with pytest.warns(UnreliableLegsWarning):
        assert dropped_frames(run_stage("drop", "video")) == sorted([MERGED, CROSSING, *EXCHANGED])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.isfinite(run_stage("keep", "image").positions).all()


@pytest.mark.parametrize(("unreliable", "mode"), [("keep", "image"), ("auto", "video")])
def test_keeping_the_legs_builds_no_image_landmarks(monkeypatch, unreliable, mode):
    def no_image(found):
        raise AssertionError("the image landmarks were built although the legs are kept")

    monkeypatch.setattr("hipkin_blazepose.stages._image_keypoints", no_image)
    assert np.isfinite(run_stage(unreliable, mode).positions).all()


def test_the_3d_stage_refuses_an_unknown_unreliable_legs_rule():
    with pytest.raises(
        ValidationError, match="BlazePose3D.unreliable_legs: expected one of auto, drop, keep, found 'fix'"
    ):
        BlazePose3D(unreliable_legs="fix")
    assert BlazePose3D().get_params()["unreliable_legs"] == "auto"
    assert BlazePose3D().drops_unreliable_legs and not BlazePose3D(mode="video").drops_unreliable_legs


def test_short_interior_gaps_are_bridged_linearly_and_long_ones_and_the_ends_are_not():
    times = np.arange(14) / 30.0
    values = 2.0 * np.arange(14.0)
    values[[0, 3, 6, 7, 10, 11, 12]] = np.nan  # end, 1 and 2 missing frames (bridged), 3 missing, not
    filled = bridge_short_gaps(times, values, 0.1)
    assert np.isnan(filled[[0, 10, 11, 12]]).all()
    assert np.allclose(filled[[3, 6, 7]], [6.0, 12.0, 14.0])
    assert np.isnan(values[3]), "the input is not changed"
