"""Per-joint label confidence: how far each vision label sample (and each joint behind it) can be trusted.

Vision labels are not equally good everywhere: a joint the pose model is unsure of, a frame where the
subject's box was interpolated across a gap, or the far-side leg in a single side view (hidden behind
the near one; on real side-view keypoints the far-side knee is markedly worse than the near-side one)
all give worse angles. :func:`label_confidence` turns those cues into a confidence in [0, 1] per frame,
for every joint an angle depends on and for every angle; :meth:`LabelConfidence.apply` masks the
samples below a threshold (NaN, so the adapter's masked loss skips them).

Rules (all parameters in :class:`ConfidenceRule`)
--------------------------------------------------
1. **Dependencies** — which joints an angle uses, by name. An extractor may declare them as a class
   attribute ``angle_joints`` (``{column: (joint or (alternatives...), ...)}``); otherwise
   :data:`DEFAULT_ANGLE_JOINTS` applies (the built-in extractors' segment model, see
   :mod:`hipkin_core.geometry`): hip flexion uses the trunk (``pelvis`` and ``spine``, or ``thorax``
   where there is no spine) and that side's hip and knee; knee flexion uses that side's hip, knee and
   ankle. Of alternatives, the first one the keypoints' layout provides is used (as the extractors do).
2. **Joint confidence** per frame = the joint's keypoint score (0 where its position is missing) ×
   ``far_side_factor`` if the joint is on the far side (rule 4) × the track factor (rule 3). A joint the
   layout derives (``coco17``'s pelvis = mean of the hips) takes the **mean** of its sources'
   confidences — its position is their mean, so its error is the mean of theirs — and 0 where any
   source is missing (its position is then missing too).
3. **Track** (a :class:`~hipkin_core.containers.BoxTrack` of the same frames): 0 where the subject was
   not found, × ``interpolated_factor`` where its box was interpolated across a gap, × ``cut_factor``
   where its box touches the image border (within ``cut_margin_px``): the frame cuts the person and
   the model guesses the parts outside (on the sample clip, as the walker leaves the picture, her
   cut-off front leg is drawn on the other one).
4. **Far side** (single view): per frame, which side of the body is nearer the camera —
   from the lifted 3D keypoints where a lifter ran (camera frame: the side whose sided joints have the
   smaller mean depth ``z``, by at least ``side_margin_m``), else from the 2D keypoint scores (the side
   whose sided joints have the higher mean score, by at least ``side_margin_score``: pose models score
   occluded joints lower). Both cues are smoothed by a centred running median over ``side_window_s``.
   Where neither side wins (a frontal view, or too little data) no joint is far. The sided joints are
   those present on both sides of the layout (``left_x`` and ``right_x``). A frame whose own cue
   (unsmoothed, from the sided joints the angles depend on: hips, knees, ankles) says the opposite
   of the smoothed near side suggests a left/right confusion of the pose model (it swapped the
   legs): all sided joints of that frame get × ``swap_factor``.
5. **Angle confidence** = the lowest confidence of the joints it depends on, then the lowest over a
   centred window of ``spread_s`` seconds (0: none), since a smoothing filter spreads one bad frame
   over its neighbours.
6. **Masking** (the rule of :meth:`LabelConfidence.apply`): a sample whose angle confidence is below
   ``threshold`` becomes NaN and its mask is False. With the defaults that drops what is likely
   wrong — missing joints, track gaps, suspected leg swaps, very low scores — and keeps the far side
   of a single view at a lower confidence (its error is larger but it is still a label; ``hipkin
   adapt`` picks only cycles whose four angles are all labelled). ``threshold=0.5`` drops the far side
   of a side view as well. Weighting samples instead is future work: the
   ``transfer`` adapter's loss takes a label mask, not sample weights; the confidence columns are kept
   in the session (:mod:`hipkin_core.label_sessions`) so a weighted loss can use them later.
7. **Leg identity** (:mod:`hipkin_core.leg_identity`): in frames reported as *merged* (both legs'
   labels on one leg) both legs' joints from the knee down get × ``merged_factor``; the joints the
   crossing repair re-estimated (the stance leg's knee and foot while the legs cross,
   :mod:`hipkin_core.leg_crossing`) get × ``repaired_factor`` — a prior's estimate, kept as a label at
   a lower confidence.
8. **Gait-prior fill** (:mod:`hipkin_core.far_leg`): the angle samples it re-estimated (the knee
   hidden at a crossing of the legs: the stance knee bridged, the far swing knee from the near leg)
   get × ``filled_factor`` — a prior's estimate, kept as a label at a lower confidence.

The defaults were checked on the simulator's side-view keypoints (``tests/test_label_confidence.py``;
20 s at 1 m/s, 30 fps, ``sagittal-2d`` against the same extractor on the exact keypoints; measured
over 24 trials, 2 walkers × left/right side view × 6 error seeds): the masked 1.7–3.5 % of samples
have 2.5–3.6× the angle RMSE of the kept ones (about 27–31° against 8.5–10.5°), the lowest third by
confidence 1.5–2.3× that of the highest third, and the far-side knee's mean confidence is about a
third of the near-side one's (0.27 against 0.82).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from hipkin_core.containers import BoxTrack, JointAngles, Keypoints2D, Keypoints3D
from hipkin_core.conventions import ANGLE_NAMES
from hipkin_core.errors import ValidationError
from hipkin_core.geometry import TRUNK_JOINTS
from hipkin_core.layouts import JointNeed, KeypointLayout, describe_needs
from hipkin_core.leg_crossing import repaired_joints

DEFAULT_ANGLE_JOINTS: Mapping[str, tuple[JointNeed, ...]] = MappingProxyType(
    {
        "left_hip_flexion": (*TRUNK_JOINTS, "left_hip", "left_knee"),
        "right_hip_flexion": (*TRUNK_JOINTS, "right_hip", "right_knee"),
        "left_knee_flexion": ("left_hip", "left_knee", "left_ankle"),
        "right_knee_flexion": ("right_hip", "right_knee", "right_ankle"),
    }
)
"""The joints each angle of the built-in extractors depends on, keyed by angle name."""

LEFT, RIGHT, UNKNOWN = 1, -1, 0
"""Values of :attr:`LabelConfidence.near_side`: which side is nearer the camera in a frame."""


def _factor(default: float, description: str) -> Any:
    """A multiplier in [0, 1] of :class:`ConfidenceRule`."""
    return Field(default=default, ge=0.0, le=1.0, description=description)


class ConfidenceRule(BaseModel):
    """The parameters of the confidence and masking rules (see the module docstring)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    far_side_factor: float = _factor(0.8, "confidence multiplier of far-side joints")
    interpolated_factor: float = _factor(0.5, "multiplier of interpolated boxes")
    cut_factor: float = _factor(
        0.5,
        "multiplier of every joint where the subject's box touches the image border (the frame cuts the person: "
        "the model guesses the parts outside)",
    )
    cut_margin_px: float = Field(default=1.0, ge=0.0, description="a box this close to the border touches it")
    side_window_s: float = Field(default=1.0, gt=0.0, description="running-median window of the near-side cue, seconds")
    side_margin_score: float = Field(default=0.05, ge=0.0, description="2D: mean score difference that decides a side")
    side_margin_m: float = Field(default=0.03, ge=0.0, description="3D: mean depth difference (m) that decides a side")
    swap_factor: float = _factor(0.2, "multiplier of sided joints where a frame contradicts the near side")
    merged_factor: float = _factor(
        0.2,
        "multiplier of both legs' distal joints (knee down) in frames where the 2D model put both legs' labels on "
        "one leg (hipkin_core.leg_identity reports them; they are not corrected)",
    )
    repaired_factor: float = _factor(
        0.5,
        "multiplier of the joints hipkin_core.leg_crossing re-estimated (the stance leg's knee and foot while the "
        "legs cross): a prior's estimate, not the model's",
    )
    filled_factor: float = _factor(
        0.5,
        "multiplier of the angle samples hipkin_core.far_leg re-estimated from a gait prior (the knee hidden at a "
        "crossing of the legs)",
    )
    spread_s: float = Field(default=0.0, ge=0.0, description="angle confidence = its minimum over this centred window")
    threshold: float = _factor(0.2, "samples below this confidence are masked")


