"""The hidden leg at each crossing of a single side view: knee angles re-estimated from a gait prior.

In a side view the legs pass each other every step, and a 2D (or monocular 3D) pose model then sees
one leg over the other. On real clips (the sample clip with YOLO11n-pose, docs/label.md) it draws
both legs towards each other there: the **stance** knee takes a false flexion peak (drawn towards
the swinging leg), and the **far** leg's swing — hidden behind the near stance leg — comes out too
straight. Keypoint scores do not show it (they stay near 1). :func:`fill_hidden_leg` works on the
angles alone (any extractor, 2D or 3D, any model), with the near side of the view:

1. **Crossings** are where the thighs pass each other: the sign changes of left − right hip flexion,
   with hysteresis (the difference must reach ``margin_deg`` on each side, so jitter about zero is
   one crossing, and the passage from one margin to the other must take at most ``max_pass`` of a
   stride, so a gap in the track is no crossing). The leg whose hip flexion overtakes the other's is
   the **swing** leg there; the other is in stance. Consecutive crossings must alternate the swing
   leg, as in walking; the **stride** ``T`` is twice their median spacing (``min_stride_s``..
   ``max_stride_s``, else the clip is not taken for walking and nothing is changed).
2. **The window** of a crossing is ``window`` × ``T`` either side of it (a stride fraction, so it
   scales with cadence); its **anchors** are the frames just outside it.
3. **The stance knee** inside the window: a linear bridge between its anchor values — a stance knee
   near midstance moves little. ``stance="lower"`` (the default) keeps the model's value where it
   is *below* the bridge: the confusion only ever adds flexion to the stance knee (it is drawn
   towards the more flexed swing leg), so a lower value is the model's, not the artefact.
4. **The far swing knee** inside the window (the near swing knee is in front and kept): the near
   knee's swing at the neighbouring crossings where the near leg swings, aligned on those crossings
   (the previous and next one averaged where both exist) — the other leg half a stride away —
   scaled to the far knee: gain = the far knee's spread over the near knee's (standard deviations
   of their whole courses after the stance bridging of step 3, each smoothed over a tenth of a
   stride; clipped to [0, ``max_gain``]), then a linear ramp so it meets the far knee's anchor
   values — the ramp alone sets the fill's level (a constant offset would cancel in it). The hidden
   swings shrink the far knee's spread, so the gain is estimated again with them filled (three
   rounds). So a far knee with its own, smaller range (a braced knee) keeps its own range: the
   prior's *shape* comes from the near leg, its *size* from the far one.
5. **Only where the model is confused**: a window is re-estimated only where the model's knee peak in
   it departs by more than ``confused_deg`` the way the confusion moves it — the stance knee above
   the bridge, the far swing knee below the near leg's swing (unscaled: by symmetry, a far knee that
   swings as far as the near one was seen); where the model saw the legs apart it is kept (so exact
   keypoints are left as they are).

The defaults (``window=0.15``, ``confused_deg=12``) were chosen on the simulator's side views (seeds
3–5, both sides; not the study's seed 100) with the sample clip's confusion added (60 % at the
crossing, tapering over ±0.2 s, as measured on the clip), for the lowest knee error there at no cost
on exact keypoints; ``tests/test_far_leg.py`` and docs/label.md have the numbers.

The near side comes from the label confidence's near-side cue (:func:`hipkin_core.label_confidence.near_side`:
3D depth where a lifter ran, else the keypoint scores), decided **per crossing** from the frames of
its window and anchors (so a there-and-back walk, whose near side flips at the turn, is filled on
both legs): the side all its known frames show, if they are most of its frames. A crossing whose
near side is unknown (a frontal view, no cue) or mixed (both sides in its window, e.g. at the turn)
gets no far-swing fill, only its stance knee bridged, and is reported. Nothing is silent:
:class:`FarLegReport` lists every filled span (side, role, frames, times, and for a far swing the
fitted gain) and every window skipped with the reason; the labelling chain puts it in the
provenance, warns, and the label confidence lowers the filled samples (``filled_factor``).

Limits: it assumes walking in a side view (thighs crossing twice a stride); the knees are filled,
the hips are not (at a crossing the thighs are together, so a blend of the two changes little). Where
a window lacks an anchor or the model's knee there, or the near leg has no clean swing within a
stride to borrow, the window is left as the model gave it (and reported as skipped).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from hipkin_core.containers import JointAngles
from hipkin_core.errors import ValidationError

SIDES = ("left", "right")
_ROUNDS = 3  # re-scalings of the far-knee template with its fills counted (module docstring, step 4)
LEFT, RIGHT = 1, -1  # as hipkin_core.label_confidence's near_side values


class FarLegConfig(BaseModel):
    """How the hidden leg's knee is re-estimated at each crossing (module docstring)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool = True
    window: float = Field(
        default=0.15, gt=0, lt=0.25, description="half-width of each crossing's window, as a fraction of the stride"
    )
    margin_deg: float = Field(
        default=10.0, gt=0, description="hysteresis: left − right hip flexion must reach ± this between crossings"
    )
    stance: Literal["lower", "bridge", "keep"] = Field(
        default="lower",
        description="stance knee: the lower of the model and the bridge, the bridge, or the model's (kept)",
    )
    confused_deg: float = Field(
        default=12.0,
        ge=-180.0,
        le=180.0,
        description="a window is re-estimated only where the model's knee peak departs from the prior's by more "
        "than this, the way the confusion moves it (stance: more flexed, far swing: straighter); elsewhere the "
        "model saw the legs apart and is kept (a large negative value re-estimates every window)",
    )
    max_gain: float = Field(default=1.5, gt=0, description="largest gain of the near-leg template for the far knee")
    min_stride_s: float = Field(default=0.6, gt=0, description="shortest stride taken for walking")
    max_stride_s: float = Field(default=2.5, gt=0, description="longest stride taken for walking")
    max_pass: float = Field(
        default=0.45,
        gt=0,
        le=0.5,
        description="longest passage of left − right hip flexion from one margin to the other counted as a "
        "crossing, as a fraction of the stride (longer, e.g. across a gap in the track, is none)",
    )

    @model_validator(mode="after")
    def _stride_bounds(self) -> FarLegConfig:
        if not self.min_stride_s < self.max_stride_s:
            raise ValueError(f"min_stride_s ({self.min_stride_s}) must be below max_stride_s ({self.max_stride_s})")
        return self


