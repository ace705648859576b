"""BlazePose on the real sample clip, through hipkin's labelling driver (integration: ~30 s of CPU, 40-90 s
on a shared 2-core machine).

../shared/data/sports2d_demo.mp4: 1768x994, 30 fps, a woman walking right to left across a side view
while a man stands on a utility box. Labelled from 1.4 s to 6.9 s (frames 42-206, while she is in
view) with detector ``yolov8-onnx`` (YOLO11n-pose) → tracker ``iou`` (``select="moving"``) →
``blazepose`` (2D) + ``blazepose-3d`` (world landmarks) → ``sagittal`` → ``savgol`` 0.3 s.

The walking criteria of hipkin's real-clip tests (knee peaks of 40-75 deg per stride, left and right
alternating half a stride apart) are asserted as they are, on the labels as the chain gives them, with
one rule for the labels' gaps: an interior gap of at most 0.1 s is bridged linearly before peaks are
found (longer gaps and the ends count as troughs, never as peaks).

``blazepose-3d`` drops the world legs below the hips in the frames where BlazePose's own leg labels are
unreliable (its image legs exchanged by continuity, or merged: 12 frames here, in runs of 1-2 frames;
:mod:`hipkin_blazepose.legs`). Before that, those frames added knee peaks between the strides (a peak
period of 0.67 s); now the peak period is the 1.20 s stride and left and right swing peaks alternate
half a stride apart (phases 0.47, 0.36, 0.47, 0.64 of the right knee's cycle) except at the end, where
the walker leaves the frame (her box cut by the image border) and both knees peak together at 6.47 s.
That alternation is not robust to the crop: with the crop's margin at 1.5 or 2.0 instead of 1.25, peaks
between the strides come back in frames the rule does not flag (README).
The peak heights are still not within 40-75 deg: the near (left) knee peaks at 75.7-83.4 deg in four
of its five swings, and the far (right) knee, hidden behind the near leg, at 37.6-62.3 deg (36.0 as she
leaves). Both are BlazePose's world landmarks as they are: the near knee is more flexed than in its own
image landmarks throughout (never below about 20 deg in stance, 5-7 deg in the image landmarks), the far
one less (README, "Which knee angle"). Those two tests stay strict expected failures with the numbers.
What is walking-like is asserted too: the hips alternate once per 1.2 s stride, the knees are out of
phase (they agree half a stride apart, not at the same time), and the dropped frames are exactly the
ones the driver's leg-identity step reports for the 2D landmarks.
"""

from __future__ import annotations

import numpy as np
import pytest
from hipkin_core.labelling import LabellingChain, LabellingConfig
from hipkin_core.video import VideoFile
from scipy.signal import find_peaks

from hipkin_blazepose.legs import bridge_short_gaps

pytest.importorskip("mediapipe", reason="hipkin-blazepose's stages need mediapipe (pip install hipkin-blazepose)")
pytestmark = pytest.mark.integration

START_S, STOP_S = 1.4, 6.9
FIRST_FRAME = 42  # round(START_S * 30)
BRIDGE_S = 0.1  # 3 frame steps at 30 fps
MEASURED = "measured on the sample clip, 1.4-6.9 s (tests/test_sample_clip.py docstring, README)"


@pytest.fixture(scope="module")
def labels(sample_video, detector_onnx):
    config = LabellingConfig.model_validate(
        {
            "detector": {"name": "yolov8-onnx", "params": {"weights": str(detector_onnx), "threads": 1}},
            "tracker": {"name": "iou", "params": {"select": "moving"}},
            "pose2d": "blazepose",
            "pose3d": "blazepose-3d",
            "angles": "sagittal",
            "filter": {"name": "savgol", "params": {"window_s": 0.3}},
        }
    )
    return LabellingChain.from_config(config).run(VideoFile(sample_video, start_s=START_S, stop_s=STOP_S))


def knee(labels, side):
    return labels.angles.times, labels.angles.values[:, labels.angles.columns.index(f"{side}_knee_flexion")]