def angle_dependencies(extractor: Any = None, columns: Sequence[str] | None = None) -> dict[str, tuple[JointNeed, ...]]:
    """The joints each angle column depends on: ``extractor.angle_joints`` where the extractor declares
    them, else :data:`DEFAULT_ANGLE_JOINTS`. ``columns`` default: the declared ones, or ANGLE_NAMES."""
    declared = getattr(extractor, "angle_joints", None)
    table: Mapping[str, tuple[JointNeed, ...]] = DEFAULT_ANGLE_JOINTS if declared is None else declared
    wanted = tuple(columns) if columns is not None else (tuple(table) if declared is not None else ANGLE_NAMES)
    missing = [c for c in wanted if c not in table]
    if missing:
        source = f"{type(extractor).__name__}.angle_joints" if declared is not None else "DEFAULT_ANGLE_JOINTS"
        raise ValidationError(
            f"label confidence: no joint dependencies for angle column(s) {missing} in {source} "
            f"(it has {', '.join(table) or 'none'}); declare them as angle_joints on the extractor"
        )
    return {c: tuple(table[c]) for c in wanted}


@dataclass(frozen=True, eq=False)
class LabelConfidence:
    """Confidence in [0, 1] of every label sample (``values``, (T, C), one column per angle) and of the
    joints behind them (``joint_values``, (T, J) for ``joints``), on the video's ``times``.

    ``near_side`` (T,) is :data:`LEFT`, :data:`RIGHT` or :data:`UNKNOWN` per frame; ``side_cue`` says
    what decided it (``"3d-depth"``, ``"2d-scores"`` or ``"none"``); ``dependencies`` the joints each
    column used (alternatives resolved); ``rule`` the parameters."""

    values: np.ndarray
    times: np.ndarray
    columns: tuple[str, ...]
    joints: tuple[str, ...]
    joint_values: np.ndarray
    near_side: np.ndarray
    side_cue: Literal["3d-depth", "2d-scores", "none"]
    dependencies: Mapping[str, tuple[str, ...]]
    rule: ConfidenceRule

    def __post_init__(self) -> None:
        shape = (len(self.times), len(self.columns))
        if self.values.shape != shape or self.joint_values.shape != (len(self.times), len(self.joints)):
            raise ValidationError(
                f"LabelConfidence: expected values {shape} and joint_values {(len(self.times), len(self.joints))}, "
                f"found {self.values.shape} and {self.joint_values.shape}"
            )
        for array in (self.values, self.joint_values, self.near_side, self.times):
            array.setflags(write=False)

    def __len__(self) -> int:
        return len(self.times)

    def column(self, name: str) -> np.ndarray:
        """(T,) confidence of one angle column."""
        return self.values[:, self._column_index(name)]

    def joint(self, name: str) -> np.ndarray:
        """(T,) confidence of one joint (by name, as listed in ``joints``)."""
        if name not in self.joints:
            raise ValidationError(f"LabelConfidence has no joint {name!r}; it has {', '.join(self.joints)}")
        return self.joint_values[:, self.joints.index(name)]

    def _column_index(self, name: str) -> int:
        if name not in self.columns:
            raise ValidationError(f"LabelConfidence has no column {name!r}; it has {', '.join(self.columns)}")
        return self.columns.index(name)

    def mask(self, threshold: float | None = None) -> np.ndarray:
        """(T, C) True where a sample is trusted (confidence >= ``threshold``, default the rule's)."""
        limit = self.rule.threshold if threshold is None else float(threshold)
        return self.values >= limit

    def apply(self, angles: JointAngles, threshold: float | None = None) -> JointAngles:
        """``angles`` (on these times, any column order) with the untrusted samples set to NaN."""
        self._check_same_clock(angles)
        keep = self.mask(threshold)
        values = np.array(angles.values, dtype=np.float64)
        for k, name in enumerate(angles.columns):
            values[~keep[:, self._column_index(name)], k] = np.nan
        return angles.replace(values=values)

    def for_angles(self, angles: JointAngles) -> np.ndarray:
        """(T, C) confidence in the column order of ``angles`` (on these times)."""
        self._check_same_clock(angles)
        return np.stack([self.column(name) for name in angles.columns], axis=1)

    def _check_same_clock(self, angles: JointAngles) -> None:
        if angles.times.shape != self.times.shape or not np.allclose(angles.times, self.times, rtol=0, atol=1e-9):
            raise ValidationError(
                f"LabelConfidence: the angles have {len(angles)} samples over "
                f"{_span(angles.times)}, the confidence {len(self)} over {_span(self.times)}; expected the same frames"
            )

    def at(self, times: np.ndarray, offset_s: float = 0.0) -> np.ndarray:
        """(T', C) confidence at other ``times`` (e.g. the IMU clock; ``offset_s`` is added to these
        times first): the lower of the two bracketing samples, 0 outside the video."""
        target = np.asarray(times, dtype=np.float64)
        source = self.times + float(offset_s)
        out = np.zeros((target.size, len(self.columns)))
        if len(source) == 0:
            return out
        hi = np.clip(np.searchsorted(source, target, side="left"), 0, len(source) - 1)
        lo = np.clip(hi - 1, 0, len(source) - 1)
        exact = np.isclose(source[hi], target, rtol=0, atol=1e-9)
        lo = np.where(exact, hi, lo)
        inside = (target >= source[0] - 1e-9) & (target <= source[-1] + 1e-9)
        lowest = np.minimum(self.values[lo], self.values[hi])
        out[inside] = lowest[inside]
        return out

    def summary(self, threshold: float | None = None) -> dict[str, Any]:
        """A JSON-ready record: the rule, the side cue and near side, per column the mean confidence and
        the fraction of samples masked."""
        keep = self.mask(threshold)
        near = {"left": int((self.near_side == LEFT).sum()), "right": int((self.near_side == RIGHT).sum())}
        return {
            "rule": self.rule.model_dump(mode="json") | ({} if threshold is None else {"threshold": float(threshold)}),
            "side_cue": self.side_cue,
            "near_side_frames": {**near, "unknown": len(self) - sum(near.values())},
            "dependencies": {c: list(j) for c, j in self.dependencies.items()},
            "columns": {
                name: {
                    "mean_confidence": float(np.mean(self.values[:, k])) if len(self) else 0.0,
                    "masked_fraction": float(np.mean(~keep[:, k])) if len(self) else 0.0,
                }
                for k, name in enumerate(self.columns)
            },
        }


