"""Per-joint label confidence (hipkin_core.label_confidence): validated on the simulator's side-view
keypoints (it must rank the angle errors, and the far-side knee must score below the near-side one),
then each rule on small hand-made keypoints: derived joints, track gaps, far side, declared joints,
masking and resampling."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hipkin_core.containers import BoxTrack, JointAngles, Keypoints2D
from hipkin_core.conventions import ANGLE_NAMES
from hipkin_core.errors import ValidationError
from hipkin_core.label_confidence import (
    DEFAULT_ANGLE_JOINTS,
    LEFT,
    RIGHT,
    UNKNOWN,
    ConfidenceRule,
    angle_dependencies,
    label_confidence,
    near_side,
)
from hipkin_core.layouts import COCO17
from hipkin_core.plugins import get_registry
from hipkin_core.testing import data
from hipkin_plugins.sensors.simulator.cameras import (
    camera_for_view,
    error_model_for_view,
    simulate_keypoints2d,
    simulate_keypoints3d,
)

REGISTRY = get_registry()


@pytest.fixture(scope="module")
def trial():
    return REGISTRY.get("sensor", "simulated", protocol="1.0:20", seed=3).trial


def _side_view(trial, view: str, seed: int):
    camera = camera_for_view(view, trial.subject.height_m)
    ideal = simulate_keypoints2d(trial.motion, camera, None, fps=30.0)
    noisy = simulate_keypoints2d(trial.motion, camera, error_model_for_view(view), fps=30.0, rng=seed)
    facing = REGISTRY.get("angles", "sagittal-2d").resolve_facing(ideal)
    extractor = REGISTRY.get("angles", "sagittal-2d", facing=facing)
    error = np.abs(extractor.extract(noisy).values - extractor.extract(ideal).values)
    return camera, noisy, extractor, error


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values**2)))


# --------------------------------------------------------------------------------- on the simulator


@pytest.mark.parametrize(("view", "seed"), [("right-side", 0), ("left-side", 1), ("right-side", 2)])
def test_low_confidence_samples_have_markedly_larger_angle_errors(trial, view, seed):
    _, keypoints, extractor, error = _side_view(trial, view, seed)
    confidence = label_confidence(keypoints, extractor=extractor)
    labelled = np.isfinite(error)
    masked, trusted = labelled & ~confidence.mask(), labelled & confidence.mask()
    assert 0.005 < masked.sum() / labelled.sum() < 0.1
    assert _rms(error[masked]) > 2.0 * _rms(error[trusted])
    # the confidence ranks the rest too: the lowest third against the highest third
    low_cut, high_cut = np.quantile(confidence.values[labelled], [1 / 3, 2 / 3])
    lowest, highest = labelled & (confidence.values <= low_cut), labelled & (confidence.values >= high_cut)
    assert _rms(error[lowest]) > 1.3 * _rms(error[highest])
    assert np.median(error[lowest]) > 1.2 * np.median(error[highest])
    # within the near-side knee, the few frames it distrusts (suspected leg swaps) are far worse
    near_knee = ANGLE_NAMES.index(f"{view.split('-')[0]}_knee_flexion")
    flagged = masked[:, near_knee]
    assert 0 < flagged.sum() < 0.2 * labelled[:, near_knee].sum()
    assert _rms(error[flagged, near_knee]) > 2.0 * _rms(error[trusted[:, near_knee], near_knee])


@pytest.mark.parametrize("view", ["right-side", "left-side"])
def test_the_far_side_knee_gets_lower_confidence_than_the_near_side(trial, view):
    near, far = ("right", "left") if view == "right-side" else ("left", "right")
    camera, keypoints, extractor, error = _side_view(trial, view, 0)
    confidence = label_confidence(keypoints, extractor=extractor)
    assert confidence.side_cue == "2d-scores"
    assert (confidence.near_side == (RIGHT if near == "right" else LEFT)).all()
    near_knee, far_knee = confidence.column(f"{near}_knee_flexion"), confidence.column(f"{far}_knee_flexion")
    assert far_knee.mean() < 0.5 * near_knee.mean()
    assert confidence.joint(f"{far}_knee").mean() < 0.5 * confidence.joint(f"{near}_knee").mean()
    # and the far-side knee really is the worse label here
    assert np.nanmean(error[:, ANGLE_NAMES.index(f"{far}_knee_flexion")] ** 2) > np.nanmean(
        error[:, ANGLE_NAMES.index(f"{near}_knee_flexion")] ** 2
    )
    # where a lifter ran, its camera-frame depth decides the side instead
    lifted = simulate_keypoints3d(trial.motion, camera, error_model_for_view(view), fps=30.0, rng=0)
    by_depth = label_confidence(keypoints, keypoints3d=lifted, extractor=extractor)
    assert by_depth.side_cue == "3d-depth"
    assert (by_depth.near_side == confidence.near_side).mean() > 0.95


# --------------------------------------------------------------------------------------- the rules


def _keypoints(length: int = 20, score: float = 0.9) -> Keypoints2D:
    kp, _ = data.example_keypoints2d("coco17", length=length)
    values = kp.values.copy()
    values[..., 2] = score
    return kp.replace(values=values)


def _set(kp: Keypoints2D, frames, joint: str, score: float | None = None, missing: bool = False) -> Keypoints2D:
    values = kp.values.copy()
    k = COCO17.index(joint)
    if missing:
        values[frames, k] = (np.nan, np.nan, 0.0)
    else:
        values[frames, k, 2] = score
    return kp.replace(values=values)


def test_equal_scores_decide_no_side_and_confidence_is_the_weakest_joint():
    kp = _set(_keypoints(score=0.9), slice(None), "left_ankle", 0.7)
    confidence = label_confidence(kp)
    assert (confidence.near_side == UNKNOWN).all()  # one joint's 0.2 / 8 pairs is below the 0.05 margin
    np.testing.assert_allclose(confidence.column("left_knee_flexion"), 0.7)
    np.testing.assert_allclose(confidence.column("right_knee_flexion"), 0.9)
    np.testing.assert_allclose(confidence.column("left_hip_flexion"), 0.9)  # the ankle is no hip dependency


def test_a_derived_joint_is_the_mean_of_its_sources_and_zero_where_one_is_missing():
    kp = _set(_keypoints(score=0.9), slice(0, 10), "right_hip", 0.5)
    kp = _set(kp, [12], "right_hip", missing=True)
    confidence = label_confidence(kp, rule=ConfidenceRule(swap_factor=1.0, far_side_factor=1.0))
    np.testing.assert_allclose(confidence.joint("pelvis")[:10], 0.7)  # mean(0.9, 0.5)
    assert confidence.joint("pelvis")[12] == 0.0 and confidence.column("left_hip_flexion")[12] == 0.0
    assert confidence.column("left_knee_flexion")[12] == 0.9  # the left leg does not use the right hip
    assert confidence.dependencies["left_hip_flexion"] == ("pelvis", "spine", "left_hip", "left_knee")


def test_far_side_joints_are_scaled_down():
    kp = _keypoints(score=0.9)
    for joint in COCO17.joints:
        if joint.startswith("left_"):
            kp = _set(kp, slice(None), joint, 0.5)
    side, cue = near_side(kp)
    assert cue == "2d-scores" and (side == RIGHT).all()
    confidence = label_confidence(kp, rule=ConfidenceRule(far_side_factor=0.6))
    np.testing.assert_allclose(confidence.joint("left_knee"), 0.3)
    np.testing.assert_allclose(confidence.joint("right_knee"), 0.9)


def test_track_gaps_are_zero_and_interpolated_boxes_scaled():
    kp = _keypoints(length=20)
    boxes = np.tile([10.0, 10.0, 200.0, 400.0], (20, 1))
    boxes[5:8] = np.nan
    interpolated = np.zeros(20, dtype=bool)
    interpolated[10:13] = True
    track = BoxTrack(boxes, np.where(interpolated, 0.0, 0.8), kp.times, kp.image_size, interpolated=interpolated)
    confidence = label_confidence(kp, track=track, rule=ConfidenceRule(interpolated_factor=0.5))
    knee = confidence.column("right_knee_flexion")
    assert (knee[5:8] == 0.0).all()
    np.testing.assert_allclose(knee[10:13], 0.45)
    np.testing.assert_allclose(knee[:5], 0.9)


def test_merged_leg_frames_scale_the_distal_leg_joints_down():
    """Frames where the 2D model put both legs' labels on one leg (leg_identity's ``merged`` report): the
    knees and ankles of both legs count for ``merged_factor``, hips (and so the pelvis) do not."""
    kp = _keypoints(length=20)
    merged = np.zeros(20, dtype=bool)
    merged[4:7] = True
    confidence = label_confidence(kp, merged=merged, rule=ConfidenceRule(merged_factor=0.25))
    for joint in ("left_knee", "right_knee", "left_ankle", "right_ankle"):
        np.testing.assert_allclose(confidence.joint(joint)[4:7], 0.9 * 0.25)
        np.testing.assert_allclose(confidence.joint(joint)[~merged], 0.9)
    np.testing.assert_allclose(confidence.joint("left_hip"), 0.9)
    np.testing.assert_allclose(confidence.column("left_knee_flexion")[4:7], 0.225)
    with pytest.raises(ValidationError, match="merged: expected 20 frame flags"):
        label_confidence(kp, merged=merged[:5])


def test_spread_takes_the_window_minimum():
    kp = _set(_keypoints(length=30, score=0.9), [15], "right_knee", 0.2)
    spread = label_confidence(kp, rule=ConfidenceRule(spread_s=0.2, swap_factor=1.0)).column("right_knee_flexion")
    assert (spread[12:19] == 0.2).all() and spread[10] == 0.9 and spread[20] == 0.9  # 0.2 s = 7 frames at 30 fps


def test_an_extractor_may_declare_its_own_dependencies():
    class KneeOnly:
        angle_joints = {"knee": ("left_hip", ("left_knee", "right_knee"), "left_ankle")}

    assert angle_dependencies() == dict(DEFAULT_ANGLE_JOINTS)
    weak_hip = _set(_keypoints(), slice(None), "left_hip", 0.4)
    confidence = label_confidence(weak_hip, extractor=KneeOnly(), rule=ConfidenceRule(far_side_factor=1.0))
    assert confidence.columns == ("knee",) and confidence.dependencies["knee"] == (
        "left_hip",
        "left_knee",
        "left_ankle",
    )
    np.testing.assert_allclose(confidence.column("knee"), 0.4)
    with pytest.raises(ValidationError, match=r"no joint dependencies for angle column\(s\) \['hip'\] in KneeOnly"):
        label_confidence(_keypoints(), extractor=KneeOnly(), columns=("hip",))


def test_a_layout_lacking_a_dependency_is_named():
    from hipkin_core.layouts import KeypointLayout

    legs = KeypointLayout("legs", ("left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle"))
    kp = Keypoints2D(np.ones((5, 6, 3)), legs, fps=30.0, image_size=(100, 100))
    with pytest.raises(
        ValidationError, match=r"'left_hip_flexion' depends on pelvis, spine\|thorax.*'legs'.*spine\|thorax"
    ):
        label_confidence(kp)
    knees = label_confidence(kp, columns=("left_knee_flexion", "right_knee_flexion"))
    assert knees.values.shape == (5, 2)


def test_apply_masks_low_samples_and_at_takes_the_lower_neighbour():
    kp = _set(_keypoints(length=10), [4], "left_knee", 0.1)
    confidence = label_confidence(kp, rule=ConfidenceRule(threshold=0.4, swap_factor=1.0))
    angles = JointAngles(np.full((10, 4), 20.0), kp.times, columns=ANGLE_NAMES[::-1])
    masked = confidence.apply(angles)
    uses_left_knee = [masked.columns.index("left_knee_flexion"), masked.columns.index("left_hip_flexion")]
    assert np.isnan(masked.values[4, uses_left_knee]).all()
    assert np.isfinite(np.delete(masked.values, uses_left_knee, 1)).all()
    assert np.isfinite(np.delete(masked.values, 4, 0)).all()
    times = kp.times
    between = confidence.at(np.array([times[3] + 0.01, times[5] + 0.01, times[0] - 1.0, times[-1] + 1.0]))
    column = confidence.columns.index("left_knee_flexion")
    np.testing.assert_allclose(between[:, column], [0.1, 0.9, 0.0, 0.0])
    np.testing.assert_allclose(confidence.at(times - 0.5, offset_s=-0.5), confidence.values)
    with pytest.raises(ValidationError, match="expected the same frames"):
        confidence.apply(angles.replace(times=angles.times + 1.0))


def test_mismatched_frames_and_no_keypoints_are_refused():
    kp = _keypoints(length=10)
    with pytest.raises(ValidationError, match="give keypoints2d or keypoints3d"):
        label_confidence()
    short = BoxTrack(np.ones((5, 4)), np.ones(5), kp.times[:5], kp.image_size)
    with pytest.raises(ValidationError, match=r"label_confidence.track: 5 frames .* expected the keypoints' 10 frames"):
        label_confidence(kp, track=short)


def test_summary_is_json_ready():
    summary = label_confidence(_keypoints()).summary()
    assert json.loads(json.dumps(summary)) == summary
    assert set(summary["columns"]) == set(ANGLE_NAMES) and summary["rule"]["threshold"] == 0.2


def test_a_labelling_run_uses_its_lifted_depth_and_a_3d_only_chain_its_3d_scores(trial):
    from hipkin_core.label_confidence import video_label_confidence
    from hipkin_core.labelling import VideoLabels

    camera, keypoints, extractor, _ = _side_view(trial, "left-side", 0)
    lifted = simulate_keypoints3d(trial.motion, camera, error_model_for_view("left-side"), fps=30.0, rng=0)
    angles = extractor.extract(keypoints)
    boxes = np.tile([0.0, 0.0, 10.0, 10.0], (len(keypoints), 1))
    track = BoxTrack(boxes, np.ones(len(boxes)), keypoints.times, keypoints.image_size)
    run = VideoLabels(angles, angles, track, keypoints, lifted)
    confidence = video_label_confidence(run)
    assert confidence.side_cue == "3d-depth" and (confidence.near_side == LEFT).mean() > 0.95
    assert confidence.columns == angles.columns
    only_3d = video_label_confidence(VideoLabels(angles, angles, track, None, lifted))
    assert only_3d.side_cue == "3d-depth" and "pelvis" in only_3d.joints  # h36m17 has its own pelvis
    assert only_3d.column("right_knee_flexion").mean() < 0.5 * only_3d.column("left_knee_flexion").mean()
    with pytest.raises(ValidationError, match="expected VideoLabels, found JointAngles"):
        video_label_confidence(angles)