def stride_peaks(times, values):
    """Knee swing peaks as hipkin's real-clip tests find them: prominence 15 deg, at least 0.4 s apart; short
    interior gaps up to 0.1 s bridged first (the frames blazepose-3d drops are 1-2 frames long), longer ones and
    the ends are troughs, never peaks."""
    values = bridge_short_gaps(times, values, BRIDGE_S)
    filled = np.where(np.isfinite(values), values, np.nanmin(values))
    peaks, _ = find_peaks(filled, prominence=15.0, distance=int(0.4 / np.median(np.diff(times))))
    return times[peaks], values[peaks]


def test_the_tracked_box_is_the_walkers(labels, walker_boxes):
    track = labels.track
    checked = 0
    for frame, (x1, y1, x2, y2) in walker_boxes.items():
        index = frame - FIRST_FRAME
        if not 0 <= index < len(track):
            continue
        checked += 1
        assert track.found[index], f"frame {frame}: the walker is not tracked"
        cx, cy = (
            (track.boxes[index, 0] + track.boxes[index, 2]) / 2,
            (track.boxes[index, 1] + track.boxes[index, 3]) / 2,
        )
        assert x1 <= cx <= x2 and y1 <= cy <= y2, f"frame {frame}: tracked box {track.boxes[index]} is not the walker's"
    assert checked >= 8


def test_blazepose_follows_the_walker_in_the_crops(labels):
    """Wherever BlazePose finds a person in the crop, its mid-hip lies in the walker's box; it finds one in at
    least 90 % of the tracked frames (measured: 159 of 170 on the whole clip)."""
    track, keypoints = labels.track, labels.keypoints2d
    hips = keypoints.layout.track(keypoints.xy, "pelvis")
    found = np.isfinite(hips).all(axis=1)
    boxes = track.boxes
    inside = (
        (hips[:, 0] >= boxes[:, 0])
        & (hips[:, 0] <= boxes[:, 2])
        & (hips[:, 1] >= boxes[:, 1])
        & (hips[:, 1] <= boxes[:, 3])
    )
    assert not (found & ~inside).any(), f"landmarks off the walker's box in frames {np.flatnonzero(found & ~inside)}"
    assert found.sum() >= 0.9 * track.found.sum(), f"landmarks in {found.sum()} of {track.found.sum()} tracked frames"


def test_world_landmarks_are_metric_and_hip_centred(labels):
    poses = labels.keypoints3d
    assert poses.units == "m" and poses.root_relative and poses.layout.name == "blazepose33"
    found = np.isfinite(poses.joint("pelvis")).all(axis=1)
    assert found.sum() >= 0.9 * labels.track.found.sum()
    pelvis = poses.joint("pelvis")[found]
    assert np.abs(pelvis).max() < 0.01, "world landmarks are centred between the hips"
    for side in ("left", "right"):
        thigh = np.linalg.norm(poses.joint(f"{side}_knee") - poses.joint(f"{side}_hip"), axis=1)[found]
        shank = np.linalg.norm(poses.joint(f"{side}_ankle") - poses.joint(f"{side}_knee"), axis=1)[found]
        thigh, shank = np.nanmedian(thigh), np.nanmedian(shank)  # NaN: legs dropped as unreliable
        assert 0.3 <= thigh <= 0.55 and 0.3 <= shank <= 0.55, (thigh, shank)
    assert (poses.joint("head")[found, 1] < -0.4).all(), "camera axes: y is down, so the head is above the hips"


def test_the_world_legs_are_dropped_where_the_driver_found_blazeposes_leg_labels_unreliable(labels):
    """blazepose-3d runs the core's leg-identity step on BlazePose's own image landmarks: the frames it
    drops are the ones the driver reports for the chain's ``blazepose`` 2D — exchanged or merged — and
    only those (measured: 12 of 156 frames with landmarks, runs of 1-2 frames)."""
    report, poses = labels.leg_identity, labels.keypoints3d
    expected = np.zeros(len(poses), dtype=bool)
    for run in (*report.swapped, *report.merged):
        expected[run.start_frame : run.stop_frame + 1] = True
    found = np.isfinite(poses.joint("pelvis")).all(axis=1)
    legless = found & np.isnan(poses.joint("left_knee")).any(axis=1) & np.isnan(poses.joint("right_ankle")).any(axis=1)
    assert np.array_equal(legless, expected & found), (np.flatnonzero(legless), np.flatnonzero(expected))
    assert 1 <= legless.sum() <= 0.15 * found.sum(), f"{legless.sum()} of {found.sum()} frames dropped"