def _span(times: np.ndarray) -> str:
    return f"{float(times[0]):.3f}–{float(times[-1]):.3f} s" if len(times) else "no time"


# ------------------------------------------------------------------------------------------ helpers


def _running(values: np.ndarray, frames: int, how: Literal["median", "min"]) -> np.ndarray:
    """Centred running nan-median / min of (T,) or (T, C) ``values`` over ``frames`` (odd) samples."""
    if frames <= 1 or len(values) == 0:
        return values
    half = frames // 2
    padded = np.pad(values, [(half, half)] + [(0, 0)] * (values.ndim - 1), constant_values=np.nan)
    windows = np.lib.stride_tricks.sliding_window_view(padded, frames, axis=0)
    with warnings.catch_warnings():  # an all-NaN window is a valid "no data"
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(windows, axis=-1) if how == "median" else np.nanmin(windows, axis=-1)


def _frames(seconds: float, times: np.ndarray) -> int:
    if len(times) < 2 or seconds <= 0:
        return 1
    step = float(np.median(np.diff(times)))
    return 2 * int(round(seconds / step / 2)) + 1


def _sided_pairs(layout: KeypointLayout) -> list[tuple[int, int]]:
    return [
        (layout.index(j), layout.index("right_" + j[5:]))
        for j in layout.joints
        if j.startswith("left_") and layout.has("right_" + j[5:])
    ]


