"""The built-in angle extractors: keypoints → signed hip and knee flexion (degrees, flexion +).

Segments (joints by name, any layout that has or derives them; see :mod:`hipkin_core.geometry`)
  * trunk: ``pelvis → spine`` where the layout has a spine (``h36m17``), else ``pelvis → thorax``
    (``coco17`` derives them as mid-hip and mid-shoulder). It points "up" the trunk; "trunk-down" is
    its negative.
  * thigh: ``hip → knee``; shank: ``knee → ankle``, each side.

Definitions (columns in :data:`~hipkin_core.conventions.ANGLE_NAMES` order)
  * ``sagittal`` (:class:`SagittalAngles`): the segments projected onto the pelvis' sagittal plane.
    Hip flexion is the signed angle from trunk-down to the thigh about the subject's right
    (mediolateral, ML) axis; knee flexion is minus the signed angle from thigh to shank about it. The
    right-handed body frame matches :mod:`hipkin_core.conventions` (x anterior, y up, z right), so
    flexion is a positive rotation about +z on both sides.
  * ``paper-3d`` (:class:`Paper3DAngles`): the paper's vector angles, unsigned in 3D (so they include
    abduction and circumduction): hip = 180° − angle(pelvis→spine, hip→knee), knee = angle(hip→knee,
    knee→ankle), each given the sign of its ``sagittal`` counterpart (+ where that is below 1e-6°).
  * ``sagittal-2d`` (:class:`Sagittal2DAngles`): the ``sagittal`` definition on side-view image
    keypoints, the image plane standing in for the sagittal plane.

The body axes are estimated from the data over the trial, not per frame, so they work in any frame
(camera or world): "up" is the robust median direction of the trunk vectors, "right" the robust median
of the unit ``left_hip → right_hip`` vectors made perpendicular to up, anterior = up × right.

A frame where a joint is NaN gives NaN for the angles that need it and only those (for ``coco17`` a
missing hip or shoulder removes the trunk, hence both hip angles). Every extractor can be calibrated
on a standing trial (:meth:`with_standing_offsets`): its per-angle medians are then subtracted.
"""

from __future__ import annotations

import warnings
from abc import abstractmethod
from collections.abc import Sequence
from typing import Any, ClassVar, TypeVar

import numpy as np

from hipkin_core.containers import JointAngles, Keypoints2D, Keypoints3D
from hipkin_core.conventions import ANGLE_NAMES
from hipkin_core.errors import ValidationError
from hipkin_core.geometry import (
    TRUNK_JOINTS,
    BodyAxes,
    Segments,
    body_axes,
    sagittal_angles,
    segments,
    unsigned_angle,
)
from hipkin_core.stages import HIP_KNEE_JOINTS, AngleExtractor
from hipkin_plugins.angles.view_check import ViewAngleWarning, view_cue

_OUT_OF_PLANE = np.array([0.0, 0.0, 1.0])  # image-plane normal: the subject's right in a side view
_SIGN_EPS_DEG = 1e-6
_E = TypeVar("_E", bound="_KeypointAngles")


def _check_offsets(offsets: Sequence[float] | None) -> tuple[float, ...] | None:
    if offsets is None:
        return None
    values = tuple(float(v) for v in offsets)
    if len(values) != len(ANGLE_NAMES) or not np.isfinite(values).all():
        raise ValidationError(
            f"offsets: expected {len(ANGLE_NAMES)} finite degrees ({', '.join(ANGLE_NAMES)}), found {offsets!r}"
        )
    return values


def _check_window(window_s: float | None) -> float | None:
    if window_s is None:
        return None
    if not np.isfinite(window_s) or window_s <= 0:
        raise ValidationError(f"axis_window_s: expected None or a positive number of seconds, found {window_s!r}")
    return float(window_s)


