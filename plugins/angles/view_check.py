"""Is a single camera side-on? The cue ``sagittal-2d`` checks before it takes the image plane for the
sagittal plane.

Seen from the side, a person's shoulders (and hips) nearly overlap in the image; seen from the front they
are about 0.9 of the trunk's length apart. The cue is the median over the trial of the 2D shoulder
width over the 2D trunk length (mid-shoulder to mid-hip), on frames where all four joints are
confident: it grows as about 0.9 × sin(angle from side-on). ``benchmarks/view_angle.py`` measures it
and the angle error per camera azimuth on the simulator (benchmarks/RESULTS.md): side-on 0.11 (the
near and far shoulders a little apart in perspective), 0.46 at 30° from side-on, where the view alone
puts the hip and knee angles off by about 3° RMS (6° at 45°, 24° from the front).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hipkin_core.containers import Keypoints2D

#: Above this cue the view is reported as not side-on: 30° or more from side-on (measured, above).
MAX_SIDE_ON_CUE = 0.45
#: The cue of a view from the front (the simulator's body proportions: 0.90).
FRONT_CUE = 0.9
#: Fewer frames with all four joints than this give no verdict.
MIN_FRAMES = 10
JOINTS = ("left_shoulder", "right_shoulder", "left_hip", "right_hip")


class ViewAngleWarning(UserWarning):
    """A single view that does not look side-on, given to an extractor that assumes one."""


@dataclass(frozen=True)
class ViewCue:
    """``shoulder_ratio``/``hip_ratio``: medians of the 2D shoulder/hip width over the 2D trunk length
    (NaN when unknown); ``frames``: the frames they come from."""

    shoulder_ratio: float
    hip_ratio: float
    frames: int

    @property
    def side_on(self) -> bool | None:
        """Whether the view looks side-on; None when too few frames show the four joints."""
        if self.frames < MIN_FRAMES or not np.isfinite(self.shoulder_ratio):
            return None
        return self.shoulder_ratio <= MAX_SIDE_ON_CUE

    @property
    def degrees_from_side_on(self) -> float:
        """The angle from side-on this cue reads as (0: side-on, 90: from the front or back)."""
        return float(np.degrees(np.arcsin(np.clip(self.shoulder_ratio / FRONT_CUE, 0.0, 1.0))))

    def describe(self) -> str:
        return (
            f"shoulder width {self.shoulder_ratio:.2f} and hip width {self.hip_ratio:.2f} of the trunk length, "
            f"median of {self.frames} frames; side-on up to {MAX_SIDE_ON_CUE:g}, from the front about {FRONT_CUE:g}"
        )


def view_cue(keypoints: Keypoints2D, min_score: float = 0.3) -> ViewCue:
    """The view cue of ``keypoints`` (joints below ``min_score`` count as missing); NaN ratios and no
    frames where the layout lacks shoulders or hips."""
    layout = keypoints.layout
    if not layout.has(*JOINTS):
        return ViewCue(float("nan"), float("nan"), 0)
    xy = np.where((keypoints.scores >= min_score)[..., None], keypoints.xy, np.nan)
    left_shoulder, right_shoulder, left_hip, right_hip = (xy[:, layout.index(name)] for name in JOINTS)
    trunk = np.linalg.norm((left_shoulder + right_shoulder) / 2 - (left_hip + right_hip) / 2, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        shoulders = np.linalg.norm(left_shoulder - right_shoulder, axis=1) / trunk
        hips = np.linalg.norm(left_hip - right_hip, axis=1) / trunk
    seen = np.isfinite(shoulders) & np.isfinite(hips) & (trunk > 0)
    if not seen.any():
        return ViewCue(float("nan"), float("nan"), 0)
    return ViewCue(float(np.median(shoulders[seen])), float(np.median(hips[seen])), int(seen.sum()))


__all__ = ["FRONT_CUE", "MAX_SIDE_ON_CUE", "ViewAngleWarning", "ViewCue", "view_cue"]
