"""Where BlazePose's own leg labels cannot be trusted, and its world legs dropped there.

BlazePose gives its image and world landmarks from one run, with one left/right labelling of the legs.
In a side view it confuses the legs as they cross: in some frames its image landmarks call the near
leg "right" (hipkin's leg-identity step, run on them, exchanges the labels back), and in some it puts
both legs' labels on one leg ("merged"). Its world landmarks in those frames are not the image
landmarks' labelling exchanged: on the Sports2D sample clip, in the frames where the image legs were
exchanged, the world knees were both mid-way (27° and 33° while the near leg swung at about 70°), or
already right where exchanging them would make them wrong. So no exchange repairs them; the frames are
*unreliable*, and :func:`drop_lower_legs` removes the world landmarks below the hips there (NaN, score
0): a missing label, which the masked loss skips, rather than a false swing peak.

The frames are found with the core's own leg-identity step (:func:`hipkin_core.leg_identity.correct_leg_identity`,
default settings: continuity exchanges, and legs within 0.1 leg lengths as merged) run on BlazePose's
image landmarks of the same run — the same frames the labelling driver reports for a chain whose
``pose2d`` is ``blazepose``. The hips stay (the origin lies between them, and the body axes are a
median over the trial); hip flexion still loses those frames, since it needs the knee.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from hipkin_core.containers import Keypoints2D
from hipkin_core.layouts import KeypointLayout
from hipkin_core.leg_identity import LegIdentityConfig, LegSwapRun, correct_leg_identity, leg_pairs


@dataclass(frozen=True)
class UnreliableLegs:
    """Per frame (T,): ``exchanged`` — the image landmarks' legs were exchanged by continuity;
    ``merged`` — both legs' labels lay on one leg."""

    exchanged: np.ndarray
    merged: np.ndarray

    @property
    def frames(self) -> np.ndarray:
        """Frames whose leg labels are unreliable (exchanged or merged)."""
        return self.exchanged | self.merged

    def describe(self, times: np.ndarray, shown: int = 6) -> str:
        """``"5 frames (exchanged 3, merged 2): 3.500–3.533 s, …"``."""
        runs = _runs(self.frames)
        spans = ", ".join(f"{times[a]:.3f}–{times[b]:.3f} s" for a, b in runs[:shown])
        more = f" and {len(runs) - shown} more" if len(runs) > shown else ""
        return (
            f"{int(self.frames.sum())} frames (exchanged {int(self.exchanged.sum())}, merged "
            f"{int(self.merged.sum())}): {spans}{more}"
        )


def _mask(runs: tuple[LegSwapRun, ...], length: int) -> np.ndarray:
    mask = np.zeros(length, dtype=bool)
    for run in runs:
        mask[run.start_frame : run.stop_frame + 1] = True
    return mask


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2])]


def unreliable_legs(image: Keypoints2D, config: LegIdentityConfig | None = None) -> UnreliableLegs:
    """The frames where the leg labels of ``image`` (one model's landmarks, as the model labelled them)
    are unreliable: exchanged by the core's continuity step, or merged (see the module docstring)."""
    _, report = correct_leg_identity(image, config or LegIdentityConfig())
    return UnreliableLegs(_mask(report.swapped, len(image)), _mask(report.merged, len(image)))


def lower_leg_joints(layout: KeypointLayout) -> list[int]:
    """Indices of the left and right leg joints below the hips (knee, ankle, heel, foot …) of ``layout``."""
    return [index for base, left, right in leg_pairs(layout) if base != "hip" for index in (left, right)]


def bridge_short_gaps(times: np.ndarray, values: np.ndarray, longest_s: float = 0.1) -> np.ndarray:
    """A copy of the series ``values`` (T,) with each interior gap of at most ``longest_s`` (from the last
    sample before it to the first after it) filled linearly; longer gaps and gaps at the ends stay NaN.
    For a reader that needs a continuous curve (e.g. peak finding) across the 1-2-frame gaps
    :func:`drop_lower_legs` leaves; the labels themselves keep their gaps."""
    out, missing = np.array(values, dtype=np.float64), ~np.isfinite(values)
    for start, stop in _runs(missing):
        before, after = start - 1, stop + 1
        if before >= 0 and after < len(out) and times[after] - times[before] <= longest_s + 1e-6:
            out[start:after] = np.interp(times[start:after], times[[before, after]], out[[before, after]])
    return out


def drop_lower_legs(
    positions: np.ndarray, scores: np.ndarray, layout: KeypointLayout, frames: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Copies of (T, K, 3) ``positions`` and (T, K) ``scores`` with both legs below the hips set to NaN
    and score 0 in ``frames`` (bool, (T,))."""
    positions, scores = positions.copy(), scores.copy()
    rows, joints = np.flatnonzero(frames), np.array(lower_leg_joints(layout), dtype=np.intp)
    positions[np.ix_(rows, joints)] = np.nan
    scores[np.ix_(rows, joints)] = 0.0
    return positions, scores


__all__ = ["UnreliableLegs", "bridge_short_gaps", "drop_lower_legs", "lower_leg_joints", "unreliable_legs"]