@dataclass(frozen=True)
class FilledSpan:
    """Frames ``start_frame``..``stop_frame`` (inclusive) of ``column`` re-estimated as ``role``
    (``"stance-bridge"`` or ``"far-swing"``; ``gain``: the near-leg template's fitted gain)."""

    column: str
    role: str
    start_frame: int
    stop_frame: int
    start_s: float
    stop_s: float
    gain: float | None = None

    @property
    def frames(self) -> int:
        return self.stop_frame - self.start_frame + 1

    def record(self) -> dict[str, Any]:
        record: dict[str, Any] = {
            "column": self.column,
            "role": self.role,
            "start_frame": self.start_frame,
            "stop_frame": self.stop_frame,
            "start_s": round(self.start_s, 6),
            "stop_s": round(self.stop_s, 6),
        }
        if self.gain is not None:
            record["gain"] = round(self.gain, 4)
        return record


@dataclass(frozen=True)
class FarLegReport:
    """What :func:`fill_hidden_leg` did: the parameters, the far side of the crossings (``"left"``,
    ``"right"``, ``"mixed"`` where they differ, e.g. a there-and-back walk; None where none is known),
    the stride, the crossings, the filled spans, and each window left alone or whole run skipped, with
    the reason."""

    params: dict[str, Any]
    far_side: str | None = None
    stride_s: float | None = None
    crossings_s: tuple[float, ...] = ()
    filled: tuple[FilledSpan, ...] = ()
    skipped: tuple[str, ...] = ()

    @property
    def samples_filled(self) -> int:
        """Samples (frames × columns) re-estimated."""
        return sum(span.frames for span in self.filled)

    def masks(self, angles: JointAngles) -> dict[str, np.ndarray]:
        """Per filled column of ``angles``: (T,) bool, the samples that were re-estimated."""
        out: dict[str, np.ndarray] = {}
        for span in self.filled:
            if span.column in angles.columns:
                mask = out.setdefault(span.column, np.zeros(len(angles), dtype=bool))
                mask[span.start_frame : span.stop_frame + 1] = True
        return out

    def record(self) -> dict[str, Any]:
        return {
            "params": dict(self.params),
            "far_side": self.far_side,
            "stride_s": None if self.stride_s is None else round(self.stride_s, 4),
            "crossings_s": [round(t, 4) for t in self.crossings_s],
            "samples_filled": self.samples_filled,
            "filled": [span.record() for span in self.filled],
            "skipped": list(self.skipped),
        }


