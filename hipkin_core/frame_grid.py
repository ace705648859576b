"""A video's frame times against its nominal uniform grid: dropped frames and uneven steps, for the filters.

The built-in filters are defined for uniformly sampled data (:mod:`hipkin_core.gaps` refuses steps more
than 10 % apart), but a real video drops a frame now and then, and a phone records at a variable rate.
:func:`frame_timing` places each frame on the grid of the **nominal step** (the median step, refined as
the mean of the steps within 10 % of it) by its position ``p`` in steps from the first frame:

* a step within 10 % of a whole multiple ``k`` of the nominal step advances ``p`` by exactly ``k``: the
  ``k - 1`` grid rows in between are gaps (NaN), which the filters respect (each run filtered alone);
* any other step (e.g. 1.4 steps) advances ``p`` by its own length, and the grid values between such
  frames are interpolated linearly — across less than two nominal steps; a longer uneven step is a gap.

:func:`filter_on_grid` filters angles on that grid and reads the result back **at the frames' own time
stamps**, so the labels keep one row per video frame (what the track, the keypoints, the overlay and the
CSV's ``subject`` column are indexed by): a frame on a grid row takes its value; a frame between two
finite rows is interpolated; a frame the grid cannot reach (e.g. the first of a run after an uneven gap)
keeps its unfiltered angle, as the filters keep runs too short to filter. On uniform times (every step
within 10 % of the nominal one) nothing changes: the filter sees the frames as they are.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hipkin_core.containers import JointAngles
from hipkin_core.errors import ValidationError
from hipkin_core.gaps import STEP_TOLERANCE

#: An uneven step (not a whole multiple of the nominal step) is interpolated across when shorter than
#: this many nominal steps; a longer one is a gap.
MAX_INTERPOLATED_STEPS = 2.0
_EXACT = 1e-6  # positions closer than this (in steps) to a grid row are on it


@dataclass(frozen=True)
class FrameTiming:
    """Where each frame lies on the nominal grid: ``positions`` (T,) in nominal steps from the first frame."""

    times: np.ndarray
    nominal_step_s: float
    positions: np.ndarray
    dropped_steps: int  # steps of a whole multiple k >= 2 of the nominal step
    rows_inserted: int  # the grid rows those steps leave empty: sum of k - 1
    uneven_steps: int  # steps that are no whole multiple (their frames are interpolated onto the grid)

    @property
    def uniform(self) -> bool:
        """Every step is within 10 % of the nominal one: the frames are the grid."""
        return self.dropped_steps == 0 and self.uneven_steps == 0

    @property
    def grid_times(self) -> np.ndarray:
        rows = int(np.floor(self.positions[-1] + _EXACT)) + 1 if self.positions.size else 0
        return float(self.times[0]) + self.nominal_step_s * np.arange(rows) if rows else np.zeros(0)

    def describe(self) -> str:
        """One line for a warning: the steps found and what the filter does about them."""
        steps = np.diff(self.times)
        parts = [
            f"variable frame rate (frame steps {steps.min() * 1e3:.1f}–{steps.max() * 1e3:.1f} ms around a nominal "
            f"{self.nominal_step_s * 1e3:.1f} ms, {1.0 / self.nominal_step_s:.3g} fps)"
        ]
        if self.dropped_steps:
            gaps = f"{self.dropped_steps} gap{'s' if self.dropped_steps != 1 else ''}"
            parts.append(f"frames dropped: {self.rows_inserted} ({gaps})")
        if self.uneven_steps:
            parts.append(f"uneven steps: {self.uneven_steps}")
        return (
            "; ".join(parts) + "; the labels keep each frame's own time stamp, a filter runs on the nominal grid "
            "(dropped frames are gaps, uneven frames interpolated; see provenance frame_timing)"
        )

    def record(self) -> dict[str, Any]:
        """What the provenance keeps (``frame_timing``)."""
        steps = np.diff(self.times)
        return {
            "uniform": self.uniform,
            "nominal_step_s": round(self.nominal_step_s, 9),
            "nominal_fps": round(1.0 / self.nominal_step_s, 6),
            "frames": int(self.times.size),
            "step_min_s": round(float(steps.min()), 9),
            "step_max_s": round(float(steps.max()), 9),
            "dropped_steps": self.dropped_steps,
            "rows_inserted": self.rows_inserted,
            "uneven_steps": self.uneven_steps,
            "labels_on": "the video's own frame times",
        }


def frame_timing(times: np.ndarray, owner: str = "frame times") -> FrameTiming | None:
    """The frames of ``times`` (strictly increasing seconds) on their nominal grid; None for < 2 frames."""
    times = np.asarray(times, dtype=np.float64)
    if times.ndim != 1 or not np.isfinite(times).all() or (np.diff(times) <= 0).any():
        raise ValidationError(f"{owner}: expected finite, strictly increasing time stamps")
    if times.size < 2:
        return None
    steps = np.diff(times)
    median = float(np.median(steps))
    near = steps[np.abs(steps - median) <= STEP_TOLERANCE * median]
    nominal = float(near.mean())
    ratio = steps / nominal
    whole = np.round(ratio)
    snapped = (whole >= 1) & (np.abs(ratio - whole) <= STEP_TOLERANCE)
    advance = np.where(snapped, whole, ratio)
    positions = np.concatenate([[0.0], np.cumsum(advance)])
    dropped = snapped & (whole >= 2)
    return FrameTiming(
        times=times,
        nominal_step_s=nominal,
        positions=positions,
        dropped_steps=int(dropped.sum()),
        rows_inserted=int((whole[dropped] - 1).sum()),
        uneven_steps=int((~snapped).sum()),
    )


def to_grid(timing: FrameTiming, values: np.ndarray) -> np.ndarray:
    """``values`` (T, D) of the frames → (G, D) on the grid rows (module docstring); NaN where no frame reaches."""
    positions = timing.positions
    rows = np.arange(timing.grid_times.size, dtype=np.float64)
    out = np.full((rows.size, values.shape[1]), np.nan)
    after = np.clip(np.searchsorted(positions, rows - _EXACT), 0, positions.size - 1)  # first frame at/after a row
    on_row = np.abs(positions[after] - rows) <= _EXACT
    out[on_row] = values[after[on_row]]
    between = ~on_row & (after > 0)
    left, right = after[between] - 1, after[between]
    span = positions[right] - positions[left]
    weight = ((rows[between] - positions[left]) / span)[:, None]
    blended = (1.0 - weight) * values[left] + weight * values[right]  # NaN where either frame is a gap
    blended[span >= MAX_INTERPOLATED_STEPS] = np.nan
    out[between] = blended
    return out


def from_grid(timing: FrameTiming, grid: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Grid values (G, D) back at the frames (T, D); ``frames``: the frames' own (unfiltered) values, kept
    where the grid cannot reach a frame and where it is NaN while the frame is not."""
    positions = timing.positions
    below = np.floor(positions + _EXACT).astype(int)
    weight = positions - below
    on_row = np.abs(weight) <= _EXACT
    above = below + 1
    reachable = on_row | (above < grid.shape[0])
    blended = np.full(frames.shape, np.nan)
    blended[on_row] = grid[below[on_row]]
    inner = ~on_row & reachable
    share = weight[inner][:, None]
    blended[inner] = (1.0 - share) * grid[below[inner]] + share * grid[above[inner]]
    return np.where(np.isfinite(blended) | ~np.isfinite(frames), blended, frames)


def filter_on_grid(apply: Any, angles: JointAngles, timing: FrameTiming | None) -> JointAngles:
    """``apply(angles)`` (a :class:`~hipkin_core.stages.Filter`'s ``apply``) on the nominal grid of
    ``timing``, read back at the frames' own times; the frames as they are when their times are uniform."""
    if timing is None or timing.uniform:
        return apply(angles)
    grid = angles.replace(values=to_grid(timing, np.asarray(angles.values)), times=timing.grid_times, warmup=None)
    filtered = apply(grid)
    return angles.replace(values=from_grid(timing, np.asarray(filtered.values), np.asarray(angles.values)))


__all__ = ["MAX_INTERPOLATED_STEPS", "FrameTiming", "filter_on_grid", "frame_timing", "from_grid", "to_grid"]