def near_side(
    keypoints2d: Keypoints2D | None = None,
    keypoints3d: Keypoints3D | None = None,
    rule: ConfidenceRule | None = None,
) -> tuple[np.ndarray, Literal["3d-depth", "2d-scores", "none"]]:
    """(T,) :data:`LEFT` / :data:`RIGHT` / :data:`UNKNOWN` per frame and the cue used (rule 4)."""
    side, _, cue = _side_cues(keypoints2d, keypoints3d, rule or ConfidenceRule(), ())
    return side, cue


def _side_cues(
    keypoints2d: Keypoints2D | None,
    keypoints3d: Keypoints3D | None,
    rule: ConfidenceRule,
    own_joints: Sequence[str],
) -> tuple[np.ndarray, np.ndarray, Literal["3d-depth", "2d-scores", "none"]]:
    """The smoothed near side (all sided joints), each frame's own near side (from the sided
    ``own_joints`` only, e.g. the legs an angle uses), and the cue used."""
    if keypoints3d is not None and keypoints3d.frame == "camera":
        layout, times, margin = keypoints3d.layout, keypoints3d.times, rule.side_margin_m
        # nearer = smaller depth: the left side leads where right − left depth is positive
        per_joint = -keypoints3d.in_metres().positions[..., 2]
        cue: Literal["3d-depth", "2d-scores", "none"] = "3d-depth"
    elif keypoints2d is not None:
        layout, times, margin = keypoints2d.layout, keypoints2d.times, rule.side_margin_score
        # the left side leads where it is scored higher
        per_joint = np.where(np.isfinite(keypoints2d.xy).all(axis=-1), keypoints2d.scores, 0.0)
        cue = "2d-scores"
    else:
        return np.zeros(0, dtype=np.int8), np.zeros(0, dtype=np.int8), "none"
    pairs = _sided_pairs(layout)
    if not pairs:
        unknown = np.zeros(len(times), dtype=np.int8)
        return unknown, unknown, "none"
    lead = _pair_difference(per_joint, pairs)
    smoothed = _running(lead, _frames(rule.side_window_s, times), "median")
    own = [(left, right) for left, right in pairs if layout.joints[left] in set(own_joints)]
    return _decide(smoothed, margin), _decide(_pair_difference(per_joint, own), margin), cue