def angle(labels, name):
    return labels.angles.values[:, labels.angles.columns.index(name)]


def lagged_r(a, b, lag):
    x, y = (a[:-lag], b[lag:]) if lag > 0 else (a, b)
    both = np.isfinite(x) & np.isfinite(y)
    return float(np.corrcoef(x[both], y[both])[0, 1])


def stride_frames(labels):
    """The stride in frames: the largest autocorrelation of the left hip flexion between 0.8 and 1.6 s."""
    hip = angle(labels, "left_hip_flexion")
    return max(range(24, 49), key=lambda lag: lagged_r(hip, hip, lag))


def test_the_hips_alternate_once_per_stride(labels):
    """Hip flexion from the world landmarks: a 1.0-1.3 s stride, left and right in anti-phase (measured here:
    stride 1.20 s; hips r -0.66 at no lag, +0.89 at half a stride)."""
    stride = stride_frames(labels)
    assert 30 <= stride <= 39, f"stride {stride / 30:.2f} s"
    left, right = angle(labels, "left_hip_flexion"), angle(labels, "right_hip_flexion")
    at_zero, at_half = lagged_r(left, right, 0), lagged_r(left, right, stride // 2)
    assert at_zero < -0.4 and at_half > 0.7, f"hips r {at_zero:+.2f} at no lag, {at_half:+.2f} at half a stride"


def test_the_knees_are_out_of_phase(labels):
    """Left and right knee flexion agree better half a stride apart than at the same time (measured here: r
    -0.19 at no lag, +0.56 at half a stride; -0.10 and +0.55 before the unreliable legs were dropped; the
    default chain's knees are in phase on this clip: +0.84 at no lag, +0.77 at half a stride)."""
    stride = stride_frames(labels)
    left, right = angle(labels, "left_knee_flexion"), angle(labels, "right_knee_flexion")
    at_zero, at_half = lagged_r(left, right, 0), lagged_r(left, right, stride // 2)
    assert at_zero < 0.2 and at_half > at_zero + 0.3, f"knees r {at_zero:+.2f} at no lag, {at_half:+.2f} at half"


def test_both_knees_show_strides(labels):
    for side in ("left", "right"):
        assert len(stride_peaks(*knee(labels, side))[0]) >= 4, f"the {side} knee shows no strides"


@pytest.mark.xfail(
    strict=True,
    reason=f"knee peaks left (near) 63.6-83.4 deg, over 75 at 4 of 5 swings; right (far) 36.0-62.3 deg, {MEASURED}",
)
def test_knee_peaks_are_40_to_75_degrees_per_stride(labels):
    peaks = {side: stride_peaks(*knee(labels, side))[1] for side in ("left", "right")}
    shown = "; ".join(f"{side} knee peaks {np.round(values, 1).tolist()}" for side, values in peaks.items())
    assert all(((values >= 40) & (values <= 75)).all() for values in peaks.values()), shown


@pytest.mark.xfail(
    strict=True,
    reason=f"peak period 1.20 s, left peaks at phases 0.47 0.36 0.47 0.64 of the right's cycle, then 0.00 as the "
    f"walker leaves the frame, {MEASURED}",
)
def test_left_and_right_knees_alternate_half_a_cycle_apart(labels):
    left, _ = stride_peaks(*knee(labels, "left"))
    right, _ = stride_peaks(*knee(labels, "right"))
    period = np.median(np.concatenate([np.diff(left), np.diff(right)]))
    assert 0.8 <= period <= 1.6, f"stride period {period:.2f} s; a walking stride takes about 1.0-1.3 s"
    phases = np.array([((t - right[np.argmin(np.abs(right - t))]) / period) % 1.0 for t in left])
    assert (np.abs(phases - 0.5) <= 0.15).all(), f"left peaks at phases {np.round(phases, 2)} of the right's cycle"