def thigh_crossings(angles: JointAngles, margin_deg: float, max_pass_s: float = 0.5) -> list[tuple[float, int]]:
    """``(time, swing side)`` of each crossing of the thighs (left − right hip flexion changing sign
    with hysteresis ``margin_deg``, from one margin to the other within ``max_pass_s`` — a longer
    passage, e.g. across a gap in the track, is no crossing); swing side :data:`LEFT` or :data:`RIGHT`
    (the leg overtaking)."""
    difference = angles.column("left_hip_flexion") - angles.column("right_hip_flexion")
    times = angles.times
    out: list[tuple[float, int]] = []
    state, last = 0, -1  # the sign reached, and the last frame at that sign's margin
    for frame in np.flatnonzero(np.isfinite(difference)):
        value = difference[frame]
        sign = 1 if value >= margin_deg else -1 if value <= -margin_deg else 0
        if sign == 0:
            continue
        if state == -sign and times[frame] - times[last] <= max_pass_s:
            out.append((_zero_time(times, difference, last, int(frame)), sign))
        state, last = sign, int(frame)
    return out


def _zero_time(times: np.ndarray, difference: np.ndarray, start: int, stop: int) -> float:
    """The mean time of the sign changes of ``difference`` between frames ``start`` and ``stop``."""
    index = np.arange(start, stop + 1)
    index = index[np.isfinite(difference[index])]
    values = difference[index]
    found = []
    for a, b in zip(index[:-1], index[1:]):
        va, vb = difference[a], difference[b]
        if va == 0.0:
            found.append(float(times[a]))
        elif np.sign(va) != np.sign(vb):
            found.append(float(times[a] + (times[b] - times[a]) * va / (va - vb)))
    return float(np.mean(found)) if found else float(times[index[np.argmin(np.abs(values))]])