class _KeypointAngles(AngleExtractor):
    """Shared behaviour: input check, offsets, JointAngles output, parameters, standing calibration."""

    definition: ClassVar[str]

    def __init__(self, *, offsets: Sequence[float] | None = None) -> None:
        self.offsets = _check_offsets(offsets)

    def get_params(self) -> dict[str, Any]:
        return {"offsets": self.offsets}

    @abstractmethod
    def _raw(self, keypoints: Any) -> np.ndarray:
        """(T, 4) angles before offsets."""

    def extract(self, keypoints: Keypoints2D | Keypoints3D) -> JointAngles:
        """Signed hip and knee flexion (degrees) on the keypoints' time stamps."""
        self.check_input(keypoints)
        values = self._raw(keypoints)
        if self.offsets is not None:
            values = values - np.asarray(self.offsets)
        return JointAngles(values, keypoints.times, columns=ANGLE_NAMES, definition=self.definition)

    def with_standing_offsets(self: _E, standing_keypoints: Keypoints2D | Keypoints3D) -> _E:
        """A copy whose outputs have the per-angle medians over ``standing_keypoints`` subtracted.

        The medians are measured without any offsets this extractor already holds.
        """
        params = self.get_params()
        raw = type(self)(**{**params, "offsets": None}).extract(standing_keypoints).values
        valid = np.isfinite(raw).any(axis=0)
        if not valid.all():
            missing = [name for name, ok in zip(ANGLE_NAMES, valid) if not ok]
            raise ValidationError(f"with_standing_offsets: the standing trial gives no valid frame for {missing}")
        return type(self)(**{**params, "offsets": tuple(np.nanmedian(raw, axis=0))})


class _Keypoint3DAngles(_KeypointAngles):
    """3D extractors: body axes estimated over the trial or a rolling window (``axis_window_s``)."""

    input_kind = "keypoints3d"
    required_joints = (*TRUNK_JOINTS, *HIP_KNEE_JOINTS)

    def __init__(self, *, axis_window_s: float | None = None, offsets: Sequence[float] | None = None) -> None:
        super().__init__(offsets=offsets)
        self.axis_window_s = _check_window(axis_window_s)

    def get_params(self) -> dict[str, Any]:
        return {"axis_window_s": self.axis_window_s, **super().get_params()}

    def axes(self, keypoints: Keypoints3D) -> BodyAxes:
        """The body axes this extractor uses for ``keypoints`` (in their own frame and units)."""
        return body_axes(segments(keypoints.positions, keypoints.layout), keypoints.times, self.axis_window_s)

    def _parts_and_sagittal(self, keypoints: Keypoints3D) -> tuple[Segments, np.ndarray]:
        parts = segments(keypoints.positions, keypoints.layout)
        return parts, sagittal_angles(parts, body_axes(parts, keypoints.times, self.axis_window_s).right)


class SagittalAngles(_Keypoint3DAngles):
    """Signed hip and knee flexion in the pelvis' sagittal plane from 3D keypoints (``sagittal``).

    ``axis_window_s``: None estimates the body axes once over the whole trial; a number of seconds uses
    a centred rolling window instead (for subjects who turn). ``offsets``: per-angle degrees subtracted
    from the output (see :meth:`with_standing_offsets`).
    """

    definition = "sagittal"

    def _raw(self, keypoints: Keypoints3D) -> np.ndarray:
        return self._parts_and_sagittal(keypoints)[1]


class Paper3DAngles(_Keypoint3DAngles):
    """The paper's unsigned 3D vector angles, signed by the sagittal plane (``paper-3d``).

    hip = 180° − angle(trunk, thigh) = angle(trunk-down, thigh); knee = angle(thigh, shank). Both
    include out-of-plane motion (a pure 20° abduction reads +20°). The sign is that of the
    :class:`SagittalAngles` value, positive when that is below 1e-6° in size. Parameters as for
    :class:`SagittalAngles` (``axis_window_s`` only affects the sign).
    """

    definition = "paper-3d"

    def _raw(self, keypoints: Keypoints3D) -> np.ndarray:
        parts, sagittal = self._parts_and_sagittal(keypoints)
        hips = [unsigned_angle(-parts.trunk, thigh) for thigh in parts.thighs]
        knees = [unsigned_angle(thigh, shank) for thigh, shank in zip(parts.thighs, parts.shanks)]
        magnitude = np.stack(hips + knees, axis=1)
        sign = np.where(np.abs(sagittal) < _SIGN_EPS_DEG, 1.0, np.sign(sagittal))  # NaN stays NaN
        return sign * magnitude


