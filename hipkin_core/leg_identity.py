"""Left/right leg identity by temporal continuity: undo a 2D pose model's leg swaps.

Pose models confuse the legs, above all in a side view where they overlap every step: in some frames
the leg they call "left" is the right one. Angles taken from such frames stitch the two real knees
together. :func:`correct_leg_identity` decides, per frame, whether to exchange the model's left and
right leg joints so that each leg's trajectory is continuous. It works on :class:`Keypoints2D` of any
layout by joint name (no model involved), so it runs after any 2D pose stage.

The decision (two hypotheses per frame: the model's labels, or the labels exchanged) is a Viterbi
path over the whole sequence that minimises

* a **continuity** cost: each leg's distal joints (knee, ankle and — where the layout has them —
  heel, toes, foot) against a constant-velocity prediction from the two frames before, in units of
  ``noise`` × the person's leg length (the median hip→knee→ankle length of the sequence), each term
  squared and capped at ``cap`` (so one bad keypoint cannot outweigh the rest). The second-order
  model handles the moments when the legs cross: the swing leg keeps moving forward fast while the
  stance foot stays still, so a prediction tells them apart where a nearest-position rule would not;
  frames where the legs overlap (their distal joints all within ``overlap`` leg lengths of each
  other) are left out and predicted across, because there the model often puts both labels on one
  leg, which would mislead the prediction; they are exchanged only inside an exchanged run;
* a **prior** for the model's labels: ``switch_cost`` for every frame whose labels are exchanged, so a
  correction is made only where continuity clearly asks for it, and the model's labels decide which
  leg is which overall (continuity alone cannot tell left from right).

A term with a missing (NaN) keypoint is left out (a constant-position term is used where only the
frame before is known), so frames without the subject break the chain and the prior decides there.

Hips: they are exchanged with their leg (the identity of a leg is the whole chain hip → knee → ankle
…, which is what a model that confuses the legs exchanges), but they do not enter the cost: in a side
view the two hips are nearly coincident and say nothing about which leg is which.

Every exchange is reported, never silent: :class:`LegIdentityReport` lists the runs of exchanged
frames with their times; the labelling chain puts it in the labels' provenance.

What it cannot fix — **merged legs**: a model may put *both* labels on one leg (on the sample clip,
YOLO11n-pose does so as the legs cross, every step: the stance leg's knee and ankle are drawn on or
towards the swinging leg for a few frames, so both knee curves show the swing peak). No exchange undoes
that. Frames whose legs' distal joints are all within ``merged`` leg lengths of each other — closer
than the legs of a walker come (0.115 leg lengths at the closest on the simulator's exact side
views; its noisy keypoints get there in about 0.5 % of frames) — are reported as ``merged`` runs,
but the keypoints are left as they are: interpolating the one leg across them was tried on the
sample clip and did not help (the pull starts frames before the legs coincide, and which leg to
replace is not clear from the keypoints).

**Crossing repair** (``crossing_repair=True``, off by default): after the exchanges, the stance leg's
knee and foot are re-estimated around each crossing of the knees from a planted-foot prior
(:mod:`hipkin_core.leg_crossing`; the stance leg is told by its foot falling back relative to the
hips), and each repair is reported (``LegIdentityReport.repaired``). Off by default: on the sample
clip it lowers the false stance peaks but meets none of the walking criteria, and it costs 0.6 deg of
knee RMSE on exact keypoints (docs/label.md). The labelling driver's hidden-leg fill
(:mod:`hipkin_core.far_leg`, on by default) does the stance leg's part on the angles instead, only
where they show the confusion, and also the far swinging leg's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from hipkin_core.containers import Keypoints2D
from hipkin_core.errors import ValidationError
from hipkin_core.layouts import KeypointLayout
from hipkin_core.leg_crossing import CrossingRepair, repair_crossings

LegIdentityMethod = Literal["continuity", "model"]

#: Base names (after ``left_``/``right_``) of the joints that belong to a leg.
_LEG_PARTS = ("hip", "knee", "ankle", "heel", "toe", "foot")


class LegIdentityConfig(BaseModel):
    """How leg identity is decided: ``continuity`` (:func:`correct_leg_identity`) or ``model`` (the 2D
    model's labels as they are)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    method: LegIdentityMethod = "continuity"
    noise: float = Field(
        default=0.08, gt=0, description="expected constant-velocity prediction error per frame, in leg lengths"
    )
    cap: float = Field(default=9.0, gt=0, description="largest squared normalised residual of one joint term")
    switch_cost: float = Field(default=2.0, ge=0, description="cost of each frame whose model labels are exchanged")
    overlap: float = Field(
        default=0.15,
        ge=0,
        description="legs closer than this (leg lengths; the largest left-right distance of their distal joints) "
        "overlap: such frames are left out of the cost and predicted across",
    )
    merged: float = Field(
        default=0.1,
        ge=0,
        description="legs closer than this (leg lengths) are reported as merged (both labels on one leg)",
    )
    crossing_repair: bool = Field(
        default=False,
        description="re-estimate the stance leg's knee and foot around each crossing of the legs "
        "(hipkin_core.leg_crossing)",
    )
    crossing_half_s: float = Field(
        default=0.1, gt=0, description="crossing repair: seconds either side of the knees passing each other"
    )
    crossing_min_travel: float = Field(
        default=0.1,
        ge=0,
        description="crossing repair: leg lengths the swinging foot must gain on the stance foot across the "
        "window, else the window is left alone",
    )


@dataclass(frozen=True)
class LegSwapRun:
    """Frames ``start_frame``..``stop_frame`` (inclusive): exchanged, or merged, in a :class:`LegIdentityReport`."""

    start_frame: int
    stop_frame: int
    start_s: float
    stop_s: float

    def record(self) -> dict[str, Any]:
        return {
            "start_frame": self.start_frame,
            "stop_frame": self.stop_frame,
            "start_s": round(self.start_s, 6),
            "stop_s": round(self.stop_s, 6),
        }


@dataclass(frozen=True)
class LegIdentityReport:
    """What :func:`correct_leg_identity` did: the method, its parameters, the runs of exchanged frames,
    and the runs of frames where the legs were merged (reported only: the keypoints are not changed)."""

    method: str
    params: dict[str, Any]
    swapped: tuple[LegSwapRun, ...] = ()
    joints: tuple[str, ...] = ()
    merged: tuple[LegSwapRun, ...] = ()
    repaired: tuple[CrossingRepair, ...] = ()

    @property
    def frames_swapped(self) -> int:
        return sum(run.stop_frame - run.start_frame + 1 for run in self.swapped)

    @property
    def frames_merged(self) -> int:
        return sum(run.stop_frame - run.start_frame + 1 for run in self.merged)

    @property
    def frames_repaired(self) -> int:
        return sum(repair.frames for repair in self.repaired)

    def record(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "params": dict(self.params),
            "joints_exchanged": list(self.joints),
            "frames_swapped": self.frames_swapped,
            "swaps": [run.record() for run in self.swapped],
            "frames_merged": self.frames_merged,
            "merged": [run.record() for run in self.merged],
            "frames_repaired": self.frames_repaired,
            "crossing_repairs": [repair.record() for repair in self.repaired],
        }


def leg_pairs(layout: KeypointLayout) -> list[tuple[str, int, int]]:
    """``(base name, left index, right index)`` of each leg joint the layout has on both sides."""
    pairs = []
    for name in layout.joints:
        if not name.startswith("left_"):
            continue
        base = name[len("left_") :]
        if any(part in base for part in _LEG_PARTS) and layout.has(f"right_{base}"):
            pairs.append((base, layout.index(name), layout.index(f"right_{base}")))
    return pairs


def swap_legs(keypoints: Keypoints2D, mask: np.ndarray) -> Keypoints2D:
    """``keypoints`` with every left/right leg joint pair (positions and scores) exchanged where ``mask``."""
    mask = np.asarray(mask, dtype=bool)
    values = keypoints.values.copy()
    for _, left, right in leg_pairs(keypoints.layout):
        values[mask, left], values[mask, right] = keypoints.values[mask, right], keypoints.values[mask, left]
    return Keypoints2D(
        values, keypoints.layout, fps=keypoints.fps, image_size=keypoints.image_size, times=keypoints.times
    )


def correct_leg_identity(
    keypoints: Keypoints2D, config: LegIdentityConfig | None = None
) -> tuple[Keypoints2D, LegIdentityReport]:
    """The keypoints with the model's leg labels exchanged where continuity asks for it, and the report.

    ``config.method == "model"`` returns the keypoints unchanged (reported as such). Needs the left and
    right knee and ankle by name; the hips, if the layout has them, give the leg length."""
    config = config or LegIdentityConfig()
    params = config.model_dump(exclude={"method"})
    pairs = leg_pairs(keypoints.layout)
    names = tuple(f"{side}_{base}" for base, _, _ in pairs for side in ("left", "right"))
    if config.method == "model":
        return keypoints, LegIdentityReport("model", {}, (), names)
    bases = {base for base, _, _ in pairs}
    if not {"knee", "ankle"} <= bases:
        raise ValidationError(
            f"leg identity: layout {keypoints.layout.name!r} lacks left_/right_ knee and ankle (it has leg "
            f"joints {sorted(bases) or 'none'}); use leg_identity = 'model'"
        )
    distal = [(left, right) for base, left, right in pairs if base != "hip"]
    scale = _leg_length(keypoints)
    xy = keypoints.xy
    apart = np.linalg.norm(xy[:, [lo for lo, _ in distal]] - xy[:, [ri for _, ri in distal]], axis=-1)
    known = np.isfinite(apart).any(axis=1)
    separation = np.full(len(keypoints), np.nan)  # NaN (no joint pair known): neither overlapping nor merged
    separation[known] = np.nanmax(apart[known], axis=1) / scale
    informative = ~(separation < config.overlap)  # unknown separation (no joints): the prior decides there
    swap = np.zeros(len(keypoints), dtype=bool)
    index = np.flatnonzero(informative)
    swap[index] = _viterbi(xy[index], keypoints.times[index], distal, config, scale)
    swap = _fill_overlaps(swap, informative)
    corrected = swap_legs(keypoints, swap)
    with np.errstate(invalid="ignore"):
        merged = separation < config.merged
    runs = _runs(merged, keypoints.times)
    repaired: tuple[CrossingRepair, ...] = ()
    if config.crossing_repair:
        corrected, repaired = repair_crossings(
            corrected, pairs, scale, half_s=config.crossing_half_s, min_travel=config.crossing_min_travel
        )
    swaps = _runs(swap, keypoints.times)
    return corrected, LegIdentityReport("continuity", params, swaps, names, runs, repaired)


def _leg_length(keypoints: Keypoints2D) -> float:
    """Median hip→knee→ankle length (pixels) over frames and sides; thigh ×2 without hips, 1 px if unknown."""
    layout, xy = keypoints.layout, keypoints.xy
    lengths = []
    for side in ("left", "right"):
        knee, ankle = xy[:, layout.index(f"{side}_knee")], xy[:, layout.index(f"{side}_ankle")]
        shank = np.linalg.norm(ankle - knee, axis=1)
        hip = f"{side}_hip"
        thigh = np.linalg.norm(knee - xy[:, layout.index(hip)], axis=1) if layout.has(hip) else shank
        lengths.append(thigh + shank)
    every = np.concatenate(lengths)
    value = float(np.nanmedian(every)) if np.isfinite(every).any() else np.nan
    return value if np.isfinite(value) and value > 0 else 1.0


def _fill_overlaps(swap: np.ndarray, informative: np.ndarray) -> np.ndarray:
    """Overlapping frames are exchanged only inside an exchanged run (both informative neighbours exchanged)."""
    index = np.flatnonzero(informative)
    out = swap.copy()
    if index.size == 0:
        return out
    for frame in np.flatnonzero(~informative):
        before, after = index[index < frame], index[index > frame]
        out[frame] = bool(before.size and after.size and swap[before[-1]] and swap[after[0]])
    return out


def _viterbi(
    xy: np.ndarray, times: np.ndarray, distal: list[tuple[int, int]], config: LegIdentityConfig, scale: float
) -> np.ndarray:
    """(T,) bool: the least-cost exchange decision per frame (second order: states are (s[t-1], s[t]))."""
    left = xy[:, [lo for lo, _ in distal]]
    right = xy[:, [ri for _, ri in distal]]
    legs = np.stack([np.stack([left, right], axis=1), np.stack([right, left], axis=1)])  # (2 hyp, T, 2 legs, J, 2)
    count = xy.shape[0]
    if count < 2:
        return np.zeros(count, dtype=bool)
    sigma2 = (config.noise * scale) ** 2

    def term(observed: np.ndarray, predicted: np.ndarray) -> np.ndarray:
        squared = np.sum((observed - predicted) ** 2, axis=-1) / sigma2
        return np.where(np.isfinite(squared), np.minimum(squared, config.cap), 0.0).sum(axis=(-1, -2))

    # first frame pair: constant position, cost[b, c] over frames 0 → 1
    first = np.array([[term(legs[c][1], legs[b][0]) for c in (0, 1)] for b in (0, 1)])
    # later frames: constant velocity where both frames before are known, else constant position
    ratio = ((times[2:] - times[1:-1]) / np.maximum(times[1:-1] - times[:-2], 1e-12))[:, None, None, None]
    cost = np.zeros((2, 2, 2, count - 2))
    for a in (0, 1):
        for b in (0, 1):
            before, last = legs[a][:-2], legs[b][1:-1]
            predicted = np.where(np.isfinite(before), last + (last - before) * ratio, last)
            for c in (0, 1):
                cost[a, b, c] = term(legs[c][2:], predicted)
    prior = np.array([0.0, config.switch_cost])
    total = first + prior[None, :] + prior[:, None]  # states (s0, s1)
    back = np.zeros((count, 2, 2), dtype=np.int8)
    for t in range(2, count):
        # new state (b, c) from (a, b): total[a, b] + cost[a, b, c]
        options = total[:, :, None] + cost[:, :, :, t - 2]  # (a, b, c)
        back[t] = np.argmin(options, axis=0)
        total = np.min(options, axis=0) + prior[None, :]
    b, c = (int(i) for i in np.unravel_index(int(np.argmin(total)), total.shape))
    path = np.zeros(count, dtype=bool)
    path[-1], path[-2] = bool(c), bool(b)
    for t in range(count - 1, 1, -1):
        a = int(back[t, b, c])
        path[t - 2] = bool(a)
        b, c = a, b
    return path


def _runs(mask: np.ndarray, times: np.ndarray) -> tuple[LegSwapRun, ...]:
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return tuple(LegSwapRun(int(s), int(e), float(times[s]), float(times[e])) for s, e in zip(starts, stops))


__all__ = [
    "LegIdentityConfig",
    "LegIdentityMethod",
    "LegIdentityReport",
    "LegSwapRun",
    "correct_leg_identity",
    "leg_pairs",
    "swap_legs",
]