def fill_hidden_leg(
    angles: JointAngles, near_side: np.ndarray | int | None, config: FarLegConfig | None = None
) -> tuple[JointAngles, FarLegReport]:
    """``angles`` with each crossing's stance knee bridged and the far swing knee filled from the near
    leg (module docstring), and the report. ``near_side``: per frame (or one value) :data:`LEFT`,
    :data:`RIGHT` or 0 (unknown), as :func:`hipkin_core.label_confidence.near_side` gives it; each
    crossing's far side is decided from the frames of its window."""
    config = config or FarLegConfig()
    params = config.model_dump()
    needed = {f"{s}_{j}_flexion" for s in SIDES for j in ("hip", "knee")}
    if not config.enabled:
        return angles, FarLegReport(params, skipped=("disabled",))
    if not needed <= set(angles.columns):
        return angles, FarLegReport(params, skipped=(f"needs columns {sorted(needed)}; found {list(angles.columns)}",))
    near = _near_per_frame(near_side, len(angles))
    # the stride from a lenient pass (the longest passage a walk within the stride bounds can have), then
    # the crossings again with the passage bounded by that stride
    stride = _stride(thigh_crossings(angles, config.margin_deg, config.max_pass * config.max_stride_s))
    crossings = [] if stride is None else thigh_crossings(angles, config.margin_deg, config.max_pass * stride)
    stride = None if stride is None else _stride(crossings)
    report = FarLegReport(params)
    if stride is None or not config.min_stride_s <= stride <= config.max_stride_s:
        found = "fewer than 3 alternating thigh crossings" if stride is None else f"a stride of {stride:.2f} s"
        return angles, replace(report, skipped=(f"not taken for walking: {found}",))
    times = angles.times
    half = config.window * stride
    values = np.array(angles.values, dtype=np.float64)
    knee = {side: angles.columns.index(f"{name}_knee_flexion") for side, name in ((LEFT, "left"), (RIGHT, "right"))}
    windows: list[_Window] = []
    filled: list[FilledSpan] = []
    skipped: list[str] = [] if near is not None else ["no near side: no far swing knee re-estimated"]
    for crossing, swing in crossings:
        start, stop = _window(times, crossing, half)
        if start < 1 or stop > len(times) - 2:
            skipped.append(f"crossing at {crossing:.3f} s: its window leaves the video")
            continue
        far, unsure = _window_far_side(near, start, stop)
        if unsure:
            skipped.append(f"crossing at {crossing:.3f} s: near side {unsure} in its window: far knee not re-estimated")
        windows.append(_Window(crossing, swing, start, stop, far))
        if config.stance == "keep":
            continue
        name = f"{_name(-swing)}_knee_flexion"  # the stance leg's
        done = _bridge(values[:, knee[-swing]], angles.values[:, knee[-swing]], start, stop, config.stance,
                       config.confused_deg)  # fmt: skip
        if done == "filled":
            filled.append(FilledSpan(name, "stance-bridge", start, stop, float(times[start]), float(times[stop])))
        elif done != "agrees":
            skipped.append(f"crossing at {crossing:.3f} s: {done} for the {name}")
    bridged = values.copy()  # both far sides' fills see the same courses, whichever runs first
    for far in sorted({w.far for w in windows if w.far and w.swing == w.far}):
        spans, notes = _far_swings(times, bridged, values, knee, far, windows, stride, config)
        filled += spans
        skipped += notes
    filled.sort(key=lambda span: (span.start_frame, span.column))
    far_sides = {_name(w.far) for w in windows if w.far}
    far_side = far_sides.pop() if len(far_sides) == 1 else "mixed" if far_sides else None
    out = angles.replace(values=values)
    return out, replace(report, far_side=far_side, stride_s=stride, crossings_s=tuple(c for c, _ in crossings),
                        filled=tuple(filled), skipped=tuple(skipped))  # fmt: skip


@dataclass(frozen=True)
class _Window:
    """A crossing's window: frames ``start..stop``, the swing side there, the far side (0: unknown)."""

    crossing: float
    swing: int
    start: int
    stop: int
    far: int


def _name(side: int) -> str:
    return SIDES[0 if side == LEFT else 1]


def _near_per_frame(near_side: np.ndarray | int | None, count: int) -> np.ndarray | None:
    """``near_side`` as (count,) LEFT/RIGHT/0 per frame; None where none was given."""
    if near_side is None:
        return None
    near = np.asarray(near_side)
    if near.ndim > 1 or (near.ndim == 1 and near.shape != (count,)):
        raise ValidationError(
            f"fill_hidden_leg.near_side: expected one value or {count} (one per angle sample), found shape {near.shape}"
        )
    return np.broadcast_to(near, (count,))