class Sagittal2DAngles(_KeypointAngles):
    """The ``sagittal`` definition on side-view 2D keypoints (image pixels, y down) (``sagittal-2d``).

    The image plane stands in for the sagittal plane, so the view must be close to side-on.
    ``facing`` says which way the subject faces in the image: ``"right"``, ``"left"`` or ``"auto"``.
    Auto (see :meth:`resolve_facing`) uses, for layouts with a nose and ears (``coco17``), the median
    over the trial of nose x − mid-ear x where the nose and at least one ear are confident; otherwise
    (or when that is 0) the direction the knees bend, since knees flex forward. Keypoints whose score
    is below ``min_score`` count as missing. ``offsets`` as for :class:`SagittalAngles`.
    """

    definition = "sagittal-2d"
    input_kind = "keypoints2d"
    required_joints = (*TRUNK_JOINTS, *HIP_KNEE_JOINTS)

    def __init__(self, *, facing: str = "auto", min_score: float = 0.3, offsets: Sequence[float] | None = None) -> None:
        super().__init__(offsets=offsets)
        if facing not in ("auto", "left", "right"):
            raise ValidationError(f"facing: expected 'auto', 'left' or 'right', found {facing!r}")
        if not 0.0 <= min_score <= 1.0:
            raise ValidationError(f"min_score: expected a score within [0, 1], found {min_score!r}")
        self.facing = facing
        self.min_score = float(min_score)

    def get_params(self) -> dict[str, Any]:
        return {"facing": self.facing, "min_score": self.min_score, **super().get_params()}

    def _points(self, keypoints: Keypoints2D, direction: float) -> np.ndarray:
        """(T, K, 3) points as (anterior, up, 0) given the facing ``direction`` (+1 right, −1 left)."""
        xy = np.where((keypoints.scores >= self.min_score)[..., None], keypoints.xy, np.nan)
        return np.stack([direction * xy[..., 0], -xy[..., 1], np.zeros(xy.shape[:2])], axis=-1)

    def resolve_facing(self, keypoints: Keypoints2D) -> str:
        """``"left"`` or ``"right"``: the ``facing`` parameter, or the auto rule on ``keypoints``."""
        if self.facing != "auto":
            return self.facing
        layout = keypoints.layout
        if layout.has("nose", "left_ear", "right_ear"):
            points = self._points(keypoints, 1.0)[..., 0]
            ears = points[:, [layout.index("left_ear"), layout.index("right_ear")]]
            usable = np.isfinite(ears).any(axis=1) & np.isfinite(points[:, layout.index("nose")])
            if usable.any():
                ear_x = np.nanmean(ears[usable], axis=1)
                lead = float(np.median(points[usable, layout.index("nose")] - ear_x))
                if lead != 0.0:
                    return "right" if lead > 0 else "left"
        knees = sagittal_angles(segments(self._points(keypoints, 1.0), layout), _OUT_OF_PLANE)[:, 2:]
        finite = knees[np.isfinite(knees)]
        return "left" if finite.size and float(np.median(finite)) < 0 else "right"

    def _raw(self, keypoints: Keypoints2D) -> np.ndarray:
        cue = view_cue(keypoints, self.min_score)
        if cue.side_on is False:
            warnings.warn(
                f"sagittal-2d: the view does not look side-on ({cue.describe()}; about "
                f"{cue.degrees_from_side_on:.0f}° from side-on): the image plane is not the sagittal plane, so "
                "these hip and knee angles are projections (on the simulator the view alone adds about 3° at 30° "
                "from side-on, 6° at 45°; benchmarks/view_angle.py). A side view, a lifter (hipkin label --lifter "
                "videopose3d --angles sagittal) or a second camera (--calibration) measures them",
                ViewAngleWarning,
                stacklevel=3,
            )
        direction = 1.0 if self.resolve_facing(keypoints) == "right" else -1.0
        parts = segments(self._points(keypoints, direction), keypoints.layout)
        return sagittal_angles(parts, np.broadcast_to(_OUT_OF_PLANE, parts.trunk.shape))


__all__ = ["BodyAxes", "Paper3DAngles", "Sagittal2DAngles", "SagittalAngles", "Segments"]