def _decide(lead: np.ndarray, margin: float) -> np.ndarray:
    side = np.zeros(len(lead), dtype=np.int8)
    side[lead >= margin] = LEFT
    side[lead <= -margin] = RIGHT
    return side


def _pair_difference(per_joint: np.ndarray, pairs: list[tuple[int, int]]) -> np.ndarray:
    """(T,) mean over the left/right pairs of left − right (NaN pairs skipped; NaN if none)."""
    if not pairs:
        return np.full(per_joint.shape[0], np.nan)
    left, right = np.array(pairs).T
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(per_joint[:, left] - per_joint[:, right], axis=1)


# ------------------------------------------------------------------------------------------ main


def label_confidence(
    keypoints2d: Keypoints2D | None = None,
    *,
    keypoints3d: Keypoints3D | None = None,
    track: BoxTrack | None = None,
    extractor: Any = None,
    columns: Sequence[str] | None = None,
    rule: ConfidenceRule | None = None,
    merged: np.ndarray | None = None,
    repaired: np.ndarray | None = None,
    filled: Mapping[str, np.ndarray] | None = None,
) -> LabelConfidence:
    """The confidence of every label sample and joint (rules of the module docstring).

    ``merged``: a boolean mask of the frames where both legs' labels sit on one leg (e.g. from
    :class:`~hipkin_core.leg_identity.LegIdentityReport`); their distal leg joints get ``merged_factor``.
    ``repaired``: a (T, J) boolean mask of the joints the crossing repair re-estimated
    (:func:`~hipkin_core.leg_crossing.repaired_joints`); they get ``repaired_factor``.
    ``filled``: per angle column a (T,) boolean mask of the samples a gait prior re-estimated
    (:meth:`~hipkin_core.far_leg.FarLegReport.masks`); they get ``filled_factor``.

    Scores come from ``keypoints2d`` (the pose model's), else from ``keypoints3d.scores``, else 1; the
    near side from ``keypoints3d`` (camera frame) where given, else from the 2D scores. ``track`` (the
    subject's BoxTrack over the same frames) adds the track rule; ``extractor`` may declare the
    per-angle joints (``angle_joints``); ``columns`` default to the angle names."""
    rule = rule or ConfidenceRule()
    scored = keypoints2d if keypoints2d is not None else keypoints3d
    if scored is None:
        raise ValidationError("label_confidence: give keypoints2d or keypoints3d (the keypoints the labels came from)")
    times = scored.times
    for name, other in (("keypoints3d", keypoints3d), ("track", track)):
        if other is not None and (len(other) != len(times) or not np.allclose(other.times, times, rtol=0, atol=1e-6)):
            raise ValidationError(
                f"label_confidence.{name}: {len(other)} frames over {_span(other.times)}; expected the "
                f"keypoints' {len(times)} frames over {_span(times)}"
            )
    layout = scored.layout
    if isinstance(scored, Keypoints2D):
        present, scores = np.isfinite(scored.xy).all(axis=-1), scored.scores
    else:
        present = np.isfinite(scored.positions).all(axis=-1)
        scores = np.ones(present.shape) if scored.scores is None else scored.scores
    base = np.where(present, scores, 0.0)

    dependencies = _resolve(angle_dependencies(extractor, columns), layout)
    joints = tuple(dict.fromkeys(j for needs in dependencies.values() for j in needs))
    sided = {"left_" + _unsided(s) for j in joints for s in _sources(layout, j) if s.startswith(("left_", "right_"))}
    side, own_side, cue = _side_cues(keypoints2d, keypoints3d, rule, sorted(sided))
    contradicted = (side != UNKNOWN) & (own_side == -side)
    factor = np.ones(base.shape)
    for left, right in _sided_pairs(layout):
        factor[side == RIGHT, left] = rule.far_side_factor  # left is the far side
        factor[side == LEFT, right] = rule.far_side_factor
        factor[contradicted, left] *= rule.swap_factor
        factor[contradicted, right] *= rule.swap_factor
    if merged is not None:
        merged = np.asarray(merged, dtype=bool)
        if merged.shape != (len(times),):
            raise ValidationError(f"label_confidence.merged: expected {len(times)} frame flags, found {merged.shape}")
        for left, right in _sided_pairs(layout):
            if _unsided(layout.joints[left]) not in ("hip", "shoulder", "elbow", "wrist", "eye", "ear"):
                factor[merged, left] *= rule.merged_factor
                factor[merged, right] *= rule.merged_factor
    if repaired is not None:
        repaired = np.asarray(repaired, dtype=bool)
        if repaired.shape != base.shape:
            raise ValidationError(
                f"label_confidence.repaired: expected {base.shape} joint flags (frames, joints), found {repaired.shape}"
            )
        factor[repaired] *= rule.repaired_factor
    if track is not None:
        factor[~track.found] = 0.0
        factor[track.interpolated] *= rule.interpolated_factor
        factor[_cut(track, rule.cut_margin_px)] *= rule.cut_factor
    joint_conf = base * factor
    per_joint = np.stack([_joint(layout, joint_conf, present, j) for j in joints], axis=1)
    values = np.stack([per_joint[:, [joints.index(j) for j in dependencies[c]]].min(axis=1) for c in dependencies], 1)
    for column, mask in (filled or {}).items():
        mask = np.asarray(mask, dtype=bool)
        if column not in dependencies:
            raise ValidationError(
                f"label_confidence.filled[{column!r}]: expected one of the columns {list(dependencies)}, "
                f"found {column!r}"
            )
        if mask.shape != (len(times),):
            raise ValidationError(
                f"label_confidence.filled[{column!r}]: expected {len(times)} frame flags (one per frame), "
                f"found shape {mask.shape}"
            )
        values[mask, list(dependencies).index(column)] *= rule.filled_factor
    values = _running(values, _frames(rule.spread_s, times), "min") if rule.spread_s > 0 else values
    return LabelConfidence(
        values=np.clip(values, 0.0, 1.0),
        times=np.array(times, dtype=np.float64),
        columns=tuple(dependencies),
        joints=joints,
        joint_values=np.clip(per_joint, 0.0, 1.0),
        near_side=side,
        side_cue=cue,
        dependencies=MappingProxyType(dependencies),
        rule=rule,
    )