def _window_far_side(near: np.ndarray | None, start: int, stop: int) -> tuple[int, str]:
    """The far side (LEFT/RIGHT) of the window ``start..stop`` and its anchors: the other of the side all
    its known frames show, if they are most of its frames; else 0 and why (``"unknown"``, ``"mixed"``)."""
    if near is None:
        return 0, ""
    part = near[start - 1 : stop + 2]
    left, right = int((part == LEFT).sum()), int((part == RIGHT).sum())
    if left and right:
        return 0, f"mixed ({left} frames left, {right} right)"
    if 2 * (left + right) <= part.size:
        return 0, f"unknown ({part.size - left - right} of {part.size} frames)"
    return (RIGHT if left else LEFT), ""


def _stride(crossings: list[tuple[float, int]]) -> float | None:
    """Twice the median spacing of consecutive crossings that alternate the swing leg (None: < 3 crossings)."""
    if len(crossings) < 3:
        return None
    gaps = [b[0] - a[0] for a, b in zip(crossings[:-1], crossings[1:]) if a[1] != b[1]]
    return 2.0 * float(np.median(gaps)) if len(gaps) >= 2 else None


def _window(times: np.ndarray, centre: float, half: float) -> tuple[int, int]:
    """First and last frame within ``half`` seconds of ``centre``."""
    inside = np.flatnonzero(np.abs(times - centre) <= half)
    if inside.size == 0:
        frame = int(np.argmin(np.abs(times - centre)))
        return frame, frame
    return int(inside[0]), int(inside[-1])


def _bridge(out: np.ndarray, model: np.ndarray, start: int, stop: int, how: str, confused: float) -> str:
    """Frames ``start..stop`` of ``out``: a linear bridge between the model's anchor values (the frames
    either side), or with ``how="lower"`` the lower of it and the model — where the model's peak in the
    window is more than ``confused`` degrees above the bridge's. ``"filled"``, ``"agrees"`` (unchanged),
    ``"no anchor"`` or ``"no model value in the window"`` (unchanged)."""
    before, after = model[start - 1], model[stop + 1]
    if not (np.isfinite(before) and np.isfinite(after)):
        return "no anchor"
    inside = model[start : stop + 1]
    if not np.isfinite(inside).any():
        return "no model value in the window"
    weight = np.arange(1, stop - start + 2) / (stop - start + 2)
    bridge = before + (after - before) * weight
    if not float(np.nanmax(inside) - np.max(bridge)) > confused:
        return "agrees"
    out[start : stop + 1] = np.fmin(bridge, inside) if how == "lower" else bridge
    return "filled"


def _far_swings(
    times: np.ndarray,
    bridged: np.ndarray,
    values: np.ndarray,
    knee: dict[int, int],
    far: int,
    windows: list[_Window],
    stride: float,
    config: FarLegConfig,
) -> tuple[list[FilledSpan], list[str]]:
    """In ``values``, the ``far`` knee in the window of each crossing where it swings behind the near leg
    and the model is confused: the near knee's swing at the neighbouring near-swing crossings of the same
    near side (aligned on them), scaled by one gain (the knees' spreads in the ``bridged`` courses),
    meeting the far knee's anchors by a linear ramp. The spans and the windows skipped."""
    near_knee, far_knee = bridged[:, knee[-far]], bridged[:, knee[far]]
    name = f"{_name(far)}_knee_flexion"
    todo, notes = [], []
    for w in windows:
        if w.swing != far or w.far != far:
            continue
        neighbours = [o.crossing for o in windows if o.swing == -far and o.far == far
                      and abs(o.crossing - w.crossing) <= 0.75 * stride]  # fmt: skip
        inside = _template(times, near_knee, w.crossing, neighbours, np.arange(w.start - 1, w.stop + 2))
        if np.isnan(inside).any() or not np.isfinite(far_knee[[w.start - 1, w.stop + 1]]).all():
            notes.append(f"crossing at {w.crossing:.3f} s: no clean near-leg swing or anchors for the {name}")
        elif not np.isfinite(far_knee[w.start : w.stop + 1]).any():
            notes.append(f"crossing at {w.crossing:.3f} s: no model value in the window for the {name}")
        else:
            todo.append((w.start, w.stop, inside))
    # the two knees' whole courses, smoothed over a tenth of a stride so that noise does not count as range
    tenth = max(1, int(round(0.1 * stride / float(np.median(np.diff(times))))))
    smooth_near, smooth_far = _running_mean(near_knee, tenth), _running_mean(far_knee, tenth)
    both = np.isfinite(smooth_near) & np.isfinite(smooth_far) & np.isfinite(near_knee) & np.isfinite(far_knee)
    x, y = smooth_near[both], smooth_far[both]
    if not todo or x.size < 8 or np.std(x) <= 0:
        return [], notes + ([f"too few knee samples to scale the near-leg template ({x.size})"] if todo else [])
    gain = float(np.clip(np.std(y) / np.std(x), 0.0, config.max_gain))
    course, chosen = _far_fills(times, far_knee, todo, gain, config.confused_deg)
    for _ in range(_ROUNDS):  # the hidden swings count towards the far knee's spread: re-scale with them filled
        gain = float(np.clip(np.std(_running_mean(course, tenth)[both]) / np.std(x), 0.0, config.max_gain))
        course, chosen = _far_fills(times, far_knee, todo, gain, config.confused_deg)
    for start, stop in chosen:
        values[start : stop + 1, knee[far]] = course[start : stop + 1]
    spans = [FilledSpan(name, "far-swing", start, stop, float(times[start]), float(times[stop]), gain)
             for start, stop in chosen]  # fmt: skip
    return spans, notes


