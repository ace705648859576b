"""Crossing repair: re-estimate the stance leg's knee and foot while the legs pass each other in a side view.

As the legs cross — every step — a 2D pose model sees one leg over the other and tends to draw the
hidden or the still leg on or towards the moving one (on the sample clip YOLO11n-pose draws the stance
leg's knee and ankle towards the swinging leg for a few frames, so the stance knee shows a false
flexion peak). A walker's stance leg has a strong prior there: its foot stands still on the ground
and its shank rotates about the ankle. :func:`repair_crossings` uses it:

1. **Crossings** are the frames where the two knees pass each other: the sign change of their
   difference along its principal direction (the walking direction in the image). Crossings closer
   than a window apart (knees jittering about each other) are merged into one.
2. **The window** is ``half_s`` seconds either side of the crossing; its two **anchor** frames are the
   frames just outside it, which the confusion has not reached.
3. **The stance leg** is the one whose ankle moved *backward* relative to the hips between the
   anchors, while the other moved forward: a planted foot falls behind the body as it walks on, the
   swinging one overtakes it — with a static camera or one that follows the walker alike. Forward is
   where the knees bend (the knee lies ahead of the hip–ankle midpoint). Decided only when clear — the
   two ankles moved opposite ways and the swinging one gained at least ``min_travel`` leg lengths on
   the other — else the window is left alone (standing, shuffling, knees jittering about each other).
4. **Re-estimated** inside the window: the stance leg's foot points (ankle, and heel, toes where the
   layout has them) linearly between the anchors (a planted foot), its knee by turning the shank
   about that ankle — the angle and length of ankle→knee interpolated between the anchors. The swing
   leg, the hips and everything else keep the model's keypoints, and so do the scores.

Windows with a missing anchor keypoint are skipped, and a layout without hips gets no repair. Every
repair is reported (:class:`CrossingRepair`: frames, times, side), never silent; the labelling chain
puts them in the provenance and the label confidence lowers the re-estimated joints
(``hipkin_core.label_confidence``).

Limits: it assumes walking seen from the side (a crossing is the swing knee passing the stance knee).
It cannot restore what the model lost on the *swinging* leg (e.g. a far-side swing knee drawn too
straight behind the near stance leg): that leg keeps the model's keypoints. The hidden-leg fill on
the angles (:mod:`hipkin_core.far_leg`) borrows the near leg's swing for it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hipkin_core.containers import Keypoints2D

SIDES = ("left", "right")


@dataclass(frozen=True)
class CrossingRepair:
    """Frames ``start_frame``..``stop_frame`` (inclusive) in which the ``side`` leg's knee and foot were
    re-estimated as the stance leg of a crossing."""

    start_frame: int
    stop_frame: int
    start_s: float
    stop_s: float
    side: str
    joints: tuple[str, ...] = ()

    @property
    def frames(self) -> int:
        return self.stop_frame - self.start_frame + 1

    def record(self) -> dict[str, Any]:
        return {
            "side": self.side,
            "joints": list(self.joints),
            "start_frame": self.start_frame,
            "stop_frame": self.stop_frame,
            "start_s": round(self.start_s, 6),
            "stop_s": round(self.stop_s, 6),
        }


def crossing_frames(keypoints: Keypoints2D, knees: tuple[int, int]) -> np.ndarray:
    """Frames ``t`` where the knees (indices ``(left, right)``) pass each other between ``t`` and ``t + 1``."""
    difference = keypoints.xy[:, knees[0]] - keypoints.xy[:, knees[1]]
    known = np.isfinite(difference).all(axis=1)
    if known.sum() < 3:
        return np.zeros(0, dtype=np.int64)
    direction = np.linalg.svd(difference[known], full_matrices=False)[2][0]
    along = np.full(len(difference), np.nan)
    along[known] = difference[known] @ direction
    sign = np.sign(along)
    return np.flatnonzero(np.isfinite(along[:-1]) & np.isfinite(along[1:]) & (sign[:-1] != sign[1:]))


def repair_crossings(
    keypoints: Keypoints2D,
    legs: list[tuple[str, int, int]],
    scale: float,
    *,
    half_s: float = 0.1,
    min_travel: float = 0.1,
) -> tuple[Keypoints2D, tuple[CrossingRepair, ...]]:
    """The keypoints with each crossing's stance knee and foot re-estimated (module docstring), and the
    repairs. ``legs``: ``(base name, left index, right index)`` of the leg joints (``hip``, ``knee``,
    ``ankle`` and any foot points); ``scale``: the leg length in pixels."""
    index = {base: (left, right) for base, left, right in legs}
    if not {"hip", "knee", "ankle"} <= set(index) or len(keypoints) < 3:
        return keypoints, ()
    knees, ankles = index["knee"], index["ankle"]
    feet = [pair for base, pair in index.items() if base not in ("hip", "knee")]
    times, xy = keypoints.times, keypoints.xy
    half = max(1, round(half_s / float(np.median(np.diff(times)))))
    axis, body = _walking_axis(xy, index), _mid_hip(xy, index["hip"])
    values = keypoints.values.copy()
    repairs = []
    for start, stop in _windows(crossing_frames(keypoints, knees), half, len(times)):
        before, after = start - 1, stop + 1
        travel = [
            float((xy[after, ankles[s]] - body[after] - xy[before, ankles[s]] + body[before]) @ axis) for s in (0, 1)
        ]
        side = int(np.argmin(travel))  # the stance leg: its foot fell behind the body
        if not (np.isfinite(travel).all() and travel[side] < 0 < travel[1 - side]):
            continue
        if travel[1 - side] - travel[side] < min_travel * scale:
            continue
        anchors = xy[[before, after]]
        if not np.isfinite(anchors[:, [knees[side]] + [pair[side] for pair in feet]]).all():
            continue
        _re_estimate(values, xy, times, (start, stop), side, knees, ankles, feet)
        joints = tuple(keypoints.layout.joints[j] for j in [knees[side]] + [pair[side] for pair in feet])
        repairs.append(CrossingRepair(start, stop, float(times[start]), float(times[stop]), SIDES[side], joints))
    repaired = Keypoints2D(
        values, keypoints.layout, fps=keypoints.fps, image_size=keypoints.image_size, times=keypoints.times
    )
    return repaired, tuple(repairs)


def _re_estimate(
    values: np.ndarray,
    xy: np.ndarray,
    times: np.ndarray,
    window: tuple[int, int],
    side: int,
    knees: tuple[int, int],
    ankles: tuple[int, int],
    feet: list[tuple[int, int]],
) -> None:
    """In ``values``, frames ``window`` (inclusive): the ``side`` leg's foot points linearly between the
    anchors (the frames either side), its knee turned about that ankle, the shank's angle and length
    linear between the anchors' (a cubic through the anchors' angular velocities was tried: those
    velocities are as noisy as the frames beside a crossing, and it did worse on the simulator and the
    sample clip)."""
    start, stop = window
    before, after = start - 1, stop + 1
    weight = (times[start : stop + 1] - times[before]) / (times[after] - times[before])
    for pair in feet:
        joint = pair[side]
        values[start : stop + 1, joint, :2] = np.outer(1 - weight, xy[before, joint]) + np.outer(
            weight, xy[after, joint]
        )
    knee, ankle = knees[side], ankles[side]
    shank = xy[[before, after], knee] - xy[[before, after], ankle]  # ankle → knee at the anchors
    angles = np.arctan2(shank[:, 1], shank[:, 0])
    turn = (angles[1] - angles[0] + np.pi) % (2 * np.pi) - np.pi  # the shorter way round
    angle = angles[0] + weight * turn
    lengths = np.linalg.norm(shank, axis=1)
    length = (1 - weight) * lengths[0] + weight * lengths[1]
    planted = values[start : stop + 1, ankle, :2]
    values[start : stop + 1, knee, :2] = planted + length[:, None] * np.stack([np.cos(angle), np.sin(angle)], 1)


def _mid_hip(xy: np.ndarray, hips: tuple[int, int]) -> np.ndarray:
    """(T, 2): the mean of the hips known in each frame (NaN where neither is)."""
    points = xy[:, list(hips)]
    known = np.isfinite(points).all(axis=-1)
    total = np.where(known[..., None], points, 0.0).sum(axis=1)
    count = known.sum(axis=1)[:, None]
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _walking_axis(xy: np.ndarray, index: dict[str, tuple[int, int]]) -> np.ndarray:
    """Unit vector of the walking direction in the image: the principal direction of the knees'
    difference, pointing where the knees bend (ahead of the hip–ankle midpoint)."""
    difference = xy[:, index["knee"][0]] - xy[:, index["knee"][1]]
    known = np.isfinite(difference).all(axis=1)
    if not known.any():
        return np.array([1.0, 0.0])
    axis = np.linalg.svd(difference[known], full_matrices=False)[2][0]
    sides = [0, 1]
    bend = (
        xy[:, [index["knee"][s] for s in sides]]
        - (xy[:, [index["hip"][s] for s in sides]] + xy[:, [index["ankle"][s] for s in sides]]) / 2
    )
    along = bend @ axis
    return -axis if np.isfinite(along).any() and float(np.nanmedian(along)) < 0 else axis


def repaired_joints(repairs: tuple[CrossingRepair, ...], keypoints: Keypoints2D) -> np.ndarray:
    """(T, J) bool: the joints of ``keypoints`` that :func:`repair_crossings` re-estimated, per repair."""
    mask = np.zeros(keypoints.values.shape[:2], dtype=bool)
    for repair in repairs:
        for joint in repair.joints:
            if keypoints.layout.has(joint):
                mask[repair.start_frame : repair.stop_frame + 1, keypoints.layout.index(joint)] = True
    return mask


def _windows(crossings: np.ndarray, half: int, count: int) -> list[tuple[int, int]]:
    """Frame ranges (inclusive) ``half`` frames either side of each crossing, overlapping ones merged, each
    with a frame before and after it inside the video."""
    windows: list[list[int]] = []
    for crossing in crossings:
        start, stop = int(crossing) - half + 1, int(crossing) + half
        if windows and start <= windows[-1][1] + 1:
            windows[-1][1] = stop
        else:
            windows.append([start, stop])
    return [(start, stop) for start, stop in windows if start >= 1 and stop <= count - 2]


__all__ = ["CrossingRepair", "crossing_frames", "repair_crossings", "repaired_joints"]