def _cut(track: BoxTrack, margin: float) -> np.ndarray:
    """(T,) bool: frames whose box touches the image border (within ``margin`` pixels)."""
    width, height = track.image_size
    boxes = np.where(track.found[:, None], track.boxes, np.nan)
    with np.errstate(invalid="ignore"):
        return (
            (boxes[:, 0] <= margin)
            | (boxes[:, 1] <= margin)
            | (boxes[:, 2] >= width - margin)
            | (boxes[:, 3] >= height - margin)
        )


def _resolve(table: Mapping[str, tuple[JointNeed, ...]], layout: KeypointLayout) -> dict[str, tuple[str, ...]]:
    resolved = {}
    for column, needs in table.items():
        missing = layout.missing(needs)
        if missing:
            raise ValidationError(
                f"label confidence: angle {column!r} depends on {describe_needs(needs)}; layout "
                f"{layout.name!r} neither has nor can derive {', '.join(missing)}"
            )
        resolved[column] = tuple(
            need if isinstance(need, str) else next(o for o in need if layout.provides(o)) for need in needs
        )
    return resolved


def _sources(layout: KeypointLayout, joint: str) -> tuple[str, ...]:
    return (joint,) if layout.has(joint) else tuple(dict(layout.derived)[joint])


def _unsided(joint: str) -> str:
    return joint.split("_", 1)[1]