def _far_fills(
    times: np.ndarray,
    far_knee: np.ndarray,
    todo: list[tuple[int, int, np.ndarray]],
    gain: float,
    confused: float,
) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """The far knee's course with the template × ``gain`` in each window where the model's far knee peaks
    more than ``confused`` below the unscaled template, and those windows. Each fill meets the far knee's
    anchors by a linear ramp, which sets its level."""
    course = far_knee.copy()
    chosen = []
    for start, stop, inside in todo:
        span = times[start - 1 : stop + 2]
        anchors = far_knee[[start - 1, stop + 1]]
        deficit = float(np.max(_meet(inside, anchors, span)) - np.nanmax(far_knee[start : stop + 1]))
        if not deficit > confused:
            continue  # the model's far knee swings as far as the near one: it saw the leg
        course[start : stop + 1] = _meet(gain * inside, anchors, span)
        chosen.append((start, stop))
    return course, chosen


def _meet(fill: np.ndarray, anchors: np.ndarray, times: np.ndarray) -> np.ndarray:
    """``fill`` over a window and its two anchor frames (``times``), plus the linear ramp that makes it
    meet the ``anchors``' values there; the window's part."""
    weight = (times - times[0]) / (times[-1] - times[0])
    residual = anchors - fill[[0, -1]]
    return (fill + residual[0] + (residual[1] - residual[0]) * weight)[1:-1]


def _running_mean(values: np.ndarray, frames: int) -> np.ndarray:
    """Centred running mean over ``frames`` (made odd) of the finite samples; NaN where none is finite."""
    half = frames // 2
    if half < 1:
        return values
    known = np.isfinite(values)
    kernel = np.ones(2 * half + 1)
    total = np.convolve(np.where(known, values, 0.0), kernel, mode="same")
    count = np.convolve(known.astype(float), kernel, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / count, np.nan)


def _template(
    times: np.ndarray, near_knee: np.ndarray, crossing: float, neighbours: list[float], index: np.ndarray
) -> np.ndarray:
    """The near knee at ``times[index]`` moved from ``crossing`` to each neighbouring crossing, averaged."""
    if not neighbours:
        return np.full(index.size, np.nan)
    shifted = [np.interp(times[index] - crossing + c, times, near_knee, left=np.nan, right=np.nan) for c in neighbours]
    with warnings.catch_warnings():  # a sample no neighbour covers stays NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(np.stack(shifted), axis=0)


__all__ = ["FarLegConfig", "FarLegReport", "FilledSpan", "fill_hidden_leg", "thigh_crossings"]