def _joint(layout: KeypointLayout, confidence: np.ndarray, present: np.ndarray, joint: str) -> np.ndarray:
    if layout.has(joint):
        return confidence[:, layout.index(joint)]
    sources = [layout.index(s) for s in dict(layout.derived)[joint]]
    return np.where(present[:, sources].all(axis=1), confidence[:, sources].mean(axis=1), 0.0)


def video_label_confidence(
    labels: Any, *, extractor: Any = None, rule: ConfidenceRule | None = None
) -> LabelConfidence:
    """:func:`label_confidence` of a labelling run (a :class:`~hipkin_core.labelling.VideoLabels`): its
    2D keypoints (scores), its 3D keypoints (near side) where a lifter ran, and its track; columns are
    those of its angles."""
    for name in ("angles", "track", "keypoints2d", "keypoints3d"):
        if not hasattr(labels, name):
            raise ValidationError(f"video_label_confidence: expected VideoLabels, found {type(labels).__name__}")
    return label_confidence(
        labels.keypoints2d,
        keypoints3d=labels.keypoints3d,
        track=labels.track,
        extractor=extractor,
        columns=labels.angles.columns,
        rule=rule,
        merged=_merged_frames(labels),
        repaired=_repaired_joints(labels),
        filled=_filled_samples(labels),
    )


def _merged_frames(labels: Any) -> np.ndarray | None:
    """The frames a labelling run's leg-identity step reported as merged legs (None when it has no report)."""
    report = getattr(labels, "leg_identity", None)
    if report is None or labels.keypoints2d is None:
        return None
    mask = np.zeros(len(labels.keypoints2d), dtype=bool)
    for run in report.merged:
        mask[run.start_frame : run.stop_frame + 1] = True
    return mask


def _filled_samples(labels: Any) -> dict[str, np.ndarray] | None:
    """Per angle column the samples a labelling run's gait-prior fill re-estimated (None without a report)."""
    report = getattr(labels, "far_leg", None)
    if report is None or not getattr(report, "filled", ()):
        return None
    return report.masks(labels.angles)


def _repaired_joints(labels: Any) -> np.ndarray | None:
    """The joints a labelling run's crossing repair re-estimated (None when it has no leg-identity report)."""
    report = getattr(labels, "leg_identity", None)
    if report is None or labels.keypoints2d is None or not getattr(report, "repaired", ()):
        return None
    return repaired_joints(report.repaired, labels.keypoints2d)


__all__ = [
    "DEFAULT_ANGLE_JOINTS",
    "LEFT",
    "RIGHT",
    "UNKNOWN",
    "ConfidenceRule",
    "LabelConfidence",
    "angle_dependencies",
    "label_confidence",
    "near_side",
    "video_label_confidence",
]
